//! The infant body and its plant: anthropometry, the Hill model, muscle actions, exploration
//! health and determinism.

// Helpers outside #[test] functions are test code too.
#![allow(clippy::unwrap_used, clippy::panic)]

use rollover_core::MUSCLES;
use rollover_core::sense::head_direction;
use rollover_host_sim::body::anthropometry::{Anthropometry, MASS_SCALE, STATURE_SCALE};
use rollover_host_sim::body::joints::JointKind;
use rollover_host_sim::body::muscles::{
    FV_ECCENTRIC_MAX, MuscleGroups, TAU_ACT_S, TAU_DEACT_S, activation_step, active_force_length,
    force_velocity, passive_force_length,
};
use rollover_host_sim::body::{Body, BodyParams};
use rollover_host_sim::engine::{CommandKind, Explorer, ShuffledSeries};
use rollover_host_sim::plant::{InfantPlant, PlantConfig, PlantError};

/// Runs `f` on a thread with a 64 MB stack: the core's controller (with its learning state)
/// is hundreds of KB and debug builds copy it around.
fn on_big_stack(f: impl FnOnce() + Send + 'static) {
    std::thread::Builder::new().stack_size(64 << 20).spawn(f).unwrap().join().unwrap();
}

fn body(age: f32) -> Body {
    Body::new(BodyParams::at_age(age)).unwrap()
}

#[test]
fn mass_and_height_at_0_5_and_12_months() {
    // 5 months: the paper's 62 cm and 7.0 kg, within 2 %.
    let b = body(5.0);
    assert!((b.crown_heel_length() - 0.62).abs() / 0.62 < 0.02, "{}", b.crown_heel_length());
    assert!((b.mass() - 7.0).abs() / 7.0 < 0.02, "{}", b.mass());
    // 0 and 12 months: the WHO sex-averaged medians scaled like the 5-month model.
    for (age, len_cm, mass_kg) in [
        (0.0, 0.5 * (49.9 + 49.1), 0.5 * (3.3 + 3.2)),
        (12.0, 0.5 * (75.7 + 74.0), 0.5 * (9.6 + 8.9)),
    ] {
        let b = body(age);
        let want_len = len_cm * 0.01 * STATURE_SCALE;
        let want_mass = mass_kg * MASS_SCALE;
        assert!(
            (b.crown_heel_length() - want_len).abs() < 1e-3,
            "{age}: {}",
            b.crown_heel_length()
        );
        assert!((b.mass() - want_mass).abs() < 1e-3, "{age}: {}", b.mass());
    }
    assert!((0.45..0.49).contains(&body(0.0).crown_heel_length()));
    assert!((0.69..0.73).contains(&body(12.0).crown_heel_length()));
    assert!((3.0..3.4).contains(&body(0.0).mass()));
    assert!((8.7..9.3).contains(&body(12.0).mass()));
    // The segment table sums to the whole.
    let a = Anthropometry::at_age(5.0).unwrap();
    assert!((a.segment_mass_sum() - a.mass).abs() < 1e-4);
    assert!((a.crown_heel() - a.stature).abs() < 1e-5);
    // The simulated rigid bodies weigh the same (rapier computes mass after the first step).
    let mut p = InfantPlant::new(&b, PlantConfig::default()).unwrap();
    p.tick(&[0.0; MUSCLES]).unwrap();
    assert!((p.simulated_mass() - 7.0).abs() < 0.01, "{}", p.simulated_mass());
}

#[test]
fn ages_outside_0_to_12_months_are_rejected() {
    assert!(Body::new(BodyParams::at_age(-0.1)).is_err());
    assert!(Body::new(BodyParams::at_age(12.5)).is_err());
    assert!(Body::new(BodyParams::at_age(f32::NAN)).is_err());
}

#[test]
fn the_tables_have_22_dof_and_146_balanced_muscles() {
    let b = body(5.0);
    assert_eq!(b.dof(), 22);
    assert_eq!(b.muscles.len(), 146);
    let left = b.muscles.iter().filter(|m| m.name.starts_with("left ")).count();
    assert_eq!(left, 73);
    for (ji, j) in b.joints.iter().enumerate() {
        // Equal activation of every muscle gives no net torque at neutral (no parking).
        for t in b.uniform_activation_torque(ji) {
            assert!(t.abs() < 1e-3, "{}: {t}", j.name);
        }
        // The neutral pose is inside the limits.
        match j.kind {
            JointKind::Ball { limits } => {
                limits.iter().for_each(|l| assert!(l[0] < 0.0 && l[1] > 0.0))
            }
            JointKind::Hinge { limits, .. } => assert!(limits[0] < 0.0 && limits[1] > 0.0),
        }
    }
    // Knee and elbow peak torques stay single-digit N m (infant, not adult, strength).
    for (ji, j) in b.joints.iter().enumerate() {
        if j.name.contains("knee") || j.name.contains("elbow") {
            for p in b.peak_torques(ji) {
                assert!(p.positive < 10.0 && p.negative < 10.0, "{}: {p:?}", j.name);
                assert!(p.positive > 1.0, "{}: {p:?}", j.name);
            }
        }
    }
}

