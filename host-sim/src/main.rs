//! `rollover`: the command line of the rollover scenario. Parses arguments and dispatches;
//! every command lives in `rollover_host_sim::experiments`.

use clap::{Parser, Subcommand};
use rollover_host_sim::cli::excerpt;
use rollover_host_sim::experiments;
use std::process::ExitCode;

/// Mori & Kuniyoshi's developmental scenario of transitional motor primitives, host-in-the-loop.
#[derive(Parser)]
#[command(name = "rollover", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the random walk with a drift alone and draw its commands (paper, Fig. 3 and 4).
    Commands(experiments::commands::Args),
    /// Write the infant body's muscle and joint tables and a picture of it.
    Body(experiments::body::Args),
    /// Run the exploration experiment (paper, section 3.2) with the body in the loop.
    Explore(experiments::explore::Args),
    /// Measure simulation speed (simulated seconds per wall second, one thread).
    Bench(experiments::bench::Args),
    /// Stable states, transitions and their labels of an explore run (paper, section 3.3).
    Analyze(experiments::analyze::Args),
    /// Replay a recorded trace on a fresh controller and compare every output bit.
    Replay(experiments::replay::Args),
    /// Fisher weight maps and motor primitives of an explore run (paper, section 3.4).
    Primitives(experiments::primitives::Args),
    /// Play the primitives in the body from many start postures, and chain them (Fig. 15-16).
    Realize(experiments::realize::Args),
    /// What open-loop commands can do in the body: stored successes and a searched sequence
    /// from other starts, per transition.
    Authority(experiments::authority::Args),
    /// The body floating without floor or gravity under a seed's commands, every tick's poses.
    InAir(experiments::in_air::Args),
    /// Recorded successes with their start states and commands, for another engine.
    Successes(experiments::successes::Args),
    /// The whole scenario on the paper's defaults, one report (DIR/report.html).
    Demo(experiments::demo::Args),
    /// Regenerate DIR/report.html (and DIR/rollover.html) of a demo directory.
    Report(experiments::report::Args),
    /// The scenario over a grid of ages and seeds, in parallel, resumable; or a Slurm array.
    Sweep(experiments::sweep::Args),
}

fn main() -> ExitCode {
    rollover_host_sim::logging::init();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return argument_error(e),
    };
    let result = match cli.command {
        Command::Commands(args) => experiments::commands::run(&args),
        Command::Body(args) => experiments::body::run(&args),
        Command::Explore(args) => experiments::explore::run(&args),
        Command::Bench(args) => experiments::bench::run(&args),
        Command::Analyze(args) => experiments::analyze::run(&args),
        Command::Replay(args) => experiments::replay::run(&args),
        Command::Primitives(args) => experiments::primitives::run(&args),
        Command::Realize(args) => experiments::realize::run(&args),
        Command::Authority(args) => experiments::authority::run(&args),
        Command::InAir(args) => experiments::in_air::run(&args),
        Command::Successes(args) => experiments::successes::run(&args),
        Command::Demo(args) => experiments::demo::run(&args),
        Command::Report(args) => experiments::report::run(&args),
        Command::Sweep(args) => experiments::sweep::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let status = rollover_host_sim::cli::exit_status(&e);
            let text = format!("{e:#}");
            let line = text.lines().next().unwrap_or("failed");
            if status == rollover_host_sim::cli::EXIT_USAGE {
                eprintln!("rollover: {line} (see rollover --help)");
            } else {
                eprintln!("rollover: {line}");
            }
            ExitCode::from(status)
        }
    }
}

/// Help and version go to stdout as clap renders them; a wrong argument is one line on
/// stderr and exit status 2.
fn argument_error(e: clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
            let _ = e.print();
            ExitCode::SUCCESS
        }
        ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            eprintln!("rollover: a command is needed (see rollover --help)");
            ExitCode::from(2)
        }
        ErrorKind::MissingRequiredArgument => {
            use clap::error::{ContextKind, ContextValue};
            let names = match e.get(ContextKind::InvalidArg) {
                Some(ContextValue::Strings(v)) => v.join(", "),
                Some(ContextValue::String(v)) => v.clone(),
                _ => "an argument".to_string(),
            };
            eprintln!("rollover: a required argument is missing: {names} (see rollover --help)");
            ExitCode::from(2)
        }
        ErrorKind::ValueValidation => {
            use clap::error::{ContextKind, ContextValue};
            let context = |kind| match e.get(kind) {
                Some(ContextValue::String(v)) => Some(v.clone()),
                _ => None,
            };
            let arg = context(ContextKind::InvalidArg).unwrap_or_else(|| "an argument".into());
            let value = context(ContextKind::InvalidValue).unwrap_or_default();
            let reason = std::error::Error::source(&e)
                .map_or_else(|| "invalid value".to_string(), |r| r.to_string());
            let reason = reason.lines().next().unwrap_or("invalid value").to_string();
            eprintln!(
                "rollover: invalid value '{}' for '{arg}': {} (see rollover --help)",
                excerpt(&value, 40).escape_debug(),
                excerpt(&reason, 200)
            );
            ExitCode::from(2)
        }
        ErrorKind::InvalidValue => {
            use clap::error::{ContextKind, ContextValue};
            let text = |kind| match e.get(kind) {
                Some(ContextValue::String(v)) => Some(v.clone()),
                Some(ContextValue::Strings(v)) => Some(v.join(", ")),
                _ => None,
            };
            let arg = text(ContextKind::InvalidArg).unwrap_or_else(|| "an argument".into());
            let value = text(ContextKind::InvalidValue).unwrap_or_default();
            let valid = text(ContextKind::ValidValue)
                .map(|v| format!(" (one of: {})", excerpt(&v, 200)))
                .unwrap_or_default();
            eprintln!(
                "rollover: invalid value '{}' for '{arg}'{valid} (see rollover --help)",
                excerpt(&value, 40).escape_debug()
            );
            ExitCode::from(2)
        }
        _ => {
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("invalid arguments");
            let first = first.strip_prefix("error: ").unwrap_or(first);
            eprintln!("rollover: {} (see rollover --help)", excerpt(first, 200));
            ExitCode::from(2)
        }
    }
}
