//! The thesis's claims about its sliding-mode laws (Chapter 3), reproduced on
//! the simulated stages: `nominal` is the plant the theorems speak of (the ARX
//! model (2.2) itself, forces entering as p_k); `ps1h80` is the realistic
//! simulated PS1H80 stage (hysteresis, creep, amplifier, noise).
//!
//! Each test names the figure, section or equation it reproduces. Where the
//! simulation does not reproduce a claim, the test is called
//! `known_deviation_...`, asserts what does happen and says why.

use piezolab_core::control::dismc;
use piezolab_core::metrics;
use piezolab_core::runner::{self, RunOutput};
use piezolab_core::{Experiment, ExperimentFile};

const TS: f64 = 0.0005;

fn run(toml: &str) -> (Experiment, RunOutput) {
    let exp = Experiment::new(ExperimentFile::from_toml(toml).expect("parses")).expect("valid");
    let out = runner::run(&exp).expect("runs");
    assert!(out.stopped.is_none());
    (exp, out)
}

/// A 0 → `to` µm step at t = 0 on `stage` (a `[stage]` body).
fn step_file(stage: &str, to: f64, ctrl: &str, dur: f64) -> String {
    format!(
        "[run]\nsample_time_s = {TS}\nduration_s = {dur}\nsteady_state_from_s = {}\n\
         [stage]\n{stage}\n\
         [reference]\nkind = \"step\"\nfrom_um = 0.0\nto_um = {to}\nat_s = 0.0\n\
         [controller]\n{ctrl}\n",
        dur / 2.0
    )
}

/// The thesis's sine 4 sin(2πft − π/2) + 6 on `stage`; metrics `_ss` from `ss` s.
fn sine_file(stage: &str, f: f64, ctrl: &str, dur: f64, ss: f64) -> String {
    format!(
        "[run]\nsample_time_s = {TS}\nduration_s = {dur}\nsteady_state_from_s = {ss}\n\
         [stage]\n{stage}\n\
         [reference]\nkind = \"sine\"\namplitude_um = 4.0\nfrequency_hz = {f}\n\
         phase_rad = -1.5707963267948966\noffset_um = 6.0\n\
         [controller]\n{ctrl}\n"
    )
}

const PS1H80: &str = "preset = \"ps1h80\"";
const NOMINAL: &str = "preset = \"nominal\"";
/// The nominal plant pushed by a smooth bounded force, 0.5 sin(2π·5t) µm:
/// its one-step-delayed estimate (2.16) misses it by |p̃| ≤ 0.008 µm.
const NOMINAL_SINE_FORCE: &str = "preset = \"nominal\"\n\
    [[stage.disturbance]]\nkind = \"sine\"\nat_s = 0.0\namplitude_um = 0.5\nfrequency_hz = 5.0";

fn dsmc(lambda: f64, k_sw: f64) -> String {
    format!("kind = \"dsmc\"\nlambda = {lambda}\nk_sw = {k_sw}")
}

fn dismc(ki: f64, chi: f64) -> String {
    format!("kind = \"dismc\"\nki = {ki}\nchi = {chi}")
}

/// Table 3.1 with γ = 0.001 (Table 3.1 gives none; the examples use it).
fn ppf(zone: &str, du: f64, dl: f64) -> String {
    format!(
        "kind = \"ppf-dsmc\"\nzone = \"{zone}\"\nmu0 = 10.0\nmu_inf = 0.5\nkappa = 0.05\n\
         delta_upper0 = {du}\ndelta_lower0 = {dl}\nlambda = 0.1\nk_sw = 0.02\ngamma = 0.001"
    )
}

const PID_3_33: &str = "kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0";

fn signal<'a>(o: &'a RunOutput, name: &str) -> &'a [f64] {
    o.trace
        .signal(name)
        .unwrap_or_else(|| panic!("no signal {name}"))
}

