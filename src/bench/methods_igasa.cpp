// igasa as a benchmark method: the public PCL class, exactly as a user calls it.

#include <chrono>
#include <memory>

#include "igasa/bench/methods.hpp"
#include "igasa/pcl/igasa_registration.h"
#include "igasa/pipeline/learned_source.hpp"

namespace igasa::bench {

namespace {

RegistrationConfig make_config(const std::string& features, const MethodParams& p) {
  RegistrationConfig cfg = p.igasa;
  cfg.features = parse_feature_mode(features);
  cfg.voxel_size = p.voxel_m;
  cfg.num_threads = p.threads;
  cfg.seed = p.seed;
  cfg.units = "m";
  // Object pairs arrive with the shipped object preset (runner). Other pairs that are not rooms but whose voxel
  // picks the room-scale model run it at the pair's voxel, as allow_geometry_override does in the presets.
  if (cfg.features != FeatureMode::Fpfh && cfg.weights.empty() && p.kind != "indoor" &&
      default_weights_path(cfg.voxel_size) == default_weights_path())
    cfg.allow_geometry_override = true;
  return cfg;
}

std::unique_ptr<Registration<pcl::PointXYZ>> make_registration(const RegistrationConfig& cfg) {
  try {
    return std::make_unique<Registration<pcl::PointXYZ>>(cfg);
  } catch (const WeightsError& e) {
    throw MethodUnavailable(e.what());
  }
}

}  // namespace

void probe_igasa(const std::string& features, const MethodParams& p) { (void)make_registration(make_config(features, p)); }

MethodOutput run_igasa(const std::string& features, const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& src,
                       const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& tgt, const MethodParams& p) {
  using Clock = std::chrono::steady_clock;
  MethodOutput out;
  const auto t_setup = Clock::now();
  auto reg = make_registration(make_config(features, p));
  const auto t0 = Clock::now();
  out.setup_s = std::chrono::duration<double>(t0 - t_setup).count();
  reg->setInputSource(src);
  reg->setInputTarget(tgt);
  pcl::PointCloud<pcl::PointXYZ> aligned;
  try {
    reg->align(aligned);
  } catch (const WeightsError& e) {
    throw MethodUnavailable(e.what());
  }
  out.time_s = std::chrono::duration<double>(Clock::now() - t0).count();
  const RegistrationResult& r = reg->getRegistrationResult();
  out.T = r.T_target_source;
  out.valid = r.valid;
  out.reason = to_string(r.reason);
  out.message = r.message;
  out.candidates = r.candidates;  // source frame under the (identity) guess, m
  out.stages = r.timings.stages;
  out.src_points = r.num_source_points;
  out.tgt_points = r.num_target_points;
  return out;
}

}  // namespace igasa::bench
