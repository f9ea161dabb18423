// learned.ensemble: the network also describes re-posed, re-voxelized copies of each cloud and every descriptor
// becomes the normalized mean over the copies.
#include <gtest/gtest.h>

#include "igasa/core/errors.hpp"
#include "igasa/pipeline/learned_source.hpp"
#include "igasa/pipeline/registration.hpp"
#include "util.hpp"

using namespace igasa;
using namespace igasa::rel;

namespace {

RegistrationResult run(int views, int threads = 1, long long max_superpoints = -1) {
  RegistrationConfig c;
  c.features = FeatureMode::Learned;
  c.weights = kTinyModel;
  c.num_threads = threads;
  c.learned.ensemble = views;
  if (max_superpoints >= 0) c.limits.learned_max_superpoints = max_superpoints;
  return Pipeline(c, {make_learned_source(c)}).align(example().src, example().tgt);
}

bool same_candidates(const RegistrationResult& a, const RegistrationResult& b) {
  if (a.candidates.size() != b.candidates.size()) return false;
  for (std::size_t i = 0; i < a.candidates.size(); ++i)
    if (a.candidates[i].p != b.candidates[i].p || a.candidates[i].q != b.candidates[i].q ||
        a.candidates[i].weight != b.candidates[i].weight)
      return false;
  return true;
}

}  // namespace

TEST(Ensemble, ViewsChangeTheDescriptorsAndAreTimed) {
  const RegistrationResult plain = run(0), ens = run(3);
  ASSERT_GT(plain.num_candidates, 20u);
  ASSERT_GT(ens.num_candidates, 20u);
  // The candidates' points are the same level-1 points either way; the averaged descriptors pick other partners
  // and weights, so the lists differ.
  EXPECT_FALSE(same_candidates(plain, ens));
  EXPECT_EQ(plain.timings.get("model_ensemble"), 0.0);
  EXPECT_GT(ens.timings.get("model_ensemble"), 0.0);
}

TEST(Ensemble, SameResultWhateverTheThreadCountAndRun) {
  const RegistrationResult one = run(2, 1), two = run(2, 2), again = run(2, 1);
  EXPECT_TRUE(same_candidates(one, two));
  EXPECT_TRUE(same_candidates(one, again));
  EXPECT_TRUE(one.T_target_source.isApprox(two.T_target_source, 0.0));
}

TEST(Ensemble, CroppedCloudsStillGiveAResult) {
  // A view cropped to its own central region leaves some base nodes without a partner in that view.
  const RegistrationResult r = run(2, 1, 40);
  EXPECT_GT(r.num_candidates, 0u);
  EXPECT_TRUE(r.T_target_source.matrix().allFinite());
}

TEST(Ensemble, ConfigKeyParsesAndOutOfRangeIsAnError) {
  EXPECT_EQ(RegistrationConfig{}.learned.ensemble, 0);
  EXPECT_EQ(parse_config("learned:\n  ensemble: 4\n").learned.ensemble, 4);
  EXPECT_THROW(parse_config("learned:\n  ensemble: -1\n"), ConfigError);
  EXPECT_THROW(parse_config("learned:\n  ensemble: 17\n"), ConfigError);
}

namespace {

// The shipped indoor model by default (the tiny test model confirms no pose of the example pair).
RegistrationResult run_pass(const Cloud& src, const Cloud& tgt, int confirm, const std::string& weights = "") {
  RegistrationConfig c;
  c.features = FeatureMode::Learned;
  c.weights = weights;
  c.num_threads = 1;
  c.learned.ensemble_pass = confirm;
  return Pipeline(c, make_learned_sources(c)).align(src, tgt);
}

Cloud mirrored(const Cloud& c) {
  Cloud out = c;
  for (auto& p : out) p.x() = -p.x();
  return out;
}

}  // namespace

TEST(EnsemblePass, DoesNotRunWhenTheFirstPassIsValid) {
  const RegistrationResult plain = run_pass(example().src, example().tgt, 0);
  const RegistrationResult with = run_pass(example().src, example().tgt, 2);
  ASSERT_TRUE(plain.valid) << plain.message;
  EXPECT_TRUE(with.valid);
  EXPECT_TRUE(bit_equal(plain.T_target_source, with.T_target_source));
  EXPECT_EQ(with.timings.get("model_ensemble"), 0.0);
  EXPECT_TRUE(with.alternatives.empty());
}

TEST(EnsemblePass, RunsAfterAnInvalidPassAndNeverReplacesItWithAnotherInvalidOne) {
  // A mirror image cannot be reached by a rigid motion: no pass should confirm a pose.
  const Cloud tgt = mirrored(example().tgt);
  const RegistrationResult plain = run_pass(example().src, tgt, 0, kTinyModel);
  const RegistrationResult with = run_pass(example().src, tgt, 2, kTinyModel);
  ASSERT_FALSE(plain.valid);
  EXPECT_GT(with.timings.get("model_ensemble"), 0.0);
  ASSERT_FALSE(with.valid);  // a confirmed pose of a mirror image would be a false valid
  EXPECT_TRUE(bit_equal(plain.T_target_source, with.T_target_source));
  EXPECT_EQ(with.reason, plain.reason);
  ASSERT_EQ(with.alternatives.size(), 1u);
  EXPECT_EQ(with.alternatives[0].message.rfind("pass with 2 re-posed copies", 0), 0u) << with.alternatives[0].message;
}

TEST(EnsemblePass, IsTheLastLearnedPassAndKeysAreRangeChecked) {
  RegistrationConfig c;
  c.weights = kTinyModel;
  c.learned.ensemble_pass = 3;
  const auto passes = make_learned_sources(c);
  ASSERT_GE(passes.size(), 2u);
  EXPECT_FALSE(passes.back()->replaces_invalid_earlier());
  EXPECT_EQ(passes.back()->pass_note(), "pass with 3 re-posed copies");
  EXPECT_TRUE(passes.front()->replaces_invalid_earlier());
  EXPECT_EQ(parse_config("learned:\n  ensemble_pass: 4\n").learned.ensemble_pass, 4);
  EXPECT_THROW(parse_config("learned:\n  ensemble_pass: 17\n"), ConfigError);
  EXPECT_EQ(RegistrationConfig{}.learned.ensemble_pass, 0);
}
