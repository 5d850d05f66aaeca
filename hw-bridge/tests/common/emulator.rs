//! A running `hw-bridge emulate-stage` (a DAQ microcontroller on a
//! pseudo-terminal), for the tests that use the `serial:` backend.
#![allow(dead_code, clippy::unwrap_used)]

use std::io::{BufRead, BufReader, Read};
use std::path::PathBuf;
use std::process::{Child, ChildStderr, Command, Stdio};

use super::BIN;

/// A running `emulate-stage`: killed and reaped on drop.
pub struct Emulator {
    pub child: Child,
    /// The pseudo-terminal it serves, from its first stdout line.
    pub path: PathBuf,
    stderr: Option<ChildStderr>,
}

impl Emulator {
    /// Starts `hw-bridge emulate-stage ARGS`, its stderr kept for
    /// [`Emulator::wait`].
    pub fn start(args: &[&str]) -> Self {
        Self::spawn(args, Stdio::piped())
    }

    /// The same with stderr discarded: for an emulator that lives long
    /// (`--stay`) and whose log nobody reads, which must not fill a pipe.
    pub fn quiet(args: &[&str]) -> Self {
        Self::spawn(args, Stdio::null())
    }

    fn spawn(args: &[&str], stderr: Stdio) -> Self {
        let mut child = Command::new(BIN)
            .arg("emulate-stage")
            .args(args)
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let stderr = child.stderr.take();
        let path = PathBuf::from(line.trim_end());
        Self {
            child,
            path,
            stderr,
        }
    }

    /// The `--backend` of a bridge that drives it: `serial:PATH`.
    pub fn backend(&self) -> String {
        format!("serial:{}", self.path.display())
    }

    /// Waits for the process to end by itself; returns its status code and
    /// stderr (empty for a [`Emulator::quiet`] one).
    pub fn wait(mut self) -> (Option<i32>, String) {
        let status = self.child.wait().unwrap();
        let mut err = String::new();
        if let Some(mut e) = self.stderr.take() {
            e.read_to_string(&mut err).unwrap();
        }
        (status.code(), err)
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
