//! `piezolab._native`: piezolab's core for Python, the thin layer under the
//! `piezolab` package (`piezolab/*.py` shapes it for Python: classes,
//! numpy arrays, pandas, python-control, Dask).
//!
//! Every function forwards to core in a few lines, as `hw-bridge` and the
//! lab's wasm do: parsing and validation (`ExperimentFile`, `Experiment`),
//! runs (`runner::run`, `runner::run_untraced`), identification
//! (`ident::identify_sim`, `ident::fit_arx`), analysis
//! (`analysis::analyze`), tuning (`TuneRequest::spec`, `tune_threads`,
//! `tune_batched` with core's speculative batches) and the specs (laws,
//! fields, signals, metrics). Structured answers cross as JSON text built by
//! core's own `Serialize` (the keys of `hw-bridge … --json`), columns as
//! numpy arrays moved out of core's vectors without a copy.
//!
//! Every computation releases the GIL (`Python::detach`, its captures moved
//! or cloned: an `Experiment` is `Send`, not `Sync`) and runs under
//! `catch_unwind`: a panic in Rust becomes `piezolab.InternalError`, never an
//! abort. A core refusal becomes `piezolab.ConfigError` with its `path` and
//! the message `hw-bridge` prints after `hw-bridge: `.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, PoisonError};

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use serde::Serialize;
use serde_json::Value as Json;

use core::ops::ControlFlow;
use piezolab_core::control::signals::{self, SignalSpec};
use piezolab_core::control::{self, LawInfo};
use piezolab_core::ident::{self, Excitation, IdentReport, MeasuredData};
use piezolab_core::params::{FieldSpec, ParamSpec};
use piezolab_core::reference::ReferenceConfig;
use piezolab_core::runner::{self, RunOutput};
use piezolab_core::stage::{Preset, StageConfig};
use piezolab_core::tune::{
    self, BatchEvaluator, CostMemo, EvalError, Evaluator, Job, Objective, RangeRequest,
    SimEvaluator, TuneError, TuneRequest, TuneSpec,
};
use piezolab_core::{ConfigError, Experiment, ExperimentFile};
use piezolab_core::{experiment, reference, stage};

/// A core refusal as `piezolab.ConfigError(message, path)`.
fn refuse(py: Python<'_>, e: &ConfigError) -> PyErr {
    py.import("piezolab._errors")
        .and_then(|m| m.getattr("ConfigError"))
        .and_then(|c| c.call1((e.to_string(), e.path().to_string())))
        .map_or_else(|err| err, PyErr::from_value)
}

/// A Python exception of `piezolab._errors` named `name`, with `message`.
fn error_of(py: Python<'_>, name: &str, message: String) -> PyErr {
    py.import("piezolab._errors")
        .and_then(|m| m.getattr(name))
        .and_then(|c| c.call1((message,)))
        .map_or_else(|err| err, PyErr::from_value)
}

/// The message of a caught panic.
fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

/// Runs `f` without the GIL (other Python threads run meanwhile), a panic
/// becoming `piezolab.InternalError`.
fn compute<T: Send>(py: Python<'_>, f: impl FnOnce() -> T + Send) -> PyResult<T> {
    py.detach(|| catch_unwind(AssertUnwindSafe(f)))
        .map_err(|p| {
            error_of(
                py,
                "InternalError",
                format!("a panic in piezolab's core: {}", panic_message(&*p)),
            )
        })
}

/// JSON text of a core value (its `Serialize`: the keys of `--json`).
fn json<T: Serialize>(v: &T) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
}

/// Reads, parses and completes an experiment file's text whose folder is
/// `base`, as `hw-bridge run` loads a file: a `samples` reference given as
/// `file = "x.csv"` is read by core's one reader (`csv::read_reference`,
/// relative to `base`) into `values_um` (and `file` dropped). `format`: `"toml"`, `"json"`, or
/// None for core's rule (JSON when the text starts with `{`).
fn load_text(text: &str, format: Option<&str>, base: &Path) -> Result<ExperimentFile, ConfigError> {
    let mut file = match format {
        Some("toml") => ExperimentFile::from_toml(text)?,
        Some("json") => ExperimentFile::from_json(text)?,
        _ => ExperimentFile::parse(text)?,
    };
    if let ReferenceConfig::Samples {
        values_um,
        file: file_key @ Some(_),
    } = &mut file.reference
    {
        // The values replace the file's name: the experiment stands alone
        // (its JSON, sent to a cluster's worker, needs no CSV beside it).
        let csv = file_key.take().unwrap_or_default();
        piezolab_core::csv::load_reference_file(&csv, values_um, file.run.sample_time_s, |name| {
            let path = base.join(name);
            let shown = piezolab_core::error::echo(&path.display().to_string());
            let text = std::fs::read_to_string(&path)
                .map_err(|e| ConfigError::invalid("reference.file", format!("{shown}: {e}")))?;
            Ok((text, shown))
        })?;
    }
    Ok(file)
}

