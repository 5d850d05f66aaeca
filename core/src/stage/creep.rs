//! Creep of the piezo stack (Sec. 1.2.2).

use serde::{Deserialize, Serialize};

/// Parameters of the creep model (a `[stage.creep_model]` table).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CreepParams {}
