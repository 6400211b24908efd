#!/usr/bin/env bash
# Re-run every benchmark (one command each, listed by `python benchmarks/results.py --list` and at
# the top of benchmarks/RESULTS.md), then regenerate RESULTS.md and the README's headline table.
# Run from anywhere, on a quiet machine; pass names to run only some: run_all.sh startup plan
set -euo pipefail
cd "$(dirname "$0")/.."
exec python benchmarks/results.py --run "$@"
