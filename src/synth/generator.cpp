#include "igasa/synth/generator.hpp"

#include <Eigen/Eigenvalues>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "igasa/pipeline/preprocess.hpp"
#include "igasa/pipeline/search.hpp"
#include "igasa/synth/rng.hpp"
#include "igasa/version.hpp"
#include "voxel.hpp"

namespace igasa::synth {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

Eigen::Matrix3d ypr(double yaw, double pitch, double roll) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

Eigen::Isometry3d body_pose(const Eigen::Vector3d& p, double yaw, double pitch, double roll) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = ypr(yaw, pitch, roll);
  T.translation() = p;
  return T;
}

Eigen::Isometry3d optical(const Eigen::Isometry3d& body) {
  Eigen::Isometry3d T = body;
  T.linear() = body.linear() * body_from_optical();
  return T;
}

/// Small random rigid error: translation of length in [t0, t1] (m), rotation of angle in [r0, r1] (rad).
Eigen::Isometry3d jitter(Rng& rng, double t0, double t1, double r0, double r1) {
  Eigen::Isometry3d J = Eigen::Isometry3d::Identity();
  J.linear() = Eigen::AngleAxisd(rng.uniform(r0, r1), rng.unit_vector()).toRotationMatrix();
  J.translation() = rng.uniform(t0, t1) * rng.unit_vector();
  return J;
}

double rot_deg(const Eigen::Matrix3d& R) {
  return std::acos(std::clamp((R.trace() - 1.0) / 2.0, -1.0, 1.0)) / kDeg;
}

Cloud transform(const Cloud& c, const Eigen::Isometry3d& T) {
  Cloud out;
  out.reserve(c.size());
  for (const auto& p : c) out.push_back((T * p.cast<double>()).cast<float>());
  return out;
}

/// A sensor sweep: true poses (rendering), estimated poses (fusion), and the fragment frame.
struct Sweep {
  std::vector<Eigen::Isometry3d> truth;  // body poses in the world
  std::vector<Eigen::Isometry3d> est;    // what the "reconstruction" believes
  Eigen::Isometry3d frame = Eigen::Isometry3d::Identity();  // gravity-aligned, at the first pose
  double yaw = 0.0;
  double path_m = 0.0;
  double sweep_deg = 0.0;
};

bool position_ok(const Scene& s, const Eigen::Vector3d& p) {
  const Eigen::AlignedBox3f& in = s.interior;
  const float m = 0.35f;
  const Eigen::Vector3f q = p.cast<float>();
  if (q.x() < in.min().x() + m || q.y() < in.min().y() + m || q.x() > in.max().x() - m || q.y() > in.max().y() - m)
    return false;
  if (q.z() < 0.3f || q.z() > in.max().z() - 0.2f) return false;
  for (const auto& b : s.obstacles) {
    Eigen::AlignedBox3f e = b;
    e.min() -= Eigen::Vector3f::Constant(0.25f);
    e.max() += Eigen::Vector3f::Constant(0.25f);
    if (e.contains(q)) return false;
  }
  return true;
}

/// A handheld indoor sweep: translate 0.2-0.8 m while turning 10-45 deg (both times cfg.sweep_scale), looking
/// 5-35 deg down.
bool sample_sweep(const Scene& s, Rng& rng, const GeneratorConfig& cfg, const Sweep* near, Sweep& out) {
  const int K = std::max(1, cfg.frames);
  for (int attempt = 0; attempt < 200; ++attempt) {
    Eigen::Vector3d p0;
    double yaw0;
    if (near && rng.chance(0.75)) {
      const double a = rng.uniform(-kPi, kPi), d = rng.uniform(0.15, 2.5);
      p0 = near->truth[0].translation() + Eigen::Vector3d(d * std::cos(a), d * std::sin(a), rng.uniform(-0.3, 0.3));
      yaw0 = near->yaw + rng.uniform(-2.2, 2.2);
    } else {
      const Eigen::AlignedBox3f& in = s.interior;
      p0 = Eigen::Vector3d(rng.uniform(in.min().x(), in.max().x()), rng.uniform(in.min().y(), in.max().y()),
                           rng.uniform(1.1, 1.8));
      yaw0 = rng.uniform(-kPi, kPi);
    }
    double pitch0 = rng.uniform(5.0, 35.0) * kDeg;
    const double roll0 = rng.normal(0.0, 2.0) * kDeg;
    const double aim = cfg.aim_chance >= 0.0 ? cfg.aim_chance : near ? 0.4 : 0.7;
    if (!s.obstacles.empty() && rng.chance(aim)) {
      // People scan things: aim at a piece of furniture (its box centre) rather than at a random wall.
      const Eigen::Vector3d c = s.obstacles[static_cast<std::size_t>(
                                                rng.uniform_int(0, static_cast<int>(s.obstacles.size()) - 1))]
                                    .center()
                                    .cast<double>();
      if (!near && cfg.aim_distance > 0.8) {
        // A close-up scan: stand 0.8 m to aim_distance from the piece (3DMatch's fragments are mostly of things
        // seen from 1-2 m, with less of their points on the room's largest plane than a view across the room).
        const double a = rng.uniform(-kPi, kPi), d = rng.uniform(0.8, cfg.aim_distance);
        p0 = Eigen::Vector3d(c.x() + d * std::cos(a), c.y() + d * std::sin(a), rng.uniform(1.1, 1.8));
      }
      const Eigen::Vector3d d = c - p0;
      const double hd = std::hypot(d.x(), d.y());
      if (hd > 0.3) {
        yaw0 = std::atan2(d.y(), d.x()) + rng.uniform(-15.0, 15.0) * kDeg;
        pitch0 = std::clamp(std::atan2(-d.z(), hd), 5.0 * kDeg, 55.0 * kDeg);
      }
    }
    const double ma = rng.uniform(-kPi, kPi), md = cfg.sweep_scale * rng.uniform(0.2, 0.8);
    const Eigen::Vector3d dp(md * std::cos(ma), md * std::sin(ma), rng.uniform(-0.15, 0.15));
    const double dyaw = (rng.chance(0.5) ? 1.0 : -1.0) * cfg.sweep_scale * rng.uniform(10.0, 45.0) * kDeg;
    const double dpitch = rng.uniform(-10.0, 10.0) * kDeg;
    if (!position_ok(s, p0) || !position_ok(s, p0 + dp)) continue;
    // Not staring at a wall from up close: the first view's centre must see something beyond 0.6 m.
    const Eigen::Isometry3d T0 = body_pose(p0, yaw0, pitch0, roll0);
    Ray ray;
    ray.origin = p0.cast<float>();
    ray.dir = (T0.linear() * Eigen::Vector3d::UnitX()).cast<float>();
    Hit h;
    if (s.world.intersect(ray, h) && h.t < 0.6f) continue;
    out = Sweep();
    out.yaw = yaw0;
    out.path_m = dp.norm();
    out.sweep_deg = std::fabs(dyaw) / kDeg;
    // Reconstruction error: a drift that grows to its full size (0.5-1 cm, 0.2-0.5 deg) over the sweep, plus a
    // small independent per-frame part. Frame 0 defines the fragment frame exactly.
    const Eigen::Isometry3d drift = jitter(rng, cfg.pose_jitter_min, cfg.pose_jitter_max, cfg.pose_jitter_rot_min * kDeg,
                                           cfg.pose_jitter_rot_max * kDeg);
    const Eigen::AngleAxisd drift_rot(drift.linear());
    for (int k = 0; k < K; ++k) {
      const double f = K > 1 ? static_cast<double>(k) / (K - 1) : 0.0;
      const Eigen::Vector3d wob(rng.normal(0.0, 0.01), rng.normal(0.0, 0.01), rng.normal(0.0, 0.01));
      const Eigen::Isometry3d T =
          body_pose(p0 + f * dp + (k > 0 ? wob : Eigen::Vector3d::Zero()), yaw0 + f * dyaw, pitch0 + f * dpitch,
                    roll0 + (k > 0 ? rng.normal(0.0, 0.5) * kDeg : 0.0));
      out.truth.push_back(T);
      Eigen::Isometry3d E = Eigen::Isometry3d::Identity();
      if (k > 0) {
        E.linear() = Eigen::AngleAxisd(f * drift_rot.angle(), drift_rot.axis()).toRotationMatrix();
        E.translation() = f * drift.translation();
        E = E * jitter(rng, 0.0, 0.2 * cfg.pose_jitter_min, 0.0, 0.2 * cfg.pose_jitter_rot_min * kDeg);
      }
      out.est.push_back(T * E);
    }
    out.frame = body_pose(p0, yaw0, 0.0, 0.0);
    return true;
  }
  return false;
}

