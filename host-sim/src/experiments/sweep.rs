//! `rollover sweep --age-months 1,3,5,7,9,11 --seeds 1-5 --jobs N --out DIR`: the scenario
//! over a grid of ages and seeds.
//!
//! Each cell (age A, seed S) is DIR/age<A>_seed<S>, a `rollover demo --skip-controls` run in a
//! child process of this same binary (explore, analyze, primitives, realize and the cell's
//! report; the controls, commands-only and shuffled, are left out: they do not test the
//! scenario's outcome), with its output in the cell's demo.log. N cells run at once (default:
//! the available cores); each child's realize uses one thread. **Resumable**: a cell whose
//! demo.json verifies and says the demo finished is skipped, so an interrupted sweep goes on
//! where it stopped. `--seconds`, `--quick` and `--starts` are passed to every cell.
//!
//! Then (and with `--collect DIR` alone, e.g. after a Slurm job array) the cells' results are
//! merged into DIR/sweep.csv, one row per cell (see [`CSV_HEADER`]; empty = not available),
//! and DIR/sweep.png: stable states and primitive success at 90 % against age, mean over the
//! seeds with every seed's value as a point.
//!
//! `--slurm` writes DIR/sweep.slurm instead of running: a job-array script (`#SBATCH
//! --array=0-(cells-1)`) whose task i runs cell (ages[i / seeds], seeds[i % seeds]), the same
//! demo command with `--resume`; submit it with `sbatch DIR/sweep.slurm`, then run
//! `rollover sweep --collect DIR`. DIR/sweep.json (with a checksum) records the grid.

use crate::experiments::demo;
use crate::experiments::report;
use crate::figures;
use crate::output;
use crate::pool::Pool;
use crate::results::demo::RunFacts;
use crate::results::sweep::SweepRecord;
use anyhow::{Context, Result, anyhow, bail};
use plotters::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Arguments of `rollover sweep`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Ages in months, comma-separated, each 0-12.
    #[arg(long, value_delimiter = ',', default_value = "1,3,5,7,9,11", value_parser = crate::cli::parse_age)]
    pub age_months: Vec<f32>,
    /// Seeds: a list and/or ranges, e.g. 1-5 or 1,2,7 or 1-3,9.
    #[arg(long, default_value = "1-5", value_parser = parse_seeds)]
    pub seeds: Seeds,
    /// Cells run at once [default: the available cores].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub jobs: Option<u32>,
    /// Output directory.
    #[arg(long, default_value = "runs/sweep")]
    pub out: PathBuf,
    /// Simulated seconds of each cell's exploration [default: the demo's].
    #[arg(long, value_parser = crate::cli::parse_seconds, allow_negative_numbers = true)]
    pub seconds: Option<f64>,
    /// Pass --quick to every cell.
    #[arg(long)]
    pub quick: bool,
    /// Realize start postures per cell [default: the demo's].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub starts: Option<u32>,
    /// Write DIR/sweep.slurm (a Slurm job array over the cells) instead of running.
    #[arg(long, conflicts_with = "collect")]
    pub slurm: bool,
    /// Time limit per Slurm task, in sbatch's format (M, M:S, H:M:S, D-H, D-H:M, D-H:M:S).
    #[arg(long, default_value = "08:00:00", value_parser = crate::cli::slurm_time)]
    pub slurm_time: String,
    /// Only merge the cells of this sweep directory into sweep.csv and sweep.png.
    #[arg(long, value_name = "DIR")]
    pub collect: Option<PathBuf>,
}

/// A list of seeds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Seeds(pub Vec<u64>);

/// At most this many seeds (and cells).
pub const MAX_CELLS: usize = 10_000;

/// Parses `1-5`, `1,3,5`, `1-3,9` (ranges inclusive, order kept, duplicates dropped).
pub fn parse_seeds(s: &str) -> Result<Seeds, String> {
    let mut out: Vec<u64> = Vec::new();
    for part in s.split(',').map(str::trim) {
        if part.is_empty() {
            return Err(format!("'{s}' has an empty seed"));
        }
        let num = |x: &str| x.trim().parse::<u64>().map_err(|_| format!("'{x}' is not a seed"));
        let (a, b) = match part.split_once('-') {
            Some((a, b)) => (num(a)?, num(b)?),
            None => {
                let a = num(part)?;
                (a, a)
            }
        };
        if a > b {
            return Err(format!("seed range '{part}' is empty (start after end)"));
        }
        if b - a >= MAX_CELLS as u64 {
            return Err(format!("seed range '{part}' is too long (at most {MAX_CELLS})"));
        }
        for x in a..=b {
            if !out.contains(&x) {
                out.push(x);
            }
        }
    }
    if out.len() > MAX_CELLS {
        return Err(format!("at most {MAX_CELLS} seeds"));
    }
    Ok(Seeds(out))
}

