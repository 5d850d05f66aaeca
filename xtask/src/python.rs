//! The Python package (`python/`, outside the workspace with its own lock
//! file): rustfmt and clippy of its crate (`--locked`), then a virtual
//! environment under the target folder (`python-venv/`, kept between runs),
//! `pip install "./python[test]"` (maturin's PEP 517 backend builds the
//! extension, `--locked` by `pyproject.toml`), and pytest over
//! `python/tests` (the golden digest, the API, sweeps and tuning on a
//! two-process Dask `LocalCluster`, the example notebook through nbclient).

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::{cargo, output, root, run, target_dir};

/// The interpreter that makes the virtual environment: `$PIEZOLAB_PYTHON`,
/// else `python3`.
fn python3() -> String {
    std::env::var("PIEZOLAB_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// The virtual environment's interpreter, the environment made if missing.
fn venv() -> Result<PathBuf, String> {
    let dir = target_dir().join("python-venv");
    let py = dir.join("bin").join("python");
    if py.exists() {
        return Ok(py);
    }
    let base = python3();
    if output(&base, &["--version"]).is_none() {
        return Err(format!(
            "{base} is not on PATH: the Python package's tests need CPython >= 3.9 \
             with venv (Debian: apt-get install python3-venv)"
        ));
    }
    if output(&base, &["-c", "import ensurepip, venv"]).is_none() {
        // Debian splits venv's pip bootstrap into its own package.
        eprintln!("{base} has no venv/ensurepip: installing Debian's python3-venv");
        crate::apt_get(&["update"])?;
        crate::apt_get(&["install", "-y", "python3-venv"])?;
    }
    let mut c = Command::new(&base);
    c.args(["-m", "venv"]).arg(&dir);
    run(c)?;
    Ok(py)
}

/// `python -m ARGS` in the virtual environment, at the repository root.
fn module(py: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(py);
    c.arg("-m").args(args).current_dir(root());
    // The crate's own `[profile.release]`; never the caller's RUSTFLAGS.
    c.env_remove("RUSTFLAGS");
    c
}

/// The step: the crate's checks, the install, the tests.
pub fn test() -> Result<(), String> {
    let manifest = root().join("python").join("Cargo.toml");
    let manifest = manifest.to_string_lossy();
    run(cargo(&[
        "fmt",
        "--manifest-path",
        &manifest,
        "--",
        "--check",
    ]))?;
    run(cargo(&[
        "clippy",
        "--manifest-path",
        &manifest,
        "--locked",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ]))?;
    let py = venv()?;
    run(module(
        &py,
        &[
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "./python[test]",
        ],
    ))?;
    run(module(&py, &["pytest", "-q", "python/tests"]))
}
