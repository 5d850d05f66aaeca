//! Maxwell slip (1.6)–(1.7) hysteresis model.

use serde::{Deserialize, Serialize};

/// Parameters of the Maxwell slip (1.6)–(1.7) model (a `[stage.maxwell_slip]` table).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaxwellSlipParams {}
