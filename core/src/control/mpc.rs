//! NMSS MPC, (2.24)–(2.42). Not written yet: the registry entry refuses clearly.

use alloc::boxed::Box;

use super::{Controller, Design, LawInfo};
use crate::error::ConfigError;
use crate::params::ParamReader;

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "mpc",
    title: "NMSS MPC",
    equations: "(2.24)–(2.42)",
    params: &[],
    signals: &[],
    build,
};

fn build(
    _r: &mut ParamReader<'_>,
    _d: &mut Design<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    Err(super::not_yet("mpc"))
}
