#pragma once
/// @file threads.hpp
/// @brief Test helper: run a callable with the OpenMP team size set to n, then restore it.

#ifdef _OPENMP
#include <omp.h>
#endif

namespace igasa::test {

/// @brief Calls @p f with omp_set_num_threads(@p n) in effect on this thread (no-op without OpenMP).
template <typename F>
void with_threads(int n, F f) {
#ifdef _OPENMP
  const int old = omp_get_max_threads();
  omp_set_num_threads(n);
  f();
  omp_set_num_threads(old);
#else
  (void)n;
  f();
#endif
}

}  // namespace igasa::test
