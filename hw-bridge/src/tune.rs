//! `hw-bridge tune FILE [--json]`: particle swarm optimisation (Sec. 4.4.3)
//! of the file's controller on its simulated stage, one closed-loop run per
//! particle.
//!
//! Defaults follow the thesis: 5 particles, 15 iterations, ITAE (4.25), and
//! for `fopid` the safe zone (4.33)–(4.37) (for `pid` the same limits on
//! K_P, K_I, K_D, as for Fig. 4.11); other laws search their parameters'
//! documented ranges (core `tune::default_ranges`); `pseudo-mpc` also
//! searches its poles through `settling_s` and `damping`, the design of
//! `analyze --settling-s/--damping`. `--param NAME=LO:HI`
//! (repeatable) replaces the defaults: when given, exactly the named
//! parameters are searched, the others keep the file's values.
//!
//! `--backend serial:PATH` runs every particle on a real stage (or
//! `emulate-stage`) instead of the simulation, through [`StageEvaluator`]:
//! each particle is a real closed-loop run on one serial link opened for the
//! whole tuning (a new session, `Hello` and `Configure`, each particle, so
//! every run starts from a parked, reconfigured device; an emulator
//! rebuilds its simulated stage at rest), parked after it. The safe zone
//! (4.33)–(4.37) bounds the search as on the sim; a particle whose run
//! trips (the device's own travel, watchdog or output fault, a missed
//! deadline, a non-finite reading) or whose values the law refuses ends
//! with the failure cost `FAIL_COST` and one line on stderr, and the swarm
//! goes on; a lost link stops the tuning (exit status 1) with the stage
//! parked by the device's own safety. The tuned file's closing run (its
//! metrics in the report) is on the stage too. The default, `sim`, is the
//! simulated evaluator of core, unchanged.
//!
//! `--json` prints one object: the best parameters, the cost history (one
//! value after the initial evaluation and one after each iteration, Fig. 4.7),
//! the tuned run's metrics, and the tuned experiment file as a JSON object
//! (`file`) and as TOML text (`toml`); `--out FILE` writes the TOML.
//! Progress goes to stderr, one line an iteration.
//!
//! On the simulated stage the runs go on `--threads` threads (default: the
//! machine's parallelism): core's `tune_threads`, whose speculative schedule
//! gives the one-thread result bit for bit; a line on stderr says how many
//! runs speculation threw away. A real stage is one stage: one particle at
//! a time.

use core::ops::ControlFlow;
use std::io::Write;
use std::path::{Path, PathBuf};

use piezolab_core::metrics::Metrics;
use piezolab_core::params::Params;
use piezolab_core::runner::{self, ClosedLoop, MeasuredLoop, RunOutput, Summary};
use piezolab_core::safety::TripReason;
use piezolab_core::stage::{Stage, StageError};
use piezolab_core::tune::{
    self, EvalError, Evaluator, FAIL_COST, Objective, ParamRange, Progress, PsoConfig,
    RangeRequest, TuneRequest, TuneSpec, Tuned,
};
use piezolab_core::{ConfigError, Experiment, ExperimentFile};
use serde::Serialize;

use crate::BridgeError;
use crate::backend::serial::{SerialLink, SerialOptions, SerialStage, SharedLink, describe};
use crate::backend::{BackendSpec, parse_backend};

