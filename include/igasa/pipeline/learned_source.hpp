#pragma once
/// @file learned_source.hpp
/// @brief The learned correspondence source: the IGASA network's coarse-to-fine matches.

#include <memory>
#include <string>

#include "igasa/pipeline/registration.hpp"

namespace igasa {

/// @brief Voxel size (m) from which the default weights are the outdoor LiDAR model (0.3 m) rather than the indoor
///        one (0.05 m): the geometric mean of the two, so each voxel gets the model trained nearest to its scale.
constexpr double kOutdoorVoxelSplit = 0.12;

/// @brief Default weights file for the learned path at @p voxel_size (m): igasa_outdoor.safetensors from
///        kOutdoorVoxelSplit up (when shipped), else igasa_indoor.safetensors; looked up in $IGASA_WEIGHTS_DIR, then
///        the install and source trees.
std::string default_weights_path(double voxel_size = 0.0);

/// @brief The file the `weights` setting names: empty -> default_weights_path(@p voxel_size); a bare file name that
///        does not exist in the working directory -> that name in the shipped weights folder; else as given.
std::string resolve_weights_path(const std::string& configured, double voxel_size = 0.0);

/// @brief Builds the learned source from resolve_weights_path(cfg.weights), one pass at
///        limits.learned_max_superpoints (learned.first_pass_superpoints ignored). @throws WeightsError.
std::shared_ptr<const CorrespondenceSource> make_learned_source(const RegistrationConfig& cfg);

/// @brief The learned source's passes: with learned.first_pass_superpoints below limits.learned_max_superpoints,
///        a first pass at that cap and the full pass after it (the pipeline runs the second only when the first
///        pose is not valid, and skips it when neither cloud was cropped); otherwise make_learned_source's one.
std::vector<std::shared_ptr<const CorrespondenceSource>> make_learned_sources(const RegistrationConfig& cfg);

}  // namespace igasa
