//! `RandomWalkDrift`: the paper's motor command generator (eq. 1-3), its snapshot and restore.
//!
//! Each muscle's command m_i is a random walk with a negative drift, clipped to [0, 1]:
//! Delta a ~ N(-B, sigma^2), a = m + Delta a, m = clip(a, 0, 1), once per Delta t. Muscles are
//! independent. The commands are a pure function of the generator state (the RNG state and the
//! M current commands), which is what makes a [`GeneratorSnapshot`] a complete description of
//! every command that follows it ("trials are seeds", docs/DESIGN.md).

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

/// The complete state of a [`RandomWalkDrift`] at one tick: restoring it regenerates exactly
/// the commands of every following tick. 16 + 4 M + 4 bytes (604 bytes at M = 146).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeneratorSnapshot<const M: usize> {
    /// xoshiro128++ state as little-endian bytes ([`CoreRng::state`]).
    pub rng_state: [u8; 16],
    /// The M commands m_i in [0, 1] at the snapshot.
    pub commands: [f32; M],
    /// Ticks since the last command change, in [0, hold ticks); 0 when Delta t = 1 tick.
    pub phase: u32,
}

/// Whether [`RandomWalkDrift::step`] runs eq. 2-3 as its own element-wise pass after the
/// draws ([`RandomWalkDrift::walk_two_pass`]): on targets whose baseline has SIMD lanes for
/// it (x86_64's SSE2, aarch64's NEON). Elsewhere one loop draws and updates. Both give the
/// same bits (tested), so a seed gives the same commands on every target either way.
const SIMD_UPDATE: bool = cfg!(any(target_arch = "x86_64", target_arch = "aarch64"));

/// eq. 2-3 for one muscle: Delta a = x sigma - B, m = clip(m + Delta a, 0, 1). clamp is exact
/// (no rounding) and compiles branch-free; m + Delta a is never -0.0 (m >= +0), so no target
/// can differ on a signed zero.
#[inline(always)]
fn walk(m: f32, x: f32, sigma: f32, drift: f32) -> f32 {
    (m + (x * sigma - drift)).clamp(0.0, 1.0)
}

/// Random walk with a drift for `M` muscles (paper, eq. 1-3).
///
/// Commands start at 0 (a relaxed infant) and reach their stationary distribution within a
/// few seconds. With the paper's parameters (20 ms, B = 0.02, sigma = 0.1), measured over
/// 4 x 10^5 ticks (8000 s) x 146 muscles, seed 1, by `stationary_mean_and_zero_fraction`
/// below: stationary mean command 0.1835 (the paper's Fig. 4 says 0.18; per-muscle means
/// 0.178-0.189), 25.5 % of ticks clipped to exactly 0 and 0.37 % to exactly 1.
#[derive(Clone, Debug)]
pub struct RandomWalkDrift<const M: usize> {
    params: DriftParams,
    hold_ticks: u32,
    rng: CoreRng,
    commands: [f32; M],
    phase: u32,
}

impl<const M: usize> RandomWalkDrift<M> {
    /// A generator with validated parameters, its RNG seeded from `seed`, all commands at 0.
    pub fn new(params: DriftParams, seed: u64) -> Result<Self, ParamError> {
        let hold_ticks = params.validate()?;
        Ok(Self { params, hold_ticks, rng: rng_from_seed(seed), commands: [0.0; M], phase: 0 })
    }

    /// A placeholder for const construction of a `static` controller (not a valid generator
    /// state): [`reseed`](Self::reseed) before the first step.
    pub(crate) const PARKED: Self = Self {
        params: DriftParams::ZEROED,
        hold_ticks: 0,
        rng: CoreRng::PLACEHOLDER,
        commands: [0.0; M],
        phase: 0,
    };

