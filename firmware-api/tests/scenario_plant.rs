//! The on-target scenario on the host: it must go through every mode of the controller
//! (explore with learning, the automatic consolidation, rest, and a chain played by the
//! executor), so that the Cortex-M4F run of the same scenario (tests/tests/on_target.rs,
//! digests and trace bytes compared bit for bit) covers every mode too.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rollover_firmware_api::scenario;

#[test]
fn scenario_goes_through_every_mode() {
    let report = scenario::run();
    println!("{report}");
    assert_eq!(report.error, 0, "{report}");
    assert_eq!(report.executed, 1, "no chain was played: {report}");
    assert!(report.mode_ticks.iter().all(|&n| n >= 100), "a mode is missing: {report}");
}
