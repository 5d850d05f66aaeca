//! The lessons (www/lessons/): each lesson's starting experiment (its TOML
//! front matter between `+++` lines, as www/js/lessons.js reads it) and
//! each change its text asks for, run on the simulated stage, with the
//! effect the text describes checked.

use piezolab_core::runner::{self, RunOutput};
use piezolab_core::{Experiment, ExperimentFile};

const TS: f64 = 5e-4;

/// The experiment of a lesson file.
fn lesson(file: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../www/lessons")
        .join(file);
    let text = std::fs::read_to_string(&path).expect("lesson file");
    let mut parts = text.splitn(3, "+++\n");
    assert_eq!(parts.next(), Some(""), "{file}: no front matter");
    parts.next().expect("front matter").to_string()
}

fn run(toml: &str) -> (Experiment, RunOutput) {
    let exp = Experiment::new(ExperimentFile::from_toml(toml).expect("parses")).expect("valid");
    let out = runner::run(&exp).expect("runs");
    assert!(out.stopped.is_none(), "stopped: {toml}");
    (exp, out)
}

/// `toml` with the line `from` (exact, whole line) replaced by `to`.
fn with_line(toml: &str, from: &str, to: &str) -> String {
    let mut found = false;
    let out: Vec<&str> = toml
        .lines()
        .map(|l| {
            if l.trim() == from {
                found = true;
                to
            } else {
                l
            }
        })
        .collect();
    assert!(found, "no line {from:?}");
    out.join("\n") + "\n"
}

/// The widest gap between the rising and the falling branch of the u–y
/// curve from sample `from` on (the lab's Hysteresis u–y tab), µm: the mean
/// y of each branch in 16 bins of u, compared bin by bin.
fn loop_width(o: &RunOutput, from: usize) -> f64 {
    let (u, y) = (&o.trace.u[from..], &o.trace.y[from..]);
    let (lo, hi) = u
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    let bins = 16;
    let mut sum = vec![[0.0f64; 2]; bins];
    let mut n = vec![[0usize; 2]; bins];
    for k in 1..u.len() {
        let d = u[k] - u[k - 1];
        if d == 0.0 {
            continue;
        }
        let dir = usize::from(d < 0.0);
        let b = (((u[k] - lo) / (hi - lo)) * bins as f64).min(bins as f64 - 1.0) as usize;
        sum[b][dir] += y[k];
        n[b][dir] += 1;
    }
    (2..bins - 2)
        .filter(|&b| n[b][0] > 0 && n[b][1] > 0)
        .map(|b| (sum[b][1] / n[b][1] as f64 - sum[b][0] / n[b][0] as f64).abs())
        .fold(0.0, f64::max)
}

// ------------------------------------------------- lesson 1: hysteresis, creep

const L1: &str = "01-hysteresis-creep.md";

/// The part of `x[from..]` that a sine of `f` Hz (plus an offset) does not
/// explain, as a fraction of its RMS: 0 for a clean sine.
fn not_a_sine(x: &[f64], from: usize, f: f64) -> f64 {
    let w = std::f64::consts::TAU * f * TS;
    let rows: Vec<([f64; 3], f64)> = (from..x.len())
        .map(|k| {
            let t = w * k as f64;
            ([t.sin(), t.cos(), 1.0], x[k])
        })
        .collect();
    // Normal equations of the 3-term least-squares fit, by Cramer's rule.
    let mut a = [[0.0; 3]; 3];
    let mut b = [0.0; 3];
    for (r, y) in &rows {
        for i in 0..3 {
            b[i] += r[i] * y;
            for j in 0..3 {
                a[i][j] += r[i] * r[j];
            }
        }
    }
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&a);
    let c: Vec<f64> = (0..3)
        .map(|i| {
            let mut m = a;
            for (row, bi) in m.iter_mut().zip(b) {
                row[i] = bi;
            }
            det(&m) / d
        })
        .collect();
    let (mut res, mut tot) = (0.0, 0.0);
    let mean = rows.iter().map(|r| r.1).sum::<f64>() / rows.len() as f64;
    for (r, y) in &rows {
        let fit = c[0] * r[0] + c[1] * r[1] + c[2];
        res += (y - fit).powi(2);
        tot += (y - mean).powi(2);
    }
    (res / tot).sqrt()
}

