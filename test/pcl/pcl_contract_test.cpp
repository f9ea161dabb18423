// The pcl::Registration contract (STYLE.md L3), typed over the precompiled point types.
#include <gtest/gtest.h>

#include <pcl/common/transforms.h>
#include <pcl/kdtree/kdtree_flann.h>

#include "common/scenes.hpp"
#include "igasa/pcl/igasa_registration.h"
#include "igasa/pcl/io.h"
#include "igasa/pipeline/refine.hpp"

using namespace igasa;

namespace {
template <typename P>
typename pcl::PointCloud<P>::Ptr to_pcl(const Cloud& c) {
  typename pcl::PointCloud<P>::Ptr o(new pcl::PointCloud<P>);
  o->resize(c.size());
  for (std::size_t i = 0; i < c.size(); ++i) {
    (*o)[i].x = c[i].x();
    (*o)[i].y = c[i].y();
    (*o)[i].z = c[i].z();
  }
  return o;
}

Eigen::Isometry3d iso(const Eigen::Matrix4f& M) { return Eigen::Isometry3d(M.cast<double>()); }

/// The bundled example (a synthetic furnished room fragment pair, re-posed, with exact ground truth).
struct PairFixture {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
  PairFixture() {
    const std::string ex = std::string(IGASA_SOURCE_DIR) + "/data/example/";
    src = to_cloud(*load_cloud(ex + "src.pcd"));
    tgt = to_cloud(*load_cloud(ex + "tgt.pcd"));
    gt = orthonormalize(load_matrix(ex + "gt.txt"));
  }
};
const PairFixture& pair() {
  static PairFixture f;
  return f;
}
}  // namespace

template <typename P>
class PclContract : public ::testing::Test {
 protected:
  typename pcl::PointCloud<P>::Ptr src = to_pcl<P>(pair().src), tgt = to_pcl<P>(pair().tgt);
};
using PointTypes = ::testing::Types<pcl::PointXYZ, pcl::PointXYZI, pcl::PointXYZRGB, pcl::PointNormal>;
TYPED_TEST_SUITE(PclContract, PointTypes);

TYPED_TEST(PclContract, RegistersFromAnArbitraryPose) {
  Registration<TypeParam> reg;
  EXPECT_EQ(reg.getClassName(), "igasa::Registration");
  reg.setInputSource(this->src);
  reg.setInputTarget(this->tgt);
  pcl::PointCloud<TypeParam> out;
  reg.align(out);
  ASSERT_TRUE(reg.hasConverged()) << reg.getRegistrationResult().message;
  const Eigen::Isometry3d T = iso(reg.getFinalTransformation());
  EXPECT_LT(rotation_error_deg(T, pair().gt), 2.0);
  EXPECT_LT(translation_error(T, pair().gt), 0.05);
  // getFinalTransformation agrees with the full result; output is the transformed source.
  EXPECT_TRUE(reg.getFinalTransformation().template cast<double>().isApprox(
      reg.getRegistrationResult().T_target_source.matrix(), 1e-5));
  ASSERT_EQ(out.size(), this->src->size());
  const Eigen::Vector3f moved = (T * this->src->points[10].getVector3fMap().template cast<double>()).template cast<float>();
  EXPECT_LT((out[10].getVector3fMap() - moved).norm(), 1e-4f);
  // Fitness is PCL's mean squared distance (m^2; PCL compares max_range with the squared distance): finite, and
  // close to the fitness of the source placed by the ground truth.
  const double fit = reg.getFitnessScore(0.05 * 0.05);
  EXPECT_TRUE(std::isfinite(fit));
  {
    pcl::KdTreeFLANN<TypeParam> tree;
    tree.setInputCloud(this->tgt);
    double sum = 0;
    int n = 0;
    for (const auto& p : this->src->points) {
      TypeParam q = p;
      q.getVector3fMap() = (pair().gt * p.getVector3fMap().template cast<double>()).template cast<float>();
      pcl::Indices i(1);
      std::vector<float> d(1);
      if (tree.nearestKSearch(q, 1, i, d) == 1 && d[0] <= 0.05 * 0.05) {
        sum += d[0];
        ++n;
      }
    }
    ASSERT_GT(n, 0);
    const double fit_gt = sum / n;
    EXPECT_GT(fit, 0.5 * fit_gt);
    EXPECT_LT(fit, 1.5 * fit_gt);
  }
  EXPECT_GT(reg.getRegistrationResult().iterations, 0u);
  // total_s is the whole align(): at least the time of every stage of this call together (first call: nothing cached)
  {
    const Timings& tm = reg.getRegistrationResult().timings;
    double stages = 0;
    for (const auto& st : tm.stages)  // model_* stages are the breakdown of "model"
      if (st.first.rfind("model_", 0) != 0) stages += st.second;
    EXPECT_GT(tm.get("prepare"), 0.0);
    EXPECT_GE(tm.total_s, stages * 0.999);
  }
  const pcl::Correspondences inl = reg.getInlierCorrespondences();
  ASSERT_GE(inl.size(), 10u);
  for (const auto& c : inl) {
    ASSERT_LT(static_cast<std::size_t>(c.index_query), this->src->size());
    ASSERT_LT(static_cast<std::size_t>(c.index_match), this->tgt->size());
    const Eigen::Vector3d a = T * this->src->points[c.index_query].getVector3fMap().template cast<double>();
    const Eigen::Vector3d b = this->tgt->points[c.index_match].getVector3fMap().template cast<double>();
    EXPECT_LT((a - b).norm(), 0.2);
  }
}

