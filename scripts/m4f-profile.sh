#!/usr/bin/env bash
# Where the instructions of chosen ticks of the Cortex-M4F scenario go, per (non-inlined)
# function: the plugin scripts/qemu-insn-profile.c counts the instructions of every
# translation block executed inside the tick windows FROM..TO (1-based tick index, as printed
# by scripts/m4f-insns.sh "at tick N"), and this script attributes each block to the function
# whose symbol precedes it. Usage: scripts/m4f-profile.sh FROM [TO] (default TO = FROM).
# Prints the instructions per function, largest first, divided by the number of ticks.
# MCU=m33, v6m or rv32 profiles another target's image (scripts/m4f-common.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
from="${1:?usage: scripts/m4f-profile.sh FROM [TO]}"
to="${2:-$from}"
. scripts/m4f-common.sh
m4f_build scripts/qemu-insn-profile.c libinsnprofile.so
args="start=$(addr marker_tick_start),from=$from,to=$to"
i=0
for m in explore consolidate rest execute; do args="$args,stop$i=$(addr "marker_end_$m")"; i=$((i + 1)); done
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
m4f_run "$args" "$work/out"
nm -n -C "$elf" | awk '$2 ~ /^[tTwW]$/ && $3 !~ /^[$]/ { $2 = ""; print }' >"$work/syms"
python3 - "$work/syms" "$work/out" "$from" "$to" <<'PY'
import bisect, sys
syms = []
for line in open(sys.argv[1]):
    parts = line.split(None, 1)
    if len(parts) == 2:
        syms.append((int(parts[0], 16) & ~1, parts[1].strip()))
syms.sort()
addrs = [a for a, _ in syms]
per = {}
for line in open(sys.argv[2]):
    if line.startswith("prof "):
        _, pc, n = line.split()
        i = bisect.bisect_right(addrs, int(pc, 16)) - 1
        name = syms[i][1] if i >= 0 else "?"
        per[name] = per.get(name, 0) + int(n)
ticks = int(sys.argv[4]) - int(sys.argv[3]) + 1
total = sum(per.values())
print(f"ticks {sys.argv[3]}..{sys.argv[4]}: {total / ticks:.0f} instructions per tick")
for name, n in sorted(per.items(), key=lambda kv: -kv[1])[:25]:
    print(f"{n / ticks:10.0f}  {100 * n / max(total, 1):5.1f} %  {name[:110]}")
PY
