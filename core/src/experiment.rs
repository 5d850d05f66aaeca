//! The experiment file: one stage + one reference + one controller + run
//! settings (`docs/experiment-format.md`, the public contract). TOML and JSON
//! are two spellings of one schema.

use alloc::string::{String, ToString};
use alloc::vec::Vec;

use alloc::boxed::Box;
use serde::{Deserialize, Serialize};

use crate::control::{self, BuildContext, Built};
use crate::error::{ConfigError, Warning};
use crate::params::{Bound, FieldSpec, ParamSpec, Params, Value, format_range, in_range};
use crate::reference::ReferenceConfig;
use crate::stage::{self, SimPlan, Stage, StageConfig, StageInfo};

/// The most samples one run may have: one hour at 20 kHz. A run streams in
/// constant memory (`runner::ClosedLoop`), so only its time is bounded;
/// keeping the whole trace in memory is bounded by [`MAX_TRACE_SAMPLES`].
pub const MAX_SAMPLES: usize = 72_000_000;

/// The most samples of a run whose whole trace is kept in memory (the lab,
/// `identify`; the trace is reserved up front: 10 M samples ≈ 400 MB of
/// columns). `hw-bridge run --json`, `--csv` and `--record-dir` stream
/// instead and take any run up to [`MAX_SAMPLES`].
pub const MAX_TRACE_SAMPLES: usize = 10_000_000;

/// The largest |y_d| a reference may ask for, µm (one metre, orders of
/// magnitude past any piezo stage's travel). The bound keeps every metric
/// finite: e² summed over [`MAX_SAMPLES`] stays below 1e21 and the ITAE
/// (4.25) below D²·max|e| ≈ 1e15 µm·s², where a reference of 1e154 µm
/// overflowed them. A reference past the stage's travel but within this
/// bound runs, with a warning.
pub const MAX_REFERENCE_UM: f64 = 1e6;

/// The largest |y_d| of `r` over a run of `duration_s`, µm, with the key
/// that sets it (a bound, reached or not: amplitudes add up).
fn reference_peak(r: &ReferenceConfig, duration_s: f64) -> (f64, String) {
    let key = |k: &str| alloc::format!("reference.{k}");
    match r {
        ReferenceConfig::Step { from_um, to_um, .. } => {
            if from_um.abs() > to_um.abs() {
                (from_um.abs(), key("from_um"))
            } else {
                (to_um.abs(), key("to_um"))
            }
        }
        ReferenceConfig::Sine {
            amplitude_um,
            offset_um,
            ..
        } => (
            amplitude_um.abs() + offset_um.abs(),
            key(if amplitude_um.abs() >= offset_um.abs() {
                "amplitude_um"
            } else {
                "offset_um"
            }),
        ),
        ReferenceConfig::Multisine {
            offset_um,
            component,
        } => {
            let sum: f64 = component.iter().map(|c| c.amplitude_um.abs()).sum();
            (
                offset_um.abs() + sum,
                key(if sum >= offset_um.abs() {
                    "component"
                } else {
                    "offset_um"
                }),
            )
        }
        ReferenceConfig::Chirp {
            amplitude_um,
            amplitude_rate_um_per_s,
            offset_um,
            ..
        } => {
            let grown = (amplitude_um + amplitude_rate_um_per_s * duration_s).abs();
            let amp = amplitude_um.abs().max(grown);
            let k = if offset_um.abs() > amp {
                "offset_um"
            } else if grown > amplitude_um.abs() {
                "amplitude_rate_um_per_s"
            } else {
                "amplitude_um"
            };
            (amp + offset_um.abs(), key(k))
        }
        ReferenceConfig::Sawtooth {
            low_um, high_um, ..
        }
        | ReferenceConfig::Triangle {
            low_um, high_um, ..
        } => {
            if low_um.abs() > high_um.abs() {
                (low_um.abs(), key("low_um"))
            } else {
                (high_um.abs(), key("high_um"))
            }
        }
        ReferenceConfig::Samples { values_um, .. } => {
            let v = values_um.as_deref().unwrap_or(&[]);
            match v
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
            {
                Some((i, x)) => (x.abs(), alloc::format!("reference.values_um[{i}]")),
                None => (0.0, key("values_um")),
            }
        }
    }
}

/// The highest frequency a reference may ask for, Hz: the Nyquist frequency
/// of the fastest sample time (1 µs), and far past it the phase 2πft of
/// the sine overflows (a frequency of 1e308 Hz gave y_d = NaN).
pub const MAX_REFERENCE_HZ: f64 = 5e5;

