//! `hw-bridge autotune [--sim PRESET] --law KIND [--json]`: plug and run, the
//! thesis's future work (e) (Sec. 5.2), end to end on the simulated stage:
//!
//! 1. identify the stage: the random-step excitation of Sec. 2.3.2, a
//!    least-squares ARX fit of orders `--order` (core `ident::identify_sim`);
//! 2. build the experiment: the stage, the reference (the thesis's standard
//!    10 Hz sine 4 sin(2π·10t − π/2) + 6 unless `--file` gives one), the law
//!    `--law` at its defaults with the identified model as `controller.model`
//!    (for the model-based laws);
//! 3. tune the law by PSO on the stage (core `tune`, the law's default ranges,
//!    `--population`, `--iterations`, `--objective`);
//! 4. run the thesis's hand-tuned PID (K_P = 0.1, K_I = 0.75, K_D = 1,
//!    Fig. 3.33) on the same experiment as the baseline, and print the tuned
//!    experiment file with both runs' figures.
//!
//! `--duration S` shortens the tuning runs (the steady-state window then
//! starts at min(its value, S/2)).

use std::path::PathBuf;

use piezolab_core::control;
use piezolab_core::ident::{self, Excitation};
use piezolab_core::metrics::Metrics;
use piezolab_core::model::ArxModel;
use piezolab_core::params::{Params, Value};
use piezolab_core::runner;
use piezolab_core::stage::{Preset, StageConfig};
use piezolab_core::tune::{self, Objective, PsoConfig, TuneSpec};
use piezolab_core::{ConfigError, Experiment, ExperimentFile};
use serde::Serialize;

use crate::BridgeError;
use crate::tune::{json_line, print, progress_line, rename_pso, tune_error, write_file};

/// Options of `hw-bridge autotune`.
#[derive(clap::Args, Debug)]
pub struct AutotuneArgs {
    /// The simulated stage: `ps1h80` (default) or `nominal`.
    #[arg(long, value_name = "PRESET")]
    pub sim: Option<String>,
    /// The law to tune (pid, mpc, pseudo-mpc, dsmc, dismc, ppf-dsmc, fopid, dfismc).
    #[arg(long, value_name = "KIND")]
    pub law: String,
    /// A base experiment: its run settings, stage and reference are used
    /// (its controller is replaced); --sim then overrides the stage's preset.
    #[arg(long, value_name = "FILE")]
    pub file: Option<PathBuf>,
    /// Orders n, m of the identified model.
    #[arg(long, value_name = "N,M", default_value = "2,2")]
    pub order: String,
    /// Length of the identification record, s.
    #[arg(long, value_name = "SECONDS", default_value_t = 5.0)]
    pub ident_duration: f64,
    /// Duration of each tuning run, s (default: the experiment's).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Particles.
    #[arg(long, default_value_t = 5)]
    pub population: usize,
    /// Iterations.
    #[arg(long, default_value_t = 15)]
    pub iterations: usize,
    /// The cost: itae, rmste or maxte.
    #[arg(long, default_value = "itae")]
    pub objective: String,
    /// Seed of the excitation, the stage's noise and the swarm.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the result as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Write the final experiment file (TOML) here.
    #[arg(long, value_name = "OUT")]
    pub out: Option<PathBuf>,
}

/// The identification step's result.
#[derive(Debug, Serialize)]
pub struct Identified {
    /// The model (2.1).
    pub model: ArxModel,
    /// Fit of the simulated output, %.
    pub fit_pct: f64,
    /// Static gain B(1)/A(1), µm/V.
    pub static_gain_um_per_v: f64,
}

/// A run's figures and cost.
#[derive(Debug, Serialize)]
pub struct RunFigures {
    /// The controller table run.
    pub controller: Params,
    /// Its metrics.
    pub metrics: Metrics,
    /// The objective's value.
    pub cost: f64,
}

/// What `autotune --json` prints.
#[derive(Debug, Serialize)]
pub struct AutotuneReport {
    /// The stage, e.g. `sim:ps1h80`.
    pub stage: String,
    /// Step 1.
    pub identified: Identified,
    /// The law tuned.
    pub law: String,
    /// The cost minimised.
    pub objective: Objective,
    /// The swarm's settings.
    pub pso: PsoConfig,
    /// The global best cost after each iteration.
    pub history: Vec<f64>,
    /// Closed-loop runs made by the swarm.
    pub evaluations: usize,
    /// The tuned law's run.
    pub tuned: RunFigures,
    /// The hand-tuned PID's run on the same experiment.
    pub baseline_pid: RunFigures,
    /// True when the tuned law's cost is below the baseline's.
    pub beats_baseline: bool,
    /// The final experiment file.
    pub file: ExperimentFile,
    /// The final experiment file as TOML.
    pub toml: String,
}

fn figures(file: &ExperimentFile, objective: Objective) -> Result<RunFigures, BridgeError> {
    let exp = Experiment::new(file.clone())?;
    let out = runner::run(&exp)?;
    Ok(RunFigures {
        controller: file.controller.clone(),
        cost: objective.cost(&out.summary.metrics),
        metrics: out.summary.metrics,
    })
}

fn parse_order(s: &str) -> Result<(usize, usize), ConfigError> {
    let bad = || ConfigError::invalid("--order", format!("\"{s}\": expected N,M such as 2,2"));
    let (n, m) = s.split_once(',').ok_or_else(bad)?;
    Ok((
        n.trim().parse().map_err(|_| bad())?,
        m.trim().parse().map_err(|_| bad())?,
    ))
}