/// Views of one object: `frames` camera poses on an arc around it (a turntable or a hand-held scanner moving round),
/// all looking at its centre. Distances put the object's bounding sphere inside the vertical field of view.
Sweep object_sweep(Rng& rng, const Eigen::Vector3d& centre, double radius, const DepthCameraParams& cam, double azimuth,
                   double elevation, double arc, int frames) {
  Sweep out;
  const double half_fov = std::atan2(cam.cy + 0.5, cam.fy);
  const double dist = radius / std::sin(half_fov) * rng.uniform(1.05, 1.5);
  for (int k = 0; k < frames; ++k) {
    const double f = frames > 1 ? static_cast<double>(k) / (frames - 1) : 0.0;
    const double az = azimuth + f * arc, el = elevation + rng.normal(0.0, 2.0) * kDeg;
    const Eigen::Vector3d p = centre + dist * Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
    const Eigen::Vector3d d = centre + radius * 0.1 * rng.unit_vector() - p;
    const Eigen::Isometry3d T = body_pose(p, std::atan2(d.y(), d.x()), std::atan2(-d.z(), std::hypot(d.x(), d.y())),
                                          rng.normal(0.0, 1.0) * kDeg);
    out.truth.push_back(T);
    // A scanner registers its own views far better than a hand-held RGB-D sweep: a small per-view error only.
    out.est.push_back(k == 0 ? T : T * jitter(rng, 0.0, 0.002 * radius, 0.0, 0.1 * kDeg));
  }
  // The fragment frame sits at the object (a turntable scanner's frame), gravity-aligned, x towards the object as
  // seen from the first view: an error in rotation then shows in RTE at the object, not amplified by the
  // scanning distance.
  out.frame = body_pose(centre, std::atan2(centre.y() - out.truth[0].translation().y(),
                                           centre.x() - out.truth[0].translation().x()),
                        0.0, 0.0);
  out.yaw = azimuth;
  out.sweep_deg = std::fabs(arc) / kDeg;
  return out;
}

/// Low-resolution exact depth of a few frames of a sweep, for overlap prediction.
struct Preview {
  DepthCameraParams cam;
  std::vector<std::vector<float>> depth;
  std::vector<Eigen::Isometry3d> T_world_cam;
};

Preview make_preview(const World& w, const GeneratorConfig& cfg, const Sweep& s) {
  Preview p;
  p.cam = DepthCameraParams::kinect(64, 48);
  p.cam.min_range = cfg.camera.min_range;
  p.cam.max_range = cfg.camera.max_range;
  const int K = static_cast<int>(s.truth.size());
  const int n = std::min(K, 4);
  for (int i = 0; i < n; ++i) {
    const int k = n > 1 ? i * (K - 1) / (n - 1) : 0;
    const Eigen::Isometry3d T = optical(s.truth[static_cast<std::size_t>(k)]);
    p.depth.push_back(render_depth(w, p.cam, T, 0, false));
    p.T_world_cam.push_back(T);
  }
  return p;
}

/// Fraction of @p pts (world) that some preview frame sees (in view, in range, not occluded).
double visible_fraction(const Cloud& pts, const Preview& p) {
  if (pts.empty()) return 0.0;
  std::size_t seen = 0;
  std::vector<Eigen::Isometry3d> inv;
  for (const auto& T : p.T_world_cam) inv.push_back(T.inverse());
  for (const auto& q : pts) {
    for (std::size_t f = 0; f < inv.size(); ++f) {
      const Eigen::Vector3d c = inv[f] * q.cast<double>();
      if (c.z() < p.cam.min_range || c.z() > p.cam.max_range) continue;
      const int u = static_cast<int>(std::floor(p.cam.fx * c.x() / c.z() + p.cam.cx + 0.5));
      const int v = static_cast<int>(std::floor(p.cam.fy * c.y() / c.z() + p.cam.cy + 0.5));
      if (u < 0 || v < 0 || u >= p.cam.width || v >= p.cam.height) continue;
      bool ok = false;
      for (int dv = -1; dv <= 1 && !ok; ++dv)
        for (int du = -1; du <= 1 && !ok; ++du) {
          const int uu = u + du, vv = v + dv;
          if (uu < 0 || vv < 0 || uu >= p.cam.width || vv >= p.cam.height) continue;
          const float d = p.depth[f][static_cast<std::size_t>(vv) * static_cast<std::size_t>(p.cam.width) + static_cast<std::size_t>(uu)];
          if (d > 0.f && std::fabs(d - c.z()) < 0.04 + 0.02 * c.z()) ok = true;
        }
      if (ok) {
        ++seen;
        break;
      }
    }
  }
  return static_cast<double>(seen) / static_cast<double>(pts.size());
}

