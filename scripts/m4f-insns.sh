#!/usr/bin/env bash
# Instructions per controller tick of the scenario image under QEMU, per controller mode, on
# the Cortex-M4F or, with MCU=m33, v6m or rv32, another target (scripts/m4f-common.sh).
# A QEMU plugin (scripts/qemu-insn-modes.c, after ../shared/tools/qemu-insn/insnwin.c) counts
# the instructions from the scenario's marker_tick_start (right before each rollover_tick
# through the C ABI) to the per-mode end marker the scenario enters right after it
# (marker_end_explore / _consolidate / _rest / _execute: the mode the controller was in when
# the frame arrived), over every tick of the on-target scenario. Prints one line per mode:
# ticks, mean, max and the tick that took the max, then the five largest ticks (instructions@tick,
# for scripts/m4f-profile.sh TICK), then the scenario's report and the stack peak.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/m4f-common.sh
m4f_build scripts/qemu-insn-modes.c libinsnmodes.so
modes=(explore consolidate rest execute)
args="start=$(addr marker_tick_start)"
for i in "${!modes[@]}"; do args="$args,stop$i=$(addr "marker_end_${modes[$i]}")"; done
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
m4f_run "$args" "$work/out"
awk -v names="${modes[*]}" '
  BEGIN { split(names, n, " ") }
  /^insns stop/ {
    k = substr($2, 5) + 1
    for (i = 3; i <= NF; i++) { split($i, kv, "="); v[kv[1]] = kv[2] }
    printf "%-12s ticks %6d  mean %7d  max %7d  (at tick %d)\n", n[k], v["windows"], v["mean"], v["max"], v["max_at_window"]
  }
  /^insns top/ { k = substr($2, 4) + 1; $1 = ""; $2 = ""; printf "%-12s largest (insns@tick):%s\n", n[k], $0 }
  /^insns total/ { print }
  /^(ticks|modes|chain|digest|error)/ { print }
  /^log INFO (m4f|rv32): stack/ { print }' "$work/out"
