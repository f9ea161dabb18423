// Voxel grid, neighbour lists and the kd-tree against brute force.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <random>
#include <stdexcept>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "common/scenes.hpp"
#include "igasa/pipeline/preprocess.hpp"
#include "igasa/pipeline/search.hpp"

using namespace igasa;

TEST(VoxelGrid, CentroidsInKeyOrder) {
  Cloud c{{0.01f, 0.01f, 0.01f}, {0.03f, 0.01f, 0.01f}, {-0.01f, 0.f, 0.f}, {0.12f, 0.f, 0.f}, {0.01f, 0.2f, 0.f}};
  std::vector<int> rep;
  const Cloud v = voxel_downsample(c, 0.1, &rep);
  ASSERT_EQ(v.size(), 4u);
  // keys: (-1,0,0) (0,0,0) (0,2,0) (1,0,0) in lexicographic order
  EXPECT_FLOAT_EQ(v[0].x(), -0.01f);
  EXPECT_NEAR(v[1].x(), 0.02f, 1e-7);
  EXPECT_NEAR(v[2].y(), 0.2f, 1e-7);
  EXPECT_FLOAT_EQ(v[3].x(), 0.12f);
  EXPECT_EQ(rep, (std::vector<int>{2, 0, 4, 3}));
}

TEST(VoxelGrid, SkipsNonFiniteAndIsOrderIndependent) {
  Cloud c = test::room_scene(3, 0.05f);
  Cloud d = c;
  std::mt19937 rng(1);
  std::shuffle(d.begin(), d.end(), rng);
  d.push_back({std::numeric_limits<float>::quiet_NaN(), 0, 0});
  d.push_back({0, std::numeric_limits<float>::infinity(), 0});
  const Cloud a = voxel_downsample(c, 0.1), b = voxel_downsample(d, 0.1);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_LT((a[i] - b[i]).norm(), 1e-5f);
}

TEST(VoxelGrid, HugeCoordinatesDoNotOverflow) {
  Cloud c{{1e30f, 0, 0}, {-1e30f, 0, 0}, {0, 0, 0}};
  EXPECT_EQ(voxel_downsample(c, 0.05).size(), 3u);
}

// The learned path's superpoint cap: a cloud on a 20 x 20 grid of 1 m cells keeps the central block of cells.
TEST(CropToCells, KeepsTheCentralRegionUpToTheCapInOriginalOrder) {
  Cloud c;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.f, 20.f);
  for (int i = 0; i < 4000; ++i) c.push_back({u(rng), u(rng), 0.f});
  ASSERT_GT(voxel_downsample(c, 1.0).size(), 390u);
  EXPECT_EQ(crop_to_cells(c, 1.0, 0).size(), c.size());    // 0 = never crop
  EXPECT_EQ(crop_to_cells(c, 1.0, 400).size(), c.size());  // under the cap: unchanged
  std::size_t cells = 0;
  EXPECT_EQ(crop_to_cells(c, 1.0, 0, &cells).size(), c.size());
  EXPECT_EQ(cells, voxel_downsample(c, 1.0).size());  // counted before any crop, with or without a cap
  cells = 0;
  crop_to_cells(c, 1.0, 100, &cells);
  EXPECT_EQ(cells, voxel_downsample(c, 1.0).size());
  const Cloud k = crop_to_cells(c, 1.0, 100);
  ASSERT_FALSE(k.empty());
  EXPECT_LE(voxel_downsample(k, 1.0).size(), 100u);
  EXPECT_GE(voxel_downsample(k, 1.0).size(), 90u);  // as many points as the cap allows, not far fewer
  // in original order, and the nearest to the median (about (10, 10)) are all in
  std::size_t j = 0;
  float far_kept = 0.f;
  for (const auto& p : k) {
    while (j < c.size() && c[j] != p) ++j;
    ASSERT_LT(j, c.size()) << "a kept point is not in order";
    far_kept = std::max(far_kept, (p - Eigen::Vector3f(10.f, 10.f, 0.f)).norm());
  }
  EXPECT_LT(far_kept, 7.5f);  // 100 cells of 1 m around the centre: a disc of radius ~5.6 m
  for (const auto& p : c) {
    if ((p - Eigen::Vector3f(10.f, 10.f, 0.f)).norm() < 4.f) {
      EXPECT_NE(std::find(k.begin(), k.end(), p), k.end());
    }
  }
  EXPECT_EQ(crop_to_cells(c, 1.0, 100), k);  // deterministic
}

