// safetensors reader: valid files, F16 widening, and every corruption the reader must catch with a clear error.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "igasa/core/errors.hpp"
#include "igasa/nn/weights.hpp"
#include "naive.hpp"

namespace nn = igasa::nn;
using nn::Shape;
using nn::Tensor;

namespace {
std::vector<std::string>& made_files() {
  static std::vector<std::string> files;
  return files;
}

// Per process: CTest runs each test in its own process, two at a time, and several tests write "valid".
std::string tmp_path(const std::string& name) {
  std::string p = std::string(IGASA_BINARY_DIR) + "/test_weights_" + std::to_string(::getpid()) + "_" + name + ".safetensors";
  made_files().push_back(p);
  return p;
}

// The per-process names would pile up in the build folder: each process removes its own at exit.
class RemoveTempFiles : public ::testing::Environment {
 public:
  void TearDown() override {
    for (const auto& p : made_files()) std::remove(p.c_str());
  }
};
[[maybe_unused]] ::testing::Environment* const kRemoveTempFiles = ::testing::AddGlobalTestEnvironment(new RemoveTempFiles);

std::vector<unsigned char> slurp(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void spit(const std::string& p, const std::vector<unsigned char>& b) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

// A file with an explicit JSON header and data, written byte by byte (for hand-made headers).
void raw_file(const std::string& p, const std::string& header, const std::vector<unsigned char>& data) {
  std::vector<unsigned char> b(8);
  const std::uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) b[static_cast<std::size_t>(i)] = static_cast<unsigned char>(n >> (8 * i));
  b.insert(b.end(), header.begin(), header.end());
  b.insert(b.end(), data.begin(), data.end());
  spit(p, b);
}

std::string error_of(const std::string& p, const nn::WeightsCheck& c = nn::WeightsCheck()) {
  try {
    nn::WeightsFile::open(p, c);
  } catch (const igasa::WeightsError& e) {
    return e.what();
  }
  return "";
}

struct ValidFile {
  std::string path = tmp_path("valid");
  Tensor a = naive::random(Shape{3, 4}, 81), b = naive::random(Shape{5}, 82);
  ValidFile() { nn::write_safetensors(path, {{"layer.weight", a}, {"layer.bias", b}}, {{"igasa.arch", "igasa-v1"}}); }
};
}  // namespace

TEST(Weights, RoundTripAndMetadata) {
  ValidFile v;
  const auto w = nn::WeightsFile::open(v.path);
  EXPECT_EQ(w.metadata_value("igasa.format_version"), "1");
  EXPECT_EQ(w.metadata_value("igasa.arch"), "igasa-v1");
  EXPECT_EQ(w.metadata_value("igasa.data_crc32").size(), 8u);
  ASSERT_EQ(w.tensors().size(), 2u);
  EXPECT_TRUE(w.has("layer.bias"));
  EXPECT_FALSE(w.has("layer"));
  EXPECT_TRUE(naive::bit_equal(w.tensor("layer.weight"), v.a));
  EXPECT_TRUE(naive::bit_equal(w.tensor("layer.bias"), v.b));
  EXPECT_THROW(w.tensor("nope"), igasa::WeightsError);
  EXPECT_THROW(w.metadata_value("nope"), igasa::WeightsError);
  EXPECT_NO_THROW(w.check_expected({{"layer.weight", {3, 4}}, {"layer.bias", {5}}}));
}

TEST(Weights, HalfPrecisionIsWidened) {
  EXPECT_EQ(nn::half_to_float(0x3c00), 1.f);
  EXPECT_EQ(nn::half_to_float(0xc000), -2.f);
  EXPECT_EQ(nn::half_to_float(0x0001), std::ldexp(1.f, -24));  // smallest subnormal
  EXPECT_EQ(nn::half_to_float(0x7bff), 65504.f);
  EXPECT_TRUE(std::isinf(nn::half_to_float(0x7c00)));
  EXPECT_TRUE(std::isnan(nn::half_to_float(0x7e00)));
  const std::vector<unsigned char> data{0x00, 0x3c, 0x00, 0xb8, 0x55, 0x35};  // 1, -0.5, 0.333
  char crc[16];
  std::snprintf(crc, sizeof crc, "%08x", nn::crc32_bytes(data.data(), data.size()));
  const std::string h = std::string("{\"w\":{\"dtype\":\"F16\",\"shape\":[3],\"data_offsets\":[0,6]},") +
                        "\"__metadata__\":{\"igasa.format_version\":\"1\",\"igasa.data_crc32\":\"" + crc + "\"}}";
  const std::string p = tmp_path("f16");
  raw_file(p, h, data);
  const auto w = nn::WeightsFile::open(p);
  const Tensor t = w.tensor("w");
  EXPECT_EQ(t(0), 1.f);
  EXPECT_EQ(t(1), -0.5f);
  EXPECT_NEAR(t(2), 1.0 / 3.0, 1e-3);
  EXPECT_NO_THROW(w.check_expected({{"w", {3}}}));
}

TEST(Weights, MissingOrTinyFiles) {
  EXPECT_NE(error_of("/nonexistent/weights.safetensors").find("cannot open"), std::string::npos);
  const std::string p = tmp_path("tiny");
  spit(p, {1, 2, 3});
  const std::string e = error_of(p);
  EXPECT_NE(e.find("truncated"), std::string::npos) << e;
  EXPECT_NE(e.find(p), std::string::npos) << "the message names the file";
}

