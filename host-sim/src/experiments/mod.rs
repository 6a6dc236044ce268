//! One module per `rollover` subcommand. Each has an `Args` (clap) and a `run(&Args)`.

pub mod analyze;
pub mod authority;
pub mod bench;
pub mod body;
pub mod commands;
pub mod demo;
pub mod explore;
pub mod in_air;
pub mod primitives;
pub mod realize;
pub mod replay;
pub mod report;
pub mod successes;
pub mod sweep;
