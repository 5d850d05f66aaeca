//! `hw-bridge autotune`.

use crate::BridgeError;

/// Options of `hw-bridge autotune`.
#[derive(clap::Args, Debug)]
pub struct AutotuneArgs {}

/// Runs `hw-bridge autotune`.
pub fn main(_args: AutotuneArgs) -> Result<(), BridgeError> {
    Err(BridgeError::Other("`autotune` is not available yet".into()))
}
