//! Fixtures shared by the unit tests of several modules (test builds only).

use rollover_core::MUSCLES;
use rollover_core::learning::LearningConfig;
use rollover_core::memory::Direction;
use rollover_core::primitive::Primitive;
use rollover_core::states::{Region, StableStates};

/// Three stable states A, B, C at 80, 180 and 280 degrees (half-widths 5, 5 and 10 degrees).
pub(crate) fn states() -> StableStates {
    let r = |peak: f32, half: f32| Region {
        peak_rad: peak.to_radians(),
        lower_rad: (peak - half).to_radians(),
        upper_rad: (peak + half).to_radians(),
        weight: 0.25,
    };
    let mut s = StableStates::new(&LearningConfig::default());
    s.set_regions(&[r(80.0, 5.0), r(180.0, 5.0), r(280.0, 10.0)]).expect("three regions fit");
    s
}

/// An empty primitive of the transition `from` -> `to` (towards the next state).
pub(crate) fn primitive(from: u8, to: u8) -> Primitive<MUSCLES> {
    Primitive { from, to, direction: Direction::Next, ..Primitive::EMPTY }
}
