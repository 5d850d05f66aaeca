//! The lessons (www/lessons/), checked against the simulator through core.
//!
//! Each lesson file holds its starting experiment (TOML between two `+++`
//! lines, as www/js/lessons.js reads it) and Markdown text. Every figure the
//! text states about the simulator is marked `{{id: value}}` (a bound:
//! `{{id: <value}}` or `{{id: >value}}`); the lab shows the value, a printed
//! worksheet a blank. The test named after the lesson and the claim runs
//! what the text asks for, measures the figure and checks it against the
//! marked value with a tolerance ([`Checks::fig`]). Figures the text quotes
//! from the thesis are marked `{{thesis: value}}` and not checked here.
//!
//! Two lints keep the text honest ([`every_marked_figure_has_a_check`],
//! [`no_unmarked_figure_in_a_lesson`]): every marked id is checked by some
//! test of this file, and a number followed by a unit (µm, ms, %, samples,
//! …) in the text is either a marked figure, a thesis figure, or a setting
//! of the experiment (a value of the front matter, or one written in a code
//! span such as `frequency_hz = 0.2`).

use core::ops::ControlFlow;
use std::collections::BTreeSet;

use piezolab_core::analysis;
use piezolab_core::control::LAWS;
use piezolab_core::ident::{self, Excitation, IdentReport};
use piezolab_core::runner::{self, ClosedLoop, Phase, RunOutput};
use piezolab_core::safety::TripReason;
use piezolab_core::stage;
use piezolab_core::tune::{self, Objective, TuneRequest};
use piezolab_core::{Experiment, ExperimentFile};

const TS: f64 = 5e-4;

/// Every lesson file, in the order of www/lessons/index.json.
const LESSONS: [&str; 7] = [
    "01-hysteresis-creep.md",
    "02-mpc-pseudo-mpc.md",
    "03-sliding-mode.md",
    "04-fractional-pso-fuzzy.md",
    "05-identification-analysis.md",
    "06-comparison.md",
    "07-real-stage.md",
];
const L1: &str = LESSONS[0];
const L2: &str = LESSONS[1];
const L3: &str = LESSONS[2];
const L4: &str = LESSONS[3];
const L5: &str = LESSONS[4];
const L6: &str = LESSONS[5];
const L7: &str = LESSONS[6];

// ------------------------------------------------------------ lesson files

/// A marked figure of a lesson's text.
#[derive(Clone, Debug)]
struct Figure {
    id: String,
    claim: Claim,
}

/// What a marked figure states.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Claim {
    /// About this value (within the check's tolerance).
    About(f64),
    /// Below this value.
    Below(f64),
    /// Above this value.
    Above(f64),
}

/// One lesson: its experiment and its text.
struct Lesson {
    file: &'static str,
    toml: String,
    body: String,
}

fn read(file: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../www/lessons")
        .join(file);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"))
}

/// The lesson file `file`, split as www/js/lessons.js splits it.
fn lesson(file: &'static str) -> Lesson {
    let text = read(file);
    let mut parts = text.splitn(3, "+++\n");
    assert_eq!(parts.next(), Some(""), "{file}: no front matter");
    let toml = parts.next().expect("front matter").to_string();
    let body = parts
        .next()
        .expect("a text after the front matter")
        .to_string();
    Lesson { file, toml, body }
}

/// The `{{…}}` marks of a text: (inside, byte range of the whole mark).
fn marks(text: &str) -> Vec<(&str, std::ops::Range<usize>)> {
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(i) = text[at..].find("{{") {
        let start = at + i;
        let end = text[start..]
            .find("}}")
            .map(|j| start + j + 2)
            .unwrap_or_else(|| panic!("an unclosed {{{{ at byte {start}"));
        out.push((&text[start + 2..end - 2], start..end));
        at = end;
    }
    out
}

/// The number of a figure mark (`0.81`, `<0.02`, `>100`, `1e-6`).
fn claim_of(v: &str) -> Claim {
    let v = v.trim();
    let num = |s: &str| -> f64 {
        s.trim()
            .replace('−', "-")
            .parse()
            .unwrap_or_else(|_| panic!("not a number: {s:?}"))
    };
    if let Some(s) = v.strip_prefix('<') {
        Claim::Below(num(s))
    } else if let Some(s) = v.strip_prefix('>') {
        Claim::Above(num(s))
    } else {
        Claim::About(num(v))
    }
}

impl Lesson {
    /// The marked figures of the text (`thesis` marks left out).
    fn figures(&self) -> Vec<Figure> {
        marks(&self.body)
            .into_iter()
            .filter_map(|(inside, _)| {
                let (id, v) = inside.split_once(':').unwrap_or_else(|| {
                    panic!("{}: a mark without `id: value`: {inside:?}", self.file)
                });
                let id = id.trim();
                (id != "thesis").then(|| Figure {
                    id: id.to_string(),
                    claim: claim_of(v),
                })
            })
            .collect()
    }
}

/// The checks of one test: each figure measured, compared with the text, and
/// every mismatch reported at [`Checks::done`] (not only the first).
struct Checks<'a> {
    lesson: &'a Lesson,
    figures: Vec<Figure>,
    failures: Vec<String>,
}

impl<'a> Checks<'a> {
    fn new(lesson: &'a Lesson) -> Self {
        Self {
            lesson,
            figures: lesson.figures(),
            failures: Vec::new(),
        }
    }

    /// The text's figure `id` against `measured`: within `tol` (absolute) of
    /// an `About` value; strictly past a bound.
    fn fig(&mut self, id: &str, measured: f64, tol: f64) {
        eprintln!("{} {id}: measured {measured}", self.lesson.file);
        let found: Vec<Claim> = self
            .figures
            .iter()
            .filter(|f| f.id == id)
            .map(|f| f.claim)
            .collect();
        if found.is_empty() {
            self.failures
                .push(format!("{id}: not in the text (measured {measured})"));
        }
        for c in found {
            let ok = match c {
                Claim::About(v) => (measured - v).abs() <= tol,
                Claim::Below(v) => measured < v,
                Claim::Above(v) => measured > v,
            };
            if !ok {
                self.failures.push(format!(
                    "{id}: the text says {c:?}, the simulator gives {measured} (tolerance {tol})"
                ));
            }
        }
    }

