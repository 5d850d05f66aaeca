//! `hw-bridge run`.

use crate::BridgeError;

/// Options of `hw-bridge run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {}

/// Runs `hw-bridge run`.
pub fn main(_args: RunArgs) -> Result<(), BridgeError> {
    Err(BridgeError::Other("`run` is not available yet".into()))
}
