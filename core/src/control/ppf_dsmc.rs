//! PPF-DSMC, (3.47)–(3.74). Not written yet: the registry entry refuses clearly.

use alloc::boxed::Box;

use super::{Controller, Design, LawInfo};
use crate::error::ConfigError;
use crate::params::ParamReader;

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "ppf-dsmc",
    title: "PPF-DSMC",
    equations: "(3.47)–(3.74)",
    params: &[],
    signals: &[],
    build,
};

fn build(
    _r: &mut ParamReader<'_>,
    _d: &mut Design<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    Err(super::not_yet("ppf-dsmc"))
}