/// Sets the dotted key `path` (`controller.lambda`, `stage.disturbance.0.at_s`)
/// of the JSON tree of a file to `value`; a table or list along the way is
/// created only where the key is a table's (core then refuses unknown keys).
fn set_path(tree: &mut Json, path: &str, value: Json) -> Result<(), ConfigError> {
    let mut node = tree;
    let keys: Vec<&str> = path.split('.').collect();
    if keys.iter().any(|k| k.is_empty()) {
        return Err(ConfigError::invalid(
            piezolab_core::error::echo(path),
            "expected a dotted key such as controller.kp",
        ));
    }
    for (i, key) in keys.iter().enumerate() {
        let last = i + 1 == keys.len();
        let at = || piezolab_core::error::echo(&keys[..=i].join("."));
        node = match node {
            Json::Object(map) => {
                if last {
                    map.insert((*key).to_string(), value);
                    return Ok(());
                }
                let index_next = keys[i + 1].parse::<usize>().is_ok();
                if index_next && !map.contains_key(*key) {
                    // An absent list (an empty one is not written): no element to set.
                    return Err(ConfigError::invalid(
                        piezolab_core::error::echo(&keys[..=i + 1].join(".")),
                        "index out of range (the list has 0)",
                    ));
                }
                map.entry((*key).to_string())
                    .or_insert_with(|| Json::Object(Default::default()))
            }
            Json::Array(list) => {
                let idx: usize = key.parse().map_err(|_| {
                    ConfigError::invalid(at(), "this key is a list: expected an index 0, 1, …")
                })?;
                let len = list.len();
                let slot = list.get_mut(idx).ok_or_else(|| {
                    ConfigError::invalid(at(), format!("index out of range (the list has {len})"))
                })?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => {
                return Err(ConfigError::invalid(
                    piezolab_core::error::echo(&keys[..i].join(".")),
                    "not a table: cannot set a key inside it",
                ));
            }
        };
    }
    Ok(())
}

/// `file` with the dotted-key changes of `changes` (a JSON object), parsed
/// and validated by core again.
fn replaced(file: &ExperimentFile, changes: &str) -> Result<Experiment, ConfigError> {
    replaced_tree(&file_tree(file)?, changes)
}

/// The JSON tree of `file` (what [`replaced_tree`] changes).
fn file_tree(file: &ExperimentFile) -> Result<Json, ConfigError> {
    serde_json::from_str(&file.to_json()).map_err(|e| ConfigError::invalid("file", e.to_string()))
}

/// [`replaced`] of the file whose JSON tree is `tree` (made once for a
/// chunk of sweep points).
fn replaced_tree(tree: &Json, changes: &str) -> Result<Experiment, ConfigError> {
    let changes: serde_json::Map<String, Json> = serde_json::from_str(changes)
        .map_err(|e| ConfigError::invalid("changes", format!("not a JSON object: {e}")))?;
    let mut tree = tree.clone();
    for (k, v) in changes {
        set_path(&mut tree, &k, v)?;
    }
    // Pretty, as `to_json`: a type error's line and column name the key's line.
    let text = serde_json::to_string_pretty(&tree)
        .map_err(|e| ConfigError::invalid("file", e.to_string()))?;
    Experiment::new(ExperimentFile::from_json(&text)?)
}

/// A run's summary and, when traced, its columns named as `run --csv`
/// names them (`t_s`, `y_d_um`, `y_um`, `u_v`, `e_um`, then the law's).
type RunAnswer<'py> = (
    String,
    Option<String>,
    Option<Vec<(String, Bound<'py, PyArray1<f64>>)>>,
);

fn run_answer<'py>(py: Python<'py>, out: RunOutput, traced: bool) -> PyResult<RunAnswer<'py>> {
    let summary = json(&out.summary)?;
    let stopped = out
        .trip
        .as_ref()
        .map(|t| t.1.to_string())
        .or_else(|| out.stopped.as_ref().map(|s| s.to_string()));
    if !traced {
        return Ok((summary, stopped, None));
    }
    let tr = out.trace;
    // t = k·Ts, as the CSV writes it.
    let t: Vec<f64> = (0..tr.len()).map(|k| k as f64 * tr.ts).collect();
    let mut cols = vec![
        ("t_s".to_string(), t.into_pyarray(py)),
        ("y_d_um".to_string(), tr.y_d.into_pyarray(py)),
        ("y_um".to_string(), tr.y.into_pyarray(py)),
        ("u_v".to_string(), tr.u.into_pyarray(py)),
        ("e_um".to_string(), tr.e.into_pyarray(py)),
    ];
    for (name, c) in tr.signal_names.into_iter().zip(tr.signals) {
        cols.push((name, c.into_pyarray(py)));
    }
    Ok((summary, stopped, Some(cols)))
}

