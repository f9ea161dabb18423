// The forward pass with random weights: loading checks, shapes, rewrites vs exact paths, determinism, caps.
#include "common/threads.hpp"
#include <gtest/gtest.h>

#include <cstring>

#include "igasa/model/model.hpp"
#include "model_util.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace nn = igasa::nn;
using igasa::model::ForwardOptions;
using igasa::model::ForwardResult;
using igasa::model::Model;
using igasa::model::ModelConfig;
using igasa::test::with_threads;

namespace {
bool bit_equal(const nn::Tensor& a, const nn::Tensor& b) {
  return a.shape() == b.shape() && std::memcmp(a.data(), b.data(), static_cast<std::size_t>(a.numel()) * 4) == 0;
}

std::shared_ptr<const Model> tiny_model() {
  static std::shared_ptr<const Model> m = Model::load(testutil::write_random_model(testutil::tiny_config(), "tiny"));
  return m;
}

const igasa::Cloud& src_cloud() {
  static const igasa::Cloud c = testutil::room(4000, 1, 0.0, Eigen::Vector3f::Zero(), 2.2f);
  return c;
}
const igasa::Cloud& tgt_cloud() {
  static const igasa::Cloud c = testutil::room(4000, 2, 0.3, Eigen::Vector3f(0.2f, -0.1f, 0.f), 2.2f);
  return c;
}

}  // namespace

TEST(ModelConfig, JsonRoundTripAndStrictKeys) {
  const ModelConfig c = testutil::tiny_config();
  const ModelConfig d = ModelConfig::from_json(c.to_json());
  EXPECT_EQ(d.to_json(), c.to_json());
  std::string j = c.to_json();
  EXPECT_THROW(ModelConfig::from_json(j.substr(0, j.size() - 1) + ",\"hiden_dim\":3}"), igasa::ConfigError);
  EXPECT_THROW(ModelConfig::from_json("{\"arch\":\"igasa-v1\"}"), igasa::ConfigError);
  ModelConfig bad = c;
  bad.num_heads = 3;
  EXPECT_THROW(bad.validate(), igasa::ConfigError);
}

TEST(Model, LoadRejectsWrongTensorsListingAll) {
  const ModelConfig c = testutil::tiny_config();
  const std::string good = testutil::write_random_model(c, "tiny_check");
  const auto f = nn::WeightsFile::open(good);
  // Rewrite the file without one tensor and with one tensor of the wrong shape.
  std::vector<std::pair<std::string, nn::Tensor>> ts;
  for (const auto& info : f.tensors()) {
    if (info.name == "hcla.gfm.gamma") continue;
    nn::Tensor t = f.tensor(info.name);
    if (info.name == "coarse_proj.weight") t = nn::Tensor({3, 3});
    ts.emplace_back(info.name, std::move(t));
  }
  const std::string bad = std::string(IGASA_BINARY_DIR) + "/test_model_badshape.safetensors";
  nn::write_safetensors(bad, ts, {{"igasa.model_config", c.to_json()}});
  try {
    Model::load(bad);
    FAIL() << "expected WeightsError";
  } catch (const igasa::WeightsError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(bad), std::string::npos);
    EXPECT_NE(m.find("missing tensor 'hcla.gfm.gamma'"), std::string::npos) << m;
    EXPECT_NE(m.find("'coarse_proj.weight': expected shape (16, 32), found (3, 3)"), std::string::npos) << m;
  }
  nn::write_safetensors(bad, ts, {{"igasa.model_config", "{\"arch\":\"igasa-v1\"}"}});
  EXPECT_THROW(Model::load(bad), igasa::WeightsError);
}

TEST(Model, ForwardShapesUnitDescriptorsAndTimings) {
  const auto m = tiny_model();
  const ForwardResult r = m->forward(src_cloud(), tgt_cloud());
  for (const auto* c : {&r.src, &r.tgt}) {
    ASSERT_EQ(c->pyramid.points.size(), 4u);
    const auto nm = static_cast<std::int64_t>(c->minor_points().size());
    EXPECT_GT(nm, 10);
    EXPECT_EQ(c->phi.size(0), nm);
    EXPECT_EQ(c->phi.size(1), 16);
    EXPECT_EQ(c->delta.size(0), static_cast<std::int64_t>(c->fine_points().size()));
    EXPECT_EQ(c->delta.size(1), 8);
    EXPECT_EQ(c->primary_of_minor.size(), static_cast<std::size_t>(nm));
    for (std::int64_t i = 0; i < nm; ++i) {
      double s = 0;
      for (int k = 0; k < 16; ++k) s += static_cast<double>(c->phi(i, k)) * c->phi(i, k);
      EXPECT_NEAR(s, 1.0, 1e-5);
    }
  }
  for (const char* s : {"preprocess", "backbone", "hcla", "gse", "blocks", "heads"}) {
    EXPECT_GT(r.timings.get(s), 0.0) << s;
    std::printf("  %-10s %8.1f ms\n", s, 1e3 * r.timings.get(s));
  }
  std::printf("  N0 %zu / %zu, minor %zu / %zu, workspace estimate %.1f MiB\n", r.src.pyramid.points[0].size(),
              r.tgt.pyramid.points[0].size(), r.src.minor_points().size(), r.tgt.minor_points().size(),
              r.workspace_bytes / 1048576.0);
  EXPECT_GT(r.workspace_bytes, 0u);
}

