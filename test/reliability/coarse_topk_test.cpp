// learned.coarse_topk: the coarse (superpoint) pairs sent to fine matching are the K of highest dual-softmax
// probability instead of every node's nearest both ways.
#include <gtest/gtest.h>


#include "igasa/core/errors.hpp"
#include "igasa/pipeline/learned_source.hpp"
#include "igasa/pipeline/registration.hpp"
#include "util.hpp"

using namespace igasa;
using namespace igasa::rel;

namespace {

RegistrationResult run(int topk, int threads = 1) {
  RegistrationConfig c = learned_config(kTinyModel, threads);
  c.learned.coarse_topk = topk;
  return run_learned(c);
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
  EXPECT_EQ(missing_from(all_nn.candidates, every.candidates), 0u);
}

TEST(CoarseTopk, SameCandidatesWhateverTheThreadCount) {
  const RegistrationResult one = run(64, 1), two = run(64, 2);
  expect_same_candidates(one.candidates, two.candidates);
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
