// The PCL-free Pipeline with a test correspondence source: back-end behaviour, validation and bad input.
#include <gtest/gtest.h>

#include <atomic>
#include <random>

#include "common/scenes.hpp"
#include "igasa/core/errors.hpp"
#include "igasa/model/model.hpp"
#include "igasa/pipeline/refine.hpp"
#include "igasa/pipeline/registration.hpp"

using namespace igasa;

namespace {
struct Empty : Descriptors {};

/// Matches every source voxel point to its true target point under a known pose, plus a share of random pairs.
class OracleSource : public CorrespondenceSource {
 public:
  OracleSource(const Eigen::Isometry3d& gt, double outlier_frac, std::string name = "oracle", int copies = 1)
      : gt_(gt), outliers_(outlier_frac), name_(std::move(name)), copies_(copies) {}
  std::string name() const override { return name_; }
  std::shared_ptr<const Descriptors> describe(const PreparedCloud&, const RegistrationConfig&, Timings&) const override {
    ++describes;
    return std::make_shared<Empty>();
  }
  PointMatches match(const PreparedCloud& s, const Descriptors&, const PreparedCloud& t, const Descriptors&,
                     const RegistrationConfig&, Timings&) const override {
    ++matches;
    PointMatches m;
    std::mt19937 rng(1);
    std::uniform_int_distribution<int> pick(0, static_cast<int>(t.points.size()) - 1);
    std::uniform_real_distribution<double> u(0, 1);
    for (int c = 0; c < copies_; ++c)
    for (const auto& p : s.points) {
      const Eigen::Vector3f q = (gt_ * p.cast<double>()).cast<float>();
      float d2 = 0;
      const int j = t.tree->nearest(q, &d2);
      if (u(rng) < outliers_) m.push_back({p, t.points[pick(rng)], 1.f});
      else if (j >= 0 && d2 < 0.05f * 0.05f) m.push_back({p, t.points[j], 1.f});
    }
    return m;
  }

 private:
  Eigen::Isometry3d gt_;
  double outliers_;
  std::string name_;
  int copies_;

 public:
  mutable std::atomic<int> describes{0}, matches{0};  ///< calls, to see which sources a hybrid call ran
};

/// Thin matches on a room: a share of true pairs, a larger share consistent with a wrong pose @p wrong (a turned
/// copy of the truth, the confusion of rotation-invariant features), the rest random target points.
class ThinSource : public CorrespondenceSource {
 public:
  ThinSource(const Eigen::Isometry3d& gt, const Eigen::Isometry3d& wrong, double true_frac, double wrong_frac)
      : gt_(gt), wrong_(wrong), true_(true_frac), wrong_frac_(wrong_frac) {}
  std::string name() const override { return "thin"; }
  std::shared_ptr<const Descriptors> describe(const PreparedCloud&, const RegistrationConfig&, Timings&) const override {
    return std::make_shared<Empty>();
  }
  PointMatches match(const PreparedCloud& s, const Descriptors&, const PreparedCloud& t, const Descriptors&,
                     const RegistrationConfig&, Timings&) const override {
    PointMatches m;
    std::mt19937 rng(3);
    std::uniform_int_distribution<int> pick(0, static_cast<int>(t.points.size()) - 1);
    std::uniform_real_distribution<double> u(0, 1);
    for (const auto& p : s.points) {
      const double x = u(rng);
      float d2 = 0;
      const int j = t.tree->nearest((gt_ * p.cast<double>()).cast<float>(), &d2);
      if (x < true_ && j >= 0 && d2 < 0.05f * 0.05f) m.push_back({p, t.points[j], 1.f});
      else if (x >= true_ && x < true_ + wrong_frac_) m.push_back({p, (wrong_ * p.cast<double>()).cast<float>(), 1.f});
      else m.push_back({p, t.points[pick(rng)], 1.f});
    }
    return m;
  }

