// The bad-input battery: every case goes through igasa::Registration (the PCL class) and through igasa_register
// (the CLI), and must end in a clear error or an invalid result with its reason: no crash, no hang, and a pose
// reported valid only when it is right.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <functional>
#include <limits>
#include <random>

#include "igasa/core/errors.hpp"
#include "igasa/pcl/igasa_registration.h"
#include "util.hpp"

using namespace igasa;
using namespace igasa::rel;

namespace {

// A run past this is a hang. Sanitized builds run several times slower (the noise source took 134 s in-process
// under ASan on a slow 2-core machine with a second test beside it), so they get four times as long.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr double kHangLimitS = 480.0;
#else
constexpr double kHangLimitS = 120.0;
#endif

enum class Want { Valid, Invalid, Either };

/// A pair of clouds (in @ref units) with the transform that truly maps the source into the target.
struct Pair {
  Cloud src, tgt;
  Eigen::Isometry3d gt = Eigen::Isometry3d::Identity();
};

struct CloudCase {
  std::string name;
  std::function<Pair()> make;
  Want want;
  std::vector<FailureReason> reasons;  ///< accepted reasons when invalid (empty: any but None)
  std::string units = "m";
  double rot_tol_deg = 2.0;
  double trans_tol = 0.05;  ///< error at the source centroid, in input units
};

void PrintTo(const CloudCase& c, std::ostream* os) { *os << c.name; }

Eigen::Isometry3d translation(const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = t;
  return T;
}

Cloud shifted(const Cloud& c, const Eigen::Vector3d& o) {
  Cloud r;
  r.reserve(c.size());
  for (const auto& p : c) r.push_back((p.cast<double>() + o).cast<float>());
  return r;
}

Cloud scaled(const Cloud& c, float s) {
  Cloud r = c;
  for (auto& p : r) p *= s;
  return r;
}

Cloud every_nth(const Cloud& c, std::size_t n) {
  Cloud r;
  for (std::size_t i = 0; i < c.size(); i += n) r.push_back(c[i]);
  return r;
}

Pair with_source(Cloud src) {
  Pair p;
  p.src = std::move(src);
  p.tgt = example().tgt;
  return p;
}

Pair example_pair() {
  Pair p;
  p.src = example().src;
  p.tgt = example().tgt;
  p.gt = example().gt;
  return p;
}

/// The example pair in other units: both clouds and the ground truth's translation times s.
Pair scaled_pair(float s) {
  Pair p = example_pair();
  p.src = scaled(p.src, s);
  p.tgt = scaled(p.tgt, s);
  p.gt.translation() *= static_cast<double>(s);
  return p;
}

const float kNaN = std::numeric_limits<float>::quiet_NaN();
const float kInf = std::numeric_limits<float>::infinity();

std::vector<CloudCase> cloud_cases() {
  using R = FailureReason;
  const Eigen::Vector3d far(1e5, -1e5, 1e5);
  return {
      {"empty_source", [] { return with_source({}); }, Want::Invalid, {R::EmptyInput}},
      {"empty_target",
       [] {
         Pair p = example_pair();
         p.tgt.clear();
         return p;
       },
       Want::Invalid, {R::EmptyInput}},
      {"one_point", [] { return with_source({{1, 2, 3}}); }, Want::Invalid, {R::TooFewPoints}},
      {"two_points", [] { return with_source({{0, 0, 0}, {1, 0, 0}}); }, Want::Invalid, {R::TooFewPoints}},
      {"all_nan", [] { return with_source(Cloud(5000, Eigen::Vector3f(kNaN, kNaN, kNaN))); }, Want::Invalid,
       {R::NonFinite}},
      {"all_inf",
       [] {
         Cloud c;
         for (int i = 0; i < 5000; ++i) c.emplace_back(i % 2 ? kInf : -kInf, 0.f, static_cast<float>(i));
         return with_source(c);
       },
       Want::Invalid, {R::NonFinite}},
      {"nan_and_inf_among_good_points",
       [] {
         Pair p = example_pair();
         for (std::size_t i = 0; i < p.src.size(); i += 5) p.src[i].x() = kNaN;
         for (std::size_t i = 0; i < p.tgt.size(); i += 7) p.tgt[i].z() = -kInf;
         return p;
       },
       Want::Valid, {}},
      {"absurd_points_among_good_ones",
       [] {
         Pair p = example_pair();
         for (std::size_t i = 0; i < p.src.size(); i += 50) p.src[i] = Eigen::Vector3f(3e20f, -1e25f, 7e30f);
         return p;
       },
       Want::Valid, {}},
      {"collinear",
       [] {
         Cloud c;
         for (int i = 0; i < 4000; ++i) c.emplace_back(0.001f * i, 0.002f * i, 0.5f - 0.0005f * i);
         return with_source(c);
       },
       Want::Invalid, {R::DegenerateGeometry}},
      {"planar",
       [] {
         Cloud c;
         for (int i = 0; i < 100; ++i)
           for (int k = 0; k < 100; ++k) c.emplace_back(0.03f * i, 0.03f * k, 1.f);
         return with_source(c);
       },
       Want::Invalid, {R::DegenerateGeometry}},
      {"one_point_duplicated", [] { return with_source(Cloud(20000, Eigen::Vector3f(0.3f, -1.f, 2.f))); },
       Want::Invalid, {R::TooFewPoints}},
      {"every_point_duplicated",
       [] {
         Pair p = example_pair();
         Cloud d;
         for (const auto& q : p.src)
           for (int k = 0; k < 4; ++k) d.push_back(q);
         p.src = d;
         return p;
       },
       Want::Valid, {}},
      {"millimetres_with_metre_config",
       [] { return scaled_pair(1000.f); },
       Want::Invalid, {R::ScaleMismatch}},
      {"millimetres_with_mm_units",
       [] { return scaled_pair(1000.f); },
       Want::Valid, {}, "mm", 2.0, 50.0},
      {"object_at_room_voxel",  // a 20 cm object at the 5 cm default: every candidate fits every pose
       [] { return scaled_pair(0.04f); },
       Want::Invalid, {R::ScaleMismatch}},
      {"metres_with_mm_units", [] { return example_pair(); }, Want::Invalid, {R::TooFewPoints}, "mm"},
      {"both_far_from_origin",
       [far] {
         Pair p = example_pair();
         p.src = shifted(p.src, far);
         p.tgt = shifted(p.tgt, far);
         p.gt = translation(far) * p.gt * translation(-far);
         return p;
       },
       Want::Either, {}, "m", 2.0, 0.1},
      {"source_far_from_origin",
       [far] {
         Pair p = example_pair();
         p.src = shifted(p.src, far);
         p.gt = p.gt * translation(-far);
         return p;
       },
       Want::Either, {}, "m", 2.0, 0.1},
      {"sparse_source",
       [] {
         Pair p = example_pair();
         p.src = every_nth(p.src, 10);
         return p;
       },
       Want::Either, {}},
      {"sparse_target",
       [] {
         Pair p = example_pair();
         p.tgt = every_nth(p.tgt, 20);
         return p;
       },
       Want::Either, {}},
      {"huge_coordinates",
       [] {
         Cloud c = scaled(example().src, 1e30f);
         return with_source(c);
       },
       Want::Invalid, {}},
      {"uniform_noise_source",
       [] {
         std::mt19937 rng(7);
         std::uniform_real_distribution<float> u(-2.5f, 2.5f);
         Cloud c(20000);
         for (auto& q : c) q = Eigen::Vector3f(u(rng), u(rng), u(rng));
         return with_source(c);
       },
       Want::Invalid, {}},
      {"identical_clouds",
       [] {
         Pair p;
         p.src = example().tgt;
         p.tgt = example().tgt;
         return p;
       },
       Want::Valid, {}},
  };
}

class CloudBattery : public ::testing::TestWithParam<CloudCase> {};

std::string reason_list(const std::vector<FailureReason>& rs) {
  std::string s;
  for (auto r : rs) s += std::string(s.empty() ? "" : ", ") + to_string(r);
  return s.empty() ? "any" : s;
}

Eigen::Vector3d source_centroid(const Pair& p) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  int n = 0;
  for (const auto& q : p.src)
    if (q.allFinite() && q.cwiseAbs().maxCoeff() < 1e9f) {  // what the pipeline keeps
      c += q.cast<double>();
      ++n;
    }
  return n ? Eigen::Vector3d(c / n) : c;
}