/// Lesson 1, "Look" and change 1: the stage's u–y curve is a loop of about
/// 0.8 µm with the Prandtl-Ishlinskii model and (almost) none with
/// `hysteresis = "none"`; the error is visibly not a clean sine with
/// hysteresis (over 3 % of its RMS is not the 1 Hz sine: 5 % measured) and
/// nearly one without (below a fifth of that: 0.3 % measured).
#[test]
fn lesson1_loop_with_hysteresis_none_without() {
    let base = lesson(L1);
    let (exp, on) = run(&base);
    let (_, off) = run(&with_line(
        &base,
        "hysteresis = \"prandtl-ishlinskii\"",
        "hysteresis = \"none\"",
    ));
    let (w_on, w_off) = (loop_width(&on, exp.k_ss()), loop_width(&off, exp.k_ss()));
    let (d_on, d_off) = (
        not_a_sine(&on.trace.e, exp.k_ss(), 1.0),
        not_a_sine(&off.trace.e, exp.k_ss(), 1.0),
    );
    eprintln!(
        "loop width on {w_on:.3} um, none {w_off:.3} um; error not a sine: on {d_on:.3}, none {d_off:.3}"
    );
    assert!(w_on > 0.5, "{w_on}");
    assert!(w_off < 0.3 * w_on, "{w_off} vs {w_on}");
    assert!(d_on > 0.03 && d_off < d_on / 5.0, "{d_on} {d_off}");
}

/// Lesson 1, change 2: the Prandtl-Ishlinskii model is rate independent,
/// but the whole stage is not: in the lesson's loop the u–y loop at 0.2 Hz
/// differs from the 1 Hz one (creep adds a slow, rate-dependent part, and
/// the weak controller's amplitude changes with f).
#[test]
fn lesson1_whole_stage_loop_depends_on_rate() {
    let base = lesson(L1);
    let slow = with_line(&base, "frequency_hz = 1.0", "frequency_hz = 0.2");
    let slow = with_line(&slow, "duration_s = 2.0", "duration_s = 10.0");
    let slow = with_line(
        &slow,
        "steady_state_from_s = 0.5",
        "steady_state_from_s = 5.0",
    );
    let (e1, o1) = run(&base);
    let (e2, o2) = run(&slow);
    let (w1, w2) = (loop_width(&o1, e1.k_ss()), loop_width(&o2, e2.k_ss()));
    eprintln!("loop width 1 Hz {w1:.3} um, 0.2 Hz {w2:.3} um");
    assert!((w1 - w2).abs() > 0.05 * w1, "{w1} {w2}");
}

/// Lesson 1, change 3: under a held 0 → 5 µm step the integral controller
/// keeps lowering u with creep on (it cancels the drift), and holds it
/// with creep off.
#[test]
fn lesson1_creep_makes_the_controller_back_off() {
    let base = lesson(L1);
    let step = base.replace(
        "kind = \"sine\"\namplitude_um = 4.0\nfrequency_hz = 1.0\nphase_rad = -1.5707963267948966\noffset_um = 6.0",
        "kind = \"step\"\nfrom_um = 0.0\nto_um = 5.0\nat_s = 0.0",
    );
    let step = with_line(&step, "duration_s = 2.0", "duration_s = 10.0");
    let step = with_line(&step, "ki = 0.02", "ki = 0.2");
    let u_drop = |text: &str| {
        let (_, o) = run(text);
        let u = &o.trace.u;
        let at = |t: f64| u[(t / TS) as usize];
        at(1.0) - at(9.99)
    };
    let on = u_drop(&step);
    let off = u_drop(&with_line(&step, "creep = true", "creep = false"));
    eprintln!("u(1 s) - u(10 s): creep on {on:.4} V, off {off:.4} V");
    assert!(on > 0.05, "{on}");
    assert!(off.abs() < 0.2 * on, "{off}");
}

// -------------------------------------------------- lesson 2: MPC, pseudo MPC

const L2: &str = "02-mpc-pseudo-mpc.md";

fn settling_samples(o: &RunOutput) -> f64 {
    o.summary.metrics.settling_time_s.expect("settles") / TS
}

