// softmax_rows: stable row softmax with an optional mask; a fully masked row becomes zeros.
#include <cmath>
#include <cstring>
#include <limits>

#include "detail.hpp"
#include "gse_simd.hpp"
#include "igasa/nn/ops.hpp"

namespace igasa {
namespace nn {

namespace detail {
namespace {
template <typename V>
struct IntLanes;
template <>
struct IntLanes<V4> {
  typedef std::int32_t T __attribute__((vector_size(16)));
};
template <>
struct IntLanes<V8> {
  typedef std::int32_t T __attribute__((vector_size(32)));
};
template <>
struct IntLanes<V16> {
  typedef std::int32_t T __attribute__((vector_size(64)));
};

// exp(x) on W lanes for the x <= 0 of a max-subtracted softmax row: round x log2(e) to n with the 1.5 * 2^23 trick,
// reduce r = x - n ln2 (two-part ln2), a degree-7 Taylor polynomial on |r| <= ln2/2 (truncation < 1e-8 relative,
// i.e. within float rounding), then scale by 2^n through the exponent bits. x <= -87.3 (masked -inf included) gives
// 0 exactly, and the clamp keeps 2^n a normal float. Written on vectors because GCC left the scalar loop
// unvectorised (the integer exponent, the selects): on a 1500-node outdoor pair it was 10 % of the pipeline.
template <typename V>
__attribute__((always_inline)) inline void exp_nonpos_v(const V& xin, V& out) {
  using I = typename IntLanes<V>::T;
  const V lo = V{} + -87.3f;
  const I keep = xin > lo;
  const V x = keep ? xin : lo;
  const V t = x * 1.44269504088896341f + 12582912.f;
  const V n = t - 12582912.f;
  const V r = (x - n * 0.693145751953125f) - n * 1.42860682030941723212e-6f;
  V p = V{} + 1.f / 5040.f;
  p = p * r + 1.f / 720.f;
  p = p * r + 1.f / 120.f;
  p = p * r + 1.f / 24.f;
  p = p * r + 1.f / 6.f;
  p = p * r + 0.5f;
  p = p * r + 1.f;
  p = p * r + 1.f;
  const I e = (__builtin_convertvector(n, I) + 127) << 23;
  V scale;
  std::memcpy(&scale, &e, sizeof scale);
  out = keep ? p * scale : V{};
}

template <typename V>
__attribute__((always_inline)) inline void softmax_row_w(float* r, std::int64_t m) {
  constexpr int W = lanes<V>();
  constexpr float kNegInf = -std::numeric_limits<float>::infinity();
  // The row max (exact, so its lane order does not matter).
  V mv = V{} + kNegInf;
  std::int64_t j = 0;
  for (; j + W <= m; j += W) {
    V v;
    loadv(v, r + j);
    mv = v > mv ? v : mv;
  }
  float mx = kNegInf;
  for (int l = 0; l < W; ++l) mx = mv[l] > mx ? mv[l] : mx;
  for (; j < m; ++j) mx = r[j] > mx ? r[j] : mx;
  if (!(mx > kNegInf)) {  // fully masked (or empty) row: zeros, never NaN
    for (std::int64_t k = 0; k < m; ++k) r[k] = 0.f;
    return;
  }
  j = 0;
  for (; j + W <= m; j += W) {
    V v, e;
    loadv(v, r + j);
    exp_nonpos_v<V>(v - mx, e);
    storev(r + j, e);
  }
  if (j < m) {  // the tail through the same lanes (padding -inf -> 0), so an entry's bits do not depend on its place
    float buf[W];
    for (int l = 0; l < W; ++l) buf[l] = j + l < m ? r[j + l] - mx : kNegInf;
    V v, e;
    loadv(v, buf);
    exp_nonpos_v<V>(v, e);
    storev(buf, e);
    for (int l = 0; j + l < m; ++l) r[j + l] = buf[l];
  }
  // Sixteen independent partial sums in a fixed order: vectorisable, and the same for any thread count.
  float acc[16] = {0.f};
  j = 0;
  for (; j + 16 <= m; j += 16)
    for (int l = 0; l < 16; ++l) acc[l] += r[j + l];
  for (int l = 0; j + l < m; ++l) acc[l] += r[j + l];
  for (int w = 8; w > 0; w /= 2)
    for (int l = 0; l < w; ++l) acc[l] += acc[l + w];
  const float inv = 1.f / acc[0];
  for (std::int64_t k = 0; k < m; ++k) r[k] *= inv;
}
}  // namespace

float softmax_exp(float x) {
  V4 e;
  exp_nonpos_v<V4>(V4{} + x, e);
  return e[0];
}

// Shared with the attention op: softmax of one row in place (mask entries already -inf), at the CPU's width.
IGASA_WIDTH_VARIANTS(softmax_row, (float* r, std::int64_t m), (r, m))
}  // namespace detail

void softmax_rows(Tensor& x, const std::uint8_t* mask) {
  detail::require_2d(x, "softmax_rows", "x");
  const std::int64_t n = x.size(0), m = x.size(1);
  constexpr float kNegInf = -std::numeric_limits<float>::infinity();
#pragma omp parallel for schedule(static) if (detail::worth_threads(static_cast<double>(n) * m * 10))
  for (std::int64_t i = 0; i < n; ++i) {
    float* r = x.data() + i * m;
    if (mask)
      for (std::int64_t j = 0; j < m; ++j)
        if (!mask[i * m + j]) r[j] = kNegInf;
    detail::softmax_row(r, m);
  }
}

}  // namespace nn
}  // namespace igasa
