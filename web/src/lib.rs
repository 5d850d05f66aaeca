//! wasm-bindgen layer over piezolab-core: thin, one forward per method.
//!
//! Experiments cross as text in the experiment format (TOML or JSON, parsed
//! and printed by core), traces as `Float64Array`s filled from core's columns
//! (one copy a column, never a call per sample). A refusal crosses as a JS
//! `Error` whose message is core's one-line message and whose `path` property
//! is the key path at fault (e.g. `controller.kp`), so the lab can show it at
//! the field.
//!
//! Two modules from this one crate (docs/wasm-size.md): built with the
//! default feature `tools`, every binding below; built without it, the
//! lab's first module, which the page and its worker load at start: the
//! specs, JSON in and out, validation, runs and animated runs. The tools
//! (TOML, [`Tuner`], identification, analysis, [`bridge`], [`usb`]) are
//! only in the full module, which the lab loads on their first use. A
//! binding is in one module or both, never written twice.
//!
//! [`bridge`] carries the lab protocol (the lab ⇄ `hw-bridge serve`):
//! requests from small JS objects into frames, frames into plain JS objects,
//! every byte layout core's. [`usb`] is the same protocol's WebUSB road to
//! a board, and the board's firmware logic for the browser test's double.
//!
//! Nothing here reads a clock: the lab times runs with `performance.now` and
//! paces animated runs with `requestAnimationFrame`; core only counts samples.
#![deny(clippy::unwrap_used)]

use js_sys::{Float64Array, Object, Reflect};
use piezolab_core::control::{self, LawInfo};
use piezolab_core::error::ConfigError;
use piezolab_core::experiment::{Experiment, ExperimentFile};
use piezolab_core::params::ParamSpec;
#[cfg(feature = "tools")]
use piezolab_core::params::Params;
use piezolab_core::reference::{ReferenceConfig, SineComponent};
use piezolab_core::runner::{self, MeasuredLoop, RunOutput, Trace};
use piezolab_core::stage::{DisturbanceConfig, DisturbanceKind, HysteresisKind, Preset};
#[cfg(feature = "tools")]
use piezolab_core::tune::{self, Objective, PsoResult, SimEvaluator, Swarm, TuneRequest};
#[cfg(feature = "tools")]
use piezolab_core::{analysis, ident};
use serde::Serialize;
use wasm_bindgen::prelude::*;

#[cfg(feature = "tools")]
pub mod bridge;
pub mod panic_hook;
pub mod specs;
#[cfg(feature = "tools")]
pub mod usb;

/// A refusal as a JS `Error` carrying core's message and, as `path`, the key.
fn refuse(e: &ConfigError) -> JsValue {
    let err = js_sys::Error::new(&e.to_string());
    // Setting a property on a fresh Error object cannot fail.
    let _ = Reflect::set(&err, &"path".into(), &e.path().into());
    err.into()
}

/// Any serialisable value as a plain JS value (maps as objects, None as null).
fn to_js<T: Serialize + ?Sized>(v: &T) -> Result<JsValue, JsValue> {
    v.serialize(&serde_wasm_bindgen::Serializer::json_compatible())
        .map_err(|e| js_sys::Error::new(&e.to_string()).into())
}

/// Parses an experiment file, TOML or JSON (by the first non-blank
/// character): core's `ExperimentFile::parse`, whose one typed reader
/// serves both formats (and the board's firmware, also in this module).
#[cfg(feature = "tools")]
pub fn parse(text: &str) -> Result<ExperimentFile, ConfigError> {
    ExperimentFile::parse(text)
}

/// Parses an experiment file in the first module: JSON by core's
/// `ExperimentFile::from_json` (the same reader as the full module's
/// [`parse`] for JSON, so the same file and the same refusals). TOML, whose
/// parser is the largest single piece of the full module, is refused
/// here: the lab sends the worker and its own validation JSON only, and
/// reads TOML (files, the file box, lessons) through the full module.
#[cfg(not(feature = "tools"))]
pub fn parse(text: &str) -> Result<ExperimentFile, ConfigError> {
    if ExperimentFile::is_json(text) {
        ExperimentFile::from_json(text)
    } else {
        Err(ConfigError::Syntax {
            path: "file".into(),
            reason: "this is the lab's first module, which reads JSON only: TOML is read by the full module".into(),
        })
    }
}

