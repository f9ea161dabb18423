// The run-time dispatched kernels: the packed GEMM on every ISA the CPU has (against a naive product, and bit for
// bit across ISA widths), the fused GSE + RPE bias on the shapes that leave the vector path, and the fused
// GroupNorm + LeakyReLU.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>
#include <vector>

#include "../../src/nn/detail.hpp"
#include "igasa/nn/ops.hpp"
#include "naive.hpp"

namespace nn = igasa::nn;
namespace det = igasa::nn::detail;
using nn::Shape;
using nn::Tensor;

namespace {
// Runs f with the GEMM kernels of @p isa (when the CPU has them), then restores the CPU's best.
template <typename F>
bool with_isa(det::Isa isa, F f) {
  const det::Isa best = det::isa();
  det::force_isa(isa);
  const bool taken = det::isa() == isa;
  if (taken) f();
  det::force_isa(best);
  return taken;
}

Tensor product(const Tensor& A, const Tensor& B, bool transposed) {
  const std::int64_t m = A.size(0), k = A.size(1), n = transposed ? B.size(0) : B.size(1);
  det::GemmRhs rhs;
  rhs.set(B.data(), transposed ? k : n, k, n, transposed);
  Tensor C(Shape{m, n});
  C.fill(7.f);  // overwritten, never accumulated into
  rhs.multiply(A.data(), k, C.data(), n, m);
  return C;
}

Tensor naive_product(const Tensor& A, const Tensor& B, bool transposed) {
  const std::int64_t m = A.size(0), k = A.size(1), n = transposed ? B.size(0) : B.size(1);
  Tensor C(Shape{m, n});
  for (std::int64_t i = 0; i < m; ++i)
    for (std::int64_t j = 0; j < n; ++j) {
      double s = 0;
      for (std::int64_t l = 0; l < k; ++l) s += static_cast<double>(A(i, l)) * (transposed ? B(j, l) : B(l, j));
      C(i, j) = static_cast<float>(s);
    }
  return C;
}

// The GSE projections (W ~ U(-w, w), b ~ U(-1, 1), seeds seed..seed + 3) and the parameters pointing at them.
struct GseWeights {
  Tensor Wd, bd, Wa, ba;
  nn::GseParams p;
  GseWeights(int d, std::uint32_t seed, float w)
      : Wd(naive::random(Shape{d, d}, seed, -w, w)), bd(naive::random(Shape{d}, seed + 1)),
        Wa(naive::random(Shape{d, d}, seed + 2, -w, w)), ba(naive::random(Shape{d}, seed + 3)) {
    p.Wd = &Wd;
    p.bd = &bd;
    p.Wa = &Wa;
    p.ba = &ba;
  }
  GseWeights(const GseWeights&) = delete;  // p points into this object
  GseWeights& operator=(const GseWeights&) = delete;
};
}  // namespace

TEST(Simd, ReportsTheKernelsInUse) {
  std::printf("GEMM kernels: %s\n", det::isa_name(det::isa()));
  SUCCEED();
}

TEST(Simd, PackedGemmMatchesNaiveOnEveryIsaAndIsBitIdenticalAcrossWidths) {
  // m around the 6-row tile, n around the 16/32-column panels, k across the 256 k-block.
  const std::int64_t ms[] = {1, 5, 6, 7, 131}, ns[] = {1, 15, 16, 17, 33, 64}, ks[] = {1, 31, 256, 300};
  for (std::int64_t m : ms)
    for (std::int64_t n : ns)
      for (std::int64_t k : ks)
        for (bool tr : {false, true}) {
          const Tensor A = naive::random(Shape{m, k}, 11), B = naive::random(tr ? Shape{n, k} : Shape{k, n}, 12);
          const Tensor ref = naive_product(A, B, tr);
          Tensor c2, c5;
          const bool have2 = with_isa(det::Isa::Avx2, [&] { c2 = product(A, B, tr); });
          const bool have5 = with_isa(det::Isa::Avx512, [&] { c5 = product(A, B, tr); });
          Tensor cg;
          with_isa(det::Isa::Generic, [&] { cg = product(A, B, tr); });
          const float tol = 2e-6f * static_cast<float>(k);
          EXPECT_LT(nn::max_abs_diff(cg, ref), tol) << m << " " << n << " " << k << " " << tr;
          if (have2) {
            EXPECT_LT(nn::max_abs_diff(c2, ref), tol) << m << " " << n << " " << k << " " << tr;
          }
          if (have5) {
            EXPECT_LT(nn::max_abs_diff(c5, ref), tol) << m << " " << n << " " << k << " " << tr;
          }
          // One fused multiply-add chain per element whatever the width: AVX2 and AVX-512 agree bit for bit.
          if (have2 && have5) {
            EXPECT_TRUE(naive::bit_equal(c2, c5)) << m << " " << n << " " << k << " " << tr;
          }
        }
}

