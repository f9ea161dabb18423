// igasa_benchmark: the paper's metrics for igasa and the PCL peers, side by side, over a folder of pairs, the
// 3DMatch/3DLoMatch benchmark layout or the KITTI odometry layout. Writes results.json, results.md and
// recall_time.png into --out. Exit codes: 0 ran, 2 bad input or options.

#include <CLI/CLI.hpp>

#include <cstdio>
#include <sstream>

#include "igasa/bench/methods.hpp"
#include "igasa/bench/runner.hpp"
#include "igasa/bench/synthetic.hpp"
#include "igasa/core/errors.hpp"
#include "igasa/version.hpp"

namespace {

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  igasa::bench::BenchmarkOptions o;
  std::string methods = "all", kitti_seqs = "08,09,10", synth_dir, synth_kinds = "object,indoor,outdoor", from_json;
  int synth_pairs = 5;
  double synth_density = 1.0;
  bool no_progress = false, in_process = false, list = false, kitti_no_icp = false;

  std::string names;
  for (const auto& m : igasa::bench::method_names()) names += (names.empty() ? "" : ", ") + m;
  CLI::App app{"igasa_benchmark " IGASA_VERSION_STRING
               ": registration recall, RRE/RTE, inlier ratio, feature-match recall and time of igasa and the PCL "
               "peers on the same pairs."};
  app.add_option("data", o.data,
                 "data folders: <set>/<pair>/{src.pcd,tgt.pcd,gt.txt,meta.json} (or flat <dir>/<pair>/...), a "
                 "3DMatch/3DLoMatch tree (cloud_bin_*.ply + gt.log/gt.info), or a KITTI odometry tree "
                 "(sequences/NN/velodyne/*.bin, poses/NN.txt)");
  app.add_option("-o,--out", o.out_dir, "output folder for results.json, results.md, recall_time.png")
      ->capture_default_str();
  app.add_option("--methods", methods, "comma-separated methods, or 'all': " + names)->capture_default_str();
  app.add_option("--limit", o.limit, "at most N pairs in all (0 = every pair)")->capture_default_str();
  app.add_option("--threads", o.threads, "OpenMP threads per method (0 = all)")->capture_default_str();
  app.add_option("--timeout", o.timeout_s, "per pair and method wall-clock limit in s (0 = none)")->capture_default_str();
  app.add_option("--voxel", o.voxel_m, "voxel size in m for every pair (0 = per kind: indoor 0.05, indoor-lidar 0.1, "
                                      "outdoor 0.3, object 0.005)")
      ->capture_default_str();
  app.add_option("--inlier-radius", o.inlier_radius_m,
                 "inlier radius of the inlier ratio in m (0 = two voxels of the kind: 0.1 indoor)")
      ->capture_default_str();
  app.add_option("--repose", o.repose,
                 "off: pose as in the files; on: apply a seeded random rigid transform to src (uniform SO(3) indoor "
                 "and object, yaw outdoor) and update gt; both: report the two separately")
      ->check(CLI::IsMember({"off", "on", "both"}))
      ->capture_default_str();
  app.add_option("--criterion", o.criterion,
                 "success: auto (3DMatch RMSE < 0.2 m where gt.info has the pair, else RRE/RTE), rre_rte, rmse")
      ->check(CLI::IsMember({"auto", "rre_rte", "rmse"}))
      ->capture_default_str();
  app.add_option("--filter", o.filter, "only pairs whose set/pair contains this text");
  app.add_option("--seed", o.seed, "seed of the re-pose and of every method's sampling")->capture_default_str();
  app.add_option("--config", o.config_path, "igasa YAML configuration (features, voxel and threads are set per run; default: the shipped object and outdoor_lidar presets for those kinds, the defaults otherwise)");
  app.add_option("--weights", o.weights_path, "weights file of the learned path");
  app.add_option("--ransac-iterations", o.ransac_iterations, "SampleConsensusPrerejective iterations")
      ->capture_default_str();
  app.add_option("--sacia-iterations", o.sacia_iterations, "SAC-IA iterations")->capture_default_str();
  app.add_option("--layout", o.discover.layout, "data layout: auto, pairs, 3dmatch, kitti")
      ->check(CLI::IsMember({"auto", "pairs", "3dmatch", "kitti"}))
      ->capture_default_str();
  app.add_option("--kind", o.discover.default_kind, "kind of pairs without meta.json")
      ->check(CLI::IsMember({"indoor", "indoor-lidar", "outdoor", "object"}))
      ->capture_default_str();
  app.add_option("--fragments", o.discover.fragments_root,
                 "3DMatch: folder holding <scene>/cloud_bin_*.ply when the fragments are not beside gt.log");
  app.add_flag("--3dmatch-all-pairs", o.discover.three_dmatch_all_pairs,
               "3DMatch: also score consecutive fragments (the protocol skips j - i <= 1)");
  app.add_option("--kitti-sequences", kitti_seqs, "KITTI sequences (comma-separated)")->capture_default_str();
  app.add_option("--kitti-poses", o.discover.kitti_poses_dir, "KITTI: folder of NN.txt poses (default <root>/poses)");
  app.add_option("--kitti-min-distance", o.discover.kitti_min_distance_m, "KITTI: scans at least this far apart (m)")
      ->capture_default_str();
  app.add_flag("--kitti-no-icp-gt", kitti_no_icp, "KITTI: use the odometry poses as gt without the ICP refinement");
  app.add_option("--title", o.title, "report title")->capture_default_str();
  app.add_flag("--no-progress", no_progress, "no progress bar or per-run lines on stderr");
  app.add_flag("--verbose", o.verbose, "let PCL print its warnings from inside the methods");
  app.add_flag("--in-process", in_process, "run methods in this process (debugging: no --timeout, no crash isolation)");
  app.add_flag("--list-methods", list, "print the methods with their settings and exit");
  app.add_option("--from-json", from_json,
                 "rewrite results.md, recall_time.png and results.json in --out from an earlier results.json and exit");
  app.add_option("--make-synthetic", synth_dir, "write procedural synthetic sets into this folder and exit");
  app.add_option("--synthetic-kinds", synth_kinds, "kinds of --make-synthetic: object, indoor, outdoor")
      ->capture_default_str();
  app.add_option("--synthetic-pairs", synth_pairs, "pairs per synthetic set")->capture_default_str();
  app.add_option("--synthetic-density", synth_density, "multiplier of the synthetic surface sampling density")
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : 2;
  }

  if (list) {
    for (const auto& m : igasa::bench::method_names()) std::printf("%-22s %s\n", m.c_str(), igasa::bench::method_settings(m).c_str());
    return 0;
  }
  if (!from_json.empty()) return igasa::bench::rerender_reports(from_json, o.out_dir);
  if (!synth_dir.empty()) {
    try {
      for (const auto& k : split(synth_kinds)) {
        igasa::bench::SyntheticOptions so;
        so.kind = k;
        so.pairs = synth_pairs;
        so.seed = o.seed;
        so.density = synth_density;
        std::fprintf(stderr, "igasa_benchmark: writing %d %s pairs...\n", synth_pairs, k.c_str());
        const std::string d = igasa::bench::write_synthetic_set(synth_dir, so);
        std::fprintf(stderr, "igasa_benchmark: wrote %s\n", d.c_str());
      }
    } catch (const igasa::Error& e) {
      std::fprintf(stderr, "igasa_benchmark: %s\n", e.what());
      return 2;
    }
    return 0;
  }
  if (o.data.empty()) {
    std::fprintf(stderr, "igasa_benchmark: need at least one data folder (see --help)\n");
    return 2;
  }
  if (methods != "all") o.methods = split(methods);
  o.discover.kitti_sequences = split(kitti_seqs);
  o.discover.kitti_refine_gt = !kitti_no_icp;
  o.fork = !in_process;
  o.progress = !no_progress;
  for (int i = 0; i < argc; ++i) o.command_line += (i ? " " : "") + std::string(argv[i]);
  try {
    return igasa::bench::run_benchmark(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "igasa_benchmark: error: %s\n", e.what());
    return 2;
  }
}
