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

The twin's muscles (`--muscles`, default `plant`) are the plant's own law: the export's
actuators are tension controls on the tendons (`rollover body --mjcf-muscles plant`), and
this script integrates each muscle's activation and computes its Hill force from the tendon's
length and velocity every 2 ms step, with the formulas of host-sim/src/body/muscles.rs
(`PlantMuscles`). `--muscles mujoco` drives MuJoCo's own muscle actuators (curves fitted to
the plant's) instead. `--timeconst`, `--friction`, `--timestep`, `--integrator` and `--vmax`
change one thing of the twin at a time for a difference table. `--check-twin` only exports
the twin, checks that it loads and that a tension written to an actuator is that pull on its
tendon, and prints the plant law's tension at three operating points of three muscles
(host-sim/tests/mujoco_twin.rs compares them with the plant's); `--install-only` only
prepares MuJoCo (what `scripts/test-all.sh` runs before the tests).

Deliberate rolls (`--deliberate RUN [--count 10]`): `rollover successes RUN` writes `--count`
of the run's recorded successes, each with the rapier plant state it started from (link
poses, velocities, muscle activations) and the commands the run sent, and the run's own body
as the twin; each success is then played in the twin from that state (`set_plant_state`:
the root from the pelvis, every hinge from its link's rotation relative to its parent, qvel
the least-squares fit of every link's velocity through the body Jacobians, the plant's
activations) with the same commands, and the table says whether each engine arrives in the
target state (the executor's dwell), the median gap between the two thetas, and how closely
the twin's start matches rapier's. OUT/deliberate.json and OUT/deliberate.svg (theta against
time, both engines). `--deliberate OUT/successes.json` plays the same successes again, for
one change of the twin at a time.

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
from dataclasses import dataclass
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


# --- the plant's muscle law (host-sim/src/body/muscles.rs), for the plant-law twin ------------

TAU_ACT_S = 0.015
TAU_DEACT_S = 0.050
FL_GAMMA = 0.45
V_MAX_PER_S = 10.0
FV_A = 0.25
FV_ECCENTRIC_MAX = 1.8
PASSIVE_K = 4.0
PASSIVE_STRAIN = 0.6


class PlantMuscles:
    """The plant's activation dynamics and Hill force for every muscle, vectorised: the same
    formulas as `activation_step` and `HillParams::force` (host-sim/src/body/muscles.rs), in
    f64 (the plant computes in f32; the twin is judged by its statistics, not its bits)."""

    def __init__(self, model):
        """From a plant-law twin (`rollover body --mjcf-muscles plant`): each actuator's `user`
        data holds its muscle's fmax (N), optimal fibre length (m), tendon length (m) and
        maximum shortening velocity (m/s), the plant's f32 values."""
        import numpy as np

        if model.nuser_actuator < 4:
            raise ValueError("not a plant-law twin: its actuators carry no Hill constants "
                             "(export it with rollover body --mjcf-muscles plant)")
        u = np.array(model.actuator_user[:, :4], dtype=np.float64)
        self.fmax, self.lopt, self.tendon, self.vmax = u[:, 0], u[:, 1], u[:, 2], u[:, 3]
        self.a = np.zeros(model.nu)

    def step_activation(self, u, dt):
        import numpy as np

        a = self.a
        tau = np.where(u > a, TAU_ACT_S * (0.5 + 1.5 * a), TAU_DEACT_S / (0.5 + 1.5 * a))
        self.a = u + (a - u) * np.exp(-dt / tau)

    def force(self, a, length, velocity):
        """Tension in N for activations `a`, path lengths `length` (m) and lengthening
        velocities `velocity` (m/s)."""
        import numpy as np

        l = (length - self.tendon) / self.lopt
        v = velocity / self.vmax
        fl = np.exp(-((l - 1.0) ** 2) / FL_GAMMA)
        c2 = (1.0 + 1.0 / FV_A) / (FV_ECCENTRIC_MAX - 1.0)
        c1 = FV_ECCENTRIC_MAX * c2
        short = np.where(v <= -1.0, 0.0, (1.0 + v) / (1.0 - v / FV_A))
        long_ = (1.0 + c1 * v) / (1.0 + c2 * v)
        fv = np.where(v <= 0.0, short, long_)
        fp = np.where(
            l <= 1.0, 0.0, (np.exp(PASSIVE_K * (l - 1.0) / PASSIVE_STRAIN) - 1.0) / (math.exp(PASSIVE_K) - 1.0)
        )
        return np.maximum(self.fmax * (a * fl * fv + fp), 0.0)


@dataclass
class Overrides:
    """Changes to the exported twin for a sensitivity run, one at a time (None: the
    export's). `integrator` (MuJoCo's name, lower case), `vmax` (MuJoCo muscles' maximum
    velocity, optimal lengths/s), `timeconst` and `dampratio` (contact solref), `solimp`
    (contact impedance, three numbers), `friction` (every geom's sliding friction),
    `timestep` (s, must divide the tick), `range_slack` (rad, both ends of every hinge),
    `strength` (every fmax of the plant's law times this), the joint springs'
    `stiffness_scale` and `damping_scale`, the friction `cone` ("pyramidal" or "elliptic")
    and `impratio`."""

    integrator: str | None = None
    vmax: float | None = None
    timeconst: float | None = None
    dampratio: float | None = None
    solimp: list | None = None
    friction: float | None = None
    timestep: float | None = None
    range_slack: float | None = None
    strength: float | None = None
    stiffness_scale: float | None = None
    damping_scale: float | None = None
    cone: str | None = None
    impratio: float | None = None


def load_twin(xml: Path, plant: bool, ov: Overrides):
    """The model with the overrides applied, and with `plant` the plant's muscles for its
    tension controls (`rollover body --mjcf-muscles plant`)."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(xml))
    muscles = None
    if plant:
        muscles = PlantMuscles(m)
        if ov.strength is not None:
            muscles.fmax = muscles.fmax * ov.strength
    if ov.integrator:
        m.opt.integrator = getattr(mujoco.mjtIntegrator, "mjINT_" + ov.integrator.upper())
    if ov.vmax is not None:
        if plant:
            raise ValueError("--vmax is a parameter of MuJoCo's muscles, not of the plant's law")
        # Muscle parameter 6 (vmax, optimal lengths per second) of gain and bias.
        m.actuator_gainprm[:, 6] = ov.vmax
        m.actuator_biasprm[:, 6] = ov.vmax
    if ov.timeconst is not None:
        m.geom_solref[:, 0] = ov.timeconst
    if ov.dampratio is not None:
        m.geom_solref[:, 1] = ov.dampratio
    if ov.cone is not None:
        m.opt.cone = getattr(mujoco.mjtCone, "mjCONE_" + ov.cone.upper())
    if ov.impratio is not None:
        m.opt.impratio = ov.impratio
    if ov.solimp is not None:
        m.geom_solimp[:, 0:3] = ov.solimp
    if ov.friction is not None:
        m.geom_friction[:, 0] = ov.friction
    if ov.timestep is not None:
        m.opt.timestep = ov.timestep
    if ov.stiffness_scale is not None:
        m.jnt_stiffness[:] *= ov.stiffness_scale
    if ov.damping_scale is not None:
        m.dof_damping[:] *= ov.damping_scale
    if ov.range_slack is not None:
        hinge = m.jnt_type == mujoco.mjtJoint.mjJNT_HINGE
        m.jnt_range[hinge, 0] -= ov.range_slack
        m.jnt_range[hinge, 1] += ov.range_slack
    return m, muscles


def steps_per_tick(m, tick_s: float) -> int:
    steps = round(tick_s / m.opt.timestep)
    if abs(steps * m.opt.timestep - tick_s) > 1e-9:
        raise ValueError(f"timestep {m.opt.timestep} does not divide the {tick_s} s tick")
    return steps


def twin_tick(m, d, muscles, u, steps: int) -> None:
    """One 20 ms tick of commands `u` (146 activations) held over `steps` physics steps."""
    import mujoco
    import numpy as np

    if muscles is None:
        d.ctrl[:] = u
        mujoco.mj_step(m, d, nstep=steps)
        return
    u = np.asarray(u, dtype=np.float64)
    dt = m.opt.timestep
    for _ in range(steps):
        # As the plant: the activation first, then the force from it and the path.
        muscles.step_activation(u, dt)
        d.ctrl[:] = muscles.force(muscles.a, d.ten_length, d.ten_velocity)
        mujoco.mj_step(m, d)


def chest_theta(d, chest: int) -> float:
    """theta from the chest's orientation (the head rides on it): gravity in the chest frame
    (x cranial, y anterior, z left), atan2(g_z, g_y) in [0, 2 pi)."""
    r = d.xmat[chest].reshape(3, 3)
    g = -r[2, :]  # R^T (0, 0, -1)
    return math.atan2(g[2], g[1]) % (2 * math.pi)


def run_mujoco(xml: Path, commands, tick_s: float, plant: bool, ov: Overrides):
    """Drives the model with `commands` held over each tick; returns theta per tick, the
    wall time of the loop and what the model ran with."""
    import mujoco
    import numpy as np

    m, muscles = load_twin(xml, plant, ov)
    d = mujoco.MjData(m)
    if m.nu != commands.shape[1]:
        raise ValueError(f"model has {m.nu} actuators, commands have {commands.shape[1]}")
    steps = steps_per_tick(m, tick_s)
    chest = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "chest")
    ticks = commands.shape[0]
    thetas = np.empty(ticks, dtype=np.float32)
    max_ncon = 0
    bad_tick = None
    start = time.perf_counter()
    for t in range(ticks):
        twin_tick(m, d, muscles, commands[t], steps)
        thetas[t] = chest_theta(d, chest)
        if d.ncon > max_ncon:
            max_ncon = d.ncon
        if bad_tick is None and not np.isfinite(d.qpos).all():
            bad_tick = t
            break
    wall = time.perf_counter() - start
    return thetas[: (bad_tick if bad_tick is not None else ticks)], wall, dict(
        model_info(m, d, plant, steps), max_contacts=int(max_ncon), non_finite_at_tick=bad_tick)


def model_info(m, d, plant: bool, steps: int) -> dict:
    import mujoco

    warnings = {
        mujoco.mjtWarning(i).name: int(d.warning[i].number)
        for i in range(len(d.warning))
        if d.warning[i].number
    }
    return {
        "mujoco_version": mujoco.__version__,
        "bodies": int(m.nbody - 1),
        "joints": int(m.njnt),
        "actuators": int(m.nu),
        "mass_kg": float(m.body_mass.sum()),
        "timestep_s": float(m.opt.timestep),
        "integrator": mujoco.mjtIntegrator(m.opt.integrator).name,
        "muscles": "plant" if plant else "mujoco",
        "muscle_vmax": None if plant else float(m.actuator_gainprm[0, 6]),
        "contact_timeconst_s": float(m.geom_solref[0, 0]),
        "contact_dampratio": float(m.geom_solref[0, 1]),
        "contact_solimp": [float(x) for x in m.geom_solimp[0, 0:3]],
        "friction": float(m.geom_friction[0, 0]),
        "cone": mujoco.mjtCone(m.opt.cone).name,
        "impratio": float(m.opt.impratio),
        "steps_per_tick": steps,
        "warnings": warnings,
    }


def overrides(args, solimp) -> Overrides:
    return Overrides(integrator=args.integrator, vmax=args.vmax, timeconst=args.timeconst,
                     dampratio=args.dampratio, solimp=solimp, friction=args.friction,
                     timestep=args.timestep, range_slack=args.range_slack,
                     strength=args.strength, stiffness_scale=args.stiffness_scale,
                     damping_scale=args.damping_scale, cone=args.cone, impratio=args.impratio)


# --- deliberate rolls: a rapier plant state in the twin ------------------------------------

# The rapier world (y up) in MuJoCo's (z up): +90 degrees about x, as the export turns its
# root body (host-sim/src/body/mjcf.rs, "Frames and bodies"). Quaternions here are
# MuJoCo's (w, x, y, z).
ROOT_TURN = (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0)


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def qconj(q):
    return (q[0], -q[1], -q[2], -q[3])


def qmat(q):
    w, x, y, z = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def to_world(v):
    """A rapier-world vector in MuJoCo's world: (x, y, z) -> (x, -z, y)."""
    return [v[0], -v[2], v[1]]


def set_plant_state(m, d, start, links):
    """Puts the twin in the rapier plant's state `start` (`rollover successes`): the root's
    free joint from the pelvis pose; each hinge from its link's rotation relative to its
    parent (one hinge: the angle about its axis, `2 atan2(q_v . n, q_w)` as rapier measures
    it; three hinges about x, y, z: the intrinsic x-y-z Euler angles, which is how MuJoCo
    composes them, so the link's orientation is rapier's exactly); qvel the least-squares fit
    of every link's centre-of-mass velocity and angular velocity through the body Jacobians.
    Returns the largest link position error (m), orientation error (rad), velocity residual
    (m/s and rad/s) and the hinges that start outside their range."""
    import mujoco
    import numpy as np

    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in links]
    if min(ids) < 0:
        raise ValueError(f"the twin lacks a link of the run's body: {links}")
    link_of = {b: i for i, b in enumerate(ids)}
    quat = [qmul(ROOT_TURN, (p[6], p[3], p[4], p[5])) for p in start["poses"]]
    pos = [to_world(p[:3]) for p in start["poses"]]
    d.qpos[:] = m.qpos0
    outside = []
    for b in ids:
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                a = m.jnt_qposadr[j]
                d.qpos[a:a + 3] = pos[link_of[b]]
                d.qpos[a + 3:a + 7] = quat[link_of[b]]
        n = m.body_jntnum[b]
        parent = m.body_parentid[b]
        if n == 0 or m.jnt_type[m.body_jntadr[b]] == mujoco.mjtJoint.mjJNT_FREE:
            continue
        rel = qmul(qconj(quat[link_of[parent]]), quat[link_of[b]])
        if rel[0] < 0:
            rel = tuple(-x for x in rel)
        j0 = m.body_jntadr[b]
        axes = [tuple(m.jnt_axis[j]) for j in range(j0, j0 + n)]
        if n == 1:
            ax = axes[0]
            angles = [2 * math.atan2(rel[1] * ax[0] + rel[2] * ax[1] + rel[3] * ax[2], rel[0])]
        elif n == 3 and axes == [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]:
            r = qmat(rel)  # = Rx(a) Ry(b) Rz(c)
            angles = [math.atan2(-r[1][2], r[2][2]), math.asin(max(-1.0, min(1.0, r[0][2]))),
                      math.atan2(-r[0][1], r[0][0])]
        else:
            raise ValueError(f"body {links[link_of[b]]}: joints {axes} are not one hinge or an "
                             "x-y-z hinge triple")
        for k, (j, q) in enumerate(zip(range(j0, j0 + n), angles)):
            d.qpos[m.jnt_qposadr[j]] = q
            lo, hi = m.jnt_range[j]
            if m.jnt_limited[j] and not lo <= q <= hi:
                outside.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j))
    mujoco.mj_kinematics(m, d)
    pos_err = max(float(np.linalg.norm(d.xpos[b] - pos[link_of[b]])) for b in ids)
    rot_err = 0.0
    for b in ids:
        dq = qmul(qconj(tuple(d.xquat[b])), quat[link_of[b]])
        rot_err = max(rot_err, 2 * math.acos(min(1.0, abs(dq[0]))))
    # Velocities: J qvel = (v_com, w) of every link, in the least-squares sense.
    mujoco.mj_comPos(m, d)
    rows, target = [], []
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for b in ids:
        mujoco.mj_jacBodyCom(m, d, jacp, jacr, b)
        rows += [jacp.copy(), jacr.copy()]
        target += [to_world(start["linvel"][link_of[b]]), to_world(start["angvel"][link_of[b]])]
    jac, target = np.vstack(rows), np.concatenate(target)
    d.qvel[:] = np.linalg.lstsq(jac, target, rcond=None)[0]
    resid = (jac @ d.qvel - target).reshape(-1, 2, 3)
    mujoco.mj_forward(m, d)
    return {
        "position_error_m": pos_err,
        "orientation_error_rad": rot_err,
        "velocity_residual_m_s": float(np.abs(resid[:, 0]).max()),
        "velocity_residual_rad_s": float(np.abs(resid[:, 1]).max()),
        "hinges_outside_range": outside,
    }


