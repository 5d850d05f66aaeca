//! Hysteresis models of the simulated stage: Prandtl-Ishlinskii (1.2)–(1.5),
//! Bouc-Wen (1.8), Preisach (1.1), Maxwell slip (1.6)–(1.7).
//!
//! Contract of every model: input v is the actuator voltage (V, within
//! `[0, v_max]` in normal use), output H[v] is an "effective voltage" (V)
//! normalised so that the major loop 0 → v_max → 0 spans about [0, v_max]:
//! the stage's static gain stays in the mechanical part.

use super::HysteresisKind;
use crate::error::ConfigError;

pub mod bouc_wen;
pub mod maxwell_slip;
pub mod preisach;
pub mod prandtl_ishlinskii;

pub use bouc_wen::BoucWenParams;
pub use maxwell_slip::MaxwellSlipParams;
pub use preisach::PreisachParams;
pub use prandtl_ishlinskii::PiParams;

/// A hysteresis model with its state, chosen by [`HysteresisKind`].
#[derive(Clone, Debug)]
pub enum Hysteresis {
    /// H[v] = v.
    None,
}

impl Hysteresis {
    /// The model of `kind` with parameters from the stage table, for inputs in `[0, v_max]`.
    pub fn new(kind: HysteresisKind, stage: &super::StageConfig, v_max: f64) -> Result<Self, ConfigError> {
        let _ = (stage, v_max);
        match kind {
            HysteresisKind::None => Ok(Self::None),
            _ => Err(ConfigError::invalid("stage.hysteresis", "this hysteresis model is not available yet")),
        }
    }

    /// Advances the model to input `v` (V) and returns H[v] (V).
    #[inline]
    pub fn update(&mut self, v: f64) -> f64 {
        match self {
            Self::None => v,
        }
    }

    /// Back to the virgin state (before the initial loading curve).
    pub fn reset(&mut self) {}
}
