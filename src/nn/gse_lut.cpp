// gse_embedding_lut: the GSE from per-channel look-up tables with linear interpolation (ARCHITECTURE 12.3).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "detail.hpp"
#include "gse_simd.hpp"
#include "igasa/nn/ops.hpp"

namespace igasa {
namespace nn {

namespace detail {
float gse_angle(const Eigen::Vector3f& pi, const Eigen::Vector3f& pj, const Eigen::Vector3f& pn, float factor);
}

namespace {
// Table row r holds proj(s((r - 1) step)): one node before 0 so that every interval has the four neighbours the
// cubic interpolation needs.
std::vector<float> tabulate(const Tensor& W, const Tensor& b, std::int64_t nodes, float step) {
  const int d = static_cast<int>(W.size(0));
  std::vector<float> t(static_cast<std::size_t>(nodes));
  for (std::int64_t i = 0; i < nodes; ++i) t[static_cast<std::size_t>(i)] = static_cast<float>(static_cast<double>(i - 1) * step);
  Tensor s, y;
  sinusoidal_embedding(t.data(), nodes, d, s);
  linear(s, W, &b, y);
  return std::vector<float>(y.data(), y.data() + y.numel());
}

// Four-point (cubic Lagrange) interpolation of the table at x (in grid steps, x >= 0) into out (d values), or
// its channel-wise max with out. Its error is O(step^4), so a coarse grid (1/32) is accurate to float rounding
// and the tables stay small enough (a few hundred KiB) to live in L2: with a fine linear table the look-ups were
// bound by cache misses. Returns false when x is beyond the table (out untouched).
__attribute__((always_inline)) inline bool interp_row(const float* table, std::int64_t nodes, int d, float x,
                                                      float* __restrict out, bool accumulate_max) {
  if (!(x >= 0.f)) x = 0.f;
  const float fl = std::floor(x);
  const std::int64_t n0 = static_cast<std::int64_t>(fl);  // interval [n0, n0 + 1] = table rows n0 + 1, n0 + 2
  if (n0 + 3 >= nodes) return false;
  const float f = x - fl;
  const float fm1 = f - 1.f, fm2 = f - 2.f, fp1 = f + 1.f;
  const float w0 = -f * fm1 * fm2 * (1.f / 6.f);
  const float w1 = fp1 * fm1 * fm2 * 0.5f;
  const float w2 = -fp1 * f * fm2 * 0.5f;
  const float w3 = fp1 * f * fm1 * (1.f / 6.f);
  const float* __restrict a = table + n0 * d;
  const float* __restrict b = a + d;
  const float* __restrict c = b + d;
  const float* __restrict e = c + d;
  if (accumulate_max)
    for (int k = 0; k < d; ++k) {
      const float v = w0 * a[k] + w1 * b[k] + w2 * c[k] + w3 * e[k];
      out[k] = v > out[k] ? v : out[k];
    }
  else
    for (int k = 0; k < d; ++k) out[k] = w0 * a[k] + w1 * b[k] + w2 * c[k] + w3 * e[k];
  return true;
}

// The table part of E for cnt consecutive entries of one row: out_j = rho-table(rho_j) (unless beyond_j, where
// the caller has put the exact value) + max_m angle-table(alpha_jm). Compiled per ISA level (IGASA_CLONES).
IGASA_CLONES
void gse_kernel(const float* rt, std::int64_t rnodes, const float* at, std::int64_t anodes, int d, int k,
                const float* rho, const float* alpha, std::int64_t cnt, const unsigned char* beyond, float* out,
                float* amax) {
  for (std::int64_t j = 0; j < cnt; ++j) {
    float* __restrict e = out + j * d;
    if (!beyond[j]) interp_row(rt, rnodes, d, rho[j], e, false);
    if (k == 0) continue;
    const float* al = alpha + j * k;
    for (int m = 0; m < k; ++m) interp_row(at, anodes, d, al[m], amax, m > 0);
    for (int c = 0; c < d; ++c) e[c] += amax[c];
  }
}
// The vector path of the same: E rows built 16 channels at a time (gse_simd.hpp), stored to out.
template <int K, typename V>
__attribute__((always_inline)) inline void gse_rows_k(const detail::GseRowArgs& a, std::int64_t cnt, float* out) {
  constexpr int W = detail::lanes<V>();
  for (std::int64_t j = 0; j < cnt; ++j) {
    const detail::EntryLookups<K> L = detail::entry_lookups<K>(a, j);
    float* e = out + j * a.d;
    for (int c = 0; c < a.d; c += W) {
      V v;
      detail::entry_part<K>(L, a.d, c, v);
      detail::storev(e + c, v);
    }
  }
}

template <typename V>
__attribute__((always_inline)) inline void gse_rows_vec_w(const detail::GseRowArgs& a, std::int64_t cnt, float* out) {
  switch (a.k) {
    case 0: gse_rows_k<0, V>(a, cnt, out); break;
    case 1: gse_rows_k<1, V>(a, cnt, out); break;
    case 2: gse_rows_k<2, V>(a, cnt, out); break;
    case 3: gse_rows_k<3, V>(a, cnt, out); break;
    default: gse_rows_k<4, V>(a, cnt, out); break;
  }
}
IGASA_WIDTH_VARIANTS(gse_rows_vec, (const detail::GseRowArgs& a, std::int64_t cnt, float* out), (a, cnt, out))

}  // namespace

GseTables GseTables::build(const GseParams& p, float rho_max, float rho_step, float angle_step) {
  detail::require(p.Wd && p.bd && p.Wa && p.ba, "GseTables::build", "missing projection parameters");
  detail::require(rho_step > 0.f && angle_step > 0.f && rho_max > 0.f, "GseTables::build", "bad grid");
  GseTables t;
  t.d = static_cast<int>(p.Wd->size(0));
  t.rho_step = rho_step;
  t.angle_step = angle_step;
  // One node before 0 and two spare ones after the range keep every interval's four neighbours inside.
  t.rho_nodes = static_cast<std::int64_t>(std::ceil(rho_max / rho_step)) + 4;
  t.angle_nodes = static_cast<std::int64_t>(std::ceil(180.f / p.sigma_a / angle_step)) + 4;
  t.rho_table = tabulate(*p.Wd, *p.bd, t.rho_nodes, rho_step);
  t.angle_table = tabulate(*p.Wa, *p.ba, t.angle_nodes, angle_step);
  t.Wd = p.Wd->clone();
  t.bd = p.bd->clone();
  return t;
}

namespace {
// sqrt(x) for x >= 0 without the errno semantics of std::sqrt (which keep GCC from vectorising a loop that calls
// it): the classic bit-level estimate of 1/sqrt(x), three Newton steps, and one correction of the square root
// itself; within about an ulp of the rounded root, and sqrt(0) = 0.
__attribute__((always_inline)) inline float sqrt_nonneg(float x) {
  std::int32_t i;
  std::memcpy(&i, &x, sizeof i);
  i = 0x5f3759df - (i >> 1);
  float y;
  std::memcpy(&y, &i, sizeof y);
  const float hx = 0.5f * x;
  y = y * (1.5f - hx * y * y);
  y = y * (1.5f - hx * y * y);
  y = y * (1.5f - hx * y * y);
  const float s = x * y;
  return s + 0.5f * y * (x - s * s);
}

// atan2(y, x) for y >= 0, in [0, pi]: the octant reduction and the degree-4 polynomial in z^2 of Cephes' atanf
// (about 1e-7 relative), written with selects so that a loop over it vectorises.
__attribute__((always_inline)) inline float atan2_upper(float y, float x) {
  const float ax = std::fabs(x);
  const float mn = y < ax ? y : ax, mx = y < ax ? ax : y;
  float t = mx > 0.f ? mn / mx : 0.f;  // in [0, 1]
  const bool big = t > 0.4142135623730950f;  // tan(pi / 8)
  t = big ? (t - 1.f) / (t + 1.f) : t;
  const float z = t * t;
  float p = ((8.05374449538e-2f * z - 1.38776856032e-1f) * z + 1.99777106478e-1f) * z - 3.33329491539e-1f;
  // The constants pi/4, pi/2 and pi as float plus their remainders, so that the additions lose no more than the
  // final rounding.
  p = (p * z * t + (big ? -2.1855695e-8f : 0.f)) + t + (big ? 0.78539819f : 0.f);
  p = y > ax ? (1.5707964f - p) - 4.3711390e-8f : p;
  return x < 0.f ? (3.1415927f - p) - 8.7422777e-8f : p;
}

// Row i of the geometry: rho_ij (table units) for every j and alpha_ijm (table units) for its K reference
// neighbours, with coordinates as three arrays. alpha = 0 when M_j = M_i, as detail::gse_angle.
template <int K>
__attribute__((always_inline)) inline void geometry_row_k(const float* X, const float* Y, const float* Z,
                                                          std::int64_t n, std::int64_t i, const int* nb,
                                                          float rho_scale, float inv_rs, float ang_scale,
                                                          float* rho, float* alpha) {
  const float xi = X[i], yi = Y[i], zi = Z[i];
  float rx[K > 0 ? K : 1], ry[K > 0 ? K : 1], rz[K > 0 ? K : 1];
  for (int m = 0; m < K; ++m) {
    rx[m] = X[nb[m]] - xi;
    ry[m] = Y[nb[m]] - yi;
    rz[m] = Z[nb[m]] - zi;
  }
  constexpr std::int64_t kChunk = 64;
  float tmp[K > 0 ? K : 1][kChunk];
  for (std::int64_t j0 = 0; j0 < n; j0 += kChunk) {
    const std::int64_t c = std::min(kChunk, n - j0);
    for (std::int64_t jj = 0; jj < c; ++jj) {
      const std::int64_t j = j0 + jj;
      const float ax = X[j] - xi, ay = Y[j] - yi, az = Z[j] - zi;
      const float d2 = ax * ax + ay * ay + az * az;
      rho[j] = sqrt_nonneg(d2) / rho_scale * inv_rs;
      for (int m = 0; m < K; ++m) {
        const float cx = ry[m] * az - rz[m] * ay, cy = rz[m] * ax - rx[m] * az, cz = rx[m] * ay - ry[m] * ax;
        const float sn = sqrt_nonneg(cx * cx + cy * cy + cz * cz);
        const float cs = rx[m] * ax + ry[m] * ay + rz[m] * az;
        const bool same = ax == 0.f && ay == 0.f && az == 0.f;
        tmp[m][jj] = same ? 0.f : atan2_upper(sn, cs) * ang_scale;
      }
    }
    for (std::int64_t jj = 0; jj < c; ++jj)
      for (int m = 0; m < K; ++m) alpha[(j0 + jj) * K + m] = tmp[m][jj];
  }
}

IGASA_CLONES
void geometry_row(const float* X, const float* Y, const float* Z, std::int64_t n, std::int64_t i, const int* nb, int k,
                  float rho_scale, float inv_rs, float ang_scale, float* rho, float* alpha) {
  switch (k) {
    case 0: geometry_row_k<0>(X, Y, Z, n, i, nb, rho_scale, inv_rs, ang_scale, rho, alpha); break;
    case 1: geometry_row_k<1>(X, Y, Z, n, i, nb, rho_scale, inv_rs, ang_scale, rho, alpha); break;
    case 2: geometry_row_k<2>(X, Y, Z, n, i, nb, rho_scale, inv_rs, ang_scale, rho, alpha); break;
    case 3: geometry_row_k<3>(X, Y, Z, n, i, nb, rho_scale, inv_rs, ang_scale, rho, alpha); break;
    default: geometry_row_k<4>(X, Y, Z, n, i, nb, rho_scale, inv_rs, ang_scale, rho, alpha); break;
  }
}
}  // namespace

void gse_geometry(const Cloud& pts, const GseParams& p, const GseTables& t, GseGeometry& g) {
  const std::int64_t n = static_cast<std::int64_t>(pts.size());
  std::vector<int> an;
  const int k = gse_angle_neighbors(pts, p.angle_k, an);
  g.pts = pts;
  g.n = n;
  g.k = k;
  g.rho.resize(static_cast<std::size_t>(n * n));
  g.alpha.resize(static_cast<std::size_t>(n * n * k));
  const float factor = static_cast<float>(180.0 / M_PI) / p.sigma_a;
  const float inv_rs = 1.f / t.rho_step, inv_as = 1.f / t.angle_step;
  if (k <= 4) {
    // The vectorised path (angle_k <= 4, the model's 3 included).
    std::vector<float> X(static_cast<std::size_t>(n)), Y(X), Z(X);
    for (std::int64_t i = 0; i < n; ++i) {
      X[static_cast<std::size_t>(i)] = pts[static_cast<std::size_t>(i)].x();
      Y[static_cast<std::size_t>(i)] = pts[static_cast<std::size_t>(i)].y();
      Z[static_cast<std::size_t>(i)] = pts[static_cast<std::size_t>(i)].z();
    }
    const float ang_scale = factor * inv_as;
#pragma omp parallel for schedule(static) if (detail::worth_threads(static_cast<double>(n) * n * (1 + k) * 8))
    for (std::int64_t i = 0; i < n; ++i)
      geometry_row(X.data(), Y.data(), Z.data(), n, i, an.data() + i * k, k, p.sigma_d, inv_rs, ang_scale,
                   g.rho.data() + i * n, g.alpha.data() + i * n * k);
    return;
  }
#pragma omp parallel for schedule(static) if (detail::worth_threads(static_cast<double>(n) * n * (1 + k) * 30))
  for (std::int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3f& pi = pts[static_cast<std::size_t>(i)];
    for (std::int64_t j = 0; j < n; ++j) {
      const Eigen::Vector3f& pj = pts[static_cast<std::size_t>(j)];
      g.rho[static_cast<std::size_t>(i * n + j)] = (pj - pi).norm() / p.sigma_d * inv_rs;
      for (int m = 0; m < k; ++m) {
        const Eigen::Vector3f& pn = pts[static_cast<std::size_t>(an[static_cast<std::size_t>(i * k + m)])];
        g.alpha[static_cast<std::size_t>((i * n + j) * k + m)] = detail::gse_angle(pi, pj, pn, factor) * inv_as;
      }
    }
  }
}

namespace detail {
GseScratch::GseScratch(int d) : amax(static_cast<std::size_t>(d)) {}

GseRowArgs gse_row_prepare(const GseGeometry& g, const GseParams& p, const GseTables& t, std::int64_t i,
                           std::int64_t j0, std::int64_t j1, GseScratch& w) {
  const std::int64_t n = g.n, cnt = j1 - j0;
  const int d = t.d;
  GseRowArgs a;
  a.rt = t.rho_table.data();
  a.rnodes = t.rho_nodes;
  a.at = t.angle_table.data();
  a.anodes = t.angle_nodes;
  a.d = d;
  a.k = g.k;
  a.rho = g.rho.data() + i * n + j0;
  a.alpha = g.alpha.data() + (i * n + j0) * g.k;
  w.beyond.assign(static_cast<std::size_t>(cnt), 0);
  for (std::int64_t j = 0; j < cnt; ++j) {
    if (cubic_at(a.rt, a.rnodes, d, a.rho[j]).row) continue;
    // Beyond the table (a scene larger than rho_max sigma_d): the exact value of the distance part.
    if (w.exact.size() < static_cast<std::size_t>(cnt * d)) w.exact.resize(static_cast<std::size_t>(cnt * d));
    w.beyond[static_cast<std::size_t>(j)] = 1;
    const float r = (g.pts[static_cast<std::size_t>(j0 + j)] - g.pts[static_cast<std::size_t>(i)]).norm() / p.sigma_d;
    float* e = w.exact.data() + j * d;
    sinusoidal_embedding(&r, 1, d, w.s);
    gemm_xwt(w.s.data(), d, t.Wd.data(), d, e, d, 1, d, d);
    for (int c = 0; c < d; ++c) e[c] += t.bd.data()[c];
  }
  a.exact = w.exact.data();
  a.beyond = w.beyond.data();
  return a;
}

void gse_entries(const GseGeometry& g, const GseParams& p, const GseTables& t, std::int64_t i, std::int64_t j0,
                 std::int64_t j1, float* out, GseScratch& w) {
  const std::int64_t cnt = j1 - j0;
  const GseRowArgs a = gse_row_prepare(g, p, t, i, j0, j1, w);
  if (gse_vector_path(a.d, a.k)) {
    gse_rows_vec(a, cnt, out);
    return;
  }
  for (std::int64_t j = 0; j < cnt; ++j)
    if (a.beyond[j]) std::memcpy(out + j * a.d, a.exact + j * a.d, static_cast<std::size_t>(a.d) * sizeof(float));
  gse_kernel(a.rt, a.rnodes, a.at, a.anodes, a.d, a.k, a.rho, a.alpha, cnt, a.beyond, out, w.amax.data());
}
}  // namespace detail

void gse_embedding_lut(const GseGeometry& g, const GseParams& p, const GseTables& t, std::int64_t row_begin,
                       std::int64_t row_end, Tensor& E) {
  const std::int64_t n = g.n;
  detail::require(0 <= row_begin && row_begin <= row_end && row_end <= n, "gse_embedding_lut", "row range");
  const int d = t.d;
  E.resize(Shape{row_end - row_begin, n, d});
#pragma omp parallel if (detail::worth_threads(static_cast<double>(row_end - row_begin) * n * d * 8))
  {
    detail::GseScratch w(d);
#pragma omp for schedule(static)
    for (std::int64_t i = row_begin; i < row_end; ++i)
      detail::gse_entries(g, p, t, i, 0, n, E.data() + (i - row_begin) * n * d, w);
  }
}

}  // namespace nn
}  // namespace igasa
