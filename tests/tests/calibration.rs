//! The closed-loop calibration of the simulated PS1H80 stage (issue 10,
//! docs/calibration.md): the rows of the table, measured on the
//! default chain and on variants that change or switch off one part of the
//! chain at a time.
//!
//! `diagnosis_table` (ignored by default) prints the diagnosis table:
//! `cargo test --release -p piezolab-tests --test calibration -- --ignored --nocapture`.

use piezolab_core::ident::{self, Excitation};
use piezolab_core::runner::MeasuredLoop;
use piezolab_core::stage::hysteresis::PiParams;
use piezolab_core::stage::sim::{Chain, Mechanics, SUBSTEPS, SimStage, small_signal_fraction};
use piezolab_core::stage::{HysteresisKind, Stage, StageConfig};
use piezolab_core::{Experiment, ExperimentFile, metrics::Metrics};

const TS: f64 = 5e-4;
const THESIS: [f64; 4] = [0.1993, 0.3411, 0.4283, 0.2873];

/// A simulated stage: its `[stage]` table and the chain behind it.
#[derive(Clone)]
struct Variant {
    name: &'static str,
    cfg: StageConfig,
    chain: Chain,
}

impl Variant {
    fn stage(&self) -> Box<dyn Stage> {
        Box::new(SimStage::with_chain(&self.cfg, TS, SUBSTEPS, &self.chain).expect("stage"))
    }
}

fn run(v: &Variant, reference: &str, controller: &str, dur: f64, ss: f64) -> Metrics {
    let text = format!(
        "[run]\nsample_time_s = {TS}\nduration_s = {dur}\nsteady_state_from_s = {ss}\n\
         [reference]\n{reference}\n[controller]\n{controller}\n"
    );
    let exp = Experiment::new(ExperimentFile::from_toml(&text).expect("parses")).expect("valid");
    let mut l = MeasuredLoop::with_stage(&exp, v.stage()).expect("loop");
    l.run_to_end();
    let out = l.finish();
    assert!(out.stopped.is_none(), "{}: stopped", v.name);
    out.summary.metrics
}

/// Fig. 2.6: 0 → 5 µm at 10 ms (examples/step-pseudo-mpc.toml).
const STEP_10MS: &str = "kind = \"step\"\nfrom_um = 0.0\nto_um = 5.0\nat_s = 0.01";
/// Fig. 3.1, 3.22: 0 → 5 µm at t = 0 (THESIS-NOTES, "Steps and preview").
const STEP_0: &str = "kind = \"step\"\nfrom_um = 0.0\nto_um = 5.0\nat_s = 0.0";
const PSEUDO_MPC: &str =
    "kind = \"pseudo-mpc\"\nhorizon = 5\npoles = [0.3, 0.3, 0.2, 0.2]\nrls_lambda = 1.0";
const PPF: &str = "kind = \"ppf-dsmc\"\nzone = \"modified\"\nmu0 = 10.0\nmu_inf = 0.5\n\
    delta_upper0 = 2.0\ndelta_lower0 = 1.0\nlambda = 0.1\nkappa = 0.05\nk_sw = 0.02\ngamma = 0.001";
const PID: &str = "kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0";

fn sine(f: f64) -> String {
    format!(
        "kind = \"sine\"\namplitude_um = 4.0\nfrequency_hz = {f}\n\
         phase_rad = -1.5707963267948966\noffset_um = 6.0"
    )
}

fn dsmc(lambda: f64) -> String {
    format!("kind = \"dsmc\"\nlambda = {lambda}\nk_sw = 0.02")
}

const LAMBDAS: [f64; 3] = [0.1, 0.5, 0.9];

/// The rows on one stage.
#[derive(Debug)]
struct Rows {
    /// Pseudo MPC step: settling samples, MAXTE_ss, RMSTE_ss.
    pmpc: (f64, f64, f64),
    /// DSMC step at t = 0, λ = 0.1/0.5/0.9: settling ms, overshoot %, RMSTE_ss.
    dsmc_step: [(f64, f64, f64); 3],
    /// DSMC 10 Hz sine RMSTE_ss at λ = 0.1/0.5/0.9.
    dsmc_sine: [f64; 3],
    /// PPF-DSMC step: overshoot %, MAXTE_ss, RMSTE_ss.
    ppf_step: (f64, f64, f64),
    /// 1 Hz MAXTE_ss: PID, PPF-DSMC.
    one_hz: (f64, f64),
}

