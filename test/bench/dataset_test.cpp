// Pair discovery in the three layouts, and the file parsers, on small trees written by the tests.

#include <gtest/gtest.h>

#include "common/temp_dir.hpp"

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "igasa/bench/dataset.hpp"
#include "igasa/core/errors.hpp"
#include "igasa/pcl/io.h"

namespace fs = std::filesystem;

namespace {

fs::path fresh_dir(const std::string& name) { return igasa::test::fresh_temp_dir("igasa_bench_", name); }

void write(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << text;
}

void write_pair(const fs::path& d, const std::string& kind) {
  pcl::PointCloud<pcl::PointXYZ> c;
  c.emplace_back(0, 0, 0);
  c.emplace_back(1, 0, 0);
  fs::create_directories(d);
  igasa::save_cloud((d / "src.pcd").string(), c);
  igasa::save_cloud((d / "tgt.pcd").string(), c);
  write(d / "gt.txt", "1 0 0 0.5\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  if (!kind.empty()) write(d / "meta.json", "{\"kind\": \"" + kind + "\", \"voxel\": 0.3}");
}

TEST(BenchDataset, SharedLayoutNestedAndFlat) {
  const fs::path d = fresh_dir("shared");
  write_pair(d / "setB" / "p1", "outdoor");
  write_pair(d / "setA" / "p2", "");
  write_pair(d / "setA" / "p1", "object");
  const auto pairs = igasa::bench::discover_pairs(d.string());
  ASSERT_EQ(pairs.size(), 3u);
  EXPECT_EQ(pairs[0].set, "setA");
  EXPECT_EQ(pairs[0].name, "p1");
  EXPECT_EQ(pairs[0].kind, "object");
  EXPECT_EQ(pairs[1].name, "p2");
  EXPECT_EQ(pairs[1].kind, "indoor");  // no meta.json: the default kind
  EXPECT_EQ(pairs[2].set, "setB");
  EXPECT_EQ(pairs[2].kind, "outdoor");
  EXPECT_DOUBLE_EQ(pairs[2].meta_voxel, 0.3);
  EXPECT_DOUBLE_EQ(pairs[2].gt.translation().x(), 0.5);
  EXPECT_EQ(pairs[2].layout, "pairs");
  // Flat: the set folder itself.
  const auto flat = igasa::bench::discover_pairs((d / "setA").string());
  ASSERT_EQ(flat.size(), 2u);
  EXPECT_EQ(flat[0].set, "setA");
  // A single pair folder.
  const auto one = igasa::bench::discover_pairs((d / "setB" / "p1").string());
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one[0].set, "setB");
  EXPECT_THROW(igasa::bench::discover_pairs((d / "missing").string()), igasa::InputError);
  fs::remove_all(d);
}

TEST(BenchDataset, ThreeDMatchLayoutSkipsConsecutiveFragmentsAndAttachesInfo) {
  const fs::path d = fresh_dir("3dm");
  for (int i = 0; i < 6; ++i) write(d / "kitchen" / ("cloud_bin_" + std::to_string(i) + ".ply"), "ply\n");
  const std::string I4 = "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
  write(d / "kitchen-evaluation" / "gt.log",
        "0 1 6\n" + I4 + "0 2 6\n1 0 0 0.25\n0 1 0 0\n0 0 1 0\n0 0 0 1\n" + "1 5 6\n" + I4);
  std::string info;
  for (const char* h : {"0 2 6\n", "1 5 6\n"}) {
    info += h;
    for (int r = 0; r < 6; ++r) {
      for (int c = 0; c < 6; ++c) info += (r == c ? "7 " : "0 ");
      info += "\n";
    }
  }
  write(d / "kitchen-evaluation" / "gt.info", info);
  const auto pairs = igasa::bench::discover_pairs(d.string());
  ASSERT_EQ(pairs.size(), 2u);  // (0, 1) is consecutive: not scored by the protocol
  EXPECT_EQ(pairs[0].layout, "3dmatch");
  EXPECT_EQ(pairs[0].set, "kitchen");
  EXPECT_EQ(pairs[0].name, "2_0");
  EXPECT_EQ(fs::path(pairs[0].src_path).filename(), "cloud_bin_2.ply");  // gt.log maps j into i's frame
  EXPECT_EQ(fs::path(pairs[0].tgt_path).filename(), "cloud_bin_0.ply");
  EXPECT_DOUBLE_EQ(pairs[0].gt.translation().x(), 0.25);
  ASSERT_TRUE(pairs[0].info.has_value());
  EXPECT_DOUBLE_EQ((*pairs[0].info)(3, 3), 7.0);
  igasa::bench::DiscoverOptions all;
  all.three_dmatch_all_pairs = true;
  EXPECT_EQ(igasa::bench::discover_pairs(d.string(), all).size(), 3u);
  fs::remove_all(d);
}

TEST(BenchDataset, KittiPairsAtLeastTenMetresApart) {
  std::vector<Eigen::Vector3d> pos;
  for (int i = 0; i < 31; ++i) pos.emplace_back(i * 1.0, 0, 0);
  const auto p = igasa::bench::kitti_pairs(pos, 10.0);
  ASSERT_EQ(p.size(), 2u);
  EXPECT_EQ(p[0], std::make_pair(0, 10));
  EXPECT_EQ(p[1], std::make_pair(11, 21));  // frame 22 has no partner 10 m on within the sequence
  // A window shorter than the needed gap finds nothing.
  EXPECT_TRUE(igasa::bench::kitti_pairs(pos, 10.0, 5).empty());
}

TEST(BenchDataset, KittiLayout) {
  const fs::path d = fresh_dir("kitti");
  const fs::path seq = d / "sequences" / "08";
  fs::create_directories(seq / "velodyne");
  std::string poses;
  for (int i = 0; i < 25; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "%06d.bin", i);
    const float pts[8] = {1, 2, 3, 0.5f, 4, 5, 6, 0.25f};
    std::ofstream(seq / "velodyne" / name, std::ios::binary).write(reinterpret_cast<const char*>(pts), sizeof pts);
    // Camera 0 drives forward along its z axis, 1 m per frame.
    poses += "1 0 0 0 0 1 0 0 0 0 1 " + std::to_string(i) + "\n";
  }
  write(d / "poses" / "08.txt", poses);
  // Velodyne x forward = camera z forward (the usual axes swap, without the small offsets).
  write(seq / "calib.txt", "P0: 0 0 0 0 0 0 0 0 0 0 0 0\nTr: 0 -1 0 0 0 0 -1 0 1 0 0 0\n");
  const auto pairs = igasa::bench::discover_pairs(d.string());
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[0].layout, "kitti");
  EXPECT_EQ(pairs[0].set, "kitti/08");
  EXPECT_EQ(pairs[0].name, "000010_000000");
  EXPECT_EQ(pairs[0].kind, "outdoor");
  EXPECT_TRUE(pairs[0].refine_gt_icp);
  // The source scan (frame 10) sits 10 m ahead along the velodyne x axis of the target (frame 0).
  EXPECT_NEAR((pairs[0].gt.translation() - Eigen::Vector3d(10, 0, 0)).norm(), 0.0, 1e-9);
  EXPECT_NEAR((pairs[0].gt.linear() - Eigen::Matrix3d::Identity()).norm(), 0.0, 1e-9);
  const auto c = igasa::bench::load_any_cloud(pairs[0].src_path);
  ASSERT_EQ(c->size(), 2u);
  EXPECT_FLOAT_EQ((*c)[1].x, 4.f);
  EXPECT_FLOAT_EQ((*c)[1].z, 6.f);
  fs::remove_all(d);
}

TEST(BenchDataset, ParsersRejectBrokenFiles) {
  const fs::path d = fresh_dir("broken");
  write(d / "gt.log", "0 1 2\n1 0 0\n");
  EXPECT_THROW(igasa::bench::read_gt_log((d / "gt.log").string()), igasa::InputError);
  write(d / "calib.txt", "P0: 1 2 3\n");
  EXPECT_THROW(igasa::bench::read_kitti_calib_tr((d / "calib.txt").string()), igasa::InputError);
  write(d / "x.bin", "abc");
  EXPECT_THROW(igasa::bench::load_kitti_bin((d / "x.bin").string()), igasa::InputError);
  EXPECT_THROW(igasa::bench::read_kitti_poses((d / "none.txt").string()), igasa::InputError);
  fs::remove_all(d);
}

}  // namespace
