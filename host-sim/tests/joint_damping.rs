//! The plant's joints have the passive stiffness and damping the body documents
//! (`joints.csv`, N m/rad and N m s/rad per DOF), and the MuJoCo twin's joints the same.
//!
//! Every DOF of the 5-month body is probed alone: its rapier joint as the plant builds it
//! ([`rapier_joint`], in the plant's world, [`PlantConfig::physics_world`], without gravity)
//! between a fixed parent and a probe link, spun about the DOF's axis from the neutral
//! pose; the link's angular velocity is compared with the damped oscillator's,
//! `I theta'' + d theta' + k theta = 0`, with the probe's inertia about the joint. The twin
//! gets the same probe in MuJoCo (`scripts/mujoco-bench.py --check-damping`, on the hinges of
//! the exported model). Issue 25 found that the twin rolls like rapier only with 0.3 times
//! the damping; this test shows the two engines' joints are not where they differ.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rapier3d::prelude::*;
use rollover_host_sim::body::joints::JointKind;
use rollover_host_sim::body::{Body, BodyParams};
use rollover_host_sim::plant::{PlantConfig, rapier_joint};

mod common;

/// The probe link: mass (kg), isotropic inertia about its centre (kg m^2), and the distance
/// of its centre from the joint, perpendicular to the spin axis (m). About the joint its
/// inertia is `PROBE_I + PROBE_M PROBE_R^2` = 0.01 kg m^2, between an infant's limb and its
/// trunk: heavy enough that the stiffest damping (the trunk's, 0.39 N m s/rad) takes 13 steps
/// of 2 ms (`I / d`), so that the probe measures the joints, not the integrators'
/// discretisation (a 0.2 kg arm on the lumbar joint would be damped within one step).
const PROBE_M: f64 = 1.0;
const PROBE_I: f64 = 0.0075;
const PROBE_R: f64 = 0.05;
/// Initial spin, rad/s: small enough that no DOF gets near its limit (< 0.1 rad).
const OMEGA0: f64 = 0.5;
/// Physics steps probed (2 ms each: 0.5 s, over a damping time of every joint).
const STEPS: usize = 250;
/// Largest tolerated difference from the oscillator, as a share of the initial spin.
const TOLERANCE: f64 = 0.02;

/// Angular velocity of `I theta'' + d theta' + k theta = 0` from theta 0, theta' OMEGA0.
fn oscillator(k: f64, d: f64, t: f64) -> f64 {
    let i = PROBE_I + PROBE_M * PROBE_R * PROBE_R;
    let disc = d * d - 4.0 * k * i;
    if disc > 0.0 {
        let (r1, r2) = ((-d + disc.sqrt()) / (2.0 * i), (-d - disc.sqrt()) / (2.0 * i));
        OMEGA0 * (r1 * (r1 * t).exp() - r2 * (r2 * t).exp()) / (r1 - r2)
    } else if disc < 0.0 {
        let (a, w) = (-d / (2.0 * i), (-disc).sqrt() / (2.0 * i));
        OMEGA0 * (a * t).exp() * ((w * t).cos() + a / w * (w * t).sin())
    } else {
        let a = -d / (2.0 * i);
        OMEGA0 * (a * t).exp() * (1.0 + a * t)
    }
}

/// Spins the probe about `axis` (unit, the joint's frame) on `kind`; its angular velocity
/// about the axis after every step.
fn rapier_spin(kind: &JointKind, axis: Vector, k: f32, d: f32) -> Vec<f64> {
    let mut world = PlantConfig::default().physics_world();
    world.gravity = Vector::ZERO;
    // A direction perpendicular to the axis for the probe's centre.
    let side = if axis.x.abs() < 0.9 { Vector::X } else { Vector::Y };
    let u = (side - axis * side.dot(axis)).normalize();
    let r = u * PROBE_R as f32;
    let parent = world.bodies.insert(RigidBodyBuilder::fixed());
    let child = world.bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(r)
            .angvel(axis * OMEGA0 as f32)
            .linvel(axis.cross(r) * OMEGA0 as f32)
            .additional_mass_properties(MassProperties::new(
                Vector::ZERO,
                PROBE_M as f32,
                Vector::splat(PROBE_I as f32),
            )),
    );
    world.impulse_joints.insert(parent, child, rapier_joint(kind, Vector::ZERO, -r, k, d), true);
    (0..STEPS)
        .map(|_| {
            world.step();
            f64::from(world.bodies[child].angvel().dot(axis))
        })
        .collect()
}

