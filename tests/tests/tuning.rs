//! PSO tuning on the simulated stage: the claims of Sec. 4.4.4.
//!
//! Every run here is the thesis's step of Fig. 4.8
//! (`examples/step-fopid.toml`, 0 → 5 µm at t = 0, default
//! `ps1h80` stage, the fractional law's default `time_base = "samples"`)
//! shortened from 3 s to 0.5 s so that a swarm of 5 particles stays within
//! the test budget in debug builds; the transient that PSO shapes is over
//! long before 0.5 s.

use core::ops::ControlFlow;
use piezolab_core::params::{Bound, Value};
use piezolab_core::tune::{
    self, EvalError, Evaluator, Objective, ParamRange, PsoConfig, SimEvaluator, TuneSpec,
};
use piezolab_core::{Experiment, ExperimentFile, control};
use piezolab_tests::spec_examples;

fn step_file(kind: &str) -> ExperimentFile {
    let text = std::fs::read_to_string(spec_examples().join("step-fopid.toml")).unwrap();
    let mut f = ExperimentFile::parse(&text).unwrap();
    f.run.duration_s = 0.5;
    f.run.steady_state_from_s = 0.25;
    if kind == "pid" {
        f.controller
            .retain(|k, _| matches!(k.as_str(), "kind" | "kp" | "ki" | "kd"));
        f.controller.insert("kind".into(), Value::Str("pid".into()));
    }
    f
}

fn spec(file: &ExperimentFile, iterations: usize, seed: u64) -> TuneSpec {
    TuneSpec {
        pso: PsoConfig {
            population: 5,
            iterations,
            seed,
            ..PsoConfig::default()
        },
        ..TuneSpec::defaults(file).unwrap()
    }
}

/// Sec. 4.4.4, Fig. 4.7: with the safe zone (4.33)–(4.37), 5 particles
/// converge within 15 iterations. "Converge" is taken as: the cost history is
/// non-increasing, and running twice as long (30 iterations) lowers the best
/// ITAE by less than 3 % below its value at iteration 15 (seeds 1–8 give
/// 0–2.0 %; seed 2 is the slowest). Every tried position stays in the safe
/// zone.
///
/// Partly a deviation: Fig. 4.7 shows the ITAE at its minimum after ONE
/// iteration; here the first iteration leaves it 6–43 % above the 30-iteration
/// value (seeds 1–8), and it takes about 5 to 15 iterations. The inertia
/// J = 0.5 + rand (4.32) has mean 1, so the swarm keeps exploring.
#[test]
fn pso_safe_zone_converges_within_15_iterations() {
    let f = step_file("fopid");
    for seed in [1, 2] {
        let t = tune::tune(&f, &spec(&f, 30, seed), &mut |_| ControlFlow::Continue(())).unwrap();
        let h = &t.pso.history;
        assert_eq!(h.len(), 31);
        assert!(h.windows(2).all(|w| w[1] <= w[0]), "seed {seed}: {h:?}");
        assert!(
            h[15] <= 1.03 * h[30],
            "seed {seed}: {} at 15 vs {} at 30",
            h[15],
            h[30]
        );
        for (r, (name, lo, hi)) in t.ranges.iter().zip(tune::FOPID_SAFE_ZONE) {
            let x = t.best[name].as_f64().unwrap();
            assert_eq!(r.name, name);
            assert!(x > lo && x <= hi, "{name} = {x} outside ({lo}, {hi}]");
        }
    }
}

/// Fig. 4.11 claims that the PSO-tuned PI^αD^β reaches a lower ITAE than a
/// PSO-tuned integer PID within the same restrictions (4.33)–(4.35).
///
/// KNOWN DEVIATION: on the simulated stage the two end level: fopid/PID
/// ITAE = 0.985–1.048 over seeds 1–8 (5 particles, 15 iterations each;
/// seed 1: 0.987; six of the eight seeds above 1). Before the ziggurat
/// noise draws (issue 11) it was 1.01–1.10: which law a seed favours is
/// within the noise, never the clear win of Fig. 4.11. The swarm drives K_P and
/// K_D to the zone's lower end and leaves an integral controller with
/// α ≈ 1 — the PID's own corner of the space (α = β = 1 is the PID up to
/// the integral's one-sample timing) — while 5 particles search 5 dimensions
/// instead of 3. The two extra orders buy nothing on this step.
#[test]
fn known_deviation_fopid_not_better_than_pso_pid_fig_4_11() {
    let fo = step_file("fopid");
    let pid = step_file("pid");
    let t_fo = tune::tune(&fo, &spec(&fo, 15, 1), &mut |_| ControlFlow::Continue(())).unwrap();
    let t_pid = tune::tune(&pid, &spec(&pid, 15, 1), &mut |_| ControlFlow::Continue(())).unwrap();
    let ratio = t_fo.best_cost / t_pid.best_cost;
    assert!((0.95..1.2).contains(&ratio), "fopid/pid ITAE = {ratio}");
    // The swarm's fractional law is nearly integer: α near 1.
    assert!(t_fo.best["alpha"].as_f64().unwrap() > 0.98);
}

