//! Controller parameters: a loosely typed table read through typed specs.
//!
//! A controller's parameters arrive as a [`Params`] table (from TOML, JSON or
//! the lab). Each law declares its parameters once as [`ParamSpec`]s, with
//! default, range, unit, doc and equation; the same list drives validation
//! (through [`ParamReader`]), the lab's controller panel and `hw-bridge`'s
//! `tune` bounds. Adding a law means writing one such list, nothing per front end.

use alloc::collections::BTreeMap;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt;

use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::ser::{SerializeMap, SerializeSeq, Serializer};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::stage::creep::MAX_ELEMENTS as CREEP_MAX_ELEMENTS;
use crate::stage::hysteresis::{maxwell_slip, prandtl_ishlinskii as pi, preisach};
use crate::stage::sim::HYSTERESIS_V_MAX as V_MAX;

/// A parameter value as written in an experiment file.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// `true` or `false`.
    Bool(bool),
    /// An integer.
    Int(i64),
    /// A real number.
    Float(f64),
    /// A string.
    Str(String),
    /// An array.
    List(Vec<Value>),
    /// A table (sub-section).
    Table(Params),
}

/// A table of parameters, keyed by name.
pub type Params = BTreeMap<String, Value>;

impl Value {
    /// The value as a real number, if it is one (integers convert).
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Float(x) => Some(*x),
            Value::Int(i) => Some(*i as f64),
            _ => None,
        }
    }

    /// A short name of the value's type, for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::Bool(_) => "a boolean",
            Value::Int(_) => "an integer",
            Value::Float(_) => "a number",
            Value::Str(_) => "a string",
            Value::List(_) => "an array",
            Value::Table(_) => "a table",
        }
    }
}

impl From<f64> for Value {
    fn from(x: f64) -> Self {
        Value::Float(x)
    }
}

impl<'de> Deserialize<'de> for Value {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Value;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a number, boolean, string, array or table")
            }
            fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
                Ok(Value::Bool(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
                Ok(Value::Int(v))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Value, E> {
                i64::try_from(v)
                    .map(Value::Int)
                    .map_err(|_| E::custom("integer too large"))
            }
            fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
                Ok(Value::Float(v))
            }
            fn visit_str<E>(self, v: &str) -> Result<Value, E> {
                Ok(Value::Str(v.to_string()))
            }
            fn visit_string<E>(self, v: String) -> Result<Value, E> {
                Ok(Value::Str(v))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
                let mut out = Vec::new();
                while let Some(v) = seq.next_element()? {
                    out.push(v);
                }
                Ok(Value::List(out))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
                let mut out = Params::new();
                while let Some((k, v)) = map.next_entry::<String, Value>()? {
                    out.insert(k, v);
                }
                Ok(Value::Table(out))
            }
        }
        d.deserialize_any(V)
    }
}

impl Serialize for Value {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Value::Bool(b) => s.serialize_bool(*b),
            Value::Int(i) => s.serialize_i64(*i),
            Value::Float(x) => s.serialize_f64(*x),
            Value::Str(t) => s.serialize_str(t),
            Value::List(l) => {
                let mut seq = s.serialize_seq(Some(l.len()))?;
                for v in l {
                    seq.serialize_element(v)?;
                }
                seq.end()
            }
            Value::Table(t) => {
                let mut map = s.serialize_map(Some(t.len()))?;
                for (k, v) in t {
                    map.serialize_entry(k, v)?;
                }
                map.end()
            }
        }
    }
}

/// One end of a real parameter's allowed range.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "type", content = "value", rename_all = "kebab-case")]
pub enum Bound {
    /// No limit on this side.
    None,
    /// The limit itself is allowed.
    Closed(f64),
    /// The limit itself is refused.
    Open(f64),
}

/// What kind of value a parameter takes, with its default and limits.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum ParamKind {
    /// A real number in `[min, max]` (each end open, closed or absent).
    Real {
        /// The value taken when the key is absent.
        default: f64,
        /// The lower limit.
        min: Bound,
        /// The upper limit.
        max: Bound,
    },
    /// An integer in `min..=max`.
    Int {
        /// The value taken when the key is absent.
        default: i64,
        /// Smallest allowed.
        min: i64,
        /// Largest allowed.
        max: i64,
    },
    /// A boolean.
    Bool {
        /// The value taken when the key is absent.
        default: bool,
    },
    /// One of a fixed set of strings.
    Choice {
        /// The value taken when the key is absent.
        default: &'static str,
        /// Every allowed value.
        options: &'static [&'static str],
    },
    /// Anything else (a list, a sub-table such as `model`): read by the law
    /// itself; the lab shows it as text.
    Other,
}

/// The declaration of one controller parameter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ParamSpec {
    /// The key in the experiment file, e.g. `lambda`.
    pub name: &'static str,
    /// The thesis's symbol, e.g. `λ`.
    pub symbol: &'static str,
    /// Kind, default and limits.
    pub kind: ParamKind,
    /// Unit, or "" for dimensionless.
    pub unit: &'static str,
    /// The equation that defines it or limits it, e.g. `(3.1)`.
    pub equation: &'static str,
    /// One line saying what it does.
    pub doc: &'static str,
}

impl ParamSpec {
    /// A real parameter.
    pub const fn real(
        name: &'static str,
        symbol: &'static str,
        default: f64,
        min: Bound,
        max: Bound,
        unit: &'static str,
        equation: &'static str,
        doc: &'static str,
    ) -> Self {
        Self {
            name,
            symbol,
            kind: ParamKind::Real { default, min, max },
            unit,
            equation,
            doc,
        }
    }

    /// The default as a [`Value`], or `None` for [`ParamKind::Other`].
    pub fn default_value(&self) -> Option<Value> {
        match self.kind {
            ParamKind::Real { default, .. } => Some(Value::Float(default)),
            ParamKind::Int { default, .. } => Some(Value::Int(default)),
            ParamKind::Bool { default } => Some(Value::Bool(default)),
            ParamKind::Choice { default, .. } => Some(Value::Str(default.to_string())),
            ParamKind::Other => None,
        }
    }
}

/// Formats a real range such as `(0, 1]` or `> 0`.
pub fn format_range(min: Bound, max: Bound) -> String {
    let lo = match min {
        Bound::None => String::from("(-inf"),
        Bound::Closed(x) => format!("[{x}"),
        Bound::Open(x) => format!("({x}"),
    };
    let hi = match max {
        Bound::None => String::from("inf)"),
        Bound::Closed(x) => format!("{x}]"),
        Bound::Open(x) => format!("{x})"),
    };
    format!("{lo}, {hi}")
}

/// The largest |x| a real law parameter may take, whatever its own range:
/// an unbounded end (a K_sw of 1e308) would overflow the law's figures (a
/// DSMC error bound of `inf`); products of a gain and an error of the
/// largest reference stay far from overflow.
pub const MAX_REAL_MAGNITUDE: f64 = 1e12;

/// Whether `x` lies in the range.
pub fn in_range(x: f64, min: Bound, max: Bound) -> bool {
    let lo = match min {
        Bound::None => true,
        Bound::Closed(m) => x >= m,
        Bound::Open(m) => x > m,
    };
    let hi = match max {
        Bound::None => true,
        Bound::Closed(m) => x <= m,
        Bound::Open(m) => x < m,
    };
    x.is_finite() && lo && hi
}

/// Reads a [`Params`] table through specs: each getter checks type and range
/// and remembers the key, so [`ParamReader::finish`] can refuse unknown keys.
pub struct ParamReader<'a> {
    table: &'a Params,
    section: String,
    used: Vec<&'a str>,
    known: Vec<&'static str>,
}

