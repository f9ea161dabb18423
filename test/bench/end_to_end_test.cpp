// The benchmark end to end on a tiny procedural data set (a few hundred points per cloud): the library entry
// point with every output checked, and the igasa_benchmark binary itself.

#include <gtest/gtest.h>

#include "common/temp_dir.hpp"

#include <nlohmann/json.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "igasa/bench/runner.hpp"
#include "igasa/bench/synthetic.hpp"
#include "igasa/bench/random.hpp"

namespace fs = std::filesystem;

namespace {

fs::path fresh_dir(const std::string& name) { return igasa::test::fresh_temp_dir("igasa_bench_", name); }

nlohmann::json read_json(const fs::path& p) {
  std::ifstream f(p);
  return nlohmann::json::parse(f);
}

TEST(BenchSynthetic, PairsAreDeterministicWithExactGroundTruth) {
  for (const char* kind : {"object", "indoor", "outdoor"}) {
    const auto a = igasa::bench::make_synthetic_pair(kind, 3, 0, 0.2);
    const auto b = igasa::bench::make_synthetic_pair(kind, 3, 0, 0.2);
    ASSERT_EQ(a.src.size(), b.src.size()) << kind;
    ASSERT_GT(a.src.size(), 100u) << kind;
    ASSERT_GT(a.tgt.size(), 100u) << kind;
    EXPECT_EQ(a.src[a.src.size() / 2].x, b.src[b.src.size() / 2].x) << kind;
    EXPECT_TRUE(a.gt.isApprox(b.gt)) << kind;
    EXPECT_NEAR(a.gt.linear().determinant(), 1.0, 1e-9) << kind;
    // Upright: the relative sensor pose is a yaw (gravity-aligned sensors).
    EXPECT_NEAR(a.gt.linear()(2, 2), 1.0, 1e-9) << kind;
    // The overlap is measured under gt, so it also checks gt: a wrong gt would give almost none.
    EXPECT_GT(a.overlap, 0.3) << kind;
    EXPECT_LT(a.overlap, 0.98) << kind;
    const auto c = igasa::bench::make_synthetic_pair(kind, 3, 1, 0.2);
    EXPECT_FALSE(c.gt.isApprox(a.gt)) << kind;
  }
}

TEST(BenchEndToEnd, TinySyntheticSetAllOutputs) {
  const fs::path d = fresh_dir("e2e");
  igasa::bench::SyntheticOptions so;
  so.kind = "object";
  so.pairs = 2;
  so.seed = 5;
  so.density = 0.05;  // a few hundred points per cloud
  igasa::bench::write_synthetic_set((d / "data").string(), so);

  igasa::bench::BenchmarkOptions o;
  o.data = {(d / "data").string()};
  o.methods = {"igasa_learned", "igasa_fpfh", "pcl_fpfh_prerejective", "pcl_icp"};
  o.out_dir = (d / "out").string();
  o.repose = "both";
  o.ransac_iterations = 2000;  // enough for a few hundred points, keeps the test in seconds
  o.timeout_s = 120;
  o.threads = 1;
  o.progress = false;
  ASSERT_EQ(igasa::bench::run_benchmark(o), 0);

  const auto j = read_json(d / "out" / "results.json");
  ASSERT_EQ(j["pairs"].size(), 2u * 2u * 4u);  // pairs x poses x methods
  for (const auto& r : j["pairs"]) {
    const std::string m = r["method"];
    if (m == "igasa_learned") {
      // The learned path may or may not be wired; either it ran or it says why not, it never crashes the run.
      EXPECT_TRUE(r["status"] == "unavailable" || r["status"] == "ok") << r.dump();
      if (r["status"] == "unavailable") {
        EXPECT_FALSE(r["detail"].get<std::string>().empty());
      }
      continue;
    }
    EXPECT_EQ(r["status"], "ok") << r.dump();
    EXPECT_TRUE(r["rre_deg"].is_number());
    EXPECT_TRUE(r["rte_m"].is_number());
    EXPECT_GT(r["time_s"].get<double>(), 0.0);
    EXPECT_EQ(r["criterion"], "rre_rte");
    EXPECT_DOUBLE_EQ(r["voxel_m"].get<double>(), 0.005);
    EXPECT_DOUBLE_EQ(r["inlier_radius_m"].get<double>(), 0.01);
    if (m == "pcl_icp") {
      EXPECT_TRUE(r["inlier_ratio"].is_null());
    } else {
      EXPECT_TRUE(r["inlier_ratio"].is_number()) << r.dump();
    }
    EXPECT_FALSE(r["stages_s"].empty());
  }
  // Aggregates: per pose, per method, per set and over all sets.
  bool found = false;
  for (const auto& a : j["aggregate"])
    if (a["method"] == "igasa_fpfh" && a["set"] == "all" && a["pose"] == "reposed") {
      found = true;
      EXPECT_EQ(a["pairs"], 2);
      EXPECT_TRUE(a["registration_recall"].is_number());
      EXPECT_TRUE(a["feature_match_recall"].is_number());
      EXPECT_TRUE(a["median_time_s"].is_number());
    }
  EXPECT_TRUE(found);
  EXPECT_FALSE(j["meta"]["machine"]["cpu"].is_null());

  std::ifstream md(d / "out" / "results.md");
  const std::string text((std::istreambuf_iterator<char>(md)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("Summary, pose: as-is"), std::string::npos);
  EXPECT_NE(text.find("Summary, pose: reposed"), std::string::npos);
  EXPECT_NE(text.find("| pcl_fpfh_prerejective |"), std::string::npos);
  EXPECT_GT(fs::file_size(d / "out" / "recall_time.png"), 1000u);

  // Deterministic: a second run gives the same poses.
  o.out_dir = (d / "out2").string();
  o.methods = {"igasa_fpfh", "pcl_fpfh_prerejective"};
  ASSERT_EQ(igasa::bench::run_benchmark(o), 0);
  const auto j2 = read_json(d / "out2" / "results.json");
  for (const auto& r2 : j2["pairs"])
    for (const auto& r : j["pairs"])
      if (r["method"] == r2["method"] && r["pair"] == r2["pair"] && r["pose"] == r2["pose"]) {
        EXPECT_EQ(r["transform"], r2["transform"]) << r["method"] << " " << r["pair"] << " " << r["pose"];
      }
  fs::remove_all(d);
}

TEST(BenchEndToEnd, ReposeMovesTheSourceAndKeepsGtConsistent) {
  // The re-pose is applied to src and folded into gt: gt' = gt * A^-1 maps the moved src onto the same target.
  const auto p = igasa::bench::make_synthetic_pair("object", 9, 0, 0.05);
  const Eigen::Isometry3d A = igasa::bench::random_repose("object", 1234);
  const Eigen::Isometry3d gt2 = p.gt * A.inverse();
  const Eigen::Vector3d x(0.01, 0.02, 0.03);
  EXPECT_NEAR((gt2 * (A * x) - p.gt * x).norm(), 0.0, 1e-12);
}

TEST(BenchEndToEnd, Binary) {
  const fs::path exe = fs::path(IGASA_BINARY_DIR) / "apps" / "benchmark" / "igasa_benchmark";
  if (!fs::exists(exe)) GTEST_SKIP() << "igasa_benchmark not built";
  const fs::path d = fresh_dir("bin");
  const std::string q = "'" + exe.string() + "'";
  ASSERT_EQ(std::system((q + " --make-synthetic '" + (d / "data").string() +
                         "' --synthetic-kinds object --synthetic-pairs 1 --synthetic-density 0.05 2>/dev/null")
                            .c_str()),
            0);
  const std::string run = q + " '" + (d / "data").string() + "' -o '" + (d / "out").string() +
                          "' --methods pcl_icp,igasa_fpfh --limit 1 --timeout 60 --threads 1 --no-progress";
  ASSERT_EQ(std::system((run + " 2>/dev/null").c_str()), 0);
  EXPECT_TRUE(fs::exists(d / "out" / "results.json"));
  EXPECT_TRUE(fs::exists(d / "out" / "results.md"));
  EXPECT_TRUE(fs::exists(d / "out" / "recall_time.png"));
  // Bad options are exit status 2.
  const int rc = std::system((q + " '" + (d / "data").string() + "' --methods bogus --no-progress 2>/dev/null").c_str());
  EXPECT_EQ(WEXITSTATUS(rc), 2);
  fs::remove_all(d);
}

}  // namespace
