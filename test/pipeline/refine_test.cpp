// Weighted Kabsch and IGAR on synthetic correspondences: exact recovery, outliers, degenerate sets.
#include <gtest/gtest.h>

#include <random>

#include "common/scenes.hpp"
#include "igasa/pipeline/icp.hpp"
#include "igasa/pipeline/refine.hpp"
#include "igasa/pipeline/search.hpp"

using namespace igasa;

namespace {
void make_pairs(int n, const Eigen::Isometry3d& T, unsigned seed, std::vector<Eigen::Vector3d>& p,
                std::vector<Eigen::Vector3d>& q, double noise = 0.0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-2, 2);
  std::normal_distribution<double> g(0, noise > 0 ? noise : 1e-12);
  p.clear();
  q.clear();
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3d x(u(rng), u(rng), u(rng));
    p.push_back(x);
    q.push_back(T * x + (noise > 0 ? Eigen::Vector3d(g(rng), g(rng), g(rng)) : Eigen::Vector3d::Zero()));
  }
}
}  // namespace

TEST(WeightedKabsch, RecoversExactTransform) {
  const Eigen::Isometry3d T = test::random_pose(7, 2.0);
  std::vector<Eigen::Vector3d> p, q;
  make_pairs(50, T, 1, p, q);
  const KabschResult r = weighted_kabsch(p, q, std::vector<double>(p.size(), 1.0));
  ASSERT_TRUE(r.ok);
  EXPECT_LT(rotation_error_deg(r.T, T), 1e-4);  // acos resolution near 0
  EXPECT_LT(translation_error(r.T, T), 1e-9);
  EXPECT_NEAR(r.T.linear().determinant(), 1.0, 1e-12);
}

TEST(WeightedKabsch, ZeroWeightsIgnoreOutliers) {
  const Eigen::Isometry3d T = test::random_pose(8, 1.0);
  std::vector<Eigen::Vector3d> p, q;
  make_pairs(40, T, 2, p, q);
  std::vector<double> w(p.size(), 1.0);
  for (int i = 0; i < 15; ++i) {
    q[i] += Eigen::Vector3d(5, -3, 2);
    w[i] = 0.0;
  }
  const KabschResult r = weighted_kabsch(p, q, w);
  ASSERT_TRUE(r.ok);
  EXPECT_LT(rotation_error_deg(r.T, T), 1e-4);  // acos resolution near 0
}

TEST(WeightedKabsch, PlanarSetGivesRotationNotReflection) {
  // Planar correspondences: the paper's R = V U^T can be a reflection; the det fix must give a proper rotation.
  const Eigen::Isometry3d T = test::random_pose(9, 1.0);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Eigen::Vector3d> p, q;
  for (int i = 0; i < 30; ++i) {
    p.emplace_back(u(rng), u(rng), 0.0);
    q.push_back(T * p.back());
  }
  const KabschResult r = weighted_kabsch(p, q, std::vector<double>(p.size(), 1.0));
  ASSERT_TRUE(r.ok);
  EXPECT_NEAR(r.T.linear().determinant(), 1.0, 1e-9);
  EXPECT_LT(rotation_error_deg(r.T, T), 1e-4);  // acos resolution near 0
}

TEST(WeightedKabsch, CollinearSetIsRefused) {
  std::vector<Eigen::Vector3d> p, q;
  for (int i = 0; i < 20; ++i) {
    p.emplace_back(0.1 * i, 0.2 * i, -0.05 * i);
    q.emplace_back(0.1 * i + 1, 0.2 * i, -0.05 * i);
  }
  EXPECT_FALSE(weighted_kabsch(p, q, std::vector<double>(p.size(), 1.0)).ok);
}

TEST(WeightedKabsch, TooFewPointsIsRefused) {
  std::vector<Eigen::Vector3d> p{{0, 0, 0}, {1, 0, 0}}, q{{0, 0, 0}, {1, 0, 0}};
  EXPECT_FALSE(weighted_kabsch(p, q, {1.0, 1.0}).ok);
}