Cloud preview_points(const Preview& p, double voxel) {
  Cloud all;
  for (std::size_t f = 0; f < p.depth.size(); ++f) {
    Cloud c = backproject(p.depth[f], p.cam, p.T_world_cam[f]);
    all.insert(all.end(), c.begin(), c.end());
  }
  return detail::voxel_centroids(all, voxel);  // area-weighted like the voxel overlap measure
}

/// Each point of @p in moved onto the least-squares plane of its neighbours within @p radius (m; itself included;
/// fewer than 5 neighbours: left where it is). A TSDF fusion averages the frames' depths along the surface normal
/// into one smooth surface; a centroid grid keeps their spread (noise and drift between frames) as thickness.
/// Deterministic: the kd-tree lists neighbours by distance, then index.
Cloud plane_smooth(const Cloud& in, double radius) {
  if (in.empty() || !(radius > 0.0)) return in;
  const KdTree tree(in);
  Cloud out(in.size());
#pragma omp parallel for schedule(static)
  for (std::int64_t ii = 0; ii < static_cast<std::int64_t>(in.size()); ++ii) {
    const std::size_t i = static_cast<std::size_t>(ii);
    const Eigen::Vector3f& p = in[i];
    std::vector<int> idx;
    std::vector<float> d2;
    tree.radius(p, static_cast<float>(radius), 0, idx, d2);
    if (idx.size() < 5) {
      out[i] = p;
      continue;
    }
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d sq = Eigen::Matrix3d::Zero();
    for (int j : idx) {
      const Eigen::Vector3d d = (in[static_cast<std::size_t>(j)] - p).cast<double>();
      sum += d;  // relative to p: keeps the covariance well conditioned far from the origin
      sq += d * d.transpose();
    }
    const double n = static_cast<double>(idx.size());
    const Eigen::Vector3d mean = sum / n;
    const Eigen::Matrix3d cov = sq / n - mean * mean.transpose();
    const Eigen::Vector3d nrm = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvectors().col(0);
    // p sits at the origin of the relative frame: move it along the normal onto the plane through the mean.
    out[i] = (p.cast<double>() + nrm * nrm.dot(mean)).cast<float>();
  }
  return out;
}

Cloud render_fragment(const Scene& scene, const GeneratorConfig& cfg, const Sweep& s, std::uint64_t key) {
  const DistortionField dist =
      DistortionField::random(hash_key(key, 1), cfg.camera.distortion_min, cfg.camera.distortion_max);
  const Eigen::Isometry3d frame_inv = s.frame.inverse();
  Cloud all;
  for (std::size_t k = 0; k < s.truth.size(); ++k) {
    const std::vector<float> depth =
        render_depth(scene.world, cfg.camera, optical(s.truth[k]), hash_key(key, 100 + k), true, &dist, scene.surface_key);
    const Cloud pts = backproject(depth, cfg.camera, frame_inv * optical(s.est[k]));
    all.insert(all.end(), pts.begin(), pts.end());
  }
  Cloud out = cfg.fragment_voxel > 0.0 ? detail::voxel_centroids(all, cfg.fragment_voxel) : all;
  if (cfg.fusion_smoothing > 0.0) out = plane_smooth(out, cfg.fusion_smoothing);
  if (cfg.post_fusion_noise > 0.0) {
    // Fusion averages per-frame noise away; real fragments keep a few mm, so add it back after fusion.
    for (std::size_t i = 0; i < out.size(); ++i)
      for (int d = 0; d < 3; ++d)
        out[i][d] += static_cast<float>(cfg.post_fusion_noise * hash_normal(hash_key(key, 7, i, static_cast<std::uint64_t>(d))));
  }
  return out;
}

Eigen::Isometry3d repose(Rng& rng, const GeneratorConfig& cfg) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (cfg.rotation == RotationMode::None) return T;
  const double t = cfg.repose_translation;
  if (cfg.rotation == RotationMode::Any) {
    T.linear() = rng.rotation().toRotationMatrix();
    T.translation() = Eigen::Vector3d(rng.uniform(-t, t), rng.uniform(-t, t), rng.uniform(-t, t));
  } else {
    const double tilt = cfg.kind == Kind::Outdoor ? 5.0 * kDeg : 0.0;
    T.linear() = ypr(rng.uniform(-kPi, kPi), rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt));
    const double tz = cfg.kind == Kind::Outdoor ? t / 6.0 : t;
    T.translation() = Eigen::Vector3d(rng.uniform(-t, t), rng.uniform(-t, t), rng.uniform(-tz, tz));
  }
  return T;
}

nlohmann::ordered_json matrix_json(const Eigen::Matrix4d& M) {
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  for (int r = 0; r < 4; ++r) {
    nlohmann::ordered_json row = nlohmann::ordered_json::array();
    for (int c = 0; c < 4; ++c) row.push_back(M(r, c));
    rows.push_back(row);
  }
  return rows;
}

nlohmann::ordered_json scene_json(const Scene& s) {
  nlohmann::ordered_json j;
  j["type"] = s.type;
  j["mode"] = s.mode;
  j["size_m"] = {s.size.x(), s.size.y(), s.size.z()};
  if (s.kind == "object") {
    j["object_class"] = s.type;
    j["extent_m"] = s.size.maxCoeff();
  } else if (s.kind == "indoor") {
    j["ceiling"] = s.ceiling;
    j["doors"] = s.doors;
    j["windows"] = s.windows;
    j["furniture_items"] = s.furniture;
    j["clutter_items"] = s.clutter;
    if (s.details > 0) j["wall_details"] = s.details;
  } else {
    j["buildings"] = s.buildings;
    j["trees"] = s.trees;
    j["cars"] = s.cars;
    j["poles"] = s.poles;
  }
  j["primitive_items"] = s.primitives;
  j["mesh_models"] = s.models.size();
  j["instances"] = s.world.instance_count();
  j["triangles"] = s.world.triangle_count();
  return j;
}

void attribution_json(nlohmann::ordered_json& meta, const FurnitureLibrary* lib, const std::vector<int>& items) {
  if (!lib || items.empty()) return;
  nlohmann::ordered_json list = nlohmann::ordered_json::array();
  std::set<std::size_t> cats;
  for (int i : items) {
    const FurnitureItem& it = lib->items()[static_cast<std::size_t>(i)];
    nlohmann::ordered_json e;
    e["id"] = it.id;
    e["name"] = it.name;
    e["creator"] = it.creator;
    e["licence"] = it.licence;
    e["catalogue"] = it.catalogue;
    list.push_back(e);
    cats.insert(it.archive);
  }
  meta["attribution"] = list;
  nlohmann::ordered_json lic = nlohmann::ordered_json::array();
  for (std::size_t c : cats) {
    const CatalogueInfo& ci = lib->catalogues()[c];
    nlohmann::ordered_json e;
    e["catalogue"] = std::filesystem::path(ci.file).filename().string();
    e["licence"] = ci.licence;
    e["notice"] = ci.licence_text;
    lic.push_back(e);
  }
  meta["catalogue_licences"] = lic;
}