/// A chunk of sweep points' answers as columns, one entry a point: whether
/// any point ran; every figure of `run --json`'s `metrics` by key, in its
/// order (a float, an int, or NaN where the figure is null or the point was
/// refused); the digests and the warnings (`"; "`-joined) of the points
/// that ran; the refusals' paths and messages.
type PointColumns = (
    bool,
    Vec<(String, Vec<Py<PyAny>>)>,
    Vec<Option<String>>,
    Vec<Option<String>>,
    Vec<Option<String>>,
    Vec<Option<String>>,
);

/// The keys of `run --json`'s `metrics`, in the order it writes them.
fn metric_keys() -> Vec<String> {
    let text =
        serde_json::to_string(&piezolab_core::metrics::Metrics::default()).unwrap_or_default();
    let map: serde_json::Map<String, Json> = serde_json::from_str(&text).unwrap_or_default();
    // serde_json's map is sorted: the text gives the written order.
    let mut keys: Vec<String> = map.keys().cloned().collect();
    keys.sort_by_key(|k| text.find(&format!("\"{k}\":")));
    keys
}

/// [`PointColumns`] of core's answers to a chunk of points.
fn point_columns(
    py: Python<'_>,
    answers: Vec<Result<runner::Summary, ConfigError>>,
) -> PyResult<PointColumns> {
    let keys = metric_keys();
    let n = answers.len();
    let mut cols: Vec<(String, Vec<Py<PyAny>>)> = keys
        .iter()
        .map(|k| (k.clone(), Vec::with_capacity(n)))
        .collect();
    let (mut digests, mut warnings) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let (mut paths, mut errors) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut any = false;
    let nan = || pyo3::types::PyFloat::new(py, f64::NAN).into_any().unbind();
    for a in answers {
        match a {
            Ok(s) => {
                any = true;
                let m = serde_json::to_value(s.metrics)
                    .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
                for (k, col) in &mut cols {
                    // As JSON text read by Python: an integer is an int,
                    // any other number a float (the same bits), null NaN.
                    col.push(match m.get(k.as_str()) {
                        Some(Json::Number(x)) => match x.as_u64() {
                            Some(i) if !x.is_f64() => i.into_pyobject(py)?.into_any().unbind(),
                            _ => pyo3::types::PyFloat::new(py, x.as_f64().unwrap_or(f64::NAN))
                                .into_any()
                                .unbind(),
                        },
                        _ => nan(),
                    });
                }
                digests.push(Some(s.digest));
                warnings.push(Some(s.warnings.join("; ")));
                paths.push(None);
                errors.push(None);
            }
            Err(e) => {
                for (_, col) in &mut cols {
                    col.push(nan());
                }
                digests.push(None);
                warnings.push(None);
                paths.push(Some(e.path().to_string()));
                errors.push(Some(e.to_string()));
            }
        }
    }
    Ok((any, cols, digests, warnings, paths, errors))
}

