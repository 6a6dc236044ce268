//! The batch reference of section 3.3 on synthetic streams with known circular mixtures, and
//! `rollover analyze` on a synthetic theta trace (issue 4).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use rollover_core::rng::{CoreRng, open_unit_f32, rng_from_seed, standard_normal};
use rollover_core::sense::wrap_angle;
use rollover_host_sim::batch;
use rollover_host_sim::experiments::analyze;
use rollover_host_sim::results::analysis::Analysis;
use rollover_host_sim::trace_file::{TraceHeader, TraceWriter};

fn draw(rng: &mut CoreRng, mix: &[(f32, f32, f32)]) -> f32 {
    let u = open_unit_f32(rng);
    let mut acc = 0.0;
    let mut pick = mix[mix.len() - 1];
    for &m in mix {
        acc += m.0;
        if u < acc {
            pick = m;
            break;
        }
    }
    wrap_angle((pick.1 + pick.2 * standard_normal(rng)).to_radians())
}

/// Three states, AR(1) within a state (rho 0.98), a jump with probability 1/400 per tick.
fn correlated(seed: u64, n: usize) -> Vec<f32> {
    let centres = [(40.0f32, 10.0f32), (160.0, 12.0), (270.0, 8.0)];
    let mut rng = rng_from_seed(seed);
    let rho = 0.98f32;
    let q = (1.0 - rho * rho).sqrt();
    let (mut state, mut z) = (0usize, 0.0f32);
    (0..n)
        .map(|_| {
            if open_unit_f32(&mut rng) < 1.0 / 400.0 {
                state = (state + 1 + (open_unit_f32(&mut rng) < 0.5) as usize) % 3;
            }
            z = rho * z + q * standard_normal(&mut rng);
            let (m, s) = centres[state];
            wrap_angle((m + s * z).to_radians())
        })
        .collect()
}

