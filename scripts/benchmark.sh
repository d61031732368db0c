#!/usr/bin/env bash
# Runs the benchmark headless in Blender: the paper's Table 1 on our pipeline, QuadriFlow and Blender's UV unwrappers
# side by side (blender_scripts/benchmark.py; docs/benchmark.md describes the method and every column).
#
#   scripts/benchmark.sh [--meshes DIR] [--out DIR] [--repeat 3] [--scaling] [--quick] [--only NAME ...]
#                        [--skip-quadriflow] [--skip-uv]  (all arguments go to benchmark.py; --help lists them)
#
# Writes <out>/BENCHMARKS.md and <out>/benchmarks/results.csv (default out: the repository root).
# Builds the native module first if it is missing. The whole run with --scaling takes tens of minutes on 2 cores.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
if ! ls "$REPO"/addon/tmesh_layout/_native*.so >/dev/null 2>&1; then
  install_packages
  build_all
fi
if [ "${1:-}" = "--help" ] || [ "${1:-}" = "-h" ]; then
  blender_run --python "$REPO/blender_scripts/benchmark.py" -- --help 2>/dev/null | sed -n '/^usage:/,$p'
  exit 0
fi
blender_run --python "$REPO/blender_scripts/benchmark.py" -- "$@"
