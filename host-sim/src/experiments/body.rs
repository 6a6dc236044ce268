//! `rollover body`: the infant body's tables and a picture, generated from the code.
//!
//! Writes DIR/muscles.csv (one row per muscle: name, joint, action, origin and insertion link
//! and point in link coordinates, maximum isometric force, optimal fibre and tendon lengths,
//! moment arm at neutral, peak torque), DIR/joints.csv (one row per degree of freedom: axis,
//! limits, passive stiffness and damping, the peak torque at full activation in each direction
//! with a reference value from scaled child strength data) and DIR/body.png (the neutral pose
//! from above and from the feet).
//!
//! With `--mjcf FILE` it writes the same body as a MuJoCo model (see
//! [`crate::body::mjcf`] for the mapping); `--out` and `--mjcf` can be given together, at
//! least one is needed.

use crate::body::joints::JointKind;
use crate::body::{Body, BodyParams, mjcf};
use crate::cli::parse_age;
use crate::figures;
use crate::output;
use anyhow::{Context, Result, anyhow, bail};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `rollover body`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Age of the infant model in months, 0-12.
    #[arg(long, default_value_t = 5.0, value_parser = parse_age)]
    pub age_months: f32,
    /// Output directory (created if missing) for the tables and the picture.
    #[arg(long, required_unless_present = "mjcf")]
    pub out: Option<PathBuf>,
    /// Also (or only) write the body as a MuJoCo MJCF model to this file.
    #[arg(long)]
    pub mjcf: Option<PathBuf>,
    /// The MJCF actuators' muscle law: `plant` (a tension the driver computes with the
    /// plant's own law, scripts/mujoco-bench.py) or `mujoco` (MuJoCo's muscle actuators with
    /// curves fitted to the plant's).
    #[arg(long, value_enum, default_value_t = MjcfMuscles::Plant)]
    pub mjcf_muscles: MjcfMuscles,
}

/// `--mjcf-muscles`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum MjcfMuscles {
    /// The plant's law, computed by the driver.
    Plant,
    /// MuJoCo's muscle actuators, fitted curves.
    Mujoco,
}

/// Reference peak torques for a joint family, N m at 5 months, with their source. Maximal
/// infant strength has hardly been measured; these scale young children's maximal isometric
/// torques by body mass x stature (7 kg x 0.62 m against about 20 kg x 1.1 m at 5-6 years, a
/// factor of about 5). They are order-of-magnitude guides, not measurements. The model's
/// per-DOF peaks count every muscle that helps about that axis at full activation, including
/// the side effect of the helical rotators, so at the ball joints they exceed the per-action
/// values of `muscles::peak_torque_5mo`.
fn reference(joint: &str) -> (&'static str, &'static str) {
    if joint.contains("knee") {
        ("5-8", "child knee extension 25-40 N m at 5-6 y (paediatric dynamometry) / 5")
    } else if joint.contains("elbow") {
        ("1.5-3", "child elbow flexion 8-15 N m at 5-6 y / 5")
    } else if joint.contains("hip") {
        ("6-12", "child hip flexion-extension 30-60 N m at 5-10 y / 5")
    } else if joint.contains("shoulder") {
        ("2-4", "child shoulder flexion-abduction 10-20 N m at 5-10 y / 5")
    } else {
        ("no data", "trunk: no infant data; lifting the legs (1.7 kg at 10 cm) takes 1.7 N m")
    }
}

/// Muscles table as CSV.
pub fn muscles_csv(body: &Body) -> String {
    let mut s = String::from(
        "index,name,joint,action,origin_link,origin_x_m,origin_y_m,origin_z_m,insertion_link,insertion_x_m,insertion_y_m,insertion_z_m,fmax_n,optimal_length_m,tendon_length_m,moment_arm_m,peak_torque_nm\n",
    );
    for (i, m) in body.muscles.iter().enumerate() {
        let (o, n) = (m.origin(), m.insertion());
        let _ = writeln!(
            s,
            "{i},{},{},{},{},{:.4},{:.4},{:.4},{},{:.4},{:.4},{:.4},{:.1},{:.4},{:.4},{:.4},{:.3}",
            m.name,
            body.joints[m.joint].name,
            m.action,
            body.links[o.link].name,
            o.point.x,
            o.point.y,
            o.point.z,
            body.links[n.link].name,
            n.point.x,
            n.point.y,
            n.point.z,
            m.fmax,
            m.optimal_length,
            m.tendon_length,
            m.moment_arm,
            m.fmax * m.moment_arm
        );
    }
    s
}

