#!/usr/bin/env bash
# Instructions per controller tick of the Cortex-M4F image under QEMU: the qemu-insn plugin
# (../shared/tools/qemu-insn, or QEMU_INSN_DIR) counts the instructions between the scenario's
# marker_tick_start and marker_tick_end, i.e. one rollover_tick through the C ABI, over every
# tick of the on-target scenario. Prints windows (ticks), mean and max.
set -euo pipefail
cd "$(dirname "$0")/.."
src="${QEMU_INSN_DIR:-../shared/tools/qemu-insn}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target/m4f}"
plugin="$CARGO_TARGET_DIR/libinsnwin.so"
mkdir -p "$CARGO_TARGET_DIR"
gcc -shared -fPIC -O2 -o "$plugin" "$src/insnwin.c"
cargo build --quiet --release -p rollover-m4f --target thumbv7em-none-eabihf
elf="$CARGO_TARGET_DIR/thumbv7em-none-eabihf/release/rollover-m4f"
# Thumb function symbols carry the low bit; the plugin wants the even address.
addr() {
  local hex
  hex=$(nm "$elf" | awk -v s="$1" '$3 ~ s { print $1; exit }')
  [ -n "$hex" ] && printf '0x%x\n' $(( 0x$hex & ~1 ))
}
start=$(addr marker_tick_start)
stop=$(addr marker_tick_end)
[ -n "$start" ] && [ -n "$stop" ] || { echo "marker symbols not found in $elf" >&2; exit 1; }
plugin=$(realpath "$plugin")
elf=$(realpath "$elf")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
(cd "$work" && qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic \
  -semihosting-config enable=on,target=native -icount shift=0,align=off,sleep=off \
  -plugin "$plugin,start=$start,stop=$stop" -d plugin -kernel "$elf") 2>&1 \
  | grep -E '^insns|^ticks|^digest'
