#include "igasa/pipeline/learned_source.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <map>
#include <mutex>
#include <numeric>

#include "igasa/core/errors.hpp"
#include "igasa/model/model.hpp"
#include "igasa/nn/ops.hpp"
#include "igasa/pipeline/search.hpp"
#include "../core/parallel.hpp"
#include "../core/format.hpp"
#include "../core/shipped_file.hpp"

namespace igasa {

namespace {

double since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// One cloud's level 0 (voxelized, stride rule applied), and its per-cloud model state: the pyramid and the encoded
/// cloud (backbone, HCLA, GSE geometry). That state is built on first use, in match(), where a cold pair builds
/// both clouds side by side, and kept: a described target reused across align() calls (the PCL layer's target
/// cache) is never encoded again, and each further source costs its own encoding plus the pair part only.
struct LearnedDescriptors : Descriptors {
  Cloud level0;
  std::size_t cells = 0;  // superpoint cells of the uncropped level 0 (whether a superpoint cap cut this cloud)
  mutable std::mutex mu;  // guards the lazily built state below
  mutable std::shared_ptr<const model::EncodedCloud> enc;
  // learned.ensemble: the cloud re-posed by ensemble_rotation(k) about `centre` and voxelized again (network units)
  Eigen::Vector3f centre = Eigen::Vector3f::Zero();
  std::vector<Cloud> views;
  mutable std::vector<std::shared_ptr<const model::EncodedCloud>> view_enc;
};

/// Rotation k (1-based) of the descriptor ensemble: a fixed, well-spread sequence (axes and angles from the
/// low-discrepancy fractions of k times irrational steps, angles 90-180 deg), the same for every cloud and every
/// ensemble size, so views of clouds described with different sizes still match one for one.
Eigen::Matrix3f ensemble_rotation(int k) {
  const double pi = 3.14159265358979323846;
  auto frac = [](double x) { return x - std::floor(x); };
  const double z = 2.0 * frac(k * 0.41421356237309505) - 1.0, r = std::sqrt(std::max(0.0, 1.0 - z * z));
  const double az = 2.0 * pi * frac(k * 0.61803398874989485);
  const Eigen::Vector3d axis(r * std::cos(az), r * std::sin(az), z);
  return Eigen::AngleAxisd(pi * (0.5 + 0.5 * frac(k * 0.73205080756887729)), axis.normalized())
      .toRotationMatrix()
      .cast<float>();
}

/// Adds to @p acc (rows of the base cloud's points @p base) the descriptor rows @p feat of the nearest point of
/// @p pts, the base points moved by @p R about @p c first; base points with no view point within @p radius (m:
/// a view cropped elsewhere) get nothing from it.
void accumulate_view(nn::Tensor& acc, const Cloud& base, const nn::Tensor& feat, const Cloud& pts,
                     const Eigen::Matrix3f& R, const Eigen::Vector3f& c, float radius) {
  if (pts.empty()) return;
  const KdTree tree(pts);
  const int dim = static_cast<int>(acc.size(1));
  const float r2 = radius * radius;
  for (std::size_t i = 0; i < base.size(); ++i) {
    const int j = tree.nearest_within(R * (base[i] - c) + c, r2);
    if (j < 0) continue;
    float* a = acc.row(static_cast<std::int64_t>(i));
    const float* f = feat.row(j);
    for (int e = 0; e < dim; ++e) a[e] += f[e];
  }
}

/// Loaded models are shared process-wide by path: one set of weights serves every Registration and thread.
std::shared_ptr<const model::Model> shared_model(const std::string& path) {
  static std::mutex mu;
  static std::map<std::string, std::weak_ptr<const model::Model>> cache;
  std::lock_guard<std::mutex> lock(mu);
  if (auto m = cache[path].lock()) return m;
  auto m = model::Model::load(path);
  cache[path] = m;
  return m;
}

}  // namespace

/// @brief Section 7 of MODEL_SPEC.md: coarse node matches -> fine matches inside the matched patches.
class LearnedSource : public CorrespondenceSource {
 public:
  /// @param scale model-voxel / configured-voxel (unitless): clouds are multiplied by it before the network and the
  ///        matches divided by it after, i.e. the network runs at the configured geometry (allow_geometry_override).
  /// @param cap superpoints per cloud (0: limits.learned_max_superpoints); @param follows the cap of an earlier pass
  ///        this pass follows (0: none), whose work it repeats (or, coarsened, need not redo) when neither cloud
  ///        had more superpoints than that there. @param coarsen runs the network at this many times its voxel
  ///        (1: at the geometry of @p scale). @param named: a later pass follows this one (its results say so).
  ///        @param views re-posed copies of each cloud (-1: learned.ensemble; > 0: the confirming ensemble pass).
  explicit LearnedSource(std::shared_ptr<const model::Model> m, double scale = 1.0, std::size_t cap = 0,
                         std::size_t follows = 0, double coarsen = 1.0, bool named = false, int views = -1)
      : model_(std::move(m)), scale_(scale), cap_(cap), follows_(follows), coarsen_(coarsen), named_(named),
        views_(views) {}
  std::string name() const override { return "learned"; }