/// The one rule of the battery: valid only with the right pose; invalid always with a reason and a message.
void check_outcome(const CloudCase& c, bool valid, FailureReason reason, const std::string& message,
                   const Eigen::Isometry3d& T, const Pair& p) {
  if (valid) {
    EXPECT_NE(c.want, Want::Invalid) << c.name << ": valid, expected invalid (" << reason_list(c.reasons) << ")";
    EXPECT_EQ(reason, FailureReason::None);
    EXPECT_LT(rotation_error_deg(T, p.gt), c.rot_tol_deg) << c.name << ": a wrong pose reported valid";
    // Where the pose puts the data, not its translation vector: 1e5 m from the origin a 0.5 degree rotation error
    // moves the translation by ~1 km while the clouds still align to centimetres.
    EXPECT_LT((T * source_centroid(p) - p.gt * source_centroid(p)).norm(), c.trans_tol)
        << c.name << ": a wrong pose reported valid";
  } else {
    EXPECT_NE(c.want, Want::Valid) << c.name << ": invalid (" << to_string(reason) << ": " << message << ")";
    EXPECT_NE(reason, FailureReason::None) << c.name;
    EXPECT_FALSE(message.empty()) << c.name;
    if (!c.reasons.empty()) {
      EXPECT_NE(std::find(c.reasons.begin(), c.reasons.end(), reason), c.reasons.end())
          << c.name << ": reason " << to_string(reason) << " (" << message << "), expected "
          << reason_list(c.reasons);
    }
  }
}

}  // namespace

