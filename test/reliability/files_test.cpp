// Bad files through the library's loader (igasa::load_cloud, load_config, the weights reader behind
// igasa::Registration) and through igasa_register: garbage, truncated, hostile counts, wrong endianness, wrong
// field types; corrupt, wrong-shape and wrong-version weights; unknown and mistyped YAML keys.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cstring>
#include <random>

#include "igasa/core/errors.hpp"
#include "igasa/nn/weights.hpp"
#include "igasa/pcl/igasa_registration.h"
#include "util.hpp"

using namespace igasa;
using namespace igasa::rel;

namespace {

std::string pcd_header(const std::string& fields, const std::string& sizes, const std::string& types,
                       const std::string& counts, std::size_t n, const std::string& data) {
  return "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS " + fields + "\nSIZE " + sizes +
         "\nTYPE " + types + "\nCOUNT " + counts + "\nWIDTH " + std::to_string(n) +
         "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + std::to_string(n) + "\nDATA " + data + "\n";
}

template <typename T>
void put(std::string& s, T v, bool big_endian = false) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big_endian) std::reverse(b, b + sizeof(T));
  s.append(b, sizeof(T));
}

std::string binary_pcd(const Cloud& c) {
  std::string s = pcd_header("x y z", "4 4 4", "F F F", "1 1 1", c.size(), "binary");
  for (const auto& p : c)
    for (int k = 0; k < 3; ++k) put(s, p[k]);
  return s;
}

std::string ply(const Cloud& c, const std::string& format, bool big_endian_data) {
  std::string s = "ply\nformat " + format + " 1.0\ncomment igasa test\nelement vertex " + std::to_string(c.size()) +
                  "\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  for (const auto& p : c)
    for (int k = 0; k < 3; ++k) put(s, p[k], big_endian_data);
  return s;
}

std::string garbage(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::string s(n, '\0');
  for (auto& ch : s) ch = static_cast<char>(rng() & 0xff);
  return s;
}

/// The outcome of one bad file: the loader's error and the CLI's exit, message and peak memory.
void expect_rejected(const std::string& name, const std::string& bytes, const std::string& expect_in_message,
                     double max_mib = 400.0) {
  SCOPED_TRACE(name);
  const std::string path = write_file(name, bytes);
  try {
    load_cloud(path);
    ADD_FAILURE() << "load_cloud accepted " << name;
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(expect_in_message), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << "the message names the file";
  }
  EXPECT_LT(peak_rss_mib(), max_mib) << "loading a small bad file must not allocate by its header's counts";
  const Proc r = run_cli({path, kExample + "tgt.pcd"}, 60);
  EXPECT_FALSE(r.timed_out);
  EXPECT_EQ(r.signal, 0) << r.err;
  EXPECT_EQ(r.code, 2) << r.all();
  EXPECT_NE(r.err.find(expect_in_message), std::string::npos) << r.err;
  EXPECT_LT(r.peak_mib, max_mib);
  std::remove(path.c_str());
}

const Cloud& src() { return example().src; }

}  // namespace

// ---------------------------------------------------------------------------------------------------------------
// Point-cloud files.

TEST(BadCloudFile, GarbagePcd) { expect_rejected("garbage.pcd", garbage(5000, 1), "not a valid PCD"); }

TEST(BadCloudFile, GarbageAfterAPcdHeader) {
  expect_rejected("garbage_body.pcd", pcd_header("x y z", "4 4", "F F F", "1 1 1", 10, "binary") + garbage(200, 2),
                  "differ in length");
}

TEST(BadCloudFile, TruncatedBinaryPcd) {
  const std::string full = binary_pcd(src());
  expect_rejected("truncated.pcd", full.substr(0, full.size() * 6 / 10), "truncated binary data");
}

TEST(BadCloudFile, AsciiPcdClaimingMorePointsThanItHolds) {
  // Before the fix PCL allocated POINTS x 12 bytes (2 GB here) for this 200-byte file.
  expect_rejected("ascii_bomb.pcd", pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 170000000, "ascii") + "1 2 3\n",
                  "truncated ascii data");
}

