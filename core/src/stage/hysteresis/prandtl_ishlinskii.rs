//! Prandtl-Ishlinskii (1.2)–(1.5) hysteresis model.

use serde::{Deserialize, Serialize};

/// Parameters of the Prandtl-Ishlinskii (1.2)–(1.5) model (a `[stage.prandtl_ishlinskii]` table).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PiParams {}
