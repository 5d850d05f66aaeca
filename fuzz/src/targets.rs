//! One case of each subcommand, in-process: the library functions that
//! `hw-bridge run`, `identify --csv`, `tune`, `analyze` and `autotune` call,
//! on a generated or mutated input. Each returns the JSON the subcommand
//! would print, or its error.

use std::path::{Path, PathBuf};

use piezolab_core::control::LAWS;
use piezolab_core::params::{Bound, ParamKind};
use piezolab_core::runner::MeasuredLoop;
use piezolab_core::{Experiment, ExperimentFile};
use piezolab_hw_bridge::analyze::{self, AnalyzeArgs};
use piezolab_hw_bridge::autotune::{self, AutotuneArgs};
use piezolab_hw_bridge::backend::BackendSpec;
use piezolab_hw_bridge::tune::{self, TuneArgs};
use piezolab_hw_bridge::{BridgeError, identify, run};

use crate::rng::Rng;

/// The samples a fuzzed `run` steps at most: the whole path (parse,
/// validate, build, run, summary) in bounded time; validation still sees
/// the file's full duration.
pub const RUN_SAMPLES: usize = 400;

/// The longest tuning run of a fuzzed `tune` or `autotune`, s: a longer
/// `run.duration_s` is cut to it after parsing (every particle is a run).
pub const TUNE_DURATION_S: f64 = 0.02;

/// A subcommand under test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// `hw-bridge run FILE --json`.
    Run,
    /// `hw-bridge identify --csv FILE --json`.
    Identify,
    /// `hw-bridge tune FILE --json`.
    Tune,
    /// `hw-bridge analyze FILE --json`.
    Analyze,
    /// `hw-bridge autotune --json`.
    Autotune,
}

impl Target {
    /// Every target.
    pub const ALL: [Target; 5] = [
        Target::Run,
        Target::Identify,
        Target::Tune,
        Target::Analyze,
        Target::Autotune,
    ];

    /// The subcommand's name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Run => "run",
            Self::Identify => "identify",
            Self::Tune => "tune",
            Self::Analyze => "analyze",
            Self::Autotune => "autotune",
        }
    }

    /// The target of that name.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == s)
    }

    /// The time bound of one case, s: generous (a loaded machine, a debug
    /// build), far below what the unbounded inputs of issue 13 took.
    pub fn time_bound_s(self) -> f64 {
        match self {
            Self::Run | Self::Identify | Self::Analyze => 5.0,
            Self::Tune | Self::Autotune => 30.0,
        }
    }
}

/// The most bytes one case may hold at its peak (256 MiB).
pub const MEMORY_BOUND: usize = 256 << 20;

/// The folder of files a `reference.file` may name (generate::REFERENCE_FILES):
/// CSVs that are good, with a BOM, empty; a FIFO; a folder; a missing one.
pub struct Files {
    /// The folder.
    pub dir: PathBuf,
}

