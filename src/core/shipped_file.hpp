#pragma once
// Internal: where a file shipped with igasa (weights, config presets) is found on this machine.

#include <cstdlib>
#include <string>
#include <sys/stat.h>

namespace igasa::detail {

/// @brief True when `path` names an existing regular file.
inline bool regular_file_exists(const std::string& path) {
  struct stat st {};
  return stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

/// @brief Path of the shipped file `name`: under $`env_var` when that variable is set (a user's override, taken
///        as is), else under `installed_dir` when the file is there, else under `source_dir` (a build tree run).
inline std::string shipped_file_path(const char* env_var, const std::string& installed_dir,
                                     const std::string& source_dir, const std::string& name) {
  const char* env = std::getenv(env_var);
  if (env && *env) return std::string(env) + "/" + name;
  const std::string installed = installed_dir + "/" + name;
  if (regular_file_exists(installed)) return installed;
  return source_dir + "/" + name;
}

}  // namespace igasa::detail