 private:
  Eigen::Isometry3d gt_, wrong_;
  double true_, wrong_frac_;
};

/// A source that fails: in describe() (a model error) or in match() (a memory cap).
class FailingSource : public CorrespondenceSource {
 public:
  explicit FailingSource(bool in_describe) : in_describe_(in_describe) {}
  std::string name() const override { return "failing"; }
  std::shared_ptr<const Descriptors> describe(const PreparedCloud&, const RegistrationConfig&, Timings&) const override {
    if (in_describe_) throw std::runtime_error("describe broke");
    return std::make_shared<Empty>();
  }
  PointMatches match(const PreparedCloud&, const Descriptors&, const PreparedCloud&, const Descriptors&,
                     const RegistrationConfig&, Timings&) const override {
    throw model::TooManyPointsError("too many superpoints");
  }

 private:
  bool in_describe_;
};

RegistrationConfig cfg() {
  RegistrationConfig c;
  c.voxel_size = 0.05;
  return c;
}
}  // namespace

TEST(Pipeline, RegistersWithNinetyPercentOutliers) {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  test::room_pair(1, src, tgt, gt);
  Pipeline p(cfg(), {std::make_shared<OracleSource>(gt, 0.9)});
  const RegistrationResult r = p.align(src, tgt);
  ASSERT_TRUE(r.valid) << to_string(r.reason) << ": " << r.message;
  EXPECT_EQ(r.reason, FailureReason::None);
  EXPECT_LT(rotation_error_deg(r.T_target_source, gt), 1.0);
  EXPECT_LT(translation_error(r.T_target_source, gt), 0.05);
  EXPECT_GT(r.inlier_ratio, 0.05);
  EXPECT_GT(r.timings.total_s, 0.0);
  EXPECT_GT(r.timings.get("consistency"), 0.0);
}

TEST(Pipeline, AllOutliersAreInvalid) {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  test::room_pair(2, src, tgt, gt);
  Pipeline p(cfg(), {std::make_shared<OracleSource>(gt, 1.0)});
  const RegistrationResult r = p.align(src, tgt);
  EXPECT_FALSE(r.valid);
  EXPECT_NE(r.reason, FailureReason::None);
}

// Hybrid mode: a source of pure noise with ten times the candidates must not drown a good one (pooled, 15 % true
// matches would fall to 1.4 %, under min_inlier_ratio); the pose comes from the valid source in either order.
// (hybrid_fallback off: both sources always run.)
TEST(Pipeline, SeveralSourcesGiveTheValidOnesPose) {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  test::room_pair(1, src, tgt, gt);
  const auto good = std::make_shared<OracleSource>(gt, 0.85, "good");
  const auto noise = std::make_shared<OracleSource>(gt, 1.0, "noise", 10);
  const RegistrationResult alone = Pipeline(cfg(), {good}).align(src, tgt);
  ASSERT_TRUE(alone.valid) << alone.message;
  EXPECT_EQ(alone.source, "good");
  EXPECT_TRUE(alone.alternatives.empty());
  for (const auto& order : {std::vector<std::shared_ptr<const CorrespondenceSource>>{noise, good},
                            std::vector<std::shared_ptr<const CorrespondenceSource>>{good, noise}}) {
    RegistrationConfig both = cfg();
    both.hybrid_fallback = false;
    const RegistrationResult r = Pipeline(both, order).align(src, tgt);
    ASSERT_TRUE(r.valid) << r.message;
    EXPECT_EQ(r.source, "good");
    EXPECT_EQ(r.num_candidates, alone.num_candidates);
    EXPECT_TRUE(r.T_target_source.isApprox(alone.T_target_source, 1e-12));
    ASSERT_EQ(r.alternatives.size(), 1u);
    EXPECT_EQ(r.alternatives[0].source, "noise");
    EXPECT_FALSE(r.alternatives[0].valid);
    EXPECT_GT(r.timings.get("consistency"), 0.0);
  }
}

