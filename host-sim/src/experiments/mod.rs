//! One module per `rollover` subcommand. Each has an `Args` (clap) and a `run(&Args)`.

pub mod commands;
