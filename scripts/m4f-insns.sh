#!/usr/bin/env bash
# Instructions per controller tick of the Cortex-M4F image under QEMU, per controller mode.
# A QEMU plugin (scripts/qemu-insn-modes.c, after ../shared/tools/qemu-insn/insnwin.c) counts
# the instructions from the scenario's marker_tick_start (right before each rollover_tick
# through the C ABI) to the per-mode end marker the scenario enters right after it
# (marker_end_explore / _consolidate / _rest / _execute: the mode the controller was in when
# the frame arrived), over every tick of the on-target scenario. Prints one line per mode:
# ticks, mean, max and the tick that took the max, then the five largest ticks (instructions@tick,
# for scripts/m4f-profile.sh TICK), then the scenario's report and the stack peak.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target/m4f}"
plugin="$CARGO_TARGET_DIR/libinsnmodes.so"
mkdir -p "$CARGO_TARGET_DIR"
gcc -shared -fPIC -O2 -o "$plugin" scripts/qemu-insn-modes.c
cargo build --quiet --release -p rollover-m4f --target thumbv7em-none-eabihf
elf="$CARGO_TARGET_DIR/thumbv7em-none-eabihf/release/rollover-m4f"
# Thumb function symbols carry the low bit; the plugin wants the even address.
addr() {
  local hex
  hex=$(nm "$elf" | awk -v s="[0-9]$1(17h[0-9a-f]+E)?$" '$3 ~ s { print $1; exit }')
  [ -n "$hex" ] || { echo "marker $1 not found in $elf" >&2; exit 1; }
  printf '0x%x\n' $(( 0x$hex & ~1 ))
}
modes=(explore consolidate rest execute)
args="start=$(addr marker_tick_start)"
for i in "${!modes[@]}"; do args="$args,stop$i=$(addr "marker_end_${modes[$i]}")"; done
plugin=$(realpath "$plugin")
elf=$(realpath "$elf")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
(cd "$work" && qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic \
  -semihosting-config enable=on,target=native -icount shift=0,align=off,sleep=off \
  -plugin "$plugin,$args" -d plugin -kernel "$elf") >"$work/out" 2>&1 || true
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
  /^log INFO m4f: stack/ { print }' "$work/out"
