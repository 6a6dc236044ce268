//! `rollover analyze DIR`: the paper's section 3.3 on an explore run, online and offline.
//!
//! Reads DIR/theta_trace.bin ([`crate::trace_file`]) and writes DIR/analysis.json:
//! - `stable_states`: the batch reference's states ([`crate::batch`]): `label`, `peak_deg`,
//!   `lower_deg`, `upper_deg`, `weight`;
//! - `streaming_states`: the same from the core's online model at the end of the run;
//! - `mixture`: the batch fit `{k, components, mdl_by_k}` (and `streaming_mixture`);
//! - `transitions`: per name ("AtoB", ...) `{online: {success, failure}, offline: {...}}`;
//! - `label_agreement`: the fraction of online trials that the offline segmentation labels
//!   the same (see below);
//! - `relabelings`: every relabelling of the online states `{tick, states_before,
//!   states_after, kept, lost}` (stored trials the memory re-assigned or lost);
//! - `stored_trials`, `stored_agreement`: the trials the memory holds at the end (what a
//!   consolidation uses, kept across relabellings) and how many the offline segmentation
//!   labels the same.
//!
//! **Online** is the core's streaming learning replayed over the recorded theta, in tick
//! order, with exactly the calls `Controller::tick` makes (memory, then histogram, then one
//! bounded work slice; an undefined theta is a fault). Learning does not depend on the
//! commands, so this reproduces what the controller learned during the run. Online trials are
//! those resolved in the final labelling epoch, labelled with the online states (a measure
//! of the states); the stored trials are also those of earlier epochs the memory kept.
//! **Offline** segments the whole trace with the same rule
//! ([`rollover_core::memory::Segmenter`]) against the batch states. An online trial agrees
//! when an offline trial departs within 25 ticks of it with the same start, target and
//! outcome (online labels mapped to the batch state with the nearest peak).
//!
//! Also prints a table like the paper's Table 1 and draws DIR/theta_density.png (histogram,
//! batch and streaming mixtures, yellow batch stable bands; Fig. 5 and 8).

use crate::batch::{self, BatchResult};
use crate::figures::{self, Band, Series};
use crate::histogram::{Binning, histogram};
use crate::output;
use crate::results::analysis::{
    Agreement, Analysis, ComponentOut, MixtureOut, RelabelOut, StateOut, TransitionOut,
};
use crate::trace_file::read_trace;
use anyhow::{Context, Result, bail};
use plotters::style::RGBColor;
use rollover_core::config::{HIST_BINS, MAX_COMPONENTS};
use rollover_core::density::DensityLearner;
use rollover_core::learning::LearningConfig;
use rollover_core::memory::{
    Direction, MemoryCounters, Outcome, SegmentEvent, Segmenter, TransitionMemory,
};
use rollover_core::states::{Region, StableStates, label_char};
use rollover_core::{DriftParams, RandomWalkDrift};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Arguments of `rollover analyze`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The explore run directory (holds theta_trace.bin).
    pub dir: PathBuf,
}

/// One resolved trial: departure tick, from and to labels, outcome.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrialRecord {
    /// Departure tick (1-based tick index of the trace).
    pub tick: u64,
    /// Start label.
    pub from: u8,
    /// Target label.
    pub to: u8,
    /// Success?
    pub success: bool,
    /// Ticks from the departure to the first tick of the confirmed entry into the state it
    /// ended in (the target for a success, the start for a failure).
    pub transit_ticks: u64,
}

/// The online model at the end of a replay.
pub struct Online {
    /// The density learner.
    pub density: DensityLearner,
    /// The stable states.
    pub states: StableStates,
    /// Resolved trials of the final epoch.
    pub trials: Vec<TrialRecord>,
    /// Stored-trial counts of the memory (per start label and direction).
    pub memory_counts: Vec<(u8, Direction, u32, u32)>,
    /// Every relabelling of the run: what the memory kept and lost.
    pub relabelings: Vec<RelabelOut>,
    /// The trials the memory holds at the end (what a consolidation would use), labelled
    /// with the final states (`transit_ticks` 0: the memory does not keep it).
    pub stored: Vec<TrialRecord>,
    /// The memory's counters at the end.
    pub counters: MemoryCounters,
}

