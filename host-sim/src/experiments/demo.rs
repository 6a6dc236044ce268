//! `rollover demo`: the whole scenario in one command, on the paper's defaults.
//!
//! In one process, in order (each stage is the command's own `run(&Args)`, its `Args` parsed
//! from the same flags one would type, so every default of the command applies):
//!
//! 1. `commands --seconds 60` into DIR/commands (Fig. 3-4);
//! 2. `explore --commands random-walk --seconds 3000` into DIR/explore (Fig. 5-6);
//! 3. `explore --commands shuffled --seconds 1000` into DIR/shuffled (Fig. 8);
//! 4. `analyze DIR/explore` (stable states, Table 1), 5. `analyze DIR/shuffled`;
//! 6. `primitives DIR/explore --contribution 0.9` (Fig. 11-14);
//! 7. `realize DIR/explore --contribution 0.85,0.9,0.95,1.0 --sequence C,B,C --sequence
//!    longest --starts 20` (Fig. 15-16);
//! 8. `authority DIR/explore --starts 20 --iterations 10 --population 20 --batch 5`: what
//!    open-loop commands can do in the body, per transition;
//! 9. the report, DIR/report.html and DIR/rollover.html ([`crate::experiments::report`]).
//!
//! All at 5 months, seed 1, unless flags say otherwise. `--quick` is a run of a few minutes
//! (1500 s random walk, 300 s shuffled, 5 starts, no authority search); explicit flags
//! override it too.
//! `--skip-controls` leaves out stages 1, 3 and 5 (what `rollover sweep` runs per cell).
//!
//! One line per stage when it starts (`[k/n] stage`) and when it ends (stage, wall time, key
//! figure). A stage whose input is missing because an earlier one failed is skipped. DIR/demo.json
//! (with a checksum) records the configuration, the equivalent commands, every stage's status,
//! wall time and key figure, the provenance (crate version, git commit) and, last,
//! `"finished": true`; with `--resume` a directory whose demo.json verifies and is finished is
//! left as it is. Exit status 1 when a simulation stage (commands, explore) failed or the run
//! was interrupted; a stage that cannot get a result out of the data (no stable states, no
//! primitive to realise in a short run) is reported in its line and in the report, and the
//! demo still succeeds.

use crate::cli::parse_args;
use crate::experiments::report::{self, COMMANDS_DIR, DEMO_FILE, EXPLORE_DIR, SHUFFLED_DIR};
use crate::experiments::{analyze, authority, commands, explore, primitives, realize};
use crate::output;
use crate::results::demo::{Config, DemoRecord, RunFacts, StageRecord};
use anyhow::{Result, anyhow, bail};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `rollover demo`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Simulated seconds of the random-walk exploration [default: 3000, --quick 1500].
    #[arg(long, value_parser = crate::cli::parse_seconds, allow_negative_numbers = true)]
    pub seconds: Option<f64>,
    /// Simulated seconds of the shuffled control [default: 1000, --quick 300].
    #[arg(long, value_parser = crate::cli::parse_seconds, allow_negative_numbers = true)]
    pub shuffled_seconds: Option<f64>,
    /// Seconds of the commands-only run (Fig. 3-4).
    #[arg(long, default_value_t = 60.0, value_parser = crate::cli::parse_seconds, allow_negative_numbers = true)]
    pub commands_seconds: f64,
    /// Seed of every run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Age of the infant model in months, 0-12.
    #[arg(long, default_value_t = 5.0, value_parser = crate::cli::parse_age)]
    pub age_months: f32,
    /// Output directory.
    #[arg(long, default_value = "runs/demo")]
    pub out: PathBuf,
    /// A shorter run: 1500 s random walk, 300 s shuffled, 5 start postures.
    #[arg(long)]
    pub quick: bool,
    /// Start postures per transition and contribution in realize [default: 20, --quick 5].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub starts: Option<u32>,
    /// Worker threads of realize and authority [default: every core].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub realize_jobs: Option<u32>,
    /// Iterations of the command-authority search (0: only the stored successes and the
    /// control) [default: 10, --quick 0].
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=1000))]
    pub authority_iterations: Option<u32>,
    /// Leave out the controls (the commands-only run and the shuffled exploration).
    #[arg(long)]
    pub skip_controls: bool,
    /// Do nothing when DIR/demo.json verifies and says the demo finished.
    #[arg(long)]
    pub resume: bool,
}

