//! The PID (3.109) with the inverse Prandtl-Ishlinskii feedforward of Fig. 1.10
//! (Sec. 1.3.2.1): exact inversion helps, model error hurts.
//!
//! The stage is `ps1h80` with its default Prandtl-Ishlinskii hysteresis (the
//! model the inverse is built on), creep and sensor noise; the reference is
//! the thesis's standard 4 sin(2π·10t − π/2) + 6; the PID is the thesis's
//! (K_P = 0.1, K_I = 0.75, K_D = 1, Fig. 3.33).

use piezolab_core::{Experiment, ExperimentFile, runner};

fn rmste_ss(stage: &str, freq: f64, ctrl: &str) -> f64 {
    let text = format!(
        "[run]\nsample_time_s = 0.0005\nduration_s = 0.4\nsteady_state_from_s = 0.2\n\
         [stage]\n{stage}\n[reference]\nkind = \"sine\"\namplitude_um = 4.0\nfrequency_hz = {freq}\n\
         phase_rad = -1.5707963267948966\noffset_um = 6.0\n\
         [controller]\nkind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0\n{ctrl}\n"
    );
    let exp = Experiment::new(ExperimentFile::from_toml(&text).unwrap()).unwrap();
    runner::run(&exp).unwrap().summary.metrics.rmste_ss_um
}

fn with_inverse(factor: f64) -> String {
    format!("feedforward = \"inverse-pi\"\nfeedforward_model = {factor}")
}

const STAGE: &str = "preset = \"ps1h80\"";

/// Fig. 1.10 with the exact inverse: the PID sees a linear plant and tracks the
/// 10 Hz sine better than without (measured: RMSTE_ss 0.167 µm vs 0.223 µm).
#[test]
fn exact_inverse_tracks_better_than_plain_pid() {
    let plain = rmste_ss(STAGE, 10.0, "");
    let exact = rmste_ss(STAGE, 10.0, &with_inverse(1.0));
    assert!(exact < 0.9 * plain, "exact {exact} vs plain {plain}");
}

/// Sec. 1.3.2.1, "very sensitive to the modelling error": an inverse that
/// assumes half the hysteresis keeps only part of the gain (measured 0.195 µm,
/// between the exact 0.167 and the plain 0.223); one that assumes 50 % too much
/// reverses it: the over-compensation jumps at every turning point and the loop
/// oscillates (measured 3.05 µm, fourteen times the plain PID's error).
#[test]
fn model_error_shrinks_or_reverses_the_gain() {
    let plain = rmste_ss(STAGE, 10.0, "");
    let exact = rmste_ss(STAGE, 10.0, &with_inverse(1.0));
    let under = rmste_ss(STAGE, 10.0, &with_inverse(0.5));
    let over = rmste_ss(STAGE, 10.0, &with_inverse(1.5));
    eprintln!("RMSTE_ss µm: plain {plain:.4} exact {exact:.4} half {under:.4} 1.5x {over:.4}");
    assert!(exact < under && under < plain, "{exact} {under} {plain}");
    assert!(over > 2.0 * plain, "over {over} vs plain {plain}");
}

/// feedforward_model = 0 is no compensation: the same loop as the plain PID.
#[test]
fn zero_model_is_the_plain_pid() {
    let plain = rmste_ss(STAGE, 10.0, "");
    let none = rmste_ss(STAGE, 10.0, &with_inverse(0.0));
    assert!(
        (plain - none).abs() < 1e-9 * plain.max(1.0),
        "{plain} vs {none}"
    );
}

/// feedforward_model without the inverse is refused, naming the key.
#[test]
fn model_factor_needs_the_inverse() {
    let text = "[controller]\nkind = \"pid\"\nfeedforward_model = 0.5\n";
    let e = Experiment::new(ExperimentFile::from_toml(text).unwrap()).unwrap_err();
    assert_eq!(e.path(), "controller.feedforward_model");
}
