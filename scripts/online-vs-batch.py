#!/usr/bin/env python3
"""The controller's own primitives against the batch ones (issue 14): for each explore run,
`rollover realize --memory online` and `--memory batch-states` from the same starts, and a
table of the realisation rates per contribution level, per seed and pooled.

    scripts/online-vs-batch.py OUT RUN_DIR [RUN_DIR ...] [--starts 10] [--jobs 2] [--json F]

Each run directory needs run.trace, summary.json and theta_trace.bin (what `rollover explore`
writes); they are linked into OUT/<run>/<memory>/ so that the two realize.json files do not
overwrite each other. Resumable: a memory whose realize.json exists is not run again.
Random masks are off (--random-masks 0): this compares two sets of Fisher masks, not a mask
with chance; the chain is C,B,C.
"""
import argparse
import json
import os
import subprocess
import sys

MEMORIES = ["online", "batch-states"]


def realize(binary, run, out, memory, starts, jobs):
    d = os.path.join(out, os.path.basename(os.path.normpath(run)), memory)
    os.makedirs(d, exist_ok=True)
    for f in ["run.trace", "summary.json", "theta_trace.bin"]:
        link = os.path.join(d, f)
        if not os.path.exists(link):
            os.symlink(os.path.abspath(os.path.join(run, f)), link)
    result = os.path.join(d, "realize.json")
    if not os.path.exists(result):
        cmd = [binary, "realize", d, "--memory", memory, "--starts", str(starts),
               "--random-masks", "0", "--sequence", "C,B,C", "--jobs", str(jobs)]
        with open(os.path.join(d, "realize.log"), "w") as log:
            rc = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT)
        if rc != 0 or not os.path.exists(result):
            with open(os.path.join(d, "realize.log")) as log:
                if "yields no primitive" in log.read():
                    return {"transitions": []}
            sys.exit(f"{' '.join(cmd)} failed (exit {rc}); see {d}/realize.log")
    with open(result) as f:
        return json.load(f)


def rates(r):
    """{contribution: (reached, starts)} summed over transitions, and the transitions."""
    out = {}
    for t in r["transitions"]:
        for lv in t["levels"]:
            a, b = out.get(lv["contribution"], (0, 0))
            out[lv["contribution"]] = (a + lv["reached"], b + lv["starts"])
    return out, [t["transition"] for t in r["transitions"]]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--starts", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--bin", default="./target/release/rollover")
    ap.add_argument("--json")
    a = ap.parse_args()
    rows, pooled = [], {m: {} for m in MEMORIES}
    for run in a.runs:
        row = {"run": run}
        for m in MEMORIES:
            r, names = rates(realize(a.bin, run, a.out, m, a.starts, a.jobs))
            row[m] = {"transitions": names, "rates": {str(k): v for k, v in r.items()}}
            for k, (x, n) in r.items():
                px, pn = pooled[m].get(k, (0, 0))
                pooled[m][k] = (px + x, pn + n)
        rows.append(row)
    levels = sorted({float(k) for r in rows for m in MEMORIES for k in r[m]["rates"]})
    head = "| run | primitives online / batch | " + " | ".join(
        f"{c:.0%} online / batch (pp)" for c in levels) + " |"
    print(head)
    print("|" + "---|" * (2 + len(levels)))

    def cell(o, b):
        po = o[0] / o[1] if o[1] else 0.0
        pb = b[0] / b[1] if b[1] else 0.0
        return f"{o[0]}/{o[1]} / {b[0]}/{b[1]} ({100 * (po - pb):+.1f})"

    for r in rows:
        cells = [cell(tuple(r["online"]["rates"].get(str(c), (0, 0))),
                      tuple(r["batch-states"]["rates"].get(str(c), (0, 0)))) for c in levels]
        print(f"| {os.path.basename(os.path.normpath(r['run']))} | "
              f"{','.join(r['online']['transitions']) or '-'} / "
              f"{','.join(r['batch-states']['transitions']) or '-'} | " + " | ".join(cells) + " |")
    cells = [cell(pooled["online"].get(c, (0, 0)), pooled["batch-states"].get(c, (0, 0)))
             for c in levels]
    print("| pooled | | " + " | ".join(cells) + " |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"rows": rows, "pooled": {m: {str(k): v for k, v in p.items()}
                                                for m, p in pooled.items()}}, f, indent=1)


if __name__ == "__main__":
    main()