TEST_P(CloudBattery, PclClass) {
  const CloudCase& c = GetParam();
  const Pair p = c.make();
  RegistrationConfig cfg;
  cfg.units = c.units;
  cfg.num_threads = 1;  // CTest runs the cases in parallel; results do not depend on it (see determinism_test)
  Registration<pcl::PointXYZ> reg(cfg);
  const auto src = to_pcl(p.src), tgt = to_pcl(p.tgt);
  reg.setInputSource(src);
  reg.setInputTarget(tgt);
  pcl::PointCloud<pcl::PointXYZ> out;
  ASSERT_NO_THROW(reg.align(out));
  const RegistrationResult& r = reg.getRegistrationResult();
  EXPECT_EQ(reg.hasConverged(), r.valid);
  check_outcome(c, r.valid, r.reason, r.message, r.T_target_source, p);
  // The output is always the source under the final transformation (the identity guess on failure).
  EXPECT_EQ(out.size(), p.src.size());
  if (!r.valid) {
    EXPECT_TRUE(reg.getFinalTransformation().isIdentity());
  }
}

TEST_P(CloudBattery, Cli) {
  const CloudCase& c = GetParam();
  const Pair p = c.make();
  const std::string s = write_pcd(c.name + "_src.pcd", p.src), t = write_pcd(c.name + "_tgt.pcd", p.tgt);
  const Proc r = run_cli({s, t, "--json", "--units", c.units, "--threads", "1"}, kHangLimitS);
  ASSERT_FALSE(r.timed_out) << c.name << ": hang";
  ASSERT_EQ(r.signal, 0) << c.name << ": crashed\n" << r.err;
  ASSERT_TRUE(r.code == 0 || r.code == 1) << c.name << ": exit " << r.code << "\n" << r.all();
  nlohmann::json j;
  ASSERT_NO_THROW(j = nlohmann::json::parse(r.out)) << r.out;
  const bool valid = j["valid"].get<bool>();
  EXPECT_EQ(valid, r.code == 0);
  Eigen::Matrix4d M;
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 4; ++k) M(i, k) = j["transform"][i][k].get<double>();
  FailureReason reason = FailureReason::ModelError;
  for (int k = 0; k <= static_cast<int>(FailureReason::ModelError); ++k)
    if (j["reason"].get<std::string>() == to_string(static_cast<FailureReason>(k)))
      reason = static_cast<FailureReason>(k);
  check_outcome(c, valid, reason, j["message"].get<std::string>(), Eigen::Isometry3d(M), p);
  std::remove(s.c_str());
  std::remove(t.c_str());
}

