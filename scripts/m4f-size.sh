#!/usr/bin/env bash
# Flash and static RAM of the Cortex-M4F image, from its linker sections.
#   flash      = .vector_table + .text + .rodata + .data (initialised data is stored in flash)
#   static RAM = .data + .bss + .uninit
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
