// rpe_folded_bias / rpe_attention_folded: q.(Wp E + bp) = (Wp_h^T q_h).E + q_h.bp_h, never forming P.
#include <cmath>
#include <vector>

#include "detail.hpp"
#include "gse_simd.hpp"
#include "igasa/nn/ops.hpp"

namespace igasa {
namespace nn {

namespace {
constexpr int kLanes = 16;  // the width of detail::tree16

// Dot products of one embedding e (d) with the H folded queries, in kLanes independent partial sums combined
// in a fixed order: the compiler vectorises it without reassociating, so the result is the same everywhere.
__attribute__((always_inline)) inline float lane_dot(const float* __restrict e, const float* __restrict q,
                                                     std::int64_t d) {
  float acc[kLanes] = {0.f};
  std::int64_t c = 0;
  for (; c + kLanes <= d; c += kLanes)
    for (int l = 0; l < kLanes; ++l) acc[l] += e[c + l] * q[c + l];
  for (int l = 0; c + l < d; ++l) acc[l] += e[c + l] * q[c + l];
  return detail::tree16(acc);
}

// bias[h stride + j] = (qe_h . E_j + qb_h) scale for cnt embeddings E_j (rows of d floats). Compiled per ISA level.
IGASA_CLONES
void fold_kernel(const float* E, std::int64_t cnt, const float* qe, const float* qb, int heads, std::int64_t d,
                 float scale, float* bias, std::int64_t stride) {
  for (std::int64_t j = 0; j < cnt; ++j)
    for (int h = 0; h < heads; ++h)
      bias[h * stride + j] = (lane_dot(E + j * d, qe + h * d, d) + qb[h]) * scale;
}

// Vector path of fold_kernel (d % 16 == 0, H <= 8): E_j read back 16 channels at a time.
template <int H, typename V>
__attribute__((always_inline)) inline void fold_rows_h(const float* E, std::int64_t cnt, const float* qe,
                                                       const float* qb, std::int64_t d, float scale, float* bias,
                                                       std::int64_t stride) {
  constexpr int W = detail::lanes<V>();
  for (std::int64_t j = 0; j < cnt; ++j) {
    detail::FoldAcc<H, V> acc;
    for (int c0 = 0; c0 < d; c0 += 16)
      for (int s = 0; s < 16 / W; ++s) {
        V e;
        detail::loadv(e, E + j * d + c0 + s * W);
        acc.add(e, qe, d, c0, s);
      }
    float sum[H];
    acc.sums(sum);
    for (int h = 0; h < H; ++h) bias[h * stride + j] = (sum[h] + qb[h]) * scale;
  }
}

// The fused path: E_ij built in registers and folded at once, never stored.
template <int H, int K, typename V>
__attribute__((always_inline)) inline void gse_fold_rows_hk(const detail::GseRowArgs& a, std::int64_t cnt,
                                                            const float* qe, const float* qb, float scale,
                                                            float* bias, std::int64_t stride) {
  constexpr int W = detail::lanes<V>();
  for (std::int64_t j = 0; j < cnt; ++j) {
    const detail::EntryLookups<K> L = detail::entry_lookups<K>(a, j);
    detail::FoldAcc<H, V> acc;
    for (int c0 = 0; c0 < a.d; c0 += 16)
      for (int s = 0; s < 16 / W; ++s) {
        V e;
        detail::entry_part<K>(L, a.d, c0 + s * W, e);
        acc.add(e, qe, a.d, c0, s);
      }
    float sum[H];
    acc.sums(sum);
    for (int h = 0; h < H; ++h) bias[h * stride + j] = (sum[h] + qb[h]) * scale;
  }
}

template <typename V>
__attribute__((always_inline)) inline void fold_vec_w(const float* E, std::int64_t cnt, const float* qe,
                                                      const float* qb, int heads, std::int64_t d, float scale,
                                                      float* bias, std::int64_t stride) {
  switch (heads) {
    case 1: fold_rows_h<1, V>(E, cnt, qe, qb, d, scale, bias, stride); break;
    case 2: fold_rows_h<2, V>(E, cnt, qe, qb, d, scale, bias, stride); break;
    case 3: fold_rows_h<3, V>(E, cnt, qe, qb, d, scale, bias, stride); break;
    case 4: fold_rows_h<4, V>(E, cnt, qe, qb, d, scale, bias, stride); break;
    case 5: fold_rows_h<5, V>(E, cnt, qe, qb, d, scale, bias, stride); break;
    case 6: fold_rows_h<6, V>(E, cnt, qe, qb, d, scale, bias, stride); break;
    case 7: fold_rows_h<7, V>(E, cnt, qe, qb, d, scale, bias, stride); break;
    default: fold_rows_h<8, V>(E, cnt, qe, qb, d, scale, bias, stride); break;
  }
}
IGASA_WIDTH_VARIANTS(fold_vec,
                     (const float* E, std::int64_t cnt, const float* qe, const float* qb, int heads, std::int64_t d,
                      float scale, float* bias, std::int64_t stride),
                     (E, cnt, qe, qb, heads, d, scale, bias, stride))

// Whether the fused kernel has an instance for (heads, k); other sizes build E chunks and fold them (same bits).
bool have_fused(int heads, int k) { return (heads == 1 || heads == 2 || heads == 4 || heads == 8) && k >= 0 && k <= 4; }

template <int H, typename V>
__attribute__((always_inline)) inline void gse_fold_h(const detail::GseRowArgs& a, std::int64_t cnt, const float* qe,
                                                      const float* qb, float scale, float* bias,
                                                      std::int64_t stride) {
  switch (a.k) {
    case 0: gse_fold_rows_hk<H, 0, V>(a, cnt, qe, qb, scale, bias, stride); break;
    case 1: gse_fold_rows_hk<H, 1, V>(a, cnt, qe, qb, scale, bias, stride); break;
    case 2: gse_fold_rows_hk<H, 2, V>(a, cnt, qe, qb, scale, bias, stride); break;
    case 3: gse_fold_rows_hk<H, 3, V>(a, cnt, qe, qb, scale, bias, stride); break;
    default: gse_fold_rows_hk<H, 4, V>(a, cnt, qe, qb, scale, bias, stride); break;
  }
}

template <typename V>
__attribute__((always_inline)) inline void gse_fold_vec_w(const detail::GseRowArgs& a, std::int64_t cnt,
                                                          const float* qe, const float* qb, int heads, float scale,
                                                          float* bias, std::int64_t stride) {
  switch (heads) {
    case 1: gse_fold_h<1, V>(a, cnt, qe, qb, scale, bias, stride); break;
    case 2: gse_fold_h<2, V>(a, cnt, qe, qb, scale, bias, stride); break;
    case 4: gse_fold_h<4, V>(a, cnt, qe, qb, scale, bias, stride); break;
    default: gse_fold_h<8, V>(a, cnt, qe, qb, scale, bias, stride); break;
  }
}
IGASA_WIDTH_VARIANTS(gse_fold_vec,
                     (const detail::GseRowArgs& a, std::int64_t cnt, const float* qe, const float* qb, int heads,
                      float scale, float* bias, std::int64_t stride),
                     (a, cnt, qe, qb, heads, scale, bias, stride))

// bias for cnt stored embeddings, by whichever path (d, H) selects.
void fold_any(const float* E, std::int64_t cnt, const float* qe, const float* qb, int heads, std::int64_t d,
              float scale, float* bias, std::int64_t stride) {
  if (detail::fold_vector_path(d, heads)) fold_vec(E, cnt, qe, qb, heads, d, scale, bias, stride);
  else fold_kernel(E, cnt, qe, qb, heads, d, scale, bias, stride);
}

// The folded queries of rows [r0, r0 + rows) of q: qe (rows, H, d) with qe_ih = Wp_h^T q_ih, and qb (rows, H) with
// qb_ih = q_ih . bp_h. One GEMM per head: Q_h (rows x d_h) times the d_h rows of Wp that belong to head h.
void fold_queries(const Tensor& q, std::int64_t r0, std::int64_t rows, const Tensor& Wp, const Tensor& bp, int heads,
                  Tensor& qe, std::vector<float>& qb) {
  const std::int64_t d = q.size(1), dh = d / heads;
  qe.resize(Shape{rows, heads, d});
  qb.assign(static_cast<std::size_t>(rows * heads), 0.f);
  for (int h = 0; h < heads; ++h) {
    detail::GemmRhs rhs;
    rhs.set(Wp.data() + h * dh * d, d, dh, d, /*transposed=*/false);
    const std::int64_t nb = detail::num_blocks(rows);
#pragma omp parallel for schedule(static) if (detail::worth_threads(static_cast<double>(rows) * dh * d))
    for (std::int64_t blk = 0; blk < nb; ++blk) {
      const std::int64_t b0 = blk * detail::kRowBlock, m = std::min(detail::kRowBlock, rows - b0);
      rhs.multiply(q.data() + (r0 + b0) * d + h * dh, d, qe.data() + (b0 * heads + h) * d, heads * d, m);
    }
  }
  for (std::int64_t r = 0; r < rows; ++r) {
    const float* qi = q.data() + (r0 + r) * d;
    for (int h = 0; h < heads; ++h) {
      float sb = 0.f;
      for (std::int64_t c = h * dh; c < (h + 1) * dh; ++c) sb += qi[c] * bp.data()[c];
      qb[static_cast<std::size_t>(r * heads + h)] = sb;
    }
  }
}

void check_fold(const Tensor& q, std::int64_t d, const Tensor& Wp, const Tensor& bp, int heads, const char* op) {
  detail::require(q.ndim() == 2 && q.size(1) == d, op, "q width must equal the embedding width");
  detail::require(Wp.ndim() == 2 && Wp.size(0) == d && Wp.size(1) == d && bp.numel() == d, op, "Wp must be (d, d)");
  detail::require(heads > 0 && d % heads == 0, op, "d must be a multiple of heads");
}
}  // namespace

void rpe_folded_bias(const Tensor& q, const Tensor& E_rows, const Tensor& Wp, const Tensor& bp, int heads,
                     std::int64_t row_begin, Tensor& bias) {
  detail::require(E_rows.ndim() == 3, "rpe_folded_bias", "E_rows must be (rows, N, d)");
  const std::int64_t rows = E_rows.size(0), n = E_rows.size(1), d = E_rows.size(2);
  check_fold(q, d, Wp, bp, heads, "rpe_folded_bias");
  detail::require(row_begin >= 0 && row_begin + rows <= q.size(0), "rpe_folded_bias", "row range");
  const float scale = 1.f / std::sqrt(static_cast<float>(d / heads));
  bias.resize(Shape{heads, rows, n});
  Tensor qe;
  std::vector<float> qb;
  fold_queries(q, row_begin, rows, Wp, bp, heads, qe, qb);
#pragma omp parallel for schedule(static) if (detail::worth_threads(static_cast<double>(rows) * n * d * heads * 2))
  for (std::int64_t r = 0; r < rows; ++r)
    fold_any(E_rows.data() + r * n * d, n, qe.data() + r * heads * d, qb.data() + r * heads, heads, d, scale,
             bias.data() + r * n, rows * n);
}

void rpe_folded_bias_gse(const Tensor& q, const GseGeometry& g, const GseParams& p, const GseTables& t,
                         const Tensor& Wp, const Tensor& bp, int heads, Tensor& bias) {
  const std::int64_t n = g.n, d = t.d;
  check_fold(q, d, Wp, bp, heads, "rpe_folded_bias_gse");
  detail::require(q.size(0) == n, "rpe_folded_bias_gse", "q rows must equal the number of nodes");
  const float scale = 1.f / std::sqrt(static_cast<float>(d / heads));
  bias.resize(Shape{heads, n, n});
  Tensor qe;
  std::vector<float> qb;
  fold_queries(q, 0, n, Wp, bp, heads, qe, qb);
  // E_ij is built in registers and folded at once (vector path), or lives only in a chunk of a few dozen entries
  // (L1) between the table look-up and the H dot products.
  const std::int64_t chunk = std::max<std::int64_t>(8, 8192 / std::max<std::int64_t>(1, d));
  const bool fused = detail::gse_vector_path(d, g.k) && detail::fold_vector_path(d, heads) && have_fused(heads, g.k);
#pragma omp parallel if (detail::worth_threads(static_cast<double>(n) * n * d * (heads + 8)))
  {
    detail::GseScratch w(static_cast<int>(d));
    std::vector<float> e(static_cast<std::size_t>(fused ? 0 : chunk * d));
#pragma omp for schedule(static)
    for (std::int64_t i = 0; i < n; ++i)
      for (std::int64_t j0 = 0; j0 < n; j0 += chunk) {
        const std::int64_t j1 = std::min(n, j0 + chunk);
        const float* qi = qe.data() + i * heads * d;
        const float* bi = qb.data() + i * heads;
        float* out = bias.data() + i * n + j0;
        if (fused) {
          const detail::GseRowArgs a = detail::gse_row_prepare(g, p, t, i, j0, j1, w);
          gse_fold_vec(a, j1 - j0, qi, bi, heads, scale, out, n * n);
        } else {
          detail::gse_entries(g, p, t, i, j0, j1, e.data(), w);
          fold_any(e.data(), j1 - j0, qi, bi, heads, d, scale, out, n * n);
        }
      }
  }
}

void rpe_attention_folded(const Tensor& q, const Tensor& k, const Tensor& v, const Tensor& E, const Tensor& Wp,
                          const Tensor& bp, int heads, Tensor& out) {
  Tensor bias;
  rpe_folded_bias(q, E, Wp, bp, heads, 0, bias);
  AttentionBias b;
  b.per_head = &bias;
  multi_head_attention(q, k, v, heads, b, out);
}

}  // namespace nn
}  // namespace igasa
