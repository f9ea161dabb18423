#pragma once
/// @file types.hpp
/// @brief Plain value types shared by every stage: clouds, correspondences, results.

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstddef>
#include <string>
#include <utility>
#include <vector>

namespace igasa {

/// @brief A point cloud as plain coordinates (metres after unit scaling).
using Cloud = std::vector<Eigen::Vector3f>;

/// @brief One putative match: index into the source cloud, index into the target cloud, weight (unitless, >= 0).
struct Correspondence {
  int src = 0;         ///< index into the (voxelized) source points
  int tgt = 0;         ///< index into the (voxelized) target points
  float weight = 1.f;  ///< prior confidence in [0, 1]
};

/// @brief A list of putative matches.
using Correspondences = std::vector<Correspondence>;

/// @brief A putative match given by coordinates (m), the currency between correspondence sources and the back end.
struct PointMatch {
  Eigen::Vector3f p = Eigen::Vector3f::Zero();  ///< source point (source frame, m)
  Eigen::Vector3f q = Eigen::Vector3f::Zero();  ///< target point (target frame, m)
  float weight = 1.f;                           ///< prior confidence in [0, 1]
};

/// @brief A list of coordinate matches.
using PointMatches = std::vector<PointMatch>;

/// @brief Why a registration is not valid (None when it is).
enum class FailureReason {
  None,                   ///< valid result
  EmptyInput,             ///< a cloud has no points
  NonFinite,              ///< NaN/Inf coordinates only, or a non-finite result
  TooFewPoints,           ///< fewer points than the pipeline needs after voxelization
  DegenerateGeometry,     ///< points on a line or a plane, or an ill-conditioned solution
  ScaleMismatch,          ///< the data do not suit the voxel: another unit than configured (mm with a metre config), or too small to check a pose at it
  TooFewCorrespondences,  ///< the feature stage produced too few candidate matches
  LowInlierRatio,         ///< too few candidates agree with the final pose
  TooFewInliers,          ///< fewer inliers than the configured minimum
  Ambiguous,              ///< another, different pose is supported almost as well (symmetric/repetitive scene)
  NotConverged,           ///< the refinement did not reach its tolerance
  TooManyPoints,          ///< input exceeds a configured cap (points or memory)
  ModelError,             ///< the learned model could not run on this input
};

/// @brief Short stable name of a failure reason ("none", "too_few_inliers", ...).
const char* to_string(FailureReason r);

/// @brief Wall-clock seconds spent per pipeline stage, in execution order.
struct Timings {
  std::vector<std::pair<std::string, double>> stages;  ///< (stage name, seconds)
  double total_s = 0.0;                                ///< whole align() call, seconds
  /// @brief Adds @p seconds to stage @p name (created at the end if new).
  void add(const std::string& name, double seconds);
  /// @brief Seconds recorded for stage @p name (0 when absent).
  double get(const std::string& name) const;
};

/// @brief What a correspondence source that was not chosen gave (hybrid mode keeps the other sources' outcomes).
struct AlternativeResult {
  std::string source;                   ///< the source's name ("fpfh", "learned")
  bool valid = false;                   ///< its pose passed validation
  FailureReason reason = FailureReason::NotConverged;  ///< why not valid
  std::string message;                  ///< human-readable detail of @ref reason
  double overlap = 0.0;                 ///< its estimated overlap (fraction of voxelized source points)
  double inlier_ratio = 0.0;            ///< its inliers / its candidates
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();  ///< its pose (m)
};

/// @brief Everything a registration call returns.
struct RegistrationResult {
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();  ///< maps source points into the target frame (m)
  bool converged = false;          ///< the refinement loop reached its tolerance or its iteration count with support
  bool valid = false;              ///< the pose passed every validation check (trust it only when true)
  FailureReason reason = FailureReason::NotConverged;  ///< why not valid
  std::string message;             ///< human-readable detail of @ref reason
  std::size_t iterations = 0;      ///< refinement iterations run
  std::size_t num_candidates = 0;  ///< putative correspondences given to the consistency stage
  std::size_t num_inliers = 0;     ///< candidates within the inlier radius under the final pose
  double inlier_ratio = 0.0;       ///< num_inliers / num_candidates
  double mean_inlier_residual = 0.0;  ///< mean distance of inlier candidates under the final pose (m)
  std::size_t hypothesis_inliers = 0;  ///< inliers of the best seeding hypothesis (T_init)
  std::size_t runner_up_inliers = 0;   ///< inliers of the best hypothesis explaining a different set of matches
  /// precisely aligned points of the best half-turn of the pose over the pose's own (validation.verify_half_turns;
  /// 0 = not tested); above min_precision_ratio the half-turn replaced the pose
  double half_turn_ratio = 0.0;
  /// precisely aligned points of the best symmetric turn of the final pose over the pose's own
  /// (validation.verify_symmetry; 0 = not tested, or no turn fitted); from max_symmetry_ratio on it is Ambiguous
  double symmetry_ratio = 0.0;
  /// precisely aligned points of the best turn of the matches' pose that ICP settled on another alignment, over
  /// that pose's (validation.verify_symmetry; 0 = none found); from min_precision_ratio on it replaced the pose
  double refit_ratio = 0.0;
  /// precisely aligned points of the best placement of the final pose slid along its overlap over the pose's own,
  /// the lesser of the ratios on all points and on those facing along the slide (validation.verify_slides; 0 = not
  /// tested, or no slide fitted); from max_slide_ratio on it is Ambiguous
  double slide_ratio = 0.0;
  double overlap = 0.0;            ///< fraction of voxelized source points with a target point within the inlier radius
  double voxel_size = 0.0;         ///< voxel size actually used (m)
  std::size_t num_source_points = 0;  ///< voxelized source points
  std::size_t num_target_points = 0;  ///< voxelized target points
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();  ///< point-to-point information matrix (rot, trans)
  Correspondences inliers;         ///< final inlier correspondences (indices into the voxelized clouds)
  PointMatches candidates;         ///< the putative matches that gave the pose (source frame under the guess, m)
  std::string features;            ///< feature mode ("fpfh", "learned", "hybrid")
  std::string source;              ///< the correspondence source whose matches gave the pose ("fpfh", "learned")
  std::vector<AlternativeResult> alternatives;  ///< hybrid: the other sources' outcomes (not chosen)
  Timings timings;                 ///< per-stage wall-clock times
};

}  // namespace igasa