/// Options of `hw-bridge tune`.
#[derive(clap::Args, Debug)]
pub struct TuneArgs {
    /// The experiment file (TOML or JSON) whose controller is tuned.
    pub file: PathBuf,
    /// Print the result as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Particles (NumofPo, Table 4.1).
    #[arg(long, default_value_t = 5)]
    pub population: usize,
    /// Iterations after the initial evaluation (NumofIter, Table 4.1).
    #[arg(long, default_value_t = 15)]
    pub iterations: usize,
    /// The cost: itae (4.25), rmste (2.95) or maxte, the last two from
    /// run.steady_state_from_s on.
    #[arg(long, default_value = "itae")]
    pub objective: String,
    /// A searched range, NAME=LO:HI (repeatable); replaces the defaults.
    #[arg(long = "param", value_name = "NAME=LO:HI")]
    pub params: Vec<String>,
    /// Seed of the swarm's random draws.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Cognitive coefficient c1 of (4.30), in [0, 4].
    #[arg(long, default_value_t = 1.5)]
    pub c1: f64,
    /// Social coefficient c2 of (4.30), in [0, 4].
    #[arg(long, default_value_t = 1.5)]
    pub c2: f64,
    /// Start one particle at the file's own values (the result is then never worse).
    #[arg(long)]
    pub from_file: bool,
    /// Write the tuned experiment file (TOML) here.
    #[arg(long, value_name = "OUT")]
    pub out: Option<PathBuf>,
    /// Where each particle runs: `sim` (the file's simulated stage) or
    /// `serial:PATH` (a DAQ microcontroller, or `emulate-stage`).
    #[arg(long, value_name = "sim | serial:PATH", default_value = "sim", value_parser = parse_backend)]
    pub backend: BackendSpec,
    /// Threads for the simulated stage's runs (default: the machine's
    /// parallelism, at most the population). The result is the same for
    /// any number, bit for bit. A real stage runs one particle at a time.
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
}

