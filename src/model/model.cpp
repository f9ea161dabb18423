// Model: loading (config from metadata, expected tensors, shape checks), preprocessing, caps and memory estimate.
#include "igasa/model/model.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "igasa/pipeline/search.hpp"

namespace igasa {
namespace model {

namespace {
using nn::ExpectedTensor;
using Dims = std::vector<std::int64_t>;

void add_linear(std::vector<ExpectedTensor>& e, const std::string& p, std::int64_t in, std::int64_t out) {
  e.push_back({p + ".weight", {out, in}});
  e.push_back({p + ".bias", {out}});
}
void add_norm(std::vector<ExpectedTensor>& e, const std::string& p, std::int64_t c) {
  e.push_back({p + ".weight", {c}});
  e.push_back({p + ".bias", {c}});
}
void add_unary(std::vector<ExpectedTensor>& e, const std::string& p, std::int64_t in, std::int64_t out) {
  add_linear(e, p + ".linear", in, out);
  add_norm(e, p + ".norm", out);
}
void add_kpconv(std::vector<ExpectedTensor>& e, const std::string& p, std::int64_t K, std::int64_t a,
                std::int64_t b) {
  e.push_back({p + ".kpconv.weight", {K, a, b}});
  e.push_back({p + ".kpconv.bias", {b}});
  e.push_back({p + ".kpconv.kernel_points", {K, 3}});
  add_norm(e, p + ".norm", b);
}
void add_res(std::vector<ExpectedTensor>& e, const std::string& p, std::int64_t K, std::int64_t a, std::int64_t b) {
  const std::int64_t m = b / 4;
  if (a != m) add_unary(e, p + ".unary1", a, m);
  add_kpconv(e, p, K, m, m);
  add_unary(e, p + ".unary2", m, b);
  if (a != b) add_unary(e, p + ".shortcut", a, b);
}
void add_qkvo(std::vector<ExpectedTensor>& e, const std::string& p, std::int64_t d) {
  for (const char* n : {".q", ".k", ".v", ".o"}) add_linear(e, p + n, d, d);
  add_norm(e, p + ".norm", d);
}
void add_ffn(std::vector<ExpectedTensor>& e, const std::string& p, std::int64_t d) {
  add_linear(e, p + ".fc1", d, 2 * d);
  add_linear(e, p + ".fc2", 2 * d, d);
  add_norm(e, p + ".norm", d);
}
}  // namespace

std::vector<ExpectedTensor> Model::expected_tensors(const ModelConfig& c) {
  std::vector<ExpectedTensor> e;
  const std::int64_t K = c.kernel_size, L = c.num_levels, d = c.hidden_dim, m = c.minor_level;
  const std::string bb = "backbone.";
  add_kpconv(e, bb + "enc0_0", K, c.input_dim, c.init_dim);
  add_res(e, bb + "enc0_1", K, c.init_dim, c.width(0));
  for (int l = 1; l < L; ++l) {
    const std::string p = bb + "enc" + std::to_string(l) + "_";
    add_res(e, p + "0", K, c.width(l - 1), c.width(l - 1));
    add_res(e, p + "1", K, c.width(l - 1), c.width(l));
    add_res(e, p + "2", K, c.width(l), c.width(l));
  }
  for (int l = static_cast<int>(L) - 2; l >= 1; --l)
    add_unary(e, bb + "dec" + std::to_string(l), c.width(l + 1) + c.width(l), c.width(l));
  add_linear(e, "hcla.in_proj_minor", c.width(static_cast<int>(m)), d);
  add_linear(e, "hcla.in_proj_primary", c.width(static_cast<int>(L) - 1), d);
  add_qkvo(e, "hcla.sgira", d);
  add_norm(e, "hcla.gfm.norm_a", d);
  add_norm(e, "hcla.gfm.norm_b", d);
  add_linear(e, "hcla.gfm.skip_proj", c.width(static_cast<int>(m) - 1), d);
  add_linear(e, "hcla.gfm.branch_a", d, d);
  add_linear(e, "hcla.gfm.branch_b", d, d);
  add_linear(e, "hcla.gfm.adjust", d, d);
  e.push_back({"hcla.gfm.gamma", {1}});
  add_qkvo(e, "hcla.saiga", d);
  e.push_back({"hcla.saiga.alpha_raw", {c.num_heads}});
  e.push_back({"hcla.saiga.theta", {c.num_heads}});
  add_ffn(e, "hcla.ffn", d);
  add_linear(e, "gse.proj_d", d, d);
  add_linear(e, "gse.proj_a", d, d);
  for (int b = 0; b < c.num_blocks; ++b) {
    const std::string p = "blocks." + std::to_string(b) + ".";
    add_qkvo(e, p + "self", d);
    add_linear(e, p + "self.p", d, d);
    add_ffn(e, p + "self.ffn", d);
    add_qkvo(e, p + "cross", d);
    add_ffn(e, p + "cross.ffn", d);
  }
  add_linear(e, "coarse_proj", d, c.coarse_dim);
  add_linear(e, "fine_proj", c.width(1), c.fine_dim);
  if (c.overlap_head) {
    add_unary(e, "overlap_unary", d, d);
    add_linear(e, "overlap_out", d, 1);
  }
  return e;
}

std::shared_ptr<const Model> Model::load(const std::string& path) { return from_file(nn::WeightsFile::open(path)); }

std::shared_ptr<const Model> Model::from_file(const nn::WeightsFile& file) {
  std::shared_ptr<Model> m(new Model());
  m->path_ = file.path();
  m->metadata_ = file.metadata();
  const auto arch = m->metadata_.find("igasa.arch");
  if (arch != m->metadata_.end() && arch->second != "igasa-v1")
    throw WeightsError("weights file '" + file.path() + "': igasa.arch is '" + arch->second +
                       "', this engine runs 'igasa-v1'");
  try {
    m->cfg_ = ModelConfig::from_json(file.metadata_value("igasa.model_config"));
  } catch (const ConfigError& e) {
    throw WeightsError("weights file '" + file.path() + "': " + e.what());
  }
  const auto expected = expected_tensors(m->cfg_);
  file.check_expected(expected);
  for (const auto& e : expected) m->w_.emplace(e.name, file.tensor(e.name));
  // Non-finite weights would poison every output silently; refuse them at load.
  for (const auto& kv : m->w_)
    for (std::int64_t i = 0; i < kv.second.numel(); ++i)
      if (!std::isfinite(kv.second.data()[i]))
        throw WeightsError("weights file '" + file.path() + "': tensor '" + kv.first + "' has non-finite values");
  nn::GseParams gp;
  gp.sigma_d = static_cast<float>(m->cfg_.sigma_d);
  gp.sigma_a = static_cast<float>(m->cfg_.sigma_a);
  gp.angle_k = m->cfg_.angle_k;
  gp.Wd = &m->weight("gse.proj_d.weight");
  gp.bd = &m->weight("gse.proj_d.bias");
  gp.Wa = &m->weight("gse.proj_a.weight");
  gp.ba = &m->weight("gse.proj_a.bias");
  m->gse_tables_ = nn::GseTables::build(gp);
  return m;
}

Model::~Model() = default;

const nn::Tensor& Model::weight(const std::string& name) const {
  const auto it = w_.find(name);
  if (it == w_.end()) throw WeightsError("model '" + path_ + "' has no tensor '" + name + "'");
  return it->second;
}

std::size_t Model::parameter_count() const {
  std::size_t n = 0;
  for (const auto& kv : w_) n += static_cast<std::size_t>(kv.second.numel());
  return n;
}

std::vector<std::size_t> stride_indices(std::size_t n, std::size_t m) {
  std::vector<std::size_t> out;
  if (m >= n) {
    out.resize(n);
    for (std::size_t i = 0; i < n; ++i) out[i] = i;
    return out;
  }
  if (m <= 1) return std::vector<std::size_t>(m, 0);
  out.resize(m);
  // Exact integer form of floor(k (n-1)/(m-1) + 1/2), as the training side computes it.
  for (std::size_t k = 0; k < m; ++k) out[k] = (2 * k * (n - 1) + (m - 1)) / (2 * (m - 1));
  return out;
}

Cloud Model::level0(const Cloud& raw) const { return stride_cap(voxel_downsample(raw, cfg_.voxel_size)); }

Cloud Model::stride_cap(Cloud p0) const {
  const std::size_t mp = static_cast<std::size_t>(cfg_.max_points);
  if (mp > 0 && p0.size() > mp) {
    Cloud kept;
    kept.reserve(mp);
    for (std::size_t i : stride_indices(p0.size(), mp)) kept.push_back(p0[i]);
    p0.swap(kept);
  }
  return p0;
}

Pyramid Model::preprocess(const Cloud& raw) const { return preprocess_voxelized(voxel_downsample(raw, cfg_.voxel_size)); }

Pyramid Model::preprocess_voxelized(const Cloud& voxelized) const {
  return build_pyramid(stride_cap(voxelized), cfg_.voxel_size, cfg_.num_levels, cfg_.init_radius,
                       cfg_.neighbor_limits, cfg_.lrf());
}

std::size_t Model::estimate_workspace_bytes(const Pyramid& src, const Pyramid& tgt, const ForwardOptions& opt) const {
  const int L = cfg_.num_levels, m = cfg_.minor_level;
  const double d = cfg_.hidden_dim, H = cfg_.num_heads;
  double floats = 0.0, e_total = 0.0;
  for (const Pyramid* p : {&src, &tgt}) {
    if (static_cast<int>(p->points.size()) != L) continue;
    double peak_level = 0.0;
    for (int l = 0; l < L; ++l) {
      const double n = static_cast<double>(p->points[static_cast<std::size_t>(l)].size());
      floats += 2.0 * n * cfg_.width(l);                  // kept encoder and decoder outputs
      peak_level = std::max(peak_level, 5.0 * n * cfg_.width(l));  // temporaries of one residual block
      floats += n * (cfg_.neighbor_limits[static_cast<std::size_t>(l)] * 2.0 + 4.0);  // neighbour lists (int32)
    }
    floats += peak_level;
    const double nm = static_cast<double>(p->points[static_cast<std::size_t>(m)].size());
    const double np = static_cast<double>(p->points[static_cast<std::size_t>(L - 1)].size());
    floats += nm * np * (1.0 + H) + nm * nm * (1.0 + 2.0 * H);  // SGIRA logits, SAIGA distances and biases
    floats += nm * d * 24.0;                                      // per-node activations
    floats += nm * nm * (1.0 + cfg_.angle_k + H);                 // GSE geometry and the RPE bias
    if (opt.exact_gse || opt.exact_rpe) e_total += nm * nm * d;   // E stored (test paths)
    if (opt.exact_rpe) floats += nm * nm * d;                     // materialised P
    floats += 2.0 * 256.0 * nm;                                   // attention logits of one row block (x2 threads)
  }
  floats += e_total;
  return static_cast<std::size_t>(floats * 4.0 * 1.1);
}

std::size_t Model::check_limits(const Pyramid& src, const Pyramid& tgt, const ForwardOptions& opt) const {
  const char* names[2] = {"source", "target"};
  const Pyramid* ps[2] = {&src, &tgt};
  for (int c = 0; c < 2; ++c) {
    const std::size_t n0 = ps[c]->points.empty() ? 0 : ps[c]->points[0].size();
    if (n0 > opt.limits.max_points) {
      std::ostringstream os;
      os << names[c] << " cloud has " << n0 << " level-0 points after voxelization at " << cfg_.voxel_size
         << " m, the cap is " << opt.limits.max_points
         << ": use a coarser voxel, crop the cloud, or raise ForwardLimits::max_points";
      throw TooManyPointsError(os.str());
    }
    const std::size_t nm = static_cast<int>(ps[c]->points.size()) > cfg_.minor_level
                               ? ps[c]->points[static_cast<std::size_t>(cfg_.minor_level)].size()
                               : 0;
    if (nm > opt.limits.max_superpoints) {
      std::ostringstream os;
      os << names[c] << " cloud has " << nm << " superpoints (level " << cfg_.minor_level << "), the cap is "
         << opt.limits.max_superpoints
         << ": attention memory grows with their square; crop the cloud or raise ForwardLimits::max_superpoints";
      throw TooManyPointsError(os.str());
    }
  }
  const std::size_t ws = estimate_workspace_bytes(src, tgt, opt);
  if (ws > opt.limits.max_workspace_bytes) {
    std::ostringstream os;
    os << "the forward pass needs an estimated " << (ws >> 20) << " MiB, the cap is "
       << (opt.limits.max_workspace_bytes >> 20)
       << " MiB: use fewer points (coarser voxel, crop) or raise ForwardLimits::max_workspace_bytes";
    throw TooManyPointsError(os.str());
  }
  return ws;
}

}  // namespace model
}  // namespace igasa
