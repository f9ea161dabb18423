#pragma once
/// @file consistency.hpp
/// @brief The geometric-consistency back end: T_init by compatibility-graph seeding (ARCHITECTURE.md section 7.3,
///        decision 8) and the paper's geometric top-k by S_geo = exp(-|R p + t - q|^2 / sigma^2).

#include <vector>

#include "igasa/core/types.hpp"

namespace igasa {

/// @brief Parameters of compatibility-graph seeding, all lengths in metres.
struct SeedingParams {
  double sigma_cg = 0.15;       ///< soft compatibility scale: beta = max(0, 1 - (d_p - d_q)^2 / sigma^2)
  double inlier_radius = 0.10;  ///< hard compatibility |d_p - d_q| < r, and the hypothesis inlier radius
  int num_seeds = 128;          ///< seeds kept after non-maximum suppression
  int seed_k = 64;              ///< partners grown per seed by second-order compatibility
  double nms_radius = 0.10;     ///< seeds must be the best-scored candidate within this source-space radius
  int max_candidates = 5000;    ///< highest-weight candidates kept (the graph is O(n^2))
  int power_iterations = 20;    ///< iterations for the leading eigenvector of the compatibility matrix
};

/// @brief Best rigid hypothesis found by seeding.
struct Hypothesis {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();  ///< target-from-source pose (m)
  int inliers = 0;      ///< candidates within inlier_radius under T
  bool ok = false;      ///< false when fewer than 3 usable candidates or no seed gave a pose
  int num_used = 0;     ///< candidates that entered the graph (after the cap)
  int runner_up = 0;    ///< inliers of the best hypothesis sharing under half its inliers with the winner (0 if none)
};

/// @brief Indices of the at most @p max_n highest-weight matches with finite points and weight (ties by the lower
///        index), in input order: the cap every quadratic pass over candidates applies.
std::vector<int> top_weighted(const PointMatches& matches, int max_n);

/// @brief Builds the compatibility graph over @p matches, grows seeds by second-order compatibility, fits each
///        seed's consensus set by weighted SVD, and returns the hypothesis with the most inliers (refit on them).
///        Deterministic: every tie is broken by the lower candidate index, whatever the thread count.
Hypothesis estimate_initial_pose(const PointMatches& matches, const SeedingParams& params);

/// @brief The paper's geometric top-k: keeps the @p k matches with the highest S_geo under @p T (ties by index),
///        dropping those with S_geo < @p min_score; each kept match's weight is multiplied by its S_geo when
///        @p reweight is true.
PointMatches geometric_topk(const PointMatches& matches, const Eigen::Isometry3d& T, double sigma, int k,
                            double min_score, bool reweight = false);

/// @brief Number of matches with |T p - q| < radius (m).
int count_inliers(const PointMatches& matches, const Eigen::Isometry3d& T, double radius);

}  // namespace igasa
