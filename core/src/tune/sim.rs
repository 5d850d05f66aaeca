//! The provided evaluator: one run of the experiment on its simulated stage
//! per particle.

use alloc::format;
use alloc::string::ToString;
use alloc::vec::Vec;

use crate::control::LawInfo;
use crate::error::ConfigError;
use crate::experiment::Experiment;
use crate::metrics::Metrics;
use crate::reference::ReferenceConfig;
use crate::runner::{ClosedLoop, Phase, Row, Sink, StreamMetrics};
use crate::safety::TripReason;
use crate::stage::StageError;

use super::apply::write_values;
use super::memo::CostMemo;
use super::{EvalError, Evaluator, Objective, ParamRange, check_ranges, law_of};

/// The provided [`Evaluator`]: writes a particle's values into the
/// experiment's controller table and runs the experiment on its simulated
/// stage; the cost is the chosen [`Objective`] of the run. A refused particle
/// (a value the law refuses, such as μ∞ ≥ μ0) is [`EvalError::Refused`]; a run
/// that diverges still has a finite trace (the runner clamps u to the
/// actuator range), so it simply costs much.
///
/// Through [`Evaluator::evaluate_below`] a run stops early once its cost is
/// sure to reach the bound: ITAE and the steady-state maximum only grow as
/// samples come, and the steady-state RMSTE is at least
/// √(Σe² so far / steady-state samples of the whole run). Every sum is
/// taken in the same order as the run's metrics, so the bound is never
/// above the cost the whole run would give (a sum of non-negative terms, a
/// maximum, a division and a square root are monotone in IEEE arithmetic).
///
/// A run is a function of the particle's bits alone (the stage starts from
/// the same copy, its noise from the same seed), so a position evaluated
/// before is answered from a [`CostMemo`] instead of run again: the exact
/// cost and metrics of a whole run, the value a stopped run reached (when
/// it is at or above the new bound), the refusal.
#[derive(Clone, Debug)]
pub struct SimEvaluator {
    /// The experiment, its reference replaced by shared samples once
    /// [`SimEvaluator::share_reference`] made them.
    exp: Experiment,
    /// The experiment's own reference.
    reference: ReferenceConfig,
    /// The number of shared reference samples, when in use.
    table: Option<usize>,
    info: &'static LawInfo,
    ranges: Vec<ParamRange>,
    objective: Objective,
    /// The metrics of the last run (None before the first, after a refusal,
    /// or after a run stopped early by [`Evaluator::evaluate_below`]).
    pub last: Option<Metrics>,
    memo: CostMemo<Metrics>,
}

/// Samples between two checks of a run's cost against its bound.
const BOUND_CHECK_EVERY: usize = 64;

/// The longest run whose reference the evaluator samples once for every
/// particle (8 MB of samples); longer runs compute it as they go.
const SHARED_REFERENCE_MAX: usize = 1 << 20;

impl SimEvaluator {
    /// An evaluator of the validated experiment `exp` over `ranges` (which
    /// must name numeric parameters of its controller).
    pub fn new(
        exp: Experiment,
        ranges: &[ParamRange],
        objective: Objective,
    ) -> Result<Self, ConfigError> {
        let info = law_of(exp.file())?;
        check_ranges(info, ranges)?;
        Ok(Self {
            reference: exp.file().reference.clone(),
            table: None,
            exp,
            info,
            ranges: ranges.to_vec(),
            objective,
            last: None,
            memo: CostMemo::new(),
        })
    }

    /// Gives every particle's run the reference as samples computed once:
    /// `len` values of `reference.value(k, ts)`, k = 0..len, the very calls
    /// a run's preview makes, so each run sees the same bits without
    /// computing it again. Only where that pays (not for a step or a list of
    /// samples, nor for one sine, whose sampler's recurrence costs fewer
    /// instructions a sample than the table's lookup and its copy into each
    /// run: callgrind, PSO bench, 2.8 % fewer on `ps1h80`, 7.3 % on
    /// `nominal`) and for runs of at most [`SHARED_REFERENCE_MAX`]
    /// samples; `len` ≥ samples + preview + 1 covers every value a run asks
    /// for (past the list's end a samples reference holds its last value,
    /// which only the ramp after a trip would read, and a trip costs
    /// [`FAIL_COST`](super::FAIL_COST) whatever the ramp does).
    fn share_reference(&mut self, len: usize) {
        let worth = !matches!(
            self.reference,
            ReferenceConfig::Step { .. }
                | ReferenceConfig::Samples { .. }
                | ReferenceConfig::Sine { .. }
        );
        if !worth || len > SHARED_REFERENCE_MAX {
            return;
        }
        self.exp.tabulate_reference(len);
        self.table = Some(len);
    }

