//! Stage backends: what `--backend` names and how it is opened.
//!
//! - `sim` ([`sim`]): the experiment's own simulated stage (core's
//!   `stage::build`), the default everywhere.
//! - `serial:PATH` ([`serial`]): a DAQ microcontroller speaking the device
//!   protocol on a serial device (or `hw-bridge emulate-stage`'s
//!   pseudo-terminal), driven host-paced, one `Read`/`SetOutput` round trip
//!   a sample.
//!
//! Every backend is a `Box<dyn Stage>`: `runner::MeasuredLoop::with_stage` and the
//! real-time thread take any of them.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use piezolab_core::Experiment;
use piezolab_core::protocol::lab::StageFacts;
use piezolab_core::stage::{self, Stage, StageConfig, StageInfo, StageTiming};

use crate::BridgeError;

pub mod serial;
pub mod sim;

pub use serial::{SerialOptions, SerialStage};

/// The name the session, `run` and `serve` use for [`BackendSpec`].
pub use self::BackendSpec as Backend;

/// The stage a command drives (`--backend`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum BackendSpec {
    /// The simulated stage of the experiment's `[stage]` table (the
    /// default: `cargo xtask lab` works with nothing plugged in).
    #[default]
    Sim,
    /// A DAQ microcontroller on this serial device (the device protocol).
    Serial(PathBuf),
}

impl fmt::Display for BackendSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Sim => f.write_str("sim"),
            Self::Serial(p) => write!(f, "serial:{}", p.display()),
        }
    }
}

impl FromStr for BackendSpec {
    type Err = String;

    /// `sim` or `serial:PATH`.
    fn from_str(s: &str) -> Result<Self, String> {
        match s.split_once(':') {
            None if s == "sim" => Ok(Self::Sim),
            Some(("serial", path)) if !path.is_empty() => Ok(Self::Serial(PathBuf::from(path))),
            Some(("serial", _)) => Err("serial needs a device path: serial:PATH".into()),
            _ => Err("expected sim or serial:PATH".into()),
        }
    }
}

/// Parses `--backend` (clap's value parser): `sim` or `serial:PATH`.
pub fn parse_backend(s: &str) -> Result<BackendSpec, String> {
    s.parse()
}

/// Opens the stage `spec` names for the validated experiment `exp`:
/// `Sim` builds the file's simulated stage at the experiment's Ts; `Serial`
/// opens the device, checks its protocol version and configures it with
/// the experiment's Ts and limits ([`serial::stage_limits`]).
pub fn open(spec: &BackendSpec, exp: &Experiment) -> Result<Box<dyn Stage>, BridgeError> {
    match spec {
        BackendSpec::Sim => sim::open(exp),
        BackendSpec::Serial(path) => Ok(Box::new(SerialStage::open(
            path,
            exp,
            &SerialOptions::default(),
        )?)),
    }
}

/// The stage's limits as the lab shows them before any run (the `Welcome`
/// message): the default simulated stage's for `sim`; for `serial`, the
/// limits the backend configures for a default `[stage]` table
/// ([`serial::stage_limits`]), with `min_ts_s` 0 (the device's shortest
/// sample time is known only from a run's handshake; the device is not
/// opened here, so an emulator waiting for its host is left waiting).
pub fn facts(spec: &BackendSpec) -> Result<StageFacts, BridgeError> {
    let info = match spec {
        BackendSpec::Sim => stage::build(&StageConfig::default(), 5e-4)?.info(),
        BackendSpec::Serial(_) => StageInfo {
            timing: StageTiming::HostPaced { min_ts_s: 0.0 },
            ..serial::stage_limits(&StageConfig::default())
        },
    };
    Ok(StageFacts::from_info(&info))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// `--backend` takes `sim` and `serial:PATH` only, and prints back as given.
    #[test]
    fn backend_syntax() {
        assert_eq!(parse_backend("sim"), Ok(BackendSpec::Sim));
        assert_eq!(
            parse_backend("serial:/dev/ttyACM0"),
            Ok(BackendSpec::Serial("/dev/ttyACM0".into()))
        );
        for bad in ["", "sim:", "serial", "serial:", "Sim", "tcp:1.2.3.4"] {
            assert!(parse_backend(bad).is_err(), "{bad}");
        }
        for s in ["sim", "serial:/dev/pts/7"] {
            assert_eq!(parse_backend(s).unwrap().to_string(), s);
        }
    }
}