TEST(KdTree, KnnAndRadiusMatchBruteForce) {
  const Cloud pts = test::room_scene(4, 0.1f);
  const KdTree tree(pts);
  std::mt19937 rng(2);
  std::uniform_int_distribution<int> pick(0, static_cast<int>(pts.size()) - 1);
  for (int t = 0; t < 20; ++t) {
    const Eigen::Vector3f q = pts[pick(rng)] + Eigen::Vector3f(0.01f, -0.02f, 0.005f);
    std::vector<std::pair<float, int>> bf;
    for (int i = 0; i < static_cast<int>(pts.size()); ++i) bf.emplace_back((pts[i] - q).squaredNorm(), i);
    std::sort(bf.begin(), bf.end());
    std::vector<int> idx;
    std::vector<float> d;
    ASSERT_EQ(tree.knn(q, 8, idx, d), 8);
    for (int k = 0; k < 8; ++k) EXPECT_EQ(idx[k], bf[k].second);
    const int m = tree.radius(q, 0.25f, 0, idx, d);
    int expect = 0;
    while (expect < static_cast<int>(bf.size()) && bf[expect].first < 0.0625f) ++expect;
    EXPECT_EQ(m, expect);
    for (int k = 0; k + 1 < m; ++k) EXPECT_LE(d[k], d[k + 1]);
  }
}

// nearest() and nearest_within() against brute force: near and far queries (a far one leaves the radius empty),
// exact ties resolved by the smaller index, the strict radius bound, and a k above FLANN's heap threshold (250).
TEST(KdTree, NearestAndNearestWithinMatchBruteForce) {
  Cloud pts = test::room_scene(6, 0.1f);
  pts.push_back(pts[10]);  // an exact duplicate: index 10 must win the tie
  const KdTree tree(pts);
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> pick(0, static_cast<int>(pts.size()) - 1);
  std::uniform_real_distribution<float> u(-8.f, 14.f);
  for (int t = 0; t < 200; ++t) {
    const Eigen::Vector3f q = t % 2 ? Eigen::Vector3f(u(rng), u(rng), u(rng))
                                    : Eigen::Vector3f(pts[pick(rng)] + Eigen::Vector3f(0.01f, -0.02f, 0.005f));
    int bi = -1;
    float bd = 0.f;
    for (int i = 0; i < static_cast<int>(pts.size()); ++i) {
      const float d = (pts[i] - q).squaredNorm();
      if (bi < 0 || d < bd) bi = i, bd = d;
    }
    float d = -1.f;
    ASSERT_EQ(tree.nearest(q, &d), bi);
    EXPECT_FLOAT_EQ(d, bd);
    for (const float r2 : {0.01f, 0.09f, 4.f}) {
      float dw = -1.f;
      const int j = tree.nearest_within(q, r2, &dw);
      EXPECT_EQ(j, bd < r2 ? bi : -1) << "query " << t << " r2 " << r2;
      if (j >= 0) {
        EXPECT_EQ(dw, d);  // the same search's distance
      }
    }
    EXPECT_EQ(tree.nearest_within(q, d), -1);  // strict: the nearest point exactly at the radius is outside
  }
  EXPECT_EQ(tree.nearest(pts[10]), 10);
  EXPECT_EQ(tree.nearest_within(pts[10], 1e-4f), 10);
  std::vector<int> idx;
  std::vector<float> d;
  ASSERT_EQ(tree.knn(pts[0], 300, idx, d), 300);
  for (int k = 0; k + 1 < 300; ++k) EXPECT_LE(d[k], d[k + 1]);
  EXPECT_EQ(KdTree(Cloud{}).nearest_within(pts[0], 1.f), -1);
}

TEST(RadiusNeighbors, NearestHWithShadowPadding) {
  Cloud s{{0, 0, 0}, {0.1f, 0, 0}, {0.2f, 0, 0}, {0.3f, 0, 0}, {2, 2, 2}};
  Cloud q{{0.05f, 0, 0}, {5, 5, 5}};
  const NeighborList nl = radius_neighbors(q, s, 0.3, 3);
  EXPECT_EQ(nl.shadow, 5);
  // distances from 0.05: 0.05 (0), 0.05 (1), 0.15 (2), 0.25 (3): nearest three, tie broken by index
  EXPECT_EQ(nl.at(0, 0), 0);
  EXPECT_EQ(nl.at(0, 1), 1);
  EXPECT_EQ(nl.at(0, 2), 2);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(nl.at(1, j), 5);
}

