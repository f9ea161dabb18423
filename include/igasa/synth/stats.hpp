#pragma once
/// @file stats.hpp
/// @brief Cheap realism measures of a fragment, to compare synthetic with real scans (SYNTHETIC_DATA.md targets).

#include <Eigen/Core>

#include <cstddef>
#include <vector>

#include "igasa/core/types.hpp"

namespace igasa::synth {

/// @brief Geometry statistics of one cloud after voxelization.
struct RealismStats {
  std::size_t points = 0;           ///< input points
  std::size_t points_at_voxel = 0;  ///< points after the voxel grid
  Eigen::Vector3f extent = Eigen::Vector3f::Zero();  ///< 5-95 % percentile extent per axis of the cloud's frame (m)
  /// 5-95 % percentile extent along the principal axes, largest first (m): unlike `extent` it does not depend on
  /// the frame the cloud is stored in (3DMatch fragments are in a camera frame, z = depth; ours are upright).
  Eigen::Vector3f principal_extent = Eigen::Vector3f::Zero();
  double planar_fraction = 0.0;     ///< share of points with planarity (l2 - l3) / l1 > 0.9 (l1 >= l2 >= l3)
  double linear_fraction = 0.0;     ///< share of points with linearity (l1 - l2) / l1 > 0.9
  double mean_curvature = 0.0;      ///< mean surface variation l3 / (l1 + l2 + l3)
  std::vector<double> curvature_hist;  ///< normalised histogram of surface variation over [0, 1/3]
  std::vector<double> plane_shares;    ///< shares of the points on the 3 largest planes (greedy RANSAC, 3 cm)
  /// Fine-scale roughness: 25th and 50th percentile of the out-of-plane spread sqrt(l3 / n) of the neighbourhoods
  /// within @ref kRoughnessRadius (m). Real 3DMatch fragments (TSDF surfaces) are smoother than a centroid-fused
  /// stack of noisy depth frames at this scale.
  double roughness_p25 = 0.0;
  double roughness_p50 = 0.0;  ///< see roughness_p25 (m)
};

/// @brief Neighbourhood radius of RealismStats::roughness_p25 / p50 (m).
constexpr double kRoughnessRadius = 0.06;

/// @brief Statistics of @p cloud at @p voxel (m), PCA over neighbours within @p radius (m; at least 6 neighbours).
RealismStats realism_stats(const Cloud& cloud, double voxel = 0.025, double radius = 0.1, int bins = 20);

/// @brief Shares of @p cloud's points on its @p planes largest planes, found one after another by seeded RANSAC
///        (@p iterations samples each, points within @p tolerance m; each plane's points are removed before the
///        next). A room fragment dominated by bare floor and walls scores high: real 3DMatch fragments put
///        0.20-0.28 of their points on the largest plane. Deterministic (fixed seed, serial).
std::vector<double> plane_shares(const Cloud& cloud, int planes = 3, double tolerance = 0.03, int iterations = 300);

/// @brief Total-variation distance of two normalised histograms (0 = equal, 1 = disjoint).
double histogram_distance(const std::vector<double>& a, const std::vector<double>& b);

}  // namespace igasa::synth