  std::shared_ptr<const Descriptors> describe(const PreparedCloud& c, const RegistrationConfig& cfg,
                                              Timings& timings) const override {
    const auto t0 = std::chrono::steady_clock::now();
    auto d = std::make_shared<LearnedDescriptors>();
    // The pipeline has voxelized the cloud already; at the model's voxel size that is level 0 (before the stride rule).
    const double v0 = model_->config().voxel_size;
    const double sc = net_scale();
    if (sc != 1.0) {
      // The network is scale-covariant: running it on the cloud scaled by v0 / voxel is running it at `voxel`.
      Cloud scaled(c.points.size());
      for (std::size_t i = 0; i < scaled.size(); ++i) scaled[i] = c.points[i] * static_cast<float>(sc);
      d->level0 = model_->stride_cap(std::fabs(c.voxel * sc - v0) < 1e-9 * v0 ? std::move(scaled)
                                                                           : voxel_downsample(scaled, v0));
    } else {
      d->level0 = model_->stride_cap(c.voxel == v0 ? c.points : voxel_downsample(c.raw, v0));
    }
    // A scan far larger than the training crops (a dense LiDAR sweep, a whole room) keeps its central region for
    // the network: attention is quadratic in the superpoints. The other sources still see the whole cloud.
    const auto& mc = model_->config();
    const double cell = v0 * std::ldexp(1.0, mc.minor_level);
    const std::size_t cap =
        cap_ > 0 ? cap_ : static_cast<std::size_t>(std::max(0LL, cfg.limits.learned_max_superpoints));
    d->level0 = crop_to_cells(d->level0, cell, cap, &d->cells);
    const int views = views_ >= 0 ? views_ : cfg.learned.ensemble;
    if (views > 0 && !d->level0.empty()) {
      // Re-posed copies voxelized again from the raw points: the network is not exactly invariant to the voxel grid
      // (MODEL_SPEC 2.5), so descriptors averaged over several samplings of the same surface are more stable.
      Eigen::Vector3d m = Eigen::Vector3d::Zero();
      for (const auto& p : d->level0) m += p.cast<double>();
      d->centre = (m / static_cast<double>(d->level0.size())).cast<float>();
      const float s = static_cast<float>(sc);
      for (int k = 1; k <= views; ++k) {
        const Eigen::Matrix3f R = ensemble_rotation(k);
        Cloud moved(c.raw.size());
        for (std::size_t i = 0; i < moved.size(); ++i) moved[i] = R * (c.raw[i] * s - d->centre) + d->centre;
        d->views.push_back(crop_to_cells(model_->stride_cap(voxel_downsample(moved, v0)), cell, cap));
        if (d->views.back().empty()) {  // no raw points kept (a prepared cloud without them): the plain pass only
          d->views.clear();
          break;
        }
      }
      d->view_enc.resize(d->views.size());
    }
    if (coarsen_ != 1.0) {
      // Whether the earlier pass cropped this cloud: its superpoints at that pass's geometry (the skip's count).
      Cloud fine(c.points.size());
      for (std::size_t i = 0; i < fine.size(); ++i) fine[i] = c.points[i] * static_cast<float>(scale_);
      d->cells = voxel_downsample(fine, cell).size();
    }
    // Every pyramid level is a voxel grid of the previous one, so a non-empty level 0 gives non-empty levels.
    if (d->level0.empty())
      throw InputError("the cloud is too small for the learned model's pyramid (an empty level at voxel " +
                       std::to_string(v0) + " m)");
    timings.add("learned_preprocess", since(t0));
    return d;
  }