/// The highest frequency of `r` over a run of `duration_s`, Hz, with its key.
fn reference_top_hz(r: &ReferenceConfig, duration_s: f64) -> Option<(f64, String)> {
    let key = |k: &str| alloc::format!("reference.{k}");
    match r {
        ReferenceConfig::Sine { frequency_hz, .. }
        | ReferenceConfig::Sawtooth { frequency_hz, .. }
        | ReferenceConfig::Triangle { frequency_hz, .. } => {
            Some((frequency_hz.abs(), key("frequency_hz")))
        }
        ReferenceConfig::Chirp {
            frequency_hz,
            frequency_rate_hz_per_s,
            ..
        } => {
            let end = (frequency_hz + frequency_rate_hz_per_s * duration_s).abs();
            if end > frequency_hz.abs() {
                Some((end, key("frequency_rate_hz_per_s")))
            } else {
                Some((frequency_hz.abs(), key("frequency_hz")))
            }
        }
        ReferenceConfig::Multisine { component, .. } => component
            .iter()
            .enumerate()
            .map(|(i, c)| {
                (
                    c.frequency_hz.abs(),
                    alloc::format!("reference.component[{i}].frequency_hz"),
                )
            })
            .max_by(|a, b| a.0.total_cmp(&b.0)),
        _ => None,
    }
}

/// The codes of the warnings [`Experiment::new`] gives about the reference
/// (a run reports them in its summary, as the law's own).
pub const REFERENCE_WARNINGS: [&str; 2] =
    ["reference-outside-travel", "reference-shorter-than-run"];

/// The range of the sample time Ts, s (closed): 1 µs (1 MHz) to 1 s.
pub const SAMPLE_TIME_RANGE_S: (f64, f64) = (1e-6, 1.0);

/// Refuses a sample time outside [`SAMPLE_TIME_RANGE_S`], at
/// `run.sample_time_s`: the one check of Ts, for a run and for an
/// identification alike.
pub fn check_sample_time(ts: f64) -> Result<(), ConfigError> {
    let (lo, hi) = SAMPLE_TIME_RANGE_S;
    if ts.is_finite() && (lo..=hi).contains(&ts) {
        return Ok(());
    }
    Err(ConfigError::OutOfRange {
        path: "run.sample_time_s".into(),
        value: ts,
        range: alloc::format!("[{lo:e}, {hi}]"),
        equation: "",
    })
}

/// The `[run]` table's defaults, the thesis's: Ts = 0.5 ms, a 2 s run, the
/// steady state from 0.5 s (its field specs, [`RUN_FIELDS`], state
/// these same values).
pub const DEFAULT_RUN: RunConfig = RunConfig {
    sample_time_s: 0.0005,
    duration_s: 2.0,
    steady_state_from_s: 0.5,
};

/// The `[run]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Ts, s; the thesis's 0.5 ms (2 kHz).
    pub sample_time_s: f64,
    /// Duration D, s; the run has round(D/Ts) samples.
    pub duration_s: f64,
    /// k_ss·Ts of the RMSTE (2.95): the `_ss` metrics start here, s.
    pub steady_state_from_s: f64,
}

impl Default for RunConfig {
    fn default() -> Self {
        DEFAULT_RUN
    }
}

/// `run.duration_s`: its range is the one `Experiment::new` applies.
const RUN_DURATION: FieldSpec = FieldSpec::given(ParamSpec::real(
    "duration_s",
    "D",
    DEFAULT_RUN.duration_s,
    Bound::Open(0.0),
    Bound::None,
    "s",
    "",
    "duration of the run: round(D/Ts) samples, at most 72,000,000 (experiment::MAX_SAMPLES)",
));

/// `run.sample_time_s`, in [`SAMPLE_TIME_RANGE_S`] ([`check_sample_time`]).
const RUN_SAMPLE_TIME: FieldSpec = FieldSpec::given(ParamSpec::real(
    "sample_time_s",
    "T_s",
    DEFAULT_RUN.sample_time_s,
    Bound::Closed(SAMPLE_TIME_RANGE_S.0),
    Bound::Closed(SAMPLE_TIME_RANGE_S.1),
    "s",
    "",
    "sample time; the thesis's 0.5 ms (2 kHz)",
));

/// `run.steady_state_from_s`: its lower bound is the one `Experiment::new`
/// applies, with `duration_s` above.
const RUN_STEADY_STATE: FieldSpec = FieldSpec::given(ParamSpec::real(
    "steady_state_from_s",
    "k_ss·T_s",
    DEFAULT_RUN.steady_state_from_s,
    Bound::Closed(0.0),
    Bound::None,
    "s",
    "(2.95)",
    "where the steady-state metrics (RMSTE (2.95), MAXTE) start; below duration_s",
));