/// Lesson 2, "Look": the pseudo MPC settles the step in about 8 samples
/// (Fig. 2.6: 8); change 1: the MPC settles too, and a heavier input weight
/// makes it slower; change 2: slower poles settle later, faster ones sooner.
#[test]
fn lesson2_settling_samples_weights_and_poles() {
    let base = lesson(L2);
    let (_, p) = run(&base);
    let k = settling_samples(&p);
    let mpc = with_line(&base, "kind = \"pseudo-mpc\"", "kind = \"mpc\"");
    let (_, m) = run(&mpc);
    let (_, m_heavy) = run(&(mpc.clone() + "weight_u = 10.0\n"));
    let (_, slow) = run(&(base.clone() + "poles = [0.6, 0.6, 0.5, 0.5]\n"));
    let (_, fast) = run(&(base.clone() + "poles = [0.1, 0.1, 0.1, 0.1]\n"));
    let s = [
        k,
        settling_samples(&m),
        settling_samples(&m_heavy),
        settling_samples(&slow),
        settling_samples(&fast),
    ];
    eprintln!(
        "settling samples: pseudo {}, mpc {}, mpc weight_u 10 {}, poles 0.6/0.5 {}, poles 0.1 {}",
        s[0], s[1], s[2], s[3], s[4]
    );
    assert!((6.0..=10.0).contains(&k), "{k}");
    assert!(s[2] > s[1], "{s:?}");
    assert!(s[3] > s[0] && s[4] <= s[0], "{s:?}");
}

/// Lesson 2, change 3: a 1 µm step force at 0.05 s; both laws carry the
/// one-step-delayed disturbance estimate (2.16)–(2.17) and leave no lasting
/// error (the last 20 ms within 0.02 µm on average) (Sec. 2.6.3).
#[test]
fn lesson2_force_rejected() {
    let base = lesson(L2);
    let force = "[[stage.disturbance]]\nkind = \"step\"\nat_s = 0.05\namplitude_um = 1.0\n";
    for law in ["pseudo-mpc", "mpc"] {
        let text = with_line(&base, "kind = \"pseudo-mpc\"", &format!("kind = \"{law}\"")) + force;
        let (_, o) = run(&text);
        let e = &o.trace.e;
        let tail = &e[e.len() - 40..];
        let mean = tail.iter().sum::<f64>() / tail.len() as f64;
        eprintln!("{law}: mean error over the last 20 ms {mean:.4} um");
        assert!(mean.abs() < 0.02, "{law}: {mean}");
    }
}

// --------------------------------------------------- lesson 3: sliding modes

const L3: &str = "03-sliding-mode.md";

fn signal<'a>(o: &'a RunOutput, name: &str) -> &'a [f64] {
    o.trace
        .signal(name)
        .unwrap_or_else(|| panic!("no signal {name}"))
}

/// Lesson 3, "Look": the PPF-DSMC error stays inside its zone after the
/// first samples (on ps1h80: over the steady state); change 1: the
/// conventional zone with δ̄0 = 3, δ̲0 = 1 leaves an offset of about
/// μ∞(δ̄0 − δ̲0)/2 (3.55), which the modified zone removes (3.62).
#[test]
fn lesson3_zone_kept_and_offset_of_the_conventional_zone() {
    let base = lesson(L3);
    let (exp, o) = run(&base);
    let (e, up, lo) = (
        &o.trace.e,
        signal(&o, "zone_upper"),
        signal(&o, "zone_lower"),
    );
    let out = (exp.k_ss()..e.len())
        .filter(|&k| e[k] > up[k] || e[k] < lo[k])
        .count();
    eprintln!("samples out of the zone in steady state: {out}");
    assert_eq!(out, 0);
    let mean = |o: &RunOutput, k_ss: usize| {
        let t = &o.trace.e[k_ss..];
        t.iter().sum::<f64>() / t.len() as f64
    };
    let zone = |z: &str| {
        run(
            &(with_line(&base, "zone = \"modified\"", &format!("zone = \"{z}\""))
                + "delta_upper0 = 3.0\ndelta_lower0 = 1.0\n"),
        )
    };
    let (ec, c) = zone("conventional");
    let (em, m) = zone("modified");
    let (oc, om) = (mean(&c, ec.k_ss()), mean(&m, em.k_ss()));
    eprintln!("mean steady error: conventional {oc:.4} um, modified {om:.4} um");
    assert!(oc.abs() > 3.0 * om.abs() && oc.abs() > 0.1, "{oc} {om}");
}

