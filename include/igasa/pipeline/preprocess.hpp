#pragma once
/// @file preprocess.hpp
/// @brief Deterministic voxel grid, point pyramid, neighbour lists and normals (ARCHITECTURE.md section 3).
///
/// The same rules drive training (through the C API in capi.h) and inference, so both see identical points.

#include <cstdint>
#include <utility>
#include <vector>

#include "igasa/core/types.hpp"

namespace igasa {

/// @brief Drops points with NaN/Inf coordinates; returns the kept points and, if asked, their original indices.
Cloud finite_points(const Cloud& in, std::vector<int>* kept_index = nullptr);

/// @brief Centroid voxel grid: key = floor(p / voxel) (origin 0), centroid accumulated in double,
///        output in ascending lexicographic key order (x, then y, then z). @p voxel in metres (> 0).
///        Non-finite points are skipped. @p representative, if given, receives for each output point the lowest
///        input index that fell into its voxel.
Cloud voxel_downsample(const Cloud& in, double voxel, std::vector<int>* representative = nullptr);

/// @brief The points of @p pts nearest to their per-axis median, as many as occupy at most @p cap cells of size
///        @p cell (m), in their original order; @p pts itself when it occupies at most @p cap cells or cap is 0.
///        @p cells, when given, receives the number of cells @p pts occupies (before the crop).
Cloud crop_to_cells(const Cloud& pts, double cell, std::size_t cap, std::size_t* cells = nullptr);

/// @brief Axis-aligned extent of a cloud (max - min per axis, m); zero for an empty cloud.
Eigen::Vector3f extent(const Cloud& c);

/// @brief Centroid (m) and scatter matrix sum_i (p_i - mean)(p_i - mean)^T (m^2) of a cloud; zeros when empty.
std::pair<Eigen::Vector3d, Eigen::Matrix3d> centroid_and_scatter(const Cloud& c);

/// @brief Ratios of the PCA eigenvalues of a cloud, smallest first, normalised by the largest (l0/l2, l1/l2).
///        (~0, ~0): a line; (~0, >0): a plane.
Eigen::Vector2d pca_flatness(const Cloud& c);

/// @brief Unit normals by PCA over the @p k nearest neighbours, with a fixed sign convention (n_z >= 0, then
///        n_y, then n_x), plus the per-point surface variation l0/(l0+l1+l2) if asked.
void estimate_normals(const Cloud& pts, int k, std::vector<Eigen::Vector3f>& normals,
                      std::vector<float>* curvature = nullptr);

/// @brief Neighbour lists padded to a fixed width: row i holds up to H indices, the rest = shadow (= n_support).
struct NeighborList {
  int rows = 0;           ///< number of query points
  int width = 0;          ///< H, slots per row
  int shadow = 0;         ///< index used for empty slots (= number of support points)
  std::vector<int> idx;   ///< rows x width, row-major
  /// @brief Slot j of row i.
  int at(int i, int j) const { return idx[static_cast<std::size_t>(i) * width + j]; }
};

/// @brief For each query the nearest <= @p limit supports with d^2 < radius^2 (sorted, ties by index), shadow-padded.
NeighborList radius_neighbors(const Cloud& queries, const Cloud& supports, double radius, int limit);

/// @brief For each query the index of the single nearest support (1-NN).
std::vector<int> nearest_indices(const Cloud& queries, const Cloud& supports);

/// @brief Mean of the points (m), accumulated in double in index order; zero for an empty cloud.
Eigen::Vector3d cloud_centroid(const Cloud& c);

/// @brief Local reference frame of each row of a KPConv neighbour list (MODEL_SPEC 2.5): 9 unitless floats per row.
///
/// The 9 floats of row i are the rows of R_i^T, i.e. the unit axes e1, e2, e3 (x, y, z each). Row i: weighted
/// covariance S = sum_j w_j d_j d_j^T / sum_j w_j of the offsets d_j = p_j - q_i (m) of its non-shadow neighbours,
/// w_j = max(0, @p radius - |d_j|), in double; e1 / e3 = eigenvectors of the largest / smallest eigenvalue (cyclic
/// Jacobi: +, -, *, / and sqrt only, identical on every build); e3 turned towards @p centre, e1 towards the
/// weighted mean offset, e2 = e3 x e1. Degenerate rows: no non-zero offset -> identity; collinear offsets -> e3 =
/// the part of (centre - q_i) orthogonal to e1. Rotation-equivariant except at exact ties. Deterministic and
/// independent of the thread count (one row per iteration, no reductions across rows).
/// @param queries Nq = nbrs.rows points (m); @param supports nbrs.shadow points (m)
/// @param radius the list's radius (m); @param centre the cloud's level-0 centroid (m).
/// Throws std::invalid_argument on mismatched sizes or an index outside [0, shadow].
std::vector<float> local_frames(const Cloud& queries, const Cloud& supports, const NeighborList& nbrs, double radius,
                                const Eigen::Vector3d& centre);

/// @brief A voxel pyramid with KPConv neighbour structures (levels 0..L-1).
struct Pyramid {
  std::vector<Cloud> points;          ///< points of each level; level l at voxel v0 * 2^l
  std::vector<NeighborList> conv;     ///< conv[l]: level l queries, level l supports, radius r0 * 2^l
  std::vector<NeighborList> sub;      ///< sub[l]: level l+1 queries, level l supports, radius r0 * 2^l
  std::vector<std::vector<int>> up;   ///< up[l]: level l point -> nearest level l+1 point (l = 0..L-2)
  /// conv_frames[l]: local_frames of conv[l] (9 floats per row); empty unless the model needs them (kpconv_frame lrf)
  std::vector<std::vector<float>> conv_frames;
  /// sub_frames[l]: local_frames of sub[l] (9 floats per row, l = 0..L-2); empty unless computed
  std::vector<std::vector<float>> sub_frames;
  /// @brief True when the frames of every conv and sub list are present.
  bool has_frames() const {
    return !conv.empty() && conv_frames.size() == conv.size() && sub_frames.size() == sub.size();
  }
};

/// @brief Fills p.conv_frames and p.sub_frames (MODEL_SPEC 2.5); @p radius0 = r0 (m), lists of level l use r0 2^l.
///
/// The centre is cloud_centroid(p.points[0]) for every level.
void add_local_frames(Pyramid& p, double radius0);

/// @brief Builds the pyramid from level-0 points (already voxelized at v0).
/// @param radius0 conv radius at level 0 (m); @param limits H_l per level (size = levels);
/// @param frames also compute the local reference frames (add_local_frames), for kpconv_frame "lrf" models.
Pyramid build_pyramid(const Cloud& level0, double voxel0, int levels, double radius0, const std::vector<int>& limits,
                      bool frames = false);

}  // namespace igasa
