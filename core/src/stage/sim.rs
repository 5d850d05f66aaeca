//! The simulated PS1H80-030U stage (Sec. 2.3.1). PLACEHOLDER: for now the
//! nominal model (2.2) with sensor noise; the physical chain replaces it.

use super::{Stage, StageConfig, StageError, StageInfo};
use crate::error::ConfigError;

/// The simulated stage of the `ps1h80` preset.
#[derive(Clone, Debug)]
pub struct SimStage {
    inner: super::nominal::NominalStage,
}

impl SimStage {
    /// Builds the stage of `cfg` at rest, sampled every `ts`.
    pub fn new(cfg: &StageConfig, ts: f64) -> Result<Self, ConfigError> {
        let mut c = cfg.clone();
        c.hysteresis = None;
        c.creep = None;
        c.noise_um = Some(cfg.noise_um.unwrap_or(0.003));
        c.u_min_v = Some(cfg.u_min_v.unwrap_or(0.0));
        c.u_max_v = Some(cfg.u_max_v.unwrap_or(65.0));
        Ok(Self {
            inner: super::nominal::NominalStage::new(&c, ts)?,
        })
    }
}

impl Stage for SimStage {
    fn info(&self) -> StageInfo {
        StageInfo {
            name: "sim:ps1h80",
            ..self.inner.info()
        }
    }
    fn read(&mut self) -> Result<f64, StageError> {
        self.inner.read()
    }
    fn write(&mut self, u_v: f64) -> Result<(), StageError> {
        self.inner.write(u_v)
    }
    fn hit(&mut self, amplitude_um: f64, duration_s: f64) -> bool {
        self.inner.hit(amplitude_um, duration_s)
    }
}
