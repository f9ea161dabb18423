#pragma once
/// @file model.hpp
/// @brief The igasa-v1 network (MODEL_SPEC sections 2-6): loaded once from a weights file, immutable, and
///        shareable across threads; forward() maps a (source, target) pair of clouds to per-cloud descriptors.

#include <cstddef>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "igasa/core/errors.hpp"
#include "igasa/core/types.hpp"
#include "igasa/model/config.hpp"
#include "igasa/nn/ops.hpp"
#include "igasa/nn/tensor.hpp"
#include "igasa/nn/weights.hpp"
#include "igasa/pipeline/preprocess.hpp"

namespace igasa {
namespace model {

/// @brief The input exceeds a cap (points, superpoints or workspace memory); the pipeline maps it to
///        FailureReason::TooManyPoints. The message names the cap and a way out (larger voxel, higher cap).
class TooManyPointsError : public Error {
 public:
  using Error::Error;
};

/// @brief Explicit caps checked before any large allocation of the forward pass.
struct ForwardLimits {
  std::size_t max_points = 200000;        ///< level-0 points per cloud after voxelization and the stride rule
  std::size_t max_superpoints = 10000;    ///< minor-level nodes per cloud (attention is quadratic in them)
  std::size_t max_workspace_bytes = std::size_t(4) << 30;  ///< estimated peak memory of the pass (bytes)
};

/// @brief Switches of the forward pass.
struct ForwardOptions {
  ForwardLimits limits;       ///< caps
  bool exact_gse = false;     ///< GSE by the exact formula instead of the look-up tables (slow; for tests)
  bool exact_rpe = false;     ///< RPE with P = Wp E + bp materialised instead of the folding rewrite (slow; tests)
  /// @note With both false (the default) E (N_m x N_m x d) is never stored: each block rebuilds E one row at a
  ///       time from the tables and folds it into its per-head bias while the row is in cache.
};

/// @brief Named intermediate tensors of one pass, with the keys of the PyTorch reference's `record`
///        ("src.E.0", "src.D.1", "src.F_skip", "src.hcla.X1", "src.gse.E", "src.blocks.0.self", "src.phi", ...).
using Trace = std::map<std::string, nn::Tensor>;

/// @brief Everything the pipeline needs about one cloud after the pass.
struct CloudFeatures {
  Pyramid pyramid;                     ///< levels 0..L-1 with conv/sub/up neighbour structures
  std::vector<int> primary_of_minor;   ///< u(i): nearest primary (level L-1) node of minor node i
  int minor_level = 2;                 ///< level of the matched nodes
  nn::Tensor phi;                      ///< (N_minor, coarse_dim) unit coarse descriptors of the minor nodes
  nn::Tensor delta;                    ///< (N_1, fine_dim) unit fine descriptors of the level-1 points
  /// (N_minor, 1) probability in [0, 1] that a minor node lies in the overlap (the optional overlap head; empty
  /// for a file without it)
  nn::Tensor overlap;
  /// @brief Minor node coordinates (m).
  const Cloud& minor_points() const { return pyramid.points[static_cast<std::size_t>(minor_level)]; }
  /// @brief Level-1 point coordinates (m).
  const Cloud& fine_points() const { return pyramid.points[1]; }
  /// @brief up_1: for each level-1 point its nearest level-2 node.
  const std::vector<int>& fine_to_minor() const { return pyramid.up[1]; }
};

/// @brief Result of Model::forward.
struct ForwardResult {
  CloudFeatures src;                 ///< PCL source (P)
  CloudFeatures tgt;                 ///< PCL target (Q)
  Timings timings;                   ///< seconds per stage: preprocess, backbone, hcla, gse, blocks, heads
  std::size_t workspace_bytes = 0;   ///< the estimate that was checked against the cap (bytes)
};

/// @brief One cloud after the per-cloud part of the pass (its pyramid, backbone, HCLA and GSE geometry): immutable,
///        and reusable with any partner cloud, e.g. a target registered against many sources (Model::encode_cloud).
class EncodedCloud;

/// @brief The pyramid an encoded cloud was built from.
const Pyramid& encoded_pyramid(const EncodedCloud& c);

/// @brief The igasa-v1 network with its weights (immutable after load; forward() is const and thread-safe).
class Model {
 public:
  /// @brief Loads and validates @p path (structure, version, checksum, config, every tensor's name and shape);
  ///        throws igasa::WeightsError (naming the file and listing all mismatches) or igasa::ConfigError.
  static std::shared_ptr<const Model> load(const std::string& path);
  /// @brief Builds the model from an opened file (same checks as load()).
  static std::shared_ptr<const Model> from_file(const nn::WeightsFile& file);
  /// @brief Every tensor the architecture of @p cfg has: name and shape, in a deterministic order.
  static std::vector<nn::ExpectedTensor> expected_tensors(const ModelConfig& cfg);

