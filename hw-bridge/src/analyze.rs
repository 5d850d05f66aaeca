//! `hw-bridge analyze`.

use crate::BridgeError;

/// Options of `hw-bridge analyze`.
#[derive(clap::Args, Debug)]
pub struct AnalyzeArgs {}

/// Runs `hw-bridge analyze`.
pub fn main(_args: AnalyzeArgs) -> Result<(), BridgeError> {
    Err(BridgeError::Other("`analyze` is not available yet".into()))
}
