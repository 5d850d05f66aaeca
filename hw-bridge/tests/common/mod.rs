//! Helpers shared by the `hw-bridge` command-line tests: temp files, running
//! the binary, and the refusal contract (status 2, one line on stderr).
// Each test file uses its own subset.
#![allow(dead_code, clippy::unwrap_used)]

pub mod emulator;
pub mod lab;
pub mod serve;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_hw-bridge");

/// A fresh, empty folder under the system's temp folder.
pub fn tmpdir(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let d = std::env::temp_dir().join(format!(
        "hw-bridge-test-{}-{}-{name}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes `text` as `name` in a fresh folder and returns its path.
pub fn file(name: &str, text: &str) -> PathBuf {
    let p = tmpdir(name).join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `hw-bridge` with `args`.
pub fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

/// Runs and parses stdout as one line of JSON; asserts exit status 0.
pub fn json(args: &[&str]) -> serde_json::Value {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "not one line of JSON: {text}");
    serde_json::from_str(&text).unwrap()
}

/// Runs a refused command line: asserts exit status 2, nothing on stdout and
/// exactly one line on stderr starting `hw-bridge: `; returns that line.
pub fn refused(args: &[&str]) -> String {
    let out = run(args);
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(out.stdout.is_empty(), "stdout not empty");
    assert_eq!(err.lines().count(), 1, "not one line: {err:?}");
    assert!(err.ends_with('\n'));
    let line = err.trim_end().to_string();
    assert!(line.starts_with("hw-bridge: "), "{line}");
    line
}

/// The repository's `examples/` folder (the experiment format's examples).
pub fn examples_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")
}

/// The path of the example `name` in [`examples_dir`], as a string.
pub fn example(name: &str) -> String {
    examples_dir().join(name).display().to_string()
}

/// Every experiment file (`.toml`, `.json`) of [`examples_dir`], by name.
pub fn example_files() -> Vec<PathBuf> {
    let dir = examples_dir();
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml" || x == "json"))
        .collect();
    v.sort();
    v
}
