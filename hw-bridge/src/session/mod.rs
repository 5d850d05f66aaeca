//! The session layer: what drives the stage.
//!
//! - [`live`]: one run on a stage in real time (the real-time thread, the
//!   record, the telemetry, the safety inputs), for `serve` and `run`.
//! - [`hub`]: `hw-bridge serve`'s clients, roles, queue and runs.

pub mod hub;
pub mod live;

use std::path::PathBuf;
use std::time::Duration;

use crate::backend::BackendSpec;

pub use hub::Hub;
pub use live::{LiveRun, Plan};

/// What the session layer (the hub that drives the stage, built on top of
/// the lab's server) is configured with: `hw-bridge serve` parses and
/// checks it, and hands it over whole.
#[derive(Clone, Debug)]
pub struct SessionConfig {
    /// The stage to drive.
    pub backend: BackendSpec,
    /// Where every run is recorded; `None`: not recorded.
    pub record_dir: Option<PathBuf>,
    /// How long the controlling client may be silent while driving before
    /// the loop trips (10 ms to 60 s; default 500 ms).
    pub watchdog: Duration,
}
