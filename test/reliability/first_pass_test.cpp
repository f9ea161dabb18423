// learned.first_pass_superpoints: on a cloud with more superpoints than that, the network runs first on that many
// (the central region) and at limits.learned_max_superpoints only when the first pose is not valid.
#include <gtest/gtest.h>

#include "igasa/core/errors.hpp"
#include "igasa/pcl/igasa_registration.h"
#include "igasa/pipeline/learned_source.hpp"
#include "igasa/pipeline/registration.hpp"
#include "util.hpp"

using namespace igasa;
using namespace igasa::rel;

namespace {

const std::string kIndoor = std::string(IGASA_SOURCE_DIR) + "/weights/igasa_indoor.safetensors";

RegistrationConfig learned(long long cap, int first) {
  RegistrationConfig c;
  c.features = FeatureMode::Learned;
  c.weights = kIndoor;
  c.num_threads = 1;
  c.limits.learned_max_superpoints = cap;
  c.learned.first_pass_superpoints = first;
  c.learned.coarse_pass_factor = 0;  // the passes under test only (CoarsePass below sets it)
  return c;
}

RegistrationResult run(const RegistrationConfig& c) {
  return Pipeline(c, make_sources(c)).align(example().src, example().tgt);
}

void expect_same(const RegistrationResult& a, const RegistrationResult& b) {
  EXPECT_TRUE(a.T_target_source.isApprox(b.T_target_source, 0.0));
  EXPECT_EQ(a.valid, b.valid);
  EXPECT_EQ(a.reason, b.reason);
  EXPECT_EQ(a.num_candidates, b.num_candidates);
}

/// With the random-init tiny model (no valid pose), @p passes gives the one-pass result of @p one: its later
/// passes were skipped, none is listed.
void expect_no_later_pass(RegistrationConfig one, RegistrationConfig passes) {
  one.weights = passes.weights = kTinyModel;
  const RegistrationResult whole = run(one);
  ASSERT_FALSE(whole.valid);
  const RegistrationResult r = run(passes);
  expect_same(r, whole);
  EXPECT_TRUE(r.alternatives.empty());
}

}  // namespace

TEST(FirstPass, OneSourceWhenOffOrNotBelowTheCap) {
  EXPECT_EQ(make_learned_sources(learned(1500, 0)).size(), 1u);
  EXPECT_EQ(make_learned_sources(learned(1500, 1500)).size(), 1u);
  EXPECT_EQ(make_learned_sources(learned(1500, 1000)).size(), 2u);
  EXPECT_EQ(make_learned_sources(learned(0, 1000)).size(), 2u);  // no cap: the first pass still crops
  RegistrationConfig h = learned(1500, 1000);
  h.features = FeatureMode::Hybrid;
  const auto s = make_sources(h);
  ASSERT_EQ(s.size(), 3u);
  EXPECT_EQ(s[0]->name(), "learned");
  EXPECT_EQ(s[1]->name(), "learned");
  EXPECT_EQ(s[2]->name(), "fpfh");
}

// The example pair has more than 400 superpoints a cloud: at 250 the network's pose is ambiguous, at 400 right.
TEST(FirstPass, AnInvalidFirstPassGivesWayToTheFullPass) {
  const RegistrationResult full = run(learned(1500, 0));
  const RegistrationResult cropped = run(learned(250, 0));
  ASSERT_TRUE(full.valid);
  ASSERT_FALSE(cropped.valid);
  const RegistrationResult r = run(learned(1500, 250));
  expect_same(r, full);
  ASSERT_EQ(r.alternatives.size(), 1u);  // the first pass, not chosen
  EXPECT_EQ(r.alternatives[0].source, "learned");
  EXPECT_EQ(r.alternatives[0].reason, cropped.reason);
  EXPECT_EQ(r.alternatives[0].message, "first pass on 250 superpoints: " + cropped.message);
  EXPECT_TRUE(r.alternatives[0].T_target_source.isApprox(cropped.T_target_source, 0.0));
  EXPECT_LT(rotation_error_deg(r.T_target_source, example().gt), 5.0);
  RegistrationConfig two = learned(1500, 250);
  two.num_threads = 2;
  expect_same(run(two), r);  // both passes, whatever the thread count
}

