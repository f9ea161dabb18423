#pragma once
// Helpers of the reliability suite: the bundled example pair, PCL conversions, file writers, a child-process
// runner for igasa_register (exit code, signal, peak memory, wall time, with a hard timeout) and peak RSS.

#include <gtest/gtest.h>

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdint>
#include <cstring>
#include <fcntl.h>
#include <fstream>
#include <iterator>
#include <set>
#include <string>
#include <sys/resource.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <thread>
#include <tuple>
#include <unistd.h>
#include <vector>

#include "igasa/core/types.hpp"
#include "igasa/pcl/io.h"
#include "igasa/pipeline/learned_source.hpp"
#include "igasa/pipeline/refine.hpp"
#include "igasa/pipeline/registration.hpp"

namespace igasa::rel {

inline const std::string kBin = std::string(IGASA_BINARY_DIR) + "/apps/igasa_register";
inline const std::string kExample = std::string(IGASA_SOURCE_DIR) + "/data/example/";
/// The committed tiny igasa-v1 model (random init; voxel 0.05 m), a valid weights file for the learned path.
inline const std::string kTinyModel = std::string(IGASA_TEST_DATA_DIR) + "/parity/tiny_model.safetensors";

/// The bundled example pair (metres) and its ground truth (source -> target).
struct Example {
  Cloud src, tgt;
  Eigen::Isometry3d gt;
};
inline const Example& example() {
  static const Example e = [] {
    Example x;
    x.src = to_cloud(*load_cloud(kExample + "src.pcd"));
    x.tgt = to_cloud(*load_cloud(kExample + "tgt.pcd"));
    x.gt = orthonormalize(load_matrix(kExample + "gt.txt"));
    return x;
  }();
  return e;
}

inline pcl::PointCloud<pcl::PointXYZ>::Ptr to_pcl(const Cloud& c) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr o(new pcl::PointCloud<pcl::PointXYZ>);
  o->resize(c.size());
  for (std::size_t i = 0; i < c.size(); ++i) (*o)[i].getVector3fMap() = c[i];
  return o;
}

/// A file under the test's temporary directory (unique per test process).
inline std::string tmp_path(const std::string& name) {
  return ::testing::TempDir() + "/igasa_rel_" + std::to_string(::getpid()) + "_" + name;
}

inline std::string write_file(const std::string& name, const std::string& bytes) {
  const std::string p = tmp_path(name);
  std::ofstream(p, std::ios::binary | std::ios::trunc).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return p;
}

inline std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

/// A binary PCD of @p c (through the library's writer).
inline std::string write_pcd(const std::string& name, const Cloud& c) {
  const std::string p = tmp_path(name);
  save_cloud(p, *to_pcl(c));
  return p;
}

/// Peak resident memory of this process so far (MiB).
// ASan's shadow memory and free-quarantine inflate the resident set: RSS bounds are checked in normal builds only.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kRssMeaningful = false;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kRssMeaningful = false;
#else
constexpr bool kRssMeaningful = true;
#endif
#else
constexpr bool kRssMeaningful = true;
#endif

inline double peak_rss_mib() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_maxrss) / 1024.0;
}

/// One run of a child process.
struct Proc {
  int code = -1;          ///< exit status (-1 when killed by a signal)
  int signal = 0;         ///< terminating signal (0 when it exited)
  bool timed_out = false; ///< killed by the runner's timeout
  double peak_mib = 0;    ///< the child's peak resident memory
  double seconds = 0;     ///< wall time
  std::string out, err;   ///< stdout, stderr
  std::string all() const { return out + err; }
};

/// Runs @p argv (argv[0] = program) with stdout and stderr captured to files, killing it after @p timeout_s.
inline Proc run_process(const std::vector<std::string>& argv, double timeout_s = 120.0) {
  Proc r;
  static int counter = 0;
  const std::string base = tmp_path("proc" + std::to_string(counter++));
  const std::string fo = base + ".out", fe = base + ".err";
  // Everything the child needs is built before fork: after it only async-signal-safe calls are made.
  std::vector<char*> a;
  for (const auto& s : argv) a.push_back(const_cast<char*>(s.c_str()));
  a.push_back(nullptr);
  const auto t0 = std::chrono::steady_clock::now();
  const pid_t pid = fork();
  if (pid == 0) {
    const int o = ::open(fo.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int e = ::open(fe.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (o < 0 || e < 0) _exit(126);
    dup2(o, 1);
    dup2(e, 2);
    execv(a[0], a.data());
    _exit(127);
  }
  int status = 0;
  rusage ru{};
  for (;;) {
    const pid_t w = wait4(pid, &status, WNOHANG, &ru);
    if (w == pid) break;
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > timeout_s) {
      r.timed_out = true;
      kill(pid, SIGKILL);
      wait4(pid, &status, 0, &ru);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.peak_mib = static_cast<double>(ru.ru_maxrss) / 1024.0;
  if (WIFEXITED(status)) r.code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) r.signal = WTERMSIG(status);
  r.out = read_file(fo);
  r.err = read_file(fe);
  std::remove(fo.c_str());
  std::remove(fe.c_str());
  return r;
}

/// igasa_register with @p args.
inline Proc run_cli(const std::vector<std::string>& args, double timeout_s = 120.0) {
  std::vector<std::string> a{kBin};
  a.insert(a.end(), args.begin(), args.end());
  return run_process(a, timeout_s);
}

/// Bitwise equality of two poses (the determinism contract is bit-identical, not approximately equal).
inline bool bit_equal(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return std::memcmp(a.matrix().data(), b.matrix().data(), sizeof(double) * 16) == 0;
}

/// A learned-features configuration with @p weights on @p threads threads (everything else at its default).
inline RegistrationConfig learned_config(const std::string& weights, int threads) {
  RegistrationConfig c;
  c.features = FeatureMode::Learned;
  c.weights = weights;
  c.num_threads = threads;
  return c;
}

/// The example pair through the learned source alone, with @p c.
inline RegistrationResult run_learned(const RegistrationConfig& c) {
  return Pipeline(c, {make_learned_source(c)}).align(example().src, example().tgt);
}

/// The (p, q) coordinates of every candidate match, as a set (order-free comparison of candidate lists).
inline std::set<std::tuple<float, float, float, float, float, float>> candidate_keys(const PointMatches& m) {
  std::set<std::tuple<float, float, float, float, float, float>> s;
  for (const auto& x : m) s.emplace(x.p.x(), x.p.y(), x.p.z(), x.q.x(), x.q.y(), x.q.z());
  return s;
}

/// How many candidates of @p sub are not among those of @p super (by coordinates).
inline std::size_t missing_from(const PointMatches& sub, const PointMatches& super) {
  const auto all = candidate_keys(super);
  std::size_t n = 0;
  for (const auto& k : candidate_keys(sub)) n += all.count(k) == 0;
  return n;
}

/// Two candidate lists are the same, in the same order, bit for bit.
inline void expect_same_candidates(const PointMatches& a, const PointMatches& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].p, b[i].p);
    EXPECT_EQ(a[i].q, b[i].q);
    EXPECT_EQ(a[i].weight, b[i].weight);
  }
}

}  // namespace igasa::rel