// hybrid_fallback (the default): a valid first result ends the call before the second source describes or
// matches anything; an invalid one runs the second, described then, and the choice is as with both.
TEST(Pipeline, FallbackRunsTheSecondSourceOnlyWhenTheFirstIsNotValid) {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  test::room_pair(1, src, tgt, gt);
  {
    const auto good = std::make_shared<OracleSource>(gt, 0.85, "good");
    const auto second = std::make_shared<OracleSource>(gt, 0.85, "second");
    const Pipeline p(cfg(), {good, second});
    const RegistrationResult r = p.align(src, tgt);
    ASSERT_TRUE(r.valid) << r.message;
    EXPECT_EQ(r.source, "good");
    EXPECT_TRUE(r.alternatives.empty());
    EXPECT_EQ(good->describes.load(), 2);
    EXPECT_EQ(second->describes.load(), 0);
    EXPECT_EQ(second->matches.load(), 0);
    // prepared once, aligned twice: the deferred source is still not described
    const auto ps = p.prepare(src), pt = p.prepare(tgt);
    EXPECT_TRUE(p.align_prepared(*ps, *pt).valid);
    EXPECT_EQ(second->describes.load(), 0);
  }
  {
    const auto noise = std::make_shared<OracleSource>(gt, 1.0, "noise", 10);
    const auto good = std::make_shared<OracleSource>(gt, 0.85, "good");
    const RegistrationResult r = Pipeline(cfg(), {noise, good}).align(src, tgt);
    ASSERT_TRUE(r.valid) << r.message;
    EXPECT_EQ(r.source, "good");
    ASSERT_EQ(r.alternatives.size(), 1u);
    EXPECT_EQ(r.alternatives[0].source, "noise");
    EXPECT_EQ(good->describes.load(), 2);
    EXPECT_EQ(good->matches.load(), 1);
    RegistrationConfig both = cfg();
    both.hybrid_fallback = false;
    const RegistrationResult rb = Pipeline(both, {noise, good}).align(src, tgt);
    EXPECT_TRUE(rb.T_target_source.isApprox(r.T_target_source, 1e-12));
    EXPECT_EQ(rb.reason, r.reason);
  }
}

// Hybrid mode: one source failing (its features or its matching) leaves the choice to the others; alone it fails.
TEST(Pipeline, AFailingSourceDoesNotFailTheOthers) {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  test::room_pair(1, src, tgt, gt);
  const auto good = std::make_shared<OracleSource>(gt, 0.5, "good");
  for (const bool in_describe : {true, false}) {
    SCOPED_TRACE(in_describe ? "describe" : "match");
    const auto bad = std::make_shared<FailingSource>(in_describe);
    const RegistrationResult r = Pipeline(cfg(), {bad, good}).align(src, tgt);
    ASSERT_TRUE(r.valid) << r.message;
    EXPECT_EQ(r.source, "good");
    ASSERT_EQ(r.alternatives.size(), 1u);
    EXPECT_EQ(r.alternatives[0].source, "failing");
    EXPECT_EQ(r.alternatives[0].reason, in_describe ? FailureReason::ModelError : FailureReason::TooManyPoints);
    EXPECT_NE(r.alternatives[0].message.find(in_describe ? "describe broke" : "too many superpoints"),
              std::string::npos)
        << r.alternatives[0].message;
    const RegistrationResult alone = Pipeline(cfg(), {bad}).align(src, tgt);
    EXPECT_FALSE(alone.valid);
    EXPECT_EQ(alone.reason, in_describe ? FailureReason::ModelError : FailureReason::TooManyPoints);
  }
}

// validation.verify_symmetry: an open square box fits its copy turned 90 deg about its vertical axis, so even the
// true pose is not determined by the data and the result is Ambiguous (pose kept); the room, which no turn fits,
// stays valid. Off, the box is valid.
TEST(Pipeline, SymmetryCheckFlagsASymmetricObject) {
  std::mt19937 r1(5), r2(6);
  Cloud a, b;
  test::add_box(a, {0.f, 0.f, 0.3f}, {0.5f, 0.5f, 0.3f}, 0.01f, r1);
  test::add_box(b, {0.f, 0.f, 0.3f}, {0.5f, 0.5f, 0.3f}, 0.01f, r2);
  test::add_noise(a, 0.002f, 7);
  test::add_noise(b, 0.002f, 8);
  const Eigen::Isometry3d gt = test::random_pose(9, 1.0);  // maps src into tgt
  const Cloud src = test::transform(a, gt.inverse());
  RegistrationConfig c = cfg();
  const auto oracle = std::make_shared<OracleSource>(gt, 0.5);
  const RegistrationResult off = Pipeline(c, {oracle}).align(src, b);
  ASSERT_TRUE(off.valid) << off.message;
  EXPECT_EQ(off.symmetry_ratio, 0.0);
  c.validation.verify_symmetry = true;
  const RegistrationResult on = Pipeline(c, {oracle}).align(src, b);
  EXPECT_FALSE(on.valid);
  EXPECT_EQ(on.reason, FailureReason::Ambiguous) << on.message;
  EXPECT_GE(on.symmetry_ratio, c.validation.max_symmetry_ratio);
  EXPECT_NE(on.message.find("symmetric"), std::string::npos) << on.message;
  EXPECT_LT(rotation_error_deg(on.T_target_source, gt), 1.0);  // flagged, not moved
  EXPECT_GT(on.timings.get("symmetry"), 0.0);

  Cloud rs, rt;
  Eigen::Isometry3d rgt;
  test::room_pair(1, rs, rt, rgt);
  const RegistrationResult room = Pipeline(c, {std::make_shared<OracleSource>(rgt, 0.5)}).align(rs, rt);
  ASSERT_TRUE(room.valid) << room.message;
  EXPECT_LT(room.symmetry_ratio, c.validation.max_symmetry_ratio);
}