/// One cell of the grid.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Cell {
    /// Age, months.
    pub age_months: f32,
    /// Seed.
    pub seed: u64,
}

impl Cell {
    /// The cell's directory name, `age<A>_seed<S>` (the age as Rust and the Slurm script
    /// print it: 5, 5.5).
    pub fn name(&self) -> String {
        format!("age{}_seed{}", self.age_months, self.seed)
    }
}

/// The grid, ages outer, seeds inner: cell i is (ages[i / seeds], seeds[i % seeds]).
pub fn grid(ages: &[f32], seeds: &[u64]) -> Vec<Cell> {
    ages.iter().flat_map(|&a| seeds.iter().map(move |&s| Cell { age_months: a, seed: s })).collect()
}

/// The cells of `cells` that have not finished in `dir`.
pub fn pending(dir: &Path, cells: &[Cell]) -> Vec<Cell> {
    cells.iter().filter(|c| !demo::is_finished(&dir.join(c.name()))).cloned().collect()
}

/// Flags of each cell's demo after `--out DIR/cell --age-months A --seed S`.
fn cell_flags(args: &Args) -> Vec<String> {
    let mut v = vec!["--skip-controls".to_string(), "--resume".to_string()];
    if let Some(s) = args.seconds {
        v.extend(["--seconds".to_string(), s.to_string()]);
    }
    if args.quick {
        v.push("--quick".into());
    }
    if let Some(s) = args.starts {
        v.extend(["--starts".to_string(), s.to_string()]);
    }
    v
}

fn write_record(dir: &Path, args: &Args) -> Result<()> {
    let cells = grid(&args.age_months, &args.seeds.0);
    output::write_json(
        &dir.join("sweep.json"),
        &SweepRecord {
            ages: args.age_months.clone(),
            seeds: args.seeds.0.clone(),
            cells: cells.iter().map(Cell::name).collect(),
            cell_flags: cell_flags(args),
            version: report::VERSION.into(),
            git_commit: report::git_commit(),
        },
    )
}

/// Characters a path may have in the script's `#SBATCH --output` line, which sbatch reads
/// itself (no shell quoting there).
fn sbatch_safe(s: &str) -> bool {
    s.bytes().all(|b| b.is_ascii_alphanumeric() || b"/._-+,=@~:".contains(&b))
}

/// The Slurm job-array script for the sweep of `args` into the absolute directory `dir`,
/// running `exe`. Every value is shell-quoted; a `dir` with characters sbatch's `#SBATCH`
/// line cannot carry (whitespace, quotes, `$`, `%`, ...) is refused, as is an invalid
/// `--slurm-time` (checked when parsing).
pub fn slurm_script(args: &Args, dir: &Path, exe: &Path) -> Result<String> {
    use crate::cli::{UsageError, excerpt, shell_quote, slurm_time};
    let d = dir.to_str().ok_or_else(|| UsageError("--out: the path is not UTF-8".into()))?;
    if !sbatch_safe(d) {
        return Err(UsageError(format!(
            "--out {}: a Slurm script's directory may only hold letters, digits and / . _ - + , = @ ~ :",
            excerpt(d, 60).escape_debug()
        ))
        .into());
    }
    let time =
        slurm_time(&args.slurm_time).map_err(|e| UsageError(format!("--slurm-time: {e}")))?;
    let exe = exe.to_str().ok_or_else(|| anyhow!("this executable's path is not UTF-8"))?;
    let n = args.age_months.len() * args.seeds.0.len();
    let words = |v: Vec<String>| v.iter().map(|w| shell_quote(w)).collect::<Vec<_>>().join(" ");
    let ages = words(args.age_months.iter().map(|a| a.to_string()).collect());
    let seeds = words(args.seeds.0.iter().map(u64::to_string).collect());
    Ok(format!(
        r#"#!/bin/bash
# Generated by `rollover sweep --slurm`: one array task per (age, seed) cell of the sweep,
# task i = (AGES[i / {ns}], SEEDS[i % {ns}]), {n} cells. Submit with
#   sbatch {d}/sweep.slurm
# and once every task has ended merge the cells with
#   rollover sweep --collect {d}
# A cell that already finished (its demo.json verifies) is skipped, so resubmitting is safe.
#SBATCH --job-name=rollover-sweep
#SBATCH --array=0-{last}
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time={time}
#SBATCH --output={d}/slurm-%A_%a.log
set -euo pipefail
DEFAULT_ROLLOVER={exe}
ROLLOVER="${{ROLLOVER:-$DEFAULT_ROLLOVER}}"
DIR={dir}
AGES=({ages})
SEEDS=({seeds})
TASK="${{SLURM_ARRAY_TASK_ID:?submit with sbatch (or set SLURM_ARRAY_TASK_ID)}}"
if [ "$TASK" -ge {n} ]; then echo "task $TASK is outside the {n} cells" >&2; exit 2; fi
AGE="${{AGES[$((TASK / {ns}))]}}"
SEED="${{SEEDS[$((TASK % {ns}))]}}"
CELL="$DIR/age${{AGE}}_seed${{SEED}}"
mkdir -p "$CELL"
exec "$ROLLOVER" demo --out "$CELL" --age-months "$AGE" --seed "$SEED" --realize-jobs "${{SLURM_CPUS_PER_TASK:-1}}" {flags}
"#,
        ns = args.seeds.0.len(),
        last = n.saturating_sub(1),
        exe = shell_quote(exe),
        dir = shell_quote(d),
        flags = words(cell_flags(args)),
    ))
}

