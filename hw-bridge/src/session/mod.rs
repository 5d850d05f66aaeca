//! The session layer: what drives the stage.
//!
//! - [`live`]: one run on a stage in real time (the real-time thread, the
//!   record, the telemetry, the safety inputs), for `serve` and `run`.
//! - [`hub`]: `hw-bridge serve`'s clients, roles, queue and runs.

pub mod hub;
pub mod live;

pub use hub::Hub;
pub use live::{LiveRun, Plan};
