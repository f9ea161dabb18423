#include "igasa/pipeline/preprocess.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include "igasa/pipeline/search.hpp"

namespace igasa {

Cloud finite_points(const Cloud& in, std::vector<int>* kept_index) {
  Cloud out;
  out.reserve(in.size());
  if (kept_index) kept_index->clear();
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (in[i].allFinite()) {
      out.push_back(in[i]);
      if (kept_index) kept_index->push_back(static_cast<int>(i));
    }
  }
  return out;
}

Cloud voxel_downsample(const Cloud& in, double voxel, std::vector<int>* representative) {
  Cloud out;
  if (representative) representative->clear();
  if (in.empty() || !(voxel > 0.0)) return out;
  struct Item {
    std::array<std::int64_t, 3> key;
    int i;
  };
  std::vector<Item> items;
  items.reserve(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    const auto& p = in[i];
    if (!p.allFinite()) continue;
    Item it;
    for (int d = 0; d < 3; ++d) {
      // Clamp so absurd coordinates (1e30) cannot overflow the integer key (undefined behaviour).
      const double k = std::clamp(std::floor(static_cast<double>(p[d]) / voxel), -4.0e18, 4.0e18);
      it.key[d] = static_cast<std::int64_t>(k);
    }
    it.i = static_cast<int>(i);
    items.push_back(it);
  }
  // Sorting by (key, index) makes both the output order and the summation order independent of the input hash.
  std::sort(items.begin(), items.end(), [](const Item& a, const Item& b) { return a.key < b.key || (a.key == b.key && a.i < b.i); });
  std::size_t s = 0;
  while (s < items.size()) {
    std::size_t e = s;
    Eigen::Vector3d acc = Eigen::Vector3d::Zero();
    while (e < items.size() && items[e].key == items[s].key) {
      acc += in[items[e].i].cast<double>();
      ++e;
    }
    out.push_back((acc / static_cast<double>(e - s)).cast<float>());
    if (representative) representative->push_back(items[s].i);
    s = e;
  }
  return out;
}

Eigen::Vector3f extent(const Cloud& c) {
  if (c.empty()) return Eigen::Vector3f::Zero();
  Eigen::Vector3f lo = c[0], hi = c[0];
  for (const auto& p : c) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return hi - lo;
}

std::pair<Eigen::Vector3d, Eigen::Matrix3d> centroid_and_scatter(const Cloud& c) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  if (c.empty()) return {mean, cov};
  for (const auto& p : c) mean += p.cast<double>();
  mean /= static_cast<double>(c.size());
  for (const auto& p : c) {
    const Eigen::Vector3d d = p.cast<double>() - mean;
    cov += d * d.transpose();
  }
  return {mean, cov};
}

Eigen::Vector2d pca_flatness(const Cloud& c) {
  if (c.size() < 3) return Eigen::Vector2d::Zero();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(centroid_and_scatter(c).second);
  const Eigen::Vector3d ev = es.eigenvalues().cwiseMax(0.0);  // ascending
  if (!(ev[2] > 0)) return Eigen::Vector2d::Zero();
  return Eigen::Vector2d(ev[0] / ev[2], ev[1] / ev[2]);
}

void estimate_normals(const Cloud& pts, int k, std::vector<Eigen::Vector3f>& normals, std::vector<float>* curvature) {
  normals.assign(pts.size(), Eigen::Vector3f::UnitZ());
  if (curvature) curvature->assign(pts.size(), 0.f);
  if (pts.size() < 3) return;
  KdTree tree(pts);
  const int n = static_cast<int>(pts.size());
#pragma omp parallel for schedule(static)
  for (int i = 0; i < n; ++i) {
    std::vector<int> idx;
    std::vector<float> d;
    const int m = tree.knn(pts[i], k, idx, d);
    if (m < 3) continue;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int j = 0; j < m; ++j) mean += pts[idx[j]].cast<double>();
    mean /= m;
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (int j = 0; j < m; ++j) {
      const Eigen::Vector3d v = pts[idx[j]].cast<double>() - mean;
      cov += v * v.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
    Eigen::Vector3d nn = es.eigenvectors().col(0);
    // A fixed sign convention keeps normals reproducible; point-to-plane terms do not depend on the sign.
    if (nn.z() < 0 || (nn.z() == 0 && (nn.y() < 0 || (nn.y() == 0 && nn.x() < 0)))) nn = -nn;
    normals[i] = nn.cast<float>();
    if (curvature) {
      const double s = es.eigenvalues().sum();
      (*curvature)[i] = s > 0 ? static_cast<float>(std::max(0.0, es.eigenvalues()[0]) / s) : 0.f;
    }
  }
}