TEST(BadCloudFile, CompressedPcdWithImpossibleSizes) {
  std::string beyond = pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 100, "binary_compressed");
  put<std::uint32_t>(beyond, 1000000);
  put<std::uint32_t>(beyond, 1200);
  beyond += garbage(64, 3);
  expect_rejected("compressed_beyond.pcd", beyond, "beyond the end of the file");
  std::string ratio = pcd_header("x y z", "4 4 4", "F F F", "1 1 1", 100000000, "binary_compressed");
  put<std::uint32_t>(ratio, 16);
  put<std::uint32_t>(ratio, 1200000000u);
  ratio += garbage(16, 4);
  expect_rejected("compressed_ratio.pcd", ratio, "not reachable");
}

TEST(BadCloudFile, HeaderCountsThatOverflow) {
  std::string s = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 4611686018427387904\n"
                  "HEIGHT 4\nPOINTS 0\nDATA binary\n";
  expect_rejected("overflow.pcd", s, "WIDTH x HEIGHT");
}

TEST(BadCloudFile, IntegerCoordinatesAreNamedNotZeroed) {
  std::string s = pcd_header("x y z", "1 1 1", "U U U", "1 1 1", 100, "binary") + std::string(300, '\x05');
  expect_rejected("uint8_xyz.pcd", s, "must be a float");
}

TEST(BadCloudFile, GarbagePly) { expect_rejected("garbage.ply", "ply\n" + garbage(3000, 5), "not a valid PLY"); }

TEST(BadCloudFile, AsciiPlyClaimingTwoBillionVertices) {
  // Before the fix this 120-byte file made PCL allocate 24 GB (the process was OOM-killed).
  expect_rejected("ply_bomb.ply",
                  "ply\nformat ascii 1.0\nelement vertex 2000000000\nproperty float x\nproperty float y\n"
                  "property float z\nend_header\n1 2 3\n",
                  "truncated vertex data");
}

TEST(BadCloudFile, PlyWithAHostileFaceCount) {
  expect_rejected("face_bomb.ply",
                  "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                  "property float z\nelement face 2000000000\nproperty list uchar int vertex_indices\nend_header\n" +
                      std::string(12, '\0'),
                  "element 'face'");
}

TEST(BadCloudFile, TruncatedBinaryPly) {
  const std::string full = ply(src(), "binary_little_endian", false);
  expect_rejected("truncated.ply", full.substr(0, full.size() / 2), "truncated vertex data");
}

TEST(CloudFile, BigEndianPlyLoadsExactly) {
  const std::string p = write_file("big_endian.ply", ply(src(), "binary_big_endian", true));
  const Cloud c = to_cloud(*load_cloud(p));
  ASSERT_EQ(c.size(), src().size());
  for (std::size_t i = 0; i < c.size(); i += 97) EXPECT_TRUE(c[i] == src()[i]) << i;
  const Proc r = run_cli({p, kExample + "tgt.pcd", "--json"});
  EXPECT_EQ(r.code, 0) << r.all();
  std::remove(p.c_str());
}

TEST(BadCloudFile, WrongEndianPlyIsAnInvalidResultNotACrash) {
  // Big-endian bytes labelled little-endian: the floats are garbage (tiny, huge, NaN); the result says so.
  const std::string p = write_file("wrong_endian.ply", ply(src(), "binary_little_endian", true));
  ASSERT_NO_THROW(load_cloud(p));
  const Proc r = run_cli({p, kExample + "tgt.pcd", "--json"});
  ASSERT_EQ(r.signal, 0) << r.err;
  ASSERT_EQ(r.code, 1) << r.all();
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_FALSE(j["valid"].get<bool>());
  EXPECT_NE(j["reason"], "none");
  std::remove(p.c_str());
}

TEST(CloudFile, DoubleCoordinatesLoad) {
  std::string s = pcd_header("x y z", "8 8 8", "F F F", "1 1 1", src().size(), "binary");
  for (const auto& q : src())
    for (int k = 0; k < 3; ++k) put(s, static_cast<double>(q[k]));
  const std::string p = write_file("double.pcd", s);
  const Cloud c = to_cloud(*load_cloud(p));
  ASSERT_EQ(c.size(), src().size());
  EXPECT_TRUE(c[123] == src()[123]);
  const Proc r = run_cli({p, kExample + "tgt.pcd", "--json"});
  EXPECT_EQ(r.code, 0) << r.all();
  std::remove(p.c_str());
}

