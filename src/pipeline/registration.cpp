#include "igasa/pipeline/registration.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <unordered_set>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "igasa/core/errors.hpp"
#include "igasa/model/model.hpp"
#include "igasa/pipeline/consistency.hpp"
#include "igasa/pipeline/icp.hpp"
#include "igasa/pipeline/preprocess.hpp"
#include "igasa/pipeline/refine.hpp"
#include "../core/format.hpp"

namespace igasa {

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

/// Points needed after voxelization: below this no rigid fit is meaningful.
constexpr std::size_t kMinVoxelPoints = 10;
/// Neighbours expected around a surface point within 2.5 voxels; far fewer means the units are off.
constexpr double kScaleProbeRadius = 2.5;
/// Rotation error (deg) a pose check must be able to see: the registration-recall threshold of the paper. A cloud
/// so small against the inlier radius that a turn this large moves none of its points out of it cannot be told
/// from its wrong poses (an object scanned at a room voxel: every candidate is an "inlier" of any pose).
constexpr double kCheckableTurnDeg = 15.0;
/// Coordinates beyond this (m) are garbage (byte-swapped floats, uninitialised memory), not a scene: their squared
/// distances overflow float and FLANN's tree build then recurses once per point (a stack overflow). They are
/// dropped like NaN; the Earth's radius is 6.4e6 m.
constexpr float kMaxCoordinate = 1e9f;
/// Bytes prepare() allocates per input point before voxelization shrinks the cloud: the finite copy in metres (12),
/// its original index (4), the voxel grid's sort items (32) and its outputs (points and representatives, at most 16).
constexpr double kPrepareBytesPerPoint = 64.0;
/// Bytes the correspondence sources need per voxelized point (FPFH: PCL cloud, normals, 33-bin histograms, search
/// trees; the learned source's pyramid is smaller), estimated generously.
constexpr double kDescribeBytesPerVoxel = 512.0;
/// Bytes of the consistency graph per candidate pair: the soft compatibility (float) and the hard one (one bit).
constexpr double kGraphBytesPerPair = 4.0 + 1.0 / 8.0;

double mib(double bytes) { return bytes / (1024.0 * 1024.0); }

/// Sets the OpenMP thread count for this call only (the ICV is per calling thread).
class ThreadScope {
 public:
  explicit ThreadScope(int n) {
#ifdef _OPENMP
    prev_ = omp_get_max_threads();
    if (n > 0) omp_set_num_threads(n);
#else
    (void)n;
#endif
  }
  ~ThreadScope() {
#ifdef _OPENMP
    omp_set_num_threads(prev_);
#endif
  }

