#!/usr/bin/env bash
# Sanitizer run of the fast test suites (pipeline, nn, model, cli, reliability) in a separate build directory.
#   scripts/sanitize.sh            AddressSanitizer + UndefinedBehaviorSanitizer (IGASA_SANITIZE=ON), build-asan/
#   scripts/sanitize.sh --quick    the same on the in-process unit suites only (pipeline, nn, model): what CI runs,
#                                  a fraction of the full run's build and test time (the cli and reliability
#                                  suites start igasa_register many times, several times slower under ASan)
#   scripts/sanitize.sh --thread   ThreadSanitizer on the concurrency tests, build-tsan/ (OpenMP off: libgomp is not
#                                  instrumented, so its barriers would read as races)
# Extra arguments go to ctest. Any sanitizer report fails the run (halt_on_error / abort_on_error).
set -euo pipefail
cd "$(dirname "$0")/.."
mode=address
targets=(igasa_register igasa_test_pipeline igasa_test_nn igasa_test_model igasa_test_cli igasa_test_reliability)
labels='^(pipeline|nn|model|cli|reliability)$'
if [[ "${1:-}" == "--thread" ]]; then
  mode=thread
  shift
elif [[ "${1:-}" == "--quick" ]]; then
  targets=(igasa_test_pipeline igasa_test_nn igasa_test_model)
  labels='^(pipeline|nn|model)$'
  shift
fi
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
jobs="${IGASA_JOBS:-2}"
# -O1 keeps the instrumented build quick to compile and run; no NDEBUG, so Eigen's and our asserts stay on.
common=(-G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1"
        -DIGASA_BUILD_TESTS=ON -DIGASA_BUILD_BENCHMARKS=OFF "${launcher[@]}")
if [[ $mode == address ]]; then
  build="${IGASA_ASAN_BUILD_DIR:-build-asan}"
  cmake -S . -B "$build" "${common[@]}" -DIGASA_SANITIZE=ON
  cmake --build "$build" -j "$jobs" --target "${targets[@]}"
  export ASAN_OPTIONS="abort_on_error=1:detect_leaks=1:strict_string_checks=1:check_initialization_order=1"
  export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
  ctest --test-dir "$build" --output-on-failure -j "$jobs" -L "$labels" -E 'LargeInput.TenMillion' "$@"
else
  build="${IGASA_TSAN_BUILD_DIR:-build-tsan}"
  cmake -S . -B "$build" "${common[@]}" -DIGASA_USE_OPENMP=OFF -DIGASA_SANITIZE=OFF \
    "-DCMAKE_CXX_FLAGS=-fsanitize=thread" "-DCMAKE_EXE_LINKER_FLAGS=-fsanitize=thread"
  # set before the build: test discovery runs the test binary (third-party suppressions in test/tsan.supp)
  export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/test/tsan.supp"
  cmake --build "$build" -j "$jobs" --target igasa_register igasa_test_reliability
  export IGASA_REL_OMP_THREADS=1
  ctest --test-dir "$build" --output-on-failure -j "$jobs" -R 'Concurrency' "$@"
fi