/// Replays the core's learning over a theta record (NaN = fault), exactly as the controller
/// calls it.
pub fn replay_online(thetas: &[f32]) -> Result<Online> {
    let cfg = LearningConfig::default();
    let mut density =
        DensityLearner::new(cfg).map_err(|e| anyhow::anyhow!("learning parameters: {e}"))?;
    let mut states = StableStates::new(&cfg);
    let mut memory = Box::new(TransitionMemory::<1>::new(&cfg));
    let mut seg = Segmenter::new(&cfg);
    let mut generator = RandomWalkDrift::<1>::new(DriftParams::PAPER, 1)
        .map_err(|e| anyhow::anyhow!("random walk: {e}"))?;
    let mut trials: Vec<(u32, TrialRecord)> = Vec::new();
    let mut relabelings = Vec::new();
    let mut relabel_count = 0usize;
    for (i, &t) in thetas.iter().enumerate() {
        let tick = i as u64 + 1;
        let theta = if t.is_finite() { Some(t) } else { None };
        for e in seg.step(tick, theta, &states).into_iter().flatten() {
            if let SegmentEvent::Resolved(d, o) = e {
                trials.push((
                    states.epoch(),
                    TrialRecord {
                        tick: d.tick,
                        from: d.from,
                        to: d.to,
                        success: o == Outcome::Success,
                        transit_ticks: arrival_tick(tick, &cfg).saturating_sub(d.tick),
                    },
                ));
            }
        }
        match theta {
            Some(theta) => {
                memory.observe(tick, theta, &states, &generator);
                generator.step();
                density.observe(theta);
                let budget = cfg.evals_per_tick;
                if states.scanning() {
                    states.work(budget);
                } else if density.work(budget)
                    && let Some(m) = density.mixture()
                {
                    states.begin(m);
                }
            }
            None => memory.fault(tick, &states),
        }
        let r = memory.last_relabel();
        if r.count as usize > relabel_count {
            relabel_count = r.count as usize;
            relabelings.push(RelabelOut {
                tick: r.tick,
                states_before: r.states_before,
                states_after: r.states_after,
                kept: r.kept,
                lost: r.lost,
            });
        }
    }
    let epoch = states.epoch();
    let trials = trials.into_iter().filter(|(e, _)| *e == epoch).map(|(_, t)| t).collect();
    let mut memory_counts = Vec::new();
    let mut stored = Vec::new();
    for s in states.states() {
        for d in [Direction::Next, Direction::Prev] {
            let (a, b) = memory.counts(s.label, d);
            memory_counts.push((s.label, d, a, b));
            for o in [Outcome::Success, Outcome::Failure] {
                stored.extend(memory.trials(s.label, d, o).iter().map(|t| TrialRecord {
                    tick: t.departure.tick,
                    from: t.departure.from,
                    to: t.departure.to,
                    success: o == Outcome::Success,
                    transit_ticks: 0,
                }));
            }
        }
    }
    stored.sort_by_key(|t| t.tick);
    let counters = *memory.counters();
    Ok(Online { density, states, trials, memory_counts, relabelings, stored, counters })
}

/// Segments a theta record against fixed (batch) states with the core's rule.
pub fn segment_offline(thetas: &[f32], states: &[batch::State]) -> Vec<TrialRecord> {
    let cfg = LearningConfig::default();
    let mut st = StableStates::new(&cfg);
    let regions: Vec<Region> = states
        .iter()
        .map(|s| Region {
            peak_rad: rollover_core::sense::wrap_angle(s.peak_rad as f32),
            lower_rad: rollover_core::sense::wrap_angle(s.lower_rad as f32),
            upper_rad: rollover_core::sense::wrap_angle(s.upper_rad as f32),
            weight: s.weight as f32,
        })
        .collect();
    if st.set_regions(&regions).is_err() {
        return Vec::new();
    }
    let mut seg = Segmenter::new(&cfg);
    let mut out = Vec::new();
    for (i, &t) in thetas.iter().enumerate() {
        let theta = if t.is_finite() { Some(t) } else { None };
        for e in seg.step(i as u64 + 1, theta, &st).into_iter().flatten() {
            if let SegmentEvent::Resolved(d, o) = e {
                out.push(TrialRecord {
                    tick: d.tick,
                    from: d.from,
                    to: d.to,
                    success: o == Outcome::Success,
                    transit_ticks: arrival_tick(i as u64 + 1, &cfg).saturating_sub(d.tick),
                });
            }
        }
    }
    out
}

/// The first tick of the entry confirmed at `resolved` (the segmenter confirms an entry after
/// `entry_dwell_ticks` consecutive ticks in the region).
fn arrival_tick(resolved: u64, cfg: &LearningConfig) -> u64 {
    resolved.saturating_sub(u64::from(cfg.entry_dwell_ticks.max(1)) - 1)
}

fn circ_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

