//! `successes.json` of `rollover successes`: recorded successes of an explore run, each with
//! the plant state it started from and the commands the run sent, for playing them again in
//! another engine (`scripts/mujoco-bench.py --deliberate`, issue 25 item 3).

use serde::{Deserialize, Serialize};

/// successes.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The run directory.
    pub run: String,
    /// Which trials the successes come from.
    pub memory: String,
    /// Age of the body, months.
    pub age_months: f32,
    /// Muscle strength factor of the body.
    pub strength: f32,
    /// Controller tick, s (each command column is held for one tick).
    pub tick_s: f32,
    /// Consecutive ticks in the target state that count as arrived (the executor's target
    /// dwell).
    pub target_dwell_ticks: u32,
    /// Ticks of recorded commands played after the recorded arrival.
    pub extra_ticks: u32,
    /// Solver iterations per physics step of the rapier replay (the run's unless
    /// `--solver-iterations`).
    pub rapier_solver_iterations: u32,
    /// Physics step of the rapier replay, s (the run's unless `--physics-step-ms`).
    pub rapier_physics_step_s: f32,
    /// The run's stable states.
    pub states: Vec<State>,
    /// Link names, in the order of every per-link list below (the MJCF twin's body names
    /// are these in lower case).
    pub links: Vec<String>,
    /// Stored successes of the run, in run order.
    pub stored_successes: u32,
    /// Successes left out because the run's theta was undefined inside their commands (a
    /// rejected frame: the generator did not step there) or they ran past the recording.
    pub skipped: u32,
    /// The successes written.
    pub successes: Vec<Success>,
}

/// A stable state's region.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Label index (0 = A).
    pub label: u8,
    /// Peak, rad.
    pub peak_rad: f32,
    /// Lower bound, rad; the region is the counter-clockwise arc from it to `upper_rad`.
    pub lower_rad: f32,
    /// Upper bound, rad.
    pub upper_rad: f32,
}

/// One recorded success.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Success {
    /// Transition name ("CtoB").
    pub transition: String,
    /// Start state label.
    pub from: u8,
    /// Target state label.
    pub to: u8,
    /// Tick of the run after which the start state was taken (the tick before the trial
    /// window's first column).
    pub start_tick: u64,
    /// Ticks from the start to the recorded arrival (the target dwell's last tick).
    pub recorded_arrival_ticks: u32,
    /// The plant state at the start.
    pub start: PlantStart,
    /// The commands the run sent from the start, one column of activations in [0, 1] per
    /// tick, in the controller's muscle order.
    pub commands: Vec<Vec<f32>>,
    /// rapier playing `commands` from `start`: ticks whose theta equals the run's recorded
    /// bits (all of them when the replay's settings are the run's: the play is the run
    /// itself).
    pub rapier_equal_ticks: u32,
    /// rapier: ticks to arrival in the target (the dwell's last tick), `None` if it did not.
    #[serde(deserialize_with = "super::nullable")]
    pub rapier_arrived_after: Option<u32>,
    /// rapier: theta after every tick, rad (NaN as `null` where undefined).
    #[serde(deserialize_with = "super::f32s_with_nan")]
    pub rapier_theta_rad: Vec<f32>,
}

/// The rapier plant's state, world frame of the plant (y up, the floor at y = 0).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlantStart {
    /// Per link: origin (m) and rotation (unit quaternion x, y, z, w).
    pub poses: Vec<[f32; 7]>,
    /// Per link: linear velocity of the centre of mass, m/s.
    pub linvel: Vec<[f32; 3]>,
    /// Per link: angular velocity, rad/s.
    pub angvel: Vec<[f32; 3]>,
    /// Per muscle: activation in [0, 1].
    pub activations: Vec<f32>,
}