/// A validated experiment (core's `Experiment`), read-only.
#[pyclass(module = "piezolab._native", frozen)]
struct NativeExperiment {
    /// Behind a lock: an `Experiment` is `Send` but not `Sync`; each run
    /// takes a copy and releases the lock (and the GIL) before running.
    exp: Mutex<Experiment>,
}

impl NativeExperiment {
    fn new(exp: Experiment) -> Self {
        Self {
            exp: Mutex::new(exp),
        }
    }

    /// The experiment, locked. A poisoned lock is taken as it is: the
    /// experiment is only ever read through it, so no panic can have left
    /// it half-changed.
    fn locked(&self) -> MutexGuard<'_, Experiment> {
        self.exp.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn get(&self) -> Experiment {
        self.locked().clone()
    }

    fn file(&self) -> ExperimentFile {
        self.locked().file().clone()
    }
}

#[pymethods]
impl NativeExperiment {
    /// Parses and validates experiment text; `format` "toml", "json" or None
    /// (JSON when the text starts with `{`); a `reference.file` is read
    /// relative to `base` (the current folder when None).
    #[staticmethod]
    #[pyo3(signature = (text, format=None, base=None))]
    fn parse(
        py: Python<'_>,
        text: &str,
        format: Option<&str>,
        base: Option<PathBuf>,
    ) -> PyResult<Self> {
        let base = base.unwrap_or_default();
        load_text(text, format, &base)
            .and_then(Experiment::new)
            .map(Self::new)
            .map_err(|e| refuse(py, &e))
    }

    /// The file as JSON (every absent key at its default).
    fn to_json(&self) -> String {
        self.file().to_json()
    }

    /// The file as TOML.
    fn to_toml(&self) -> String {
        self.file().to_toml()
    }

    /// A new experiment: this one's file with the dotted-key `changes`
    /// (a JSON object), validated.
    fn replace(&self, py: Python<'_>, changes: &str) -> PyResult<Self> {
        let file = self.file();
        let changes = changes.to_string();
        compute(py, move || replaced(&file, &changes))?
            .map(Self::new)
            .map_err(|e| refuse(py, &e))
    }

    /// Samples of the run, N = round(D/Ts).
    #[getter]
    fn samples(&self) -> usize {
        self.locked().samples()
    }

    /// Ts, s.
    #[getter]
    fn ts(&self) -> f64 {
        self.locked().ts()
    }

    /// The controller's kind.
    #[getter]
    fn controller_kind(&self) -> String {
        self.locked().controller_kind()
    }

    /// The validation's warnings: `[(code, path, message)]`.
    #[getter]
    fn warnings(&self) -> Vec<(String, String, String)> {
        self.locked()
            .warnings()
            .iter()
            .map(|w| (w.code.to_string(), w.path.to_string(), w.message.clone()))
            .collect()
    }

    /// Runs on the simulated stage: `(summary JSON, stopped reason or None,
    /// columns or None)`; `trace=False` keeps no trace (constant memory).
    fn run<'py>(&self, py: Python<'py>, trace: bool) -> PyResult<RunAnswer<'py>> {
        let x = self.get();
        let out = compute(py, move || {
            if trace {
                runner::run(&x)
            } else {
                runner::run_untraced(&x)
            }
        })?
        .map_err(|e| refuse(py, &e))?;
        run_answer(py, out, trace)
    }

    /// Runs each of `points` (JSON objects of dotted-key changes) untraced,
    /// all without the GIL, and gives the answers as columns
    /// ([`PointColumns`]): what a sweep's DataFrame is built from.
    fn run_points(&self, py: Python<'_>, points: Vec<String>) -> PyResult<PointColumns> {
        let file = self.file();
        let answers = compute(py, move || {
            let tree = file_tree(&file);
            points
                .iter()
                .map(|c| {
                    let tree = tree.as_ref().map_err(Clone::clone)?;
                    replaced_tree(tree, c)
                        .and_then(|x| runner::run_untraced(&x))
                        .map(|out| out.summary)
                })
                .collect::<Vec<_>>()
        })?;
        point_columns(py, answers)
    }
}

/// The identification's answer: report JSON, u, y, the model's simulated y.
type IdentAnswer<'py> = (
    String,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
);

