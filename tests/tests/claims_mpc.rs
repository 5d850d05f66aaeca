//! The thesis's claims about MPC and pseudo MPC (Chapter 2, Sec. 2.6),
//! reproduced on the simulated stages: `nominal` is the plant the theorems
//! speak of (the ARX model (2.2) itself); `ps1h80` is the realistic simulated
//! PS1H80 stage (hysteresis, creep, amplifier, sensor noise 0.002 µm RMS).
//!
//! Each test names the figure or section it reproduces. Where the simulation
//! does not reproduce a claim, the test is called `known_deviation_...`,
//! asserts what does happen and says why.
//!
//! Table 2.1 (the thesis's pseudo MPC parameters) is missing, and the
//! conventional MPC's weights are not given: both laws run at their defaults
//! (pseudo MPC: N_p = 5, poles [0.3, 0.3, 0.2, 0.2], P_0 = I; MPC: λx = I,
//! λu = 0.1 I), and the comparisons use the same horizon N_p for both laws,
//! at N_p = 5 and N_p = 10.

use piezolab_core::arx::ArxModel;
use piezolab_core::control::mpc::{Mpc, characteristic};
use piezolab_core::control::pseudo_mpc::{Pole, PseudoMpc, d_ref};
use piezolab_core::runner::{self, RunOutput};
use piezolab_core::{Experiment, ExperimentFile};

const TS: f64 = 0.0005;
/// The ps1h80 stage's sensor noise, RMS µm.
const NOISE: f64 = 0.002;
const PS1H80: &str = "preset = \"ps1h80\"";
const NOMINAL: &str = "preset = \"nominal\"";

fn run(stage: &str, reference: &str, controller: &str, dur: f64, ss: f64) -> RunOutput {
    let text = format!(
        "[run]\nsample_time_s = {TS}\nduration_s = {dur}\nsteady_state_from_s = {ss}\n\
         [stage]\n{stage}\n[reference]\n{reference}\n[controller]\n{controller}\n"
    );
    let exp = Experiment::new(ExperimentFile::from_toml(&text).expect("parses")).expect("valid");
    let out = runner::run(&exp).expect("runs");
    assert!(out.stopped.is_none());
    assert!(out.trace.u.iter().all(|u| u.is_finite()));
    out
}

/// Fig. 2.6: a step 0 → 5 µm (at 10 ms, as in examples/step-pseudo-mpc.toml).
const STEP: &str = "kind = \"step\"\nfrom_um = 0.0\nto_um = 5.0\nat_s = 0.01";
/// Fig. 2.9: 0.5 cos(2π5t) + 2 cos(2π15t) + 1.5 sin(2π30t) + 8.
const MULTISINE: &str = "kind = \"multisine\"\noffset_um = 8.0\n\
    [[reference.component]]\namplitude_um = 0.5\nfrequency_hz = 5.0\nphase_rad = 1.5707963267948966\n\
    [[reference.component]]\namplitude_um = 2.0\nfrequency_hz = 15.0\nphase_rad = 1.5707963267948966\n\
    [[reference.component]]\namplitude_um = 1.5\nfrequency_hz = 30.0\nphase_rad = 0.0";
/// Fig. 2.11: (5 − 5t) sin[2π(10 + 10t)t − π/2] + 8.
const CHIRP: &str = "kind = \"chirp\"\namplitude_um = 5.0\namplitude_rate_um_per_s = -5.0\n\
    frequency_hz = 10.0\nfrequency_rate_hz_per_s = 10.0\nphase_rad = -1.5707963267948966\noffset_um = 8.0";
/// Fig. 2.13: a 5 Hz sawtooth between 2 and 10 µm.
const SAWTOOTH: &str = "kind = \"sawtooth\"\nlow_um = 2.0\nhigh_um = 10.0\nfrequency_hz = 5.0";

fn mpc(horizon: usize) -> String {
    format!("kind = \"mpc\"\nhorizon = {horizon}")
}

fn pseudo(horizon: usize) -> String {
    format!("kind = \"pseudo-mpc\"\nhorizon = {horizon}")
}

/// The thesis's pseudo MPC exactly as (2.80) prints it: without the
/// disturbance estimate p̂ that this project's laws add by default.
const PSEUDO_THESIS: &str = "kind = \"pseudo-mpc\"\nhorizon = 5\ndisturbance_estimate = false";

/// Samples from the step (k = 20) until y stays in the 2 % band.
fn settling_samples(out: &RunOutput) -> usize {
    let t = out.summary.metrics.settling_time_s.expect("settles");
    round(t / TS)
}

fn round(x: f64) -> usize {
    (x + 0.5) as usize
}

