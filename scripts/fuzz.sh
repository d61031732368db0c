#!/usr/bin/env bash
# Builds the libFuzzer targets (native/fuzz/fuzz_*.cpp) with clang + ASan/UBSan and runs each for a bounded time.
#   scripts/fuzz.sh [SECONDS] [TARGET...]     default: 60 s for each of fuzz_readers and fuzz_pipeline
# Crashing / leaking / timing-out / out-of-memory inputs are copied into tests/fuzz_corpus/<target>/, which
# tests/cpp/test_robustness.cpp replays as regression tests. Exit status 1 if anything new was found.
# Environment: TMESH_FUZZ_BUILD_DIR (default build-fuzz), TMESH_JOBS (default 2).
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${TMESH_FUZZ_BUILD_DIR:-$REPO/build-fuzz}"
JOBS="${TMESH_JOBS:-2}"
SECONDS_EACH="${1:-60}"
shift || true
TARGETS=("$@")
[ ${#TARGETS[@]} -eq 0 ] && TARGETS=(fuzz_readers fuzz_pipeline)

# clang and its sanitizer/libFuzzer runtime (Debian 12: clang 14).
missing=()
for p in clang libclang-rt-14-dev; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "[fuzz] installing: ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The library itself gets coverage instrumentation (fuzzer-no-link); the targets link libFuzzer (CMakeLists.txt).
CC=clang CXX=clang++ cmake -S "$REPO" -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTMESH_BUILD_FUZZERS=ON \
  -DTMESH_SANITIZE=ON -DTMESH_BUILD_PYTHON=OFF -DTMESH_BUILD_TESTS=OFF \
  -DCMAKE_CXX_FLAGS="-fsanitize=fuzzer-no-link" >/dev/null
cmake --build "$BUILD" -j"$JOBS" --target "${TARGETS[@]}"

export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:symbolize=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-halt_on_error=1:abort_on_error=1:print_stacktrace=1}"
found=0
for t in "${TARGETS[@]}"; do
  corpus="$BUILD/corpus/$t"        # working corpus (not kept in the repository)
  artifacts="$BUILD/artifacts/$t/" # what libFuzzer writes on a finding
  regress="$REPO/tests/fuzz_corpus/$t"
  mkdir -p "$corpus" "$artifacts" "$regress"
  echo "[fuzz] $t for ${SECONDS_EACH}s"
  # fork mode keeps going after a finding, so one run collects several; the regression folder seeds the corpus.
  "$BUILD/$t" "$corpus" "$regress" -max_total_time="$SECONDS_EACH" -timeout=20 -rss_limit_mb=2048 \
    -max_len=4096 -fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1 \
    -artifact_prefix="$artifacts" -print_final_stats=1 >"$BUILD/$t.log" 2>&1 || true
  tail -n 3 "$BUILD/$t.log" | sed "s/^/[fuzz] $t: /"
  shopt -s nullglob
  for a in "$artifacts"crash-* "$artifacts"leak-* "$artifacts"timeout-* "$artifacts"oom-*; do
    name="$(basename "$a")"
    if [ ! -e "$regress/$name" ]; then
      cp "$a" "$regress/$name"
      echo "[fuzz] $t: NEW finding $name -> tests/fuzz_corpus/$t/ (reproduce: $BUILD/$t $a)"
      found=1
    fi
  done
  shopt -u nullglob
done
if [ $found -ne 0 ]; then
  echo "[fuzz] new findings copied into tests/fuzz_corpus/ (see $BUILD/<target>.log)"
  exit 1
fi
echo "[fuzz] no new findings"
