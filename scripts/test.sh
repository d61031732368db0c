#!/usr/bin/env bash
# Runs every test: installs missing packages, builds, runs the C++ suite (ctest) and the Blender suite.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
install_packages
build_all
echo "[tmesh] C++ tests"
(cd "$BUILD" && ctest --output-on-failure -j"$JOBS")
echo "[tmesh] Blender tests"
blender_run --python "$REPO/tests/run_blender_tests.py"
echo "[tmesh] all tests passed"
