//! The determinism golden of the stage (tests/golden/experiment.toml) in the
//! browser: the lab's path (its TOML reader, `run`) gives the digest core's
//! own path gives, in headless Chromium and natively. The e2e test checks the
//! page's digest of the same file against the native `hw-bridge run`.

#[cfg(target_arch = "wasm32")]
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};
#[cfg(target_arch = "wasm32")]
wasm_bindgen_test_configure!(run_in_browser);

use piezolab_core::{Experiment, ExperimentFile, runner};

/// The golden experiment.
const GOLDEN: &str = include_str!("../../tests/golden/experiment.toml");

/// Core's own path: its TOML reader and runner.
fn core_digest() -> String {
    let file = ExperimentFile::from_toml(GOLDEN).unwrap();
    runner::run(&Experiment::new(file).unwrap())
        .unwrap()
        .summary
        .digest
}

/// The lab's path gives core's digest for the golden file.
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn golden_digest_through_the_lab() {
    assert_eq!(
        piezolab_web::testing::digest(GOLDEN).unwrap(),
        core_digest()
    );
}
