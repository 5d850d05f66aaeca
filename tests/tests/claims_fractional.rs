//! The thesis's claims on fractional-order control (Chapter 4), reproduced on
//! the simulated stage: claim 5 (the recursive fractional integral, Fig. 4.3,
//! 4.4) and claim 6 (DFISMC's error dynamics (4.51), fuzzy tuning Fig. 4.24).

use piezolab_core::arx::ArxModel;
use piezolab_core::control::dfismc::error_dynamics;
use piezolab_core::control::fractional::{
    ExactFoi, RecursiveFoi, ShortMemoryFoi, gl_coefficients, omega,
};
use piezolab_core::metrics::Metrics;
use piezolab_core::{Experiment, ExperimentFile, runner};

fn run(text: &str) -> runner::RunOutput {
    let f = ExperimentFile::from_toml(text).unwrap();
    let e = Experiment::new(f).unwrap();
    runner::run(&e).unwrap()
}

/// A step 0 → `to` µm at t = 0, `duration` s, on `stage`, with `controller` (TOML lines).
fn step(stage: &str, to: f64, duration: f64, controller: &str) -> runner::RunOutput {
    run(&format!(
        "[run]\nsample_time_s = 0.0005\nduration_s = {duration}\nsteady_state_from_s = {}\n\
         {stage}\n[reference]\nkind = \"step\"\nfrom_um = 0.0\nto_um = {to}\nat_s = 0.0\n\
         [controller]\nkind = \"dfismc\"\nmemory = 100\n{controller}\n",
        duration / 2.0
    ))
}

fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

// ---------------------------------------------------------------------------
// Claim 5: Fig. 4.3 and 4.4.

/// Claim 5, Fig. 4.3 (unit step, N = 100): the recursive FOI (4.16)–(4.18) equals the exact
/// one (4.11) for the first N samples; afterwards it keeps integrating (each sample adds
/// Ω_1 > 0, so it grows without bound like an integer integral), while the short-memory FOI
/// of the thesis's ref. \[49\] stops at a constant.
#[test]
fn claim5_recursive_foi_exact_then_integrates_short_memory_saturates_fig_4_3() {
    let (n, ts) = (100, 0.01);
    for &alpha in &[0.3, 0.5, 0.7, 0.9] {
        let mut exact = ExactFoi::new(alpha, ts);
        let mut rec = RecursiveFoi::new(alpha, n, ts);
        let mut short = ShortMemoryFoi::new(alpha, n, ts);
        let om1 = omega(alpha, n, ts)[0];
        let (mut r_prev, mut s_at_n) = (0.0, 0.0);
        for k in 1..=5 * n {
            let (x, r, s) = (exact.push(1.0), rec.push(1.0), short.push(1.0));
            if k <= n {
                assert!(
                    rel_close(r, x, 1e-12),
                    "alpha={alpha} k={k}: {r} vs exact {x}"
                );
                assert!(rel_close(s, x, 1e-12), "short = exact too for k <= N");
                s_at_n = s;
            } else {
                assert!(rel_close(r - r_prev, om1, 1e-9), "integer-like growth");
                assert_eq!(s, s_at_n, "short memory saturated (alpha={alpha}, k={k})");
                assert!(r > x, "recursive above the exact FOI after N");
            }
            r_prev = r;
        }
        // Unbounded: after 5N samples the recursive FOI is far above the saturation level.
        assert!(r_prev > 1.5 * s_at_n, "alpha={alpha}: {r_prev} vs {s_at_n}");
    }
}

/// Claim 5, Fig. 4.4 (input 1 + e^{3t}, N = 100): again exact for N samples; then the
/// recursive FOI keeps pace with the growing input while the short-memory one increases
/// only slowly (it forgets everything older than N samples).
#[test]
fn claim5_exponential_input_fig_4_4() {
    let (n, ts, alpha) = (100, 0.01, 0.5);
    let mut exact = ExactFoi::new(alpha, ts);
    let mut rec = RecursiveFoi::new(alpha, n, ts);
    let mut short = ShortMemoryFoi::new(alpha, n, ts);
    let (mut r, mut s, mut x) = (0.0, 0.0, 0.0);
    for k in 1..=3 * n {
        let e = 1.0 + (3.0 * k as f64 * ts).exp();
        (x, r, s) = (exact.push(e), rec.push(e), short.push(e));
        if k <= n {
            assert!(rel_close(r, x, 1e-12), "k={k}");
        }
    }
    assert!(
        r > x && x > s,
        "recursive {r} > exact {x} > short memory {s}"
    );
}

// ---------------------------------------------------------------------------
// Claim 6a: α = 1 gives DISMC's error dynamics (4.51).

