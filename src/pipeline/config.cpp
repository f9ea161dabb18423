#include "igasa/pipeline/config.hpp"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>

#include "igasa/core/errors.hpp"
#include "../core/shipped_file.hpp"

namespace igasa {

const char* to_string(FeatureMode m) {
  switch (m) {
    case FeatureMode::Fpfh: return "fpfh";
    case FeatureMode::Learned: return "learned";
    case FeatureMode::Hybrid: return "hybrid";
  }
  return "?";
}

FeatureMode parse_feature_mode(const std::string& s) {
  if (s == "fpfh") return FeatureMode::Fpfh;
  if (s == "learned") return FeatureMode::Learned;
  if (s == "hybrid") return FeatureMode::Hybrid;
  throw ConfigError("features must be fpfh, learned or hybrid, got '" + s + "'");
}

double RegistrationConfig::input_scale() const {
  if (units == "m") return 1.0;
  if (units == "cm") return 0.01;
  if (units == "mm") return 0.001;
  throw ConfigError("units must be m, cm or mm, got '" + units + "'");
}

namespace {

void require(bool ok, const std::string& what) {
  if (!ok) throw ConfigError("invalid config value: " + what);
}

/// One table drives parse, dump and validation, so a key cannot exist in one and not the other.
struct Field {
  std::function<void(const YAML::Node&, RegistrationConfig&)> read;
  std::function<void(YAML::Emitter&, const RegistrationConfig&)> write;
};

template <typename T>
Field field(T RegistrationConfig::*m) {
  return {[m](const YAML::Node& n, RegistrationConfig& c) { c.*m = n.as<T>(); },
          [m](YAML::Emitter& e, const RegistrationConfig& c) { e << c.*m; }};
}
template <typename S, typename T>
Field field(S RegistrationConfig::*s, T S::*m) {
  return {[s, m](const YAML::Node& n, RegistrationConfig& c) { (c.*s).*m = n.as<T>(); },
          [s, m](YAML::Emitter& e, const RegistrationConfig& c) { e << (c.*s).*m; }};
}

using Section = std::vector<std::pair<std::string, Field>>;

const std::vector<std::pair<std::string, Section>>& schema() {
  static const std::vector<std::pair<std::string, Section>> s = {
      {"", {{"units", field(&RegistrationConfig::units)},
            {"voxel_size", field(&RegistrationConfig::voxel_size)},
            {"features",
             {[](const YAML::Node& n, RegistrationConfig& c) { c.features = parse_feature_mode(n.as<std::string>()); },
              [](YAML::Emitter& e, const RegistrationConfig& c) { e << to_string(c.features); }}},
            {"weights", field(&RegistrationConfig::weights)},
            {"num_threads", field(&RegistrationConfig::num_threads)},
            {"seed", field(&RegistrationConfig::seed)},
            {"allow_geometry_override", field(&RegistrationConfig::allow_geometry_override)},
            {"hybrid_fallback", field(&RegistrationConfig::hybrid_fallback)}}},
      {"fpfh", {{"normal_radius_factor", field(&RegistrationConfig::fpfh, &FpfhConfig::normal_radius_factor)},
                {"feature_radius_factor", field(&RegistrationConfig::fpfh, &FpfhConfig::feature_radius_factor)},
                {"matching", field(&RegistrationConfig::fpfh, &FpfhConfig::matching)},
                {"ratio", field(&RegistrationConfig::fpfh, &FpfhConfig::ratio)},
                {"max_candidates", field(&RegistrationConfig::fpfh, &FpfhConfig::max_candidates)}}},
      {"learned", {{"coarse_topk", field(&RegistrationConfig::learned, &LearnedConfig::coarse_topk)},
                   {"coarse_temperature", field(&RegistrationConfig::learned, &LearnedConfig::coarse_temperature)},
                   {"overlap_threshold", field(&RegistrationConfig::learned, &LearnedConfig::overlap_threshold)},
                   {"first_pass_superpoints",
                    field(&RegistrationConfig::learned, &LearnedConfig::first_pass_superpoints)},
                   {"coarse_pass_factor", field(&RegistrationConfig::learned, &LearnedConfig::coarse_pass_factor)},
                   {"ensemble", field(&RegistrationConfig::learned, &LearnedConfig::ensemble)},
                   {"ensemble_pass", field(&RegistrationConfig::learned, &LearnedConfig::ensemble_pass)}}},
      {"consistency",
       {{"sigma_factor", field(&RegistrationConfig::consistency, &ConsistencyConfig::sigma_factor)},
        {"inlier_factor", field(&RegistrationConfig::consistency, &ConsistencyConfig::inlier_factor)},
        {"num_seeds", field(&RegistrationConfig::consistency, &ConsistencyConfig::num_seeds)},
        {"seed_k", field(&RegistrationConfig::consistency, &ConsistencyConfig::seed_k)},
        {"nms_radius_factor", field(&RegistrationConfig::consistency, &ConsistencyConfig::nms_radius_factor)},
        {"max_candidates", field(&RegistrationConfig::consistency, &ConsistencyConfig::max_candidates)},
        {"top_k", field(&RegistrationConfig::consistency, &ConsistencyConfig::top_k)},
        {"min_sgeo", field(&RegistrationConfig::consistency, &ConsistencyConfig::min_sgeo)}}},
      {"igar", {{"iterations", field(&RegistrationConfig::igar, &IgarConfig::iterations)},
                {"sigma_factor", field(&RegistrationConfig::igar, &IgarConfig::sigma_factor)},
                {"tau_factor", field(&RegistrationConfig::igar, &IgarConfig::tau_factor)},
                {"epsilon", field(&RegistrationConfig::igar, &IgarConfig::epsilon)},
                {"use_prior_weights", field(&RegistrationConfig::igar, &IgarConfig::use_prior_weights)}}},
      {"icp", {{"enabled", field(&RegistrationConfig::icp, &IcpConfig::enabled)},
               {"iterations", field(&RegistrationConfig::icp, &IcpConfig::iterations)},
               {"max_distance_factor", field(&RegistrationConfig::icp, &IcpConfig::max_distance_factor)},
               {"epsilon", field(&RegistrationConfig::icp, &IcpConfig::epsilon)}}},
      {"validation",
       {{"min_inliers", field(&RegistrationConfig::validation, &ValidationConfig::min_inliers)},
        {"min_inlier_ratio", field(&RegistrationConfig::validation, &ValidationConfig::min_inlier_ratio)},
        {"inlier_factor", field(&RegistrationConfig::validation, &ValidationConfig::inlier_factor)},
        {"min_uniqueness", field(&RegistrationConfig::validation, &ValidationConfig::min_uniqueness)},
        {"min_information_eigenvalue",
         field(&RegistrationConfig::validation, &ValidationConfig::min_information_eigenvalue)},
        {"verify_half_turns", field(&RegistrationConfig::validation, &ValidationConfig::verify_half_turns)},
        {"half_turn_below_ratio",
         field(&RegistrationConfig::validation, &ValidationConfig::half_turn_below_ratio)},
        {"precision_factor", field(&RegistrationConfig::validation, &ValidationConfig::precision_factor)},
        {"min_precision_ratio", field(&RegistrationConfig::validation, &ValidationConfig::min_precision_ratio)},
        {"verify_symmetry", field(&RegistrationConfig::validation, &ValidationConfig::verify_symmetry)},
        {"max_symmetry_ratio", field(&RegistrationConfig::validation, &ValidationConfig::max_symmetry_ratio)},
        {"max_refit_ratio", field(&RegistrationConfig::validation, &ValidationConfig::max_refit_ratio)},
        {"verify_slides", field(&RegistrationConfig::validation, &ValidationConfig::verify_slides)},
        {"max_slide_ratio", field(&RegistrationConfig::validation, &ValidationConfig::max_slide_ratio)}}},
      {"limits", {{"max_input_points", field(&RegistrationConfig::limits, &LimitsConfig::max_input_points)},
                  {"max_voxel_points", field(&RegistrationConfig::limits, &LimitsConfig::max_voxel_points)},
                  {"max_memory_mb", field(&RegistrationConfig::limits, &LimitsConfig::max_memory_mb)},
                  {"learned_max_superpoints",
                   field(&RegistrationConfig::limits, &LimitsConfig::learned_max_superpoints)}}},
  };
  return s;
}

const Field* find_field(const Section& sec, const std::string& key) {
  for (const auto& kv : sec)
    if (kv.first == key) return &kv.second;
  return nullptr;
}

const Section* find_section(const std::string& name) {
  for (const auto& kv : schema())
    if (kv.first == name) return &kv.second;
  return nullptr;
}

void read_key(const Field& f, const YAML::Node& v, RegistrationConfig& c, const std::string& path) {
  if (!v.IsScalar()) throw ConfigError("config key '" + path + "' must be a scalar");
  try {
    f.read(v, c);
  } catch (const YAML::Exception&) {
    throw ConfigError("config key '" + path + "' has a value of the wrong type: '" + v.Scalar() + "'");
  }
}

}  // namespace

void RegistrationConfig::validate() const {
  (void)input_scale();
  require(std::isfinite(voxel_size) && voxel_size >= 0.0, "voxel_size must be >= 0 (m)");
  // Upper bounds keep a typo (an extra digit or two) from starting 10^6 threads or an endless refinement loop.
  require(num_threads >= 0 && num_threads <= 1024, "num_threads must be in [0, 1024]");
  // FPFH costs grow with the square of its radius: 50 voxels is already minutes on a large cloud.
  require(fpfh.normal_radius_factor > 0 && fpfh.feature_radius_factor > 0 && fpfh.normal_radius_factor <= 50 &&
              fpfh.feature_radius_factor <= 50,
          "fpfh radius factors must be in (0, 50] voxels");
  require(fpfh.matching == "mutual" || fpfh.matching == "forward" || fpfh.matching == "union",
          "fpfh.matching must be mutual, forward or union");
  require(fpfh.ratio > 0 && fpfh.ratio <= 1.0, "fpfh.ratio must be in (0, 1]");
  require(fpfh.max_candidates >= 3, "fpfh.max_candidates must be >= 3");
  require(learned.coarse_topk >= 0 && learned.coarse_topk <= 1000000, "learned.coarse_topk must be in [0, 1e6]");
  require(std::isfinite(learned.coarse_temperature) && learned.coarse_temperature > 0 &&
              learned.coarse_temperature <= 10,
          "learned.coarse_temperature must be in (0, 10]");
  require(std::isfinite(learned.overlap_threshold) && learned.overlap_threshold >= 0 &&
              learned.overlap_threshold <= 1,
          "learned.overlap_threshold must be in [0, 1]");
  require(learned.first_pass_superpoints == 0 || (learned.first_pass_superpoints >= 16 &&
                                                  learned.first_pass_superpoints <= 1000000),
          "learned.first_pass_superpoints must be 0 (off) or in [16, 1e6]");
  require(learned.coarse_pass_factor == 0 || (learned.coarse_pass_factor > 1 && learned.coarse_pass_factor <= 16),
          "learned.coarse_pass_factor must be 0 (off) or in (1, 16]");
  require(learned.ensemble >= 0 && learned.ensemble <= 16, "learned.ensemble must be in [0, 16]");
  require(learned.ensemble_pass >= 0 && learned.ensemble_pass <= 16, "learned.ensemble_pass must be in [0, 16]");
  require(consistency.sigma_factor > 0 && consistency.inlier_factor > 0, "consistency factors must be > 0");
  require(consistency.num_seeds >= 1 && consistency.seed_k >= 2, "consistency.num_seeds >= 1 and seed_k >= 2");
  require(consistency.max_candidates >= 3 && consistency.max_candidates <= 50000,
          "consistency.max_candidates must be in [3, 50000]");
  require(consistency.top_k >= 3, "consistency.top_k must be >= 3");
  require(consistency.min_sgeo >= 0 && consistency.min_sgeo <= 1, "consistency.min_sgeo must be in [0, 1]");
  require(igar.iterations >= 1 && igar.iterations <= 1000, "igar.iterations must be in [1, 1000]");
  require(igar.sigma_factor > 0 && igar.tau_factor > 0 && igar.epsilon > 0, "igar factors must be > 0");
  require(icp.iterations >= 0 && icp.iterations <= 1000 && icp.max_distance_factor > 0,
          "icp.iterations must be in [0, 1000] and icp.max_distance_factor > 0");
  require(std::isfinite(icp.epsilon) && icp.epsilon >= 0, "icp.epsilon must be >= 0");
  require(validation.min_inliers >= 3, "validation.min_inliers must be >= 3");
  require(validation.min_inlier_ratio >= 0 && validation.min_inlier_ratio <= 1,
          "validation.min_inlier_ratio must be in [0, 1]");
  require(validation.inlier_factor > 0, "validation.inlier_factor must be > 0");
  require(validation.min_uniqueness >= 1.0, "validation.min_uniqueness must be >= 1");
  require(validation.half_turn_below_ratio >= 0 && validation.half_turn_below_ratio <= 1,
          "validation.half_turn_below_ratio must be in [0, 1]");
  require(validation.precision_factor > 0, "validation.precision_factor must be > 0");
  require(validation.min_precision_ratio >= 1.0, "validation.min_precision_ratio must be >= 1");
  require(validation.max_symmetry_ratio > 0 && validation.max_symmetry_ratio <= 1.0,
          "validation.max_symmetry_ratio must be in (0, 1]");
  require(validation.max_refit_ratio > 0, "validation.max_refit_ratio must be > 0");
  require(validation.max_slide_ratio > 0 && validation.max_slide_ratio <= 10.0,
          "validation.max_slide_ratio must be in (0, 10]");
  require(limits.max_input_points > 0 && limits.max_voxel_points > 0 && limits.max_memory_mb > 0,
          "limits must be > 0");
  require(limits.learned_max_superpoints >= 0, "limits.learned_max_superpoints must be >= 0 (0 = no crop)");
}

namespace {
RegistrationConfig parse_root(const YAML::Node& root, const RegistrationConfig& base);
}  // namespace

RegistrationConfig parse_config(const std::string& yaml_text, const RegistrationConfig& base) {
  try {
    return parse_root(YAML::Load(yaml_text), base);
  } catch (const YAML::Exception& e) {
    // Anything yaml-cpp throws (syntax, recursion depth, a conversion not handled below) is a config error.
    throw ConfigError(std::string("config is not valid YAML: ") + e.what());
  }
}

namespace {
RegistrationConfig parse_root(const YAML::Node& root, const RegistrationConfig& base) {
  RegistrationConfig c = base;
  if (root.IsNull()) return c;
  if (!root.IsMap()) throw ConfigError("config must be a YAML mapping of keys");
  // A key that is itself a list or map ("? [a, b]") has no string form; yaml-cpp would throw its own exception.
  auto key_of = [](const YAML::Node& k, const std::string& parent) {
    if (!k.IsScalar())
      throw ConfigError("config keys must be plain names" + (parent.empty() ? "" : " (in '" + parent + "')"));
    return k.Scalar();
  };
  // yaml-cpp keeps every duplicate key of a mapping and the last one read would win silently: an edited copy of
  // a preset with a key added above the old one would not do what it says.
  std::set<std::string> seen;
  auto once = [&seen](const std::string& path) {
    if (!seen.insert(path).second) throw ConfigError("config key '" + path + "' appears more than once");
  };
  const Section& top = *find_section("");
  for (const auto& kv : root) {
    const std::string key = key_of(kv.first, "");
    once(key);
    if (const Field* f = find_field(top, key)) {
      read_key(*f, kv.second, c, key);
      continue;
    }
    const Section* sec = key.empty() ? nullptr : find_section(key);
    if (!sec) throw ConfigError("unknown config key '" + key + "'");
    if (kv.second.IsNull()) continue;
    if (!kv.second.IsMap()) throw ConfigError("config key '" + key + "' must be a mapping");
    for (const auto& sub : kv.second) {
      const std::string name = key_of(sub.first, key);
      once(key + "." + name);
      const Field* f = find_field(*sec, name);
      if (!f) throw ConfigError("unknown config key '" + key + "." + name + "'");
      read_key(*f, sub.second, c, key + "." + name);
    }
  }
  c.validate();
  return c;
}
}  // namespace

std::string shipped_config_path(const std::string& name) {
  const bool has_ext = name.size() >= 5 && name.compare(name.size() - 5, 5, ".yaml") == 0;
  const std::string file = has_ext ? name : name + ".yaml";
  return detail::shipped_file_path("IGASA_CONFIG_DIR", IGASA_INSTALL_CONFIG_DIR, IGASA_SOURCE_CONFIG_DIR, file);
}

RegistrationConfig load_config(const std::string& yaml_path_or_preset) {
  std::string yaml_path = yaml_path_or_preset;
  std::ifstream in(yaml_path);
  // A bare name that is not a file here is a shipped preset ("object", "indoor_rgbd.yaml").
  if (!in && yaml_path.find('/') == std::string::npos) {
    yaml_path = shipped_config_path(yaml_path_or_preset);
    in.open(yaml_path);
    if (!in)
      throw ConfigError("cannot open config file '" + yaml_path_or_preset + "' (nor the shipped preset '" + yaml_path +
                        "')");
  }
  if (!in) throw ConfigError("cannot open config file '" + yaml_path + "'");
  std::stringstream ss;
  ss << in.rdbuf();
  try {
    return parse_config(ss.str());
  } catch (const ConfigError& e) {
    throw ConfigError(yaml_path + ": " + e.what());
  }
}

std::string dump_config(const RegistrationConfig& cfg) {
  YAML::Emitter e;
  e.SetDoublePrecision(15);
  e << YAML::BeginMap;
  for (const auto& sec : schema()) {
    if (!sec.first.empty()) e << YAML::Key << sec.first << YAML::Value << YAML::BeginMap;
    for (const auto& kv : sec.second) {
      e << YAML::Key << kv.first << YAML::Value;
      kv.second.write(e, cfg);
    }
    if (!sec.first.empty()) e << YAML::EndMap;
  }
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

}  // namespace igasa
