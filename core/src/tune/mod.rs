//! Tuning: particle swarm optimisation of any law's parameters on a stage
//! (Sec. 4.4.3), and design helpers that choose parameters from a
//! specification (pseudo MPC poles from a settling time and a damping).
//!
//! - [`pso`]: the swarm itself, generic over a parameter vector and an
//!   [`Evaluator`].
//! - [`SimEvaluator`]: the provided evaluator, one run of an experiment on
//!   its simulated stage per particle.
//! - [`tune`] / [`tune_with`]: an experiment file in, a tuned experiment file
//!   out, with the cost history (what `hw-bridge tune` and the lab call).
//! - [`tune_threads`] / [`with_threads`] (`std`): the same tuning with the
//!   runs on several threads, the result bit for bit the sequential one
//!   ([`BatchEvaluator`], [`Swarm::step_batched`]).
//! - [`design`]: pole choice for the pseudo MPC.
//! - [`autotune`]: plug and run, identification then tuning (Sec. 5.2 (e)).
//!
//! Inside, one file per concern: `objective` (the cost), `space` (which
//! parameters a swarm searches, over which ranges), `request` (what a host
//! asks for), `sim` (the simulated evaluator), `memo` (costs already
//! known), `threads` (the runs on threads) and `apply` (a particle's
//! values written into a file); their items are re-exported here.

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::ops::ControlFlow;

use serde::Serialize;

use crate::control::{self, LawInfo};
use crate::error::ConfigError;
use crate::experiment::{Experiment, ExperimentFile};
use crate::params::{Params, Value};

mod apply;
pub mod autotune;
pub mod design;
mod evaluator;
mod memo;
mod objective;
pub mod pso;
mod request;
mod sim;
mod space;
#[cfg(feature = "std")]
mod threads;

pub use apply::apply;
pub use evaluator::{BatchEvaluator, EvalError, Evaluator, FAIL_COST, Job, OneAtATime};
pub use memo::CostMemo;
pub use objective::Objective;
pub use pso::{ParamRange, Progress, PsoConfig, PsoResult, Speculation, Swarm, TuneError};
pub use request::{RangeRequest, TuneRequest, TuneSpec};
pub use sim::SimEvaluator;
pub use space::{
    FOPID_SAFE_ZONE, PPF_DSMC_RANGES, PSEUDO_MPC_DESIGN, PSEUDO_MPC_DESIGN_RANGES, check_ranges,
    default_ranges, param_spec, range_for, tunable,
};
#[cfg(feature = "std")]
pub use threads::{available_threads, tune_threads, with_threads};

use apply::values_table;

pub(crate) fn law_of(file: &ExperimentFile) -> Result<&'static LawInfo, ConfigError> {
    let kind = match file.controller.get("kind") {
        Some(Value::Str(s)) => s.as_str(),
        _ => {
            return Err(ConfigError::Missing {
                path: "controller.kind".into(),
            });
        }
    };
    control::law(kind).ok_or_else(|| {
        ConfigError::invalid(
            "controller.kind",
            format!(
                "unknown controller \"{kind}\" (expected one of: {})",
                control::kinds()
            ),
        )
    })
}

/// A finished tuning.
#[derive(Clone, Debug, Serialize)]
pub struct Tuned {
    /// The controller's kind.
    pub controller: String,
    /// The cost minimised.
    pub objective: Objective,
    /// The ranges searched.
    pub ranges: Vec<ParamRange>,
    /// The best values, by name.
    pub best: Params,
    /// Their cost.
    pub best_cost: f64,
    /// The swarm's record: cost history per iteration, evaluations, stop flag.
    pub pso: PsoResult,
    /// The experiment file with the best values written in.
    pub file: ExperimentFile,
}

