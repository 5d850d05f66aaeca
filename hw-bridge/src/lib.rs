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
//!
//! # Map
//! - One module per subcommand, named after it: [`run`], [`identify`],
//!   [`tune`], [`analyze`], [`autotune`], [`serve`], [`emulate`]
//!   (`emulate-stage`). Each holds its options and its wiring, nothing
//!   another subcommand needs.
//! - What they stand on: [`http`] (the lab's HTTP server: files, the `/ws`
//!   upgrade, its checks and limits; no stage), [`session`] (the hub behind
//!   `/ws` that drives the stage, built on [`http`]), [`realtime`] (the
//!   thread that paces a run against the clock), [`backend`] (the stages:
//!   `sim` and `serial:PATH`), [`record`] (a run's CSV and JSON), [`input`]
//!   (reading files with bounds), [`error`].
//!
//! "Device" means the DAQ microcontroller at the far end of a `serial:PATH`
//! link (a board in DAQ mode, or `emulate-stage`): core's
//! `protocol::device` is the wire protocol spoken with it (`HostMsg` from
//! the bridge, `DeviceMsg` from it), the `piezolab-device-side` crate
//! (`hw-bridge/device-side/`) is its side of that protocol as a state machine
//! (run by the firmware and by [`emulate`]), and core's
//! `StageTiming::DevicePaced` is a stage whose samples that DAQ's own clock
//! paces. A serial port such as `/dev/ttyACM0` is the operating system's
//! device file of that link, and WebUSB's `USBDevice` is the board seen by
//! the browser; neither is "the device" of these names.
#![deny(clippy::unwrap_used)]

pub mod analyze;
pub mod autotune;
pub mod backend;
pub mod emulate;
pub mod error;
pub mod http;
pub mod identify;
pub mod input;
pub mod realtime;
pub mod record;
pub mod run;
pub mod serve;
pub mod session;
pub mod tune;

pub use error::BridgeError;