    /// Answers given from the memo so far (runs not made).
    pub fn memo_hits(&self) -> usize {
        self.memo.hits()
    }

    /// The cost of `params`, or a value ≥ `bound` as soon as the cost is
    /// sure to reach it (`bound` = +∞: the whole run, the exact cost): from
    /// the memo when known, else from a run, which the memo then keeps.
    fn run(&mut self, params: &[f64], bound: f64) -> Result<f64, EvalError> {
        if let Some((answer, metrics)) = self.memo.lookup(params, bound) {
            self.last = metrics;
            return answer;
        }
        let answer = self.simulate(params, bound);
        match (&answer, self.last) {
            (Ok(c), Some(m)) => self.memo.exact(params, *c, m),
            (Ok(c), None) => self.memo.at_least(params, *c),
            (Err(EvalError::Refused(m)), _) => self.memo.refused(params, m),
            (Err(EvalError::Fatal(_)), _) => {}
        }
        answer
    }

    /// One run of `params` (see [`SimEvaluator::run`]).
    fn simulate(&mut self, params: &[f64], bound: f64) -> Result<f64, EvalError> {
        self.last = None;
        let mut table = self.exp.file().controller.clone();
        write_values(&mut table, self.info, &self.ranges, params, self.exp.ts())
            .map_err(|e| EvalError::Refused(e.to_string()))?;
        // The one validation of the new values: the law is built here, for
        // the simulated stage's range; the loop starts from copies of it and
        // of the stage built when the experiment was validated.
        self.exp
            .set_controller(table)
            .map_err(|e| EvalError::Refused(e.to_string()))?;
        // The cost needs the metrics only: no trace, no digest.
        let mut cl =
            ClosedLoop::new_sim(&self.exp).map_err(|e| EvalError::Refused(e.to_string()))?;
        let need = self.exp.samples() + cl.preview() + 1;
        if self.table.is_none_or(|len| len < need) {
            let had = self.table;
            self.share_reference(need.max(self.exp.samples() + 64));
            if self.table != had {
                cl = ClosedLoop::new_sim(&self.exp)
                    .map_err(|e| EvalError::Refused(e.to_string()))?;
            }
        }
        let exp = &self.exp;
        // The metrics see the experiment's own reference (a step's figures).
        let mut m = StreamMetrics::new(exp.ts(), exp.k_ss(), self.reference.as_step());
        let check = bound < f64::INFINITY;
        let sum_e2 = check && self.objective == Objective::Rmste;
        // Σe² over the steady-state samples so far, as `m` sums it, and how
        // many steady-state samples the whole run has (RMSTE's bound).
        let mut sum_e2_ss = 0.0;
        let n_ss = exp.samples().saturating_sub(exp.k_ss());
        let mut sink = CostSink {
            m: &mut m,
            sum_e2_ss: &mut sum_e2_ss,
            k_ss: if sum_e2 { exp.k_ss() } else { usize::MAX },
        };
        loop {
            // The plain running samples up to the next bound check in one
            // go, the stage called by its type ([`ClosedLoop::run_running`]);
            // anything else (a trip's ramp, the end) one `step` at a time.
            let k0 = cl.k();
            let until = if check {
                (k0 / BOUND_CHECK_EVERY + 1) * BOUND_CHECK_EVERY
            } else {
                usize::MAX
            };
            cl.run_running_until(until, &mut sink);
            if cl.k() == k0
                && let Some(row) = cl.step()
            {
                sink.push(&row);
            }
            if cl.finished() {
                break;
            }
            if check && cl.k() % BOUND_CHECK_EVERY == 0 && cl.trip_info().is_none() {
                let so_far = sink.m.metrics();
                let reached = match self.objective {
                    Objective::Itae => so_far.itae,
                    Objective::Maxte => so_far.maxte_ss_um,
                    Objective::Rmste if n_ss > 0 => libm::sqrt(*sink.sum_e2_ss / n_ss as f64),
                    Objective::Rmste => 0.0,
                };
                if reached >= bound {
                    return Ok(reached);
                }
            }
        }
        match cl.trip_info() {
            None => {}
            // A link that failed ends the tuning; any other trip (out of
            // travel, a non-finite output) ends this particle only, with
            // the failure cost.
            Some((_, TripReason::Stage(e))) if *e != StageError::NotFinite => {
                return Err(EvalError::Fatal(e.to_string()));
            }
            Some((k, r)) => {
                return Err(EvalError::Refused(format!(
                    "the run tripped at sample {k}: {r}"
                )));
            }
        }
        let metrics = m.metrics();
        self.last = Some(metrics);
        Ok(self.objective.cost(&metrics))
    }
}

