//! Determinism on every target: the same experiment gives the same trace, bit
//! for bit, run after run and however it is stepped (the golden digest itself
//! is in golden.rs). Each test runs natively (`cargo test -p piezolab-web`)
//! and in headless Chromium (`--target wasm32-unknown-unknown`).

#[cfg(target_arch = "wasm32")]
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};
#[cfg(target_arch = "wasm32")]
wasm_bindgen_test_configure!(run_in_browser);

use piezolab_core::ExperimentFile;
use piezolab_web::testing;

/// An experiment as the JSON text the lab's worker runs (both modules read
/// JSON; the first reads nothing else).
fn json(toml: &str) -> String {
    ExperimentFile::from_toml(toml).unwrap().to_json()
}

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

/// Two runs of the same file give the same bits.
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn two_runs_identical() {
    let a = testing::digest(&json(NOMINAL_PID)).unwrap();
    let b = testing::digest(&json(NOMINAL_PID)).unwrap();
    assert_eq!(a, b);
}

/// The default experiment (simulated PS1H80 stage, PID, standard sine)
/// stepped in chunks as the lab animates it gives the bits of a run to the end.
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn stepping_in_chunks_is_running_to_the_end() {
    let text = piezolab_web::default_experiment();
    let whole = testing::digest(&text).unwrap();
    for chunk in [1, 7, 333, 5000] {
        assert_eq!(
            testing::digest_stepped(&text, chunk).unwrap(),
            whole,
            "chunk {chunk}"
        );
    }
}
