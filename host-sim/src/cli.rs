//! What the command line promises about exit status, and the value parsers that keep it.
//!
//! Exit status: 0 success; 1 a failed run (one line on stderr); 2 bad arguments (one line on
//! stderr, before any work); 3 an incomplete trace (an interrupted run: the file is sound but
//! has no end marker). A command returns [`UsageError`] for a bad argument it can only judge
//! with another argument at hand, and [`IncompleteTrace`] for the third case; `main`
//! maps them to their status.

use rollover_core::config::{MAX_CHAIN_STEPS, MAX_STATES};
use std::ffi::OsString;

/// Parses a command's `Args` from its flags (without the command name), exactly as the
/// command line would (`demo`'s stages; a command's defaults for runs started from code).
/// The error is clap's first line.
pub fn parse_args<A: clap::Args + clap::FromArgMatches>(
    argv: impl IntoIterator<Item = impl Into<OsString> + Clone>,
) -> anyhow::Result<A> {
    let cmd = A::augment_args(clap::Command::new("rollover").no_binary_name(true));
    let m = cmd.try_get_matches_from(argv).map_err(|e| {
        let text = e.to_string();
        anyhow::anyhow!("{}", text.lines().next().unwrap_or("invalid arguments"))
    })?;
    A::from_arg_matches(&m).map_err(|e| anyhow::anyhow!("{e}"))
}

/// Exit status of bad arguments.
pub const EXIT_USAGE: u8 = 2;
/// Exit status of an incomplete trace (`rollover replay` of an interrupted run).
pub const EXIT_INCOMPLETE: u8 = 3;

/// A bad argument found after parsing, before any work (exit status 2).
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// A trace that is sound but has no end marker (exit status 3).
#[derive(Debug)]
pub struct IncompleteTrace(pub String);

impl std::fmt::Display for IncompleteTrace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for IncompleteTrace {}

/// The exit status of a failed command's error.
pub fn exit_status(e: &anyhow::Error) -> u8 {
    if e.downcast_ref::<UsageError>().is_some() {
        EXIT_USAGE
    } else if e.downcast_ref::<IncompleteTrace>().is_some() {
        EXIT_INCOMPLETE
    } else {
        1
    }
}

/// At most `max` characters of a user's value, with an ellipsis and the full length when
/// cut (so a 10,000-label argument is not echoed back in full).
pub fn excerpt(s: &str, max: usize) -> String {
    let n = s.chars().count();
    if n <= max {
        return s.to_string();
    }
    let head: String = s.chars().take(max).collect();
    format!("{head}... ({n} characters)")
}

fn number<T: std::str::FromStr>(s: &str) -> Result<T, String> {
    s.trim().parse().map_err(|_| format!("'{}' is not a number", excerpt(s, 40)))
}

/// A finite f32 > 0 (a strength, a step deviation).
pub fn positive_f32(s: &str) -> Result<f32, String> {
    let v: f32 = number(s)?;
    if !v.is_finite() || v <= 0.0 {
        return Err(format!("must be a finite number > 0, got {}", excerpt(s, 40)));
    }
    Ok(v)
}

/// A finite f32 >= 0 (a drift).
pub fn non_negative_f32(s: &str) -> Result<f32, String> {
    let v: f32 = number(s)?;
    if !v.is_finite() || v < 0.0 {
        return Err(format!("must be a finite number >= 0, got {}", excerpt(s, 40)));
    }
    Ok(v)
}

/// Largest muscle strength factor `explore --strength` takes.
pub const MAX_STRENGTH: f32 = 10.0;

/// A muscle strength factor in (0, [`MAX_STRENGTH`]].
pub fn strength(s: &str) -> Result<f32, String> {
    let v = positive_f32(s)?;
    if v > MAX_STRENGTH {
        return Err(format!("must be at most {MAX_STRENGTH}, got {}", excerpt(s, 40)));
    }
    Ok(v)
}

/// Range of `bench --physics-step-ms`, ms (and it must divide the 20 ms tick).
pub const PHYSICS_STEP_MS: (f32, f32) = (0.5, 20.0);
/// Range of `bench --solver-iterations` and `--stabilization-iterations`.
pub const SOLVER_ITERATIONS: (usize, usize) = (1, 50);

/// A physics step in ms within [`PHYSICS_STEP_MS`] that divides the 20 ms tick into a whole
/// number of steps.
pub fn physics_step_ms(s: &str) -> Result<f32, String> {
    let v: f32 = number(s)?;
    let (lo, hi) = PHYSICS_STEP_MS;
    if !v.is_finite() || !(lo..=hi).contains(&v) {
        return Err(format!("must be within {lo}-{hi} ms, got {}", excerpt(s, 40)));
    }
    let steps = 20.0 / v;
    if (steps - steps.round()).abs() > 1e-4 {
        return Err(format!("must divide the 20 ms tick, got {}", excerpt(s, 40)));
    }
    Ok(v)
}

/// A solver iteration count within [`SOLVER_ITERATIONS`].
pub fn solver_iterations(s: &str) -> Result<usize, String> {
    let v: usize = number(s)?;
    let (lo, hi) = SOLVER_ITERATIONS;
    if !(lo..=hi).contains(&v) {
        return Err(format!("must be within {lo}-{hi}, got {}", excerpt(s, 40)));
    }
    Ok(v)
}

/// A stabilization iteration count within 0 and the largest of [`SOLVER_ITERATIONS`].
pub fn stabilization_iterations(s: &str) -> Result<usize, String> {
    let v: usize = number(s)?;
    let hi = SOLVER_ITERATIONS.1;
    if v > hi {
        return Err(format!("must be within 0-{hi}, got {}", excerpt(s, 40)));
    }
    Ok(v)
}

