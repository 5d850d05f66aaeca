//! The simulated PS1H80 stage: calibration against (2.2), creep, sub-step
//! convergence, external forces.

use piezolab_core::ident::{self, Excitation};
use piezolab_core::stage::sim::{SUBSTEPS, SimStage};
use piezolab_core::stage::{
    DisturbanceConfig, DisturbanceKind, HysteresisKind, Stage, StageConfig,
};

const TS: f64 = 5e-4;
const THESIS: [f64; 4] = [0.1993, 0.3411, 0.4283, 0.2873];

fn coeffs(f: &ident::ArxFit) -> [f64; 4] {
    [f.model.a[0], f.model.a[1], f.model.b[0], f.model.b[1]]
}

/// Calibration (Sec. 2.3.2): the thesis's own identification (random steps
/// 0–5 V held 10–50 ms, 2 kHz, least squares, n = m = 2) on the full default
/// chain (Prandtl-Ishlinskii hysteresis, creep, 2 nm noise, quantisation)
/// gives back (2.2): each coefficient within 0.02 and the static gain within
/// 3 % (the calibration is `calibrate_ps1h80` in tests/tests/calibration.rs).
/// Before calibration (the mechanics of (2.2) itself in the chain) a1
/// came out 0.10 and the gain 0.30 µm/V, so the bounds are far tighter than
/// the effect calibrated away, and ~4× the seed-to-seed spread (≈ 0.005).
#[test]
fn calibration_identifies_thesis_model() {
    for seed in [1, 2] {
        let exc = Excitation {
            seed,
            ..Excitation::default()
        };
        let (fit, data) = ident::identify_sim(&StageConfig::default(), &exc, TS, 2, 2).unwrap();
        let th = coeffs(&fit);
        println!(
            "seed {seed}: identified a = [{:.4}, {:.4}], b = [{:.4}, {:.4}], gain {:.4} um/V, fit {:.1} %, one-step fit {:.2} %, residual {:.4} um",
            th[0],
            th[1],
            th[2],
            th[3],
            fit.model.static_gain(),
            fit.fit_pct,
            fit.one_step_fit_pct,
            fit.residual_rms_um
        );
        for i in 0..4 {
            assert!(
                (th[i] - THESIS[i]).abs() < 0.02,
                "coefficient {i}: {} vs {}",
                th[i],
                THESIS[i]
            );
        }
        assert!((fit.model.static_gain() / 0.4646 - 1.0).abs() < 0.03);
        assert_eq!(data.u.len(), 10_000);
    }
}

/// Sec. 2.3.2: "the static gain of the positioning system is amplitude
/// dependent": identified on 0–60 V steps, the stage's gain is well above the
/// 0–5 V one (the play operators engage on large excursions).
#[test]
fn static_gain_amplitude_dependent() {
    let small = ident::identify_sim(&StageConfig::default(), &Excitation::default(), TS, 2, 2)
        .unwrap()
        .0;
    let large = Excitation {
        high_v: 60.0,
        duration_s: 2.0,
        ..Excitation::default()
    };
    let large = ident::identify_sim(&StageConfig::default(), &large, TS, 2, 2)
        .unwrap()
        .0;
    let (gs, gl) = (small.model.static_gain(), large.model.static_gain());
    println!("static gain: 0-5 V {gs:.4} um/V, 0-60 V {gl:.4} um/V");
    assert!(gl > 1.2 * gs, "{gl} vs {gs}");
}

/// Runs `u` open loop and returns the true positions after each sample.
fn positions(st: &mut SimStage, u: &[f64]) -> Vec<f64> {
    u.iter()
        .map(|&uk| {
            st.write(uk).unwrap();
            st.position_um()
        })
        .collect()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0, |m, (x, y)| f64::max(m, (x - y).abs()))
}

