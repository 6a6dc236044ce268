//! `RandomWalkDrift`: the paper's motor command generator (eq. 1-3), its snapshot and restore.
//!
//! Each muscle's command m_i is a random walk with a negative drift, clipped to [0, 1]:
//! Delta a ~ N(-B, sigma^2), a = m + Delta a, m = clip(a, 0, 1), once per Delta t. Muscles are
//! independent. The commands take the 256 levels k / 255 ([`COMMAND_LEVELS`], which says
//! why). They are a pure function of the generator state (the RNG state and the M current
//! levels), which is what makes a [`GeneratorSnapshot`] a complete description of every
//! command that follows it ("trials are seeds", docs/DESIGN.md).

use crate::config::TICK_S;
use crate::rng::{CoreRng, SeedableRng, rng_from_seed};

/// Parameters of the random walk with a drift (paper, eq. 1-3 and Fig. 2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriftParams {
    /// Delta t: interval between command changes, in seconds. Must be a positive whole multiple
    /// of the controller's tick period ([`TICK_S`], 20 ms); the paper uses 0.02.
    pub interval_s: f32,
    /// B: the drift, subtracted from every step, in command units (the command is normalised
    /// to [0, 1]) per Delta t. Must be finite and >= 0; the paper uses 0.02.
    pub drift: f32,
    /// sigma: standard deviation of a step, in command units per Delta t. Must be finite and
    /// > 0; the paper uses 0.1.
    pub sigma: f32,
}

impl DriftParams {
    /// The paper's parameters: Delta t = 20 ms, B = 0.02, sigma = 0.1 (section 3.2).
    pub const PAPER: Self = Self { interval_s: 0.02, drift: 0.02, sigma: 0.1 };

    /// Every field 0: not a valid configuration, only the placeholder of a parked
    /// controller (all of whose bytes are 0, so that a `static` holding one is in `.bss`).
    pub const ZEROED: Self = Self { interval_s: 0.0, drift: 0.0, sigma: 0.0 };

    /// Checks the parameters and returns how many controller ticks each command is held.
    pub fn validate(&self) -> Result<u32, ParamError> {
        let Self { interval_s, drift, sigma } = *self;
        if !(interval_s.is_finite() && drift.is_finite() && sigma.is_finite()) {
            return Err(ParamError::NonFinite);
        }
        if interval_s <= 0.0 {
            return Err(ParamError::IntervalNotPositive);
        }
        if drift < 0.0 {
            return Err(ParamError::NegativeDrift);
        }
        if sigma <= 0.0 {
            return Err(ParamError::SigmaNotPositive);
        }
        let ratio = interval_s / TICK_S;
        let ticks = libm::roundf(ratio);
        // 1e-3 of a tick: tolerates the decimal rounding of e.g. 0.06 s, rejects 30 ms.
        if ticks < 1.0 || libm::fabsf(ratio - ticks) > 1e-3 || ticks > 1.0e6 {
            return Err(ParamError::IntervalNotTickMultiple);
        }
        Ok(ticks as u32)
    }
}

impl Default for DriftParams {
    fn default() -> Self {
        Self::PAPER
    }
}

/// Why a [`DriftParams`] was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamError {
    /// A parameter is NaN or infinite.
    NonFinite,
    /// Delta t <= 0.
    IntervalNotPositive,
    /// Delta t is not a whole multiple (>= 1) of the 20 ms tick.
    IntervalNotTickMultiple,
    /// B < 0 (the drift must pull commands towards 0, eq. 1).
    NegativeDrift,
    /// sigma <= 0.
    SigmaNotPositive,
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::NonFinite => "a random-walk parameter is NaN or infinite",
            Self::IntervalNotPositive => "the command interval Delta t must be > 0",
            Self::IntervalNotTickMultiple => {
                "the command interval Delta t must be a whole multiple of the 20 ms tick"
            }
            Self::NegativeDrift => "the drift B must be >= 0",
            Self::SigmaNotPositive => "the step deviation sigma must be > 0",
        })
    }
}

impl core::error::Error for ParamError {}

/// Levels of a command: a command is one of the 256 values k / 255, k = 0..=255 (the state
/// of the walk is the level k, one byte per muscle).
///
/// Why a lattice: a trial is stored as a generator snapshot (docs/DESIGN.md, "Trials are
/// seeds"), and with the commands as bytes instead of f32 a snapshot is 168 instead of 604
/// bytes at M = 146, which is what lets the transition memory keep 32 successes and 32
/// failures of every transition in the Cortex-M4F's RAM. The resolution, 1/255 of the range,
/// is a quarter of a percent of the walk's step sigma = 0.1 (25.5 levels): a motor neuron's
/// rate over one 20 ms tick is far coarser than that. The walk itself is eq. 1-3 on the
/// lattice: each step's increment Delta a is rounded to the nearest level (ties away from 0),
/// which keeps its mean and adds a variance of 1/12 level^2 to its 650.
pub const COMMAND_LEVELS: usize = 256;