    /// A claim the text makes without a figure (a trend, a yes or no).
    fn holds(&mut self, what: &str, ok: bool) {
        eprintln!("{}: {what}: {ok}", self.lesson.file);
        if !ok {
            self.failures.push(format!("does not hold: {what}"));
        }
    }

    fn done(self) {
        assert!(
            self.failures.is_empty(),
            "{}:\n  {}",
            self.lesson.file,
            self.failures.join("\n  ")
        );
    }
}

// ------------------------------------------------------------ experiments

fn experiment(toml: &str) -> Experiment {
    Experiment::new(ExperimentFile::from_toml(toml).expect("parses")).expect("valid")
}

/// Runs `toml` to its end; the run must not stop early.
fn run(toml: &str) -> (Experiment, RunOutput) {
    let exp = experiment(toml);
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

/// The `[controller]` table of `toml` replaced by `body` (the last table of
/// every lesson's front matter).
fn with_controller(toml: &str, body: &str) -> String {
    let at = toml.find("[controller]").expect("a [controller] table");
    format!("{}[controller]\n{body}\n", &toml[..at])
}

/// The `[reference]` table of `toml` replaced by `body`.
fn with_reference(toml: &str, body: &str) -> String {
    let at = toml.find("[reference]").expect("a [reference] table");
    let end = toml[at..]
        .find("[controller]")
        .expect("[controller] after it")
        + at;
    format!("{}[reference]\n{body}\n\n{}", &toml[..at], &toml[end..])
}

fn signal<'a>(o: &'a RunOutput, name: &str) -> &'a [f64] {
    o.trace
        .signal(name)
        .unwrap_or_else(|| panic!("no signal {name}"))
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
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

// ------------------------------------------------- lesson 1: hysteresis, creep

/// Lesson 1, "Look" and change 1: the stage's u–y curve is a loop with the
/// Prandtl-Ishlinskii model and (almost) none with `hysteresis = "none"`;
/// the error is not a clean 1 Hz sine with hysteresis and nearly one
/// without; `none` is linear at the small-signal gain, (2.2)'s.
#[test]
fn lesson1_loop_with_hysteresis_none_without() {
    let l = lesson(L1);
    let mut c = Checks::new(&l);
    let (exp, on) = run(&l.toml);
    let none = with_line(
        &l.toml,
        "hysteresis = \"prandtl-ishlinskii\"",
        "hysteresis = \"none\"",
    );
    let (_, off) = run(&none);
    c.fig("l1_loop_pi", loop_width(&on, exp.k_ss()), 0.03);
    c.fig("l1_loop_none", loop_width(&off, exp.k_ss()), 0.015);
    c.fig(
        "l1_not_sine_pi",
        100.0 * not_a_sine(&on.trace.e, exp.k_ss(), 1.0),
        1.0,
    );
    c.fig(
        "l1_not_sine_none",
        100.0 * not_a_sine(&off.trace.e, exp.k_ss(), 1.0),
        0.3,
    );
    let gain = stage::small_signal_gain(&experiment(&none).file().stage).expect("a gain");
    c.fig("l1_gain_none", gain, 0.005);
    c.done();
}

/// Lesson 1, change 2: at 0.2 Hz (10 s run) the whole stage's loop is wider
/// than at 1 Hz, on the Prandtl-Ishlinskii stage and on the `none` stage
/// (creep alone): the Prandtl-Ishlinskii model itself is rate independent,
/// the stage's creep is not.
#[test]
fn lesson1_whole_stage_loop_wider_at_0_2_hz() {
    let l = lesson(L1);
    let mut c = Checks::new(&l);
    let slow = |toml: &str| {
        let t = with_line(toml, "frequency_hz = 1.0", "frequency_hz = 0.2");
        let t = with_line(&t, "duration_s = 2.0", "duration_s = 10.0");
        with_line(&t, "steady_state_from_s = 0.5", "steady_state_from_s = 5.0")
    };
    let none = with_line(
        &l.toml,
        "hysteresis = \"prandtl-ishlinskii\"",
        "hysteresis = \"none\"",
    );
    let width = |t: &str| {
        let (e, o) = run(t);
        loop_width(&o, e.k_ss())
    };
    let (pi1, pi02) = (width(&l.toml), width(&slow(&l.toml)));
    let (n1, n02) = (width(&none), width(&slow(&none)));
    c.fig("l1_loop_pi", pi1, 0.03);
    c.fig("l1_loop_pi_02", pi02, 0.03);
    c.fig("l1_loop_none", n1, 0.015);
    c.fig("l1_loop_none_02", n02, 0.015);
    c.holds("wider at 0.2 Hz, Prandtl-Ishlinskii", pi02 > pi1);
    c.holds("wider at 0.2 Hz, none", n02 > n1);
    c.done();
}