/// True if this browser has WebUSB (`navigator.usb`): Chrome and Edge have
/// it, Firefox and Safari do not (the page then points to hw-bridge). In
/// the first module, as the stage panel asks it at start; the WebUSB road
/// itself is [`usb`], in the full module.
#[wasm_bindgen(js_name = usbAvailable)]
pub fn usb_available() -> bool {
    web_sys::window()
        .map(|w| {
            js_sys::Reflect::has(&w.navigator(), &"usb".into()).unwrap_or(false)
                && !w.navigator().usb().is_undefined()
        })
        .unwrap_or(false)
}

/// True in the full module (every binding), false in the lab's first
/// module: what the page and the worker check before a tool call.
#[wasm_bindgen(js_name = hasTools)]
pub fn has_tools() -> bool {
    cfg!(feature = "tools")
}

/// Parses an experiment file (TOML or JSON text) and validates it.
pub fn experiment(text: &str) -> Result<Experiment, ConfigError> {
    Experiment::new(parse(text)?)
}

/// The crate version (the lab shows it in its footer).
#[wasm_bindgen]
pub fn version() -> String {
    env!("CARGO_PKG_VERSION").into()
}

/// A law of the registry as the lab sees it.
#[derive(Serialize)]
struct LawView {
    kind: &'static str,
    title: &'static str,
    equations: &'static str,
    params: &'static [ParamSpec],
    signals: &'static [&'static str],
}

fn law_view(l: &'static LawInfo) -> LawView {
    LawView {
        kind: l.kind,
        title: l.title,
        equations: l.equations,
        params: l.params,
        signals: l.signals,
    }
}

/// The controller registry (`core::control::LAWS`): kind, title, equations,
/// parameter specs (default, range, unit, equation, doc) and signal names.
#[wasm_bindgen]
pub fn laws() -> Result<JsValue, JsValue> {
    let v: Vec<LawView> = control::LAWS.iter().map(|l| law_view(l)).collect();
    to_js(&v)
}

/// Everything else the stage and reference panels offer, from core's types:
/// presets, hysteresis models, one example of each reference kind (the
/// thesis's values) and one external force of each kind. The hysteresis
/// and creep models' tables are in [`specs::field_specs`].
#[derive(Serialize)]
struct Choices {
    presets: Vec<Preset>,
    hysteresis: Vec<HysteresisKind>,
    references: Vec<ReferenceConfig>,
    disturbances: Vec<DisturbanceConfig>,
    /// The thesis's identified model (2.2), what an identification is compared with.
    model: piezolab_core::arx::ArxModel,
}

fn force(kind: DisturbanceKind) -> DisturbanceConfig {
    DisturbanceConfig {
        kind,
        at_s: 1.0,
        amplitude_um: 0.5,
        duration_s: 0.01,
        frequency_hz: 1.0,
    }
}