std::string pair_id(int index) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%06d", index);
  return buf;
}

/// Shared tail of both kinds: re-pose src, fill gt and meta.
void finish(Pair& pair, const GeneratorConfig& cfg, Rng& rng, const Eigen::Isometry3d& T_tgt_src_true,
            nlohmann::ordered_json& meta) {
  const Eigen::Isometry3d A = repose(rng, cfg);
  pair.src = transform(pair.src, A);
  const Eigen::Isometry3d gt = T_tgt_src_true * A.inverse();
  pair.T_tgt_src = gt.matrix();
  meta["gt_rot_deg"] = rot_deg(gt.linear());
  meta["gt_trans_m"] = gt.translation().norm();
  meta["rotation_mode"] = to_string(cfg.rotation);
  meta["repose_applied_to_src"] = matrix_json(A.matrix());
  meta["relative_pose_before_repose"] = {{"rot_deg", rot_deg(T_tgt_src_true.linear())},
                                         {"trans_m", T_tgt_src_true.translation().norm()}};
  pair.meta_json = meta.dump(1);
  pair.meta_json.push_back('\n');
}

nlohmann::ordered_json meta_head(const Pair& pair, const GeneratorConfig& cfg, double target, int attempts) {
  nlohmann::ordered_json m;
  m["set"] = "igasa_synth";
  m["generator"] = std::string("igasa_synth ") + IGASA_VERSION_STRING;
  m["kind"] = to_string(cfg.kind);
  m["pair"] = pair.id;
  m["pair_index"] = pair.index;
  m["seed"] = cfg.seed;
  m["gt_quality"] = "exact";
  m["voxel"] = cfg.voxel;
  m["fragment_voxel"] = cfg.fragment_voxel;
  m["n_src"] = pair.src.size();
  m["n_tgt"] = pair.tgt.size();
  m["overlap"] = {{"src@2v", pair.overlap.src2}, {"tgt@2v", pair.overlap.tgt2}, {"src@3v", pair.overlap.src3},
                  {"tgt@3v", pair.overlap.tgt3}};
  m["overlap_target"] = target;
  m["overlap_range"] = {cfg.overlap_min, cfg.overlap_max};
  m["overlap_in_range"] = pair.in_range;
  m["attempts"] = attempts;
  return m;
}

}  // namespace

const char* to_string(Kind k) {
  switch (k) {
    case Kind::Indoor: return "indoor";
    case Kind::Outdoor: return "outdoor";
    case Kind::Object: return "object";
  }
  return "indoor";
}

const char* to_string(RotationMode r) {
  switch (r) {
    case RotationMode::Any: return "any";
    case RotationMode::Upright: return "upright";
    case RotationMode::None: return "none";
  }
  return "any";
}

GeneratorConfig resolved(const GeneratorConfig& in) {
  GeneratorConfig c = in;
  const bool indoor = c.kind == Kind::Indoor, object = c.kind == Kind::Object;
  if (c.overlap_min < 0.0) c.overlap_min = indoor ? 0.1 : 0.3;
  if (c.overlap_max < 0.0) c.overlap_max = indoor ? 0.7 : object ? 0.95 : 1.0;
  if (!(c.voxel > 0.0)) c.voxel = indoor ? 0.025 : object ? 0.005 : 0.3;
  if (c.fragment_voxel < 0.0) c.fragment_voxel = indoor ? 0.015 : object ? 0.002 : 0.0;
  if (c.repose_translation < 0.0) c.repose_translation = indoor ? 1.0 : object ? 0.3 : 3.0;
  if (!(c.object_extent_min > 0.0)) c.object_extent_min = 0.08;
  if (!(c.object_extent_max >= c.object_extent_min)) c.object_extent_max = std::max(0.4, c.object_extent_min);
  c.frames = std::max(1, c.frames);
  if (!(c.sweep_scale > 0.0)) c.sweep_scale = 1.0;
  c.max_attempts = std::max(1, c.max_attempts);
  return c;
}

OverlapStats measure_overlap(const Cloud& src_in_tgt, const Cloud& tgt, double voxel) {
  OverlapStats o;
  const Cloud a = detail::voxel_centroids(src_in_tgt, voxel), b = detail::voxel_centroids(tgt, voxel);
  if (a.empty() || b.empty()) return o;
  auto frac = [&](const Cloud& q, const Cloud& s, double& f2, double& f3) {
    const KdTree tree(s);
    const float r2 = static_cast<float>(4.0 * voxel * voxel), r3 = static_cast<float>(9.0 * voxel * voxel);
    long n2 = 0, n3 = 0;
    // Integer counts: the reduction gives the same total for any thread count.
#pragma omp parallel for schedule(static) reduction(+ : n2, n3)
    for (long i = 0; i < static_cast<long>(q.size()); ++i) {
      float d2 = 0.f;
      tree.nearest(q[static_cast<std::size_t>(i)], &d2);
      if (d2 <= r2) ++n2;
      if (d2 <= r3) ++n3;
    }
    f2 = static_cast<double>(n2) / static_cast<double>(q.size());
    f3 = static_cast<double>(n3) / static_cast<double>(q.size());
  };
  frac(a, b, o.src2, o.src3);
  frac(b, a, o.tgt2, o.tgt3);
  return o;
}

Generator::Generator(const GeneratorConfig& config, std::shared_ptr<const FurnitureLibrary> library)
    : cfg_(resolved(config)), lib_(std::move(library)) {}

Pair Generator::generate(int index) const {
  switch (cfg_.kind) {
    case Kind::Indoor: return indoor(index);
    case Kind::Outdoor: return outdoor(index);
    case Kind::Object: return object(index);
  }
  return indoor(index);
}