NeighborList radius_neighbors(const Cloud& queries, const Cloud& supports, double radius, int limit) {
  NeighborList nl;
  nl.rows = static_cast<int>(queries.size());
  nl.width = limit;
  nl.shadow = static_cast<int>(supports.size());
  nl.idx.assign(static_cast<std::size_t>(nl.rows) * limit, nl.shadow);
  if (supports.empty() || limit <= 0) return nl;
  KdTree tree(supports);
#pragma omp parallel for schedule(static)
  for (int i = 0; i < nl.rows; ++i) {
    std::vector<int> idx;
    std::vector<float> d;
    const int m = tree.radius(queries[i], static_cast<float>(radius), limit, idx, d);
    for (int j = 0; j < m; ++j) nl.idx[static_cast<std::size_t>(i) * limit + j] = idx[j];
  }
  return nl;
}

std::vector<int> nearest_indices(const Cloud& queries, const Cloud& supports) {
  std::vector<int> out(queries.size(), -1);
  if (supports.empty()) return out;
  KdTree tree(supports);
  const int n = static_cast<int>(queries.size());
#pragma omp parallel for schedule(static)
  for (int i = 0; i < n; ++i) out[i] = tree.nearest(queries[i]);
  return out;
}

Eigen::Vector3d cloud_centroid(const Cloud& c) {
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();
  if (c.empty()) return acc;
  for (const auto& p : c) acc += p.cast<double>();
  return acc / static_cast<double>(c.size());
}

namespace {
// Eigen-decomposition of the symmetric 3x3 matrix a by cyclic Jacobi rotations. Plain double arithmetic (+, -, *,
// /, sqrt; no library eigen-solver whose internals may differ between builds or vector widths), so every build
// gives the same bits. On return the diagonal of a holds the eigenvalues and column k of v the eigenvector of
// a[k][k]. Off-diagonal terms only ever mix with each other, so they shrink to exact zeros within a few sweeps.
void jacobi_eigen3(double a[3][3], double v[3][3]) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) v[i][j] = i == j ? 1.0 : 0.0;
  static const int kPairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  for (int sweep = 0; sweep < 64; ++sweep) {
    bool any = false;
    for (const auto& pq : kPairs) {
      const int p = pq[0], q = pq[1], r = 3 - p - q;
      const double apq = a[p][q];
      if (apq == 0.0) continue;
      if (std::fabs(apq) <= 1e-20 * (std::fabs(a[p][p]) + std::fabs(a[q][q]))) {
        a[p][q] = a[q][p] = 0.0;  // negligible: below any rounding of the diagonal
        continue;
      }
      any = true;
      // Rotation angle phi with cot(2 phi) = theta; t = tan(phi) is the smaller root of t^2 + 2 theta t - 1 = 0.
      const double theta = (a[q][q] - a[p][p]) / (2.0 * apq);
      const double t = (theta >= 0.0 ? 1.0 : -1.0) / (std::fabs(theta) + std::sqrt(theta * theta + 1.0));
      const double c = 1.0 / std::sqrt(t * t + 1.0), s = t * c;
      const double arp = a[r][p], arq = a[r][q];
      a[r][p] = a[p][r] = c * arp - s * arq;
      a[r][q] = a[q][r] = s * arp + c * arq;
      a[p][p] -= t * apq;
      a[q][q] += t * apq;
      a[p][q] = a[q][p] = 0.0;
      for (int k = 0; k < 3; ++k) {
        const double vkp = v[k][p], vkq = v[k][q];
        v[k][p] = c * vkp - s * vkq;
        v[k][q] = s * vkp + c * vkq;
      }
    }
    if (!any) break;
  }
}

