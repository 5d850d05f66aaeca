//! Controller parameters: a loosely typed table read through typed specs.
//!
//! A controller's parameters arrive as a [`Params`] table (from TOML, JSON or
//! the lab). Each law declares its parameters once as [`ParamSpec`]s, with
//! default, range, unit, doc and equation; the same list drives validation
//! (through [`ParamReader`]), the lab's controller panel and `hw-bridge`'s
//! `tune` bounds. Adding a law means writing one such list, nothing per front end.
//!
//! This module is the reader only: the schema of each table (a law's
//! parameters, `[run]`, `[stage]`, `[reference]`) sits beside the type it
//! describes, as a list of [`ParamSpec`]s or [`FieldSpec`]s. A fixed
//! table's check applies each key's spec ([`ParamSpec::check_real`]), as a
//! law reads its keys through [`ParamReader`]: the range is stated once.

use alloc::collections::BTreeMap;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt;

use serde::de::{self, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::ser::{SerializeMap, SerializeSeq, Serializer};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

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
///
/// ```
/// use piezolab_core::params::{Bound, ParamReader, ParamSpec, Params, Value};
///
/// const GAIN: ParamSpec = ParamSpec::real(
///     "gain", "K", 0.5, Bound::Open(0.0), Bound::Closed(10.0), "", "", "a gain",
/// );
/// let mut table = Params::new();
/// // An absent key takes its default; a present one is checked.
/// let mut r = ParamReader::new(&table, "controller", &[]);
/// assert_eq!(r.real(&GAIN)?, 0.5);
/// table.insert("gain".into(), Value::Float(12.0));
/// let mut r = ParamReader::new(&table, "controller", &[]);
/// let e = r.real(&GAIN).unwrap_err();
/// assert_eq!(e.to_string(), "controller.gain = 12: out of range, allowed (0, 10]");
/// // A key no getter read is refused by finish.
/// table.clear();
/// table.insert("gian".into(), Value::Float(1.0));
/// let r = ParamReader::new(&table, "controller", &[]);
/// assert_eq!(r.finish().unwrap_err().path(), "controller.gian");
/// # Ok::<(), piezolab_core::ConfigError>(())
/// ```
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
/// Each table's list sits beside the type it describes
/// (`experiment::RUN_FIELDS`, `stage::fields`, `reference::REFERENCE_FIELDS`).
/// Each key's spec is the one statement of its range and default: the
/// table's check (`Experiment::new`, `StageConfig::validate`, the stage's
/// build, `ReferenceConfig::validate`) applies the range through
/// [`ParamSpec::check_real`], the type's serde default reads the spec's
/// default (or the type's `DEFAULT`, which the spec reads), and
/// `keys_are_fields!` holds the list to the type's fields at build time.
/// A bound `None` on both sides of a real means "any finite number".
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FieldSpec {
    /// The key's spec.
    #[serde(flatten)]
    pub spec: ParamSpec,
    /// What an absent key means.
    pub absent: Absent,
}

impl FieldSpec {
    /// A key whose absence means the spec's default.
    pub const fn given(spec: ParamSpec) -> Self {
        Self {
            spec,
            absent: Absent::Default,
        }
    }

    /// A key whose absence means a value derived elsewhere ([`Absent::Derived`]).
    pub const fn derived(spec: ParamSpec) -> Self {
        Self {
            spec,
            absent: Absent::Derived,
        }
    }

    /// A key that must be given.
    pub const fn required(spec: ParamSpec) -> Self {
        Self {
            spec,
            absent: Absent::Required,
        }
    }
}

impl ParamSpec {
    /// The default of a real spec (0 for any other kind): a type's serde
    /// default reads it here, so the spec states it once.
    pub const fn real_default(&self) -> f64 {
        match self.kind {
            ParamKind::Real { default, .. } => default,
            _ => 0.0,
        }
    }

    /// The limits `(min, max)` of an integer spec (`(0, 0)` for any other
    /// kind): for a check that words its range itself.
    pub const fn int_limits(&self) -> (i64, i64) {
        match self.kind {
            ParamKind::Int { min, max, .. } => (min, max),
            _ => (0, 0),
        }
    }

    /// The limits `(min, max)` of a real spec (unbounded for any other kind):
    /// for a check that adds a rule between keys.
    pub const fn real_limits(&self) -> (Bound, Bound) {
        match self.kind {
            ParamKind::Real { min, max, .. } => (min, max),
            _ => (Bound::None, Bound::None),
        }
    }

    /// Checks `x`, the value of this real key at `path`, against the
    /// spec's range: the one place a fixed table's range is applied. A key
    /// that takes any finite number refuses another as "not a finite
    /// number"; a bounded key refuses a value outside (a non-finite one
    /// too) with [`ConfigError::OutOfRange`], the spec's range and equation.
    /// Unlike [`ParamReader::real`], no magnitude cap: a table's own rules
    /// bound what they need.
    pub fn check_real(&self, path: impl Into<String>, x: f64) -> Result<f64, ConfigError> {
        self.check_real_noted(path, x, "")
    }

    /// As [`Self::check_real`], with `note` after the range of a refusal
    /// (why the range is what it is).
    pub fn check_real_noted(
        &self,
        path: impl Into<String>,
        x: f64,
        note: &str,
    ) -> Result<f64, ConfigError> {
        let ParamKind::Real { min, max, .. } = self.kind else {
            return Err(ConfigError::invalid(path, "internal: not a real parameter"));
        };
        if in_range(x, min, max) {
            return Ok(x);
        }
        if min == Bound::None && max == Bound::None {
            return Err(ConfigError::invalid(path, "not a finite number"));
        }
        Err(ConfigError::OutOfRange {
            path: path.into(),
            value: x,
            range: format!("{}{note}", format_range(min, max)),
            equation: self.equation,
        })
    }
}

/// Whether `fields` names exactly the keys `keys`, each once, in any order:
/// the compile-time check of `keys_are_fields!`.
pub(crate) const fn names_exactly(fields: &[FieldSpec], keys: &[&str]) -> bool {
    const fn same(a: &str, b: &str) -> bool {
        let (a, b) = (a.as_bytes(), b.as_bytes());
        if a.len() != b.len() {
            return false;
        }
        let mut i = 0;
        while i < a.len() {
            if a[i] != b[i] {
                return false;
            }
            i += 1;
        }
        true
    }
    /// How many of `fields` are named `key`.
    const fn count(fields: &[FieldSpec], key: &str) -> usize {
        let (mut n, mut j) = (0, 0);
        while j < fields.len() {
            if same(fields[j].spec.name, key) {
                n += 1;
            }
            j += 1;
        }
        n
    }
    if fields.len() != keys.len() {
        return false;
    }
    // Every key names one field and every field's name is a key once.
    let mut i = 0;
    while i < keys.len() {
        if count(fields, keys[i]) != 1 {
            return false;
        }
        let mut in_keys = 0;
        let mut j = 0;
        while j < keys.len() {
            if same(fields[i].spec.name, keys[j]) {
                in_keys += 1;
            }
            j += 1;
        }
        if in_keys != 1 {
            return false;
        }
        i += 1;
    }
    true
}

/// Holds a fixed table's spec list to the fields of the type it describes,
/// at compile time: `keys_are_fields!(RUN_FIELDS, RunConfig { duration_s,
/// sample_time_s, steady_state_from_s })` fails to build unless the list
/// names exactly those keys and the pattern names every field of the type
/// (no `..`), so a key added to either side fails until the other has it.
/// The type's fields are the file's keys (no serde renames).
macro_rules! keys_are_fields {
    // A struct: `Type { field, … }`.
    ($fields:expr, $ty:ident { $($field:ident),* $(,)? }) => {
        $crate::params::keys_are_fields!(@check $fields, $ty, $ty { $($field),* });
    };
    // An enum's variant: `Enum::Variant { field, … }`.
    ($fields:expr, $ty:ident :: $variant:ident { $($field:ident),* $(,)? }) => {
        $crate::params::keys_are_fields!(@check $fields, $ty, $ty::$variant { $($field),* });
    };
    (@check $fields:expr, $ty:ident, $pat:path { $($field:ident),* }) => {
        const _: () = assert!(
            $crate::params::names_exactly($fields, &[$(stringify!($field)),*]),
            concat!(stringify!($fields), " must name exactly the fields of ", stringify!($pat)),
        );
        #[allow(irrefutable_let_patterns)]
        const _: fn(&$ty) = |t| if let $pat { $($field: _),* } = t {};
    };
}
pub(crate) use keys_are_fields;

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

    /// A fixed table's key checked through its spec: a bounded key refuses
    /// a value outside, non-finite ones too, with the spec's range, the
    /// note and the equation; a key of any finite value refuses only a
    /// non-finite one, as "not a finite number".
    #[test]
    fn check_real_words_the_specs_range() {
        assert_eq!(LAMBDA.check_real("t.lambda", 0.5), Ok(0.5));
        let e = LAMBDA.check_real("t.lambda", f64::INFINITY).unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.lambda = inf: out of range, allowed (0, 1) (3.1)"
        );
        let e = LAMBDA
            .check_real_noted("t.lambda", 1.0, ": a rate")
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "t.lambda = 1: out of range, allowed (0, 1): a rate (3.1)"
        );
        let any = ParamSpec::real("x", "", 0.0, Bound::None, Bound::None, "", "", "");
        assert_eq!(any.check_real("t.x", -1e300), Ok(-1e300));
        let e = any.check_real("t.x", f64::NAN).unwrap_err();
        assert_eq!(e.to_string(), "t.x: not a finite number");
        assert_eq!(LAMBDA.real_default(), 0.1);
        assert_eq!(LAMBDA.real_limits(), (Bound::Open(0.0), Bound::Open(1.0)));
    }

    /// `names_exactly`, the check behind `keys_are_fields!`: the same keys
    /// in any order, each once; a key missing, extra or twice fails.
    #[test]
    fn names_exactly_is_set_equality() {
        let f = |n| FieldSpec::given(ParamSpec { name: n, ..LAMBDA });
        let list = [f("a"), f("bb")];
        assert!(names_exactly(&list, &["bb", "a"]));
        assert!(!names_exactly(&list, &["a"]));
        assert!(!names_exactly(&list, &["a", "b"]));
        assert!(!names_exactly(&list, &["a", "bb", "c"]));
        assert!(!names_exactly(&[f("a"), f("a")], &["a", "bb"]));
        assert!(!names_exactly(&list, &["a", "a"]));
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