impl Config {
    /// Resolves `args`.
    pub fn of(args: &Args) -> Self {
        let (s, sh, st) = if args.quick { (1500.0, 300.0, 5) } else { (3000.0, 1000.0, 20) };
        Self {
            age_months: args.age_months,
            seconds: args.seconds.unwrap_or(s),
            shuffled_seconds: (!args.skip_controls).then(|| args.shuffled_seconds.unwrap_or(sh)),
            commands_seconds: (!args.skip_controls).then_some(args.commands_seconds),
            seed: args.seed,
            quick: args.quick,
            starts: args.starts.unwrap_or(st),
            contributions: "0.85,0.9,0.95,1.0".into(),
            sequences: vec!["C,B,C".into(), "longest".into()],
            realize_jobs: args
                .realize_jobs
                .unwrap_or_else(|| crate::pool::default_workers() as u32),
            authority_iterations: args.authority_iterations.unwrap_or(if args.quick {
                0
            } else {
                10
            }),
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Kind {
    Commands,
    Explore,
    Shuffled,
    Analyze,
    AnalyzeShuffled,
    Primitives,
    Realize,
    Authority,
}

struct Stage {
    name: &'static str,
    kind: Kind,
    sub: &'static str,
    argv: Vec<String>,
    /// Stages that must have succeeded.
    needs: Vec<Kind>,
}

fn s(x: impl ToString) -> String {
    x.to_string()
}

fn stages(c: &Config, dir: &Path) -> Vec<Stage> {
    let d = |sub: &str| dir.join(sub).display().to_string();
    let mut v = Vec::new();
    if let Some(cs) = c.commands_seconds {
        v.push(Stage {
            name: "commands",
            kind: Kind::Commands,
            sub: "commands",
            argv: vec![s("--seconds"), s(cs), s("--seed"), s(c.seed), s("--out"), d(COMMANDS_DIR)],
            needs: vec![],
        });
    }
    let explore = |kind: &str, secs: f64, out: &str| {
        vec![
            s("--age-months"),
            s(c.age_months),
            s("--seconds"),
            s(secs),
            s("--seed"),
            s(c.seed),
            s("--commands"),
            s(kind),
            s("--out"),
            d(out),
            s("--quiet"),
        ]
    };
    v.push(Stage {
        name: "explore (random walk)",
        kind: Kind::Explore,
        sub: "explore",
        argv: explore("random-walk", c.seconds, EXPLORE_DIR),
        needs: vec![],
    });
    if let Some(sh) = c.shuffled_seconds {
        v.push(Stage {
            name: "explore (shuffled)",
            kind: Kind::Shuffled,
            sub: "explore",
            argv: explore("shuffled", sh, SHUFFLED_DIR),
            needs: vec![],
        });
    }
    v.push(Stage {
        name: "analyze (random walk)",
        kind: Kind::Analyze,
        sub: "analyze",
        argv: vec![d(EXPLORE_DIR)],
        needs: vec![Kind::Explore],
    });
    if c.shuffled_seconds.is_some() {
        v.push(Stage {
            name: "analyze (shuffled)",
            kind: Kind::AnalyzeShuffled,
            sub: "analyze",
            argv: vec![d(SHUFFLED_DIR)],
            needs: vec![Kind::Shuffled],
        });
    }
    v.push(Stage {
        name: "primitives",
        kind: Kind::Primitives,
        sub: "primitives",
        argv: vec![d(EXPLORE_DIR), s("--contribution"), s("0.9")],
        needs: vec![Kind::Explore],
    });
    let mut argv = vec![d(EXPLORE_DIR), s("--contribution"), c.contributions.clone()];
    for q in &c.sequences {
        argv.push(s("--sequence"));
        argv.push(q.clone());
    }
    argv.extend([s("--starts"), s(c.starts), s("--jobs"), s(c.realize_jobs)]);
    v.push(Stage {
        name: "realize",
        kind: Kind::Realize,
        sub: "realize",
        argv,
        needs: vec![Kind::Explore, Kind::Primitives],
    });
    v.push(Stage {
        name: "authority",
        kind: Kind::Authority,
        sub: "authority",
        argv: vec![
            d(EXPLORE_DIR),
            s("--starts"),
            s(c.starts),
            s("--iterations"),
            s(c.authority_iterations),
            s("--population"),
            s(20),
            s("--batch"),
            s(5),
            s("--jobs"),
            s(c.realize_jobs),
        ],
        needs: vec![Kind::Explore, Kind::Primitives],
    });
    v
}

fn run_stage(st: &Stage) -> Result<()> {
    match st.kind {
        Kind::Commands => commands::run(&parse_args::<commands::Args>(&st.argv)?),
        Kind::Explore | Kind::Shuffled => explore::run(&parse_args::<explore::Args>(&st.argv)?),
        Kind::Analyze | Kind::AnalyzeShuffled => {
            analyze::run(&parse_args::<analyze::Args>(&st.argv)?)
        }
        Kind::Primitives => primitives::run(&parse_args::<primitives::Args>(&st.argv)?),
        Kind::Realize => realize::run(&parse_args::<realize::Args>(&st.argv)?),
        Kind::Authority => authority::run(&parse_args::<authority::Args>(&st.argv)?),
    }
}

fn list(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:.0}")).collect::<Vec<_>>().join(", ")
}

/// The key figure of a finished stage, from its result files.
fn key_figure(kind: Kind, r: &RunFacts) -> String {
    let na = || "not available".to_string();
    match kind {
        Kind::Commands => r
            .mean_command
            .map(|m| format!("stationary mean command {m:.4} (paper 0.18)"))
            .unwrap_or_else(na),
        Kind::Explore => match (&r.peaks_deg, r.region_transitions, r.real_time_factor) {
            (Some(p), Some(t), Some(f)) => format!(
                "{} peaks at [{}] deg, {t} region transitions, {f:.1}x real time",
                p.len(),
                list(p)
            ),
            _ => na(),
        },
        Kind::Shuffled => r
            .shuffled_peaks_deg
            .as_ref()
            .map(|p| format!("{} peak(s) at [{}] deg (paper 1)", p.len(), list(p)))
            .unwrap_or_else(na),
        Kind::Analyze => match &r.stable_states {
            Some(st) => {
                let succ: u64 = r.transitions.values().map(|c| c.offline_success).sum();
                let fail: u64 = r.transitions.values().map(|c| c.offline_failure).sum();
                format!(
                    "{} stable states [{}] (paper 4); {succ} successful / {fail} failed trials",
                    st.len(),
                    st.iter().map(|(l, d)| format!("{l} {d:.0}")).collect::<Vec<_>>().join(", ")
                )
            }
            None => na(),
        },
        Kind::AnalyzeShuffled => r
            .shuffled_stable_states
            .as_ref()
            .map(|st| format!("{} stable state(s) (paper 1)", st.len()))
            .unwrap_or_else(na),
        Kind::Primitives => match r.primitives {
            Some(p) => format!(
                "{p} primitives of {} transitions; muscles kept at 90 %: {}",
                r.primitive_transitions.len(),
                r.kept_fraction_90
                    .map(|k| format!("{:.0} % (paper about 65 %)", 100.0 * k))
                    .unwrap_or_else(|| "no map".into())
            ),
            None => na(),
        },
        Kind::Realize => match &r.realize_levels {
            Some(ls) => {
                let parts: Vec<String> = ls
                    .iter()
                    .map(|l| format!("{:.0} %: {}/{}", 100.0 * l.contribution, l.reached, l.starts))
                    .collect();
                let chains: Vec<String> = r
                    .chains
                    .iter()
                    .map(|c| format!("{} {}/{}", c.sequence, c.complete, c.runs))
                    .collect();
                format!("reached {}; chains complete {}", parts.join(", "), chains.join(", "))
            }
            None => na(),
        },
        Kind::Authority => match &r.authority {
            Some(a) => format!(
                "open-loop authority: stored successes realise best {} of {} held-out starts \
                 pooled; the search {}",
                a.stored_best,
                a.starts,
                a.search.map_or("did not run".into(), |(k, n)| format!("{k} of {n}"))
            ),
            None => na(),
        },
    }
}

/// Whether `dir` holds a finished demo (demo.json verifies and says so).
pub fn is_finished(dir: &Path) -> bool {
    report::read_optional::<DemoRecord>(&dir.join(DEMO_FILE)).is_some_and(|d| d.finished)
}

fn command_line(c: &Config, args: &Args) -> String {
    let mut l = format!(
        "rollover demo --out {} --age-months {} --seed {} --seconds {}",
        args.out.display(),
        c.age_months,
        c.seed,
        c.seconds
    );
    match c.shuffled_seconds {
        Some(sh) => l.push_str(&format!(
            " --shuffled-seconds {sh} --commands-seconds {}",
            args.commands_seconds
        )),
        None => l.push_str(" --skip-controls"),
    }
    l.push_str(&format!(
        " --starts {} --realize-jobs {} --authority-iterations {}",
        c.starts, c.realize_jobs, c.authority_iterations
    ));
    l
}

fn write_record(
    dir: &Path,
    finished: bool,
    c: &Config,
    args: &Args,
    st: &[Stage],
    recs: &[StageRecord],
    wall: f64,
) -> Result<()> {
    let rec = DemoRecord {
        finished,
        version: report::VERSION.into(),
        git_commit: report::git_commit(),
        config: c.clone(),
        command_line: command_line(c, args),
        equivalent_commands: st
            .iter()
            .map(|s| format!("rollover {} {}", s.sub, s.argv.join(" ")))
            .collect(),
        stages: recs.to_vec(),
        wall_s: wall,
        facts: report::facts(dir),
    };
    output::write_json(&dir.join(DEMO_FILE), &rec)
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    if let Some(s) = Config::of(args).shuffled_seconds
        && s > explore::MAX_SHUFFLED_SECONDS
    {
        return Err(crate::cli::UsageError(format!(
            "--shuffled-seconds at most {:e} (the shuffled series is held in memory), got {s}",
            explore::MAX_SHUFFLED_SECONDS
        ))
        .into());
    }
    let dir = output::prepare_dir(&args.out)?;
    if args.resume && is_finished(&dir) {
        println!(
            "{}: the demo already finished (see {})",
            dir.display(),
            dir.join(report::REPORT_FILE).display()
        );
        return Ok(());
    }
    crate::interrupt::install().map_err(|e| anyhow!(e))?;
    let c = Config::of(args);
    let st = stages(&c, &dir);
    let total = st.len() + 1;
    let start = Instant::now();
    println!(
        "rollover demo: {} months, seed {}, random walk {} s{}, {} stages into {}",
        c.age_months,
        c.seed,
        c.seconds,
        c.shuffled_seconds.map(|s| format!(", shuffled {s} s")).unwrap_or_default(),
        total,
        dir.display()
    );
    let mut recs: Vec<StageRecord> = Vec::new();
    let mut ok: Vec<Kind> = Vec::new();
    let mut fatal: Option<String> = None;
    for (i, stage) in st.iter().enumerate() {
        let command = format!("rollover {} {}", stage.sub, stage.argv.join(" "));
        let missing: Vec<&Kind> = stage.needs.iter().filter(|k| !ok.contains(k)).collect();
        let t0 = Instant::now();
        let (status, result) = if !missing.is_empty() {
            ("skipped", "an earlier stage it needs did not succeed".to_string())
        } else {
            println!("[{}/{total}] {} ...", i + 1, stage.name);
            match run_stage(stage) {
                Ok(()) => {
                    ok.push(stage.kind);
                    ("ok", key_figure(stage.kind, &report::facts(&dir)))
                }
                Err(e) => {
                    if matches!(stage.kind, Kind::Commands | Kind::Explore | Kind::Shuffled)
                        && fatal.is_none()
                    {
                        fatal = Some(format!("{}: {e:#}", stage.name));
                    }
                    ("failed", format!("{e:#}"))
                }
            }
        };
        let wall = t0.elapsed().as_secs_f64();
        println!("[{}/{total}] {:<22} {:>7.1} s  {status}: {result}", i + 1, stage.name, wall);
        recs.push(StageRecord {
            name: stage.name.into(),
            status: status.into(),
            wall_s: wall,
            result,
            command,
        });
        if crate::interrupt::requested() {
            write_record(&dir, false, &c, args, &st, &recs, start.elapsed().as_secs_f64())?;
            bail!("interrupted during {}; the demo is incomplete", stage.name);
        }
    }
    write_record(&dir, false, &c, args, &st, &recs, start.elapsed().as_secs_f64())?;
    let t0 = Instant::now();
    let path = report::write_report(&dir)?;
    let wall = t0.elapsed().as_secs_f64();
    println!("[{total}/{total}] {:<22} {:>7.1} s  ok: {}", "report", wall, path.display());
    recs.push(StageRecord {
        name: "report".into(),
        status: "ok".into(),
        wall_s: wall,
        result: path.display().to_string(),
        command: format!("rollover report {}", dir.display()),
    });
    let total_wall = start.elapsed().as_secs_f64();
    write_record(&dir, fatal.is_none(), &c, args, &st, &recs, total_wall)?;
    if let Some(e) = fatal {
        bail!("{e} (report written to {})", path.display());
    }
    println!(
        "demo finished in {:.1} s; report: {} (animation: {})",
        total_wall,
        path.display(),
        dir.join(report::ANIMATION_FILE).display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quick_and_flags_resolve() {
        let a: Args = parse_args(&[s("--quick")]).unwrap_or_else(|e| unreachable!("{e}"));
        let c = Config::of(&a);
        assert_eq!((c.seconds, c.shuffled_seconds, c.starts), (1500.0, Some(300.0), 5));
        let a: Args = parse_args(&[s("--quick"), s("--seconds"), s("20"), s("--skip-controls")])
            .unwrap_or_else(|e| unreachable!("{e}"));
        let c = Config::of(&a);
        assert_eq!((c.seconds, c.shuffled_seconds, c.commands_seconds), (20.0, None, None));
        let a: Args = parse_args(&[] as &[&str]).unwrap_or_else(|e| unreachable!("{e}"));
        let c = Config::of(&a);
        assert_eq!(
            (c.seconds, c.shuffled_seconds, c.starts, c.age_months),
            (3000.0, Some(1000.0), 20, 5.0)
        );
        assert!(parse_args::<Args>(&[s("--age-months"), s("13")]).is_err());
    }

    #[test]
    fn every_stage_parses_its_flags() {
        let a: Args = parse_args(&[] as &[&str]).unwrap_or_else(|e| unreachable!("{e}"));
        let st = stages(&Config::of(&a), Path::new("/tmp/x"));
        assert_eq!(st.len(), 8);
        for stage in &st {
            let parsed = match stage.kind {
                Kind::Commands => parse_args::<commands::Args>(&stage.argv).map(|_| ()),
                Kind::Explore | Kind::Shuffled => {
                    parse_args::<explore::Args>(&stage.argv).map(|_| ())
                }
                Kind::Analyze | Kind::AnalyzeShuffled => {
                    parse_args::<analyze::Args>(&stage.argv).map(|_| ())
                }
                Kind::Primitives => parse_args::<primitives::Args>(&stage.argv).map(|_| ()),
                Kind::Realize => parse_args::<realize::Args>(&stage.argv).map(|_| ()),
                Kind::Authority => parse_args::<authority::Args>(&stage.argv).map(|_| ()),
            };
            assert!(parsed.is_ok(), "{}: {:?}", stage.name, parsed.err());
        }
        let r: realize::Args = parse_args(&st[6].argv).unwrap_or_else(|e| unreachable!("{e}"));
        assert_eq!(r.contribution, vec![0.85, 0.9, 0.95, 1.0]);
        assert_eq!(r.starts, 20);
    }
}