def in_state(state, theta: float) -> bool:
    """StableState::contains: the counter-clockwise arc from lower to upper (core/src/states.rs)."""
    arc = lambda a, b: (b - a) + (2 * math.pi if b - a < 0 else 0.0)
    return arc(state["lower_rad"], theta) <= arc(state["lower_rad"], state["upper_rad"])


def label_of(states, theta: float):
    return next((s["label"] for s in states if in_state(s, theta)), None)


def deliberate(file: Path, xml: Path, ov: Overrides) -> dict:
    """Plays every success of `file` (`rollover successes`) in the twin from its rapier start
    state; returns the per-success table."""
    import mujoco
    import numpy as np

    rec = json.loads(file.read_text())
    m, muscles = load_twin(xml, True, ov)
    d = mujoco.MjData(m)
    steps = steps_per_tick(m, rec["tick_s"])
    chest = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "chest")
    states, dwell = rec["states"], rec["target_dwell_ticks"]
    rows = []
    for s in rec["successes"]:
        mujoco.mj_resetData(m, d)
        fit = set_plant_state(m, d, s["start"], rec["links"])
        muscles.a = np.array(s["start"]["activations"], dtype=np.float64)
        thetas, arrived, run_in, unstable = [], None, 0, None
        for k, u in enumerate(s["commands"]):
            twin_tick(m, d, muscles, u, steps)
            if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
                # MuJoCo has reset the state to the model's pose: the rest is not a play.
                unstable = k + 1
                break
            th = chest_theta(d, chest)
            thetas.append(th)
            run_in = run_in + 1 if label_of(states, th) == s["to"] else 0
            if run_in >= dwell and arrived is None:
                arrived = k + 1
        rapier = [math.nan if x is None else x for x in s["rapier_theta_rad"]]
        # How closely the twin follows: the median angular distance to rapier's theta.
        gap = [abs((a - b + math.pi) % (2 * math.pi) - math.pi)
               for a, b in zip(rapier, thetas) if math.isfinite(a)]
        rows.append({
            "transition": s["transition"],
            "start_tick": s["start_tick"],
            "ticks": len(s["commands"]),
            "rapier_equal_ticks": s["rapier_equal_ticks"],
            "rapier_arrived_after": s["rapier_arrived_after"],
            "mujoco_arrived_after": arrived,
            "mujoco_unstable_at_tick": unstable,
            "median_gap_deg": math.degrees(float(np.median(gap))) if gap else math.nan,
            "start_fit": fit,
            "rapier_theta_deg": [math.degrees(x) for x in rapier],
            "mujoco_theta_deg": [math.degrees(x) for x in thetas],
        })
    return {"successes_file": str(file), "states": states, "rows": rows,
            "model": model_info(m, d, True, steps)}