/// Sec. 2.6.1, Fig. 2.6: the pseudo MPC settles on the 0 → 5 µm step in
/// about 8 samples, with a steady-state RMSTE near the noise level (thesis:
/// 0.0035 µm RMSTE, 0.01 µm MAXTE), both as (2.80) prints it and with this
/// project's default disturbance estimate −q_p p̂_k, which extrapolates the
/// sensor noise (p̂ = 2p_{k−1} − p_{k−2}) and so raises the error a little.
/// Measured (noise 2 nm RMS): thesis law 10 samples, RMSTE_ss 0.0030 µm,
/// MAXTE_ss 0.011 µm; default 8 samples, RMSTE_ss 0.0037 µm, MAXTE_ss
/// 0.011 µm (row 1 of tests/tests/calibration.rs checks the factor 1.5).
#[test]
fn pseudo_mpc_step_settles_in_about_8_samples_fig_2_6() {
    for (name, ctrl) in [("thesis (2.80)", PSEUDO_THESIS), ("default", &pseudo(5))] {
        let out = run(PS1H80, STEP, ctrl, 0.2, 0.05);
        let k = settling_samples(&out);
        let m = out.summary.metrics;
        eprintln!(
            "{name}: {k} samples, RMSTE_ss {:.4}, MAXTE_ss {:.4}, overshoot {:.2} %",
            m.rmste_ss_um,
            m.maxte_ss_um,
            m.overshoot_pct.expect("step")
        );
        assert!((5..=11).contains(&k), "{name}: settled in {k} samples");
        assert!(
            m.rmste_ss_um < 2.0 * NOISE,
            "{name}: RMSTE_ss {}",
            m.rmste_ss_um
        );
        assert!(m.overshoot_pct.expect("step") < 10.0, "{name}");
    }
}

/// Fig. 2.6 / 2.7 on the nominal plant: the step response is D_ref's, and
/// with the step inside the preview window r̂ moves (Φ ≠ 0 there), unlike
/// Fig. 2.7 where Φ = 0 (a step before the run).
#[test]
fn pseudo_mpc_step_on_the_nominal_plant() {
    let out = run(NOMINAL, STEP, &pseudo(5), 0.1, 0.05);
    let k = settling_samples(&out);
    assert!((5..=8).contains(&k), "settled in {k} samples");
    assert!(out.summary.metrics.rmste_ss_um < 1e-9);
    let r1 = &out.trace.signals[0];
    assert_eq!(out.trace.signal_names[0], "r_1");
    assert!(r1[10] == 0.0 && r1[30] != 0.0, "r_1 {} {}", r1[10], r1[30]);
}

/// Sec. 2.5.1, (2.56)/(2.62): on the nominal plant (no noise) the placed
/// gains give the characteristic polynomial D_ref within 1e-9, and the
/// simulated step response is the linear prediction D(z⁻¹) y_k = K_I B(z⁻¹) y_{d,k}
/// (W_c (2.67) with r̂ = 0: a step at t = 0 keeps Φ = 0, Fig. 2.7).
#[test]
fn pseudo_mpc_places_the_poles_on_the_nominal_plant() {
    let model = ArxModel::thesis();
    let poles = [0.3, 0.3, 0.2, 0.2].map(Pole::Real);
    let c = PseudoMpc::new(&model, 5, &poles, 1.0).unwrap();
    let rst = c.polynomials();
    let d = characteristic(&rst, &model);
    let want = d_ref(&poles);
    assert_eq!(d.len(), want.len());
    for (x, y) in d.iter().zip(&want) {
        assert!((x - y).abs() < 1e-9, "{d:?} vs {want:?}");
    }
    let step0 = "kind = \"step\"\nfrom_um = 0.0\nto_um = 5.0\nat_s = 0.0";
    let out = run(NOMINAL, step0, &pseudo(5), 0.02, 0.01);
    let y = &out.trace.y;
    let mut pred = vec![0.0; y.len()];
    for k in 0..y.len() {
        let mut v = 0.0;
        for (i, di) in d.iter().enumerate().skip(1) {
            if k >= i {
                v -= di * pred[k - i];
            }
        }
        for (j, bj) in model.b.iter().enumerate() {
            if k > j {
                v += rst.k_i * bj * 5.0;
            }
        }
        pred[k] = v;
    }
    for k in 0..y.len() {
        assert!(
            (y[k] - pred[k]).abs() < 1e-9,
            "k={k}: {} vs {}",
            y[k],
            pred[k]
        );
    }
}

/// (2.49) for the conventional MPC on the nominal plant: the simulated step
/// response is `D(z⁻¹) y_k = Σ_i c_i y_{d,k+N_p−1−i}` with D (2.52) and the
/// numerator c of W_c, the preview included.
#[test]
fn mpc_step_response_is_its_w_c() {
    let model = ArxModel::thesis();
    let rst = Mpc::new(&model, 10, 1.0, 0.1).unwrap().polynomials();
    let d = rst.characteristic(&model);
    let c = rst.wc_numerator(&model);
    let out = run(NOMINAL, STEP, &mpc(10), 0.05, 0.02);
    let y = &out.trace.y;
    let yd = |k: isize| if k >= 20 { 5.0 } else { 0.0 };
    let mut pred = vec![0.0; y.len()];
    for k in 0..y.len() {
        let mut v = 0.0;
        for (i, di) in d.iter().enumerate().skip(1) {
            if k >= i {
                v -= di * pred[k - i];
            }
        }
        for (i, ci) in c.iter().enumerate() {
            v += ci * yd(k as isize + rst.horizon as isize - 1 - i as isize);
        }
        pred[k] = v;
    }
    for k in 0..y.len() {
        assert!(
            (y[k] - pred[k]).abs() < 1e-9,
            "k={k}: {} vs {}",
            y[k],
            pred[k]
        );
    }
    // Both laws reach the step in about 8 samples (Sec. 2.6.1: "in both cases").
    let k = settling_samples(&out);
    assert!((5..=11).contains(&k), "MPC settled in {k} samples");
}

