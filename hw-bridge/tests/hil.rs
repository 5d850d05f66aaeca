//! Hardware in the loop: `hw-bridge` against a real piezolab board (the
//! NUCLEO-H743ZI2 firmware of `hw-bridge/firmware-stm32`) on its CDC-ACM
//! port, in DAQ mode. Runs only when `PIEZOLAB_HIL_SERIAL` names the
//! board's serial device (e.g. `/dev/ttyACM0`); otherwise each test says
//! it skipped and passes. With a stage behind the board, the experiments
//! here move it by a few µm at most and park it.
//!
//! The board's own tests of controller mode (WebUSB) are the firmware
//! library's host tests and the browser's double (`tests/e2e/usb.mjs`);
//! a browser cannot be driven to a real device in CI.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_hw-bridge");

/// The board's serial device, or None (with a message) to skip.
fn board() -> Option<String> {
    match std::env::var("PIEZOLAB_HIL_SERIAL") {
        Ok(p) if !p.is_empty() => Some(p),
        _ => {
            eprintln!(
                "hil: skipped: no board (set PIEZOLAB_HIL_SERIAL to the board's serial device, \
                 e.g. /dev/ttyACM0, to run the hardware-in-the-loop tests)"
            );
            None
        }
    }
}

/// `hw-bridge run FILE --json --backend serial:PORT` of an experiment
/// written to a temporary file: its summary, or a failure that shows what
/// the bridge said.
fn run_on_board(port: &str, name: &str, text: &str) -> serde_json::Value {
    let file = write(name, text);
    let out = Command::new(BIN)
        .arg("run")
        .arg(&file)
        .args(["--json", "--backend", &format!("serial:{port}")])
        .output()
        .expect("hw-bridge runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "exit {:?}: {}{}",
        out.status.code(),
        stdout,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&stdout).expect("run --json prints JSON")
}

fn write(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("piezolab-hil-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    let p = dir.join(name);
    std::fs::write(&p, text).expect("the experiment file");
    p
}

/// A PID step of 1 µm for 0.2 s at 2 kHz on the board's converters,
/// paced by the board's clock: the run ends without a trip, every sample
/// counted, and the output parked.
#[test]
fn hil_pid_step_on_the_board() {
    let Some(port) = board() else { return };
    let j = run_on_board(
        &port,
        "step.toml",
        "[run]\nsample_time_s = 0.0005\nduration_s = 0.2\nsteady_state_from_s = 0.1\n\n\
         [stage]\npreset = \"ps1h80\"\n\n[reference]\nkind = \"step\"\nto_um = 1.0\n\n\
         [controller]\nkind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0\n",
    );
    assert_eq!(j["samples"], 400, "{j}");
    assert!(j["trips"].as_array().is_none_or(|t| t.is_empty()), "{j}");
}

/// With every gain zero the board holds the safe output: ten samples,
/// each with u = 0 V, and the run ends parked.
#[test]
fn hil_board_holds_the_safe_output() {
    let Some(port) = board() else { return };
    let j = run_on_board(
        &port,
        "hold.toml",
        "[run]\nsample_time_s = 0.0005\nduration_s = 0.005\nsteady_state_from_s = 0.0\n\n\
         [stage]\npreset = \"ps1h80\"\n\n[reference]\nkind = \"step\"\nto_um = 0.0\n\n\
         [controller]\nkind = \"pid\"\nkp = 0.0\nki = 0.0\nkd = 0.0\n",
    );
    assert_eq!(j["metrics"]["u_max_v"], 0.0, "{j}");
}
