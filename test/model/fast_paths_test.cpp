// The speed paths of the forward pass at the shipped width (d = 128, 4 heads: the fused GSE + RPE kernel with its
// four-head lane tree), the two-cloud thread split, and the pipeline's pre-voxelized entry to the preprocessing.
#include "common/threads.hpp"
#include <gtest/gtest.h>

#include <cstring>

#include "igasa/model/model.hpp"
#include "model_util.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif

using igasa::model::ForwardOptions;
using igasa::model::ForwardResult;
using igasa::model::Model;
using igasa::test::with_threads;
namespace nn = igasa::nn;

namespace {
bool same_bits(const nn::Tensor& a, const nn::Tensor& b) {
  return a.shape() == b.shape() &&
         std::memcmp(a.data(), b.data(), static_cast<std::size_t>(a.numel()) * sizeof(float)) == 0;
}

std::shared_ptr<const Model> shipped_width_model() {
  igasa::model::ModelConfig c;  // the shipped widths, fewer blocks and a point cap to keep the test short
  c.num_blocks = 2;
  c.max_points = 3000;
  static const auto m = Model::load(testutil::write_random_model(c, "shipped_width", 5));
  return m;
}
}  // namespace

TEST(FastPaths, ShippedWidthTablesAndFoldingMatchTheExactPath) {
  const auto m = shipped_width_model();
  const igasa::Cloud s = testutil::room(3000, 21, 0.0, Eigen::Vector3f::Zero(), 1.4f);
  const igasa::Cloud t = testutil::room(3000, 22, 0.3, Eigen::Vector3f(0.1f, 0.05f, 0.f), 1.4f);
  ForwardOptions exact;
  exact.exact_gse = exact.exact_rpe = true;
  const ForwardResult a = m->forward(s, t, exact);
  const ForwardResult b = m->forward(s, t);
  EXPECT_LT(nn::max_abs_diff(a.src.phi, b.src.phi), 1e-4f);
  EXPECT_LT(nn::max_abs_diff(a.tgt.phi, b.tgt.phi), 1e-4f);
  EXPECT_TRUE(same_bits(a.src.delta, b.src.delta));
}

TEST(FastPaths, ShippedWidthIsBitIdenticalForOneAndTwoThreads) {
  const auto m = shipped_width_model();
  const igasa::Cloud s = testutil::room(6000, 23, 0.0, Eigen::Vector3f::Zero(), 2.f);
  const igasa::Cloud t = testutil::room(7000, 24, 0.5, Eigen::Vector3f(0.2f, 0.1f, 0.f), 2.f);
  ForwardResult a, b, c;
  with_threads(1, [&] { a = m->forward(s, t); });
  with_threads(2, [&] { b = m->forward(s, t); });  // the two clouds side by side
  with_threads(3, [&] { c = m->forward(s, t); });  // one cloud after the other, every op on a team of three
  for (const ForwardResult* r : {&b, &c}) {
    EXPECT_TRUE(same_bits(a.src.phi, r->src.phi));
    EXPECT_TRUE(same_bits(a.tgt.phi, r->tgt.phi));
    EXPECT_TRUE(same_bits(a.src.delta, r->src.delta));
    EXPECT_TRUE(same_bits(a.tgt.delta, r->tgt.delta));
  }
  for (const char* st : {"backbone", "hcla", "gse", "blocks", "heads"}) EXPECT_GT(b.timings.get(st), 0.0) << st;
}

TEST(FastPaths, PreprocessVoxelizedEqualsPreprocess) {
  igasa::model::ModelConfig c = testutil::tiny_config();
  c.max_points = 700;  // the stride rule is applied on this entry as well
  const auto m = Model::load(testutil::write_random_model(c, "tiny_capped", 6));
  const igasa::Cloud raw = testutil::room(5000, 25);
  const igasa::Pyramid a = m->preprocess(raw);
  const igasa::Pyramid b = m->preprocess_voxelized(igasa::voxel_downsample(raw, c.voxel_size));
  ASSERT_EQ(a.points.size(), b.points.size());
  EXPECT_EQ(a.points[0].size(), 700u);
  for (std::size_t l = 0; l < a.points.size(); ++l) {
    ASSERT_EQ(a.points[l].size(), b.points[l].size());
    for (std::size_t i = 0; i < a.points[l].size(); ++i) EXPECT_EQ(a.points[l][i], b.points[l][i]);
    EXPECT_EQ(a.conv[l].idx, b.conv[l].idx);
  }
  EXPECT_EQ(a.up, b.up);
}

TEST(FastPaths, EncodedCloudsGiveTheForwardResult) {
  // A target encoded once and paired with several sources gives what a full pass on each pair gives, bit for bit.
  const auto m = shipped_width_model();
  const igasa::Pyramid pt = m->preprocess(testutil::room(5000, 26, 0.2, Eigen::Vector3f::Zero(), 2.f));
  const auto tgt = m->encode_cloud(pt);
  for (std::uint32_t seed : {27u, 28u}) {
    const igasa::Pyramid ps = m->preprocess(testutil::room(4000, seed, 0.7, Eigen::Vector3f(0.1f, 0.f, 0.f), 2.f));
    for (int n : {1, 2}) {
      ForwardResult full, cached, pair;
      with_threads(n, [&] {
        full = m->forward_pyramids(ps, pt);
        cached = m->forward_encoded(*m->encode_cloud(ps), *tgt);
        const auto both = m->encode_clouds(ps, pt);
        pair = m->forward_encoded(*both.first, *both.second);
      });
      for (const ForwardResult* r : {&cached, &pair}) {
        EXPECT_TRUE(same_bits(full.src.phi, r->src.phi)) << seed << " " << n;
        EXPECT_TRUE(same_bits(full.tgt.phi, r->tgt.phi)) << seed << " " << n;
        EXPECT_TRUE(same_bits(full.src.delta, r->src.delta)) << seed << " " << n;
        EXPECT_EQ(full.src.primary_of_minor, r->src.primary_of_minor);
        EXPECT_EQ(full.tgt.minor_points().size(), r->tgt.minor_points().size());
      }
    }
  }
  EXPECT_EQ(igasa::model::encoded_pyramid(*tgt).points[0].size(), pt.points[0].size());
}
