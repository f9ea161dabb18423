#pragma once
/// @file config.hpp
/// @brief RegistrationConfig: every knob of the pipeline with its unit and default, plus YAML I/O.
///
/// Distances given as "factor" are multiples of the voxel size, so one config serves data at any scale once
/// the voxel size is right. The defaults are the measured ones of ARCHITECTURE.md decision 8.

#include <cstdint>
#include <string>

namespace igasa {

/// @brief Which correspondence source feeds the consistency back end.
enum class FeatureMode { Fpfh, Learned, Hybrid };

/// @brief "fpfh", "learned" or "hybrid".
const char* to_string(FeatureMode m);
/// @brief Parses "fpfh" | "learned" | "hybrid"; throws ConfigError otherwise.
FeatureMode parse_feature_mode(const std::string& s);

/// @brief FPFH correspondence source (PCL FPFHEstimationOMP on the voxelized clouds).
struct FpfhConfig {
  double normal_radius_factor = 2.0;   ///< normal estimation radius, in voxels
  double feature_radius_factor = 5.0;  ///< FPFH support radius, in voxels
  std::string matching = "union";     ///< "mutual" (both ways nearest), "forward" (source -> target) or "union" (either way)
  double ratio = 1.0;                  ///< Lowe ratio test on feature distances (1 = off)
  int max_candidates = 5000;           ///< cap on candidates (best feature distance first)
};

/// @brief Learned correspondence source: how coarse (superpoint) pairs are chosen for fine matching.
struct LearnedConfig {
  /// coarse pairs kept by dual-softmax score P = softmax_row(S / t) * softmax_col(S / t) over the cosine matrix S
  /// (the quantity the coarse loss trains); 0 = every node's nearest both ways, unranked (the default: K = 128
  /// raised the inlier ratio 2.5x on the gate's pairs but registered no more of them, see training/LOG.md)
  int coarse_topk = 0;
  double coarse_temperature = 0.1;  ///< t of that dual softmax (unitless; the training loss's ds_temperature)
  /// weights with an overlap head only: keep the coarse pairs whose two nodes both have an overlap probability
  /// >= this (unitless, [0, 1]; 0 = keep all, and a file without the head ignores it); all pairs stay when fewer
  /// than 3 would
  double overlap_threshold = 0.0;
  /// superpoints per cloud of a first, cheaper pass of the network on a cloud larger than that (cropped to its
  /// central region, as limits.learned_max_superpoints does); the pass at limits.learned_max_superpoints runs
  /// only when that pose is not valid. 0 = off (one pass). Attention is O(N^2): 1000 of 1500 halves an outdoor
  /// sweep's time (outdoor_lidar.yaml, training/LOG.md session 23)
  int first_pass_superpoints = 0;
  /// a last pass of the network at this many times its voxel (unitless, 0 = off, else > 1) when the pass at
  /// limits.learned_max_superpoints cropped a cloud and its pose is not valid: more of each scan at a coarser
  /// geometry instead of each scan's central region (the crops of two scans taken apart may barely overlap).
  /// At 2 the outdoor gate registered 67 of 67 runs instead of 65 (valid 65 vs 62, none wrong); it never ran on
  /// the indoor gate's fragments, which are not cropped (training/LOG.md session 24)
  double coarse_pass_factor = 2.0;
  /// re-posed copies of each cloud the network also describes (0 = off, at most 16): each copy is turned by a
  /// fixed rotation and voxelized again, and every descriptor becomes the normalized mean over the copies (costs
  /// that many more network passes)
  int ensemble = 0;
  /// a last pass of the network with this many re-posed copies (as `ensemble`; 0 = off, at most 16), run only
  /// when the earlier passes give no valid pose; when it is not valid either, the earlier pass's result is kept,
  /// so it can add confirmed poses but never replaces one
  int ensemble_pass = 0;
};

/// @brief Compatibility-graph seeding (T_init) and the paper's geometric top-k.
struct ConsistencyConfig {
  double sigma_factor = 3.0;     ///< compatibility scale sigma_cg, in voxels
  double inlier_factor = 2.0;    ///< inlier radius for hypothesis scoring and SC2 hard compatibility, in voxels
  int num_seeds = 128;           ///< seeds kept after non-maximum suppression
  int seed_k = 64;               ///< partners grown per seed by second-order compatibility
  double nms_radius_factor = 2.0;  ///< spatial radius of seed non-maximum suppression, in voxels
  int max_candidates = 5000;     ///< hard cap on candidates entering the O(n^2) graph
  int top_k = 1000;              ///< geometric top-k: pairs kept by S_geo
  double min_sgeo = 0.018315638888734;  ///< S_geo threshold (exp(-4)): pairs below are dropped
};

/// @brief IGAR: iterative geometry-aware weighted SVD (paper section IGAR).
struct IgarConfig {
  int iterations = 5;            ///< N, maximum iterations
  double sigma_factor = 1.0;     ///< weight scale sigma, in voxels: w = exp(-r^2/sigma^2)
  double tau_factor = 2.0;       ///< hard cut tau, in voxels: w = 0 for r >= tau
  double epsilon = 1e-6;         ///< stop when |dR|_F and |dt| (m) are below this
  bool use_prior_weights = true; ///< multiply by each correspondence's prior weight
};

/// @brief Optional final point-to-plane ICP on the voxelized clouds.
struct IcpConfig {
  bool enabled = true;           ///< run it after IGAR
  int iterations = 30;           ///< maximum iterations
  double max_distance_factor = 2.0;  ///< correspondence distance cap, in voxels
  double epsilon = 1e-6;         ///< stop when the update (rad, m) is below this
};

/// @brief Validation: when is a pose trusted.
struct ValidationConfig {
  int min_inliers = 10;          ///< minimum candidates within inlier radius under the final pose
  double min_inlier_ratio = 0.02;  ///< minimum inliers / candidates
  double inlier_factor = 2.0;    ///< inlier radius, in voxels
  double min_uniqueness = 1.5;   ///< T_init's inliers over those of the best hypothesis explaining other matches
  double min_information_eigenvalue = 1e-3;  ///< smallest eigenvalue of the scale-free 6x6 information matrix (unitless)
  /// When the seeding was contested, test half-turns of the pose about axes of its overlap (rotation-invariant
  /// descriptors confuse a surface with its turned copy) and keep one that aligns clearly more points precisely.
  bool verify_half_turns = true;
  /// Also test the half-turns of an uncontested pose whose seeding inliers are under this fraction of the
  /// candidates (0 = contested seedings only): a few percent of matches can agree on a turned copy by chance.
  double half_turn_below_ratio = 0.05;
  double precision_factor = 0.2;  ///< "precisely aligned": point-to-plane residual below this many voxels
  double min_precision_ratio = 1.5;  ///< precise points a half-turn or a turn needs, over the pose's, to replace it
  /// Before accepting a pose, turn it about the three principal axes of its overlap by 90, 120, 180, 240 and 270 deg
  /// and let ICP pull each turn in: when one fits the geometry nearly as precisely as the pose (a symmetric
  /// object), the pose is not determined by the data and the result is Ambiguous. A turn that ICP settles on some
  /// other alignment (not the pose) with min_precision_ratio as many precise points replaces the pose, whose
  /// support among the candidates then decides validity (the matches of a small object can agree on a wrong turn).
  /// Off by default (up to 30 ICP runs, about a second on room-size clouds); config/object.yaml turns it on.
  bool verify_symmetry = false;
  double max_symmetry_ratio = 0.8;  ///< precise points of the best turn over the pose's from which it is ambiguous
  /// precise points of a turn that ICP settled on another alignment, over the pose's, from which the result is
  /// ambiguous (below min_precision_ratio; from it the turn replaces the pose): the geometry prefers another pose
  double max_refit_ratio = 1.0;
  /// Before accepting a pose, slide it along the two longest axes of its overlap (every 4 voxels, as far as the
  /// clouds overlap) and let ICP pull the best-fitting shifts in: when one aligns at least max_slide_ratio as many
  /// points precisely as the pose, both of all its points and of those facing along the slide, the pose sits on
  /// repeated structure (a street's facades, shelves) and the result is Ambiguous. Up to 4 subsampled ICP runs.
  bool verify_slides = true;
  /// the lesser of the two precise-point ratios (slid placement over pose) from which the result is ambiguous
  double max_slide_ratio = 1.0;
};

/// @brief Hard caps against runaway memory and time.
struct LimitsConfig {
  long long max_input_points = 20000000;  ///< per cloud, raw input; above it fail with TooManyPoints
  long long max_voxel_points = 200000;    ///< per cloud after voxelization; above it fail with TooManyPoints
  double max_memory_mb = 4096.0;          ///< estimated working memory cap (MiB)
  /// minor-level nodes (superpoints) per cloud the network attends over (its attention is quadratic in them, and
  /// it was trained on crops of about 300-1000): a cloud with more is cropped, for the learned path only, to the
  /// region around its median point that has this many. 0 = never crop.
  long long learned_max_superpoints = 1500;
};

/// @brief The whole configuration of one registration pipeline.
struct RegistrationConfig {
  std::string units = "m";       ///< unit of the input coordinates: "m", "cm" or "mm"
  double voxel_size = 0.05;      ///< voxel size in metres (0 = take it from the weights file or auto)
  /// correspondence source; hybrid runs the learned and the FPFH matches through the back end and keeps the better
  FeatureMode features = FeatureMode::Hybrid;
  std::string weights;           ///< weights file (empty: the shipped model for voxel_size, default_weights_path)
  int num_threads = 0;           ///< OpenMP threads (0 = all available)
  std::uint64_t seed = 42;       ///< seed of every sampling step (results do not depend on thread count)
  /// run the learned model at voxel_size instead of the voxel stored in the weights: clouds are scaled by
  /// (model voxel / voxel_size) before the network and its matches scaled back (the network is scale-covariant)
  bool allow_geometry_override = false;
  /// hybrid: run FPFH only when the learned result is not valid (false: always run both and keep the better);
  /// on every gate pair where the learned pose was valid, running both gave the same success (training/LOG.md)
  bool hybrid_fallback = true;
  FpfhConfig fpfh;
  LearnedConfig learned;
  ConsistencyConfig consistency;
  IgarConfig igar;
  IcpConfig icp;
  ValidationConfig validation;
  LimitsConfig limits;

  /// @brief Metres per input unit (1, 0.01 or 0.001); throws ConfigError for an unknown unit.
  double input_scale() const;
  /// @brief Throws ConfigError naming the first out-of-range value.
  void validate() const;
};

/// @brief Reads a YAML file over the defaults; unknown keys and wrong types throw ConfigError naming the key.
/// A bare name that is not a file in the working directory names a shipped preset (shipped_config_path):
/// "object", "indoor_rgbd", "outdoor_lidar".
RegistrationConfig load_config(const std::string& yaml_path_or_preset);
/// @brief Path of the shipped preset @p name (".yaml" added when missing): $IGASA_CONFIG_DIR, else the installed
/// share/igasa/config, else the source tree's config/ (the file need not exist).
std::string shipped_config_path(const std::string& name);
/// @brief Parses YAML text over @p base (same rules as load_config).
RegistrationConfig parse_config(const std::string& yaml_text, const RegistrationConfig& base = {});
/// @brief The effective configuration as YAML text (every key, with its value).
std::string dump_config(const RegistrationConfig& cfg);

}  // namespace igasa
