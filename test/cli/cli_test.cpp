// igasa_register as a user runs it: exit codes, messages, JSON and --dump-config.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <array>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <sys/wait.h>

namespace {
const std::string kBin = std::string(IGASA_BINARY_DIR) + "/apps/igasa_register";
const std::string kEx = std::string(IGASA_SOURCE_DIR) + "/data/example";

struct CliRun {
  int code = -1;
  std::string out;
};

CliRun run(const std::string& args, const std::string& bin = kBin) {
  CliRun r;
  const std::string cmd = bin + " " + args + " 2>&1";
  std::unique_ptr<FILE, int (*)(FILE*)> p(popen(cmd.c_str(), "r"), pclose);
  std::array<char, 4096> buf{};
  while (fgets(buf.data(), buf.size(), p.get())) r.out += buf.data();
  const int st = pclose(p.release());
  r.code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

std::string tmp(const std::string& name, const std::string& content) {
  const std::string path = ::testing::TempDir() + "/" + name;
  std::ofstream(path, std::ios::binary) << content;
  return path;
}
}  // namespace

TEST(Cli, RegistersTheExamplePairAndSaysItIsValid) {
  const CliRun r = run(kEx + "/src.pcd " + kEx + "/tgt.pcd --gt " + kEx + "/gt.txt -o " + ::testing::TempDir() + "/aligned.pcd");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("valid: yes"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("transform"), std::string::npos);
  EXPECT_NE(r.out.find("timings:"), std::string::npos);
  std::ifstream aligned(::testing::TempDir() + "/aligned.pcd");
  EXPECT_TRUE(aligned.good());
}

TEST(Cli, JsonOutputParsesAndMatchesGroundTruth) {
  const CliRun r = run(kEx + "/src.pcd " + kEx + "/tgt.pcd --json --gt " + kEx + "/gt.txt");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j["valid"].get<bool>());
  EXPECT_EQ(j["reason"], "none");
  EXPECT_LT(j["rre_deg"].get<double>(), 2.0);
  EXPECT_LT(j["rte"].get<double>(), 0.05);
  EXPECT_EQ(j["transform"].size(), 4u);
  EXPECT_GT(j["timings_s"]["total"].get<double>(), 0.0);
  EXPECT_GT(j["num_inliers"].get<int>(), 10);
}

TEST(Cli, DumpConfigIsValidYamlOfEveryKey) {
  const CliRun r = run("--dump-config --voxel 0.3");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("voxel_size: 0.3"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("igar:"), std::string::npos);
  EXPECT_NE(r.out.find("min_inlier_ratio"), std::string::npos);
  // what it prints loads back as a config
  const std::string f = tmp("dumped.yaml", r.out);
  EXPECT_EQ(run("--config " + f + " --dump-config").code, 0);
}

TEST(Cli, EnsembleFlagSetsTheKeyAndIsRangeChecked) {
  const CliRun r = run("--dump-config --ensemble 3");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("ensemble: 3"), std::string::npos) << r.out;
  const CliRun bad = run("--dump-config --ensemble 99");
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.out.find("learned.ensemble"), std::string::npos) << bad.out;
  // the learned path with two extra views still registers the example pair, and times the views
  const CliRun j = run(kEx + "/src.pcd " + kEx + "/tgt.pcd --features learned --ensemble 2 --json --gt " + kEx + "/gt.txt");
  ASSERT_EQ(j.code, 0) << j.out;
  const auto v = nlohmann::json::parse(j.out);
  EXPECT_LT(v["rre_deg"].get<double>(), 2.0);
  EXPECT_GT(v["timings_s"]["model_ensemble"].get<double>(), 0.0);
}