  PointMatches match(const PreparedCloud&, const Descriptors& sd, const PreparedCloud&, const Descriptors& td,
                     const RegistrationConfig& cfg, Timings& timings) const override {
    const auto& a = dynamic_cast<const LearnedDescriptors&>(sd);
    const auto& b = dynamic_cast<const LearnedDescriptors&>(td);
    model::ForwardOptions opt;
    // The forward pass checks its own workspace estimate against the pipeline's memory cap.
    opt.limits.max_workspace_bytes = static_cast<std::size_t>(
        std::min(cfg.limits.max_memory_mb, 1.0e12) * 1024.0 * 1024.0);
    const Encoded e = encoded(base(a), base(b), opt, &timings);
    auto t0 = std::chrono::steady_clock::now();
    model::ForwardResult fr = model_->forward_encoded(*e.a, *e.b, opt);
    for (const auto& st : fr.timings.stages) timings.add("model_" + st.first, st.second);
    timings.add("model", e.seconds + since(t0));
    const std::size_t views = std::min(a.views.size(), b.views.size());
    if (views > 0) {
      t0 = std::chrono::steady_clock::now();
      ensemble(a, b, views, fr, opt);
      timings.add("model_ensemble", since(t0));
    }
    t0 = std::chrono::steady_clock::now();
    const model::CloudFeatures& S = fr.src;
    const model::CloudFeatures& T = fr.tgt;
    const Cloud& ps = S.minor_points();
    const Cloud& pt = T.minor_points();
    // 1. Coarse candidates: each node's nearest in descriptor space, both ways. The descriptors are unit vectors,
    //    so the nearest is the largest cosine: one (N_s x N_t) product of a few MFLOP instead of exact kd-tree
    //    searches in 128-D, which visit most of the tree anyway. Ties go to the lower index.
    nn::Tensor sim;
    nn::linear(S.phi, T.phi, nullptr, sim);
    const int ns = static_cast<int>(sim.size(0)), nt = static_cast<int>(sim.size(1));
    std::vector<int> st_nn(static_cast<std::size_t>(ns), -1), ts_nn(static_cast<std::size_t>(nt), -1);
    std::vector<float> st_cos(static_cast<std::size_t>(ns), -INFINITY), ts_cos(static_cast<std::size_t>(nt), -INFINITY);
    for (int i = 0; i < ns; ++i) {
      const float* r = sim.row(i);
      for (int j = 0; j < nt; ++j) {
        if (r[j] > st_cos[static_cast<std::size_t>(i)]) {
          st_cos[static_cast<std::size_t>(i)] = r[j];
          st_nn[static_cast<std::size_t>(i)] = j;
        }
        if (r[j] > ts_cos[static_cast<std::size_t>(j)]) {
          ts_cos[static_cast<std::size_t>(j)] = r[j];
          ts_nn[static_cast<std::size_t>(j)] = i;
        }
      }
    }
    std::vector<std::pair<int, int>> pairs;
    std::vector<float> score;  // cosine similarity
    const int topk = cfg.learned.coarse_topk;
    if (topk > 0 && ns > 0 && nt > 0) {
      // The K pairs of highest dual-softmax probability, the score the coarse loss trains: a node outside the
      // overlap has no distinct partner, so its row and column softmaxes are flat and it drops out, where the
      // nearest-both-ways set keeps one pair per node whatever the overlap. Measured (training/LOG.md): K = 128
      // lifts the coarse inlier ratio of the gate's synthetic pairs below 30 % overlap from 0.12 to 0.28 and
      // predator_demo's from 0.023 to 0.11, but fewer true fine matches survive, so no more pairs register.
      const double inv_t = 1.0 / cfg.learned.coarse_temperature;
      std::vector<double> lse_r(static_cast<std::size_t>(ns)), lse_c(static_cast<std::size_t>(nt), 0.0);
      for (int i = 0; i < ns; ++i) {  // log-sum-exp rows (max-shifted by the row's best cosine)
        const float* r = sim.row(i);
        const double mx = st_cos[static_cast<std::size_t>(i)] * inv_t;
        double acc = 0;
        for (int j = 0; j < nt; ++j) acc += std::exp(r[j] * inv_t - mx);
        lse_r[static_cast<std::size_t>(i)] = mx + std::log(acc);
      }
      for (int i = 0; i < ns; ++i) {  // columns, shifted by the column's best cosine, in a fixed order
        const float* r = sim.row(i);
        for (int j = 0; j < nt; ++j) {
          const std::size_t c = static_cast<std::size_t>(j);
          lse_c[c] += std::exp(r[j] * inv_t - ts_cos[c] * inv_t);
        }
      }
      for (int j = 0; j < nt; ++j) {
        const std::size_t c = static_cast<std::size_t>(j);
        lse_c[c] = ts_cos[c] * inv_t + std::log(lse_c[c]);
      }
      std::vector<std::pair<double, long long>> logp;  // (log P, i * nt + j)
      logp.reserve(static_cast<std::size_t>(ns) * nt);
      for (int i = 0; i < ns; ++i) {
        const float* r = sim.row(i);
        for (int j = 0; j < nt; ++j)
          logp.emplace_back(
              2.0 * r[j] * inv_t - lse_r[static_cast<std::size_t>(i)] - lse_c[static_cast<std::size_t>(j)],
              static_cast<long long>(i) * nt + j);
      }
      const std::size_t k = std::min(logp.size(), static_cast<std::size_t>(topk));
      auto better = [](const std::pair<double, long long>& a, const std::pair<double, long long>& b) {
        return a.first > b.first || (a.first == b.first && a.second < b.second);
      };
      std::partial_sort(logp.begin(), logp.begin() + static_cast<std::ptrdiff_t>(k), logp.end(), better);
      for (std::size_t e = 0; e < k; ++e) {
        const int i = static_cast<int>(logp[e].second / nt), j = static_cast<int>(logp[e].second % nt);
        pairs.emplace_back(i, j);
        score.push_back(sim.row(i)[j]);
      }
    } else {
      for (int i = 0; i < ns; ++i)
        if (st_nn[static_cast<std::size_t>(i)] >= 0) {
          pairs.emplace_back(i, st_nn[static_cast<std::size_t>(i)]);
          score.push_back(st_cos[static_cast<std::size_t>(i)]);
        }
      for (int j = 0; j < nt; ++j) {
        const int i = ts_nn[static_cast<std::size_t>(j)];
        if (i >= 0 && st_nn[static_cast<std::size_t>(i)] != j) {
          pairs.emplace_back(i, j);
          score.push_back(ts_cos[static_cast<std::size_t>(j)]);
        }
      }
    }
    PointMatches coarse;
    for (std::size_t k = 0; k < pairs.size(); ++k)
      coarse.push_back({ps[pairs[k].first], pt[pairs[k].second], std::max(0.01f, score[k])});

    // 2. Every coarse candidate's patches go on to fine matching. T_init and the paper's geometric top-k are
    //    applied by the shared back end to the resulting point matches: filtering the patches by a T_init here would
    //    make every candidate agree with that T_init and void the back end's inlier-ratio validation.
    //    With an overlap head, a pair whose node is predicted outside the overlap is dropped first (Predator's
    //    idea: at low overlap most nodes lie outside it, and their patches add only false matches). The
    //    probabilities are the network's own, not a pose's, so the validation stays honest.
    std::vector<int> keep;
    const double ov_thr = cfg.learned.overlap_threshold;
    const bool use_ov = ov_thr > 0 && S.overlap.numel() == static_cast<std::int64_t>(ps.size()) &&
                        T.overlap.numel() == static_cast<std::int64_t>(pt.size());
    if (use_ov)
      for (std::size_t k = 0; k < coarse.size(); ++k)
        if (S.overlap.data()[pairs[k].first] >= ov_thr && T.overlap.data()[pairs[k].second] >= ov_thr)
          keep.push_back(static_cast<int>(k));
    if (!use_ov || keep.size() < 3) {  // no head, or it sees no overlap: leave the pairs to the back end
      keep.resize(coarse.size());
      std::iota(keep.begin(), keep.end(), 0);
    }
    timings.add("coarse_matching", since(t0));

    // 3. Fine matches: mutual nearest level-1 descriptors inside each kept node pair's patches.
    t0 = std::chrono::steady_clock::now();
    auto members = [](const std::vector<int>& up, std::size_t nodes) {
      std::vector<std::vector<int>> m(nodes);
      for (int i = 0; i < static_cast<int>(up.size()); ++i)
        if (up[i] >= 0 && up[i] < static_cast<int>(nodes)) m[up[i]].push_back(i);
      return m;
    };
    const auto ms = members(S.fine_to_minor(), ps.size());
    const auto mt = members(T.fine_to_minor(), pt.size());
    const Cloud& fs1 = S.fine_points();
    const Cloud& ft1 = T.fine_points();
    const int dim = static_cast<int>(S.delta.size(1));
    std::vector<PointMatches> per(keep.size());
#pragma omp parallel for schedule(static)
    for (int k = 0; k < static_cast<int>(keep.size()); ++k) {
      const auto& A = ms[pairs[keep[k]].first];
      const auto& B = mt[pairs[keep[k]].second];
      if (A.empty() || B.empty()) continue;
      // cosine similarities of the two patches' descriptors
      std::vector<float> sim(A.size() * B.size());
      for (std::size_t i = 0; i < A.size(); ++i)
        for (std::size_t j = 0; j < B.size(); ++j) {
          const float* x = S.delta.row(A[i]);
          const float* y = T.delta.row(B[j]);
          float s = 0;
          for (int c = 0; c < dim; ++c) s += x[c] * y[c];
          sim[i * B.size() + j] = s;
        }
      std::vector<int> best_j(A.size()), best_i(B.size(), -1);
      std::vector<float> col_best(B.size(), -2.f);
      for (std::size_t i = 0; i < A.size(); ++i) {
        int bj = 0;
        for (std::size_t j = 1; j < B.size(); ++j)
          if (sim[i * B.size() + j] > sim[i * B.size() + bj]) bj = static_cast<int>(j);
        best_j[i] = bj;
        for (std::size_t j = 0; j < B.size(); ++j)
          if (sim[i * B.size() + j] > col_best[j]) {
            col_best[j] = sim[i * B.size() + j];
            best_i[j] = static_cast<int>(i);
          }
      }
      const float node_w = coarse[keep[k]].weight;
      for (std::size_t i = 0; i < A.size(); ++i) {
        const int j = best_j[i];
        if (best_i[j] != static_cast<int>(i)) continue;
        const float w = std::max(0.f, sim[i * B.size() + j]) * node_w;
        per[k].push_back({fs1[A[i]], ft1[B[j]], std::max(0.01f, w)});
      }
    }
    PointMatches out;
    for (const auto& p : per) out.insert(out.end(), p.begin(), p.end());
    if (net_scale() != 1.0) {
      const float inv = static_cast<float>(1.0 / net_scale());
      for (auto& m : out) {
        m.p *= inv;
        m.q *= inv;
      }
    }
    timings.add("fine_matching", since(t0));
    return out;
  }

