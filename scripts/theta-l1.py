#!/usr/bin/env python3
"""L1 distance between the normalised theta histograms of two runs (stdlib only).

    scripts/theta-l1.py RUN_A RUN_B [--bin-deg 1]

RUN_A and RUN_B are `rollover explore` output directories (or theta_histogram.csv files).
Each 0.1-degree histogram (3600 bins, columns bin_center_deg,count) is merged into
`--bin-deg`-wide bins (default 1 degree: 10 fine bins summed; 0.1 keeps the raw bins),
normalised to sum 1, and the L1 distance sum |p - q| (0 = identical, 2 = disjoint) is
printed, with each run's peak count and peak centres from summary.json when present.
"""

import csv
import json
import os
import sys


def load_counts(path):
    if os.path.isdir(path):
        path = os.path.join(path, "theta_histogram.csv")
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows or rows[0][:2] != ["bin_center_deg", "count"]:
        raise SystemExit(f"{path}: expected a bin_center_deg,count header")
    return [float(r[1]) for r in rows[1:] if r]


def rebin(counts, bin_deg):
    fine = 360.0 / len(counts)
    k = round(bin_deg / fine)
    if k < 1 or len(counts) % k:
        raise SystemExit(f"--bin-deg {bin_deg} must be a multiple of {fine} dividing 360")
    return [sum(counts[i : i + k]) for i in range(0, len(counts), k)]


def normalised(counts):
    total = sum(counts)
    if total <= 0:
        raise SystemExit("empty histogram")
    return [c / total for c in counts]


def peaks(path):
    summary = os.path.join(path, "summary.json") if os.path.isdir(path) else None
    if not summary or not os.path.exists(summary):
        return None
    with open(summary) as f:
        s = json.load(f)
    return s.get("peak_count"), [round(p["center_deg"], 1) for p in s.get("peaks", [])]


def main(argv):
    bin_deg = 1.0
    args = []
    i = 0
    while i < len(argv):
        if argv[i] == "--bin-deg" and i + 1 < len(argv):
            bin_deg = float(argv[i + 1])
            i += 2
        else:
            args.append(argv[i])
            i += 1
    if len(args) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    a, b = (load_counts(p) for p in args)
    if len(a) != len(b):
        raise SystemExit(f"histograms differ in length: {len(a)} vs {len(b)}")
    p, q = (normalised(rebin(c, bin_deg)) for c in (a, b))
    l1 = sum(abs(x - y) for x, y in zip(p, q))
    for path in args:
        pk = peaks(path)
        if pk is not None:
            print(f"{path}: {pk[0]} peaks at {pk[1]} deg")
    print(f"L1 ({bin_deg:g}-degree bins, normalised): {l1:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