fn ident_answer<'py>(
    py: Python<'py>,
    source: String,
    fit: &ident::ArxFit,
    data: MeasuredData,
) -> PyResult<IdentAnswer<'py>> {
    // The model's output from the data's first max(n, m) outputs (Fig. 2.4).
    let init = fit.model.n().max(fit.model.m()).min(data.y.len());
    let y_model = ident::simulate(&fit.model, &data.u, &data.y[..init]);
    let report = json(&IdentReport::new(source, fit, &data))?;
    Ok((
        report,
        data.u.into_pyarray(py),
        data.y.into_pyarray(py),
        y_model.into_pyarray(py),
    ))
}

/// Identifies a simulated stage (Sec. 2.3.2): the experiment's `[stage]`
/// (when `exp` is given) or a preset's, excited by random steps.
#[pyfunction]
#[pyo3(signature = (exp, preset, seed, ts, n, m, duration_s, low_v, high_v, hold_min_s, hold_max_s))]
fn identify_sim<'py>(
    py: Python<'py>,
    exp: Option<&NativeExperiment>,
    preset: Option<&str>,
    seed: u64,
    ts: Option<f64>,
    n: usize,
    m: usize,
    duration_s: f64,
    low_v: f64,
    high_v: f64,
    hold_min_s: f64,
    hold_max_s: f64,
) -> PyResult<IdentAnswer<'py>> {
    let (stage, file_ts) = match exp {
        Some(x) => {
            let f = x.file();
            (f.stage, f.run.sample_time_s)
        }
        None => {
            let p =
                Preset::parse(preset.unwrap_or("ps1h80"), "preset").map_err(|e| refuse(py, &e))?;
            let stage = StageConfig {
                preset: p,
                seed,
                ..StageConfig::default()
            };
            (stage, piezolab_core::experiment::DEFAULT_RUN.sample_time_s)
        }
    };
    let ts = ts.unwrap_or(file_ts);
    let exc = Excitation {
        low_v,
        high_v,
        hold_min_s,
        hold_max_s,
        duration_s,
        seed,
    };
    let source = format!("sim:{}", stage.preset.name());
    let (fit, data) = compute(py, move || ident::identify_sim(&stage, &exc, ts, n, m))?
        .map_err(|e| refuse(py, &e))?;
    ident_answer(py, source, &fit, data)
}

/// Identifies an ARX(n, m) model from measured `u` (V) and `y` (µm) at `ts`.
#[pyfunction]
fn identify_data<'py>(
    py: Python<'py>,
    u: PyReadonlyArray1<'py, f64>,
    y: PyReadonlyArray1<'py, f64>,
    ts: f64,
    n: usize,
    m: usize,
) -> PyResult<IdentAnswer<'py>> {
    let u: Vec<f64> = u.as_array().iter().copied().collect();
    let y: Vec<f64> = y.as_array().iter().copied().collect();
    let (fit, data) = compute(py, move || {
        piezolab_core::experiment::check_sample_time(ts)?;
        if u.len() != y.len() {
            return Err(ConfigError::invalid(
                "y",
                format!(
                    "{} values for {} values of u: give one y a u",
                    y.len(),
                    u.len()
                ),
            ));
        }
        let fit = ident::fit_arx(&u, &y, n, m)?;
        Ok((fit, MeasuredData { ts, u, y }))
    })?
    .map_err(|e| refuse(py, &e))?;
    ident_answer(py, "arrays".into(), &fit, data)
}

/// Closed-loop analysis (core's `analysis::analyze`): the report as JSON,
/// and the numerators of its three transfer functions (JSON, null for a
/// nonlinear law).
#[pyfunction]
fn analyze(
    py: Python<'_>,
    exp: &NativeExperiment,
    epsilon_um: f64,
    points: usize,
    f_min_hz: f64,
    impulse_samples: usize,
    adapted: bool,
) -> PyResult<(String, String)> {
    let x = exp.get();
    let o = piezolab_core::analysis::Options {
        epsilon_um,
        points,
        f_min_hz,
        impulse_samples,
        adapted,
    };
    let r = compute(py, move || piezolab_core::analysis::analyze(&x, &o))?
        .map_err(|e| refuse(py, &e))?;
    // The numerators of W_c, W_pin, W_pout (2.49)-(2.51), core's, over the
    // characteristic polynomial the report holds: the transfer functions.
    let numerators = r.closed_loop.as_ref().map(|cl| {
        let (wc, wpin, wpout) = cl.numerators();
        serde_json::json!({ "wc": wc, "wpin": wpin, "wpout": wpout })
    });
    Ok((json(&r)?, json(&numerators)?))
}