/// Levels per unit of command: the top level, 255, is the command 1.
pub const LEVELS_PER_UNIT: f32 = (COMMAND_LEVELS - 1) as f32;

/// The command of every level: `COMMAND_OF_LEVEL[k] = k / 255` (correctly rounded, the same
/// bits on every target; 0 and 1 exact).
pub const COMMAND_OF_LEVEL: [f32; COMMAND_LEVELS] = {
    let mut t = [0.0f32; COMMAND_LEVELS];
    let mut k = 0;
    while k < COMMAND_LEVELS {
        t[k] = k as f32 / LEVELS_PER_UNIT;
        k += 1;
    }
    t
};

/// The command of level `k`, in [0, 1].
#[inline(always)]
pub fn command_of(k: u8) -> f32 {
    // A u8 always indexes a 256-entry table: no bounds check, no panic path.
    COMMAND_OF_LEVEL[k as usize]
}

/// The complete state of a [`RandomWalkDrift`] at one tick: restoring it regenerates exactly
/// the commands of every following tick. 16 + M + 4 bytes (168 bytes at M = 146).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeneratorSnapshot<const M: usize> {
    /// xoshiro128++ state as little-endian bytes ([`CoreRng::state`]).
    pub rng_state: [u8; 16],
    /// The M command levels k_i (command k_i / 255, [`command_of`]) at the snapshot.
    pub levels: [u8; M],
    /// Ticks since the last command change, in [0, hold ticks); 0 when Delta t = 1 tick.
    pub phase: u32,
}

/// eq. 1-3 on the lattice for one muscle: Delta a = x sigma - B, rounded to the nearest level
/// (ties away from zero), then k = clip(k + Delta k, 0, 255). Every operation is an f32
/// multiply or subtract (correctly rounded everywhere) or integer arithmetic, so every target
/// gives the same level.
#[inline(always)]
fn walk(k: u8, x: f32, sigma: f32, drift: f32) -> u8 {
    let d = (x * sigma - drift) * LEVELS_PER_UNIT;
    // Float-to-int `as` truncates towards zero and saturates: |d| is far below i32's range.
    let step = if d >= 0.0 { (d + 0.5) as i32 } else { -((0.5 - d) as i32) };
    (k as i32 + step).clamp(0, LEVELS_PER_UNIT as i32) as u8
}

/// Random walk with a drift for `M` muscles (paper, eq. 1-3), on the 256 command levels of
/// [`COMMAND_LEVELS`].
///
/// Commands start at 0 (a relaxed infant) and reach their stationary distribution within a
/// few seconds. With the paper's parameters (20 ms, B = 0.02, sigma = 0.1), measured over
/// 4 x 10^5 ticks (8000 s) x 146 muscles, seed 1, by `stationary_mean_and_zero_fraction`
/// below: stationary mean command 0.1836 (the paper's Fig. 4 says 0.18; the f32 walk before
/// the levels gave 0.1835), 25.9 % of ticks at exactly 0 and 0.38 % at exactly 1.
#[derive(Clone, Debug)]
pub struct RandomWalkDrift<const M: usize> {
    params: DriftParams,
    hold_ticks: u32,
    rng: CoreRng,
    levels: [u8; M],
    phase: u32,
}

impl<const M: usize> RandomWalkDrift<M> {
    /// A generator with validated parameters, its RNG seeded from `seed`, all commands at 0.
    pub fn new(params: DriftParams, seed: u64) -> Result<Self, ParamError> {
        let hold_ticks = params.validate()?;
        Ok(Self { params, hold_ticks, rng: rng_from_seed(seed), levels: [0; M], phase: 0 })
    }

    /// A placeholder for const construction of a `static` controller (not a valid generator
    /// state): [`reseed`](Self::reseed) before the first step.
    pub(crate) const PARKED: Self = Self {
        params: DriftParams::ZEROED,
        hold_ticks: 0,
        rng: CoreRng::PLACEHOLDER,
        levels: [0; M],
        phase: 0,
    };