TEST(Pyramid, LevelsShrinkAndIndicesAreInRange) {
  const Cloud l0 = voxel_downsample(test::room_scene(5, 0.03f), 0.05);
  const Pyramid p = build_pyramid(l0, 0.05, 4, 0.125, {24, 24, 24, 24});
  ASSERT_EQ(p.points.size(), 4u);
  for (int l = 1; l < 4; ++l) EXPECT_LT(p.points[l].size(), p.points[l - 1].size());
  for (int l = 0; l < 3; ++l) {
    ASSERT_EQ(p.up[l].size(), p.points[l].size());
    for (int i : p.up[l]) ASSERT_TRUE(i >= 0 && i < static_cast<int>(p.points[l + 1].size()));
    for (int i : p.sub[l].idx) ASSERT_TRUE(i >= 0 && i <= static_cast<int>(p.points[l].size()));
  }
}

TEST(Flatness, DetectsLinesAndPlanes) {
  Cloud line, plane;
  for (int i = 0; i < 100; ++i) line.emplace_back(0.01f * i, 0.02f * i, 0.f);
  for (int i = 0; i < 100; ++i) plane.emplace_back(0.1f * (i % 10), 0.1f * (i / 10), 0.f);
  EXPECT_LT(pca_flatness(line)[1], 1e-6);
  EXPECT_LT(pca_flatness(plane)[0], 1e-9);
  EXPECT_GT(pca_flatness(plane)[1], 0.5);
}

TEST(Flatness, CentroidAndScatterOfFourPoints) {
  // (+-1, 0, 0) and (0, +-2, 0) about (1, 1, 1): scatter diag(2, 8, 0), no cross terms.
  const Cloud c{{2.f, 1.f, 1.f}, {0.f, 1.f, 1.f}, {1.f, 3.f, 1.f}, {1.f, -1.f, 1.f}};
  const auto [mean, scatter] = centroid_and_scatter(c);
  EXPECT_LT((mean - Eigen::Vector3d(1, 1, 1)).norm(), 1e-12);
  EXPECT_LT((scatter - Eigen::Vector3d(2, 8, 0).asDiagonal().toDenseMatrix()).norm(), 1e-12);
  const auto empty = centroid_and_scatter(Cloud());
  EXPECT_EQ(empty.first.norm() + empty.second.norm(), 0.0);
}

namespace {
Eigen::Matrix3d frame(const std::vector<float>& f, std::size_t i) {  // columns e1 e2 e3
  Eigen::Matrix3d R;
  for (int b = 0; b < 3; ++b)
    for (int a = 0; a < 3; ++a) R(a, b) = f[9 * i + 3 * b + a];
  return R;
}
}  // namespace

TEST(LocalFrames, OrthonormalRightHandedAndThreadIndependent) {
  const Cloud l0 = voxel_downsample(test::room_scene(5, 0.03f), 0.05);
  Pyramid p = build_pyramid(l0, 0.05, 4, 0.125, {24, 24, 24, 24}, true);
  ASSERT_TRUE(p.has_frames());
  ASSERT_EQ(p.conv_frames.size(), 4u);
  ASSERT_EQ(p.sub_frames.size(), 3u);
  for (std::size_t l = 0; l < 4; ++l) {
    ASSERT_EQ(p.conv_frames[l].size(), p.points[l].size() * 9);
    for (std::size_t i = 0; i < p.points[l].size(); ++i) {
      const Eigen::Matrix3d R = frame(p.conv_frames[l], i);
      ASSERT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-6) << l << " " << i;
      ASSERT_NEAR(R.determinant(), 1.0, 1e-6);
    }
  }
  const Eigen::Vector3d c = cloud_centroid(p.points[0]);
  std::vector<float> one, two;
#ifdef _OPENMP
  const int old = omp_get_max_threads();
  omp_set_num_threads(1);
  one = local_frames(p.points[1], p.points[0], p.sub[0], 0.125, c);
  omp_set_num_threads(2);
  two = local_frames(p.points[1], p.points[0], p.sub[0], 0.125, c);
  omp_set_num_threads(old);
#else
  one = two = local_frames(p.points[1], p.points[0], p.sub[0], 0.125, c);
#endif
  EXPECT_EQ(one, two);
  EXPECT_EQ(one, p.sub_frames[0]);
  NeighborList bad = p.sub[0];
  bad.idx[0] = bad.shadow + 1;
  EXPECT_THROW(local_frames(p.points[1], p.points[0], bad, 0.125, c), std::invalid_argument);
  EXPECT_THROW(local_frames(p.points[0], p.points[0], p.sub[0], 0.125, c), std::invalid_argument);
}

