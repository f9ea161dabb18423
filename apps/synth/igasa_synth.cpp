// igasa_synth: writes synthetic registration pairs with exact ground truth, <out>/<pair_id>/{src.pcd, tgt.pcd,
// gt.txt, meta.json}, for tests, the demo and training. Exit codes: 0 success, 1 generation or I/O failure,
// 2 bad arguments.

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "igasa/synth/generator.hpp"
#include "igasa/synth/stats.hpp"

namespace {

namespace fs = std::filesystem;
using namespace igasa::synth;

/// Prints realism statistics of every pair folder under @p dir (synthetic or real); returns an exit code.
int measure(const std::string& dir, double voxel) {
  std::vector<fs::path> pairs;
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(dir, ec); it != fs::recursive_directory_iterator(); ++it)
    if (it->is_regular_file() && it->path().filename() == "src.pcd") pairs.push_back(it->path().parent_path());
  if (ec || pairs.empty()) {
    std::cerr << "igasa_synth: no pair folder (with src.pcd) under " << dir << "\n";
    return 2;
  }
  std::sort(pairs.begin(), pairs.end());
  double n = 0, pts = 0, planar = 0, linear = 0, curv = 0, ex = 0, ey = 0, ez = 0, top = 0, top3 = 0, r25 = 0, r50 = 0;
  Eigen::Vector3d pe = Eigen::Vector3d::Zero();
  std::vector<double> hist;
  std::printf("%-40s %5s %9s %9s %7s %7s %7s %18s %18s %12s %12s\n", "fragment", "", "points", "@voxel", "planar",
              "linear", "curv", "extent 5-95% (m)", "principal (m)", "plane 1 / 3", "rough (mm)");
  for (const auto& p : pairs) {
    for (const char* side : {"src", "tgt"}) {
      igasa::Cloud c;
      std::string err;
      if (!read_pcd((p / (std::string(side) + ".pcd")).string(), c, &err)) {
        std::cerr << "igasa_synth: " << err << "\n";
        continue;
      }
      const RealismStats s = realism_stats(c, voxel, 4.0 * voxel);
      double p1 = 0.0, p3 = 0.0;
      for (std::size_t i = 0; i < s.plane_shares.size(); ++i) (i == 0 ? p1 : p3) += s.plane_shares[i];
      p3 += p1;
      std::printf("%-40s %5s %9zu %9zu %7.3f %7.3f %7.4f %6.2f %5.2f %5.2f %6.2f %5.2f %5.2f %6.3f %5.3f %5.1f %5.1f\n",
                  fs::relative(p, dir, ec).string().c_str(), side, s.points, s.points_at_voxel, s.planar_fraction,
                  s.linear_fraction, s.mean_curvature, s.extent.x(), s.extent.y(), s.extent.z(),
                  s.principal_extent.x(), s.principal_extent.y(), s.principal_extent.z(), p1, p3,
                  1e3 * s.roughness_p25, 1e3 * s.roughness_p50);
      r25 += s.roughness_p25;
      r50 += s.roughness_p50;
      pe += s.principal_extent.cast<double>();
      top += p1;
      top3 += p3;
      n += 1;
      pts += static_cast<double>(s.points_at_voxel);
      planar += s.planar_fraction;
      linear += s.linear_fraction;
      curv += s.mean_curvature;
      ex += s.extent.x();
      ey += s.extent.y();
      ez += s.extent.z();
      if (hist.empty()) hist.assign(s.curvature_hist.size(), 0.0);
      for (std::size_t i = 0; i < hist.size(); ++i) hist[i] += s.curvature_hist[i];
    }
  }
  if (n == 0) return 1;
  std::printf("%-40s %5s %9s %9.0f %7.3f %7.3f %7.4f %6.2f %5.2f %5.2f %6.2f %5.2f %5.2f %6.3f %5.3f %5.1f %5.1f\n",
              "mean", "", "", pts / n, planar / n, linear / n, curv / n, ex / n, ey / n, ez / n, pe.x() / n, pe.y() / n,
              pe.z() / n, top / n, top3 / n, 1e3 * r25 / n, 1e3 * r50 / n);
  std::printf("curvature histogram (%zu bins over [0, 1/3]):", hist.size());
  for (double h : hist) std::printf(" %.4f", h / n);
  std::printf("\n");
  return 0;
}

}  // namespace