/// The stage and reference choices (see [`Choices`]), as a plain object.
#[wasm_bindgen]
pub fn choices() -> Result<JsValue, JsValue> {
    let sine = |a: f64, f: f64| SineComponent {
        amplitude_um: a,
        frequency_hz: f,
        phase_rad: 0.0,
    };
    to_js(&Choices {
        presets: Preset::ALL.to_vec(),
        hysteresis: HysteresisKind::ALL.to_vec(),
        references: vec![
            ReferenceConfig::Step {
                from_um: 0.0,
                to_um: 5.0,
                at_s: 0.01,
            },
            ReferenceConfig::default(),
            ReferenceConfig::Multisine {
                offset_um: 6.0,
                component: vec![sine(2.0, 1.0), sine(1.5, 5.0), sine(0.5, 10.0)],
            },
            ReferenceConfig::Chirp {
                amplitude_um: 2.0,
                amplitude_rate_um_per_s: 1.0,
                frequency_hz: 1.0,
                frequency_rate_hz_per_s: 2.0,
                phase_rad: 0.0,
                offset_um: 6.0,
            },
            ReferenceConfig::Sawtooth {
                low_um: 2.0,
                high_um: 10.0,
                frequency_hz: 5.0,
            },
            ReferenceConfig::Triangle {
                low_um: 2.0,
                high_um: 10.0,
                frequency_hz: 5.0,
            },
            ReferenceConfig::Samples {
                values_um: Some(vec![0.0, 2.0, 4.0, 6.0]),
                file: None,
            },
        ],
        disturbances: vec![
            force(DisturbanceKind::Impulse),
            force(DisturbanceKind::Step),
            force(DisturbanceKind::Sine),
        ],
        model: piezolab_core::arx::ArxModel::thesis(),
    })
}

/// The default experiment (PID on the thesis's standard sine), as JSON text.
#[wasm_bindgen(js_name = defaultExperiment)]
pub fn default_experiment() -> String {
    ExperimentFile::default().to_json()
}

/// Parses an experiment file (TOML or JSON) and prints it as JSON (every
/// absent key at its default). Throws on a syntax, type or unknown-key error.
#[wasm_bindgen(js_name = toJson)]
pub fn to_json(text: &str) -> Result<String, JsValue> {
    Ok(parse(text).map_err(|e| refuse(&e))?.to_json())
}

/// Parses an experiment file (TOML or JSON) and prints it as TOML.
#[cfg(feature = "tools")]
#[wasm_bindgen(js_name = toToml)]
pub fn to_toml(text: &str) -> Result<String, JsValue> {
    Ok(parse(text).map_err(|e| refuse(&e))?.to_toml())
}

/// What a valid experiment is.
#[derive(Serialize)]
struct Validated {
    samples: usize,
    ts: f64,
    k_ss: usize,
    controller: String,
    warnings: Vec<WarningView>,
    /// The most samples of a run the lab keeps whole (core's
    /// `experiment::MAX_TRACE_SAMPLES`): a longer run is refused at its field.
    max_trace_samples: usize,
}

#[derive(Serialize)]
struct WarningView {
    code: &'static str,
    /// The key path the warning is about (core's `Warning::path`).
    path: &'static str,
    message: String,
}

/// Validates an experiment: `{samples, ts, k_ss, controller, warnings:
/// [{code, path, message}]}`, or throws core's refusal (with `path`).
#[wasm_bindgen]
pub fn validate(text: &str) -> Result<JsValue, JsValue> {
    let x = experiment(text).map_err(|e| refuse(&e))?;
    to_js(&Validated {
        samples: x.samples(),
        ts: x.ts(),
        k_ss: x.k_ss(),
        controller: x.controller_kind(),
        max_trace_samples: piezolab_core::experiment::MAX_TRACE_SAMPLES,
        warnings: x
            .warnings()
            .iter()
            .map(|w| WarningView {
                code: w.code,
                path: w.path,
                message: w.message.clone(),
            })
            .collect(),
    })
}

/// Rows `from..` of a trace as `{k0, ts, y_d, y, u, e, signals: {name: …}}`,
/// each column a `Float64Array` copied from core's column.
fn columns(t: &Trace, from: usize) -> Object {
    let o = Object::new();
    let col = |c: &[f64]| Float64Array::from(&c[from.min(c.len())..]);
    let set = |k: &str, v: &JsValue| {
        let _ = Reflect::set(&o, &k.into(), v);
    };
    set("k0", &(from as f64).into());
    set("ts", &t.ts.into());
    set("y_d", &col(&t.y_d));
    set("y", &col(&t.y));
    set("u", &col(&t.u));
    set("e", &col(&t.e));
    let s = Object::new();
    for (name, c) in t.signal_names.iter().zip(&t.signals) {
        let _ = Reflect::set(&s, &name.into(), &col(c));
    }
    set("signals", &s);
    o
}

