//! Fractional PI^αD^β, (4.16)–(4.23). Not written yet: the registry entry refuses clearly.

use alloc::boxed::Box;

use super::{Controller, Design, LawInfo};
use crate::error::ConfigError;
use crate::params::ParamReader;

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "fopid",
    title: "Fractional PI^αD^β",
    equations: "(4.16)–(4.23)",
    params: &[],
    signals: &[],
    build,
};

fn build(
    _r: &mut ParamReader<'_>,
    _d: &mut Design<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    Err(super::not_yet("fopid"))
}
