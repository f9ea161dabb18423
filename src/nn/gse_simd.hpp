#pragma once
// Internal: the vector arithmetic shared by the GSE table paths and the RPE folding (not installed).
//
// E_ij is built 16 channels at a time in registers (GCC vector extensions of the CPU's native width, chosen per
// call by IGASA_WIDTH_VARIANTS) and the H folded-query dot products take those 16 lanes as they come.
// gse_embedding_lut stores the chunks, rpe_folded_bias reads stored ones back and rpe_folded_bias_gse consumes them directly: the same inline
// code in each, so the three agree bit for bit (ARCHITECTURE 12.3, both rewrites fused).

#include <cmath>
#include <cstdint>
#include <cstring>

#include "detail.hpp"

namespace igasa {
namespace nn {
namespace detail {

typedef float V16 __attribute__((vector_size(64)));
typedef float V8 __attribute__((vector_size(32)));
typedef float V4 __attribute__((vector_size(16)));

// A 16-channel chunk is handled as 16 / W native vectors of W lanes (W = 16 on AVX-512, 8 on AVX2, 4 otherwise):
// GCC keeps a vector wider than the target's registers in memory and scalarises its selects (on AVX2 a 16-lane
// kernel spent half its time in spills and per-lane vmaxss). Lane l of part s is channel c0 + s W + l; every lane
// sees the same operations whatever W, so all widths give the same bits.
template <typename V>
constexpr int lanes() {
  return static_cast<int>(sizeof(V) / sizeof(float));
}

constexpr int kGseMaxAngles = 4;  // angle_k handled by the vector path
constexpr int kFoldMaxHeads = 8;  // heads handled by the vector path

// Whether a configuration takes the vector path (otherwise the scalar-loop kernels do, in every table path alike).
inline bool gse_vector_path(std::int64_t d, int k) { return d % 16 == 0 && d > 0 && k <= kGseMaxAngles; }
inline bool fold_vector_path(std::int64_t d, int heads) { return d % 16 == 0 && d > 0 && heads >= 1 && heads <= kFoldMaxHeads; }

// Vectors only ever pass by reference: by value they would have an ISA-dependent ABI.
template <typename V>
__attribute__((always_inline)) inline void loadv(V& v, const float* p) {
  std::memcpy(&v, p, sizeof v);
}
template <typename V>
__attribute__((always_inline)) inline void storev(float* p, const V& v) {
  std::memcpy(p, &v, sizeof v);
}

// One cubic look-up: the four table rows around x and their Lagrange weights (same formulas as the scalar path).
struct Cubic {
  const float* row = nullptr;  // first of the four rows (null: beyond the table)
  float w0 = 0.f, w1 = 0.f, w2 = 0.f, w3 = 0.f;
};

__attribute__((always_inline)) inline Cubic cubic_at(const float* table, std::int64_t nodes, int d, float x) {
  Cubic c;
  if (!(x >= 0.f)) x = 0.f;
  const float fl = std::floor(x);
  const std::int64_t n0 = static_cast<std::int64_t>(fl);
  if (n0 + 3 >= nodes) return c;
  const float f = x - fl;
  const float fm1 = f - 1.f, fm2 = f - 2.f, fp1 = f + 1.f;
  c.w0 = -f * fm1 * fm2 * (1.f / 6.f);
  c.w1 = fp1 * fm1 * fm2 * 0.5f;
  c.w2 = -fp1 * f * fm2 * 0.5f;
  c.w3 = fp1 * f * fm1 * (1.f / 6.f);
  c.row = table + n0 * d;
  return c;
}

// Channels [ch, ch + W) of one cubic look-up.
template <typename V>
__attribute__((always_inline)) inline void cubic_part(const Cubic& c, int d, int ch, V& out) {
  const float* a = c.row + ch;
  V r0, r1, r2, r3;
  loadv(r0, a);
  loadv(r1, a + d);
  loadv(r2, a + 2 * d);
  loadv(r3, a + 3 * d);
  out = c.w0 * r0 + c.w1 * r1 + c.w2 * r2 + c.w3 * r3;
}

// The look-ups of one entry: the distance (or, when beyond the table, the exact row prepared by the caller) and
// K angles. K is a template argument so that the weights and row pointers live in registers.
template <int K>
struct EntryLookups {
  Cubic rho;
  const float* exact = nullptr;  // d floats when rho.row is null
  Cubic ang[K > 0 ? K : 1];
};

// The look-ups of entry j of a prepared chunk (GseRowArgs from detail.hpp; a.k == K).
template <int K, typename Args>
__attribute__((always_inline)) inline EntryLookups<K> entry_lookups(const Args& a, std::int64_t j) {
  EntryLookups<K> L;
  L.rho = cubic_at(a.rt, a.rnodes, a.d, a.rho[j]);
  L.exact = a.beyond[j] ? a.exact + j * a.d : nullptr;
  const float* al = a.alpha + j * K;
  for (int m = 0; m < K; ++m) L.ang[m] = cubic_at(a.at, a.anodes, a.d, al[m]);
  return L;
}

// Channels [ch, ch + W) of E_ij = rho part + max over the angles (the max taken in neighbour order, as the
// scalar path: a later angle replaces the running max only when strictly greater).
template <int K, typename V>
__attribute__((always_inline)) inline void entry_part(const EntryLookups<K>& L, int d, int ch, V& e) {
  if (L.rho.row) cubic_part(L.rho, d, ch, e);
  else loadv(e, L.exact + ch);
  if (K == 0) return;
  V mx = V{};
  if (L.ang[0].row) cubic_part(L.ang[0], d, ch, mx);
  for (int m = 1; m < K; ++m) {
    if (!L.ang[m].row) continue;
    V u;
    cubic_part(L.ang[m], d, ch, u);
    mx = u > mx ? u : mx;
  }
  e = e + mx;
}

typedef int V16i __attribute__((vector_size(64)));
typedef int V8i __attribute__((vector_size(32)));

// The scalar halving tree of one 16-lane accumulator (lane l + lane l + 8, then l + 4, l + 2, l + 1), in place.
__attribute__((always_inline)) inline float tree16(float* a) {
  for (int w = 8; w > 0; w /= 2)
    for (int l = 0; l < w; ++l) a[l] += a[l + w];
  return a[0];
}

// The same tree for four heads at once, from the 16-lane accumulators (AVX-512).
__attribute__((always_inline)) inline void tree4(const V16& a0, const V16& a1, const V16& a2, const V16& a3,
                                                 float* out) {
  const V16i lo = {0, 1, 2, 3, 4, 5, 6, 7, 16, 17, 18, 19, 20, 21, 22, 23};
  const V16i hi = {8, 9, 10, 11, 12, 13, 14, 15, 24, 25, 26, 27, 28, 29, 30, 31};
  const V16 s01 = __builtin_shuffle(a0, a1, lo) + __builtin_shuffle(a0, a1, hi);  // l + (l + 8), heads 0 | 1
  const V16 s23 = __builtin_shuffle(a2, a3, lo) + __builtin_shuffle(a2, a3, hi);  // heads 2 | 3
  const V16i q0 = {0, 1, 2, 3, 8, 9, 10, 11, 16, 17, 18, 19, 24, 25, 26, 27};
  const V16i q1 = {4, 5, 6, 7, 12, 13, 14, 15, 20, 21, 22, 23, 28, 29, 30, 31};
  const V16 t = __builtin_shuffle(s01, s23, q0) + __builtin_shuffle(s01, s23, q1);  // + (l + 4): 4 lanes per head
  const V16i p2 = {2, 3, 0, 1, 6, 7, 4, 5, 10, 11, 8, 9, 14, 15, 12, 13};
  const V16 u = t + __builtin_shuffle(t, p2);  // + (l + 2)
  const V16i p1 = {1, 0, 3, 2, 5, 4, 7, 6, 9, 8, 11, 10, 13, 12, 15, 14};
  const V16 v = u + __builtin_shuffle(u, p1);  // + (l + 1)
  out[0] = v[0];
  out[1] = v[4];
  out[2] = v[8];
  out[3] = v[12];
}

// The same tree for four heads from 8-lane halves (AVX2): s_h = low + high half is the tree's first step.
__attribute__((always_inline)) inline void tree4(const V8* a0, const V8* a1, const V8* a2, const V8* a3, float* out) {
  const V8 s0 = a0[0] + a0[1], s1 = a1[0] + a1[1], s2 = a2[0] + a2[1], s3 = a3[0] + a3[1];
  const V8i lo = {0, 1, 2, 3, 8, 9, 10, 11}, hi = {4, 5, 6, 7, 12, 13, 14, 15};
  const V8 x01 = __builtin_shuffle(s0, s1, lo) + __builtin_shuffle(s0, s1, hi);  // + (l + 4): heads 0 | 1
  const V8 x23 = __builtin_shuffle(s2, s3, lo) + __builtin_shuffle(s2, s3, hi);  // heads 2 | 3
  const V8i p2 = {2, 3, 0, 1, 6, 7, 4, 5}, p1 = {1, 0, 3, 2, 5, 4, 7, 6};
  const V8 y01 = x01 + __builtin_shuffle(x01, p2), y23 = x23 + __builtin_shuffle(x23, p2);  // + (l + 2)
  const V8 z01 = y01 + __builtin_shuffle(y01, p1), z23 = y23 + __builtin_shuffle(y23, p1);  // + (l + 1)
  out[0] = z01[0];
  out[1] = z01[4];
  out[2] = z23[0];
  out[3] = z23[4];
}

// The H dot products of E_j with the folded queries, one 16-lane accumulator per head (16 / W vectors), then the
// lanes summed by the fixed halving tree: the order of the scalar lane_dot.
template <int H, typename V>
struct FoldAcc {
  static constexpr int P = 16 / lanes<V>();
  V acc[H][P];
  __attribute__((always_inline)) inline FoldAcc() {
    for (int h = 0; h < H; ++h)
      for (int s = 0; s < P; ++s) acc[h][s] = V{};
  }
  // e holds channels [c0 + s W, c0 + (s + 1) W) of the entry.
  __attribute__((always_inline)) inline void add(const V& e, const float* qe, std::int64_t d, int c0, int s) {
    for (int h = 0; h < H; ++h) {
      V q;
      loadv(q, qe + h * d + c0 + s * lanes<V>());
      acc[h][s] += e * q;
    }
  }
  // out[h] = lane sum of head h, for every head.
  __attribute__((always_inline)) inline void sums(float* out) const {
    int h = 0;
    if constexpr (P == 1) {
      for (; h + 4 <= H; h += 4) tree4(acc[h][0], acc[h + 1][0], acc[h + 2][0], acc[h + 3][0], out + h);
    } else if constexpr (P == 2) {
      for (; h + 4 <= H; h += 4) tree4(acc[h], acc[h + 1], acc[h + 2], acc[h + 3], out + h);
    }
    for (; h < H; ++h) {
      float a[16];
      std::memcpy(a, acc[h], sizeof a);
      out[h] = tree16(a);
    }
  }
};

// The vector type a width-dispatched kernel is built with when there is no run-time dispatch.
#if defined(__AVX512F__)
typedef V16 VNative;
#elif defined(__AVX2__) && defined(__FMA__)
typedef V8 VNative;
#else
typedef V4 VNative;
#endif

// Defines void NAME PARAMS, which runs NAME##_w<V> ARGS at the native width of detail::isa() (AVX-512: 16 lanes,
// AVX2 + FMA: 8, otherwise 4), each width compiled for its own target like the GEMM tiles; IGASA_NN_ISA and
// force_isa select it too, so tests can run every width the CPU has.
#if IGASA_NN_X86_KERNELS
#define IGASA_WIDTH_VARIANTS(NAME, PARAMS, ARGS)                                                    \
  __attribute__((target("avx512f,fma"))) void NAME##_v16 PARAMS { NAME##_w<detail::V16> ARGS; }  \
  __attribute__((target("avx2,fma"))) void NAME##_v8 PARAMS { NAME##_w<detail::V8> ARGS; }       \
  void NAME##_v4 PARAMS { NAME##_w<detail::V4> ARGS; }                                            \
  void NAME PARAMS {                                                                              \
    switch (detail::isa()) {                                                                      \
      case detail::Isa::Avx512: NAME##_v16 ARGS; break;                                           \
      case detail::Isa::Avx2: NAME##_v8 ARGS; break;                                              \
      default: NAME##_v4 ARGS; break;                                                             \
    }                                                                                             \
  }
#else
#define IGASA_WIDTH_VARIANTS(NAME, PARAMS, ARGS) \
  void NAME PARAMS { NAME##_w<detail::VNative> ARGS; }
#endif

}  // namespace detail
}  // namespace nn
}  // namespace igasa