 private:
  int prev_ = 1;
};

using detail::fmt;

/// Every k-th point of @p c, k chosen so that at most @p max_n remain (the ICP sample of the turn checks).
Cloud even_subsample(const Cloud& c, std::size_t max_n) {
  const std::size_t stride = (c.size() + max_n - 1) / max_n;
  Cloud sub;
  for (std::size_t i = 0; i < c.size(); i += stride) sub.push_back(c[i]);
  return sub;
}

/// Median count of voxel neighbours within kScaleProbeRadius voxels over an evenly strided sample.
double median_neighbors(const PreparedCloud& c) {
  const int n = static_cast<int>(c.points.size());
  const int samples = std::min(n, 256);
  std::vector<int> counts(samples);
  const float r = static_cast<float>(kScaleProbeRadius * c.voxel);
#pragma omp parallel for schedule(static)
  for (int s = 0; s < samples; ++s) {
    const int i = static_cast<int>((static_cast<long long>(s) * n) / samples);
    std::vector<int> idx;
    std::vector<float> d;
    counts[s] = c.tree->radius(c.points[i], r, 64, idx, d) - 1;
  }
  std::nth_element(counts.begin(), counts.begin() + samples / 2, counts.end());
  return counts[samples / 2];
}

/// Voxel size giving about @p target points: a few multiplicative steps (surface point count ~ 1/v^2).
double auto_voxel(const Cloud& pts, std::size_t target) {
  const Eigen::Vector3f e = extent(pts);
  double v = std::max(1e-6, static_cast<double>(e.norm()) / 100.0);
  for (int it = 0; it < 6; ++it) {
    const std::size_t n = voxel_downsample(pts, v).size();
    if (n == 0) break;
    const double ratio = static_cast<double>(n) / static_cast<double>(target);
    if (ratio > 0.8 && ratio < 1.25) break;
    v *= std::sqrt(ratio);
  }
  return v;
}

/// Runs one correspondence source's stage (`what`: "features" or "matching") and maps what it throws to the reason
/// that leaves the choice to the other sources; configuration and weights errors are the caller's and propagate.
template <class F>
std::pair<FailureReason, std::string> source_stage(const std::string& name, const char* what, F&& f) {
  try {
    f();
    return {FailureReason::None, ""};
  } catch (const WeightsError&) {
    throw;
  } catch (const ConfigError&) {
    throw;
  } catch (const InputError& e) {
    return {FailureReason::TooFewPoints, name + ": " + e.what()};
  } catch (const model::TooManyPointsError& e) {
    return {FailureReason::TooManyPoints, name + ": " + e.what()};
  } catch (const std::exception& e) {
    return {FailureReason::ModelError, name + " " + what + " failed: " + e.what()};
  }
}

/// Half-turns of @p T's rotation about the normal of its overlap's dominant plane and twelve axes in that plane,
/// every 15 deg (the in-plane principal axes are ill-defined when the overlap is round; the overlap = the source points
/// with a target point within @p max_d, in the target frame), each with the translation the candidates @p cand
/// vote for: the densest cluster (radius @p vote_r) of q - R p. Rotation-invariant descriptors confuse a surface
/// with its turned copy, and the poses that confusion yields are half-turns of the truth about such an axis.
/// Empty when the overlap has under 10 points. Votes over at most @p max_vote candidates.
/// Centroid @p c and principal axes @p ev (columns, ascending variance) of the overlap of @p src under @p T: the
/// source points with a target point within @p max_d, in the target frame. False when it has under 10 points.
bool overlap_axes(const Cloud& src, const KdTree& tgt_tree, const Eigen::Isometry3d& T, double max_d,
                  Eigen::Vector3d* c, Eigen::Matrix3d* ev) {
  std::vector<Eigen::Vector3d> ov;
  const std::vector<int> nn = match_points(src, tgt_tree, T, max_d);
  for (std::size_t i = 0; i < src.size(); ++i)
    if (nn[i] >= 0) ov.push_back(T * src[i].cast<double>());
  if (ov.size() < 10) return false;
  *c = Eigen::Vector3d::Zero();
  for (const auto& x : ov) *c += x;
  *c /= static_cast<double>(ov.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& x : ov) cov += (x - *c) * (x - *c).transpose();
  *ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvectors();
  return true;
}

std::vector<Eigen::Isometry3d> half_turns(const Cloud& src, const KdTree& tgt_tree, const PointMatches& cand,
                                          const Eigen::Isometry3d& T, double max_d, double vote_r, int max_vote) {
  std::vector<Eigen::Isometry3d> out;
  Eigen::Vector3d c;
  Eigen::Matrix3d ev;
  if (cand.size() < 3 || !overlap_axes(src, tgt_tree, T, max_d, &c, &ev)) return out;
  std::vector<Eigen::Vector3d> axes{ev.col(0).normalized()};
  for (int k = 0; k < 12; ++k) {
    const double phi = k * 3.14159265358979323846 / 12.0;
    axes.push_back((std::cos(phi) * ev.col(2) + std::sin(phi) * ev.col(1)).normalized());
  }
  const std::vector<int> use = top_weighted(cand, max_vote);  // the vote is quadratic, capped as the seeding is
  const int n = static_cast<int>(use.size());
  for (const Eigen::Vector3d& a : axes) {
    const Eigen::Matrix3d R = (2.0 * a * a.transpose() - Eigen::Matrix3d::Identity()) * T.linear();
    std::vector<Eigen::Vector3d> t(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) t[i] = cand[use[i]].q.cast<double>() - R * cand[use[i]].p.cast<double>();
    std::vector<int> votes(static_cast<std::size_t>(n), 0);
#pragma omp parallel for schedule(static)
    for (int i = 0; i < n; ++i) {
      int cnt = 0;
      for (int j = 0; j < n; ++j) cnt += (t[i] - t[j]).squaredNorm() < vote_r * vote_r ? 1 : 0;
      votes[i] = cnt;
    }
    const int b = static_cast<int>(std::max_element(votes.begin(), votes.end()) - votes.begin());  // first max
    Eigen::Vector3d tb = Eigen::Vector3d::Zero();
    int nb = 0;
    for (int j = 0; j < n; ++j)
      if ((t[b] - t[j]).squaredNorm() < vote_r * vote_r) tb += t[j], ++nb;
    Eigen::Isometry3d H = Eigen::Isometry3d::Identity();
    H.linear() = R;
    H.translation() = tb / static_cast<double>(std::max(1, nb));
    out.push_back(H);
  }
  return out;
}

/// Turns of @p T by 90, 120, 180, 240 and 270 deg about the three principal axes of its overlap, through the
/// overlap's centroid (the overlap as in half_turns). A symmetric object fits its own turned copy about such an
/// axis. Empty when the overlap has under 10 points.
std::vector<Eigen::Isometry3d> symmetry_turns(const Cloud& src, const KdTree& tgt_tree, const Eigen::Isometry3d& T,
                                              double max_d) {
  std::vector<Eigen::Isometry3d> out;
  Eigen::Vector3d c;
  Eigen::Matrix3d ev;
  if (!overlap_axes(src, tgt_tree, T, max_d, &c, &ev)) return out;
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  for (int a = 0; a < 3; ++a)
    for (double deg : {90.0, 120.0, 180.0, 240.0, 270.0}) {
      Eigen::Isometry3d turn = Eigen::Isometry3d::Identity();
      turn.linear() = Eigen::AngleAxisd(deg * kDeg, ev.col(a).normalized()).toRotationMatrix();
      turn.translation() = c - turn.linear() * c;
      out.push_back(turn * T);
    }
  return out;
}

/// The source points whose surface faces along @p axis (target frame, under rotation @p R): |normal . axis| > 0.5.
/// Only they tell a slide along the axis from the pose: the floor and the walls parallel to it fit at every shift.
Cloud facing_points(const PreparedCloud& src, const Eigen::Matrix3d& R, const Eigen::Vector3d& axis) {
  Cloud out;
  for (std::size_t i = 0; i < src.points.size(); ++i)
    if (std::abs(axis.dot(R * src.normals[i].cast<double>())) > 0.5) out.push_back(src.points[i]);
  return out;
}

/// The slide check's starts: poses shifted along one of two axes (unit, target frame), with each axis's
/// facing_points, which both rank the starts and decide.
struct SlidePlan {
  Eigen::Vector3d axis[2];
  Cloud facing[2];
  std::vector<std::pair<int, Eigen::Isometry3d>> starts;  // (axis index, start pose)
};

/// Start poses for the slide check: @p T translated along each of the two longest principal axes of its overlap
/// (the overlap as in half_turns, @p max_d), every 4 voxels (@p v m; coarser when the span needs over 512 steps)
/// across every shift that leaves the source overlapping the target along that axis. A pose slid onto repeated
/// structure (a street's facades, a row of shelves) has its true placement a translation away, which the
/// features and the local information matrix cannot see. A slide is scored on the facing_points of its axis (an
/// even sample of at most 300). Kept: local maxima of the number of those points that land in a 3-voxel cell
/// holding a target point, at least 8 voxels from the pose and with at least a quarter of the pose's own count,
/// the @p max_n best (ties by axis, then shift). Empty when the overlap has under 10 points.
SlidePlan slide_starts(const PreparedCloud& src, const PreparedCloud& tgt, const Eigen::Isometry3d& T, double max_d,
                       double v, std::size_t max_n) {
  SlidePlan out;
  Eigen::Vector3d c;
  Eigen::Matrix3d ev;
  if (!overlap_axes(src.points, *tgt.tree, T, max_d, &c, &ev)) return out;
  // "Near the target" as occupancy of the target's 3-voxel cells (the point's own cell): the profile runs hundreds
  // of shifts, and a hash lookup is far cheaper than a kd-tree query; ranking the shifts needs no more precision.
  const double cell = 3.0 * v;
  auto cell_key = [&](const Eigen::Vector3d& x) {
    const auto k = [&](double u) {
      return static_cast<unsigned long long>(static_cast<long long>(std::floor(u / cell)) & 0x1FFFFF);
    };
    return (k(x.x()) << 42) | (k(x.y()) << 21) | k(x.z());  // 21 bits a coordinate; a wrap only adds false hits
  };
  std::unordered_set<unsigned long long> occupied;
  occupied.reserve(tgt.points.size());
  for (const auto& q : tgt.points) occupied.insert(cell_key(q.cast<double>()));
  struct Peak {
    int n, axis;
    double d;
  };
  std::vector<Peak> peaks;
  for (int a = 0; a < 2; ++a) {
    const Eigen::Vector3d ax = ev.col(2 - a).normalized();
    out.axis[a] = ax;
    out.facing[a] = facing_points(src, T.linear(), ax);
    const Cloud facing = even_subsample(out.facing[a], 300);
    if (facing.size() < 10) continue;
    auto near = [&](double d) {
      Eigen::Isometry3d S = T;
      S.pretranslate(d * ax);
      int cnt = 0;
      for (const auto& p : facing) cnt += occupied.count(cell_key(S * p.cast<double>())) ? 1 : 0;
      return cnt;
    };
    auto span = [&](const Cloud& pts, const Eigen::Isometry3d& P) {
      double lo = 1e300, hi = -1e300;
      for (const auto& p : pts) {
        const double x = ax.dot(P * p.cast<double>());
        lo = std::min(lo, x), hi = std::max(hi, x);
      }
      return std::make_pair(lo, hi);
    };
    const auto s = span(src.points, T);
    const auto t = span(tgt.points, Eigen::Isometry3d::Identity());
    const double d0 = t.first - s.second, d1 = t.second - s.first;
    const double step = std::max(4.0 * v, (d1 - d0) / 512.0);
    const int k0 = static_cast<int>(std::floor(d0 / step)), k1 = static_cast<int>(std::ceil(d1 / step));
    if (k1 < k0) continue;
    const int own = near(0.0);
    std::vector<int> n(static_cast<std::size_t>(k1 - k0 + 1));
    for (int k = k0; k <= k1; ++k) n[static_cast<std::size_t>(k - k0)] = near(k * step);
    for (int k = k0; k <= k1; ++k) {
      const std::size_t i = static_cast<std::size_t>(k - k0);
      const bool peak = (i == 0 || n[i] >= n[i - 1]) && (i + 1 == n.size() || n[i] > n[i + 1]);
      if (peak && std::abs(k * step) >= 8.0 * v && 4 * n[i] >= own) peaks.push_back({n[i], a, k * step});
    }
  }
  std::stable_sort(peaks.begin(), peaks.end(), [](const Peak& x, const Peak& y) { return x.n > y.n; });
  for (std::size_t i = 0; i < peaks.size() && i < max_n; ++i) {
    Eigen::Isometry3d S = T;
    S.pretranslate(peaks[i].d * out.axis[peaks[i].axis]);
    out.starts.emplace_back(peaks[i].axis, S);
  }
  return out;
}

/// ICP from @p from (capture @p cap m, @p iters iterations) on @p src; false when the result is not finite or has
/// slid over @p slack x 15 deg or @p slack x 8 voxels (@p v m) from the turn @p T0 it started as: it found another
/// alignment, not this one.
/// True when @p A is within 15 deg and 8 voxels (@p v m) of @p B, times @p slack: ICP from B has not left it.
bool stays_near(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B, double v, double slack = 1.0) {
  return rotation_error_deg(A, B) <= slack * 15.0 && translation_error(A, B) <= slack * 8.0 * v;
}

bool pull_in(const Cloud& src, const PreparedCloud& tgt, const Eigen::Isometry3d& T0, const Eigen::Isometry3d& from,
             double cap, int iters, double eps, double v, Eigen::Isometry3d* out, double slack = 1.0) {
  const IcpResult icp = point_to_plane_icp(src, tgt.points, tgt.normals, *tgt.tree, from, cap, iters, eps);
  const Eigen::Isometry3d Th = icp.iterations > 0 && icp.T.matrix().allFinite() ? icp.T : from;
  if (!Th.matrix().allFinite() || !stays_near(Th, T0, v, slack)) return false;
  *out = Th;
  return true;
}

}  // namespace