TEST(Igar, ConvergesFromNearbyPoseDespiteOutliers) {
  const Eigen::Isometry3d T = test::random_pose(11, 1.0);
  std::vector<Eigen::Vector3d> p, q;
  make_pairs(300, T, 4, p, q, 0.005);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-2, 2);
  for (int i = 0; i < 150; ++i) q[i] = Eigen::Vector3d(u(rng), u(rng), u(rng));  // 50 % gross outliers
  Eigen::Isometry3d T0 = T;
  T0.translation() += Eigen::Vector3d(0.02, -0.01, 0.015);
  T0.linear() = T0.linear() * Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitX()).toRotationMatrix();
  IgarParams prm;
  prm.sigma = 0.05;
  prm.tau = 0.10;
  prm.iterations = 20;
  const IgarResult r = igar(p, q, std::vector<double>(p.size(), 1.0), T0, prm);
  EXPECT_TRUE(r.converged);
  EXPECT_LT(rotation_error_deg(r.T, T), 0.1);
  EXPECT_LT(translation_error(r.T, T), 0.003);
  EXPECT_GE(r.support, 140);
  EXPECT_LE(r.support, 175);  // the outliers must be cut by tau, not averaged in
}

TEST(Igar, PaperDefaultFiveIterationsImproveTheInitialPose) {
  const Eigen::Isometry3d T = test::random_pose(12, 1.0);
  std::vector<Eigen::Vector3d> p, q;
  make_pairs(200, T, 6, p, q, 0.003);
  Eigen::Isometry3d T0 = T;
  T0.translation() += Eigen::Vector3d(0.03, 0.0, 0.0);
  IgarParams prm;  // N = 5, sigma 0.05, tau 0.10
  const IgarResult r = igar(p, q, {}, T0, prm);
  EXPECT_EQ(r.iterations >= 1, true);
  EXPECT_LT(translation_error(r.T, T), 0.1 * translation_error(T0, T));
}

TEST(Igar, NoSupportKeepsTheInitialPose) {
  const Eigen::Isometry3d T = test::random_pose(13, 1.0);
  std::vector<Eigen::Vector3d> p, q;
  make_pairs(50, T, 7, p, q);
  const Eigen::Isometry3d far = test::random_pose(99, 10.0);
  IgarParams prm;
  const IgarResult r = igar(p, q, {}, far, prm);
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.iterations, 0);
  EXPECT_TRUE(r.T.isApprox(far));
}

TEST(Orthonormalize, ProjectsANoisyMatrixToARotation) {
  Eigen::Matrix4d M = test::random_pose(14, 1.0).matrix();
  M.block<3, 3>(0, 0) *= 1.001;
  M(0, 1) += 1e-3;
  const Eigen::Isometry3d T = orthonormalize(M);
  EXPECT_LT((T.linear() * T.linear().transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_NEAR(T.linear().determinant(), 1.0, 1e-12);
  EXPECT_TRUE(T.translation().isApprox(M.block<3, 1>(0, 3)));
}

TEST(PrecisePoints, CountsPointsOnTheSurfaceNotNearIt) {
  // A 1 m x 1 m grid at 5 cm (441 points), normals +z. Identity: every point lies on the surface. Lifted 2 cm
  // off it: none within a 1 cm plane residual, although all are within the 5 cm distance cap. Slid 1 cm within the
  // plane: still all on it (the count measures closeness to the surface, as ICP sees it).
  Cloud grid;
  for (int i = 0; i <= 20; ++i)
    for (int j = 0; j <= 20; ++j) grid.emplace_back(0.05f * i, 0.05f * j, 0.f);
  const std::vector<Eigen::Vector3f> normals(grid.size(), Eigen::Vector3f::UnitZ());
  const KdTree tree(grid);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  EXPECT_EQ(precise_points(grid, grid, normals, tree, T, 0.05, 0.01), 441);
  T.translation() = Eigen::Vector3d(0, 0, 0.02);
  EXPECT_EQ(precise_points(grid, grid, normals, tree, T, 0.05, 0.01), 0);
  T.translation() = Eigen::Vector3d(0.01, 0, 0);
  EXPECT_EQ(precise_points(grid, grid, normals, tree, T, 0.05, 0.01), 441);
  T.translation() = Eigen::Vector3d(0, 0, 0.2);  // beyond the distance cap
  EXPECT_EQ(precise_points(grid, grid, normals, tree, T, 0.05, 0.01), 0);
}
