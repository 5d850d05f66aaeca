//! The `sim` backend: the experiment's own simulated stage.
//!
//! Exactly what `runner::run` drives: a copy of the stage the experiment
//! built from its validated `[stage]` table at its Ts, so a run on it gives the
//! digest of `hw-bridge run` and the browser, paced or not (the model
//! advances by Ts in each `write`, whenever the caller makes it).

use piezolab_core::Experiment;
use piezolab_core::stage::Stage;

use crate::BridgeError;

/// The simulated stage of `exp` at rest.
pub fn open(exp: &Experiment) -> Result<Box<dyn Stage>, BridgeError> {
    Ok(exp.sim_stage())
}