// Scalar 3-vector helpers with a fixed evaluation order (no vectorised reduction whose order could depend on the
// build), so the frames are the same bits on every build.
double dot3(const double* a, const double* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
void axpy3(double s, const double* x, double* y) {  // y += s x
  for (int k = 0; k < 3; ++k) y[k] += s * x[k];
}
void scale3(double s, double* x) {
  for (int k = 0; k < 3; ++k) x[k] *= s;
}

// The frame of one neighbour row (MODEL_SPEC 2.5), written as the rows of R^T (e1, e2, e3) into out[9].
void frame_of_row(const Cloud& supports, const NeighborList& nbrs, int row, const double* q, double radius,
                  const double* centre, float* out) {
  double S[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
  double m[3] = {0, 0, 0};
  double sw = 0.0;
  for (int slot = 0; slot < nbrs.width; ++slot) {
    const int j = nbrs.at(row, slot);
    if (j == nbrs.shadow) continue;
    const Eigen::Vector3f& pj = supports[static_cast<std::size_t>(j)];
    const double d[3] = {static_cast<double>(pj[0]) - q[0], static_cast<double>(pj[1]) - q[1],
                         static_cast<double>(pj[2]) - q[2]};
    const double w = radius - std::sqrt(dot3(d, d));
    if (!(w > 0.0)) continue;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) S[a][b] += (w * d[a]) * d[b];
    axpy3(w, d, m);
    sw += w;
  }
  if (sw > 0.0)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) S[a][b] /= sw;
  double V[3][3];
  jacobi_eigen3(S, V);
  // Order by eigenvalue, largest first (ties keep the index order).
  int o[3] = {0, 1, 2};
  const double lam[3] = {S[0][0], S[1][1], S[2][2]};
  for (int i = 0; i < 2; ++i)
    for (int k = 2; k > i; --k)
      if (lam[o[k]] > lam[o[k - 1]]) std::swap(o[k], o[k - 1]);
  const double lam1 = std::max(0.0, lam[o[0]]), lam2 = std::max(0.0, lam[o[1]]);
  double e1[3] = {1, 0, 0}, e2[3] = {0, 1, 0}, e3[3] = {0, 0, 1};  // identity when no offset is non-zero
  if (lam1 > 1e-12 * radius * radius) {
    for (int k = 0; k < 3; ++k) {
      e1[k] = V[k][o[0]];
      e3[k] = V[k][o[2]];
    }
    const double g[3] = {centre[0] - q[0], centre[1] - q[1], centre[2] - q[2]};
    if (dot3(e1, m) < 0.0) scale3(-1.0, e1);
    if (lam2 <= 1e-6 * lam1) {
      // Collinear offsets: only e1 is defined locally; e3 = the part of the centre direction orthogonal to e1
      // (equivariant), or, when g lies along the line or is zero, the solver's e3 (deterministic, not equivariant).
      double gp[3] = {g[0], g[1], g[2]};
      axpy3(-dot3(g, e1), e1, gp);
      const double ngp = std::sqrt(dot3(gp, gp));
      if (ngp > 1e-6 * std::sqrt(dot3(g, g))) {
        for (int k = 0; k < 3; ++k) e3[k] = gp[k] / ngp;
      } else {
        axpy3(-dot3(e3, e1), e1, e3);
        scale3(1.0 / std::sqrt(dot3(e3, e3)), e3);
      }
    }
    if (dot3(e3, g) < 0.0) scale3(-1.0, e3);
    e2[0] = e3[1] * e1[2] - e3[2] * e1[1];  // e2 = e3 x e1: right-handed (e1, e2, e3)
    e2[1] = e3[2] * e1[0] - e3[0] * e1[2];
    e2[2] = e3[0] * e1[1] - e3[1] * e1[0];
  }
  for (int k = 0; k < 3; ++k) {
    out[k] = static_cast<float>(e1[k]);
    out[3 + k] = static_cast<float>(e2[k]);
    out[6 + k] = static_cast<float>(e3[k]);
  }
}
}  // namespace