Pair Generator::indoor(int index) const {
  const std::uint64_t pair_seed = derive_seed(cfg_.seed, static_cast<std::uint64_t>(index));
  Rng rng(pair_seed);
  const double target = rng.uniform(cfg_.overlap_min, cfg_.overlap_max);
  Rng pose_rng = rng.fork(7);
  struct Best {
    bool have = false;
    double miss = 1e9;
    Cloud src, tgt;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    OverlapStats ov;
    Sweep s, t;
    std::shared_ptr<Scene> scene;
  } best;
  int attempts = 0;
  bool accepted = false;
  for (int scene_try = 0; scene_try < 3 && !accepted; ++scene_try) {
    Rng srng = rng.fork(static_cast<std::uint64_t>(scene_try));
    auto scene = std::make_shared<Scene>(build_indoor_scene(srng, lib_.get(), cfg_.indoor));
    int renders = 0;
    for (int round = 0; round < 4 && renders < cfg_.max_attempts && !accepted; ++round) {
      Sweep ts;
      if (!sample_sweep(*scene, srng, cfg_, nullptr, ts)) break;
      const Preview tp = make_preview(scene->world, cfg_, ts);
      // Candidates for src, ranked by how close their predicted overlap is to the drawn target.
      std::vector<std::pair<double, Sweep>> cands;
      for (int c = 0; c < 14; ++c) {
        Sweep ss;
        if (!sample_sweep(*scene, srng, cfg_, &ts, ss)) continue;
        const Preview sp = make_preview(scene->world, cfg_, ss);
        const double pred = visible_fraction(preview_points(sp, 2.0 * cfg_.voxel), tp);
        cands.emplace_back(std::fabs(pred - target), ss);
      }
      std::stable_sort(cands.begin(), cands.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
      const std::uint64_t rkey = hash_key(pair_seed, static_cast<std::uint64_t>(scene_try), static_cast<std::uint64_t>(round));
      Cloud tgt;
      bool tgt_done = false;
      for (std::size_t c = 0; c < cands.size() && c < 3 && renders < cfg_.max_attempts; ++c) {
        if (!tgt_done) {
          tgt = render_fragment(*scene, cfg_, ts, hash_key(rkey, 1));
          tgt_done = true;
        }
        const Sweep& ss = cands[c].second;
        Cloud src = render_fragment(*scene, cfg_, ss, hash_key(rkey, 2 + c));
        ++renders;
        ++attempts;
        const Eigen::Isometry3d T = ts.frame.inverse() * ss.frame;
        const OverlapStats ov = measure_overlap(transform(src, T), tgt, cfg_.voxel);
        const double miss = ov.src2 < cfg_.overlap_min ? cfg_.overlap_min - ov.src2
                            : ov.src2 > cfg_.overlap_max ? ov.src2 - cfg_.overlap_max
                                                         : 0.0;
        if (!best.have || miss < best.miss) {
          best.have = true;
          best.miss = miss;
          best.src = std::move(src);
          best.tgt = tgt;
          best.T = T;
          best.ov = ov;
          best.s = ss;
          best.t = ts;
          best.scene = scene;
        }
        if (miss == 0.0 && !best.src.empty() && !best.tgt.empty()) {
          accepted = true;
          break;
        }
      }
    }
  }
  Pair pair;
  pair.index = index;
  pair.id = pair_id(index);
  pair.in_range = accepted;
  if (!best.have) return pair;  // no valid camera pose in three rooms: practically impossible, reported as empty
  pair.src = std::move(best.src);
  pair.tgt = std::move(best.tgt);
  pair.overlap = best.ov;
  pair.furniture = best.scene->models;
  nlohmann::ordered_json meta = meta_head(pair, cfg_, target, attempts);
  meta["scene"] = scene_json(*best.scene);
  meta["scene"]["room_type"] = best.scene->type;
  meta["scene"]["furniture_density"] = cfg_.indoor.density;
  if (cfg_.indoor.wall_detail > 0.0) meta["scene"]["wall_detail"] = cfg_.indoor.wall_detail;
  const DepthCameraParams& c = cfg_.camera;
  meta["sensor"] = {{"model", "depth camera (Kinect-like)"},
                    {"width", c.width},
                    {"height", c.height},
                    {"fx", c.fx},
                    {"fy", c.fy},
                    {"cx", c.cx},
                    {"cy", c.cy},
                    {"range_m", {c.min_range, c.max_range}},
                    {"frames_per_fragment", cfg_.frames},
                    {"sweep_scale", cfg_.sweep_scale},
                    {"noise_scale", c.noise_scale},
                    {"disparity_quantization", c.quantize},
                    {"post_fusion_noise_m", cfg_.post_fusion_noise},
                    {"pose_jitter_m", {cfg_.pose_jitter_min, cfg_.pose_jitter_max}},
                    {"pose_jitter_deg", {cfg_.pose_jitter_rot_min, cfg_.pose_jitter_rot_max}},
                    {"distortion_m", {c.distortion_min, c.distortion_max}}};
  if (cfg_.aim_chance >= 0.0) meta["sensor"]["aim_chance"] = cfg_.aim_chance;
  if (cfg_.aim_distance > 0.0) meta["sensor"]["aim_distance_m"] = cfg_.aim_distance;
  if (cfg_.fusion_smoothing > 0.0) meta["sensor"]["fusion_smoothing_m"] = cfg_.fusion_smoothing;
  meta["fragments"] = {{"src", {{"path_m", best.s.path_m}, {"sweep_deg", best.s.sweep_deg}}},
                       {"tgt", {{"path_m", best.t.path_m}, {"sweep_deg", best.t.sweep_deg}}}};
  attribution_json(meta, lib_.get(), pair.furniture);
  finish(pair, cfg_, pose_rng, best.T, meta);
  return pair;
}

Pair Generator::outdoor(int index) const {
  const std::uint64_t pair_seed = derive_seed(cfg_.seed, static_cast<std::uint64_t>(index));
  Rng rng(pair_seed);
  Rng pose_rng = rng.fork(7);
  LidarParams lidar = cfg_.lidar;
  lidar.beams = cfg_.beams > 0 ? cfg_.beams : (rng.chance(0.5) ? 32 : 64);
  Rng srng = rng.fork(1);
  const Scene scene = build_outdoor_scene(srng, lib_.get());
  const double lane = -0.5 * static_cast<double>(scene.interior.max().y());
  auto sensor_pose = [&](double x, double y, double yaw) {
    const double h = rng.uniform(1.7, 2.0);
    const double z = scene.terrain.height(x, y) + h;
    const double e = 0.5;  // vehicle attitude follows the terrain slope under the wheels
    const double gx = (scene.terrain.height(x + e, y) - scene.terrain.height(x - e, y)) / (2 * e);
    const double gy = (scene.terrain.height(x, y + e) - scene.terrain.height(x, y - e)) / (2 * e);
    const double pitch = -std::atan(gx * std::cos(yaw) + gy * std::sin(yaw)) + rng.normal(0.0, 0.3) * kDeg;
    const double roll = std::atan(-gx * std::sin(yaw) + gy * std::cos(yaw)) + rng.normal(0.0, 0.3) * kDeg;
    return body_pose(Eigen::Vector3d(x, y, z), yaw, pitch, roll);
  };
  const double x0 = rng.uniform(-10.0, 10.0);
  const Eigen::Isometry3d Tt = sensor_pose(x0, lane + rng.normal(0.0, 0.2), rng.normal(0.0, 2.0) * kDeg);
  const Cloud tgt_raw = lidar_scan(scene.world, lidar, Tt, hash_key(pair_seed, 1));
  const Cloud tgt = cfg_.fragment_voxel > 0.0 ? detail::voxel_centroids(tgt_raw, cfg_.fragment_voxel) : tgt_raw;
  Pair pair;
  pair.index = index;
  pair.id = pair_id(index);
  pair.in_range = false;
  int attempts = 0;
  double best_miss = 1e9;
  Eigen::Isometry3d best_T = Eigen::Isometry3d::Identity();
  double best_d = 0.0;
  // Spacing 2-10 m first; a miss moves the window (x1.8 further when the overlap is too high, back towards the
  // target when too low), so low-overlap ranges reach KITTI-like spacings of 10-60 m. Pairs in range at the
  // first attempt are unchanged by the steering.
  double d_lo = 2.0, d_hi = 10.0;
  for (int a = 0; a < cfg_.max_attempts; ++a) {
    const double d = (rng.chance(0.5) ? 1.0 : -1.0) * rng.uniform(d_lo, d_hi);
    const Eigen::Isometry3d Ts = sensor_pose(x0 + d, lane + rng.normal(0.0, 0.4), rng.normal(0.0, 3.0) * kDeg);
    Cloud src = lidar_scan(scene.world, lidar, Ts, hash_key(pair_seed, 2 + static_cast<std::uint64_t>(a)));
    if (cfg_.fragment_voxel > 0.0) src = detail::voxel_centroids(src, cfg_.fragment_voxel);
    ++attempts;
    const Eigen::Isometry3d T = Tt.inverse() * Ts;
    const OverlapStats ov = measure_overlap(transform(src, T), tgt, cfg_.voxel);
    const double miss = ov.src2 < cfg_.overlap_min ? cfg_.overlap_min - ov.src2
                        : ov.src2 > cfg_.overlap_max ? ov.src2 - cfg_.overlap_max
                                                     : 0.0;
    if (miss < best_miss) {
      best_miss = miss;
      pair.src = std::move(src);
      pair.overlap = ov;
      best_T = T;
      best_d = std::fabs(d);
    }
    if (miss == 0.0) {
      pair.in_range = true;
      break;
    }
    const double at = std::fabs(d);
    if (ov.src2 > cfg_.overlap_max) {
      d_lo = at;
      d_hi = std::min(0.75 * lidar.max_range, 1.8 * at);
      if (d_hi <= d_lo) d_lo = 0.5 * d_hi;
    } else {
      d_hi = at;
      d_lo = 0.5 * at;
    }
  }
  pair.tgt = tgt;
  pair.furniture = scene.models;
  nlohmann::ordered_json meta = meta_head(pair, cfg_, -1.0, attempts);
  meta.erase("overlap_target");  // outdoor overlap follows from the 2-10 m spacing, it is not steered
  meta["scene"] = scene_json(scene);
  meta["scene"]["road_half_width_m"] = scene.interior.max().y();
  meta["sensor"] = {{"model", "spinning LiDAR"},
                    {"beams", lidar.beams},
                    {"fov_deg", {lidar.fov_down_deg, lidar.fov_up_deg}},
                    {"azimuth_step_deg", lidar.azimuth_step_deg},
                    {"range_m", {lidar.min_range, lidar.max_range}},
                    {"range_sigma_m", lidar.range_sigma},
                    {"scan_distance_m", best_d}};
  attribution_json(meta, lib_.get(), pair.furniture);
  finish(pair, cfg_, pose_rng, best_T, meta);
  return pair;
}

/// How much an object looks like itself turned about the vertical axis through its centre: the largest fraction, over
/// turns of 60, 90, 120 and 180 deg, of its surface samples (exact renders from 8 directions) that land within 4 % of
/// its size of a sample. Near 1 for lamps, bottles, round basins, square tables: a rigid ambiguity no method can
/// resolve, so such models are not used as objects.
double turn_symmetry(const World& w, const Eigen::Vector3d& centre, double radius) {
  DepthCameraParams cam = DepthCameraParams::kinect(80, 60);
  cam.min_range = 0.2 * radius;
  cam.max_range = 8.0 * radius;
  const double dist = radius / std::sin(std::atan2(cam.cy + 0.5, cam.fy)) * 1.1;
  Cloud all;
  for (int v = 0; v < 8; ++v) {
    const double az = v * kPi / 4.0, el = (v % 2 ? 35.0 : 10.0) * kDeg;
    const Eigen::Vector3d p = centre + dist * Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
    const Eigen::Vector3d d = centre - p;
    const Eigen::Isometry3d T = optical(body_pose(p, std::atan2(d.y(), d.x()), std::atan2(-d.z(), std::hypot(d.x(), d.y())), 0.0));
    const Cloud c = backproject(render_depth(w, cam, T, 0, false), cam, T);
    all.insert(all.end(), c.begin(), c.end());
  }
  const double tol = 0.04 * 2.0 * radius;
  const Cloud pts = detail::voxel_centroids(all, 0.5 * tol);
  if (pts.size() < 20) return 1.0;  // nothing to see: as useless as a symmetric one
  const KdTree tree(pts);
  double worst = 0.0;
  for (double deg : {60.0, 90.0, 120.0, 180.0}) {
    const Eigen::Matrix3d R = Eigen::AngleAxisd(deg * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    std::size_t near = 0;
    for (const auto& q : pts) {
      const Eigen::Vector3d r = centre + R * (q.cast<double>() - centre);
      float d2 = 0.f;
      tree.nearest(r.cast<float>(), &d2);
      if (d2 <= tol * tol) ++near;
    }
    worst = std::max(worst, static_cast<double>(near) / static_cast<double>(pts.size()));
  }
  return worst;
}

Pair Generator::object(int index) const {
  const std::uint64_t pair_seed = derive_seed(cfg_.seed, static_cast<std::uint64_t>(index));
  Rng rng(pair_seed);
  Rng pose_rng = rng.fork(7);
  Pair pair;
  pair.index = index;
  pair.id = pair_id(index);
  // Everything one object gives; a model that shows (almost) nothing to the scanner (glass, a wire) is replaced.
  struct Take {
    std::shared_ptr<Scene> scene;
    GeneratorConfig cam_cfg;
    Cloud src, tgt;
    OverlapStats ov;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    Sweep s, t;
    double miss = 1e9, sep = 0.0, el_s = 0.0, el_t = 0.0, symmetry = 0.0;
    int frames_s = 1, frames_t = 1, attempts = 0;
    bool in_range = false;
  } take;
  constexpr std::size_t kMinPoints = 200;
  constexpr double kMaxSymmetry = 0.6;
  constexpr int kSceneTries = 16;  // about half the catalogue models look alike turned by 180 deg
  // A pair that has nothing usable yet gets up to 4 x kSceneTries models (a run of small or glassy ones must not end
  // a pool), still skipping turn-symmetric ones but the last; a pair the first kSceneTries settle with a model that is
  // not turn-symmetric is unchanged.
  for (int scene_try = 0; scene_try < kSceneTries || (take.src.empty() && scene_try < 4 * kSceneTries); ++scene_try) {
    const int tries = take.src.empty() ? 4 * kSceneTries : kSceneTries;
    Take k;
    Rng srng = rng.fork(1 + 10 * static_cast<std::uint64_t>(scene_try));
    k.scene = std::make_shared<Scene>(build_object_scene(srng, lib_.get(), cfg_.object_extent_min, cfg_.object_extent_max));
    const Eigen::AlignedBox3f box = k.scene->world.bounds();
    const Eigen::Vector3d centre = box.center().cast<double>();
    const double radius = std::max(1e-3, 0.5 * static_cast<double>(box.sizes().norm()));
    k.symmetry = turn_symmetry(k.scene->world, centre, radius);
    if (k.symmetry > kMaxSymmetry && scene_try + 1 < tries) continue;
    // The room camera, brought to object scale: a close-range scanner (near limit under the object's size, noise
    // and surface relief a fraction of it) with the same field of view, dropouts and holes.
    k.cam_cfg = cfg_;
    DepthCameraParams& cam = k.cam_cfg.camera;
    cam.min_range = 0.2 * radius;
    cam.max_range = 8.0 * radius;
    cam.noise_scale *= 0.5;
    cam.surface_bump = 0.004 * radius;
    cam.distortion_min *= 0.2;
    cam.distortion_max *= 0.2;
    k.cam_cfg.post_fusion_noise = cfg_.post_fusion_noise * radius;
    k.cam_cfg.fusion_smoothing = cfg_.fusion_smoothing * radius;  // as the noise: a fraction of the object's size
    k.frames_t = srng.uniform_int(1, 4);
    k.frames_s = srng.uniform_int(1, 4);
    const double arc_t = (k.frames_t - 1) * srng.uniform(10.0, 30.0) * kDeg;
    const double arc_s = (k.frames_s - 1) * srng.uniform(10.0, 30.0) * kDeg;
    k.el_t = srng.uniform(-10.0, 60.0) * kDeg;
    const double az_t = srng.uniform(-kPi, kPi);
    k.t = object_sweep(srng, centre, radius, cam, az_t, k.el_t, arc_t, k.frames_t);
    k.tgt = render_fragment(*k.scene, k.cam_cfg, k.t, hash_key(pair_seed, 1, static_cast<std::uint64_t>(scene_try)));
    // Azimuth separation steered like the outdoor spacing: wider when the overlap is too high, narrower when too low.
    double lo = 0.0, hi = kPi;
    double sep = srng.uniform(15.0, 90.0) * kDeg;
    k.el_s = std::clamp(k.el_t + srng.normal(0.0, 20.0) * kDeg, -20.0 * kDeg, 70.0 * kDeg);
    const double side = srng.chance(0.5) ? 1.0 : -1.0;
    for (int a = 0; a < cfg_.max_attempts && k.tgt.size() >= kMinPoints; ++a) {
      Rng vrng = srng.fork(100 + static_cast<std::uint64_t>(a));
      const Sweep ss = object_sweep(vrng, centre, radius, cam, az_t + side * sep, k.el_s, arc_s, k.frames_s);
      Cloud src = render_fragment(*k.scene, k.cam_cfg, ss,
                                  hash_key(pair_seed, 2 + static_cast<std::uint64_t>(a), static_cast<std::uint64_t>(scene_try)));
      ++k.attempts;
      const Eigen::Isometry3d T = k.t.frame.inverse() * ss.frame;
      const OverlapStats ov = measure_overlap(transform(src, T), k.tgt, cfg_.voxel);
      const double miss = ov.src2 < cfg_.overlap_min ? cfg_.overlap_min - ov.src2
                          : ov.src2 > cfg_.overlap_max ? ov.src2 - cfg_.overlap_max
                                                       : 0.0;
      if (src.size() >= kMinPoints && miss < k.miss) {
        k.miss = miss;
        k.src = std::move(src);
        k.ov = ov;
        k.T = T;
        k.s = ss;
        k.sep = sep;
        k.in_range = miss == 0.0;
        if (k.in_range) break;
      }
      if (ov.src2 > cfg_.overlap_max) lo = sep;
      else hi = sep;
      sep = 0.5 * (lo + hi);
    }
    const bool usable = !k.src.empty() && k.tgt.size() >= kMinPoints;
    const bool better = usable && (take.src.empty() || (k.symmetry <= kMaxSymmetry && take.symmetry > kMaxSymmetry) ||
                                   ((k.symmetry <= kMaxSymmetry) == (take.symmetry <= kMaxSymmetry) && k.miss < take.miss));
    if (better) take = std::move(k);
    if (usable && take.in_range && take.symmetry <= kMaxSymmetry) break;
  }
  if (take.src.empty()) return pair;  // 64 models in a row showed the scanner nothing: reported as empty
  pair.src = std::move(take.src);
  pair.tgt = std::move(take.tgt);
  pair.overlap = take.ov;
  pair.in_range = take.in_range;
  pair.furniture = take.scene->models;
  const DepthCameraParams& cam = take.cam_cfg.camera;
  nlohmann::ordered_json meta = meta_head(pair, cfg_, -1.0, take.attempts);
  meta.erase("overlap_target");  // the overlap is steered into the range, not towards a drawn value
  meta["scene"] = scene_json(*take.scene);
  meta["scene"]["turn_symmetry"] = take.symmetry;
  meta["sensor"] = {{"model", "close-range depth scanner (the Kinect-like camera at object scale)"},
                    {"width", cam.width},
                    {"height", cam.height},
                    {"range_m", {cam.min_range, cam.max_range}},
                    {"noise_scale", cam.noise_scale},
                    {"views_per_fragment", {{"src", take.frames_s}, {"tgt", take.frames_t}}},
                    {"azimuth_separation_deg", take.sep / kDeg},
                    {"elevation_deg", {{"src", take.el_s / kDeg}, {"tgt", take.el_t / kDeg}}}};
  meta["fragments"] = {{"src", {{"sweep_deg", take.s.sweep_deg}}}, {"tgt", {{"sweep_deg", take.t.sweep_deg}}}};
  attribution_json(meta, lib_.get(), pair.furniture);
  finish(pair, cfg_, pose_rng, take.T, meta);
  return pair;
}

// ---------------------------------------------------------------------------------------------------------------

bool write_pcd(const std::string& path, const Cloud& cloud, std::string* error) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) {
    if (error) *error = "cannot open " + path + " for writing";
    return false;
  }
  std::ostringstream h;
  h << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
    << "WIDTH " << cloud.size() << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << cloud.size() << "\nDATA binary\n";
  const std::string hs = h.str();
  f.write(hs.data(), static_cast<std::streamsize>(hs.size()));
  static_assert(sizeof(Eigen::Vector3f) == 12, "Vector3f must be packed xyz floats");
  if (!cloud.empty()) f.write(reinterpret_cast<const char*>(cloud.data()), static_cast<std::streamsize>(cloud.size() * 12));
  if (!f) {
    if (error) *error = "write failed: " + path;
    return false;
  }
  return true;
}

