#pragma once
// Internal: a fast centroid voxel grid for fusing fragments (packed 64-bit keys sort several times faster than the
// general-purpose igasa::voxel_downsample on the ~0.5 M points of a fused sweep). Deterministic: ties by index.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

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

}  // namespace igasa::synth::detail