/// A searched range as printed.
#[derive(Debug, Serialize)]
pub struct RangeOut {
    /// The parameter.
    pub name: String,
    /// The range, e.g. `(0, 0.5]`.
    pub range: String,
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

/// What `tune --json` prints.
#[derive(Debug, Serialize)]
pub struct TuneReport {
    /// The controller's kind.
    pub controller: String,
    /// The cost minimised.
    pub objective: Objective,
    /// The swarm's settings.
    pub pso: PsoConfig,
    /// The ranges searched.
    pub params: Vec<RangeOut>,
    /// The best values found, by name.
    pub best: Params,
    /// Their cost.
    pub best_cost: f64,
    /// The global best cost after the initial evaluation and after each iteration.
    pub history: Vec<f64>,
    /// Particle evaluations (a position run before is answered from memory).
    pub evaluations: usize,
    /// True when the swarm was stopped early.
    pub stopped: bool,
    /// The metrics of a run of the tuned file.
    pub metrics: Metrics,
    /// Warnings of the tuned file (guarantee conditions).
    pub warnings: Vec<String>,
    /// The tuned experiment file.
    pub file: ExperimentFile,
    /// The tuned experiment file as TOML.
    pub toml: String,
}

/// Builds the report of a finished tuning from `out`, a run of the tuned file.
pub fn report(t: Tuned, pso: &PsoConfig, out: Summary) -> Result<TuneReport, BridgeError> {
    Ok(TuneReport {
        controller: t.controller,
        objective: t.objective,
        pso: pso.clone(),
        params: t
            .ranges
            .iter()
            .map(|r| RangeOut {
                name: r.name.clone(),
                range: r.display(),
                lo: r.lo(),
                hi: r.hi(),
            })
            .collect(),
        best: t.best,
        best_cost: t.best_cost,
        history: t.pso.history,
        evaluations: t.pso.evaluations,
        stopped: t.pso.stopped,
        metrics: out.metrics,
        warnings: out.warnings,
        toml: t.file.to_toml(),
        file: t.file,
    })
}

/// Prints one progress line on stderr.
pub fn progress_line(p: &Progress, objective: Objective) -> ControlFlow<()> {
    eprintln!(
        "hw-bridge: pso iteration {}/{}: best {} = {:.6e} after {} runs",
        p.iteration,
        p.iterations,
        objective.name(),
        p.best_cost,
        p.evaluations
    );
    ControlFlow::Continue(())
}

/// Writes text to a file (an output: exit status 1 on failure).
pub fn write_file(path: &Path, text: &str) -> Result<(), BridgeError> {
    std::fs::write(path, text).map_err(|source| BridgeError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// Prints `text` on stdout.
pub fn print(text: &str) -> Result<(), BridgeError> {
    let mut w = std::io::stdout().lock();
    w.write_all(text.as_bytes())
        .and_then(|()| w.flush())
        .map_err(|source| BridgeError::Write {
            path: "stdout".into(),
            source,
        })
}

/// Serialises to one line of JSON plus a newline.
pub fn json_line<T: Serialize>(v: &T) -> Result<String, BridgeError> {
    serde_json::to_string(v)
        .map(|s| s + "\n")
        .map_err(|e| BridgeError::Other(e.to_string()))
}

fn human(r: &TuneReport) -> String {
    let mut s = format!(
        "tuned {} by PSO ({} particles, {} iterations, {} runs), {} = {:.6e}\n",
        r.controller,
        r.pso.population,
        r.pso.iterations,
        r.evaluations,
        r.objective.name(),
        r.best_cost
    );
    for p in &r.params {
        let v = r
            .best
            .get(&p.name)
            .and_then(|v| v.as_f64())
            .unwrap_or(f64::NAN);
        s += &format!("  {} = {v:.6} in {}\n", p.name, p.range);
    }
    s += &format!(
        "  history: {}\n",
        r.history
            .iter()
            .map(|c| format!("{c:.4e}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
    s += &format!(
        "  tuned run: rmste_ss {:.4} um, maxte_ss {:.4} um, itae {:.4e}\n",
        r.metrics.rmste_ss_um, r.metrics.maxte_ss_um, r.metrics.itae
    );
    s
}

/// Runs `hw-bridge tune`.
pub fn main(args: TuneArgs) -> Result<(), BridgeError> {
    let file = crate::run::load(&args.file)?;
    let r = match &args.backend {
        BackendSpec::Sim => tune_sim(&args, &file, &mut |p| {
            progress_line(p, args_objective(&args))
        })?,
        BackendSpec::Serial(path) => tune_serial(&args, &file, path)?,
    };
    if let Some(out) = &args.out {
        write_file(out, &r.toml)?;
    }
    let text = if args.json { json_line(&r)? } else { human(&r) };
    print(&text)
}

/// The objective `--objective` names (itae if it names none: the error is
/// [`setup`]'s).
fn args_objective(args: &TuneArgs) -> Objective {
    Objective::parse(&args.objective).unwrap_or(Objective::Itae)
}

/// `hw-bridge tune` on the simulated stage, without printing: the loaded
/// `file` tuned as `args` say (their `file`, `out`, `json` and `backend`
/// are not read), the swarm's progress given to `progress`.
pub fn tune_sim(
    args: &TuneArgs,
    file: &ExperimentFile,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<TuneReport, BridgeError> {
    let (spec, pso) = setup(args, file)?;
    let threads = sim_threads(args.threads, pso.population)?;
    let (tuned, spec_cost) =
        tune::tune_threads(file, &spec, threads, progress).map_err(tune_error)?;
    if threads > 1 {
        eprintln!(
            "hw-bridge: tune: {threads} threads: {} runs for {} evaluations ({} thrown away by speculation, {} positions known from earlier runs)",
            spec_cost.runs, tuned.pso.evaluations, spec_cost.wasted, spec_cost.known
        );
    }
    let out = runner::run(&Experiment::new(tuned.file.clone())?)?;
    report(tuned, &pso, out.summary)
}

/// The threads of a simulated tuning: `--threads`, else the machine's
/// parallelism; never more than the particles.
fn sim_threads(asked: Option<usize>, population: usize) -> Result<usize, BridgeError> {
    let n = match asked {
        Some(0) => {
            return Err(ConfigError::OutOfRange {
                path: "--threads".into(),
                value: 0.0,
                range: "1 or more".into(),
                equation: "",
            }
            .into());
        }
        Some(n) => n,
        None => tune::available_threads(),
    };
    Ok(n.min(population).max(1))
}

/// `hw-bridge tune --backend serial:PATH`.
fn tune_serial(
    args: &TuneArgs,
    file: &ExperimentFile,
    path: &Path,
) -> Result<TuneReport, BridgeError> {
    let (spec, pso) = setup(args, file)?;
    if args.threads.is_some_and(|n| n > 1) {
        return Err(ConfigError::invalid(
            "--threads",
            "a real stage runs one particle at a time: --threads is for the simulated stage",
        )
        .into());
    }
    let objective = spec.objective;
    let link: SharedLink = std::sync::Arc::new(std::sync::Mutex::new(
        SerialLink::open(path)
            .map_err(|e| BridgeError::Other(format!("serial:{}: {e}", path.display())))?,
    ));
    let opts = SerialOptions::default();
    let shared = std::sync::Arc::clone(&link);
    let mut eval = StageEvaluator::new(
        file,
        &spec.ranges,
        objective,
        Box::new(move |exp| {
            SerialStage::session(std::sync::Arc::clone(&shared), exp, &opts)
                .map(|s| Box::new(s) as Box<dyn Stage>)
        }),
    );
    let tuned = tune::tune_with(file, &spec, &mut eval, &mut |p| progress_line(p, objective))
        .map_err(tune_error)?;
    let out = eval
        .run(&Experiment::new(tuned.file.clone())?)
        .map_err(|e| BridgeError::Other(format!("the tuned run failed: {e}")))?;
    if let Ok(l) = link.lock() {
        let c = l.counters();
        eprintln!(
            "hw-bridge: tune: serial:{}: {} runs, {} failed; {} frames from the device, {} bad, {} lost",
            path.display(),
            eval.runs,
            eval.failed,
            c.frames_rx,
            c.frames_bad,
            c.lost
        );
    }
    report(tuned, &pso, out.summary)
}

/// The tuning `args` ask for on `file`: the file validated, the ranges, the
/// swarm, the objective.
fn setup(args: &TuneArgs, file: &ExperimentFile) -> Result<(TuneSpec, PsoConfig), BridgeError> {
    Experiment::new(file.clone())?;
    // Core's request, as the lab and the hub send it: core's checks and
    // words, only the keys named as this command's flags.
    let request = TuneRequest {
        population: Some(args.population),
        iterations: Some(args.iterations),
        objective: Some(Objective::parse_at(&args.objective, "--objective")?),
        seed: Some(args.seed),
        c1: Some(args.c1),
        c2: Some(args.c2),
        params: args
            .params
            .iter()
            .map(|p| RangeRequest::parse(p, "--param"))
            .collect::<Result<_, _>>()?,
        start_from_file: args.from_file,
    };
    let spec = request.spec(file).map_err(flag_keys)?;
    let pso = spec.pso.clone();
    Ok((spec, pso))
}

/// A core refusal of the request, named by this command's flags: an
/// unknown `tune.NAME` is `--param NAME`, a PSO setting its option.
pub fn flag_keys(e: ConfigError) -> ConfigError {
    match e {
        ConfigError::UnknownKey { path, expected } => ConfigError::UnknownKey {
            path: match path.strip_prefix("tune.") {
                Some(name) => format!("--param {name}"),
                None => path,
            },
            expected,
        },
        other => rename_pso(other),
    }
}

/// A PSO setting's error, named by its command-line option.
pub fn rename_pso(e: ConfigError) -> ConfigError {
    match e {
        ConfigError::OutOfRange {
            path,
            value,
            range,
            equation,
        } => ConfigError::OutOfRange {
            path: path.replace("pso.", "--").replace('_', "-"),
            value,
            range,
            equation,
        },
        other => other,
    }
}

/// Maps a tuning error onto the bridge's.
pub fn tune_error(e: tune::TuneError) -> BridgeError {
    match e {
        tune::TuneError::Config(c) => BridgeError::Config(c),
        tune::TuneError::Evaluator(m) => BridgeError::Other(format!("tuning stopped: {m}")),
    }
}

/// Opens a stage, at rest and configured, for one run of an experiment.
pub type OpenStage = Box<dyn FnMut(&Experiment) -> Result<Box<dyn Stage>, BridgeError>>;

/// The bridge's [`Evaluator`]: each particle is a real closed-loop run
/// (core's `ClosedLoop` with metrics, no trace) on a stage opened for it (a serial session on
/// the tuning's one link; any backend), parked after the run.
///
/// The particle's values are written into the controller table (core's
/// `tune::apply`) and the file validated again (a value the law refuses is
/// refused here, as by core's `SimEvaluator`); the cost is the objective of
/// the run's metrics. A run that trips (core's guard: a reading outside the
/// travel or not finite; a stage error: the device's own fault, a missed
/// deadline) is
/// [`EvalError::Refused`] (the swarm gives it `FAIL_COST` and goes on) with
/// one line on stderr; a lost link, or a stage that cannot be opened or
/// parked, is [`EvalError::Fatal`].
pub struct StageEvaluator {
    file: ExperimentFile,
    ranges: Vec<ParamRange>,
    objective: Objective,
    open: OpenStage,
    /// Particles evaluated so far.
    pub runs: usize,
    /// Particles that ended with the failure cost.
    pub failed: usize,
}

impl StageEvaluator {
    /// An evaluator of `file`'s controller over `ranges`, running on the
    /// stages `open` gives.
    pub fn new(
        file: &ExperimentFile,
        ranges: &[ParamRange],
        objective: Objective,
        open: OpenStage,
    ) -> Self {
        Self {
            file: file.clone(),
            ranges: ranges.to_vec(),
            objective,
            open,
            runs: 0,
            failed: 0,
        }
    }

    /// One run of `exp` on a freshly opened stage, parked at the end. Errors
    /// are those that end the tuning: the stage could not be opened, the
    /// link was lost, the park failed.
    pub fn run(&mut self, exp: &Experiment) -> Result<RunOutput, EvalError> {
        let stage = (self.open)(exp).map_err(|e| EvalError::Fatal(e.one_line()))?;
        // The cost needs the metrics only: no trace is kept (constant memory).
        let mut l = ClosedLoop::new(exp, stage)
            .map(|cl| MeasuredLoop::untraced_from(cl, exp))
            .map_err(|e| EvalError::Refused(e.to_string()))?;
        l.run_to_end();
        let parked = l.stage_mut().park();
        let out = l.finish();
        if let Some((_, TripReason::Stage(StageError::Link(m)))) = &out.trip {
            return Err(EvalError::Fatal(format!("the link was lost: {m}")));
        }
        parked.map_err(|e| EvalError::Fatal(format!("the stage did not park: {e}")))?;
        Ok(out)
    }

    fn fail(&mut self, why: &str) -> EvalError {
        self.failed += 1;
        eprintln!(
            "hw-bridge: tune: particle run {} failed: {why}; it costs {FAIL_COST:e}",
            self.runs
        );
        EvalError::Refused(why.to_string())
    }
}

impl Evaluator for StageEvaluator {
    fn evaluate(&mut self, params: &[f64]) -> Result<f64, EvalError> {
        self.runs += 1;
        let exp = match tune::apply(&self.file, &self.ranges, params).and_then(Experiment::new) {
            Ok(exp) => exp,
            Err(e) => return Err(self.fail(&format!("refused: {e}"))),
        };
        let out = match self.run(&exp) {
            Ok(out) => out,
            Err(EvalError::Refused(m)) => return Err(self.fail(&format!("refused: {m}"))),
            Err(fatal) => return Err(fatal),
        };
        match &out.trip {
            None => Ok(self.objective.cost(&out.summary.metrics)),
            Some((k, r)) => {
                let why = match r {
                    TripReason::Stage(e) => describe(e),
                    r => r.to_string(),
                };
                Err(self.fail(&format!(
                    "the run tripped at sample {k} of {}: {why}",
                    exp.samples()
                )))
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::emulate::{EmuOptions, Emulator};
    use piezolab_core::protocol::device::Encoding;
    use piezolab_core::tune::SimEvaluator;
    use std::sync::{Arc, Mutex};

    /// A step to 25 µm with the PID on a stage allowed 0–140 V: a large
    /// integral gain drives y far past the 33 µm travel, a small one does not.
    fn step_file() -> ExperimentFile {
        let text = r#"
            [run]
            sample_time_s = 0.0005
            duration_s = 0.05
            steady_state_from_s = 0.025
            [stage]
            u_max_v = 140.0
            [reference]
            kind = "step"
            to_um = 25.0
            [controller]
            kind = "pid"
            kp = 0.05
            ki = 0.01
            kd = 0.0
        "#;
        ExperimentFile::parse(text).unwrap()
    }

    fn ki_range() -> Vec<ParamRange> {
        vec![ParamRange::closed("ki", 0.001, 1.0).unwrap()]
    }

    /// An evaluator on a serial link to `emu`, one session a particle.
    fn serial_evaluator(file: &ExperimentFile, emu: &Emulator) -> StageEvaluator {
        let link: SharedLink = Arc::new(Mutex::new(SerialLink::open(&emu.path).unwrap()));
        let opts = SerialOptions::default();
        StageEvaluator::new(
            file,
            &ki_range(),
            Objective::Itae,
            Box::new(move |exp| {
                SerialStage::session(Arc::clone(&link), exp, &opts)
                    .map(|s| Box::new(s) as Box<dyn Stage>)
            }),
        )
    }

    fn emulator_of(file: &ExperimentFile) -> Emulator {
        Emulator::spawn(EmuOptions {
            stage: file.stage.clone(),
            file_ts: Some(file.run.sample_time_s),
            realtime: false,
            encoding: Encoding::F64,
            garbage_every: None,
            stay: false,
        })
    }

    /// On the sim backend the stage evaluator costs exactly what core's
    /// simulated evaluator does; through the emulator too, on one link
    /// reused for every particle.
    #[test]
    fn stage_evaluator_costs_what_the_sim_costs() {
        let file = step_file();
        let exp = Experiment::new(file.clone()).unwrap();
        let mut sim = SimEvaluator::new(exp, &ki_range(), Objective::Itae).unwrap();
        let mut on_sim = StageEvaluator::new(
            &file,
            &ki_range(),
            Objective::Itae,
            Box::new(crate::backend::sim::open),
        );
        let emu = emulator_of(&file);
        let mut on_serial = serial_evaluator(&file, &emu);
        for ki in [0.005, 0.02, 0.01] {
            let want = sim.evaluate(&[ki]).unwrap();
            assert_eq!(on_sim.evaluate(&[ki]).unwrap().to_bits(), want.to_bits());
            assert_eq!(on_serial.evaluate(&[ki]).unwrap().to_bits(), want.to_bits());
        }
        assert_eq!((on_serial.runs, on_serial.failed), (3, 0));
    }

    /// A particle whose run leaves the travel trips the device: it is
    /// refused (the swarm gives it FAIL_COST), and the next particle runs on
    /// the same link as if nothing happened.
    #[test]
    fn a_tripping_particle_is_refused_and_the_tuning_goes_on() {
        let file = step_file();
        let emu = emulator_of(&file);
        let mut e = serial_evaluator(&file, &emu);
        let calm = e.evaluate(&[0.005]).unwrap();
        match e.evaluate(&[1.0]) {
            Err(EvalError::Refused(m)) => {
                // The host's guard sees the reading first; the device trips too.
                assert!(m.contains("is outside the stage's travel"), "{m}")
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(e.evaluate(&[0.005]).unwrap().to_bits(), calm.to_bits());
        assert_eq!((e.runs, e.failed), (3, 1));
        // Through the swarm: a small one, every cost finite, the trips at FAIL_COST.
        let spec = TuneSpec {
            ranges: ki_range(),
            pso: PsoConfig {
                population: 3,
                iterations: 1,
                ..PsoConfig::default()
            },
            objective: Objective::Itae,
            start_from_file: true,
        };
        let t = tune::tune_with(&file, &spec, &mut e, &mut |_| ControlFlow::Continue(())).unwrap();
        assert!(t.best_cost < FAIL_COST);
        assert!(t.pso.history.iter().all(|c| c.is_finite()));
    }

    /// A lost link stops the tuning.
    #[test]
    fn a_lost_link_is_fatal() {
        let file = step_file();
        let emu = emulator_of(&file);
        let mut e = serial_evaluator(&file, &emu);
        e.evaluate(&[0.005]).unwrap();
        drop(emu);
        match e.evaluate(&[0.005]) {
            Err(EvalError::Fatal(m)) => assert!(m.contains("stage link"), "{m}"),
            other => panic!("{other:?}"),
        }
    }
}