Eigen::Isometry3d to_units(const Eigen::Isometry3d& T_m, double s) {
  Eigen::Isometry3d T = T_m;
  T.translation() /= s;
  return T;
}

Eigen::Isometry3d to_metres(const Eigen::Isometry3d& T_u, double s) {
  Eigen::Isometry3d T = T_u;
  T.translation() *= s;
  return T;
}

Pipeline::Pipeline(RegistrationConfig cfg, std::vector<std::shared_ptr<const CorrespondenceSource>> sources)
    : cfg_(std::move(cfg)), sources_(std::move(sources)) {
  cfg_.validate();
  sources_.erase(std::remove(sources_.begin(), sources_.end(), nullptr), sources_.end());
  if (sources_.empty()) throw ConfigError("Pipeline needs at least one correspondence source");
}

std::shared_ptr<const PreparedInput> Pipeline::prepare(const Cloud& cloud_units) const {
  ThreadScope threads(cfg_.num_threads);
  const auto t0 = Clock::now();
  auto out = std::make_shared<PreparedInput>();
  PreparedCloud& pc = out->cloud;
  pc.input_points = cloud_units.size();
  const double s = cfg_.input_scale();
  auto fail = [&](FailureReason r, const std::string& m) {
    pc.reason = r;
    pc.message = m;
    out->timings.add("prepare", seconds_since(t0));
    return out;
  };
  if (cloud_units.empty()) return fail(FailureReason::EmptyInput, "the cloud has no points");
  if (static_cast<long long>(cloud_units.size()) > cfg_.limits.max_input_points)
    return fail(FailureReason::TooManyPoints, "the cloud has " + std::to_string(cloud_units.size()) +
                                                  " points, above limits.max_input_points = " +
                                                  std::to_string(cfg_.limits.max_input_points));
  // Memory is estimated before the big allocations, so an oversized cloud is a clear failure, not an OOM kill.
  const double prep_mib = mib(kPrepareBytesPerPoint * static_cast<double>(cloud_units.size()));
  if (prep_mib > cfg_.limits.max_memory_mb)
    return fail(FailureReason::TooManyPoints, "preparing " + std::to_string(cloud_units.size()) +
                                                  " points needs an estimated " + fmt(prep_mib) +
                                                  " MiB, above limits.max_memory_mb = " +
                                                  fmt(cfg_.limits.max_memory_mb) + ": crop or subsample the cloud");
  pc.raw.reserve(cloud_units.size());
  std::vector<int> kept;
  kept.reserve(cloud_units.size());
  for (std::size_t i = 0; i < cloud_units.size(); ++i) {
    const Eigen::Vector3f q = (cloud_units[i].cast<double>() * s).cast<float>();
    if (q.allFinite() && q.cwiseAbs().maxCoeff() <= kMaxCoordinate) {
      pc.raw.push_back(q);
      kept.push_back(static_cast<int>(i));
    }
  }
  if (pc.raw.empty())
    return fail(FailureReason::NonFinite, "every point has a NaN or Inf coordinate (or one beyond 1e9 m)");
  pc.voxel = cfg_.voxel_size > 0 ? cfg_.voxel_size : auto_voxel(pc.raw, 5000);
  pc.points = voxel_downsample(pc.raw, pc.voxel, &pc.representative);
  for (int& i : pc.representative) i = kept[i];
  const std::string ext = fmt(extent(pc.raw).maxCoeff());
  if (pc.points.size() < kMinVoxelPoints)
    return fail(FailureReason::TooFewPoints,
                std::to_string(pc.points.size()) + " points after voxelization at " + fmt(pc.voxel) +
                    " m (need " + std::to_string(kMinVoxelPoints) + "); cloud extent " + ext +
                    " m: too few points, or check units / voxel_size");
  {
    // Farthest voxel point from the centroid: a turn about an axis through the centroid moves no point further
    // than 2 r sin(angle / 2).
    const Eigen::Vector3d c = cloud_centroid(pc.points);
    double r_max = 0;
    for (const auto& q : pc.points) r_max = std::max(r_max, (q.cast<double>() - c).norm());
    const double rin = cfg_.validation.inlier_factor * pc.voxel;
    const double moved = 2.0 * r_max * std::sin(0.5 * kCheckableTurnDeg * M_PI / 180.0);
    if (moved < rin)
      return fail(FailureReason::ScaleMismatch,
                  "the cloud is too small for voxel " + fmt(pc.voxel) + " m (extent " + ext + " m, " +
                      std::to_string(pc.points.size()) + " points after voxelization): a " + fmt(kCheckableTurnDeg) +
                      " deg error moves none of its points out of the inlier radius (" + fmt(rin) +
                      " m), so no pose can be checked; lower voxel_size (objects: config object, 5 mm) or check "
                      "units (units: " + cfg_.units + ")");
  }
  if (static_cast<long long>(pc.points.size()) > cfg_.limits.max_voxel_points)
    return fail(FailureReason::TooManyPoints,
                std::to_string(pc.points.size()) + " points after voxelization at " + fmt(pc.voxel) +
                    " m, above limits.max_voxel_points = " + std::to_string(cfg_.limits.max_voxel_points) +
                    " (cloud extent " + ext + " m): increase voxel_size or check units");
  const double desc_mib = prep_mib + mib(kDescribeBytesPerVoxel * static_cast<double>(pc.points.size()));
  if (desc_mib > cfg_.limits.max_memory_mb)
    return fail(FailureReason::TooManyPoints,
                std::to_string(pc.points.size()) + " points after voxelization need an estimated " + fmt(desc_mib) +
                    " MiB for their features, above limits.max_memory_mb = " + fmt(cfg_.limits.max_memory_mb) +
                    ": increase voxel_size");
  const Eigen::Vector2d flat = pca_flatness(pc.points);
  if (flat[1] < 1e-6)
    return fail(FailureReason::DegenerateGeometry, "the points lie on a line: rotation about it is unobservable");
  if (flat[0] < 1e-9)
    return fail(FailureReason::DegenerateGeometry,
                "the points lie on a plane: in-plane motion is unobservable");
  pc.tree = std::make_shared<KdTree>(pc.points);
  const double med = median_neighbors(pc);
  if (med < 1.0)
    return fail(FailureReason::ScaleMismatch,
                "points are isolated at voxel " + fmt(pc.voxel) + " m (median " + fmt(med) +
                    " neighbours within " + fmt(kScaleProbeRadius) + " voxels, cloud extent " + ext +
                    " m): the data look like a smaller unit than configured (units: " + cfg_.units +
                    "), or sparser than this voxel suits (LiDAR sweeps: config outdoor_lidar, 0.3 m); set units "
                    "(mm/cm) or voxel_size");
  estimate_normals(pc.points, 16, pc.normals);
  out->timings.add("prepare", seconds_since(t0));
  // One source that cannot describe the cloud fails the whole input only when it is the only source: in hybrid
  // mode the others still register it (e.g. the network's memory cap on a large scan, FPFH unaffected).
  // With hybrid_fallback the sources after the first are left undescribed (null, reason None) until the first
  // one's pose is not valid; a deferred source may still describe the cloud, so the input has not failed.
  std::size_t failed = 0;
  for (std::size_t k = 0; k < sources_.size(); ++k) {
    std::shared_ptr<const Descriptors> d;
    std::pair<FailureReason, std::string> why{FailureReason::None, ""};
    if (k == 0 || !fallback())
      why = source_stage(sources_[k]->name(), "features", [&] { d = sources_[k]->describe(pc, cfg_, out->timings); });
    out->desc.push_back(std::move(d));
    if (why.first != FailureReason::None) ++failed;
    out->desc_failure.push_back(std::move(why));
  }
  if (failed == sources_.size()) {
    pc.reason = out->desc_failure.front().first;
    pc.message = out->desc_failure.front().second;
    out->desc.clear();
    out->desc_failure.clear();
  }
  return out;
}

