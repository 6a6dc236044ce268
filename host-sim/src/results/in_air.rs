//! `in_air.json` of `rollover in-air`: the body floating without floor or gravity, driven by a
//! seed's random-walk commands, its link poses after every tick (issue 25: the limbs'
//! dynamics without contact, against the MuJoCo twin's).

use serde::{Deserialize, Serialize};

/// in_air.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Age of the body, months.
    pub age_months: f32,
    /// Seed of the random walk (`rollover commands --seed S --raw` writes the same series).
    pub seed: u64,
    /// Ticks played.
    pub ticks: u64,
    /// Controller tick, s.
    pub tick_s: f32,
    /// Solver iterations per physics step of the rapier plant.
    pub solver_iterations: u32,
    /// Physics step of the rapier plant, s.
    pub physics_step_s: f32,
    /// Link names as the MJCF twin names its bodies, in the order of each pose list.
    pub links: Vec<String>,
    /// Parent link of every link (index into `links`; `None` for the root, the pelvis).
    pub parents: Vec<Option<usize>>,
    /// Per tick, per link: origin (m) and rotation (unit quaternion x, y, z, w), the plant's
    /// world frame (y up). The first entry is the build pose, before the first tick.
    pub poses: Vec<Vec<[f32; 7]>>,
}