/// The groups a coordinated command and a reader use: every muscle in exactly one group, the
/// two sides mirrored, each group one side's muscles of one joint.
#[test]
fn muscles_group_by_action_and_by_body_part() {
    let b = body(5.0);
    let by_action = MuscleGroups::by_action(&b.muscles, &b.joints);
    assert_eq!(by_action.of_muscle.len(), MUSCLES);
    // Per side: 2 trunk joints x 5 actions, shoulder and hip 6 each, elbow and knee 2 each.
    assert_eq!(by_action.names.len(), 2 * (2 * 5 + 6 + 6 + 2 + 2));
    assert_eq!(by_action.sizes().iter().sum::<usize>(), MUSCLES);
    assert!(by_action.names.contains(&"left hip flexion".to_string()), "{:?}", by_action.names);
    assert!(by_action.names.contains(&"right lumbar axial rotation (ipsilateral)".to_string()));
    for (m, &g) in b.muscles.iter().zip(&by_action.of_muscle) {
        let side = m.name.split(' ').next().unwrap();
        assert!(by_action.names[g].starts_with(side), "{} in {}", m.name, by_action.names[g]);
        assert!(by_action.names[g].ends_with(&m.action), "{} in {}", m.name, by_action.names[g]);
    }
    let by_part = MuscleGroups::by_part(&b.muscles, &b.joints);
    let mut names = by_part.names.clone();
    names.sort();
    let mut want: Vec<String> = ["shoulder", "elbow", "hip", "knee"]
        .iter()
        .flat_map(|j| ["left", "right"].map(|s| format!("{s} {j}")))
        .chain(["trunk, left".to_string(), "trunk, right".to_string()])
        .collect();
    want.sort();
    assert_eq!(names, want);
    // Mirror: each left group has a right group of the same size.
    let sizes = by_part.sizes();
    for (n, &k) in by_part.names.iter().zip(&sizes) {
        let mirror = n.replace("left", "right");
        let j = by_part.names.iter().position(|x| *x == mirror).unwrap();
        assert_eq!(sizes[j], k, "{n}");
    }
}

#[test]
fn force_length_and_force_velocity_follow_their_formulas() {
    for i in 0..=40 {
        let l = 0.4 + 0.03 * i as f32;
        let want = (-(l - 1.0) * (l - 1.0) / 0.45).exp();
        assert!((active_force_length(l) - want).abs() < 1e-6, "{l}");
        let want_p = if l <= 1.0 {
            0.0
        } else {
            ((4.0 * (l - 1.0) / 0.6).exp() - 1.0) / (4.0f32.exp() - 1.0)
        };
        assert!((passive_force_length(l) - want_p).abs() < 1e-6, "{l}");
    }
    assert_eq!(active_force_length(1.0), 1.0);
    assert!((passive_force_length(1.6) - 1.0).abs() < 1e-5);
    // Hill's hyperbola for shortening (A = 0.25), zero at v_max.
    for i in 0..=20 {
        let v = -(i as f32) / 20.0;
        let want = (1.0 + v) / (1.0 - v / 0.25);
        assert!((force_velocity(v) - want).abs() < 1e-6, "{v}");
    }
    assert_eq!(force_velocity(-1.0), 0.0);
    assert_eq!(force_velocity(-2.0), 0.0);
    assert_eq!(force_velocity(0.0), 1.0);
    // Lengthening: rises towards 1.8 with the same slope at 0 (continuous derivative).
    let h = 1e-3;
    let slope_short = (force_velocity(0.0) - force_velocity(-h)) / h;
    let slope_long = (force_velocity(h) - force_velocity(0.0)) / h;
    assert!(
        (slope_short - 5.0).abs() < 0.05 && (slope_long - 5.0).abs() < 0.1,
        "{slope_short} {slope_long}"
    );
    assert!((force_velocity(1e6) - FV_ECCENTRIC_MAX).abs() < 1e-3);
    let mut prev = 0.0;
    for i in 0..100 {
        let f = force_velocity(-1.0 + 0.05 * i as f32);
        assert!(f >= prev);
        prev = f;
    }
}

