#pragma once
// Internal: numbers in result messages and notes.

#include <sstream>
#include <string>

namespace igasa::detail {

/// @brief @p v with 4 significant digits, no trailing zeros ("0.02", "1.5", "2").
inline std::string fmt(double v) {
  std::ostringstream s;
  s.precision(4);
  s << v;
  return s.str();
}

}  // namespace igasa::detail
