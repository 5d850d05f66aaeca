//! Stages: the [`Stage`] trait, the simulated PS1H80 stage and the nominal
//! ARX plant the theorems speak of.
//!
//! The set of stages is open (a real stage behind `hw-bridge`, a test stage),
//! so a stage is a small trait; the simulated models inside are concrete types.

use alloc::boxed::Box;
use core::fmt;

use crate::error::ConfigError;

pub mod config;
pub mod creep;
pub mod hysteresis;
pub mod nominal;
pub mod sim;
pub mod test_stage;

pub use config::{DisturbanceConfig, DisturbanceKind, HysteresisKind, Preset, StageConfig};

/// A stage's fixed facts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageInfo {
    /// A short name, e.g. `sim:ps1h80`.
    pub name: &'static str,
    /// The safe actuator range the runner clamps every u to, V.
    pub u_min_v: f64,
    /// The safe actuator range the runner clamps every u to, V.
    pub u_max_v: f64,
}

/// Why a stage could not be read or written.
#[derive(Clone, Debug, PartialEq)]
pub enum StageError {
    /// The link to a real stage failed (device gone, timeout); the message says which.
    Link(alloc::string::String),
    /// The stage reported a value that is not a finite number.
    NotFinite,
    /// The sample deadline was missed (real-time stages only).
    Overrun,
}

impl fmt::Display for StageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Link(m) => write!(f, "stage link: {m}"),
            Self::NotFinite => f.write_str("stage returned a non-finite reading"),
            Self::Overrun => f.write_str("sample deadline missed"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for StageError {}

/// A positioning stage, sampled every Ts.
///
/// Contract, per sample k: the runner calls [`Stage::read`] once (y_k, µm),
/// computes u_k, clamps it to the range of [`Stage::info`], then calls
/// [`Stage::write`] once; the stage MUST hold u_k until the next sample (zero
/// order hold). A simulated stage advances its time by Ts in `write`; a real
/// one returns at once and the caller paces the loop. Neither method blocks
/// longer than one sample. An error means the sample is lost: the caller stops
/// the run and keeps what it recorded.
pub trait Stage: Send {
    /// Fixed facts: name and safe actuator range.
    fn info(&self) -> StageInfo;

    /// The sensor reading y_k, µm.
    fn read(&mut self) -> Result<f64, StageError>;

    /// Applies u_k (already clamped), V, held until the next sample.
    fn write(&mut self, u_v: f64) -> Result<(), StageError>;

    /// Hits the stage with an external force pulse now (the lab's button):
    /// an output-equivalent displacement of `amplitude_um` for `duration_s`.
    /// Returns false if the stage cannot be hit (a real stage).
    fn hit(&mut self, amplitude_um: f64, duration_s: f64) -> bool {
        let _ = (amplitude_um, duration_s);
        false
    }
}

impl<S: Stage + ?Sized> Stage for Box<S> {
    fn info(&self) -> StageInfo {
        (**self).info()
    }
    fn read(&mut self) -> Result<f64, StageError> {
        (**self).read()
    }
    fn write(&mut self, u_v: f64) -> Result<(), StageError> {
        (**self).write(u_v)
    }
    fn hit(&mut self, amplitude_um: f64, duration_s: f64) -> bool {
        (**self).hit(amplitude_um, duration_s)
    }
}

/// Drives a stage open loop (no controller): for each u_k, reads y_k, then
/// applies u_k clamped to the stage's safe range, written back into `u` so
/// the caller keeps what was really applied. Returns the readings. Used by
/// identification (Sec. 2.3.2) and the lab's open-loop sweep (Fig. 1.2).
pub fn drive_open_loop(
    stage: &mut dyn Stage,
    u: &mut [f64],
) -> Result<alloc::vec::Vec<f64>, StageError> {
    let info = stage.info();
    let mut y = alloc::vec::Vec::with_capacity(u.len());
    for uk in u.iter_mut() {
        y.push(stage.read()?);
        *uk = uk.clamp(info.u_min_v, info.u_max_v);
        stage.write(*uk)?;
    }
    Ok(y)
}

/// Builds the stage a validated `[stage]` table describes, sampled every `ts`.
pub fn build(cfg: &StageConfig, ts: f64) -> Result<Box<dyn Stage>, ConfigError> {
    cfg.validate()?;
    Ok(match cfg.preset {
        Preset::Ps1h80 => Box::new(sim::SimStage::new(cfg, ts)?),
        Preset::Nominal => Box::new(nominal::NominalStage::new(cfg, ts)?),
    })
}