TEST(Simd, OpsAgreeAcrossIsaWidths) {
  const Tensor x = naive::random(Shape{300, 96}, 21), W = naive::random(Shape{80, 96}, 22), b = naive::random(Shape{80}, 23);
  const Tensor q = naive::random(Shape{70, 32}, 24), k = naive::random(Shape{90, 32}, 25);
  Tensor y2, y5, a2, a5;
  const bool have2 = with_isa(det::Isa::Avx2, [&] {
    nn::linear(x, W, &b, y2);
    nn::multi_head_attention(q, k, k, 4, nn::AttentionBias(), a2);
  });
  const bool have5 = with_isa(det::Isa::Avx512, [&] {
    nn::linear(x, W, &b, y5);
    nn::multi_head_attention(q, k, k, 4, nn::AttentionBias(), a5);
  });
  if (!have2 || !have5) GTEST_SKIP() << "needs a CPU with AVX2 and AVX-512";
  EXPECT_TRUE(naive::bit_equal(y2, y5));
  // The attention's softmax is a target clone of its own (the same on both runs): the products decide.
  EXPECT_TRUE(naive::bit_equal(a2, a5));
}

TEST(Simd, SoftmaxRowsMatchTheReferenceAtEveryWidthAndLanesAgreeWithTheTail) {
  // Row lengths around every vector width (4, 8, 16) and the 16-lane sum, plus one attention-sized row.
  const std::int64_t ms[] = {1, 3, 4, 5, 7, 8, 9, 15, 16, 17, 31, 33, 100, 1500};
  std::map<int, std::vector<Tensor>> by_isa;
  for (det::Isa isa : {det::Isa::Generic, det::Isa::Avx2, det::Isa::Avx512}) {
    with_isa(isa, [&] {
      for (std::int64_t m : ms) {
        Tensor x = naive::random(Shape{4, m}, 31 + static_cast<std::uint32_t>(m), -60.f, 20.f);
        std::vector<std::uint8_t> mask(static_cast<std::size_t>(4 * m), 1);
        for (std::int64_t j = 0; j < m; j += 3) mask[static_cast<std::size_t>(m + j)] = 0;  // row 1 partly masked
        for (std::int64_t j = 0; j < m; ++j) mask[static_cast<std::size_t>(2 * m + j)] = 0;  // row 2 fully masked
        Tensor y = x.clone();
        nn::softmax_rows(y, mask.data());
        for (std::int64_t i = 0; i < 4; ++i) {
          std::vector<double> l(static_cast<std::size_t>(m));
          for (std::int64_t j = 0; j < m; ++j) l[static_cast<std::size_t>(j)] = mask[static_cast<std::size_t>(i * m + j)] ? x(i, j) : -INFINITY;
          const auto p = naive::softmax(l);
          for (std::int64_t j = 0; j < m; ++j) {
            if (i == 2) {
              EXPECT_EQ(y(i, j), 0.f);
            } else {
              EXPECT_NEAR(y(i, j), p[static_cast<std::size_t>(j)], 1e-6) << det::isa_name(isa) << " m " << m;
            }
          }
        }
        by_isa[static_cast<int>(isa)].push_back(y);
      }
      // An entry's exp is the same in a vector lane as in the scalar tail: with one other finite entry (0) the sum
      // is exact, so x at position 1 (a lane) and at position 33 (the tail of a 35-entry row, for W = 4, 8 and
      // 16) must give the same bits.
      for (int t = 0; t < 200; ++t) {
        const float v = -30.f + 0.173f * static_cast<float>(t);
        float a[35], b[35];
        for (int j = 0; j < 35; ++j) a[j] = b[j] = -INFINITY;
        a[0] = b[0] = 0.f;
        a[1] = v;
        b[33] = v;
        Tensor ta(Shape{1, 35}), tb(Shape{1, 35});
        std::memcpy(ta.data(), a, sizeof a);
        std::memcpy(tb.data(), b, sizeof b);
        nn::softmax_rows(ta);
        nn::softmax_rows(tb);
        EXPECT_EQ(ta(0, 1), tb(0, 33)) << det::isa_name(isa) << " x " << v;
        EXPECT_EQ(ta(0, 0), tb(0, 0)) << det::isa_name(isa) << " x " << v;
      }
    });
  }
  // AVX2 and AVX-512 run the same fused multiply-adds per lane: the same bits.
  const auto a2 = by_isa.find(static_cast<int>(det::Isa::Avx2)), a5 = by_isa.find(static_cast<int>(det::Isa::Avx512));
  if (a2 != by_isa.end() && a5 != by_isa.end()) {
    for (std::size_t i = 0; i < a2->second.size(); ++i) {
      EXPECT_TRUE(naive::bit_equal(a2->second[i], a5->second[i]));
    }
  }
}

