#include "igasa/pipeline/search.hpp"

#include <flann/flann.hpp>

#include <algorithm>
#include <numeric>

namespace igasa {

// The single kd-tree is queried through findNeighbors with a result set per query: the same search, and the same
// result sets, that flann::Index::knnSearch / radiusSearch use (KNNSimpleResultSet up to FLANN's heap threshold
// of 250 neighbours, KNNUniqueResultSet above; RadiusResultSet), without their per-call OpenMP region, matrix
// wrappers and allocations, which cost several times the search itself on these small queries.
using Tree = flann::KDTreeSingleIndex<flann::L2_Simple<float>>;

struct KdTree::Impl {
  std::vector<float> data;  // row-major N x 3, owned: FLANN keeps a pointer into it
  std::unique_ptr<Tree> index;
  flann::SearchParams params{flann::FLANN_CHECKS_UNLIMITED, 0.0f, true};  // exact
};

KdTree::KdTree(const Cloud& points) : impl_(new Impl), n_(points.size()) {
  impl_->data.resize(points.size() * 3);
  for (std::size_t i = 0; i < points.size(); ++i)
    for (int d = 0; d < 3; ++d) impl_->data[3 * i + d] = points[i][d];
  if (n_ == 0) return;
  flann::Matrix<float> m(impl_->data.data(), n_, 3);
  impl_->index.reset(new Tree(m, flann::KDTreeSingleIndexParams(15)));
  impl_->index->buildIndex();
}

KdTree::~KdTree() = default;

namespace {
// FLANN orders equal distances arbitrarily; a defined tie order keeps results reproducible.
void sort_by_dist_then_index(std::vector<int>& idx, std::vector<float>& d, int n) {
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return d[a] < d[b] || (d[a] == d[b] && idx[a] < idx[b]); });
  std::vector<int> i2(n);
  std::vector<float> d2(n);
  for (int k = 0; k < n; ++k) {
    i2[k] = idx[order[k]];
    d2[k] = d[order[k]];
  }
  idx.swap(i2);
  d.swap(d2);
}

/// The (at most two) entries of the result set @p rs reduced to the nearest, a tie broken by the smaller index;
/// -1 when it is empty.
template <class ResultSet>
int best_of_two(ResultSet& rs, float* sq_dist) {
  std::size_t ib[2] = {0, 0};
  float db[2] = {0.f, 0.f};
  const std::size_t n = std::min<std::size_t>(rs.size(), 2);
  if (n == 0) return -1;
  rs.copy(ib, db, n, true);
  const std::size_t b = n == 2 && db[1] == db[0] && ib[1] < ib[0] ? 1 : 0;
  if (sq_dist) *sq_dist = db[b];
  return static_cast<int>(ib[b]);
}
}  // namespace

int KdTree::knn(const Eigen::Vector3f& q, int k, std::vector<int>& idx, std::vector<float>& sq_dist) const {
  idx.clear();
  sq_dist.clear();
  if (n_ == 0 || k <= 0) return 0;
  k = static_cast<int>(std::min<std::size_t>(k, n_));
  // Ask for one more than needed so a tie at the k-th distance can be resolved by index.
  const int kk = static_cast<int>(std::min<std::size_t>(k + 1, n_));
  const float qq[3] = {q.x(), q.y(), q.z()};
  std::vector<std::size_t> ib(kk);
  std::vector<float> db(kk);
  auto search = [&](auto&& rs) {
    impl_->index->findNeighbors(rs, qq, impl_->params);
    const std::size_t f = std::min<std::size_t>(rs.size(), kk);
    rs.copy(ib.data(), db.data(), f, true);
    return f;
  };
  const std::size_t found = kk > 250 ? search(flann::KNNUniqueResultSet<float>(kk))
                                     : search(flann::KNNSimpleResultSet<float>(kk));
  std::vector<int> ii(ib.begin(), ib.begin() + static_cast<std::ptrdiff_t>(found));
  db.resize(found);
  sort_by_dist_then_index(ii, db, static_cast<int>(found));
  const int n = std::min(static_cast<int>(found), k);
  idx.assign(ii.begin(), ii.begin() + n);
  sq_dist.assign(db.begin(), db.begin() + n);
  return n;
}

int KdTree::nearest(const Eigen::Vector3f& q, float* sq_dist) const {
  if (n_ == 0) return -1;
  const float qq[3] = {q.x(), q.y(), q.z()};
  flann::KNNSimpleResultSet<float> rs(std::min<std::size_t>(2, n_));
  impl_->index->findNeighbors(rs, qq, impl_->params);
  return best_of_two(rs, sq_dist);
}

int KdTree::nearest_within(const Eigen::Vector3f& q, float max_sq_dist, float* sq_dist) const {
  if (n_ == 0 || !(max_sq_dist > 0.f)) return -1;
  // The two nearest within the radius, as nearest() takes two, so an exact tie resolves by index alike.
  const float qq[3] = {q.x(), q.y(), q.z()};
  flann::KNNRadiusResultSet<float> rs(max_sq_dist, 2);
  impl_->index->findNeighbors(rs, qq, impl_->params);
  float d = 0.f;
  const int j = best_of_two(rs, &d);
  if (j < 0 || !(d < max_sq_dist)) return -1;
  if (sq_dist) *sq_dist = d;
  return j;
}

int KdTree::radius(const Eigen::Vector3f& q, float r, int max_nn, std::vector<int>& idx,
                   std::vector<float>& sq_dist) const {
  idx.clear();
  sq_dist.clear();
  if (n_ == 0 || !(r > 0.f)) return 0;
  const float qq[3] = {q.x(), q.y(), q.z()};
  flann::RadiusResultSet<float> rs(r * r);
  impl_->index->findNeighbors(rs, qq, impl_->params);
  const std::size_t found = rs.size();
  std::vector<std::size_t> ib(found);
  std::vector<float> db(found);
  if (found) rs.copy(ib.data(), db.data(), found, true);
  // Strict d^2 < r^2, whatever FLANN's boundary convention.
  std::vector<int> ii;
  ii.reserve(found);
  std::size_t w = 0;
  for (std::size_t k = 0; k < found; ++k)
    if (db[k] < r * r) {
      ii.push_back(static_cast<int>(ib[k]));
      db[w++] = db[k];
    }
  db.resize(w);
  sort_by_dist_then_index(ii, db, static_cast<int>(w));
  const int n = (max_nn > 0) ? std::min<int>(max_nn, static_cast<int>(w)) : static_cast<int>(w);
  idx.assign(ii.begin(), ii.begin() + n);
  sq_dist.assign(db.begin(), db.begin() + n);
  return n;
}

}  // namespace igasa
