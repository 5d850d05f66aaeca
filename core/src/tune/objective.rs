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
    /// Every objective, in the order hosts list them.
    pub const ALL: [Self; 3] = [Self::Itae, Self::Rmste, Self::Maxte];

    /// The objective named `itae`, `rmste` or `maxte` (key `tune.objective`).
    pub fn parse(s: &str) -> Result<Self, ConfigError> {
        Self::parse_at(s, "tune.objective")
    }

    /// The objective named `s`, or a refusal under `path` (a host's own
    /// option name) listing every name: one wording for every host.
    pub fn parse_at(s: &str, path: &str) -> Result<Self, ConfigError> {
        Self::ALL
            .into_iter()
            .find(|o| o.name() == s)
            .ok_or_else(|| {
                let names: alloc::vec::Vec<&str> = Self::ALL.iter().map(|o| o.name()).collect();
                ConfigError::invalid(
                    path,
                    format!(
                        "unknown objective \"{s}\" (expected one of: {})",
                        names.join(", ")
                    ),
                )
            })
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