/// The keys of `[run]` (`experiment::RunConfig`), in the order the lab shows
/// them: the schema `Experiment::new` checks the table against (each key
/// alone; the rules between keys are in the docs).
pub static RUN_FIELDS: &[FieldSpec] = &[RUN_DURATION, RUN_SAMPLE_TIME, RUN_STEADY_STATE];

crate::params::keys_are_fields! {
    RUN_FIELDS, RunConfig {
        sample_time_s, duration_s, steady_state_from_s,
    }
}

fn default_controller() -> Params {
    let mut p = Params::new();
    p.insert("kind".to_string(), Value::Str("pid".to_string()));
    p
}

/// An experiment file as written (every absent key at its default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentFile {
    /// Run settings.
    #[serde(default)]
    pub run: RunConfig,
    /// The stage.
    #[serde(default)]
    pub stage: StageConfig,
    /// The desired output.
    #[serde(default)]
    pub reference: ReferenceConfig,
    /// The controller: `kind` plus the law's parameters.
    #[serde(default = "default_controller")]
    pub controller: Params,
}

impl Default for ExperimentFile {
    fn default() -> Self {
        Self {
            run: RunConfig::default(),
            stage: StageConfig::default(),
            reference: ReferenceConfig::default(),
            controller: default_controller(),
        }
    }
}

/// A validated experiment: every value checked once, into parts that hold
/// only valid values: the run settings as `ts`, `samples` and `k_ss`, the
/// simulated stage built at rest ([`SimPlan`]) and the law built for its
/// actuator range ([`Built`]). A run starts from copies of those two, never
/// from a second validation of the file. The file itself is read-only
/// ([`Experiment::file`]); the controller changes only through
/// [`Experiment::set_controller`], which validates the new table.
#[derive(Clone, Debug)]
pub struct Experiment {
    file: ExperimentFile,
    ts: f64,
    samples: usize,
    k_ss: usize,
    /// Every warning: the reference's, the law's design, the model mismatch.
    warnings: Vec<Warning>,
    stage: SimPlan,
    law: Built,
    /// The warnings of the law's build alone (what a loop on another
    /// stage with the same range would collect again).
    law_warnings: Vec<Warning>,
}

impl Experiment {
    /// Validates `file`: run settings, stage, reference and controller
    /// (built once, for the simulated stage's actuator range, and kept).
    pub fn new(file: ExperimentFile) -> Result<Self, ConfigError> {
        let r = &file.run;
        let ts = r.sample_time_s;
        check_sample_time(ts)?;
        RUN_DURATION
            .spec
            .check_real("run.duration_s", r.duration_s)?;
        let samples = libm::round(r.duration_s / ts);
        if samples < 1.0 || samples > MAX_SAMPLES as f64 {
            return Err(ConfigError::invalid(
                "run.duration_s",
                alloc::format!(
                    "gives {samples} samples at Ts = {ts} s; allowed 1 to {MAX_SAMPLES}"
                ),
            ));
        }
        let samples = samples as usize;
        // The spec's lower bound, and below the duration.
        let (min, _) = RUN_STEADY_STATE.spec.real_limits();
        let below = Bound::Open(r.duration_s);
        if !in_range(r.steady_state_from_s, min, below) {
            return Err(ConfigError::OutOfRange {
                path: "run.steady_state_from_s".into(),
                value: r.steady_state_from_s,
                range: alloc::format!("{} (run.duration_s)", format_range(min, below)),
                equation: RUN_STEADY_STATE.spec.equation,
            });
        }
        let k_ss = (libm::round(r.steady_state_from_s / ts) as usize).min(samples - 1);
        // The stage's one validation: its preset's constructor.
        let stage = SimPlan::new(&file.stage, ts)?;
        file.reference.validate()?;
        let mut warnings = Vec::new();
        let (peak, key) = reference_peak(&file.reference, r.duration_s);
        if peak.is_nan() || peak > MAX_REFERENCE_UM {
            return Err(ConfigError::OutOfRange {
                path: key,
                value: peak,
                range: alloc::format!(
                    "|y_d| <= {MAX_REFERENCE_UM:e} µm (the reference's peak; a piezo stage travels tens of µm)"
                ),
                equation: "",
            });
        }
        if let Some((hz, key)) = reference_top_hz(&file.reference, r.duration_s)
            && (hz.is_nan() || hz > MAX_REFERENCE_HZ)
        {
            return Err(ConfigError::OutOfRange {
                path: key,
                value: hz,
                range: alloc::format!(
                    "|f| <= {MAX_REFERENCE_HZ:e} Hz (the Nyquist frequency at Ts = 1 µs)"
                ),
                equation: "",
            });
        }
        let info = stage.info();
        if peak > info.limits.y_min_um.abs().max(info.limits.y_max_um.abs()) {
            warnings.push(Warning {
                code: "reference-outside-travel",
                path: "reference",
                message: alloc::format!(
                    "{key}: the reference reaches |y_d| = {peak} µm, outside the stage's travel [{}, {}] µm: the stage cannot follow it (the run stops if y leaves the travel)",
                    info.limits.y_min_um, info.limits.y_max_um
                ),
            });
        }
        if let ReferenceConfig::Samples {
            values_um: Some(v), ..
        } = &file.reference
            && v.len() < samples
        {
            warnings.push(Warning {
                code: "reference-shorter-than-run",
                path: "reference.values_um",
                message: alloc::format!(
                    "reference.values_um: {} values for a run of {samples} samples: y_d holds the last value, {} µm, from sample {} on",
                    v.len(),
                    v[v.len() - 1],
                    v.len()
                ),
            });
        }
        let y_d0 = file.reference.value(0, ts);
        let (law, law_warnings) = build_law(&file.controller, y_d0, &info, ts)?;
        warnings.extend(law_warnings.iter().cloned());
        // A stage whose small-signal gain departs from the law's model by
        // more than the law tolerates ([`MODEL_GAIN_TOLERANCE`]).
        if let Some(w) = model_mismatch_warning(&file.stage, &file.controller) {
            warnings.push(w);
        }
        Ok(Self {
            file,
            ts,
            samples,
            k_ss,
            warnings,
            stage,
            law,
            law_warnings,
        })
    }

