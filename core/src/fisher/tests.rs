//! The Fisher weight map's tests: inputs, bounded slices, the dense f64 reference, the
//! pinned digest of the maps and the workspace's size.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use super::test_support::{random_trial, recorded_memory, run};
use super::workspace::{FLAT_ROWS, TAIL_ROWS, Tail};
use super::*;
use crate::memory::{Direction, Outcome};

#[test]
fn rejects_bad_inputs() {
    let p = DriftParams::PAPER;
    let s: Vec<Trial<8>> = (0..2).map(|k| random_trial(k, Outcome::Success)).collect();
    let f: Vec<Trial<8>> = (10..12).map(|k| random_trial(k, Outcome::Failure)).collect();
    let c = FisherConfig::default();
    assert_eq!(
        FisherWeightMap::begin(p, c, &s[..1], &f[..1]).err(),
        Some(FisherError::TooFewTrials)
    );
    assert_eq!(FisherWeightMap::begin(p, c, &s, &[]).err(), Some(FisherError::TooFewTrials));
    let bad = FisherConfig { shrinkage: 0.0, ..c };
    assert_eq!(FisherWeightMap::begin(p, bad, &s, &f).err(), Some(FisherError::BadConfig));
    let many: Vec<Trial<8>> = (0..FISHER_TRIALS_PER_CLASS as u64 + 1)
        .map(|k| random_trial(k, Outcome::Success))
        .collect();
    assert_eq!(FisherWeightMap::begin(p, c, &many, &f).err(), Some(FisherError::TooManyTrials));
    // Changed inputs between calls.
    let mut ws = Box::new(FisherWorkspace::<8>::new());
    let mut m = FisherWeightMap::begin(p, c, &s, &f).unwrap();
    m.work(&mut ws, &s, &f, 100).unwrap();
    assert_eq!(m.work(&mut ws, &f, &s, 100), Err(FisherError::InputsChanged));
    assert_eq!(m.work(&mut ws, &s, &f, 100), Err(FisherError::InputsChanged));
}

#[test]
fn identical_classes_have_no_separation() {
    let p = DriftParams::PAPER;
    let s: Vec<Trial<8>> = (0..3).map(|k| random_trial(k, Outcome::Success)).collect();
    let (r, _, _) = run(p, FisherConfig::default(), &s, &s, 50_000);
    assert_eq!(r.err(), Some(FisherError::NoSeparation));
}

#[test]
fn never_active_muscles_are_dropped() {
    // drift 1 clips everything at 0 within a step or two; muscles that start at 0 stay
    // there (only the rng differs), so the trials' commands are all 0: no active muscle.
    let p = DriftParams { drift: 1.0, sigma: 0.01, ..DriftParams::PAPER };
    let mut s: Vec<Trial<8>> = (0..3).map(|k| random_trial(k, Outcome::Success)).collect();
    let mut f: Vec<Trial<8>> = (10..13).map(|k| random_trial(k, Outcome::Failure)).collect();
    for t in s.iter_mut().chain(f.iter_mut()) {
        t.snapshot.levels = [0; 8];
    }
    let (r, _, _) = run(p, FisherConfig::default(), &s, &f, 50_000);
    assert_eq!(r.err(), Some(FisherError::NoActiveMuscles));
}

