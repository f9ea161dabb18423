// learned.coarse_topk: the coarse (superpoint) pairs sent to fine matching are the K of highest dual-softmax
// probability instead of every node's nearest both ways.
#include <gtest/gtest.h>

#include <set>
#include <tuple>

#include "igasa/core/errors.hpp"
#include "igasa/pipeline/learned_source.hpp"
#include "igasa/pipeline/registration.hpp"
#include "util.hpp"

using namespace igasa;
using namespace igasa::rel;

namespace {

RegistrationResult run(int topk, int threads = 1) {
  RegistrationConfig c;
  c.features = FeatureMode::Learned;
  c.weights = kTinyModel;
  c.num_threads = threads;
  c.learned.coarse_topk = topk;
  return Pipeline(c, {make_learned_source(c)}).align(example().src, example().tgt);
}

std::set<std::tuple<float, float, float, float, float, float>> keys(const PointMatches& m) {
  std::set<std::tuple<float, float, float, float, float, float>> s;
  for (const auto& x : m) s.emplace(x.p.x(), x.p.y(), x.p.z(), x.q.x(), x.q.y(), x.q.z());
  return s;
}

}  // namespace

TEST(CoarseTopk, FewerPairsGiveFewerCandidatesAndAllPairsContainTheNearestSet) {
  const RegistrationResult all_nn = run(0);
  const RegistrationResult few = run(8);
  const RegistrationResult every = run(1000000);  // more than N_s x N_t: every node pair goes to fine matching
  ASSERT_GT(all_nn.num_candidates, 20u);
  EXPECT_GT(few.num_candidates, 0u);
  EXPECT_LT(few.num_candidates, all_nn.num_candidates);
  EXPECT_GT(every.num_candidates, all_nn.num_candidates);
  // Fine matching of a node pair does not depend on which other pairs are kept, so the matches of the
  // nearest-both-ways pairs are among those of all pairs.
  const auto a = keys(all_nn.candidates), e = keys(every.candidates);
  std::size_t missing = 0;
  for (const auto& k : a) missing += e.count(k) == 0;
  EXPECT_EQ(missing, 0u);
}

TEST(CoarseTopk, SameCandidatesWhateverTheThreadCount) {
  const RegistrationResult one = run(64, 1), two = run(64, 2);
  ASSERT_EQ(one.candidates.size(), two.candidates.size());
  for (std::size_t i = 0; i < one.candidates.size(); ++i) {
    EXPECT_EQ(one.candidates[i].p, two.candidates[i].p);
    EXPECT_EQ(one.candidates[i].q, two.candidates[i].q);
    EXPECT_EQ(one.candidates[i].weight, two.candidates[i].weight);
  }
  EXPECT_TRUE(one.T_target_source.isApprox(two.T_target_source, 0.0));
}

TEST(CoarseTopk, ConfigKeysParseAndOutOfRangeIsAnError) {
  const RegistrationConfig c = parse_config("learned:\n  coarse_topk: 256\n  coarse_temperature: 0.05\n");
  EXPECT_EQ(c.learned.coarse_topk, 256);
  EXPECT_DOUBLE_EQ(c.learned.coarse_temperature, 0.05);
  EXPECT_EQ(RegistrationConfig{}.learned.coarse_topk, 0);
  EXPECT_THROW(parse_config("learned:\n  coarse_topk: -1\n"), ConfigError);
  EXPECT_THROW(parse_config("learned:\n  coarse_temperature: 0\n"), ConfigError);
  EXPECT_THROW(parse_config("learned:\n  coarse_tempreature: 0.1\n"), ConfigError);
}