TEST(FirstPass, AValidFirstPassIsTheResult) {
  const RegistrationResult cropped = run(learned(400, 0));
  ASSERT_TRUE(cropped.valid);
  const RegistrationResult full = run(learned(1500, 0));
  ASSERT_NE(cropped.num_candidates, full.num_candidates);  // the crop changed the network's input
  const RegistrationResult r = run(learned(1500, 400));
  expect_same(r, cropped);
  EXPECT_TRUE(r.alternatives.empty());  // the full pass did not run
}

TEST(FirstPass, CloudsTheFirstPassSawWholeAreNotRunAgain) {
  // The random-init tiny model's pose is not valid, so the full pass is due; but neither cloud has 100000
  // superpoints, so it would repeat the first pass exactly and is skipped (no second "learned" result).
  expect_no_later_pass(learned(0, 0), learned(0, 100000));
}

TEST(FirstPass, ConfigKeyParsesAndOutOfRangeIsAnError) {
  EXPECT_EQ(RegistrationConfig{}.learned.first_pass_superpoints, 0);
  EXPECT_EQ(parse_config("learned:\n  first_pass_superpoints: 1000\n").learned.first_pass_superpoints, 1000);
  EXPECT_THROW(parse_config("learned:\n  first_pass_superpoints: -1\n"), ConfigError);
  EXPECT_THROW(parse_config("learned:\n  first_pass_superpoints: 8\n"), ConfigError);
}

// learned.coarse_pass_factor: after a pass that cropped a cloud and gave no valid pose, the network runs once more
// on the whole clouds at that many times its voxel.
TEST(CoarsePass, AddedAfterTheFullPassOnlyWhenThatPassMayCrop) {
  RegistrationConfig c = learned(1500, 0);
  c.learned.coarse_pass_factor = 2;
  EXPECT_EQ(make_learned_sources(c).size(), 2u);
  c.learned.first_pass_superpoints = 1000;
  EXPECT_EQ(make_learned_sources(c).size(), 3u);
  c.limits.learned_max_superpoints = 0;  // nothing is cropped at the full pass
  EXPECT_EQ(make_learned_sources(c).size(), 2u);
}

// At 250 superpoints the example pair's full pass is cropped and ambiguous; the pass at 1.5 times the voxel gives
// the true pose, which replaces the cropped one (listed, with its note, as the alternative). (At 2x this small
// pair keeps too few points: ambiguous, 26 against 18; the coarse pass is meant for clouds far over the cap.)
TEST(CoarsePass, AnInvalidCroppedPassGivesWayToTheCoarsePass) {
  const RegistrationResult cropped = run(learned(250, 0));
  ASSERT_FALSE(cropped.valid);
  RegistrationConfig c = learned(250, 0);
  c.learned.coarse_pass_factor = 1.5;
  const RegistrationResult r = run(c);
  EXPECT_TRUE(r.valid) << r.message;
  EXPECT_LT(rotation_error_deg(r.T_target_source, example().gt), 5.0);
  ASSERT_EQ(r.alternatives.size(), 1u);
  EXPECT_EQ(r.alternatives[0].message, "full pass: " + cropped.message);
  EXPECT_TRUE(r.alternatives[0].T_target_source.isApprox(cropped.T_target_source, 0.0));
  RegistrationConfig two = c;
  two.num_threads = 2;
  expect_same(run(two), r);
}

TEST(CoarsePass, NotRunWhenNoCloudWasCropped) {
  // The random-init tiny model's pose is not valid, but neither cloud has 100000 superpoints: the coarse pass is
  // not due (no second "learned" result).
  RegistrationConfig two = learned(100000, 0);
  two.learned.coarse_pass_factor = 2;
  expect_no_later_pass(learned(100000, 0), two);
}

TEST(CoarsePass, ConfigKeyParsesAndOutOfRangeIsAnError) {
  EXPECT_EQ(RegistrationConfig{}.learned.coarse_pass_factor, 2.0);
  EXPECT_EQ(parse_config("learned:\n  coarse_pass_factor: 0\n").learned.coarse_pass_factor, 0.0);
  EXPECT_EQ(parse_config("learned:\n  coarse_pass_factor: 2\n").learned.coarse_pass_factor, 2.0);
  EXPECT_THROW(parse_config("learned:\n  coarse_pass_factor: 1\n"), ConfigError);
  EXPECT_THROW(parse_config("learned:\n  coarse_pass_factor: -2\n"), ConfigError);
}
