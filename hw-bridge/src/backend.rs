//! TEMPORARY (replaced by the backend module of the serial work): the sim backend only.

use piezolab_core::experiment::Experiment;
use piezolab_core::stage::{self, Stage};

use crate::BridgeError;
pub use crate::serve::Backend;

/// Opens the stage of `spec` for `exp`.
pub fn open(spec: &Backend, exp: &Experiment) -> Result<Box<dyn Stage>, BridgeError> {
    match spec {
        Backend::Sim => Ok(stage::build(&exp.file.stage, exp.ts)?),
        Backend::Serial(p) => Err(BridgeError::Other(format!(
            "serial:{}: no serial backend yet",
            p.display()
        ))),
    }
}

/// The stage's limits as the lab shows them (the Welcome message).
pub fn facts(spec: &Backend) -> Result<piezolab_core::protocol::lab::StageFacts, BridgeError> {
    let cfg = piezolab_core::stage::StageConfig::default();
    let st = stage::build(&cfg, 5e-4)?;
    let _ = spec;
    Ok(piezolab_core::protocol::lab::StageFacts::from_info(
        &st.info(),
    ))
}