    /// The file it came from, every key as validated.
    pub fn file(&self) -> &ExperimentFile {
        &self.file
    }

    /// The file, given back.
    pub fn into_file(self) -> ExperimentFile {
        self.file
    }

    /// Ts, s.
    pub fn ts(&self) -> f64 {
        self.ts
    }

    /// Number of samples N = round(D/Ts).
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// k_ss, the first steady-state sample of (2.95).
    pub fn k_ss(&self) -> usize {
        self.k_ss
    }

    /// Guarantee conditions that fail (the run goes on): the reference's,
    /// then the law's design, then the stage-model mismatch.
    pub fn warnings(&self) -> &[Warning] {
        &self.warnings
    }

    /// The simulated stage's fixed facts.
    pub fn stage_info(&self) -> StageInfo {
        self.stage.info()
    }

    /// A fresh simulated stage of the file's `[stage]`, at rest (a copy of
    /// the one built when the file was validated).
    pub fn sim_stage(&self) -> Box<dyn Stage> {
        self.stage.stage()
    }

    /// The law built for the simulated stage's actuator range, and the
    /// warnings its build gave.
    pub(crate) fn law(&self) -> (&Built, &[Warning]) {
        (&self.law, &self.law_warnings)
    }

    /// Replaces the `[controller]` table by `table`, validated (the law is
    /// built for the simulated stage's range). Refused: the experiment is
    /// left as it was.
    pub fn set_controller(&mut self, table: Params) -> Result<(), ConfigError> {
        let y_d0 = self.file.reference.value(0, self.ts);
        let (law, law_warnings) = build_law(&table, y_d0, &self.stage.info(), self.ts)?;
        let mut warnings: Vec<Warning> = self
            .warnings
            .iter()
            .filter(|w| REFERENCE_WARNINGS.contains(&w.code))
            .cloned()
            .collect();
        warnings.extend(law_warnings.iter().cloned());
        if let Some(w) = model_mismatch_warning(&self.file.stage, &table) {
            warnings.push(w);
        }
        self.file.controller = table;
        self.law = law;
        self.law_warnings = law_warnings;
        self.warnings = warnings;
        Ok(())
    }

    /// Replaces the reference by its own first `len` samples, the very
    /// values `reference.value(k, ts)` gives: the same experiment, with a
    /// table the tuner computes once for every particle. The law was built
    /// with the same y_{d,0}, and the warnings stand (the peak is the same;
    /// `len` ≥ the run's samples).
    pub(crate) fn tabulate_reference(&mut self, len: usize) {
        let values = self.file.reference.samples(len.max(self.samples), self.ts);
        self.file.reference = ReferenceConfig::Samples {
            values_um: Some(values),
            file: None,
        };
    }

    /// The controller's kind name.
    pub fn controller_kind(&self) -> String {
        self.law.info.kind.to_string()
    }
}

/// Builds the law of a `[controller]` table for a stage of `info`'s
/// actuator range, the reference starting at `y_d0`: the law, and the
/// warnings of its design.
fn build_law(
    table: &Params,
    y_d0: f64,
    info: &StageInfo,
    ts: f64,
) -> Result<(Built, Vec<Warning>), ConfigError> {
    let mut warnings = Vec::new();
    let mut cx = BuildContext {
        ts,
        u_min: info.limits.u_min_v,
        u_max: info.limits.u_max_v,
        y_d0,
        warnings: &mut warnings,
    };
    let law = control::build(table, &mut cx)?;
    Ok((law, warnings))
}