    /// Back, in place, to what [`new`](Self::new) gives for `params` and `seed`: the RNG
    /// seeded from `seed`, all commands at 0. On an error nothing changes.
    pub fn reseed(&mut self, params: DriftParams, seed: u64) -> Result<(), ParamError> {
        self.hold_ticks = params.validate()?;
        self.params = params;
        self.rng = rng_from_seed(seed);
        self.commands = [0.0; M];
        self.phase = 0;
        Ok(())
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &DriftParams {
        &self.params
    }

    /// Advances one controller tick and returns the commands to apply during it.
    ///
    /// Every `hold_ticks` ticks (1 with the paper's Delta t) each command takes one step of
    /// eq. 1-3; in between they are held. Cost: M normal draws on a step tick.
    //
    // Without SIMD_UPDATE never inlined: inlined into `Controller::tick` of a `static`
    // controller (the Cortex-M4F's C ABI), the loop rebuilt the commands' absolute address on
    // every iteration (9,040 against 8,298 instructions per explore tick); out of line it
    // addresses them from `self` in a register.
    #[cfg_attr(not(any(target_arch = "x86_64", target_arch = "aarch64")), inline(never))]
    pub fn step(&mut self) -> &[f32; M] {
        if self.phase == 0 {
            if SIMD_UPDATE {
                self.walk_two_pass(None);
            } else {
                self.walk_one_pass();
            }
        }
        self.advance_phase();
        &self.commands
    }

    /// [`step`](Self::step), the commands also written into `out`: on x86_64 and aarch64
    /// by the element-wise (SIMD) pass that updates them, with no copy; elsewhere (the
    /// Cortex-M4F) by one word-wise copy after the draw loop.
    //
    // On the Cortex-M4F the copy measured cheaper than a second store inside the draw loop,
    // which then spills its registers (the slow path's call clobbers r0-r3, r7 is the frame
    // pointer): 8,378 and, inlined, 8,962 instructions per explore tick against 8,298.
    pub fn step_into(&mut self, out: &mut [f32; M]) {
        if !SIMD_UPDATE {
            out.copy_from_slice(self.step());
            return;
        }
        if self.phase == 0 {
            self.walk_two_pass(Some(out));
        } else {
            *out = self.commands;
        }
        self.advance_phase();
    }

    /// One step of eq. 1-3 on every muscle in one loop: draw, update, store.
    #[inline(always)]
    fn walk_one_pass(&mut self) {
        let (sigma, drift) = (self.params.sigma, self.params.drift);
        // A local copy, whose address never escapes (the ziggurat's slow path gets a
        // temporary copy of it), keeps the four state words in registers across the loop.
        let mut rng = self.rng;
        for m in self.commands.iter_mut() {
            *m = walk(*m, rng.standard_normal(), sigma, drift);
        }
        self.rng = rng;
    }

    /// One step of eq. 1-3 on every muscle in two passes, the commands also stored into
    /// `out`: the M draws first (muscle 0 first, so the RNG's words are consumed exactly as
    /// by [`walk_one_pass`](Self::walk_one_pass)), then eq. 2-3 element-wise. The same
    /// operations on the same values, so the same bits; but the draw loop holds only the
    /// RNG state and the stores, and the update, free of any loop-carried dependency, runs
    /// four muscles per SSE instruction (x86_64: about 500 instructions and 8 % fewer
    /// nanoseconds per step, and `step_into` needs no copy).
    #[inline(always)]
    fn walk_two_pass(&mut self, out: Option<&mut [f32; M]>) {
        let (sigma, drift) = (self.params.sigma, self.params.drift);
        let mut rng = self.rng;
        // `from_fn` calls the closure in index order (documented), once per muscle.
        let draws: [f32; M] = core::array::from_fn(|_| rng.standard_normal());
        self.rng = rng;
        match out {
            Some(out) => {
                for ((m, o), &x) in self.commands.iter_mut().zip(out.iter_mut()).zip(&draws) {
                    let a = walk(*m, x, sigma, drift);
                    *m = a;
                    *o = a;
                }
            }
            None => {
                for (m, &x) in self.commands.iter_mut().zip(&draws) {
                    *m = walk(*m, x, sigma, drift);
                }
            }
        }
    }

    /// The hold counter: 0 again after `hold_ticks` ticks.
    #[inline(always)]
    fn advance_phase(&mut self) {
        self.phase += 1;
        if self.phase >= self.hold_ticks {
            self.phase = 0;
        }
    }

    /// The commands of the last [`step`](Self::step) (all 0 before the first).
    pub fn commands(&self) -> &[f32; M] {
        &self.commands
    }

    /// The state that regenerates every command after this point.
    pub fn snapshot(&self) -> GeneratorSnapshot<M> {
        GeneratorSnapshot {
            rng_state: self.rng.state(),
            commands: self.commands,
            phase: self.phase,
        }
    }

    /// Returns to a snapshot: the following [`step`](Self::step)s repeat, bit for bit, the
    /// commands that followed it. A phase outside [0, hold ticks) is taken modulo hold ticks.
    pub fn restore(&mut self, snapshot: &GeneratorSnapshot<M>) {
        self.rng = CoreRng::from_seed(snapshot.rng_state);
        self.commands = snapshot.commands;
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
            for (s, &m) in sums.iter_mut().zip(g.step()) {
                *s += m as f64;
                zeros += (m == 0.0) as u64;
                ones += (m == 1.0) as u64;
                assert!((0.0..=1.0).contains(&m));
            }
        }
        for (i, s) in sums.iter().enumerate() {
            let mean = s / ticks as f64;
            assert!((mean - 0.18).abs() <= 0.01, "muscle {i}: mean {mean}");
        }
        let all = (ticks * MUSCLES) as f64;
        let overall = sums.iter().sum::<f64>() / all;
        assert!((overall - 0.183).abs() < 0.002, "overall mean {overall}");
        let zero_fraction = zeros as f64 / all;
        assert!((zero_fraction - 0.255).abs() < 0.005, "zero fraction {zero_fraction}");
        assert!(ones > 0, "the walk should touch 1 now and then");
    }