impl<'a> ParamReader<'a> {
    /// A reader of `table`, whose keys are reported as `section.key`.
    /// `ignore` lists keys handled elsewhere (such as `kind`).
    pub fn new(table: &'a Params, section: &str, ignore: &[&'static str]) -> Self {
        Self {
            table,
            section: section.to_string(),
            used: Vec::new(),
            known: ignore.to_vec(),
        }
    }

    /// The dotted path of `key`.
    pub fn path(&self, key: &str) -> String {
        if self.section.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.section)
        }
    }

    fn get(&mut self, spec: &ParamSpec) -> Option<&'a Value> {
        // A law may look at a key twice (e.g. to refuse it in one mode):
        // list it once in the "expected one of" of an unknown key.
        if !self.known.contains(&spec.name) {
            self.known.push(spec.name);
        }
        let (k, v) = self.table.get_key_value(spec.name)?;
        self.used.push(k.as_str());
        Some(v)
    }

    /// The raw value of a [`ParamKind::Other`] parameter, if given.
    pub fn raw(&mut self, spec: &ParamSpec) -> Option<&'a Value> {
        self.get(spec)
    }

    /// A real parameter, checked against its range.
    pub fn real(&mut self, spec: &ParamSpec) -> Result<f64, ConfigError> {
        let ParamKind::Real { default, min, max } = spec.kind else {
            return Err(ConfigError::invalid(
                self.path(spec.name),
                "internal: not a real parameter",
            ));
        };
        let x = match self.get(spec) {
            None => default,
            Some(v) => v.as_f64().ok_or_else(|| ConfigError::WrongType {
                path: self.path(spec.name),
                expected: "a number",
            })?,
        };
        if !in_range(x, min, max) {
            return Err(ConfigError::OutOfRange {
                path: self.path(spec.name),
                value: x,
                range: format_range(min, max),
                equation: spec.equation,
            });
        }
        if x.abs() > MAX_REAL_MAGNITUDE {
            return Err(ConfigError::OutOfRange {
                path: self.path(spec.name),
                value: x,
                range: format!(
                    "{} and |x| <= {MAX_REAL_MAGNITUDE:e} (every real parameter, so that every figure stays finite)",
                    format_range(min, max)
                ),
                equation: spec.equation,
            });
        }
        Ok(x)
    }

    /// An integer parameter, checked against its range.
    pub fn int(&mut self, spec: &ParamSpec) -> Result<i64, ConfigError> {
        let ParamKind::Int { default, min, max } = spec.kind else {
            return Err(ConfigError::invalid(
                self.path(spec.name),
                "internal: not an integer parameter",
            ));
        };
        let x = match self.get(spec) {
            None => default,
            Some(Value::Int(i)) => *i,
            Some(Value::Float(f)) if libm::trunc(*f) == *f && f.abs() < 9.0e15 => *f as i64,
            Some(_) => {
                return Err(ConfigError::WrongType {
                    path: self.path(spec.name),
                    expected: "an integer",
                });
            }
        };
        if x < min || x > max {
            return Err(ConfigError::OutOfRange {
                path: self.path(spec.name),
                value: x as f64,
                range: format!("{min}..={max}"),
                equation: spec.equation,
            });
        }
        Ok(x)
    }

    /// A boolean parameter.
    pub fn bool(&mut self, spec: &ParamSpec) -> Result<bool, ConfigError> {
        let ParamKind::Bool { default } = spec.kind else {
            return Err(ConfigError::invalid(
                self.path(spec.name),
                "internal: not a boolean parameter",
            ));
        };
        match self.get(spec) {
            None => Ok(default),
            Some(Value::Bool(b)) => Ok(*b),
            Some(_) => Err(ConfigError::WrongType {
                path: self.path(spec.name),
                expected: "true or false",
            }),
        }
    }

    /// A choice parameter: the index of the chosen option.
    pub fn choice(&mut self, spec: &ParamSpec) -> Result<usize, ConfigError> {
        let ParamKind::Choice { default, options } = spec.kind else {
            return Err(ConfigError::invalid(
                self.path(spec.name),
                "internal: not a choice parameter",
            ));
        };
        let s = match self.get(spec) {
            None => default,
            Some(Value::Str(s)) => s.as_str(),
            Some(_) => {
                return Err(ConfigError::WrongType {
                    path: self.path(spec.name),
                    expected: "a string",
                });
            }
        };
        options.iter().position(|o| *o == s).ok_or_else(|| {
            ConfigError::invalid(
                self.path(spec.name),
                format!(
                    "unknown value \"{s}\" (expected one of: {})",
                    options.join(", ")
                ),
            )
        })
    }

    /// Refuses any key that no getter asked for.
    pub fn finish(self) -> Result<(), ConfigError> {
        for k in self.table.keys() {
            if !self.known.iter().any(|n| n == k) {
                return Err(ConfigError::UnknownKey {
                    path: self.path(k),
                    expected: self.known.join(", "),
                });
            }
        }
        Ok(())
    }
}

impl ParamSpec {
    /// A parameter that is not a number, boolean or choice (a list, a
    /// sub-table): [`ParamKind::Other`].
    pub const fn other(
        name: &'static str,
        symbol: &'static str,
        unit: &'static str,
        equation: &'static str,
        doc: &'static str,
    ) -> Self {
        Self {
            name,
            symbol,
            kind: ParamKind::Other,
            unit,
            equation,
            doc,
        }
    }

    /// One of a fixed set of strings: [`ParamKind::Choice`].
    pub const fn choice(
        name: &'static str,
        default: &'static str,
        options: &'static [&'static str],
        equation: &'static str,
        doc: &'static str,
    ) -> Self {
        Self {
            name,
            symbol: "",
            kind: ParamKind::Choice { default, options },
            unit: "",
            equation,
            doc,
        }
    }
}

// ---------------------------------------------------------------- fixed tables

/// What an absent key of a fixed table means.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Absent {
    /// The spec's default applies.
    Default,
    /// A value derived elsewhere applies (the preset's, or one computed from
    /// other keys or the stage's range); the doc says which. The spec's
    /// default is then the value on the default preset (`ps1h80`); a default
    /// outside the key's own range says that no value gives the derived one.
    Derived,
    /// The key must be given.
    Required,
}

/// The declaration of one key of a fixed table of the experiment file
/// (`[run]`, `[stage]`, `[[stage.disturbance]]`, the stage's model
/// sub-tables, `[reference]`, `[[reference.component]]`): the same [`ParamSpec`] a controller parameter
/// has (unit, range, doc, equation), plus what an absent key means. The lab
/// builds its stage and reference panels from these, as it builds the
/// controller panel from the laws' specs: one parameter system.
///
/// The ranges state what `Experiment::new`, `StageConfig::validate`, the
/// stage's build and `ReferenceConfig::validate` accept (a test checks each bound against
/// them); a bound `None` on both sides of a real means "any finite number".
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FieldSpec {
    /// The key's spec.
    #[serde(flatten)]
    pub spec: ParamSpec,
    /// What an absent key means.
    pub absent: Absent,
}

const fn given(spec: ParamSpec) -> FieldSpec {
    FieldSpec {
        spec,
        absent: Absent::Default,
    }
}
const fn derived(spec: ParamSpec) -> FieldSpec {
    FieldSpec {
        spec,
        absent: Absent::Derived,
    }
}
const fn required(spec: ParamSpec) -> FieldSpec {
    FieldSpec {
        spec,
        absent: Absent::Required,
    }
}

const ANY: Bound = Bound::None;
const ZERO: Bound = Bound::Closed(0.0);

/// The keys of `[run]` (`experiment::RunConfig`), in the order the lab shows
/// them. Their ranges are what `Experiment::new` accepts of each key alone;
/// the rules between keys are in the docs (a test checks both).
pub static RUN_FIELDS: &[FieldSpec] = &[
    given(ParamSpec::real(
        "duration_s",
        "D",
        crate::experiment::DEFAULT_RUN.duration_s,
        Bound::Open(0.0),
        ANY,
        "s",
        "",
        "duration of the run: round(D/Ts) samples, at most 72,000,000 (experiment::MAX_SAMPLES)",
    )),
    given(ParamSpec::real(
        "sample_time_s",
        "T_s",
        crate::experiment::DEFAULT_RUN.sample_time_s,
        Bound::Closed(crate::experiment::SAMPLE_TIME_RANGE_S.0),
        Bound::Closed(crate::experiment::SAMPLE_TIME_RANGE_S.1),
        "s",
        "",
        "sample time; the thesis's 0.5 ms (2 kHz)",
    )),
    given(ParamSpec::real(
        "steady_state_from_s",
        "k_ss·T_s",
        crate::experiment::DEFAULT_RUN.steady_state_from_s,
        ZERO,
        ANY,
        "s",
        "(2.95)",
        "where the steady-state metrics (RMSTE (2.95), MAXTE) start; below duration_s",
    )),
];

