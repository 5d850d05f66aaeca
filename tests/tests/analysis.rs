//! The closed-loop analysis agrees with simulation on the nominal linear
//! plant (`preset = "nominal"`, the model (2.2), no noise): the predicted
//! poles give the simulated step response, the predicted |W_c| at a
//! frequency is the simulated sine's gain within 1 %, the predicted
//! disturbance response is the simulated one, and the predicted error
//! dynamics (3.19), (3.46), (4.49) are the simulated errors'.

use piezolab_core::analysis::{self, LinearLoop, Options, Report, filter};
use piezolab_core::params::{Params, Value};
use piezolab_core::poly::{Complex, from_roots};
use piezolab_core::reference::ReferenceConfig;
use piezolab_core::runner::{self, Trace};
use piezolab_core::stage::{DisturbanceConfig, DisturbanceKind, Preset};
use piezolab_core::tune::design;
use piezolab_core::{Experiment, ExperimentFile};

fn table(pairs: &[(&str, Value)]) -> Params {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect()
}

fn f(x: f64) -> Value {
    Value::Float(x)
}

fn kind(k: &str) -> (&'static str, Value) {
    ("kind", Value::Str(k.into()))
}

fn nominal(controller: Params, reference: ReferenceConfig, duration_s: f64) -> Experiment {
    let mut file = ExperimentFile::default();
    file.stage.preset = Preset::Nominal;
    file.reference = reference;
    file.run.duration_s = duration_s;
    file.run.steady_state_from_s = duration_s / 2.0;
    file.controller = controller;
    Experiment::new(file).unwrap()
}

fn step(at_s: f64) -> ReferenceConfig {
    ReferenceConfig::Step {
        from_um: 0.0,
        to_um: 5.0,
        at_s,
    }
}

fn sine(freq: f64) -> ReferenceConfig {
    ReferenceConfig::Sine {
        amplitude_um: 4.0,
        frequency_hz: freq,
        phase_rad: -std::f64::consts::FRAC_PI_2,
        offset_um: 6.0,
    }
}

fn run(exp: &Experiment) -> Trace {
    runner::run(exp).unwrap().trace
}

fn report(exp: &Experiment) -> Report {
    analysis::analyze(exp, &Options::default()).unwrap()
}