/// Core's checked tuning settings for `file`, as every host builds them.
fn tune_spec(
    file: &ExperimentFile,
    ranges: Option<Vec<(String, f64, f64)>>,
    objective: &str,
    population: Option<usize>,
    iterations: Option<usize>,
    seed: Option<u64>,
    start_from_file: bool,
) -> Result<TuneSpec, ConfigError> {
    let request = TuneRequest {
        population,
        iterations,
        objective: Some(Objective::parse_at(objective, "objective")?),
        seed,
        params: ranges
            .unwrap_or_default()
            .into_iter()
            .map(|(name, lo, hi)| RangeRequest { name, lo, hi })
            .collect(),
        start_from_file,
        ..TuneRequest::default()
    };
    request.spec(file)
}

/// A [`BatchEvaluator`] whose batches a Python callable answers (the
/// package sends them to a Dask cluster): `batch([(particle, params,
/// bound)]) -> [(kind, value, message)]`, kind "ok", "refused" or "fatal".
/// Positions answered before are answered from a memo, as core's threads do.
struct PyBatch {
    f: Py<PyAny>,
    width: usize,
    memo: CostMemo,
    /// The first exception the callable raised: raised again after the tuning.
    error: Option<PyErr>,
}

impl BatchEvaluator for PyBatch {
    fn width(&self) -> usize {
        self.width
    }

    fn known(&mut self, params: &[f64], bound: f64) -> Option<Result<f64, EvalError>> {
        self.memo.lookup(params, bound).map(|(a, _)| a)
    }