TEST(Model, RewritesMatchTheExactPaths) {
  const auto m = tiny_model();
  ForwardOptions exact;
  exact.exact_gse = exact.exact_rpe = true;
  igasa::model::Trace te, tf;
  // Smaller rooms: the exact GSE costs N_m^2 (1 + k) d^2.
  const igasa::Cloud s = testutil::room(2000, 3, 0.0, Eigen::Vector3f::Zero(), 1.2f);
  const igasa::Cloud t = testutil::room(2000, 4, 0.5, Eigen::Vector3f(0.1f, 0.f, 0.f), 1.2f);
  const ForwardResult a = m->forward(s, t, exact, &te);
  const ForwardResult b = m->forward(s, t, ForwardOptions(), &tf);
  EXPECT_LT(nn::max_abs_diff(te.at("src.gse.E"), tf.at("src.gse.E")), 2e-5f);
  EXPECT_LT(nn::max_abs_diff(a.src.phi, b.src.phi), 1e-4f);
  EXPECT_LT(nn::max_abs_diff(a.tgt.phi, b.tgt.phi), 1e-4f);
  EXPECT_TRUE(bit_equal(a.src.delta, b.src.delta));  // the fine head does not see the GSE
  // Tracing (which also stores E) does not change the result.
  const ForwardResult c = m->forward(s, t);
  EXPECT_TRUE(bit_equal(b.src.phi, c.src.phi));
  EXPECT_TRUE(bit_equal(b.tgt.phi, c.tgt.phi));
}

TEST(Model, BitIdenticalForOneAndTwoThreads) {
  const auto m = tiny_model();
  ForwardResult a, b, c;
  with_threads(1, [&] { a = m->forward(src_cloud(), tgt_cloud()); });
  with_threads(2, [&] { b = m->forward(src_cloud(), tgt_cloud()); });
  with_threads(2, [&] { c = m->forward(src_cloud(), tgt_cloud()); });
  EXPECT_TRUE(bit_equal(a.src.phi, b.src.phi));
  EXPECT_TRUE(bit_equal(a.tgt.phi, b.tgt.phi));
  EXPECT_TRUE(bit_equal(a.src.delta, b.src.delta));
  EXPECT_TRUE(bit_equal(b.tgt.phi, c.tgt.phi));
}

TEST(Model, SharedAcrossThreads) {
  const auto m = tiny_model();
  const ForwardResult ref = m->forward(src_cloud(), tgt_cloud());
  std::vector<ForwardResult> rs(2);
#pragma omp parallel for schedule(static) num_threads(2)
  for (int i = 0; i < 2; ++i) rs[static_cast<std::size_t>(i)] = m->forward(src_cloud(), tgt_cloud());
  for (const auto& r : rs) EXPECT_LT(nn::max_abs_diff(r.src.phi, ref.src.phi), 1e-5f);
}

TEST(Model, CapsFailWithTooManyPoints) {
  const auto m = tiny_model();
  ForwardOptions o;
  o.limits.max_points = 100;
  try {
    m->forward(src_cloud(), tgt_cloud(), o);
    FAIL();
  } catch (const igasa::model::TooManyPointsError& e) {
    EXPECT_NE(std::string(e.what()).find("max_points"), std::string::npos);
  }
  o = ForwardOptions();
  o.limits.max_superpoints = 5;
  EXPECT_THROW(m->forward(src_cloud(), tgt_cloud(), o), igasa::model::TooManyPointsError);
  o = ForwardOptions();
  o.limits.max_workspace_bytes = 1 << 20;
  EXPECT_THROW(m->forward(src_cloud(), tgt_cloud(), o), igasa::model::TooManyPointsError);
  // Tiny input: an empty level is an input error, not a crash.
  EXPECT_THROW(m->forward(igasa::Cloud{}, tgt_cloud()), igasa::InputError);
  EXPECT_NO_THROW(m->forward(igasa::Cloud{{0.f, 0.f, 0.f}}, tgt_cloud()));  // one point is a valid (tiny) pyramid
}

TEST(Model, StrideRuleMatchesTheSpec) {
  const auto s = igasa::model::stride_indices(10, 4);  // floor(k * 9 / 3 + 1/2) = 0, 3, 6, 9
  EXPECT_EQ(s, (std::vector<std::size_t>{0, 3, 6, 9}));
  const auto h = igasa::model::stride_indices(4, 3);  // 0, 1.5 -> 2 (half up), 3
  EXPECT_EQ(h, (std::vector<std::size_t>{0, 2, 3}));
  EXPECT_EQ(igasa::model::stride_indices(3, 5).size(), 3u);
}