  std::string pass_note() const override {
    if (views_ > 0) return "pass with " + std::to_string(views_) + " re-posed copies";
    if (cap_ > 0) return "first pass on " + std::to_string(cap_) + " superpoints";
    if (coarsen_ != 1.0) return "pass at " + detail::fmt(coarsen_) + "x the network's voxel";
    return follows_ > 0 || named_ ? "full pass" : "";
  }

  bool replaces_invalid_earlier() const override { return views_ <= 0; }

  bool repeats_earlier(const Descriptors& sd, const Descriptors& td) const override {
    if (follows_ == 0) return false;
    const auto& a = dynamic_cast<const LearnedDescriptors&>(sd);
    const auto& b = dynamic_cast<const LearnedDescriptors&>(td);
    return a.cells <= follows_ && b.cells <= follows_;
  }

 private:
  /// One side of a pair to encode: its described cloud (whose lock guards @p cache), the level-0 cloud to encode
  /// (the base cloud or one re-posed view) and that cloud's cache slot.
  struct Side {
    const LearnedDescriptors& d;
    const Cloud& level0;
    std::shared_ptr<const model::EncodedCloud>& cache;
  };
  static Side base(const LearnedDescriptors& d) { return {d, d.level0, d.enc}; }
  static Side view(const LearnedDescriptors& d, std::size_t k) { return {d, d.views[k], d.view_enc[k]}; }