TEST(Weights, TruncatedAtEveryLengthNeverCrashes) {
  ValidFile v;
  const auto bytes = slurp(v.path);
  const std::string p = tmp_path("trunc");
  for (std::size_t n = 0; n < bytes.size(); n += (n < 64 ? 1 : 7)) {
    spit(p, std::vector<unsigned char>(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(n)));
    EXPECT_FALSE(error_of(p).empty()) << "length " << n;
  }
}

TEST(Weights, GarbageAndBadHeaders) {
  const std::string p = tmp_path("garbage");
  std::vector<unsigned char> junk(4096);
  for (std::size_t i = 0; i < junk.size(); ++i) junk[i] = static_cast<unsigned char>((i * 2654435761u) >> 13);
  spit(p, junk);
  EXPECT_NE(error_of(p).find("header length"), std::string::npos);
  raw_file(p, "{not json", {});
  EXPECT_NE(error_of(p).find("JSON"), std::string::npos);
  raw_file(p, "[1,2]", {});
  EXPECT_NE(error_of(p).find("not a JSON object"), std::string::npos);
  const nn::WeightsCheck plain{false};
  raw_file(p, R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,12]}})", std::vector<unsigned char>(12));
  EXPECT_NE(error_of(p, plain).find("bytes for shape"), std::string::npos);
  raw_file(p, R"({"w":{"dtype":"F32","shape":[4],"data_offsets":[0,16]}})", std::vector<unsigned char>(8));
  EXPECT_NE(error_of(p, plain).find("outside the data section"), std::string::npos);
  raw_file(p, R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
           std::vector<unsigned char>(12));
  EXPECT_NE(error_of(p, plain).find("overlap"), std::string::npos);
  raw_file(p, R"({"w":{"dtype":"Q4","shape":[2],"data_offsets":[0,8]}})", std::vector<unsigned char>(8));
  EXPECT_NE(error_of(p, plain).find("unknown dtype"), std::string::npos);
  raw_file(p, R"({"w":{"dtype":"F32","shape":[-2],"data_offsets":[0,8]}})", std::vector<unsigned char>(8));
  EXPECT_NE(error_of(p, plain).find("non-negative"), std::string::npos);
  raw_file(p, R"({"w":{"dtype":"F32","shape":[2]}})", std::vector<unsigned char>(8));
  EXPECT_NE(error_of(p, plain).find("data_offsets"), std::string::npos);
  raw_file(p, R"({"__metadata__":{"k":3}})", {});
  EXPECT_NE(error_of(p, plain).find("not a string"), std::string::npos);
}

TEST(Weights, VersionAndChecksum) {
  ValidFile v;
  auto bytes = slurp(v.path);
  const std::string p = tmp_path("bad");
  // Flip one byte of the data section (the last byte of the file): the checksum must catch it.
  auto flipped = bytes;
  flipped.back() ^= 0x40;
  spit(p, flipped);
  EXPECT_NE(error_of(p).find("checksum mismatch"), std::string::npos) << error_of(p);
  // Without the igasa checks the same file opens (fixtures without metadata use this).
  EXPECT_EQ(error_of(p, nn::WeightsCheck{false}), "");
  // Wrong format version (same length, so the header stays well-formed).
  std::string s(bytes.begin(), bytes.end());
  const auto pos = s.find("\"igasa.format_version\":\"1\"");
  ASSERT_NE(pos, std::string::npos);
  s[pos + std::string("\"igasa.format_version\":\"").size()] = '2';
  spit(p, std::vector<unsigned char>(s.begin(), s.end()));
  const std::string e = error_of(p);
  EXPECT_NE(e.find("format_version is '2'"), std::string::npos) << e;
  nn::write_safetensors(p, {{"x", v.b}}, {}, false);
  EXPECT_NE(error_of(p).find("missing metadata igasa.format_version"), std::string::npos);
}

TEST(Weights, ExpectedTensorsReportEveryMismatchAtOnce) {
  ValidFile v;
  const auto w = nn::WeightsFile::open(v.path);
  try {
    w.check_expected({{"layer.weight", {4, 3}}, {"other.weight", {2, 2}}});
    FAIL() << "expected a WeightsError";
  } catch (const igasa::WeightsError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(v.path), std::string::npos);
    EXPECT_NE(m.find("3 problems"), std::string::npos) << m;
    EXPECT_NE(m.find("'layer.weight': expected shape (4, 3), found (3, 4)"), std::string::npos) << m;
    EXPECT_NE(m.find("missing tensor 'other.weight'"), std::string::npos) << m;
    EXPECT_NE(m.find("unexpected tensor 'layer.bias'"), std::string::npos) << m;
  }
  // A weight stored as an integer dtype is a dtype mismatch.
  const std::string p = tmp_path("int");
  const std::string h = R"({"w":{"dtype":"I32","shape":[2],"data_offsets":[0,8]}})";
  raw_file(p, h, std::vector<unsigned char>(8));
  const auto wi = nn::WeightsFile::open(p, nn::WeightsCheck{false});
  EXPECT_EQ(wi.int_tensor("w").size(), 2u);
  try {
    wi.check_expected({{"w", {2}}});
    FAIL();
  } catch (const igasa::WeightsError& e) {
    EXPECT_NE(std::string(e.what()).find("dtype I32"), std::string::npos);
  }
}
