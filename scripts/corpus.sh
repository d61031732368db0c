#!/usr/bin/env bash
# Corpus run: `tmesh layout` over every mesh of ../shared/meshes and ../shared/meshes/corpus, each under a time limit,
# every layout checked independently from the written files (scripts/corpus.py; docs/benchmark.md, "Corpus run").
#
#   scripts/corpus.sh [--timeout 120] [--only NAME[,NAME]] [--jobs 1] [--cli build/tmesh] [--no-write] [--keep DIR]
#   scripts/corpus.sh --self-check      # tests the checking code on a synthetic layout (no CLI, < 1 s)
#
# Writes benchmarks/corpus.csv and the "## Corpus" section of BENCHMARKS.md. Uses the existing build/tmesh (build it
# first: scripts/setup.sh); needs only /usr/bin/python3 with numpy, no Blender.
set -euo pipefail
exec /usr/bin/python3 "$(dirname "${BASH_SOURCE[0]}")/corpus.py" "$@"
