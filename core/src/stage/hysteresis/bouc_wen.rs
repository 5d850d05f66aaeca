//! Bouc-Wen (1.8) hysteresis model.

use serde::{Deserialize, Serialize};

/// Parameters of the Bouc-Wen (1.8) model (a `[stage.bouc_wen]` table).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoucWenParams {}