namespace {
/// Two noisy scans of one asymmetric small object (a box, a cylinder on it, a block beside it), in one frame.
void asymmetric_object_scans(Cloud& a, Cloud& b) {
  std::mt19937 r1(15), r2(16);
  for (std::mt19937* rng : {&r1, &r2}) {
    Cloud& o = rng == &r1 ? a : b;
    test::add_box(o, {0.f, 0.f, 0.2f}, {0.5f, 0.25f, 0.2f}, 0.01f, *rng, false);
    test::add_cylinder(o, {0.3f, 0.1f, 0.4f}, 0.08f, 0.3f, 0.01f, *rng);
    test::add_box(o, {-0.35f, -0.35f, 0.1f}, {0.1f, 0.1f, 0.1f}, 0.01f, *rng, false);
  }
  test::add_noise(a, 0.002f, 17);
  test::add_noise(b, 0.002f, 18);
}
}  // namespace

// validation.verify_symmetry on an object that no turn fits: when more matches agree on the object turned 90 deg
// about its long axis (30 %) than on the truth (20 %), a turn of that pose settles (under ICP) on the true
// alignment, which fits clearly more points precisely, and replaces it; the matches back the replacement with
// fewer than the replaced pose's, so the result is the true pose flagged Ambiguous. Off, the wrong pose is
// returned valid. Matches at the truth stay valid with nothing replaced.
TEST(Pipeline, SymmetryCheckReplacesAPoseTheGeometryFitsWorse) {
  Cloud a, b;
  asymmetric_object_scans(a, b);
  const Eigen::Isometry3d gt = test::random_pose(19, 1.0);  // maps src into tgt
  const Cloud src = test::transform(a, gt.inverse());
  Eigen::Isometry3d turn = Eigen::Isometry3d::Identity();  // 90 deg about the object's long axis (x, target frame)
  turn.linear() = Eigen::AngleAxisd(0.5 * 3.14159265358979, Eigen::Vector3d::UnitX()).toRotationMatrix();
  turn.translation() = Eigen::Vector3d(0, 0, 0.2) - turn.linear() * Eigen::Vector3d(0, 0, 0.2);
  const Eigen::Isometry3d wrong = turn * gt;
  RegistrationConfig c = cfg();
  c.validation.verify_slides = false;  // it also rejects this wrong pose (a shift fits better); the test is of the turns
  const auto misled = std::make_shared<ThinSource>(gt, wrong, 0.2, 0.3);
  const RegistrationResult off = Pipeline(c, {misled}).align(src, b);
  ASSERT_TRUE(off.valid) << off.message;
  ASSERT_GT(rotation_error_deg(off.T_target_source, gt), 45.0);
  EXPECT_EQ(off.refit_ratio, 0.0);
  c.validation.verify_symmetry = true;
  const RegistrationResult on = Pipeline(c, {misled}).align(src, b);
  EXPECT_FALSE(on.valid);
  EXPECT_EQ(on.reason, FailureReason::Ambiguous) << on.message;
  EXPECT_NE(on.message.find("the matches and the geometry disagree"), std::string::npos) << on.message;
  EXPECT_GE(on.refit_ratio, c.validation.min_precision_ratio);
  EXPECT_LT(rotation_error_deg(on.T_target_source, gt), 2.0);
  EXPECT_LT(translation_error(on.T_target_source, gt), 0.02);

  const RegistrationResult right = Pipeline(c, {std::make_shared<OracleSource>(gt, 0.5)}).align(src, b);
  ASSERT_TRUE(right.valid) << right.message;
  EXPECT_LT(right.refit_ratio, c.validation.min_precision_ratio);
  EXPECT_LT(rotation_error_deg(right.T_target_source, gt), 2.0);
}