    #[test]
    fn step_into_is_step() {
        let p = DriftParams { interval_s: 0.06, ..DriftParams::PAPER };
        let mut a = RandomWalkDrift::<146>::new(p, 7).unwrap();
        let mut b = RandomWalkDrift::<146>::new(p, 7).unwrap();
        let mut out = [0.5f32; 146];
        for _ in 0..500 {
            b.step_into(&mut out);
            assert_eq!(a.step().map(f32::to_bits), out.map(f32::to_bits));
        }
        assert_eq!(a.snapshot(), b.snapshot());
    }

    /// The one-loop and the two-pass step (whichever this target's `step` uses) give the
    /// same bits and consume the same words, through the ziggurat's slow paths (about 1.2 %
    /// of draws) and both clips, at M = 146 and at an M that is no multiple of 4.
    #[test]
    fn one_and_two_pass_steps_are_the_same_bits() {
        fn check<const M: usize>(params: DriftParams, seed: u64, steps: usize) {
            let mut one = RandomWalkDrift::<M>::new(params, seed).unwrap();
            let (mut two, mut into) = (one.clone(), one.clone());
            let mut out = [f32::NAN; M];
            let mut ones = 0usize;
            for t in 0..steps {
                one.walk_one_pass();
                two.walk_two_pass(None);
                into.walk_two_pass(Some(&mut out));
                let bits = one.commands.map(f32::to_bits);
                assert_eq!(two.commands.map(f32::to_bits), bits, "seed {seed} step {t}");
                assert_eq!(into.commands.map(f32::to_bits), bits, "seed {seed} step {t}");
                assert_eq!(out.map(f32::to_bits), bits, "seed {seed} step {t}");
                assert_eq!((two.rng, into.rng), (one.rng, one.rng), "seed {seed} step {t}");
                ones += one.commands.iter().filter(|&&m| m == 1.0).count();
            }
            assert!(ones > 0, "no command was clipped to 1");
        }
        for seed in 0..4 {
            check::<MUSCLES>(DriftParams::PAPER, seed, 5_000);
        }
        check::<7>(DriftParams { drift: 0.0, sigma: 0.5, ..DriftParams::PAPER }, 11, 20_000);
    }

    #[test]
    fn snapshot_regenerates_the_following_ticks() {
        let mut g = RandomWalkDrift::<MUSCLES>::new(DriftParams::PAPER, 42).unwrap();
        for _ in 0..777 {
            g.step();
        }
        let snap = g.snapshot();
        let mut first = [[0u32; MUSCLES]; 1000];
        for row in first.iter_mut() {
            *row = g.step().map(f32::to_bits);
        }
        // A different generator, restored, regenerates the same bits.
        let mut h = RandomWalkDrift::<MUSCLES>::new(DriftParams::PAPER, 9).unwrap();
        h.step();
        h.restore(&snap);
        for (t, row) in first.iter().enumerate() {
            assert_eq!(&h.step().map(f32::to_bits), row, "tick {t}");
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
        let next: [f32; 8] = *g.step();
        let after: [f32; 8] = *g.step();
        g.restore(&snap);
        assert_eq!(*g.step(), next);
        assert_eq!(*g.step(), after);
    }
}
