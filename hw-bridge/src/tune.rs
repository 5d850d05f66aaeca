//! `hw-bridge tune`.

use crate::BridgeError;

/// Options of `hw-bridge tune`.
#[derive(clap::Args, Debug)]
pub struct TuneArgs {}

/// Runs `hw-bridge tune`.
pub fn main(_args: TuneArgs) -> Result<(), BridgeError> {
    Err(BridgeError::Other("`tune` is not available yet".into()))
}