/// Lesson 3, change 2, what the simulated stage shows: on the 10 Hz sine
/// DSMC's error is *smaller* at λ = 0.5 than at λ = 0.1, the opposite of
/// Fig. 3.4 (docs/calibration.md: the hysteresis's amplitude-dependent
/// slope, which the near-dead-beat λ = 0.1 tolerates least), as the lesson
/// says; and on a step at t = 0, settling grows with λ from 0.5 to 0.9.
#[test]
fn lesson3_dsmc_lambda_as_the_lesson_says() {
    let base = lesson(L3);
    let dsmc = |l: f64| {
        let t = base.replace(
            "kind = \"ppf-dsmc\"\nzone = \"modified\"",
            &format!("kind = \"dsmc\"\nlambda = {l}"),
        );
        run(&t).1.summary.metrics.rmste_ss_um
    };
    let (a, b) = (dsmc(0.1), dsmc(0.5));
    eprintln!("DSMC 10 Hz RMSTE_ss: λ = 0.1 {a:.4}, 0.5 {b:.4}");
    assert!(a > b, "{a} {b}");
    let step = |l: f64| {
        let t = base
            .replace(
                "kind = \"sine\"\namplitude_um = 4.0\nfrequency_hz = 10.0\nphase_rad = -1.5707963267948966\noffset_um = 6.0",
                "kind = \"step\"\nfrom_um = 0.0\nto_um = 5.0\nat_s = 0.0",
            )
            .replace(
                "kind = \"ppf-dsmc\"\nzone = \"modified\"",
                &format!("kind = \"dsmc\"\nlambda = {l}"),
            );
        run(&t).1.summary.metrics.settling_time_s.expect("settles")
    };
    let (s5, s9) = (step(0.5), step(0.9));
    eprintln!("DSMC step settling: λ = 0.5 {s5:.4} s, 0.9 {s9:.4} s");
    assert!(s9 > s5);
}

/// Lesson 3, change 3 (Fig. 3.33): from 1 to 20 Hz the PID's error grows
/// several times more than PPF-DSMC's, and at 20 Hz it is the larger.
#[test]
fn lesson3_pid_degrades_faster_than_ppf_dsmc() {
    let base = lesson(L3);
    let at = |f: f64, pid: bool| {
        let mut t = with_line(&base, "frequency_hz = 10.0", &format!("frequency_hz = {f}"));
        if pid {
            t = t.replace(
                "kind = \"ppf-dsmc\"\nzone = \"modified\"",
                "kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0",
            );
        }
        run(&t).1.summary.metrics.rmste_ss_um
    };
    let pid = [at(1.0, true), at(10.0, true), at(20.0, true)];
    let ppf = [at(1.0, false), at(10.0, false), at(20.0, false)];
    eprintln!("RMSTE_ss at 1, 10, 20 Hz: PID {pid:?}, PPF-DSMC {ppf:?}");
    assert!(pid[2] / pid[0] > 3.0 * (ppf[2] / ppf[0]), "{pid:?} {ppf:?}");
    assert!(pid[2] > ppf[2], "{pid:?} {ppf:?}");
}

// ---------------------------------------------- lesson 4: fractional, PSO, fuzzy

/// Lesson 4's starting experiment runs and settles the step.
#[test]
fn lesson4_starting_experiment_settles() {
    let (_, o) = run(&lesson("04-fractional-pso-fuzzy.md"));
    let m = o.summary.metrics;
    eprintln!(
        "fopid step: settling {:?} s, overshoot {:?} %",
        m.settling_time_s, m.overshoot_pct
    );
    assert!(m.settling_time_s.is_some());
}

/// The steady-state RMSTE of a run, µm.
fn rmste_ss(o: &RunOutput) -> f64 {
    o.summary.metrics.rmste_ss_um
}

