//! The determinism golden of the stage (tests/golden/experiment.toml and the
//! digest computed natively, tests/golden/digest.txt) in the browser: the
//! same digest comes out in headless Chromium, through the lab's path (its
//! TOML reader in the full module, the JSON the worker runs in both, `run`)
//! and through core's own. The e2e test checks the page's
//! digest of the same file against the native `hw-bridge run` as well.

#[cfg(target_arch = "wasm32")]
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};
#[cfg(target_arch = "wasm32")]
wasm_bindgen_test_configure!(run_in_browser);

use piezolab_core::{Experiment, ExperimentFile, runner};

/// The golden experiment.
const GOLDEN: &str = include_str!("../../tests/golden/experiment.toml");

/// The golden digest: the first word of the first line that is not a comment.
fn golden() -> &'static str {
    include_str!("../../tests/golden/digest.txt")
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .and_then(|l| l.split_whitespace().next())
        .unwrap()
}

/// The digest computed natively comes out on this target too, bit for bit.
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn golden_digest_is_the_native_one() {
    assert_eq!(core_digest(), golden());
    assert_eq!(piezolab_web::testing::digest(&json()).unwrap(), golden());
}

/// The golden experiment as the JSON text the lab's worker runs.
fn json() -> String {
    ExperimentFile::from_toml(GOLDEN).unwrap().to_json()
}

/// Core's own path: its TOML reader and runner.
fn core_digest() -> String {
    let file = ExperimentFile::from_toml(GOLDEN).unwrap();
    runner::run(&Experiment::new(file).unwrap())
        .unwrap()
        .summary
        .digest
}

/// The lab's path gives core's digest for the golden file: as TOML (the
/// full module) and as the JSON the worker runs.
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn golden_digest_through_the_lab() {
    #[cfg(feature = "tools")]
    assert_eq!(
        piezolab_web::testing::digest(GOLDEN).unwrap(),
        core_digest()
    );
    assert_eq!(
        piezolab_web::testing::digest(&json()).unwrap(),
        core_digest()
    );
}
