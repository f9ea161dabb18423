// YAML configuration: defaults, round trip, unknown keys, wrong types, shipped files.
#include <gtest/gtest.h>

#include <fstream>

#include "igasa/core/errors.hpp"
#include "igasa/pipeline/config.hpp"
#include "igasa/pipeline/learned_source.hpp"

using namespace igasa;

TEST(Config, DumpThenParseRoundTrips) {
  RegistrationConfig c;
  c.voxel_size = 0.3;
  c.units = "mm";
  c.features = FeatureMode::Hybrid;
  c.igar.iterations = 7;
  c.fpfh.matching = "mutual";
  const RegistrationConfig d = parse_config(dump_config(c));
  EXPECT_DOUBLE_EQ(d.voxel_size, 0.3);
  EXPECT_EQ(d.units, "mm");
  EXPECT_EQ(d.features, FeatureMode::Hybrid);
  EXPECT_EQ(d.igar.iterations, 7);
  EXPECT_EQ(d.fpfh.matching, "mutual");
  EXPECT_EQ(dump_config(d), dump_config(c));
}

namespace {

// The ConfigError message of parsing @p yaml ("(no error)" when it parses).
std::string config_error(const std::string& yaml) {
  try {
    parse_config(yaml);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "(no error)";
}

}  // namespace

TEST(Config, UnknownKeyIsAnErrorNamingTheKey) {
  const std::string e = config_error("igar:\n  itrations: 5\n");
  EXPECT_NE(e.find("igar.itrations"), std::string::npos) << e;
  EXPECT_THROW(parse_config("voxel: 0.05\n"), ConfigError);
  EXPECT_THROW(parse_config("nonsense:\n  a: 1\n"), ConfigError);
}

// yaml-cpp would let the last of two equal keys win without a word.
TEST(Config, ARepeatedKeyIsAnErrorNamingIt) {
  const std::string e = config_error("learned:\n  ensemble_pass: 8\n  ensemble_pass: 4\n");
  EXPECT_NE(e.find("learned.ensemble_pass"), std::string::npos) << e;
  EXPECT_THROW(parse_config("voxel_size: 0.05\nvoxel_size: 0.1\n"), ConfigError);
  EXPECT_THROW(parse_config("igar:\n  iterations: 5\nigar:\n  sigma_factor: 1.0\n"), ConfigError);
  EXPECT_NO_THROW(parse_config("igar:\n  iterations: 5\nicp:\n  enabled: true\n"));
}

TEST(Config, WrongTypesAndRangesAreErrors) {
  EXPECT_THROW(parse_config("voxel_size: abc\n"), ConfigError);
  EXPECT_THROW(parse_config("limits:\n  learned_max_superpoints: -1\n"), ConfigError);
  EXPECT_EQ(parse_config("limits:\n  learned_max_superpoints: 0\n").limits.learned_max_superpoints, 0);
  EXPECT_THROW(parse_config("voxel_size: -1\n"), ConfigError);
  EXPECT_THROW(parse_config("units: inch\n"), ConfigError);
  EXPECT_THROW(parse_config("features: magic\n"), ConfigError);
  EXPECT_THROW(parse_config("igar: 5\n"), ConfigError);
  EXPECT_THROW(parse_config("igar:\n  iterations: [1, 2]\n"), ConfigError);
  EXPECT_THROW(parse_config("[1, 2, 3]\n"), ConfigError);
  EXPECT_THROW(parse_config("a: [unclosed\n"), ConfigError);
  EXPECT_THROW(parse_config("validation:\n  precision_factor: 0\n"), ConfigError);
  EXPECT_THROW(parse_config("validation:\n  min_precision_ratio: 0.5\n"), ConfigError);
  EXPECT_FALSE(parse_config("validation:\n  verify_half_turns: false\n").validation.verify_half_turns);
  EXPECT_TRUE(parse_config("validation:\n  verify_symmetry: true\n").validation.verify_symmetry);
  EXPECT_EQ(parse_config("validation:\n  half_turn_below_ratio: 0\n").validation.half_turn_below_ratio, 0.0);
  EXPECT_THROW(parse_config("validation:\n  half_turn_below_ratio: -0.1\n"), ConfigError);
  EXPECT_THROW(parse_config("validation:\n  half_turn_below_ratio: 1.5\n"), ConfigError);
  EXPECT_THROW(parse_config("validation:\n  max_symmetry_ratio: 0\n"), ConfigError);
  EXPECT_THROW(parse_config("validation:\n  max_symmetry_ratio: 1.5\n"), ConfigError);
  EXPECT_THROW(parse_config("validation:\n  max_refit_ratio: 0\n"), ConfigError);
  EXPECT_FALSE(parse_config("validation:\n  verify_slides: false\n").validation.verify_slides);
  EXPECT_EQ(parse_config("validation:\n  max_slide_ratio: 1.2\n").validation.max_slide_ratio, 1.2);
  EXPECT_THROW(parse_config("validation:\n  max_slide_ratio: 0\n"), ConfigError);
}

TEST(Config, EmptyTextKeepsDefaults) {
  EXPECT_EQ(dump_config(parse_config("")), dump_config(RegistrationConfig{}));
}

TEST(Config, InputScale) {
  RegistrationConfig c;
  EXPECT_DOUBLE_EQ(c.input_scale(), 1.0);
  c.units = "mm";
  EXPECT_DOUBLE_EQ(c.input_scale(), 0.001);
  c.units = "cm";
  EXPECT_DOUBLE_EQ(c.input_scale(), 0.01);
}

TEST(Config, ShippedConfigsLoad) {
  for (const char* f : {"indoor_rgbd.yaml", "outdoor_lidar.yaml", "object.yaml"}) {
    const std::string path = std::string(IGASA_SOURCE_DIR) + "/config/" + f;
    EXPECT_NO_THROW(load_config(path)) << path;
  }
  EXPECT_DOUBLE_EQ(load_config(std::string(IGASA_SOURCE_DIR) + "/config/outdoor_lidar.yaml").voxel_size, 0.3);
  EXPECT_THROW(load_config("/nonexistent/config.yaml"), ConfigError);
}

// Shipped configs name their weights by bare file name; they must resolve to the shipped folder, not the cwd.
TEST(Config, BareWeightsNameResolvesToTheShippedFolder) {
  const std::string def = default_weights_path();
  ASSERT_NE(def.rfind('/'), std::string::npos);
  const std::string dir = def.substr(0, def.rfind('/') + 1);
  EXPECT_EQ(resolve_weights_path(""), def);
  EXPECT_EQ(resolve_weights_path("igasa_outdoor.safetensors"), dir + "igasa_outdoor.safetensors");
  EXPECT_EQ(resolve_weights_path("./mine.safetensors"), "./mine.safetensors");
  EXPECT_EQ(resolve_weights_path("/abs/w.safetensors"), "/abs/w.safetensors");
  // No file named: the shipped model trained nearest to the voxel (the indoor file below the split).
  EXPECT_EQ(def, dir + "igasa_indoor.safetensors");
  EXPECT_EQ(resolve_weights_path("", 0.05), dir + "igasa_indoor.safetensors");
  EXPECT_EQ(resolve_weights_path("", 0.1), dir + "igasa_indoor.safetensors");
  EXPECT_EQ(resolve_weights_path("", 0.3), dir + "igasa_outdoor.safetensors");
  EXPECT_EQ(resolve_weights_path("mine.safetensors", 0.3), dir + "mine.safetensors");
}

// Every shipped config names a weights file that ships (a renamed or new file must not leave a config behind).
TEST(Config, ShippedConfigsNameShippedWeights) {
  for (const char* f : {"indoor_rgbd.yaml", "outdoor_lidar.yaml", "object.yaml"}) {
    const RegistrationConfig c = load_config(std::string(IGASA_SOURCE_DIR) + "/config/" + f);
    const std::string w = resolve_weights_path(c.weights, c.voxel_size);
    EXPECT_TRUE(std::ifstream(w).good()) << f << " names " << w;
  }
}

// `--config object` (no path) loads the shipped preset, the same file as its full path; a missing preset names both.
TEST(Config, BarePresetNameLoadsTheShippedFile) {
  const RegistrationConfig by_name = load_config("object");
  const RegistrationConfig by_path = load_config(std::string(IGASA_SOURCE_DIR) + "/config/object.yaml");
  EXPECT_EQ(dump_config(by_name), dump_config(by_path));
  EXPECT_TRUE(by_name.validation.verify_symmetry);
  EXPECT_DOUBLE_EQ(load_config("outdoor_lidar.yaml").voxel_size, 0.3);
  EXPECT_EQ(shipped_config_path("object"), shipped_config_path("object.yaml"));
  try {
    load_config("no_such_preset");
    FAIL() << "a missing preset must throw";
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("no_such_preset"), std::string::npos) << msg;
    EXPECT_NE(msg.find("no_such_preset.yaml"), std::string::npos) << msg;
  }
}