// A turn of a wrong pose that ICP slides onto another alignment (here the truth, 30 deg from the nearest turn) and that
// fits the geometry at least as well (validation.max_refit_ratio, 1) makes the result ambiguous even when it does not
// fit well enough to replace the pose (min_precision_ratio raised out of reach); with the rule off the wrong pose
// comes back valid. The true pose's best other alignment fits worse than it.
TEST(Pipeline, SymmetryCheckFlagsAPoseAnotherAlignmentFitsBetter) {
  Cloud a, b;
  asymmetric_object_scans(a, b);
  const Eigen::Isometry3d gt = test::random_pose(19, 1.0);
  const Cloud src = test::transform(a, gt.inverse());
  Eigen::Isometry3d turn = Eigen::Isometry3d::Identity();  // 90 deg about x, then 30 deg about z, at the object
  turn.linear() = (Eigen::AngleAxisd(30.0 * 3.14159265358979 / 180.0, Eigen::Vector3d::UnitZ()) *
                   Eigen::AngleAxisd(0.5 * 3.14159265358979, Eigen::Vector3d::UnitX()))
                      .toRotationMatrix();
  turn.translation() = Eigen::Vector3d(0, 0, 0.2) - turn.linear() * Eigen::Vector3d(0, 0, 0.2);
  const Eigen::Isometry3d wrong = turn * gt;
  RegistrationConfig c = cfg();
  c.validation.verify_slides = false;
  c.validation.verify_symmetry = true;
  c.validation.min_precision_ratio = 1000.0;
  const auto misled = std::make_shared<ThinSource>(gt, wrong, 0.2, 0.3);
  const RegistrationResult flagged = Pipeline(c, {misled}).align(src, b);
  EXPECT_FALSE(flagged.valid);
  EXPECT_EQ(flagged.reason, FailureReason::Ambiguous) << flagged.message;
  EXPECT_NE(flagged.message.find("the geometry prefers another pose"), std::string::npos) << flagged.message;
  EXPECT_GE(flagged.refit_ratio, c.validation.max_refit_ratio);
  EXPECT_GT(rotation_error_deg(flagged.T_target_source, gt), 45.0);  // flagged, not replaced

  RegistrationConfig lax = c;
  lax.validation.max_refit_ratio = 1000.0;
  const RegistrationResult passed = Pipeline(lax, {misled}).align(src, b);
  EXPECT_TRUE(passed.valid) << passed.message;
  EXPECT_GT(rotation_error_deg(passed.T_target_source, gt), 45.0);

  const RegistrationResult right = Pipeline(c, {std::make_shared<OracleSource>(gt, 0.5)}).align(src, b);
  ASSERT_TRUE(right.valid) << right.message;
  EXPECT_LT(right.refit_ratio, c.validation.max_refit_ratio);
}