    /// Back, in place, to what [`new`](Self::new) gives for `params` and `seed`: the RNG
    /// seeded from `seed`, all commands at 0. On an error nothing changes.
    pub fn reseed(&mut self, params: DriftParams, seed: u64) -> Result<(), ParamError> {
        self.hold_ticks = params.validate()?;
        self.params = params;
        self.rng = rng_from_seed(seed);
        self.levels = [0; M];
        self.phase = 0;
        Ok(())
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &DriftParams {
        &self.params
    }

    /// Advances one controller tick and returns the command levels to apply during it (the
    /// commands are [`command_of`] them).
    ///
    /// Every `hold_ticks` ticks (1 with the paper's Delta t) each command takes one step of
    /// eq. 1-3; in between they are held. Cost: M normal draws on a step tick.
    //
    // Never inlined: inlined into `Controller::tick` of a `static` controller (the
    // Cortex-M4F's C ABI), the loop rebuilt the levels' absolute address on every iteration;
    // out of line it addresses them from `self` in a register.
    #[inline(never)]
    pub fn step(&mut self) -> &[u8; M] {
        if self.phase == 0 {
            let (sigma, drift) = (self.params.sigma, self.params.drift);
            // A local copy, whose address never escapes (the ziggurat's slow path gets a
            // temporary copy of it), keeps the four state words in registers across the loop.
            let mut rng = self.rng;
            for k in self.levels.iter_mut() {
                *k = walk(*k, rng.standard_normal(), sigma, drift);
            }
            self.rng = rng;
        }
        self.phase += 1;
        if self.phase >= self.hold_ticks {
            self.phase = 0;
        }
        &self.levels
    }

    /// [`step`](Self::step), the commands written into `out`.
    pub fn step_into(&mut self, out: &mut [f32; M]) {
        self.step();
        self.commands_into(out);
    }

    /// The command levels of the last [`step`](Self::step) (all 0 before the first).
    pub fn levels(&self) -> &[u8; M] {
        &self.levels
    }

    /// The commands of the last [`step`](Self::step), written into `out`.
    pub fn commands_into(&self, out: &mut [f32; M]) {
        for (o, &k) in out.iter_mut().zip(&self.levels) {
            *o = command_of(k);
        }
    }

    /// The commands of the last [`step`](Self::step) (all 0 before the first).
    pub fn commands(&self) -> [f32; M] {
        self.levels.map(command_of)
    }

    /// The state that regenerates every command after this point.
    pub fn snapshot(&self) -> GeneratorSnapshot<M> {
        GeneratorSnapshot { rng_state: self.rng.state(), levels: self.levels, phase: self.phase }
    }

    /// Returns to a snapshot: the following [`step`](Self::step)s repeat, bit for bit, the
    /// commands that followed it. A phase outside [0, hold ticks) is taken modulo hold ticks.
    pub fn restore(&mut self, snapshot: &GeneratorSnapshot<M>) {
        self.rng = CoreRng::from_seed(snapshot.rng_state);
        self.levels = snapshot.levels;
        self.phase = snapshot.phase % self.hold_ticks.max(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MUSCLES;

    #[test]
    fn rejects_bad_parameters() {
        let p = DriftParams::PAPER;
        let bad = [
            (DriftParams { sigma: 0.0, ..p }, ParamError::SigmaNotPositive),
            (DriftParams { sigma: -0.1, ..p }, ParamError::SigmaNotPositive),
            (DriftParams { sigma: f32::NAN, ..p }, ParamError::NonFinite),
            (DriftParams { drift: -0.01, ..p }, ParamError::NegativeDrift),
            (DriftParams { drift: f32::INFINITY, ..p }, ParamError::NonFinite),
            (DriftParams { interval_s: 0.0, ..p }, ParamError::IntervalNotPositive),
            (DriftParams { interval_s: -0.02, ..p }, ParamError::IntervalNotPositive),
            (DriftParams { interval_s: 0.03, ..p }, ParamError::IntervalNotTickMultiple),
            (DriftParams { interval_s: 0.01, ..p }, ParamError::IntervalNotTickMultiple),
        ];
        for (params, err) in bad {
            assert_eq!(RandomWalkDrift::<4>::new(params, 1).err(), Some(err), "{params:?}");
        }
        assert!(RandomWalkDrift::<4>::new(DriftParams { drift: 0.0, ..p }, 1).is_ok());
        assert_eq!(DriftParams { interval_s: 0.06, ..p }.validate(), Ok(3));
    }

    /// The paper's Fig. 4: mean command about 0.18. Also pins the zero fraction in the doc.
    #[test]
    fn stationary_mean_and_zero_fraction() {
        let mut g = RandomWalkDrift::<MUSCLES>::new(DriftParams::PAPER, 1).unwrap();
        for _ in 0..2_000 {
            g.step(); // burn-in: 40 s
        }
        let ticks = 400_000; // 8000 s x 146 muscles
        let mut sums = [0f64; MUSCLES];
        let mut zeros = 0u64;
        let mut ones = 0u64;
        for _ in 0..ticks {
            for (s, &k) in sums.iter_mut().zip(g.step()) {
                let m = command_of(k);
                *s += m as f64;
                zeros += (m == 0.0) as u64;
                ones += (m == 1.0) as u64;
            }
        }
        for (i, s) in sums.iter().enumerate() {
            let mean = s / ticks as f64;
            assert!((mean - 0.18).abs() <= 0.01, "muscle {i}: mean {mean}");
        }
        let all = (ticks * MUSCLES) as f64;
        let overall = sums.iter().sum::<f64>() / all;
        assert!((overall - 0.1836).abs() < 0.0005, "overall mean {overall}");
        let zero_fraction = zeros as f64 / all;
        assert!((zero_fraction - 0.259).abs() < 0.003, "zero fraction {zero_fraction}");
        assert!(ones > 0, "the walk should touch 1 now and then");
    }

    #[test]
    fn levels_are_the_commands_k_over_255() {
        assert_eq!(command_of(0), 0.0);
        assert_eq!(command_of(255), 1.0);
        for k in 0..=255u8 {
            let m = command_of(k);
            assert_eq!((m * LEVELS_PER_UNIT + 0.5) as u8, k, "level {k}");
            assert!((0.0..=1.0).contains(&m));
        }
        // The step rounds the increment to the nearest level, ties away from 0, and clips.
        let (s, b) = (0.1, 0.02);
        assert_eq!(walk(100, 0.2, s, b), 100); // (0.02 - 0.02) * 255 = 0
        assert_eq!(walk(100, 1.0, s, b), 100 + 20); // 0.08 * 255 = 20.4
        assert_eq!(walk(100, -1.0, s, b), 100 - 31); // -0.12 * 255 = -30.6
        assert_eq!(walk(3, -1.0, s, b), 0);
        assert_eq!(walk(250, 3.0, s, b), 255);
        assert_eq!(walk(0, f32::MAX, s, b), 255);
        assert_eq!(walk(255, f32::MIN, s, b), 0);
    }

    #[test]
    fn step_into_is_step() {
        let p = DriftParams { interval_s: 0.06, ..DriftParams::PAPER };
        let mut a = RandomWalkDrift::<146>::new(p, 7).unwrap();
        let mut b = RandomWalkDrift::<146>::new(p, 7).unwrap();
        let mut out = [0.5f32; 146];
        for _ in 0..500 {
            b.step_into(&mut out);
            assert_eq!(a.step().map(command_of).map(f32::to_bits), out.map(f32::to_bits));
            assert_eq!(a.commands(), out);
        }
        assert_eq!(a.snapshot(), b.snapshot());
    }

    #[test]
    fn snapshot_regenerates_the_following_ticks() {
        let mut g = RandomWalkDrift::<MUSCLES>::new(DriftParams::PAPER, 42).unwrap();
        for _ in 0..777 {
            g.step();
        }
        let snap = g.snapshot();
        let mut first = [[0u8; MUSCLES]; 1000];
        for row in first.iter_mut() {
            *row = *g.step();
        }
        // A different generator, restored, regenerates the same bits.
        let mut h = RandomWalkDrift::<MUSCLES>::new(DriftParams::PAPER, 9).unwrap();
        h.step();
        h.restore(&snap);
        for (t, row) in first.iter().enumerate() {
            assert_eq!(h.step(), row, "tick {t}");
        }
    }

    #[test]
    fn held_commands_change_every_interval() {
        let p = DriftParams { interval_s: 0.06, ..DriftParams::PAPER };
        let mut g = RandomWalkDrift::<8>::new(p, 3).unwrap();
        let a = *g.step();
        assert_eq!(*g.step(), a);
        assert_eq!(*g.step(), a);
        assert_ne!(*g.step(), a);
        // A snapshot mid-hold keeps the phase.
        g.step();
        let snap = g.snapshot();
        let next: [u8; 8] = *g.step();
        let after: [u8; 8] = *g.step();
        g.restore(&snap);
        assert_eq!(*g.step(), next);
        assert_eq!(*g.step(), after);
    }
}