TEST(Simd, FusedGseBiasEqualsTablesPlusFoldingOffTheVectorPath) {
  // d = 24 (not a multiple of 16) takes the scalar kernels, H = 3 the chunked fused path: the table rows and the
  // folding still agree bit for bit with E stored first.
  for (int d : {24, 48}) {
    for (int heads : {2, 3}) {
      if (d % heads) continue;
      const GseWeights g(d, 31, 0.3f);
      const nn::GseParams& p = g.p;
      const nn::GseTables t = nn::GseTables::build(p, 16.f);
      igasa::Cloud pts = naive::random_cloud(90, 35, 3.f);
      pts.emplace_back(30.f, 0.f, 0.f);  // beyond the 16 sigma_d table: the exact fallback
      nn::GseGeometry geo;
      nn::gse_geometry(pts, p, t, geo);
      Tensor E;
      nn::gse_embedding_lut(geo, p, t, 0, geo.n, E);
      const Tensor q = naive::random(Shape{geo.n, d}, 36), Wp = naive::random(Shape{d, d}, 37, -0.2f, 0.2f),
                   bp = naive::random(Shape{d}, 38);
      Tensor b1, b2;
      nn::rpe_folded_bias(q, E, Wp, bp, heads, 0, b1);
      nn::rpe_folded_bias_gse(q, geo, p, t, Wp, bp, heads, b2);
      EXPECT_TRUE(naive::bit_equal(b1, b2)) << "d " << d << " heads " << heads;
    }
  }
}

TEST(Simd, GroupNormLeakyReluEqualsTheTwoOps) {
  for (int C : {8, 64, 96}) {
    const Tensor x = naive::random(Shape{777, C}, 41, -3.f, 2.f), g = naive::random(Shape{C}, 42),
                 b = naive::random(Shape{C}, 43);
    Tensor y1, y2;
    nn::group_norm(x, g, b, y1);
    nn::leaky_relu(y1, 0.1f);
    nn::group_norm_leaky_relu(x, g, b, 0.1f, y2);
    EXPECT_TRUE(naive::bit_equal(y1, y2)) << C;
    Tensor z = x.clone();
    nn::group_norm_leaky_relu(z, g, b, 0.1f, z);  // in place
    EXPECT_TRUE(naive::bit_equal(z, y2)) << C;
  }
}

TEST(Simd, GseAndFoldingAgreeAcrossTheCpusWidths) {
  // The GSE rows, the stored-E folding and the fused bias at each vector width the CPU has (Generic: 4 lanes,
  // AVX2: 8, AVX-512: 16). AVX2 and AVX-512 run the same fused multiply-adds per lane: bit for bit. The baseline
  // build has no FMA, so it only agrees to rounding. Within a width, fused equals stored bit for bit.
  const int d = 96;  // a multiple of 16 (the vector path) and of every head count below
  const GseWeights g(d, 61, 0.27f);
  const nn::GseParams& p = g.p;
  const nn::GseTables t = nn::GseTables::build(p, 16.f);
  igasa::Cloud pts = naive::random_cloud(83, 65, 3.f);
  pts.emplace_back(30.f, 0.f, 0.f);  // beyond the table: the exact fallback row
  nn::GseGeometry geo;
  nn::gse_geometry(pts, p, t, geo);
  ASSERT_EQ(geo.k, 3);
  const Tensor q = naive::random(Shape{geo.n, d}, 66), Wp = naive::random(Shape{d, d}, 67, -0.1f, 0.1f),
               bp = naive::random(Shape{d}, 68);
  struct Out {
    Tensor E, stored[4], fused[4];
  };
  const int heads[] = {1, 3, 4, 8};
  const auto run = [&](Out& o) {
    nn::gse_embedding_lut(geo, p, t, 0, geo.n, o.E);
    for (int h = 0; h < 4; ++h) {
      nn::rpe_folded_bias(q, o.E, Wp, bp, heads[h], 0, o.stored[h]);
      nn::rpe_folded_bias_gse(q, geo, p, t, Wp, bp, heads[h], o.fused[h]);
    }
  };
  Out gen, a2, a5;
  ASSERT_TRUE(with_isa(det::Isa::Generic, [&] { run(gen); }));
  const bool have2 = with_isa(det::Isa::Avx2, [&] { run(a2); });
  const bool have5 = with_isa(det::Isa::Avx512, [&] { run(a5); });
  const auto mag = [](const Tensor& x) {
    float m = 0.f;
    for (std::int64_t i = 0; i < x.numel(); ++i) m = std::max(m, std::fabs(x.data()[i]));
    return m;
  };
  for (const Out* o : {&gen, have2 ? &a2 : nullptr, have5 ? &a5 : nullptr}) {
    if (!o) continue;
    ASSERT_GT(mag(o->E), 0.5f);
    for (int h = 0; h < 4; ++h) EXPECT_TRUE(naive::bit_equal(o->stored[h], o->fused[h])) << "heads " << heads[h];
  }
  if (have2) {
    EXPECT_LT(nn::max_abs_diff(gen.E, a2.E), 1e-5f * mag(a2.E));
    for (int h = 0; h < 4; ++h)
      EXPECT_LT(nn::max_abs_diff(gen.fused[h], a2.fused[h]), 1e-5f * mag(a2.fused[h])) << "heads " << heads[h];
  }
  if (have2 && have5) {
    EXPECT_TRUE(naive::bit_equal(a2.E, a5.E));
    for (int h = 0; h < 4; ++h) EXPECT_TRUE(naive::bit_equal(a2.fused[h], a5.fused[h])) << "heads " << heads[h];
  }
  if (!have2) GTEST_SKIP() << "generic width only (no AVX2 + FMA)";
}