/// Where a particle's rows go: the metrics, and Σe² over the steady
/// state's run rows for RMSTE's bound (from `k_ss`; `usize::MAX`: not summed).
struct CostSink<'a> {
    m: &'a mut StreamMetrics,
    sum_e2_ss: &'a mut f64,
    k_ss: usize,
}

impl Sink for CostSink<'_> {
    #[inline(always)]
    fn push(&mut self, row: &Row<'_>) {
        if row.k >= self.k_ss && row.phase == Phase::Run {
            *self.sum_e2_ss += row.e * row.e;
        }
        self.m.push(row);
    }
}

impl Evaluator for SimEvaluator {
    fn evaluate(&mut self, params: &[f64]) -> Result<f64, EvalError> {
        self.run(params, f64::INFINITY)
    }

    /// Stops the run once its cost is sure to reach `bound` (see
    /// [`SimEvaluator`]); the simulated stage never loses its link, so a
    /// run stopped early could not have ended the tuning either.
    fn evaluate_below(&mut self, params: &[f64], bound: f64) -> Result<f64, EvalError> {
        self.run(params, bound)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::control;
    use crate::params::Value;
    use crate::tune::tests::pid_file;
    use crate::tune::{PsoConfig, TuneSpec, apply, default_ranges, tune_with};
    use core::ops::ControlFlow;

    /// Stopping runs early at the particle's best changes nothing: the swarm
    /// through `evaluate_below` gives the result, bit for bit, of the same
    /// swarm whose every run goes to the end, for each objective.
    #[test]
    fn early_stop_changes_no_result() {
        struct Whole(SimEvaluator);
        impl Evaluator for Whole {
            fn evaluate(&mut self, p: &[f64]) -> Result<f64, EvalError> {
                self.0.evaluate(p)
            }
        }
        let f = pid_file();
        for objective in [Objective::Itae, Objective::Rmste, Objective::Maxte] {
            let spec = TuneSpec {
                pso: PsoConfig {
                    population: 6,
                    iterations: 6,
                    ..PsoConfig::default()
                },
                objective,
                ..TuneSpec::defaults(&f).unwrap()
            };
            let eval = || {
                SimEvaluator::new(Experiment::new(f.clone()).unwrap(), &spec.ranges, objective)
                    .unwrap()
            };
            let fast =
                tune_with(&f, &spec, &mut eval(), &mut |_| ControlFlow::Continue(())).unwrap();
            let whole = tune_with(&f, &spec, &mut Whole(eval()), &mut |_| {
                ControlFlow::Continue(())
            })
            .unwrap();
            assert_eq!(fast.pso, whole.pso, "{objective:?}");
            assert_eq!(fast.best_cost.to_bits(), whole.best_cost.to_bits());
            for (a, b) in fast.pso.history.iter().zip(&whole.pso.history) {
                assert_eq!(a.to_bits(), b.to_bits());
            }
        }
    }

    /// A position visited again is answered from the memo with the bits a
    /// new run gives: the swarm's result equals that of an evaluator that
    /// runs every particle afresh, and the memo did answer some.
    #[test]
    fn memo_changes_no_result() {
        struct Fresh(SimEvaluator);
        impl Evaluator for Fresh {
            fn evaluate(&mut self, p: &[f64]) -> Result<f64, EvalError> {
                self.0.clone().evaluate(p)
            }
            fn evaluate_below(&mut self, p: &[f64], bound: f64) -> Result<f64, EvalError> {
                self.0.clone().evaluate_below(p, bound)
            }
        }
        let f = pid_file();
        let spec = TuneSpec {
            pso: PsoConfig {
                population: 8,
                iterations: 8,
                ..PsoConfig::default()
            },
            ..TuneSpec::defaults(&f).unwrap()
        };
        let eval = || {
            SimEvaluator::new(
                Experiment::new(f.clone()).unwrap(),
                &spec.ranges,
                spec.objective,
            )
            .unwrap()
        };
        let mut memo = eval();
        let a = tune_with(&f, &spec, &mut memo, &mut |_| ControlFlow::Continue(())).unwrap();
        let b = tune_with(&f, &spec, &mut Fresh(eval()), &mut |_| {
            ControlFlow::Continue(())
        })
        .unwrap();
        assert_eq!(a.pso, b.pso);
        assert!(memo.memo_hits() > 0, "no position visited twice");
    }

    /// The reference sampled once for every particle gives each run the
    /// bits of a plain run, for a law that previews the reference (MPC) too.
    #[test]
    fn shared_reference_same_cost() {
        let mut f = pid_file();
        f.reference = ReferenceConfig::Triangle {
            low_um: 2.0,
            high_um: 10.0,
            frequency_hz: 10.0,
        };
        f.controller.insert("kind".into(), Value::Str("mpc".into()));
        let ranges = [ParamRange::closed("weight_u", 0.01, 1.0).unwrap()];
        let mut e = SimEvaluator::new(
            Experiment::new(f.clone()).unwrap(),
            &ranges,
            Objective::Itae,
        )
        .unwrap();
        for w in [0.05, 0.5] {
            let c = e.evaluate(&[w]).unwrap();
            let file = apply(&f, &ranges, &[w]).unwrap();
            let plain = crate::runner::run(&Experiment::new(file).unwrap()).unwrap();
            assert_eq!(c.to_bits(), plain.summary.metrics.itae.to_bits());
            assert_eq!(e.last, Some(plain.summary.metrics));
        }
        assert!(e.table.is_some());
    }

    /// A run whose cost reaches the bound may stop early with a value at or
    /// above it; below the bound the cost is exact. The memo answers a
    /// position run to the end with its exact cost whatever the bound, and
    /// one stopped early only for a bound it reached.
    #[test]
    fn evaluate_below_bound() {
        let f = pid_file();
        let ranges = default_ranges(control::law("pid").unwrap()).unwrap();
        let mut e =
            SimEvaluator::new(Experiment::new(f).unwrap(), &ranges, Objective::Itae).unwrap();
        let mut cold = e.clone();
        let p = [0.2, 0.5, 0.0];
        let exact = e.evaluate(&p).unwrap();
        let metrics = e.last;
        assert!(metrics.is_some());
        assert_eq!(
            e.evaluate_below(&p, exact * 2.0).unwrap().to_bits(),
            exact.to_bits()
        );
        assert_eq!(
            e.evaluate_below(&p, exact / 4.0).unwrap().to_bits(),
            exact.to_bits()
        );
        assert_eq!(e.last, metrics);
        assert_eq!(e.memo_hits(), 2);
        // A run never made before stops early.
        let cut = cold.evaluate_below(&p, exact / 4.0).unwrap();
        assert!(cut >= exact / 4.0 && cut < exact, "{cut} vs {exact}");
        assert!(cold.last.is_none());
        // Its lower bound answers a lower bound, not a higher one.
        assert_eq!(
            cold.evaluate_below(&p, exact / 8.0).unwrap().to_bits(),
            cut.to_bits()
        );
        assert_eq!(cold.memo_hits(), 1);
        assert_eq!(
            cold.evaluate_below(&p, exact * 2.0).unwrap().to_bits(),
            exact.to_bits()
        );
        assert_eq!(cold.last, metrics);
    }
}