/// Header of sweep.csv.
pub const CSV_HEADER: &str = "age_months,seed,finished,stable_states,streaming_states,peaks,\
region_transitions,successful_trials,failed_trials,primitives,kept_fraction_90,success_85,\
success_90,success_95,success_100,control_success,chain_steps_reached,chain_steps_started";

/// One row of sweep.csv.
#[derive(Clone, Debug)]
pub struct Row {
    /// The cell.
    pub cell: Cell,
    /// Its demo finished.
    pub finished: bool,
    /// Its results.
    pub facts: RunFacts,
}

fn o<T: ToString>(v: Option<T>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}
fn o4(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.4}")).unwrap_or_default()
}

impl Row {
    /// The CSV line (no newline).
    pub fn csv(&self) -> String {
        let r = &self.facts;
        let succ: u64 = r.transitions.values().map(|c| c.offline_success).sum();
        let fail: u64 = r.transitions.values().map(|c| c.offline_failure).sum();
        let have_trials = r.stable_states.is_some();
        let control = r.realize_control.and_then(|(a, b)| (b > 0).then(|| a as f64 / b as f64));
        let (cr, cs) =
            r.chains.iter().flat_map(|c| &c.steps).fold((0, 0), |(a, b), s| (a + s.1, b + s.2));
        let chains = r.realize_levels.is_some();
        [
            self.cell.age_months.to_string(),
            self.cell.seed.to_string(),
            self.finished.to_string(),
            o(r.stable_state_count()),
            o(r.streaming_states.as_ref().map(Vec::len)),
            o(r.peaks_deg.as_ref().map(Vec::len)),
            o(r.region_transitions),
            o(have_trials.then_some(succ)),
            o(have_trials.then_some(fail)),
            o(r.primitives),
            o4(r.kept_fraction_90),
            o4(r.success_at(0.85)),
            o4(r.success_at(0.9)),
            o4(r.success_at(0.95)),
            o4(r.success_at(1.0)),
            o4(control),
            o(chains.then_some(cr)),
            o(chains.then_some(cs)),
        ]
        .join(",")
    }
}

/// The grid recorded in DIR/sweep.json, or, without it, the cells found in DIR.
fn cells_of(dir: &Path) -> Result<Vec<Cell>> {
    if let Some(r) = report::read_optional::<SweepRecord>(&dir.join("sweep.json")) {
        return Ok(grid(&r.ages, &r.seeds));
    }
    let mut cells = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("cannot read {}", dir.display()))? {
        let name = e?.file_name().to_string_lossy().to_string();
        if let Some(rest) = name.strip_prefix("age")
            && let Some((a, s)) = rest.split_once("_seed")
            && let (Ok(a), Ok(s)) = (a.parse::<f32>(), s.parse::<u64>())
        {
            cells.push(Cell { age_months: a, seed: s });
        }
    }
    cells.sort_by(|a, b| a.age_months.total_cmp(&b.age_months).then(a.seed.cmp(&b.seed)));
    Ok(cells)
}