#[test]
fn slices_are_bounded() {
    let p = DriftParams::PAPER;
    let s: Vec<Trial<24>> = (0..5).map(|k| random_trial(k, Outcome::Success)).collect();
    let f: Vec<Trial<24>> = (10..15).map(|k| random_trial(k, Outcome::Failure)).collect();
    let budget = 5_000;
    let (r, max, calls) = run(p, FisherConfig::default(), &s, &f, budget);
    let r = r.unwrap();
    // The first call pays for `begin` too; a unit runs after the first only if it fits.
    let setup = 10 + begin_ops(24, 10);
    assert!(max <= budget.max(setup + max_unit_ops::<24>()), "{max}");
    assert!(calls > 10);
    // One unit per call: no charge exceeds max_unit_ops.
    let (r_one, max_one, _) = run(p, FisherConfig::default(), &s, &f, 1);
    assert!(max_one <= setup + max_unit_ops::<24>(), "{max_one}");
    assert_eq!(r_one.unwrap().weights.map(f32::to_bits), r.weights.map(f32::to_bits));
    // The same map in one call.
    let (r1, _, _) = run(p, FisherConfig::default(), &s, &f, u32::MAX);
    assert_eq!(r1.unwrap().weights.map(f32::to_bits), r.weights.map(f32::to_bits));
    assert!(r.success_mean > r.failure_mean);
    assert!(r.eigenvalue > 0.0);
}

/// Eq. 10-12 solved densely in f64 with nalgebra, straight from the H matrices (eq. 11 as
/// written, with the mean of all trials), with the regularisation of the module docs.
/// Returns (w, lambda).
fn dense_reference<const M: usize>(
    params: DriftParams,
    config: FisherConfig,
    s: &[Trial<M>],
    f: &[Trial<M>],
) -> (Vec<f64>, f64) {
    use nalgebra::{DMatrix, DVector, SymmetricEigen};
    let h = |t: &Trial<M>| {
        let mut r = t.replay(params).unwrap();
        let mut m = DMatrix::<f64>::zeros(M, T);
        for c in 0..T {
            let col = r.next_column().unwrap();
            for i in 0..M {
                m[(i, c)] = col[i] as f64;
            }
        }
        m
    };
    let hs: Vec<_> = s.iter().map(h).collect();
    let hf: Vec<_> = f.iter().map(h).collect();
    let (ns, nf) = (hs.len() as f64, hf.len() as f64);
    let n = ns + nf;
    let mean =
        |v: &[DMatrix<f64>]| v.iter().fold(DMatrix::zeros(M, T), |a, b| a + b) / v.len() as f64;
    let (ms, mf) = (mean(&hs), mean(&hf));
    let mall = (&ms * ns + &mf * nf) / n;
    let mut sw = DMatrix::<f64>::zeros(M, M);
    for x in &hs {
        let c = x - &ms;
        sw += &c * c.transpose();
    }
    for x in &hf {
        let c = x - &mf;
        sw += &c * c.transpose();
    }
    sw /= n;
    let (a, b) = (&ms - &mall, &mf - &mall);
    let sb = (&a * a.transpose() + &b * b.transpose()) * 0.5;
    let tr = sw.trace();
    let act: Vec<usize> =
        (0..M).filter(|&i| sw[(i, i)] > ACTIVE_VARIANCE_FLOOR as f64 * tr / M as f64).collect();
    let k = act.len();
    let mut swa = DMatrix::<f64>::from_fn(k, k, |i, j| sw[(act[i], act[j])]);
    for i in 0..k {
        swa[(i, i)] *= 1.0 + config.shrinkage as f64;
    }
    let sba = DMatrix::<f64>::from_fn(k, k, |i, j| sb[(act[i], act[j])]);
    let l = swa.clone().cholesky().unwrap();
    let linv = l.l().try_inverse().unwrap();
    let c = &linv * &sba * linv.transpose();
    let c = (&c + c.transpose()) * 0.5;
    let eig = SymmetricEigen::new(c);
    let top = eig.eigenvalues.imax();
    let y: DVector<f64> = eig.eigenvectors.column(top).into_owned();
    let mut wa = linv.transpose() * y;
    let q = (wa.transpose() * &swa * &wa)[(0, 0)];
    wa /= q.sqrt();
    let mut w = vec![0.0f64; M];
    for (i, &ai) in act.iter().enumerate() {
        w[ai] = wa[i];
    }
    // Sign: sum_t (D' w)_t > 0.
    let d = &ms - &mf;
    let wv = DVector::from_vec(w.clone());
    if (d.transpose() * wv).sum() < 0.0 {
        w.iter_mut().for_each(|x| *x = -*x);
    }
    (w, eig.eigenvalues[top])
}