/// The keys of `[stage]` (`stage::StageConfig`), in the order the lab shows them.
pub static STAGE_FIELDS: &[FieldSpec] = &[
    given(ParamSpec::choice(
        "preset",
        "ps1h80",
        &["ps1h80", "nominal"],
        "Sec. 2.3.1, (2.1)",
        "ps1h80: the thesis's PS1H80 set-up (Sec. 2.3.1); nominal: the ARX model (2.1) itself",
    )),
    derived(ParamSpec::choice(
        "hysteresis",
        "prandtl-ishlinskii",
        &[
            "none",
            "prandtl-ishlinskii",
            "bouc-wen",
            "preisach",
            "maxwell-slip",
        ],
        "(1.1)–(1.8)",
        "hysteresis model; absent: the preset's (ps1h80: prandtl-ishlinskii, nominal: none). \
         Prandtl-Ishlinskii (1.2)–(1.5), Bouc-Wen (1.8), Preisach (1.1), Maxwell slip (1.6)–(1.7)",
    )),
    derived(ParamSpec {
        name: "creep",
        symbol: "",
        kind: ParamKind::Bool { default: true },
        unit: "",
        equation: "Sec. 1.2.2",
        doc: "slow drift under constant input; absent: the preset's (ps1h80: on, nominal: off)",
    }),
    derived(ParamSpec::real(
        "noise_um",
        "",
        crate::stage::sim::PS1H80_NOISE_UM,
        ZERO,
        ANY,
        "µm RMS",
        "",
        "sensor noise; absent: the preset's (ps1h80: 0.002, nominal: 0)",
    )),
    derived(ParamSpec::real(
        "u_min_v",
        "u_min",
        crate::stage::sim::PS1H80_U_RANGE.0,
        ANY,
        ANY,
        "V",
        "",
        "lower end of the actuator range (the output clamp); absent: the preset's (ps1h80: 0)",
    )),
    derived(ParamSpec::real(
        "u_max_v",
        "u_max",
        crate::stage::sim::PS1H80_U_RANGE.1,
        ANY,
        ANY,
        "V",
        "",
        "upper end of the actuator range, above u_min_v; absent: the preset's (ps1h80: 65)",
    )),
    given(ParamSpec {
        name: "seed",
        symbol: "",
        // A file takes any u64; the range stated is 0..=2^53 − 1, the integers
        // a JS number (the lab's field) holds exactly.
        kind: ParamKind::Int {
            default: 0,
            min: 0,
            max: (1 << 53) - 1,
        },
        unit: "",
        equation: "",
        doc: "every random draw of the run comes from it (a file takes any 64-bit unsigned integer)",
    }),
    given(ParamSpec::other(
        "disturbance",
        "p",
        "",
        "Sec. 2.6.3, 3.5.6",
        "external forces ([[stage.disturbance]], see DISTURBANCE_FIELDS)",
    )),
    derived(ParamSpec::other(
        "model",
        "",
        "",
        "(2.1), (2.2)",
        "the plant {a, b} of the nominal preset; absent: (2.2)",
    )),
    derived(ParamSpec::other(
        "prandtl_ishlinskii",
        "",
        "",
        "(1.2)–(1.5)",
        "Prandtl-Ishlinskii parameters; absent: generated for the stage's range",
    )),
    derived(ParamSpec::other(
        "bouc_wen",
        "",
        "",
        "(1.8)",
        "Bouc-Wen parameters; absent: the defaults",
    )),
    derived(ParamSpec::other(
        "preisach",
        "",
        "",
        "(1.1)",
        "Preisach parameters; absent: the defaults",
    )),
    derived(ParamSpec::other(
        "maxwell_slip",
        "",
        "",
        "(1.6)–(1.7)",
        "Maxwell-slip parameters; absent: generated",
    )),
    derived(ParamSpec::other(
        "creep_model",
        "",
        "",
        "Sec. 1.2.2",
        "creep model parameters; absent: the defaults",
    )),
];

// The stage's model sub-tables. Their ranges are what the stage's build
// accepts of each key alone; the rules between keys and with the range the
// models are normalised to (v_max = 65 V, `stage::sim::HYSTERESIS_V_MAX`)
// are in the docs. A derived key's default is its value on that range.

const LOOP_WIDTH: ParamSpec = ParamSpec::real(
    "loop_width",
    "",
    0.12,
    ZERO,
    Bound::Open(1.0),
    "",
    "",
    "the widest gap between the major loop's branches, as a fraction of the range (typical 0.05–0.2; 0: a linear stage)",
);

/// The keys of `[stage.prandtl_ishlinskii]` (`PiParams`), (1.2)–(1.5).
pub static PRANDTL_ISHLINSKII_FIELDS: &[FieldSpec] = &[
    given(ParamSpec {
        name: "operators",
        symbol: "N",
        kind: ParamKind::Int {
            default: crate::stage::hysteresis::prandtl_ishlinskii::DEFAULT_OPERATORS as i64,
            min: 1,
            max: pi::MAX_OPERATORS as i64,
        },
        unit: "",
        equation: "(1.5)",
        doc: "number of play operators when generated (typical 5–20); ignored with thresholds_v",
    }),
    derived(ParamSpec::real(
        "r_max_v",
        "r_N",
        pi::R_MAX_FRACTION * V_MAX,
        Bound::Open(0.0),
        ANY,
        "V",
        "(1.3)",
        "largest generated threshold, r_j = j·r_N/N, r_1 below half the range; absent: 0.4 of the range",
    )),
    derived(ParamSpec::real(
        "density_scale_v",
        "",
        pi::DENSITY_SCALE_FRACTION * V_MAX,
        Bound::Open(0.0),
        ANY,
        "V",
        "(1.4)",
        "decay scale of the generated density d(r) ∝ exp(−r/scale) (large: uniform); absent: 0.15 of the range",
    )),
    given(ParamSpec {
        doc: "the widest gap between the major loop's branches, as a fraction of the range (typical 0.05–0.2; 0: a linear stage); generated operators only",
        ..LOOP_WIDTH
    }),
    derived(ParamSpec::other(
        "thresholds_v",
        "r_j",
        "V",
        "(1.3)",
        "explicit thresholds, > 0 and strictly increasing, at most 256, with weights; absent: generated",
    )),
    derived(ParamSpec::other(
        "weights",
        "d_j",
        "",
        "(1.4)",
        "explicit densities ≥ 0, one per threshold; absent: generated",
    )),
    derived(ParamSpec::real(
        "linear_gain",
        "K",
        PI_LINEAR_GAIN,
        Bound::Open(0.0),
        ANY,
        "V/V",
        "(1.4)",
        "the linear term of (1.5); absent: chosen so that the major loop spans the range",
    )),
    derived(ParamSpec::real(
        "centre_v",
        "v_c",
        0.5 * V_MAX,
        ANY,
        ANY,
        "V",
        "",
        "the operators' input is v − v_c (the virgin state); absent: half the range; 0: the literal (1.5)",
    )),
];

/// K of the default Prandtl-Ishlinskii model on the default range (a test
/// checks it against the model's own choice).
const PI_LINEAR_GAIN: f64 = 0.6383829174010156;

/// k of the default Bouc-Wen model on the default range (checked as
/// [`PI_LINEAR_GAIN`]).
const BW_GAIN: f64 = 1.8683785791705234;

/// The keys of `[stage.bouc_wen]` (`BoucWenParams`), (1.8).
pub static BOUC_WEN_FIELDS: &[FieldSpec] = &[
    given(ParamSpec::real(
        "alpha",
        "α",
        crate::stage::hysteresis::BoucWenParams::DEFAULT.alpha,
        Bound::Open(0.0),
        Bound::Open(1.0),
        "",
        "(1.8)",
        "share of the linear part (typical 0.5–0.8); α/(1 − α) ≥ A·max(1, 2β/(β+γ)) keeps H rising with v",
    )),
    given(ParamSpec::real(
        "a",
        "A",
        crate::stage::hysteresis::BoucWenParams::DEFAULT.a,
        Bound::Open(0.0),
        ANY,
        "",
        "(1.8)",
        "A of (1.8) (typical 0.5–2)",
    )),
    given(ParamSpec::real(
        "beta",
        "β",
        crate::stage::hysteresis::BoucWenParams::DEFAULT.beta,
        Bound::Open(0.0),
        ANY,
        "V⁻ⁿ",
        "(1.8)",
        "β of (1.8), with γ the loop width (typical 0.02–0.5); β ≤ 0 lets z escape its bound",
    )),
    given(ParamSpec::real(
        "gamma",
        "γ",
        crate::stage::hysteresis::BoucWenParams::DEFAULT.gamma,
        ANY,
        ANY,
        "V⁻ⁿ",
        "(1.8)",
        "γ of (1.8), above −β (a bounded z); β = γ: a symmetric loop",
    )),
    given(ParamSpec::real(
        "n",
        "n",
        crate::stage::hysteresis::BoucWenParams::DEFAULT.n,
        Bound::Closed(1.0),
        Bound::Closed(10.0),
        "",
        "(1.8)",
        "smoothness of the transition (typical 1–3)",
    )),
    given(ParamSpec::real(
        "d",
        "D",
        crate::stage::hysteresis::BoucWenParams::DEFAULT.d,
        Bound::Open(0.0),
        ANY,
        "",
        "(1.8)",
        "D of (1.8), the scale of z (typical 0.5–2)",
    )),
    derived(ParamSpec::real(
        "k",
        "k",
        BW_GAIN,
        Bound::Open(0.0),
        ANY,
        "V/V",
        "(1.8)",
        "the gain of (1.8); absent: chosen so that the steady major loop spans the range",
    )),
];

