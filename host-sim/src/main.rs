//! `rollover`: the command line of the rollover scenario. Parses arguments and dispatches;
//! every command lives in `rollover_host_sim::experiments`.

use clap::{Parser, Subcommand};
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
}

fn main() -> ExitCode {
    rollover_host_sim::logging::init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Commands(args) => experiments::commands::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rollover: {e:#}");
            ExitCode::FAILURE
        }
    }
}
