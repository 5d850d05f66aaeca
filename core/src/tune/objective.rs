//! What the swarm minimises.

use alloc::format;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::metrics::Metrics;

/// What the swarm minimises, computed from one run's [`Metrics`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// ITAE (4.25) over the whole run: the thesis's choice (Sec. 4.4.3).
    #[default]
    Itae,
    /// RMSTE (2.95) from `run.steady_state_from_s` on.
    Rmste,
    /// The maximum |e| from `run.steady_state_from_s` on.
    Maxte,
}

impl Objective {
    /// The objective named `itae`, `rmste` or `maxte`.
    pub fn parse(s: &str) -> Result<Self, ConfigError> {
        match s {
            "itae" => Ok(Self::Itae),
            "rmste" => Ok(Self::Rmste),
            "maxte" => Ok(Self::Maxte),
            _ => Err(ConfigError::invalid(
                "tune.objective",
                format!("unknown objective \"{s}\" (expected one of: itae, rmste, maxte)"),
            )),
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Itae => "itae",
            Self::Rmste => "rmste",
            Self::Maxte => "maxte",
        }
    }

    /// The cost of a run with these metrics.
    pub fn cost(self, m: &Metrics) -> f64 {
        match self {
            Self::Itae => m.itae,
            Self::Rmste => m.rmste_ss_um,
            Self::Maxte => m.maxte_ss_um,
        }
    }
}