/// The keys of `[stage.preisach]` (`PreisachParams`), (1.1).
pub static PREISACH_FIELDS: &[FieldSpec] = &[
    given(ParamSpec {
        name: "grid",
        symbol: "",
        kind: ParamKind::Int {
            default: crate::stage::hysteresis::PreisachParams::DEFAULT.grid as i64,
            min: 2,
            max: preisach::MAX_GRID as i64,
        },
        unit: "",
        equation: "(1.1)",
        doc: "cells per side of the Preisach triangle, grid·(grid+1)/2 relays (typical 10–40)",
    }),
    derived(ParamSpec::real(
        "width_v",
        "w",
        preisach::WIDTH_FRACTION * V_MAX,
        Bound::Open(0.0),
        ANY,
        "V",
        "(1.1)",
        "width of the weight bump across the diagonal; absent: 0.35 of the range",
    )),
    derived(ParamSpec::real(
        "centre_spread_v",
        "c",
        // No value gives the absent key's uniform weight: the default stated
        // is outside the range, as Absent::Derived says.
        0.0,
        Bound::Open(0.0),
        ANY,
        "V",
        "(1.1)",
        "spread of the weight along the diagonal around half the range; absent: uniform",
    )),
    given(ParamSpec {
        doc: "the widest gap between the major loop's branches, as a fraction of the range (typical 0.05–0.2); at most the relays' own width (the refusal says how much)",
        ..LOOP_WIDTH
    }),
    given(ParamSpec {
        name: "smooth",
        symbol: "",
        kind: ParamKind::Bool {
            default: crate::stage::hysteresis::PreisachParams::DEFAULT.smooth,
        },
        unit: "",
        equation: "(1.1)",
        doc: "relays with ramps of half a cell (a continuous output); off: the ideal relays of (1.1), a staircase",
    }),
];

/// The keys of `[stage.maxwell_slip]` (`MaxwellSlipParams`), (1.6)–(1.7).
pub static MAXWELL_SLIP_FIELDS: &[FieldSpec] = &[
    given(ParamSpec {
        name: "elements",
        symbol: "n",
        kind: ParamKind::Int {
            default: crate::stage::hysteresis::maxwell_slip::DEFAULT_ELEMENTS as i64,
            min: 1,
            max: maxwell_slip::MAX_ELEMENTS as i64,
        },
        unit: "",
        equation: "(1.7)",
        doc: "number of elasto-slide elements when generated (typical 4–20); ignored with stiffness",
    }),
    derived(ParamSpec::real(
        "slip_max_v",
        "δ_n",
        maxwell_slip::SLIP_MAX_FRACTION * V_MAX,
        Bound::Open(0.0),
        ANY,
        "V",
        "(1.6)",
        "largest slip stretch μ_n N_n / k_n; absent: 0.4 of the range",
    )),
    given(ParamSpec {
        doc: "the widest gap between the major loop's branches, as a fraction of the range (typical 0.05–0.2); generated elements only",
        ..LOOP_WIDTH
    }),
    derived(ParamSpec::other(
        "stiffness",
        "k_i",
        "V/V",
        "(1.7)",
        "explicit spring stiffnesses, each in (0, 1), Σ k_i < 1, at most 256, with break_force_v; absent: generated",
    )),
    derived(ParamSpec::other(
        "break_force_v",
        "μ_i N_i",
        "V",
        "(1.6)",
        "explicit break forces ≥ 0, one per element; absent: generated",
    )),
];

/// The parameter table of each hysteresis model, in `HysteresisKind::ALL`'s
/// order (the linear stage has none); its `[stage]` key is
/// `HysteresisKind::table`.
pub static HYSTERESIS_FIELDS: &[(crate::stage::HysteresisKind, &[FieldSpec])] = &[
    (
        crate::stage::HysteresisKind::PrandtlIshlinskii,
        PRANDTL_ISHLINSKII_FIELDS,
    ),
    (crate::stage::HysteresisKind::BoucWen, BOUC_WEN_FIELDS),
    (crate::stage::HysteresisKind::Preisach, PREISACH_FIELDS),
    (
        crate::stage::HysteresisKind::MaxwellSlip,
        MAXWELL_SLIP_FIELDS,
    ),
];

/// The keys of `[stage.creep_model]` (`stage::creep::CreepParams`), Sec. 1.2.2.
pub static CREEP_FIELDS: &[FieldSpec] = &[
    given(ParamSpec::real(
        "rate_per_decade",
        "γ",
        crate::stage::creep::CreepParams::DEFAULT.rate_per_decade,
        ZERO,
        Bound::Closed(0.1),
        "",
        "",
        "drift per decade of time, as a fraction of the step (typical 0.01–0.02)",
    )),
    given(ParamSpec::real(
        "tau_min_s",
        "τ_min",
        crate::stage::creep::CreepParams::DEFAULT.tau_min_s,
        Bound::Closed(0.002),
        Bound::Closed(1000.0),
        "s",
        "",
        "the fastest element's time constant: creep shows about this long after a step",
    )),
    given(ParamSpec::real(
        "tau_max_s",
        "τ_max",
        crate::stage::creep::CreepParams::DEFAULT.tau_max_s,
        ANY,
        Bound::Closed(1e7),
        "s",
        "",
        "the slowest element's time constant, above tau_min_s: creep stops after a few of these",
    )),
    given(ParamSpec {
        name: "elements_per_decade",
        symbol: "ρ",
        kind: ParamKind::Int {
            default: crate::stage::creep::CreepParams::DEFAULT.elements_per_decade as i64,
            min: 1,
            max: 8,
        },
        unit: "",
        equation: "",
        doc: CREEP_COUNT_DOC,
    }),
];

const CREEP_COUNT_DOC: &str = "elements per decade of time constant; at most 32 elements in all";
const _: () = assert!(CREEP_MAX_ELEMENTS == 32);

/// The keys of one `[[stage.disturbance]]` (`stage::DisturbanceConfig`).
pub static DISTURBANCE_FIELDS: &[FieldSpec] = &[
    required(ParamSpec::choice(
        "kind",
        "impulse",
        &["impulse", "step", "sine"],
        "",
        "impulse: a pulse of duration_s; step: from at_s on; sine: amplitude·sin(2πf(t − at_s))",
    )),
    given(ParamSpec::real(
        "at_s",
        "",
        0.0,
        ANY,
        ANY,
        "s",
        "",
        "start time",
    )),
    required(ParamSpec::real(
        "amplitude_um",
        "",
        0.0,
        ANY,
        ANY,
        "µm",
        "",
        "amplitude, as output-equivalent displacement (the static deflection it would cause)",
    )),
    given(ParamSpec::real(
        "duration_s",
        "",
        0.01,
        ZERO,
        ANY,
        "s",
        "",
        "width of an impulse",
    )),
    given(ParamSpec::real(
        "frequency_hz",
        "f",
        1.0,
        ANY,
        ANY,
        "Hz",
        "",
        "frequency of a sine",
    )),
];

const REF_AMPLITUDE: FieldSpec = required(ParamSpec::real(
    "amplitude_um",
    "A",
    4.0,
    ANY,
    ANY,
    "µm",
    "",
    "amplitude",
));
const REF_PHASE: FieldSpec = given(ParamSpec::real(
    "phase_rad",
    "φ",
    0.0,
    ANY,
    ANY,
    "rad",
    "",
    "phase",
));
const REF_OFFSET: FieldSpec = given(ParamSpec::real(
    "offset_um",
    "",
    0.0,
    ANY,
    ANY,
    "µm",
    "",
    "offset",
));
const REF_LOW: FieldSpec = required(ParamSpec::real(
    "low_um", "", 2.0, ANY, ANY, "µm", "", "low end",
));
const REF_HIGH: FieldSpec = required(ParamSpec::real(
    "high_um", "", 10.0, ANY, ANY, "µm", "", "high end",
));
const REF_REPEAT: FieldSpec = required(ParamSpec::real(
    "frequency_hz",
    "f",
    5.0,
    Bound::Open(0.0),
    ANY,
    "Hz",
    "",
    "repetition frequency",
));

