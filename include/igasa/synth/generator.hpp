#pragma once
/// @file generator.hpp
/// @brief Registration pairs with exact ground truth from synthetic scenes, and the files that hold them.
///
/// A pair is two fragments of one scene: indoor, two fused depth-camera sweeps of a room whose overlap is steered into
/// [overlap_min, overlap_max]; outdoor, two LiDAR sweeps 2-10 m apart along a street. Each fragment is expressed in
/// object, two partial range scans (a few fused views each) of one catalogue model scaled to object size, from
/// viewpoints around it (frame origin at the object's centre, not at the sensor). Each fragment is expressed in
/// its own gravity-aligned sensor frame (x forward, z up, origin at the first sensor pose); src is then re-posed by a
/// seeded random rigid transform and gt maps the re-posed src into the tgt frame: p_tgt = R p_src + t.
///
/// @note Determinism: pair i depends only on (seed, i, config, furniture files). Output is byte-identical across runs
///       and OpenMP thread counts (parallel loops draw noise from counter-based hashes, never a shared engine).

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "igasa/core/types.hpp"
#include "igasa/synth/furniture.hpp"
#include "igasa/synth/scene.hpp"
#include "igasa/synth/sensor.hpp"

namespace igasa::synth {

/// @brief Scene family.
enum class Kind { Indoor, Outdoor, Object };

/// @brief How src is re-posed before it is written.
enum class RotationMode {
  Any,      ///< uniform random rotation (SO(3)) and a random offset
  Upright,  ///< random yaw (+-180 deg); outdoor adds roll and pitch within +-5 deg (like the real outdoor sets)
  None,     ///< keep the sensor frames (gt is the true relative pose)
};

/// @brief Lower-case names ("indoor", "outdoor", "object").
const char* to_string(Kind k);
/// @brief Lower-case name of a rotation mode.
const char* to_string(RotationMode r);

/// @brief Everything that shapes the generated pairs. Negative values mean "the default for this kind".
struct GeneratorConfig {
  Kind kind = Kind::Indoor;                ///< indoor rooms, outdoor streets or single objects
  std::uint64_t seed = 0;                  ///< base seed; pair i uses derive_seed(seed, i)
  double overlap_min = -1.0;               ///< lowest accepted overlap (src@2v); default 0.1 indoor, 0.3 outdoor/object
  double overlap_max = -1.0;               ///< highest accepted overlap; default 0.7 indoor, 1.0 outdoor, 0.95 object
  RotationMode rotation = RotationMode::Any;  ///< re-pose of src
  double voxel = -1.0;                     ///< voxel of the overlap measure and the recommended voxel (m); 0.025 / 0.3 / 0.005
  double fragment_voxel = -1.0;            ///< fusion voxel of a fragment (m), 0 = raw points; 0.015 / 0 / 0.002
  double repose_translation = -1.0;        ///< half range of the random src offset per axis (m); 1 / 3 / 0.3
  double object_extent_min = 0.08;         ///< object: smallest largest-extent of the scanned model (m)
  double object_extent_max = 0.4;          ///< object: largest largest-extent of the scanned model (m)
  int frames = 6;                          ///< depth frames fused per indoor fragment
  double sweep_scale = 1.0;                ///< multiplies an indoor sweep's path (0.2-0.8 m) and turn (10-45 deg)
  double aim_chance = -1.0;                ///< chance an indoor sweep aims at a piece of furniture; < 0: 0.7 (0.4 near)
  double aim_distance = 0.0;               ///< > 0: an aimed first sweep starts 0.8 m to this far from its piece (m)
  DepthCameraParams camera = DepthCameraParams::kinect(320, 240);  ///< indoor sensor
  /// Isotropic noise added after fusion (m, 1 sigma; objects: times the object's radius): survives averaging.
  double post_fusion_noise = 0.004;
  /// > 0: each fused point moves onto its neighbours' plane within this radius (m; objects: times the object's
  /// radius), as a TSDF fusion smooths the frames into one surface.
  double fusion_smoothing = 0.0;
  double pose_jitter_min = 0.005;          ///< per-frame pose error, translation, lower bound (m)
  double pose_jitter_max = 0.010;          ///< per-frame pose error, translation, upper bound (m)
  double pose_jitter_rot_min = 0.2;        ///< per-frame pose error, rotation, lower bound (deg)
  double pose_jitter_rot_max = 0.5;        ///< per-frame pose error, rotation, upper bound (deg)
  LidarParams lidar;                       ///< outdoor sensor (beams overridden by @ref beams)
  int beams = 0;                           ///< 32 or 64; 0 = drawn per pair
  int max_attempts = 8;                    ///< full renders per scene before a new scene is drawn
  IndoorOptions indoor;                    ///< room randomisation
};

/// @brief The config with every "default for this kind" resolved.
GeneratorConfig resolved(const GeneratorConfig& c);

/// @brief Overlap figures of a pair under its gt (fractions of voxels, as in the real sets' meta.json).
struct OverlapStats {
  double src2 = 0.0;  ///< fraction of src voxels with a tgt voxel within 2 voxels
  double tgt2 = 0.0;  ///< fraction of tgt voxels with a src voxel within 2 voxels
  double src3 = 0.0;  ///< as src2, within 3 voxels
  double tgt3 = 0.0;  ///< as tgt2, within 3 voxels
};

/// @brief Overlap of @p src_in_tgt (src already mapped by gt) and @p tgt, both voxelized at @p voxel (m).
OverlapStats measure_overlap(const Cloud& src_in_tgt, const Cloud& tgt, double voxel);

/// @brief One generated pair.
struct Pair {
  std::string id;                  ///< folder name ("000042")
  int index = 0;                   ///< pair index
  Cloud src;                       ///< re-posed source fragment (m)
  Cloud tgt;                       ///< target fragment, in its sensor frame (m)
  Eigen::Matrix4d T_tgt_src = Eigen::Matrix4d::Identity();  ///< gt: p_tgt = R p_src + t
  OverlapStats overlap;            ///< measured under gt
  std::vector<int> furniture;      ///< library items in the scene (sorted)
  std::string meta_json;           ///< the meta.json text
  bool in_range = true;            ///< false when no attempt reached the requested overlap range (best kept)
};

/// @brief Generates pairs from a config and an optional furniture library (null = primitives only). Thread-safe.
class Generator {
 public:
  /// @brief Keeps @p config (resolved) and @p library (may be null).
  Generator(const GeneratorConfig& config, std::shared_ptr<const FurnitureLibrary> library);
  /// @brief Pair @p index (deterministic in seed and index).
  Pair generate(int index) const;
  /// @brief The resolved configuration.
  const GeneratorConfig& config() const { return cfg_; }
  /// @brief The furniture library (may be null).
  const std::shared_ptr<const FurnitureLibrary>& library() const { return lib_; }

 private:
  Pair indoor(int index) const;
  Pair outdoor(int index) const;
  Pair object(int index) const;
  GeneratorConfig cfg_;
  std::shared_ptr<const FurnitureLibrary> lib_;
};

/// @brief Writes `<root>/<pair.id>/{src.pcd, tgt.pcd, gt.txt, meta.json}`; false with @p error set on failure.
bool write_pair(const std::string& root, const Pair& pair, std::string* error = nullptr);

/// @brief Writes a binary PCD v0.7 with fields x y z (float32), the header PCL writes.
bool write_pcd(const std::string& path, const Cloud& cloud, std::string* error = nullptr);

/// @brief Reads a PCD (binary or ascii) with float x y z fields (other fields skipped); false on failure.
bool read_pcd(const std::string& path, Cloud& cloud, std::string* error = nullptr);

/// @brief Reads a 4x4 row-major gt.txt.
bool read_matrix(const std::string& path, Eigen::Matrix4d& T, std::string* error = nullptr);

/// @brief Markdown list of the given library items (name, creator, licence, catalogue) with catalogue licences.
std::string attribution_markdown(const FurnitureLibrary& lib, const std::vector<int>& items);

}  // namespace igasa::synth
