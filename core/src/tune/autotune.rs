//! Plug and run, the thesis's future work (e) (Sec. 5.2): from a stage to a
//! tuned controller, end to end.
//!
//! 1. Identify the stage: the random-step excitation of Sec. 2.3.2 applied
//!    open loop, a least-squares ARX fit of orders (n, m)
//!    ([`crate::ident::identify_sim`]).
//! 2. Build the experiment: the base file's run settings, stage and
//!    reference, the chosen law at its defaults with the identified model as
//!    `controller.model` (for the model-based laws; pseudo MPC's default poles
//!    follow the model's orders).
//! 3. Tune the law by PSO on the stage ([`super::tune`], the law's
//!    [`super::default_ranges`]).
//! 4. Run the thesis's hand-tuned PID (K_P = 0.1, K_I = 0.75, K_D = 1,
//!    Fig. 3.33) on the same experiment, as the baseline to beat.
//!
//! The stage is the base file's simulated one; a real stage will enter
//! through an [`super::Evaluator`] and an identification record measured on it.

use alloc::string::{String, ToString};
use core::ops::ControlFlow;

use serde::Serialize;

use super::{Objective, Progress, PsoConfig, TuneError, TuneSpec, Tuned};
use crate::arx::ArxModel;
use crate::control;
use crate::error::ConfigError;
use crate::experiment::{Experiment, ExperimentFile};
use crate::ident::{self, Excitation};
use crate::metrics::Metrics;
use crate::params::{Params, Value};
use crate::runner;

/// What to do.
#[derive(Clone, Debug, PartialEq)]
pub struct AutotuneSpec {
    /// The law's `kind`.
    pub law: String,
    /// Orders (n, m) of the identified model.
    pub order: (usize, usize),
    /// The identification's excitation (its seed included).
    pub excitation: Excitation,
    /// The swarm.
    pub pso: PsoConfig,
    /// The cost.
    pub objective: Objective,
}

/// Step 1's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Identified {
    /// The model (2.1).
    pub model: ArxModel,
    /// Fit of the simulated output, %.
    pub fit_pct: f64,
    /// Fit of the one-step prediction, %.
    pub one_step_fit_pct: f64,
    /// Static gain B(1)/A(1), µm/V.
    pub static_gain_um_per_v: f64,
}

/// One run's figures and cost.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunFigures {
    /// The controller table run.
    pub controller: Params,
    /// Its metrics.
    pub metrics: Metrics,
    /// The objective's value.
    pub cost: f64,
}

/// The result of plug and run.
#[derive(Clone, Debug, Serialize)]
pub struct Autotuned {
    /// Step 1.
    pub identified: Identified,
    /// Step 3 (with the final experiment file in `tuned.file`).
    pub tuned: Tuned,
    /// A run of the final file.
    pub final_run: RunFigures,
    /// The hand-tuned PID's run on the same experiment.
    pub baseline_pid: RunFigures,
    /// True when the final file's cost is below the baseline's.
    pub beats_baseline: bool,
}

/// The thesis's hand-tuned PID of Fig. 3.33: K_P = 0.1, K_I = 0.75, K_D = 1.
pub fn hand_tuned_pid() -> Params {
    let mut p = Params::new();
    p.insert("kind".into(), Value::Str("pid".into()));
    p.insert("kp".into(), Value::Float(0.1));
    p.insert("ki".into(), Value::Float(0.75));
    p.insert("kd".into(), Value::Float(1.0));
    p
}

/// The model as a `controller.model` table.
pub fn model_value(m: &ArxModel) -> Value {
    let list = |v: &[f64]| Value::List(v.iter().map(|x| Value::Float(*x)).collect());
    let mut t = Params::new();
    t.insert("a".into(), list(&m.a));
    t.insert("b".into(), list(&m.b));
    Value::Table(t)
}

/// Runs a file once and scores it.
pub fn figures(file: &ExperimentFile, objective: Objective) -> Result<RunFigures, ConfigError> {
    let exp = Experiment::new(file.clone())?;
    let out = runner::run(&exp)?;
    Ok(RunFigures {
        controller: file.controller.clone(),
        cost: objective.cost(&out.summary.metrics),
        metrics: out.summary.metrics,
    })
}

/// Plug and run on the base file's simulated stage (module doc).
pub fn autotune(
    base: &ExperimentFile,
    spec: &AutotuneSpec,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Autotuned, TuneError> {
    let info = control::law(&spec.law).ok_or_else(|| {
        ConfigError::invalid(
            "autotune.law",
            alloc::format!(
                "unknown controller \"{}\" (expected one of: {})",
                spec.law,
                control::kinds()
            ),
        )
    })?;
    spec.pso.validate()?;
    let (n, m) = spec.order;
    let (fit, _) =
        ident::identify_sim(&base.stage, &spec.excitation, base.run.sample_time_s, n, m)?;
    let mut file = base.clone();
    file.controller = Params::new();
    file.controller
        .insert("kind".into(), Value::Str(info.kind.to_string()));
    if info.params.iter().any(|p| p.name == "model") {
        file.controller
            .insert("model".into(), model_value(&fit.model));
    }
    let tspec = TuneSpec {
        objective: spec.objective,
        pso: spec.pso.clone(),
        ..TuneSpec::defaults(&file)?
    };
    let tuned = super::tune(&file, &tspec, progress)?;
    let mut pid = base.clone();
    pid.controller = hand_tuned_pid();
    let baseline_pid = figures(&pid, spec.objective)?;
    let final_run = figures(&tuned.file, spec.objective)?;
    Ok(Autotuned {
        identified: Identified {
            static_gain_um_per_v: fit.model.static_gain(),
            model: fit.model,
            fit_pct: fit.fit_pct,
            one_step_fit_pct: fit.one_step_fit_pct,
        },
        beats_baseline: final_run.cost < baseline_pid.cost,
        tuned,
        final_run,
        baseline_pid,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::stage::Preset;

    /// On the nominal stage, plug and run identifies (2.2) back and tunes
    /// DSMC to beat the hand-tuned PID on the standard sine.
    #[test]
    fn nominal_dsmc_beats_pid() {
        let mut base = ExperimentFile::default();
        base.stage.preset = Preset::Nominal;
        base.run.duration_s = 0.2;
        base.run.steady_state_from_s = 0.1;
        let spec = AutotuneSpec {
            law: "dsmc".into(),
            order: (2, 2),
            excitation: Excitation {
                duration_s: 1.0,
                ..Excitation::default()
            },
            pso: PsoConfig {
                population: 3,
                iterations: 2,
                ..PsoConfig::default()
            },
            objective: Objective::Itae,
        };
        let r = autotune(&base, &spec, &mut |_| ControlFlow::Continue(())).unwrap();
        let a = &r.identified.model.a;
        assert!(
            (a[0] - 0.1993).abs() < 1e-6 && (a[1] - 0.3411).abs() < 1e-6,
            "{a:?}"
        );
        assert!(r.beats_baseline);
        assert_eq!(r.final_run.cost, r.tuned.best_cost);
    }

    /// An unknown law is refused by name.
    #[test]
    fn unknown_law_refused() {
        let spec = AutotuneSpec {
            law: "lqr".into(),
            order: (2, 2),
            excitation: Excitation::default(),
            pso: PsoConfig::default(),
            objective: Objective::Itae,
        };
        let e = autotune(&ExperimentFile::default(), &spec, &mut |_| {
            ControlFlow::Continue(())
        })
        .unwrap_err();
        assert!(matches!(e, TuneError::Config(c) if c.path() == "autotune.law"));
    }
}
