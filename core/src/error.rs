//! Errors and warnings of the core.
//!
//! A [`ConfigError`] refuses an experiment: it names the key (as a dotted path
//! such as `controller.lambda`), the value, what was allowed and, where the
//! limit comes from the thesis, the equation. A [`Warning`] reports a condition
//! that only a theorem's guarantee needs; the run goes on.

use alloc::string::String;
use core::fmt;

/// Why an experiment (or one of its parts) was refused.
#[derive(Clone, Debug, PartialEq)]
pub enum ConfigError {
    /// A key that the table does not know.
    UnknownKey {
        /// Dotted path of the key, e.g. `controller.lamda`.
        path: String,
        /// The keys this table accepts, comma separated.
        expected: String,
    },
    /// A value of the wrong type.
    WrongType {
        /// Dotted path of the key.
        path: String,
        /// What the key takes, e.g. "a number".
        expected: &'static str,
    },
    /// A number outside its allowed range.
    OutOfRange {
        /// Dotted path of the key.
        path: String,
        /// The refused value.
        value: f64,
        /// The allowed range, e.g. "(0, 1)".
        range: String,
        /// The thesis equation the range comes from, or "" if none.
        equation: &'static str,
    },
    /// A key that must be given.
    Missing {
        /// Dotted path of the key.
        path: String,
    },
    /// Any other refusal: the value is well typed and in range but not usable.
    Invalid {
        /// Dotted path of the key (or table) at fault.
        path: String,
        /// Why, in a few words, with the equation where there is one.
        reason: String,
    },
    /// The file could not be parsed at all (TOML or JSON syntax), or read.
    Syntax {
        /// Where: a file name, line and column, or a dotted path.
        path: String,
        /// The parser's message.
        reason: String,
    },
}

impl ConfigError {
    /// A refusal with a free-form reason.
    pub fn invalid(path: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            path: path.into(),
            reason: reason.into(),
        }
    }

    /// The dotted path of the key at fault.
    pub fn path(&self) -> &str {
        match self {
            Self::UnknownKey { path, .. }
            | Self::WrongType { path, .. }
            | Self::OutOfRange { path, .. }
            | Self::Missing { path }
            | Self::Invalid { path, .. }
            | Self::Syntax { path, .. } => path,
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UnknownKey { path, expected } => {
                write!(f, "{path}: unknown key (expected one of: {expected})")
            }
            Self::WrongType { path, expected } => {
                write!(f, "{path}: wrong type, expected {expected}")
            }
            Self::OutOfRange {
                path,
                value,
                range,
                equation,
            } => {
                // A huge or tiny value in scientific notation, not 155 digits.
                let a = value.abs();
                if a != 0.0 && !(1e-6..1e16).contains(&a) {
                    write!(f, "{path} = {value:e}: out of range, allowed {range}")?;
                } else {
                    write!(f, "{path} = {value}: out of range, allowed {range}")?;
                }
                if !equation.is_empty() {
                    write!(f, " {equation}")?;
                }
                Ok(())
            }
            Self::Missing { path } => write!(f, "{path}: missing, this key must be given"),
            Self::Invalid { path, reason } => write!(f, "{path}: {reason}"),
            Self::Syntax { path, reason } => write!(f, "{path}: {reason}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ConfigError {}

/// A condition that a theorem's guarantee needs but the run does not: reported
/// in `run --json`'s `warnings`, never a refusal.
#[derive(Clone, Debug, PartialEq)]
pub struct Warning {
    /// A stable short name, e.g. `ksw-window-empty`.
    pub code: &'static str,
    /// The dotted path of the key (or table) the condition is about, e.g.
    /// `controller.k_sw`: the lab shows the warning at that field, as it shows
    /// a [`ConfigError`] at [`ConfigError::path`].
    pub path: &'static str,
    /// The full message, with the numbers and the equation.
    pub message: String,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

/// `s` with its control characters escaped (`\n`, `\t`, `\u{1b}`, …) and
/// everything else kept: input echoed in a message can then neither break
/// the message's one line nor rewrite a terminal with an ESC sequence.
pub fn escape_controls(s: &str) -> String {
    if !s.chars().any(char::is_control) {
        return String::from(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// `s` escaped as by [`escape_controls`] and cut after [`MAX_ECHO_CHARS`]
/// characters ("…" marks the cut): what a refusal echoes of its input.
pub fn echo(s: &str) -> String {
    let s = escape_controls(s);
    match s.char_indices().nth(MAX_ECHO_CHARS) {
        Some((i, _)) => {
            let mut t = String::from(&s[..i]);
            t.push('…');
            t
        }
        None => s,
    }
}

/// The most characters of its input a refusal echoes (a key, a value, a
/// line); the rest is cut.
pub const MAX_ECHO_CHARS: usize = 200;

#[cfg(test)]
mod tests {
    use super::*;

    /// Control characters are escaped, the rest kept; long input is cut.
    #[test]
    fn echo_is_one_short_line() {
        assert_eq!(escape_controls("µm\u{1b}[2J\nx"), "µm\\u{1b}[2J\\nx");
        let e = echo(&"é".repeat(1000));
        assert_eq!(e.chars().count(), MAX_ECHO_CHARS + 1);
        assert!(e.ends_with('…'));
        assert_eq!(echo("short"), "short");
    }
}

#[cfg(all(test, feature = "text"))]
#[allow(clippy::unwrap_used)]
mod warning_tests {
    use crate::experiment::{Experiment, ExperimentFile};

    /// The path of every warning a law raises names its controller table or
    /// one of its parameters, so the lab can put the warning at that field.
    #[test]
    fn warning_paths_name_a_key_of_the_law() {
        // ppf-dsmc's defaults give the empty K_sw window (Table 3.1);
        // a tiny K_I makes DFISMC's error dynamics (4.49) fail the test;
        // an MPC with a large weight on u on a short horizon is unstable.
        let files = [
            "[controller]\nkind = \"ppf-dsmc\"\n",
            "[controller]\nkind = \"ppf-dsmc\"\nk_sw = 5.0\n",
        ];
        let mut seen = 0;
        for text in files {
            let x = Experiment::new(ExperimentFile::from_toml(text).unwrap()).unwrap();
            let law = crate::control::law(&x.controller_kind()).unwrap();
            for w in x.warnings() {
                seen += 1;
                let key = w.path.strip_prefix("controller").unwrap();
                let key = key.strip_prefix('.').unwrap_or(key);
                assert!(
                    key.is_empty() || law.params.iter().any(|p| p.name == key),
                    "{}: {} names no key of {}",
                    w.code,
                    w.path,
                    law.kind
                );
            }
        }
        assert!(seen > 0, "the files above raise warnings");
    }

    /// The K_sw window warnings are about k_sw itself.
    #[test]
    fn ksw_warnings_are_about_k_sw() {
        let x = Experiment::new(
            ExperimentFile::from_toml("[controller]\nkind = \"ppf-dsmc\"\n").unwrap(),
        )
        .unwrap();
        let w = x
            .warnings()
            .iter()
            .find(|w| w.code.starts_with("ksw-"))
            .unwrap();
        assert_eq!(w.path, "controller.k_sw");
    }
}
