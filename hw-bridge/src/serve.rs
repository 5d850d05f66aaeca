//! `hw-bridge serve`.

use crate::BridgeError;

/// Options of `hw-bridge serve`.
#[derive(clap::Args, Debug)]
pub struct ServeArgs {}

/// Runs `hw-bridge serve`.
pub fn main(_args: ServeArgs) -> Result<(), BridgeError> {
    Err(BridgeError::Other("`serve` is not available yet".into()))
}