/// Claim 6a, (4.49) → (4.51): with α = 1 the coefficients of DFISMC's error dynamics are
/// 1/(1 + K_I Ts) for e_k and 0 for every older error, for any K_I and N.
#[test]
fn claim6a_alpha_one_coefficients_are_dismc_4_51() {
    let ts = 0.0005;
    for &ki in &[100.0, 1000.0, 5000.0] {
        for &n in &[1, 2, 10, 100, 1000] {
            let c = error_dynamics(ki, 1.0, n, ts);
            assert_eq!(c.len(), n.max(2) - 1);
            assert!(
                rel_close(c[0], 1.0 / (1.0 + ki * ts), 1e-12),
                "ki={ki} n={n}"
            );
            assert!(c[1..].iter().all(|x| x.abs() < 1e-12), "ki={ki} n={n}");
        }
    }
    // And α < 1 really differs: a longer tail (Fig. 4.16).
    let c = error_dynamics(1000.0, 0.8, 100, ts);
    assert!(c[1..].iter().all(|&x| x > 1e-9));
}

/// Claim 6a in simulation: DFISMC with α = 1 on the nominal plant (2.2) (no noise, no
/// disturbance) makes e_{k+1} = e_k/(1 + K_I Ts) at every sample of a step (4.51).
#[test]
fn claim6a_alpha_one_simulated_error_ratio_4_51() {
    let (ki, ts) = (1000.0, 0.0005);
    let o = step(
        "[stage]\npreset = \"nominal\"\n",
        5.0,
        0.02,
        &format!("ki = {ki}\nalpha = 1.0\nfuzzy = false"),
    );
    let e = &o.trace.e;
    let want = 1.0 / (1.0 + ki * ts);
    let mut checked = 0;
    for k in 0..e.len() - 1 {
        if e[k].abs() < 1e-8 {
            break;
        }
        assert!(
            rel_close(e[k + 1] / e[k], want, 1e-6),
            "k={k}: {} vs {want}",
            e[k + 1] / e[k]
        );
        checked += 1;
    }
    assert!(checked > 20, "checked {checked} samples");
}

// ---------------------------------------------------------------------------
// Claim 6b: fuzzy tuning (Fig. 4.24).

/// The fuzzy block of the claim: `fuzzy = true` with ki = 2000, alpha = 1 gives the default
/// sets of `FuzzyConfig::around`: K_I in [400, 2000] (rising with |e|), α in [0.8, 1]
/// (falling with |e|, the printed column of (4.53)).
const FUZZY: &str = "ki = 2000.0\nalpha = 1.0\nfuzzy = true";
/// Fixed fast: the fast ends of the fuzzy output ranges (largest K_I, α = 1, Fig. 4.16).
const FAST: &str = "ki = 2000.0\nalpha = 1.0\nfuzzy = false";
/// Fixed slow: the slow ends (smallest K_I, smallest α).
const SLOW: &str = "ki = 400.0\nalpha = 0.8\nfuzzy = false";

fn metrics(stage: &str, to: f64, ctl: &str) -> Metrics {
    step(stage, to, 0.1, ctl).summary.metrics
}

/// Claim 6b, Fig. 4.24, on the simulated PS1H80 stage (hysteresis, creep, noise; noise seeds
/// 1–3): for steps of 5 and 10 µm, the fuzzy-tuned DFISMC overshoots less than the fixed
/// fast setting (on 5 µm: no more, both overshoots being a few sensor quanta) and has a
/// lower ITAE than the fixed slow one. The fixed settings are the ends
/// of the fuzzy block's output ranges, so the fuzzy law can only win by scheduling. (On a
/// 1 µm step the overshoot of every setting is the sensor noise's peak, a few quanta of
/// 3 nm: see `fuzzy_on_small_step_overshoot_is_noise`.)
#[test]
fn claim6b_fuzzy_less_overshoot_than_fast_less_itae_than_slow_fig_4_24() {
    for seed in 1..=3 {
        let stage = format!("[stage]\npreset = \"ps1h80\"\nseed = {seed}\n");
        for &to in &[5.0, 10.0] {
            let f = metrics(&stage, to, FUZZY);
            let fast = metrics(&stage, to, FAST);
            let slow = metrics(&stage, to, SLOW);
            let os = |m: &Metrics| m.overshoot_pct.unwrap();
            // On 5 µm the fast setting overshoots by 8–14 nm, three to five
            // sensor quanta (3 nm), and the fuzzy law by one quantum less or
            // the same: which of the two a seed's noise peak lands on decides
            // a strict comparison there (seed 3 ties since the ziggurat
            // normal generator, issue 11). So: no larger on 5 µm, strictly
            // smaller on 10 µm, where the fast overshoot is 0.55 % (55 nm).
            let strict = to >= 10.0;
            assert!(
                if strict {
                    os(&f) < os(&fast)
                } else {
                    os(&f) <= os(&fast)
                },
                "seed {seed}, step {to}: overshoot fuzzy {:.2} % vs fast {:.2} %",
                os(&f),
                os(&fast)
            );
            assert!(
                f.itae < slow.itae,
                "seed {seed}, step {to}: ITAE fuzzy {:.3e} vs slow {:.3e}",
                f.itae,
                slow.itae
            );
        }
    }
}

