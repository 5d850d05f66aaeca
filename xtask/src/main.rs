//! piezolab's build and test steps (the cargo-xtask pattern; `cargo xtask`
//! is an alias in `.cargo/config.toml`).
//!
//! - `cargo xtask test`: every test, in order, stopping at the first failure:
//!   install what is missing, rustfmt, clippy, the native tests, the no_std
//!   and wasm checks of the core, the benchmarks in smoke mode, the wasm build
//!   and the browser tests, then the core on an emulated Cortex-M7 under
//!   QEMU (the golden digest; every law's digest and instructions per step),
//!   then the Python package (`python/`: pip install, pytest).
//!   `--quick` skips the wasm build, the browser, QEMU and Python.
//! - `cargo xtask lab`: builds the wasm (release) and serves the lab with
//!   `hw-bridge serve` (release, built with cargo's progress shown; `--debug`
//!   serves the debug build the tests made).
//! - `cargo xtask web`: only the wasm build and the browser tests.
//! - `cargo xtask firmware`: only the core on the emulated Cortex-M7 and
//!   the NUCLEO-H743ZI2 firmware's build.
//! - `cargo xtask python`: only the Python package's step.
//! - `cargo xtask setup`: only the install step (what `test` does first).
//!
//! Never sets RUSTFLAGS: it would replace `.cargo/config.toml`'s rustflags
//! (the `web_sys_unstable_apis` cfg), and a value inherited from the caller
//! is removed for the same reason.
//!
//! One helper each, here, for every module: [`cargo`] (without RUSTFLAGS),
//! [`run`], [`output`], [`root`], [`target_dir`] and the `ensure_*`
//! installs; `web` and `firmware` hold only their own steps.
mod firmware;
mod python;
mod web;

use std::borrow::BorrowMut;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Instant;