/// Fraction of online trials that an offline trial matches (same departure within 25 ticks,
/// same mapped start, target and outcome). `map` sends an online label to a batch label.
pub fn agreement(
    online: &[TrialRecord],
    offline: &[TrialRecord],
    map: &dyn Fn(u8) -> Option<u8>,
) -> Agreement {
    let mut a = Agreement::default();
    for t in online {
        let window = || offline.iter().filter(|o| o.tick.abs_diff(t.tick) <= 25);
        let same = |o: &&TrialRecord| {
            map(t.from) == Some(o.from) && map(t.to) == Some(o.to) && t.success == o.success
        };
        if window().any(|o| same(&o)) {
            a.same += 1;
            continue;
        }
        match window().min_by_key(|o| o.tick.abs_diff(t.tick)) {
            None => a.no_offline_trial += 1,
            Some(o) if map(t.from) != Some(o.from) || map(t.to) != Some(o.to) => {
                a.different_transition += 1
            }
            Some(_) => a.different_outcome += 1,
        }
    }
    let n = online.len();
    a.fraction = (n > 0).then(|| a.same as f64 / n as f64);
    a
}

fn states_out_batch(b: &BatchResult) -> Vec<StateOut> {
    b.states
        .iter()
        .map(|s| StateOut {
            label: label_char(s.label).to_string(),
            peak_deg: s.peak_rad.to_degrees(),
            lower_deg: s.lower_rad.to_degrees(),
            upper_deg: s.upper_rad.to_degrees(),
            weight: s.weight,
        })
        .collect()
}

fn states_out_online(s: &StableStates) -> Vec<StateOut> {
    s.states()
        .iter()
        .map(|s| StateOut {
            label: label_char(s.label).to_string(),
            peak_deg: (s.peak_rad as f64).to_degrees(),
            lower_deg: (s.lower_rad as f64).to_degrees(),
            upper_deg: (s.upper_rad as f64).to_degrees(),
            weight: s.weight as f64,
        })
        .collect()
}

/// Analyses a theta record (the engine of the command; also used by tests).
fn analyse(thetas: &[f32]) -> Result<(Analysis, BatchResult, Online)> {
    let b = batch::analyse(thetas, MAX_COMPONENTS);
    let online = replay_online(thetas)?;
    let offline = segment_offline(thetas, &b.states);
    let on_states = online.states.states();
    // Online label -> batch label with the nearest peak.
    let map = |l: u8| -> Option<u8> {
        let s = on_states.iter().find(|s| s.label == l)?;
        let p = (s.peak_rad as f64).to_degrees();
        b.states
            .iter()
            .min_by(|x, y| {
                circ_deg(x.peak_rad.to_degrees(), p)
                    .total_cmp(&circ_deg(y.peak_rad.to_degrees(), p))
            })
            .map(|x| x.label)
    };
    let agreement_breakdown = agreement(&online.trials, &offline, &map);
    let label_agreement = agreement_breakdown.fraction;
    let stored_agreement = agreement(&online.stored, &offline, &map);
    let mut transitions: BTreeMap<String, TransitionOut> = BTreeMap::new();
    let name = output::transition_name;
    for t in &offline {
        let e = transitions.entry(name(t.from, t.to)).or_default();
        if t.success {
            e.offline.success += 1;
            e.offline_success_transit_ticks.push(t.transit_ticks);
        } else {
            e.offline.failure += 1
        }
    }
    for t in &online.trials {
        let e = transitions.entry(name(t.from, t.to)).or_default();
        if t.success { e.online.success += 1 } else { e.online.failure += 1 }
    }
    let peak_differences_deg =
        (on_states.len() == b.states.len() && !b.states.is_empty()).then(|| {
            b.states
                .iter()
                .map(|s| {
                    on_states
                        .iter()
                        .map(|o| {
                            circ_deg((o.peak_rad as f64).to_degrees(), s.peak_rad.to_degrees())
                        })
                        .fold(f64::INFINITY, f64::min)
                })
                .collect()
        });
    let fit = b.best_fit();
    let mixture = MixtureOut {
        k: fit.k,
        components: fit
            .components
            .iter()
            .map(|c| ComponentOut {
                weight: c.weight,
                mean_deg: c.mean_rad.to_degrees(),
                sigma_deg: c.sigma_rad.to_degrees(),
            })
            .collect(),
        mdl_by_k: b.fits.iter().map(|f| f.mdl.is_finite().then_some(f.mdl)).collect(),
    };
    let sm = online.density.mixture();
    let streaming_mixture = MixtureOut {
        k: sm.map_or(0, |m| m.k()),
        components: sm
            .map(|m| {
                m.components()
                    .iter()
                    .map(|c| ComponentOut {
                        weight: c.weight as f64,
                        mean_deg: (c.mean_rad as f64).to_degrees(),
                        sigma_deg: (c.sigma_rad as f64).to_degrees(),
                    })
                    .collect()
            })
            .unwrap_or_default(),
        mdl_by_k: online
            .density
            .fits()
            .iter()
            .map(|f| (f.k > 0 && f.mdl.is_finite()).then_some(f.mdl as f64))
            .collect(),
    };
    let analysis = Analysis {
        ticks: thetas.len(),
        undefined_ticks: thetas.iter().filter(|t| !t.is_finite()).count(),
        tau_ticks: b.tau_ticks,
        n_eff: b.n_eff,
        stable_states: states_out_batch(&b),
        streaming_states: states_out_online(&online.states),
        mixture,
        streaming_mixture,
        transitions,
        online_trials: online.trials.len(),
        offline_trials: offline.len(),
        label_agreement,
        agreement_breakdown,
        peak_differences_deg,
        stored_trials: online.stored.len(),
        stored_agreement,
        relabelings: online.relabelings.clone(),
        memory_counters: {
            let c = &online.counters;
            [
                ("dropped_fault", c.dropped_fault),
                ("dropped_region_moved", c.dropped_region_moved),
                ("dropped_relabel", c.dropped_relabel),
                ("dropped_skipped", c.dropped_skipped),
                ("dropped_too_early", c.dropped_too_early),
                ("dropped_in_flight_full", c.dropped_in_flight_full),
                ("overwritten", c.overwritten),
                ("kept_on_relabel", c.kept_on_relabel),
                ("lost_on_relabel", c.lost_on_relabel),
                ("evicted", c.evicted),
            ]
            .into_iter()
            .map(|(k, n)| (k.to_string(), n))
            .collect()
        },
    };
    Ok((analysis, b, online))
}