/// On a 1 µm step on the PS1H80 stage, the fuzzy law's overshoot is no larger than the fast
/// setting's, and both are at the sensor noise's peak (< 0.03 µm, 3 % of the step); the
/// fuzzy ITAE is still below the slow setting's.
#[test]
fn fuzzy_on_small_step_overshoot_is_noise() {
    let stage = "[stage]\npreset = \"ps1h80\"\n";
    let f = metrics(stage, 1.0, FUZZY);
    let fast = metrics(stage, 1.0, FAST);
    let slow = metrics(stage, 1.0, SLOW);
    let (of, oo) = (f.overshoot_pct.unwrap(), fast.overshoot_pct.unwrap());
    assert!(of <= oo && oo < 3.0, "fuzzy {of:.2} %, fast {oo:.2} %");
    assert!(f.itae < slow.itae);
}

/// The mismatched plant (4.52) exactly as printed, as an ARX stage:
/// y_{k+1} = −0.95·0.19 y_k − 1.05·0.009 y_{k−1} + 0.5·0.49 u_k + 1.5·0.047 u_{k−1}.
const PLANT_4_52: &str = "[stage]\npreset = \"nominal\"\n[stage.model]\n\
                          a = [0.1805, 0.00945]\nb = [0.245, 0.0705]\n";

/// Known deviation, Sec. 4.5.1 / Fig. 4.18: the thesis simulates DFISMC designed on (2.2)
/// against the plant (4.52) and sees an overshoot that a smaller α reduces. With (4.52) as
/// printed (its b1 = 0.245 is 57 % of the nominal 0.4283), the loop closed through the
/// one-step-delayed disturbance estimate (2.16) is unstable for the thesis's K_I = 1000
/// (a sign-alternating oscillation between the actuator limits; an independent
/// re-implementation of the α = 1 law gives the same). It is stable only for small K_I
/// (200 here, at α = 1), and there α = 0.8 destabilises it instead of reducing the overshoot.
/// Whatever plant the thesis simulated, it was not (4.52) as printed; the claim 6b test runs
/// on the PS1H80 stage instead.
#[test]
fn known_deviation_dfismc_on_printed_4_52_plant() {
    let tail_max = |o: &runner::RunOutput| {
        let e = &o.trace.e;
        e[e.len() * 3 / 4..]
            .iter()
            .fold(0.0_f64, |m, x| m.max(x.abs()))
    };
    let thesis_ki = step(PLANT_4_52, 5.0, 0.1, "ki = 1000.0\nalpha = 1.0");
    assert!(tail_max(&thesis_ki) > 5.0, "K_I = 1000 diverges on (4.52)");
    let small_ki = step(PLANT_4_52, 5.0, 0.1, "ki = 200.0\nalpha = 1.0");
    let e = &small_ki.trace.e;
    let q = e.len() / 4;
    let third = e[2 * q..3 * q].iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    assert!(
        tail_max(&small_ki) < 0.05,
        "K_I = 200, α = 1 stays near the set-point"
    );
    assert!(tail_max(&small_ki) < third, "and its oscillation decays");
    assert!(e[e.len() - 1] * e[e.len() - 2] < 0.0, "sign-alternating");
    let small_alpha = step(PLANT_4_52, 5.0, 0.1, "ki = 200.0\nalpha = 0.8");
    assert!(tail_max(&small_alpha) > 1.0, "α = 0.8 destabilises it");
}

/// A fractional PID step on the nominal plant (2.2), Table 4.1 row 1 except K_I and the FOI.
fn fopid_step(ki: f64, foi: &str) -> runner::RunOutput {
    run(&format!(
        "[run]\nsample_time_s = 0.0005\nduration_s = 1.0\nsteady_state_from_s = 0.8\n\
         [stage]\npreset = \"nominal\"\n\
         [reference]\nkind = \"step\"\nfrom_um = 0.0\nto_um = 5.0\nat_s = 0.0\n\
         [controller]\nkind = \"fopid\"\nki = {ki}\nfoi = \"{foi}\"\n"
    ))
}

