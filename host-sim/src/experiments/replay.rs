//! `rollover replay FILE`: runs a fresh controller on a trace's recorded sensor frames and
//! compares every output bit (status, mode, theta, the digest of the 146 commands).
//!
//! Exit status 0 when identical; otherwise one line naming the first divergent tick and field
//! (or the trace damage) and a non-zero exit. A trace whose run was killed replays up to its
//! last complete record and says so.

use anyhow::{Context, Result, bail};
use rollover_core::replay::{ReplayError, replay};
use rollover_core::trace::TraceReader;
use rollover_core::{Controller, MUSCLES};
use std::path::PathBuf;

/// Arguments of `rollover replay`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A trace written by `rollover explore` (DIR/run.trace) or by a firmware.
    pub file: PathBuf,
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
    match replay(&header, &mut controller, reader) {
        Ok(r) => {
            println!(
                "{}: {} ticks replayed identically ({} rejected frames), output digest {:016x}{}",
                args.file.display(),
                r.ticks,
                r.fault_ticks,
                r.output_digest,
                if r.complete { "" } else { "; the trace has no end marker (interrupted run)" }
            );
            Ok(())
        }
        Err(e @ ReplayError::Diverged(_)) => bail!("{}: {e}", args.file.display()),
        Err(e) => bail!("{}: cannot replay: {e}", args.file.display()),
    }
}