fn axes(kind: &JointKind) -> Vec<Vector> {
    match kind {
        JointKind::Ball { .. } => vec![Vector::X, Vector::Y, Vector::Z],
        JointKind::Hinge { axis, .. } => vec![*axis],
    }
}

fn worst_error(spin: &[f64], k: f64, d: f64, dt: f64) -> (f64, usize) {
    spin.iter()
        .enumerate()
        .map(|(s, w)| ((w - oscillator(k, d, (s + 1) as f64 * dt)).abs() / OMEGA0, s))
        .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a })
}

#[test]
fn every_rapier_joint_has_the_documented_stiffness_and_damping() {
    let body = Body::new(BodyParams::at_age(5.0)).unwrap();
    let dt = f64::from(PlantConfig::default().physics_step_s);
    let (mut probed, mut worst) = (0, (0.0, String::new()));
    for j in &body.joints {
        for (i, axis) in axes(&j.kind).into_iter().enumerate() {
            let spin = rapier_spin(&j.kind, axis, j.stiffness, j.damping);
            let (err, step) = worst_error(&spin, f64::from(j.stiffness), f64::from(j.damping), dt);
            assert!(
                err <= TOLERANCE,
                "{} axis {i}: rapier {:.4} rad/s at step {step}, the oscillator {:.4} \
                 (k {} N m/rad, d {} N m s/rad)",
                j.name,
                spin[step],
                oscillator(f64::from(j.stiffness), f64::from(j.damping), (step + 1) as f64 * dt),
                j.stiffness,
                j.damping
            );
            // The probe tells the damping apart: issue 25's 0.3 times it would fail.
            let (weak, _) =
                worst_error(&spin, f64::from(j.stiffness), 0.3 * f64::from(j.damping), dt);
            assert!(weak > 2.0 * TOLERANCE, "{} axis {i}: 0.3 x damping fits too", j.name);
            if err > worst.0 {
                worst = (err, format!("{} axis {i}", j.name));
            }
            probed += 1;
        }
    }
    assert_eq!(probed, 22, "22 DOF at 5 months");
    println!(
        "rapier: worst difference from the oscillator {:.4} of the spin ({})",
        worst.0, worst.1
    );
}

#[test]
fn every_hinge_of_the_mujoco_twin_has_the_same_stiffness_and_damping() {
    let probe = format!("{PROBE_M},{PROBE_I},{PROBE_R},{OMEGA0},{STEPS}");
    let (body, stdout, stderr) =
        common::check_exported_twin("--check-damping", &["--probe".into(), probe]);
    let (mut probed, mut worst) = (0, (0.0, String::new()));
    for line in stdout.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let name = v["joint"].as_str().unwrap();
        let (k, d, dt) = (
            v["stiffness"].as_f64().unwrap(),
            v["damping"].as_f64().unwrap(),
            v["timestep_s"].as_f64().unwrap(),
        );
        let spin: Vec<f64> =
            v["omega"].as_array().unwrap().iter().map(|w| w.as_f64().unwrap()).collect();
        assert_eq!(spin.len(), STEPS, "{name}");
        // The twin's joint carries the plant's numbers (f32 written, read back as f64).
        assert!(
            body.joints.iter().any(|j| (f64::from(j.stiffness) - k).abs() <= 1e-6 * k.max(1.0)
                && (f64::from(j.damping) - d).abs() <= 1e-6 * d.max(1.0)),
            "{name}: k {k}, d {d} is no joint of the plant"
        );
        let (err, step) = worst_error(&spin, k, d, dt);
        let (weak, _) = worst_error(&spin, k, 0.3 * d, dt);
        assert!(weak > 2.0 * TOLERANCE, "{name}: 0.3 x damping fits too");
        assert!(
            err <= TOLERANCE,
            "{name}: MuJoCo {:.4} rad/s at step {step}, the oscillator {:.4} (k {k}, d {d})",
            spin[step],
            oscillator(k, d, (step + 1) as f64 * dt)
        );
        if err > worst.0 {
            worst = (err, name.to_string());
        }
        probed += 1;
    }
    println!(
        "MuJoCo: worst difference from the oscillator {:.4} of the spin ({})",
        worst.0, worst.1
    );
    assert_eq!(probed, 22, "22 hinges (3 per ball joint) at 5 months:\n{stdout}\n{stderr}");
}