TEST(LocalFrames, KnownNeighbourhoodsAndFallbacks) {
  // A flat patch z = 0, longer along x, centre above it: e1 = +-x towards the mean offset, e3 = +z (to the centre).
  Cloud s;
  for (int i = -4; i <= 4; ++i)
    for (int j = -1; j <= 1; ++j) s.emplace_back(0.02f * i + (i > 2 ? 0.005f : 0.f), 0.02f * j, 0.f);
  NeighborList nb;
  nb.rows = 1;
  nb.width = static_cast<int>(s.size()) + 2;
  nb.shadow = static_cast<int>(s.size());
  for (int j = 0; j < nb.width; ++j) nb.idx.push_back(std::min(j, nb.shadow));
  const Cloud q{{0.f, 0.f, 0.f}};
  std::vector<float> f = local_frames(q, s, nb, 0.2, Eigen::Vector3d(0.3, 0.1, 2.0));
  Eigen::Matrix3d R = frame(f, 0);
  EXPECT_NEAR(R(0, 0), 1.0, 1e-6);  // the weighted mean offset is along +x (points at x > 0.04 pushed out)
  EXPECT_NEAR(R(2, 2), 1.0, 1e-6);
  EXPECT_NEAR(R(1, 1), 1.0, 1e-6);  // e2 = e3 x e1 = z x x = y
  f = local_frames(q, s, nb, 0.2, Eigen::Vector3d(0.3, 0.1, -2.0));
  R = frame(f, 0);
  EXPECT_NEAR(R(2, 2), -1.0, 1e-6);  // the centre below: e3 = -z, e2 = -z x x = -y
  EXPECT_NEAR(R(1, 1), -1.0, 1e-6);
  // One neighbour (collinear): e1 along its offset, e3 = the centre direction made orthogonal to e1.
  const Cloud s1{{0.f, 0.f, 0.f}, {0.f, 0.05f, 0.f}};
  NeighborList n1;
  n1.rows = 1;
  n1.width = 3;
  n1.shadow = 2;
  n1.idx = {0, 1, 2};
  R = frame(local_frames(q, s1, n1, 0.1, Eigen::Vector3d(1.0, 1.0, 0.0)), 0);
  EXPECT_NEAR(R(1, 0), 1.0, 1e-6);
  EXPECT_NEAR(R(0, 2), 1.0, 1e-6);
  EXPECT_NEAR(R(2, 1), 1.0, 1e-6);  // e2 = e3 x e1 = x x y = z
  // Only the query itself (an isolated point): identity.
  n1.idx = {0, 2, 2};
  R = frame(local_frames(q, s1, n1, 0.1, Eigen::Vector3d(1.0, 1.0, 0.0)), 0);
  EXPECT_EQ(R, Eigen::Matrix3d::Identity());
}

TEST(LocalFrames, RotationEquivariant) {
  // Rotating and translating the cloud (same neighbour lists) maps every frame R to Q R, up to the float rounding
  // of the moved coordinates (amplified where two eigenvalues nearly tie).
  const Cloud l0 = voxel_downsample(test::room_scene(6, 0.03f), 0.05);
  const Pyramid p = build_pyramid(l0, 0.05, 4, 0.125, {24, 24, 24, 24}, true);
  const Eigen::Matrix3d Q = Eigen::AngleAxisd(2.1, Eigen::Vector3d(0.3, -1.0, 0.4).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(1.5, -0.7, 3.0);
  Pyramid r = p;
  for (auto& level : r.points)
    for (auto& x : level) x = (Q * x.cast<double>() + t).cast<float>();
  add_local_frames(r, 0.125);
  for (std::size_t l = 0; l < 4; ++l) {
    const std::size_t n = p.points[l].size();
    std::size_t good = 0;
    double worst = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      const double e = (Q * frame(p.conv_frames[l], i) - frame(r.conv_frames[l], i)).cwiseAbs().maxCoeff();
      good += e < 1e-3;
      worst = std::max(worst, e);
    }
    std::printf("  conv_%zu: %zu / %zu frames equivariant to 1e-3 (worst %.3g)\n", l, good, n, worst);
    EXPECT_GE(static_cast<double>(good), 0.97 * static_cast<double>(n)) << "level " << l;
  }
}