#[test]
fn activation_rises_faster_than_it_falls() {
    // From rest, full command: Thelen's tau = tau_act (0.5 + 1.5 a), 7.5 ms at a = 0.
    let mut a = 0.0;
    for _ in 0..5 {
        a = activation_step(a, 1.0, 0.002);
    }
    assert!(a > 0.4 && a < 0.9, "{a}");
    let up = a;
    let mut d = 1.0;
    for _ in 0..5 {
        d = activation_step(d, 0.0, 0.002);
    }
    assert!(1.0 - d < up, "deactivation {d} should be slower than activation {up}");
    const { assert!(TAU_ACT_S < TAU_DEACT_S) };
    // Holds at the command.
    assert_eq!(activation_step(0.3, 0.3, 0.002), 0.3);
}

/// DOF index of a joint in `joint_angles` order.
fn dof_index(b: &Body, joint: &str) -> usize {
    let mut i = 0;
    for j in &b.joints {
        if j.name == joint {
            return i;
        }
        i += j.kind.dof();
    }
    panic!("no joint {joint}")
}

/// Joint angle change after 0.4 s with only `muscle` at full command, relative to all relaxed.
fn alone(b: &Body, muscle: &str, dof: usize) -> f32 {
    let mi = b.muscles.iter().position(|m| m.name == muscle).unwrap();
    let run = |on: bool| {
        let mut p = InfantPlant::new(b, PlantConfig::default()).unwrap();
        let mut c = [0.0f32; MUSCLES];
        if on {
            c[mi] = 1.0;
        }
        for _ in 0..20 {
            p.tick(&c).unwrap();
        }
        p.joint_angles()[dof]
    };
    run(true) - run(false)
}

#[test]
fn one_muscle_alone_moves_its_joint_the_expected_way() {
    let b = body(5.0);
    let elbow = dof_index(&b, "left elbow");
    let knee = dof_index(&b, "right knee");
    let d = alone(&b, "left brachialis", elbow);
    assert!(d > 0.2, "brachialis should flex the elbow, moved {d} rad");
    let d = alone(&b, "left triceps (lateral head)", elbow);
    assert!(d < -0.2, "triceps should extend the elbow, moved {d} rad");
    let d = alone(&b, "right vastus lateralis", knee);
    assert!(d < -0.1, "vastus should extend the knee, moved {d} rad");
    let d = alone(&b, "right semitendinosus", knee);
    assert!(d > 0.1, "semitendinosus should flex the knee, moved {d} rad");
}

#[test]
fn supine_at_start_and_bad_input_is_an_error() {
    let b = body(5.0);
    let mut p = InfantPlant::new(&b, PlantConfig::default()).unwrap();
    let theta = head_direction(p.sense().gravity_head).unwrap();
    assert!((theta - std::f32::consts::PI).abs() < 1e-3, "{theta}");
    let f = p.tick(&[0.0; MUSCLES]).unwrap();
    assert_eq!(f.seq, 1);
    let mut c = [0.0; MUSCLES];
    c[7] = f32::NAN;
    match p.tick(&c) {
        Err(PlantError::BadCommand { tick: 2, muscle: 7 }) => {}
        other => panic!("{other:?}"),
    }
    let bad = PlantConfig { physics_step_s: 0.003, ..PlantConfig::default() };
    assert!(InfantPlant::new(&b, bad).is_err());
}

#[test]
fn sixty_seconds_of_exploration_stay_finite_and_within_joint_limits() {
    on_big_stack(sixty_seconds);
}

