// igasa_register: register two point clouds (PCD or PLY) from any pose and say whether the result is valid.
// Exit codes: 0 valid, 1 registration invalid, 2 bad input or config, 3 weights error.

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>
#include <pcl/common/transforms.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "igasa/core/errors.hpp"
#include "igasa/pcl/igasa_registration.h"
#include "igasa/pcl/io.h"
#include "igasa/pipeline/refine.hpp"
#include "igasa/version.hpp"

namespace {

nlohmann::json to_json(const igasa::RegistrationResult& r) {
  nlohmann::json j;
  std::vector<std::vector<double>> T(4, std::vector<double>(4));
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 4; ++k) T[i][k] = r.T_target_source.matrix()(i, k);
  j["transform"] = T;
  j["valid"] = r.valid;
  j["converged"] = r.converged;
  j["reason"] = igasa::to_string(r.reason);
  j["message"] = r.message;
  j["features"] = r.features;
  j["source"] = r.source;
  nlohmann::json alt = nlohmann::json::array();
  for (const auto& a : r.alternatives)
    alt.push_back({{"source", a.source}, {"valid", a.valid}, {"reason", igasa::to_string(a.reason)},
                   {"message", a.message}, {"overlap", a.overlap}, {"inlier_ratio", a.inlier_ratio}});
  j["alternatives"] = alt;
  j["num_candidates"] = r.num_candidates;
  j["num_inliers"] = r.num_inliers;
  j["inlier_ratio"] = r.inlier_ratio;
  j["mean_inlier_residual_m"] = r.mean_inlier_residual;
  j["overlap"] = r.overlap;
  j["hypothesis_inliers"] = r.hypothesis_inliers;
  j["runner_up_inliers"] = r.runner_up_inliers;
  j["half_turn_ratio"] = r.half_turn_ratio;
  j["symmetry_ratio"] = r.symmetry_ratio;
  j["refit_ratio"] = r.refit_ratio;
  j["slide_ratio"] = r.slide_ratio;
  j["voxel_size_m"] = r.voxel_size;
  j["num_source_points"] = r.num_source_points;
  j["num_target_points"] = r.num_target_points;
  j["iterations"] = r.iterations;
  nlohmann::json t = nlohmann::json::object();
  for (const auto& s : r.timings.stages) t[s.first] = s.second;
  t["total"] = r.timings.total_s;
  j["timings_s"] = t;
  return j;
}