INSTANTIATE_TEST_SUITE_P(Reliability, CloudBattery, ::testing::ValuesIn(cloud_cases()),
                         [](const ::testing::TestParamInfo<CloudCase>& i) { return i.param.name; });

// ---------------------------------------------------------------------------------------------------------------
// The PCL class's own contract under misuse.

TEST(PclMisuse, OutputAliasingTheInputThrows) {
  Registration<pcl::PointXYZ> reg;
  auto src = to_pcl(example().src), tgt = to_pcl(example().tgt);
  reg.setInputSource(src);
  reg.setInputTarget(tgt);
  EXPECT_THROW(reg.align(*src), std::invalid_argument);
  EXPECT_THROW(reg.align(*tgt), std::invalid_argument);
  EXPECT_EQ(src->size(), example().src.size());  // the inputs are untouched
  EXPECT_TRUE(src->points[7].getVector3fMap() == example().src[7]);
}

TEST(PclMisuse, NullCloudsThrowInsteadOfCrashing) {
  Registration<pcl::PointXYZ> reg;
  EXPECT_THROW(reg.setInputSource(nullptr), std::invalid_argument);
  EXPECT_THROW(reg.setInputTarget(nullptr), std::invalid_argument);
}

TEST(PclMisuse, AnEmptyCloudAfterAGoodPairIsNotRegisteredAsTheOldPair) {
  // PCL ignores an empty cloud in its setters; the object must not go on registering the previous pair.
  Registration<pcl::PointXYZ> reg;
  auto src = to_pcl(example().src), tgt = to_pcl(example().tgt);
  pcl::PointCloud<pcl::PointXYZ>::Ptr empty(new pcl::PointCloud<pcl::PointXYZ>);
  reg.setInputSource(src);
  reg.setInputTarget(tgt);
  pcl::PointCloud<pcl::PointXYZ> out;
  reg.align(out);
  ASSERT_TRUE(reg.hasConverged()) << reg.getRegistrationResult().message;
  reg.setInputTarget(empty);
  reg.align(out);
  EXPECT_FALSE(reg.hasConverged());
  EXPECT_EQ(reg.getRegistrationResult().reason, FailureReason::EmptyInput) << reg.getRegistrationResult().message;
  EXPECT_TRUE(reg.getFinalTransformation().isIdentity());
  reg.setInputTarget(tgt);
  reg.setInputSource(empty);
  reg.align(out);
  EXPECT_FALSE(reg.hasConverged());
  EXPECT_EQ(reg.getRegistrationResult().reason, FailureReason::EmptyInput);
  EXPECT_EQ(out.size(), 0u);
}

TEST(PclMisuse, NoInputsGiveAnInvalidResultWithAReason) {
  Registration<pcl::PointXYZ> reg;
  pcl::PointCloud<pcl::PointXYZ> out;
  reg.align(out);  // PCL refuses to run without a target: nothing is computed
  EXPECT_FALSE(reg.hasConverged());
  EXPECT_FALSE(reg.getRegistrationResult().valid);
  EXPECT_NE(reg.getRegistrationResult().reason, FailureReason::None);
  EXPECT_FALSE(reg.getRegistrationResult().message.empty());
}

TEST(PclMisuse, AnInvalidSettingThrowsAndKeepsTheOldConfig) {
  Registration<pcl::PointXYZ> reg;
  EXPECT_THROW(reg.setVoxelSize(-1.0), ConfigError);
  EXPECT_THROW(reg.setVoxelSize(std::numeric_limits<double>::quiet_NaN()), ConfigError);
  EXPECT_THROW(reg.setUnits("inch"), ConfigError);
  EXPECT_THROW(reg.setNumThreads(1000000), ConfigError);
  EXPECT_DOUBLE_EQ(reg.getConfig().voxel_size, 0.05);
  EXPECT_EQ(reg.getConfig().units, "m");
  auto src = to_pcl(example().src), tgt = to_pcl(example().tgt);
  reg.setInputSource(src);
  reg.setInputTarget(tgt);
  pcl::PointCloud<pcl::PointXYZ> out;
  reg.align(out);
  EXPECT_TRUE(reg.hasConverged()) << reg.getRegistrationResult().message;
}

