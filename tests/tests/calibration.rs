//! The closed-loop calibration of the simulated PS1H80 stage (issue 10,
//! docs/calibration.md): the rows of the table, measured on the
//! default chain and on variants that change or switch off one part of the
//! chain at a time.
//!
//! `diagnosis_table` (ignored by default) prints the diagnosis table:
//! `cargo test --release -p piezolab-tests --test calibration -- --ignored --nocapture`.

use piezolab_core::ident::{self, Excitation};
use piezolab_core::runner::Loop;
use piezolab_core::stage::hysteresis::PiParams;
use piezolab_core::stage::sim::{Chain, Mechanics, SUBSTEPS, SimStage};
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
    let mut l = Loop::with_stage(&exp, v.stage()).expect("loop");
    l.run_to_end();
    let out = l.finish();
    assert!(out.stopped.is_none(), "{}: stopped", v.name);
    out.summary.metrics
}

/// Fig. 2.6: 0 → 5 µm at 10 ms (shared/spec/examples/step-pseudo-mpc.toml).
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
    let k_lin = 0.64; // the default PI model's linear term (slope after a reversal)
    vec![
        base.clone(),
        with("hysteresis none (gain as is)", &|v| {
            v.cfg.hysteresis = Some(HysteresisKind::None)
        }),
        with("hysteresis none at small-signal gain", &|v| {
            v.cfg.hysteresis = Some(HysteresisKind::None);
            v.chain.mechanics.gain_um_per_v *= k_lin;
        }),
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

/// The chain built up from the nominal plant: the mechanics of (2.2)
/// (THESIS-NOTES), linear, no creep, no amplifier pole, no noise, no
/// quantisation; then one part added at a time.
fn build_up() -> Vec<Variant> {
    let k_lin = 0.64;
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
                gain_um_per_v: 0.4646,
            },
            amp_bandwidth_hz: f64::INFINITY,
            quantise: false,
            ..Chain::PS1H80
        },
    };
    // Cumulative: each row adds one part to the row above.
    let steps: [(&'static str, &dyn Fn(&mut Variant)); 6] = [
        ("+ amplifier pole 6 kHz", &|v| {
            v.chain.amp_bandwidth_hz = 6000.0
        }),
        ("+ PI hysteresis (K/0.64)", &|v| {
            v.cfg.hysteresis = None;
            v.chain.mechanics.gain_um_per_v /= k_lin;
        }),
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

/// Explores creep and noise choices: calibrates the mechanics for each and
/// prints the rows (`-- --ignored --nocapture explore`).
#[test]
#[ignore]
fn explore() {
    let tau: f64 = std::env::var("TAU_MIN")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.1);
    let rate: f64 = std::env::var("RATE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.015);
    let noise: f64 = std::env::var("NOISE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.003);
    let mut v = default_variant();
    v.name = "explore";
    v.cfg.noise_um = Some(noise);
    v.cfg.creep_model = Some(piezolab_core::stage::creep::CreepParams {
        tau_min_s: tau,
        rate_per_decade: rate,
        ..Default::default()
    });
    v.chain.mechanics = calibrate_mechanics(&v, [580.4, 0.295, 0.7131]);
    let r = rows(&v);
    let id = identify(&v);
    print_rows(&v, &r, &id);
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