  /// @brief The configuration read from the file.
  const ModelConfig& config() const { return cfg_; }
  /// @brief The file's metadata (dataset, git sha, iterations, ...).
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  /// @brief Path the model was loaded from.
  const std::string& path() const { return path_; }
  /// @brief Tensor @p name (throws WeightsError when absent).
  const nn::Tensor& weight(const std::string& name) const;
  /// @brief Number of stored float parameters (frozen kernel points included).
  std::size_t parameter_count() const;

  /// @brief Level 0 of MODEL_SPEC 2.1: voxel grid at v0 then the max_points stride rule.
  Cloud level0(const Cloud& raw) const;
  /// @brief The section-2 preprocessing of a raw cloud (m): level 0, pyramid, neighbour lists, frames (lrf models).
  Pyramid preprocess(const Cloud& raw) const;
  /// @brief preprocess() of a cloud already voxelized at config().voxel_size (m), e.g. by the pipeline: the stride
  ///        rule, then the pyramid. Equal to preprocess(raw) when @p voxelized is voxel_downsample(raw, voxel_size).
  Pyramid preprocess_voxelized(const Cloud& voxelized) const;
  /// @brief The max_points stride rule (MODEL_SPEC 2.1) applied to voxelized level-0 points (m).
  Cloud stride_cap(Cloud voxelized) const;
  /// @brief Estimated peak bytes of forward_pyramids for these pyramids and options.
  std::size_t estimate_workspace_bytes(const Pyramid& src, const Pyramid& tgt,
                                       const ForwardOptions& opt = ForwardOptions()) const;
  /// @brief Throws TooManyPointsError when the pyramids break a cap of @p opt; returns the workspace estimate.
  std::size_t check_limits(const Pyramid& src, const Pyramid& tgt, const ForwardOptions& opt) const;

  /// @brief Full pass on raw clouds (m): preprocessing, backbone, HCLA, interaction blocks, heads.
  /// @param trace if not null, receives copies of the intermediate tensors (parity tests).
  ForwardResult forward(const Cloud& src, const Cloud& tgt, const ForwardOptions& opt = ForwardOptions(),
                        Trace* trace = nullptr) const;
  /// @brief Pass on prepared pyramids (e.g. the parity fixtures' own); same caps and outputs. An lrf model computes
  ///        the local frames (MODEL_SPEC 2.5) of a pyramid that has none, and checks the sizes of given ones.
  ForwardResult forward_pyramids(Pyramid src, Pyramid tgt, const ForwardOptions& opt = ForwardOptions(),
                                 Trace* trace = nullptr) const;
  /// @brief The per-cloud part of forward_pyramids on one pyramid (same checks and caps, the cloud counted alone):
  ///        what a cached target keeps across pairs.
  std::shared_ptr<const EncodedCloud> encode_cloud(Pyramid pyramid, const ForwardOptions& opt = ForwardOptions()) const;
  /// @brief encode_cloud of both clouds of a pair (caps checked for the pair), side by side with two threads.
  std::pair<std::shared_ptr<const EncodedCloud>, std::shared_ptr<const EncodedCloud>> encode_clouds(
      Pyramid src, Pyramid tgt, const ForwardOptions& opt = ForwardOptions()) const;
  /// @brief The pair part (interaction blocks, heads) on two encoded clouds; the result holds copies of their
  ///        pyramids. Bit for bit the result of forward_pyramids on the same pyramids; the timings cover this part.
  ForwardResult forward_encoded(const EncodedCloud& src, const EncodedCloud& tgt,
                                const ForwardOptions& opt = ForwardOptions()) const;

  Model(const Model&) = delete;
  Model& operator=(const Model&) = delete;
  /// @brief Releases the weights and tables.
  ~Model();

 private:
  Model() = default;
  void encode(EncodedCloud& c, const ForwardOptions& opt, Trace* trace, const std::string& prefix, Timings& t) const;
  void check_pyramid(Pyramid& pyr) const;
  nn::GseParams gse_params() const;
  void encode_into(EncodedCloud& c, const ForwardOptions& opt, Trace* trace, const char* prefix) const;
  void interact(const EncodedCloud* const cl[2], nn::Tensor x[2], const ForwardOptions& opt, Trace* trace, bool split,
                ForwardResult& res) const;

  ModelConfig cfg_;
  std::string path_;
  std::map<std::string, std::string> metadata_;
  std::map<std::string, nn::Tensor> w_;
  nn::GseTables gse_tables_;
};

/// @brief The max_points stride rule (MODEL_SPEC 2.1): indices floor(k (n-1)/(m-1) + 1/2), k < m, exactly.
std::vector<std::size_t> stride_indices(std::size_t n, std::size_t m);

}  // namespace model
}  // namespace igasa