fn draw(path: &Path, thetas: &[f32], b: &BatchResult, online: &Online) -> Result<()> {
    let hist = histogram(thetas, Binning::Core);
    let n: u64 = hist.iter().sum::<u64>().max(1);
    let bin_deg = 360.0 / HIST_BINS as f64;
    // Density per degree; the raw 0.1-degree histogram is summed into 1-degree bins to read.
    let raw: Vec<(f64, f64)> = hist
        .chunks(10)
        .enumerate()
        .map(|(i, c)| (i as f64 + 0.5, c.iter().sum::<u64>() as f64 / n as f64 / (10.0 * bin_deg)))
        .collect();
    let per_deg = std::f64::consts::PI / 180.0;
    let curve: Vec<(f64, f64)> = (0..720)
        .map(|i| {
            let d = i as f64 * 0.5;
            (d, batch::density_and_slope(&b.best_fit().components, d.to_radians()).0 * per_deg)
        })
        .collect();
    let stream: Vec<(f64, f64)> = match online.density.mixture() {
        Some(m) => (0..720)
            .map(|i| {
                let d = i as f64 * 0.5;
                (d, m.density((d as f32).to_radians()) as f64 * per_deg)
            })
            .collect(),
        None => Vec::new(),
    };
    let top = raw.iter().chain(&curve).map(|p| p.1).fold(0.0, f64::max).max(1e-9) * 1.15;
    let labels: Vec<String> = b.states.iter().map(|s| label_char(s.label).to_string()).collect();
    let bands: Vec<Band<'_>> = b
        .states
        .iter()
        .zip(&labels)
        .map(|(s, l)| Band { x: (s.lower_rad.to_degrees(), s.upper_rad.to_degrees()), label: l })
        .collect();
    let series = [
        Series { label: "histogram (1 deg bins)", points: &raw, color: RGBColor(214, 39, 40) },
        Series { label: "mixture (batch)", points: &curve, color: RGBColor(31, 119, 180) },
        Series { label: "mixture (streaming)", points: &stream, color: RGBColor(44, 160, 44) },
    ];
    figures::line_chart(
        path,
        &format!("Density of theta, K = {} ({} stable states)", b.best_fit().k, b.states.len()),
        "floor direction from face direction theta [deg] (0 = face down)",
        "probability density [1/deg]",
        (0.0, 360.0),
        (0.0, top),
        &series,
        &bands,
    )
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    let dir = &args.dir;
    if !dir.is_dir() {
        bail!("{} is not a run directory", dir.display());
    }
    let trace_path = dir.join("theta_trace.bin");
    let bytes = std::fs::read(&trace_path)
        .with_context(|| format!("cannot read {}", trace_path.display()))?;
    let trace = read_trace(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", trace_path.display()))?;
    let thetas: Vec<f32> = trace.ticks.iter().map(|&(_, t)| t).collect();
    if thetas.iter().filter(|t| t.is_finite()).count() < 2 {
        bail!("{}: no theta samples", trace_path.display());
    }
    let (analysis, b, online) = analyse(&thetas)?;
    output::write_json(&dir.join("analysis.json"), &analysis).context("writing analysis.json")?;
    draw(&dir.join("theta_density.png"), &thetas, &b, &online)?;
    println!(
        "{} ticks, tau {:.0} ticks, n_eff {:.0}; batch K = {}, {} states; streaming {} states",
        analysis.ticks,
        analysis.tau_ticks,
        analysis.n_eff,
        analysis.mixture.k,
        analysis.stable_states.len(),
        analysis.streaming_states.len()
    );
    for (name, s) in [("batch", &analysis.stable_states), ("streaming", &analysis.streaming_states)]
    {
        let list: Vec<String> = s
            .iter()
            .map(|x| {
                format!("{} {:.1} [{:.1}, {:.1}]", x.label, x.peak_deg, x.lower_deg, x.upper_deg)
            })
            .collect();
        println!("  {name:9} {}", list.join("; "));
    }
    println!("{:<8} {:>16} {:>16}", "", "online s/f", "offline s/f");
    for (name, t) in &analysis.transitions {
        println!(
            "{name:<8} {:>16} {:>16}",
            format!("{}/{}", t.online.success, t.online.failure),
            format!("{}/{}", t.offline.success, t.offline.failure)
        );
    }
    match analysis.label_agreement {
        Some(a) => println!("label agreement {a:.3} over {} online trials", analysis.online_trials),
        None => println!("label agreement: no online trials"),
    }
    let (kept, lost) =
        analysis.relabelings.iter().fold((0, 0), |(k, l), r| (k + r.kept, l + r.lost));
    println!(
        "{} relabelings: {kept} stored trials kept, {lost} lost; memory holds {} trials, \
         label agreement {}",
        analysis.relabelings.len(),
        analysis.stored_trials,
        analysis.stored_agreement.fraction.map_or("-".into(), |f| format!("{f:.3}"))
    );
    println!("wrote {}", dir.join("analysis.json").display());
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn state(label: u8, peak: f64, lo: f64, hi: f64) -> batch::State {
        batch::State {
            label,
            peak_rad: peak.to_radians(),
            lower_rad: lo.to_radians(),
            upper_rad: hi.to_radians(),
            weight: 0.5,
        }
    }

    /// A constructed theta path: 30 ticks supine, a roll to the left side that leaves the
    /// supine band (170-190 degrees) plus the 10-degree departure margin at tick 31 and enters
    /// the side band (80-100) at tick 39, then back in one tick and a wobble that stays within
    /// the margin.
    #[test]
    fn transit_runs_from_the_departure_to_the_first_tick_in_the_target() {
        let states = [state(0, 90.0, 80.0, 100.0), state(1, 180.0, 170.0, 190.0)];
        let mut deg: Vec<f64> = vec![180.0; 30];
        // Tick 31 (index 30) is 12 degrees out; 8 degrees a tick reach 94 at tick 39.
        deg.extend((0..10).map(|k| 158.0 - 8.0 * k as f64));
        deg.extend(std::iter::repeat_n(90.0, 30));
        deg.extend(std::iter::repeat_n(182.0, 30));
        deg.extend([165.0, 162.0, 168.0]);
        deg.extend(std::iter::repeat_n(180.0, 20));
        let thetas: Vec<f32> = deg.iter().map(|d| d.to_radians() as f32).collect();
        let trials = segment_offline(&thetas, &states);
        let ok: Vec<_> = trials.iter().filter(|t| t.success).collect();
        assert_eq!(ok.len(), 2, "{trials:?}");
        // BtoA: departure at tick 31 (158 degrees), first tick in A's band at tick 39 (94).
        assert_eq!((ok[0].from, ok[0].to, ok[0].tick), (1, 0, 31));
        assert_eq!(ok[0].transit_ticks, 8);
        // The jump back is AtoB in no tick; the wobble to 162 degrees (8 out) is no trial.
        assert_eq!((ok[1].from, ok[1].to, ok[1].transit_ticks), (0, 1, 0));
        assert_eq!(trials.len(), 2);
    }
}