/// The largest |p_k − p̂_k| of a run on the nominal stage: the ε of (3.6)
/// the run actually saw (p_k is the stage's force at kTs, p̂_k the law's estimate).
fn epsilon_seen(exp: &Experiment, o: &RunOutput) -> f64 {
    signal(o, "p_hat")
        .iter()
        .enumerate()
        .map(|(k, ph)| (exp.file().stage.force(k as f64 * TS) - ph).abs())
        .fold(0.0, f64::max)
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

// ---------------------------------------------------------------- DSMC, Sec. 3.3

/// Sec. 3.3.2, Fig. 3.1: on a 0 → 5 µm step the settling time grows with λ
/// (on S = 0 the error decays as λ^k, (3.19)) while the steady-state error
/// stays at the same small level. On ps1h80 this holds for λ ≥ 0.5; below,
/// see `known_deviation_dsmc_small_lambda_rings_on_ps1h80`.
#[test]
fn dsmc_step_settling_grows_with_lambda_error_does_not_fig_3_1() {
    let lambdas = [0.5, 0.7, 0.9];
    let rows: Vec<(f64, f64)> = lambdas
        .iter()
        .map(|&l| {
            let (_, o) = run(&step_file(PS1H80, 5.0, &dsmc(l, 0.02), 0.2));
            let m = o.summary.metrics;
            (m.settling_time_s.expect("settles"), m.rmste_ss_um)
        })
        .collect();
    eprintln!("λ {lambdas:?}: (settling s, RMSTE_ss µm) {rows:?}");
    for w in rows.windows(2) {
        assert!(w[1].0 > w[0].0, "settling time must grow with λ: {rows:?}");
    }
    // λ = 0.9: about log(0.02)/log(0.9) = 37 samples of λ^k decay.
    assert!(rows[2].0 > 0.012, "{rows:?}");
    let (lo, hi) = rows
        .iter()
        .fold((f64::MAX, 0.0f64), |(a, b), r| (a.min(r.1), b.max(r.1)));
    assert!(
        hi < 0.025 && hi / lo < 1.25,
        "steady-state error depends on λ: {rows:?}"
    );
}

/// Known deviation from Fig. 3.1 and 3.4 for small λ: on the ps1h80 stage
/// DSMC with λ = 0.1 rings after the step (it settles later than with
/// λ = 0.5, and its steady-state error is about twice as large). On the
/// nominal plant (2.2) the same law settles faster the smaller λ is, over the
/// whole range, as the thesis says: the ringing comes from the stage's
/// hysteresis, whose local gain departs from the model's b, fed back through
/// the disturbance estimate (2.16) and the near-deadbeat inversion (3.10),
/// whose tolerance of model error shrinks as λ → 0.
#[test]
fn known_deviation_dsmc_small_lambda_rings_on_ps1h80() {
    let step = |stage: &str, l: f64| {
        let (_, o) = run(&step_file(stage, 5.0, &dsmc(l, 0.02), 0.2));
        let m = o.summary.metrics;
        (m.settling_time_s.expect("settles"), m.rmste_ss_um)
    };
    let (ring, calm) = (step(PS1H80, 0.1), step(PS1H80, 0.5));
    eprintln!("ps1h80 (settling s, RMSTE_ss µm): λ = 0.1 {ring:?}, λ = 0.5 {calm:?}");
    assert!(ring.0 > calm.0, "{ring:?} {calm:?}");
    assert!(ring.1 > 1.5 * calm.1, "{ring:?} {calm:?}");
    let nominal: Vec<f64> = [0.1, 0.3, 0.5, 0.7, 0.9]
        .iter()
        .map(|&l| step("preset = \"nominal\"\nnoise_um = 0.003", l).0)
        .collect();
    eprintln!("nominal settling s over λ = 0.1..0.9: {nominal:?}");
    for w in nominal.windows(2) {
        assert!(w[1] > w[0], "{nominal:?}");
    }
}

/// Sec. 3.3.2, Fig. 3.4: the sine tracking error grows with λ (the error
/// left by the estimate's miss p̃ is about p̃/(1 − λ), (3.19)). On ps1h80 it
/// does for λ ≥ 0.5 where the estimate's miss matters, at 40 Hz; on the
/// standard 10 Hz sine it does not (see the next test).
#[test]
fn dsmc_sine_error_grows_with_lambda_fig_3_4() {
    let r: Vec<f64> = [0.5, 0.7, 0.9]
        .iter()
        .map(|&l| {
            let (_, o) = run(&sine_file(PS1H80, 40.0, &dsmc(l, 0.02), 0.3, 0.1));
            o.summary.metrics.rmste_ss_um
        })
        .collect();
    eprintln!("40 Hz RMSTE_ss µm at λ = 0.5, 0.7, 0.9: {r:?}");
    for w in r.windows(2) {
        assert!(w[1] > w[0], "{r:?}");
    }
}

/// Known deviation from Fig. 3.4: on the standard 10 Hz sine with the
/// thesis's K_sw = 0.02 the error FALLS as λ grows, on ps1h80. At 10 Hz the
/// estimate's miss p̃ = O(Ts²) is tiny, so the λ-growing part p̃/(1 − λ) is
/// buried under (a) the switching chatter: S alternates ±K_sw (3.13), so e
/// chatters by about K_sw/(1 + λ), which shrinks as λ grows, and (b) the
/// small-λ ringing of the test above.
#[test]
fn known_deviation_dsmc_sine_error_falls_with_lambda_at_10hz() {
    let r: Vec<f64> = [0.1, 0.5, 0.9]
        .iter()
        .map(|&l| {
            let (_, o) = run(&sine_file(PS1H80, 10.0, &dsmc(l, 0.02), 0.3, 0.1));
            o.summary.metrics.rmste_ss_um
        })
        .collect();
    eprintln!("10 Hz RMSTE_ss µm at λ = 0.1, 0.5, 0.9 (K_sw = 0.02): {r:?}");
    assert!(r[0] > r[1] && r[1] > r[2], "{r:?}");
}

/// Theorem 3.1, (3.11)–(3.12), on the nominal plant with a bounded force:
/// after one step |S_k| stays in the band 2ε + γ = K_sw + ε (γ = K_sw − ε by
/// (3.8)), and |e_k| within λ^k|e_0| + (2ε + γ)(1 − λ^k)/(1 − λ) (3.21), so
/// in steady state within (2ε + γ)/(1 − λ) (3.12); ε is the largest |p̃_k| the
/// run actually saw.
#[test]
fn dsmc_theorem_3_1_band_and_error_bound() {
    for (lambda, k_sw) in [(0.1, 0.02), (0.5, 0.02), (0.8, 0.05)] {
        let (exp, o) = run(&sine_file(
            NOMINAL_SINE_FORCE,
            10.0,
            &dsmc(lambda, k_sw),
            0.3,
            0.1,
        ));
        let eps = epsilon_seen(&exp, &o);
        // The theorem needs γ = K_sw − ε > 0 (3.8).
        assert!(
            eps < k_sw,
            "ε = {eps} ≥ K_sw = {k_sw}: the theorem does not apply"
        );
        let band = k_sw + eps; // 2ε + γ
        let tol = 1e-9;
        let s = signal(&o, "s");
        let e = &o.trace.e;
        let s_max = s[1..].iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(s_max <= band + tol, "λ={lambda}: max|S| = {s_max} > {band}");
        let e0 = e[0].abs();
        for (k, ek) in e.iter().enumerate() {
            let lk = lambda.powi(k as i32);
            let bound = lk * e0 + band * (1.0 - lk) / (1.0 - lambda);
            assert!(
                ek.abs() <= bound + tol,
                "λ={lambda} k={k}: |e| = {} > {bound}",
                ek.abs()
            );
        }
        let ultimate = band / (1.0 - lambda);
        let e_ss = metrics::maxte(e, exp.k_ss());
        assert!(e_ss <= ultimate, "{e_ss} > {ultimate}");
        eprintln!(
            "λ={lambda} K_sw={k_sw}: ε = {eps:.5}, max|S| = {s_max:.5} ≤ {band:.5}, max|e_ss| = {e_ss:.5} ≤ {ultimate:.5}"
        );
    }
}

// --------------------------------------------------------------- DISMC, Sec. 3.4

/// Sec. 3.4.2, Fig. 3.9–3.12: the step response is faster with a larger K_I
/// and with a smaller χ, and the fastest setting of each sweep overshoots
/// more than the slowest ("to achieve quick response, the overshoot is
/// inevitable").
#[test]
fn dismc_faster_with_larger_ki_smaller_chi_fig_3_9_3_11() {
    let settle = |ki: f64, chi: f64| {
        let (_, o) = run(&step_file(PS1H80, 5.0, &dismc(ki, chi), 0.2));
        let m = o.summary.metrics;
        (
            m.settling_time_s.expect("settles"),
            m.overshoot_pct.expect("step"),
        )
    };
    let by_ki: Vec<_> = [200.0, 1000.0, 3000.0]
        .iter()
        .map(|&k| settle(k, 0.9))
        .collect();
    let by_chi: Vec<_> = [0.95, 0.9, 0.7, 0.5]
        .iter()
        .map(|&c| settle(1000.0, c))
        .collect();
    eprintln!(
        "(settling s, overshoot %): K_I 200, 1000, 3000: {by_ki:?}; χ 0.95, 0.9, 0.7, 0.5: {by_chi:?}"
    );
    for r in [&by_ki, &by_chi] {
        for w in r.windows(2) {
            assert!(w[1].0 < w[0].0, "not faster: {r:?}");
        }
        let (slow, fast) = (r[0], r[r.len() - 1]);
        assert!(
            fast.1 > slow.1,
            "the fastest does not overshoot more: {r:?}"
        );
    }
}

/// Sec. 3.4.2: with K_I = 1000, χ = 0.9, the RMSTE stays below 1 % of the
/// maximum set-point (10 µm) while the sampling-to-tracking frequency ratio
/// exceeds 100 (2 kHz / f > 100, f < 20 Hz).
#[test]
fn dismc_rmste_below_one_percent_above_ratio_100_sec_3_4_2() {
    for f in [1.0, 5.0, 10.0, 19.0] {
        let (_, o) = run(&sine_file(
            PS1H80,
            f,
            &dismc(1000.0, 0.9),
            0.1 + 1.0 / f,
            0.1,
        ));
        let r = o.summary.metrics.rmste_ss_um;
        eprintln!("f = {f} Hz (ratio {}): RMSTE_ss = {r:.4} µm", 2000.0 / f);
        assert!(r < 0.01 * 10.0, "f = {f}: {r}");
    }
}

/// (3.46): on the nominal plant the error and the sliding variable follow
/// the triangular state equation with the poles `dismc::poles` =
/// [1/(1 + K_I Ts), χ]: S_{k+1} = χ S_k, e_{k+1} = p1 (e_k − (1 − χ) S_k),
/// and the error decays at the slower pole.
#[test]
fn dismc_poles_of_3_46_on_nominal() {
    for (ki, chi) in [(1000.0, 0.9), (3000.0, 0.8), (200.0, 0.7)] {
        let (_, o) = run(&step_file(NOMINAL, 5.0, &dismc(ki, chi), 0.15));
        let [p1, p2] = dismc::poles(ki, chi, TS);
        let e = &o.trace.e;
        let s = signal(&o, "s");
        for k in 0..60 {
            let scale = 1.0 + e[k].abs() + s[k].abs();
            assert!((s[k + 1] - p2 * s[k]).abs() < 1e-9 * scale, "k={k}");
            assert!(
                (e[k + 1] - p1 * (e[k] - (1.0 - chi) * s[k])).abs() < 1e-9 * scale,
                "k={k}"
            );
        }
        // Once the faster mode has died out (and while e is far above
        // rounding), e_{k+1}/e_k is the slower pole.
        let slow = p1.max(p2);
        let k = (1e-5f64.ln() / slow.ln()).ceil() as usize;
        let ratio = e[k + 1] / e[k];
        eprintln!("K_I={ki} χ={chi}: poles {p1:.4}, {p2:.4}; e_{{k+1}}/e_k at k={k}: {ratio:.6}");
        assert!(
            (ratio - slow).abs() < 1e-4 * slow,
            "K_I={ki} χ={chi}: e ratio {ratio} vs pole {slow}"
        );
    }
}

// ------------------------------------------------------------ PPF-DSMC, Sec. 3.5

/// (3.55), Fig. 3.25: with the conventional zone and δ̄ ≠ δ̲ the error settles
/// at the offset μ∞(δ̄ − δ̲)/2; (3.62), Fig. 3.26: with the modified zone and
/// the same δ's it settles at zero. On the nominal plant and on ps1h80.
#[test]
fn ppf_offset_conventional_zone_none_modified_3_55_3_62() {
    for stage in [NOMINAL, PS1H80] {
        for (du, dl) in [(1.0, 1.4), (1.6, 1.0)] {
            let expected = 0.5 * (du - dl) / 2.0;
            let (_, c) = run(&step_file(stage, 5.0, &ppf("conventional", du, dl), 0.4));
            let (_, m) = run(&step_file(stage, 5.0, &ppf("modified", du, dl), 0.4));
            let conv = mean(&c.trace.e[400..]);
            let modi = mean(&m.trace.e[400..]);
            eprintln!(
                "{stage} δ̄={du} δ̲={dl}: conventional mean e = {conv:.4} (3.55: {expected}), modified {modi:.4}"
            );
            assert!((conv - expected).abs() < 0.01, "{conv} vs {expected}");
            assert!(modi.abs() < 0.01, "{modi}");
        }
    }
}

/// Theorem 3.3 on the nominal plant with a bounded force, with parameters
/// for which its conditions hold (no warning): initial zone
/// −δ̲0μ0 + γ < e0 < δ̄0μ0 − γ and ε + γ < K_sw < K_max (3.71)–(3.73). The
/// error stays inside the zone (3.60) for all k, and S_{k+1} inside the QSMB
/// (3.108) (with Θ_k (3.78), Γ_k (3.98)).
#[test]
fn ppf_theorem_3_3_error_stays_in_zone_on_nominal() {
    // λ(δ̄0 + δ̲0)μ0 = 0.6 < μ∞(1 − λ) = 1.9: the window opens for γ < 0.68;
    // γ = 0.2 gives K_max = 0.388, so K_sw = 0.25 covers |p̃| < 0.05.
    let (mu0, mu_inf, kappa, lam, gamma, k_sw) = (6.0, 2.0, 0.05, 0.05, 0.2, 0.25);
    let ctrl = format!(
        "kind = \"ppf-dsmc\"\nzone = \"modified\"\nmu0 = {mu0}\nmu_inf = {mu_inf}\nkappa = {kappa}\n\
         delta_upper0 = 1.0\ndelta_lower0 = 1.0\nlambda = {lam}\nk_sw = {k_sw}\ngamma = {gamma}"
    );
    for file in [
        step_file(NOMINAL_SINE_FORCE, 5.0, &ctrl, 0.3),
        sine_file(NOMINAL_SINE_FORCE, 10.0, &ctrl, 0.3, 0.1),
    ] {
        let (exp, o) = run(&file);
        assert!(exp.warnings().is_empty(), "{:?}", exp.warnings());
        let eps = epsilon_seen(&exp, &o);
        assert!(eps + gamma < k_sw, "ε = {eps}: outside the window");
        let e = &o.trace.e;
        let (up, lo) = (signal(&o, "zone_upper"), signal(&o, "zone_lower"));
        for k in 0..e.len() {
            assert!(
                lo[k] < e[k] && e[k] < up[k],
                "k={k}: e = {} not in ({}, {})",
                e[k],
                lo[k],
                up[k]
            );
        }
        assert!(signal(&o, "in_zone").iter().all(|&z| z == 1.0));
        let (s, tau, mu) = (signal(&o, "s"), signal(&o, "tau"), signal(&o, "mu"));
        for k in 0..e.len() - 1 {
            let theta = lam * tau[k] + 2.0 - lam;
            let gam = 2.0 * mu[k + 1]; // δ̄ = δ̲ = 1 for all k
            let n = -2.0 * k_sw * theta * theta / (gam + 2.0 * k_sw * theta);
            let p = 2.0 * k_sw * theta * theta / (gam - 2.0 * k_sw * theta);
            assert!(
                n < s[k + 1] && s[k + 1] < p,
                "k={k}: S = {} not in ({n}, {p})",
                s[k + 1]
            );
        }
        eprintln!(
            "Theorem 3.3: ε = {eps:.5}, max|e_ss| = {:.4}, e in zone for all {} samples",
            metrics::maxte(e, exp.k_ss()),
            e.len()
        );
    }
}

/// Table 3.1's values (with γ = 0.001) on the nominal plant: the switching-gain
/// window is empty, which the run reports as a warning; Theorem 3.3 gives no
/// guarantee, yet the error observed stays in the zone on the 0 → 5 µm step
/// (Fig. 3.22) with and without the bounded force: the window is a
/// sufficient condition, far from necessary here.
#[test]
fn ppf_table_3_1_window_empty_yet_error_stays_in_zone() {
    for stage in [NOMINAL, NOMINAL_SINE_FORCE] {
        let (exp, o) = run(&step_file(stage, 5.0, &ppf("modified", 2.0, 1.0), 0.4));
        assert!(
            exp.warnings().iter().any(|w| w.code == "ksw-window-empty"),
            "{:?}",
            exp.warnings()
        );
        assert!(
            o.summary
                .warnings
                .iter()
                .any(|w| w.contains("3 + 1.8 gamma < 0.45"))
        );
        let out = signal(&o, "in_zone").iter().filter(|&&z| z == 0.0).count();
        eprintln!(
            "Table 3.1 on {stage:?}: ε = {:.5}, {out} samples out of the zone",
            epsilon_seen(&exp, &o)
        );
        assert_eq!(out, 0);
    }
}

/// Fig. 3.33: against the thesis's PID (K_P = 0.1, K_I = 0.75, K_D = 1) on
/// 4 sin(2πft − π/2) + 6, both track accurately at 1 Hz (RMSTE below 1 % of
/// the 10 µm set-point), and as f grows the PID degrades much faster: from
/// 1 to 20 Hz its error grows several times more than PPF-DSMC's, and at
/// 20 Hz it is several times larger.
#[test]
fn ppf_vs_pid_fig_3_33() {
    let ppf_t31 = ppf("modified", 2.0, 1.0);
    let err = |ctrl: &str, f: f64| {
        let (_, o) = run(&sine_file(PS1H80, f, ctrl, 0.3 + 1.0 / f, 0.3));
        (o.summary.metrics.maxte_ss_um, o.summary.metrics.rmste_ss_um)
    };
    let fs = [1.0, 5.0, 10.0, 20.0];
    let pid: Vec<(f64, f64)> = fs.iter().map(|&f| err(PID_3_33, f)).collect();
    let pp: Vec<(f64, f64)> = fs.iter().map(|&f| err(&ppf_t31, f)).collect();
    eprintln!("(MAXTE_ss, RMSTE_ss) µm at f = {fs:?} Hz:\n  PID      {pid:?}\n  PPF-DSMC {pp:?}");
    assert!(pid[0].1 < 0.1 && pp[0].1 < 0.1, "1 Hz: {pid:?} {pp:?}");
    for w in pid.windows(2) {
        assert!(
            w[1].0 > 1.5 * w[0].0,
            "PID does not degrade with f: {pid:?}"
        );
    }
    let growth_pid = pid[3].0 / pid[0].0;
    let growth_ppf = pp[3].0 / pp[0].0;
    assert!(
        growth_pid > 3.0 * growth_ppf,
        "MAXTE growth 1→20 Hz: PID ×{growth_pid}, PPF ×{growth_ppf}"
    );
    assert!(pid[3].0 > 2.0 * pp[3].0, "20 Hz: {pid:?} vs {pp:?}");
}

/// Known deviation from Fig. 3.33's figure: the thesis reports a MAXTE below
/// 0.02 µm at 1 Hz for both laws; in simulation both are above it. For
/// PPF-DSMC the error is the switching term's chatter (S alternates, (3.99):
/// e chatters by about K_sw/(1 + λ) ≈ 0.018 µm) plus the small-λ ringing on
/// the hysteretic stage (λ = 0.1 in Table 3.1; see
/// `known_deviation_dsmc_small_lambda_rings_on_ps1h80`) plus the sensor
/// noise (0.002 µm RMS) passed through the model inversion. The thesis's
/// measured errors are smaller than the chatter alone, which suggests that
/// its sensor path filtered it.
#[test]
fn known_deviation_fig_3_33_maxte_at_1hz_above_0_02() {
    for ctrl in [PID_3_33.to_string(), ppf("modified", 2.0, 1.0)] {
        let (_, o) = run(&sine_file(PS1H80, 1.0, &ctrl, 1.3, 0.3));
        let m = o.summary.metrics.maxte_ss_um;
        eprintln!(
            "1 Hz MAXTE_ss = {m:.4} µm ({})",
            ctrl.lines().next().unwrap_or("")
        );
        assert!(m > 0.02 && m < 0.15, "{m}");
    }
}

/// Not a thesis claim: the out-of-zone behaviour this implementation defines
/// (the theorem assumes the error never leaves the zone). A 2 µm hit for
/// 5 ms pushes the error of a settled PPF-DSMC (Table 3.1) out of its zone on
/// ps1h80: `in_zone` drops to 0, u stays finite (nothing held), and the error
/// is back in the zone within a few samples of the hit's end, and back to
/// its steady-state level.
#[test]
fn ppf_out_of_zone_after_a_hit_recovers() {
    let stage = "preset = \"ps1h80\"\n[[stage.disturbance]]\nkind = \"impulse\"\n\
                 at_s = 0.2\namplitude_um = 2.0\nduration_s = 0.005";
    let (_, o) = run(&step_file(stage, 5.0, &ppf("modified", 2.0, 1.0), 0.4));
    assert!(!o.summary.warnings.iter().any(|w| w.contains("non-finite")));
    let z = signal(&o, "in_zone");
    let out: Vec<usize> = (0..z.len()).filter(|&k| z[k] == 0.0).collect();
    eprintln!("out of the zone at samples {out:?}");
    let (hit, end) = (400, 410);
    assert!(!out.is_empty() && out.iter().all(|&k| k > hit), "{out:?}");
    assert!(out.iter().all(|&k| k < end + 10), "{out:?}");
    assert!(signal(&o, "tau").iter().all(|t| t.is_finite() && *t > 0.0));
    let late = metrics::rmste(&o.trace.e, 500);
    let before = metrics::rmste(&o.trace.e[..400], 300);
    eprintln!("RMSTE before the hit {before:.4} µm, after recovery {late:.4} µm");
    assert!(late < 2.0 * before.max(0.01), "{late} vs {before}");
}