fn compare<const M: usize>(
    name: &str,
    params: DriftParams,
    config: FisherConfig,
    s: &[Trial<M>],
    f: &[Trial<M>],
) -> (f64, f64) {
    let (r, _, _) = run(params, config, s, f, 200_000);
    let r = r.unwrap();
    let (w, lambda) = dense_reference(params, config, s, f);
    let num: f64 = r.weights.iter().zip(&w).map(|(&a, &b)| (a as f64 - b).powi(2)).sum();
    let den: f64 = w.iter().map(|b| b * b).sum();
    let rel_w = (num / den).sqrt();
    let rel_l = (r.eigenvalue as f64 - lambda).abs() / lambda;
    std::println!(
        "{name}: |w - w_ref| / |w_ref| = {rel_w:.2e}, lambda {lambda:.4e} rel {rel_l:.2e}"
    );
    assert!(rel_w < 1e-3, "{name}: w relative error {rel_w}");
    assert!(rel_l < 1e-3, "{name}: lambda relative error {rel_l}");
    (rel_w, rel_l)
}

/// The check: w against an independent dense solver, to 1e-3 relative.
#[test]
fn matches_dense_solver_on_random_well_conditioned_data() {
    // Few muscles, many columns: S_W is well conditioned even with the least shrinkage.
    let p = DriftParams { drift: 0.0, sigma: 0.3, ..DriftParams::PAPER };
    let c = FisherConfig { shrinkage: MIN_SHRINKAGE, ..FisherConfig::default() };
    let s: Vec<Trial<12>> = (0..16).map(|k| random_trial(k, Outcome::Success)).collect();
    let f: Vec<Trial<12>> = (100..116).map(|k| random_trial(k, Outcome::Failure)).collect();
    compare("M=12, 16+16 random", p, c, &s, &f);
    // The full size, random starts, default regularisation.
    let s: Vec<Trial<146>> = (0..16).map(|k| random_trial(k, Outcome::Success)).collect();
    let f: Vec<Trial<146>> = (100..116).map(|k| random_trial(k, Outcome::Failure)).collect();
    compare("M=146, 16+16 random", DriftParams::PAPER, FisherConfig::default(), &s, &f);
    // Unequal classes.
    compare("M=146, 5+11 random", DriftParams::PAPER, FisherConfig::default(), &s[..5], &f[..11]);
}

#[test]
fn matches_dense_solver_on_recorded_trials() {
    let (mem, _) = recorded_memory::<146>(3, 40);
    let s = mem.trials(0, Direction::Next, Outcome::Success);
    let f = mem.trials(0, Direction::Next, Outcome::Failure);
    assert!(s.len() >= 4 && f.len() >= 4, "{} {}", s.len(), f.len());
    compare("M=146, recorded AtoB", DriftParams::PAPER, FisherConfig::default(), s, f);
}

