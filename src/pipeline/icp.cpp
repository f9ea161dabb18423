#include "igasa/pipeline/icp.hpp"

#include <Eigen/Cholesky>

#include <cmath>
#include <vector>

namespace igasa {

namespace {
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

}  // namespace

std::vector<int> match_points(const Cloud& src, const KdTree& tree, const Eigen::Isometry3d& T, double max_d) {
  const int n = static_cast<int>(src.size());
  std::vector<int> nn(n, -1);
  const float md2 = static_cast<float>(max_d * max_d);
#pragma omp parallel for schedule(static)
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3f p = (T * src[i].cast<double>()).cast<float>();
    nn[i] = tree.nearest_within(p, md2);  // bounded by max_d: far points cost little
  }
  return nn;
}

IcpResult point_to_plane_icp(const Cloud& src, const Cloud& tgt, const std::vector<Eigen::Vector3f>& nrm,
                             const KdTree& tree, const Eigen::Isometry3d& T0, double max_d, int iterations,
                             double eps) {
  IcpResult r;
  r.T = T0;
  if (src.empty() || tgt.empty()) return r;
  for (int it = 0; it < iterations; ++it) {
    const std::vector<int> nn = match_points(src, tree, r.T, max_d);
    Mat6 H = Mat6::Zero();
    Vec6 g = Vec6::Zero();
    double sse = 0;
    int m = 0;
    // Serial accumulation in index order: the sum is the same whatever the thread count.
    for (std::size_t i = 0; i < src.size(); ++i) {
      if (nn[i] < 0) continue;
      const Eigen::Vector3d p = r.T * src[i].cast<double>();
      const Eigen::Vector3d q = tgt[nn[i]].cast<double>();
      const Eigen::Vector3d n = nrm[nn[i]].cast<double>();
      const double e = n.dot(p - q);
      Vec6 J;
      J << p.cross(n), n;
      H += J * J.transpose();
      g += J * e;
      sse += e * e;
      ++m;
    }
    r.correspondences = m;
    r.rmse = m ? std::sqrt(sse / m) : 0.0;
    if (m < 6) break;
    const Vec6 x = H.ldlt().solve(-g);
    if (!x.allFinite()) break;
    const double ang = x.head<3>().norm();
    Eigen::Isometry3d dT = Eigen::Isometry3d::Identity();
    if (ang > 0) dT.linear() = Eigen::AngleAxisd(ang, x.head<3>() / ang).toRotationMatrix();
    dT.translation() = x.tail<3>();
    r.T = dT * r.T;
    r.iterations = it + 1;
    if (ang < eps && x.tail<3>().norm() < eps) {
      r.converged = true;
      break;
    }
  }
  return r;
}

Eigen::Matrix<double, 6, 6> normalized_information(const Cloud& src, const Cloud& tgt,
                                                   const std::vector<Eigen::Vector3f>& nrm, const KdTree& tree,
                                                   const Eigen::Isometry3d& T, double max_d, int* num_matches) {
  const std::vector<int> nn = match_points(src, tree, T, max_d);
  std::vector<Eigen::Vector3d> p, n;
  for (std::size_t i = 0; i < src.size(); ++i) {
    if (nn[i] < 0) continue;
    p.push_back(T * src[i].cast<double>());
    n.push_back(nrm[nn[i]].cast<double>());
  }
  (void)tgt;
  if (num_matches) *num_matches = static_cast<int>(p.size());
  Mat6 H = Mat6::Zero();
  if (p.size() < 6) return H;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& x : p) c += x;
  c /= static_cast<double>(p.size());
  double rms = 0;
  for (const auto& x : p) rms += (x - c).squaredNorm();
  rms = std::sqrt(rms / static_cast<double>(p.size()));
  if (!(rms > 0)) return H;
  for (std::size_t i = 0; i < p.size(); ++i) {
    Vec6 J;
    J << (p[i] - c).cross(n[i]) / rms, n[i];
    H += J * J.transpose();
  }
  return H / static_cast<double>(p.size());
}

int precise_points(const Cloud& src, const Cloud& tgt, const std::vector<Eigen::Vector3f>& nrm, const KdTree& tree,
                   const Eigen::Isometry3d& T, double max_d, double max_res) {
  const std::vector<int> nn = match_points(src, tree, T, max_d);
  int count = 0;
  for (std::size_t i = 0; i < src.size(); ++i) {
    const int j = nn[i];
    if (j < 0) continue;
    const Eigen::Vector3d d = T * src[i].cast<double>() - tgt[static_cast<std::size_t>(j)].cast<double>();
    count += std::abs(nrm[static_cast<std::size_t>(j)].cast<double>().dot(d)) < max_res ? 1 : 0;
  }
  return count;
}

}  // namespace igasa
