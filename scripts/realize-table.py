#!/usr/bin/env python3
"""Realisation over an ensemble of runs, per seed and pooled (stdlib only).

    scripts/realize-table.py RUN [RUN ...] [--json FILE]

Each RUN is an explore directory on which `rollover realize` (and optionally `rollover
authority`) ran. Prints, per run and pooled over the runs:

- per contribution level: the Fisher masks' starts reached, random masks of the same size
  from the same starts, and the transitions realised from at least half of their starts;
- the control (every muscle at the stationary mean) and the own-start check (the 100 %
  primitive replayed from its own trial's start);
- every chain: runs complete;
- from authority.json when present: per transition the control, the stored successes' best /
  median / worst, the success chosen on training starts, and the searched sequence, all from
  the same held-out starts.

Exit status 1 when a RUN has no realize.json.
"""

import argparse
import json
import os
import sys


def load(path):
    with open(path) as f:
        return json.load(f)


def pct(k, n):
    return f"{k}/{n} ({100.0 * k / n:.0f} %)" if n else "-"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--json", help="write the table as JSON to this file")
    args = ap.parse_args()
    pooled = {}
    out = {"runs": {}, "pooled": {}}
    for run in args.runs:
        path = os.path.join(run, "realize.json")
        if not os.path.exists(path):
            print(f"{run}: no realize.json", file=sys.stderr)
            return 1
        r = load(path)
        row = {"levels": {}, "control": [0, 0], "own": [0, 0], "chains": {}, "transitions": []}
        for t in r["transitions"]:
            row["transitions"].append(t["transition"])
            row["control"][0] += t["control"]["reached"]
            row["control"][1] += t["control"]["starts"]
            own = t.get("own_replay")
            if own is not None:
                row["own"][0] += int(own["reached"])
                row["own"][1] += 1
            for lv in t["levels"]:
                c = f"{100 * lv['contribution']:.0f} %"
                cell = row["levels"].setdefault(c, [0, 0, 0, 0, 0, 0])
                cell[0] += lv["reached"]
                cell[1] += lv["starts"]
                cell[2] += lv["random_masks"]["reached"]
                cell[3] += lv["random_masks"]["starts"]
                cell[4] += int(lv["starts"] > 0 and 2 * lv["reached"] >= lv["starts"])
                cell[5] += 1
        for ch in r["chains"]:
            row["chains"][ch["sequence"]] = [ch["complete"], ch["runs"]]
        auth_path = os.path.join(run, "authority.json")
        if os.path.exists(auth_path):
            a = load(auth_path)
            row["authority"] = [
                {
                    "transition": t["transition"],
                    "starts": len(t["held_out_ticks"]),
                    "control": t["control_reached"],
                    "stored": [t["stored_best"], t["stored_median"], t["stored_worst"]],
                    "robust": (t["robust_choice"] or {}).get("held_out_reached"),
                    "search": (t["search"] or {}).get("held_out_reached"),
                }
                for t in a["transitions"]
            ]
        out["runs"][run] = row
        print(f"## {run}: {' '.join(row['transitions'])}")
        for c, (k, n, rk, rn, half, nt) in row["levels"].items():
            print(f"  {c}: Fisher {pct(k, n)}, random {pct(rk, rn)}, "
                  f"transitions >= 50 %: {half} of {nt}")
            p = pooled.setdefault(c, [0, 0, 0, 0, 0, 0])
            for i, v in enumerate((k, n, rk, rn, half, nt)):
                p[i] += v
        print(f"  control {pct(*row['control'])}; own start reached {row['own'][0]} of {row['own'][1]}")
        for s, (k, n) in row["chains"].items():
            print(f"  chain {s}: {k} of {n} complete")
        for t in row.get("authority", []):
            print(f"  authority {t['transition']}: control {t['control']}/{t['starts']}, stored "
                  f"{t['stored']}, chosen on training {t['robust']}, search {t['search']}")
    print("## pooled")
    for c, (k, n, rk, rn, half, nt) in pooled.items():
        print(f"  {c}: Fisher {pct(k, n)}, random {pct(rk, rn)}, transitions >= 50 %: {half} of {nt}")
    out["pooled"] = pooled
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