fn rows(v: &Variant) -> Rows {
    let m = run(v, STEP_10MS, PSEUDO_MPC, 0.5, 0.1);
    let pmpc = (
        m.settling_time_s.map_or(f64::NAN, |t| t / TS),
        m.maxte_ss_um,
        m.rmste_ss_um,
    );
    let dsmc_step = LAMBDAS.map(|l| {
        let m = run(v, STEP_0, &dsmc(l), 0.3, 0.1);
        (
            m.settling_time_s.map_or(f64::NAN, |t| t * 1e3),
            m.overshoot_pct.unwrap_or(f64::NAN),
            m.rmste_ss_um,
        )
    });
    let dsmc_sine = LAMBDAS.map(|l| run(v, &sine(10.0), &dsmc(l), 1.0, 0.2).rmste_ss_um);
    let m = run(v, STEP_0, PPF, 0.5, 0.2);
    let ppf_step = (
        m.overshoot_pct.unwrap_or(f64::NAN),
        m.maxte_ss_um,
        m.rmste_ss_um,
    );
    let one_hz = (
        run(v, &sine(1.0), PID, 2.0, 1.0).maxte_ss_um,
        run(v, &sine(1.0), PPF, 2.0, 1.0).maxte_ss_um,
    );
    Rows {
        pmpc,
        dsmc_step,
        dsmc_sine,
        ppf_step,
        one_hz,
    }
}

/// The thesis's identification (Sec. 2.3.2, default excitation, seed 1) on
/// a variant: (a1, a2, b1, b2, static gain).
fn identify(v: &Variant) -> [f64; 5] {
    let mut st = v.stage();
    let u = ident::random_steps(&Excitation::default(), TS);
    let mut y = Vec::with_capacity(u.len());
    for &uk in &u {
        y.push(st.read().expect("read"));
        st.write(uk).expect("write");
    }
    let f = ident::fit_arx(&u, &y, 2, 2).expect("fit");
    [
        f.model.a[0],
        f.model.a[1],
        f.model.b[0],
        f.model.b[1],
        f.model.static_gain(),
    ]
}

/// The largest relative distance of an identification to (2.2) and its gain.
fn ident_error(id: &[f64; 5]) -> f64 {
    let mut worst = (id[4] / 0.4646 - 1.0).abs();
    for i in 0..4 {
        worst = worst.max((id[i] / THESIS[i] - 1.0).abs());
    }
    worst
}

fn default_variant() -> Variant {
    Variant {
        name: "default ps1h80",
        cfg: StageConfig::default(),
        chain: Chain::PS1H80,
    }
}

/// The default chain with one part changed or switched off.
fn variants() -> Vec<Variant> {
    let base = default_variant();
    let with = |name: &'static str, f: &dyn Fn(&mut Variant)| {
        let mut v = base.clone();
        v.name = name;
        f(&mut v);
        v
    };
    vec![
        base.clone(),
        with("hysteresis none (linear at the small-signal gain)", &|v| {
            v.cfg.hysteresis = Some(HysteresisKind::None)
        }),
        with(
            "hysteresis none at the major-loop gain (its former meaning)",
            &|v| {
                v.cfg.hysteresis = Some(HysteresisKind::None);
                v.chain.mechanics.gain_um_per_v /= small_signal_fraction();
            },
        ),
        with(
            "PI: 40 operators (slope after reversal grows sooner)",
            &|v| {
                v.cfg.prandtl_ishlinskii = Some(PiParams {
                    operators: 40,
                    ..PiParams::default()
                })
            },
        ),
        with("no amplifier pole", &|v| {
            v.chain.amp_bandwidth_hz = f64::INFINITY
        }),
        with("mechanics of (2.2): 580.4 Hz, zeta 0.295", &|v| {
            v.chain.mechanics = Mechanics {
                wn_rad_s: std::f64::consts::TAU * 580.4,
                zeta: 0.295,
                ..v.chain.mechanics
            }
        }),
        with("damping zeta x2", &|v| v.chain.mechanics.zeta *= 2.0),
        with("noise 0", &|v| v.cfg.noise_um = Some(0.0)),
        with("noise 0.0015 um", &|v| v.cfg.noise_um = Some(0.0015)),
        with("no quantisation", &|v| v.chain.quantise = false),
        with("sensor noise 0.003 through a 200 Hz low-pass", &|v| {
            v.chain.noise_corner_hz = 200.0
        }),
        with("sensor noise 0.0015 + amplifier noise 2 mV", &|v| {
            v.cfg.noise_um = Some(0.0015);
            v.chain.amp_noise_v = 0.002;
        }),
        with("creep off", &|v| v.cfg.creep = Some(false)),
    ]
}

