#include "igasa/bench/runner.hpp"

#include <pcl/common/transforms.h>
#include <pcl/console/print.h>
#include <pcl/pcl_config.h>
#include <sys/utsname.h>
#include <unistd.h>

#ifdef _OPENMP
#include <omp.h>
#endif

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <tuple>

#include "igasa/bench/methods.hpp"
#include "igasa/bench/metrics.hpp"
#include "igasa/bench/random.hpp"
#include "igasa/bench/report.hpp"
#include "igasa/bench/subprocess.hpp"
#include "igasa/core/errors.hpp"
#include "igasa/version.hpp"

namespace igasa::bench {

namespace {

using Clock = std::chrono::steady_clock;
using Cloud3 = pcl::PointCloud<pcl::PointXYZ>;

std::string read_first(const char* path, const char* key) {
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line))
    if (line.rfind(key, 0) == 0) {
      const auto c = line.find(':');
      std::string v = c == std::string::npos ? line : line.substr(c + 1);
      v.erase(0, v.find_first_not_of(" \t"));
      return v;
    }
  return "";
}

nlohmann::json machine_info() {
  nlohmann::json m;
  m["cpu"] = read_first("/proc/cpuinfo", "model name");
  m["logical_cores"] = sysconf(_SC_NPROCESSORS_ONLN);
  m["memory"] = read_first("/proc/meminfo", "MemTotal");
  utsname u{};
  if (uname(&u) == 0) m["os"] = std::string(u.sysname) + " " + u.release + " " + u.machine;
  m["compiler"] = std::string("gcc-compatible ") + __VERSION__;
  m["pcl"] = PCL_VERSION_PRETTY;
  m["igasa"] = IGASA_VERSION_STRING;
#ifdef NDEBUG
  m["build"] = "optimised (NDEBUG)";
#else
  m["build"] = "debug (assertions on)";
#endif
#ifdef _OPENMP
  m["openmp"] = true;
#else
  m["openmp"] = false;
#endif
  return m;
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
  return b;
}

std::string hms(double s) {
  if (!std::isfinite(s) || s < 0) return "--";
  const long v = std::lround(s);
  char b[32];
  if (v >= 3600) std::snprintf(b, sizeof b, "%ldh%02ldm", v / 3600, (v / 60) % 60);
  else std::snprintf(b, sizeof b, "%ldm%02lds", v / 60, v % 60);
  return b;
}

// A progress bar with ETA on stderr (redrawn in place on a terminal; plain log lines otherwise).
class Progress {
 public:
  Progress(std::size_t total, bool enabled) : total_(total), on_(enabled), tty_(isatty(2) != 0), t0_(Clock::now()) {}
  void start(const std::string& what) {
    now_ = what;
    draw();
  }
  void done(const std::string& line) {
    ++done_;
    if (!on_) return;
    if (tty_) std::fprintf(stderr, "\r\033[K");
    std::fprintf(stderr, "[%zu/%zu ETA %s] %s\n", done_, total_, hms(eta()).c_str(), line.c_str());
    draw();
  }
  void finish() {
    if (on_ && tty_) std::fprintf(stderr, "\r\033[K");
    if (on_) std::fprintf(stderr, "done: %zu runs in %s\n", done_, hms(elapsed()).c_str());
  }

 private:
  double elapsed() const { return std::chrono::duration<double>(Clock::now() - t0_).count(); }
  double eta() const { return done_ == 0 ? NAN : elapsed() / static_cast<double>(done_) * static_cast<double>(total_ - done_); }
  void draw() {
    if (!on_ || !tty_) return;
    const int width = 30;
    const double f = total_ ? static_cast<double>(done_) / static_cast<double>(total_) : 1.0;
    const int fill = static_cast<int>(f * width);
    std::string bar(static_cast<std::size_t>(fill), '#');
    bar.resize(width, '-');
    std::fprintf(stderr, "\r\033[K[%s] %3.0f%% %zu/%zu elapsed %s ETA %s  %s", bar.c_str(), 100 * f, done_, total_,
                 hms(elapsed()).c_str(), hms(eta()).c_str(), now_.substr(0, 60).c_str());
    std::fflush(stderr);
  }
  std::size_t total_, done_ = 0;
  bool on_, tty_;
  Clock::time_point t0_;
  std::string now_;
};

