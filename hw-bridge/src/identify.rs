//! `hw-bridge identify`.

use crate::BridgeError;

/// Options of `hw-bridge identify`.
#[derive(clap::Args, Debug)]
pub struct IdentifyArgs {}

/// Runs `hw-bridge identify`.
pub fn main(_args: IdentifyArgs) -> Result<(), BridgeError> {
    Err(BridgeError::Other("`identify` is not available yet".into()))
}
