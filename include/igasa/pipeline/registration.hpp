#pragma once
/// @file registration.hpp
/// @brief igasa::Pipeline: clouds in, RegistrationResult out. PCL-free; the PCL class is a thin layer over it.
///
/// Flow: units -> metres, drop NaN/Inf (and coordinates beyond 1e9 m) -> memory estimate vs limits -> voxel grid ->
/// per-cloud descriptors (each correspondence source) -> putative matches of each source -> T_init by
/// compatibility-graph seeding -> geometric top-k (S_geo) -> IGAR -> optional point-to-plane ICP -> validation;
/// with several sources (hybrid) that back end runs once per source and the valid (then larger-overlap) pose is
/// kept. Every data-dependent failure is a result with a reason.

#include <memory>
#include <string>
#include <vector>

#include "igasa/core/types.hpp"
#include "igasa/pipeline/config.hpp"
#include "igasa/pipeline/search.hpp"

namespace igasa {

/// @brief A cloud made ready for matching: voxelized points (m), normals, kd-tree, and its checks.
struct PreparedCloud {
  Cloud points;                          ///< voxelized points (m), in the order of the voxel keys
  std::vector<Eigen::Vector3f> normals;  ///< unit normals of @ref points (PCA, fixed sign convention)
  std::shared_ptr<const KdTree> tree;    ///< kd-tree over @ref points
  std::vector<int> representative;       ///< per voxel point: index (into the cloud given to prepare) of one member
  Cloud raw;                             ///< finite input points (|x| <= 1e9) in metres (the learned source voxelizes them)
  double voxel = 0.0;                    ///< voxel size used (m)
  std::size_t input_points = 0;          ///< points given, before dropping non-finite ones
  FailureReason reason = FailureReason::None;  ///< None when usable
  std::string message;                   ///< detail when not usable
};

/// @brief Per-cloud output of a correspondence source (features, pyramids...), cached by the PCL layer.
struct Descriptors {
  virtual ~Descriptors() = default;
};

/// @brief A pluggable producer of putative matches (FPFH, the learned network, ...).
class CorrespondenceSource {
 public:
  virtual ~CorrespondenceSource() = default;
  /// @brief Short name ("fpfh", "learned").
  virtual std::string name() const = 0;
  /// @brief Computes the per-cloud part (may be cached and reused across align calls). Thread-safe (const).
  virtual std::shared_ptr<const Descriptors> describe(const PreparedCloud& cloud, const RegistrationConfig& cfg,
                                                      Timings& timings) const = 0;
  /// @brief Putative matches between two described clouds (coordinates in each cloud's frame, m).
  /// @throws igasa::Error subclasses only for setup problems; data problems give an empty list.
  virtual PointMatches match(const PreparedCloud& src, const Descriptors& src_desc, const PreparedCloud& tgt,
                             const Descriptors& tgt_desc, const RegistrationConfig& cfg, Timings& timings) const = 0;
  /// @brief Whether matching these two described clouds would repeat an earlier source's work exactly (the
  ///        network's full pass on clouds its first pass saw whole): the pipeline then skips this source.
  virtual bool repeats_earlier(const Descriptors& /*src_desc*/, const Descriptors& /*tgt_desc*/) const {
    return false;
  }
  /// @brief Which pass of a source run in passes this is ("first pass on 1000 superpoints"; empty for a source
  ///        run once): it prefixes the message of an outcome listed among the alternatives.
  virtual std::string pass_note() const { return {}; }
  /// @brief Whether this pass's invalid result replaces an earlier pass's invalid one of the same source (a fuller
  ///        view of the clouds: yes; a pass that only tries to confirm a pose: no).
  virtual bool replaces_invalid_earlier() const { return true; }
};

/// @brief A cloud prepared and described by every source of a pipeline (immutable, shareable).
struct PreparedInput {
  PreparedCloud cloud;                                   ///< voxelized cloud and its checks
  /// one per source (null: the cloud or that source failed, or, with reason None, it is described on demand:
  /// hybrid_fallback's later sources)
  std::vector<std::shared_ptr<const Descriptors>> desc;
  /// one per source when desc is: why that source could not describe the cloud (reason None: it could)
  std::vector<std::pair<FailureReason, std::string>> desc_failure;
  Timings timings;                                       ///< time spent preparing and describing
};

/// @brief The registration pipeline: one config, one or more correspondence sources. Immutable and thread-safe.
class Pipeline {
 public:
  /// @brief Builds a pipeline; throws ConfigError when the config is invalid or no source is given.
  Pipeline(RegistrationConfig cfg, std::vector<std::shared_ptr<const CorrespondenceSource>> sources);

  /// @brief The configuration in use.
  const RegistrationConfig& config() const { return cfg_; }
  /// @brief The correspondence sources in use.
  const std::vector<std::shared_ptr<const CorrespondenceSource>>& sources() const { return sources_; }

  /// @brief Converts @p cloud (in config units) to metres, voxelizes, checks and describes it.
  std::shared_ptr<const PreparedInput> prepare(const Cloud& cloud) const;

  /// @brief Registers two clouds given in config units; @p guess (units) pre-transforms the source and is composed
  ///        into the result, which maps the original source into the target frame.
  RegistrationResult align(const Cloud& source, const Cloud& target,
                           const Eigen::Isometry3d& guess = Eigen::Isometry3d::Identity()) const;

  /// @brief Registers two prepared inputs (the source already under any guess). Result in metres.
  RegistrationResult align_prepared(const PreparedInput& source, const PreparedInput& target) const;

 private:
  /// hybrid with hybrid_fallback: the sources after the first run only when its result is not valid
  bool fallback() const { return cfg_.hybrid_fallback && sources_.size() > 1; }
  /// Consistency seeding, top-k, IGAR, ICP and validation of one candidate set; fills @p r (pose, counts, reason).
  void solve(PointMatches matches, const PreparedCloud& src, const PreparedCloud& tgt, RegistrationResult& r) const;

  RegistrationConfig cfg_;
  std::vector<std::shared_ptr<const CorrespondenceSource>> sources_;
};

/// @brief Scales the translation of a metre-frame pose into input units (divide by metres-per-unit).
Eigen::Isometry3d to_units(const Eigen::Isometry3d& T_m, double metres_per_unit);
/// @brief Scales the translation of a pose in input units into metres.
Eigen::Isometry3d to_metres(const Eigen::Isometry3d& T_u, double metres_per_unit);

}  // namespace igasa