/// Merges the cells of `dir` into sweep.csv and sweep.png; returns the rows.
pub fn collect(dir: &Path) -> Result<Vec<Row>> {
    let cells = cells_of(dir)?;
    if cells.is_empty() {
        bail!("{}: no sweep cells (no sweep.json, no age*_seed* directories)", dir.display());
    }
    let rows: Vec<Row> = cells
        .into_iter()
        .map(|cell| {
            let d = dir.join(cell.name());
            Row { finished: demo::is_finished(&d), facts: report::facts(&d), cell }
        })
        .collect();
    let mut csv = String::from(CSV_HEADER);
    csv.push('\n');
    for r in &rows {
        csv.push_str(&r.csv());
        csv.push('\n');
    }
    output::write_atomic(&dir.join("sweep.csv"), csv.as_bytes())?;
    plot(&dir.join("sweep.png"), &rows)?;
    Ok(rows)
}

/// (age, mean, per-seed values) of `value` over the finished rows, by age.
fn by_age(rows: &[Row], value: impl Fn(&RunFacts) -> Option<f64>) -> Vec<(f64, f64, Vec<f64>)> {
    let mut ages: Vec<f32> = rows.iter().map(|r| r.cell.age_months).collect();
    ages.sort_by(f32::total_cmp);
    ages.dedup();
    ages.into_iter()
        .filter_map(|a| {
            let vals: Vec<f64> = rows
                .iter()
                .filter(|r| r.cell.age_months == a)
                .filter_map(|r| value(&r.facts))
                .collect();
            (!vals.is_empty())
                .then(|| (f64::from(a), vals.iter().sum::<f64>() / vals.len() as f64, vals))
        })
        .collect()
}

