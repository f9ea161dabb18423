#pragma once
/// @file icp.hpp
/// @brief Point-to-plane ICP used as the optional last refinement, and the information matrix used by validation.

#include "igasa/core/types.hpp"
#include "igasa/pipeline/search.hpp"

namespace igasa {

/// @brief Outcome of point-to-plane ICP.
struct IcpResult {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();  ///< target-from-source pose (m)
  int iterations = 0;      ///< iterations run
  bool converged = false;  ///< the update fell below epsilon
  int correspondences = 0; ///< source points matched within max_distance in the last iteration
  double rmse = 0.0;       ///< RMS point-to-plane residual of those matches (m)
};

/// @brief Gauss-Newton point-to-plane ICP from @p T0 with nearest-neighbour matches closer than @p max_distance (m).
IcpResult point_to_plane_icp(const Cloud& src, const Cloud& tgt, const std::vector<Eigen::Vector3f>& tgt_normals,
                             const KdTree& tgt_tree, const Eigen::Isometry3d& T0, double max_distance,
                             int iterations, double epsilon);

/// @brief Point-to-plane information matrix (rotation, translation) of the source points that have a target point
///        within @p max_distance under @p T, normalised to be scale-free: rotations are measured in units of the
///        overlap's RMS radius and the sum is divided by the number of matches. Its smallest eigenvalue tends to 0
///        for a plane or a line. @p num_matches receives the number of matched points.
Eigen::Matrix<double, 6, 6> normalized_information(const Cloud& src, const Cloud& tgt,
                                                   const std::vector<Eigen::Vector3f>& tgt_normals,
                                                   const KdTree& tgt_tree, const Eigen::Isometry3d& T,
                                                   double max_distance, int* num_matches = nullptr);

/// @brief For each source point under @p T, the index of its nearest target point when closer than @p max_d (m),
///        else -1. Parallel; every slot is written once, so the result does not depend on the thread count.
std::vector<int> match_points(const Cloud& src, const KdTree& tree, const Eigen::Isometry3d& T, double max_d);

/// @brief Source points that lie precisely on the target surface under @p T: the nearest target point is closer
///        than @p max_distance (m) and the point-to-plane residual is below @p max_plane_residual (m). A true
///        alignment of two scans is precise where they overlap; a wrong one that superimposes surfaces is looser.
int precise_points(const Cloud& src, const Cloud& tgt, const std::vector<Eigen::Vector3f>& tgt_normals,
                   const KdTree& tgt_tree, const Eigen::Isometry3d& T, double max_distance, double max_plane_residual);

}  // namespace igasa