/// A finished run: its summary, its trace, its CSV.
#[wasm_bindgen]
pub struct RunResult {
    out: RunOutput,
}

#[wasm_bindgen]
impl RunResult {
    /// The summary exactly as `hw-bridge run --json` prints it.
    pub fn summary(&self) -> Result<JsValue, JsValue> {
        to_js(&self.out.summary)
    }

    /// Every column (see the module doc).
    pub fn columns(&self) -> Object {
        columns(&self.out.trace, 0)
    }

    /// The trace as CSV, as `hw-bridge run --csv` writes it.
    pub fn csv(&self) -> String {
        let mut s = String::new();
        // Writing into a String cannot fail.
        let _ = self.out.trace.write_csv(&mut s);
        s
    }

    /// Rows `from..to` of the trace as CSV, the header first when `from` is
    /// 0: the slices of a long run's export, each a string of bounded
    /// length (`csv()` of 5 M rows passes a JS string's length limit).
    #[wasm_bindgen(js_name = csvRows)]
    pub fn csv_rows(&self, from: usize, to: usize) -> String {
        let mut s = String::new();
        // Writing into a String cannot fail.
        if from == 0 {
            s.push_str(&self.out.trace.csv_header());
            s.push('\n');
        }
        let _ = self.out.trace.write_csv_rows(&mut s, from, to);
        s
    }

    /// The trace digest, 16 hex digits (the determinism golden).
    pub fn digest(&self) -> String {
        self.out.summary.digest.clone()
    }

    /// Rows recorded.
    pub fn len(&self) -> usize {
        self.out.trace.len()
    }

    /// True when no row was recorded.
    #[wasm_bindgen(js_name = isEmpty)]
    pub fn is_empty(&self) -> bool {
        self.out.trace.is_empty()
    }
}

/// Runs an experiment to the end (core's `runner::run`).
#[wasm_bindgen]
pub fn run(text: &str) -> Result<RunResult, JsValue> {
    let x = experiment(text).map_err(|e| refuse(&e))?;
    let out = runner::run(&x).map_err(|e| refuse(&e))?;
    Ok(RunResult { out })
}

/// An animated run: core's closed loop stepped a chunk a frame by the lab.
#[wasm_bindgen]
pub struct Session {
    lp: MeasuredLoop,
    sent: usize,
}

#[wasm_bindgen]
impl Session {
    /// The loop of an experiment, at rest before sample 0.
    #[wasm_bindgen(constructor)]
    pub fn new(text: &str) -> Result<Session, JsValue> {
        let x = experiment(text).map_err(|e| refuse(&e))?;
        let lp = MeasuredLoop::new(&x).map_err(|e| refuse(&e))?;
        Ok(Self { lp, sent: 0 })
    }

    /// Runs up to `n` more samples; true while the run is not over.
    pub fn step(&mut self, n: usize) -> bool {
        for _ in 0..n {
            if !self.lp.step() {
                break;
            }
        }
        !self.lp.done()
    }

    /// Hits the stage now (`Stage::hit`): an output-equivalent force pulse of
    /// `amplitude_um` for `duration_s`. False if the stage cannot be hit.
    pub fn hit(&mut self, amplitude_um: f64, duration_s: f64) -> bool {
        self.lp.stage_mut().hit(amplitude_um, duration_s)
    }

    /// The next sample index.
    pub fn k(&self) -> usize {
        self.lp.k()
    }

    /// Samples of the whole run.
    pub fn len(&self) -> usize {
        self.lp.len()
    }

    /// True for a run of no sample (never).
    #[wasm_bindgen(js_name = isEmpty)]
    pub fn is_empty(&self) -> bool {
        self.lp.is_empty()
    }

    /// True once every sample ran (or the stage stopped the run).
    pub fn done(&self) -> bool {
        self.lp.done()
    }

