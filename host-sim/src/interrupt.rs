//! SIGINT (Ctrl-C) and SIGTERM (what `timeout`, Slurm and container runtimes send) as a
//! request to stop at the next tick boundary (ctrlc's `termination` feature).
//!
//! Long runs poll [`requested`] once per tick and, when it is set, stop cleanly and write a
//! run that says it is partial. A second signal while the first is being handled ends the
//! process at once, as users expect.

use std::sync::Once;
use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static INSTALL: Once = Once::new();

/// Installs the handler (once per process). Returns an error message if the platform refused.
pub fn install() -> Result<(), String> {
    let mut result = Ok(());
    INSTALL.call_once(|| {
        result = ctrlc::set_handler(|| {
            if REQUESTED.swap(true, Ordering::SeqCst) {
                eprintln!("rollover: interrupted twice, stopping now");
                std::process::exit(130);
            }
            eprintln!(
                "rollover: interrupted (SIGINT or SIGTERM): stopping at the next tick boundary"
            );
        })
        .map_err(|e| format!("cannot install the SIGINT/SIGTERM handler: {e}"));
    });
    result
}

/// Whether a stop was requested.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}