#[cfg(feature = "text")]
pub use text::toml_syntax_error;

#[cfg(feature = "text")]
mod text {
    use super::*;
    use crate::error::{echo, escape_controls};
    use alloc::format;

    mod tree;
    use tree::Node;

    /// The key path of a refusal of the typed read: "file" for the whole
    /// file; a key is input, escaped and cut like any echoed input.
    fn path_of(e: &tree::Error) -> String {
        let p = e.path.as_deref().map(tree::path_string).unwrap_or_default();
        if p.is_empty() {
            "file".into()
        } else {
            echo(&p)
        }
    }

    /// Rewrites serde's wording into the project's one-line form. The
    /// message echoes input (a key, a string value): its control characters
    /// are escaped, never cut at a newline that belongs to a key.
    fn tidy(msg: &str) -> String {
        escape_controls(msg.trim())
    }

    /// The 1-based line and column of byte `at` of `text`.
    fn line_column(text: &str, at: usize) -> (usize, usize) {
        let upto = &text.as_bytes()[..at.min(text.len())];
        let line = upto.iter().filter(|&&b| b == b'\n').count() + 1;
        let start = upto.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let column = core::str::from_utf8(&upto[start..])
            .map_or(upto.len() - start, |s| s.chars().count())
            + 1;
        (line, column)
    }

    /// A JSON syntax error at its line and column, as TOML's name their line.
    fn json_syntax(e: &serde_json::Error) -> ConfigError {
        let msg = e.to_string();
        // serde_json appends " at line L column C"; the path says it instead.
        let msg = match msg.rsplit_once(" at line ") {
            Some((m, _)) => m.to_string(),
            None => msg,
        };
        ConfigError::Syntax {
            path: format!("json line {}, column {}", e.line(), e.column()),
            reason: format!("JSON syntax: {}", echo(&msg)),
        }
    }

    /// toml's own message (its `Display` puts the location first and the
    /// reason on a later line), with the line number appended: for syntax
    /// errors, which have no key path.
    fn toml_reason(e: &toml::de::Error, text: &str) -> String {
        let msg = echo(&tidy(e.message()));
        match e.span() {
            Some(s) => {
                let (line, _) = line_column(text, s.start);
                format!("{msg} (line {line})")
            }
            None => msg,
        }
    }

    /// A TOML syntax error of `text` as core words it (path `toml`, toml's
    /// reason, the line): for hosts that parse TOML themselves, so the
    /// words are the same everywhere.
    pub fn toml_syntax_error(e: &toml::de::Error, text: &str) -> ConfigError {
        ConfigError::Syntax {
            path: "toml".into(),
            reason: toml_reason(e, text),
        }
    }

    impl ExperimentFile {
        /// Parses TOML text. Errors name the key path and the reason.
        pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
            let de = toml::Deserializer::parse(text).map_err(|e| toml_syntax_error(&e, text))?;
            let node: Node =
                serde::Deserialize::deserialize(de).map_err(|e| toml_syntax_error(&e, text))?;
            Self::from_tree(&node, |_| None)
        }

        /// Parses JSON text. Errors name the key path and the reason.
        /// Syntax errors, and data after the one top-level object, name
        /// their line and column; so do type errors (at the value's end,
        /// as serde_json words them: `... at line L column C`).
        pub fn from_json(text: &str) -> Result<Self, ConfigError> {
            let mut de = serde_json::Deserializer::from_str(text);
            let node: Node =
                serde::Deserialize::deserialize(&mut de).map_err(|e| json_syntax(&e))?;
            // Trailing data (`{}}`, a second object) is an error, not ignored.
            de.end().map_err(|e| json_syntax(&e))?;
            Self::from_tree(&node, |path| {
                let (_, end) = tree::json_span(text, path)?;
                let (line, column) = line_column(text, end.max(1) - 1);
                Some(format!(" at line {line} column {column}"))
            })
        }

        /// The typed read of a parsed file, the one reader of the schema
        /// for both formats (see `tree`). `locate` gives the suffix that
        /// places a key path in the text, where the format can.
        fn from_tree(
            node: &Node,
            locate: impl Fn(&[tree::Seg]) -> Option<String>,
        ) -> Result<Self, ConfigError> {
            tree::read(node).map_err(|e| {
                let path = path_of(&e);
                let at = e.path.as_deref().and_then(&locate).unwrap_or_default();
                let reason = tidy(&format!("{}{at}", e.msg));
                let tree = || tree::read::<Params>(node).ok();
                classify(path, reason, tree)
            })
        }