bool read_pcd(const std::string& path, Cloud& cloud, std::string* error) {
  auto fail = [&](const std::string& why) {
    if (error) *error = path + ": " + why;
    return false;
  };
  std::ifstream f(path, std::ios::binary);
  if (!f) return fail("cannot open");
  std::vector<std::string> fields;
  std::vector<int> size, count;
  std::vector<char> type;
  std::size_t points = 0;
  std::string data, line;
  while (std::getline(f, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key == "FIELDS") {
      for (std::string s; ls >> s;) fields.push_back(s);
    } else if (key == "SIZE") {
      for (int s; ls >> s;) size.push_back(s);
    } else if (key == "TYPE") {
      for (char s; ls >> s;) type.push_back(s);
    } else if (key == "COUNT") {
      for (int s; ls >> s;) count.push_back(s);
    } else if (key == "POINTS") {
      ls >> points;
    } else if (key == "DATA") {
      ls >> data;
      break;
    }
  }
  if (count.empty()) count.assign(fields.size(), 1);
  if (fields.size() != size.size() || fields.size() != type.size() || fields.size() != count.size())
    return fail("inconsistent header");
  int ix = -1, iy = -1, iz = -1;
  std::vector<std::size_t> offset(fields.size());
  std::size_t stride = 0;
  for (std::size_t i = 0; i < fields.size(); ++i) {
    offset[i] = stride;
    stride += static_cast<std::size_t>(size[i] * count[i]);
    if (fields[i] == "x") ix = static_cast<int>(i);
    if (fields[i] == "y") iy = static_cast<int>(i);
    if (fields[i] == "z") iz = static_cast<int>(i);
  }
  if (ix < 0 || iy < 0 || iz < 0) return fail("no x y z fields");
  for (int i : {ix, iy, iz})
    if (type[static_cast<std::size_t>(i)] != 'F' || size[static_cast<std::size_t>(i)] != 4) return fail("x y z must be float32");
  cloud.clear();
  cloud.reserve(points);
  if (data == "binary") {
    std::vector<char> buf(stride * points);
    f.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    if (static_cast<std::size_t>(f.gcount()) != buf.size()) return fail("truncated data");
    for (std::size_t p = 0; p < points; ++p) {
      Eigen::Vector3f v;
      std::memcpy(&v.x(), &buf[p * stride + offset[static_cast<std::size_t>(ix)]], 4);
      std::memcpy(&v.y(), &buf[p * stride + offset[static_cast<std::size_t>(iy)]], 4);
      std::memcpy(&v.z(), &buf[p * stride + offset[static_cast<std::size_t>(iz)]], 4);
      cloud.push_back(v);
    }
  } else if (data == "ascii") {
    std::size_t cols = 0;
    for (int c : count) cols += static_cast<std::size_t>(c);
    std::vector<std::size_t> col(fields.size());
    for (std::size_t i = 0, k = 0; i < fields.size(); k += static_cast<std::size_t>(count[i]), ++i) col[i] = k;
    std::vector<double> vals(cols);
    for (std::size_t p = 0; p < points; ++p) {
      for (auto& v : vals)
        if (!(f >> v)) return fail("truncated ascii data");
      cloud.emplace_back(static_cast<float>(vals[col[static_cast<std::size_t>(ix)]]),
                         static_cast<float>(vals[col[static_cast<std::size_t>(iy)]]),
                         static_cast<float>(vals[col[static_cast<std::size_t>(iz)]]));
    }
  } else {
    return fail("unsupported DATA " + data);
  }
  return true;
}