    /// The rows recorded since the last call (`k0` is the first one's index).
    pub fn take(&mut self) -> Object {
        let o = columns(self.lp.trace(), self.sent);
        self.sent = self.lp.trace().len();
        o
    }

    /// Ends the session: summary and trace of what ran.
    pub fn finish(self) -> RunResult {
        RunResult {
            out: self.lp.finish(),
        }
    }
}

/// PSO tuning (Sec. 4.4.3) of an experiment's controller on its simulated
/// stage, one iteration a call, so the worker can report progress and see a
/// cancel between iterations.
#[cfg(feature = "tools")]
#[wasm_bindgen]
pub struct Tuner {
    file: ExperimentFile,
    swarm: Swarm,
    eval: SimEvaluator,
    objective: Objective,
}

#[cfg(feature = "tools")]
#[wasm_bindgen]
impl Tuner {
    /// A swarm of `population` particles for `iterations` iterations
    /// minimising `objective` (`itae`, `rmste` or `maxte`). `ranges`:
    /// `[[name, lo, hi], …]`, or null for core's default ranges (the safe
    /// zone (4.33)–(4.37) for PID and fractional PID).
    #[wasm_bindgen(constructor)]
    pub fn new(
        text: &str,
        population: usize,
        iterations: usize,
        objective: &str,
        seed: u32,
        ranges: JsValue,
    ) -> Result<Tuner, JsValue> {
        let x = experiment(text).map_err(|e| refuse(&e))?;
        // Core's request, as `hw-bridge tune` and the hub build it: the
        // ranges, the objective and the swarm checked and worded by core.
        let params = if ranges.is_null() || ranges.is_undefined() {
            Vec::new()
        } else {
            let rs: Vec<(String, f64, f64)> = serde_wasm_bindgen::from_value(ranges)
                .map_err(|e| js_sys::Error::new(&format!("ranges: {e}")))?;
            rs.into_iter()
                .map(|(name, lo, hi)| tune::RangeRequest { name, lo, hi })
                .collect()
        };
        let request = TuneRequest {
            population: Some(population),
            iterations: Some(iterations),
            objective: Some(Objective::parse(objective).map_err(|e| refuse(&e))?),
            seed: Some(u64::from(seed)),
            params,
            ..TuneRequest::default()
        };
        let spec = request.spec(x.file()).map_err(|e| refuse(&e))?;
        let objective = spec.objective;
        let file = x.file().clone();
        let eval = SimEvaluator::new(x, &spec.ranges, objective).map_err(|e| refuse(&e))?;
        let swarm = Swarm::new(spec.ranges, spec.pso, None).map_err(|e| refuse(&e))?;
        Ok(Self {
            file,
            swarm,
            eval,
            objective,
        })
    }

    /// The ranges searched: `[{name, min, max}]`.
    pub fn ranges(&self) -> Result<JsValue, JsValue> {
        to_js(self.swarm.ranges())
    }

    /// True once every iteration ran.
    pub fn done(&self) -> bool {
        self.swarm.done()
    }

    /// The next iteration (the first call: the initial evaluation);
    /// `{iteration, iterations, evaluations, best_cost, best}`.
    pub fn step(&mut self) -> Result<JsValue, JsValue> {
        let p = self
            .swarm
            .step(&mut self.eval)
            .map_err(|e| JsValue::from(js_sys::Error::new(&e.to_string())))?;
        to_js(&p)
    }

    /// The best so far: `{objective, best: {name: value}, best_cost, pso:
    /// {history, best_history, evaluations, stopped, …}, file}` where `file`
    /// is the experiment (JSON text) with the best values written in.
    pub fn result(&self, stopped: bool) -> Result<JsValue, JsValue> {
        let r = self.swarm.result(stopped);
        let ranges = self.swarm.ranges();
        let tuned = tune::apply(&self.file, ranges, &r.best).map_err(|e| refuse(&e))?;
        let best: Params = ranges
            .iter()
            .filter_map(|g| Some((g.name.clone(), tuned.controller.get(&g.name)?.clone())))
            .collect();
        #[derive(Serialize)]
        struct Out<'a> {
            objective: &'static str,
            best: Params,
            best_cost: f64,
            pso: &'a PsoResult,
            file: String,
        }
        to_js(&Out {
            objective: self.objective.name(),
            best,
            best_cost: r.best_cost,
            pso: &r,
            file: tuned.to_json(),
        })
    }
}