/// The keys of `[reference]` of each kind (`reference::ReferenceConfig`),
/// without `kind` itself.
pub static REFERENCE_FIELDS: &[(&str, &[FieldSpec])] = &[
    (
        "step",
        &[
            given(ParamSpec::real(
                "from_um",
                "",
                0.0,
                ANY,
                ANY,
                "µm",
                "",
                "value before the step",
            )),
            required(ParamSpec::real(
                "to_um",
                "",
                5.0,
                ANY,
                ANY,
                "µm",
                "",
                "value after the step",
            )),
            given(ParamSpec::real(
                "at_s",
                "",
                0.0,
                ZERO,
                ANY,
                "s",
                "",
                "step time",
            )),
        ],
    ),
    (
        "sine",
        &[
            REF_AMPLITUDE,
            required(ParamSpec::real(
                "frequency_hz",
                "f",
                10.0,
                ZERO,
                ANY,
                "Hz",
                "",
                "frequency; the thesis's standard sine is 4 sin(2π·10t − π/2) + 6",
            )),
            REF_PHASE,
            REF_OFFSET,
        ],
    ),
    (
        "multisine",
        &[
            REF_OFFSET,
            required(ParamSpec::other(
                "component",
                "",
                "",
                "",
                "the sine components ([[reference.component]], see COMPONENT_FIELDS), at least one",
            )),
        ],
    ),
    (
        "chirp",
        &[
            REF_AMPLITUDE,
            given(ParamSpec::real(
                "amplitude_rate_um_per_s",
                "A′",
                0.0,
                ANY,
                ANY,
                "µm/s",
                "Fig. 2.11",
                "growth of the amplitude: (A + A′t) sin(2π(f + f′t)t + φ) + offset",
            )),
            required(ParamSpec::real(
                "frequency_hz",
                "f",
                1.0,
                ANY,
                ANY,
                "Hz",
                "Fig. 2.11",
                "frequency at t = 0",
            )),
            given(ParamSpec::real(
                "frequency_rate_hz_per_s",
                "f′",
                0.0,
                ANY,
                ANY,
                "Hz/s",
                "Fig. 2.11",
                "sweep rate of the frequency, as the thesis writes the chirp (Fig. 2.11, 3.19, 3.27)",
            )),
            REF_PHASE,
            REF_OFFSET,
        ],
    ),
    ("sawtooth", &[REF_LOW, REF_HIGH, REF_REPEAT]),
    ("triangle", &[REF_LOW, REF_HIGH, REF_REPEAT]),
    (
        "samples",
        &[
            derived(ParamSpec::other(
                "values_um",
                "y_d",
                "µm",
                "",
                "the samples, one a sample period (the last one is held); absent: read from file",
            )),
            derived(ParamSpec::other(
                "file",
                "",
                "",
                "",
                "a CSV file (one column, or t_s,y_d_um), read by the host into values_um",
            )),
        ],
    ),
];

/// The keys of one `[[reference.component]]` of a multisine
/// (`reference::SineComponent`).
pub static COMPONENT_FIELDS: &[FieldSpec] = &[
    required(ParamSpec::real(
        "amplitude_um",
        "A",
        1.0,
        ANY,
        ANY,
        "µm",
        "",
        "amplitude",
    )),
    required(ParamSpec::real(
        "frequency_hz",
        "f",
        1.0,
        ANY,
        ANY,
        "Hz",
        "",
        "frequency",
    )),
    REF_PHASE,
];

/// The keys of `[reference]` of a kind, or `None` for an unknown kind.
pub fn reference_fields(kind: &str) -> Option<&'static [FieldSpec]> {
    REFERENCE_FIELDS
        .iter()
        .find(|(k, _)| *k == kind)
        .map(|(_, f)| *f)
}

// ---------------------------------------------------------------- signals

/// Where the lab draws a controller signal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum Plot {
    /// In a small panel of its own, shared with the signals of the same group
    /// (the predictions r̂_1 … r̂_20 of the pseudo MPC share one).
    Panel {
        /// The panel's name.
        group: &'static str,
    },
    /// On the tracking-error panel, as the upper bound of the prescribed
    /// performance zone (3.50)–(3.61) e must stay in.
    ErrorUpper,
    /// On the tracking-error panel, as the lower bound of that zone.
    ErrorLower,
}

/// What a controller signal (a column of the trace after `e`) is and how
/// to draw it: the signal's counterpart of [`ParamSpec`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SignalSpec {
    /// The column name, e.g. `zone_upper`.
    pub name: &'static str,
    /// The thesis's symbol, e.g. `S_k`, or "".
    pub symbol: &'static str,
    /// Unit, or "" for dimensionless.
    pub unit: &'static str,
    /// The equation that defines it, or "".
    pub equation: &'static str,
    /// One line saying what it is.
    pub doc: &'static str,
    /// Where the lab draws it.
    pub plot: Plot,
}

impl SignalSpec {
    /// A signal drawn in a small panel of its own (its group is its name).
    pub const fn panel(
        name: &'static str,
        symbol: &'static str,
        unit: &'static str,
        equation: &'static str,
        doc: &'static str,
    ) -> Self {
        Self {
            name,
            symbol,
            unit,
            equation,
            doc,
            plot: Plot::Panel { group: name },
        }
    }
}

const fn sig(
    name: &'static str,
    symbol: &'static str,
    unit: &'static str,
    equation: &'static str,
    doc: &'static str,
) -> SignalSpec {
    SignalSpec::panel(name, symbol, unit, equation, doc)
}

/// The signal names that mean the same thing in every law that has them,
/// once. A name whose meaning is a law's own (the sliding variable `s`,
/// defined by each sliding-mode law differently) is not here: the law
/// declares it in its registry entry ([`crate::control::LawInfo::signal_specs`]).
/// The pseudo MPC's `r_1` … `r_20` are the family `r_N` ([`signal_spec`]).
static SIGNALS: &[SignalSpec] = &[
    sig(
        "p_hat",
        "p̂_k",
        "µm",
        "(2.16)",
        "the disturbance estimate, output-equivalent",
    ),
    sig(
        "epsilon",
        "ε_k",
        "µm",
        "(3.24)",
        "the integral of the error in the sliding variable: ε_k = ε_{k−1} + K_I Ts e_k",
    ),
    sig("u_sw", "", "V", "(3.7)", "the switching term's share of u"),
    sig(
        "lambda_var",
        "Λ_k",
        "µm",
        "(4.38)",
        "the fractional variable Λ_k = e_k + Ξ_k, whose increment is the sliding variable",
    ),
    sig(
        "foi",
        "Ξ_k",
        "µm",
        "(4.39)",
        "the fractional-order integral of the error, scaled by K_I",
    ),
    sig(
        "ki_fuzzy",
        "K_I",
        "",
        "(4.53)–(4.56)",
        "K_I as the fuzzy block schedules it",
    ),
    sig(
        "alpha_fuzzy",
        "α",
        "",
        "(4.53)–(4.56)",
        "α as the fuzzy block schedules it",
    ),
    sig("p_term", "", "V", "", "the proportional term's share of u"),
    sig("i_term", "", "V", "", "the integral term's share of u"),
    sig("d_term", "", "V", "", "the derivative term's share of u"),
    sig("tau", "τ_k", "", "(3.64)", "the transformed error"),
    sig("mu", "μ_k", "µm", "(3.56)", "the performance function"),
    sig(
        "in_zone",
        "",
        "",
        "(3.50)–(3.61)",
        "1 while e is inside the prescribed zone, else 0",
    ),
    SignalSpec {
        plot: Plot::ErrorUpper,
        ..sig(
            "zone_upper",
            "",
            "µm",
            "(3.50)–(3.61)",
            "the upper bound of the prescribed performance zone",
        )
    },
    SignalSpec {
        plot: Plot::ErrorLower,
        ..sig(
            "zone_lower",
            "",
            "µm",
            "(3.50)–(3.61)",
            "the lower bound of the prescribed performance zone",
        )
    },
    sig("delta", "δ_k", "µm", "", "the integral of the error (Σ e)"),
    sig("u_ff", "", "V", "", "the feedforward part of u"),
];

/// The family `r_N`: the pseudo MPC's predicted references.
const R_FAMILY: SignalSpec = SignalSpec {
    plot: Plot::Panel { group: "r" },
    ..sig(
        "r",
        "r̂",
        "µm",
        "(2.74)",
        "a prediction of the pseudo MPC (those past N_p stay 0)",
    )
};

/// The spec of the signal `name` of the law `law`: the law's own
/// ([`crate::control::LawInfo::signal_specs`]) if it declares one, else the
/// shared one ([`signal_spec`]); `None` for a name neither knows (a test
/// checks that every law's signals have one).
pub fn law_signal_spec(law: &crate::control::LawInfo, name: &'static str) -> Option<SignalSpec> {
    law.signal_specs
        .iter()
        .find(|s| s.name == name)
        .copied()
        .or_else(|| signal_spec(name))
}