RegistrationResult Pipeline::align(const Cloud& source, const Cloud& target, const Eigen::Isometry3d& guess) const {
  const auto t0 = Clock::now();
  const double s = cfg_.input_scale();
  Cloud src_g;  // the guess acts in input units, before the unit scaling
  const Eigen::Isometry3d& G = guess;
  src_g.reserve(source.size());
  const bool identity = guess.matrix().isIdentity(0.0);
  for (const auto& p : source) src_g.push_back(identity ? p : (G * p.cast<double>()).cast<float>());
  const auto ps = prepare(src_g);
  const auto pt = prepare(target);
  RegistrationResult r = align_prepared(*ps, *pt);
  // Compose in metres: result maps the guessed source; the guess maps the original source (units -> metres).
  r.T_target_source = to_units(r.T_target_source, s) * guess;
  r.timings.total_s = seconds_since(t0);
  return r;
}

RegistrationResult Pipeline::align_prepared(const PreparedInput& S, const PreparedInput& T) const {
  ThreadScope threads(cfg_.num_threads);
  const auto t0 = Clock::now();
  RegistrationResult r;
  r.features = to_string(cfg_.features);
  for (const auto& st : S.timings.stages) r.timings.add(st.first, st.second);
  for (const auto& st : T.timings.stages) r.timings.add(st.first, st.second);
  const PreparedCloud& src = S.cloud;
  const PreparedCloud& tgt = T.cloud;
  r.num_source_points = src.points.size();
  r.num_target_points = tgt.points.size();
  r.voxel_size = src.voxel;
  auto finish = [&](FailureReason reason, const std::string& msg) {
    r.reason = reason;
    r.message = msg;
    r.valid = reason == FailureReason::None;
    r.timings.total_s = seconds_since(t0);
    return r;
  };
  if (src.reason != FailureReason::None) return finish(src.reason, "source: " + src.message);
  if (tgt.reason != FailureReason::None) return finish(tgt.reason, "target: " + tgt.message);
  if (S.desc.size() != sources_.size() || T.desc.size() != sources_.size())
    return finish(FailureReason::ModelError, "inputs were prepared by a different pipeline");

  // Putative matches of each source; a source that fails is out of the choice (hybrid) or fails the call (alone).
  // Each source's matches go through the whole back end on their own; with several sources (hybrid) the pose is
  // chosen as: a valid result over an invalid one; of two valid ones the larger geometric overlap; of invalid
  // ones the first source's (the learned one: on the gate's pairs neither overlap nor the support among all
  // candidates told the right pose of two invalid ones better than that).
  // Pooling the candidate sets instead lets the larger, noisier set (FPFH's 5000 against ~1000 learned matches
  // at a few % inliers) outvote the better one in the seeding stage; choosing keeps the better of the two.
  // hybrid_fallback stops after the first valid result: the later sources run only when it is not valid.
  // A later pass of the same source (the network's full pass after its first pass on a cropped cloud) replaces an
  // invalid earlier one, and is skipped when it would repeat that pass exactly.
  std::vector<RegistrationResult> tried(sources_.size(), r);
  std::vector<char> skipped(sources_.size(), 0);
  std::size_t best = sources_.size(), run = 0;  // sources [0, run) ran
  for (std::size_t k = 0; k < sources_.size(); ++k) {
    if (best < sources_.size() && tried[best].valid && fallback()) break;
    run = k + 1;
    tried[k].source = sources_[k]->name();
    tried[k].timings = Timings{};
    // descriptors: prepared, or (a deferred source: null with reason None) described now for this call only
    std::shared_ptr<const Descriptors> ds = S.desc[k], dt = T.desc[k];
    std::pair<FailureReason, std::string> why{FailureReason::None, ""};
    const auto describe_now = [&](const PreparedInput& in, std::shared_ptr<const Descriptors>& d, const char* side) {
      if (d || why.first != FailureReason::None) return;
      why = in.desc_failure[k];
      if (why.first == FailureReason::None)
        why = source_stage(sources_[k]->name(), "features",
                           [&] { d = sources_[k]->describe(in.cloud, cfg_, tried[k].timings); });
      if (why.first != FailureReason::None) why.second = side + why.second;
    };
    describe_now(S, ds, "source: ");
    describe_now(T, dt, "target: ");
    if (why.first == FailureReason::None && (!ds || !dt))
      why = {FailureReason::ModelError, sources_[k]->name() + " gave no descriptors"};
    if (why.first == FailureReason::None && sources_[k]->repeats_earlier(*ds, *dt)) {
      skipped[k] = 1;
      for (const auto& st : tried[k].timings.stages) r.timings.add(st.first, st.second);
      continue;
    }
    if (why.first == FailureReason::None)
      why = source_stage(sources_[k]->name(), "matching", [&] {
        tried[k].candidates = sources_[k]->match(src, *ds, tgt, *dt, cfg_, tried[k].timings);
      });
    if (why.first != FailureReason::None) {
      tried[k].reason = why.first;
      tried[k].message = why.second;
    } else {
      solve(std::move(tried[k].candidates), src, tgt, tried[k]);
    }
    for (const auto& st : tried[k].timings.stages) r.timings.add(st.first, st.second);
    if (why.first != FailureReason::None) continue;
    if (best == sources_.size()) {
      best = k;
      continue;
    }
    const auto& a = tried[k];
    const auto& b = tried[best];
    const bool later_pass = !a.valid && !b.valid && sources_[k]->name() == sources_[best]->name() &&
                            sources_[k]->replaces_invalid_earlier();
    if (a.valid != b.valid ? a.valid : (a.valid && a.overlap > b.overlap) || later_pass) best = k;
  }
  // No source produced matches (none ran to a pose, so all ran): the first source's failure.
  if (best == sources_.size()) return finish(tried.front().reason, tried.front().message);
  Timings all = r.timings;
  r = std::move(tried[best]);
  r.timings = std::move(all);
  // A pass's note tells it from the other passes of its source that ran (none ran: the plain message).
  const auto passes_run = [&](const std::string& name) {
    std::size_t n = 0;
    for (std::size_t k = 0; k < run; ++k) n += !skipped[k] && sources_[k]->name() == name;
    return n;
  };
  for (std::size_t k = 0; k < run; ++k)
    if (k != best && !skipped[k]) {
      const std::string note = passes_run(sources_[k]->name()) > 1 ? sources_[k]->pass_note() : std::string();
      r.alternatives.push_back({sources_[k]->name(), tried[k].valid, tried[k].reason,
                                note.empty() ? tried[k].message : note + ": " + tried[k].message, tried[k].overlap,
                                tried[k].inlier_ratio, tried[k].T_target_source});
    }
  r.timings.total_s = seconds_since(t0);
  return r;
}