        /// True if [`ExperimentFile::parse`] reads `text` as JSON (its first
        /// non-blank character is `{`), false for TOML: the one rule, for a
        /// reader that takes one of the two only (the lab's first module).
        pub fn is_json(text: &str) -> bool {
            text.trim_start().starts_with('{')
        }

        /// Parses TOML or JSON, by the first non-blank character.
        pub fn parse(text: &str) -> Result<Self, ConfigError> {
            if Self::is_json(text) {
                Self::from_json(text)
            } else {
                Self::from_toml(text)
            }
        }

        /// The file as TOML. Written through the tree (see `tree`): the
        /// same text as the toml crate writes for the file itself.
        pub fn to_toml(&self) -> String {
            tree::to_node(self)
                .map_err(|e| e.msg)
                .and_then(|n| toml::to_string(&n).map_err(|e| e.to_string()))
                .unwrap_or_else(|e| format!("# could not write TOML: {e}\n"))
        }

        /// The file as JSON, through the tree as [`Self::to_toml`].
        pub fn to_json(&self) -> String {
            tree::to_node(self)
                .map_err(|e| e.msg)
                .and_then(|n| serde_json::to_string_pretty(&n).map_err(|e| e.to_string()))
                .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
        }
    }

    /// The `[reference]` table is an internally tagged enum: serde buffers it,
    /// so a type error inside it is reported at `reference` only. Find the
    /// key at fault in the untyped tree: every key but `kind`, `file`,
    /// `values_um` and `component` takes a number.
    fn reference_type_error(tree: &Params) -> Option<ConfigError> {
        let Some(Value::Table(r)) = tree.get("reference") else {
            return None;
        };
        let number = |path: String, v: &Value| match v {
            Value::Int(_) | Value::Float(_) => None,
            _ => Some(ConfigError::WrongType {
                path,
                expected: "a number",
            }),
        };
        for (k, v) in r {
            let path = format!("reference.{k}");
            let bad = match (k.as_str(), v) {
                ("kind" | "file", Value::Str(_)) => None,
                ("kind" | "file", _) => Some(ConfigError::WrongType {
                    path,
                    expected: "a string",
                }),
                ("values_um", Value::List(l)) => l
                    .iter()
                    .enumerate()
                    .find_map(|(i, x)| number(format!("reference.values_um[{i}]"), x)),
                ("component", Value::List(l)) => l.iter().enumerate().find_map(|(i, c)| match c {
                    Value::Table(t) => t
                        .iter()
                        .find_map(|(ck, cv)| number(format!("reference.component[{i}].{ck}"), cv)),
                    _ => Some(ConfigError::WrongType {
                        path: format!("reference.component[{i}]"),
                        expected: "a table",
                    }),
                }),
                ("values_um" | "component", _) => Some(ConfigError::WrongType {
                    path,
                    expected: "an array",
                }),
                (_, v) => number(path, v),
            };
            if bad.is_some() {
                return bad;
            }
        }
        None
    }

    /// serde's messages, mapped onto the error kinds. `tree` gives the file
    /// as an untyped table, for errors serde cannot place.
    fn classify(
        path: String,
        reason: String,
        tree: impl FnOnce() -> Option<Params>,
    ) -> ConfigError {
        if let Some(rest) = reason.strip_prefix("missing field `") {
            let name = rest.split('`').next().unwrap_or("");
            let path = if path == "file" {
                name.to_string()
            } else {
                format!("{path}.{name}")
            };
            return ConfigError::Missing { path };
        }
        if path == "reference"
            && reason.starts_with("invalid type")
            && let Some(e) = tree().as_ref().and_then(reference_type_error)
        {
            return e;
        }
        if let Some(rest) = reason.strip_prefix("unknown field `") {
            let name = rest.split('`').next().unwrap_or("");
            // A key TOML writes bare stays bare; any other is quoted, so an
            // empty key or one with spaces still shows as a key.
            let bare = !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            let raw = echo(name);
            let shown = if bare {
                raw.clone()
            } else {
                format!("\"{raw}\"")
            };
            let name = shown.as_str();
            let expected = rest
                .split_once("expected one of ")
                .map(|(_, e)| e.replace('`', ""))
                .or_else(|| {
                    rest.split_once("expected ")
                        .map(|(_, e)| e.replace('`', ""))
                })
                .unwrap_or_default();
            // serde_json appends the location; the key path already gives it.
            let expected = match expected.rsplit_once(" at line ") {
                Some((list, _)) => list.to_string(),
                None => expected,
            };
            // serde's path may already end in the key (as written, unquoted).
            let path = if path == "file" || path == raw {
                name.to_string()
            } else if let Some(table) = path.strip_suffix(&format!(".{raw}")) {
                format!("{table}.{name}")
            } else {
                format!("{path}.{name}")
            };
            return ConfigError::UnknownKey { path, expected };
        }
        ConfigError::Syntax {
            path,
            reason: echo(&reason),
        }
    }
}

