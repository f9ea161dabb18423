#pragma once
// Internal: a fast centroid voxel grid for fusing fragments (packed 64-bit keys sort several times faster than the
// general-purpose igasa::voxel_downsample on the ~0.5 M points of a fused sweep). Deterministic: ties by index.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Eigenvalues>

#include "igasa/core/types.hpp"

namespace igasa::synth::detail {

/// Centroids of the occupied voxels of size @p voxel (m), in ascending packed-key order. Coordinates must lie within
/// +-2^20 voxels of the origin (+-15 km at 1.5 cm); farther points are clamped into the border voxels.
inline Cloud voxel_centroids(const Cloud& in, double voxel) {
  Cloud out;
  if (in.empty() || !(voxel > 0.0)) return out;
  constexpr std::int64_t kHalf = std::int64_t(1) << 20, kMax = (std::int64_t(1) << 21) - 1;
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keys;
  keys.reserve(in.size());
  const double inv = 1.0 / voxel;
  for (std::size_t i = 0; i < in.size(); ++i) {
    const auto& p = in[i];
    if (!p.allFinite()) continue;
    std::uint64_t k = 0;
    for (int d = 0; d < 3; ++d) {
      const double f = std::floor(static_cast<double>(p[d]) * inv);
      const std::int64_t q = std::clamp(static_cast<std::int64_t>(std::clamp(f, -2.0e6, 2.0e6)) + kHalf, std::int64_t(0), kMax);
      k = (k << 21) | static_cast<std::uint64_t>(q);
    }
    keys.emplace_back(k, static_cast<std::uint32_t>(i));
  }
  std::sort(keys.begin(), keys.end());
  std::size_t s = 0;
  while (s < keys.size()) {
    std::size_t e = s;
    Eigen::Vector3d acc = Eigen::Vector3d::Zero();
    while (e < keys.size() && keys[e].first == keys[s].first) acc += in[keys[e++].second].cast<double>();
    out.push_back((acc / static_cast<double>(e - s)).cast<float>());
    s = e;
  }
  return out;
}

/// Each point of @p in moved onto the least-squares plane of its neighbours within @p radius (m; itself included;
/// fewer than 5 neighbours: left where it is). A TSDF fusion averages the frames' depths along the surface normal
/// into one smooth surface; a centroid grid keeps their spread (noise and drift between frames) as thickness.
/// Deterministic: neighbours are gathered from a hash grid of cell @p radius and summed in index order.
inline Cloud plane_smooth(const Cloud& in, double radius) {
  if (in.empty() || !(radius > 0.0)) return in;
  const double inv = 1.0 / radius, r2 = radius * radius;
  auto cell = [&](const Eigen::Vector3f& p, int d) { return static_cast<std::int64_t>(std::floor(p[d] * inv)); };
  auto pack = [](std::int64_t x, std::int64_t y, std::int64_t z) {
    constexpr std::int64_t kHalf = std::int64_t(1) << 20, kMax = (std::int64_t(1) << 21) - 1;
    auto c = [&](std::int64_t q) { return static_cast<std::uint64_t>(std::clamp(q + kHalf, std::int64_t(0), kMax)); };
    return (c(x) << 42) | (c(y) << 21) | c(z);
  };
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keys(in.size());
  for (std::size_t i = 0; i < in.size(); ++i)
    keys[i] = {pack(cell(in[i], 0), cell(in[i], 1), cell(in[i], 2)), static_cast<std::uint32_t>(i)};
  std::sort(keys.begin(), keys.end());
  auto range = [&](std::uint64_t k) {
    auto lo = std::lower_bound(keys.begin(), keys.end(), std::make_pair(k, std::uint32_t(0)));
    auto hi = lo;
    while (hi != keys.end() && hi->first == k) ++hi;
    return std::make_pair(lo, hi);
  };
  Cloud out(in.size());
#pragma omp parallel for schedule(static)
  for (std::int64_t ii = 0; ii < static_cast<std::int64_t>(in.size()); ++ii) {
    const std::size_t i = static_cast<std::size_t>(ii);
    const Eigen::Vector3f& p = in[i];
    const std::int64_t cx = cell(p, 0), cy = cell(p, 1), cz = cell(p, 2);
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    Eigen::Matrix3d sq = Eigen::Matrix3d::Zero();
    int n = 0;
    for (std::int64_t dx = -1; dx <= 1; ++dx)
      for (std::int64_t dy = -1; dy <= 1; ++dy)
        for (std::int64_t dz = -1; dz <= 1; ++dz) {
          const auto rg = range(pack(cx + dx, cy + dy, cz + dz));
          for (auto it = rg.first; it != rg.second; ++it) {
            const Eigen::Vector3d q = in[it->second].cast<double>();
            const Eigen::Vector3d d = q - p.cast<double>();
            if (d.squaredNorm() > r2) continue;
            sum += d;  // relative to p: keeps the covariance well conditioned far from the origin
            sq += d * d.transpose();
            ++n;
          }
        }
    if (n < 5) {
      out[i] = p;
      continue;
    }
    const Eigen::Vector3d mean = sum / n;
    const Eigen::Matrix3d cov = sq / n - mean * mean.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    const Eigen::Vector3d nrm = es.eigenvectors().col(0);
    // p sits at the origin of the relative frame: move it along the normal onto the plane through the mean.
    out[i] = (p.cast<double>() + nrm * nrm.dot(mean)).cast<float>();
  }
  return out;
}

}  // namespace igasa::synth::detail
