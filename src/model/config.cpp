// ModelConfig: JSON parsing (strict: unknown keys are errors) and validation.
#include "igasa/model/config.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdint>
#include <limits>
#include <set>

#include "igasa/core/errors.hpp"

namespace igasa {
namespace model {

namespace {
using json = nlohmann::json;

const char* const kKeys[] = {"arch", "voxel_size", "num_levels", "minor_level", "kernel_size", "init_radius",
                             "init_sigma", "neighbor_limits", "input_dim", "init_dim", "hidden_dim", "num_heads",
                             "num_blocks", "sigma_d", "sigma_a", "angle_k", "sgira_sigma", "saiga_alpha_init",
                             "coarse_dim", "fine_dim", "igar_sigma", "igar_tau", "max_points"};

[[noreturn]] void bad(const std::string& what) { throw ConfigError("igasa.model_config: " + what); }

/// An int from a JSON number, range-checked first (a cast of 1e30 to int is undefined behaviour).
bool as_int(const json& v, int* out) {
  double d = 0;
  if (v.is_number_unsigned()) d = static_cast<double>(v.get<std::uint64_t>());
  else if (v.is_number_integer()) d = static_cast<double>(v.get<std::int64_t>());
  // Python may write 2.0 for an int-valued float; accept exact integers only.
  else if (v.is_number_float()) d = v.get<double>();
  else return false;
  if (!(std::floor(d) == d && d >= std::numeric_limits<int>::min() && d <= std::numeric_limits<int>::max()))
    return false;
  *out = static_cast<int>(d);
  return true;
}

int get_int(const json& j, const char* key) {
  int i = 0;
  if (!as_int(j.at(key), &i)) bad(std::string("key '") + key + "' must be an integer (in int range)");
  return i;
}

double get_num(const json& j, const char* key) {
  const json& v = j.at(key);
  if (!v.is_number()) bad(std::string("key '") + key + "' must be a number");
  return v.get<double>();
}
}  // namespace

double ModelConfig::voxel(int l) const { return voxel_size * std::ldexp(1.0, l); }
double ModelConfig::radius(int l) const { return init_radius * std::ldexp(1.0, l); }
double ModelConfig::sigma(int l) const { return init_sigma * std::ldexp(1.0, l); }

ModelConfig ModelConfig::from_json(const std::string& text) {
  json j;
  try {
    j = json::parse(text);
  } catch (const std::exception& e) {
    bad(std::string("not valid JSON (") + e.what() + ")");
  }
  if (!j.is_object()) bad("not a JSON object");
  std::set<std::string> known(std::begin(kKeys), std::end(kKeys));
  known.insert("kpconv_frame");  // optional (MODEL_SPEC 1): absent = "global"
  known.insert("overlap_head");  // optional (MODEL_SPEC 1): absent = false
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!known.count(it.key())) bad("unknown key '" + it.key() + "'");
  for (const char* k : kKeys)
    if (!j.contains(k)) bad(std::string("missing key '") + k + "'");
  ModelConfig c;
  if (!j["arch"].is_string()) bad("key 'arch' must be a string");
  c.arch = j["arch"].get<std::string>();
  c.voxel_size = get_num(j, "voxel_size");
  c.num_levels = get_int(j, "num_levels");
  c.minor_level = get_int(j, "minor_level");
  c.kernel_size = get_int(j, "kernel_size");
  c.init_radius = get_num(j, "init_radius");
  c.init_sigma = get_num(j, "init_sigma");
  if (!j["neighbor_limits"].is_array()) bad("key 'neighbor_limits' must be a list");
  c.neighbor_limits.clear();
  for (const auto& v : j["neighbor_limits"]) {
    int h = 0;
    if (!v.is_number_integer() || !as_int(v, &h)) bad("neighbor_limits entries must be integers");
    c.neighbor_limits.push_back(h);
  }
  c.input_dim = get_int(j, "input_dim");
  c.init_dim = get_int(j, "init_dim");
  c.hidden_dim = get_int(j, "hidden_dim");
  c.num_heads = get_int(j, "num_heads");
  c.num_blocks = get_int(j, "num_blocks");
  c.sigma_d = get_num(j, "sigma_d");
  c.sigma_a = get_num(j, "sigma_a");
  c.angle_k = get_int(j, "angle_k");
  c.sgira_sigma = get_num(j, "sgira_sigma");
  c.saiga_alpha_init = get_num(j, "saiga_alpha_init");
  c.coarse_dim = get_int(j, "coarse_dim");
  c.fine_dim = get_int(j, "fine_dim");
  c.igar_sigma = get_num(j, "igar_sigma");
  c.igar_tau = get_num(j, "igar_tau");
  c.max_points = get_int(j, "max_points");
  if (j.contains("kpconv_frame")) {
    if (!j["kpconv_frame"].is_string()) bad("key 'kpconv_frame' must be a string");
    c.kpconv_frame = j["kpconv_frame"].get<std::string>();
  }
  if (j.contains("overlap_head")) {
    if (!j["overlap_head"].is_boolean()) bad("key 'overlap_head' must be true or false");
    c.overlap_head = j["overlap_head"].get<bool>();
  }
  c.validate();
  return c;
}

std::string ModelConfig::to_json() const {
  json j = json::object();
  j["arch"] = arch;
  j["voxel_size"] = voxel_size;
  j["num_levels"] = num_levels;
  j["minor_level"] = minor_level;
  j["kernel_size"] = kernel_size;
  j["init_radius"] = init_radius;
  j["init_sigma"] = init_sigma;
  j["neighbor_limits"] = neighbor_limits;
  j["input_dim"] = input_dim;
  j["init_dim"] = init_dim;
  j["hidden_dim"] = hidden_dim;
  j["num_heads"] = num_heads;
  j["num_blocks"] = num_blocks;
  j["sigma_d"] = sigma_d;
  j["sigma_a"] = sigma_a;
  j["angle_k"] = angle_k;
  j["sgira_sigma"] = sgira_sigma;
  j["saiga_alpha_init"] = saiga_alpha_init;
  j["coarse_dim"] = coarse_dim;
  j["fine_dim"] = fine_dim;
  j["igar_sigma"] = igar_sigma;
  j["igar_tau"] = igar_tau;
  j["max_points"] = max_points;
  if (kpconv_frame != "global") j["kpconv_frame"] = kpconv_frame;
  if (overlap_head) j["overlap_head"] = true;
  return j.dump();
}

void ModelConfig::validate() const {
  if (arch != "igasa-v1") bad("arch is '" + arch + "', this engine runs 'igasa-v1'");
  if (kpconv_frame != "global" && kpconv_frame != "lrf")
    bad("kpconv_frame is '" + kpconv_frame + "', expected 'global' or 'lrf'");
  if (num_levels < 3 || num_levels > 8) bad("num_levels must be in [3, 8]");
  if (minor_level < 1 || minor_level > num_levels - 2) bad("minor_level must be in [1, num_levels - 2]");
  if (static_cast<int>(neighbor_limits.size()) != num_levels) bad("neighbor_limits needs num_levels entries");
  for (int h : neighbor_limits)
    if (h < 1 || h > 1024) bad("neighbor_limits entries must be in [1, 1024]");
  if (!(voxel_size > 0) || !(init_radius > 0) || !(init_sigma > 0) || !(sigma_d > 0) || !(sigma_a > 0) ||
      !(sgira_sigma > 0))
    bad("voxel_size, init_radius, init_sigma, sigma_d, sigma_a and sgira_sigma must be > 0");
  // JSON overflow gives inf, and these become floats: keep them finite and physical. sigma_a also sizes the GSE
  // angle table (180 / sigma_a * 32 rows), so a tiny one would be a memory bomb in a weights file.
  for (double x : {voxel_size, init_radius, init_sigma, sigma_d, sigma_a, sgira_sigma, saiga_alpha_init, igar_sigma,
                   igar_tau})
    if (!(std::abs(x) <= 1e6)) bad("sizes and scales must be finite and at most 1e6");
  if (sigma_a < 0.1 || sigma_a > 180.0) bad("sigma_a must be in [0.1, 180] degrees");
  if (kernel_size < 1 || input_dim < 1 || init_dim < 2 || init_dim % 2 || init_dim > 4096)
    bad("kernel_size, input_dim must be >= 1 and init_dim even in [2, 4096]");
  if (hidden_dim < 2 || hidden_dim % 2 || num_heads < 1 || hidden_dim % num_heads)
    bad("hidden_dim must be even and divisible by num_heads");
  if (num_blocks < 0 || angle_k < 0 || coarse_dim < 1 || fine_dim < 1 || max_points < 0)
    bad("num_blocks, angle_k, max_points must be >= 0 and coarse_dim, fine_dim >= 1");
  // The list of expected tensors is built from these before the file is compared with it: bound its length.
  if (num_blocks > 64 || kernel_size > 1024) bad("num_blocks must be <= 64 and kernel_size <= 1024");
  std::vector<int> ch{init_dim};
  for (int l = 0; l < num_levels; ++l) {
    ch.push_back(width(l));
    ch.push_back(width(l) / 4);
  }
  for (int c : ch) {
    const int g = c < 32 ? c : 32;
    if (c < 1 || c % g) bad("channel count " + std::to_string(c) + " is not divisible by its GroupNorm groups");
  }
}

}  // namespace model
}  // namespace igasa