  /// Both sides' encodings and the seconds spent building them.
  struct Encoded {
    std::shared_ptr<const model::EncodedCloud> a, b;
    double seconds = 0.0;
  };

  /// The encodings of @p a and @p b, built where their cache slots are empty (both side by side when both are)
  /// under the clouds' locks: a described cloud may be shared by concurrent align() calls. With @p timings, adds
  /// learned_preprocess and model_encode.
  Encoded encoded(const Side& a, const Side& b, const model::ForwardOptions& opt, Timings* timings) const {
    const bool same = &a.d == &b.d;
    std::unique_lock<std::mutex> ua(a.d.mu, std::defer_lock), ub(b.d.mu, std::defer_lock);
    if (same) ua.lock();
    else std::lock(ua, ub);
    auto t0 = std::chrono::steady_clock::now();
    const Side* side[2] = {&a, &b};
    const bool cold[2] = {!a.cache, !b.cache && !same};
    Pyramid pyr[2];
    detail::for_both(cold[0] && cold[1] && detail::two_thread_split(), [&](int i) {
      if (cold[i]) pyr[i] = model_->preprocess_voxelized(side[i]->level0);
    });
    if (timings) timings->add("learned_preprocess", since(t0));
    t0 = std::chrono::steady_clock::now();
    if (cold[0] && cold[1]) {
      auto e = model_->encode_clouds(std::move(pyr[0]), std::move(pyr[1]), opt);
      a.cache = std::move(e.first);
      b.cache = std::move(e.second);
    } else {
      for (int i = 0; i < 2; ++i) {
        if (!cold[i]) continue;
        const auto& other = side[1 - i]->cache;
        if (other) model_->check_limits(pyr[i], model::encoded_pyramid(*other), opt);
        side[i]->cache = model_->encode_cloud(std::move(pyr[i]), opt);
      }
    }
    Encoded out{a.cache, b.cache, since(t0)};
    if (timings) timings->add("model_encode", out.seconds);
    return out;
  }

