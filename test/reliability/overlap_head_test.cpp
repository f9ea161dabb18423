// learned.overlap_threshold: with a weights file that has the overlap head, the coarse pairs whose nodes the head
// places outside the overlap do not go on to fine matching.
#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "igasa/core/errors.hpp"
#include "igasa/model/model.hpp"
#include "igasa/pipeline/learned_source.hpp"
#include "igasa/pipeline/registration.hpp"
#include "util.hpp"

using namespace igasa;
using namespace igasa::rel;

namespace {

/// The parity suite's lrf twin: a random-init (perturbed) model with the overlap head.
const std::string kHeadModel = std::string(IGASA_TEST_DATA_DIR) + "/parity/tiny_lrf_model.safetensors";

RegistrationResult run(const std::string& weights, double threshold, int threads = 1) {
  RegistrationConfig c = learned_config(weights, threads);
  c.learned.overlap_threshold = threshold;
  return run_learned(c);
}

/// The median overlap probability the head gives the example's minor nodes (both clouds).
double median_probability() {
  const auto m = model::Model::load(kHeadModel);
  const auto r = m->forward(example().src, example().tgt);
  std::vector<float> p;
  for (const nn::Tensor* t : {&r.src.overlap, &r.tgt.overlap})
    for (std::int64_t i = 0; i < t->numel(); ++i) p.push_back(t->data()[i]);
  EXPECT_FALSE(p.empty());
  std::sort(p.begin(), p.end());
  return p.empty() ? 0.5 : p[p.size() / 2];
}

}  // namespace

TEST(OverlapHead, ProbabilitiesAreOnePerMinorNodeInTheUnitInterval) {
  const auto m = model::Model::load(kHeadModel);
  ASSERT_TRUE(m->config().overlap_head);
  const auto r = m->forward(example().src, example().tgt);
  for (const model::CloudFeatures* f : {&r.src, &r.tgt}) {
    ASSERT_EQ(f->overlap.numel(), static_cast<std::int64_t>(f->minor_points().size()));
    const auto [lo, hi] = std::minmax_element(f->overlap.data(), f->overlap.data() + f->overlap.numel());
    EXPECT_GE(*lo, 0.f);
    EXPECT_LE(*hi, 1.f);
    EXPECT_LT(*lo, *hi);  // the head tells nodes apart, even at random init
  }
  // A file without the head leaves the tensor empty.
  const auto plain = model::Model::load(kTinyModel)->forward(example().src, example().tgt);
  EXPECT_EQ(plain.src.overlap.numel(), 0);
}

TEST(OverlapHead, ThresholdKeepsASubsetOfTheCandidates) {
  const RegistrationResult all = run(kHeadModel, 0.0);
  const RegistrationResult some = run(kHeadModel, median_probability());
  ASSERT_GT(all.num_candidates, 20u);
  EXPECT_GT(some.num_candidates, 0u);
  EXPECT_LT(some.num_candidates, all.num_candidates);
  // Fine matching of a node pair does not depend on which other pairs are kept.
  EXPECT_EQ(missing_from(some.candidates, all.candidates), 0u);
}

TEST(OverlapHead, NoPairLeftOrNoHeadKeepsEveryPair) {
  const RegistrationResult all = run(kHeadModel, 0.0);
  // No node reaches probability 1: fewer than 3 pairs would remain, so all of them stay.
  EXPECT_EQ(candidate_keys(run(kHeadModel, 1.0).candidates), candidate_keys(all.candidates));
  // A file without the head ignores the key.
  EXPECT_EQ(candidate_keys(run(kTinyModel, 0.9).candidates), candidate_keys(run(kTinyModel, 0.0).candidates));
}

TEST(OverlapHead, SameCandidatesWhateverTheThreadCount) {
  const double t = median_probability();
  expect_same_candidates(run(kHeadModel, t, 1).candidates, run(kHeadModel, t, 2).candidates);
}

TEST(OverlapHead, ConfigKeysParseAndAreChecked) {
  EXPECT_DOUBLE_EQ(parse_config("learned:\n  overlap_threshold: 0.4\n").learned.overlap_threshold, 0.4);
  EXPECT_DOUBLE_EQ(RegistrationConfig{}.learned.overlap_threshold, 0.0);
  EXPECT_THROW(parse_config("learned:\n  overlap_threshold: -0.1\n"), ConfigError);
  EXPECT_THROW(parse_config("learned:\n  overlap_threshold: 1.5\n"), ConfigError);
  // The model configuration's key: optional, boolean, adds the head's six tensors.
  model::ModelConfig g = model::ModelConfig::from_json(model::Model::load(kTinyModel)->config().to_json());
  EXPECT_FALSE(g.overlap_head);
  EXPECT_EQ(g.to_json().find("overlap_head"), std::string::npos);  // files from before the key stay identical
  std::string j = g.to_json();
  j.pop_back();
  const model::ModelConfig h = model::ModelConfig::from_json(j + ",\"overlap_head\":true}");
  EXPECT_TRUE(h.overlap_head);
  EXPECT_TRUE(model::ModelConfig::from_json(h.to_json()).overlap_head);
  EXPECT_THROW(model::ModelConfig::from_json(j + ",\"overlap_head\":1}"), ConfigError);
  EXPECT_EQ(model::Model::expected_tensors(h).size(), model::Model::expected_tensors(g).size() + 6);
}