impl Files {
    /// Lays the files out in a fresh folder under the system's temp folder.
    pub fn new() -> std::io::Result<Self> {
        let dir = std::env::temp_dir().join(format!("piezolab-fuzz-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("folder"))?;
        std::fs::write(dir.join("good.csv"), "y_d_um\n1\n2.5\n3\n")?;
        std::fs::write(dir.join("two.csv"), "t_s,y_d_um\n0,1\n0.0005,2\n0.001,3\n")?;
        std::fs::write(dir.join("bom.csv"), "\u{feff}1.0\n2.0\n")?;
        std::fs::write(dir.join("empty.csv"), "")?;
        nix::unistd::mkfifo(&dir.join("fifo.csv"), nix::sys::stat::Mode::S_IRWXU)
            .map_err(std::io::Error::from)?;
        Ok(Self { dir })
    }
}

impl Drop for Files {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn json<T: serde::Serialize>(v: &T) -> Result<String, BridgeError> {
    serde_json::to_string(v).map_err(|e| BridgeError::Other(e.to_string()))
}

/// `run`: load (with `reference.file` under `base`), validate, build, step
/// at most [`RUN_SAMPLES`], the summary as JSON.
pub fn run_case(text: &str, base: &Path) -> Result<String, BridgeError> {
    let file = run::load_text(text, base)?;
    let exp = Experiment::new(file)?;
    let mut lp = MeasuredLoop::untraced(&exp)?;
    for _ in 0..RUN_SAMPLES {
        if !lp.step() {
            break;
        }
    }
    json(&lp.finish().summary)
}

/// `identify --csv`: the CSV text, orders n, m.
pub fn identify_case(text: &str, n: usize, m: usize) -> Result<String, BridgeError> {
    let (fit, data) = identify::fit_csv(text, "fuzz.csv", n, m)?;
    json(&piezolab_core::ident::IdentReport::new(
        "csv:fuzz.csv",
        &fit,
        &data,
    ))
}

/// Cuts a loaded file's run to [`TUNE_DURATION_S`] (a tuning runs it once a
/// particle).
fn shorten(file: &mut ExperimentFile) {
    let r = &mut file.run;
    if r.duration_s.is_finite() && r.duration_s > TUNE_DURATION_S {
        r.duration_s = TUNE_DURATION_S;
        if r.steady_state_from_s.is_finite() {
            r.steady_state_from_s = r.steady_state_from_s.min(TUNE_DURATION_S / 2.0);
        }
    }
}

/// The arguments of one fuzzed `tune`: a tiny swarm, now and then explicit
/// `--param` ranges (from the law's ParamSpecs, sometimes bad) and bad
/// swarm settings.
pub fn tune_args(r: &mut Rng, file: &ExperimentFile) -> TuneArgs {
    let mut params = Vec::new();
    if r.chance(0.3) {
        let kind = match file.controller.get("kind") {
            Some(piezolab_core::params::Value::Str(k)) => k.clone(),
            _ => String::new(),
        };
        if let Some(info) = LAWS.iter().find(|l| l.kind == kind) {
            for spec in info.params {
                if let ParamKind::Real { default, min, max } = spec.kind
                    && r.chance(0.5)
                {
                    let lo = match min {
                        Bound::Open(x) | Bound::Closed(x) => x,
                        Bound::None => default - 1.0,
                    };
                    let hi = match max {
                        Bound::Open(x) | Bound::Closed(x) => x,
                        Bound::None => default * 4.0 + 1.0,
                    };
                    let (a, b) = if r.chance(0.9) {
                        (r.range(lo, default), r.range(default, hi))
                    } else {
                        (hi, lo)
                    };
                    params.push(format!("{}={a}:{b}", spec.name));
                }
            }
        }
        if r.chance(0.1) {
            params.push(r.pick(&["x=1:2", "kp", "kp=1:", "kp=nan:1"]).to_string());
        }
    }
    TuneArgs {
        file: PathBuf::from("fuzz.toml"),
        json: true,
        population: *r.pick(&[1, 2, 3, 0]),
        iterations: *r.pick(&[1, 2, 1, 0]),
        objective: r.pick(&["itae", "rmste", "maxte", "x"]).to_string(),
        // One thread or two (the same result), without a draw: the cases'
        // random stream stays as it was.
        threads: Some(1 + params.len() % 2),
        params,
        seed: r.below(1000) as u64,
        c1: *r.pick(&[1.5, 1.5, 1.5, -1.0, f64::NAN]),
        c2: 1.5,
        from_file: r.chance(0.5),
        out: None,
        backend: BackendSpec::Sim,
    }
}

/// `tune` on the simulated stage, quietly. The error says whether the
/// tuning refused a value it chose itself (`Err(Err(..))`): a file that is
/// valid, tuned over the default ranges, must never be refused over one of
/// its controller's values.
pub fn tune_case(
    text: &str,
    base: &Path,
    r: &mut Rng,
) -> Result<Result<String, BridgeError>, String> {
    let mut file = match run::load_text(text, base) {
        Ok(f) => f,
        Err(e) => return Ok(Err(e)),
    };
    shorten(&mut file);
    let args = tune_args(r, &file);
    let valid = Experiment::new(file.clone()).is_ok();
    let out = tune::tune_sim(&args, &file, &mut |_| core::ops::ControlFlow::Continue(()));
    if let Err(BridgeError::Config(e)) = &out
        && valid
        && args.params.is_empty()
        && args.population > 0
        && args.iterations > 0
        && args.c1.is_finite()
        && ["itae", "rmste", "maxte"].contains(&args.objective.as_str())
        && e.path().starts_with("controller.")
    {
        return Err(format!("tune refused a value of its own search: {e}"));
    }
    Ok(out.and_then(|t| json(&t)))
}

/// `analyze`: the file, with random options (grid, ε, impulse length,
/// adapted, the pseudo MPC pole design).
pub fn analyze_case(text: &str, base: &Path, r: &mut Rng) -> Result<String, BridgeError> {
    let mut file = run::load_text(text, base)?;
    let adapted = r.chance(0.2);
    if adapted {
        // --adapted runs the file once.
        shorten(&mut file);
    }
    let design = r.chance(0.15);
    let args = AnalyzeArgs {
        file: PathBuf::from("fuzz.toml"),
        json: true,
        epsilon: *r.pick(&[0.0, 0.0, 0.01, -1.0, f64::INFINITY]),
        points: *r.pick(&[200, 50, 1, 0, 5000]),
        f_min: *r.pick(&[1.0, 1.0, 0.1, 0.0, 1e6]),
        impulse: *r.pick(&[200, 200, 0, 1, 2000]),
        adapted,
        settling_s: design.then(|| *r.pick(&[0.005, 0.02, 0.0, 1e9])),
        damping: design.then(|| *r.pick(&[0.7, 1.0, 0.0, 5.0])),
        out: None,
    };
    json(&analyze::analyze_report(&args, file)?)
}

/// `autotune`: a law, a stage, a tiny identification and swarm, and now and
/// then a base experiment file.
pub fn autotune_case(text: &str, base: &Path, r: &mut Rng) -> Result<String, BridgeError> {
    let file = if r.chance(0.5) {
        let mut f = run::load_text(text, base)?;
        shorten(&mut f);
        Some(f)
    } else {
        None
    };
    let mut kinds: Vec<&str> = LAWS.iter().map(|l| l.kind).collect();
    kinds.push("nope");
    let args = AutotuneArgs {
        sim: r
            .pick(&[None, Some("ps1h80"), Some("nominal"), Some("x")])
            .map(String::from),
        law: r.pick(&kinds).to_string(),
        file: None,
        order: r
            .pick(&["2,2", "2,2", "1,1", "3,2", "9,9", "2"])
            .to_string(),
        ident_duration: *r.pick(&[0.1, 0.25, 0.05, 0.0, f64::NAN]),
        duration: Some(*r.pick(&[TUNE_DURATION_S, 0.01, 0.005])),
        population: *r.pick(&[1, 2, 0]),
        iterations: *r.pick(&[1, 1, 2]),
        objective: r.pick(&["itae", "rmste", "maxte"]).to_string(),
        seed: r.below(1000) as u64,
        json: true,
        out: None,
    };
    json(&autotune::autotune_report(&args, file, &mut |_| {
        core::ops::ControlFlow::Continue(())
    })?)
}