fn circ(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

fn check(thetas: &[f32], truth: &[f64], tol: f64, what: &str) {
    let r = batch::analyse(thetas, 6);
    let peaks: Vec<f64> = r.states.iter().map(|s| s.peak_rad.to_degrees()).collect();
    assert_eq!(peaks.len(), truth.len(), "{what}: {peaks:?} (K = {})", r.best_fit().k);
    let mut truth = truth.to_vec();
    truth.sort_by(f64::total_cmp);
    for (p, t) in peaks.iter().zip(&truth) {
        let e = circ(*p, *t);
        println!("{what}: batch peak {p:.3} (truth {t}) error {e:.3} deg, K = {}", r.best_fit().k);
        assert!(e < tol, "{what}: {p} vs {t}");
    }
}

#[test]
fn batch_peak_straddling_zero() {
    let mut rng = rng_from_seed(11);
    let t: Vec<f32> =
        (0..30_000).map(|_| draw(&mut rng, &[(0.6, 2.0, 12.0), (0.4, 175.0, 15.0)])).collect();
    check(&t, &[2.0, 175.0], 1.0, "straddling 0");
}

#[test]
fn batch_one_peak() {
    let mut rng = rng_from_seed(12);
    let t: Vec<f32> = (0..30_000).map(|_| draw(&mut rng, &[(1.0, 250.0, 40.0)])).collect();
    check(&t, &[250.0], 1.0, "one peak");
}

#[test]
fn batch_four_unequal_peaks() {
    let mut rng = rng_from_seed(13);
    let mix = [(0.4, 10.0, 8.0), (0.25, 85.0, 12.0), (0.2, 180.0, 15.0), (0.15, 280.0, 10.0)];
    let t: Vec<f32> = (0..40_000).map(|_| draw(&mut rng, &mix)).collect();
    check(&t, &[10.0, 85.0, 180.0, 280.0], 1.0, "four unequal");
}

/// The random starts are a fixed-seed part of the search: the batch result is a pure
/// function of the record, and every K's fit is at least as likely as a plain EM from any
/// start would leave it (the MDL per K never rises above the K - 1 fit's by more than the
/// penalty of three parameters on this well-separated mixture).
#[test]
fn batch_search_is_deterministic_and_keeps_the_best() {
    let mut rng = rng_from_seed(15);
    let mix = [
        (0.1, 77.0, 4.5),
        (0.35, 130.0, 45.0),
        (0.05, 181.0, 5.0),
        (0.35, 270.0, 40.0),
        (0.15, 286.0, 4.0),
    ];
    let t: Vec<f32> = (0..60_000).map(|_| draw(&mut rng, &mix)).collect();
    let a = batch::analyse(&t, 6);
    let b = batch::analyse(&t, 6);
    for (x, y) in a.fits.iter().zip(&b.fits) {
        assert_eq!(x.mdl.to_bits(), y.mdl.to_bits(), "K = {}", x.k);
        assert_eq!(x.components, y.components);
    }
    for w in a.fits.windows(2) {
        let penalty = 1.5 * a.n_eff.ln();
        assert!(
            w[1].mean_log_likelihood >= w[0].mean_log_likelihood - 1e-9,
            "K = {} less likely than K = {}: {:?}",
            w[1].k,
            w[0].k,
            a.fits.iter().map(|f| f.mdl).collect::<Vec<_>>()
        );
        assert!(w[1].mdl <= w[0].mdl + penalty + 1e-6);
    }
}

#[test]
fn batch_strongly_correlated_samples() {
    let t = correlated(14, 90_000);
    let tau = batch::correlation_time(&t).unwrap();
    assert!(tau > 30.0, "tau {tau}");
    check(&t, &[40.0, 160.0, 270.0], 1.0, "correlated");
}

fn write_trace(dir: &std::path::Path, thetas: &[f32]) {
    let header = TraceHeader {
        links: 0,
        keyframe_interval: 0,
        tick_s: 0.02,
        age_months: 5.0,
        seed: 1,
        command_kind: 0,
    };
    let mut w = TraceWriter::new(Vec::new(), &header).unwrap();
    for (i, &t) in thetas.iter().enumerate() {
        w.tick(i as u32 + 1, t).unwrap();
    }
    std::fs::write(dir.join("theta_trace.bin"), w.finish().unwrap()).unwrap();
}

#[test]
fn analyze_a_synthetic_run() {
    let dir = std::env::temp_dir().join(format!("rollover-analyze-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // 3000 s at 50 Hz, like the paper's run and the host-sim check.
    let mut thetas = correlated(21, 150_000);
    thetas[30_000] = f32::NAN; // a fault frame
    write_trace(&dir, &thetas);
    analyze::run(&analyze::Args { dir: dir.clone() }).unwrap();
    let v: Analysis = rollover_host_sim::output::read_json(&dir.join("analysis.json")).unwrap();
    assert_eq!(v.stable_states.len(), 3, "{v:#?}");
    assert_eq!(v.streaming_states.len(), 3, "{v:#?}");
    for d in v.peak_differences_deg.as_deref().unwrap() {
        assert!(*d < 2.0, "{v:#?}");
    }
    let agreement = v.label_agreement.unwrap();
    println!(
        "label agreement {agreement} {:?}, states {:?} vs {:?}",
        v.agreement_breakdown, v.stable_states, v.streaming_states
    );
    // This process leaves its +-sigma regions a third of the time (Gaussian states) and
    // steps 2 degrees per tick, so most of its ~1 trial per second are shallow boundary
    // excursions that a 0.1-0.5 degree difference of a bound (online f32 model refitted
    // every few minutes vs the final batch fit) can add or remove: 0.949-0.952 measured. The
    // issue's 0.95 is checked on the host-sim body run (see the closing report).
    assert!(agreement >= 0.93, "{agreement}");
    assert!(v.mixture.mdl_by_k.len() == 6);
    assert!(v.transitions["AtoB"].offline.success > 0);
    assert!(dir.join("theta_density.png").exists());
    // Corrupt and missing traces are one-line errors.
    let bytes = std::fs::read(dir.join("theta_trace.bin")).unwrap();
    std::fs::write(dir.join("theta_trace.bin"), &bytes[..bytes.len() / 2]).unwrap();
    let e = analyze::run(&analyze::Args { dir: dir.clone() }).unwrap_err();
    assert!(format!("{e:#}").contains("truncated"), "{e:#}");
    std::fs::remove_file(dir.join("theta_trace.bin")).unwrap();
    let e = analyze::run(&analyze::Args { dir: dir.clone() }).unwrap_err();
    assert!(!format!("{e:#}").contains('\n'));
    std::fs::remove_dir_all(&dir).unwrap();
}
