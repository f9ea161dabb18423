#pragma once
/// @file scene.hpp
/// @brief Procedural scenes: furnished rooms (indoor) and streets (outdoor), assembled into a ray-castable World.
///
/// World frame: z up, metres. A room spans [0, size.x] x [0, size.y] x [0, size.z] with the floor at z = 0.
/// A street runs along +x through the origin with the road centre at y = 0.

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <string>
#include <vector>

#include "igasa/synth/bvh.hpp"
#include "igasa/synth/furniture.hpp"
#include "igasa/synth/rng.hpp"

namespace igasa::synth {

/// @brief Room types with their own furniture recipes.
enum class RoomType { Kitchen, Bathroom, Office, Bedroom, Living };

/// @brief Lower-case name of a room type ("kitchen", ...).
const char* to_string(RoomType t);

/// @brief Gentle terrain: a few long sinusoids, flattened across the road (heights in m).
struct Terrain {
  /// @brief One sinusoid of the height field.
  struct Wave {
    double amp = 0.0;    ///< amplitude (m)
    double kx = 0.0;     ///< spatial frequency along x (rad/m)
    double ky = 0.0;     ///< spatial frequency along y (rad/m)
    double phase = 0.0;  ///< rad
  };
  std::vector<Wave> waves;       ///< components (empty = flat ground)
  double road_half_width = 0.0;  ///< half width of the flat road band around y = 0 (m)
  double slope_x = 0.0;          ///< overall grade along the road (m/m)
  /// @brief Ground height at (x, y) (m).
  double height(double x, double y) const;
};

/// @brief A generated scene and what it contains.
struct Scene {
  World world;                         ///< the ray-castable geometry
  std::string kind;                    ///< "indoor", "outdoor" or "object"
  std::string type;                    ///< room type, "street", or the object's class
  std::string mode;                    ///< "furniture", "sparse", "boxes", "mesh" or "primitives"
  Eigen::Vector3d size = Eigen::Vector3d::Zero();  ///< room size, or street extent (m)
  bool ceiling = false;                ///< the room has a ceiling
  int doors = 0;                       ///< door openings
  int windows = 0;                     ///< window openings
  int furniture = 0;                   ///< placed furniture items (meshes or primitives, clutter excluded)
  int clutter = 0;                     ///< placed small objects (on surfaces or the floor)
  int details = 0;                     ///< architectural details on the shell (IndoorOptions::wall_detail)
  int primitives = 0;                  ///< placed items built from boxes and cylinders
  int buildings = 0;                   ///< outdoor buildings
  int trees = 0;                       ///< outdoor trees and bushes
  int cars = 0;                        ///< outdoor cars
  int poles = 0;                       ///< outdoor poles, lamp posts and signs
  std::vector<int> models;             ///< library item indices used (sorted, unique)
  std::vector<Eigen::AlignedBox3f> obstacles;  ///< world boxes of placed items (camera placement avoids them)
  Eigen::AlignedBox3f interior;        ///< free room volume (indoor) or drivable band (outdoor), m
  Terrain terrain;                     ///< outdoor ground (flat for indoor)
  std::uint64_t surface_key = 0;       ///< key of the scene's fixed surface displacement field
};

/// @brief Options of the indoor builder.
struct IndoorOptions {
  double sparse_probability = 0.10;  ///< share of rooms furnished at about half density (randomisation tail)
  double boxes_probability = 0.05;   ///< share of rooms furnished with primitives even when meshes exist
  double density = 1.0;              ///< multiplies every furniture and clutter count (placement still needs room)
  /// Architectural detail on the shell (chimney breasts and pillars, radiators and sills under windows, wall
  /// shelves and wall cabinets, ceiling beams): their counts times this; 0 = bare walls. Real rooms rarely have a
  /// bare wall, and bare walls make one plane hold far more of a fragment than in 3DMatch (0.35-0.45 vs 0.23-0.30).
  double wall_detail = 0.0;
};

/// @brief Builds a furnished room from @p rng; uses catalogue meshes from @p lib when not null, else primitives.
Scene build_indoor_scene(Rng& rng, const FurnitureLibrary* lib, const IndoorOptions& opt = {});

/// @brief Builds a single-object scene: one catalogue model (a primitive stand-in when @p lib is null) with its
///        base at z = 0, centred on the origin, turned by a random yaw and scaled so that its largest extent is drawn
///        log-uniformly in [@p extent_min, @p extent_max] (m).
Scene build_object_scene(Rng& rng, const FurnitureLibrary* lib, double extent_min, double extent_max);

/// @brief Builds a street scene (terrain, road, buildings, vegetation, cars, poles) of about 240 m x 140 m.
Scene build_outdoor_scene(Rng& rng, const FurnitureLibrary* lib);

}  // namespace igasa::synth
