//! `hw-bridge autotune [--sim PRESET] --law KIND [--json]`: plug and run, the
//! thesis's future work (e) (Sec. 5.2), end to end on the simulated stage
//! (core `tune::autotune`, so the lab runs the same procedure):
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
use piezolab_core::ident::Excitation;
use piezolab_core::stage::{Preset, StageConfig};
use piezolab_core::tune::autotune::{self, AutotuneSpec, Identified, RunFigures};
use piezolab_core::tune::{Objective, PsoConfig};
use piezolab_core::{ConfigError, ExperimentFile};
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

fn parse_order(s: &str) -> Result<(usize, usize), ConfigError> {
    let bad = || ConfigError::invalid("--order", format!("\"{s}\": expected N,M such as 2,2"));
    let (n, m) = s.split_once(',').ok_or_else(bad)?;
    Ok((
        n.trim().parse().map_err(|_| bad())?,
        m.trim().parse().map_err(|_| bad())?,
    ))
}

/// Runs `hw-bridge autotune`.
pub fn main(args: AutotuneArgs) -> Result<(), BridgeError> {
    let base = match &args.file {
        Some(p) => Some(crate::run::load(p)?),
        None => None,
    };
    let objective = Objective::parse(&args.objective).unwrap_or(Objective::Itae);
    let r = autotune_report(&args, base, &mut |p| progress_line(p, objective))?;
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
            r.objective.name(),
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

/// `hw-bridge autotune` without printing or writing: `base` is the loaded
/// `--file`, if any (`args.file`, `json` and `out` are not read); the
/// swarm's progress goes to `progress`.
pub fn autotune_report(
    args: &AutotuneArgs,
    base: Option<ExperimentFile>,
    progress: &mut dyn FnMut(&piezolab_core::tune::Progress) -> core::ops::ControlFlow<()>,
) -> Result<AutotuneReport, BridgeError> {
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
    let objective = Objective::parse_at(&args.objective, "--objective")?;
    let (n, m) = parse_order(&args.order)?;
    let mut base = match base {
        Some(f) => f,
        None => ExperimentFile {
            stage: StageConfig {
                seed: args.seed,
                ..StageConfig::default()
            },
            ..ExperimentFile::default()
        },
    };
    if let Some(name) = &args.sim {
        base.stage.preset = Preset::parse(name, "--sim")?;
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
    let excitation = Excitation {
        seed: args.seed,
        duration_s: args.ident_duration,
        ..Excitation::default()
    };
    excitation
        .validate(base.run.sample_time_s)
        .map_err(|e| match e {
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
        })?;
    let spec = AutotuneSpec {
        law: info.kind.into(),
        order: (n, m),
        excitation,
        pso: pso.clone(),
        objective,
    };
    let a = autotune::autotune(&base, &spec, progress).map_err(tune_error)?;
    let r = AutotuneReport {
        stage: format!("sim:{}", base.stage.preset.name()),
        identified: a.identified,
        law: info.kind.into(),
        objective,
        pso,
        history: a.tuned.pso.history.clone(),
        evaluations: a.tuned.pso.evaluations,
        beats_baseline: a.beats_baseline,
        tuned: a.final_run,
        baseline_pid: a.baseline_pid,
        toml: a.tuned.file.to_toml(),
        file: a.tuned.file,
    };
    Ok(r)
}
