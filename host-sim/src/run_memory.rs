//! The transition memory of a recorded run, rebuilt from its `run.trace`.
//!
//! Replaying the trace through a fresh controller gives exactly the controller the run ended
//! with: its stable states and its own online memory ([`MemorySource::Online`]). That memory
//! keeps its trials across relabellings when their transition still exists among the new
//! states (`TransitionMemory`, "Relabelling"), but each trial was segmented against the
//! states in force when it happened; on the body the side-lying states settle late (seed 1:
//! the fourth state appears at 2363 s of 3000 s), and a trial whose transition vanished is
//! lost (seed 1: 64 kept, 76 lost over 9 relabellings).
//!
//! [`MemorySource::FinalStates`] replays the run a second time and segments every exploration
//! tick with the controller's *final* states into a second [`TransitionMemory`] — the same
//! core segmenter, trial windows, capacity and generator snapshots, only with the states the
//! run converged to, from its first tick. [`MemorySource::BatchStates`] (the default of
//! `rollover primitives` and `rollover realize`) does the same with the states of the batch
//! reference ([`crate::batch`]: EM run to convergence from several starts on the whole
//! record's histogram), which is what the paper did. The streaming fit can settle in a worse
//! local optimum of the same MDL search (seed 1: K = 5 with the right-side state as a 4 deg
//! wide component, where the batch fit has K = 6 and an 18.7 deg wide one), which narrows that
//! state's region and with it the number of rolls that reach it. The generator state before
//! each tick comes from the replaying controller, so every stored trial regenerates the
//! commands that were really sent.

use crate::batch;
use crate::run_trace;
use anyhow::{Context, Result, anyhow, bail};
use rollover_core::command::RandomWalkDrift;
use rollover_core::config::MAX_COMPONENTS;
use rollover_core::learning::LearningConfig;
use rollover_core::memory::TransitionMemory;
use rollover_core::replay::replay;
use rollover_core::states::Region;
use rollover_core::states::StableStates;
use rollover_core::trace::{Record, TraceError, TraceHeader, TraceReader};
use rollover_core::{Controller, MUSCLES, Mode};
use std::path::Path;

/// Which trials a consolidation of a recorded run uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MemorySource {
    /// The whole run segmented with the stable states of the batch reference.
    BatchStates,
    /// The whole run segmented with the stable states the controller ended with.
    FinalStates,
    /// The controller's own online memory as the run ended (what it consolidates itself).
    Online,
}

impl MemorySource {
    /// The name used in result files.
    pub fn name(self) -> &'static str {
        match self {
            Self::BatchStates => "batch-states",
            Self::FinalStates => "final-states",
            Self::Online => "online",
        }
    }
}

/// A recorded run's controller, final states and memory.
pub struct RunMemory {
    /// The trace header (the run's controller configuration).
    pub header: TraceHeader,
    /// The controller after replaying every tick (boxed: about 400 KB).
    pub controller: Box<Controller<MUSCLES>>,
    /// The memory the consolidation uses (boxed: about 130 KB).
    pub memory: Box<TransitionMemory<MUSCLES>>,
    /// Where `memory` comes from.
    pub source: MemorySource,
    /// The states `memory` was segmented with.
    pub states: StableStates,
    /// theta of every recorded tick, radians (NaN for a rejected frame), index = tick - 1.
    pub thetas: Vec<f32>,
    /// Ticks replayed.
    pub ticks: u64,
    /// Whether the trace ended with its end marker (false: the run was killed).
    pub trace_complete: bool,
}

impl RunMemory {
    /// The stable states the memory was segmented with (and that classify theta for the
    /// primitives built from it).
    pub fn states(&self) -> &StableStates {
        &self.states
    }
}