struct PoseCase {
  std::string label;
  Cloud3::ConstPtr src;
  Eigen::Isometry3d gt;      // ground truth for this pose
  Eigen::Isometry3d repose;  // A: src_pose = A * src_file (identity for "as-is")
};

// Evaluates a method's output against ground truth (after the method's timed work: nothing here is timed).
void evaluate(RunRecord& rec, const MethodOutput& o, const PairSpec& spec, const PoseCase& pc,
              const std::string& criterion) {
  rec.valid = o.valid;
  rec.reason = o.reason;
  rec.message = o.message;
  rec.time_s = o.time_s;
  rec.setup_s = o.setup_s;
  rec.stages = o.stages;
  rec.T = o.T.matrix();
  rec.src_points = o.src_points;
  rec.tgt_points = o.tgt_points;
  rec.rre_deg = rre_deg(pc.gt, o.T);
  rec.rte_m = rte_m(pc.gt, o.T);
  const bool rmse = spec.info && (criterion == "rmse" || criterion == "auto");
  if (rmse) {
    // gt.info lives in the file's source frame: undo the re-pose on the estimate (est * A maps the file's source).
    const double e2 = rmse2_3dmatch(spec.gt, o.T * pc.repose, *spec.info);
    rec.rmse_m = std::sqrt(std::max(0.0, e2));
    rec.criterion = "3dmatch_rmse";
    rec.success = std::isfinite(e2) && e2 <= kRmse3DMatch * kRmse3DMatch;
  } else {
    const SuccessCriterion c = criterion_for_kind(spec.kind);
    rec.criterion = "rre_rte";
    rec.success = rec.rre_deg < c.max_rre_deg && rec.rte_m < c.max_rte_m;
  }
  if (o.candidates) {
    const InlierStats s = inlier_stats(*o.candidates, pc.gt, rec.inlier_radius_m);
    rec.candidates = s.candidates;
    rec.true_candidates = s.inliers;
    rec.inlier_ratio = s.ratio();
  }
}

std::string result_line(const RunRecord& r) {
  char b[512];
  if (r.status != RunStatus::Ok) {
    std::snprintf(b, sizeof b, "%s/%s (%s) %s: %s %s", r.set.c_str(), r.pair.c_str(), r.pose.c_str(), r.method.c_str(),
                  to_string(r.status), r.detail.substr(0, 120).c_str());
    return b;
  }
  char ir[32] = "-";
  if (r.inlier_ratio) std::snprintf(ir, sizeof ir, "%.1f%%", 100 * *r.inlier_ratio);
  std::snprintf(b, sizeof b, "%s/%s (%s) %s: %s RRE %.2f deg RTE %.3f m IR %s t %.2fs %s%s", r.set.c_str(),
                r.pair.c_str(), r.pose.c_str(), r.method.c_str(), r.success ? "SUCCESS" : "fail", r.rre_deg, r.rte_m, ir,
                r.time_s, r.valid ? "valid" : "invalid:", r.valid ? "" : r.reason.c_str());
  return b;
}

void write_all(const std::vector<RunRecord>& records, const std::vector<std::string>& methods,
               const nlohmann::json& meta, std::size_t n_pairs, const std::string& out_dir) {
  namespace fs = std::filesystem;
  const auto rows = aggregate_rows(records, methods);
  {
    std::ofstream f(fs::path(out_dir) / "results.json");
    f << report_json(records, rows, meta).dump(1) << "\n";
  }
  {
    std::ofstream f(fs::path(out_dir) / "results.md");
    f << report_markdown(rows, meta);
  }
  char title[160];
  std::snprintf(title, sizeof title, "%s: recall vs median time, %zu pairs",
                meta.value("title", std::string("igasa benchmark")).c_str(), n_pairs);
  write_recall_time_plot(rows, title, (fs::path(out_dir) / "recall_time.png").string());
}

}  // namespace