/// The shared spec of the signal `name` (one that means the same in every
/// law), with `name` as its name; `None` for a name no law shares.
pub fn signal_spec(name: &'static str) -> Option<SignalSpec> {
    if let Some(s) = SIGNALS.iter().find(|s| s.name == name) {
        return Some(*s);
    }
    let n = name.strip_prefix("r_")?;
    (!n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
        .then_some(SignalSpec { name, ..R_FAMILY })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const LAMBDA: ParamSpec = ParamSpec::real(
        "lambda",
        "λ",
        0.1,
        Bound::Open(0.0),
        Bound::Open(1.0),
        "",
        "(3.1)",
        "convergence rate",
    );

    fn table(pairs: &[(&str, Value)]) -> Params {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect()
    }

    /// An absent key takes the default; a present one is range checked with its equation named.
    #[test]
    fn real_default_and_range() {
        let t = table(&[]);
        let mut r = ParamReader::new(&t, "controller", &[]);
        assert_eq!(r.real(&LAMBDA), Ok(0.1));
        let t = table(&[("lambda", Value::Float(1.5))]);
        let mut r = ParamReader::new(&t, "controller", &[]);
        let e = r.real(&LAMBDA).unwrap_err().to_string();
        assert_eq!(
            e,
            "controller.lambda = 1.5: out of range, allowed (0, 1) (3.1)"
        );
    }

    /// A key no getter asked for is refused, naming the table and the accepted keys.
    #[test]
    fn unknown_key_refused() {
        let t = table(&[
            ("lamda", Value::Float(0.5)),
            ("kind", Value::Str("dsmc".into())),
        ]);
        let mut r = ParamReader::new(&t, "controller", &["kind"]);
        r.real(&LAMBDA).unwrap();
        let e = r.finish().unwrap_err().to_string();
        assert_eq!(
            e,
            "controller.lamda: unknown key (expected one of: kind, lambda)"
        );
    }

    /// A key read twice is listed once among the accepted keys.
    #[test]
    fn known_keys_listed_once() {
        let t = table(&[("x", Value::Float(0.5))]);
        let mut r = ParamReader::new(&t, "controller", &[]);
        let _ = r.raw(&LAMBDA);
        r.real(&LAMBDA).unwrap();
        let e = r.finish().unwrap_err().to_string();
        assert_eq!(e, "controller.x: unknown key (expected one of: lambda)");
    }

    /// A string where a number belongs is a type error.
    #[test]
    fn wrong_type_refused() {
        let t = table(&[("lambda", Value::Str("x".into()))]);
        let mut r = ParamReader::new(&t, "controller", &[]);
        assert!(matches!(
            r.real(&LAMBDA),
            Err(ConfigError::WrongType { .. })
        ));
    }
}

/// The fixed tables' specs against the config types and their `validate`:
/// a spec that drifts from the code it describes fails here.
#[cfg(all(test, feature = "text"))]
#[allow(clippy::unwrap_used)]
mod field_tests {
    use super::*;
    use crate::reference::ReferenceConfig;
    use crate::stage::StageConfig;
    use serde_json::{Map, Value as J, json};

    fn names(f: &[FieldSpec]) -> Vec<&'static str> {
        let mut v: Vec<_> = f.iter().map(|f| f.spec.name).collect();
        v.sort_unstable();
        v
    }

    fn keys(v: &J) -> Vec<String> {
        let mut k: Vec<_> = v.as_object().unwrap().keys().cloned().collect();
        k.sort_unstable();
        k
    }

    /// A value of the spec's kind: the default, or for `Other` a sample the
    /// table accepts.
    fn sample(s: &ParamSpec, other: &J) -> J {
        match s.kind {
            ParamKind::Real { default, .. } => json!(default),
            ParamKind::Int { default, .. } => json!(default),
            ParamKind::Bool { default } => json!(default),
            ParamKind::Choice { default, .. } => json!(default),
            ParamKind::Other => other[s.name].clone(),
        }
    }

    fn full_stage() -> StageConfig {
        StageConfig {
            u_min_v: Some(0.0),
            u_max_v: Some(60.0),
            hysteresis: Some(crate::stage::HysteresisKind::BoucWen),
            creep: Some(true),
            noise_um: Some(0.001),
            disturbance: serde_json::from_value(json!([{"kind": "step", "amplitude_um": 1.0}]))
                .unwrap(),
            model: Some(Default::default()),
            prandtl_ishlinskii: Some(Default::default()),
            bouc_wen: Some(Default::default()),
            preisach: Some(Default::default()),
            maxwell_slip: Some(Default::default()),
            creep_model: Some(Default::default()),
            ..StageConfig::default()
        }
    }

    /// Every key `[stage]` can hold has a spec, and every spec's key and
    /// value are accepted by the table.
    #[test]
    fn stage_specs_name_every_key() {
        let full = serde_json::to_value(full_stage()).unwrap();
        assert_eq!(keys(&full), names(STAGE_FIELDS));
        let mut o = Map::new();
        for f in STAGE_FIELDS {
            o.insert(f.spec.name.into(), sample(&f.spec, &full));
        }
        let s: StageConfig = serde_json::from_value(J::Object(o)).unwrap();
        s.validate().unwrap();
    }

    /// The choices of `preset` and `hysteresis` are the enums' names, every one.
    #[test]
    fn stage_choices_are_the_enums() {
        for f in STAGE_FIELDS {
            if let ParamKind::Choice { default, options } = f.spec.kind {
                assert!(options.contains(&default), "{}", f.spec.name);
                for o in options {
                    let s: Result<StageConfig, _> =
                        serde_json::from_value(json!({ f.spec.name: o }));
                    assert!(s.is_ok(), "stage.{} = {o}", f.spec.name);
                }
            }
        }
        let n = |f: &str| match STAGE_FIELDS
            .iter()
            .find(|s| s.spec.name == f)
            .unwrap()
            .spec
            .kind
        {
            ParamKind::Choice { options, .. } => options.len(),
            _ => 0,
        };
        assert_eq!(n("preset"), 2);
        assert_eq!(n("hysteresis"), 5);
        // One more option than the enum has is refused.
        assert!(serde_json::from_value::<StageConfig>(json!({"hysteresis": "dahl"})).is_err());
    }

    /// The disturbance's specs: its keys, its required ones, its defaults.
    #[test]
    fn disturbance_specs_match_the_type() {
        let mut o = Map::new();
        for f in DISTURBANCE_FIELDS {
            o.insert(f.spec.name.into(), sample(&f.spec, &J::Null));
        }
        let d: crate::stage::DisturbanceConfig = serde_json::from_value(J::Object(o)).unwrap();
        assert_eq!(
            keys(&serde_json::to_value(&d).unwrap()),
            names(DISTURBANCE_FIELDS)
        );
        check_absent(
            DISTURBANCE_FIELDS,
            json!({"kind": "impulse", "amplitude_um": 0.0}),
            |v| {
                serde_json::from_value::<crate::stage::DisturbanceConfig>(v)
                    .map(|d| serde_json::to_value(d).unwrap())
                    .map_err(|e| e.to_string())
            },
        );
    }

    /// For each key: absent, a required key is refused, any other takes its
    /// spec's default (`Default`) or is left out (`Derived`).
    fn check_absent(fields: &[FieldSpec], full: J, parse: impl Fn(J) -> Result<J, String>) {
        let mut all = full.as_object().unwrap().clone();
        for f in fields {
            if !all.contains_key(f.spec.name) {
                all.insert(f.spec.name.into(), sample(&f.spec, &full));
            }
        }
        for f in fields {
            let mut o = all.clone();
            o.remove(f.spec.name);
            let r = parse(J::Object(o));
            match f.absent {
                Absent::Required => assert!(r.is_err(), "{} absent must be refused", f.spec.name),
                Absent::Default => {
                    let v = r.unwrap();
                    let want = sample(&f.spec, &J::Null);
                    assert_eq!(v[f.spec.name], want, "default of {}", f.spec.name);
                }
                Absent::Derived => {
                    r.unwrap();
                }
            }
        }
    }

    fn other_samples(kind: &str) -> J {
        match kind {
            "multisine" => json!({"component": [{"amplitude_um": 1.0, "frequency_hz": 2.0}]}),
            "samples" => json!({"values_um": [1.0, 2.0], "file": "y.csv"}),
            _ => json!({}),
        }
    }

    /// Every reference kind has specs naming exactly its keys, each required
    /// key refused when absent and each default the one the type applies.
    #[test]
    fn reference_specs_match_every_kind() {
        let kinds: Vec<_> = REFERENCE_FIELDS.iter().map(|(k, _)| *k).collect();
        assert_eq!(
            kinds,
            [
                "step",
                "sine",
                "multisine",
                "chirp",
                "sawtooth",
                "triangle",
                "samples"
            ]
        );
        for (kind, fields) in REFERENCE_FIELDS {
            let other = other_samples(kind);
            let mut o = Map::new();
            o.insert("kind".into(), json!(kind));
            for f in *fields {
                o.insert(f.spec.name.into(), sample(&f.spec, &other));
            }
            let r: ReferenceConfig = serde_json::from_value(J::Object(o.clone())).unwrap();
            assert_eq!(r.kind(), *kind);
            let mut back = keys(&serde_json::to_value(&r).unwrap());
            back.retain(|k| k != "kind");
            assert_eq!(back, names(fields), "{kind}");
            check_absent(fields, J::Object(o), |v| {
                serde_json::from_value::<ReferenceConfig>(v)
                    .map(|r| serde_json::to_value(r).unwrap())
                    .map_err(|e| e.to_string())
            });
        }
        assert!(reference_fields("chirp").is_some());
        assert!(reference_fields("chirps").is_none());
    }

    /// A multisine component's specs match `SineComponent`.
    #[test]
    fn component_specs_match_the_type() {
        let full = json!({"amplitude_um": 1.0, "frequency_hz": 2.0, "phase_rad": 0.5});
        let c: crate::reference::SineComponent = serde_json::from_value(full.clone()).unwrap();
        assert_eq!(
            keys(&serde_json::to_value(c).unwrap()),
            names(COMPONENT_FIELDS)
        );
        check_absent(COMPONENT_FIELDS, full, |v| {
            serde_json::from_value::<crate::reference::SineComponent>(v)
                .map(|r| serde_json::to_value(r).unwrap())
                .map_err(|e| e.to_string())
        });
    }

    /// Each stated bound is the one `validate` applies: the bound itself
    /// (closed) is accepted, a value past it is refused at the key's path.
    fn check_bounds(
        fields: &[FieldSpec],
        prefix: &str,
        validate: impl Fn(&str, f64) -> Result<(), ConfigError>,
    ) {
        for f in fields {
            let ParamKind::Real { min, max, .. } = f.spec.kind else {
                continue;
            };
            let path = format!("{prefix}{}", f.spec.name);
            for (b, past) in [(min, -1.0), (max, 1.0)] {
                let (x, open) = match b {
                    Bound::None => {
                        // Unbounded: a large value either way is accepted.
                        assert!(validate(f.spec.name, 1.0e6 * past).is_ok(), "{path}");
                        continue;
                    }
                    Bound::Closed(x) => (x, false),
                    Bound::Open(x) => (x, true),
                };
                assert_eq!(validate(f.spec.name, x).is_err(), open, "{path} = {x}");
                let e = validate(f.spec.name, x + past).unwrap_err();
                assert_eq!(e.path(), path);
            }
        }
    }

    /// The stage's and disturbance's bounds are `StageConfig::validate`'s.
    #[test]
    fn stage_bounds_are_validates() {
        check_bounds(STAGE_FIELDS, "stage.", |k, x| {
            // u_min_v/u_max_v: their only rule besides finiteness is their
            // order, so the other end is set far away.
            let other = match k {
                "u_min_v" => json!({ "u_max_v": 1e9 }),
                "u_max_v" => json!({ "u_min_v": -1e9 }),
                _ => json!({}),
            };
            let mut o = other;
            o[k] = json!(x);
            let s: StageConfig = serde_json::from_value(o).unwrap();
            s.validate()
        });
        check_bounds(DISTURBANCE_FIELDS, "stage.disturbance[0].", |k, x| {
            let mut d = json!({"kind": "impulse", "amplitude_um": 1.0});
            d[k] = json!(x);
            let s: StageConfig = serde_json::from_value(json!({ "disturbance": [d] })).unwrap();
            s.validate()
        });
    }

    /// Every reference kind's bounds are `ReferenceConfig::validate`'s.
    #[test]
    fn reference_bounds_are_validates() {
        for (kind, fields) in REFERENCE_FIELDS {
            let other = other_samples(kind);
            check_bounds(fields, "reference.", |k, x| {
                let mut o = Map::new();
                o.insert("kind".into(), json!(kind));
                for f in *fields {
                    o.insert(f.spec.name.into(), sample(&f.spec, &other));
                }
                o.remove("file");
                o.insert(k.into(), json!(x));
                let r: ReferenceConfig = serde_json::from_value(J::Object(o)).unwrap();
                r.validate()
            });
        }
    }

    /// `[run]`'s specs name every key of `RunConfig`, and each absent key
    /// takes the spec's default.
    #[test]
    fn run_specs_match_the_type() {
        use crate::experiment::RunConfig;
        let full = serde_json::to_value(RunConfig::default()).unwrap();
        assert_eq!(keys(&full), names(RUN_FIELDS));
        check_absent(RUN_FIELDS, full, |v| {
            serde_json::from_value::<RunConfig>(v)
                .map(|r| serde_json::to_value(r).unwrap())
                .map_err(|e| e.to_string())
        });
    }

    /// `[run]`'s bounds are `Experiment::new`'s, and so are the rules
    /// between its keys that the docs state (at most MAX_SAMPLES samples,
    /// the steady state below the duration).
    #[test]
    fn run_bounds_are_experiment_news() {
        use crate::experiment::{Experiment, ExperimentFile, MAX_SAMPLES};
        let new = |run: J| {
            let f = ExperimentFile {
                run: serde_json::from_value(run).unwrap(),
                ..ExperimentFile::default()
            };
            Experiment::new(f).map(|_| ())
        };
        check_bounds(RUN_FIELDS, "run.", |k, x| {
            // Each key alone: the others where no rule between keys binds
            // (Ts = 1 s leaves room for long durations and steady states).
            let mut run =
                json!({"sample_time_s": 1.0, "duration_s": 4.0e6, "steady_state_from_s": 0.5});
            if k == "sample_time_s" {
                run = json!({ k: x });
            }
            run[k] = json!(x);
            new(run)
        });
        let path = |r: Result<(), ConfigError>| r.unwrap_err().path().to_string();
        let max = MAX_SAMPLES as f64;
        assert!(new(json!({"sample_time_s": 1.0, "duration_s": max})).is_ok());
        let e = new(json!({"sample_time_s": 1.0, "duration_s": max + 1.0}));
        assert_eq!(path(e), "run.duration_s");
        let e = new(json!({"duration_s": 1.0, "steady_state_from_s": 1.0}));
        assert_eq!(path(e), "run.steady_state_from_s");
        assert!(new(json!({"duration_s": 1.0, "steady_state_from_s": 0.999})).is_ok());
        let doc = |n: &str| {
            RUN_FIELDS
                .iter()
                .find(|f| f.spec.name == n)
                .unwrap()
                .spec
                .doc
        };
        assert!(doc("duration_s").contains("72,000,000"));
        assert_eq!(MAX_SAMPLES, 72_000_000);
        assert!(doc("steady_state_from_s").contains("below duration_s"));
    }

    use crate::stage::HysteresisKind;
    use crate::stage::creep::CreepParams;
    use crate::stage::hysteresis::{
        BoucWenParams, Hysteresis, MaxwellSlipParams, PiParams, PreisachParams,
    };

    /// Every model table with every key given (a struct literal without
    /// `..`: a new key fails to compile here until it has a spec).
    fn full_models() -> Vec<(&'static str, J)> {
        fn v<T: Serialize>(x: T) -> J {
            serde_json::to_value(x).unwrap()
        }
        alloc::vec![
            (
                "prandtl_ishlinskii",
                v(PiParams {
                    operators: 10,
                    r_max_v: Some(26.0),
                    density_scale_v: Some(9.75),
                    loop_width: 0.12,
                    thresholds_v: alloc::vec![5.0, 10.0],
                    weights: alloc::vec![0.1, 0.1],
                    linear_gain: Some(0.7),
                    centre_v: Some(32.5),
                }),
            ),
            (
                "bouc_wen",
                v(BoucWenParams {
                    alpha: 0.6,
                    a: 1.0,
                    beta: 0.095,
                    gamma: 0.095,
                    n: 1.0,
                    d: 1.0,
                    k: Some(1.0),
                }),
            ),
            (
                "preisach",
                v(PreisachParams {
                    grid: 20,
                    width_v: Some(22.75),
                    centre_spread_v: Some(30.0),
                    loop_width: 0.12,
                    smooth: true,
                }),
            ),
            (
                "maxwell_slip",
                v(MaxwellSlipParams {
                    elements: 8,
                    slip_max_v: Some(26.0),
                    loop_width: 0.12,
                    stiffness: alloc::vec![0.1, 0.2],
                    break_force_v: alloc::vec![1.0, 2.0],
                }),
            ),
            (
                "creep_model",
                v(CreepParams {
                    rate_per_decade: 0.015,
                    tau_min_s: 0.5,
                    tau_max_s: 1000.0,
                    elements_per_decade: 2,
                }),
            ),
        ]
    }

    /// Every model table's specs, by its `[stage]` key.
    fn model_fields() -> Vec<(&'static str, &'static [FieldSpec])> {
        let mut v: Vec<_> = HYSTERESIS_FIELDS
            .iter()
            .map(|(k, f)| (k.table().unwrap(), *f))
            .collect();
        v.push(("creep_model", CREEP_FIELDS));
        v
    }

    /// The table's own parse: its serde defaults, as `[stage]` reads it.
    fn parse_model(table: &str, v: J) -> Result<J, String> {
        let s: StageConfig =
            serde_json::from_value(json!({ table: v })).map_err(|e| e.to_string())?;
        let back = serde_json::to_value(s).unwrap();
        Ok(back[table].clone())
    }

    /// A `[stage]` that uses the table `table` (its model chosen, creep on).
    fn stage_using(table: &str, v: J) -> J {
        let mut s = json!({ table: v, "creep": true });
        if let Some(h) = HysteresisKind::ALL
            .iter()
            .find(|h| h.table() == Some(table))
        {
            s["hysteresis"] = json!(h.name());
        }
        s
    }

    fn experiment_with(stage: J) -> Result<(), ConfigError> {
        let f = crate::experiment::ExperimentFile {
            stage: serde_json::from_value(stage).unwrap(),
            ..crate::experiment::ExperimentFile::default()
        };
        crate::experiment::Experiment::new(f).map(|_| ())
    }

    /// Every hysteresis model but the linear one has a table of specs, in
    /// `HysteresisKind::ALL`'s order; each table's specs name exactly the
    /// keys of its type, and each absent key takes the spec's default.
    #[test]
    fn model_specs_match_the_types() {
        let kinds: Vec<_> = HYSTERESIS_FIELDS.iter().map(|(k, _)| *k).collect();
        let want: Vec<_> = HysteresisKind::ALL
            .into_iter()
            .filter(|k| k.table().is_some())
            .collect();
        assert_eq!(kinds, want);
        let fields = model_fields();
        for (table, full) in full_models() {
            let (_, f) = fields.iter().find(|(t, _)| *t == table).unwrap();
            assert_eq!(keys(&full), names(f), "{table}");
            check_absent(f, full, |v| parse_model(table, v));
        }
    }

    /// A derived real's default is the value the model takes when the key is
    /// absent, on the default range: the model built with it is the same,
    /// bit for bit (a default outside the key's range says that no value
    /// gives the absent key's model).
    #[test]
    fn model_derived_defaults_are_the_models() {
        for (kind, fields) in HYSTERESIS_FIELDS {
            let table = kind.table().unwrap();
            let model = |v: J| {
                let s: StageConfig = serde_json::from_value(json!({ table: v })).unwrap();
                alloc::format!("{:?}", Hysteresis::new(*kind, &s, V_MAX).unwrap())
            };
            let absent = model(json!({}));
            for f in *fields {
                let ParamKind::Real { default, min, max } = f.spec.kind else {
                    continue;
                };
                if f.absent != Absent::Derived || !in_range(default, min, max) {
                    continue;
                }
                let given = model(json!({ f.spec.name: default }));
                assert_eq!(given, absent, "{table}.{}", f.spec.name);
            }
        }
    }

    /// Each model table's stated bounds are what `Experiment::new` accepts
    /// of the key alone (the rest at the defaults): a closed bound is
    /// accepted, an open one refused, a value past either refused at the
    /// key's path; an unbounded side takes a value a quarter past the
    /// default (rules between keys bind before a far value).
    #[test]
    fn model_bounds_are_experiment_news() {
        for (table, fields) in model_fields() {
            let at = |k: &str, x: J| {
                let mut t = json!({ k: x });
                // τ_min's bounds with τ_max above them (the rule between the two).
                if k == "tau_min_s" {
                    t["tau_max_s"] = json!(1e7);
                }
                experiment_with(stage_using(table, t))
            };
            for f in fields {
                let name = f.spec.name;
                let path = alloc::format!("stage.{table}.{name}");
                match f.spec.kind {
                    ParamKind::Real { default, min, max } => {
                        for (b, past) in [(min, -1.0), (max, 1.0)] {
                            let (x, open) = match b {
                                Bound::None => {
                                    let step = if default == 0.0 {
                                        1.0
                                    } else {
                                        0.25 * libm::fabs(default)
                                    };
                                    let far = default + past * step;
                                    assert!(at(name, json!(far)).is_ok(), "{path} = {far}");
                                    continue;
                                }
                                Bound::Closed(x) => (x, false),
                                Bound::Open(x) => (x, true),
                            };
                            assert_eq!(at(name, json!(x)).is_err(), open, "{path} = {x}");
                            let e = at(name, json!(x + past)).unwrap_err();
                            assert_eq!(e.path(), path);
                        }
                    }
                    ParamKind::Int { min, max, .. } => {
                        assert!(at(name, json!(min)).is_ok(), "{path} = {min}");
                        assert!(at(name, json!(max)).is_ok(), "{path} = {max}");
                        // Below 0, an unsigned key is refused by its parse.
                        if min > 0 {
                            assert_eq!(at(name, json!(min - 1)).unwrap_err().path(), path);
                        }
                        assert_eq!(at(name, json!(max + 1)).unwrap_err().path(), path);
                    }
                    _ => {}
                }
            }
        }
        // The rules between keys that the docs state.
        let at = |table: &str, v: J| {
            experiment_with(stage_using(table, v)).map_err(|e| e.path().to_string())
        };
        assert_eq!(
            at("creep_model", json!({"tau_min_s": 10.0, "tau_max_s": 10.0})),
            Err("stage.creep_model.tau_max_s".into())
        );
        assert_eq!(
            at("bouc_wen", json!({"gamma": -0.095})),
            Err("stage.bouc_wen.gamma".into())
        );
        assert_eq!(
            at("prandtl_ishlinskii", json!({"r_max_v": 400.0})),
            Err("stage.prandtl_ishlinskii.r_max_v".into())
        );
    }

    /// The chirp's rates carry their own units (the lab once showed "s").
    #[test]
    fn chirp_rates_have_rate_units() {
        let f = reference_fields("chirp").unwrap();
        let unit = |n: &str| f.iter().find(|f| f.spec.name == n).unwrap().spec.unit;
        assert_eq!(unit("amplitude_rate_um_per_s"), "µm/s");
        assert_eq!(unit("frequency_rate_hz_per_s"), "Hz/s");
        assert_eq!(unit("frequency_hz"), "Hz");
    }

    /// Every signal of every law has a spec; the zone bounds are drawn on the
    /// error panel, nothing else is.
    #[test]
    fn every_law_signal_has_a_spec() {
        for l in crate::control::LAWS {
            for n in l.signals {
                let s = law_signal_spec(l, n).unwrap_or_else(|| panic!("{}: signal {n}", l.kind));
                assert_eq!(s.name, *n);
                let on_e = matches!(s.plot, Plot::ErrorUpper | Plot::ErrorLower);
                assert_eq!(on_e, n.starts_with("zone_"), "{n}");
                assert!(!s.doc.is_empty(), "{}: {n}", l.kind);
            }
            // A law's own spec is of a signal it has, and not a shared name.
            for s in l.signal_specs {
                assert!(l.signals.contains(&s.name), "{}: {}", l.kind, s.name);
                assert_eq!(signal_spec(s.name), None, "{}: {}", l.kind, s.name);
            }
        }
        assert_eq!(
            signal_spec("r_12").unwrap().plot,
            Plot::Panel { group: "r" }
        );
        assert_eq!(signal_spec("r_").map(|s| s.name), None);
        assert_eq!(signal_spec("nonsense"), None);
    }

    /// Each sliding-mode law's `s` is its own sliding variable, with the
    /// thesis's equation: (3.1), (3.23), (3.63), (4.45); no shared `s`.
    #[test]
    fn each_sliding_variable_has_its_equation() {
        assert_eq!(signal_spec("s"), None);
        let s_of = |kind: &str| {
            let l = crate::control::law(kind).unwrap();
            law_signal_spec(l, "s").unwrap()
        };
        let want = [
            ("dsmc", "(3.1)", "µm"),
            ("dismc", "(3.23)", "µm"),
            ("ppf-dsmc", "(3.63)", ""),
            ("dfismc", "(4.45)", "µm"),
        ];
        for (kind, eq, unit) in want {
            let s = s_of(kind);
            assert_eq!((s.equation, s.unit, s.symbol), (eq, unit, "S_k"), "{kind}");
        }
        let with_s: Vec<_> = crate::control::LAWS
            .iter()
            .filter(|l| l.signals.contains(&"s"))
            .map(|l| l.kind)
            .collect();
        assert_eq!(with_s, want.map(|w| w.0));
    }

    /// Every integer a spec states is one a JS number holds exactly: the lab
    /// reads the specs through serde-wasm-bindgen, which refuses wider ones
    /// (a seed range up to i64::MAX once kept the lab from loading).
    #[test]
    fn spec_integers_fit_a_js_number() {
        const JS_MAX: i64 = (1 << 53) - 1;
        let tables = STAGE_FIELDS
            .iter()
            .chain(RUN_FIELDS)
            .chain(CREEP_FIELDS)
            .chain(HYSTERESIS_FIELDS.iter().flat_map(|(_, f)| f.iter()))
            .chain(DISTURBANCE_FIELDS)
            .chain(COMPONENT_FIELDS)
            .chain(REFERENCE_FIELDS.iter().flat_map(|(_, f)| f.iter()))
            .map(|f| f.spec);
        let laws = crate::control::LAWS
            .iter()
            .flat_map(|l| l.params.iter().copied());
        for s in tables.chain(laws) {
            if let ParamKind::Int { default, min, max } = s.kind {
                for x in [default, min, max] {
                    assert!(x.abs() <= JS_MAX, "{} = {x}", s.name);
                }
            }
        }
    }

    /// A spec crosses to the lab as one flat object: the ParamSpec's keys and `absent`.
    #[test]
    fn field_spec_serialises_flat() {
        let v = serde_json::to_value(STAGE_FIELDS[3]).unwrap();
        assert_eq!(v["name"], "noise_um");
        assert_eq!(v["unit"], "µm RMS");
        assert_eq!(v["absent"], "derived");
        assert_eq!(v["kind"]["type"], "real");
        let z = serde_json::to_value(signal_spec("zone_upper").unwrap()).unwrap();
        assert_eq!(z["plot"]["type"], "error-upper");
    }
}