/// `longest`, or 2 to [`MAX_CHAIN_STEPS`] + 1 comma-separated state labels, each one of the
/// [`MAX_STATES`] a run can have (A, B, ...). Whether the run has that state is checked
/// once it is loaded.
pub fn sequence(s: &str) -> Result<String, String> {
    if s == "longest" {
        return Ok(s.to_string());
    }
    let last = (b'A' + MAX_STATES as u8 - 1) as char;
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() < 2 || parts.len() > MAX_CHAIN_STEPS + 1 {
        return Err(format!(
            "a chain needs 2 to {} state labels, or `longest`",
            MAX_CHAIN_STEPS + 1
        ));
    }
    for part in parts {
        let mut chars = part.chars();
        match (chars.next(), chars.next()) {
            (Some(c), None) if ('A'..=last).contains(&c) => {}
            _ => {
                return Err(format!("'{}' is not a state label (A to {last})", excerpt(part, 10)));
            }
        }
    }
    Ok(s.to_string())
}

/// A Slurm time limit in one of sbatch's forms: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`,
/// `D-H:M:S` (digits only).
pub fn slurm_time(s: &str) -> Result<String, String> {
    let bad = || "not a Slurm time (minutes, M:S, H:M:S, D-H, D-H:M or D-H:M:S)".to_string();
    let digits = |p: &str| !p.is_empty() && p.len() <= 6 && p.bytes().all(|b| b.is_ascii_digit());
    let (days, rest) = match s.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, s),
    };
    let fields: Vec<&str> = rest.split(':').collect();
    // Without days: M, M:S, H:M:S; with them: D-H, D-H:M, D-H:M:S. One to three fields.
    let ok = days.is_none_or(digits)
        && (1..=3).contains(&fields.len())
        && fields.iter().all(|p| digits(p));
    if ok { Ok(s.to_string()) } else { Err(bad()) }
}

/// `s` as one word for a POSIX shell: as it is when it only holds characters no shell
/// treats specially (letters, digits and `_ . / : = , + @ % -`), else single-quoted with `'`
/// written as `'\''`.
pub fn shell_quote(s: &str) -> String {
    let plain = |b: u8| b.is_ascii_alphanumeric() || b"_./:=,+@%-".contains(&b);
    if !s.is_empty() && s.bytes().all(plain) {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Parses a positive, finite number of simulated seconds (at most 10^7, about 116 days).
pub fn parse_seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("'{s}' is not a number of seconds"))?;
    if !v.is_finite() || v <= 0.0 {
        return Err(format!("seconds must be > 0, got {s}"));
    }
    if v > 1e7 {
        return Err(format!("seconds must be at most 1e7, got {s}"));
    }
    Ok(v)
}

/// Parses an accumulated contribution C of eq. 13 in (0, 1].
pub fn parse_contribution(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|_| format!("'{s}' is not a number"))?;
    if !(v > 0.0 && v <= 1.0) {
        return Err(format!("the contribution must be in (0, 1], got {s}"));
    }
    Ok(v)
}

/// Parses an age in months in [0, 12].
pub fn parse_age(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|_| format!("'{s}' is not a number of months"))?;
    if !(0.0..=12.0).contains(&v) {
        return Err(format!("age must be within 0-12 months, got {s}"));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn slurm_times() {
        for ok in ["60", "1:00", "08:00:00", "2-0", "2-12:30", "1-00:00:00"] {
            assert_eq!(slurm_time(ok).unwrap(), ok);
        }
        for bad in ["", "1:00:00\nrm -rf x", "1:2:3:4", "a", "1-", "-1", "$(id)", "1 h", "1--2"] {
            assert!(slurm_time(bad).is_err(), "{bad:?}");
        }
        assert!(!slurm_time("1\nx").unwrap_err().contains('\n'));
    }

    #[test]
    fn quoting() {
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("/x/age5_seed1"), "/x/age5_seed1");
        assert_eq!(shell_quote(""), "''");
        assert_eq!(shell_quote("a\nb"), "'a\nb'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        assert_eq!(shell_quote("$(id)"), "'$(id)'");
    }

    #[test]
    fn sequences_and_excerpts() {
        assert!(sequence("C,B,C").is_ok());
        assert!(sequence("longest").is_ok());
        assert!(sequence("C,X,C").is_err());
        let long = vec!["A"; 10_000].join(",");
        let e = sequence(&long).unwrap_err();
        assert!(e.len() < 200, "{e}");
        assert_eq!(excerpt("abc", 5), "abc");
        assert_eq!(excerpt("abcdef", 3), "abc... (6 characters)");
    }
}

/// `--solver-iterations` and `--physics-step-ms`: a rapier plant that differs from the
/// default in one or both settings (`rollover successes`, `rollover in-air`).
#[derive(clap::Args, Debug, Clone, Copy, Default, PartialEq)]
pub struct PlantVariant {
    /// Solver iterations per physics step (the plant's: 8).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub solver_iterations: Option<u32>,
    /// Physics step, ms, dividing the 20 ms tick (the plant's: 2).
    #[arg(long, value_parser = positive_f32)]
    pub physics_step_ms: Option<f32>,
}

impl PlantVariant {
    /// `base` with the settings given.
    pub fn apply(&self, mut base: crate::plant::PlantConfig) -> crate::plant::PlantConfig {
        if let Some(n) = self.solver_iterations {
            base.solver_iterations = n as usize;
        }
        if let Some(ms) = self.physics_step_ms {
            base.physics_step_s = ms * 1e-3;
        }
        base
    }
}
