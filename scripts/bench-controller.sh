#!/usr/bin/env bash
# The controller's cost per tick in every mode, in one command (BENCHMARKS.md, "Controller
# per tick, every mode"):
#   1. host: `cargo bench -p rollover-core --bench tick`: ns per tick per mode (median, p99,
#      max) over a run like the on-target scenario's, and criterion's explore tick;
#   2. Cortex-M4F under QEMU: instructions per tick per mode (mean, max, the largest ticks),
#      scripts/m4f-insns.sh;
#   3. Cortex-M4F image: flash, static RAM and the painted stack peak, scripts/m4f-size.sh.
# With --all, also the learning and consolidation benches (slices of each stage).
# One heavy job at a time: run it on an otherwise idle machine for stable host figures.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== host: ns per tick per mode (M = 146)"
cargo bench -p rollover-core --bench tick -- --warm-up-time 1 --measurement-time 3 2>&1 \
  | grep -E '^mode |^(explore_tick|random_walk|head_direction)|time:|^error' || true
if [ "${1:-}" = "--all" ]; then
  echo "== host: learning slices"
  cargo bench -p rollover-core --bench learning -- --warm-up-time 1 --measurement-time 4 2>&1 \
    | grep -E 'worst-case|RAM|time:|^[a-z_]+ ' || true
  echo "== host: consolidation"
  cargo bench -p rollover-core --bench consolidation 2>&1 | grep -E 'worst-case|RAM|time:|^[A-Za-z]' || true
fi
echo "== Cortex-M4F (QEMU): instructions per tick per mode"
./scripts/m4f-insns.sh
echo "== Cortex-M4F image: flash, static RAM, stack"
./scripts/m4f-size.sh