TEST(Cli, BadInputsExitWithTwoAndAMessage) {
  const std::string garbage = tmp("garbage.pcd", "this is not a point cloud\n\x01\x02\x03");
  const std::string empty = tmp("empty.pcd", "");
  const std::string trunc = tmp("trunc.pcd", "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                                             "WIDTH 1000\nHEIGHT 1\nPOINTS 1000\nDATA binary\n\x01\x02");
  const std::string noxyz = tmp("noxyz.pcd", "# .PCD v0.7\nVERSION 0.7\nFIELDS a\nSIZE 4\nTYPE F\nCOUNT 1\n"
                                             "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1.0\n");
  const std::string plyg = tmp("garbage.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 99999\nend_header\n");
  for (const std::string& f : {std::string("/nonexistent/x.pcd"), garbage, empty, trunc, noxyz, plyg,
                               std::string(IGASA_SOURCE_DIR)}) {
    const CliRun r = run(f + " " + kEx + "/tgt.pcd");
    EXPECT_EQ(r.code, 2) << f << ": " << r.out;
    EXPECT_NE(r.out.find("igasa_register"), std::string::npos) << r.out;
  }
  EXPECT_EQ(run(kEx + "/src.pcd").code, 2);                                    // one file only
  EXPECT_EQ(run(kEx + "/src.pcd " + kEx + "/tgt.pcd --features magic").code, 2);
  EXPECT_EQ(run(kEx + "/src.pcd " + kEx + "/tgt.pcd --no-such-flag").code, 2);
}

TEST(Cli, ConfigErrorsNameTheKey) {
  const std::string bad = tmp("bad.yaml", "igar:\n  iterashuns: 3\n");
  const CliRun r = run(kEx + "/src.pcd " + kEx + "/tgt.pcd --config " + bad);
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("igar.iterashuns"), std::string::npos) << r.out;
  const std::string typ = tmp("type.yaml", "voxel_size: fast\n");
  EXPECT_EQ(run("--config " + typ + " --dump-config").code, 2);
  EXPECT_EQ(run("--config /nonexistent.yaml --dump-config").code, 2);
}

TEST(Cli, ConfigByPresetName) {
  const CliRun r = run("--config object --dump-config");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("verify_symmetry: true"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("igasa_object.safetensors"), std::string::npos) << r.out;
  const CliRun bad = run("--config no_such_preset --dump-config");
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.out.find("no_such_preset.yaml"), std::string::npos) << bad.out;
}

TEST(Cli, WeightsErrorsExitWithThree) {
  const std::string junk = tmp("junk.safetensors", std::string(64, '\x7f'));
  for (const std::string& w : {std::string("/nonexistent/w.safetensors"), junk}) {
    const CliRun r = run(kEx + "/src.pcd " + kEx + "/tgt.pcd --features learned --weights " + w);
    EXPECT_EQ(r.code, 3) << w << ": " << r.out;
    EXPECT_NE(r.out.find("weights"), std::string::npos) << r.out;
  }
}

TEST(Cli, InvalidRegistrationExitsWithOne) {
  // The example's source against itself shifted far away in mm: the unit mismatch is reported, not a pose.
  const CliRun r = run(kEx + "/src.pcd " + kEx + "/tgt.pcd --units mm --json");
  EXPECT_EQ(r.code, 1) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_FALSE(j["valid"].get<bool>());
  EXPECT_NE(j["reason"].get<std::string>(), "none");
}

TEST(Cli, HelpExitsZero) {
  const CliRun r = run("--help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.out.find("--features"), std::string::npos);
}

TEST(Cli, SynthRefusesSweepKnobsOutsideTheirKind) {
  // igasa_synth's camera-sweep knobs shape indoor fragments only, and --smooth / --post-noise need a fused depth
  // fragment: a flag that would do nothing is an error (exit 2, the flag named), and nothing is written.
  const std::string synth = std::string(IGASA_BINARY_DIR) + "/apps/igasa_synth";
  const std::string out = ::testing::TempDir() + "/synth_refused";
  for (const std::string a : {"--kind outdoor --smooth 0.03", "--kind outdoor --post-noise 0.002",
                               "--kind object --aim 1", "--kind object --max-range 2", "--aim-distance 0.5"}) {
    const CliRun r = run(a + " --pairs 1 --out " + out, synth);
    EXPECT_EQ(r.code, 2) << a << ": " << r.out;
    const std::string flag = a.substr(a.rfind("--"), a.find(' ', a.rfind("--")) - a.rfind("--"));
    EXPECT_NE(r.out.find(flag), std::string::npos) << a << ": " << r.out;
    EXPECT_FALSE(std::ifstream(out + "/000000/src.pcd").good()) << a;
  }
}