def deliberate_svg(result: dict, path: Path) -> None:
    """theta against time for both engines, one panel per success (a plain SVG, so that the
    venv needs no plotting package)."""
    rows = result["rows"]
    cols, pw, ph = 2, 420, 170
    w, h = cols * pw, ((len(rows) + cols - 1) // cols) * ph + 30
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
           f'font-family="sans-serif" font-size="11">',
           f'<rect width="{w}" height="{h}" fill="white"/>',
           '<text x="10" y="18" font-size="13">theta (deg, 0-360) against time: '
           '<tspan fill="#1f77b4">rapier</tspan>, <tspan fill="#d62728">MuJoCo twin</tspan>; '
           'grey bands: the target state</text>']
    for i, r in enumerate(rows):
        x0, y0 = (i % cols) * pw + 40, (i // cols) * ph + 40
        iw, ih = pw - 60, ph - 40
        n = max(r["ticks"], 2)
        X = lambda k: x0 + iw * k / (n - 1)
        Y = lambda deg: y0 + ih * (1 - deg / 360.0)
        st = next(s for s in result["states"] if s["label"] == ord(r["transition"][-1]) - 65)
        lo, hi = math.degrees(st["lower_rad"]), math.degrees(st["upper_rad"])
        bands = [(lo, hi)] if lo <= hi else [(lo, 360.0), (0.0, hi)]
        for a, b in bands:
            out.append(f'<rect x="{x0}" y="{Y(b):.1f}" width="{iw}" height="{Y(a) - Y(b):.1f}" '
                       'fill="#e6e6e6"/>')
        out.append(f'<rect x="{x0}" y="{y0}" width="{iw}" height="{ih}" fill="none" stroke="#888"/>')
        for deg in (0, 90, 180, 270, 360):
            out.append(f'<text x="{x0 - 4}" y="{Y(deg) + 4:.1f}" text-anchor="end">{deg}</text>')
        for key, colour in (("rapier_theta_deg", "#1f77b4"), ("mujoco_theta_deg", "#d62728")):
            pts, seg = [], []
            prev = None
            for k, deg in enumerate(r[key]):
                if not math.isfinite(deg) or (prev is not None and abs(deg - prev) > 180):
                    if len(seg) > 1:
                        pts.append(seg)
                    seg = []
                if math.isfinite(deg):
                    seg.append(f"{X(k):.1f},{Y(deg):.1f}")
                prev = deg if math.isfinite(deg) else None
            if len(seg) > 1:
                pts.append(seg)
            for seg in pts:
                out.append(f'<polyline fill="none" stroke="{colour}" stroke-width="1.2" '
                           f'points="{" ".join(seg)}"/>')
        mj = r["mujoco_arrived_after"]
        out.append(f'<text x="{x0 + 4}" y="{y0 - 4}">{r["transition"]} from tick {r["start_tick"]}'
                   f' ({r["ticks"] * 0.02:.1f} s): rapier arrives at {r["rapier_arrived_after"]},'
                   f' MuJoCo {"at " + str(mj) if mj else "never"}</text>')
    out.append("</svg>")
    path.write_text("\n".join(out) + "\n")


# Operating points of the twin check: (activation, normalised fibre length, lengthening
# velocity over v_max), and the muscles checked (command order).
CHECK_POINTS = [(0.2, 1.0, 0.0), (0.7, 0.85, -0.2), (1.0, 1.15, 0.3)]
CHECK_MUSCLES = [0, 50, 100]


def parse_probe(probe: str):
    """`--probe M,I,R,W,N` as (mass kg, inertia kg m^2, distance m, spin rad/s, steps), or
    a one-line reason it is not."""
    try:
        mass, inertia, r, omega0, steps = (float(x) for x in probe.split(","))
    except ValueError:
        return None, f"--probe wants mass,inertia,distance,spin,steps, got {probe!r}"
    if not (mass > 0 and inertia > 0 and r >= 0 and math.isfinite(mass + inertia + r + omega0)
            and steps >= 1 and steps == int(steps)):
        return None, (f"--probe {probe!r}: mass and inertia > 0, distance >= 0, a finite "
                      "spin, steps a whole number >= 1")
    return (mass, inertia, r, omega0, int(steps)), None


HINGE_TRIPLE = re.compile(
    r'( *)<joint name="(\w+)_x" type="hinge" pos="([^"]*)" axis="1 0 0" limited="true" '
    r'range="([^"]*)" stiffness="([^"]*)" damping="([^"]*)"/>\n'
    r' *<joint name="\2_y" type="hinge" pos="\3" axis="0 1 0" limited="true" '
    r'range="([^"]*)" stiffness="\5" damping="\6"/>\n'
    r' *<joint name="\2_z" type="hinge" pos="\3" axis="0 0 1" limited="true" '
    r'range="([^"]*)" stiffness="\5" damping="\6"/>\n')


def ball_joints(xml_text: str, cone: str) -> tuple[str, int]:
    """The export's three hinges per ball joint (x, y, z at one anchor) as one MuJoCo `ball`
    joint with the same stiffness and damping, as rapier has one spherical joint: its limit
    is MuJoCo's cone on the whole rotation angle, the largest (`cone` "max") or the smallest
    ("min") of the three hinges' limits. Returns the model and the joints replaced."""
    def one(mt):
        ind, name, pos, rx, k, d, ry, rz = mt.groups()
        ends = [abs(float(v)) for r in (rx, ry, rz) for v in r.split()]
        limit = max(ends) if cone == "max" else min(ends)
        return (f'{ind}<joint name="{name}" type="ball" pos="{pos}" limited="true" '
                f'range="0 {limit!r}" stiffness="{k}" damping="{d}"/>\n')
    return HINGE_TRIPLE.subn(one, xml_text)


def check_damping(xml: Path, probe) -> None:
    """Probes every hinge of an exported twin alone, as host-sim/tests/joint_damping.rs
    probes the plant's joints: the hinge's stiffness and damping (read from the model),
    at the model's timestep and integrator, without gravity, between the world and a probe
    link (`probe` = mass kg, isotropic inertia kg m^2, distance of its centre from the
    joint m, initial spin rad/s, steps), spun from the neutral pose. Prints one JSON object
    per hinge with the angular velocity after every step; the test compares it with the
    damped oscillator's."""
    import mujoco

    mass, inertia, r, omega0, steps = probe
    m = mujoco.MjModel.from_xml_path(str(xml))
    integrator = mujoco.mjtIntegrator(m.opt.integrator).name.removeprefix("mjINT_").lower()
    for j in range(m.njnt):
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            continue
        k, d = float(m.jnt_stiffness[j]), float(m.dof_damping[m.jnt_dofadr[j]])
        one = mujoco.MjModel.from_xml_string(
            f'<mujoco><option timestep="{m.opt.timestep!r}" gravity="0 0 0"/><worldbody><body>'
            f'<joint type="hinge" axis="0 0 1" stiffness="{k!r}" damping="{d!r}"/>'
            f'<inertial pos="{r!r} 0 0" mass="{mass!r}" '
            f'diaginertia="{inertia!r} {inertia!r} {inertia!r}"/>'
            "</body></worldbody></mujoco>")
        one.opt.integrator = m.opt.integrator
        data = mujoco.MjData(one)
        data.qvel[0] = omega0
        omega = []
        for _ in range(steps):
            mujoco.mj_step(one, data)
            omega.append(float(data.qvel[0]))
        print(json.dumps({"joint": mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j),
                          "stiffness": k, "damping": d, "timestep_s": float(m.opt.timestep),
                          "integrator": integrator, "omega": omega}))