    fn evaluate_batch(&mut self, jobs: &[Job<'_>], out: &mut Vec<Result<f64, EvalError>>) {
        let answers = Python::attach(|py| -> PyResult<Vec<(String, f64, String)>> {
            let list: Vec<(usize, Vec<f64>, f64)> = jobs
                .iter()
                .map(|j| (j.particle, j.params.to_vec(), j.bound))
                .collect();
            self.f.bind(py).call1((list,))?.extract()
        });
        match answers {
            Ok(a) if a.len() == jobs.len() => {
                for (j, (kind, value, message)) in jobs.iter().zip(a) {
                    let answer = match kind.as_str() {
                        "ok" => Ok(value),
                        "refused" => Err(EvalError::Refused(message)),
                        _ => Err(EvalError::Fatal(message)),
                    };
                    self.memo.answer(j.params, j.bound, &answer, ());
                    out.push(answer);
                }
            }
            Ok(a) => {
                let m = format!("the batch gave {} answers for {} runs", a.len(), jobs.len());
                out.extend(jobs.iter().map(|_| Err(EvalError::Fatal(m.clone()))));
            }
            Err(e) => {
                let m = format!("the batch raised: {e}");
                self.error.get_or_insert(e);
                out.extend(jobs.iter().map(|_| Err(EvalError::Fatal(m.clone()))));
            }
        }
    }
}

/// The tuning's answer: the `Tuned` JSON (without its file), the tuned file
/// as JSON, the speculation's counts as JSON.
type TuneAnswer = (String, String, String);

/// PSO tuning (Sec. 4.4.3) on the simulated stage: on `threads` threads
/// (core's `tune_threads`), or with each batch given to `batch` (core's
/// `tune_batched`, `width` runs at once). Either way the result is the
/// sequential swarm's, bit for bit. `progress`, if given, is called with
/// each iteration's progress (JSON) and stops the swarm by returning a
/// falsy value.
#[pyfunction]
#[pyo3(signature = (exp, ranges, objective, population, iterations, seed, start_from_file, threads, batch=None, width=1, progress=None))]
fn tune_run(
    py: Python<'_>,
    exp: &NativeExperiment,
    ranges: Option<Vec<(String, f64, f64)>>,
    objective: &str,
    population: Option<usize>,
    iterations: Option<usize>,
    seed: Option<u64>,
    start_from_file: bool,
    threads: Option<usize>,
    batch: Option<Py<PyAny>>,
    width: usize,
    progress: Option<Py<PyAny>>,
) -> PyResult<TuneAnswer> {
    let file = exp.file();
    let spec = tune_spec(
        &file,
        ranges,
        objective,
        population,
        iterations,
        seed,
        start_from_file,
    )
    .map_err(|e| refuse(py, &e))?;
    let threads = threads
        .unwrap_or_else(tune::available_threads)
        .clamp(1, spec.pso.population.max(1));
    let mut pybatch = batch.map(|f| PyBatch {
        f,
        width: width.max(1),
        memo: CostMemo::new(),
        error: None,
    });
    let (result, pybatch, raised) = compute(py, move || {
        // After each iteration: `progress(progress JSON)`, falsy to stop;
        // an exception stops the swarm and is raised again afterwards.
        let mut raised: Option<PyErr> = None;
        let mut on_progress = |p: &tune::Progress| -> ControlFlow<()> {
            let Some(f) = progress.as_ref() else {
                return ControlFlow::Continue(());
            };
            Python::attach(|py| {
                let answer = json(p)
                    .and_then(|text| f.bind(py).call1((text,)))
                    .and_then(|v| v.is_truthy());
                match answer {
                    Ok(true) => ControlFlow::Continue(()),
                    Ok(false) => ControlFlow::Break(()),
                    Err(e) => {
                        raised.get_or_insert(e);
                        ControlFlow::Break(())
                    }
                }
            })
        };
        let r = match pybatch.as_mut() {
            Some(b) => tune::tune_batched(&file, &spec, b, &mut on_progress),
            None => tune::tune_threads(&file, &spec, threads, &mut on_progress),
        };
        (r, pybatch, raised)
    })?;
    if let Some(e) = pybatch.and_then(|b| b.error).or(raised) {
        return Err(e);
    }
    let (tuned, speculation) = result.map_err(|e| match e {
        TuneError::Config(c) => refuse(py, &c),
        TuneError::Evaluator(m) => error_of(py, "TuneError", format!("tuning stopped: {m}")),
    })?;
    let mut v = serde_json::to_value(&tuned)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    if let Json::Object(o) = &mut v {
        o.remove("file");
    }
    Ok((json(&v)?, tuned.file.to_json(), json(&speculation)?))
}

/// Core's simulated evaluator of a tuning (`SimEvaluator`), for a
/// cluster's worker: it answers the jobs of the driver's batches.
#[pyclass(module = "piezolab._native", frozen)]
struct NativeEvaluator {
    eval: Mutex<SimEvaluator>,
}

#[pymethods]
impl NativeEvaluator {
    /// The evaluator of `exp` for the tuning `ranges` and `objective` ask
    /// (the same checked ranges as the driver's, from the same request).
    #[new]
    fn py_new(
        py: Python<'_>,
        exp: &NativeExperiment,
        ranges: Option<Vec<(String, f64, f64)>>,
        objective: &str,
    ) -> PyResult<Self> {
        let x = exp.get();
        let spec = tune_spec(x.file(), ranges, objective, None, None, None, false)
            .map_err(|e| refuse(py, &e))?;
        let eval =
            SimEvaluator::new(x, &spec.ranges, spec.objective).map_err(|e| refuse(py, &e))?;
        Ok(Self {
            eval: Mutex::new(eval),
        })
    }

