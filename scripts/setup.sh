#!/usr/bin/env bash
# One command from a fresh Debian 12 machine to a first result:
# installs missing packages, builds, installs the Blender add-on, and runs the job on the built-in sample part.
# Usage: bash scripts/setup.sh [OUTPUT_DIR]   (default: out/demo)
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
OUT="${1:-$REPO/out/demo}"
install_packages
build_all
bash "$REPO/scripts/install_addon.sh"
echo "[tmesh] running the layout job on the built-in sample into $OUT"
blender_run --python "$REPO/blender_scripts/run_layout.py" -- --sample --out "$OUT"
echo "[tmesh] done: $OUT/result.blend, $OUT/result.png, $OUT/layout.json"