def check_twin(xml: Path) -> None:
    """The plant-law twin loads; every actuator is a -1 gain on its own tendon; a tension
    written to ctrl becomes that pull on the tendon (actuator_force = -tension, and the
    joint torques are the tendon's moment arms times it); prints, one JSON object per line,
    the plant law's tension at CHECK_POINTS for CHECK_MUSCLES (the constants from the
    model's actuator user data)."""
    import mujoco
    import numpy as np

    m = mujoco.MjModel.from_xml_path(str(xml))
    plant = PlantMuscles(m)
    n = len(plant.fmax)
    if m.nu != n or m.ntendon != n:
        sys.exit(f"check-twin: {m.nu} actuators and {m.ntendon} tendons for {n} muscles")
    if not (np.all(m.actuator_gainprm[:, 0] == -1.0) and np.all(m.actuator_trnid[:, 0] == np.arange(n))):
        sys.exit("check-twin: the actuators are not -1 gains on their own tendons")
    d = mujoco.MjData(m)
    tension = 0.5 * plant.fmax
    d.ctrl[:] = tension
    mujoco.mj_forward(m, d)
    if not np.allclose(d.actuator_force, -tension, rtol=1e-9, atol=1e-9):
        sys.exit("check-twin: the actuator force is not the tension written")
    # qfrc_actuator = J' f, with J the tendons' moment arms (ten_J), summed over muscles.
    if d.ten_J.size == m.ntendon * m.nv:
        ten_j = d.ten_J.reshape(m.ntendon, m.nv)
    else:  # sparse (MuJoCo's default for tendons)
        ten_j = np.zeros((m.ntendon, m.nv))
        mujoco.mju_sparse2dense(ten_j, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
    if not np.allclose(d.qfrc_actuator, ten_j.T @ (-tension), rtol=1e-7, atol=1e-9):
        sys.exit("check-twin: the joint torques are not the tendons' moment arms times the pull")
    for k in CHECK_MUSCLES:
        for a, l, v in CHECK_POINTS:
            length = plant.tendon[k] + l * plant.lopt[k]
            velocity = v * plant.vmax[k]
            aa = np.zeros(n)
            aa[k] = a
            ll = plant.tendon + plant.lopt
            ll[k] = length
            vv = np.zeros(n)
            vv[k] = velocity
            f = float(plant.force(aa, ll, vv)[k])
            print(json.dumps({"muscle": k, "activation": a, "length_m": float(length),
                              "velocity_m_s": float(velocity), "force_n": f}))
    print(f"check-twin: {xml} loads, {n} tension actuators on their tendons, MuJoCo {mujoco.__version__}",
          file=sys.stderr)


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
        help="override every muscle's MuJoCo vmax (the export's fit: 7.67) for a sensitivity "
        "run (with --muscles mujoco)",
    )
    ap.add_argument(
        "--muscles",
        choices=["plant", "mujoco"],
        default="plant",
        help="the twin's muscle law: the plant's own, computed here each step (default), or "
        "MuJoCo's muscle actuators with curves fitted to it",
    )
    ap.add_argument("--timeconst", type=float, default=None,
                    help="contact time constant (solref[0], s; the export: MuJoCo's 0.02)")
    ap.add_argument("--friction", type=float, default=None,
                    help="sliding friction of every geom (the export: the body's 0.8)")
    ap.add_argument("--timestep", type=float, default=None,
                    help="physics step, s, dividing the 20 ms tick (the export: 0.002)")
    ap.add_argument("--strength", type=float, default=None,
                    help="every muscle's Fmax times this (with --muscles plant; the export: 1)")
    ap.add_argument("--range-slack", type=float, default=None,
                    help="widen every hinge's range by this at both ends, rad (the export: 0)")
    ap.add_argument("--stiffness-scale", type=float, default=None,
                    help="every joint's stiffness times this (the export: rapier's)")
    ap.add_argument("--damping-scale", type=float, default=None,
                    help="every joint's damping times this (the export: rapier's)")
    ap.add_argument("--check-twin", metavar="MJCF", type=Path, default=None,
                    help="only check an exported plant-law twin (`rollover body --mjcf MJCF`): "
                    "it loads, its actuators pull on the tendons with the tension given; print "
                    "the plant law's tension at three operating points of three muscles "
                    "(host-sim/tests/mujoco_twin.rs compares them with the plant's)")
    ap.add_argument("--dampratio", type=float, default=None,
                    help="every geom's contact damping ratio, solref[1] (the export: 1)")
    ap.add_argument("--solimp", default=None, metavar="D0,DWIDTH,WIDTH",
                    help="every geom's contact impedance solimp[0:3] (the export: MuJoCo's "
                    "0.9,0.95,0.001); nearer 1 is harder")
    ap.add_argument("--cone", choices=["pyramidal", "elliptic"], default=None,
                    help="MuJoCo's friction cone (the export: pyramidal; rapier's is a circle)")
    ap.add_argument("--impratio", type=float, default=None,
                    help="MuJoCo's ratio of frictional to normal constraint impedance (the "
                    "export: 1; larger means less creep below the friction limit)")
    ap.add_argument("--ball-joints", choices=["max", "min"], default=None,
                    help="each ball joint as one MuJoCo ball (as rapier's spherical joint) "
                    "instead of three hinges, its cone the largest or the smallest hinge limit")
    ap.add_argument("--check-damping", metavar="MJCF", type=Path, default=None,
                    help="only probe every hinge of an exported twin alone (needs --probe): "
                    "print its spin after every step (host-sim/tests/joint_damping.rs "
                    "compares it with the damped oscillator's, as for the plant's joints)")
    ap.add_argument("--probe", default=None, metavar="M,I,R,W,N",
                    help="the probe link of --check-damping: mass kg, inertia kg m^2, "
                    "distance from the joint m, initial spin rad/s, steps")
    ap.add_argument("--deliberate", metavar="RUN", type=Path, default=None,
                    help="deliberate rolls: play --count recorded successes of the explore run "
                    "RUN (`rollover successes`) in the twin from their rapier start states, "
                    "with the run's own commands; print whether each arrives in its target in "
                    "both engines, write OUT/deliberate.json and OUT/deliberate.svg")
    ap.add_argument("--shuffled", action="store_true",
                    help="the shuffled control in both engines: the seed's random-walk series "
                    "shuffled in time (`rollover commands --raw --shuffled`, `rollover explore "
                    "--commands shuffled`)")
    ap.add_argument("--in-air", action="store_true",
                    help="the body without floor or gravity in both engines from the build pose "
                    "(`rollover in-air`), --seconds of the seed's commands: every joint's "
                    "rotation compared between MuJoCo, the plant and rapier with 30 and with 3 "
                    "solver iterations; OUT/in_air.json")
    ap.add_argument("--count", type=int, default=10,
                    help="successes played with --deliberate (10)")
    args = ap.parse_args()
    if args.check_damping:
        if args.probe is None:
            ap.error("--check-damping needs --probe M,I,R,W,N")
        probe, why = parse_probe(args.probe)
        if why:
            ap.error(why)
        check_damping(args.check_damping, probe)
        return
    if args.check_twin:
        check_twin(args.check_twin)
        return
    if not (args.seconds > 0):
        ap.error("--seconds must be > 0")
    solimp = None
    if args.solimp is not None:
        try:
            solimp = [float(x) for x in args.solimp.split(",")]
        except ValueError:
            ap.error(f"--solimp wants three numbers D0,DWIDTH,WIDTH, got {args.solimp!r}")
        if len(solimp) != 3 or not (0 < solimp[0] < 1 and 0 < solimp[1] < 1 and solimp[2] > 0):
            ap.error(f"--solimp {args.solimp!r}: D0 and DWIDTH in (0, 1), WIDTH > 0")
    for name in ("timeconst", "friction", "timestep", "strength", "stiffness_scale",
                 "damping_scale", "dampratio", "impratio"):
        v = getattr(args, name)
        if v is not None and not (v > 0):
            ap.error(f"--{name.replace('_', '-')} must be > 0")

    out = args.out or target_dir() / "mujoco-bench"
    out.mkdir(parents=True, exist_ok=True)
    exe = args.rollover or target_dir() / "release" / "rollover"
    if args.deliberate is not None:
        if args.muscles != "plant" or args.ball_joints:
            ap.error("--deliberate plays the plant-law twin with its hinges (no --muscles "
                     "mujoco, no --ball-joints)")
        if not 1 <= args.count <= 1000:
            ap.error("--count must be in 1-1000")
        d = args.deliberate
        if not ((d / "run.trace").is_file()
                or (d.is_file() and (d.parent / "twin.xml").is_file())):
            ap.error(f"--deliberate {d}: neither an explore run (no run.trace) nor a "
                     "successes.json with its twin.xml beside it")
    if args.in_air and (args.muscles != "plant" or args.ball_joints or args.deliberate):
        ap.error("--in-air plays the plant-law twin with its hinges (no --muscles mujoco, no "
                 "--ball-joints, no --deliberate)")
    if args.rollover is None and not args.no_build:
        run(["cargo", "build", "--release", "-p", "rollover-host-sim"], cwd=REPO)
    exe = str(exe)
    if args.deliberate is not None:
        main_deliberate(args, exe, out, overrides(args, solimp))
        return
    if args.in_air:
        main_in_air(args, exe, out, overrides(args, solimp))
        return
    secs, seed, age = f"{args.seconds:g}", str(args.seed), f"{args.age_months:g}"

    xml = out / "infant.xml"
    run([exe, "body", "--age-months", age, "--mjcf", str(xml), "--mjcf-muscles", args.muscles])
    if args.ball_joints:
        text, n = ball_joints(xml.read_text(), args.ball_joints)
        if n == 0:
            sys.exit("mujoco-bench: --ball-joints found no hinge triple in the export")
        xml.write_text(text)
        print(f"mujoco-bench: {n} hinge triples as ball joints ({args.ball_joints} cone)",
              file=sys.stderr)
    plant = args.muscles == "plant"
    if args.strength is not None and not plant:
        ap.error("--strength scales the plant's law (--muscles plant)")
    shuffled = ["--shuffled"] if args.shuffled else []
    run([exe, "commands", "--seconds", secs, "--seed", seed, "--out", str(out / "commands"), "--raw",
         *shuffled])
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
    thetas, wall, info = run_mujoco(xml, commands, tick_s, plant, overrides(args, solimp))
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
        "commands": "shuffled" if args.shuffled else "random-walk",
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
             "--out", str(rdir), "--quiet",
             *(["--commands", "shuffled"] if args.shuffled else [])])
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
    kind = "shuffled random-walk" if args.shuffled else "random-walk"
    print(f"same body, same {sim_s:g} s of seed-{args.seed} {kind} commands, 2 ms steps, 20 ms tick, one thread:")
    print(f"  rapier : {rapier_speed:7.1f} x real time  ({bench.strip()})")
    law = "the plant's muscle law" if plant else f"MuJoCo muscles, vmax {info['muscle_vmax']:g}"
    print(f"  MuJoCo : {mj_speed:7.1f} x real time  ({mj_sim:g} s in {wall:.1f} s wall, MuJoCo {info['mujoco_version']}, {info['integrator']}, {law}, contact timeconst {info['contact_timeconst_s']:g} s, dampratio {info['contact_dampratio']:g}, solimp {','.join(f'{x:g}' for x in info['contact_solimp'])}, friction {info['friction']:g} ({info['cone']}, impratio {info['impratio']:g}), step {info['timestep_s']:g} s)")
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


