#pragma once
/// @file temp_dir.hpp
/// @brief Test helper: an empty scratch directory under the system temp folder, unique to this process.

#include <unistd.h>

#include <filesystem>
#include <string>

namespace igasa::test {

/// @brief Removes and recreates `<tmp>/<prefix><name>_<pid>` and returns it (the pid keeps parallel CTest
/// processes apart).
inline std::filesystem::path fresh_temp_dir(const std::string& prefix, const std::string& name) {
  const std::filesystem::path d =
      std::filesystem::temp_directory_path() / (prefix + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

}  // namespace igasa::test
