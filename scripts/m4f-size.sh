#!/usr/bin/env bash
# Flash and RAM of the Cortex-M4F image (the whole pipeline at M = 146), from its linker
# sections and from one run of the on-target scenario under QEMU:
#   flash      = .vector_table + .text + .rodata + .data (initialised data is stored in flash)
#   static RAM = .data + .bss + .uninit
#   stack      = peak measured by painting: the image fills the free stack with a pattern at
#                reset (firmware-api/m4f/src/main.rs), again right after rollover_init, and
#                scans for the lowest overwritten word after the run through every mode; both
#                peaks are printed (the ticks', and rollover_init's).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target/m4f}"
cargo build --quiet --release -p rollover-m4f --target thumbv7em-none-eabihf
elf="$CARGO_TARGET_DIR/thumbv7em-none-eabihf/release/rollover-m4f"
size -A "$elf" | awk '
  $1 == ".vector_table" || $1 == ".text" || $1 == ".rodata" { flash += $2 }
  $1 == ".data" { flash += $2; ram += $2 }
  $1 == ".bss" || $1 == ".uninit" { ram += $2 }
  { if ($1 ~ /^\.(vector_table|text|rodata|data|bss|uninit)$/) printf "  %-14s %8d\n", $1, $2 }
  END { printf "flash %d bytes (%.1f KiB), static RAM %d bytes (%.1f KiB)\n", flash, flash/1024, ram, ram/1024 }'
elf=$(realpath "$elf")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
(cd "$work" && qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic \
  -semihosting-config enable=on,target=native -kernel "$elf") 2>&1 \
  | sed -n 's/^log INFO m4f: //p'