/// The step response predicted from the closed loop's POLES (the
/// characteristic polynomial rebuilt from them) and its numerator B T.
fn predicted_from_poles(cl: &LinearLoop, y_d: &[f64]) -> Vec<f64> {
    let p = cl.characteristic.trimmed();
    let mut den = from_roots(&cl.poles).scale(p.c[0]);
    den.lo = p.lo;
    let (num, _, _) = cl.numerators();
    filter(&num, &den, y_d)
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Amplitude and phase (rad) of the component at `freq` of `x` over its last
/// `samples` samples, by least squares on sin, cos and a constant (exact for
/// a steady sine plus offset, whole periods or not).
fn sine_fit(x: &[f64], ts: f64, freq: f64, samples: usize) -> (f64, f64) {
    let start = x.len() - samples;
    let (mut ss, mut sc, mut cc, mut s1, mut c1, mut xs, mut xc, mut x1) =
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (k, &v) in x.iter().enumerate().skip(start) {
        let w = 2.0 * std::f64::consts::PI * freq * k as f64 * ts;
        let (s, c) = w.sin_cos();
        ss += s * s;
        sc += s * c;
        cc += c * c;
        s1 += s;
        c1 += c;
        xs += v * s;
        xc += v * c;
        x1 += v;
    }
    // Solve the 3x3 normal equations [ss sc s1; sc cc c1; s1 c1 n] [a b d] = [xs xc x1].
    let m = [[ss, sc, s1], [sc, cc, c1], [s1, c1, samples as f64]];
    let rhs = [xs, xc, x1];
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(m);
    let col = |j: usize| {
        let mut mj = m;
        for i in 0..3 {
            mj[i][j] = rhs[i];
        }
        det(mj) / d
    };
    let (a, b) = (col(0), col(1));
    (a.hypot(b), b.atan2(a))
}

/// PID (3.109): the step response computed from the predicted closed-loop
/// poles is the simulated one, to rounding.
#[test]
fn pid_predicted_poles_give_simulated_step() {
    let exp = nominal(
        table(&[kind("pid"), ("kp", f(0.1)), ("ki", f(0.75)), ("kd", f(1.0))]),
        step(0.0),
        0.1,
    );
    let tr = run(&exp);
    let cl = report(&exp).closed_loop.unwrap();
    assert!(cl.stable);
    assert_eq!(cl.poles.len(), 4);
    let pred = predicted_from_poles(&cl, &tr.y_d);
    assert!(max_diff(&pred, &tr.y) < 1e-9, "{}", max_diff(&pred, &tr.y));
}

/// PID: |W_c| and arg W_c (2.49) at 20, 50 and 120 Hz equal the simulated
/// sine's gain within 1 % and its phase within 1°.
#[test]
fn pid_wc_matches_simulated_sine() {
    for freq in [20.0, 50.0, 120.0] {
        let exp = nominal(
            table(&[kind("pid"), ("kp", f(0.1)), ("ki", f(0.75)), ("kd", f(1.0))]),
            sine(freq),
            0.4,
        );
        let tr = run(&exp);
        let cl = report(&exp).closed_loop.unwrap();
        let w = cl.wc(freq, exp.ts());
        let (ay, py) = sine_fit(&tr.y, exp.ts(), freq, 400);
        let (ar, pr) = sine_fit(&tr.y_d, exp.ts(), freq, 400);
        let gain = ay / ar;
        assert!(
            (gain / w.abs() - 1.0).abs() < 0.01,
            "{freq} Hz: simulated {gain}, predicted {}",
            w.abs()
        );
        let dphi = (py - pr - w.arg()).rem_euclid(2.0 * std::f64::consts::PI);
        let dphi = dphi.min(2.0 * std::f64::consts::PI - dphi).to_degrees();
        assert!(dphi < 1.0, "{freq} Hz: phase off by {dphi}°");
    }
}

/// MPC (2.43)–(2.52), with its preview and its disturbance-estimate gain:
/// predicted poles give the simulated step (the step comes after the preview
/// window), and |W_c| at 50 Hz is the simulated sine's gain within 1 %.
#[test]
fn mpc_agrees_with_simulation() {
    let ctl = table(&[kind("mpc")]);
    let exp = nominal(ctl.clone(), step(0.01), 0.1);
    let tr = run(&exp);
    let cl = report(&exp).closed_loop.unwrap();
    assert!(cl.stable);
    let pred = predicted_from_poles(&cl, &tr.y_d);
    assert!(max_diff(&pred, &tr.y) < 1e-8, "{}", max_diff(&pred, &tr.y));
    let exp = nominal(ctl, sine(50.0), 0.4);
    let tr = run(&exp);
    let gain = sine_fit(&tr.y, exp.ts(), 50.0, 400).0 / sine_fit(&tr.y_d, exp.ts(), 50.0, 400).0;
    let w = report(&exp).closed_loop.unwrap().wc(50.0, exp.ts()).abs();
    assert!(
        (gain / w - 1.0).abs() < 0.01,
        "simulated {gain}, predicted {w}"
    );
}

/// Pseudo MPC with the RLS frozen (P_0 ≈ 0, so r̂ stays at r̂_0 = 0): the
/// predicted poles are the placed ones and give the simulated step.
#[test]
fn pseudo_mpc_agrees_with_simulation() {
    let exp = nominal(
        table(&[kind("pseudo-mpc"), ("rls_lambda", f(1e-12))]),
        step(0.01),
        0.1,
    );
    let tr = run(&exp);
    let cl = report(&exp).closed_loop.unwrap();
    let mut got: Vec<f64> = cl.poles.iter().map(|p| p.re).collect();
    got.sort_by(f64::total_cmp);
    for (g, want) in got.iter().zip([0.2, 0.2, 0.3, 0.3]) {
        assert!((g - want).abs() < 1e-6, "{:?}", cl.poles);
    }
    let pred = predicted_from_poles(&cl, &tr.y_d);
    assert!(max_diff(&pred, &tr.y) < 1e-8, "{}", max_diff(&pred, &tr.y));
}

/// The pole design (settling time 4 ms, ζ = 0.8): the analysed closed loop
/// has exactly the designed poles, and the simulated 0 → 5 µm step settles
/// (2 % band) within 1.5 × the asked time.
#[test]
fn pseudo_mpc_design_places_the_asked_poles() {
    let poles = design::pseudo_mpc_poles(0.004, 0.8, 0.0005, 4).unwrap();
    let exp = nominal(
        table(&[kind("pseudo-mpc"), ("poles", design::poles_value(&poles))]),
        step(0.01),
        0.1,
    );
    let cl = report(&exp).closed_loop.unwrap();
    let mut want: Vec<Complex> = Vec::new();
    for p in &poles {
        match *p {
            design::Pole::Real(x) => want.push(Complex::new(x, 0.0)),
            design::Pole::Pair { re, im } => {
                want.push(Complex::new(re, im));
                want.push(Complex::new(re, -im));
            }
        }
    }
    for w in &want {
        assert!(
            cl.poles.iter().any(|p| (*p - *w).abs() < 1e-6),
            "{w:?} not in {:?}",
            cl.poles
        );
    }
    let m = runner::run(&exp).unwrap().summary.metrics;
    let settle = m.settling_time_s.unwrap();
    assert!(settle <= 1.5 * 0.004, "settled in {settle} s");
}

/// Runs the recursion `e_{k+1} = Σ c_i e_{k−i}` from the first `c.len()`
/// simulated errors and returns the largest difference to the simulated rest.
fn free_run_error(c: &[f64], e: &[f64], from: usize) -> f64 {
    let mut pred = e[..from].to_vec();
    for k in from..e.len() {
        let v: f64 = c
            .iter()
            .enumerate()
            .map(|(i, ci)| ci * pred[k - 1 - i])
            .sum();
        pred.push(v);
    }
    max_diff(&pred, e)
}

/// The characteristic polynomial (monic, highest power first) rebuilt from poles,
/// as recursion coefficients c: z^d − c_0 z^{d−1} − … .
fn recursion_from_poles(poles: &[Complex]) -> Vec<f64> {
    from_roots(poles).c[1..].iter().map(|x| -x).collect()
}

/// DSMC with K_sw = 0: the simulated error follows (3.19), e_{k+1} = λ e_k,
/// the predicted error dynamics, from the first sample on.
#[test]
fn dsmc_error_dynamics_simulated() {
    let exp = nominal(
        table(&[kind("dsmc"), ("lambda", f(0.4)), ("k_sw", f(0.0))]),
        step(0.0),
        0.02,
    );
    let tr = run(&exp);
    let ed = report(&exp).error_dynamics.unwrap();
    let c = recursion_from_poles(&ed.poles);
    assert!(free_run_error(&c, &tr.e, 1) < 1e-9);
}

/// DISMC: the simulated error follows the two poles of (3.46) from e_0, e_1 on,
/// and the impulse response of the error dynamics starts 1, p1 + p2.
#[test]
fn dismc_error_dynamics_simulated() {
    let exp = nominal(
        table(&[kind("dismc"), ("ki", f(600.0)), ("chi", f(0.85))]),
        step(0.0),
        0.05,
    );
    let tr = run(&exp);
    let ed = report(&exp).error_dynamics.unwrap();
    let c = recursion_from_poles(&ed.poles);
    assert_eq!(c.len(), 2);
    assert!(
        free_run_error(&c, &tr.e, 2) < 1e-9,
        "{}",
        free_run_error(&c, &tr.e, 2)
    );
    assert_eq!(ed.impulse[0], 1.0);
}

/// DFISMC (α = 0.9, N = 40, fuzzy off): once the memory has filled, every
/// simulated error obeys (4.49) to rounding.
#[test]
fn dfismc_error_dynamics_simulated() {
    let n = 40;
    let exp = nominal(
        table(&[
            kind("dfismc"),
            ("ki", f(1000.0)),
            ("alpha", f(0.9)),
            ("memory", Value::Int(n)),
            ("fuzzy", Value::Bool(false)),
        ]),
        step(0.0),
        0.1,
    );
    let tr = run(&exp);
    let ed = report(&exp).error_dynamics.unwrap();
    let c: Vec<f64> = ed.polynomial[1..].iter().map(|x| -x).collect();
    let scale = tr.e.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let mut worst: f64 = 0.0;
    for k in (n as usize + 1)..tr.e.len() - 1 {
        let pred: f64 = c.iter().enumerate().map(|(i, ci)| ci * tr.e[k - i]).sum();
        worst = worst.max((tr.e[k + 1] - pred).abs());
    }
    assert!(worst < 1e-9 * scale, "one-step residual {worst}");
}

/// The disturbance response of the inversion laws and of MPC, through the
/// estimate (2.16)–(2.17): for a sine force p_k in (2.1) the simulated output
/// amplitude equals the predicted |R/P| (y = q R/P · p) within 1 %.
#[test]
fn disturbance_response_matches_simulation() {
    for ctl in [
        table(&[kind("dismc"), ("ki", f(1000.0)), ("chi", f(0.9))]),
        table(&[kind("mpc")]),
        table(&[kind("pid"), ("kp", f(0.1)), ("ki", f(0.75)), ("kd", f(1.0))]),
    ] {
        let freq = 50.0;
        let mut file = nominal(
            ctl,
            ReferenceConfig::Step {
                from_um: 5.0,
                to_um: 5.0,
                at_s: 0.0,
            },
            0.4,
        )
        .into_file();
        file.stage.disturbance.push(DisturbanceConfig {
            kind: DisturbanceKind::Sine,
            at_s: 0.0,
            amplitude_um: 0.5,
            duration_s: 0.0,
            frequency_hz: freq,
        });
        let exp = Experiment::new(file).unwrap();
        let tr = run(&exp);
        let cl = report(&exp).closed_loop.unwrap();
        let z = Complex::cis(2.0 * std::f64::consts::PI * freq * exp.ts());
        let w = (cl.r.eval_z(z) / cl.characteristic.eval_z(z)).abs();
        let gain = sine_fit(&tr.y, exp.ts(), freq, 400).0 / 0.5;
        assert!(
            (gain / w - 1.0).abs() < 0.01,
            "{}: simulated {gain}, predicted {w}",
            exp.controller_kind()
        );
    }
}

/// DSMC, Theorem 3.1 on the nominal plant (ε = 0, so γ = K_sw): the
/// simulated |S_k| stays within the predicted band (3.11) after one step and
/// |e_k| within the bound (3.12) once the initial error has decayed. On the
/// nominal plant S_{k+1} = −K_sw sign(S_k) (3.13) exactly, so |S| sits ON the
/// band's edge 2ε + γ = K_sw that (3.11) states as strict.
#[test]
fn dsmc_band_and_bound_hold() {
    let exp = nominal(
        table(&[kind("dsmc"), ("lambda", f(0.3)), ("k_sw", f(0.02))]),
        step(0.0),
        0.2,
    );
    let out = runner::run(&exp).unwrap();
    let b = report(&exp).dsmc.unwrap();
    assert!(b.theorem_applies);
    let s_col = out
        .trace
        .signal_names
        .iter()
        .position(|n| n == "s")
        .unwrap();
    let s = &out.trace.signals[s_col];
    for (k, sk) in s.iter().enumerate().skip(1) {
        assert!(
            sk.abs() <= b.band_um * (1.0 + 1e-9),
            "k = {k}: |S| = {}",
            sk.abs()
        );
    }
    for (k, e) in out.trace.e.iter().enumerate().skip(100) {
        assert!(
            e.abs() <= b.error_bound_um * (1.0 + 1e-9),
            "k = {k}: |e| = {}",
            e.abs()
        );
    }
}

/// PPF-DSMC with Table 3.1 (examples/step-ppf-dsmc.toml): the
/// switching-gain window (3.71)–(3.73) is empty (THESIS-NOTES), the initial
/// error lies in the initial zone, and the modified zone has no offset (3.62).
#[test]
fn ppf_table_3_1_numbers() {
    let text = std::fs::read_to_string(piezolab_tests::spec_examples().join("step-ppf-dsmc.toml"))
        .unwrap();
    let exp = Experiment::new(ExperimentFile::parse(&text).unwrap()).unwrap();
    let p = report(&exp).ppf_dsmc.unwrap();
    assert!(!p.window_open, "{p:?}");
    assert!(!p.k_sw_in_window);
    assert!(p.k_sw_max < p.k_sw_min);
    assert_eq!(p.offset_um, 0.0);
    assert_eq!(p.zone, "modified");
}

fn fopid(kp: f64, ki: f64, kd: f64, alpha: f64, beta: f64, memory: i64, foi: &str) -> Params {
    table(&[
        kind("fopid"),
        ("kp", f(kp)),
        ("ki", f(ki)),
        ("kd", f(kd)),
        ("alpha", f(alpha)),
        ("beta", f(beta)),
        ("memory", Value::Int(memory)),
        ("foi", Value::Str(foi.into())),
    ])
}

/// Fractional PI^αD^β (Table 4.1 row 1, N = 30), with the recursive and the
/// short-memory integral: the step response from the predicted poles is the
/// simulated one.
#[test]
fn fopid_predicted_poles_give_simulated_step() {
    for foi in ["recursive", "short-memory"] {
        let exp = nominal(
            fopid(0.3635, 0.8845, 0.4924, 0.9875, 0.1125, 30, foi),
            step(0.0),
            0.1,
        );
        let tr = run(&exp);
        let cl = report(&exp).closed_loop.unwrap();
        assert!(cl.poles.len() >= 30, "{foi}: {} poles", cl.poles.len());
        let pred = predicted_from_poles(&cl, &tr.y_d);
        assert!(
            max_diff(&pred, &tr.y) < 1e-8,
            "{foi}: {}",
            max_diff(&pred, &tr.y)
        );
    }
}

/// The time base of the fractional weights, seen in the poles: Table 4.1
/// row 1 with `time_base = "samples"` (the default, Ts = 1 in (4.4), (4.18))
/// is a fast loop, while with the printed `"seconds"` scaling its integral
/// (K_I Ts^α ≈ 5·10⁻⁴ per sample) leaves a closed-loop pole within 1e-3 of
/// z = 1: a time constant of seconds. The short-memory integral has no pole
/// at 1, so a steady error remains (W_c(1) < 1, Fig. 4.3).
#[test]
fn fopid_time_base_in_the_poles() {
    let row1 = |tb: &str, foi: &str| {
        let mut t = fopid(0.3635, 0.8845, 0.4924, 0.9875, 0.1125, 100, foi);
        t.insert("time_base".into(), Value::Str(tb.into()));
        report(&nominal(t, step(0.0), 0.1)).closed_loop.unwrap()
    };
    let fast = row1("samples", "recursive");
    assert!(
        fast.stable && fast.spectral_radius < 0.95,
        "{}",
        fast.spectral_radius
    );
    assert!((fast.dc_gain - 1.0).abs() < 1e-9);
    let slow = row1("seconds", "recursive");
    assert!(
        slow.stable && slow.spectral_radius > 0.999,
        "{}",
        slow.spectral_radius
    );
    let short = row1("samples", "short-memory");
    assert!(short.dc_gain < 0.99, "{}", short.dc_gain);
}

/// Pseudo MPC's RLS (2.78)–(2.79), (2.94) on a 50 Hz sine: W_c with the r̂
/// reached at the end of the run is closer to 1 at 50 Hz than with r̂_0 = 0
/// (the adaptation lowers the tracking error there, Sec. 2.6.2), with the
/// same poles.
#[test]
fn pseudo_mpc_adapted_wc_tracks_better() {
    let exp = nominal(table(&[kind("pseudo-mpc")]), sine(50.0), 0.5);
    let r0 = report(&exp).closed_loop.unwrap();
    let opts = Options {
        adapted: true,
        ..Options::default()
    };
    let ra = analysis::analyze(&exp, &opts).unwrap().closed_loop.unwrap();
    let one = Complex::new(1.0, 0.0);
    let e0 = (one - r0.wc(50.0, exp.ts())).abs();
    let ea = (one - ra.wc(50.0, exp.ts())).abs();
    assert!(ea < 0.5 * e0, "|1 - W_c(50 Hz)|: r̂_0 {e0}, adapted {ea}");
    assert_eq!(r0.poles, ra.poles);
}

/// Fig. 4.16: the unit impulse response of DFISMC's error dynamics (4.49) on
/// the model (2.2) lasts longer as α decreases (K_I = 1000, N = 100): the
/// sample after which it stays below 2 % of its start grows monotonically for
/// α = 1, 0.95, 0.9, 0.8, and α = 1 gives DISMC's single pole 1/(1 + K_I Ts) (4.51).
#[test]
fn dfismc_impulse_slower_as_alpha_decreases_fig_4_16() {
    let settle = |alpha: f64| {
        let exp = nominal(
            table(&[
                kind("dfismc"),
                ("ki", f(1000.0)),
                ("alpha", f(alpha)),
                ("memory", Value::Int(100)),
            ]),
            step(0.0),
            0.01,
        );
        let o = Options {
            impulse_samples: 2000,
            ..Options::default()
        };
        let ed = analysis::analyze(&exp, &o).unwrap().error_dynamics.unwrap();
        assert!(ed.stable, "alpha {alpha}");
        let h = &ed.impulse;
        (h.iter().rposition(|x| x.abs() > 0.02).unwrap_or(0), ed)
    };
    let (k1, ed1) = settle(1.0);
    let want = 1.0 / (1.0 + 1000.0 * 0.0005);
    assert!((ed1.impulse[1] - want).abs() < 1e-12, "{}", ed1.impulse[1]);
    let mut last = k1;
    for alpha in [0.95, 0.9, 0.8] {
        let (k, _) = settle(alpha);
        assert!(k > last, "alpha {alpha}: settles at {k}, not after {last}");
        last = k;
    }
}

/// The characteristic polynomial of the NMSS laws is (2.52) = (2.56): the
/// analysis's A R + B S equals the MPC module's own
/// `K_I B + (1 − z⁻¹)[S B + L A]`, coefficient by coefficient.
#[test]
fn nmss_characteristic_is_2_52() {
    use piezolab_core::arx::ArxModel;
    use piezolab_core::control::{mpc, pseudo_mpc};
    let model = ArxModel::thesis();
    let laws = [
        mpc::Mpc::new(&model, 10, 1.0, 0.01).unwrap().polynomials(),
        pseudo_mpc::PseudoMpc::new(&model, 5, &pseudo_mpc::default_poles(&model), 1.0)
            .unwrap()
            .polynomials(),
    ];
    for (rst, kind_name) in laws.iter().zip(["mpc", "pseudo-mpc"]) {
        let mut t = table(&[kind(kind_name)]);
        if kind_name == "mpc" {
            t.insert("horizon".into(), Value::Int(10));
            t.insert("weight_x".into(), f(1.0));
            t.insert("weight_u".into(), f(0.01));
        }
        let cl = report(&nominal(t, step(0.01), 0.01)).closed_loop.unwrap();
        let want = mpc::characteristic(rst, &model);
        let got = &cl.characteristic;
        assert_eq!(got.lo, 0);
        for (i, w) in want.iter().enumerate() {
            assert!(
                (got.coef(i as i32) - w).abs() < 1e-12,
                "{kind_name}: {i}: {} vs {w}",
                got.coef(i as i32)
            );
        }
    }
}

/// PPF-DSMC with an open switching-gain window (μ0 = 1, μ∞ = 0.5, δ0 = 1,
/// λ = 0.01, γ = 0.01, K_sw = 0.05; ε = 0 on the nominal plant): the analysis
/// says the window (3.71)–(3.73) is open and K_sw inside it, the initial
/// error (0.5 µm) inside the initial zone, and the simulated S_k ends inside
/// the predicted steady-state QSMB (3.76)–(3.77); the error stays inside the
/// zone (3.60) for every k (Theorem 3.3).
#[test]
fn ppf_open_window_band_holds() {
    let exp = nominal(
        table(&[
            kind("ppf-dsmc"),
            ("mu0", f(1.0)),
            ("mu_inf", f(0.5)),
            ("kappa", f(0.05)),
            ("delta_upper0", f(1.0)),
            ("delta_lower0", f(1.0)),
            ("lambda", f(0.01)),
            ("k_sw", f(0.05)),
            ("gamma", f(0.01)),
        ]),
        ReferenceConfig::Step {
            from_um: 0.5,
            to_um: 0.5,
            at_s: 0.0,
        },
        0.2,
    );
    let p = report(&exp).ppf_dsmc.unwrap();
    assert!(p.window_open && p.k_sw_in_window, "{p:?}");
    assert!(p.initial_zone_ok);
    let [qn, qp] = p.steady_qsmb;
    let (qn, qp) = (qn.unwrap(), qp.unwrap());
    let tr = run(&exp);
    let col = |n: &str| &tr.signals[tr.signal_names.iter().position(|x| x == n).unwrap()];
    let s = col("s");
    for (k, sk) in s.iter().enumerate().skip(tr.len() - 100) {
        assert!(
            qn < *sk && *sk < qp,
            "k = {k}: S = {sk} outside ({qn}, {qp})"
        );
    }
    let (up, lo) = (col("zone_upper"), col("zone_lower"));
    for k in 0..tr.len() {
        assert!(
            lo[k] < tr.e[k] && tr.e[k] < up[k],
            "k = {k}: e = {} outside ({}, {})",
            tr.e[k],
            lo[k],
            up[k]
        );
    }
}