int rerender_reports(const std::string& results_json, const std::string& out_dir) {
  try {
    std::ifstream f(results_json);
    if (!f) throw InputError("cannot open '" + results_json + "'");
    const auto j = nlohmann::json::parse(f);
    std::vector<RunRecord> records;
    std::vector<std::string> pair_keys;
    for (const auto& r : j.at("pairs")) {
      records.push_back(record_from_json(r));
      const std::string k = records.back().set + "/" + records.back().pair;
      if (std::find(pair_keys.begin(), pair_keys.end(), k) == pair_keys.end()) pair_keys.push_back(k);
    }
    const nlohmann::json meta = j.value("meta", nlohmann::json::object());
    std::vector<std::string> methods;
    if (meta.contains("options") && meta["options"].contains("methods"))
      methods = meta["options"]["methods"].get<std::vector<std::string>>();
    else
      methods = method_names();
    std::error_code ec;
    std::filesystem::create_directories(out_dir, ec);
    write_all(records, methods, meta, pair_keys.size(), out_dir);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "igasa_benchmark: %s\n", e.what());
    return 2;
  }
}

int run_benchmark(const BenchmarkOptions& opt) {
  namespace fs = std::filesystem;
  // ---- options ----
  std::vector<std::string> methods = opt.methods.empty() ? method_names() : opt.methods;
  for (const auto& m : methods)
    if (!is_method(m)) {
      std::fprintf(stderr, "igasa_benchmark: unknown method '%s'\n", m.c_str());
      return 2;
    }
  std::vector<std::string> poses;
  if (opt.repose == "off" || opt.repose == "both") poses.push_back("as-is");
  if (opt.repose == "on" || opt.repose == "both") poses.push_back("reposed");
  if (poses.empty()) {
    std::fprintf(stderr, "igasa_benchmark: --repose must be off, on or both\n");
    return 2;
  }
  if (opt.criterion != "auto" && opt.criterion != "rre_rte" && opt.criterion != "rmse") {
    std::fprintf(stderr, "igasa_benchmark: --criterion must be auto, rre_rte or rmse\n");
    return 2;
  }
  MethodParams base;
  base.threads = opt.threads;
  base.seed = opt.seed;
  base.ransac_iterations = opt.ransac_iterations;
  base.sacia_iterations = opt.sacia_iterations;
  try {
    if (!opt.config_path.empty()) base.igasa = load_config(opt.config_path);
    if (!opt.weights_path.empty()) base.igasa.weights = opt.weights_path;
  } catch (const Error& e) {
    std::fprintf(stderr, "igasa_benchmark: config error: %s\n", e.what());
    return 2;
  }

  // ---- pairs ----
  std::vector<PairSpec> pairs;
  try {
    for (const auto& d : opt.data)
      for (auto& p : discover_pairs(d, opt.discover))
        if (opt.filter.empty() || (p.set + "/" + p.name).find(opt.filter) != std::string::npos) pairs.push_back(std::move(p));
  } catch (const Error& e) {
    std::fprintf(stderr, "igasa_benchmark: %s\n", e.what());
    return 2;
  }
  if (opt.limit > 0 && pairs.size() > static_cast<std::size_t>(opt.limit)) pairs.resize(static_cast<std::size_t>(opt.limit));
  if (pairs.empty()) {
    std::fprintf(stderr, "igasa_benchmark: no pairs found in the data folder(s)\n");
    return 2;
  }
  // Object and outdoor pairs run what a user runs on such scans (the shipped object and outdoor_lidar presets)
  // unless --config is given.
  MethodParams object_base = base, outdoor_base = base;
  for (const auto& [kind, preset, dst] : {std::make_tuple("object", "object", &object_base),
                                          std::make_tuple("outdoor", "outdoor_lidar", &outdoor_base)}) {
    if (!opt.config_path.empty() ||
        std::none_of(pairs.begin(), pairs.end(), [k = kind](const PairSpec& p) { return p.kind == k; }))
      continue;
    try {
      dst->igasa = load_config(preset);
    } catch (const Error& e) {
      std::fprintf(stderr, "igasa_benchmark: config error: %s\n", e.what());
      return 2;
    }
    if (!opt.weights_path.empty()) dst->igasa.weights = opt.weights_path;
  }
  std::error_code ec;
  fs::create_directories(opt.out_dir, ec);
  if (ec) {
    std::fprintf(stderr, "igasa_benchmark: cannot create '%s': %s\n", opt.out_dir.c_str(), ec.message().c_str());
    return 2;
  }

  const auto in_child = [&](const std::function<std::string()>& work, double timeout) {
    if (opt.fork) return run_in_child(work, timeout);
    ChildResult r;  // in-process (debugging): no time limit, an escaping exception is reported as a crash
    const auto t0 = Clock::now();
    try {
      r.payload = work();
    } catch (const std::exception& e) {
      r.status = ChildResult::Status::Crashed;
      r.detail = e.what();
    }
    r.wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
    return r;
  };

  // ---- which methods can run at all (probed in a child: loading weights may start OpenMP) ----
  std::map<std::string, std::string> unavailable;
  for (const auto& m : methods) {
    const ChildResult r = in_child(
        [&]() -> std::string {
          try {
            check_available(m, base);
            return "ok";
          } catch (const MethodUnavailable& e) {
            return std::string("unavailable: ") + e.what();
          }
        },
        120.0);
    if (r.status != ChildResult::Status::Ok) unavailable[m] = "probe failed: " + r.detail;
    else if (r.payload != "ok") unavailable[m] = r.payload.substr(r.payload.find(':') + 2);
  }
  for (const auto& u : unavailable)
    std::fprintf(stderr, "igasa_benchmark: %s is unavailable: %s\n", u.first.c_str(), u.second.c_str());

  nlohmann::json meta;
  meta["title"] = opt.title;
  meta["date_utc"] = utc_now();
  meta["machine"] = machine_info();
  meta["command"] = opt.command_line;
  meta["options"] = {{"data", opt.data},
                     {"methods", methods},
                     {"limit", opt.limit},
                     {"threads", opt.threads},
                     {"timeout_s", opt.timeout_s},
                     {"voxel_m", opt.voxel_m},
                     {"inlier_radius_m", opt.inlier_radius_m},
                     {"repose", opt.repose},
                     {"criterion", opt.criterion},
                     {"seed", opt.seed},
                     {"config", opt.config_path},
                     {"ransac_iterations", opt.ransac_iterations},
                     {"sacia_iterations", opt.sacia_iterations},
                     {"fork", opt.fork}};
  nlohmann::json settings;
  for (const auto& m : methods) settings[m] = method_settings(m);
  meta["method_settings"] = settings;
  nlohmann::json un = nlohmann::json::object();
  for (const auto& u : unavailable) un[u.first] = u.second;
  meta["unavailable"] = un;
  {
    char b[512];
    std::snprintf(b, sizeof b, "%zu pairs; %s, %ld logical cores; threads %d (0 = all); timeout %g s; --repose %s; seed %llu.",
                  pairs.size(), meta["machine"]["cpu"].get<std::string>().c_str(), sysconf(_SC_NPROCESSORS_ONLN),
                  opt.threads, opt.timeout_s, opt.repose.c_str(), static_cast<unsigned long long>(opt.seed));
    meta["summary_line"] = b;
  }

  std::vector<RunRecord> records;
  const auto write_reports = [&]() { write_all(records, methods, meta, pairs.size(), opt.out_dir); };

  std::size_t runnable = 0;
  for (const auto& m : methods)
    if (!unavailable.count(m)) ++runnable;
  Progress progress(pairs.size() * poses.size() * runnable, opt.progress);

  for (const auto& spec : pairs) {
    const double voxel = opt.voxel_m > 0 ? opt.voxel_m : default_voxel_for_kind(spec.kind);
    const double radius = opt.inlier_radius_m > 0 ? opt.inlier_radius_m : default_inlier_radius_for_kind(spec.kind);
    RunRecord proto;
    proto.set = spec.set;
    proto.pair = spec.name;
    proto.kind = spec.kind;
    proto.layout = spec.layout;
    proto.voxel_m = voxel;
    proto.inlier_radius_m = radius;

    Cloud3::Ptr src, tgt;
    PairSpec s = spec;
    std::string load_error;
    try {  // file I/O: outside every timed region
      src = load_any_cloud(spec.src_path);
      tgt = load_any_cloud(spec.tgt_path);
      if (spec.refine_gt_icp) s.gt = refine_pose_icp(*src, *tgt, spec.gt, voxel);
    } catch (const std::exception& e) {
      load_error = e.what();
    }
    for (const auto& pose : poses) {
      PoseCase pc{pose, src, s.gt, Eigen::Isometry3d::Identity()};
      if (load_error.empty() && pose == "reposed") {
        pc.repose = random_repose(spec.kind, derive_seed(opt.seed, spec.set + "/" + spec.name));
        Cloud3::Ptr moved(new Cloud3);
        pcl::transformPointCloud(*src, *moved, pc.repose.matrix().cast<float>());
        pc.src = moved;
        pc.gt = s.gt * pc.repose.inverse();
      }
      for (const auto& m : methods) {
        RunRecord rec = proto;
        rec.pose = pose;
        rec.method = m;
        if (src) rec.src_raw = src->size();
        if (tgt) rec.tgt_raw = tgt->size();
        const auto u = unavailable.find(m);
        if (u != unavailable.end()) {
          rec.status = RunStatus::Unavailable;
          rec.detail = u->second;
          records.push_back(rec);
          continue;
        }
        if (!load_error.empty()) {
          rec.status = RunStatus::Error;
          rec.detail = "input: " + load_error;
          records.push_back(rec);
          progress.done(result_line(rec));
          continue;
        }
        MethodParams p = spec.kind == "object" ? object_base : spec.kind == "outdoor" ? outdoor_base : base;
        p.kind = spec.kind;
        p.voxel_m = voxel;
        progress.start(spec.set + "/" + spec.name + " " + m);
        const ChildResult cr = in_child(
            [&]() -> std::string {
#ifdef _OPENMP
              if (opt.threads > 0) omp_set_num_threads(opt.threads);
#endif
              // PCL's own console messages ("not enough correspondences") would break the progress display; the
              // record carries the outcome. --verbose keeps them.
              if (!opt.verbose) pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
              RunRecord r = rec;
              try {
                const MethodOutput o = run_method(m, pc.src, tgt, p);
                evaluate(r, o, s, pc, opt.criterion);
              } catch (const MethodUnavailable& e) {
                r.status = RunStatus::Unavailable;
                r.detail = e.what();
              } catch (const std::exception& e) {
                r.status = RunStatus::Error;
                r.detail = e.what();
              }
              return to_json(r).dump();
            },
            opt.timeout_s);
        if (cr.status == ChildResult::Status::Ok) {
          try {
            rec = record_from_json(nlohmann::json::parse(cr.payload));
          } catch (const std::exception& e) {
            rec.status = RunStatus::Crashed;
            rec.detail = std::string("unreadable result: ") + e.what();
            rec.time_s = cr.wall_s;
          }
        } else if (cr.status == ChildResult::Status::Timeout) {
          rec.status = RunStatus::Timeout;
          rec.reason = "timeout";
          rec.detail = cr.detail;
          rec.time_s = opt.timeout_s;  // a timeout counts at the limit
        } else {
          rec.status = RunStatus::Crashed;
          rec.reason = "crashed";
          rec.detail = cr.detail;
          rec.time_s = cr.wall_s;
        }
        records.push_back(rec);
        progress.done(result_line(rec));
      }
    }
    write_reports();  // after every pair, so a long run can be inspected (and survives an interruption)
  }
  progress.finish();
  write_reports();
  std::fprintf(stderr, "igasa_benchmark: wrote %s/results.json, results.md, recall_time.png\n", opt.out_dir.c_str());
  return 0;
}

}  // namespace igasa::bench