// An uncontested but thin seeding (3.5 % of the candidates back a pose turned 170 deg about the vertical through the
// overlap, 1.5 % back the truth): with validation.half_turn_below_ratio 0 only contested seedings get the half-turn
// check and the wrong pose is returned valid; at the default the check runs, a turn of the pose aligns clearly more
// points precisely, and the result is the true pose, flagged invalid because so few candidates back it.
TEST(Pipeline, ThinSeedingGetsTheHalfTurnCheck) {
  Cloud src, tgt, s0, t0;
  Eigen::Isometry3d gt;
  test::room_pair(1, s0, t0, gt);
  // Without the floor (a scan of walls and furniture): a floor fits its own turned copy, which would leave the
  // geometry undecided here rather than showing the check at work.
  for (const auto& p : t0)
    if (p.z() > 0.03f) tgt.push_back(p);
  for (const auto& p : s0)
    if ((gt * p.cast<double>()).z() > 0.03) src.push_back(p);
  Eigen::Isometry3d turn = Eigen::Isometry3d::Identity();
  turn.linear() = Eigen::AngleAxisd(170.0 * 3.14159265358979323846 / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector3d c(3.0, 2.0, 0.0);  // the overlap (x in [2, 4)) in the target frame
  turn.translation() = c - turn.linear() * c;
  const Eigen::Isometry3d wrong = turn * gt;
  const auto thin = std::make_shared<ThinSource>(gt, wrong, 0.015, 0.035);

  RegistrationConfig off = cfg();
  off.validation.half_turn_below_ratio = 0.0;
  off.validation.verify_slides = false;  // it flags this turned pose too (a slid copy fits 2x better): this test is the half-turn check's
  const RegistrationResult a = Pipeline(off, {thin}).align(src, tgt);
  ASSERT_TRUE(a.valid) << a.message;  // the failure the check is for
  EXPECT_GT(rotation_error_deg(a.T_target_source, gt), 150.0);
  EXPECT_EQ(a.half_turn_ratio, 0.0);

  const RegistrationConfig on = cfg();
  ASSERT_GT(on.validation.half_turn_below_ratio, 0.035);
  const RegistrationResult b = Pipeline(on, {thin}).align(src, tgt);
  EXPECT_GE(b.half_turn_ratio, on.validation.min_precision_ratio);
  EXPECT_LT(rotation_error_deg(b.T_target_source, gt), 2.0);
  EXPECT_LT(translation_error(b.T_target_source, gt), 0.05);
  EXPECT_FALSE(b.valid) << b.hypothesis_inliers << " " << b.runner_up_inliers << " " << b.num_candidates << " " << b.inlier_ratio;
  EXPECT_NE(b.reason, FailureReason::None);
  EXPECT_GT(b.timings.get("verification"), 0.0);
}

// validation.verify_slides: in a corridor whose walls carry a pillar every 1.2 m, a pose slid one pillar along the
// corridor still puts the floor, the walls and the pillars on the target; correspondences that back it (what
// repeated structure does to descriptors) pass every other check. The check slides the pose along the overlap,
// finds the true placement aligning more points precisely, and flags the result Ambiguous (pose kept); the true
// pose stays valid, and with the check off the slid pose is returned valid.
TEST(Pipeline, SlideCheckFlagsAPoseOnRepeatedStructure) {
  std::mt19937 r1(11), r2(12), ru(13);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  auto corridor = [&](std::mt19937& r) {
    Cloud c;
    test::add_box(c, {3.f, 1.f, -0.01f}, {3.f, 1.f, 0.01f}, 0.05f, r);    // floor
    test::add_box(c, {3.f, -0.01f, 0.8f}, {3.f, 0.01f, 0.8f}, 0.05f, r);  // the two long walls
    test::add_box(c, {3.f, 2.01f, 0.8f}, {3.f, 0.01f, 0.8f}, 0.05f, r);
    for (int k = 0; k < 5; ++k) {                                            // pillars, period 1.2 m
      test::add_box(c, {0.6f + 1.2f * k, 0.1f, 0.8f}, {0.12f, 0.1f, 0.8f}, 0.05f, r);
      test::add_box(c, {0.6f + 1.2f * k, 1.9f, 0.8f}, {0.12f, 0.1f, 0.8f}, 0.05f, r);
    }
    return c;
  };
  Cloud a = corridor(r1), b = corridor(r2);
  for (int k = 0; k < 4; ++k) {  // the same few unrepeated objects in both scans
    const Eigen::Vector3f h(0.12f + 0.15f * u(ru), 0.12f + 0.15f * u(ru), 0.15f + 0.25f * u(ru));
    const Eigen::Vector3f ctr(0.6f + 4.8f * u(ru), 0.55f + 0.9f * u(ru), h.z());
    std::mt19937 s1(100 + k), s2(200 + k);
    test::add_box(a, ctr, h, 0.05f, s1);
    test::add_box(b, ctr, h, 0.05f, s2);
  }
  test::add_noise(a, 0.002f, 14);
  test::add_noise(b, 0.002f, 15);
  const Eigen::Isometry3d gt = test::random_pose(16, 2.0);  // maps src into tgt
  const Cloud src = test::transform(a, gt.inverse());
  Eigen::Isometry3d wrong = gt;
  wrong.pretranslate(Eigen::Vector3d(1.2, 0.0, 0.0));  // one pillar along the corridor, in the target frame

  RegistrationConfig base = cfg();
  base.voxel_size = 0.08;                   // a coarser grid than the other tests: the corridor is large,
  base.consistency.max_candidates = 1500;  // and the seeding's graph is quadratic in the candidates
  RegistrationConfig off = base;
  off.validation.verify_slides = false;
  const RegistrationResult w0 = Pipeline(off, {std::make_shared<OracleSource>(wrong, 0.5)}).align(src, b);
  ASSERT_TRUE(w0.valid) << w0.message;  // the failure the check is for
  EXPECT_GT(translation_error(w0.T_target_source, gt), 1.0);
  EXPECT_EQ(w0.slide_ratio, 0.0);

  const RegistrationConfig on = base;
  ASSERT_TRUE(on.validation.verify_slides);
  const RegistrationResult w1 = Pipeline(on, {std::make_shared<OracleSource>(wrong, 0.5)}).align(src, b);
  EXPECT_FALSE(w1.valid);
  EXPECT_EQ(w1.reason, FailureReason::Ambiguous) << w1.message;
  EXPECT_NE(w1.message.find("repeated structure"), std::string::npos) << w1.message;
  EXPECT_GE(w1.slide_ratio, on.validation.max_slide_ratio);
  EXPECT_GT(translation_error(w1.T_target_source, gt), 1.0);  // flagged, not moved
  EXPECT_GT(w1.timings.get("slide"), 0.0);

  const RegistrationResult t1 = Pipeline(on, {std::make_shared<OracleSource>(gt, 0.5)}).align(src, b);
  ASSERT_TRUE(t1.valid) << t1.message;
  EXPECT_LT(translation_error(t1.T_target_source, gt), 0.03);
  EXPECT_GT(t1.slide_ratio, 0.0);  // the check ran and found the pillar-shifted placements, all worse
  EXPECT_LT(t1.slide_ratio, on.validation.max_slide_ratio);
}

TEST(Pipeline, GuessIsComposedIntoTheResult) {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  test::room_pair(3, src, tgt, gt);
  const Eigen::Isometry3d guess = test::random_pose(77, 1.0);
  // The oracle sees the source under the guess, so it must know gt * guess^-1.
  Pipeline p(cfg(), {std::make_shared<OracleSource>(gt * guess.inverse(), 0.5)});
  const RegistrationResult r = p.align(src, tgt, guess);
  ASSERT_TRUE(r.valid) << r.message;
  EXPECT_LT(rotation_error_deg(r.T_target_source, gt), 1.0);
  EXPECT_LT(translation_error(r.T_target_source, gt), 0.05);
}

TEST(Pipeline, MillimetreInputWithUnitsKnob) {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  test::room_pair(4, src, tgt, gt);
  for (auto& q : src) q *= 1000.f;
  for (auto& q : tgt) q *= 1000.f;
  RegistrationConfig c = cfg();
  Pipeline wrong(c, {std::make_shared<OracleSource>(gt, 0.5)});
  const RegistrationResult rw = wrong.align(src, tgt);
  EXPECT_FALSE(rw.valid);
  EXPECT_EQ(rw.reason, FailureReason::ScaleMismatch) << rw.message;
  EXPECT_NE(rw.message.find("units"), std::string::npos);
  c.units = "mm";
  Pipeline right(c, {std::make_shared<OracleSource>(gt, 0.5)});
  const RegistrationResult rr = right.align(src, tgt);
  ASSERT_TRUE(rr.valid) << rr.message;
  EXPECT_LT(rotation_error_deg(rr.T_target_source, gt), 1.0);
  EXPECT_NEAR(rr.T_target_source.translation().norm(), gt.translation().norm() * 1000.0, 50.0);  // in mm
}

TEST(Pipeline, ObjectAtRoomVoxelIsRefusedAndRegistersAtItsOwnVoxel) {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  test::room_pair(4, src, tgt, gt);
  const float s = 0.04f;  // a 5 m room becomes a 20 cm object
  for (auto& q : src) q *= s;
  for (auto& q : tgt) q *= s;
  gt.translation() *= s;
  RegistrationConfig c = cfg();
  Pipeline coarse(c, {std::make_shared<OracleSource>(gt, 0.5)});
  const RegistrationResult rc = coarse.align(src, tgt);
  EXPECT_FALSE(rc.valid);
  EXPECT_EQ(rc.reason, FailureReason::ScaleMismatch) << rc.message;
  EXPECT_NE(rc.message.find("voxel_size"), std::string::npos) << rc.message;
  c.voxel_size *= s;
  Pipeline right(c, {std::make_shared<OracleSource>(gt, 0.5)});
  const RegistrationResult rr = right.align(src, tgt);
  ASSERT_TRUE(rr.valid) << rr.message;
  EXPECT_LT(rotation_error_deg(rr.T_target_source, gt), 1.0);
  EXPECT_LT(translation_error(rr.T_target_source, gt), 2.0 * c.voxel_size);
}

TEST(Pipeline, BadInputsGiveReasonsNotCrashes) {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  test::room_pair(5, src, tgt, gt);
  Pipeline p(cfg(), {std::make_shared<OracleSource>(gt, 0.5)});
  const float nan = std::numeric_limits<float>::quiet_NaN();
  struct Case {
    const char* name;
    Cloud cloud;
    FailureReason expect;
  };
  Cloud line, plane, dup(500, Eigen::Vector3f(1, 2, 3)), nans(100, Eigen::Vector3f(nan, 0, 0)), two{{0, 0, 0}, {1, 0, 0}};
  for (int i = 0; i < 400; ++i) line.emplace_back(0.01f * i, 0.f, 0.f);
  for (int i = 0; i < 400; ++i) plane.emplace_back(0.05f * (i % 20), 0.05f * (i / 20), 1.f);
  std::vector<Case> cases = {{"empty", {}, FailureReason::EmptyInput},
                             {"two points", two, FailureReason::TooFewPoints},
                             {"all NaN", nans, FailureReason::NonFinite},
                             {"duplicates", dup, FailureReason::TooFewPoints},
                             {"line", line, FailureReason::DegenerateGeometry},
                             {"plane", plane, FailureReason::DegenerateGeometry}};
  for (const auto& c : cases) {
    const RegistrationResult a = p.align(c.cloud, tgt);
    EXPECT_FALSE(a.valid) << c.name;
    EXPECT_EQ(a.reason, c.expect) << c.name << ": " << a.message;
    EXPECT_FALSE(a.message.empty()) << c.name;
    const RegistrationResult b = p.align(src, c.cloud);
    EXPECT_FALSE(b.valid) << c.name;
    EXPECT_EQ(b.reason, c.expect) << c.name;
  }
}

TEST(Pipeline, NaNPointsAmongGoodOnesAreDropped) {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  test::room_pair(6, src, tgt, gt);
  for (std::size_t i = 0; i < src.size(); i += 7) src[i].y() = std::numeric_limits<float>::infinity();
  Pipeline p(cfg(), {std::make_shared<OracleSource>(gt, 0.5)});
  const RegistrationResult r = p.align(src, tgt);
  ASSERT_TRUE(r.valid) << r.message;
  EXPECT_LT(rotation_error_deg(r.T_target_source, gt), 1.0);
}

TEST(Pipeline, TooManyPointsIsAClearFailure) {
  RegistrationConfig c = cfg();
  c.limits.max_input_points = 1000;
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  test::room_pair(7, src, tgt, gt);
  Pipeline p(c, {std::make_shared<OracleSource>(gt, 0.5)});
  const RegistrationResult r = p.align(src, tgt);
  EXPECT_EQ(r.reason, FailureReason::TooManyPoints);
  EXPECT_NE(r.message.find("max_input_points"), std::string::npos);
}

TEST(Pipeline, NeedsASource) { EXPECT_THROW(Pipeline(cfg(), {}), ConfigError); }