fn rmste_ss(reference: &str, ctrl: &str) -> f64 {
    run(PS1H80, reference, ctrl, 1.0, 0.2)
        .summary
        .metrics
        .rmste_ss_um
}

/// Sec. 2.6.2, Fig. 2.9 and 2.11: on the multisine and on the chirp the pseudo
/// MPC's tracking error is below the conventional MPC's at the same horizon.
/// Measured RMSTE_ss (µm), pseudo vs MPC: multisine 0.012 vs 0.099 (N_p = 5),
/// 0.013 vs 0.060 (N_p = 10); chirp 0.019 vs 0.077 (N_p = 5), 0.014 vs 0.037 (N_p = 10).
#[test]
fn pseudo_mpc_tracks_better_than_mpc_fig_2_9_2_11() {
    for np in [5, 10] {
        for (name, r) in [("multisine", MULTISINE), ("chirp", CHIRP)] {
            let p = rmste_ss(r, &pseudo(np));
            let m = rmste_ss(r, &mpc(np));
            eprintln!("{name} N_p = {np}: RMSTE_ss pseudo {p:.4} mpc {m:.4}");
            assert!(p < m, "{name}, N_p = {np}: pseudo {p} vs mpc {m}");
        }
    }
}

/// Sec. 2.6.2, Fig. 2.13 claims the pseudo MPC also wins on the sawtooth; in
/// simulation it loses. On the ramps Φ_k (2.73) is constant, so the RLS
/// (2.94) only learns one direction of r̂ (the others drift); at each jump all
/// of Φ's entries jump by b_j·8 µm and the poorly known r̂ kicks u, while the
/// MPC's R (2.41) was computed for any reference. Measured RMSTE_ss (µm),
/// pseudo vs MPC: 0.51 vs 0.29 (N_p = 5), 1.62 vs 0.31 (N_p = 10).
#[test]
fn known_deviation_pseudo_mpc_loses_on_the_sawtooth_fig_2_13() {
    for np in [5, 10] {
        let p = rmste_ss(SAWTOOTH, &pseudo(np));
        let m = rmste_ss(SAWTOOTH, &mpc(np));
        eprintln!("sawtooth N_p = {np}: RMSTE_ss pseudo {p:.4} mpc {m:.4}");
        assert!(p > m, "N_p = {np}: pseudo {p} vs mpc {m}");
    }
}

/// Sec. 2.6.3, Fig. 2.15 and 2.16: an external force (a 1 µm step of force
/// at 0.2 s) is rejected with no lasting error, on a constant and on a
/// sinusoidal reference: 50 ms after it, the error is back to what it was
/// before, and its mean is near zero. Measured: constant reference, error RMS
/// 0.0055 µm before, 0.0047 µm after, peak 0.98 µm; sine, 0.0147 before,
/// 0.0138 after, peak 1.18 µm.
#[test]
fn pseudo_mpc_rejects_external_force_fig_2_15_2_16() {
    let force = "preset = \"ps1h80\"\n[[stage.disturbance]]\nkind = \"step\"\nat_s = 0.2\namplitude_um = 1.0";
    let constant = "kind = \"step\"\nfrom_um = 0.0\nto_um = 5.0\nat_s = 0.0";
    let sine = "kind = \"sine\"\namplitude_um = 4.0\nfrequency_hz = 10.0\n\
                phase_rad = -1.5707963267948966\noffset_um = 6.0";
    for (name, r) in [("constant", constant), ("sine", sine)] {
        let out = run(force, r, &pseudo(5), 0.4, 0.1);
        let e = &out.trace.e;
        let rms = |a: usize, b: usize| {
            (e[a..b].iter().map(|x| x * x).sum::<f64>() / (b - a) as f64).sqrt()
        };
        let mean = |a: usize, b: usize| e[a..b].iter().sum::<f64>() / (b - a) as f64;
        let (before, after) = (rms(200, 400), rms(500, 800));
        // The force does move the stage (it is not a no-op).
        let peak = e[400..500].iter().fold(0.0f64, |m, x| m.max(x.abs()));
        eprintln!(
            "{name}: rms before {before:.4} after {after:.4} peak {peak:.4} mean after {:.5}",
            mean(500, 800)
        );
        assert!(peak > 5.0 * before, "{name}: peak {peak}, before {before}");
        assert!(after < 1.5 * before + NOISE, "{name}: {after} vs {before}");
        assert!(
            mean(500, 800).abs() < NOISE + 0.1 * before,
            "{name}: mean {}",
            mean(500, 800)
        );
    }
}