/// Sub-step convergence: on a demanding open-loop pattern (a 10 Hz sine over
/// 5–45 V plus 5 V square steps every 0.1 s, the default chain with
/// hysteresis and creep), doubling the sub-steps from 8 to 16 changes the
/// true position by less than the sensor's 2 nm resolution and by less than
/// 1e-4 of the peak (measured: 1.2 nm, 3.4e-5); a linear stage is exact at
/// any count (1 vs 16 sub-steps agree to 1e-9 µm).
#[test]
fn substep_doubling_changes_little() {
    let u: Vec<f64> = (0..2000)
        .map(|k| {
            let t = k as f64 * TS;
            25.0 + 20.0 * (std::f64::consts::TAU * 10.0 * t).sin()
                + if (k / 200) % 2 == 0 { 5.0 } else { 0.0 }
        })
        .collect();
    let cfg = StageConfig::default();
    let a = positions(
        &mut SimStage::with_substeps(&cfg, TS, SUBSTEPS).unwrap(),
        &u,
    );
    let b = positions(
        &mut SimStage::with_substeps(&cfg, TS, 2 * SUBSTEPS).unwrap(),
        &u,
    );
    let peak = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let d = max_abs_diff(&a, &b);
    println!(
        "substeps {SUBSTEPS} -> {}: max change {d:.3e} um ({:.2e} of the peak {peak:.2} um)",
        2 * SUBSTEPS,
        d / peak
    );
    assert!(d < 0.002 && d < 1e-4 * peak, "{d}");
    let lin = StageConfig {
        hysteresis: Some(HysteresisKind::None),
        ..StageConfig::default()
    };
    let a = positions(&mut SimStage::with_substeps(&lin, TS, 1).unwrap(), &u);
    let b = positions(&mut SimStage::with_substeps(&lin, TS, 16).unwrap(), &u);
    assert!(max_abs_diff(&a, &b) < 1e-9);
}

/// Mean reading over `n` samples under the held input `u`.
fn mean_reading(st: &mut SimStage, u: f64, n: usize) -> f64 {
    let mut s = 0.0;
    for _ in 0..n {
        s += st.read().unwrap();
        st.write(u).unwrap();
    }
    s / n as f64
}

/// Creep (Sec. 1.2.2): under a held 20 V step from rest, the default stage
/// drifts by 1–2 % of its displacement per decade of time (1 → 10 s and
/// 10 → 100 s, readings averaged over 10 ms; the bank's fastest element is
/// 0.5 s), the size real stacks show; with
/// `creep = false` it does not drift (< 0.05 %).
#[test]
fn creep_drift_per_decade_in_band() {
    let mut st = SimStage::new(&StageConfig::default(), TS).unwrap();
    let mut drift = Vec::new();
    let mut k = 0;
    let mut at = |st: &mut SimStage, t: f64| {
        let k_at = (t / TS) as usize - 10;
        while k < k_at {
            st.read().unwrap();
            st.write(20.0).unwrap();
            k += 1;
        }
        k += 20;
        mean_reading(st, 20.0, 20)
    };
    let y = [at(&mut st, 1.0), at(&mut st, 10.0), at(&mut st, 100.0)];
    for w in y.windows(2) {
        drift.push((w[1] - w[0]) / w[0]);
    }
    println!(
        "y(1, 10, 100 s) = {y:.4?} um, drift per decade {:.3?} %",
        drift.iter().map(|d| d * 100.0).collect::<Vec<_>>()
    );
    for d in &drift {
        assert!((0.01..=0.02).contains(d), "drift per decade {d}");
    }
    let off = StageConfig {
        creep: Some(false),
        ..StageConfig::default()
    };
    let mut st = SimStage::new(&off, TS).unwrap();
    let _ = mean_reading(&mut st, 20.0, 200);
    let y1 = mean_reading(&mut st, 20.0, 20);
    let _ = mean_reading(&mut st, 20.0, 3800);
    let y2 = mean_reading(&mut st, 20.0, 20);
    assert!(((y2 - y1) / y1).abs() < 5e-4, "{y1} {y2}");
}

fn force(kind: DisturbanceKind, at_s: f64, amplitude_um: f64, duration_s: f64) -> StageConfig {
    StageConfig {
        disturbance: vec![DisturbanceConfig {
            kind,
            at_s,
            amplitude_um,
            duration_s,
            frequency_hz: 1.0,
        }],
        ..StageConfig::default()
    }
}

/// The displacement a force causes on top of the default stage under 20 V
/// held: the positions with and without it, subtracted.
fn deflection(cfg: &StageConfig, samples: usize, hit: Option<(usize, f64, f64)>) -> Vec<f64> {
    let u = vec![20.0; samples];
    let mut a = SimStage::new(cfg, TS).unwrap();
    let mut b = SimStage::new(&StageConfig::default(), TS).unwrap();
    let mut out = Vec::with_capacity(samples);
    for (k, &uk) in u.iter().enumerate() {
        if let Some((at, amp, dur)) = hit
            && k == at
        {
            assert!(a.hit(amp, dur));
        }
        a.write(uk).unwrap();
        b.write(uk).unwrap();
        out.push(a.position_um() - b.position_um());
    }
    out
}

/// Sec. 2.6.3: a step force of A µm (output-equivalent) under open loop
/// deflects the stage by A µm once the transient has settled.
#[test]
fn step_force_deflects_by_amplitude() {
    let d = deflection(&force(DisturbanceKind::Step, 0.05, 0.5, 0.0), 600, None);
    assert!(d[90].abs() < 1e-12, "before the step: {}", d[90]);
    assert!((d[599] - 0.5).abs() < 1e-6, "{}", d[599]);
}