/// Reads `dir/run.trace` and rebuilds the run's memory from `source`.
pub fn load(dir: &Path, source: MemorySource) -> Result<RunMemory> {
    let path = dir.join(run_trace::FILE_NAME);
    let bytes = std::fs::read(&path).with_context(|| {
        format!("cannot read {} (is {} an explore run?)", path.display(), dir.display())
    })?;
    let (header, reader) =
        TraceReader::new(&bytes).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let mut controller = Box::new(
        Controller::<MUSCLES>::new(header.config)
            .map_err(|e| anyhow!("{}: {e}", path.display()))?,
    );
    let report = replay(&header, &mut controller, reader)
        .map_err(|e| anyhow!("{}: cannot rebuild the run's memory: {e}", path.display()))?;
    if report.ticks == 0 {
        bail!("{}: the run has no ticks", path.display());
    }
    let thetas = recorded_thetas(&bytes).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let final_states = match source {
        MemorySource::BatchStates => batch_states(&thetas, &header.config.learning)?,
        MemorySource::FinalStates | MemorySource::Online => controller.states().clone(),
    };

    // Second pass: the same replay, feeding a memory that segments with the final states.
    let (_, reader) = TraceReader::new(&bytes).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let mut again = Box::new(
        Controller::<MUSCLES>::new(header.config)
            .map_err(|e| anyhow!("{}: {e}", path.display()))?,
    );
    let mut memory = Box::new(TransitionMemory::<MUSCLES>::new(&header.config.learning));
    let mut generator = RandomWalkDrift::<MUSCLES>::new(header.config.drift, header.config.seed)
        .map_err(|e| anyhow!("{}: {e}", path.display()))?;
    for record in reader {
        match record {
            Ok(Record::Tick(t)) => {
                let exploring = again.mode() == Mode::Explore;
                let before = again.generator_snapshot();
                again.tick(&t.frame);
                let theta = again.theta();
                if exploring && source != MemorySource::Online {
                    match theta {
                        Some(theta) => {
                            generator.restore(&before);
                            memory.observe(again.ticks(), theta, &final_states, &generator);
                        }
                        None => memory.fault(again.ticks(), &final_states),
                    }
                }
            }
            Ok(Record::Request { request, .. }) => {
                again.request(request).map_err(|e| {
                    anyhow!("{}: a recorded request was refused on replay: {e}", path.display())
                })?;
            }
            Ok(Record::Mode { .. } | Record::End { .. }) => {}
            Err(TraceError::Incomplete { .. }) => break,
            Err(e) => bail!("{}: {e}", path.display()),
        }
    }
    if source == MemorySource::Online {
        *memory = controller.memory().clone();
    }
    Ok(RunMemory {
        header,
        controller,
        memory,
        source,
        states: final_states,
        thetas,
        ticks: report.ticks,
        trace_complete: report.complete,
    })
}

/// "A at 79.4 deg", one per state, for result files.
pub fn describe(states: &StableStates) -> Vec<String> {
    states
        .states()
        .iter()
        .map(|s| {
            format!(
                "{} at {:.1} deg",
                rollover_core::states::label_char(s.label),
                s.peak_rad.to_degrees()
            )
        })
        .collect()
}

/// theta of every tick record (NaN for a rejected frame).
fn recorded_thetas(bytes: &[u8]) -> Result<Vec<f32>, TraceError> {
    let (_, reader) = TraceReader::new(bytes)?;
    let mut thetas = Vec::new();
    for record in reader {
        match record {
            Ok(Record::Tick(t)) => thetas.push(t.theta.unwrap_or(f32::NAN)),
            Ok(_) => {}
            Err(TraceError::Incomplete { .. }) => break,
            Err(e) => return Err(e),
        }
    }
    Ok(thetas)
}

/// The batch reference's stable states of a theta record, as core states.
pub fn batch_states(thetas: &[f32], learning: &LearningConfig) -> Result<StableStates> {
    let b = batch::analyse(thetas, MAX_COMPONENTS);
    let regions: Vec<Region> = b
        .states
        .iter()
        .map(|s| Region {
            peak_rad: s.peak_rad as f32,
            lower_rad: s.lower_rad as f32,
            upper_rad: s.upper_rad as f32,
            weight: s.weight as f32,
        })
        .collect();
    let mut states = StableStates::new(learning);
    states.set_regions(&regions).map_err(|e| anyhow!("batch states: {e}"))?;
    Ok(states)
}