/// Lesson 4, change 1, a known deviation: the thesis's short-memory
/// integral (4.11) with N = 20 leaves a steady error (Fig. 4.3). On the
/// simulated stage it does worse: the loop oscillates (overshoot above
/// 100 %) until the travel guard trips within the first 0.1 s. With a
/// memory as long as the run (N = 1000) it settles, with the steady error
/// of the recursive integral (4.16)–(4.18) within the sensor noise. The
/// lesson says so.
#[test]
fn known_deviation_lesson4_short_memory_n20_trips_rather_than_leaving_an_error() {
    let base = lesson("04-fractional-pso-fuzzy.md");
    let (_, recursive) = run(&base);
    let short = |n: usize| {
        let t = with_line(
            &base,
            "kind = \"fopid\"",
            &format!("kind = \"fopid\"\nfoi = \"short-memory\"\nmemory = {n}"),
        );
        run(&t).1
    };
    let n20 = short(20);
    let (k, _) = n20.trip.as_ref().expect("N = 20 trips");
    assert!(*k < 200, "tripped at {k}");
    assert!(n20.summary.metrics.overshoot_pct.is_some_and(|o| o > 100.0));
    let n1000 = short(1000);
    assert!(n1000.trip.is_none());
    eprintln!(
        "steady RMSTE: recursive {} µm, short-memory N = 1000 {} µm; N = 20 tripped at {k}",
        rmste_ss(&recursive),
        rmste_ss(&n1000)
    );
    // N = 1000 is the whole run: it forgets nothing, and its steady error
    // is the recursive integral's within the noise (4.20 against 4.15 nm
    // since the ziggurat noise draws, issue 11; 10 % above before: the
    // former assertion of "the thesis's direction" rested on the draws).
    let ratio = rmste_ss(&n1000) / rmste_ss(&recursive);
    assert!((0.9..1.1).contains(&ratio), "ratio {ratio}");
}

/// Lesson 4, change 2: PSO with 5 particles and 15 iterations, as the
/// thesis did (Sec. 4.4.3), over the safe zone: the history never rises,
/// the tuned ITAE is below the default parameters' ITAE, and the tuned
/// file reproduces it; 5 × (15 + 1) = 80 runs, as the lesson's answer
/// counts.
#[test]
fn lesson4_pso_improves_on_the_defaults() {
    use piezolab_core::tune::{self, Flow, PsoConfig, TuneSpec};
    let base = lesson("04-fractional-pso-fuzzy.md");
    let (_, default) = run(&base);
    let file = ExperimentFile::from_toml(&base).expect("parses");
    let spec = TuneSpec {
        pso: PsoConfig {
            population: 5,
            iterations: 15,
            seed: 1,
            ..PsoConfig::default()
        },
        ..TuneSpec::defaults(&file).expect("a tunable law")
    };
    let t = tune::tune(&file, &spec, &mut |_| Flow::Continue).expect("tunes");
    let h = &t.pso.history;
    assert!(h.windows(2).all(|w| w[1] <= w[0]), "{h:?}");
    assert_eq!(t.pso.evaluations, 80);
    let itae = default.summary.metrics.itae;
    eprintln!("ITAE: defaults {itae}, tuned {}", t.best_cost);
    assert!(
        t.best_cost < itae,
        "tuned {} vs defaults {itae}",
        t.best_cost
    );
}

/// Lesson 4, change 3: DFISMC with the fuzzy tuning of K_I and α
/// (4.53)–(4.56) off, then on (Fig. 4.24): both settle the step; the
/// lesson asks the class to compare overshoot and ITAE, so this checks
/// that the fuzzy block really changes the run (the scheduled gains
/// differ), not which way (the text does not claim one).
#[test]
fn lesson4_fuzzy_changes_the_dfismc_run() {
    let base = lesson("04-fractional-pso-fuzzy.md");
    let off = with_line(
        &base,
        "kind = \"fopid\"",
        "kind = \"dfismc\"\nfuzzy = false",
    );
    let on = with_line(&base, "kind = \"fopid\"", "kind = \"dfismc\"\nfuzzy = true");
    let (_, off) = run(&off);
    let (_, on) = run(&on);
    let (m_off, m_on) = (off.summary.metrics, on.summary.metrics);
    eprintln!(
        "dfismc fuzzy off: overshoot {:?} %, ITAE {}; on: overshoot {:?} %, ITAE {}",
        m_off.overshoot_pct, m_off.itae, m_on.overshoot_pct, m_on.itae
    );
    assert!(m_off.settling_time_s.is_some() && m_on.settling_time_s.is_some());
    assert_ne!(m_off.itae, m_on.itae);
    let ki = signal(&on, "ki_fuzzy");
    assert!(
        ki.iter().any(|&x| x != ki[0]),
        "the fuzzy block never moved K_I"
    );
}