/// An identified model with its data, as the lab plots it (Fig. 2.4):
/// core's [`ident::IdentReport`], the keys `hw-bridge identify --json`
/// prints, plus the columns `u`, `y` and `y_model` (typed arrays).
#[cfg(feature = "tools")]
fn ident_view(
    source: String,
    fit: &ident::ArxFit,
    data: &ident::MeasuredData,
) -> Result<JsValue, JsValue> {
    let init = fit.model.n().max(fit.model.m()).min(data.y.len());
    let y_model = ident::simulate(&fit.model, &data.u, &data.y[..init]);
    let o = to_js(&ident::IdentReport::new(source, fit, data))?;
    for (k, c) in [("u", &data.u), ("y", &data.y), ("y_model", &y_model)] {
        let _ = Reflect::set(&o, &k.into(), &Float64Array::from(&c[..]));
    }
    Ok(o)
}

/// Identifies the experiment's simulated stage (Sec. 2.3.2): random steps
/// of `low_v`..`high_v` for `duration_s`, then least squares of orders
/// (n, m). `{source: "sim:<preset>", order, sample_time_s, model: {a, b},
/// fit_pct, …, poles, stable, u, y, y_model}` (see [`ident::IdentReport`]).
#[cfg(feature = "tools")]
#[wasm_bindgen]
pub fn identify(
    text: &str,
    n: usize,
    m: usize,
    low_v: f64,
    high_v: f64,
    duration_s: f64,
    seed: u32,
) -> Result<JsValue, JsValue> {
    let file = parse(text).map_err(|e| refuse(&e))?;
    let exc = ident::Excitation {
        low_v,
        high_v,
        duration_s,
        seed: u64::from(seed),
        ..ident::Excitation::default()
    };
    let (fit, data) = ident::identify_sim(&file.stage, &exc, file.run.sample_time_s, n, m)
        .map_err(|e| refuse(&e))?;
    ident_view(format!("sim:{}", file.stage.preset.name()), &fit, &data)
}

/// Identifies a model of orders (n, m) from measured data: a CSV with the
/// columns `t_s,u_v,y_um`. Same answer as [`identify`].
#[cfg(feature = "tools")]
#[wasm_bindgen(js_name = identifyCsv)]
pub fn identify_csv(csv: &str, n: usize, m: usize) -> Result<JsValue, JsValue> {
    let data = ident::parse_csv(csv).map_err(|e| refuse(&e))?;
    let fit = ident::fit_arx(&data.u, &data.y, n, m).map_err(|e| refuse(&e))?;
    ident_view("csv".into(), &fit, &data)
}

/// Reads a reference CSV for a `samples` reference by core's one reader
/// (`csv::read_reference`, the rules `hw-bridge run` applies to
/// `reference.file`): one column of y_d (µm), or `t_s,y_d_um` stepping by
/// the run's sample time `ts_s`; a byte-order mark, CRLF, `;` or tab
/// separators, a header or none. The values, or core's refusal (`path`
/// `reference.file`) naming `name` (the file's name, "" for none) and the line.
#[cfg(feature = "tools")]
#[wasm_bindgen(js_name = referenceCsv)]
pub fn reference_csv(text: &str, ts_s: f64, name: &str) -> Result<Float64Array, JsValue> {
    let v = piezolab_core::csv::read_reference(text, ts_s)
        .map_err(|e| refuse(&e.into_reference(name)))?;
    Ok(Float64Array::from(&v[..]))
}