def rel_quats(quats, parents):
    """Each non-root link's rotation relative to its parent, (w, x, y, z)."""
    return [qmul(qconj(quats[p]), quats[i]) for i, p in enumerate(parents) if p is not None]


def qangle(a, b) -> float:
    """The angle of the rotation from a to b, rad."""
    dot = abs(sum(x * y for x, y in zip(a, b)))
    return 2 * math.acos(min(1.0, dot))


IN_AIR_CHECKPOINTS_S = [0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0, 60.0]


def in_air_compare(ref: dict, other_quats, parents, tick_s: float) -> list:
    """Per checkpoint: the median and largest over the joints of the angle between the two
    engines' relative rotations (deg), the reference's median joint excursion from neutral
    (deg) and the pelvis's orientation difference (deg)."""
    rows = []
    n = len(ref["poses"]) - 1
    for t_s in IN_AIR_CHECKPOINTS_S:
        k = round(t_s / tick_s)
        if k > n or k >= len(other_quats):
            break
        rq = [(p[6], p[3], p[4], p[5]) for p in ref["poses"][k]]
        oq = other_quats[k]
        ra, oa = rel_quats(rq, parents), rel_quats(oq, parents)
        diff = sorted(math.degrees(qangle(a, b)) for a, b in zip(ra, oa))
        excursion = sorted(math.degrees(qangle((1, 0, 0, 0), a)) for a in ra)
        rows.append({
            "t_s": t_s,
            "joint_gap_median_deg": diff[len(diff) // 2],
            "joint_gap_max_deg": diff[-1],
            "excursion_median_deg": excursion[len(excursion) // 2],
            "pelvis_gap_deg": math.degrees(qangle(rq[0], oq[0])),
        })
    return rows


def main_in_air(args, exe: str, out: Path, ov: Overrides) -> None:
    """The body without floor or gravity in both engines (`rollover in-air`), with rapier at
    30 solver iterations (near converged) and at 3 (the plant's until issue 25) beside them."""
    import mujoco
    import numpy as np

    secs, seed, age = f"{args.seconds:g}", str(args.seed), f"{args.age_months:g}"
    xml = out / "infant.xml"
    run([exe, "body", "--age-months", age, "--mjcf", str(xml)])
    run([exe, "commands", "--seconds", secs, "--seed", seed, "--out", str(out / "commands"),
         "--raw"])
    commands, tick_us, _ = read_commands(out / "commands" / "commands.f32")
    tick_s = tick_us * 1e-6
    files = {}
    variants = (("rapier", []), ("rapier-30-iterations", ["--solver-iterations", "30"]),
                ("rapier-3-iterations", ["--solver-iterations", "3"]))
    for name, extra in variants:
        files[name] = out / f"in_air_{name}.json"
        run([exe, "in-air", "--seconds", secs, "--seed", seed, "--age-months", age,
             "--out", str(files[name]), *extra])
    ref = json.loads(files["rapier"].read_text())
    conv = json.loads(files["rapier-30-iterations"].read_text())
    old = json.loads(files["rapier-3-iterations"].read_text())
    parents = ref["parents"]
    as_quats = lambda rec: [[(p[6], p[3], p[4], p[5]) for p in tick] for tick in rec["poses"]]

    m, muscles = load_twin(xml, True, ov)
    m.opt.gravity[:] = 0.0
    floor = m.geom_bodyid == 0
    m.geom_contype[floor] = 0
    m.geom_conaffinity[floor] = 0
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in ref["links"]]
    steps = steps_per_tick(m, tick_s)

    def frame():
        return [qmul(qconj(ROOT_TURN), tuple(d.xquat[b])) for b in ids]

    start_gap = max(float(np.linalg.norm(d.xpos[b] - to_world(p[:3])))
                    for b, p in zip(ids, ref["poses"][0]))
    mj = [frame()]
    wall = time.perf_counter()
    for t in range(int(ref["ticks"])):
        twin_tick(m, d, muscles, commands[t], steps)
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            print(f"mujoco-bench: MuJoCo unstable at tick {t + 1}", file=sys.stderr)
            break
        mj.append(frame())
    wall = time.perf_counter() - wall
    result = {
        "seconds": args.seconds,
        "seed": args.seed,
        "age_months": args.age_months,
        "build_pose_gap_m": start_gap,
        "mujoco_vs_rapier": in_air_compare(ref, mj, parents, tick_s),
        "rapier_vs_rapier30": in_air_compare(conv, as_quats(ref), parents, tick_s),
        "mujoco_vs_rapier30": in_air_compare(conv, mj, parents, tick_s),
        "rapier3_vs_rapier30": in_air_compare(conv, as_quats(old), parents, tick_s),
        "model": model_info(m, d, True, steps),
        "mujoco_wall_s": wall,
    }
    (out / "in_air.json").write_text(json.dumps(result, indent=1) + "\n")
    print()
    print(f"in the air (no floor, no gravity), {secs} s of seed-{seed} random-walk commands from "
          f"the build pose at rest (the two engines' build poses {1000 * start_gap:.2f} mm apart):")
    print("  every joint's rotation relative to its parent: the angle between two runs' rotations, "
          "median / largest over the 10 joints, deg")
    print(f"  {'t s':>5}  {'MuJoCo - plant':>15}  {'plant - 30 it':>15}  {'MuJoCo - 30 it':>15}  "
          f"{'3 it - 30 it':>15}  {'plant excursion':>15}")
    keys = ("mujoco_vs_rapier", "rapier_vs_rapier30", "mujoco_vs_rapier30", "rapier3_vs_rapier30")
    for rows in zip(*(result[k] for k in keys)):
        cells = "  ".join(f"{r['joint_gap_median_deg']:>7.2f} / {r['joint_gap_max_deg']:<5.2f}"
                          for r in rows)
        print(f"  {rows[0]['t_s']:>5g}  {cells}  {rows[0]['excursion_median_deg']:>15.1f}")
    print(f"wrote {out / 'in_air.json'}")


def main_deliberate(args, exe: str, out: Path, ov: Overrides) -> None:
    if args.deliberate.is_file():
        # Played before: the same successes and twin, other overrides.
        file, xml = args.deliberate, args.deliberate.parent / "twin.xml"
    else:
        file, xml = out / "successes.json", out / "twin.xml"
        run([exe, "successes", str(args.deliberate), "--count", str(args.count), "--out",
             str(file), "--mjcf", str(xml)])
    result = deliberate(file, xml, ov)
    (out / "deliberate.json").write_text(json.dumps(result, indent=1) + "\n")
    deliberate_svg(result, out / "deliberate.svg")
    rows = result["rows"]
    print()
    print(f"recorded successes of {args.deliberate}, each from its own rapier start state, "
          "the run's commands in both engines:")
    print(f"  {'transition':10} {'start tick':>10} {'ticks':>5} {'rapier':>7} {'MuJoCo':>7} "
          f"{'gap deg':>7} {'pose err':>9} {'rot err':>8} {'v resid':>8}  hinges outside range")
    for r in rows:
        f = r["start_fit"]
        arr = lambda a: "-" if a is None else str(a)
        print(f"  {r['transition']:10} {r['start_tick']:>10} {r['ticks']:>5} "
              f"{arr(r['rapier_arrived_after']):>7} {arr(r['mujoco_arrived_after']):>7} "
              f"{r['median_gap_deg']:>7.1f} "
              f"{1000 * f['position_error_m']:>7.2f}mm {f['orientation_error_rad']:>8.4f} "
              f"{f['velocity_residual_rad_s']:>8.4f}  {len(f['hinges_outside_range'])}")
    rapier = sum(r["rapier_arrived_after"] is not None for r in rows)
    both = sum(r["rapier_arrived_after"] is not None and r["mujoco_arrived_after"] is not None
               for r in rows)
    gaps = sorted(r["median_gap_deg"] for r in rows)
    print(f"  rapier arrives in {rapier} of {len(rows)}; of those, MuJoCo in {both}; median "
          f"gap to rapier's theta {gaps[len(gaps) // 2]:.1f} deg (the median success's)")
    bad = [r["start_tick"] for r in rows if r["mujoco_unstable_at_tick"] is not None]
    if bad:
        print(f"  MuJoCo became unstable (bad acceleration, state reset) in the plays from "
              f"ticks {bad}: those count as not arrived")
    print(f"wrote {out / 'deliberate.json'} and {out / 'deliberate.svg'}")


if __name__ == "__main__":
    ensure_deps()
    if sys.argv[1:] == ["--install-only"]:
        import mujoco

        print(f"mujoco-bench: MuJoCo {mujoco.__version__} and numpy ready ({sys.executable})")
        sys.exit(0)
    main()
