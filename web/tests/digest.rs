//! The determinism golden: the same experiment gives the same trace, bit for
//! bit, natively and in WebAssembly (headless Chromium). Each test runs on
//! both: `cargo test -p piezolab-web` and
//! `cargo test -p piezolab-web --target wasm32-unknown-unknown`.

#[cfg(target_arch = "wasm32")]
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};
#[cfg(target_arch = "wasm32")]
wasm_bindgen_test_configure!(run_in_browser);

use piezolab_web::testing;

/// The nominal plant (2.1) under the thesis's PID with sensor noise and an
/// impulse: a fixed experiment exercising the reference, the controller, the
/// random draws of the noise and a force.
const NOMINAL_PID: &str = r#"
[run]
duration_s = 0.5
steady_state_from_s = 0.1
[stage]
preset = "nominal"
noise_um = 0.003
seed = 7
[[stage.disturbance]]
kind = "impulse"
at_s = 0.25
amplitude_um = 0.5
[reference]
kind = "sine"
amplitude_um = 4.0
frequency_hz = 10.0
phase_rad = -1.5707963267948966
offset_um = 6.0
[controller]
kind = "pid"
kp = 0.1
ki = 0.75
kd = 1.0
"#;

/// Its digest, computed natively (x86-64) when this test was written; the
/// same number must come out on every target.
const NOMINAL_PID_DIGEST: &str = "ced18e9b41fe4602";

/// Two runs of the same file give the same bits.
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn two_runs_identical() {
    let a = testing::digest(NOMINAL_PID).unwrap();
    let b = testing::digest(NOMINAL_PID).unwrap();
    assert_eq!(a, b);
}

/// The fixed experiment's digest is the one computed natively.
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn nominal_pid_digest_matches_native() {
    assert_eq!(testing::digest(NOMINAL_PID).unwrap(), NOMINAL_PID_DIGEST);
}

/// The default experiment (simulated PS1H80 stage, PID, standard sine)
/// stepped in chunks as the lab animates it gives the bits of a run to the end.
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn stepping_in_chunks_is_running_to_the_end() {
    let whole = testing::digest("").unwrap();
    for chunk in [1, 7, 333, 5000] {
        assert_eq!(
            testing::digest_stepped("", chunk).unwrap(),
            whole,
            "chunk {chunk}"
        );
    }
}