fn sixty_seconds() {
    let b = body(5.0);
    let mut e =
        Explorer::new(&b, PlantConfig::default(), 11, CommandKind::RandomWalk, 3000).unwrap();
    // Rapier's limits are solver constraints that act once a limit is passed, so a fast limb
    // overshoots briefly by up to a step's travel plus the correction, and an arm pinned under
    // the rolling trunk is pressed past its limit by the contact until the solver balances the
    // two. How far, measured over seeds 1-12 x 60 s with the 256-level generator: 0.04-0.58
    // rad (this seed's, 0.58 rad at the left shoulder during a roll onto that arm, is the
    // largest; it was 0.18 with the f32 generator's trajectory of this seed, which set the old
    // bound of 0.25). Allow 0.6 rad: a limit that fails (a free limb, a joint coming apart) is
    // far beyond it, and the separation check below catches a joint coming apart.
    let tolerance = 0.6;
    let mut worst = 0.0f32;
    for t in 0..3000 {
        let theta = e.step().unwrap_or_else(|err| panic!("{err}"));
        assert!(theta.is_finite(), "tick {t}");
        let angles = e.plant().joint_angles();
        let mut k = 0;
        for j in &b.joints {
            let limits: Vec<[f32; 2]> = match j.kind {
                JointKind::Ball { limits } => limits.to_vec(),
                JointKind::Hinge { limits, .. } => vec![limits],
            };
            for l in limits {
                let a = angles[k];
                assert!(a.is_finite());
                let over = (l[0] - a).max(a - l[1]).max(0.0);
                worst = worst.max(over);
                assert!(over <= tolerance, "tick {t}: {} DOF {k} at {a} outside {l:?}", j.name);
                k += 1;
            }
        }
        assert!(e.plant().max_joint_separation() < 0.01, "tick {t}");
    }
    assert_eq!(e.learned().unwrap().faults, [0; rollover_core::Fault::COUNT]);
    eprintln!("worst limit overshoot {worst:.3} rad");
}

#[test]
fn one_seed_gives_identical_traces() {
    on_big_stack(identical_traces);
}

fn identical_traces() {
    let b = body(5.0);
    let run = |kind| {
        let mut e = Explorer::new(&b, PlantConfig::default(), 5, kind, 500).unwrap();
        let thetas: Vec<u32> = (0..500).map(|_| e.step().unwrap().to_bits()).collect();
        (thetas, e.plant().link_poses())
    };
    for kind in [CommandKind::RandomWalk, CommandKind::Shuffled] {
        let (a, pa) = run(kind);
        let (b2, pb) = run(kind);
        assert_eq!(a, b2, "{kind:?}");
        for (x, y) in pa.iter().zip(&pb) {
            assert_eq!(x.translation.map(f32::to_bits), y.translation.map(f32::to_bits));
            assert_eq!(x.rotation.map(f32::to_bits), y.rotation.map(f32::to_bits));
        }
    }
}

#[test]
fn a_snapshot_restores_the_same_future() {
    let b = body(5.0);
    let mut p = InfantPlant::new(&b, PlantConfig::default()).unwrap();
    let series = ShuffledSeries::new(3, 300).unwrap();
    for t in 0..150 {
        p.tick(series.get(t)).unwrap();
    }
    let state = p.snapshot();
    let future = |p: &mut InfantPlant| -> Vec<[u32; 3]> {
        (150..300).map(|t| p.tick(series.get(t)).unwrap().gravity_head.map(f32::to_bits)).collect()
    };
    let first = future(&mut p);
    p.restore(&state);
    assert_eq!(p.ticks(), 150);
    let second = future(&mut p);
    assert_eq!(first, second);
}

#[test]
fn the_shuffled_series_is_a_permutation_of_the_random_walk() {
    use rollover_core::command::command_of;
    use rollover_core::{DriftParams, RandomWalkDrift};
    let n = 400;
    let s = ShuffledSeries::new(9, n).unwrap();
    let mut g = RandomWalkDrift::<MUSCLES>::new(DriftParams::PAPER, 9).unwrap();
    let mut want: Vec<Vec<u32>> =
        (0..n).map(|_| g.step().iter().map(|&k| command_of(k).to_bits()).collect()).collect();
    let mut got: Vec<Vec<u32>> =
        (0..n).map(|t| s.get(t).iter().map(|x| x.to_bits()).collect()).collect();
    let unchanged = (0..n as usize).filter(|&t| want[t] == got[t]).count();
    assert!(unchanged < 10, "{unchanged} ticks left in place");
    want.sort();
    got.sort();
    assert_eq!(want, got);
}

#[test]
fn bad_explore_arguments_fail_with_a_message_and_no_summary() {
    let dir = std::env::temp_dir().join(format!("rollover-bad-args-{}", std::process::id()));
    let out = dir.to_string_lossy().to_string();
    let cases: [&[&str]; 4] = [
        &["explore", "--seconds", "0", "--out", &out],
        &["explore", "--age-months", "13", "--out", &out],
        &["explore", "--commands", "sideways", "--out", &out],
        &["explore", "--seconds", "1", "--out", "/proc/rollover-cannot-write-here"],
    ];
    for args in cases {
        let o =
            std::process::Command::new(env!("CARGO_BIN_EXE_rollover")).args(args).output().unwrap();
        assert!(!o.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        let first = err.lines().next().unwrap_or("");
        assert!(first.contains("error") || first.starts_with("rollover:"), "{args:?}: {err}");
        assert!(!dir.join("summary.json").exists(), "{args:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
