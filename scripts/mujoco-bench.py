#!/usr/bin/env python3
"""The same infant body in MuJoCo and in rapier, side by side (issue 8, part 4).

    python3 scripts/mujoco-bench.py --seconds 300 [--seed 1] [--age-months 5] [--out DIR]

What it does, on one thread each:
1. builds the release `rollover` binary (`cargo build --release -p rollover-host-sim`,
   honouring CARGO_TARGET_DIR; `--no-build` skips it, `--rollover PATH` names another binary);
2. exports the body as MJCF (`rollover body --age-months A --mjcf OUT/infant.xml`; the mapping
   is documented in host-sim/src/body/mjcf.rs);
3. writes the controller's random-walk commands for the run (`rollover commands --seconds N
   --seed S --raw`: OUT/commands/commands.f32, a 32-byte header `RLVRCMD1`, muscles u32,
   tick_us u32, ticks u64, seed u64, then ticks x muscles little-endian f32; see
   host-sim/src/experiments/commands.rs). An exploring controller of the same seed sends
   exactly this series;
4. runs the rapier body for the same N simulated seconds with `rollover bench --seconds N
   --seed S` (controller + plant, 2 ms physics, 20 ms tick) and, unless `--no-rapier-peaks`,
   `rollover explore` for its theta peaks;
5. drives the MuJoCo model with the same commands: each tick's 146 commands written to
   `data.ctrl` and held for the tick's ten 2 ms steps (`mj_step(..., nstep=10)`), then theta
   read from the chest (the head rides on it, the neck is fixed): gravity in the chest frame
   g = R^T (0, 0, -9.81), head frame (x anterior, y left, z cranial) = chest local (y, z, x),
   theta = atan2(g_y, g_x) in [0, 2 pi) (0 face down, 90 deg left side down, 180 face up);
6. prints both speeds (simulated seconds per wall second), their ratio, and the MuJoCo theta
   histogram's peaks and moves between peak regions, computed exactly as `rollover explore`
   does (3600 bins, 4-degree circular Gaussian smoothing, prominence >= 0.3 of the height,
   peaks >= 30 degrees apart and >= 0.25 of the uniform density, regions where the smoothed
   density stays above half the peak; host-sim/src/experiments/explore.rs), and writes
   OUT/summary.json.

The MuJoCo wall time covers the stepping loop with its per-tick Python work (setting ctrl,
reading theta), about 1 % of it; the rapier figure covers the controller's tick too.

mujoco and numpy come from PyPI: when this interpreter lacks them the script makes a venv
(ROLLOVER_MUJOCO_VENV, default ~/.cache/rollover/mujoco-venv), installs the pinned versions
below with pip and re-runs itself there.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import struct
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PINNED = ["mujoco==4.0.1", "numpy==2.4.6"]
VENV = Path(os.environ.get("ROLLOVER_MUJOCO_VENV", Path.home() / ".cache/rollover/mujoco-venv"))

# Peak detection: the constants of host-sim/src/experiments/explore.rs.
BINS = 3600
SMOOTHING_DEG = 4.0
MIN_PROMINENCE_FRACTION = 0.3
MIN_PEAK_SEPARATION_DEG = 30.0
MIN_PEAK_HEIGHT_FRACTION = 0.25

RAW_MAGIC = b"RLVRCMD1"
RAW_HEADER = struct.Struct("<8sIIQQ")


def ensure_deps() -> None:
    """Re-runs this script in a venv with mujoco and numpy when they are missing here."""
    try:
        import mujoco  # noqa: F401
        import numpy  # noqa: F401

        return
    except ImportError:
        pass
    if os.environ.get("ROLLOVER_MUJOCO_REEXEC"):
        sys.exit("mujoco-bench: mujoco/numpy still missing inside the venv " + str(VENV))
    py = VENV / "bin" / "python"
    if not py.exists():
        print(f"mujoco-bench: creating venv {VENV}", file=sys.stderr)
        VENV.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    probe = subprocess.run([str(py), "-c", "import mujoco, numpy"], capture_output=True)
    if probe.returncode != 0:
        print(f"mujoco-bench: pip install {' '.join(PINNED)} into {VENV}", file=sys.stderr)
        subprocess.run([str(py), "-m", "pip", "install", "-q", *PINNED], check=True)
    env = dict(os.environ, ROLLOVER_MUJOCO_REEXEC="1")
    os.execve(str(py), [str(py), str(Path(__file__).resolve()), *sys.argv[1:]], env)


def target_dir() -> Path:
    t = os.environ.get("CARGO_TARGET_DIR")
    return Path(t) if t else REPO / "target"


def run(cmd: list[str], **kw) -> str:
    print("$ " + " ".join(cmd), file=sys.stderr)
    r = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True, **kw)
    sys.stderr.write(r.stdout)
    return r.stdout


# --- peaks, as in explore.rs -------------------------------------------------------------


def histogram(thetas):
    import numpy as np

    t = thetas[np.isfinite(thetas)]
    b = np.minimum((t.astype(np.float64) / (2 * math.pi) * BINS).astype(np.int64), BINS - 1)
    return np.bincount(b, minlength=BINS)


def smoothed_density(hist, sigma_deg=SMOOTHING_DEG):
    import numpy as np

    n = len(hist)
    total = max(int(hist.sum()), 1)
    bin_deg = 360.0 / n
    raw = hist.astype(np.float64) / total / bin_deg
    s = sigma_deg / bin_deg
    half = int(math.ceil(4.0 * s))
    k = np.arange(-half, half + 1)
    kernel = np.exp(-0.5 * (k / s) ** 2)
    out = np.zeros(n)
    for w, kk in zip(kernel, k):
        out += w * np.roll(raw, -kk)  # out[i] += w * raw[i + kk]
    return out / kernel.sum()


def find_peaks(density):
    n = len(density)
    d = [float(x) for x in density]
    bin_deg = 360.0 / n

    def at(i):
        return d[i % n]

    floor = MIN_PEAK_HEIGHT_FRACTION / 360.0
    cands = []
    for i in range(n):
        v = at(i)
        if not (v > at(i - 1) and v >= at(i + 1)) or v < floor:
            continue
        min_l = min_r = v
        for k in range(1, n):
            w = at(i - k)
            if w > v:
                break
            min_l = min(min_l, w)
        for k in range(1, n):
            w = at(i + k)
            if w > v:
                break
            min_r = min(min_r, w)
        prom = v - max(min_l, min_r)
        if prom >= MIN_PROMINENCE_FRACTION * v:
            cands.append((i, prom))
    cands.sort(key=lambda c: -d[c[0]])  # stable, like Rust's sort_by
    kept = []
    for c in cands:
        close = False
        for k in kept:
            dd = abs(c[0] - k[0]) * bin_deg
            if min(dd, 360.0 - dd) < MIN_PEAK_SEPARATION_DEG:
                close = True
                break
        if not close:
            kept.append(c)
    kept.sort(key=lambda c: c[0])
    m = len(kept)
    peaks = []
    for idx, (i, prom) in enumerate(kept):
        v = d[i]

        def dist_to(j, forward):
            if m < 2:
                return n // 2
            dd = (j + n - i) % n if forward else (i + n - j) % n
            return dd // 2

        nxt = kept[(idx + 1) % max(m, 1)][0]
        prv = kept[(idx + m - 1) % max(m, 1)][0]
        max_up = max(dist_to(nxt, True), 1)
        max_down = max(dist_to(prv, False), 1)
        up = 0
        while up < max_up and at(i + up + 1) >= 0.5 * v:
            up += 1
        down = 0
        while down < max_down and at(i - down - 1) >= 0.5 * v:
            down += 1
        peaks.append(
            {
                "center_deg": (i + 0.5) * bin_deg,
                "density_per_deg": v,
                "prominence_per_deg": prom,
                "lo_deg": ((i - down) * bin_deg) % 360.0,
                "hi_deg": ((i + up + 1) * bin_deg) % 360.0,
            }
        )
    return peaks


def region_of(theta, peaks):
    if not math.isfinite(theta):
        return None
    deg = math.degrees(theta) % 360.0
    for k, p in enumerate(peaks):
        lo, hi = p["lo_deg"], p["hi_deg"]
        inside = lo <= deg <= hi if lo <= hi else (deg >= lo or deg <= hi)
        if inside:
            return k
    return None


def region_transitions(thetas, peaks):
    last = None
    moves = 0
    for t in thetas:
        r = region_of(float(t), peaks)
        if r is not None:
            if last is not None and last != r:
                moves += 1
            last = r
    return moves


def quadrant_occupancy(thetas):
    """Fraction of ticks face down / left side down / face up / right side down (90-degree
    sectors centred on 0, 90, 180, 270 degrees)."""
    import numpy as np

    deg = np.degrees(thetas[np.isfinite(thetas)]) % 360.0
    sector = (((deg + 45.0) % 360.0) // 90.0).astype(int)
    counts = np.bincount(sector, minlength=4)
    return {
        name: float(c) / max(len(deg), 1)
        for name, c in zip(["prone", "left_side", "supine", "right_side"], counts)
    }


def read_theta_trace(path: Path):
    """Theta per tick from a `theta_trace.bin` (host-sim/src/trace_file.rs, version 1)."""
    import numpy as np

    b = path.read_bytes()
    if b[:4] != b"RTHT":
        raise ValueError(f"{path}: not a theta trace")
    links = struct.unpack_from("<H", b, 8)[0]
    pos = struct.unpack_from("<H", b, 6)[0]
    thetas = []
    while pos < len(b):
        tag = b[pos]
        if tag == 1:
            thetas.append(struct.unpack_from("<f", b, pos + 5)[0])
            pos += 9
        elif tag == 2:
            pos += 1 + 4 + 28 * links
        elif tag == 3:
            break
        else:
            raise ValueError(f"{path}: bad record tag {tag} at {pos}")
    return np.array(thetas, dtype=np.float32)


# --- the run ---------------------------------------------------------------------------


def read_commands(path: Path):
    import numpy as np

    b = path.read_bytes()
    magic, muscles, tick_us, ticks, seed = RAW_HEADER.unpack_from(b, 0)
    if magic != RAW_MAGIC:
        raise ValueError(f"{path}: bad magic {magic!r}")
    body = np.frombuffer(b, dtype="<f4", offset=RAW_HEADER.size)
    if body.size != ticks * muscles:
        raise ValueError(f"{path}: {body.size} values, header says {ticks} x {muscles}")
    return body.reshape(ticks, muscles), tick_us, seed


def run_mujoco(xml: Path, commands, tick_s: float, integrator: str | None = None, vmax=None):
    import mujoco
    import numpy as np

    m = mujoco.MjModel.from_xml_path(str(xml))
    if integrator:
        m.opt.integrator = getattr(mujoco.mjtIntegrator, "mjINT_" + integrator.upper())
    if vmax is not None:
        # Muscle parameter 6 (vmax, optimal lengths per second) of gain and bias.
        m.actuator_gainprm[:, 6] = vmax
        m.actuator_biasprm[:, 6] = vmax
    d = mujoco.MjData(m)
    if m.nu != commands.shape[1]:
        raise ValueError(f"model has {m.nu} actuators, commands have {commands.shape[1]}")
    steps = round(tick_s / m.opt.timestep)
    if abs(steps * m.opt.timestep - tick_s) > 1e-9:
        raise ValueError(f"timestep {m.opt.timestep} does not divide the {tick_s} s tick")
    chest = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "chest")
    ticks = commands.shape[0]
    thetas = np.empty(ticks, dtype=np.float32)
    g_world = np.array([0.0, 0.0, -1.0])
    ctrl = d.ctrl
    xmat = d.xmat
    max_ncon = 0
    bad_tick = None
    start = time.perf_counter()
    for t in range(ticks):
        ctrl[:] = commands[t]
        mujoco.mj_step(m, d, nstep=steps)
        r = xmat[chest].reshape(3, 3)
        g = r.T @ g_world  # chest local: x cranial, y anterior, z left
        thetas[t] = math.atan2(g[2], g[1]) % (2 * math.pi)
        if d.ncon > max_ncon:
            max_ncon = d.ncon
        if bad_tick is None and not np.isfinite(d.qpos).all():
            bad_tick = t
            break
    wall = time.perf_counter() - start
    warnings = {
        mujoco.mjtWarning(i).name: int(d.warning[i].number)
        for i in range(len(d.warning))
        if d.warning[i].number
    }
    info = {
        "mujoco_version": mujoco.__version__,
        "bodies": int(m.nbody - 1),
        "joints": int(m.njnt),
        "actuators": int(m.nu),
        "mass_kg": float(m.body_mass.sum()),
        "timestep_s": float(m.opt.timestep),
        "integrator": mujoco.mjtIntegrator(m.opt.integrator).name,
        "muscle_vmax": float(m.actuator_gainprm[0, 6]),
        "steps_per_tick": steps,
        "max_contacts": int(max_ncon),
        "warnings": warnings,
        "non_finite_at_tick": bad_tick,
    }
    return thetas[: (bad_tick if bad_tick is not None else ticks)], wall, info


def peaks_text(peaks):
    return ", ".join(f"{p['center_deg']:.0f}" for p in peaks)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=300.0, help="simulated seconds (300)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--age-months", type=float, default=5.0)
    ap.add_argument("--out", type=Path, default=None, help="work dir (TARGET/mujoco-bench)")
    ap.add_argument("--rollover", type=Path, default=None, help="rollover binary to use")
    ap.add_argument("--no-build", action="store_true", help="do not run cargo build")
    ap.add_argument(
        "--no-rapier-peaks", action="store_true", help="skip `rollover explore` for rapier peaks"
    )
    ap.add_argument(
        "--integrator",
        choices=["euler", "implicitfast", "implicit", "rk4"],
        default=None,
        help="override the model's integrator (the export uses Euler) for a sensitivity run",
    )
    ap.add_argument(
        "--vmax",
        type=float,
        default=None,
        help="override every muscle's MuJoCo vmax (the export's fit: 7.67) for a sensitivity run",
    )
    args = ap.parse_args()
    if not (args.seconds > 0):
        ap.error("--seconds must be > 0")

    out = args.out or target_dir() / "mujoco-bench"
    out.mkdir(parents=True, exist_ok=True)
    exe = args.rollover or target_dir() / "release" / "rollover"
    if args.rollover is None and not args.no_build:
        run(["cargo", "build", "--release", "-p", "rollover-host-sim"], cwd=REPO)
    exe = str(exe)
    secs, seed, age = f"{args.seconds:g}", str(args.seed), f"{args.age_months:g}"

    xml = out / "infant.xml"
    run([exe, "body", "--age-months", age, "--mjcf", str(xml)])
    run([exe, "commands", "--seconds", secs, "--seed", seed, "--out", str(out / "commands"), "--raw"])
    commands, tick_us, raw_seed = read_commands(out / "commands" / "commands.f32")
    assert raw_seed == args.seed
    tick_s = tick_us * 1e-6
    sim_s = commands.shape[0] * tick_s

    # rapier, right beside it.
    bench = run([exe, "bench", "--age-months", age, "--seconds", secs, "--seed", seed])
    mt = re.search(r"([0-9.]+) s simulated in ([0-9.]+) s wall .*?: ([0-9.]+)x real time", bench)
    if not mt:
        sys.exit("mujoco-bench: cannot read `rollover bench` output")
    rapier_speed = float(mt.group(1)) / float(mt.group(2))

    # MuJoCo.
    print(f"mujoco-bench: MuJoCo, {commands.shape[0]} ticks ...", file=sys.stderr)
    thetas, wall, info = run_mujoco(xml, commands, tick_s, args.integrator, args.vmax)
    mj_sim = len(thetas) * tick_s
    mj_speed = mj_sim / wall
    dens = smoothed_density(histogram(thetas))
    peaks = find_peaks(dens)
    moves = region_transitions(thetas, peaks)
    occ = quadrant_occupancy(thetas)

    summary = {
        "seconds": sim_s,
        "seed": args.seed,
        "age_months": args.age_months,
        "rapier": {"speed_x_real_time": rapier_speed, "bench_output": bench.strip()},
        "mujoco": dict(
            info,
            simulated_s=mj_sim,
            wall_s=wall,
            speed_x_real_time=mj_speed,
            peaks=peaks,
            region_transitions=moves,
            occupancy=occ,
        ),
        "ratio_mujoco_over_rapier": mj_speed / rapier_speed,
    }

    if not args.no_rapier_peaks:
        rdir = out / "rapier-explore"
        run([exe, "explore", "--age-months", age, "--seconds", secs, "--seed", seed,
             "--out", str(rdir), "--quiet"])
        rs = json.loads((rdir / "summary.json").read_text())
        rthetas = read_theta_trace(rdir / "theta_trace.bin")
        # The peak code here is a port of explore.rs: check it on rapier's own trace.
        ported = find_peaks(smoothed_density(histogram(rthetas)))
        port_ok = len(ported) == len(rs["peaks"]) and all(
            abs(a["center_deg"] - b["center_deg"]) < 1e-6 for a, b in zip(ported, rs["peaks"])
        ) and region_transitions(rthetas, ported) == rs["region_transitions"]
        summary["rapier"].update(
            peaks=rs["peaks"],
            region_transitions=rs["region_transitions"],
            occupancy=quadrant_occupancy(rthetas),
            peak_port_matches_rust=port_ok,
        )

    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")

    print()
    print(f"same body, same {sim_s:g} s of seed-{args.seed} random-walk commands, 2 ms steps, 20 ms tick, one thread:")
    print(f"  rapier : {rapier_speed:7.1f} x real time  ({bench.strip()})")
    print(f"  MuJoCo : {mj_speed:7.1f} x real time  ({mj_sim:g} s in {wall:.1f} s wall, MuJoCo {info['mujoco_version']}, {info['integrator']}, muscle vmax {info['muscle_vmax']:g})")
    print(f"  ratio MuJoCo / rapier: {mj_speed / rapier_speed:.2f}")
    if info["non_finite_at_tick"] is not None:
        print(f"  MuJoCo state became non-finite at tick {info['non_finite_at_tick']}")
    if info["warnings"]:
        print(f"  MuJoCo warnings: {info['warnings']}")
    occ_text = lambda o: ", ".join(f"{k} {100 * v:.1f} %" for k, v in o.items())
    print(f"  MuJoCo theta peaks [{peaks_text(peaks)}] deg, {moves} moves between peak regions; time {occ_text(occ)}")
    if "peaks" in summary["rapier"]:
        r = summary["rapier"]
        print(f"  rapier theta peaks [{peaks_text(r['peaks'])}] deg, {r['region_transitions']} moves between peak regions; time {occ_text(r['occupancy'])}")
        print(f"  (peak code check on rapier's trace: {'matches explore.rs' if r['peak_port_matches_rust'] else 'DIFFERS from explore.rs'})")
    print(f"wrote {out / 'summary.json'}")


if __name__ == "__main__":
    ensure_deps()
    main()
