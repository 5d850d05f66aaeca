//! The bridge's errors, mapped to exit statuses at the edge.

use piezolab_core::ConfigError;

/// Why a subcommand failed.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The input was refused (bad file, bad option): exit status 2.
    #[error("{0}")]
    Config(#[from] ConfigError),
    /// A file could not be read or written: exit status 2 for inputs.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the OS said.
        source: std::io::Error,
    },
    /// Anything else: exit status 1.
    #[error("{0}")]
    Other(String),
}

impl BridgeError {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Config(_) | Self::Io { .. } => 2,
            Self::Other(_) => 1,
        }
    }
}
