//! PSO tuning on the simulated stage: the claims of Sec. 4.4.4.
//!
//! Every run here is the thesis's step of Fig. 4.8
//! (`shared/spec/examples/step-fopid.toml`, 0 → 5 µm at t = 0, default
//! `ps1h80` stage) shortened from 3 s to 0.5 s so that a swarm of 5 particles
//! stays within the test budget in debug builds; the transient that PSO
//! shapes is over long before 0.5 s.

use piezolab_core::params::{Bound, Value};
use piezolab_core::tune::{
    self, EvalError, Evaluator, Flow, Objective, ParamRange, PsoConfig, SimEvaluator, TuneSpec,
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
/// ITAE by less than 1 % below its value at iteration 15. Every tried
/// position stays in the safe zone.
#[test]
fn pso_safe_zone_converges_within_15_iterations() {
    let f = step_file("fopid");
    for seed in [1, 2] {
        let t = tune::tune(&f, &spec(&f, 30, seed), &mut |_| Flow::Continue).unwrap();
        let h = &t.pso.history;
        assert_eq!(h.len(), 31);
        assert!(h.windows(2).all(|w| w[1] <= w[0]), "seed {seed}: {h:?}");
        assert!(
            h[15] <= 1.01 * h[30],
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
/// KNOWN DEVIATION: on the simulated stage it is the other way round, by
/// far. With (4.21)–(4.23) the fractional integral adds
/// K_I Ω_j ≈ K_I Ts^α/Γ(α + 1) ≈ 5·10⁻⁴ K_I per sample, while the PID (3.109)
/// adds K_I e_{k−1}: under the same bound K_I ≤ 1 (4.34) the fractional
/// integral is about 2000 times weaker, the step barely moves in 0.5 s, and
/// the swarm ends on the zone's corner (K_P = 0.5, K_I = 1, K_D = 1, α = 0.9).
/// The thesis's experiments must have scaled the fractional integral
/// differently (the text does not say how); we keep (4.21)–(4.23) as printed
/// and report the deviation. With the bound scaled by 1/Ts the two laws tie
/// (`fopid_with_scaled_integral_matches_pid`).
#[test]
fn known_deviation_fopid_not_better_than_pso_pid_fig_4_11() {
    let fo = step_file("fopid");
    let pid = step_file("pid");
    let t_fo = tune::tune(&fo, &spec(&fo, 15, 1), &mut |_| Flow::Continue).unwrap();
    let t_pid = tune::tune(&pid, &spec(&pid, 15, 1), &mut |_| Flow::Continue).unwrap();
    assert!(
        t_fo.best_cost > 10.0 * t_pid.best_cost,
        "fopid {} vs pid {}",
        t_fo.best_cost,
        t_pid.best_cost
    );
    // The fractional integral is what is missing: the swarm pushes K_I to the bound.
    assert!(t_fo.best["ki"].as_f64().unwrap() > 0.99);
}

/// With the integral bound scaled to make the two integrals comparable
/// (K_I ≤ 2000 = 1/Ts, so that K_I Ts^α ≈ 1 like the PID's K_I ≤ 1), the
/// fractional PI^αD^β and the PID tuned by the same swarm reach ITAEs within
/// 10 % of each other: the two extra orders buy nothing measurable on this
/// step (the ITAE of the sensor noise alone is a large part of the total).
#[test]
fn fopid_with_scaled_integral_matches_pid() {
    let fo = step_file("fopid");
    let pid = step_file("pid");
    let info = control::law("fopid").unwrap();
    let mut s = spec(&fo, 15, 1);
    s.ranges = [
        ("kp", 0.0, 0.5),
        ("ki", 0.0, 2000.0),
        ("kd", 0.0, 1.0),
        ("alpha", 0.9, 1.0),
        ("beta", 0.0, 1.0),
    ]
    .iter()
    .map(|(n, lo, hi)| {
        let spec = info.params.iter().find(|p| p.name == *n).unwrap();
        tune::range_for(spec, *lo, *hi).unwrap()
    })
    .collect();
    let t_fo = tune::tune(&fo, &s, &mut |_| Flow::Continue).unwrap();
    let t_pid = tune::tune(&pid, &spec(&pid, 15, 1), &mut |_| Flow::Continue).unwrap();
    let ratio = t_fo.best_cost / t_pid.best_cost;
    assert!((0.9..1.1).contains(&ratio), "fopid/pid ITAE = {ratio}");
}

/// The tuned experiment file is ready to run: running it gives exactly the
/// best cost the swarm reported, and it carries the tuned values.
#[test]
fn tuned_file_reproduces_best_cost() {
    let f = step_file("pid");
    let t = tune::tune(&f, &spec(&f, 3, 7), &mut |_| Flow::Continue).unwrap();
    let text = t.file.to_toml();
    let again = Experiment::new(ExperimentFile::parse(&text).unwrap()).unwrap();
    let m = piezolab_core::runner::run(&again).unwrap().summary.metrics;
    assert_eq!(m.itae, t.best_cost);
    for name in ["kp", "ki", "kd"] {
        assert_eq!(again.file.controller.get(name), t.best.get(name));
    }
}

/// The objective is selectable: tuning for RMSTE gives a steady-state RMSTE
/// no worse than tuning for ITAE does, on the same swarm.
#[test]
fn objective_rmste_selectable() {
    let f = step_file("pid");
    let mut s = spec(&f, 5, 3);
    let by_itae = tune::tune(&f, &s, &mut |_| Flow::Continue).unwrap();
    s.objective = Objective::Rmste;
    let by_rmste = tune::tune(&f, &s, &mut |_| Flow::Continue).unwrap();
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
    let t = tune::tune_with(&f, &s, &mut remote, &mut |_| Flow::Continue).unwrap();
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
            Flow::Stop
        } else {
            Flow::Continue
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