/// FNV-1a over every bit of a map (weights, lambda, mask, counts, scores, means,
/// representative and its distance).
fn map_digest<const M: usize>(h: &mut u64, r: &FisherMap<M>) {
    let mut eat = |x: u32| {
        for b in x.to_le_bytes() {
            *h = (*h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    r.weights.iter().for_each(|w| eat(w.to_bits()));
    eat(r.eigenvalue.to_bits());
    (0..M).for_each(|i| eat(r.active.contains(i) as u32));
    eat(r.successes as u32 | (r.failures as u32) << 8 | (r.representative as u32) << 16);
    r.scores.iter().for_each(|z| eat(z.to_bits()));
    eat(r.failure_mean.to_bits());
    eat(r.success_mean.to_bits());
    eat(r.representative_distance.to_bits());
}

fn map_bits<const M: usize>(r: &FisherMap<M>) -> u64 {
    let mut h = 0;
    map_digest(&mut h, r);
    h
}

/// Issue 14 (the Fisher workspace's RAM): the maps are those of the workspace before it
/// (every buffer its own, B kept whole), bit for bit: a digest of the maps of the dense
/// solver tests, of unequal and tiny classes and of the recorded trials, at several
/// budgets per call, pinned from the code before the change; pinned again when the
/// generator's commands became levels (issue 24), which changed the trials' commands and so
/// the maps, not the workspace.
#[test]
fn maps_are_bit_identical_to_the_full_workspace() {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let p = DriftParams { drift: 0.0, sigma: 0.3, ..DriftParams::PAPER };
    let c = FisherConfig { shrinkage: MIN_SHRINKAGE, ..FisherConfig::default() };
    let s: Vec<Trial<12>> = (0..16).map(|k| random_trial(k, Outcome::Success)).collect();
    let f: Vec<Trial<12>> = (100..116).map(|k| random_trial(k, Outcome::Failure)).collect();
    for budget in [1, 3_000, u32::MAX] {
        map_digest(&mut h, &run(p, c, &s, &f, budget).0.unwrap());
    }
    map_digest(&mut h, &run(p, c, &s[..1], &f[..2], 7_000).0.unwrap());
    let d = FisherConfig::default();
    let s: Vec<Trial<146>> = (0..16).map(|k| random_trial(k, Outcome::Success)).collect();
    let f: Vec<Trial<146>> = (100..116).map(|k| random_trial(k, Outcome::Failure)).collect();
    map_digest(&mut h, &run(DriftParams::PAPER, d, &s, &f, 20_000).0.unwrap());
    map_digest(&mut h, &run(DriftParams::PAPER, d, &s[..5], &f[..11], 2_000).0.unwrap());
    map_digest(&mut h, &run(DriftParams::PAPER, d, &s[..2], &f[..1], u32::MAX).0.unwrap());
    let (mem, _) = recorded_memory::<146>(3, 40);
    let s = mem.trials(0, Direction::Next, Outcome::Success);
    let f = mem.trials(0, Direction::Next, Outcome::Failure);
    map_digest(&mut h, &run(DriftParams::PAPER, d, s, f, 4_000).0.unwrap());
    std::println!("Fisher maps digest: {h:016x}");
    // The same map in a workspace whose shared storage holds NaN everywhere (no element
    // is read before it is written, in particular none of G above its diagonal).
    let mut ws = Box::new(FisherWorkspace::<146>::new());
    ws.packed.fill(f32::NAN);
    ws.flat.as_flattened_mut().fill(f32::NAN);
    ws.tail = Tail::Rows([[f32::NAN; T]; TAIL_ROWS]);
    ws.cen.fill(f32::NAN);
    ws.ee.fill(f32::NAN);
    let mut map = FisherWeightMap::begin(DriftParams::PAPER, d, s, f).unwrap();
    while !map.work(&mut ws, s, f, 4_000).unwrap().done {}
    let direct = run(DriftParams::PAPER, d, s, f, u32::MAX).0.unwrap();
    assert_eq!(map_bits(map.result().unwrap()), map_bits(&direct));
    assert_eq!(h, 0xb073_1f0b_ab34_76d6);
}

#[test]
fn workspace_size_at_146_muscles() {
    let size = core::mem::size_of::<FisherWorkspace<146>>();
    std::println!(
        "FisherWorkspace<146>: {size} bytes, FisherWeightMap<146>: {} bytes",
        core::mem::size_of::<FisherWeightMap<146>>()
    );
    assert_eq!(size, 98_908);
    std::println!(
        "flat rows {FLAT_ROWS}, G rows shared with the generators {TAIL_ROWS}, B columns \
         per Gram pass {} ({} passes); max_unit_ops::<146>() = {}",
        gram_block::<146>(),
        gram_passes::<146>(),
        max_unit_ops::<146>()
    );
}