void Pipeline::solve(PointMatches matches, const PreparedCloud& src, const PreparedCloud& tgt,
                     RegistrationResult& r) const {
  const double v = src.voxel;
  auto finish = [&](FailureReason reason, const std::string& msg) {
    r.reason = reason;
    r.message = msg;
    r.valid = reason == FailureReason::None;
  };
  r.num_candidates = matches.size();
  r.candidates = std::move(matches);
  const PointMatches& cand = r.candidates;
  if (cand.size() < 3)
    return finish(FailureReason::TooFewCorrespondences,
                  std::to_string(cand.size()) + " putative correspondences (need >= 3)");

  // T_init by compatibility-graph seeding, then the paper's geometric top-k. The graph is O(n^2) in the candidates.
  const double graph_n = static_cast<double>(std::min<std::size_t>(
      cand.size(), static_cast<std::size_t>(std::max(0, cfg_.consistency.max_candidates))));
  const double graph_mib = mib(kGraphBytesPerPair * graph_n * graph_n);
  if (graph_mib > cfg_.limits.max_memory_mb)
    return finish(FailureReason::TooManyPoints,
                  "the consistency graph of " + std::to_string(static_cast<long long>(graph_n)) +
                      " candidates needs an estimated " + fmt(graph_mib) + " MiB, above limits.max_memory_mb = " +
                      fmt(cfg_.limits.max_memory_mb) + ": lower consistency.max_candidates");
  auto tc = Clock::now();
  SeedingParams sp;
  sp.sigma_cg = cfg_.consistency.sigma_factor * v;
  sp.inlier_radius = cfg_.consistency.inlier_factor * v;
  sp.num_seeds = cfg_.consistency.num_seeds;
  sp.seed_k = cfg_.consistency.seed_k;
  sp.nms_radius = cfg_.consistency.nms_radius_factor * v;
  sp.max_candidates = cfg_.consistency.max_candidates;
  const Hypothesis h = estimate_initial_pose(cand, sp);
  const PointMatches top = h.ok ? geometric_topk(cand, h.T, sp.inlier_radius, cfg_.consistency.top_k,
                                                 cfg_.consistency.min_sgeo)
                                : PointMatches{};
  r.timings.add("consistency", seconds_since(tc));
  r.hypothesis_inliers = static_cast<std::size_t>(std::max(0, h.inliers));
  r.runner_up_inliers = static_cast<std::size_t>(std::max(0, h.runner_up));
  if (!h.ok) return finish(FailureReason::TooFewInliers, "no consistent set of >= 3 correspondences");

  // IGAR on the kept pairs.
  tc = Clock::now();
  std::vector<Eigen::Vector3d> P, Q;
  std::vector<double> prior;
  for (const auto& m : top) {
    P.push_back(m.p.cast<double>());
    Q.push_back(m.q.cast<double>());
    prior.push_back(m.weight);
  }
  IgarParams ip;
  ip.iterations = cfg_.igar.iterations;
  ip.sigma = cfg_.igar.sigma_factor * v;
  ip.tau = cfg_.igar.tau_factor * v;
  ip.epsilon = cfg_.igar.epsilon;
  ip.use_prior = cfg_.igar.use_prior_weights;
  const IgarResult ig = igar(P, Q, prior, h.T, ip);
  r.iterations = static_cast<std::size_t>(ig.iterations);
  r.converged = ig.converged;
  Eigen::Isometry3d Tf = ig.T;
  r.timings.add("igar", seconds_since(tc));

  // Optional point-to-plane ICP over the voxelized clouds.
  if (cfg_.icp.enabled && cfg_.icp.iterations > 0) {
    tc = Clock::now();
    const IcpResult icp = point_to_plane_icp(src.points, tgt.points, tgt.normals, *tgt.tree, Tf,
                                             cfg_.icp.max_distance_factor * v, cfg_.icp.iterations, cfg_.icp.epsilon);
    // ICP only polishes: it must not move the pose away from the correspondences' basin.
    if (icp.iterations > 0 && icp.T.matrix().allFinite() && rotation_error_deg(icp.T, Tf) < 10.0 &&
        translation_error(icp.T, Tf) < 5.0 * v)
      Tf = icp.T;
    r.iterations += static_cast<std::size_t>(icp.iterations);
    r.timings.add("icp", seconds_since(tc));
  }

  // Half-turn check, when the seeding was contested (a competitor has nearly the winner's support) or thinly
  // supported (under validation.half_turn_below_ratio of the candidates), and the winner has min_inliers and
  // min_inlier_ratio of them (outliers are not worth the ICP runs): keep a half-turn of the pose that aligns
  // clearly more source points precisely. Its own support among the candidates then decides validity against the
  // replaced pose's, so a switch does not make a result valid by itself.
  // The seeding counts its support among at most consistency.max_candidates; thinness is judged on every one.
  const double n_cand = static_cast<double>(cand.size());
  auto enough = [&](int n) {
    return n >= cfg_.validation.min_inliers && static_cast<double>(n) >= cfg_.validation.min_inlier_ratio * n_cand;
  };
  const bool contested = enough(h.inliers) && static_cast<double>(h.inliers) <
                                                  cfg_.validation.min_uniqueness * static_cast<double>(h.runner_up);
  bool thin = false;
  int n_seed = -1;  // the seeding pose's support on every candidate, when counted
  if (cfg_.validation.verify_half_turns && !contested && cfg_.validation.half_turn_below_ratio > 0) {
    n_seed = count_inliers(cand, h.T, sp.inlier_radius);
    thin = enough(n_seed) && static_cast<double>(n_seed) < cfg_.validation.half_turn_below_ratio * n_cand;
  }
  if (cfg_.validation.verify_half_turns && (contested || thin)) {
    tc = Clock::now();
    const double res = cfg_.validation.precision_factor * v;
    const int own = precise_points(src.points, tgt.points, tgt.normals, *tgt.tree, Tf, v, res);
    // The geometry pulls each turn in: ICP with a wide capture (4 v); a pose that slides further than 15 deg or
    // 8 v from its turn has found some other alignment and is not this turn's. The axes are 15 deg apart, so a
    // turn starts within 15 deg of any half-turn of the pose. The three best get the usual polish.
    // A thin, uncontested seeding gets twice that slack: its matches mostly back the pose under test, so the
    // turns' translation votes are poor and the pose may be a few degrees off a half-turn of the truth. It runs
    // far more often than a contested one, so its wide ICP is on an even subsample of at most 500 source points,
    // 10 iterations (the count that ranks the turns is still on every point), as in the symmetry check.
    const double slack = contested ? 1.0 : 2.0;
    const Cloud sub = contested ? Cloud{} : even_subsample(src.points, 500);
    const Cloud& wide_pts = contested ? src.points : sub;
    const int iters = std::max(1, cfg_.icp.iterations);
    const int wide_iters = contested ? iters : std::min(iters, 10);
    auto pulled_in = [&](const Cloud& pts, int n_iter, const Eigen::Isometry3d& T0, const Eigen::Isometry3d& from,
                         double cap, Eigen::Isometry3d* out) {
      return pull_in(pts, tgt, T0, from, cap * v, n_iter, cfg_.icp.epsilon, v, out, slack);
    };
    struct Turn {
      int n;          // precise points after the wide ICP
      std::size_t k;  // index of the turn in T0s
      Eigen::Isometry3d T;
    };
    std::vector<Turn> turns;
    const auto T0s = half_turns(src.points, *tgt.tree, cand, Tf, cfg_.validation.inlier_factor * v, sp.inlier_radius,
                                std::max(3, sp.max_candidates));
    for (std::size_t k = 0; k < T0s.size(); ++k) {
      Eigen::Isometry3d Th;
      if (pulled_in(wide_pts, wide_iters, T0s[k], T0s[k], 4.0, &Th))
        turns.push_back({precise_points(src.points, tgt.points, tgt.normals, *tgt.tree, Th, v, res), k, Th});
    }
    std::sort(turns.begin(), turns.end(),
              [](const Turn& a, const Turn& b) { return a.n != b.n ? a.n > b.n : a.k < b.k; });
    int best_n = -1;
    Eigen::Isometry3d best_T = Tf;
    // The polish decides among the three best; a thin seeding's turns, ranked after a full-cloud count, get one.
    const std::size_t n_polish = contested ? 3 : 1;
    for (std::size_t i = 0; i < turns.size() && i < n_polish; ++i) {
      Eigen::Isometry3d Th;
      if (!pulled_in(src.points, iters, T0s[turns[i].k], turns[i].T, cfg_.icp.max_distance_factor, &Th)) continue;
      const int n = precise_points(src.points, tgt.points, tgt.normals, *tgt.tree, Th, v, res);
      if (n > best_n) best_n = n, best_T = Th;
    }
    r.half_turn_ratio = static_cast<double>(std::max(0, best_n)) / static_cast<double>(std::max(1, own));
    if (best_n >= 0 && r.half_turn_ratio >= cfg_.validation.min_precision_ratio) {
      // The replaced seeding's support on every candidate, as the turn's is counted (the seeding's own count
      // covers at most max_candidates of them); not the refined pose's, which may have left that consensus.
      if (n_seed < 0) n_seed = count_inliers(cand, h.T, sp.inlier_radius);
      r.runner_up_inliers = static_cast<std::size_t>(std::max(h.inliers, n_seed));
      Tf = best_T;
      r.hypothesis_inliers = static_cast<std::size_t>(count_inliers(cand, Tf, sp.inlier_radius));
    }
    r.timings.add("verification", seconds_since(tc));
  }

  // Validation. It runs a second time when the symmetry check replaces the pose by a turn that fits the geometry
  // clearly better (at most once: a pose that is replaced again is Ambiguous).
  const double rin = cfg_.validation.inlier_factor * v;
  bool refitted = false;
  std::size_t refit_from_support = 0;  // the replaced pose's support among the candidates
  for (;;) {
    tc = Clock::now();
    r.T_target_source = Tf;
    r.num_inliers = 0;
    r.inliers.clear();
    double res_sum = 0;
    for (const auto& m : cand) {
      const double e = (Tf * m.p.cast<double>() - m.q.cast<double>()).norm();
      if (e < rin) {
        ++r.num_inliers;
        res_sum += e;
        int si = src.tree->nearest(m.p);
        int ti = tgt.tree->nearest(m.q);
        r.inliers.push_back({si, ti, m.weight});
      }
    }
    r.inlier_ratio = static_cast<double>(r.num_inliers) / static_cast<double>(cand.size());
    r.mean_inlier_residual = r.num_inliers ? res_sum / static_cast<double>(r.num_inliers) : 0.0;
    int overlap_n = 0;
    r.information = normalized_information(src.points, tgt.points, tgt.normals, *tgt.tree, Tf, rin, &overlap_n);
    r.overlap = static_cast<double>(overlap_n) / static_cast<double>(src.points.size());
    const double min_eig =
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>>(r.information, Eigen::EigenvaluesOnly)
            .eigenvalues()[0];
    r.timings.add("validation", seconds_since(tc));

    if (!Tf.matrix().allFinite()) return finish(FailureReason::NonFinite, "the estimated pose is not finite");
    if (static_cast<int>(r.num_inliers) < cfg_.validation.min_inliers)
      return finish(FailureReason::TooFewInliers, std::to_string(r.num_inliers) + " inliers within " + fmt(rin) +
                                                      " m (need " + std::to_string(cfg_.validation.min_inliers) + ")");
    if (r.inlier_ratio < cfg_.validation.min_inlier_ratio)
      return finish(FailureReason::LowInlierRatio, "inlier ratio " + fmt(r.inlier_ratio) + " below " +
                                                       fmt(cfg_.validation.min_inlier_ratio));
    if (refitted && static_cast<double>(r.hypothesis_inliers) <
                        cfg_.validation.min_uniqueness * static_cast<double>(refit_from_support))
      return finish(FailureReason::Ambiguous,
                    "the matches and the geometry disagree: a pose turned away from the matches' fits " +
                        fmt(r.refit_ratio) + " times as many points precisely, but only " +
                        std::to_string(r.hypothesis_inliers) + " matches back it against the replaced pose's " +
                        std::to_string(refit_from_support) + " (need a ratio >= " +
                        fmt(cfg_.validation.min_uniqueness) + "); the pose returned is the geometry's");
    if (static_cast<double>(r.hypothesis_inliers) <
        cfg_.validation.min_uniqueness * static_cast<double>(r.runner_up_inliers))
      return finish(FailureReason::Ambiguous,
                    "the pose is not unique: another hypothesis explains " + std::to_string(r.runner_up_inliers) +
                        " other matches against " + std::to_string(r.hypothesis_inliers) +
                        " (need a ratio >= " + fmt(cfg_.validation.min_uniqueness) +
                        "; symmetric or repetitive scene?)");
    if (!(min_eig >= cfg_.validation.min_information_eigenvalue))
      return finish(FailureReason::DegenerateGeometry,
                    "the overlap constrains the pose poorly (smallest normalized information eigenvalue " +
                        fmt(min_eig) + " < " + fmt(cfg_.validation.min_information_eigenvalue) + ")");
    if (!r.converged) return finish(FailureReason::NotConverged, "IGAR did not converge");

    // Slide check, on a pose that passed everything else: the pose translated along its overlap onto repeated
    // structure (a street's facades, shelves) and pulled in by ICP; a placement that aligns at least
    // max_slide_ratio as many points precisely, both of all the source points and of those facing along its slide,
    // means the geometry prefers, or does not rule out, another position: Ambiguous, pose kept. Either count alone
    // misleads: on all points the surfaces parallel to the slide fit at every shift and favour whichever placement
    // overlaps more; on the facing points alone a shift that lays one wall on another, with everything else off
    // the target, can win. The four best starts get ICP on an even subsample of at most 500 source points, 10
    // iterations a stage (wide capture, then the usual cap), and are ranked by their precise facing points in a
    // sample of at most 500; the counts that decide are the best one's on every point and every facing point. A
    // start that ICP brings back within 8 voxels and 15 deg of the pose has found the pose itself.
    if (cfg_.validation.verify_slides) {
      tc = Clock::now();
      const double res = cfg_.validation.precision_factor * v;
      const Cloud sub = even_subsample(src.points, 500);
      const int iters = std::max(1, std::min(10, cfg_.icp.iterations));
      int best_sub = -1, best_axis = 0;
      Eigen::Isometry3d best_T = Tf;
      const SlidePlan plan = slide_starts(src, tgt, Tf, rin, v, 4);
      const Cloud facing_sub[2] = {even_subsample(plan.facing[0], 500), even_subsample(plan.facing[1], 500)};
      for (const auto& st : plan.starts) {
        Eigen::Isometry3d Th = st.second;
        for (const double cap : {4.0, cfg_.icp.max_distance_factor}) {
          const IcpResult icp =
              point_to_plane_icp(sub, tgt.points, tgt.normals, *tgt.tree, Th, cap * v, iters, cfg_.icp.epsilon);
          if (icp.iterations > 0 && icp.T.matrix().allFinite()) Th = icp.T;
        }
        if (translation_error(Th, Tf) < 8.0 * v && rotation_error_deg(Th, Tf) < 15.0) continue;
        const int n = precise_points(facing_sub[st.first], tgt.points, tgt.normals, *tgt.tree, Th, v, res);
        if (n > best_sub) best_sub = n, best_T = Th, best_axis = st.first;
      }
      if (best_sub >= 0) {
        const Cloud& facing = plan.facing[best_axis];
        const int own_f = precise_points(facing, tgt.points, tgt.normals, *tgt.tree, Tf, v, res);
        const int n_f = precise_points(facing, tgt.points, tgt.normals, *tgt.tree, best_T, v, res);
        const int own = precise_points(src.points, tgt.points, tgt.normals, *tgt.tree, Tf, v, res);
        const int n = precise_points(src.points, tgt.points, tgt.normals, *tgt.tree, best_T, v, res);
        r.slide_ratio = std::min(static_cast<double>(n_f) / static_cast<double>(std::max(1, own_f)),
                                 static_cast<double>(n) / static_cast<double>(std::max(1, own)));
        if (r.slide_ratio >= cfg_.validation.max_slide_ratio) {
          r.timings.add("slide", seconds_since(tc));
          return finish(FailureReason::Ambiguous,
                        "repeated structure: a pose slid " + fmt(translation_error(best_T, Tf)) +
                            " m along the overlap aligns " + std::to_string(n) +
                            " points precisely against the pose's " +
                            std::to_string(own) + ", and " + std::to_string(n_f) + " of those facing along the slide " +
                            "against " + std::to_string(own_f) + " (lesser ratio " + fmt(r.slide_ratio) +
                            " >= validation.max_slide_ratio " + fmt(cfg_.validation.max_slide_ratio) + ")");
        }
      }
      r.timings.add("slide", seconds_since(tc));
    }

    // Symmetry check, on a pose that passed everything else: a turn of it that ICP settles close to its start and
    // that aligns nearly as many points precisely means the data do not decide between the two.
    if (cfg_.validation.verify_symmetry) {
      tc = Clock::now();
      const double res = cfg_.validation.precision_factor * v;
      const int own = precise_points(src.points, tgt.points, tgt.normals, *tgt.tree, Tf, v, res);
      // ICP on an even subsample of at most 500 source points, 10 iterations a stage (the turns only need pulling in;
      // the count that decides is on every point), and only for turns that already bring half the pose's overlap
      // within 4 voxels: on a scene no turn fits this skips every ICP run.
      const Cloud sub = even_subsample(src.points, 500);
      auto near_count = [&](const Eigen::Isometry3d& T) {
        const std::vector<int> nn = match_points(sub, *tgt.tree, T, 4.0 * v);
        return static_cast<int>(std::count_if(nn.begin(), nn.end(), [](int j) { return j >= 0; }));
      };
      const int own_near = near_count(Tf);
      const int iters = std::max(1, std::min(10, cfg_.icp.iterations));
      int best_n = 0, fit_n = 0;
      double best_deg = 0;
      Eigen::Isometry3d fit_T = Tf;
      for (const Eigen::Isometry3d& T0 : symmetry_turns(src.points, *tgt.tree, Tf, rin)) {
        if (2 * near_count(T0) < own_near) continue;
        // Wide capture first (4 voxels), then the usual cap. A turn that stays within 15 deg and 8 voxels of its
        // start is the pose's turned copy: fitting nearly as well, it makes the pose ambiguous. One that slides
        // further has found another alignment: when that is not the pose itself and fits clearly better (on a
        // small object, a few voxels across, the matches can agree on a wrong turn), it replaces the pose.
        Eigen::Isometry3d Th = T0;
        bool held = true;
        for (const double cap : {4.0, cfg_.icp.max_distance_factor}) {
          const IcpResult icp =
              point_to_plane_icp(sub, tgt.points, tgt.normals, *tgt.tree, Th, cap * v, iters, cfg_.icp.epsilon);
          if (icp.iterations > 0 && icp.T.matrix().allFinite()) Th = icp.T;
          held = held && stays_near(Th, T0, v);
        }
        if (!Th.matrix().allFinite() || stays_near(Th, Tf, v)) continue;
        const int n = precise_points(src.points, tgt.points, tgt.normals, *tgt.tree, Th, v, res);
        if (held && n > best_n) best_n = n, best_deg = rotation_error_deg(Th, Tf);
        if (n > fit_n) fit_n = n, fit_T = Th;
      }
      r.symmetry_ratio = static_cast<double>(best_n) / static_cast<double>(std::max(1, own));
      const double fit_ratio = static_cast<double>(fit_n) / static_cast<double>(std::max(1, own));
      if (!refitted) r.refit_ratio = fit_ratio;
      if (fit_n > 0 && fit_ratio >= cfg_.validation.min_precision_ratio) {
        if (refitted) {
          r.timings.add("symmetry", seconds_since(tc));
          return finish(FailureReason::Ambiguous,
                        "the geometry does not settle: the pose that replaced the matches' is bettered again by one "
                        "turned " + fmt(rotation_error_deg(fit_T, Tf)) + " deg (" + std::to_string(fit_n) +
                            " points aligned precisely against " + std::to_string(own) + ")");
        }
        // The turn's polish on every point, as the pose's own ICP; its support among the candidates then decides
        // validity against the replaced pose's (as for a half-turn), so the switch alone never makes it valid.
        const IcpResult icp = point_to_plane_icp(src.points, tgt.points, tgt.normals, *tgt.tree, fit_T,
                                                 cfg_.icp.max_distance_factor * v, std::max(1, cfg_.icp.iterations),
                                                 cfg_.icp.epsilon);
        if (icp.iterations > 0 && icp.T.matrix().allFinite() && stays_near(icp.T, fit_T, v)) fit_T = icp.T;
        refit_from_support = std::max(r.hypothesis_inliers,
                                      static_cast<std::size_t>(count_inliers(cand, Tf, sp.inlier_radius)));
        r.hypothesis_inliers = static_cast<std::size_t>(count_inliers(cand, fit_T, sp.inlier_radius));
        r.symmetry_ratio = 0.0;
        Tf = fit_T;
        refitted = true;
        r.timings.add("symmetry", seconds_since(tc));
        continue;
      }
      r.timings.add("symmetry", seconds_since(tc));
      if (r.symmetry_ratio >= cfg_.validation.max_symmetry_ratio)
        return finish(FailureReason::Ambiguous,
                      "the geometry is symmetric: a pose turned " + fmt(best_deg) + " deg aligns " +
                          std::to_string(best_n) + " points precisely against the pose's " + std::to_string(own) +
                          " (ratio " + fmt(r.symmetry_ratio) + " >= validation.max_symmetry_ratio " +
                          fmt(cfg_.validation.max_symmetry_ratio) + ")");
      // Short of replacing the pose, another alignment that fits the geometry at least as well still means the
      // geometry does not back the pose (the matches of a small, near-symmetric object agree on its turn).
      if (fit_n > 0 && fit_ratio >= cfg_.validation.max_refit_ratio)
        return finish(FailureReason::Ambiguous,
                      "the geometry prefers another pose: one turned " + fmt(rotation_error_deg(fit_T, Tf)) +
                          " deg aligns " + std::to_string(fit_n) + " points precisely against the pose's " +
                          std::to_string(own) + " (ratio " + fmt(fit_ratio) + " >= validation.max_refit_ratio " +
                          fmt(cfg_.validation.max_refit_ratio) + ")");
    }
    return finish(FailureReason::None, "ok");
  }
}

}  // namespace igasa
