//! `RandomWalkDrift`: the paper's motor command generator (eq. 1-3), its snapshot and restore.
//!
//! Each muscle's command m_i is a random walk with a negative drift, clipped to [0, 1]:
//! Delta a ~ N(-B, sigma^2), a = m + Delta a, m = clip(a, 0, 1), once per Delta t. Muscles are
//! independent. The commands are a pure function of the generator state (the RNG state and the
//! M current commands), which is what makes a [`GeneratorSnapshot`] a complete description of
//! every command that follows it ("trials are seeds", DESIGN.md).

use crate::config::TICK_S;
use crate::rng::{CoreRng, SeedableRng, rng_from_seed, standard_normal};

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

    /// The parameters it was built with.
    pub fn params(&self) -> &DriftParams {
        &self.params
    }

    /// Advances one controller tick and returns the commands to apply during it.
    ///
    /// Every `hold_ticks` ticks (1 with the paper's Delta t) each command takes one step of
    /// eq. 1-3; in between they are held. Cost: M normal draws on a step tick.
    pub fn step(&mut self) -> &[f32; M] {
        if self.phase == 0 {
            let drift = self.params.drift;
            let sigma = self.params.sigma;
            // A local copy lets the generator state live in registers across the loop.
            let mut rng = self.rng.clone();
            for m in self.commands.iter_mut() {
                let delta = standard_normal(&mut rng) * sigma - drift;
                // eq. 2-3. clamp is exact (no rounding) and compiles branch-free; a = m + delta
                // is never -0.0 (m >= +0), so no target can differ on a signed zero.
                *m = (*m + delta).clamp(0.0, 1.0);
            }
            self.rng = rng;
        }
        self.phase += 1;
        if self.phase >= self.hold_ticks {
            self.phase = 0;
        }
        &self.commands
    }

    /// [`step`](Self::step), the commands copied into `out` (one word-wise copy; a second
    /// store per command inside the loop measured no cheaper on the Cortex-M4F).
    pub fn step_into(&mut self, out: &mut [f32; M]) {
        out.copy_from_slice(self.step());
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
