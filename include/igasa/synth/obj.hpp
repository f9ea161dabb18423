#pragma once
/// @file obj.hpp
/// @brief Wavefront OBJ and MTL parsing (geometry and the few material facts the sensors care about).

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "igasa/synth/mesh.hpp"

namespace igasa::synth {

/// @brief Triangulated OBJ geometry in file units, with the material name in effect for each triangle.
struct ObjMesh {
  std::vector<Eigen::Vector3f> vertices;      ///< `v` records (file units)
  std::vector<Eigen::Vector3i> triangles;     ///< fan-triangulated `f` records (0-based vertex indices)
  std::vector<int> material;                  ///< per triangle: index into @ref material_names, -1 = none
  std::vector<std::string> material_names;    ///< distinct `usemtl` names in order of first use
  std::vector<std::string> mtllibs;           ///< `mtllib` file names in order of appearance
  std::size_t skipped_faces = 0;              ///< faces dropped for out-of-range indices or fewer than 3 vertices
  /// @brief Set by a `#igasa-simplified cell x0 y0 z0 x1 y1 z1 n` record (a trimmed library's pre-simplified model,
  ///        see FurnitureLibrary::write_subset): the grid it was clustered on (m, 0 = not simplified), the source model's
  ///        bounds after the catalogue rotation (file units) and its triangle count.
  float simplified_cell = 0.f;
  Eigen::AlignedBox3f source_box;             ///< see simplified_cell; empty when not given
  std::size_t source_triangles = 0;           ///< see simplified_cell; 0 when not given
};

/// @brief One MTL material, reduced to what decides sensor behaviour.
struct ObjMaterial {
  std::string name;                                        ///< `newmtl` name
  Eigen::Vector3f kd = Eigen::Vector3f::Constant(0.8f);    ///< diffuse colour `Kd` (0..1)
  float dissolve = 1.f;                                    ///< opacity: `d`, or 1 - `Tr` (0 = fully transparent)
  bool textured = false;                                   ///< has a `map_Kd` (so Kd is only a tint)
};

/// @brief Parses OBJ text: `v`, `f` in the forms a, a/b, a//c, a/b/c with negative (relative) indices, polygons
///        fan-triangulated, `usemtl`, `mtllib`; every other record is ignored.
ObjMesh parse_obj(std::string_view text);

/// @brief Parses MTL text (`newmtl`, `Kd`, `d`, `Tr`, `map_Kd`).
std::vector<ObjMaterial> parse_mtl(std::string_view text);

/// @brief Sensor class of a material: Transparent when opacity < 0.6, Dark for an untextured near-black diffuse
///        colour (luminance < 0.06), Matte otherwise.
Surface classify_material(const ObjMaterial& m);

}  // namespace igasa::synth
