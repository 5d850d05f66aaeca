//! DISMC, (3.23)–(3.28). Not written yet: the registry entry refuses clearly.

use alloc::boxed::Box;

use super::{Controller, Design, LawInfo};
use crate::error::ConfigError;
use crate::params::ParamReader;

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "dismc",
    title: "DISMC",
    equations: "(3.23)–(3.28)",
    params: &[],
    signals: &[],
    build,
};

fn build(
    _r: &mut ParamReader<'_>,
    _d: &mut Design<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    Err(super::not_yet("dismc"))
}
