//! The bridge's errors, mapped to exit statuses at the edge.
//!
//! Exit statuses: 0 success; 2 refused input (a bad experiment file, a bad
//! option value, an input file that cannot be read); 1 any other failure (an
//! output that cannot be written, a run that stopped early, a socket error).
//! Every error prints as ONE line on stderr, `hw-bridge: <where>: <why>`.

use piezolab_core::ConfigError;

/// The longest error line printed, characters: a key or value echoed from
/// the input is cut by core at 200 characters
/// ([`piezolab_core::error::MAX_ECHO_CHARS`]); this bounds the whole line.
pub const MAX_LINE_CHARS: usize = 1000;

/// Why a subcommand failed.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The input was refused (bad file, bad option): exit status 2.
    #[error("{0}")]
    Config(#[from] ConfigError),
    /// An input file could not be read: exit status 2.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What the OS said.
        source: std::io::Error,
    },
    /// An output (a CSV, stdout, a socket) could not be written: exit status 1.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// The file or stream.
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
            Self::Write { .. } | Self::Other(_) => 1,
        }
    }

    /// The message as one line (newlines of nested messages folded into
    /// "; "), safe for a terminal: any other control character escaped, and
    /// cut after [`MAX_LINE_CHARS`] characters.
    pub fn one_line(&self) -> String {
        let s = self.shortened();
        let folded = s
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join("; ");
        crate::input::cut(
            &piezolab_core::error::escape_controls(&folded),
            MAX_LINE_CHARS,
        )
    }

    /// The message with the echoed input cut, the reason whole: a refusal's
    /// key path is the input (a nested key of 10 000 characters is a path
    /// of 10 000 characters), so it is cut as core cuts every echo
    /// ([`piezolab_core::error::echo`]) before the reason that follows it;
    /// the line's own cut at [`MAX_LINE_CHARS`] then never reaches the
    /// reason of a refusal.
    fn shortened(&self) -> String {
        let s = self.to_string();
        if let Self::Config(e) = self
            && let Some(reason) = s.strip_prefix(e.path())
            && e.path().chars().count() > piezolab_core::error::MAX_ECHO_CHARS
        {
            return format!("{}{reason}", piezolab_core::error::echo(e.path()));
        }
        s
    }
}
