#!/usr/bin/env python3
"""Judge the body by an ensemble of seeds, not by one seed's bits (stdlib only).

    scripts/ensemble.py --seeds 1-5 --seconds 3000 --age-months 5 --out runs/ensemble \
        [--shuffled-seeds 1 --shuffled-seconds 1000] [--jobs N] [--bin target/release/rollover] \
        [--json FILE] [-- EXTRA EXPLORE ARGS]

Runs `rollover explore` (random walk) and `rollover analyze` for every seed, and the shuffled
control for `--shuffled-seeds`, in up to `--jobs` child processes; a cell whose analysis.json
(random walk) or summary.json (shuffled) already exists with the same settings is reused, so
the script resumes. Then it prints, per seed and pooled:

- the peaks of the theta density: every local maximum of the 3600-bin histogram smoothed with
  a 4-degree circular Gaussian (the explore summary's smoothing) whose prominence is at least
  2 % of the highest peak's, with its prominence as a fraction of the smallest stable-state
  peak's. A peak is a *state peak* when it lies inside a batch stable state's region; the
  others are intermediate rests (issue 13 asks them under 20 %);
- the batch stable states (EM + MDL, `analysis.json`), K and whether MDL's minimum lies inside
  the K range searched;
- successes and failures per transition (the whole run segmented with the batch states, the
  core's rule), the transitions with at least 10 successes;
- the transit time of the successes (departure to the first tick in the target region): the
  median and the shares within 50 and 100 ticks;
- the shuffled control's peak count.

Exit status 0 when every cell ran; 1 when one failed (its error is printed).
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

SMOOTHING_DEG = 4.0
MIN_PROMINENCE_OF_HIGHEST = 0.02
KINDS = ["AtoB", "BtoC", "CtoD", "DtoA", "BtoA", "CtoB", "DtoC", "AtoD"]


def seeds_of(text):
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


def run(cmd, log):
    with open(log, "w") as f:
        p = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT)
    if p.returncode != 0:
        with open(log) as f:
            tail = f.read().strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"{' '.join(cmd)} exited {p.returncode}: {tail[0]}")


def settings_match(summary_path, args, commands, seconds):
    try:
        with open(summary_path) as f:
            s = json.load(f)
    except (OSError, ValueError):
        return False
    return (
        s.get("complete")
        and s.get("commands") == commands
        and abs(s.get("seconds", -1) - seconds) < 1e-9
        and abs(s.get("age_months", -1) - args.age_months) < 1e-6
    )


def cell(args, seed, commands, seconds):
    d = os.path.join(args.out, f"{commands}-s{seed}")
    os.makedirs(d, exist_ok=True)
    summary = os.path.join(d, "summary.json")
    if not settings_match(summary, args, commands, seconds):
        run(
            [args.bin, "explore", "--age-months", str(args.age_months), "--seconds",
             str(seconds), "--seed", str(seed), "--commands", commands, "--out", d]
            + args.extra,
            os.path.join(d, "explore.log"),
        )
    if commands == "random-walk":
        analysis = os.path.join(d, "analysis.json")
        if not (os.path.exists(analysis) and os.path.getmtime(analysis) >= os.path.getmtime(summary)):
            run([args.bin, "analyze", d], os.path.join(d, "analyze.log"))
    return d


def load_histogram(d):
    with open(os.path.join(d, "theta_histogram.csv")) as f:
        rows = f.read().strip().splitlines()[1:]
    return [float(r.split(",")[1]) for r in rows]


def smoothed(counts, sigma_deg):
    n = len(counts)
    total = sum(counts) or 1.0
    bin_deg = 360.0 / n
    raw = [c / total / bin_deg for c in counts]
    s = sigma_deg / bin_deg
    half = int(math.ceil(4 * s))
    kern = [math.exp(-0.5 * (k / s) ** 2) for k in range(-half, half + 1)]
    ks = sum(kern)
    # Circular convolution through a padded copy.
    pad = raw[-half:] + raw + raw[:half]
    return [sum(kern[k] * pad[i + k] for k in range(len(kern))) / ks for i in range(n)]


def peaks(density):
    """Local maxima with their prominence (over the higher flanking minimum)."""
    n = len(density)
    out = []
    for i in range(n):
        v = density[i]
        if not (v > density[i - 1] and v >= density[(i + 1) % n]):
            continue
        lo = hi = v
        for k in range(1, n):
            w = density[(i - k) % n]
            if w > v:
                break
            lo = min(lo, w)
        for k in range(1, n):
            w = density[(i + k) % n]
            if w > v:
                break
            hi = min(hi, w)
        out.append(((i + 0.5) * 360.0 / n, v, v - max(lo, hi)))
    top = max((p[2] for p in out), default=0.0)
    return [p for p in out if p[2] >= MIN_PROMINENCE_OF_HIGHEST * top]


def in_region(deg, s):
    lo, hi = s["lower_deg"] % 360.0, s["upper_deg"] % 360.0
    deg %= 360.0
    return lo <= deg <= hi if lo <= hi else (deg >= lo or deg <= hi)


def seed_stats(d):
    with open(os.path.join(d, "analysis.json")) as f:
        a = json.load(f)
    states = a["stable_states"]
    ps = peaks(smoothed(load_histogram(d), SMOOTHING_DEG))
    state_peaks, other = [], []
    for p in ps:
        (state_peaks if any(in_region(p[0], s) for s in states) else other).append(p)
    # One prominence per state: its most prominent peak.
    per_state = []
    for s in states:
        inside = [p[2] for p in state_peaks if in_region(p[0], s)]
        if inside:
            per_state.append(max(inside))
    smallest = min(per_state) if per_state else float("nan")
    mdl = a["mixture"]["mdl_by_k"]
    finite = [(k + 1, v) for k, v in enumerate(mdl) if v is not None]
    kbest = min(finite, key=lambda kv: kv[1])[0] if finite else None
    interior = kbest is not None and kbest < len(mdl)
    trans = a["transitions"]
    succ = {k: trans.get(k, {}).get("offline", {}).get("success", 0) for k in KINDS}
    fail = {k: trans.get(k, {}).get("offline", {}).get("failure", 0) for k in KINDS}
    transit = [t for k in trans for t in trans[k].get("offline_success_transit_ticks", [])]
    return {
        "dir": d,
        "states": [(s["label"], round(s["peak_deg"], 1)) for s in states],
        "k": a["mixture"]["k"],
        "k_range": len(mdl),
        "mdl_min_interior": interior,
        "peaks": [
            (round(p[0], 1), round(p[2] / smallest, 2) if smallest == smallest else None,
             "state" if p in state_peaks else "other")
            for p in ps
        ],
        "max_other_prominence": max((p[2] / smallest for p in other), default=0.0)
        if smallest == smallest else None,
        "success": succ,
        "failure": fail,
        "transit": transit,
    }


def transit_line(t):
    if not t:
        return "no successes"
    n = len(t)
    return (f"median {statistics.median(t):.0f} ticks, {100 * sum(x <= 50 for x in t) / n:.0f} % "
            f"<= 50, {100 * sum(x <= 100 for x in t) / n:.0f} % <= 100")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="1-5")
    ap.add_argument("--seconds", type=float, default=3000.0)
    ap.add_argument("--age-months", type=float, default=5.0)
    ap.add_argument("--shuffled-seeds", default="1")
    ap.add_argument("--shuffled-seconds", type=float, default=1000.0)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                    help="child processes at once (default: every core)")
    ap.add_argument("--bin", default="target/release/rollover")
    ap.add_argument("--out", required=True)
    ap.add_argument("--json", help="write the table as JSON here too")
    ap.add_argument("extra", nargs="*", help="extra explore arguments (after --)")
    args = ap.parse_args()
    if not os.path.exists(args.bin):
        sys.exit(f"ensemble: {args.bin} not found (cargo build --release -p rollover-host-sim)")
    seeds = seeds_of(args.seeds)
    shuffled = seeds_of(args.shuffled_seeds) if args.shuffled_seconds > 0 else []
    jobs = [(s, "random-walk", args.seconds) for s in seeds]
    jobs += [(s, "shuffled", args.shuffled_seconds) for s in shuffled]
    failed = False
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futs = {pool.submit(cell, args, *j): j for j in jobs}
        done = {}
        for f, j in futs.items():
            try:
                done[j] = f.result()
            except RuntimeError as e:
                print(f"ensemble: seed {j[0]} {j[1]}: {e}", file=sys.stderr)
                failed = True
    rows = {}
    for s in seeds:
        if (s, "random-walk", args.seconds) in done:
            rows[s] = seed_stats(done[(s, "random-walk", args.seconds)])
    print(f"# ensemble: {args.age_months:g} months, {args.seconds:g} s, seeds {args.seeds}"
          f" {' '.join(args.extra)}")
    hdr = "| seed | states (batch) | K (range, MDL min inside) | " + " | ".join(KINDS) + \
        " | successes / failures | kinds >= 10 | transit | largest other peak |"
    print(hdr)
    print("|" + "---|" * (hdr.count("|") - 1))
    pooled_t, pooled_s, pooled_f = [], {k: 0 for k in KINDS}, 0
    for s, r in rows.items():
        st = " ".join(f"{l} {p:.0f}" for l, p in r["states"])
        cells = " | ".join(f"{r['success'][k]}/{r['failure'][k]}" for k in KINDS)
        ns, nf = sum(r["success"].values()), sum(r["failure"].values())
        ten = sum(v >= 10 for v in r["success"].values())
        mo = r["max_other_prominence"]
        print(f"| {s} | {st} | {r['k']} (1-{r['k_range']}, {'yes' if r['mdl_min_interior'] else 'no'})"
              f" | {cells} | {ns} / {nf} | {ten} | {transit_line(r['transit'])} | "
              f"{'-' if mo is None else f'{100 * mo:.0f} %'} |")
        pooled_t += r["transit"]
        pooled_f += nf
        for k in KINDS:
            pooled_s[k] += r["success"][k]
    n = max(1, len(rows))
    print(f"| pooled | | | " + " | ".join(f"{pooled_s[k] / n:.1f}" for k in KINDS) +
          f" | {sum(pooled_s.values()) / n:.1f} / {pooled_f / n:.1f} per seed | | "
          f"{transit_line(pooled_t)} | |")
    for s, r in rows.items():
        pk = ", ".join(f"{c:.0f}{'' if kind == 'state' else '*'} ({'?' if rel is None else f'{100 * rel:.0f} %'})"
                       for c, rel, kind in r["peaks"])
        print(f"seed {s} peaks (deg, prominence / smallest state's; * = not a state): {pk}")
    for s in shuffled:
        d = done.get((s, "shuffled", args.shuffled_seconds))
        if d:
            with open(os.path.join(d, "summary.json")) as f:
                sm = json.load(f)
            ps = peaks(smoothed(load_histogram(d), SMOOTHING_DEG))
            big = [p for p in ps if p[2] >= 0.2 * max(q[2] for q in ps)]
            print(f"shuffled seed {s}, {args.shuffled_seconds:g} s: {len(big)} peak(s) above 20 % of the"
                  f" highest ({', '.join(f'{p[0]:.0f}' for p in big)} deg); explore's detector:"
                  f" {sm.get('peak_count')}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "seeds": rows}, f, indent=1)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
