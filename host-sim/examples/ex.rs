use clap::Parser;
#[derive(Parser)]
struct Cli { #[command(flatten)] a: rollover_host_sim::experiments::explore::Args }
fn main() { let c = Cli::parse(); if let Err(e) = rollover_host_sim::experiments::explore::run(&c.a) { eprintln!("{e}"); } }
