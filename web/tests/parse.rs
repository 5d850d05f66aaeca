//! The lab reads TOML and JSON by core's one reader (`piezolab_web::parse`,
//! core's `ExperimentFile::parse`), and the page sends JSON printed by JavaScript:
//! both must give exactly the file core's own TOML reader gives, every float
//! to the bit, or the lab and `hw-bridge run` would disagree. Runs natively
//! and in headless Chromium, for both modules: the first module reads JSON
//! only (the TOML tests are the full module's, feature `tools`).

#[cfg(target_arch = "wasm32")]
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};
#[cfg(target_arch = "wasm32")]
wasm_bindgen_test_configure!(run_in_browser);

use piezolab_core::ExperimentFile;

/// A file with awkward 17-digit floats in every table.
const AWKWARD: &str = r#"
[run]
sample_time_s = 0.0005
duration_s = 0.30000000000000004
steady_state_from_s = 0.0017866971117175877
[stage]
preset = "nominal"
noise_um = 0.0029999999999999996
seed = 3
[[stage.disturbance]]
kind = "sine"
at_s = 0.1
amplitude_um = 0.33333333333333331
frequency_hz = 7.123456789012345
[reference]
kind = "sine"
amplitude_um = 4.000000000000001
frequency_hz = 10.0
phase_rad = -1.5707963267948966
offset_um = 6.0
[controller]
kind = "pid"
kp = 0.10000000000000002
ki = 0.7499999999999999
kd = 0.014676123456789012
"#;

/// TOML read by the lab equals TOML read by core, bit for bit.
#[cfg(feature = "tools")]
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn toml_is_core_toml() {
    let core = ExperimentFile::from_toml(AWKWARD).unwrap();
    let lab = piezolab_web::parse(AWKWARD).unwrap();
    assert_eq!(lab, core);
    assert_eq!(format!("{lab:?}"), format!("{core:?}"));
}

/// The JSON core prints of a TOML file reads back through the lab to the
/// same file, bit for bit.
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn toml_through_json_is_core_toml() {
    let core = ExperimentFile::from_toml(AWKWARD).unwrap();
    let again = piezolab_web::parse(&core.to_json()).unwrap();
    assert_eq!(again, core);
    assert_eq!(format!("{again:?}"), format!("{core:?}"));
}

/// 10,000 pseudo-random doubles printed shortest (as JavaScript and serde
/// print them) read back to the same bits through the JSON reader (and,
/// in the full module, the TOML reader).
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn json_floats_round_trip() {
    let mut x: u64 = 0x1234_5678_9abc_def1;
    for _ in 0..10_000 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let f = f64::from_bits((x >> 2) | 0x3000_0000_0000_0000);
        let mut texts = vec![format!(
            "{{\"controller\": {{\"kind\": \"pid\", \"kp\": {f:?}}}}}"
        )];
        if cfg!(feature = "tools") {
            texts.push(format!("[controller]\nkind = \"pid\"\nkp = {f:?}\n"));
        }
        for text in texts {
            let file = piezolab_web::parse(&text).unwrap();
            let kp = file.controller["kp"].as_f64().unwrap();
            assert_eq!(kp.to_bits(), f.to_bits(), "{text}");
        }
    }
}

/// A TOML syntax error is one line naming `toml`; a wrong type names its key.
#[cfg(feature = "tools")]
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn errors_name_the_key() {
    let bad = "[run]\nduration_s = 1.0\n[stage\n";
    let e = piezolab_web::parse(bad).unwrap_err();
    assert_eq!(
        e,
        ExperimentFile::from_toml(bad).unwrap_err(),
        "worded as core words it"
    );
    assert_eq!(e.path(), "toml");
    assert!(!e.to_string().contains('\n'), "{e}");
    let e = piezolab_web::parse("[run]\nduration_s = \"long\"\n").unwrap_err();
    assert_eq!(e.path(), "run.duration_s", "{e}");
    let e = piezolab_web::parse("[stage]\nnoise = 1\n").unwrap_err();
    assert_eq!(e.path(), "stage.noise", "{e}");
}

/// The first module: JSON refusals are core's, naming the key; TOML is
/// refused in one line that says where it is read.
#[cfg(not(feature = "tools"))]
#[cfg_attr(not(target_arch = "wasm32"), test)]
#[cfg_attr(target_arch = "wasm32", wasm_bindgen_test)]
fn first_module_reads_json_only() {
    let bad = r#"{"run": {"duration_s": "long"}}"#;
    let e = piezolab_web::parse(bad).unwrap_err();
    assert_eq!(
        e,
        ExperimentFile::from_json(bad).unwrap_err(),
        "worded as core words it"
    );
    assert_eq!(e.path(), "run.duration_s", "{e}");
    let e = piezolab_web::parse("[run]\nduration_s = 1.0\n").unwrap_err();
    assert_eq!(e.path(), "file");
    assert!(e.to_string().contains("full module"), "{e}");
    assert!(!e.to_string().contains('\n'), "{e}");
}