/// Claim 5's consequence (Sec. 4.3): a fractional PID on the short-memory FOI loses the
/// integral's steady-state compensation, on the recursive FOI it keeps it. On the nominal
/// plant, with Table 4.1 row 1 and K_I = 0.05 (where both loops are stable), the recursive
/// law removes a 5 µm step error, while the short-memory law settles at the error of a
/// purely static loop, e = r/(1 + G(1)(K_P + K_I Σω + K_D Σc)) (Σω = N^α/Γ(α+1), the
/// saturated integral; Σc the GL coefficients' sum). With Table 4.1's own K_I = 0.8845 the
/// short-memory loop does not settle at all within 1 s.
#[test]
fn claim5_fopid_short_memory_loses_steady_state_compensation() {
    let (kp, kd, alpha, beta, n) = (0.3635, 0.4924, 0.9875, 0.1125, 100);
    let ki = 0.05;
    let e_end = |o: &runner::RunOutput| o.trace.e[o.trace.e.len() - 1];
    let rec = fopid_step(ki, "recursive");
    assert!(
        rec.summary.metrics.maxte_ss_um < 1e-3,
        "recursive removes the error"
    );
    let short = fopid_step(ki, "short-memory");
    let sum_w: f64 = omega(alpha, n, 1.0).iter().sum();
    let sum_c: f64 = gl_coefficients(beta, n).iter().sum();
    let g1 = ArxModel::thesis().static_gain();
    let e_static = 5.0 / (1.0 + g1 * (kp + ki * sum_w + kd * sum_c));
    assert!(
        rel_close(e_end(&short), e_static, 1e-3),
        "short memory: e = {} vs static loop {e_static}",
        e_end(&short)
    );
    assert!(e_static > 1.0);
    let short_thesis = fopid_step(0.8845, "short-memory");
    assert!(short_thesis.summary.metrics.maxte_ss_um > 1.0);
    let rec_thesis = fopid_step(0.8845, "recursive");
    assert!(rec_thesis.summary.metrics.maxte_ss_um < 1e-3);
}

/// Table 4.1's rows as fractional PID tables (row 1, row 2).
const TABLE_4_1_ROW_1: &str =
    "kp = 0.3635\nki = 0.8845\nkd = 0.4924\nalpha = 0.9875\nbeta = 0.1125";
const TABLE_4_1_ROW_2: &str =
    "kp = 0.2133\nki = 0.9721\nkd = 0.4641\nalpha = 0.9841\nbeta = 0.2178";

fn fopid_table_step(row: &str, time_base: &str) -> runner::RunOutput {
    run(&format!(
        "[run]\nsample_time_s = 0.0005\nduration_s = 1.0\nsteady_state_from_s = 0.5\n\
         [stage]\npreset = \"nominal\"\n\
         [reference]\nkind = \"step\"\nfrom_um = 0.0\nto_um = 5.0\nat_s = 0.0\n\
         [controller]\nkind = \"fopid\"\nmemory = 100\ntime_base = \"{time_base}\"\n{row}\n"
    ))
}

/// Known deviation, Sec. 4.4.4 / Fig. 4.8, and the reason for `time_base = "samples"`: with
/// the weights (4.23) and (4.22) scaled by Ts in seconds as printed, Table 4.1 row 1 needs
/// seconds to remove a step error (after 1 s on the nominal plant y is still below 60 % of
/// the step) and row 2 destabilises the plant — while the thesis shows smooth, fast steps.
/// Counting time in samples (Ts = 1, the scale of the PID (3.109) it is compared with), both
/// rows settle within 15 ms with no steady-state error; they do overshoot (5–15 % on the
/// nominal plant), where Fig. 4.8 shows none.
#[test]
fn known_deviation_fopid_table_4_1_time_base() {
    let slow = fopid_table_step(TABLE_4_1_ROW_1, "seconds");
    assert!(
        slow.trace.y[slow.trace.y.len() - 1] < 3.0,
        "seconds: row 1 is slow"
    );
    let wild = fopid_table_step(TABLE_4_1_ROW_2, "seconds");
    assert!(
        wild.summary.metrics.maxte_ss_um > 1.0,
        "seconds: row 2 unstable"
    );
    for row in [TABLE_4_1_ROW_1, TABLE_4_1_ROW_2] {
        let m = fopid_table_step(row, "samples").summary.metrics;
        assert!(m.maxte_ss_um < 1e-6, "samples: no steady-state error");
        assert!(m.settling_time_s.unwrap() < 0.015, "samples: settles fast");
        let os = m.overshoot_pct.unwrap();
        assert!((5.0..15.0).contains(&os), "samples: overshoot {os:.1} %");
    }
}