  /// learned.ensemble: the network on each re-posed view of both clouds; every base node's and level-1 point's
  /// descriptors become the normalized sum of its own and its nearest view points' (in the view's pose).
  void ensemble(const LearnedDescriptors& a, const LearnedDescriptors& b, std::size_t views, model::ForwardResult& fr,
                const model::ForwardOptions& opt) const {
    const auto& mc = model_->config();
    const float cell = static_cast<float>(mc.voxel_size * std::ldexp(1.0, mc.minor_level));
    const float v1 = static_cast<float>(mc.voxel_size * 2.0);
    for (std::size_t k = 0; k < views; ++k) {
      const Eigen::Matrix3f R = ensemble_rotation(static_cast<int>(k) + 1);
      const Encoded e = encoded(view(a, k), view(b, k), opt, nullptr);
      const model::ForwardResult v = model_->forward_encoded(*e.a, *e.b, opt);
      accumulate_view(fr.src.phi, fr.src.minor_points(), v.src.phi, v.src.minor_points(), R, a.centre, cell);
      accumulate_view(fr.tgt.phi, fr.tgt.minor_points(), v.tgt.phi, v.tgt.minor_points(), R, b.centre, cell);
      accumulate_view(fr.src.delta, fr.src.fine_points(), v.src.delta, v.src.fine_points(), R, a.centre, v1);
      accumulate_view(fr.tgt.delta, fr.tgt.fine_points(), v.tgt.delta, v.tgt.fine_points(), R, b.centre, v1);
    }
    nn::l2_normalize(fr.src.phi);
    nn::l2_normalize(fr.tgt.phi);
    nn::l2_normalize(fr.src.delta);
    nn::l2_normalize(fr.tgt.delta);
  }

