//! The core on an emulated Cortex-M7: the firmware crate
//! `hw-bridge/firmware-qemu` (outside the workspace: its own target,
//! rustflags and lock file) built in release and run under QEMU's
//! `mps2-an500` with semihosting.
//!
//! - [`golden`]: its `golden` binary runs `tests/golden/experiment.toml`
//!   (built in code) and prints its digest, which must be
//!   `tests/golden/digest.txt`: the same bits as natively and in wasm.
//! - [`laws`]: its `steps` binary runs every law's default experiment and
//!   prints the instructions per control step (QEMU `-icount`) with each
//!   run's digest, which must be `hw-bridge run`'s of the same experiment.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How long one emulated run may take (it takes a few seconds).
const RUN_TIMEOUT: Duration = Duration::from_secs(120);

/// The firmware crate's folder.
fn crate_dir() -> PathBuf {
    crate::root().join("hw-bridge").join("firmware-qemu")
}

/// `cargo` in the firmware's folder, so that its `.cargo/config.toml`
/// (target, rustflags, QEMU runner) applies.
fn cargo(args: &[&str]) -> Command {
    let mut c = crate::cargo(args);
    c.current_dir(crate_dir());
    c
}

/// Debian's `qemu-system-arm`, installed if missing.
fn ensure_qemu() -> Result<(), String> {
    if let Some(v) = crate::output("qemu-system-arm", &["--version"]) {
        eprintln!("installed: {}", v.lines().next().unwrap_or_default());
        return Ok(());
    }
    crate::apt_get(&["update"])?;
    crate::apt_get(&["install", "-y", "qemu-system-arm"])
}

/// Installs QEMU, builds the firmware (release) and runs `bin` under QEMU
/// (`cargo run`: the crate's runner), echoing and returning its stdout.
/// Fails on a non-zero exit or after [`RUN_TIMEOUT`].
fn build_and_run(bin: &str) -> Result<String, String> {
    ensure_qemu()?;
    // Not a workspace member: the rustfmt step's `cargo fmt --all` does not see it.
    crate::run(cargo(&["fmt", "--", "--check"]))?;
    crate::run(cargo(&["build", "--release"]))?;
    let mut cmd = cargo(&["run", "--release", "--quiet", "--bin", bin]);
    let shown = crate::shown(&cmd);
    eprintln!("$ {shown}");
    // cargo execs the runner, so the child is QEMU itself: killing it on
    // a timeout leaves nothing behind.
    // No stdin: `-nographic` would otherwise put a terminal into raw mode.
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| format!("could not start {shown}: {e}"))?;
    let mut stdout = child.stdout.take().ok_or("no stdout pipe")?;
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        stdout.read_to_string(&mut s).map(|_| s)
    });
    let start = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) if start.elapsed() > RUN_TIMEOUT => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(format!(
                    "{shown} did not finish in {} s (killed)",
                    RUN_TIMEOUT.as_secs()
                ));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Err(format!("{shown}: {e}")),
        }
    };
    let out = reader
        .join()
        .map_err(|_| "the stdout reader panicked".to_string())?
        .map_err(|e| format!("reading the output of {shown}: {e}"))?;
    eprint!("{out}");
    if !status.success() {
        return Err(format!("{shown} exited with {status}"));
    }
    eprintln!("({bin} ran in {:.1} s)", start.elapsed().as_secs_f64());
    Ok(out)
}

/// The golden digest: the first word of the first line of
/// `tests/golden/digest.txt` that is not a comment.
fn golden_digest() -> Result<String, String> {
    let path = crate::root()
        .join("tests")
        .join("golden")
        .join("digest.txt");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    text.lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .and_then(|l| l.split_whitespace().next())
        .map(str::to_string)
        .ok_or_else(|| format!("{}: no digest in it", path.display()))
}

/// The step "core on Cortex-M7 under QEMU (golden digest)".
pub fn golden() -> Result<(), String> {
    let out = build_and_run("golden")?;
    let got = out
        .lines()
        .find_map(|l| l.trim().strip_prefix("digest: "))
        .map(str::trim)
        .ok_or("the firmware printed no \"digest: \" line")?;
    let want = golden_digest()?;
    if got != want {
        return Err(format!(
            "the golden experiment's digest on the emulated Cortex-M7 is {got}, \
             tests/golden/digest.txt says {want}"
        ));
    }
    eprintln!("digest {got} = tests/golden/digest.txt");
    Ok(())
}