/// An impulse of A µm for 10 ms: ≈ A during it (settled within 1 %), gone
/// 20 ms after it ends (< 0.1 % of A).
#[test]
fn impulse_force_comes_and_goes() {
    let d = deflection(&force(DisturbanceKind::Impulse, 0.05, 1.0, 0.01), 300, None);
    assert!((d[116] - 1.0).abs() < 0.01, "{}", d[116]);
    assert!(d[160].abs() < 1e-3, "{}", d[160]);
}

/// A slow sine force (1 Hz) is followed quasi-statically: A sin(2πf(t − at))
/// within 1 % of A.
#[test]
fn sine_force_followed_quasi_statically() {
    let d = deflection(&force(DisturbanceKind::Sine, 0.1, 0.3, 0.0), 1200, None);
    for k in [700, 900, 1100] {
        // Row k holds the position after sample k, i.e. at t = (k + 1) Ts;
        // the force was held from t = k Ts.
        let want = 0.3 * (std::f64::consts::TAU * (k as f64 * TS - 0.1)).sin();
        assert!((d[k] - want).abs() < 0.003, "k={k}: {} vs {want}", d[k]);
    }
}

/// The lab's button: `hit(A, 5 ms)` displaces by ≈ A for its duration, then
/// the stage returns.
#[test]
fn hit_pushes_for_its_duration() {
    let d = deflection(&StageConfig::default(), 300, Some((100, 0.8, 0.005)));
    assert!(d[99].abs() < 1e-12);
    assert!((d[108] - 0.8).abs() < 0.01, "{}", d[108]);
    assert!(d[150].abs() < 1e-3, "{}", d[150]);
}

/// `[stage.creep_model]`: an unknown key and an out-of-range value are each
/// refused with the key's full path.
#[test]
fn creep_model_keys_validated() {
    use piezolab_core::{Experiment, ExperimentFile};
    let e = ExperimentFile::from_toml("[stage.creep_model]\nrate = 0.01\n").unwrap_err();
    assert_eq!(e.path(), "stage.creep_model.rate", "{e}");
    let f = ExperimentFile::from_toml("[stage.creep_model]\nrate_per_decade = 0.5\n").unwrap();
    let e = Experiment::new(f).unwrap_err();
    assert_eq!(e.path(), "stage.creep_model.rate_per_decade", "{e}");
    assert!(e.to_string().contains("[0, 0.1]"), "{e}");
    let f = ExperimentFile::from_toml("[stage.creep_model]\ntau_min_s = 1.0\ntau_max_s = 0.5\n")
        .unwrap();
    let e = Experiment::new(f).unwrap_err();
    assert_eq!(e.path(), "stage.creep_model.tau_max_s", "{e}");
}

/// The runner on the scripted [`TestStage`]: every written u is inside the
/// stage's range, and a stage error stops the run keeping what was recorded.
#[test]
fn runner_on_test_stage() {
    use piezolab_core::runner::MeasuredLoop;
    use piezolab_core::stage::StageError;
    use piezolab_core::stage::test_stage::TestStage;
    use piezolab_core::{Experiment, ExperimentFile};
    let exp = Experiment::new(ExperimentFile::default()).unwrap();
    // Readings far below the reference: PID winds up against the clamp.
    let st = TestStage::new(vec![0.0; 100], 0.0, 10.0).fail_at(50, StageError::Overrun);
    let mut l = MeasuredLoop::with_stage(&exp, Box::new(st)).unwrap();
    l.run_to_end();
    let out = l.finish();
    assert_eq!(out.trace.len(), 50);
    assert_eq!(out.stopped, Some(StageError::Overrun));
    assert!(out.trace.u.iter().all(|u| (0.0..=10.0).contains(u)));
    assert!(out.trace.u.contains(&10.0));
}

/// Runs the triangle on `cfg` and returns (stroke, mid-range gap / stroke,
/// end position).
fn triangle_loop(cfg: &StageConfig, substeps: usize) -> (f64, f64, f64) {
    let mut st = SimStage::with_substeps(cfg, TS, substeps).unwrap();
    let n = 2000;
    let mut up_mid = 0.0;
    let mut down_mid = 0.0;
    let mut top = 0.0;
    for k in 0..=n {
        let u = if k <= n / 2 {
            65.0 * k as f64 / (n / 2) as f64
        } else {
            65.0 * (n - k) as f64 / (n / 2) as f64
        };
        st.write(u).unwrap();
        let y = st.position_um();
        assert!(y.is_finite());
        if k == n / 4 {
            up_mid = y;
        }
        if k == n / 2 {
            top = y;
        }
        if k == 3 * n / 4 {
            down_mid = y;
        }
    }
    (top, (down_mid - up_mid) / top, st.position_um())
}