TYPED_TEST(PclContract, OutputAliasingInputThrows) {
  Registration<TypeParam> reg;
  reg.setInputSource(this->src);
  reg.setInputTarget(this->tgt);
  EXPECT_THROW(reg.align(*this->src), std::invalid_argument);
  typename pcl::PointCloud<TypeParam>::Ptr t2(new pcl::PointCloud<TypeParam>(*this->tgt));
  reg.setInputTarget(t2);
  EXPECT_THROW(reg.align(*t2), std::invalid_argument);
}

TYPED_TEST(PclContract, IndicesAreHonoured) {
  Registration<TypeParam> reg;
  reg.setInputSource(this->src);
  reg.setInputTarget(this->tgt);
  pcl::IndicesPtr idx(new pcl::Indices);
  for (std::size_t i = 0; i < this->src->size(); i += 2) idx->push_back(static_cast<int>(i));
  reg.setIndices(idx);
  pcl::PointCloud<TypeParam> out;
  reg.align(out);
  ASSERT_TRUE(reg.hasConverged()) << reg.getRegistrationResult().message;
  EXPECT_EQ(out.size(), idx->size());
  EXPECT_LT(rotation_error_deg(iso(reg.getFinalTransformation()), pair().gt), 2.0);
  for (const auto& c : reg.getInlierCorrespondences()) EXPECT_EQ(c.index_query % 2, 0);
}

TYPED_TEST(PclContract, NonOverlappingPairIsNotConvergedAndOutputIsNotStale) {
  Registration<TypeParam> reg;
  // Source from a street, target from a room: nothing in common.
  auto street = to_pcl<TypeParam>(test::street_scene(3, 0.1f));
  reg.setInputSource(street);
  reg.setInputTarget(this->tgt);
  pcl::PointCloud<TypeParam> out;
  reg.align(out);
  EXPECT_FALSE(reg.hasConverged());
  EXPECT_FALSE(reg.getRegistrationResult().valid);
  EXPECT_NE(reg.getRegistrationResult().reason, FailureReason::None);
  // Failure: final transformation is the guess (identity) and output is the source under it.
  EXPECT_TRUE(reg.getFinalTransformation().isIdentity());
  ASSERT_EQ(out.size(), street->size());
  EXPECT_LT((out[5].getVector3fMap() - street->points[5].getVector3fMap()).norm(), 1e-6f);
}

TYPED_TEST(PclContract, GuessIsOrthonormalizedAndComposed) {
  Registration<TypeParam> reg;
  reg.setInputSource(this->src);
  reg.setInputTarget(this->tgt);
  for (int k = 0; k < 3; ++k) {
    // identity, a good guess (the truth, slightly non-orthonormal) and a wrong one: a global method handles all.
    Eigen::Matrix4f guess = Eigen::Matrix4f::Identity();
    if (k == 1) {
      guess = pair().gt.matrix().cast<float>();
      guess.block<3, 3>(0, 0) *= 1.0005f;
    }
    if (k == 2) guess = test::random_pose(5, 2.0).matrix().cast<float>();
    pcl::PointCloud<TypeParam> out;
    reg.align(out, guess);
    ASSERT_TRUE(reg.hasConverged()) << k << ": " << reg.getRegistrationResult().message;
    const Eigen::Matrix4f M = reg.getFinalTransformation();
    EXPECT_LT((M.block<3, 3>(0, 0) * M.block<3, 3>(0, 0).transpose() - Eigen::Matrix3f::Identity()).norm(), 1e-4f);
    EXPECT_LT(rotation_error_deg(iso(M), pair().gt), 2.0) << k;
    EXPECT_LT(translation_error(iso(M), pair().gt), 0.05) << k;
  }
}

