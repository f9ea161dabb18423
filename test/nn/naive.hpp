#pragma once
// Naive reference implementations (plain loops, double accumulation) of the nn ops, and test helpers.

#include "common/threads.hpp"
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "igasa/nn/ops.hpp"
#include "igasa/nn/tensor.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace naive {

using igasa::test::with_threads;
using igasa::Cloud;
using igasa::NeighborList;
using igasa::nn::Shape;
using igasa::nn::Tensor;

inline Tensor random(const Shape& s, std::uint32_t seed, float lo = -1.f, float hi = 1.f) {
  std::mt19937 g(seed);
  std::uniform_real_distribution<float> u(lo, hi);
  Tensor t(s);
  for (std::int64_t i = 0; i < t.numel(); ++i) t.data()[i] = u(g);
  return t;
}

inline Cloud random_cloud(std::size_t n, std::uint32_t seed, float extent = 1.f) {
  std::mt19937 g(seed);
  std::uniform_real_distribution<float> u(0.f, extent);
  Cloud c(n);
  for (auto& p : c) p = Eigen::Vector3f(u(g), u(g), u(g));
  return c;
}

// Runs f with n OpenMP threads (no-op without OpenMP).
inline bool bit_equal(const Tensor& a, const Tensor& b) {
  if (a.shape() != b.shape()) return false;
  for (std::int64_t i = 0; i < a.numel(); ++i) {
    std::uint32_t x, y;
    std::memcpy(&x, a.data() + i, 4);
    std::memcpy(&y, b.data() + i, 4);
    if (x != y) return false;
  }
  return true;
}

inline Tensor linear(const Tensor& x, const Tensor& W, const Tensor* b) {
  const auto n = x.size(0), in = x.size(1), out = W.size(0);
  Tensor y(Shape{n, out});
  for (std::int64_t i = 0; i < n; ++i)
    for (std::int64_t o = 0; o < out; ++o) {
      double s = b ? b->data()[o] : 0.0;
      for (std::int64_t c = 0; c < in; ++c) s += static_cast<double>(x(i, c)) * W(o, c);
      y(i, o) = static_cast<float>(s);
    }
  return y;
}

inline Tensor kpconv(const Cloud& q, const Cloud& s, const NeighborList& nb, const Tensor& f, const Tensor& kp,
                     const Tensor& W, const Tensor* bias, float sigma) {
  const auto K = kp.size(0), a = f.size(1), b = W.size(2);
  Tensor out(Shape{nb.rows, b});
  for (int i = 0; i < nb.rows; ++i) {
    std::vector<double> A(static_cast<std::size_t>(K * a), 0.0);
    int n = 0;
    for (int j = 0; j < nb.width; ++j) {
      const int idx = nb.at(i, j);
      // Shadow neighbours literally as the spec defines them: position 1e6, zero feature.
      const Eigen::Vector3d p = idx == nb.shadow ? Eigen::Vector3d(1e6, 1e6, 1e6) : s[idx].cast<double>();
      double fsum = 0.0;
      for (std::int64_t c = 0; c < a; ++c) fsum += idx == nb.shadow ? 0.0 : f(idx, c);
      if (idx != nb.shadow && fsum > 0) ++n;
      const Eigen::Vector3d y = p - q[i].cast<double>();
      for (std::int64_t k = 0; k < K; ++k) {
        const Eigen::Vector3d xk(kp(k, 0), kp(k, 1), kp(k, 2));
        const double h = std::max(0.0, 1.0 - (y - xk).norm() / sigma);
        for (std::int64_t c = 0; c < a; ++c) A[k * a + c] += h * (idx == nb.shadow ? 0.0 : f(idx, c));
      }
    }
    for (std::int64_t o = 0; o < b; ++o) {
      double acc = 0.0;
      for (std::int64_t k = 0; k < K; ++k)
        for (std::int64_t c = 0; c < a; ++c) acc += A[k * a + c] * W(k, c, o);
      out(i, o) = static_cast<float>(acc / std::max(1, n) + (bias ? bias->data()[o] : 0.0));
    }
  }
  return out;
}

