//! `rollover replay FILE`: runs a fresh controller on a trace's recorded sensor frames and
//! compares every output bit (status, mode, theta, the digest of the 146 commands).
//!
//! Exit status 0 when identical and complete; 3 when every recorded tick replays
//! identically but the trace has no end marker (an interrupted run, see [`crate::cli`]);
//! otherwise 1 with one line naming the first divergent tick and field, or the damage
//! (a corrupt, inconsistent or cut-short record, bytes after the end marker). The
//! controller's per-frame warnings are summarised in one count per fault kind (set
//! `RUST_LOG` to see them one by one).

use crate::cli::IncompleteTrace;
use anyhow::{Context, Result, bail};
use rollover_core::replay::{ReplayError, replay};
use rollover_core::trace::{Record, TraceReader};
use rollover_core::{Controller, Fault, MUSCLES};
use std::path::PathBuf;

/// Arguments of `rollover replay`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A trace written by `rollover explore` (DIR/run.trace) or by a firmware.
    pub file: PathBuf,
}

/// "200 rejected frames: 20 non-finite, ..." from the recorded statuses.
fn rejected_summary(bytes: &[u8], total: u64) -> String {
    let mut counts = [0u64; Fault::ALL.len()];
    if let Ok((_, reader)) = TraceReader::new(bytes) {
        for r in reader {
            if let Ok(Record::Tick(t)) = r
                && let Some(f) = t.fault
                && let Some(c) = counts.get_mut(f as usize)
            {
                *c += 1;
            }
        }
    }
    let kinds: Vec<String> = Fault::ALL
        .iter()
        .zip(counts)
        .filter(|&(_, n)| n > 0)
        .map(|(f, n)| format!("{n} {}", f.name()))
        .collect();
    if kinds.is_empty() {
        format!("{total} rejected frames")
    } else {
        format!("{total} rejected frames: {}", kinds.join(", "))
    }
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    let bytes = std::fs::read(&args.file)
        .with_context(|| format!("cannot read {}", args.file.display()))?;
    let (header, reader) =
        TraceReader::new(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", args.file.display()))?;
    // 150 KB: on the heap, not the stack.
    let mut controller = Box::new(
        Controller::<MUSCLES>::new(header.config)
            .map_err(|e| anyhow::anyhow!("{}: {e}", args.file.display()))?,
    );
    // One line per rejected frame would bury the result: summarised below instead.
    let level = log::max_level();
    if std::env::var_os("RUST_LOG").is_none() {
        log::set_max_level(log::LevelFilter::Error);
    }
    let result = replay(&header, &mut controller, reader);
    log::set_max_level(level);
    match result {
        Ok(r) if r.complete => {
            println!(
                "{}: {} ticks replayed identically ({}), output digest {:016x}",
                args.file.display(),
                r.ticks,
                rejected_summary(&bytes, r.fault_ticks),
                r.output_digest,
            );
            Ok(())
        }
        Ok(r) => Err(IncompleteTrace(format!(
            "{}: incomplete trace: its {} ticks replay identically ({}) but it has no end marker (an interrupted run)",
            args.file.display(),
            r.ticks,
            rejected_summary(&bytes, r.fault_ticks),
        ))
        .into()),
        Err(e @ ReplayError::Diverged(_)) => bail!("{}: {e}", args.file.display()),
        Err(e) => bail!("{}: cannot replay: {e}", args.file.display()),
    }
}