/// A change to a variant.
type Change = dyn Fn(&mut Variant);

/// The chain built up from the nominal plant: the mechanics of (2.2)
/// (THESIS-NOTES), linear, no creep, no amplifier pole, no noise, no
/// quantisation; then one part added at a time.
fn build_up() -> Vec<Variant> {
    let l0 = Variant {
        name: "linear (2.2) mechanics, nothing else",
        cfg: StageConfig {
            hysteresis: Some(HysteresisKind::None),
            creep: Some(false),
            noise_um: Some(0.0),
            ..StageConfig::default()
        },
        chain: Chain {
            mechanics: Mechanics {
                wn_rad_s: std::f64::consts::TAU * 580.4,
                zeta: 0.295,
                // `none` runs at the small-signal fraction of K: 0.4646 µm/V.
                gain_um_per_v: 0.4646 / small_signal_fraction(),
            },
            amp_bandwidth_hz: f64::INFINITY,
            quantise: false,
            ..Chain::PS1H80
        },
    };
    // Cumulative: each row adds one part to the row above.
    let steps: [(&'static str, &Change); 6] = [
        ("+ amplifier pole 6 kHz", &|v| {
            v.chain.amp_bandwidth_hz = 6000.0
        }),
        (
            "+ PI hysteresis (the same K: its slope after a reversal)",
            &|v| v.cfg.hysteresis = None,
        ),
        ("+ quantisation", &|v| v.chain.quantise = true),
        ("+ noise 0.002", &|v| v.cfg.noise_um = Some(0.002)),
        ("+ noise 0.003 (instead)", &|v| v.cfg.noise_um = Some(0.003)),
        ("+ creep", &|v| v.cfg.creep = None),
    ];
    let mut out = vec![l0.clone()];
    let mut v = l0;
    for (name, f) in steps {
        f(&mut v);
        v.name = name;
        out.push(v.clone());
    }
    out
}

/// Prints the build-up table of docs/calibration.md.
#[test]
#[ignore]
fn build_up_table() {
    println!();
    for v in build_up() {
        let r = rows(&v);
        let id = identify(&v);
        print_rows(&v, &r, &id);
    }
}

fn print_rows(v: &Variant, r: &Rows, id: &[f64; 5]) {
    let f = |x: f64| format!("{x:.4}");
    let st: Vec<String> = r
        .dsmc_step
        .iter()
        .map(|(s, o, e)| format!("{s:.1} ms/{o:.1} %/{e:.4}"))
        .collect();
    println!(
        "| {} | {:.0}; {}; {} | {} | {} | {:.2} %; {}; {} | {}; {} | {} | {:.1} % |",
        v.name,
        r.pmpc.0,
        f(r.pmpc.1),
        f(r.pmpc.2),
        st.join(", "),
        r.dsmc_sine.map(f).join(" / "),
        r.ppf_step.0,
        f(r.ppf_step.1),
        f(r.ppf_step.2),
        f(r.one_hz.0),
        f(r.one_hz.1),
        id.map(|x| format!("{x:.3}")).join(", "),
        100.0 * ident_error(id),
    );
}

/// Prints the diagnosis table of docs/calibration.md.
#[test]
#[ignore]
fn diagnosis_table() {
    println!();
    println!(
        "| variant | pMPC step: samples; MAXTE; RMSTE | DSMC step λ=0.1/0.5/0.9: settling/overshoot/RMSTE | DSMC 10 Hz RMSTE λ=0.1/0.5/0.9 | PPF step: overshoot; MAXTE; RMSTE | 1 Hz MAXTE PID; PPF | ident a1, a2, b1, b2, gain | worst ident error |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for v in variants() {
        let r = rows(&v);
        let id = identify(&v);
        print_rows(&v, &r, &id);
    }
}

/// Nelder-Mead over (f_n, ζ, K) so that the thesis's identification on
/// `base` (seeds 1–3) gives (2.2): the squared distance of the identified
/// coefficients to (2.2) plus the squared relative static-gain error.
fn calibrate_mechanics(base: &Variant, start: [f64; 3]) -> Mechanics {
    let mech = |x: &[f64; 3]| Mechanics {
        wn_rad_s: std::f64::consts::TAU * x[0],
        zeta: x[1],
        gain_um_per_v: x[2],
    };
    let cost = |x: &[f64; 3]| -> f64 {
        if !(x[0] > 100.0 && x[1] > 0.01 && x[1] < 1.0 && x[2] > 0.0) {
            return 1e9;
        }
        let mut v = base.clone();
        v.chain.mechanics = mech(x);
        let mut c = 0.0;
        for seed in 1..=3 {
            let exc = Excitation {
                seed,
                ..Excitation::default()
            };
            let mut st = v.stage();
            let u = ident::random_steps(&exc, TS);
            let y: Vec<f64> = u
                .iter()
                .map(|&uk| {
                    let y = st.read().expect("read");
                    st.write(uk).expect("write");
                    y
                })
                .collect();
            let f = ident::fit_arx(&u, &y, 2, 2).expect("fit");
            let th = [f.model.a[0], f.model.a[1], f.model.b[0], f.model.b[1]];
            for i in 0..4 {
                c += (th[i] / THESIS[i] - 1.0).powi(2);
            }
            c += (f.model.static_gain() / 0.4646 - 1.0).powi(2);
        }
        c
    };
    let mut simplex = vec![
        start,
        [start[0] * 1.05, start[1], start[2]],
        [start[0], start[1] * 0.85, start[2]],
        [start[0], start[1], start[2] * 1.05],
    ];
    let mut f: Vec<f64> = simplex.iter().map(cost).collect();
    for _ in 0..120 {
        let mut idx: Vec<usize> = (0..4).collect();
        idx.sort_by(|&a, &b| f[a].total_cmp(&f[b]));
        simplex = idx.iter().map(|&i| simplex[i]).collect();
        f = idx.iter().map(|&i| f[i]).collect();
        let mut c = [0.0; 3];
        for p in &simplex[..3] {
            for j in 0..3 {
                c[j] += p[j] / 3.0;
            }
        }
        let lerp = |t: f64| -> [f64; 3] {
            let mut r = [0.0; 3];
            for j in 0..3 {
                r[j] = c[j] + t * (simplex[3][j] - c[j]);
            }
            r
        };
        let xr = lerp(-1.0);
        let fr = cost(&xr);
        if fr < f[0] {
            let xe = lerp(-2.0);
            let fe = cost(&xe);
            (simplex[3], f[3]) = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < f[2] {
            (simplex[3], f[3]) = (xr, fr);
        } else {
            let xc = lerp(0.5);
            let fc = cost(&xc);
            if fc < f[3] {
                (simplex[3], f[3]) = (xc, fc);
            } else {
                let best = simplex[0];
                for i in 1..4 {
                    for (x, b) in simplex[i].iter_mut().zip(best) {
                        *x = b + 0.5 * (*x - b);
                    }
                    f[i] = cost(&simplex[i]);
                }
            }
        }
    }
    let i = (0..4).min_by(|&a, &b| f[a].total_cmp(&f[b])).unwrap_or(0);
    println!(
        "calibrated: f_n = {:.2} Hz, zeta = {:.4}, K = {:.4} um/V (cost {:.2e})",
        simplex[i][0], simplex[i][1], simplex[i][2], f[i]
    );
    mech(&simplex[i])
}

/// The calibration of the ps1h80 preset's mechanics ([`Chain::PS1H80`]'s):
/// `cargo test --release -p piezolab-tests --test calibration -- --ignored --nocapture calibrate_ps1h80`.
#[test]
#[ignore]
fn calibrate_ps1h80() {
    let v = default_variant();
    let m = calibrate_mechanics(&v, [580.4, 0.295, 0.7131]);
    let mut c = v.clone();
    c.chain.mechanics = m;
    println!("identified {:?}", identify(&c));
}

// ------------------------------------------------------------ the rows

/// The default ps1h80 stage through the normal runner (the stage the lab
/// and `hw-bridge run` build from `[stage]`).
fn default_rows() -> Rows {
    rows(&default_variant())
}

fn within(x: f64, thesis: f64, factor: f64) -> bool {
    x >= thesis / factor && x <= thesis * factor
}

/// Row 1, Fig. 2.6 (Sec. 2.6.1): the pseudo MPC settles on the 0 → 5 µm
/// step in 8 samples (±2) with a steady MAXTE and RMSTE within a factor 1.5
/// of the thesis's 0.01 µm and 0.0035 µm (measured: 8 samples, 0.011 µm,
/// 0.0035 µm; before the calibration 0.017 µm and 0.0050 µm: the sensor
/// noise, now 2 nm RMS, is fitted to this figure).
#[test]
fn row1_pseudo_mpc_step_fig_2_6_within_1_5x() {
    let (k, maxte, rmste) = default_rows().pmpc;
    eprintln!("pseudo MPC: {k} samples, MAXTE_ss {maxte:.4}, RMSTE_ss {rmste:.4}");
    assert!((6.0..=10.0).contains(&k), "{k}");
    assert!(within(maxte, 0.01, 1.5), "{maxte}");
    assert!(within(rmste, 0.0035, 1.5), "{rmste}");
}

/// Row 2, Fig. 3.1 (Sec. 3.3.2), from λ = 0.5 up: on the 0 → 5 µm step at
/// t = 0 the settling time grows with λ (3.0 → 19 ms measured, 19 ms being
/// the λ^k decay of (3.19)) and neither λ overshoots by more than 2 %.
#[test]
fn row2_dsmc_step_settling_grows_with_lambda_from_0_5_fig_3_1() {
    let r = default_rows().dsmc_step;
    eprintln!("DSMC step (settling ms, overshoot %, RMSTE_ss µm) at λ = {LAMBDAS:?}: {r:?}");
    assert!(r[2].0 > r[1].0, "{r:?}");
    assert!(r[1].1 < 2.0 && r[2].1 < 2.0, "{r:?}");
}

/// Known deviation from Fig. 3.1, row 2, at λ = 0.1: the step overshoots by
/// about 10 % (thesis: settling grows with λ, so λ = 0.1 is the fastest)
/// and settles later than λ = 0.5 (5 ms against 3 ms). Diagnosis
/// (docs/calibration.md): the amplifier's 6 kHz pole (Sec. 2.3.1) alone
/// takes the linear (2.2) plant from 0.4 % to 12 % overshoot: the near
/// dead-beat inversion (3.10) sends a 10 V first sample whose response the
/// pole shrinks from (2.2)'s b1 = 0.428 to 0.400 µm/V, and the disturbance
/// estimate (2.16) doubles that miss the next sample. (2.2) itself, an exact
/// ZOH second-order model (THESIS-NOTES), shows no such pole; the sim keeps
/// the pole the thesis states. Before the calibration: 18 % overshoot.
#[test]
fn known_deviation_dsmc_lambda_0_1_step_overshoots_about_10_pct() {
    let r = default_rows().dsmc_step;
    assert!((5.0..=15.0).contains(&r[0].1), "{r:?}");
    assert!(r[0].0 > r[1].0, "{r:?}");
}

/// Known deviation from Sec. 3.3.2, row 2: the steady RMSTE of DSMC after
/// the step is 0.011–0.020 µm for λ = 0.9…0.1 with the switching gain of
/// Table 3.1, K_sw = 0.02 (thesis: 0.0039 µm whatever λ), i.e. 2.8–5.2
/// times the thesis's figure. Diagnosis: on any plant that follows (2.2)
/// the switching term keeps S alternating by ±K_sw, so e alternates by
/// K_sw/(1 + λ) = 0.018/0.013/0.011 µm (3.13); the amplifier pole damps that
/// Nyquist alternation (0.005 µm), but sensor noise and the DAQ's 3 nm
/// codes randomise sign(S_k), and a random ±K_sw is not filtered. With
/// K_sw = 0.002 (the thesis gives none for Sec. 3.3.2) the rows land at
/// 0.0065/0.0046/0.0041 µm: within 1.5 of 0.0039 µm for λ ≥ 0.5.
#[test]
fn known_deviation_dsmc_step_rmste_3x_thesis_with_k_sw_0_02() {
    let v = default_variant();
    let r = default_rows().dsmc_step;
    for x in &r {
        assert!(x.2 > 2.0 * 0.0039, "{r:?}");
    }
    let small: Vec<f64> = LAMBDAS
        .iter()
        .map(|&l| {
            run(
                &v,
                STEP_0,
                &format!("kind = \"dsmc\"\nlambda = {l}\nk_sw = 0.002"),
                0.3,
                0.1,
            )
            .rmste_ss_um
        })
        .collect();
    eprintln!("DSMC step RMSTE_ss, K_sw = 0.02: {r:?}; K_sw = 0.002: {small:?}");
    assert!(
        within(small[1], 0.0039, 1.5) && within(small[2], 0.0039, 1.5),
        "{small:?}"
    );
}

/// Known deviation from Fig. 3.4, row 3: on the standard 10 Hz sine the
/// DSMC error falls with λ (0.040/0.018/0.015 µm at λ = 0.1/0.5/0.9;
/// thesis: it grows). Diagnosis: the build-up of docs/calibration.md shows
/// the Prandtl-Ishlinskii hysteresis alone taking λ = 0.1 from 0.005 to
/// 0.028 µm while λ = 0.9 moves from 0.004 to 0.009 µm: along the sine the
/// local slope climbs from the small-signal gain to 1.56 times it as the
/// play operators engage, a model error the near dead-beat λ = 0.1
/// tolerates least; the p̃/(1 − λ) growth of (3.19) is smaller than that.
/// At 40 Hz, where p̃ matters, the error does grow with λ
/// (claims_smc.rs, `dsmc_sine_error_grows_with_lambda_fig_3_4`).
#[test]
fn known_deviation_dsmc_10hz_error_falls_with_lambda_fig_3_4() {
    let r = default_rows().dsmc_sine;
    eprintln!("DSMC 10 Hz RMSTE_ss at λ = {LAMBDAS:?}: {r:?}");
    assert!(r[0] > r[1] && r[1] > r[2], "{r:?}");
}

/// Row 4, Fig. 3.22, what reproduces: with the modified zone (3.60) the
/// PPF-DSMC step has no offset (the steady error's mean is below 2 nm) and
/// its steady RMSTE is within a factor 1.75 of the thesis's 0.012 µm
/// (measured 0.021 µm).
///
/// Known deviation, same figure: the overshoot is about 1 % (thesis: none)
/// and the steady MAXTE 0.05 µm is 2.5 times the thesis's 0.02 µm: the same
/// randomised switching as row 2 (K_sw = 0.02, λ = 0.1 in Table 3.1).
#[test]
fn known_deviation_ppf_dsmc_step_fig_3_22_maxte_2_5x_no_offset() {
    let (os, maxte, rmste) = default_rows().ppf_step;
    eprintln!("PPF-DSMC step: overshoot {os:.2} %, MAXTE_ss {maxte:.4}, RMSTE_ss {rmste:.4}");
    assert!(within(rmste, 0.012, 1.75), "{rmste}");
    assert!(maxte > 1.5 * 0.02 && maxte < 4.0 * 0.02, "{maxte}");
    assert!(os < 3.0, "{os}");
    let text = format!(
        "[run]\nsample_time_s = {TS}\nduration_s = 0.5\nsteady_state_from_s = 0.2\n\
         [reference]\n{STEP_0}\n[controller]\n{PPF}\n"
    );
    let exp = Experiment::new(ExperimentFile::from_toml(&text).expect("parses")).expect("valid");
    let out = piezolab_core::runner::run(&exp).expect("runs");
    let tail = &out.trace.e[exp.k_ss()..];
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    assert!(mean.abs() < 0.002, "offset {mean}");
}

/// Known deviation from Fig. 3.33, row 5: at 1 Hz the steady MAXTE is
/// 0.040 µm for the PID (3.109) and 0.056 µm for PPF-DSMC (thesis: below
/// 0.02 µm for both). For the PID it is the law's own lag: on the nominal
/// plant (2.2) itself, without noise, the same PID leaves 0.036 µm; for
/// PPF-DSMC it is the switching chatter of rows 2 and 4 (0.018 µm on the
/// noise-free nominal plant).
#[test]
fn known_deviation_fig_3_33_1hz_maxte_pid_is_the_law_ppf_the_chatter() {
    let (pid, ppf) = default_rows().one_hz;
    assert!(pid > 0.02 && pid < 0.06, "{pid}");
    assert!(ppf > 0.02 && ppf < 0.1, "{ppf}");
    let text = format!(
        "[run]\nsample_time_s = {TS}\nduration_s = 2.0\nsteady_state_from_s = 1.0\n\
         [stage]\npreset = \"nominal\"\n[reference]\n{}\n[controller]\n{PID}\n",
        sine(1.0)
    );
    let exp = Experiment::new(ExperimentFile::from_toml(&text).expect("parses")).expect("valid");
    let m = piezolab_core::runner::run(&exp)
        .expect("runs")
        .summary
        .metrics;
    eprintln!(
        "1 Hz MAXTE_ss: PID {pid:.4}, PPF {ppf:.4}; PID on nominal {:.4}",
        m.maxte_ss_um
    );
    assert!(m.maxte_ss_um > 0.03, "{}", m.maxte_ss_um);
}

/// The identification fit after the closed-loop calibration (Sec. 2.3.2):
/// every coefficient and the static gain within 5 % of (2.2).
#[test]
fn identification_within_5_pct_of_2_2() {
    let id = identify(&default_variant());
    eprintln!("identified a1, a2, b1, b2, gain: {id:?}");
    assert!(ident_error(&id) < 0.05, "{id:?}");
}

// ----------------------------------------------------- hysteresis = "none"

fn sine_rmste(stage: &str, ctrl: &str) -> (f64, Vec<String>) {
    let text = format!(
        "[run]\nsample_time_s = {TS}\nduration_s = 1.0\nsteady_state_from_s = 0.2\n\
         [stage]\n{stage}\n[reference]\n{}\n[controller]\n{ctrl}\n",
        sine(10.0)
    );
    let exp = Experiment::new(ExperimentFile::from_toml(&text).expect("parses")).expect("valid");
    let codes = exp.warnings().iter().map(|w| w.code.to_string()).collect();
    let out = piezolab_core::runner::run(&exp).expect("runs");
    assert!(out.stopped.is_none());
    (out.summary.metrics.rmste_ss_um, codes)
}

/// `hysteresis = "none"` is the linear stage at the small-signal gain: MPC,
/// DSMC and DISMC designed on (2.2) track the 10 Hz standard sine on it
/// with a steady RMSTE of the same order as with hysteresis on (within a
/// factor 3 either way; before, at the major-loop gain: 4.70, 7.54 and
/// 1.14 µm against 0.03–0.07 µm), and no run is warned.
#[test]
fn hysteresis_none_controllable_same_order_as_hysteresis_on() {
    for ctrl in [
        "kind = \"mpc\"\nhorizon = 5".to_string(),
        dsmc(0.1),
        "kind = \"dismc\"\nki = 1000.0\nchi = 0.9".to_string(),
    ] {
        let (on, w_on) = sine_rmste("preset = \"ps1h80\"", &ctrl);
        let (off, w_off) = sine_rmste("preset = \"ps1h80\"\nhysteresis = \"none\"", &ctrl);
        eprintln!(
            "{}: RMSTE_ss hysteresis on {on:.4}, none {off:.4}",
            ctrl.lines().next().unwrap_or("")
        );
        assert!(off < 3.0 * on && off > on / 3.0, "{ctrl}: {on} {off}");
        assert!(
            !w_on
                .iter()
                .chain(&w_off)
                .any(|c| c == "stage-model-mismatch")
        );
    }
}

/// A stage whose small-signal gain departs from the law's model by more
/// than ±30 % is warned (`stage-model-mismatch`): a law given a model at
/// 1.6 times (2.2)'s gain on the default stage; a PID (no model) is not.
#[test]
fn model_mismatch_warned() {
    let model = "[controller.model]\na = [0.1993, 0.3411]\nb = [0.6853, 0.4597]";
    let (_, w) = sine_rmste("preset = \"ps1h80\"", &format!("{}\n{model}", dsmc(0.5)));
    assert!(w.iter().any(|c| c == "stage-model-mismatch"), "{w:?}");
    let (_, w) = sine_rmste("preset = \"ps1h80\"", PID);
    assert!(w.is_empty(), "{w:?}");
}