/// Fig. 1.2(a) through the whole default chain: a slow 0 → 65 → 0 V triangle
/// (1 s) gives a u–y loop whose descending branch lies above the ascending
/// one; at mid-range the gap is 8–16 % of the stroke (the default
/// Prandtl-Ishlinskii loop is 12 % wide; creep adds a little), and the loop
/// returns near its start (within creep's share of the stroke, < 3 %).
#[test]
fn major_loop_through_the_chain() {
    let cfg = StageConfig {
        noise_um: Some(0.0),
        ..StageConfig::default()
    };
    let (top, gap, end) = triangle_loop(&cfg, SUBSTEPS);
    println!(
        "stroke {top:.2} um, mid-range gap {:.1} %, end {end:.3} um",
        gap * 100.0
    );
    assert!((0.08..=0.16).contains(&gap), "{gap}");
    assert!(end.abs() < 0.03 * top, "{end}");
}

/// Every hysteresis model runs in the chain (creep off, no noise): the
/// hysteretic ones give a loop 8–16 % of the stroke wide at mid-range (each
/// is normalised to the same ≈ 12 % default major loop), `none` gives no
/// loop; the stroke is the same ≈ 46 µm for all hysteretic ones (the
/// normalisation contract of the hysteresis module), and ≈ 30 µm for `none`,
/// the linear stage at the small-signal gain (0.46 µm/V × 65 V), and doubling the sub-steps moves none of these
/// figures by more than 1e-6.
#[test]
fn every_hysteresis_model_in_the_chain() {
    for kind in [
        HysteresisKind::None,
        HysteresisKind::PrandtlIshlinskii,
        HysteresisKind::BoucWen,
        HysteresisKind::Preisach,
        HysteresisKind::MaxwellSlip,
    ] {
        let cfg = StageConfig {
            noise_um: Some(0.0),
            creep: Some(false),
            hysteresis: Some(kind),
            ..StageConfig::default()
        };
        let (top, gap, end) = triangle_loop(&cfg, SUBSTEPS);
        let (top2, gap2, end2) = triangle_loop(&cfg, 2 * SUBSTEPS);
        println!(
            "{kind:?}: stroke {top:.3} um, gap {:.2} %, end {end:.4} um",
            gap * 100.0
        );
        if kind == HysteresisKind::None {
            assert!(gap.abs() < 0.005, "{kind:?}: {gap}");
        } else {
            assert!((0.08..=0.16).contains(&gap), "{kind:?}: {gap}");
        }
        let stroke = if kind == HysteresisKind::None {
            46.36 * piezolab_core::stage::sim::small_signal_fraction()
        } else {
            46.36
        };
        assert!((top - stroke).abs() < 0.5, "{kind:?}: {top}");
        assert!(end.abs() < 0.05, "{kind:?}: {end}");
        for (a, b) in [(top, top2), (gap, gap2), (end, end2)] {
            assert!((a - b).abs() < 1e-6, "{kind:?}: {a} vs {b}");
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(32))]

    /// Whatever valid stage and input (any hysteresis model, noise, seed,
    /// forces, u anywhere in or beyond the amplifier's range), the readings
    /// stay finite and inside the DAQ's ±100 µm, and nothing panics.
    #[test]
    fn readings_finite_and_in_range(
        kind in 0usize..5,
        creep in proptest::bool::ANY,
        noise in 0.0f64..1.0,
        seed in proptest::num::u64::ANY,
        amp in -5.0f64..5.0,
        u in proptest::collection::vec(-50.0f64..250.0, 200),
    ) {
        let kinds = [
            HysteresisKind::None,
            HysteresisKind::PrandtlIshlinskii,
            HysteresisKind::BoucWen,
            HysteresisKind::Preisach,
            HysteresisKind::MaxwellSlip,
        ];
        let mut cfg = force(DisturbanceKind::Impulse, 0.02, amp, 0.01);
        cfg.hysteresis = Some(kinds[kind]);
        cfg.creep = Some(creep);
        cfg.noise_um = Some(noise);
        cfg.seed = seed;
        cfg.u_min_v = Some(-50.0);
        cfg.u_max_v = Some(250.0);
        let mut st = SimStage::new(&cfg, TS).unwrap();
        for &uk in &u {
            let y = st.read().unwrap();
            proptest::prop_assert!(y.is_finite() && y.abs() <= 100.0, "{}", y);
            st.write(uk).unwrap();
            proptest::prop_assert!((0.0..=150.0).contains(&st.amplifier_v()));
        }
    }
}
