//! Preisach (1.1) hysteresis model.

use serde::{Deserialize, Serialize};

/// Parameters of the Preisach (1.1) model (a `[stage.preisach]` table).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PreisachParams {}
