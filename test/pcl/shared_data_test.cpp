// The real pairs of ../shared/data (evaluation only; skipped when the folder is absent): the classical path must
// register every pair but the 25 %-overlap 3DLoMatch one, the default path every pair the classical one does,
// `valid` must agree with success, and pairs made of clouds from different scenes must come back invalid.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <dirent.h>
#include <fstream>
#include <map>
#include <sys/stat.h>

#include "igasa/pcl/igasa_registration.h"
#include "igasa/pcl/io.h"
#include "igasa/pipeline/refine.hpp"

using namespace igasa;

namespace {
struct SharedPair {
  std::string dir, kind;
};

bool is_dir(const std::string& p) {
  struct stat st {};
  return stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

std::vector<std::string> list(const std::string& d) {
  std::vector<std::string> out;
  if (DIR* h = opendir(d.c_str())) {
    while (dirent* e = readdir(h))
      if (e->d_name[0] != '.') out.push_back(e->d_name);
    closedir(h);
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<SharedPair> shared_pairs() {
  std::vector<SharedPair> v;
  const std::string root = IGASA_SHARED_DATA_DIR;
  for (const auto& s : list(root))
    for (const auto& p : list(root + "/" + s)) {
      const std::string d = root + "/" + s + "/" + p;
      std::ifstream m(d + "/meta.json");
      if (!m) continue;
      v.push_back({d, nlohmann::json::parse(m).value("kind", "indoor")});
    }
  return v;
}

// Voxel and success thresholds per kind (../shared/design/BASELINES.md).
const std::map<std::string, double> kVoxel = {{"indoor", 0.05}, {"indoor-lidar", 0.1}, {"outdoor", 0.3}, {"object", 0.005}};
const std::map<std::string, std::pair<double, double>> kSuccess = {
    {"indoor", {15, 0.3}}, {"indoor-lidar", {15, 0.3}}, {"outdoor", {5, 2}}, {"object", {15, 0.03}}};

RegistrationResult run(const std::string& src, const std::string& tgt, double voxel,
                       FeatureMode features = RegistrationConfig{}.features) {
  RegistrationConfig cfg;
  cfg.voxel_size = voxel;
  cfg.features = features;
  Registration<pcl::PointXYZ> reg(cfg);
  reg.setInputSource(load_cloud(src));
  reg.setInputTarget(load_cloud(tgt));
  pcl::PointCloud<pcl::PointXYZ> out;
  reg.align(out);
  return reg.getRegistrationResult();
}
}  // namespace

// The classical path alone, and the default (hybrid: learned with the shipped weights for the voxel, plus FPFH):
// the default must register every pair the classical path does and predator_demo (25 % overlap), which it does
// not, and its `valid` must agree with success (predator_demo: no false valid).
TEST(SharedData, ClassicalAndDefaultPathsRegisterTheRealPairsAndValidAgrees) {
  if (!is_dir(IGASA_SHARED_DATA_DIR)) GTEST_SKIP() << "no " << IGASA_SHARED_DATA_DIR;
  ASSERT_EQ(RegistrationConfig{}.features, FeatureMode::Hybrid);
  const auto pairs = shared_pairs();
  ASSERT_FALSE(pairs.empty());
  int learned_chosen = 0;
  for (const auto& p : pairs) {
    const Eigen::Isometry3d gt = orthonormalize(load_matrix(p.dir + "/gt.txt"));
    const auto success = [&](const RegistrationResult& r) {
      return rotation_error_deg(r.T_target_source, gt) < kSuccess.at(p.kind).first &&
             translation_error(r.T_target_source, gt) < kSuccess.at(p.kind).second;
    };
    const RegistrationResult c = run(p.dir + "/src.pcd", p.dir + "/tgt.pcd", kVoxel.at(p.kind), FeatureMode::Fpfh);
    const RegistrationResult h = run(p.dir + "/src.pcd", p.dir + "/tgt.pcd", kVoxel.at(p.kind));
    const bool lomatch = p.dir.find("predator_demo") != std::string::npos;  // 25 % overlap: the learned path's job
    if (!lomatch) {
      EXPECT_TRUE(success(c)) << p.dir << ": RRE " << rotation_error_deg(c.T_target_source, gt) << " RTE "
                              << translation_error(c.T_target_source, gt);
    }
    EXPECT_EQ(c.valid, success(c)) << p.dir << ": " << to_string(c.reason) << " " << c.message;
    if (success(c)) {
      EXPECT_TRUE(success(h)) << p.dir << ": default path, pose from " << h.source;
    }
    if (lomatch) {
      // 9 of its 840 learned candidates are true: the half-turn check finds the pose, validation rightly does not
      // confirm it. Registered, and never a confident wrong answer.
      EXPECT_TRUE(success(h)) << p.dir << ": default path, pose from " << h.source << ": RRE "
                              << rotation_error_deg(h.T_target_source, gt);
      EXPECT_FALSE(h.valid && !success(h)) << p.dir << ": a wrong pose flagged valid";
    } else {
      EXPECT_EQ(h.valid, success(h)) << p.dir << ": default path, pose from " << h.source << ": "
                                     << to_string(h.reason) << " " << h.message;
    }
    // hybrid_fallback: FPFH runs (and is listed, when not chosen) only when no learned pass gave a valid pose; the
    // network's earlier passes on a cropped cloud are listed too, each named by its note
    std::size_t fpfh_listed = 0, learned_listed = 0;
    for (const auto& a : h.alternatives) (a.source == "fpfh" ? fpfh_listed : learned_listed) += 1;
    EXPECT_EQ(fpfh_listed + (h.source == "fpfh"), h.source == "learned" && h.valid ? 0u : 1u) << p.dir;
    if (learned_listed + (h.source == "learned") > 1)
      for (const auto& a : h.alternatives) {
        if (a.source == "learned") {
          EXPECT_NE(a.message.find(" pass"), std::string::npos) << p.dir << ": " << a.message;
        }
      }
    learned_chosen += h.source == "learned";
  }
  EXPECT_GT(learned_chosen, 0);
}

TEST(SharedData, CloudsFromDifferentScenesAreInvalid) {
  if (!is_dir(IGASA_SHARED_DATA_DIR)) GTEST_SKIP() << "no " << IGASA_SHARED_DATA_DIR;
  std::vector<std::string> indoor;
  for (const auto& p : shared_pairs())
    if (p.kind == "indoor") indoor.push_back(p.dir);
  ASSERT_GE(indoor.size(), 3u);
  int tried = 0;
  for (std::size_t i = 0; i < indoor.size(); ++i) {
    const std::size_t j = (i + 3) % indoor.size();
    // different sets only (same-scene frames would overlap)
    const auto set_of = [](const std::string& d) { return d.substr(0, d.find_last_of('/')); };
    if (set_of(indoor[i]) == set_of(indoor[j])) continue;
    const RegistrationResult r = run(indoor[i] + "/src.pcd", indoor[j] + "/tgt.pcd", 0.05);
    EXPECT_FALSE(r.valid) << indoor[i] << " x " << indoor[j] << ": inliers " << r.num_inliers << " ratio "
                          << r.inlier_ratio;
    ++tried;
  }
  EXPECT_GE(tried, 3);
}