TEST(CliMisuse, OutputNamingAnInputIsRefused) {
  const std::string s = write_pcd("alias_src.pcd", example().src);
  const std::string before = read_file(s);
  const Proc r = run_cli({s, kExample + "tgt.pcd", "-o", s});
  EXPECT_EQ(r.code, 2) << r.all();
  EXPECT_NE(r.err.find("is the input"), std::string::npos) << r.err;
  EXPECT_EQ(read_file(s), before);  // the input file is untouched
  std::remove(s.c_str());
}

// ---------------------------------------------------------------------------------------------------------------
// Memory caps: estimated before the big allocations, a clear too_many_points past limits.*.

// Aligns the example pair through igasa::Registration with cfg; returns whether it converged and the result.
std::pair<bool, RegistrationResult> align_example(const RegistrationConfig& cfg) {
  Registration<pcl::PointXYZ> reg(cfg);
  auto src = to_pcl(example().src), tgt = to_pcl(example().tgt);
  reg.setInputSource(src);
  reg.setInputTarget(tgt);
  pcl::PointCloud<pcl::PointXYZ> out;
  reg.align(out);
  return {reg.hasConverged(), reg.getRegistrationResult()};
}

TEST(MemoryCap, PrepareEstimateAboveMaxMemoryIsAClearFailure) {
  RegistrationConfig cfg;
  cfg.limits.max_memory_mb = 1.0;  // the example source needs ~2 MiB to prepare
  const auto [converged, r] = align_example(cfg);
  EXPECT_FALSE(converged);
  EXPECT_EQ(r.reason, FailureReason::TooManyPoints);
  EXPECT_NE(r.message.find("max_memory_mb"), std::string::npos) << r.message;
}

TEST(MemoryCap, FeatureEstimateAboveMaxMemoryIsAClearFailure) {
  RegistrationConfig cfg;
  cfg.voxel_size = 0.002;  // ~30000 voxel points: ~15 MiB of features
  cfg.limits.max_memory_mb = 10.0;
  const RegistrationResult r = align_example(cfg).second;
  EXPECT_EQ(r.reason, FailureReason::TooManyPoints);
  EXPECT_NE(r.message.find("for their features"), std::string::npos) << r.message;
}

TEST(MemoryCap, ConsistencyGraphEstimateAboveMaxMemoryIsAClearFailure) {
  // 50000 candidates would make a 10 GB graph; the estimate stops it before the allocation.
  RegistrationConfig cfg;
  cfg.features = FeatureMode::Fpfh;
  cfg.fpfh.max_candidates = 50000;
  cfg.consistency.max_candidates = 50000;
  cfg.limits.max_memory_mb = 64;
  const RegistrationResult r = align_example(cfg).second;
  EXPECT_EQ(r.reason, FailureReason::TooManyPoints);
  EXPECT_NE(r.message.find("consistency graph"), std::string::npos) << r.message;
  EXPECT_LT(peak_rss_mib(), 1024.0);
}

TEST(MemoryCap, CliReportsTheCapsAsTooManyPoints) {
  const std::string mem = write_file("mem.yaml", "limits:\n  max_memory_mb: 1\n");
  const std::string pts = write_file("pts.yaml", "limits:\n  max_input_points: 1000\n");
  for (const std::string& y : {mem, pts}) {
    const Proc r = run_cli({kExample + "src.pcd", kExample + "tgt.pcd", "--json", "--config", y});
    ASSERT_EQ(r.code, 1) << r.all();
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["reason"], "too_many_points");
    EXPECT_NE(j["message"].get<std::string>().find("limits.max_"), std::string::npos) << j["message"];
  }
}