std::vector<float> local_frames(const Cloud& queries, const Cloud& supports, const NeighborList& nbrs, double radius,
                                const Eigen::Vector3d& centre) {
  if (nbrs.rows < 0 || nbrs.width < 0 || static_cast<std::size_t>(nbrs.rows) != queries.size() ||
      nbrs.shadow < 0 || static_cast<std::size_t>(nbrs.shadow) != supports.size() ||
      nbrs.idx.size() != static_cast<std::size_t>(nbrs.rows) * static_cast<std::size_t>(nbrs.width))
    throw std::invalid_argument("local_frames: queries / supports do not match the neighbour list");
  for (int j : nbrs.idx)
    if (j < 0 || j > nbrs.shadow) throw std::invalid_argument("local_frames: neighbour index out of range");
  std::vector<float> out(static_cast<std::size_t>(nbrs.rows) * 9);
  const double c[3] = {centre[0], centre[1], centre[2]};
  const int n = nbrs.rows;
#pragma omp parallel for schedule(static)
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3f& qi = queries[static_cast<std::size_t>(i)];
    const double q[3] = {static_cast<double>(qi[0]), static_cast<double>(qi[1]), static_cast<double>(qi[2])};
    frame_of_row(supports, nbrs, i, q, radius, c, out.data() + static_cast<std::size_t>(i) * 9);
  }
  return out;
}

void add_local_frames(Pyramid& p, double radius0) {
  const Eigen::Vector3d centre = cloud_centroid(p.points.empty() ? Cloud() : p.points[0]);
  p.conv_frames.assign(p.conv.size(), {});
  p.sub_frames.assign(p.sub.size(), {});
  for (std::size_t l = 0; l < p.conv.size(); ++l) {
    const double r = radius0 * std::ldexp(1.0, static_cast<int>(l));
    p.conv_frames[l] = local_frames(p.points[l], p.points[l], p.conv[l], r, centre);
    if (l < p.sub.size()) p.sub_frames[l] = local_frames(p.points[l + 1], p.points[l], p.sub[l], r, centre);
  }
}

Pyramid build_pyramid(const Cloud& level0, double voxel0, int levels, double radius0, const std::vector<int>& limits,
                      bool frames) {
  Pyramid p;
  p.points.push_back(level0);
  for (int l = 1; l < levels; ++l) p.points.push_back(voxel_downsample(p.points[l - 1], voxel0 * std::ldexp(1.0, l)));
  for (int l = 0; l < levels; ++l) {
    const double r = radius0 * std::ldexp(1.0, l);
    p.conv.push_back(radius_neighbors(p.points[l], p.points[l], r, limits[l]));
    if (l + 1 < levels) {
      p.sub.push_back(radius_neighbors(p.points[l + 1], p.points[l], r, limits[l]));
      p.up.push_back(nearest_indices(p.points[l], p.points[l + 1]));
    }
  }
  if (frames) add_local_frames(p, radius0);
  return p;
}

// Cells only grow with more points, so the count is found by bisection over prefixes of the points in distance
// order (the cell count does not depend on order); ties in distance go to the lower index.
Cloud crop_to_cells(const Cloud& pts, double cell, std::size_t cap, std::size_t* cells) {
  const std::size_t occupied = cap == 0 && !cells ? 0 : voxel_downsample(pts, cell).size();
  if (cells) *cells = occupied;
  if (cap == 0 || occupied <= cap) return pts;
  Eigen::Vector3f med;
  for (int a = 0; a < 3; ++a) {
    std::vector<float> c(pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i) c[i] = pts[i][a];
    std::nth_element(c.begin(), c.begin() + static_cast<std::ptrdiff_t>(c.size() / 2), c.end());
    med[a] = c[c.size() / 2];
  }
  std::vector<std::pair<float, int>> by(pts.size());
  for (std::size_t i = 0; i < pts.size(); ++i) by[i] = {(pts[i] - med).squaredNorm(), static_cast<int>(i)};
  std::sort(by.begin(), by.end());
  Cloud near(pts.size());
  for (std::size_t i = 0; i < by.size(); ++i) near[i] = pts[static_cast<std::size_t>(by[i].second)];
  std::size_t lo = 1, hi = pts.size();  // cells(first lo) <= cap < cells(first hi)
  while (hi - lo > 1) {
    const std::size_t mid = lo + (hi - lo) / 2;
    if (voxel_downsample(Cloud(near.begin(), near.begin() + static_cast<std::ptrdiff_t>(mid)), cell).size() <= cap)
      lo = mid;
    else
      hi = mid;
  }
  std::vector<int> idx(lo);
  for (std::size_t i = 0; i < lo; ++i) idx[i] = by[i].second;
  std::sort(idx.begin(), idx.end());  // back to the original order
  Cloud out(lo);
  for (std::size_t i = 0; i < lo; ++i) out[i] = pts[static_cast<std::size_t>(idx[i])];
  return out;
}

}  // namespace igasa
