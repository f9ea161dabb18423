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