bool read_matrix(const std::string& path, Eigen::Matrix4d& T, std::string* error) {
  std::ifstream f(path);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c)
      if (!(f >> T(r, c))) {
        if (error) *error = path + ": expected 16 numbers";
        return false;
      }
  return true;
}

bool write_pair(const std::string& root, const Pair& pair, std::string* error) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(root) / pair.id;
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) {
    if (error) *error = "cannot create " + dir.string() + ": " + ec.message();
    return false;
  }
  if (!write_pcd((dir / "src.pcd").string(), pair.src, error)) return false;
  if (!write_pcd((dir / "tgt.pcd").string(), pair.tgt, error)) return false;
  {
    std::ofstream g(dir / "gt.txt", std::ios::trunc);
    char buf[64];
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) {
        std::snprintf(buf, sizeof(buf), "%.10f", pair.T_tgt_src(r, c));
        g << (c ? " " : "") << buf;
      }
      g << '\n';
    }
    if (!g) {
      if (error) *error = "cannot write " + (dir / "gt.txt").string();
      return false;
    }
  }
  std::ofstream m(dir / "meta.json", std::ios::binary | std::ios::trunc);
  m << pair.meta_json;
  if (!m) {
    if (error) *error = "cannot write " + (dir / "meta.json").string();
    return false;
  }
  return true;
}