/// --write-furniture: a trimmed library of --kind's classes within @p mib, with its attribution list.
int write_furniture(const std::string& furniture, const std::string& dir, const std::string& kind, double mib,
                    std::uint64_t seed, bool simplified) {
  std::string err;
  const auto lib = FurnitureLibrary::load(furniture == "auto" ? FurnitureLibrary::default_dir() : furniture, &err);
  if (!lib) {
    std::cerr << "igasa_synth: --write-furniture needs a furniture library: " << err << "\n";
    return 2;
  }
  const std::vector<FurnitureClass> classes = placed_classes(kind == "outdoor");
  const auto budget = static_cast<std::uint64_t>(mib * 1048576.0);
  std::function<std::uint64_t(int)> bytes_of;  // default: the archives' stored bytes
  std::vector<std::string> texts;                // simplified models, made once: for their size and to write them
  std::vector<std::uint64_t> sizes;
  if (simplified) {
    // Sizing a simplified model means making it: every candidate once, in parallel (each is independent).
    texts.assign(lib->items().size(), std::string());
    sizes.assign(lib->items().size(), 0);
    std::vector<int> todo;
    for (FurnitureClass c : classes) todo.insert(todo.end(), lib->of_class(c).begin(), lib->of_class(c).end());
#pragma omp parallel for schedule(dynamic)
    for (int k = 0; k < static_cast<int>(todo.size()); ++k) {
      const auto i = static_cast<std::size_t>(todo[static_cast<std::size_t>(k)]);
      texts[i] = lib->simplified_obj(static_cast<int>(i));
      sizes[i] = FurnitureLibrary::simplified_text_bytes(texts[i]);
    }
    bytes_of = [&sizes](int i) { return sizes[static_cast<std::size_t>(i)]; };
  }
  const std::vector<int> items = choose_subset(*lib, classes, budget, seed, bytes_of);
  if (items.empty()) {
    std::cerr << "igasa_synth: no model of the " << kind << " classes fits in " << mib << " MiB\n";
    return 1;
  }
  // Asked for only when simplified (texts is empty otherwise).
  const auto made = [&texts](int i) { return texts[static_cast<std::size_t>(i)]; };
  if (!lib->write_subset(items, dir, &err, simplified, made)) {
    std::cerr << "igasa_synth: " << err << "\n";
    return 1;
  }
  std::ofstream f(std::filesystem::path(dir) / "ATTRIBUTION.md", std::ios::trunc);
  f << attribution_markdown(*lib, items);
  std::uintmax_t bytes = 0;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec))
    if (e.path().extension() == ".sh3f") bytes += e.file_size(ec);
  std::size_t usable = 0;
  for (FurnitureClass c : classes) usable += lib->of_class(c).size();
  std::fprintf(stderr, "igasa_synth: %zu of %zu %s models, %.1f MiB in %s\n", items.size(), usable, kind.c_str(),
               static_cast<double>(bytes) / 1048576.0, dir.c_str());
  return f ? 0 : 1;
}