/// One row of the `steps` table: the law, its memory N if set, the digest.
struct Row {
    kind: String,
    memory: Option<String>,
    digest: String,
}

/// The table rows of the `steps` output: `law [N=n] numbers… digest`.
fn rows(out: &str) -> Vec<Row> {
    let is_digest = |t: &str| t.len() == 16 && t.bytes().all(|b| b.is_ascii_hexdigit());
    out.lines()
        .filter_map(|l| {
            let toks: Vec<&str> = l.split_whitespace().collect();
            let digest = toks.iter().skip(1).find(|t| is_digest(t))?;
            let memory = toks
                .get(1)
                .and_then(|t| t.strip_prefix("N="))
                .map(str::to_string);
            Some(Row {
                kind: toks.first()?.to_string(),
                memory,
                digest: digest.to_string(),
            })
        })
        .collect()
}

/// `hw-bridge run FILE --json`'s digest for `[controller] kind = …`
/// (and `memory = N`), every other key at its default.
fn native_digest(bridge: &Path, dir: &Path, row: &Row) -> Result<String, String> {
    let name = match &row.memory {
        Some(n) => format!("{}-{n}.toml", row.kind),
        None => format!("{}.toml", row.kind),
    };
    let file = dir.join(name);
    let mut text = format!("[controller]\nkind = \"{}\"\n", row.kind);
    if let Some(n) = &row.memory {
        text.push_str(&format!("memory = {n}\n"));
    }
    std::fs::write(&file, text).map_err(|e| format!("{}: {e}", file.display()))?;
    let o = Command::new(bridge)
        .arg("run")
        .arg(&file)
        .arg("--json")
        .output()
        .map_err(|e| format!("could not start {}: {e}", bridge.display()))?;
    let json = String::from_utf8_lossy(&o.stdout);
    // The summary is one JSON object whose only "digest" key is the run's.
    json.split("\"digest\"")
        .nth(1)
        .and_then(|rest| rest.split('"').nth(1))
        .map(str::to_string)
        .ok_or_else(|| {
            format!(
                "hw-bridge run {} --json printed no digest (exit {}): {}",
                file.display(),
                o.status,
                String::from_utf8_lossy(&o.stderr).trim()
            )
        })
}

/// The step "every law on Cortex-M7 under QEMU (digests, instructions per
/// step)": the `steps` table, and each run's digest against `hw-bridge
/// run` of the same experiment on this machine.
pub fn laws() -> Result<(), String> {
    let out = build_and_run("steps")?;
    let rows = rows(&out);
    let runs: usize = out
        .lines()
        .find_map(|l| l.trim().strip_prefix("runs: "))
        .and_then(|n| n.trim().parse().ok())
        .ok_or("the firmware printed no \"runs: \" line")?;
    if rows.is_empty() || rows.len() != runs {
        return Err(format!(
            "the firmware ran {runs} experiments but printed {} table rows",
            rows.len()
        ));
    }
    crate::run(crate::cargo(&["build", "-p", "piezolab-hw-bridge"]))?;
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate::root().join("target"));
    let bridge = target.join("debug").join("hw-bridge");
    let dir = std::env::temp_dir().join(format!("piezolab-firmware-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut bad = Vec::new();
    for row in &rows {
        let native = native_digest(&bridge, &dir, row);
        let label = match &row.memory {
            Some(n) => format!("{} memory={n}", row.kind),
            None => row.kind.clone(),
        };
        match native {
            Ok(n) if n == row.digest => eprintln!("{label:<18} {n} = native"),
            Ok(n) => bad.push(format!("{label}: Cortex-M7 {}, native {n}", row.digest)),
            Err(e) => bad.push(e),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    if bad.is_empty() {
        eprintln!(
            "{} runs: the same digest on the emulated Cortex-M7 and natively",
            rows.len()
        );
        Ok(())
    } else {
        Err(format!("digests differ: {}", bad.join("; ")))
    }
}
