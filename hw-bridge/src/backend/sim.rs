//! The `sim` backend: the experiment's own simulated stage.
//!
//! Exactly what `runner::run` drives: core's `stage::build` of the file's
//! validated `[stage]` table at the experiment's Ts, so a run on it gives the
//! digest of `hw-bridge run` and the browser, paced or not (the model
//! advances by Ts in each `write`, whenever the caller makes it).

use piezolab_core::Experiment;
use piezolab_core::stage::{self, Stage};

use crate::BridgeError;

/// The simulated stage of `exp` at rest.
pub fn open(exp: &Experiment) -> Result<Box<dyn Stage>, BridgeError> {
    Ok(stage::build(&exp.file.stage, exp.ts)?)
}
