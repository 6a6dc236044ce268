//! Host-in-the-loop simulation of the rollover scenario (std): the infant body, the plant
//! behind the 20 ms tick, the experiments and their figures. `main.rs` only parses arguments.

pub mod batch;
pub mod body;
pub mod chain;
pub mod cli;
pub mod engine;
pub mod experiments;
pub mod figures;
pub mod histogram;
pub mod interrupt;
pub mod logging;
pub mod output;
pub mod pil;
pub mod plant;
pub mod pool;
pub mod progress;
pub mod realisation;
pub mod results;
pub mod run_memory;
pub mod run_trace;
pub mod starts;
#[cfg(test)]
mod test_support;
pub mod trace_file;