/// The compilation targets the checks need.
const TARGETS: [&str; 2] = ["wasm32-unknown-unknown", "thumbv7em-none-eabihf"];

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    if std::env::var_os("RUSTFLAGS").is_some() {
        eprintln!(
            "xtask: note: ignoring RUSTFLAGS from the environment (it would replace the \
             rustflags of .cargo/config.toml)"
        );
    }
    let result = match args.as_slice() {
        ["test"] => test(false),
        ["test", "--quick"] => test(true),
        ["setup"] => run_steps(&setup_steps(false)),
        ["web"] => {
            let mut steps = setup_steps(false);
            steps.extend(web_steps());
            run_steps(&steps)
        }
        ["firmware"] => {
            let mut steps = vec![step("rustup targets and components", ensure_targets)];
            steps.extend(firmware_steps());
            run_steps(&steps)
        }
        ["python"] => run_steps(&[step("the Python package", python::test)]),
        ["lab", rest @ ..] => lab(rest),
        ["fuzz", rest @ ..] => fuzz(rest),
        _ => {
            eprintln!(
                "usage: cargo xtask test [--quick]   every test (--quick: no wasm build, no browser)\n\
                 \x20      cargo xtask lab [--debug] [--port N]   build the wasm and serve the lab (--debug: the tests' bridge build)\n\
                 \x20      cargo xtask web              only the wasm build and the browser tests\n\
                 \x20      cargo xtask firmware         only the core under QEMU (Cortex-M7), the board firmware's build\n\
                 \x20      cargo xtask python           only the Python package: pip install ./python[test], pytest\n\
                 \x20      cargo xtask fuzz [ARGS]      the fuzz target, 10^6 cases (ARGS: piezolab-fuzz's, e.g. --seed 2)\n\
                 \x20      cargo xtask setup            install the targets and tools the tests need"
            );
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("\nxtask: FAILED: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The repository root (the parent of this crate's folder).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// The cargo target folder: `$CARGO_TARGET_DIR`, else `target/` at the root.
fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target"))
}

/// `cargo` (the one running us), at the repository root, without RUSTFLAGS.
fn cargo(args: &[&str]) -> Command {
    let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    c.args(args).current_dir(root()).env_remove("RUSTFLAGS");
    c
}

/// A command as a user would type it (`cargo fmt --all`).
fn shown(cmd: &Command) -> String {
    let prog = Path::new(cmd.get_program());
    let mut s = prog
        .file_name()
        .unwrap_or(prog.as_os_str())
        .to_string_lossy()
        .into_owned();
    for a in cmd.get_args() {
        s.push(' ');
        s.push_str(&a.to_string_lossy());
    }
    s
}

/// Runs a command (owned, or borrowed from a builder chain) with inherited
/// stdio; an error names it.
fn run(mut cmd: impl BorrowMut<Command>) -> Result<(), String> {
    let cmd = cmd.borrow_mut();
    let shown = shown(cmd);
    eprintln!("$ {shown}");
    let status = cmd
        .status()
        .map_err(|e| format!("could not start {shown}: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("{shown} exited with {status}"))
    }
}

/// A command's trimmed stdout, or None if it cannot run or fails.
fn output(cmd: &str, args: &[&str]) -> Option<String> {
    let o = Command::new(cmd).args(args).output().ok()?;
    o.status
        .success()
        .then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// One step of the test command.
struct Step {
    name: &'static str,
    action: Box<dyn Fn() -> Result<(), String>>,
}

fn step(name: &'static str, action: impl Fn() -> Result<(), String> + 'static) -> Step {
    Step {
        name,
        action: Box::new(action),
    }
}

/// A cargo invocation as a step.
fn cargo_step(name: &'static str, args: &'static [&'static str]) -> Step {
    step(name, move || run(cargo(args)))
}

/// Runs the steps in order with a header and the time of each, stopping at
/// the first failure; prints a summary table.
fn run_steps(steps: &[Step]) -> Result<(), String> {
    let start = Instant::now();
    let mut done: Vec<(&str, f64)> = Vec::new();
    for (i, s) in steps.iter().enumerate() {
        eprintln!("\n==> [{}/{}] {}", i + 1, steps.len(), s.name);
        let t = Instant::now();
        let r = (s.action)();
        let secs = t.elapsed().as_secs_f64();
        if let Err(e) = r {
            summary(&done, start.elapsed().as_secs_f64());
            return Err(format!("step \"{}\" after {secs:.1} s: {e}", s.name));
        }
        eprintln!("--> {} ok ({secs:.1} s)", s.name);
        done.push((s.name, secs));
    }
    summary(&done, start.elapsed().as_secs_f64());
    eprintln!("xtask: all {} steps passed", steps.len());
    Ok(())
}

fn summary(done: &[(&str, f64)], total: f64) {
    eprintln!("\nxtask: step times");
    for (name, secs) in done {
        eprintln!("  {secs:>8.1} s  {name}");
    }
    eprintln!("  {total:>8.1} s  total");
}

/// `cargo xtask fuzz [ARGS]`: the in-process fuzz target (fuzz/), 10⁶ cases
/// unless ARGS say otherwise; it reports cases per second per subcommand.
fn fuzz(rest: &[&str]) -> Result<(), String> {
    let mut cmd = cargo(&["run", "--profile", "fuzz", "-p", "piezolab-fuzz", "--"]);
    if rest.is_empty() {
        cmd.args(["--cases", "1000000"]);
    }
    cmd.args(rest);
    run(cmd)
}

/// `cargo xtask test [--quick]`.
fn test(quick: bool) -> Result<(), String> {
    let mut steps = setup_steps(quick);
    steps.extend([
        cargo_step("rustfmt", &["fmt", "--all", "--", "--check"]),
        cargo_step(
            "clippy",
            &[
                "clippy",
                "--workspace",
                "--all-targets",
                "--",
                "-D",
                "warnings",
            ],
        ),
        cargo_step("native tests", &["test", "--workspace"]),
        step("the lab's unit tests (node --test)", node_unit_tests),
        cargo_step(
            "core and the device library on thumbv7em (no_std)",
            &[
                "check",
                "-p",
                "piezolab-core",
                "-p",
                "piezolab-device-side",
                "--no-default-features",
                "--target",
                "thumbv7em-none-eabihf",
            ],
        ),
        cargo_step(
            "the board firmware's library on thumbv7em (no_std, core reading files)",
            &[
                "check",
                "-p",
                "piezolab-firmware",
                "--target",
                "thumbv7em-none-eabihf",
            ],
        ),
        cargo_step(
            "core on wasm32",
            &[
                "check",
                "-p",
                "piezolab-core",
                "--target",
                "wasm32-unknown-unknown",
            ],
        ),
        cargo_step(
            "benchmarks (smoke)",
            &["bench", "-p", "piezolab-core", "--", "--test"],
        ),
        cargo_step(
            "fuzz slice: run, identify, tune, analyze, autotune in-process (60 s)",
            &[
                "run",
                "--profile",
                "fuzz",
                "-p",
                "piezolab-fuzz",
                "--",
                "--seconds",
                "60",
            ],
        ),
    ]);
    if !quick {
        steps.extend(web_steps());
        steps.extend(firmware_steps());
        steps.push(step(
            "the Python package: pip install ./python[test], pytest (Dask, the notebook)",
            python::test,
        ));
    }
    run_steps(&steps)
}

/// The lab's JavaScript unit tests: `node --test` over `tests/unit/*.test.mjs`
/// (the pure functions of `www/js`, no browser, no wasm).
fn node_unit_tests() -> Result<(), String> {
    let dir = root().join("tests").join("unit");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| format!("{}: {e}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".test.mjs"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!("no *.test.mjs in {}", dir.display()));
    }
    let mut c = Command::new("node");
    c.arg("--test").args(&files).current_dir(root());
    run(c)
}

/// The wasm build (release, as the lab serves it) and the browser tests.
fn web_steps() -> [Step; 2] {
    [
        step("wasm build (release)", || web::build(true)),
        step("browser tests", web::test),
    ]
}

/// The core on an emulated Cortex-M7 under QEMU (`hw-bridge/firmware-qemu`)
/// and the board firmware's build (`hw-bridge/firmware-stm32`).
fn firmware_steps() -> [Step; 3] {
    [
        step(
            "core on Cortex-M7 under QEMU (golden digest)",
            firmware::golden,
        ),
        step(
            "every law on Cortex-M7 under QEMU (digests, instructions per step)",
            firmware::laws,
        ),
        step("firmware for the NUCLEO-H743ZI2 builds", firmware::stm32),
    ]
}

/// What the tests need installed: the rustup targets, and for the browser
/// steps the pinned wasm-bindgen CLI, npm and Debian's Chromium.
fn setup_steps(quick: bool) -> Vec<Step> {
    let mut steps = vec![step("rustup targets and components", ensure_targets)];
    if !quick {
        steps.push(step("wasm-bindgen CLI", ensure_wasm_bindgen));
        steps.push(step("npm", ensure_npm));
        steps.push(step("chromium and chromedriver", ensure_chromium));
    }
    steps
}

/// The rustup targets of [`TARGETS`] and the rustfmt and clippy components.
fn ensure_targets() -> Result<(), String> {
    for (tool, component) in [("fmt", "rustfmt"), ("clippy", "clippy")] {
        if output("cargo", &[tool, "--version"]).is_none() {
            let mut c = Command::new("rustup");
            c.args(["component", "add", component]);
            run(c)?;
        }
    }
    let installed = output("rustup", &["target", "list", "--installed"]).unwrap_or_default();
    let missing: Vec<&str> = TARGETS
        .into_iter()
        .filter(|t| !installed.lines().any(|l| l.trim() == *t))
        .collect();
    if missing.is_empty() {
        eprintln!("installed: {}", TARGETS.join(", "));
        return Ok(());
    }
    let mut c = Command::new("rustup");
    c.args(["target", "add"]).args(&missing);
    run(c)
}

/// The wasm-bindgen version the workspace resolved (Cargo.lock), else the
/// `=X.Y.Z` pin of Cargo.toml: the CLI must match it exactly.
fn wasm_bindgen_version() -> Result<String, String> {
    let lock = std::fs::read_to_string(root().join("Cargo.lock")).unwrap_or_default();
    let mut lines = lock.lines();
    while let Some(l) = lines.next() {
        if l.trim() == "name = \"wasm-bindgen\""
            && let Some(v) = lines
                .next()
                .and_then(|v| v.trim().strip_prefix("version = \""))
                .and_then(|v| v.strip_suffix('"'))
        {
            return Ok(v.to_string());
        }
    }
    let toml = std::fs::read_to_string(root().join("Cargo.toml"))
        .map_err(|e| format!("Cargo.toml: {e}"))?;
    toml.lines()
        .find_map(|l| {
            l.trim()
                .strip_prefix("wasm-bindgen = \"=")
                .and_then(|v| v.strip_suffix('"'))
        })
        .map(str::to_string)
        .ok_or_else(|| "no wasm-bindgen version in Cargo.lock or Cargo.toml".into())
}

/// The wasm-bindgen CLI of the crate's exact version, installed when missing.
fn ensure_wasm_bindgen() -> Result<(), String> {
    let want = wasm_bindgen_version()?;
    let have = output("wasm-bindgen", &["--version"]);
    if have.as_deref() == Some(format!("wasm-bindgen {want}").as_str()) {
        eprintln!("installed: wasm-bindgen {want}");
        return Ok(());
    }
    eprintln!(
        "wasm-bindgen CLI is {}, the crate is {want}: installing (a few minutes)",
        have.as_deref().unwrap_or("missing")
    );
    // Not --locked: the CLI's lock file names a dependency release that the
    // registry may not carry (TOOLCHAIN.md); the exact version is the pin.
    run(cargo(&["install", "wasm-bindgen-cli", "--version", &want]))
}

/// npm on PATH (the lab's build and the browser tests need it).
fn ensure_npm() -> Result<(), String> {
    match output("npm", &["--version"]) {
        Some(v) => {
            eprintln!("installed: npm {v}");
            Ok(())
        }
        None => Err("npm is not on PATH: the lab's build needs Node.js and npm \
                     (uPlot, binaryen and playwright-core come from npm)"
            .into()),
    }
}

/// `apt-get` as root (directly, or through `sudo -n`), non-interactive.
fn apt_get(args: &[&str]) -> Result<(), String> {
    let is_root = output("id", &["-u"]).as_deref() == Some("0");
    let mut c = if is_root {
        Command::new("apt-get")
    } else {
        let mut c = Command::new("sudo");
        c.args(["-n", "apt-get"]);
        c
    };
    c.args(args).env("DEBIAN_FRONTEND", "noninteractive");
    run(c)
}

/// Chromium and chromedriver from Debian, installed when missing.
fn ensure_chromium() -> Result<(), String> {
    let have = |p: &str| Path::new(p).exists();
    if have("/usr/bin/chromium") && have("/usr/bin/chromedriver") {
        eprintln!("installed: /usr/bin/chromium, /usr/bin/chromedriver");
        return Ok(());
    }
    apt_get(&["update"])?;
    apt_get(&["install", "-y", "chromium", "chromium-driver"])
}

/// `cargo xtask lab [--debug] [--port N] [--www DIR]`: the release wasm,
/// then `hw-bridge serve` with the given options. The bridge is built in
/// its own step with cargo's progress on screen (the release build, LTO,
/// takes minutes the first time); `--debug` serves the debug build instead,
/// the one `cargo xtask test` built, so a clone where the tests just passed
/// serves in seconds.
fn lab(rest: &[&str]) -> Result<(), String> {
    let debug = rest.contains(&"--debug");
    let rest: Vec<&str> = rest.iter().copied().filter(|a| *a != "--debug").collect();
    let profile = if debug { "debug" } else { "release" };
    let bin = target_dir().join(profile).join("hw-bridge");
    let first = !bin.exists();
    run_steps(&[
        step("rustup targets and components", ensure_targets),
        step("wasm-bindgen CLI", ensure_wasm_bindgen),
        step("npm", ensure_npm),
        step("wasm build (release)", || web::build(true)),
        step("hw-bridge (the lab's server)", move || {
            if first && !debug {
                eprintln!(
                    "xtask: building hw-bridge in release (LTO): a few minutes the first time, \
                     seconds after; `cargo xtask lab --debug` serves the debug build the tests made"
                );
            }
            let mut args = vec!["build", "-p", "piezolab-hw-bridge", "--bin", "hw-bridge"];
            if !debug {
                args.push("--release");
            }
            run(cargo(&args))
        }),
    ])?;
    let mut c = Command::new(&bin);
    c.arg("serve").args(&rest).current_dir(root());
    run(c)
}