/// The thesis's hand-tuned PID (Fig. 3.33).
pub fn hand_tuned_pid() -> Params {
    let mut p = Params::new();
    p.insert("kind".into(), Value::Str("pid".into()));
    p.insert("kp".into(), Value::Float(0.1));
    p.insert("ki".into(), Value::Float(0.75));
    p.insert("kd".into(), Value::Float(1.0));
    p
}

fn model_value(m: &ArxModel) -> Value {
    let list = |v: &[f64]| Value::List(v.iter().map(|x| Value::Float(*x)).collect());
    let mut t = Params::new();
    t.insert("a".into(), list(&m.a));
    t.insert("b".into(), list(&m.b));
    Value::Table(t)
}

/// Runs `hw-bridge autotune`.
pub fn main(args: AutotuneArgs) -> Result<(), BridgeError> {
    let info = control::law(&args.law).ok_or_else(|| {
        ConfigError::invalid(
            "--law",
            format!(
                "unknown controller \"{}\" (expected one of: {})",
                args.law,
                control::kinds()
            ),
        )
    })?;
    let objective = Objective::parse(&args.objective).map_err(|_| {
        ConfigError::invalid(
            "--objective",
            format!(
                "unknown objective \"{}\" (expected one of: itae, rmste, maxte)",
                args.objective
            ),
        )
    })?;
    let (n, m) = parse_order(&args.order)?;
    let mut base = match &args.file {
        Some(p) => crate::run::load(p)?,
        None => {
            let mut f = ExperimentFile::default();
            f.stage = StageConfig {
                seed: args.seed,
                ..StageConfig::default()
            };
            f
        }
    };
    if let Some(name) = &args.sim {
        base.stage.preset = match name.as_str() {
            "ps1h80" => Preset::Ps1h80,
            "nominal" => Preset::Nominal,
            other => {
                return Err(ConfigError::invalid(
                    "--sim",
                    format!("unknown preset \"{other}\" (expected one of: ps1h80, nominal)"),
                )
                .into());
            }
        };
    }
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(ConfigError::OutOfRange {
                path: "--duration".into(),
                value: d,
                range: "(0, inf)".into(),
                equation: "",
            }
            .into());
        }
        base.run.duration_s = d;
        base.run.steady_state_from_s = base.run.steady_state_from_s.min(d / 2.0);
    }
    let pso = PsoConfig {
        population: args.population,
        iterations: args.iterations,
        seed: args.seed,
        ..PsoConfig::default()
    };
    pso.validate().map_err(rename_pso)?;
    // Step 1: identification of the stage.
    let exc = Excitation {
        seed: args.seed,
        duration_s: args.ident_duration,
        ..Excitation::default()
    };
    let (fit, _) = ident::identify_sim(&base.stage, &exc, base.run.sample_time_s, n, m).map_err(
        |e| match e {
            ConfigError::OutOfRange {
                path,
                value,
                range,
                equation,
            } if path == "excitation.duration_s" => ConfigError::OutOfRange {
                path: "--ident-duration".into(),
                value,
                range,
                equation,
            },
            other => other,
        },
    )?;
    // Step 2: the experiment with the law on the identified model.
    let mut controller = Params::new();
    controller.insert("kind".into(), Value::Str(info.kind.into()));
    if info.params.iter().any(|p| p.name == "model") {
        controller.insert("model".into(), model_value(&fit.model));
    }
    let mut file = base.clone();
    file.controller = controller;
    // Step 3: PSO on the stage.
    let spec = TuneSpec {
        objective,
        pso: pso.clone(),
        ..TuneSpec::defaults(&file)?
    };
    let tuned =
        tune::tune(&file, &spec, &mut |p| progress_line(p, objective)).map_err(tune_error)?;
    // Step 4: the baseline.
    let mut pid_file = base.clone();
    pid_file.controller = hand_tuned_pid();
    let baseline = figures(&pid_file, objective)?;
    let tuned_run = figures(&tuned.file, objective)?;
    let r = AutotuneReport {
        stage: format!(
            "sim:{}",
            match base.stage.preset {
                Preset::Ps1h80 => "ps1h80",
                Preset::Nominal => "nominal",
            }
        ),
        identified: Identified {
            static_gain_um_per_v: fit.model.static_gain(),
            model: fit.model.clone(),
            fit_pct: fit.fit_pct,
        },
        law: info.kind.into(),
        objective,
        pso,
        history: tuned.pso.history.clone(),
        evaluations: tuned.pso.evaluations,
        beats_baseline: tuned_run.cost < baseline.cost,
        tuned: tuned_run,
        baseline_pid: baseline,
        toml: tuned.file.to_toml(),
        file: tuned.file,
    };
    if let Some(out) = &args.out {
        write_file(out, &r.toml)?;
    }
    let text = if args.json {
        json_line(&r)?
    } else {
        format!(
            "identified {} (fit {:.1} %), tuned {} by PSO: {} = {:.4e} (hand-tuned PID {:.4e}){}\n{}",
            r.stage,
            r.identified.fit_pct,
            r.law,
            objective.name(),
            r.tuned.cost,
            r.baseline_pid.cost,
            if r.beats_baseline {
                ", better"
            } else {
                ", NOT better"
            },
            r.toml
        )
    };
    print(&text)
}