/// The tuned experiment file is ready to run: running it gives exactly the
/// best cost the swarm reported, and it carries the tuned values.
#[test]
fn tuned_file_reproduces_best_cost() {
    let f = step_file("pid");
    let t = tune::tune(&f, &spec(&f, 3, 7), &mut |_| ControlFlow::Continue(())).unwrap();
    let text = t.file.to_toml();
    let again = Experiment::new(ExperimentFile::parse(&text).unwrap()).unwrap();
    let m = piezolab_core::runner::run(&again).unwrap().summary.metrics;
    assert_eq!(m.itae, t.best_cost);
    for name in ["kp", "ki", "kd"] {
        assert_eq!(again.file().controller.get(name), t.best.get(name));
    }
}

/// The objective is selectable: tuning for RMSTE gives a steady-state RMSTE
/// no worse than tuning for ITAE does, on the same swarm.
#[test]
fn objective_rmste_selectable() {
    let f = step_file("pid");
    let mut s = spec(&f, 5, 3);
    let by_itae = tune::tune(&f, &s, &mut |_| ControlFlow::Continue(())).unwrap();
    s.objective = Objective::Rmste;
    let by_rmste = tune::tune(&f, &s, &mut |_| ControlFlow::Continue(())).unwrap();
    let run = |file: &ExperimentFile| {
        piezolab_core::runner::run(&Experiment::new(file.clone()).unwrap())
            .unwrap()
            .summary
            .metrics
    };
    assert_eq!(by_rmste.best_cost, run(&by_rmste.file).rmste_ss_um);
    assert!(by_rmste.best_cost <= run(&by_itae.file).rmste_ss_um * 1.0001);
}

/// Nothing in the swarm assumes a simulated stage: any evaluator works, for
/// instance one that wraps the simulated one as a remote stage would (and
/// counts its runs), and a refused particle costs FAIL_COST, never NaN.
#[test]
fn any_evaluator_works() {
    struct Remote {
        inner: SimEvaluator,
        runs: usize,
    }
    impl Evaluator for Remote {
        fn evaluate(&mut self, p: &[f64]) -> Result<f64, EvalError> {
            self.runs += 1;
            if p[0] > 0.45 {
                return Err(EvalError::Refused(
                    "outside what the operator allows".into(),
                ));
            }
            self.inner.evaluate(p)
        }
    }
    let f = step_file("pid");
    let s = spec(&f, 4, 5);
    let inner = SimEvaluator::new(
        Experiment::new(f.clone()).unwrap(),
        &s.ranges,
        Objective::Itae,
    )
    .unwrap();
    let mut remote = Remote { inner, runs: 0 };
    let t = tune::tune_with(&f, &s, &mut remote, &mut |_| ControlFlow::Continue(())).unwrap();
    assert_eq!(remote.runs, 5 * 5);
    assert!(t.best["kp"].as_f64().unwrap() <= 0.45);
    assert!(t.pso.history.iter().all(|c| c.is_finite()));
}

/// A swarm can be cancelled from the progress callback (the lab's Stop button).
#[test]
fn cancellable() {
    let f = step_file("pid");
    let mut seen = 0;
    let t = tune::tune(&f, &spec(&f, 15, 1), &mut |p| {
        seen += 1;
        if p.iteration == 2 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .unwrap();
    assert_eq!(seen, 3);
    assert!(t.pso.stopped);
    assert_eq!(t.pso.evaluations, 15);
}

/// A range the law refuses is refused before any run, naming the range and the equation.
#[test]
fn range_outside_law_refused() {
    let info = control::law("fopid").unwrap();
    let beta = info.params.iter().find(|p| p.name == "beta").unwrap();
    let e = tune::range_for(beta, 0.0, 1.5).unwrap_err();
    assert_eq!(e.path(), "tune.beta");
    let r = ParamRange::new("kp", Bound::Open(0.0), Bound::Closed(0.5), "kp").unwrap();
    assert_eq!(r.display(), "(0, 0.5]");
}
