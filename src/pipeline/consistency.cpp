#include "igasa/pipeline/consistency.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>

#include "igasa/pipeline/refine.hpp"
#include "igasa/pipeline/search.hpp"

namespace igasa {

namespace {

/// Hard-compatibility rows as bitsets, so second-order compatibility |C_s & C_j| is a popcount loop.
struct BitMatrix {
  int n = 0, words = 0;
  std::vector<std::uint64_t> bits;
  void init(int n_) {
    n = n_;
    words = (n + 63) / 64;
    bits.assign(static_cast<std::size_t>(n) * words, 0ull);
  }
  std::uint64_t* row(int i) { return bits.data() + static_cast<std::size_t>(i) * words; }
  const std::uint64_t* row(int i) const { return bits.data() + static_cast<std::size_t>(i) * words; }
  bool get(int i, int j) const { return (row(i)[j >> 6] >> (j & 63)) & 1ull; }
#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__) && !defined(__SANITIZE_THREAD__)
  // The baseline x86-64 target has no popcnt instruction; dispatch to it at run time where the CPU has it (not
  // under ThreadSanitizer, whose runtime is not up yet when ifunc resolvers run).
  __attribute__((target_clones("popcnt", "default")))
#endif
  int and_count(int i, int j) const {
    const std::uint64_t* a = row(i);
    const std::uint64_t* b = row(j);
    int c = 0;
    for (int w = 0; w < words; ++w) c += __builtin_popcountll(a[w] & b[w]);
    return c;
  }
};

Eigen::Isometry3d fit(const std::vector<Eigen::Vector3d>& P, const std::vector<Eigen::Vector3d>& Q,
                      const std::vector<int>& idx, const std::vector<double>& w, bool* ok) {
  std::vector<Eigen::Vector3d> p, q;
  p.reserve(idx.size());
  q.reserve(idx.size());
  for (int i : idx) {
    p.push_back(P[i]);
    q.push_back(Q[i]);
  }
  const KabschResult k = weighted_kabsch(p, q, w);
  *ok = k.ok;
  return k.T;
}

std::vector<int> inliers_of(const std::vector<Eigen::Vector3d>& P, const std::vector<Eigen::Vector3d>& Q,
                            const Eigen::Isometry3d& T, double r) {
  std::vector<int> in;
  const double r2 = r * r;
  for (std::size_t i = 0; i < P.size(); ++i)
    if ((T * P[i] - Q[i]).squaredNorm() < r2) in.push_back(static_cast<int>(i));
  return in;
}

}  // namespace

int count_inliers(const PointMatches& matches, const Eigen::Isometry3d& T, double radius) {
  const double r2 = radius * radius;
  int c = 0;
  for (const auto& m : matches)
    if ((T * m.p.cast<double>() - m.q.cast<double>()).squaredNorm() < r2) ++c;
  return c;
}

std::vector<int> top_weighted(const PointMatches& matches, int max_n) {
  std::vector<int> order;
  for (std::size_t i = 0; i < matches.size(); ++i)
    if (matches[i].p.allFinite() && matches[i].q.allFinite() && std::isfinite(matches[i].weight))
      order.push_back(static_cast<int>(i));
  if (static_cast<int>(order.size()) > std::max(0, max_n)) {
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return matches[a].weight > matches[b].weight; });
    order.resize(static_cast<std::size_t>(std::max(0, max_n)));
    std::sort(order.begin(), order.end());
  }
  return order;
}

