#include "igasa/synth/stats.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <functional>

#include "igasa/pipeline/preprocess.hpp"
#include "igasa/pipeline/search.hpp"
#include "igasa/synth/rng.hpp"

namespace igasa::synth {

RealismStats realism_stats(const Cloud& cloud, double voxel, double radius, int bins) {
  RealismStats s;
  s.points = cloud.size();
  s.curvature_hist.assign(static_cast<std::size_t>(std::max(1, bins)), 0.0);
  const Cloud v = voxel_downsample(cloud, voxel);
  s.points_at_voxel = v.size();
  if (v.size() < 10) return s;
  // 5-95 % percentile spread of the points' coordinate along a direction (m).
  const auto spread = [&](const std::function<double(const Eigen::Vector3f&)>& coord) {
    std::vector<double> c(v.size());
    for (std::size_t i = 0; i < v.size(); ++i) c[i] = coord(v[i]);
    std::sort(c.begin(), c.end());
    return static_cast<float>(c[c.size() * 95 / 100] - c[c.size() * 5 / 100]);
  };
  const auto [mean, scatter] = centroid_and_scatter(v);
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(scatter);
  for (int d = 0; d < 3; ++d) {
    s.extent[d] = spread([d](const Eigen::Vector3f& p) { return static_cast<double>(p[d]); });
    const Eigen::Vector3d axis = es.eigenvectors().col(2 - d);  // eigenvalues ascend: largest axis first
    s.principal_extent[d] = spread([&](const Eigen::Vector3f& p) { return axis.dot(p.cast<double>() - mean); });
  }
  const KdTree tree(v);
  const long n = static_cast<long>(v.size());
  std::vector<float> planarity(v.size(), -1.f), linearity(v.size(), -1.f), curvature(v.size(), -1.f),
      rough(v.size(), -1.f);
  // Eigenvalues (ascending, clamped at 0) of the scatter of the points v[idx] about their mean.
  const auto scatter_eigenvalues = [&v](const std::vector<int>& idx) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int j : idx) mean += v[static_cast<std::size_t>(j)].cast<double>();
    mean /= static_cast<double>(idx.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (int j : idx) {
      const Eigen::Vector3d q = v[static_cast<std::size_t>(j)].cast<double>() - mean;
      cov += q * q.transpose();
    }
    return Eigen::Vector3d(
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov, Eigen::EigenvaluesOnly).eigenvalues().cwiseMax(0.0));
  };
#pragma omp parallel for schedule(static)
  for (long i = 0; i < n; ++i) {
    const std::size_t u = static_cast<std::size_t>(i);
    std::vector<int> idx;
    std::vector<float> d2;
    tree.radius(v[u], static_cast<float>(radius), 128, idx, d2);
    if (idx.size() >= 6) {
      const Eigen::Vector3d ev = scatter_eigenvalues(idx);  // ascending: l3, l2, l1
      const double l1 = ev[2], l2 = ev[1], l3 = ev[0];
      if (l1 > 0.0) {
        planarity[u] = static_cast<float>((l2 - l3) / l1);
        linearity[u] = static_cast<float>((l1 - l2) / l1);
        curvature[u] = static_cast<float>(l3 / (l1 + l2 + l3));
      }
    }
    // The spread across the local surface at the fine radius: the smallest eigenvalue per point, as a deviation.
    tree.radius(v[u], static_cast<float>(kRoughnessRadius), 128, idx, d2);
    if (idx.size() >= 8)
      rough[u] = static_cast<float>(std::sqrt(scatter_eigenvalues(idx)[0] / static_cast<double>(idx.size())));
  }
  std::size_t valid = 0, planar = 0, linear = 0;
  double csum = 0.0;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (planarity[i] < 0.f) continue;
    ++valid;
    if (planarity[i] > 0.9f) ++planar;
    if (linearity[i] > 0.9f) ++linear;
    csum += curvature[i];
    const int b = std::clamp(static_cast<int>(curvature[i] * 3.0 * bins), 0, bins - 1);
    s.curvature_hist[static_cast<std::size_t>(b)] += 1.0;
  }
  if (valid == 0) return s;
  s.planar_fraction = static_cast<double>(planar) / static_cast<double>(valid);
  s.linear_fraction = static_cast<double>(linear) / static_cast<double>(valid);
  s.mean_curvature = csum / static_cast<double>(valid);
  for (auto& h : s.curvature_hist) h /= static_cast<double>(valid);
  s.plane_shares = plane_shares(v);
  std::vector<float> r;
  for (float x : rough)
    if (x >= 0.f) r.push_back(x);
  if (!r.empty()) {
    std::sort(r.begin(), r.end());
    s.roughness_p25 = r[r.size() / 4];
    s.roughness_p50 = r[r.size() / 2];
  }
  return s;
}

std::vector<double> plane_shares(const Cloud& cloud, int planes, double tolerance, int iterations) {
  std::vector<double> out;
  if (cloud.empty()) return out;
  std::vector<Eigen::Vector3d> rest;
  rest.reserve(cloud.size());
  for (const auto& p : cloud) rest.push_back(p.cast<double>());
  Rng rng(0x9e3779b97f4a7c15ULL);
  for (int k = 0; k < planes; ++k) {
    if (rest.size() < 3) {
      out.push_back(0.0);
      continue;
    }
    std::size_t best = 0;
    Eigen::Vector3d bn = Eigen::Vector3d::UnitZ(), bp = rest[0];
    const int last = static_cast<int>(rest.size()) - 1;
    for (int it = 0; it < iterations; ++it) {
      const Eigen::Vector3d& a = rest[static_cast<std::size_t>(rng.uniform_int(0, last))];
      const Eigen::Vector3d& b = rest[static_cast<std::size_t>(rng.uniform_int(0, last))];
      const Eigen::Vector3d& c = rest[static_cast<std::size_t>(rng.uniform_int(0, last))];
      Eigen::Vector3d n = (b - a).cross(c - a);
      if (!(n.norm() > 1e-9)) continue;
      n.normalize();
      std::size_t cnt = 0;
      for (const auto& q : rest) cnt += std::fabs(n.dot(q - a)) < tolerance;
      if (cnt > best) best = cnt, bn = n, bp = a;
    }
    out.push_back(static_cast<double>(best) / static_cast<double>(cloud.size()));
    std::vector<Eigen::Vector3d> keep;
    keep.reserve(rest.size() - best);
    for (const auto& q : rest)
      if (!(std::fabs(bn.dot(q - bp)) < tolerance)) keep.push_back(q);
    rest.swap(keep);
  }
  return out;
}

double histogram_distance(const std::vector<double>& a, const std::vector<double>& b) {
  double d = 0.0;
  const std::size_t n = std::max(a.size(), b.size());
  for (std::size_t i = 0; i < n; ++i) d += std::fabs((i < a.size() ? a[i] : 0.0) - (i < b.size() ? b[i] : 0.0));
  return 0.5 * d;
}

}  // namespace igasa::synth