std::string attribution_markdown(const FurnitureLibrary& lib, const std::vector<int>& items) {
  std::vector<int> ids(items.begin(), items.end());
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
  std::ostringstream o;
  o << "# Furniture models used in the synthetic pairs\n\n"
    << "3D models from the Sweet Home 3D furniture libraries (Debian package sweethome3d-furniture), used under their "
       "catalogue licences. Models were rescaled and simplified for ray casting.\n";
  std::map<std::size_t, std::vector<int>> by_cat;
  for (int i : ids) by_cat[lib.items()[static_cast<std::size_t>(i)].archive].push_back(i);
  for (const auto& [cat, list] : by_cat) {
    const CatalogueInfo& ci = lib.catalogues()[cat];
    o << "\n## " << (ci.name.empty() ? std::filesystem::path(ci.file).filename().string() : ci.name) << " ("
      << std::filesystem::path(ci.file).filename().string() << ")\n\n"
      << "Licence: " << ci.licence << (ci.licence_text.empty() ? "" : " -- " + ci.licence_text) << "\n\n";
    for (int i : list) {
      const FurnitureItem& it = lib.items()[static_cast<std::size_t>(i)];
      o << "- " << it.name << " (`" << it.id << "`) by " << (it.creator.empty() ? "unknown" : it.creator) << ", "
        << it.licence << "\n";
    }
  }
  return o.str();
}

}  // namespace igasa::synth