inline Tensor group_norm(const Tensor& x, const Tensor& g, const Tensor& b, double eps = 1e-5) {
  const auto n = x.size(0), C = x.size(1);
  const auto G = std::min<std::int64_t>(32, C), cpg = C / G;
  Tensor y(x.shape());
  for (std::int64_t q = 0; q < G; ++q) {
    double s = 0, ss = 0;
    for (std::int64_t i = 0; i < n; ++i)
      for (std::int64_t c = q * cpg; c < (q + 1) * cpg; ++c) s += x(i, c);
    const double mean = s / (n * cpg);
    for (std::int64_t i = 0; i < n; ++i)
      for (std::int64_t c = q * cpg; c < (q + 1) * cpg; ++c) ss += (x(i, c) - mean) * (x(i, c) - mean);
    const double var = ss / (n * cpg);
    for (std::int64_t i = 0; i < n; ++i)
      for (std::int64_t c = q * cpg; c < (q + 1) * cpg; ++c)
        y(i, c) = static_cast<float>((x(i, c) - mean) / std::sqrt(var + eps) * g(c) + b(c));
  }
  return y;
}

inline Tensor layer_norm(const Tensor& x, const Tensor& g, const Tensor& b, double eps = 1e-5) {
  const auto n = x.size(0), C = x.size(1);
  Tensor y(x.shape());
  for (std::int64_t i = 0; i < n; ++i) {
    double s = 0, ss = 0;
    for (std::int64_t c = 0; c < C; ++c) s += x(i, c);
    const double mean = s / C;
    for (std::int64_t c = 0; c < C; ++c) ss += (x(i, c) - mean) * (x(i, c) - mean);
    for (std::int64_t c = 0; c < C; ++c) y(i, c) = static_cast<float>((x(i, c) - mean) / std::sqrt(ss / C + eps) * g(c) + b(c));
  }
  return y;
}

// Softmax of logits rows in double; masked = -inf; fully masked -> zeros.
inline std::vector<double> softmax(const std::vector<double>& l) {
  double mx = -std::numeric_limits<double>::infinity();
  for (double v : l) mx = std::max(mx, v);
  std::vector<double> p(l.size(), 0.0);
  if (!(mx > -std::numeric_limits<double>::infinity())) return p;
  double s = 0;
  for (std::size_t j = 0; j < l.size(); ++j) s += (p[j] = std::exp(l[j] - mx));
  for (double& v : p) v /= s;
  return p;
}

// Multi-head attention with a bias callback bias(h, i, j) (already scaled) and optional mask.
template <typename Bias>
Tensor attention(const Tensor& q, const Tensor& k, const Tensor& v, int H, Bias bias, const std::uint8_t* mask = nullptr) {
  const auto nq = q.size(0), nk = k.size(0), d = q.size(1), dh = d / H;
  Tensor out(Shape{nq, d});
  for (int h = 0; h < H; ++h)
    for (std::int64_t i = 0; i < nq; ++i) {
      std::vector<double> l(static_cast<std::size_t>(nk));
      for (std::int64_t j = 0; j < nk; ++j) {
        double s = 0;
        for (std::int64_t c = h * dh; c < (h + 1) * dh; ++c) s += static_cast<double>(q(i, c)) * k(j, c);
        l[j] = s / std::sqrt(static_cast<double>(dh)) + bias(h, i, j);
        if (mask && !mask[i * nk + j]) l[j] = -std::numeric_limits<double>::infinity();
      }
      const auto p = softmax(l);
      for (std::int64_t c = h * dh; c < (h + 1) * dh; ++c) {
        double s = 0;
        for (std::int64_t j = 0; j < nk; ++j) s += p[j] * v(j, c);
        out(i, c) = static_cast<float>(s);
      }
    }
  return out;
}

}  // namespace naive
