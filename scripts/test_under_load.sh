#!/usr/bin/env bash
# `make test` with two CPU-bound processes beside it, as on a robot's busy computer (#29):
# prints the suite's own summary and its wall time.  Usage: scripts/test_under_load.sh
set -euo pipefail
cd "$(dirname "$0")/.."
burn() { python3 -c 'while True: pass' & }
burn; b1=$!; burn; b2=$!
trap 'kill $b1 $b2 2>/dev/null || true' EXIT
start=$(date +%s)
make test
echo "make test beside two CPU-bound processes: $(( $(date +%s) - start )) s wall"