TYPED_TEST(PclContract, SwappingSourceAndTargetGivesTheInverse) {
  Registration<TypeParam> a, b;
  a.setInputSource(this->src);
  a.setInputTarget(this->tgt);
  b.setInputSource(this->tgt);
  b.setInputTarget(this->src);
  pcl::PointCloud<TypeParam> o1, o2;
  a.align(o1);
  b.align(o2);
  ASSERT_TRUE(a.hasConverged() && b.hasConverged());
  const Eigen::Isometry3d Ta = iso(a.getFinalTransformation()), Tb = iso(b.getFinalTransformation());
  EXPECT_LT(rotation_error_deg(Ta, Tb.inverse()), 1.0);
  EXPECT_LT(translation_error(Ta, Tb.inverse()), 0.03);
}

TYPED_TEST(PclContract, SameTargetPointerReusesItsDescription) {
  Registration<TypeParam> reg;
  reg.setInputSource(this->src);
  reg.setInputTarget(this->tgt);
  EXPECT_FALSE(reg.hasCachedTarget());
  pcl::PointCloud<TypeParam> out;
  reg.align(out);
  EXPECT_TRUE(reg.hasCachedTarget());
  const Eigen::Matrix4f first = reg.getFinalTransformation();
  reg.setInputTarget(this->tgt);  // same pointer: cache kept
  EXPECT_TRUE(reg.hasCachedTarget());
  reg.align(out);
  EXPECT_TRUE(reg.getFinalTransformation() == first);  // and the same answer
  typename pcl::PointCloud<TypeParam>::Ptr copy(new pcl::PointCloud<TypeParam>(*this->tgt));
  reg.setInputTarget(copy);  // new pointer: described again
  EXPECT_FALSE(reg.hasCachedTarget());
}

TYPED_TEST(PclContract, MaxIterationsMapsToIgar) {
  Registration<TypeParam> reg;
  EXPECT_EQ(reg.getMaximumIterations(), 5);  // IGAR's N, not ICP's 10
  reg.setMaximumIterations(2);
  reg.setInputSource(this->src);
  reg.setInputTarget(this->tgt);
  pcl::PointCloud<TypeParam> out;
  reg.align(out);
  EXPECT_TRUE(reg.hasConverged());
  EXPECT_LE(reg.getRegistrationResult().iterations, 2u + static_cast<unsigned>(reg.getConfig().icp.iterations));
}

TEST(PclRegistration, DefaultTemplateArgumentsCompileAsWritten) {
  igasa::Registration reg;  // the documented one-liner: PointXYZ, float
  pcl::PointCloud<pcl::PointXYZ>::Ptr s = to_pcl<pcl::PointXYZ>(pair().src), t = to_pcl<pcl::PointXYZ>(pair().tgt);
  reg.setInputSource(s);
  reg.setInputTarget(t);
  pcl::PointCloud<pcl::PointXYZ> out;
  reg.align(out);
  EXPECT_TRUE(reg.hasConverged());
}

TEST(PclRegistration, EmptyOrTinyCloudsFailCleanly) {
  igasa::Registration<pcl::PointXYZ> reg;
  pcl::PointCloud<pcl::PointXYZ>::Ptr t = to_pcl<pcl::PointXYZ>(pair().tgt);
  pcl::PointCloud<pcl::PointXYZ>::Ptr tiny(new pcl::PointCloud<pcl::PointXYZ>);
  tiny->push_back({0, 0, 0});
  tiny->push_back({1, 0, 0});
  reg.setInputSource(tiny);
  reg.setInputTarget(t);
  pcl::PointCloud<pcl::PointXYZ> out;
  reg.align(out);
  EXPECT_FALSE(reg.hasConverged());
  EXPECT_EQ(reg.getRegistrationResult().reason, FailureReason::TooFewPoints);
  EXPECT_EQ(out.size(), 2u);
}
