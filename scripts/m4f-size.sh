#!/usr/bin/env bash
# Flash and RAM of the scenario image (the whole pipeline at M = 146), from its linker
# sections and from one run of the on-target scenario under QEMU. MCU=m4f (default), m33, v6m
# or rv32 picks the target (scripts/m4f-common.sh).
#   flash      = the sections loaded into flash: .vector_table (Arm) or .init.rust and
#                .eh_frame (RISC-V), .text, .rodata, .data (initialised data is stored there)
#   static RAM = .data + .bss + .uninit
#   stack      = peak measured by painting: the image fills the free stack with a pattern at
#                reset (firmware-api/m4f/src/stack.rs), again right after rollover_init, and
#                scans for the lowest overwritten word after the run through every mode; both
#                peaks are printed (the ticks', and rollover_init's).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/m4f-common.sh
image_build
size -A "$elf" | awk '
  $1 ~ /^\.(vector_table|init\.rust|eh_frame|text|rodata)$/ { flash += $2 }
  $1 == ".data" { flash += $2; ram += $2 }
  $1 == ".bss" || $1 == ".uninit" { ram += $2 }
  { if ($1 ~ /^\.(vector_table|init\.rust|eh_frame|text|rodata|data|bss|uninit)$/) printf "  %-14s %8d\n", $1, $2 }
  END { printf "flash %d bytes (%.1f KiB), static RAM %d bytes (%.1f KiB)\n", flash, flash/1024, ram, ram/1024 }'
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
image_run "$work" "$work/out"
sed -n 's/^log INFO \(m4f\|rv32\): //p' "$work/out"