fn plot(path: &Path, rows: &[Row]) -> Result<()> {
    figures::atomic_png(path, |out| {
        figures::init_fonts();
        let err = |e: &dyn std::fmt::Display| anyhow!("drawing {}: {e}", path.display());
        let root = BitMapBackend::new(out, (1100, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let seeds = {
            let mut s: Vec<u64> = rows.iter().map(|r| r.cell.seed).collect();
            s.sort_unstable();
            s.dedup();
            s.len()
        };
        let root = root
            .titled(
                &format!("Sweep over age: mean over {seeds} seed(s), points = seeds"),
                ("sans-serif", 22),
            )
            .map_err(|e| err(&e))?;
        let panels = root.split_evenly((1, 2));
        let (amin, amax) = rows.iter().fold((f64::MAX, f64::MIN), |(lo, hi), r| {
            (lo.min(f64::from(r.cell.age_months)), hi.max(f64::from(r.cell.age_months)))
        });
        let (amin, amax) =
            if amin < amax { (amin - 0.5, amax + 0.5) } else { (amin - 1.0, amin + 1.0) };
        type Value = Box<dyn Fn(&RunFacts) -> Option<f64>>;
        type Panel = (&'static str, &'static str, Vec<(&'static str, Value, RGBColor)>);
        let specs: [Panel; 2] = [
            (
                "Stable states (batch EM + MDL) and primitives",
                "count",
                vec![
                    (
                        "stable states",
                        Box::new(|f: &RunFacts| f.stable_state_count().map(|n| n as f64)),
                        figures::PALETTE[0],
                    ),
                    (
                        "primitives",
                        Box::new(|f: &RunFacts| f.primitives.map(|n| n as f64)),
                        figures::PALETTE[1],
                    ),
                ],
            ),
            (
                "Primitive success (target reached / starts)",
                "success rate",
                vec![
                    (
                        "90 % contribution",
                        Box::new(|f: &RunFacts| f.success_at(0.9)),
                        figures::PALETTE[2],
                    ),
                    (
                        "85 % contribution",
                        Box::new(|f: &RunFacts| f.success_at(0.85)),
                        figures::PALETTE[3],
                    ),
                    (
                        "control (all at 0.18)",
                        Box::new(|f: &RunFacts| {
                            f.realize_control
                                .and_then(|(a, b)| (b > 0).then(|| a as f64 / b as f64))
                        }),
                        figures::PALETTE[4],
                    ),
                ],
            ),
        ];
        for (area, (title, ylabel, series)) in panels.iter().zip(specs) {
            let data: Vec<_> = series.iter().map(|(_, f, _)| by_age(rows, f)).collect();
            let ymax = if ylabel == "count" {
                data.iter().flatten().flat_map(|(_, _, v)| v.iter().copied()).fold(1.0f64, f64::max)
                    + 1.0
            } else {
                1.05
            };
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 17))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(52)
                .build_cartesian_2d(amin..amax, 0.0..ymax)
                .map_err(|e| err(&e))?;
            chart
                .configure_mesh()
                .x_desc("age [months]")
                .y_desc(ylabel)
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(|e| err(&e))?;
            for ((label, _, color), d) in series.iter().zip(&data) {
                let color = *color;
                let mean: Vec<(f64, f64)> = d.iter().map(|(a, m, _)| (*a, *m)).collect();
                chart
                    .draw_series(LineSeries::new(mean.clone(), color.stroke_width(2)))
                    .map_err(|e| err(&e))?
                    .label(*label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                    });
                chart
                    .draw_series(d.iter().flat_map(|(a, _, v)| {
                        v.iter().map(move |y| Circle::new((*a, *y), 3, color.mix(0.5).filled()))
                    }))
                    .map_err(|e| err(&e))?;
                chart
                    .draw_series(mean.iter().map(|p| Circle::new(*p, 5, color.filled())))
                    .map_err(|e| err(&e))?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(|e| err(&e))?;
        }
        root.present().map_err(|e| figures::present_error(path, e))?;
        Ok(())
    })
}

fn print_table(rows: &[Row]) {
    println!(
        "{:>5} {:>5} {:>8} {:>7} {:>10} {:>10} {:>10}",
        "age", "seed", "finished", "states", "primitives", "success90", "control"
    );
    for r in rows {
        let f = &r.facts;
        let control = f.realize_control.and_then(|(a, b)| (b > 0).then(|| a as f64 / b as f64));
        let na = |v: Option<String>| v.unwrap_or_else(|| "-".into());
        println!(
            "{:>5} {:>5} {:>8} {:>7} {:>10} {:>10} {:>10}",
            r.cell.age_months,
            r.cell.seed,
            if r.finished { "yes" } else { "no" },
            na(f.stable_state_count().map(|n| n.to_string())),
            na(f.primitives.map(|n| n.to_string())),
            na(f.success_at(0.9).map(|x| format!("{x:.2}"))),
            na(control.map(|x| format!("{x:.2}"))),
        );
    }
}

/// Runs the command.
pub fn run(args: &Args) -> Result<()> {
    if let Some(dir) = &args.collect {
        let rows = collect(dir)?;
        print_table(&rows);
        println!(
            "wrote {} and {}",
            dir.join("sweep.csv").display(),
            dir.join("sweep.png").display()
        );
        return Ok(());
    }
    if args.age_months.is_empty() || args.seeds.0.is_empty() {
        return Err(crate::cli::UsageError("the grid is empty".into()).into());
    }
    let cells = grid(&args.age_months, &args.seeds.0);
    if cells.len() > MAX_CELLS {
        let e = format!("{} cells; at most {MAX_CELLS}", cells.len());
        return Err(crate::cli::UsageError(e).into());
    }
    if args.slurm {
        // Refuse a directory the script cannot name before creating anything.
        let abs = std::env::current_dir().map(|c| c.join(&args.out)).unwrap_or(args.out.clone());
        let d = abs.to_string_lossy();
        if !sbatch_safe(&d) {
            return Err(crate::cli::UsageError(format!(
                "--out {}: a Slurm script's directory may only hold letters, digits and / . _ - + , = @ ~ :",
                crate::cli::excerpt(&d, 60).escape_debug()
            ))
            .into());
        }
    }
    let dir = output::prepare_dir(&args.out)?;
    write_record(&dir, args)?;
    let exe = std::env::current_exe().context("cannot find this executable")?;
    if args.slurm {
        let abs = std::fs::canonicalize(&dir).unwrap_or_else(|_| dir.clone());
        let path = dir.join("sweep.slurm");
        output::write_atomic(&path, slurm_script(args, &abs, &exe)?.as_bytes())?;
        println!(
            "wrote {} ({} array tasks); submit with `sbatch {}`, then `rollover sweep --collect {}`",
            path.display(),
            cells.len(),
            path.display(),
            dir.display()
        );
        return Ok(());
    }
    let todo = pending(&dir, &cells);
    let jobs = args
        .jobs
        .map(|j| j as usize)
        .unwrap_or_else(crate::pool::default_workers)
        .clamp(1, todo.len().max(1));
    println!(
        "sweep: {} cells ({} ages x {} seeds), {} already finished and skipped, {} to run on {} worker(s) into {}",
        cells.len(),
        args.age_months.len(),
        args.seeds.0.len(),
        cells.len() - todo.len(),
        todo.len(),
        jobs,
        dir.display()
    );
    crate::interrupt::install().map_err(|e| anyhow!(e))?;
    let done = AtomicUsize::new(0);
    let start = Instant::now();
    let flags = cell_flags(args);
    // Each cell's failure, if any (a failed cell does not stop the others).
    let ran = Pool { workers: jobs, stack_bytes: None }.run(
        &todo,
        || Ok(()),
        |(), cell| {
            let t0 = Instant::now();
            let result = run_cell(&exe, &dir, cell, &flags);
            let k = done.fetch_add(1, Ordering::SeqCst) + 1;
            report_cell(k, todo.len(), &dir, cell, t0.elapsed().as_secs_f64(), &result);
            Ok(result.err().map(|e| format!("{}: {e:#}", cell.name())))
        },
    );
    let rows = collect(&dir)?;
    print_table(&rows);
    println!(
        "sweep ran {} cell(s) in {:.1} s; wrote {} and {}",
        done.load(Ordering::SeqCst),
        start.elapsed().as_secs_f64(),
        dir.join("sweep.csv").display(),
        dir.join("sweep.png").display()
    );
    if crate::interrupt::requested() {
        bail!("interrupted; run the same command again to resume");
    }
    let failures: Vec<String> = ran?.into_iter().flatten().collect();
    if !failures.is_empty() {
        bail!("{} cell(s) failed: {}", failures.len(), failures.join("; "));
    }
    Ok(())
}

/// Prints the line of the `k`-th of `n` cells to end, after `wall` seconds.
fn report_cell(k: usize, n: usize, dir: &Path, cell: &Cell, wall: f64, result: &Result<()>) {
    match result {
        Ok(()) => {
            let f = report::facts(&dir.join(cell.name()));
            println!(
                "[{k}/{n}] {:<14} {wall:>7.1} s  ok: {} stable states, {} primitives, success at 90 % {}",
                cell.name(),
                o(f.stable_state_count()),
                o(f.primitives),
                f.success_at(0.9).map(|x| format!("{x:.2}")).unwrap_or_else(|| "n/a".into())
            );
        }
        Err(e) => println!("[{k}/{n}] {:<14} {wall:>7.1} s  failed: {e:#}", cell.name()),
    }
}

/// Runs one cell's demo in a child process, its output in the cell's demo.log.
fn run_cell(exe: &Path, dir: &Path, cell: &Cell, flags: &[String]) -> Result<()> {
    let cdir = output::prepare_dir(&dir.join(cell.name()))?;
    let log = std::fs::File::create(cdir.join("demo.log"))
        .with_context(|| format!("cannot write {}", cdir.join("demo.log").display()))?;
    let status = std::process::Command::new(exe)
        .arg("demo")
        .arg("--out")
        .arg(&cdir)
        .args(["--age-months", &cell.age_months.to_string(), "--seed", &cell.seed.to_string()])
        .args(["--realize-jobs", "1"])
        .args(flags)
        .stdin(std::process::Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .status()
        .with_context(|| format!("cannot run {}", exe.display()))?;
    if !status.success() {
        bail!("exit status {status}; see {}", cdir.join("demo.log").display());
    }
    if !demo::is_finished(&cdir) {
        bail!("the demo did not finish; see {}", cdir.join("demo.log").display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_parse() {
        assert_eq!(parse_seeds("1-5"), Ok(Seeds(vec![1, 2, 3, 4, 5])));
        assert_eq!(parse_seeds("1,3,5"), Ok(Seeds(vec![1, 3, 5])));
        assert_eq!(parse_seeds("1-3,9,2"), Ok(Seeds(vec![1, 2, 3, 9])));
        assert_eq!(parse_seeds("7"), Ok(Seeds(vec![7])));
        for bad in ["", "5-1", "a", "1,,2", "1-", "-3", "0-100000"] {
            assert!(parse_seeds(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn grid_order_matches_the_slurm_mapping() {
        let cells = grid(&[1.0, 3.0, 5.5], &[1, 2]);
        assert_eq!(cells.len(), 6);
        for (i, c) in cells.iter().enumerate() {
            assert_eq!(c.age_months, [1.0, 3.0, 5.5][i / 2]);
            assert_eq!(c.seed, [1, 2][i % 2]);
        }
        assert_eq!(cells[4].name(), "age5.5_seed1");
        assert_eq!(cells[0].name(), "age1_seed1");
    }
}