TEST(BadCloudFile, EveryPrefixOfAValidFileIsRejectedOrLoadsCleanly) {
  // Truncation anywhere (header included) must be an InputError or a cloud no larger than the file says.
  const Cloud small(src().begin(), src().begin() + 200);
  for (const std::string& ext : {std::string("pcd"), std::string("ply")}) {
    const std::string full = ext == "pcd" ? binary_pcd(small) : ply(small, "binary_little_endian", false);
    for (std::size_t n = 1; n < full.size(); n += (n < 400 ? 3 : 97)) {
      const std::string p = write_file("prefix." + ext, full.substr(0, n));
      try {
        const auto c = load_cloud(p);
        EXPECT_LE(c->size(), small.size()) << ext << " " << n;
      } catch (const InputError&) {
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------------------------
// Weights files: through igasa::Registration (setWeightsFile / the config) and igasa_register --weights.

namespace {

/// The tiny model's tensors and metadata, to be re-written with one defect.
struct ModelParts {
  std::vector<std::pair<std::string, nn::Tensor>> tensors;
  std::map<std::string, std::string> meta;
};
ModelParts tiny_parts() {
  const auto w = nn::WeightsFile::open(kTinyModel);
  ModelParts m;
  for (const auto& t : w.tensors()) m.tensors.emplace_back(t.name, w.tensor(t.name));
  m.meta = w.metadata();
  m.meta.erase("igasa.data_crc32");
  m.meta.erase("igasa.format_version");
  return m;
}

void expect_weights_error(const std::string& name, const std::string& path, const std::string& expect) {
  SCOPED_TRACE(name);
  RegistrationConfig cfg;
  cfg.features = FeatureMode::Learned;
  cfg.weights = path;
  try {
    Registration<pcl::PointXYZ> reg(cfg);
    ADD_FAILURE() << "weights accepted: " << name;
  } catch (const WeightsError& e) {
    EXPECT_NE(std::string(e.what()).find(expect), std::string::npos) << e.what();
  }
  RegistrationConfig fpfh;
  fpfh.features = FeatureMode::Fpfh;
  Registration<pcl::PointXYZ> reg(fpfh);  // FPFH, then switching to the bad weights throws and keeps the old config
  EXPECT_THROW(reg.setConfig(cfg), WeightsError);
  EXPECT_EQ(reg.getConfig().features, FeatureMode::Fpfh);
  const Proc r = run_cli({kExample + "src.pcd", kExample + "tgt.pcd", "--features", "learned", "--weights", path}, 60);
  EXPECT_EQ(r.signal, 0) << r.err;
  EXPECT_EQ(r.code, 3) << r.all();
  EXPECT_NE(r.err.find(expect), std::string::npos) << r.err;
  if (path.rfind(::testing::TempDir(), 0) == 0) std::remove(path.c_str());  // only the files this test wrote
}

}  // namespace

TEST(BadWeights, TruncatedFile) {
  const std::string full = read_file(kTinyModel);
  ASSERT_GT(full.size(), 1000u);
  expect_weights_error("truncated", write_file("trunc.safetensors", full.substr(0, full.size() / 2)), "truncated");
}

TEST(BadWeights, CorruptDataFailsTheChecksum) {
  std::string b = read_file(kTinyModel);
  b[b.size() - 100] ^= 0x10;
  expect_weights_error("checksum", write_file("crc.safetensors", b), "checksum mismatch");
}

TEST(BadWeights, WrongShape) {
  ModelParts m = tiny_parts();
  for (auto& t : m.tensors)
    if (t.first == "coarse_proj.weight") {
      const auto& s = t.second.shape();
      t.second = nn::Tensor(nn::Shape{s[1], s[0]});  // transposed
    }
  const std::string p = tmp_path("shape.safetensors");
  nn::write_safetensors(p, m.tensors, m.meta);
  expect_weights_error("shape", p, "'coarse_proj.weight': expected shape");
}

TEST(BadWeights, WrongFormatVersion) {
  std::string b = read_file(kTinyModel);
  const std::string key = "\"igasa.format_version\":\"1\"";
  const auto pos = b.find(key);
  ASSERT_NE(pos, std::string::npos);
  b[pos + key.size() - 2] = '9';
  expect_weights_error("version", write_file("version.safetensors", b), "format_version is '9'");
}

TEST(BadWeights, WrongArchitectureAndConfig) {
  ModelParts m = tiny_parts();
  m.meta["igasa.arch"] = "igasa-v2";
  std::string p = tmp_path("arch.safetensors");
  nn::write_safetensors(p, m.tensors, m.meta);
  expect_weights_error("arch", p, "igasa-v2");
  m = tiny_parts();
  auto cfg = nlohmann::json::parse(m.meta["igasa.model_config"]);
  cfg["num_heads"] = 3;  // 32 hidden channels do not split into 3 heads
  m.meta["igasa.model_config"] = cfg.dump();
  p = tmp_path("heads.safetensors");
  nn::write_safetensors(p, m.tensors, m.meta);
  expect_weights_error("heads", p, "num_heads");
  m = tiny_parts();
  cfg = nlohmann::json::parse(m.meta["igasa.model_config"]);
  cfg["num_levels"] = 1e30;  // an integer key holding a float far beyond int
  m.meta["igasa.model_config"] = cfg.dump();
  p = tmp_path("levels.safetensors");
  nn::write_safetensors(p, m.tensors, m.meta);
  expect_weights_error("levels", p, "num_levels");
}

TEST(BadWeights, NonFiniteValues) {
  ModelParts m = tiny_parts();
  m.tensors[3].second.data()[0] = std::numeric_limits<float>::quiet_NaN();  // CRC recomputed: only the value is bad
  const std::string p = tmp_path("nan.safetensors");
  nn::write_safetensors(p, m.tensors, m.meta);
  expect_weights_error("nan", p, "non-finite");
}

TEST(BadWeights, MissingFileOrADirectory) {
  expect_weights_error("missing", "/nonexistent/w.safetensors", "not found");
  expect_weights_error("directory", std::string(IGASA_SOURCE_DIR), "not found");
}

// ---------------------------------------------------------------------------------------------------------------
// YAML configs: load_config (what the PCL class takes) and igasa_register --config name the key.

namespace {
void expect_config_error(const std::string& name, const std::string& yaml, const std::string& expect) {
  SCOPED_TRACE(name);
  const std::string p = write_file(name + ".yaml", yaml);
  try {
    load_config(p);
    ADD_FAILURE() << "config accepted: " << name;
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(expect), std::string::npos) << e.what();
  }
  const Proc r = run_cli({kExample + "src.pcd", kExample + "tgt.pcd", "--config", p}, 60);
  EXPECT_EQ(r.signal, 0) << r.err;
  EXPECT_EQ(r.code, 2) << r.all();
  EXPECT_NE(r.err.find(expect), std::string::npos) << r.err;
}
}  // namespace

TEST(BadConfig, UnknownKeys) {
  expect_config_error("top_typo", "voxl_size: 0.05\n", "unknown config key 'voxl_size'");
  expect_config_error("nested_typo", "icp:\n  iteratons: 5\n", "icp.iteratons");
  expect_config_error("section_typo", "igr:\n  iterations: 5\n", "'igr'");
}

TEST(BadConfig, MistypedValues) {
  expect_config_error("word_for_number", "igar:\n  iterations: five\n", "igar.iterations");
  expect_config_error("scalar_for_section", "icp: 5\n", "'icp' must be a mapping");
  expect_config_error("list_for_scalar", "voxel_size: [0.05, 0.1]\n", "voxel_size");
  expect_config_error("nan", "voxel_size: .nan\n", "voxel_size");
  expect_config_error("units", "units: meters\n", "units");
  expect_config_error("negative_unsigned", "seed: -1\n", "seed");
}

TEST(BadConfig, NonScalarKeysAreAnErrorNotAnAbort) {
  // Before the fix yaml-cpp's conversion exception escaped parse_config and igasa_register aborted.
  expect_config_error("list_key", "? [a, b]\n: 1\n", "plain names");
  expect_config_error("map_key_in_section", "icp:\n  ? {a: 1}\n  : 2\n", "plain names");
}

TEST(BadConfig, ValuesThatWouldHangOrExhaustTheMachine) {
  expect_config_error("threads", "num_threads: 100000\n", "num_threads");
  expect_config_error("icp_forever", "icp:\n  iterations: 2000000000\n  epsilon: 0\n", "icp.iterations");
  expect_config_error("icp_epsilon", "icp:\n  epsilon: -1\n", "icp.epsilon");
  expect_config_error("zero_memory", "limits:\n  max_memory_mb: 0\n", "limits");
  expect_config_error("fpfh_radius", "fpfh:\n  feature_radius_factor: 1e6\n", "fpfh radius factors");
}

TEST(BadConfig, NotYaml) {
  expect_config_error("syntax", "voxel_size: [0.05\n", "not valid YAML");
  expect_config_error("binary", garbage(400, 9), "config");
}