void print_text(const igasa::RegistrationResult& r) {
  std::printf("transform (target <- source):\n");
  for (int i = 0; i < 4; ++i)
    std::printf("  %12.8f %12.8f %12.8f %12.8f\n", r.T_target_source(i, 0), r.T_target_source(i, 1),
                r.T_target_source(i, 2), r.T_target_source(i, 3));
  std::printf("valid: %s (%s: %s)\n", r.valid ? "yes" : "no", igasa::to_string(r.reason), r.message.c_str());
  // No source produced a pose when the input was refused or nothing matched (the identity is returned).
  std::printf("features: %s (pose from %s), voxel %.4g m, points %zu / %zu\n", r.features.c_str(),
              r.source.empty() ? "none" : r.source.c_str(), r.voxel_size, r.num_source_points,
              r.num_target_points);
  for (const auto& a : r.alternatives)
    std::printf("  not chosen: %s, valid %s (%s: %s), overlap %.3f, inlier ratio %.4f\n", a.source.c_str(),
                a.valid ? "yes" : "no", igasa::to_string(a.reason), a.message.c_str(), a.overlap, a.inlier_ratio);
  std::printf("inliers: %zu of %zu candidates (ratio %.4f), mean residual %.4g m, overlap %.3f\n", r.num_inliers,
              r.num_candidates, r.inlier_ratio, r.mean_inlier_residual, r.overlap);
  std::printf("timings:");
  for (const auto& s : r.timings.stages) std::printf(" %s %.3fs", s.first.c_str(), s.second);
  std::printf(" | total %.3fs\n", r.timings.total_s);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"igasa_register " IGASA_VERSION_STRING
               ": global point-cloud registration (IGASA). Prints the 4x4 transform mapping SRC into TGT's frame."};
  std::string src_path, tgt_path, out_path, config_path, weights_path, features, units, gt_path, guess_path;
  double voxel = -1.0;
  int threads = -1, ensemble = -1;
  bool json = false, dump = false;
  app.add_option("source", src_path, "source cloud (.pcd or .ply)");
  app.add_option("target", tgt_path, "target cloud (.pcd or .ply)");
  app.add_option("-o,--output", out_path, "write the aligned source here (.pcd or .ply)");
  app.add_option("--config", config_path,
                 "YAML configuration file, or a shipped preset by name: indoor_rgbd, outdoor_lidar, object "
                 "(--dump-config shows every key)");
  app.add_option("--weights", weights_path, "weights file for the learned path (.safetensors)");
  app.add_option("--features", features, "correspondences: learned, fpfh or hybrid")
      ->check(CLI::IsMember({"learned", "fpfh", "hybrid"}));
  app.add_option("--voxel", voxel, "voxel size in metres (0 = automatic / from the weights)");
  app.add_option("--units", units, "unit of the input coordinates: m, cm or mm")->check(CLI::IsMember({"m", "cm", "mm"}));
  app.add_option("--threads", threads, "OpenMP threads (0 = all)");
  app.add_option("--ensemble", ensemble,
                 "learned.ensemble: re-posed copies of each cloud the network also describes, descriptors averaged "
                 "(0 = off; each copy costs one more network pass)");
  app.add_option("--guess", guess_path, "initial guess: 4x4 row-major text file (pre-transforms the source)");
  app.add_option("--gt", gt_path, "ground truth 4x4 (src -> tgt): also print rotation / translation errors");
  app.add_flag("--json", json, "print the result as JSON");
  app.add_flag("--dump-config", dump, "print the effective configuration as YAML and exit");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : 2;
  }

  igasa::RegistrationConfig cfg;
  try {
    if (!config_path.empty()) cfg = igasa::load_config(config_path);
    if (!features.empty()) cfg.features = igasa::parse_feature_mode(features);
    if (!weights_path.empty()) cfg.weights = weights_path;
    if (voxel >= 0) cfg.voxel_size = voxel;
    if (!units.empty()) cfg.units = units;
    if (threads >= 0) cfg.num_threads = threads;
    if (ensemble != -1) cfg.learned.ensemble = ensemble;
    cfg.validate();
  } catch (const igasa::Error& e) {
    std::fprintf(stderr, "igasa_register: config error: %s\n", e.what());
    return 2;
  }
  if (dump) {
    std::cout << igasa::dump_config(cfg);
    return 0;
  }
  if (src_path.empty() || tgt_path.empty()) {
    std::fprintf(stderr, "igasa_register: need SOURCE and TARGET files (see --help)\n");
    return 2;
  }

  // -o naming an input would overwrite the user's data with the aligned copy (or worse, a failed result's).
  if (!out_path.empty()) {
    std::error_code ec;
    for (const std::string& in : {src_path, tgt_path})
      if (std::filesystem::equivalent(out_path, in, ec)) {
        std::fprintf(stderr, "igasa_register: --output '%s' is the input '%s'; choose another file\n",
                     out_path.c_str(), in.c_str());
        return 2;
      }
  }
  try {
    const auto src = igasa::load_cloud(src_path);
    const auto tgt = igasa::load_cloud(tgt_path);
    Eigen::Matrix4f guess = Eigen::Matrix4f::Identity();
    if (!guess_path.empty()) guess = igasa::load_matrix(guess_path).cast<float>();

    igasa::Registration<pcl::PointXYZ> reg(cfg);
    reg.setInputSource(src);
    reg.setInputTarget(tgt);
    pcl::PointCloud<pcl::PointXYZ> aligned;
    reg.align(aligned, guess);
    const igasa::RegistrationResult& r = reg.getRegistrationResult();

    nlohmann::json j = to_json(r);
    if (!gt_path.empty()) {
      Eigen::Isometry3d gt(igasa::orthonormalize(igasa::load_matrix(gt_path)));
      const double rre = igasa::rotation_error_deg(gt, r.T_target_source);
      const double rte = igasa::translation_error(gt, r.T_target_source);
      j["rre_deg"] = rre;
      j["rte"] = rte;
      // Fraction of candidates that are true under the ground truth (the features' quality, before the back end).
      const double s = cfg.input_scale();
      const Eigen::Isometry3d gt_m = igasa::to_metres(gt, s) * igasa::to_metres(
          Eigen::Isometry3d(igasa::orthonormalize(guess.cast<double>())), s).inverse();
      const double rin = cfg.validation.inlier_factor * r.voxel_size;
      std::size_t good = 0;
      for (const auto& m : r.candidates)
        if ((gt_m * m.p.cast<double>() - m.q.cast<double>()).norm() < rin) ++good;
      j["gt_inlier_ratio"] = r.candidates.empty() ? 0.0 : static_cast<double>(good) / r.candidates.size();
      j["gt_inliers"] = good;
      if (!json)
        std::printf("error vs ground truth: RRE %.3f deg, RTE %.4f (input units); true candidates %zu (%.4f)\n", rre,
                    rte, good, j["gt_inlier_ratio"].get<double>());
    }
    if (json) std::cout << j.dump(2) << std::endl;
    else print_text(r);
    if (!out_path.empty()) igasa::save_cloud(out_path, aligned);
    return r.valid ? 0 : 1;
  } catch (const igasa::WeightsError& e) {
    std::fprintf(stderr, "igasa_register: weights error: %s\n", e.what());
    return 3;
  } catch (const igasa::Error& e) {
    std::fprintf(stderr, "igasa_register: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "igasa_register: error: %s\n", e.what());
    return 2;
  }
}
