//! The library behind `hw-bridge`: each subcommand's logic, so that the
//! binary is thin glue (parse the command line, print, map errors to exit
//! statuses) and the fuzz target (`fuzz/`) drives the very functions the
//! subcommands call, in-process.
//!
//! Subcommands: `run` (an experiment, headless), `identify` (least-squares
//! ARX model of a stage or a CSV), `tune` (PSO), `analyze` (closed-loop
//! analysis), `autotune` (identify + tune, end to end), `serve` (the lab),
//! `emulate-stage` (a DAQ microcontroller over a pseudo-terminal).
//! Exit status: 0 success, 2 refused input (one line on stderr), 1 other failure.
#![deny(clippy::unwrap_used)]

pub mod analyze;
pub mod autotune;
pub mod backend;
pub mod emulate;
pub mod error;
pub mod identify;
pub mod input;
pub mod realtime;
pub mod record;
pub mod run;
pub mod serve;
pub mod server;
pub mod session;
pub mod tune;

pub use error::BridgeError;