/// Closed-loop analysis of the experiment's controller on its nominal model
/// (core's `analysis::analyze`): poles, stability, W_c, W_pin, W_pout over a
/// frequency grid, error dynamics, and Theorems 3.1 and 3.3's numbers.
/// `epsilon_um`: the bound ε (3.6) on the disturbance-estimate error.
#[cfg(feature = "tools")]
#[wasm_bindgen]
pub fn analyze(text: &str, epsilon_um: f64) -> Result<JsValue, JsValue> {
    let x = experiment(text).map_err(|e| refuse(&e))?;
    let o = analysis::Options {
        epsilon_um,
        ..analysis::Options::default()
    };
    to_js(&analysis::analyze(&x, &o).map_err(|e| refuse(&e))?)
}

/// Drives the experiment's stage open loop with the input `u` (V, one value
/// a sample, clamped to the stage's actuator range as the runner clamps) and
/// returns what its sensor reads, y_k before u_k is written as in the loop:
/// the u–y loops of Fig. 1.2 without a controller in the way.
#[cfg(feature = "tools")]
#[wasm_bindgen(js_name = driveOpenLoop)]
pub fn drive_open_loop(text: &str, u: &[f64]) -> Result<Float64Array, JsValue> {
    let file = parse(text).map_err(|e| refuse(&e))?;
    let mut st =
        piezolab_core::stage::build(&file.stage, file.run.sample_time_s).map_err(|e| refuse(&e))?;
    let mut u = u.to_vec();
    let y = piezolab_core::stage::drive_open_loop(&mut *st, &mut u)
        .map_err(|e| JsValue::from(js_sys::Error::new(&e.to_string())))?;
    Ok(Float64Array::from(&y[..]))
}

/// Items helpers share with the tests (native and wasm).
pub mod testing {
    use super::*;

    /// Runs an experiment text natively through the same path as [`run`] and
    /// returns its digest.
    pub fn digest(text: &str) -> Result<String, ConfigError> {
        Ok(runner::run(&experiment(text)?)?.summary.digest)
    }

    /// The digest of the same experiment stepped in chunks of `chunk`
    /// samples, as the lab's animated runs do.
    pub fn digest_stepped(text: &str, chunk: usize) -> Result<String, ConfigError> {
        let mut lp = MeasuredLoop::new(&experiment(text)?)?;
        'outer: loop {
            for _ in 0..chunk {
                if !lp.step() {
                    break 'outer;
                }
            }
        }
        Ok(lp.finish().summary.digest)
    }
}

/// The CSV of a stage run's telemetry as it reached the page (core's trace
/// CSV, the format of `hw-bridge run --csv`): `columns` as `RunStarted`
/// named them (`y_d_um, y_um, u_v, e_um`, then the law's signals),
/// `values` row-major from sample 0. What a page keeps of a run whose
/// stage went away mid-run (a board unplugged).
#[cfg(feature = "tools")]
#[wasm_bindgen(js_name = telemetryCsv)]
pub fn telemetry_csv(ts_s: f64, columns: Vec<String>, values: &[f64]) -> Result<String, JsValue> {
    const BASE: [&str; 4] = runner::BASE_COLUMNS;
    if columns.len() < BASE.len() || columns[..BASE.len()] != BASE {
        let want = BASE.join(", ");
        return Err(
            js_sys::Error::new(&format!("telemetry columns must start with {want}")).into(),
        );
    }
    let c = columns.len();
    let names: Vec<&str> = columns[BASE.len()..].iter().map(String::as_str).collect();
    let rows = values.len() / c;
    let mut trace = Trace::with_capacity(ts_s, rows, &names);
    for (k, row) in values.chunks_exact(c).enumerate() {
        runner::Sink::push(
            &mut trace,
            &runner::Row {
                k,
                phase: runner::Phase::Run,
                y_d: row[0],
                y: row[1],
                u: row[2],
                e: row[3],
                signals: &row[4..],
            },
        );
    }
    let mut out = String::new();
    trace
        .write_csv(&mut out)
        .map_err(|_| js_sys::Error::new("the CSV could not be written"))?;
    Ok(out)
}