/// Lesson 1, change 3: under a held 0 → 5 µm step (at t = 0, 10 s,
/// `ki = 0.2`) the integral controller keeps lowering u with creep on (it
/// cancels the drift), and holds it with creep off.
#[test]
fn lesson1_creep_makes_the_controller_back_off() {
    let l = lesson(L1);
    let mut c = Checks::new(&l);
    let step = with_reference(
        &l.toml,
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
    c.fig("l1_u_drop_creep", on, 0.02);
    c.fig("l1_u_drop_no_creep", off.abs(), 0.0);
    c.done();
}

// -------------------------------------------------- lesson 2: MPC, pseudo MPC

fn settling_samples(o: &RunOutput) -> f64 {
    o.summary.metrics.settling_time_s.expect("settles") / TS
}

/// Lesson 2, "Look": the pseudo MPC's settling in samples and its steady
/// MAXTE and RMSTE; change 1: the MPC, and the MPC with `weight_u = 10`;
/// change 2: slower and faster poles.
#[test]
fn lesson2_settling_samples_weights_and_poles() {
    let l = lesson(L2);
    let mut c = Checks::new(&l);
    let (_, p) = run(&l.toml);
    c.fig("l2_pmpc_samples", settling_samples(&p), 0.0);
    c.fig("l2_pmpc_maxte", p.summary.metrics.maxte_ss_um, 0.002);
    c.fig("l2_pmpc_rmste", p.summary.metrics.rmste_ss_um, 0.0005);
    let mpc = with_line(&l.toml, "kind = \"pseudo-mpc\"", "kind = \"mpc\"");
    let (_, m) = run(&mpc);
    c.fig("l2_mpc_samples", settling_samples(&m), 0.0);
    let (_, heavy) = run(&(mpc.clone() + "weight_u = 10.0\n"));
    c.fig("l2_mpc_wu10_samples", settling_samples(&heavy), 0.0);
    let (_, slow) = run(&(l.toml.clone() + "poles = [0.6, 0.6, 0.5, 0.5]\n"));
    c.fig("l2_slow_samples", settling_samples(&slow), 0.0);
    let (_, fast) = run(&(l.toml.clone() + "poles = [0.1, 0.1, 0.1, 0.1]\n"));
    c.fig("l2_fast_samples", settling_samples(&fast), 0.0);
    c.done();
}

/// Lesson 2, change 3: a 1 µm step force at 0.05 s; both laws carry the
/// one-step-delayed disturbance estimate (2.16)–(2.17) and leave no lasting
/// error (the mean over the last 20 ms) (Sec. 2.6.3).
#[test]
fn lesson2_force_rejected() {
    let l = lesson(L2);
    let mut c = Checks::new(&l);
    let force = "[[stage.disturbance]]\nkind = \"step\"\nat_s = 0.05\namplitude_um = 1.0\n";
    let stage_end = l.toml.find("[reference]").expect("[reference]");
    let mut worst = 0.0f64;
    for law in ["pseudo-mpc", "mpc"] {
        let t = with_line(
            &l.toml,
            "kind = \"pseudo-mpc\"",
            &format!("kind = \"{law}\""),
        );
        let t = format!("{}{force}\n{}", &t[..stage_end], &t[stage_end..]);
        let (_, o) = run(&t);
        let e = &o.trace.e;
        let tail = mean(&e[e.len() - 40..]);
        eprintln!("{law}: mean error over the last 20 ms {tail}");
        assert!(tail.is_finite());
        worst = worst.max(tail.abs());
    }
    c.fig("l2_force_tail", worst, 0.0);
    c.done();
}

// --------------------------------------------------- lesson 3: sliding modes

/// A DSMC (3.1)–(3.10) of λ `l` in place of the lesson's PPF-DSMC.
fn dsmc(toml: &str, l: f64) -> String {
    with_controller(toml, &format!("kind = \"dsmc\"\nlambda = {l}"))
}

/// The lesson's sine at `f` Hz.
fn at_hz(toml: &str, f: f64) -> String {
    with_line(toml, "frequency_hz = 10.0", &format!("frequency_hz = {f}"))
}

/// The step the lesson describes: Reference kind `step`, 0 → 5 µm at t = 0.
fn step_at_0(toml: &str) -> String {
    with_reference(
        toml,
        "kind = \"step\"\nfrom_um = 0.0\nto_um = 5.0\nat_s = 0.0",
    )
}

/// Lesson 3, "Look": the PPF-DSMC error stays inside its zone over the
/// steady state, and the build warns that Table 3.1's K_sw window is empty;
/// change 1: the conventional zone with δ̄0 = 3, δ̲0 = 1 leaves the offset
/// μ∞(δ̄0 − δ̲0)/2 (3.55), which the modified zone removes (3.62).
#[test]
fn lesson3_zone_kept_and_offset_of_the_conventional_zone() {
    let l = lesson(L3);
    let mut c = Checks::new(&l);
    let (exp, o) = run(&l.toml);
    let (e, up, lo) = (
        &o.trace.e,
        signal(&o, "zone_upper"),
        signal(&o, "zone_lower"),
    );
    let out = (exp.k_ss()..e.len())
        .filter(|&k| e[k] > up[k] || e[k] < lo[k])
        .count();
    c.fig("l3_out_of_zone", out as f64, 0.0);
    eprintln!("warnings: {:?}", o.summary.warnings);
    c.holds(
        "a warning names the K_sw window (3.71)–(3.73)",
        o.summary.warnings.iter().any(|w| w.contains("3.71")),
    );
    let zone = |z: &str| {
        let t = with_line(&l.toml, "zone = \"modified\"", &format!("zone = \"{z}\""))
            + "delta_upper0 = 3.0\ndelta_lower0 = 1.0\n";
        let (e, o) = run(&t);
        mean(&o.trace.e[e.k_ss()..])
    };
    c.fig("l3_offset_conventional", zone("conventional"), 0.01);
    c.fig("l3_offset_modified", zone("modified").abs(), 0.0);
    c.done();
}

/// Lesson 3, change 2 on the 10 Hz sine: DSMC's error is smaller at λ = 0.5
/// than at λ = 0.1, the opposite of Fig. 3.4, as the lesson says openly.
#[test]
fn known_deviation_lesson3_dsmc_10hz_error_falls_with_lambda() {
    let l = lesson(L3);
    let mut c = Checks::new(&l);
    let r = |lam: f64| run(&dsmc(&l.toml, lam)).1.summary.metrics.rmste_ss_um;
    let (a, b) = (r(0.1), r(0.5));
    c.fig("l3_dsmc10_l01", a, 0.004);
    c.fig("l3_dsmc10_l05", b, 0.003);
    c.holds("10 Hz: λ = 0.1 worse than λ = 0.5", a > b);
    c.done();
}

/// Lesson 3, change 2 at 40 Hz: from λ = 0.5 to 0.9 the error grows with λ
/// (Fig. 3.4), but λ = 0.1 is worse than 0.5 (the small-λ ringing): the
/// thesis's trend holds only from λ = 0.5 on, as the lesson says.
#[test]
fn known_deviation_lesson3_dsmc_40hz_error_grows_with_lambda_from_0_5_only() {
    let l = lesson(L3);
    let mut c = Checks::new(&l);
    let r = |lam: f64| {
        run(&dsmc(&at_hz(&l.toml, 40.0), lam))
            .1
            .summary
            .metrics
            .rmste_ss_um
    };
    let (a, b, d) = (r(0.1), r(0.5), r(0.9));
    c.fig("l3_dsmc40_l01", a, 0.004);
    c.fig("l3_dsmc40_l05", b, 0.004);
    c.fig("l3_dsmc40_l09", d, 0.004);
    c.holds("40 Hz: grows from λ = 0.5 to 0.9", d > b);
    c.holds("40 Hz: λ = 0.1 above λ = 0.5", a > b);
    c.done();
}

/// Lesson 3, change 2 on a step at t = 0: settling grows with λ from 0.5
/// to 0.9 (Fig. 3.1), while λ = 0.1 overshoots and settles after 0.5 (the
/// amplifier pole, docs/calibration.md).
#[test]
fn known_deviation_lesson3_dsmc_step_lambda_0_1_settles_after_0_5() {
    let l = lesson(L3);
    let mut c = Checks::new(&l);
    let m = |lam: f64| run(&dsmc(&step_at_0(&l.toml), lam)).1.summary.metrics;
    let (a, b, d) = (m(0.1), m(0.5), m(0.9));
    let ms = |m: &piezolab_core::metrics::Metrics| 1e3 * m.settling_time_s.expect("settles");
    c.fig("l3_step_l01_ms", ms(&a), 0.5);
    c.fig("l3_step_l05_ms", ms(&b), 0.5);
    c.fig("l3_step_l09_ms", ms(&d), 1.0);
    c.fig(
        "l3_step_l01_overshoot",
        a.overshoot_pct.expect("a step"),
        1.5,
    );
    c.holds("settling grows from λ = 0.5 to 0.9", ms(&d) > ms(&b));
    c.holds("λ = 0.1 settles after λ = 0.5", ms(&a) > ms(&b));
    c.done();
}

/// Lesson 3, change 3: DISMC (3.23)–(3.28) at its defaults on the 10 Hz
/// sine, against DSMC at the same λ: the integral of the sliding surface
/// takes out most of the error DSMC leaves.
#[test]
fn lesson3_dismc_against_dsmc_on_the_10hz_sine() {
    let l = lesson(L3);
    let mut c = Checks::new(&l);
    let (_, di) = run(&with_controller(&l.toml, "kind = \"dismc\""));
    let (_, ds) = run(&with_controller(&l.toml, "kind = \"dsmc\""));
    let (di, ds) = (
        di.summary.metrics.rmste_ss_um,
        ds.summary.metrics.rmste_ss_um,
    );
    c.fig("l3_dismc10", di, 0.002);
    c.fig("l3_dsmc10_default", ds, 0.004);
    c.holds("DISMC below DSMC", di < ds);
    c.done();
}

/// Lesson 3, change 4 (Fig. 3.33): PID (3.109) against PPF-DSMC at 1, 10
/// and 20 Hz; the PID degrades with frequency, PPF-DSMC hardly; at 1 Hz
/// both MAXTE are above the thesis's 0.02 µm.
#[test]
fn lesson3_pid_degrades_faster_than_ppf_dsmc() {
    let l = lesson(L3);
    let mut c = Checks::new(&l);
    let pid = "kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0";
    let m = |f: f64, p: bool| {
        let t = at_hz(&l.toml, f);
        let t = if p { with_controller(&t, pid) } else { t };
        run(&t).1.summary.metrics
    };
    let (p1, p10, p20) = (m(1.0, true), m(10.0, true), m(20.0, true));
    let (f1, f10, f20) = (m(1.0, false), m(10.0, false), m(20.0, false));
    c.fig("l3_pid_1hz", p1.rmste_ss_um, 0.003);
    c.fig("l3_pid_10hz", p10.rmste_ss_um, 0.02);
    c.fig("l3_pid_20hz", p20.rmste_ss_um, 0.03);
    c.fig("l3_ppf_1hz", f1.rmste_ss_um, 0.003);
    c.fig("l3_ppf_10hz", f10.rmste_ss_um, 0.003);
    c.fig("l3_ppf_20hz", f20.rmste_ss_um, 0.004);
    c.fig("l3_pid_maxte_1hz", p1.maxte_ss_um, 0.006);
    c.fig("l3_ppf_maxte_1hz", f1.maxte_ss_um, 0.008);
    c.holds(
        "PID degrades several times more than PPF-DSMC from 1 to 20 Hz",
        p20.rmste_ss_um / p1.rmste_ss_um > 3.0 * (f20.rmste_ss_um / f1.rmste_ss_um),
    );
    c.done();
}

/// The lab's hit (H during an animation): `Stage::hit` of `amp` µm for
/// 0.01 s (the panel's default duration) at t = 1 s, on the lesson's
/// PPF-DSMC run, stepped as the animation steps it. Returns the samples
/// with `in_zone` = 0 after the hit, and the last of them relative to the
/// hit's end.
fn hit_run(toml: &str, amp: f64, hit_k: usize) -> (usize, Option<isize>) {
    let exp = experiment(toml);
    let mut lp = runner::MeasuredLoop::new(&exp).expect("builds");
    let dur = 0.01;
    let end = hit_k + (dur / TS) as usize;
    while lp.k() < hit_k && lp.step() {}
    assert!(lp.stage_mut().hit(amp, dur), "the stage can be hit");
    while lp.step() {}
    let z = lp.trace().signal("in_zone").expect("in_zone");
    let out: Vec<usize> = (hit_k..z.len()).filter(|&k| z[k] == 0.0).collect();
    (
        out.len(),
        out.last().map(|&last| last as isize - end as isize),
    )
}

/// Lesson 3, question 1: a 0.5 µm hit (the panel's default) leaves the
/// error inside the zone; a 2 µm hit pushes it out (`in_zone` drops to 0)
/// and it is back inside within a few samples of the hit's end.
#[test]
fn lesson3_hit_out_of_the_zone_and_back() {
    let l = lesson(L3);
    let mut c = Checks::new(&l);
    // Hits at eight phases of the 10 Hz sine, from t = 1 s on.
    let at: Vec<usize> = (0..8).map(|i| 2000 + 25 * i).collect();
    let small: Vec<usize> = at.iter().map(|&k| hit_run(&l.toml, 0.5, k).0).collect();
    let big: Vec<(usize, Option<isize>)> = at.iter().map(|&k| hit_run(&l.toml, 2.0, k)).collect();
    eprintln!("samples out of the zone: 0.5 µm {small:?}, 2 µm {big:?}");
    c.fig(
        "l3_hit05_out",
        small.iter().copied().max().unwrap_or(0) as f64,
        0.0,
    );
    c.fig(
        "l3_hit2_out",
        big.iter().map(|b| b.0).min().unwrap_or(0) as f64,
        0.0,
    );
    c.fig(
        "l3_hit2_back",
        big.iter().filter_map(|b| b.1).max().unwrap_or(0) as f64,
        0.0,
    );
    c.done();
}

// ---------------------------------------------- lesson 4: fractional, PSO, fuzzy

/// Lesson 4's starting experiment, a known deviation: the fractional PID
/// at its defaults, Table 4.1's first row (the thesis's tuned gains),
/// settles the step but overshoots by about 20 %, where Fig. 4.8 shows a
/// smooth step without overshoot (see also claims_fractional.rs,
/// `known_deviation_fopid_table_4_1_time_base`).
#[test]
fn known_deviation_lesson4_table_4_1_gains_overshoot_where_fig_4_8_shows_none() {
    let l = lesson(L4);
    let mut c = Checks::new(&l);
    let (_, o) = run(&l.toml);
    let m = o.summary.metrics;
    c.fig(
        "l4_settle_ms",
        1e3 * m.settling_time_s.expect("settles"),
        1.0,
    );
    c.fig("l4_overshoot", m.overshoot_pct.expect("a step"), 1.0);
    c.done();
}

/// Lesson 4, change 1, a known deviation: the thesis's short-memory
/// integral (4.11) with N = 20 leaves a steady error (Fig. 4.3). On the
/// simulated stage it does worse: the loop oscillates (overshoot above
/// 100 %) until the travel guard trips. With a memory as long as the run
/// (N = 1000) it settles, with the steady error of the recursive integral
/// (4.16)–(4.18) within the sensor noise.
#[test]
fn known_deviation_lesson4_short_memory_n20_trips_rather_than_leaving_an_error() {
    let l = lesson(L4);
    let mut c = Checks::new(&l);
    let (_, recursive) = run(&l.toml);
    let short = |n: usize| {
        let t = with_line(
            &l.toml,
            "kind = \"fopid\"",
            &format!("kind = \"fopid\"\nfoi = \"short-memory\"\nmemory = {n}"),
        );
        runner::run(&experiment(&t)).expect("runs")
    };
    let n20 = short(20);
    let (k, _) = n20.trip.as_ref().expect("N = 20 trips");
    c.fig("l4_n20_trip_ms", 1e3 * *k as f64 * TS, 0.0);
    c.fig(
        "l4_n20_overshoot",
        n20.summary.metrics.overshoot_pct.unwrap_or(0.0),
        0.0,
    );
    let n1000 = short(1000);
    c.holds("N = 1000 does not trip", n1000.trip.is_none());
    c.fig(
        "l4_rmste_recursive_nm",
        1e3 * recursive.summary.metrics.rmste_ss_um,
        0.1,
    );
    c.fig(
        "l4_rmste_n1000_nm",
        1e3 * n1000.summary.metrics.rmste_ss_um,
        0.1,
    );
    c.done();
}

/// The lab's tuning of the lesson's experiment (Tune tab defaults:
/// population 5, 15 iterations, ITAE, seed 1), through core's request as
/// the lab builds it.
fn lab_tuning(file: &ExperimentFile) -> tune::Tuned {
    let spec = TuneRequest {
        population: Some(5),
        iterations: Some(15),
        objective: Some(Objective::Itae),
        seed: Some(1),
        ..TuneRequest::default()
    }
    .spec(file)
    .expect("a tunable law");
    tune::tune(file, &spec, &mut |_| ControlFlow::Continue(())).expect("tunes")
}

/// Lesson 4, change 2: PSO with 5 particles and 15 iterations, as the
/// thesis did (Sec. 4.4.3), over the safe zone (4.33)–(4.37): 80 runs, the
/// history never rises, the tuned ITAE is below the defaults'; and the
/// swarm drives K_P, K_D and β to the lower edge of the safe zone: what it
/// finds is a fractional integral law I^α alone.
#[test]
fn lesson4_pso_tunes_to_a_fractional_integral_law() {
    let l = lesson(L4);
    let mut c = Checks::new(&l);
    let (_, default) = run(&l.toml);
    let file = ExperimentFile::from_toml(&l.toml).expect("parses");
    let t = lab_tuning(&file);
    let h = &t.pso.history;
    c.holds(
        "the history never rises",
        h.windows(2).all(|w| w[1] <= w[0]),
    );
    c.fig("l4_pso_runs", t.pso.evaluations as f64, 0.0);
    c.fig("l4_itae_default", default.summary.metrics.itae, 2e-5);
    c.fig("l4_itae_tuned", t.best_cost, 2e-5);
    let p = |n: &str| t.best.get(n).and_then(|v| v.as_f64()).expect(n);
    eprintln!("tuned: {:?}", t.best);
    c.fig("l4_tuned_kp", p("kp"), 0.0);
    c.fig("l4_tuned_kd", p("kd"), 0.0);
    c.fig("l4_tuned_beta", p("beta"), 0.0);
    c.fig("l4_tuned_ki", p("ki"), 0.01);
    c.fig("l4_tuned_alpha", p("alpha"), 0.005);
    let (_, tuned) = run(&t.file.to_toml());
    let m = tuned.summary.metrics;
    c.fig(
        "l4_tuned_settle_ms",
        1e3 * m.settling_time_s.expect("settles"),
        1.0,
    );
    c.fig("l4_tuned_overshoot", m.overshoot_pct.expect("a step"), 0.5);
    c.done();
}

/// Lesson 4, change 3, a known deviation: DFISMC at its defaults on the
/// lesson's step, which starts at 0.01 s. After the wait at 0 µm, where u
/// sits at 0 V (the bottom of the actuator range), every DFISMC setting
/// overshoots by about 10 %, and the fuzzy rules (4.53)–(4.56) make it a
/// little more while they lower the ITAE; with the step at t = 0 (as the
/// thesis and claims_fractional.rs run it) the overshoot is a few sensor
/// quanta with or without the rules. Not diagnosed further.
#[test]
fn known_deviation_lesson4_dfismc_overshoots_after_a_wait_at_0_um() {
    let l = lesson(L4);
    let mut c = Checks::new(&l);
    let with = |toml: &str, fuzzy: bool| {
        run(&with_controller(
            toml,
            &format!("kind = \"dfismc\"\nfuzzy = {fuzzy}"),
        ))
        .1
    };
    let (off, on) = (with(&l.toml, false), with(&l.toml, true));
    let (m_off, m_on) = (off.summary.metrics, on.summary.metrics);
    // The step at 0.01 s is sample 20; the law sees it one sample ahead.
    let before = &off.trace.u[..19];
    c.fig(
        "l4_u_before",
        before.iter().copied().fold(0.0, f64::max),
        0.0,
    );
    c.holds(
        "u clamped at 0 V on many samples before the step",
        before.iter().filter(|&&u| u == 0.0).count() >= 5,
    );
    c.fig(
        "l4_dfismc_off_overshoot",
        m_off.overshoot_pct.expect("step"),
        0.3,
    );
    c.fig(
        "l4_dfismc_on_overshoot",
        m_on.overshoot_pct.expect("step"),
        0.3,
    );
    c.fig("l4_dfismc_off_itae", m_off.itae, 1e-5);
    c.fig("l4_dfismc_on_itae", m_on.itae, 1e-5);
    let ki = signal(&on, "ki_fuzzy");
    c.holds("the fuzzy block moves K_I", ki.iter().any(|&x| x != ki[0]));
    let at0 = with_line(&l.toml, "at_s = 0.01", "at_s = 0.0");
    let (off0, on0) = (with(&at0, false), with(&at0, true));
    let os0 = |o: &RunOutput| o.summary.metrics.overshoot_pct.expect("step");
    c.fig("l4_dfismc_at0_overshoot", os0(&off0).max(os0(&on0)), 0.0);
    c.done();
}

/// Lesson 4, change 3, the thesis's comparison (Fig. 4.24, as in
/// claims_fractional.rs), with the step at t = 0: the fuzzy-tuned DFISMC (`ki = 2000`, `alpha = 1`,
/// `fuzzy = true`) against the fixed ends of the fuzzy block's output
/// ranges, fast (`ki = 2000`, `alpha = 1`) and slow (`ki = 400`,
/// `alpha = 0.8`): it overshoots no more than the fast end and has a lower
/// ITAE than the slow end.
#[test]
fn lesson4_fuzzy_against_the_fixed_fast_and_slow_ends_fig_4_24() {
    let l = lesson(L4);
    let mut c = Checks::new(&l);
    let at0 = with_line(&l.toml, "at_s = 0.01", "at_s = 0.0");
    let m = |ctl: &str| {
        run(&with_controller(&at0, &format!("kind = \"dfismc\"\n{ctl}")))
            .1
            .summary
            .metrics
    };
    let fuzzy = m("ki = 2000.0\nalpha = 1.0\nfuzzy = true");
    let fast = m("ki = 2000.0\nalpha = 1.0\nfuzzy = false");
    let slow = m("ki = 400.0\nalpha = 0.8\nfuzzy = false");
    let os = |m: &piezolab_core::metrics::Metrics| m.overshoot_pct.expect("a step");
    c.fig("l4_f_fuzzy_overshoot", os(&fuzzy), 0.3);
    c.fig("l4_f_fast_overshoot", os(&fast), 0.3);
    c.fig("l4_f_slow_overshoot", os(&slow), 0.3);
    c.fig("l4_f_fuzzy_itae", fuzzy.itae, 1e-5);
    c.fig("l4_f_fast_itae", fast.itae, 1e-5);
    c.fig("l4_f_slow_itae", slow.itae, 1e-5);
    c.holds(
        "fuzzy overshoots no more than fast",
        os(&fuzzy) <= os(&fast),
    );
    c.holds("fuzzy ITAE below slow", fuzzy.itae < slow.itae);
    c.done();
}

// ------------------------------------- lesson 5: identification and analysis

/// The lab's Identify tab at its defaults on the lesson's stage: n = m = 2
/// unless given, excitation 0–5 V for 5 s, the stage's seed.
fn lab_identify(toml: &str, n: usize, m: usize) -> IdentReport {
    let exp = experiment(toml);
    let f = exp.file();
    let exc = Excitation {
        low_v: 0.0,
        high_v: 5.0,
        duration_s: 5.0,
        seed: f.stage.seed,
        ..Excitation::default()
    };
    let (fit, data) =
        ident::identify_sim(&f.stage, &exc, f.run.sample_time_s, n, m).expect("identifies");
    IdentReport::new("sim", &fit, &data)
}

/// Lesson 5, "Identify": the random-step identification of the ps1h80
/// stage gives back (2.2) closely: coefficients, static gain, fit,
/// residual, the poles' modulus; lower and higher orders; the `nominal`
/// stage gives (2.2) exactly.
#[test]
fn lesson5_identification_gives_back_2_2() {
    let l = lesson(L5);
    let mut c = Checks::new(&l);
    let r = lab_identify(&l.toml, 2, 2);
    c.fig("l5_a1", r.model.a[0], 0.0005);
    c.fig("l5_a2", r.model.a[1], 0.0005);
    c.fig("l5_b1", r.model.b[0], 0.0005);
    c.fig("l5_b2", r.model.b[1], 0.0005);
    c.fig("l5_gain", r.static_gain_um_per_v, 0.0005);
    c.fig("l5_fit", r.fit_pct, 0.05);
    c.fig("l5_residual_nm", 1e3 * r.residual_rms_um, 0.5);
    c.fig("l5_pole_abs", r.poles[0].abs, 0.005);
    c.holds(
        "a complex pair (a1² < 4 a2) of modulus √a2",
        r.model.a[0].powi(2) < 4.0 * r.model.a[1]
            && r.poles[0].im != 0.0
            && (r.poles[0].abs - r.model.a[1].sqrt()).abs() < 1e-9,
    );
    c.holds("the identified model is stable", r.stable);
    let thesis = piezolab_core::arx::ArxModel::thesis();
    let worst = r
        .model
        .a
        .iter()
        .chain(&r.model.b)
        .zip(thesis.a.iter().chain(&thesis.b))
        .map(|(g, w)| ((g - w) / w).abs())
        .fold(0.0, f64::max);
    c.holds(
        &format!(
            "every coefficient within a few per cent of (2.2) (worst {:.1} %)",
            100.0 * worst
        ),
        worst < 0.05,
    );
    let gain_2_2 = thesis.b.iter().sum::<f64>() / (1.0 + thesis.a.iter().sum::<f64>());
    c.holds(
        "the static gain within a fraction of a per cent of (2.2)'s",
        ((r.static_gain_um_per_v - gain_2_2) / gain_2_2).abs() < 0.005,
    );
    let r11 = lab_identify(&l.toml, 1, 1);
    let r33 = lab_identify(&l.toml, 3, 3);
    c.fig("l5_fit_11", r11.fit_pct, 0.1);
    c.fig("l5_fit_33", r33.fit_pct, 0.1);
    let nominal = with_line(&l.toml, "preset = \"ps1h80\"", "preset = \"nominal\"");
    let rn = lab_identify(&nominal, 2, 2);
    c.fig("l5_fit_nominal", rn.fit_pct, 0.001);
    c.holds(
        "the nominal stage gives (2.2)'s coefficients",
        rn.model
            .a
            .iter()
            .chain(&rn.model.b)
            .zip(thesis.a.iter().chain(&thesis.b))
            .all(|(g, w)| (g - w).abs() < 1e-6),
    );
    c.done();
}

/// Lesson 5, "Analysis": the lesson's PID on (2.2): a stable closed loop,
/// its spectral radius and tracking bandwidth (W_c (2.49)); the pseudo
/// MPC's closed-loop poles are the poles it places (2.62)–(2.66).
#[test]
fn lesson5_analysis_poles_and_bandwidth() {
    let l = lesson(L5);
    let mut c = Checks::new(&l);
    let o = analysis::Options::default();
    let a = analysis::analyze(&experiment(&l.toml), &o).expect("analyses");
    let cl = a.closed_loop.expect("a linear closed loop");
    c.holds("the PID loop is stable", cl.stable);
    c.fig("l5_pid_radius", cl.spectral_radius, 0.005);
    c.fig(
        "l5_pid_bandwidth_hz",
        cl.bandwidth_hz.expect("a bandwidth"),
        0.5,
    );
    let pm = with_controller(
        &l.toml,
        "kind = \"pseudo-mpc\"\npoles = [0.6, 0.6, 0.5, 0.5]",
    );
    let a = analysis::analyze(&experiment(&pm), &o).expect("analyses");
    let cl = a.closed_loop.expect("a linear closed loop");
    eprintln!("pseudo MPC poles {:?}", cl.poles);
    c.fig("l5_pmpc_radius", cl.spectral_radius, 0.001);
    c.fig(
        "l5_pmpc_bandwidth_hz",
        cl.bandwidth_hz.expect("a bandwidth"),
        0.5,
    );
    c.done();
}

// -------------------------------------------- lesson 6: every law, Fig. 5.1

/// Every law of the registry at its defaults on the lesson's experiment, as
/// the Compare tab's "Run every law" button runs them: (kind, RMSTE_ss).
fn every_law(toml: &str) -> Vec<(&'static str, f64)> {
    LAWS.iter()
        .map(|law| {
            let (_, o) = run(&with_controller(toml, &format!("kind = \"{}\"", law.kind)));
            (law.kind, o.summary.metrics.rmste_ss_um)
        })
        .collect()
}

/// Lesson 6 (Fig. 5.1): every law at its defaults on the Fig. 3.29
/// multisine: each one's steady RMSTE, and the thesis's claim that the
/// pseudo MPC, PPF-DSMC and DFISMC track better than the PID and the
/// fractional PID.
#[test]
fn lesson6_every_law_on_the_multisine_fig_5_1() {
    let l = lesson(L6);
    let mut c = Checks::new(&l);
    let all = every_law(&l.toml);
    eprintln!("{all:?}");
    let get = |k: &str| all.iter().find(|(kind, _)| *kind == k).expect(k).1;
    for (kind, r) in &all {
        c.fig(
            &format!("l6_{}", kind.replace('-', "_")),
            *r,
            0.1 * r.max(0.01),
        );
    }
    let worst_advanced = ["pseudo-mpc", "ppf-dsmc", "dfismc"]
        .map(get)
        .into_iter()
        .fold(0.0, f64::max);
    let best_conventional = get("pid").min(get("fopid"));
    c.holds(
        "pseudo MPC, PPF-DSMC and DFISMC each below PID and fractional PID",
        worst_advanced < best_conventional,
    );
    c.holds(
        "the integral laws DISMC and DFISMC below DSMC and PPF-DSMC",
        get("dismc").max(get("dfismc")) < get("dsmc").min(get("ppf-dsmc")),
    );
    let ratio = get("ppf-dsmc") / get("pseudo-mpc");
    c.holds(
        &format!("PPF-DSMC about three times the pseudo MPC ({ratio:.2})"),
        (2.5..3.5).contains(&ratio),
    );
    c.done();
}

// ---------------------------------------------- lesson 7: the real stage

/// Lesson 7: the same experiment gives the same run, bit for bit (its
/// digest), wherever core runs it (that a session run of `hw-bridge serve`
/// has the CLI's digest is hw-bridge/tests/session.rs's); an e-stop at t = 1 s trips the loop at
/// its next sample and ramps u to the safe output (0 V) at the stage's slew
/// limit, then parks.
#[test]
fn lesson7_same_digest_and_the_e_stop_ramp() {
    let l = lesson(L7);
    let mut c = Checks::new(&l);
    let exp = experiment(&l.toml);
    let (a, b) = (
        runner::run(&exp).expect("runs"),
        runner::run(&exp).expect("runs"),
    );
    c.holds("two runs, one digest", a.summary.digest == b.summary.digest);
    let mut cl = ClosedLoop::new_sim(&exp).expect("builds");
    let trip_k = 2000;
    let mut u_trip = 0.0;
    let mut ramp = Vec::new();
    while let Some(r) = cl.step() {
        if r.phase == Phase::Ramp {
            ramp.push(r.u);
        } else if r.k + 1 == trip_k {
            u_trip = r.u;
        }
        if r.k + 1 == trip_k && r.phase == Phase::Run {
            cl.trip(TripReason::EStop);
        }
    }
    let info = *cl.stage_info();
    c.holds(
        "tripped at the next sample",
        cl.trip_info().map(|(k, r)| (k, r.code())) == Some((trip_k, TripReason::ESTOP)),
    );
    c.fig("l7_u_at_estop", u_trip, 0.5);
    c.fig("l7_slew_v_per_ms", info.limits.slew_v_per_s / 1e3, 0.0);
    c.fig("l7_ramp_ms", 1e3 * ramp.len() as f64 * TS, 0.5);
    c.fig("l7_u_safe", *ramp.last().expect("a ramp"), 0.0);
    c.done();
}

// ------------------------------------------------------------------ lints

/// Every lesson listed in www/lessons/index.json is one of [`LESSONS`],
/// in that order, and parses and validates.
#[test]
fn every_lesson_listed_and_valid() {
    let index = read("index.json");
    let listed: Vec<&str> = index
        .split("\"file\": \"")
        .skip(1)
        .map(|s| s.split('"').next().expect("a name"))
        .collect();
    assert_eq!(listed, LESSONS, "index.json");
    for f in LESSONS {
        let l = lesson(f);
        experiment(&l.toml);
        assert!(!l.figures().is_empty() || f == L7, "{f}: no marked figure");
    }
}

/// Every marked figure of every lesson is checked by a test of this file
/// (its id appears as a string in a `fig` call), and no id is marked twice
/// with different values.
#[test]
fn every_marked_figure_has_a_check() {
    let src = include_str!("lessons.rs");
    let checked: BTreeSet<&str> = src
        .split("c.fig(")
        .skip(1)
        .filter_map(|s| s.trim_start().strip_prefix('"')?.split('"').next())
        .collect();
    let mut missing = Vec::new();
    for f in LESSONS {
        let l = lesson(f);
        let figs = l.figures();
        for fig in &figs {
            // Lesson 6's ids are built from the law names.
            let built = fig.id.starts_with("l6_")
                && LAWS
                    .iter()
                    .any(|law| fig.id == format!("l6_{}", law.kind.replace('-', "_")));
            if !checked.contains(fig.id.as_str()) && !built {
                missing.push(format!("{f}: {}", fig.id));
            }
            for other in &figs {
                assert!(
                    other.id != fig.id || other.claim == fig.claim,
                    "{f}: {} marked with two values",
                    fig.id
                );
            }
        }
    }
    assert!(missing.is_empty(), "figures no test checks: {missing:?}");
}

/// Units after which a number states a measurement.
const UNITS: [&str; 14] = [
    "µm", "nm", "mm", "ms", "µs", "ns", "s", "%", "V", "mV", "Hz", "kHz", "samples", "sample",
];

/// The numbers written in `text` (ASCII digits, a decimal point, an
/// exponent), with the byte offset after each.
fn numbers(text: &str) -> Vec<(f64, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit()
            && (i == 0
                || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_' || b[i - 1] == b'.'));
        if !starts {
            i += 1;
            continue;
        }
        let s = i;
        while i < b.len()
            && (b[i].is_ascii_digit()
                || (b[i] == b'.' && i + 1 < b.len() && b[i + 1].is_ascii_digit()))
        {
            i += 1;
        }
        if i + 1 < b.len()
            && (b[i] == b'e' || b[i] == b'E')
            && (b[i + 1].is_ascii_digit() || b[i + 1] == b'-')
        {
            i += 2;
            while i < b.len() && b[i].is_ascii_digit() {
                i += 1;
            }
        }
        if let Ok(x) = text[s..i].parse::<f64>() {
            out.push((x, i));
        }
    }
    out
}

/// A lesson's text with its marks and code spans blanked out, and the
/// numbers of its settings: the front matter's and the code spans'.
fn prose_and_settings(l: &Lesson) -> (String, Vec<f64>) {
    let mut settings: Vec<f64> = numbers(&l.toml).into_iter().map(|n| n.0).collect();
    let mut prose = l.body.clone();
    for (_, r) in marks(&l.body).into_iter().rev() {
        prose.replace_range(r, " ");
    }
    let mut out = String::new();
    for (i, part) in prose.split('`').enumerate() {
        if i % 2 == 1 {
            settings.extend(numbers(part).into_iter().map(|n| n.0));
            out.push(' ');
        } else {
            out.push_str(part);
        }
    }
    (out, settings)
}

/// No lesson states an unchecked measurement: after its marked figures and
/// code spans, a number followed by a unit is one of the experiment's
/// settings (a value of its front matter or of a code span).
#[test]
fn no_unmarked_figure_in_a_lesson() {
    let mut bad = Vec::new();
    for f in LESSONS {
        let l = lesson(f);
        let (prose, settings) = prose_and_settings(&l);
        for (x, end) in numbers(&prose) {
            let rest = prose[end..].trim_start_matches([' ', '\u{a0}']);
            let unit: String = rest
                .chars()
                .take_while(|c| c.is_alphabetic() || *c == '%' || *c == 'µ')
                .collect();
            if UNITS.contains(&unit.as_str()) && !settings.iter().any(|s| (s - x).abs() < 1e-12) {
                let ctx: String = prose[..end]
                    .chars()
                    .rev()
                    .take(30)
                    .collect::<Vec<_>>()
                    .into_iter()
                    .rev()
                    .chain(prose[end..].chars().take(12))
                    .collect::<String>()
                    .replace('\n', " ");
                bad.push(format!("{f}: {x} {unit} in \"…{ctx}…\""));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "numbers with a unit that are neither a marked figure nor a setting:\n  {}",
        bad.join("\n  ")
    );
}

/// The lints catch what they are for: an unmarked measurement and a
/// figure no test checks are found in a planted text.
#[test]
fn the_lints_catch_a_planted_figure() {
    let l = Lesson {
        file: "planted.md",
        toml: "[run]\nduration_s = 2.0\n".into(),
        body:
            "It settles in 12 ms over `2` s, {{l1_loop_pi: 0.81}} µm, {{thesis: 8}} samples, 2 s."
                .into(),
    };
    let (prose, settings) = prose_and_settings(&l);
    let flagged: Vec<f64> = numbers(&prose)
        .into_iter()
        .filter(|(x, _)| !settings.contains(x))
        .map(|n| n.0)
        .collect();
    assert_eq!(flagged, [12.0]);
    let figs = l.figures();
    assert_eq!(figs.len(), 1);
    assert_eq!(figs[0].claim, Claim::About(0.81));
    assert_eq!(claim_of("<0.02"), Claim::Below(0.02));
    assert_eq!(claim_of(">100"), Claim::Above(100.0));
}