    /// Answers `jobs` `[(params, bound)]` in order, without the GIL:
    /// `[(kind, value, message)]` as the driver's batch expects.
    fn evaluate(
        &self,
        py: Python<'_>,
        jobs: Vec<(Vec<f64>, f64)>,
    ) -> PyResult<Vec<(String, f64, String)>> {
        let eval = &self.eval;
        compute(py, move || {
            let mut e = eval.lock().unwrap_or_else(PoisonError::into_inner);
            jobs.iter()
                .map(|(p, bound)| {
                    match catch_unwind(AssertUnwindSafe(|| e.evaluate_below(p, *bound))) {
                        Ok(Ok(c)) => ("ok".to_string(), c, String::new()),
                        Ok(Err(EvalError::Refused(m))) => ("refused".into(), f64::NAN, m),
                        Ok(Err(EvalError::Fatal(m))) => ("fatal".into(), f64::NAN, m),
                        Err(p) => (
                            "fatal".into(),
                            f64::NAN,
                            format!("a panic in piezolab's core: {}", panic_message(&*p)),
                        ),
                    }
                })
                .collect()
        })
    }
}

/// A law of the registry: kind, title, equations, parameter specs, signals.
#[derive(Serialize)]
struct LawView {
    kind: &'static str,
    title: &'static str,
    equations: &'static str,
    params: &'static [ParamSpec],
    signals: Vec<SignalSpec>,
}

fn law_view(l: &'static LawInfo) -> LawView {
    LawView {
        kind: l.kind,
        title: l.title,
        equations: l.equations,
        params: l.params,
        signals: l
            .signals
            .iter()
            .filter_map(|&n| signals::law_signal_spec(l, n))
            .collect(),
    }
}

/// Every law of core's registry (`control::LAWS`), as JSON.
#[pyfunction]
fn laws_json() -> PyResult<String> {
    json(
        &control::LAWS
            .iter()
            .map(|l| law_view(l))
            .collect::<Vec<_>>(),
    )
}

/// The fixed tables' field specs, as the lab's `fieldSpecs` gives them.
#[derive(Serialize)]
struct FieldSpecs {
    run: &'static [FieldSpec],
    stage: &'static [FieldSpec],
    disturbance: &'static [FieldSpec],
    reference: &'static [(&'static str, &'static [FieldSpec])],
    component: &'static [FieldSpec],
    hysteresis: Vec<(&'static str, &'static str, &'static [FieldSpec])>,
    creep: &'static [FieldSpec],
}

/// The specs of the experiment file's fixed tables (core's `*_FIELDS`, each beside its table's type).
#[pyfunction]
fn field_specs_json() -> PyResult<String> {
    json(&FieldSpecs {
        run: experiment::RUN_FIELDS,
        stage: stage::fields::STAGE_FIELDS,
        disturbance: stage::fields::DISTURBANCE_FIELDS,
        reference: reference::REFERENCE_FIELDS,
        component: reference::COMPONENT_FIELDS,
        hysteresis: stage::fields::HYSTERESIS_FIELDS
            .iter()
            .filter_map(|(k, f)| Some((k.name(), k.table()?, *f)))
            .collect(),
        creep: stage::fields::CREEP_FIELDS,
    })
}

/// The run's figures (core's `metrics::METRIC_SPECS`), as JSON.
#[pyfunction]
fn metric_specs_json() -> PyResult<String> {
    json(&piezolab_core::metrics::METRIC_SPECS)
}

/// The stage presets' names, in core's order.
#[pyfunction]
fn presets() -> Vec<&'static str> {
    Preset::ALL.iter().map(|p| p.name()).collect()
}

/// The tuning objectives' names, in core's order.
#[pyfunction]
fn objectives() -> Vec<&'static str> {
    Objective::ALL.iter().map(|o| o.name()).collect()
}

/// The default experiment (PID on the thesis's sine), as JSON.
#[pyfunction]
fn default_json() -> String {
    ExperimentFile::default().to_json()
}

/// The threads core's tuning uses by default (the machine's parallelism).
#[pyfunction]
fn available_threads() -> usize {
    tune::available_threads()
}

/// For the tests: panics in Rust without the GIL, as a defect would (the
/// caller sees `piezolab.InternalError`, the interpreter lives on).
#[pyfunction]
fn _panic_for_test(py: Python<'_>, message: String) -> PyResult<()> {
    compute(py, move || -> () { panic!("{message}") })
}

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<NativeExperiment>()?;
    m.add_class::<NativeEvaluator>()?;
    m.add_function(wrap_pyfunction!(identify_sim, m)?)?;
    m.add_function(wrap_pyfunction!(identify_data, m)?)?;
    m.add_function(wrap_pyfunction!(analyze, m)?)?;
    m.add_function(wrap_pyfunction!(tune_run, m)?)?;
    m.add_function(wrap_pyfunction!(laws_json, m)?)?;
    m.add_function(wrap_pyfunction!(field_specs_json, m)?)?;
    m.add_function(wrap_pyfunction!(metric_specs_json, m)?)?;
    m.add_function(wrap_pyfunction!(presets, m)?)?;
    m.add_function(wrap_pyfunction!(objectives, m)?)?;
    m.add_function(wrap_pyfunction!(default_json, m)?)?;
    m.add_function(wrap_pyfunction!(available_threads, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_test, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
