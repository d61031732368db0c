#!/usr/bin/env bash
# Runs the whole C++ test suite (ctest) under AddressSanitizer + LeakSanitizer + UBSan (gcc).
#   scripts/asan.sh [CTEST ARGS...]      e.g. scripts/asan.sh -R Robustness
# Separate command, not part of scripts/test.sh. Builds in build-asan/ (TMESH_ASAN_BUILD_DIR) with
# -DTMESH_SANITIZE=ON (CMakeLists.txt: -fsanitize=address,undefined,leak) and without the Python module, so the
# add-on's _native*.so is never touched. Any sanitizer report fails the test that produced it (halt_on_error=1).
# Leak reports whose allocation stack lies only in third-party libraries are suppressed by tests/lsan.supp;
# a leak through one of our frames is never suppressed. Environment: TMESH_JOBS (default 2), TMESH_ASAN_BUILD_DIR.
# Do not edit headers while it builds: objects compiled against two versions of a struct give false reports
# (stack-buffer-overflow in a destructor, "leaks" of members, invalid bool loads in std::optional).
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${TMESH_ASAN_BUILD_DIR:-$REPO/build-asan}"
JOBS="${TMESH_JOBS:-2}"

# RelWithDebInfo: -O2 -g, symbolized stacks at a tolerable speed.
cmake -S "$REPO" -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTMESH_SANITIZE=ON -DTMESH_BUILD_PYTHON=OFF \
  -DTMESH_BUILD_TESTS=ON -DTMESH_BUILD_FUZZERS=OFF -DTMESH_TEST_TIMEOUT=3600 >/dev/null
export ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:abort_on_error=0:detect_stack_use_after_return=1:strict_string_checks=1:check_initialization_order=1:symbolize=1"
export LSAN_OPTIONS="suppressions=$REPO/tests/lsan.supp:print_suppressions=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
# gtest_discover_tests runs the test binary at build time, so the options above are already in effect there.
cmake --build "$BUILD" -j"$JOBS" --target tmesh_cli tmesh_tests

start=$(date +%s)
status=0
(cd "$BUILD" && ctest --output-on-failure -j"$JOBS" "$@") 2>&1 | tee "$BUILD/asan-ctest.log" \
  || status=1
end=$(date +%s)
# Sanitizer reports from a subprocess (the CLI started by RobustnessCli) end up in the test output; a failing
# test already fails ctest, but also look for reports that a test tolerated.
if grep -qE "ERROR: (AddressSanitizer|LeakSanitizer)|runtime error:" "$BUILD/asan-ctest.log"; then
  echo "[asan] sanitizer report(s) in $BUILD/asan-ctest.log:"
  grep -nE "ERROR: (AddressSanitizer|LeakSanitizer)|runtime error:" "$BUILD/asan-ctest.log" | head -20
  status=1
fi
echo "[asan] ctest under ASan/LSan/UBSan: $((end - start)) s, exit status $status (log: $BUILD/asan-ctest.log)"
exit $status