Hypothesis estimate_initial_pose(const PointMatches& matches, const SeedingParams& prm) {
  Hypothesis best;
  // 1. Finite candidates, capped by weight (ties by index), kept in input order.
  const std::vector<int> order = top_weighted(matches, prm.max_candidates);
  const int n = static_cast<int>(order.size());
  best.num_used = n;
  if (n < 3) return best;
  std::vector<Eigen::Vector3d> P(n), Q(n);
  for (int i = 0; i < n; ++i) {
    P[i] = matches[order[i]].p.cast<double>();
    Q[i] = matches[order[i]].q.cast<double>();
  }

  // 2. Soft (beta) and hard (C) pairwise compatibility of distance preservation.
  const double s2 = prm.sigma_cg * prm.sigma_cg;
  const double tau = prm.inlier_radius;
  std::vector<float> beta(static_cast<std::size_t>(n) * n, 0.f);
  BitMatrix C;
  C.init(n);
  // Coordinates as float columns so the row loop below vectorizes (this is the O(n^2) part of the back end).
  std::vector<float> px(n), py(n), pz(n), qx(n), qy(n), qz(n);
  for (int i = 0; i < n; ++i) {
    px[i] = static_cast<float>(P[i].x()), py[i] = static_cast<float>(P[i].y()), pz[i] = static_cast<float>(P[i].z());
    qx[i] = static_cast<float>(Q[i].x()), qy[i] = static_cast<float>(Q[i].y()), qz[i] = static_cast<float>(Q[i].z());
  }
  const float inv_s2 = static_cast<float>(1.0 / s2), tauf = static_cast<float>(tau);
#pragma omp parallel for schedule(static)
  for (int a = 0; a < n; ++a) {
    float* brow = beta.data() + static_cast<std::size_t>(a) * n;
    std::vector<float> dd(n);
    for (int b = 0; b < n; ++b) {
      const float dpx = px[a] - px[b], dpy = py[a] - py[b], dpz = pz[a] - pz[b];
      const float dqx = qx[a] - qx[b], dqy = qy[a] - qy[b], dqz = qz[a] - qz[b];
      const float d = std::sqrt(dpx * dpx + dpy * dpy + dpz * dpz) - std::sqrt(dqx * dqx + dqy * dqy + dqz * dqz);
      dd[b] = d;
      brow[b] = std::max(0.f, 1.f - d * d * inv_s2);
    }
    brow[a] = 0.f;
    std::uint64_t* crow = C.row(a);
    for (int b = 0; b < n; ++b)
      if (b != a && std::abs(dd[b]) < tauf) crow[b >> 6] |= (1ull << (b & 63));
  }

  // 3. Leading eigenvector of beta by power iteration. Rows go in fixed blocks of kRows, each one GEMV, so the
  //    sums do not depend on how many threads share the blocks.
  using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const Eigen::Map<const RowMat> B(beta.data(), n, n);
  Eigen::VectorXf v = Eigen::VectorXf::Constant(n, 1.f / std::sqrt(static_cast<float>(n))), nv(n);
  constexpr int kRows = 64;
  const int nblk = (n + kRows - 1) / kRows;
  for (int it = 0; it < prm.power_iterations; ++it) {
#pragma omp parallel for schedule(static)
    for (int b = 0; b < nblk; ++b) {
      const int r0 = b * kRows, rn = std::min(kRows, n - r0);
      nv.segment(r0, rn).noalias() = B.middleRows(r0, rn) * v;
    }
    double norm = 0;
    for (int a = 0; a < n; ++a) norm += static_cast<double>(nv[a]) * nv[a];
    norm = std::sqrt(norm);
    if (!(norm > 0)) break;
    v = (nv.cast<double>() / norm).cast<float>();
  }

  // 4. Seeds: spatial non-maximum suppression on the source side, then the best-scored survivors.
  std::vector<char> keep(n, 1);
  {
    Cloud Pf(n);
    for (int a = 0; a < n; ++a) Pf[a] = P[a].cast<float>();
    const KdTree tree(Pf);
#pragma omp parallel for schedule(static)
    for (int a = 0; a < n; ++a) {
      std::vector<int> idx;
      std::vector<float> d;
      tree.radius(Pf[a], static_cast<float>(prm.nms_radius), 0, idx, d);
      for (int b : idx) {
        if (b == a) continue;
        if (v[b] > v[a] || (v[b] == v[a] && b < a)) {
          keep[a] = 0;
          break;
        }
      }
    }
  }
  std::vector<int> seeds;
  for (int a = 0; a < n; ++a)
    if (keep[a]) seeds.push_back(a);
  std::stable_sort(seeds.begin(), seeds.end(), [&](int a, int b) { return v[a] > v[b]; });
  if (static_cast<int>(seeds.size()) > prm.num_seeds) seeds.resize(prm.num_seeds);
  const int ns = static_cast<int>(seeds.size());

  // 5. Each seed grows its consensus set by second-order compatibility and proposes a pose.
  std::vector<Eigen::Isometry3d> T(ns, Eigen::Isometry3d::Identity());
  std::vector<int> score(ns, -1);
#pragma omp parallel for schedule(static)
  for (int si = 0; si < ns; ++si) {
    const int s = seeds[si];
    std::vector<std::pair<int, int>> sc;  // (SC2 value, index)
    for (int j = 0; j < n; ++j)
      if (j != s && C.get(s, j)) sc.emplace_back(C.and_count(s, j), j);
    const float* brow = beta.data() + static_cast<std::size_t>(s) * n;
    std::sort(sc.begin(), sc.end(), [&](const std::pair<int, int>& x, const std::pair<int, int>& y) {
      if (x.first != y.first) return x.first > y.first;
      if (brow[x.second] != brow[y.second]) return brow[x.second] > brow[y.second];
      return x.second < y.second;
    });
    if (static_cast<int>(sc.size()) > prm.seed_k) sc.resize(prm.seed_k);
    if (sc.size() < 2) continue;
    // Grow a near-clique: a partner joins only if it is hard-compatible with nearly all members so far, so a few
    // true matches are not outvoted by the many false ones that each happen to agree with the seed alone.
    std::vector<int> idx{s};
    std::vector<double> w{1.0};
    for (const auto& e : sc) {
      const int j = e.second;
      int agree = 0;
      for (int m : idx) agree += C.get(j, m) ? 1 : 0;
      if (agree * 10 < static_cast<int>(idx.size()) * 9) continue;
      idx.push_back(j);
      w.push_back(std::max(1e-3, static_cast<double>(brow[j])));
    }
    if (idx.size() < 3) continue;
    bool ok = false;
    Eigen::Isometry3d Ts = fit(P, Q, idx, w, &ok);
    if (!ok) continue;
    // One refit on the hypothesis' own inliers sharpens a pose grown from a small neighbourhood.
    std::vector<int> in = inliers_of(P, Q, Ts, tau);
    if (in.size() >= 3) {
      bool ok2 = false;
      const Eigen::Isometry3d T2 = fit(P, Q, in, std::vector<double>(in.size(), 1.0), &ok2);
      if (ok2 && inliers_of(P, Q, T2, tau).size() >= in.size()) {
        Ts = T2;
        in = inliers_of(P, Q, Ts, tau);
      }
    }
    T[si] = Ts;
    score[si] = static_cast<int>(in.size());
  }

  int bi = -1;
  for (int si = 0; si < ns; ++si)
    if (score[si] > (bi < 0 ? -1 : score[bi])) bi = si;
  if (bi < 0 || score[bi] < 3) return best;
  // The strongest competing hypothesis: a pose clearly different from the winner. A true pose usually gathers far
  // more support than any alternative; a wrong one competes with others of similar support.
  // "Clearly different" = it explains a different set: most of its inliers are not the winner's.
  {
    const std::vector<int> win = inliers_of(P, Q, T[bi], tau);
    std::vector<char> is_win(n, 0);
    for (int i : win) is_win[i] = 1;
    for (int si = 0; si < ns; ++si) {
      if (score[si] <= best.runner_up || si == bi) continue;
      const std::vector<int> in = inliers_of(P, Q, T[si], tau);
      int shared = 0;
      for (int i : in) shared += is_win[i];
      if (shared * 2 < static_cast<int>(in.size())) best.runner_up = static_cast<int>(in.size());
    }
  }

  // 6. Refit the winner on its inliers until the set stops growing.
  Eigen::Isometry3d Tb = T[bi];
  std::vector<int> in = inliers_of(P, Q, Tb, tau);
  for (int it = 0; it < 5; ++it) {
    bool ok = false;
    const Eigen::Isometry3d T2 = fit(P, Q, in, std::vector<double>(in.size(), 1.0), &ok);
    if (!ok) break;
    std::vector<int> in2 = inliers_of(P, Q, T2, tau);
    if (in2.size() < in.size()) break;
    const bool same = (in2 == in);
    Tb = T2;
    in.swap(in2);
    if (same) break;
  }
  best.T = Tb;
  best.inliers = static_cast<int>(in.size());
  best.ok = true;
  return best;
}

PointMatches geometric_topk(const PointMatches& matches, const Eigen::Isometry3d& T, double sigma, int k,
                            double min_score, bool reweight) {
  std::vector<std::pair<double, int>> s;
  s.reserve(matches.size());
  const double s2 = sigma * sigma;
  for (std::size_t i = 0; i < matches.size(); ++i) {
    const double r2 = (T * matches[i].p.cast<double>() - matches[i].q.cast<double>()).squaredNorm();
    const double g = std::exp(-r2 / s2);
    if (std::isfinite(g) && g >= min_score) s.emplace_back(g, static_cast<int>(i));
  }
  std::sort(s.begin(), s.end(), [](const std::pair<double, int>& a, const std::pair<double, int>& b) {
    return a.first > b.first || (a.first == b.first && a.second < b.second);
  });
  if (static_cast<int>(s.size()) > k) s.resize(k);
  PointMatches out;
  out.reserve(s.size());
  for (const auto& e : s) {
    PointMatch m = matches[e.second];
    if (reweight) m.weight *= static_cast<float>(e.first);
    out.push_back(m);
  }
  return out;
}

}  // namespace igasa