int main(int argc, char** argv) {
  CLI::App app{"igasa_synth: synthetic registration pairs with exact ground truth "
               "(<out>/<pair_id>/{src.pcd, tgt.pcd, gt.txt, meta.json})"};
  std::string kind = "indoor", out, rotation, furniture = "auto", attribution, measure_dir, subset_dir;
  double subset_mib = 12.0;
  int pairs = 0, first = 0, frames = -1, beams = 0, threads = 0, width = 0;
  double sweep_scale = 1.0, density = 1.0, wall_detail = 0.0, extent_min = 0.08, extent_max = 0.4;
  std::uint64_t seed = 0;
  double omin = -1, omax = -1, voxel = -1, fragment_voxel = -1, aim = -1, aim_distance = 0, max_range = 0, smooth = 0, post_noise = -1;
  bool quiet = false, subset_simplified = false;
  app.add_option("--kind", kind, "scene family")->check(CLI::IsMember({"indoor", "outdoor", "object"}));
  app.add_option("--pairs", pairs, "number of pairs to write (>= 1)");
  app.add_option("--out", out, "output folder (created)");
  app.add_option("--seed", seed, "base seed; pair i depends only on (seed, i)");
  app.add_option("--first", first, "index of the first pair (to shard a pool over several runs)")->check(CLI::NonNegativeNumber);
  app.add_option("--overlap-min", omin, "lowest accepted overlap, src@2v (default 0.1 indoor, 0.3 outdoor and object)")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--overlap-max", omax,
                 "highest accepted overlap (default 0.7 indoor, 1.0 outdoor, 0.95 object; outdoor steers the scan "
                 "spacing, 2-60 m, object the angle between the two viewpoints)")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--rotation", rotation, "re-pose of src: any (uniform SO(3)), upright (yaw), none "
                                         "(default any indoor and object, upright outdoor)")
      ->check(CLI::IsMember({"any", "upright", "none"}));
  app.add_option("--furniture", furniture,
                 "Sweet Home 3D furniture folder (*.sh3f), 'auto' (" + FurnitureLibrary::default_dir() +
                     " when present) or 'none' (primitives only)");
  app.add_option("--voxel", voxel, "voxel of the overlap measure / recommended voxel (m; 0.025 indoor, 0.3 outdoor, 0.005 object)")
      ->check(CLI::PositiveNumber);
  app.add_option("--fragment-voxel", fragment_voxel, "fusion voxel of the written clouds (m; 0 = raw; 0.015 indoor, 0 outdoor, 0.002 object)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--frames", frames, "depth frames fused per indoor fragment (default 6)")->check(CLI::Range(1, 200));
  app.add_option("--sweep-scale", sweep_scale,
                 "multiplies an indoor sweep's camera path (0.2-0.8 m) and turn (10-45 deg); default 1")
      ->check(CLI::Range(0.25, 4.0));
  app.add_option("--density", density, "indoor furniture and clutter counts times this (default 1)")
      ->check(CLI::Range(0.0, 4.0));
  app.add_option("--wall-detail", wall_detail,
                 "indoor architectural detail on the walls (breasts, pillars, sills, radiators, shelves, beams): "
                 "counts times this (default 0: bare walls)")
      ->check(CLI::Range(0.0, 4.0));
  app.add_option("--aim", aim,
                 "chance an indoor sweep aims at a piece of furniture (default 0.7 for the first fragment, 0.4 for the "
                 "second)")
      ->check(CLI::Range(0.0, 1.0));
  app.add_option("--aim-distance", aim_distance,
                 "indoor close-up scans: an aimed first sweep starts 0.8 m to this far from its piece (m; default 0: "
                 "anywhere in the room)")
      ->check(CLI::Range(0.0, 10.0));
  app.add_option("--smooth", smooth,
                 "move each fused point onto its neighbours' plane within this radius, as a TSDF fusion smooths the "
                 "frames into one surface (m; object: a fraction of the object's radius; default 0: off)")
      ->check(CLI::Range(0.0, 0.2));
  app.add_option("--post-noise", post_noise, "noise added after fusion (m, 1 sigma; object: a fraction of the object's radius; default "
                 "0.004)")
      ->check(CLI::Range(0.0, 0.05));
  app.add_option("--max-range", max_range, "indoor depth cap (m; default 3.5)")->check(CLI::Range(0.5, 10.0));
  app.add_option("--width", width, "indoor depth image width (px, 4:3 aspect; default 320)")->check(CLI::Range(16, 1280));
  app.add_option("--beams", beams, "LiDAR beams, 32 or 64 (default: drawn per pair)")->check(CLI::IsMember({0, 32, 64}));
  app.add_option("--object-extent", extent_min, "object: smallest largest-extent of the scanned model (m; default 0.08)")
      ->check(CLI::PositiveNumber);
  app.add_option("--object-extent-max", extent_max, "object: largest largest-extent (m; default 0.4)")
      ->check(CLI::PositiveNumber);
  app.add_option("--threads", threads, "OpenMP threads (default: OpenMP's choice; output does not depend on it)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--attribution", attribution, "write a Markdown list of every furniture model used");
  app.add_option("--measure", measure_dir, "only print realism statistics of the pairs under this folder");
  app.add_option("--write-furniture", subset_dir,
                 "only write a trimmed copy of the --furniture library into this folder: --kind's classes, chosen "
                 "by --seed within --furniture-mib (to carry the generator to another machine)");
  app.add_option("--furniture-mib", subset_mib, "size limit of --write-furniture's archives (MiB; default 12)")
      ->check(CLI::PositiveNumber);
  app.add_flag("--furniture-simplified", subset_simplified,
               "--write-furniture stores each model as the mesh the generator makes of it (1 cm grid indoors): "
               "many more models fit the budget, and the same meshes load");
  app.add_flag("--quiet", quiet, "no per-pair progress lines");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : 2;
  }
#ifdef _OPENMP
  if (threads > 0) omp_set_num_threads(threads);