/// How far the stage's small-signal gain may stray from the law's model
/// before the run is warned, as a ratio: ±30 %. Chosen from the laws'
/// one-step inversion (3.10): the loop sees the gain ratio ρ = K_stage/K_model
/// through e_{k+1} ≈ (1 − ρ)(…) and the disturbance estimate (2.16)
/// extrapolates that miss by up to 3 at the Nyquist frequency, so
/// |1 − ρ| · 3 < 1 is the margin (docs/calibration.md: at ρ = 1.55, the
/// former `hysteresis = "none"`, DSMC with λ = 0.1 loses the 10 Hz sine).
pub const MODEL_GAIN_TOLERANCE: f64 = 0.3;

/// The warning `stage-model-mismatch` when the law of `controller` designs
/// on a model (2.1) (it has a `model` parameter) whose static gain differs
/// from the stage's small-signal gain ([`stage::small_signal_gain`]) by more than
/// [`MODEL_GAIN_TOLERANCE`]; `None` otherwise, or when either gain is unknown.
pub fn model_mismatch_warning(
    cfg: &StageConfig,
    controller: &crate::params::Params,
) -> Option<crate::error::Warning> {
    use crate::params::Value;
    let Some(Value::Str(kind)) = controller.get("kind") else {
        return None;
    };
    let info = crate::control::law(kind)?;
    if !info
        .params
        .iter()
        .any(|p| p.name == crate::arx::MODEL_SPEC.name)
    {
        return None;
    }
    let mut r = crate::params::ParamReader::new(controller, "controller", &["kind"]);
    let model = crate::arx::ArxModel::read(&mut r).ok()?;
    let k_model = model.static_gain();
    let k_stage = stage::small_signal_gain(cfg)?;
    let ratio = k_stage / k_model;
    if !(ratio.is_finite() && k_model > 0.0) || (ratio - 1.0).abs() <= MODEL_GAIN_TOLERANCE {
        return None;
    }
    Some(crate::error::Warning {
        code: "stage-model-mismatch",
        path: "controller.model",
        message: alloc::format!(
            "{kind}: the stage's small-signal gain {k_stage:.4} um/V is {ratio:.2} times the \
             static gain {k_model:.4} um/V of the law's model (2.1); beyond +/-{:.0} % the one-step \
             inversion (3.10) with the estimate (2.16) may ring or lose the reference: identify \
             the stage and give the law its model",
            MODEL_GAIN_TOLERANCE * 100.0
        ),
    })
}

/// The fixed tables' refusals, defaults and specs.
#[cfg(all(test, feature = "text"))]
mod field_tests;

