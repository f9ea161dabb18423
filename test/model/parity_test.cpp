// Parity of the C++ forward pass with the PyTorch reference (training/igasa/model.py) on the fixtures written by
// training/make_fixtures.py into test/data/parity/: every recorded stage within ARCHITECTURE section 14's
// tolerances. Skips while the fixtures are absent.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <string>

#include "igasa/model/model.hpp"
#include "igasa/nn/weights.hpp"

namespace nn = igasa::nn;
using igasa::model::ForwardOptions;
using igasa::model::Model;
using igasa::model::Trace;

namespace {
const std::string kDir = std::string(IGASA_TEST_DATA_DIR) + "/parity/";

bool exists(const std::string& p) { return std::ifstream(p).good(); }

// Tolerance per stage: 1e-5 on the backbone, 1e-4 from HCLA on (section 14), on the error scaled by the tensor's
// magnitude (max |a - b| / max(1, max |b|)) so that large activations are judged relatively.
double tolerance(const std::string& key) {
  const auto dot = key.find('.');
  const std::string stage = key.substr(dot + 1);
  if (stage.rfind("E.", 0) == 0 || stage.rfind("D.", 0) == 0 || stage == "F_skip") return 1e-5;
  return 1e-4;
}

double scaled_err(const nn::Tensor& a, const nn::Tensor& b) {
  float mag = 0.f;
  for (std::int64_t i = 0; i < b.numel(); ++i) mag = std::max(mag, std::fabs(b.data()[i]));
  return nn::max_abs_diff(a, b) / std::max(1.0, static_cast<double>(mag));
}

std::vector<int> ints(const nn::WeightsFile& f, const std::string& name) {
  const auto v = f.int_tensor(name);
  return std::vector<int>(v.begin(), v.end());
}

igasa::Cloud cloud(const nn::Tensor& t) {
  igasa::Cloud c(static_cast<std::size_t>(t.size(0)));
  for (std::size_t i = 0; i < c.size(); ++i) c[i] = Eigen::Vector3f(t.row(static_cast<std::int64_t>(i)));
  return c;
}

igasa::NeighborList nlist(const nn::WeightsFile& f, const std::string& name, int shadow) {
  igasa::NeighborList nl;
  const auto& info = f.info(name);
  nl.rows = static_cast<int>(info.shape.at(0));
  nl.width = static_cast<int>(info.shape.at(1));
  nl.shadow = shadow;
  nl.idx = ints(f, name);
  return nl;
}

// The fixture's own pyramid ("<side>.points.<l>", "<side>.conv.<l>", "<side>.sub.<l>", "<side>.up.<l>").
igasa::Pyramid fixture_pyramid(const nn::WeightsFile& f, const std::string& side, int L) {
  igasa::Pyramid p;
  for (int l = 0; l < L; ++l) p.points.push_back(cloud(f.tensor(side + ".points." + std::to_string(l))));
  for (int l = 0; l < L; ++l)
    p.conv.push_back(nlist(f, side + ".conv." + std::to_string(l), static_cast<int>(p.points[static_cast<std::size_t>(l)].size())));
  for (int l = 0; l + 1 < L; ++l) {
    p.sub.push_back(nlist(f, side + ".sub." + std::to_string(l), static_cast<int>(p.points[static_cast<std::size_t>(l)].size())));
    p.up.push_back(ints(f, side + ".up." + std::to_string(l)));
  }
  return p;
}

struct Comparison {
  std::map<std::string, double> err;  // scaled error per recorded key
  int compared = 0;
  bool all_within() const {
    for (const auto& kv : err)
      if (!(kv.second <= tolerance(kv.first))) return false;
    return compared > 0;
  }
};

// Runs the whole engine (preprocessing included) on the fixture's raw clouds and compares every recorded stage.
Comparison compare(const Model& m, const nn::WeightsFile& c, const ForwardOptions& opt) {
  Trace trace;
  const auto r = m.forward(cloud(c.tensor("input.src.raw")), cloud(c.tensor("input.tgt.raw")), opt, &trace);
  EXPECT_EQ(r.src.primary_of_minor, ints(c, "src.u"));
  EXPECT_EQ(r.tgt.primary_of_minor, ints(c, "tgt.u"));
  Comparison out;
  for (const auto& kv : trace) {
    if (!c.has(kv.first)) continue;
    const nn::Tensor ref = c.tensor(kv.first);
    if (ref.numel() != kv.second.numel()) {
      out.err[kv.first] = INFINITY;
      continue;
    }
    out.err[kv.first] = scaled_err(kv.second, ref);
    ++out.compared;
  }
  return out;
}

void print(const Comparison& r, const char* title) {
  std::printf("%s (%d stages)\n", title, r.compared);
  for (const auto& kv : r.err)
    std::printf("  %-24s %10.3g  (tol %g)%s\n", kv.first.c_str(), kv.second, tolerance(kv.first),
                kv.second <= tolerance(kv.first) ? "" : "  <-- FAIL");
}

bool have_fixtures() { return exists(kDir + "tiny_model.safetensors") && exists(kDir + "tiny_case.safetensors"); }
bool have_lrf_fixtures() {
  return exists(kDir + "tiny_lrf_model.safetensors") && exists(kDir + "tiny_lrf_case.safetensors");
}

// Floats compared bit for bit (the frames come from the same C++ code on both sides).
bool same_bits(const std::vector<float>& a, const nn::Tensor& b) {
  return static_cast<std::int64_t>(a.size()) == b.numel() &&
         std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

// The engine's preprocessing of the fixture's raw clouds equals the fixture's pyramid (and its local frames, when
// the case has them) exactly.
void check_preprocessing(const Model& m, const nn::WeightsFile& c) {
  const int L = m.config().num_levels;
  for (const std::string side : {"src", "tgt"}) {
    const igasa::Pyramid mine = m.preprocess(cloud(c.tensor("input." + side + ".raw")));
    const igasa::Pyramid ref = fixture_pyramid(c, side, L);
    for (int l = 0; l < L; ++l) {
      const auto ul = static_cast<std::size_t>(l);
      ASSERT_EQ(mine.points[ul].size(), ref.points[ul].size()) << side << " level " << l;
      for (std::size_t i = 0; i < ref.points[ul].size(); ++i) ASSERT_EQ(mine.points[ul][i], ref.points[ul][i]);
      EXPECT_EQ(mine.conv[ul].idx, ref.conv[ul].idx) << side << " conv " << l;
      if (l + 1 < L) {
        EXPECT_EQ(mine.sub[ul].idx, ref.sub[ul].idx) << side << " sub " << l;
        EXPECT_EQ(mine.up[ul], ref.up[ul]) << side << " up " << l;
      }
    }
    const bool frames = c.has(side + ".conv_frames.0");
    EXPECT_EQ(frames, m.config().lrf());
    EXPECT_EQ(mine.has_frames(), m.config().lrf());
    if (!frames) continue;
    for (int l = 0; l < L; ++l) {
      const auto ul = static_cast<std::size_t>(l);
      EXPECT_TRUE(same_bits(mine.conv_frames[ul], c.tensor(side + ".conv_frames." + std::to_string(l))))
          << side << " conv_frames " << l;
      if (l + 1 < L) {
        EXPECT_TRUE(same_bits(mine.sub_frames[ul], c.tensor(side + ".sub_frames." + std::to_string(l))))
            << side << " sub_frames " << l;
      }
    }
  }
}
}  // namespace

TEST(Parity, PreprocessingIsIdentical) {
  if (!have_fixtures()) GTEST_SKIP() << "no parity fixtures in " << kDir;
  const auto m = Model::load(kDir + "tiny_model.safetensors");
  const auto c = nn::WeightsFile::open(kDir + "tiny_case.safetensors", nn::WeightsCheck{false});
  check_preprocessing(*m, c);
}

TEST(Parity, EveryStageMatchesPyTorch) {
  if (!have_fixtures()) GTEST_SKIP() << "no parity fixtures in " << kDir;
  const auto m = Model::load(kDir + "tiny_model.safetensors");
  const auto c = nn::WeightsFile::open(kDir + "tiny_case.safetensors", nn::WeightsCheck{false});
  ForwardOptions exact;  // the fixtures are computed with the literal GSE and RPE
  exact.exact_gse = exact.exact_rpe = true;
  const Comparison e = compare(*m, c, exact);
  print(e, "parity, exact GSE + exact RPE");
  EXPECT_GE(e.compared, 10);
  EXPECT_TRUE(e.all_within());
  const Comparison f = compare(*m, c, ForwardOptions());  // the engine's default: tables + folding
  print(f, "parity, GSE tables + RPE folding (engine default)");
  EXPECT_TRUE(f.all_within());
}

TEST(Parity, PerturbedWeightIsDetected) {
  if (!have_fixtures()) GTEST_SKIP() << "no parity fixtures in " << kDir;
  // Rewrite the model with one kernel weight of an early block nudged by 1e-3 (a realistic export bug: a wrong
  // element, a stale tensor): the backbone stages after it must leave the 1e-5 band.
  const auto f = nn::WeightsFile::open(kDir + "tiny_model.safetensors");
  std::vector<std::pair<std::string, nn::Tensor>> ts;
  for (const auto& info : f.tensors()) {
    nn::Tensor t = f.tensor(info.name);
    if (info.name == "backbone.enc1_1.kpconv.weight") t.data()[0] += 1e-3f;
    ts.emplace_back(info.name, std::move(t));
  }
  std::map<std::string, std::string> meta = f.metadata();
  meta.erase("igasa.data_crc32");
  const std::string path = std::string(IGASA_BINARY_DIR) + "/test_parity_perturbed.safetensors";
  nn::write_safetensors(path, ts, meta);
  const auto m = Model::load(path);
  const auto c = nn::WeightsFile::open(kDir + "tiny_case.safetensors", nn::WeightsCheck{false});
  ForwardOptions exact;
  exact.exact_gse = exact.exact_rpe = true;
  const Comparison r = compare(*m, c, exact);
  print(r, "parity with a perturbed weight (must fail)");
  EXPECT_FALSE(r.all_within());
  EXPECT_LE(r.err.at("src.E.0"), tolerance("src.E.0"));  // stages before the perturbed block still agree
  EXPECT_GT(r.err.at("src.E.1"), tolerance("src.E.1"));
}

// kpconv_frame "lrf" (MODEL_SPEC 2.5): the same pair through a model whose KPConvs work in local reference frames.
TEST(ParityLrf, PreprocessingAndFramesAreIdentical) {
  if (!have_lrf_fixtures()) GTEST_SKIP() << "no lrf parity fixtures in " << kDir;
  const auto m = Model::load(kDir + "tiny_lrf_model.safetensors");
  ASSERT_TRUE(m->config().lrf());
  const auto c = nn::WeightsFile::open(kDir + "tiny_lrf_case.safetensors", nn::WeightsCheck{false});
  check_preprocessing(*m, c);
}

TEST(ParityLrf, EveryStageMatchesPyTorch) {
  if (!have_lrf_fixtures()) GTEST_SKIP() << "no lrf parity fixtures in " << kDir;
  const auto m = Model::load(kDir + "tiny_lrf_model.safetensors");
  const auto c = nn::WeightsFile::open(kDir + "tiny_lrf_case.safetensors", nn::WeightsCheck{false});
  ForwardOptions exact;
  exact.exact_gse = exact.exact_rpe = true;
  const Comparison e = compare(*m, c, exact);
  print(e, "lrf parity, exact GSE + exact RPE");
  EXPECT_GE(e.compared, 10);
  EXPECT_TRUE(e.all_within());
  // The twin carries the overlap head: its probabilities are among the compared stages.
  ASSERT_TRUE(m->config().overlap_head);
  EXPECT_EQ(e.err.count("src.overlap"), 1u);
  EXPECT_EQ(e.err.count("tgt.overlap"), 1u);
  const Comparison f = compare(*m, c, ForwardOptions());
  print(f, "lrf parity, GSE tables + RPE folding (engine default)");
  EXPECT_TRUE(f.all_within());
  // The fixture's own pyramids with the frames stripped: forward_pyramids computes them (same result), and with
  // the frames of the wrong size it refuses.
  const int L = m->config().num_levels;
  const auto r = m->forward_pyramids(fixture_pyramid(c, "src", L), fixture_pyramid(c, "tgt", L));
  EXPECT_LE(scaled_err(r.src.phi, c.tensor("src.phi")), 1e-4);
  EXPECT_LE(scaled_err(r.tgt.delta, c.tensor("tgt.delta")), 1e-4);
  EXPECT_LE(scaled_err(r.tgt.overlap, c.tensor("tgt.overlap")), 1e-4);
  igasa::Pyramid bad = fixture_pyramid(c, "src", L);
  igasa::add_local_frames(bad, m->config().init_radius);
  bad.conv_frames[1].pop_back();
  EXPECT_THROW(m->forward_pyramids(bad, fixture_pyramid(c, "tgt", L)), igasa::InputError);
}

TEST(ParityLrf, GlobalWeightsOnTheLrfCaseDisagree) {
  // The frames matter: the lrf model's weights run with kpconv_frame "global" leave the 1e-5 band at E.0.
  if (!have_lrf_fixtures()) GTEST_SKIP() << "no lrf parity fixtures in " << kDir;
  const auto f = nn::WeightsFile::open(kDir + "tiny_lrf_model.safetensors");
  std::vector<std::pair<std::string, nn::Tensor>> ts;
  for (const auto& info : f.tensors()) ts.emplace_back(info.name, f.tensor(info.name));
  std::map<std::string, std::string> meta = f.metadata();
  meta.erase("igasa.data_crc32");
  igasa::model::ModelConfig cfg = igasa::model::ModelConfig::from_json(meta.at("igasa.model_config"));
  cfg.kpconv_frame = "global";
  meta["igasa.model_config"] = cfg.to_json();
  EXPECT_EQ(meta["igasa.model_config"].find("kpconv_frame"), std::string::npos);  // "global" is not written
  const std::string path = std::string(IGASA_BINARY_DIR) + "/test_parity_lrf_as_global.safetensors";
  nn::write_safetensors(path, ts, meta);
  const auto m = Model::load(path);
  const auto c = nn::WeightsFile::open(kDir + "tiny_lrf_case.safetensors", nn::WeightsCheck{false});
  const Comparison r = compare(*m, c, ForwardOptions());
  EXPECT_GT(r.err.at("src.E.0"), 1e-3);
}