/// Joints table as CSV, one row per DOF.
pub fn joints_csv(body: &Body) -> String {
    let mut s = String::from(
        "joint,dof,kind,parent,child,axis_x,axis_y,axis_z,lower_deg,upper_deg,stiffness_nm_per_rad,damping_nms_per_rad,peak_torque_positive_nm,peak_torque_negative_nm,reference_peak_nm,reference_source\n",
    );
    for (ji, j) in body.joints.iter().enumerate() {
        let peaks = body.peak_torques(ji);
        let axes = Body::dof_axes(j);
        let (kind, limits): (&str, Vec<[f32; 2]>) = match j.kind {
            JointKind::Ball { limits } => ("ball", limits.to_vec()),
            JointKind::Hinge { limits, .. } => ("hinge", vec![limits]),
        };
        let (rv, rs) = reference(&j.name);
        for (k, ((axis, lim), p)) in axes.iter().zip(&limits).zip(&peaks).enumerate() {
            let _ = writeln!(
                s,
                "{},{},{kind},{},{},{:.4},{:.4},{:.4},{:.1},{:.1},{:.3},{:.4},{:.2},{:.2},{rv},{rs}",
                j.name,
                j.dof_names.get(k).map(String::as_str).unwrap_or(""),
                body.links[j.parent].name,
                body.links[j.child].name,
                axis.x,
                axis.y,
                axis.z,
                lim[0].to_degrees(),
                lim[1].to_degrees(),
                j.stiffness,
                j.damping,
                p.positive,
                p.negative,
            );
        }
    }
    s
}

/// Writes the MJCF model of `body` to `path` (its directory created if missing).
pub(crate) fn write_mjcf(body: &Body, path: &Path, muscles: mjcf::MuscleLaw) -> Result<()> {
    if path.is_dir() {
        bail!("--mjcf {} is a directory, give a file name", path.display());
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create directory {}", parent.display()))?;
    }
    let xml = mjcf::to_mjcf(body, &mjcf::MjcfOptions { muscles, ..mjcf::MjcfOptions::default() });
    output::write_atomic(path, xml.as_bytes())?;
    println!(
        "{} months: MuJoCo model with {} bodies, {} hinge joints + free root, {} muscle actuators, {:.3} kg; wrote {}",
        body.params.age_months,
        body.links.len(),
        body.joints.iter().map(|j| j.kind.dof()).sum::<usize>(),
        body.muscles.len(),
        body.mass(),
        path.display()
    );
    Ok(())
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    let body = Body::new(BodyParams::at_age(args.age_months)).map_err(|e| anyhow!("{e}"))?;
    if let Some(path) = &args.mjcf {
        let law = match args.mjcf_muscles {
            MjcfMuscles::Plant => mjcf::MuscleLaw::Plant,
            MjcfMuscles::Mujoco => mjcf::MuscleLaw::MuJoCo,
        };
        write_mjcf(&body, path, law)?;
    }
    let Some(out) = &args.out else { return Ok(()) };
    let dir = output::prepare_dir(out)?;
    output::write_atomic(&dir.join("muscles.csv"), muscles_csv(&body).as_bytes())?;
    output::write_atomic(&dir.join("joints.csv"), joints_csv(&body).as_bytes())?;
    let solids = figures::posture_solids(&body, &body.neutral_poses());
    let label = format!(
        "{} months: {:.1} cm, {:.2} kg",
        args.age_months,
        100.0 * body.crown_heel_length(),
        body.mass()
    );
    figures::posture_panels(
        &dir.join("body.png"),
        "Infant model, neutral pose",
        &[figures::Posture { label: &label, solids: &solids }],
    )?;
    println!(
        "{} months: height {:.1} cm, mass {:.2} kg, {} links, {} DOF, {} muscles; wrote {}",
        args.age_months,
        100.0 * body.crown_heel_length(),
        body.mass(),
        body.links.len(),
        body.dof(),
        body.muscles.len(),
        dir.display()
    );
    Ok(())
}