#[cfg(all(test, feature = "text"))]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// An empty file is the default experiment: PID on the standard sine.
    #[test]
    fn empty_file_defaults() {
        let f = ExperimentFile::from_toml("").unwrap();
        assert_eq!(f, ExperimentFile::default());
        let e = Experiment::new(f).unwrap();
        assert_eq!(e.samples, 4000);
        assert_eq!(e.k_ss, 1000);
    }

    /// An unknown key names its table.
    #[test]
    fn unknown_key_named() {
        let e = ExperimentFile::from_toml("[run]\nsample_time = 0.001\n").unwrap_err();
        assert_eq!(e.path(), "run.sample_time", "{e}");
        let e = ExperimentFile::from_toml("[stage]\nnoise = 1\n").unwrap_err();
        assert_eq!(e.path(), "stage.noise", "{e}");
    }

    /// A wrong type names the key.
    #[test]
    fn wrong_type_named() {
        let e = ExperimentFile::from_toml("[run]\nduration_s = \"long\"\n").unwrap_err();
        assert_eq!(e.path(), "run.duration_s", "{e}");
    }

    /// A wrong type or a missing key inside the tagged `[reference]` table
    /// names the key, in TOML and in JSON alike.
    #[test]
    fn reference_errors_name_the_key() {
        let t = "[reference]\nkind = \"sine\"\namplitude_um = \"x\"\nfrequency_hz = 1.0\n";
        let e = ExperimentFile::from_toml(t).unwrap_err();
        assert_eq!(
            e.to_string(),
            "reference.amplitude_um: wrong type, expected a number"
        );
        let j = r#"{"reference": {"kind": "step", "to_um": [1]}}"#;
        let e = ExperimentFile::from_json(j).unwrap_err();
        assert_eq!(e.path(), "reference.to_um", "{e}");
        let e = ExperimentFile::from_toml("[reference]\nkind = \"step\"\n").unwrap_err();
        assert_eq!(
            e.to_string(),
            "reference.to_um: missing, this key must be given"
        );
        let t = "[reference]\nkind = \"multisine\"\n[[reference.component]]\namplitude_um = true\nfrequency_hz = 1.0\n";
        let e = ExperimentFile::from_toml(t).unwrap_err();
        assert_eq!(e.path(), "reference.component[0].amplitude_um", "{e}");
    }

    /// Validated once: a file's `[stage]` is checked once by
    /// `Experiment::new`, and never again by a run, by a second run, or by
    /// a tuner's particles (each starts from a copy of the stage and law
    /// the experiment built).
    #[cfg(feature = "std")]
    #[test]
    fn stage_validated_once() {
        use crate::stage::config::VALIDATIONS;
        let count = || VALIDATIONS.with(|n| n.get());
        let start = count();
        let f = ExperimentFile::from_toml("[run]\nduration_s = 0.1\nsteady_state_from_s = 0.05\n")
            .unwrap();
        let e = Experiment::new(f.clone()).unwrap();
        assert_eq!(count() - start, 1);
        let a = crate::runner::run(&e).unwrap();
        let b = crate::runner::run(&e).unwrap();
        assert_eq!(a.summary.digest, b.summary.digest);
        assert_eq!(count() - start, 1, "a run validated the stage again");
        let ranges = [crate::tune::ParamRange {
            name: "kp".into(),
            min: crate::params::Bound::Closed(0.05),
            max: crate::params::Bound::Closed(0.2),
        }];
        let mut ev =
            crate::tune::SimEvaluator::new(e.clone(), &ranges, crate::tune::Objective::Rmste)
                .unwrap();
        for kp in [0.05, 0.1, 0.2] {
            crate::tune::Evaluator::evaluate(&mut ev, &[kp]).unwrap();
        }
        assert_eq!(count() - start, 1, "a particle validated the stage again");
    }

    /// `set_controller` is `Experiment::new` of the file with that table:
    /// the same warnings and the same run; a refused table leaves the
    /// experiment as it was.
    #[test]
    fn set_controller_is_a_new_experiment() {
        let f = ExperimentFile::from_toml("[run]\nduration_s = 0.1\nsteady_state_from_s = 0.05\n")
            .unwrap();
        let mut e = Experiment::new(f.clone()).unwrap();
        let mut table = f.controller.clone();
        table.insert("kind".into(), Value::Str("ppf-dsmc".into()));
        let mut g = f.clone();
        g.controller = table.clone();
        let fresh = Experiment::new(g).unwrap();
        e.set_controller(table).unwrap();
        assert_eq!(e.file(), fresh.file());
        assert_eq!(e.warnings(), fresh.warnings());
        assert_eq!(e.controller_kind(), "ppf-dsmc");
        let (a, b) = (
            crate::runner::run(&e).unwrap(),
            crate::runner::run(&fresh).unwrap(),
        );
        assert_eq!(a.summary.digest, b.summary.digest);
        let mut bad = e.file().controller.clone();
        bad.insert("lambda".into(), Value::Float(-1.0));
        let err = e.set_controller(bad).unwrap_err();
        assert_eq!(err.path(), "controller.lambda", "{err}");
        assert_eq!(e.file(), fresh.file());
        assert_eq!(
            crate::runner::run(&e).unwrap().summary.digest,
            b.summary.digest
        );
    }

    /// The actuator range's order is one rule with one key and one
    /// wording, whether both ends are given or one falls back to the
    /// preset's, on either preset.
    #[test]
    fn u_range_order_is_one_rule() {
        for (toml, want) in [
            (
                "[stage]\nu_min_v = 10.0\nu_max_v = 5.0\n",
                "stage.u_max_v: must be above stage.u_min_v = 10, got 5",
            ),
            (
                "[stage]\nu_min_v = 70.0\n",
                "stage.u_max_v: must be above stage.u_min_v = 70, got 65",
            ),
            (
                "[stage]\npreset = \"nominal\"\nu_max_v = -20.0\n",
                "stage.u_max_v: must be above stage.u_min_v = -10, the preset's, got -20",
            ),
        ] {
            let e = Experiment::new(ExperimentFile::from_toml(toml).unwrap()).unwrap_err();
            assert_eq!(e.to_string(), want, "{toml}");
        }
    }

    /// TOML and JSON spell the same schema.
    #[test]
    fn toml_json_roundtrip() {
        let f = ExperimentFile::default();
        assert_eq!(ExperimentFile::from_json(&f.to_json()).unwrap(), f);
        assert_eq!(ExperimentFile::from_toml(&f.to_toml()).unwrap(), f);
    }
}
