// The straight-line igasa-v1 forward pass (MODEL_SPEC sections 2-6).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>

#include "igasa/model/model.hpp"
#include "../core/parallel.hpp"
#include "layers.hpp"

namespace igasa {
namespace model {

using nn::Tensor;
using detail::Weights;

// One cloud after the per-cloud part of the pass (model.hpp).
class EncodedCloud {
 public:
  Pyramid pyr;
  std::vector<int> u;           // primary parent of each minor node
  Tensor fine;                  // D_1
  Tensor x;                     // minor-node features (N_m, d) after HCLA
  nn::GseGeometry geo;          // GSE geometry in table units (default path)
  Tensor E;                     // GSE (N_m, N_m, d), only for the exact test paths
  Timings timings;              // backbone, hcla, gse of this cloud (s)
};

const Pyramid& encoded_pyramid(const EncodedCloud& c) { return c.pyr; }

namespace {
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

void record(Trace* trace, const std::string& name, const Tensor& t) {
  if (trace) (*trace)[name] = t.clone();
}

Tensor ones(std::int64_t n, std::int64_t c) { return Tensor::full(nn::Shape{n, c}, 1.f); }

// With exactly two threads the two clouds run side by side, one per thread, and every op inside runs on its calling
// thread (nn::detail::worth_threads is false inside a team): one fork/join per stage instead of one per op, which
// keeps a shared or loaded two-core machine from losing its time in barriers. Otherwise the clouds run one after
// the other with the ops parallel inside. No op's result depends on its thread count, so both give the same bits.
bool split_clouds(const Trace* trace) { return trace == nullptr && igasa::detail::two_thread_split(); }

// Dense self-attention with RPE for one cloud: X <- FFN(LN(X + o(att))).
void self_block(const Weights& w, const std::string& p, const ModelConfig& cfg, const nn::GseTables& tables,
                const nn::GseParams& gp, const ForwardOptions& opt, const nn::GseGeometry& geo, const Tensor& E,
                Tensor& X) {
  const int H = cfg.num_heads;
  Tensor q, k, v, att;
  detail::dense(w, p + ".q", X, q);
  detail::dense(w, p + ".k", X, k);
  detail::dense(w, p + ".v", X, v);
  const Tensor& Wp = w(p + ".p.weight");
  const Tensor& bp = w(p + ".p.bias");
  if (opt.exact_rpe) {
    nn::rpe_attention_exact(q, k, v, E, Wp, bp, H, att);
  } else if (opt.exact_gse) {
    nn::rpe_attention_folded(q, k, v, E, Wp, bp, H, att);
  } else {
    Tensor bias;
    nn::rpe_folded_bias_gse(q, geo, gp, tables, Wp, bp, H, bias);
    nn::AttentionBias ab;
    ab.per_head = &bias;
    nn::multi_head_attention(q, k, v, H, ab, att);
  }
  detail::residual_out(w, p, att, X);
  detail::ffn(w, p + ".ffn", X);
}

// Dense cross-attention: queries from X, keys/values from the other cloud's Xo.
void cross_block(const Weights& w, const std::string& p, int H, const Tensor& X, const Tensor& Xo, Tensor& out) {
  Tensor q, k, v, att;
  detail::dense(w, p + ".q", X, q);
  detail::dense(w, p + ".k", Xo, k);
  detail::dense(w, p + ".v", Xo, v);
  nn::multi_head_attention(q, k, v, H, nn::AttentionBias(), att);
  out = X.clone();
  detail::residual_out(w, p, att, out);
  detail::ffn(w, p + ".ffn", out);
}
}  // namespace

void Model::encode(EncodedCloud& c, const ForwardOptions&, Trace* trace, const std::string& pre, Timings& tm) const {
  const Weights w{w_};
  const int L = cfg_.num_levels, m = cfg_.minor_level;
  const Pyramid& P = c.pyr;
  auto t0 = Clock::now();
  // ---- backbone (section 3)
  std::vector<Tensor> E(static_cast<std::size_t>(L));
  const auto sig = [&](int l) { return static_cast<float>(cfg_.sigma(l)); };
  // kpconv_frame "lrf": every KPConv sees its neighbour list's local frames (forward_pyramids made sure they exist).
  const bool lrf = cfg_.lrf();
  const auto cfr = [&](std::size_t l) { return lrf ? &P.conv_frames[l] : nullptr; };
  const auto sfr = [&](std::size_t l) { return lrf ? &P.sub_frames[l] : nullptr; };
  Tensor x, y;
  detail::conv_block(w, "backbone.enc0_0", ones(static_cast<std::int64_t>(P.points[0].size()), cfg_.input_dim),
                     P.points[0], P.points[0], P.conv[0], sig(0), x, cfr(0));
  detail::res_block(w, "backbone.enc0_1", cfg_.init_dim, cfg_.width(0), false, x, P.points[0], P.points[0], P.conv[0],
                    sig(0), E[0], cfr(0));
  for (int l = 1; l < L; ++l) {
    const std::string p = "backbone.enc" + std::to_string(l) + "_";
    const auto ul = static_cast<std::size_t>(l);
    // The strided block uses the finer level's radius and sigma (its supports live there).
    detail::res_block(w, p + "0", cfg_.width(l - 1), cfg_.width(l - 1), true, E[ul - 1], P.points[ul],
                      P.points[ul - 1], P.sub[ul - 1], sig(l - 1), x, sfr(ul - 1));
    detail::res_block(w, p + "1", cfg_.width(l - 1), cfg_.width(l), false, x, P.points[ul], P.points[ul], P.conv[ul],
                      sig(l), y, cfr(ul));
    detail::res_block(w, p + "2", cfg_.width(l), cfg_.width(l), false, y, P.points[ul], P.points[ul], P.conv[ul],
                      sig(l), E[ul], cfr(ul));
  }
  std::vector<Tensor> D(static_cast<std::size_t>(L));
  D[static_cast<std::size_t>(L - 1)] = E[static_cast<std::size_t>(L - 1)].clone();
  for (int l = L - 2; l >= 1; --l) {
    const auto ul = static_cast<std::size_t>(l);
    Tensor up, cat;
    nn::gather_rows(D[ul + 1], P.up[ul], up);  // coarse part first, then the skip
    nn::concat_cols(up, E[ul], cat);
    detail::unary(w, "backbone.dec" + std::to_string(l), cat, true, D[ul]);
  }
  Tensor skip;
  nn::max_pool_neighbors(E[static_cast<std::size_t>(m - 1)], P.sub[static_cast<std::size_t>(m - 1)], skip);
  if (trace) {
    for (int l = 0; l < L; ++l) record(trace, pre + "E." + std::to_string(l), E[static_cast<std::size_t>(l)]);
    for (int l = 1; l < L - 1; ++l) record(trace, pre + "D." + std::to_string(l), D[static_cast<std::size_t>(l)]);
    record(trace, pre + "F_skip", skip);
  }
  c.fine = std::move(D[1]);
  tm.add("backbone", since(t0));

  // ---- HCLA (section 4)
  t0 = Clock::now();
  const int H = cfg_.num_heads;
  const Cloud& M = P.points[static_cast<std::size_t>(m)];
  const Cloud& Pp = P.points[static_cast<std::size_t>(L - 1)];
  Tensor X, Y, q, k, v, att, lam;
  detail::dense(w, "hcla.in_proj_minor", m == 1 ? c.fine : D[static_cast<std::size_t>(m)], X);
  detail::dense(w, "hcla.in_proj_primary", E[static_cast<std::size_t>(L - 1)], Y);
  record(trace, pre + "hcla.X", X);
  record(trace, pre + "hcla.Y", Y);
  // SGIRA: minor queries against primary keys with the -|M_i - P_j|^2 / sigma_x^2 bias; its logits are kept.
  detail::dense(w, "hcla.sgira.q", X, q);
  detail::dense(w, "hcla.sgira.k", Y, k);
  detail::dense(w, "hcla.sgira.v", Y, v);
  Tensor dmp;
  nn::pairwise_sq_dist(M, Pp, dmp);
  const float inv_s2 = static_cast<float>(1.0 / (cfg_.sgira_sigma * cfg_.sgira_sigma));
  for (std::int64_t i = 0; i < dmp.numel(); ++i) dmp.data()[i] = -dmp.data()[i] * inv_s2;
  nn::AttentionBias b1;
  b1.shared = &dmp;
  nn::multi_head_attention(q, k, v, H, b1, att, &lam);
  Tensor X1 = X.clone();
  detail::residual_out(w, "hcla.sgira", att, X1);
  record(trace, pre + "hcla.X1", X1);
  // GFM: gated fusion with the max-pooled skip features.
  Tensor a, bsk, b, ua, ub, ft, g;
  nn::layer_norm(X1, w("hcla.gfm.norm_a.weight"), w("hcla.gfm.norm_a.bias"), a);
  detail::dense(w, "hcla.gfm.skip_proj", skip, bsk);
  nn::layer_norm(bsk, w("hcla.gfm.norm_b.weight"), w("hcla.gfm.norm_b.bias"), b);
  detail::dense(w, "hcla.gfm.branch_a", a, ua);
  detail::dense(w, "hcla.gfm.branch_b", b, ub);
  nn::add(ua, ub, ft);
  detail::dense(w, "hcla.gfm.adjust", ft, g);
  nn::add(g, ft, g);
  nn::sigmoid(g);
  const float gamma = w("hcla.gfm.gamma").data()[0];
  Tensor X2 = X1.clone();
  for (std::int64_t i = 0; i < X2.numel(); ++i) {
    const float gi = g.data()[i];
    const float phi = gi * ua.data()[i] + (1.f - gi) * ub.data()[i];
    X2.data()[i] += gamma * phi;
  }
  record(trace, pre + "hcla.X2", X2);
  // SAIGA: self-attention of the minor nodes with -softplus(alpha_h)|M_i - M_j|^2 + theta_h Lam_h(i, u(j)).
  detail::dense(w, "hcla.saiga.q", X2, q);
  detail::dense(w, "hcla.saiga.k", X2, k);
  detail::dense(w, "hcla.saiga.v", X2, v);
  Tensor dmm;
  nn::pairwise_sq_dist(M, M, dmm);
  const std::int64_t nm = static_cast<std::int64_t>(M.size()), np = static_cast<std::int64_t>(Pp.size());
  nn::AttentionBias b2;
  b2.shared = &dmm;
  b2.shared_scale.resize(static_cast<std::size_t>(H));
  for (int h = 0; h < H; ++h) b2.shared_scale[static_cast<std::size_t>(h)] = -nn::softplus(w("hcla.saiga.alpha_raw").data()[h]);
  Tensor skipb(nn::Shape{H, nm, nm});
  for (int h = 0; h < H; ++h) {
    const float th = w("hcla.saiga.theta").data()[h];
#pragma omp parallel for schedule(static)
    for (std::int64_t i = 0; i < nm; ++i) {
      const float* lr = lam.data() + (h * nm + i) * np;
      float* br = skipb.data() + (h * nm + i) * nm;
      for (std::int64_t j = 0; j < nm; ++j) br[j] = th * lr[c.u[static_cast<std::size_t>(j)]];
    }
  }
  b2.per_head = &skipb;
  nn::multi_head_attention(q, k, v, H, b2, att);
  Tensor X3 = X2.clone();
  detail::residual_out(w, "hcla.saiga", att, X3);
  record(trace, pre + "hcla.X3", X3);
  detail::ffn(w, "hcla.ffn", X3);
  record(trace, pre + "hcla.X4", X3);
  c.x = std::move(X3);
  tm.add("hcla", since(t0));
}

ForwardResult Model::forward(const Cloud& src, const Cloud& tgt, const ForwardOptions& opt, Trace* trace) const {
  const auto t0 = Clock::now();
  Pyramid pyr[2];
  const Cloud* in[2] = {&src, &tgt};
  igasa::detail::for_both(split_clouds(trace), [&](int i) { pyr[i] = preprocess(*in[i]); });
  Pyramid& ps = pyr[0];
  Pyramid& pt = pyr[1];
  const double tp = since(t0);
  ForwardResult r = forward_pyramids(std::move(ps), std::move(pt), opt, trace);
  Timings t;
  t.add("preprocess", tp);
  for (const auto& s : r.timings.stages) t.add(s.first, s.second);
  t.total_s = r.timings.total_s + tp;
  r.timings = t;
  return r;
}

// Structure and index checks of one pyramid (indices out of range would read out of bounds in the gathers), and the
// local frames of an lrf model.
void Model::check_pyramid(Pyramid& pyr) const {
  const int L = cfg_.num_levels;
  {
    const Pyramid* p = &pyr;
    const bool shape_ok = static_cast<int>(p->points.size()) == L && static_cast<int>(p->conv.size()) == L &&
                          static_cast<int>(p->sub.size()) == L - 1 && static_cast<int>(p->up.size()) == L - 1;
    if (!shape_ok) throw InputError("model: the pyramid does not have num_levels = " + std::to_string(L) + " levels");
    for (int l = 0; l < L; ++l) {
      const auto ul = static_cast<std::size_t>(l);
      if (p->points[ul].empty())
        throw InputError("model: pyramid level " + std::to_string(l) + " is empty (too few points)");
      const NeighborList& cv = p->conv[ul];
      if (cv.rows != static_cast<int>(p->points[ul].size()) || cv.shadow != cv.rows ||
          cv.width != cfg_.neighbor_limits[ul])
        throw InputError("model: conv neighbour list of level " + std::to_string(l) + " does not match the config");
      if (l + 1 < L) {
        const NeighborList& sb = p->sub[ul];
        if (sb.rows != static_cast<int>(p->points[ul + 1].size()) || sb.shadow != cv.rows ||
            sb.width != cfg_.neighbor_limits[ul] || p->up[ul].size() != p->points[ul].size())
          throw InputError("model: sub/up lists of level " + std::to_string(l) + " do not match the pyramid");
      }
      // Indices out of range would read out of bounds in the gathers below.
      for (int j : cv.idx)
        if (j < 0 || j > cv.shadow) throw InputError("model: neighbour index out of range");
      if (l + 1 < L) {
        for (int j : p->sub[ul].idx)
          if (j < 0 || j > p->sub[ul].shadow) throw InputError("model: neighbour index out of range");
        for (int j : p->up[ul])
          if (j < 0 || j >= static_cast<int>(p->points[ul + 1].size())) throw InputError("model: up index out of range");
      }
    }
  }
  // kpconv_frame "lrf": the local frames of every KPConv neighbour list, computed here when the pyramid lacks them.
  if (cfg_.lrf()) {
    Pyramid* p = &pyr;
    if (p->conv_frames.empty() && p->sub_frames.empty()) {
      add_local_frames(*p, cfg_.init_radius);
      return;
    }
    bool ok = p->has_frames();
    for (std::size_t l = 0; ok && l < p->conv.size(); ++l) {
      ok = p->conv_frames[l].size() == static_cast<std::size_t>(p->conv[l].rows) * 9;
      if (ok && l < p->sub.size()) ok = p->sub_frames[l].size() == static_cast<std::size_t>(p->sub[l].rows) * 9;
    }
    if (!ok) throw InputError("model: the pyramid's local frames do not match its neighbour lists");
  }
}

nn::GseParams Model::gse_params() const {
  nn::GseParams gp;
  gp.sigma_d = static_cast<float>(cfg_.sigma_d);
  gp.sigma_a = static_cast<float>(cfg_.sigma_a);
  gp.angle_k = cfg_.angle_k;
  gp.Wd = &weight("gse.proj_d.weight");
  gp.bd = &weight("gse.proj_d.bias");
  gp.Wa = &weight("gse.proj_a.weight");
  gp.ba = &weight("gse.proj_a.bias");
  return gp;
}

void Model::encode_into(EncodedCloud& c, const ForwardOptions& opt, Trace* trace, const char* prefix) const {
  const int L = cfg_.num_levels, m = cfg_.minor_level;
  auto t0 = Clock::now();
  const Cloud& M = c.pyr.points[static_cast<std::size_t>(m)];
  c.u = m == L - 2 ? c.pyr.up[static_cast<std::size_t>(m)]
                   : nearest_indices(M, c.pyr.points[static_cast<std::size_t>(L - 1)]);
  c.timings.add("preprocess", since(t0));
  encode(c, opt, trace, prefix, c.timings);
  t0 = Clock::now();
  const nn::GseParams gp = gse_params();
  if (opt.exact_gse) {
    nn::gse_embedding(M, gp, c.E);
  } else {
    nn::gse_geometry(M, gp, gse_tables_, c.geo);
    if (opt.exact_rpe || trace) nn::gse_embedding_lut(c.geo, gp, gse_tables_, 0, c.geo.n, c.E);
  }
  c.timings.add("gse", since(t0));
}

std::shared_ptr<const EncodedCloud> Model::encode_cloud(Pyramid pyr, const ForwardOptions& opt) const {
  check_pyramid(pyr);
  check_limits(pyr, Pyramid(), opt);
  auto c = std::make_shared<EncodedCloud>();
  c->pyr = std::move(pyr);
  encode_into(*c, opt, nullptr, "");
  return c;
}

std::pair<std::shared_ptr<const EncodedCloud>, std::shared_ptr<const EncodedCloud>> Model::encode_clouds(
    Pyramid src, Pyramid tgt, const ForwardOptions& opt) const {
  check_pyramid(src);
  check_pyramid(tgt);
  check_limits(src, tgt, opt);
  std::shared_ptr<EncodedCloud> c[2] = {std::make_shared<EncodedCloud>(), std::make_shared<EncodedCloud>()};
  c[0]->pyr = std::move(src);
  c[1]->pyr = std::move(tgt);
  igasa::detail::for_both(split_clouds(nullptr), [&](int i) { encode_into(*c[i], opt, nullptr, ""); });
  return {c[0], c[1]};
}

ForwardResult Model::forward_encoded(const EncodedCloud& src, const EncodedCloud& tgt, const ForwardOptions& opt) const {
  const auto t_all = Clock::now();
  ForwardResult res;
  res.workspace_bytes = check_limits(src.pyr, tgt.pyr, opt);
  const EncodedCloud* cl[2] = {&src, &tgt};
  Tensor x[2] = {src.x.clone(), tgt.x.clone()};
  interact(cl, x, opt, nullptr, split_clouds(nullptr), res);
  for (int i = 0; i < 2; ++i) {
    CloudFeatures& o = i == 0 ? res.src : res.tgt;
    o.minor_level = cfg_.minor_level;
    o.primary_of_minor = cl[i]->u;
    o.pyramid = cl[i]->pyr;
  }
  res.timings.total_s = since(t_all);
  return res;
}

ForwardResult Model::forward_pyramids(Pyramid src, Pyramid tgt, const ForwardOptions& opt, Trace* trace) const {
  const auto t_all = Clock::now();
  check_pyramid(src);
  check_pyramid(tgt);
  ForwardResult res;
  res.workspace_bytes = check_limits(src, tgt, opt);
  Timings& tm = res.timings;

  EncodedCloud cs, ct;
  cs.pyr = std::move(src);
  ct.pyr = std::move(tgt);
  EncodedCloud* cl[2] = {&cs, &ct};
  const char* names[2] = {"src.", "tgt."};
  const bool split = split_clouds(trace);
  // ---- backbone, HCLA (sections 3-4) and the GSE geometry (section 5): everything that needs one cloud only
  igasa::detail::for_both(split, [&](int i) { encode_into(*cl[i], opt, trace, names[i]); });
  // Side by side, a stage lasts as long as its slower cloud; one after the other, the two add up.
  for (const char* st : {"preprocess", "backbone", "hcla", "gse"}) {
    const double a = cs.timings.get(st), b = ct.timings.get(st);
    tm.add(st, split ? std::max(a, b) : a + b);
  }
  record(trace, "src.gse.E", cs.E);
  record(trace, "tgt.gse.E", ct.E);

  // ---- interaction blocks and heads (sections 5-6)
  const EncodedCloud* ccl[2] = {&cs, &ct};
  Tensor x[2] = {std::move(cs.x), std::move(ct.x)};
  interact(ccl, x, opt, trace, split, res);
  for (int i = 0; i < 2; ++i) {
    CloudFeatures& o = i == 0 ? res.src : res.tgt;
    o.minor_level = cfg_.minor_level;
    o.primary_of_minor = std::move(cl[i]->u);
    o.pyramid = std::move(cl[i]->pyr);
  }
  tm.total_s = since(t_all);
  return res;
}

void Model::interact(const EncodedCloud* const cl[2], Tensor x[2], const ForwardOptions& opt, Trace* trace,
                     bool split, ForwardResult& res) const {
  const char* names[2] = {"src.", "tgt."};
  const nn::GseParams gp = gse_params();
  Timings& tm = res.timings;
  auto t0 = Clock::now();
  // Both clouds are updated from the pre-step values; the heads (section 6) run in the last block's task of each
  // cloud (one synchronisation less when the clouds run side by side).
  const Weights w{w_};
  CloudFeatures* outs[2] = {&res.src, &res.tgt};
  double t_heads[2] = {0.0, 0.0};
  const auto heads = [&](int i, const Tensor& xf) {
    const auto th = Clock::now();
    CloudFeatures& o = *outs[i];
    detail::dense(w, "coarse_proj", xf, o.phi);
    nn::l2_normalize(o.phi, 1e-12f);
    detail::dense(w, "fine_proj", cl[i]->fine, o.delta);
    nn::l2_normalize(o.delta, 1e-12f);
    if (cfg_.overlap_head) {
      Tensor h;
      detail::unary(w, "overlap_unary", xf, true, h);
      detail::dense(w, "overlap_out", h, o.overlap);
      nn::sigmoid(o.overlap);
    }
    t_heads[i] = since(th);
  };
  for (int b = 0; b < cfg_.num_blocks; ++b) {
    const std::string p = "blocks." + std::to_string(b) + ".";
    const bool last = b + 1 == cfg_.num_blocks;
    igasa::detail::for_both(split, [&](int i) {
      self_block(w, p + "self", cfg_, gse_tables_, gp, opt, cl[i]->geo, cl[i]->E, x[i]);
    });
    record(trace, "src." + p + "self", x[0]);
    record(trace, "tgt." + p + "self", x[1]);
    Tensor xn[2];
    igasa::detail::for_both(split, [&](int i) {
      cross_block(w, p + "cross", cfg_.num_heads, x[i], x[1 - i], xn[i]);
      if (last) heads(i, xn[i]);
    });
    x[0] = std::move(xn[0]);
    x[1] = std::move(xn[1]);
    record(trace, "src." + p + "cross", x[0]);
    record(trace, "tgt." + p + "cross", x[1]);
  }
  if (cfg_.num_blocks == 0) igasa::detail::for_both(split, [&](int i) { heads(i, x[i]); });
  const double th = split ? std::max(t_heads[0], t_heads[1]) : t_heads[0] + t_heads[1];
  tm.add("blocks", since(t0) - th);
  tm.add("heads", th);
  for (int i = 0; i < 2; ++i) {
    const CloudFeatures& o = i == 0 ? res.src : res.tgt;
    record(trace, std::string(names[i]) + "phi", o.phi);
    record(trace, std::string(names[i]) + "delta", o.delta);
    if (cfg_.overlap_head) record(trace, std::string(names[i]) + "overlap", o.overlap);
  }
}

}  // namespace model
}  // namespace igasa
