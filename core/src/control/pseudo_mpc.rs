//! Pseudo MPC, (2.62)–(2.94). Not written yet: the registry entry refuses clearly.

use alloc::boxed::Box;

use super::{Controller, Design, LawInfo};
use crate::error::ConfigError;
use crate::params::ParamReader;

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "pseudo-mpc",
    title: "Pseudo MPC",
    equations: "(2.62)–(2.94)",
    params: &[],
    signals: &[],
    build,
};

fn build(
    _r: &mut ParamReader<'_>,
    _d: &mut Design<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    Err(super::not_yet("pseudo-mpc"))
}