  /// cloud multiplier before the network: the configured geometry's, coarsened
  double net_scale() const { return coarsen_ != 1.0 ? scale_ / coarsen_ : scale_; }

  std::shared_ptr<const model::Model> model_;
  double scale_ = 1.0;
  std::size_t cap_ = 0, follows_ = 0;
  double coarsen_ = 1.0;
  bool named_ = false;
  int views_ = -1;
};

// A bare file name (no '/') is looked up like the default file: $IGASA_WEIGHTS_DIR, the installed weights folder,
// then the source tree's weights/ (so shipped configs can name "igasa_outdoor.safetensors" wherever they run).
std::string shipped_weights_path(const std::string& name) {
  return detail::shipped_file_path("IGASA_WEIGHTS_DIR", IGASA_INSTALL_WEIGHTS_DIR, IGASA_SOURCE_WEIGHTS_DIR, name);
}

std::string default_weights_path(double voxel_size) {
  if (voxel_size >= kOutdoorVoxelSplit) {
    const std::string outdoor = shipped_weights_path("igasa_outdoor.safetensors");
    if (detail::regular_file_exists(outdoor)) return outdoor;
  }
  return shipped_weights_path("igasa_indoor.safetensors");
}

std::string resolve_weights_path(const std::string& configured, double voxel_size) {
  if (configured.empty()) return default_weights_path(voxel_size);
  if (configured.find('/') == std::string::npos && !detail::regular_file_exists(configured))
    return shipped_weights_path(configured);
  return configured;
}

std::vector<std::shared_ptr<const CorrespondenceSource>> make_learned_sources(const RegistrationConfig& cfg) {
  const std::string path = resolve_weights_path(cfg.weights, cfg.voxel_size);
  if (!detail::regular_file_exists(path))
    throw WeightsError("weights file '" + path + "' not found (set `weights` / --weights, or IGASA_WEIGHTS_DIR)");
  auto m = shared_model(path);
  const double v0 = m->config().voxel_size;
  double scale = cfg.allow_geometry_override && cfg.voxel_size > 0 ? v0 / cfg.voxel_size : 1.0;
  if (std::fabs(scale - 1.0) < 1e-12) scale = 1.0;
  const auto first = static_cast<std::size_t>(std::max(0, cfg.learned.first_pass_superpoints));
  const auto full = static_cast<std::size_t>(std::max(0LL, cfg.limits.learned_max_superpoints));
  // The coarse pass only makes sense after a pass that may crop.
  const bool coarse = cfg.learned.coarse_pass_factor > 1.0 && full > 0;
  const int confirm = cfg.learned.ensemble_pass;
  std::vector<std::shared_ptr<const CorrespondenceSource>> out;
  const bool two = first > 0 && (full == 0 || first < full);
  if (two) out.push_back(std::make_shared<LearnedSource>(m, scale, first));
  out.push_back(std::make_shared<LearnedSource>(m, scale, 0, two ? first : 0, 1.0, coarse || confirm > 0));
  if (coarse) out.push_back(std::make_shared<LearnedSource>(m, scale, 0, full, cfg.learned.coarse_pass_factor));
  if (confirm > 0) out.push_back(std::make_shared<LearnedSource>(m, scale, 0, 0, 1.0, false, confirm));
  return out;
}

std::shared_ptr<const CorrespondenceSource> make_learned_source(const RegistrationConfig& cfg) {
  RegistrationConfig one = cfg;
  one.learned.first_pass_superpoints = 0;
  return make_learned_sources(one).front();
}

}  // namespace igasa