#endif
  if (!measure_dir.empty()) return measure(measure_dir, voxel > 0 ? voxel : 0.025);
  if (!subset_dir.empty()) return write_furniture(furniture, subset_dir, kind, subset_mib, seed, subset_simplified);
  if (pairs < 1 || out.empty()) {
    std::cerr << "igasa_synth: --pairs N (>= 1) and --out DIR are required\n" << app.help();
    return 2;
  }
  GeneratorConfig cfg;
  cfg.kind = kind == "outdoor" ? Kind::Outdoor : kind == "object" ? Kind::Object : Kind::Indoor;
  cfg.object_extent_min = extent_min;
  cfg.object_extent_max = extent_max;
  cfg.seed = seed;
  cfg.overlap_min = omin;
  cfg.overlap_max = omax;
  if (rotation.empty()) rotation = cfg.kind == Kind::Outdoor ? "upright" : "any";
  cfg.rotation = rotation == "none" ? RotationMode::None : rotation == "upright" ? RotationMode::Upright : RotationMode::Any;
  cfg.voxel = voxel;
  cfg.fragment_voxel = fragment_voxel;
  cfg.beams = beams;
  if (frames > 0) cfg.frames = frames;
  cfg.sweep_scale = sweep_scale;
  cfg.indoor.density = density;
  cfg.indoor.wall_detail = wall_detail;
  if (width > 0) cfg.camera = DepthCameraParams::kinect(width, width * 3 / 4);
  cfg.aim_chance = aim;
  cfg.aim_distance = aim_distance;
  if (aim_distance > 0 && aim_distance <= 0.8) {
    std::cerr << "igasa_synth: --aim-distance " << aim_distance << " must be 0 (off) or above the 0.8 m it starts at\n";
    return 2;
  }
  if (cfg.kind != Kind::Indoor && (aim >= 0 || aim_distance > 0 || max_range > 0)) {
    std::cerr << "igasa_synth: --aim, --aim-distance and --max-range shape indoor sweeps only\n";
    return 2;
  }
  if (cfg.kind == Kind::Outdoor && (smooth > 0 || post_noise >= 0)) {
    std::cerr << "igasa_synth: --smooth and --post-noise shape fused depth fragments (indoor, object), not LiDAR scans\n";
    return 2;
  }
  if (max_range > 0) cfg.camera.max_range = max_range;
  cfg.fusion_smoothing = smooth;
  if (post_noise >= 0) cfg.post_fusion_noise = post_noise;
  if (extent_min > extent_max) {
    std::cerr << "igasa_synth: --object-extent (" << extent_min << ") exceeds --object-extent-max (" << extent_max << ")\n";
    return 2;
  }
  {
    const GeneratorConfig r = resolved(cfg);
    if (r.overlap_min > r.overlap_max) {
      std::cerr << "igasa_synth: --overlap-min (" << r.overlap_min << ") exceeds --overlap-max (" << r.overlap_max << ")\n";
      return 2;
    }
  }
  std::shared_ptr<const FurnitureLibrary> lib;
  if (furniture != "none") {
    const std::string dir = furniture == "auto" ? FurnitureLibrary::default_dir() : furniture;
    std::string err;
    lib = FurnitureLibrary::load(dir, &err);
    if (!lib) {
      if (furniture != "auto") {
        std::cerr << "igasa_synth: --furniture " << furniture << ": " << err << "\n";
        return 2;
      }
      if (!quiet) std::cerr << "igasa_synth: no furniture (" << err << "); using primitive scenes\n";
    } else if (!quiet) {
      std::size_t usable = 0;
      for (const auto& it : lib->items()) usable += it.cls != FurnitureClass::Excluded;
      std::cerr << "igasa_synth: " << lib->catalogues().size() << " furniture catalogues, " << usable
                << " usable models\n";
    }
  }
  const Generator gen(cfg, lib);
  std::set<int> used;
  double total_s = 0.0;
  int out_of_range = 0;
  for (int i = first; i < first + pairs; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const Pair p = gen.generate(i);
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    total_s += dt;
    if (p.src.empty() || p.tgt.empty()) {
      std::cerr << "igasa_synth: pair " << p.id << " could not be generated\n";
      return 1;
    }
    std::string err;
    if (!write_pair(out, p, &err)) {
      std::cerr << "igasa_synth: " << err << "\n";
      return 1;
    }
    used.insert(p.furniture.begin(), p.furniture.end());
    if (!p.in_range) ++out_of_range;
    if (!quiet)
      std::fprintf(stderr, "pair %s  overlap %.3f%s  src %zu  tgt %zu  models %zu  %.2f s\n", p.id.c_str(),
                   p.overlap.src2, p.in_range ? "" : " (outside range: best kept)", p.src.size(), p.tgt.size(),
                   p.furniture.size(), dt);
  }
  if (!attribution.empty()) {
    std::ofstream f(attribution, std::ios::trunc);
    f << (lib ? attribution_markdown(*lib, std::vector<int>(used.begin(), used.end()))
              : std::string("# Furniture models used in the synthetic pairs\n\nNone (primitive scenes only).\n"));
    if (!f) {
      std::cerr << "igasa_synth: cannot write " << attribution << "\n";
      return 1;
    }
  }
  if (!quiet)
    std::fprintf(stderr, "igasa_synth: %d %s pairs in %s, %.2f s per pair%s\n", pairs, kind.c_str(), out.c_str(),
                 total_s / pairs, out_of_range ? " (some outside the overlap range)" : "");
  return 0;
}
