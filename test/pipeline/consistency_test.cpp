// Compatibility-graph seeding and the geometric top-k on synthetic matches with heavy outlier rates.
#include <gtest/gtest.h>

#ifdef _OPENMP
#include <omp.h>
#endif

#include <random>

#include "common/scenes.hpp"
#include "igasa/pipeline/consistency.hpp"
#include "igasa/pipeline/refine.hpp"

using namespace igasa;

namespace {
/// Matches on scene points: a fraction @p inlier_frac are true under T (with noise), the rest random pairs.
PointMatches make_matches(int n, double inlier_frac, const Eigen::Isometry3d& T, unsigned seed) {
  const Cloud scene = test::room_scene(seed, 0.05f);
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> pick(0, static_cast<int>(scene.size()) - 1);
  std::normal_distribution<float> g(0.f, 0.01f);
  PointMatches m;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3f p = scene[pick(rng)];
    const bool inlier = i < static_cast<int>(inlier_frac * n);
    const Eigen::Vector3f noise(g(rng), g(rng), g(rng));
    const Eigen::Vector3f other = scene[pick(rng)];
    const Eigen::Vector3f q = inlier ? Eigen::Vector3f((T * p.cast<double>()).cast<float>() + noise)
                                     : Eigen::Vector3f((T * other.cast<double>()).cast<float>());
    m.push_back({p, q, 1.f});
  }
  std::shuffle(m.begin(), m.end(), rng);
  return m;
}
SeedingParams params() {
  SeedingParams p;
  p.sigma_cg = 0.15;
  p.inlier_radius = 0.10;
  p.nms_radius = 0.10;
  return p;
}
}  // namespace

TEST(Seeding, FindsThePoseWithNinetyFivePercentOutliers) {
  const Eigen::Isometry3d T = test::random_pose(21, 3.0);
  const PointMatches m = make_matches(2000, 0.05, T, 1);
  const Hypothesis h = estimate_initial_pose(m, params());
  ASSERT_TRUE(h.ok);
  EXPECT_LT(rotation_error_deg(h.T, T), 2.0);
  EXPECT_LT(translation_error(h.T, T), 0.1);
  EXPECT_GE(h.inliers, 90);
  EXPECT_LT(h.runner_up * 1.5, h.inliers);  // the true pose stands out
}

TEST(Seeding, PureOutliersGiveNoDominantHypothesis) {
  const Eigen::Isometry3d T = test::random_pose(22, 3.0);
  const PointMatches m = make_matches(1500, 0.0, T, 2);
  const Hypothesis h = estimate_initial_pose(m, params());
  // Some pose always wins; what matters is that it is neither well supported nor unique.
  EXPECT_LT(h.inliers, 0.02 * 1500);
}

TEST(Seeding, FewerThanThreeCandidatesFail) {
  PointMatches m{{{0, 0, 0}, {1, 1, 1}, 1.f}, {{1, 0, 0}, {2, 1, 1}, 1.f}};
  EXPECT_FALSE(estimate_initial_pose(m, params()).ok);
}

TEST(Seeding, NonFiniteCandidatesAreIgnored) {
  const Eigen::Isometry3d T = test::random_pose(23, 1.0);
  PointMatches m = make_matches(400, 0.3, T, 3);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int i = 0; i < 50; ++i) m[i].p.x() = nan;
  const Hypothesis h = estimate_initial_pose(m, params());
  ASSERT_TRUE(h.ok);
  EXPECT_TRUE(h.T.matrix().allFinite());
  EXPECT_EQ(h.num_used, 350);
}

TEST(TopWeighted, KeepsTheHeaviestFiniteMatchesTiesByIndexInInputOrder) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  PointMatches m;
  for (float w : {0.5f, 2.f, 1.f, 2.f, 3.f, 1.f}) m.push_back({{0, 0, 0}, {1, 1, 1}, w});
  m[4].q.y() = nan;  // the heaviest is not finite: never kept
  EXPECT_EQ(top_weighted(m, 3), (std::vector<int>{1, 2, 3}));  // 2, 2, then the first of the two 1s
  EXPECT_EQ(top_weighted(m, 100), (std::vector<int>{0, 1, 2, 3, 5}));
  EXPECT_TRUE(top_weighted(m, 0).empty());
  m[3].weight = std::numeric_limits<float>::infinity();
  EXPECT_EQ(top_weighted(m, 2), (std::vector<int>{1, 2}));
}

TEST(Seeding, IdenticalForOneAndTwoThreads) {
  const Eigen::Isometry3d T = test::random_pose(24, 2.0);
  const PointMatches m = make_matches(1200, 0.1, T, 4);
#ifdef _OPENMP
  omp_set_num_threads(1);
#endif
  const Hypothesis a = estimate_initial_pose(m, params());
#ifdef _OPENMP
  omp_set_num_threads(2);
#endif
  const Hypothesis b = estimate_initial_pose(m, params());
  const Hypothesis c = estimate_initial_pose(m, params());
  EXPECT_EQ(a.inliers, b.inliers);
  EXPECT_EQ(a.runner_up, b.runner_up);
  EXPECT_TRUE(a.T.matrix() == b.T.matrix());  // bit-identical
  EXPECT_TRUE(b.T.matrix() == c.T.matrix());
}

TEST(GeometricTopK, KeepsTheBestByScoreAndDropsLowScores) {
  PointMatches m;
  for (int i = 0; i < 10; ++i) m.push_back({{0, 0, 0}, {0.02f * i, 0, 0}, 1.f});
  const PointMatches top = geometric_topk(m, Eigen::Isometry3d::Identity(), 0.05, 4, std::exp(-4.0), true);
  ASSERT_EQ(top.size(), 4u);
  for (int i = 0; i < 4; ++i) EXPECT_FLOAT_EQ(top[i].q.x(), 0.02f * i);
  EXPECT_FLOAT_EQ(top[0].weight, 1.f);
  EXPECT_NEAR(top[1].weight, std::exp(-0.16), 1e-6);
  // residual 0.1 m = 2 sigma -> S_geo = e^-4: kept only if it reaches the threshold
  const PointMatches all = geometric_topk(m, Eigen::Isometry3d::Identity(), 0.05, 100, std::exp(-4.0) * 0.999);
  EXPECT_EQ(all.size(), 6u);
}
