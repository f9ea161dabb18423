#pragma once
/// @file config.hpp
/// @brief The igasa-v1 model configuration (MODEL_SPEC section 1), read from the weights file's
///        `igasa.model_config` metadata.

#include <string>
#include <vector>

namespace igasa {
namespace model {

/// @brief Every size of the network; the engine builds the model from this, so small and paper-scale models
///        are the same code.
struct ModelConfig {
  std::string arch = "igasa-v1";            ///< always "igasa-v1"
  double voxel_size = 0.05;                 ///< v0, level-0 voxel (m)
  int num_levels = 4;                       ///< L, pyramid levels
  int minor_level = 2;                      ///< level of the matched ("minor") nodes
  int kernel_size = 15;                     ///< K, kernel points per KPConv
  double init_radius = 0.125;               ///< r0, level-0 conv radius (m); r_l = r0 2^l
  double init_sigma = 0.1;                  ///< s0, level-0 kernel influence (m); s_l = s0 2^l
  std::vector<int> neighbor_limits{24, 24, 24, 24};  ///< H_l, neighbour slots per level
  int input_dim = 1;                        ///< channels of the level-0 input feature (1 = ones)
  int init_dim = 32;                        ///< c; widths C_l = c 2^(l+1)
  int hidden_dim = 128;                     ///< d of HCLA and the interaction blocks
  int num_heads = 4;                        ///< H, attention heads (d_h = d / H)
  int num_blocks = 3;                       ///< B, interaction blocks
  double sigma_d = 0.4;                     ///< GSE distance scale (m)
  double sigma_a = 15.0;                    ///< GSE angle scale (deg)
  int angle_k = 3;                          ///< GSE neighbours for angles
  double sgira_sigma = 2.0;                 ///< sigma_x of SGIRA's distance bias (m)
  double saiga_alpha_init = 0.25;           ///< init of softplus(alpha_raw) (1/m^2); informational at inference
  int coarse_dim = 128;                     ///< coarse descriptor width
  int fine_dim = 32;                        ///< fine (level-1) descriptor width
  double igar_sigma = 0.05;                 ///< IGAR sigma (m)
  double igar_tau = 0.10;                   ///< IGAR tau (m)
  int max_points = 30000;                   ///< stride cap after level-0 voxelization (0 = none)
  /// KPConv offset frame (MODEL_SPEC 2.5): "global" (world axes) or "lrf" (local reference frames); optional JSON
  /// key, absent = "global", and to_json() omits it for "global" so older files round-trip unchanged
  std::string kpconv_frame = "global";
  /// Per-node overlap head (tensors overlap_unary.*, overlap_out.*: probability that a minor node lies in the
  /// other cloud's overlap); optional JSON key, absent = false, and to_json() omits it when false
  bool overlap_head = false;

  /// @brief Parses the `igasa.model_config` JSON; throws igasa::ConfigError naming a missing, unknown or
  ///        ill-typed key, or an inconsistent value (see validate()).
  static ModelConfig from_json(const std::string& json);
  /// @brief Compact JSON with the keys in spec order.
  std::string to_json() const;
  /// @brief Throws igasa::ConfigError when sizes are inconsistent (levels, heads, GroupNorm divisibility, ...).
  void validate() const;
  /// @brief True when KPConv works in local reference frames (kpconv_frame "lrf").
  bool lrf() const { return kpconv_frame == "lrf"; }
  /// @brief Backbone width C_l (channels) of level @p l.
  int width(int l) const { return init_dim << (l + 1); }
  /// @brief Voxel size v_l (m) of level @p l.
  double voxel(int l) const;
  /// @brief Conv radius r_l (m) of level @p l.
  double radius(int l) const;
  /// @brief Kernel influence s_l (m) of level @p l.
  double sigma(int l) const;
};

}  // namespace model
}  // namespace igasa