/// Tunes the file's controller on its simulated stage (one run per
/// particle, [`SimEvaluator`]).
pub fn tune(
    file: &ExperimentFile,
    spec: &TuneSpec,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Tuned, TuneError> {
    let exp = Experiment::new(file.clone())?;
    let mut eval = SimEvaluator::new(exp, &spec.ranges, spec.objective)?;
    tune_with(file, spec, &mut eval, progress)
}

/// Tunes the file's controller with any evaluator (a real stage, say). If
/// every particle failed, the refusal of the best position is returned.
pub fn tune_with(
    file: &ExperimentFile,
    spec: &TuneSpec,
    eval: &mut dyn Evaluator,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Tuned, TuneError> {
    tune_by(file, spec, &mut |ranges, cfg, start| {
        pso::run(ranges, cfg, start, eval, progress)
    })
}

/// [`tune`] with the runs made several at once by `batch` (threads, a
/// cluster's workers): core's speculative schedule
/// ([`Swarm::step_batched`]), so the result is [`tune`]'s bit for bit when
/// `batch`'s answer to a job is a function of the job alone (copies of a
/// [`SimEvaluator`]). Also returns what speculation cost.
pub fn tune_batched(
    file: &ExperimentFile,
    spec: &TuneSpec,
    batch: &mut dyn BatchEvaluator,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<(Tuned, Speculation), TuneError> {
    let mut speculation = Speculation::default();
    let tuned = tune_by(file, spec, &mut |ranges, cfg, start| {
        let (r, s) = pso::run_batched(ranges, cfg, start, batch, progress)?;
        speculation = s;
        Ok(r)
    })?;
    Ok((tuned, speculation))
}

/// The swarm `run` (sequential or batched) given its ranges, settings and
/// start, as [`tune_with`] asks for them.
type SwarmRun<'a> =
    dyn FnMut(Vec<ParamRange>, PsoConfig, Option<&[f64]>) -> Result<PsoResult, TuneError> + 'a;

/// [`tune_with`] around any way of running the swarm.
fn tune_by(
    file: &ExperimentFile,
    spec: &TuneSpec,
    run: &mut SwarmRun<'_>,
) -> Result<Tuned, TuneError> {
    let info = law_of(file)?;
    check_ranges(info, &spec.ranges)?;
    let start: Option<Vec<f64>> = spec.start_from_file.then(|| {
        spec.ranges
            .iter()
            .map(|r| {
                file.controller
                    .get(&r.name)
                    .and_then(Value::as_f64)
                    .or_else(|| {
                        param_spec(info, &r.name)
                            .ok()
                            .and_then(|p| p.default_value())
                            .and_then(|v| v.as_f64())
                    })
                    .unwrap_or(f64::NAN)
            })
            .collect()
    });
    let result = run(spec.ranges.clone(), spec.pso.clone(), start.as_deref())?;
    let tuned = apply(file, &spec.ranges, &result.best)?;
    if result.best_cost >= FAIL_COST {
        // Nothing ran: say why, through the validation of the best position.
        Experiment::new(tuned.clone())?;
    }
    let best = values_table(info, &spec.ranges, &result.best);
    Ok(Tuned {
        controller: info.kind.to_string(),
        objective: spec.objective,
        ranges: spec.ranges.clone(),
        best,
        best_cost: result.best_cost,
        pso: result,
        file: tuned,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
pub(crate) mod tests {
    use super::*;

    /// A short PID run on the nominal stage, the tests' file.
    pub(crate) fn pid_file() -> ExperimentFile {
        let mut f = ExperimentFile::default();
        f.run.duration_s = 0.1;
        f.run.steady_state_from_s = 0.05;
        f.stage.preset = crate::stage::Preset::Nominal;
        f
    }

    /// The pseudo MPC searches its poles through settling time and damping:
    /// the tuned file holds the designed `poles` (and no design key), and it runs.
    #[test]
    fn pseudo_mpc_design_searched() {
        let mut f = pid_file();
        f.controller
            .insert("kind".into(), Value::Str("pseudo-mpc".into()));
        let info = control::law("pseudo-mpc").unwrap();
        let names: Vec<String> = default_ranges(info)
            .unwrap()
            .into_iter()
            .map(|r| r.name)
            .collect();
        assert_eq!(names, ["rls_lambda", "settling_s", "damping"]);
        let spec = TuneSpec {
            pso: PsoConfig {
                population: 3,
                iterations: 1,
                ..PsoConfig::default()
            },
            ..TuneSpec::defaults(&f).unwrap()
        };
        let t = tune(&f, &spec, &mut |_| ControlFlow::Continue(())).unwrap();
        assert!(matches!(
            t.file.controller.get("poles"),
            Some(Value::List(_))
        ));
        assert!(!t.file.controller.contains_key("settling_s"));
        assert!(t.best.contains_key("damping"));
        let again = crate::runner::run(&Experiment::new(t.file.clone()).unwrap()).unwrap();
        assert_eq!(again.summary.metrics.itae, t.best_cost);
    }

    /// The simulated evaluator's cost is the run's ITAE, and the tuned file carries the best values.
    #[test]
    fn tune_pid_on_nominal() {
        let f = pid_file();
        let exp = Experiment::new(f.clone()).unwrap();
        let direct = crate::runner::run(&exp).unwrap().summary.metrics.itae;
        let spec = TuneSpec {
            pso: PsoConfig {
                population: 4,
                iterations: 3,
                ..PsoConfig::default()
            },
            start_from_file: true,
            ..TuneSpec::defaults(&f).unwrap()
        };
        let mut calls = 0;
        let t = tune(&f, &spec, &mut |_| {
            calls += 1;
            ControlFlow::Continue(())
        })
        .unwrap();
        assert_eq!(calls, 4);
        assert!(t.best_cost <= direct, "{} > {direct}", t.best_cost);
        let again = crate::runner::run(&Experiment::new(t.file.clone()).unwrap())
            .unwrap()
            .summary
            .metrics
            .itae;
        assert_eq!(again, t.best_cost);
        assert_eq!(t.best.get("kp"), t.file.controller.get("kp"));
    }
}
