#pragma once
/// @file search.hpp
/// @brief Exact nearest-neighbour search over 3-D points (FLANN single kd-tree; deterministic).

#include <memory>
#include <vector>

#include "igasa/core/types.hpp"

namespace igasa {

/// @brief Exact kd-tree over a cloud. Immutable after construction, safe to query from many threads.
class KdTree {
 public:
  /// @brief Builds the tree over @p points (copied; the cloud may go away afterwards).
  explicit KdTree(const Cloud& points);
  ~KdTree();
  KdTree(const KdTree&) = delete;
  KdTree& operator=(const KdTree&) = delete;

  /// @brief Number of indexed points.
  std::size_t size() const { return n_; }
  /// @brief The k nearest points of @p q (ascending distance, ties by index); returns how many were found.
  int knn(const Eigen::Vector3f& q, int k, std::vector<int>& idx, std::vector<float>& sq_dist) const;
  /// @brief Nearest point of @p q; returns its index (-1 for an empty tree) and its squared distance (m^2).
  int nearest(const Eigen::Vector3f& q, float* sq_dist = nullptr) const;
  /// @brief Nearest point of @p q when its squared distance is below @p max_sq_dist (m^2), else -1: the same point
  ///        as @ref nearest, found faster for far queries (the search is bounded by the radius).
  int nearest_within(const Eigen::Vector3f& q, float max_sq_dist, float* sq_dist = nullptr) const;
  /// @brief Points with squared distance < radius^2, ascending distance then index, at most @p max_nn (0 = all).
  int radius(const Eigen::Vector3f& q, float radius, int max_nn, std::vector<int>& idx,
             std::vector<float>& sq_dist) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::size_t n_ = 0;
};

}  // namespace igasa
