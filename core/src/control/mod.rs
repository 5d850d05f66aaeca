//! The controller interface and the registry of every law of the thesis.
//!
//! A law is a type implementing [`Controller`] plus a [`LawInfo`] entry in
//! [`LAWS`]: its `kind` name, its parameters as [`ParamSpec`]s, the names of
//! the internal signals it exposes, a constructor, and its linear form for
//! the analysis. The runner, the lab, the analysis and `hw-bridge` all go
//! through [`LAWS`], so a new law written in one file and listed here appears
//! in all of them.

use alloc::boxed::Box;
use alloc::string::String;
use alloc::vec::Vec;

use crate::error::{ConfigError, Warning};
use crate::params::{ParamReader, ParamSpec, Params, Value};
use linear::{Linear, LinearContext};
use signals::SignalSpec;

pub mod dfismc;
pub mod dismc;
pub mod dsmc;
pub mod fopid;
pub mod fractional;
pub mod fuzzy;
pub mod linear;
pub mod mpc;
pub mod pid;
pub mod ppf_dsmc;
pub mod pseudo_mpc;
pub mod signals;
pub mod theorems;

/// What a controller sees at sample k.
#[derive(Clone, Copy, Debug)]
pub struct Sample<'a> {
    /// The sample index k (0 at the start of the run).
    pub k: usize,
    /// The measured output y_k, µm.
    pub y: f64,
    /// The input u_{k−1} really applied (after the actuator clamp), V.
    pub u_prev: f64,
    /// The reference with preview: `y_d[0] = y_{d,k}`, `y_d[i] = y_{d,k+i}`.
    /// Holds at least [`Controller::preview`]` + 1` values (the runner holds
    /// the last value of the reference past its end).
    pub y_d: &'a [f64],
}

impl Sample<'_> {
    /// The tracking error e_k = y_{d,k} − y_k (2.3).
    #[inline]
    pub fn e(&self) -> f64 {
        self.y_d[0] - self.y
    }

    /// y_{d,k+i}, holding the last available value.
    #[inline]
    pub fn y_d_ahead(&self, i: usize) -> f64 {
        self.y_d[i.min(self.y_d.len() - 1)]
    }
}

/// A discrete-time control law.
///
/// ```
/// use piezolab_core::control::{Controller, Sample, pid::Pid};
/// use piezolab_core::arx::ArxModel;
///
/// // The PID (3.109) at the registry's default gains, driven by hand on the
/// // thesis's nominal plant (2.2), y_{k+1} = −a1 y_k − a2 y_{k−1} + b1 u_k + b2 u_{k−1}.
/// let plant = ArxModel::thesis();
/// let mut pid = Pid::new(0.1, 0.75, 1.0);
/// let (mut y, mut y1, mut u1) = (0.0, 0.0, 0.0);
/// let y_d = [5.0, 5.0]; // y_{d,k} and y_{d,k+1}: a 5 µm set-point
/// for k in 0..400 {
///     // u_prev is what the actuator really applied at k − 1 (no clamp here).
///     let u = pid.step(&Sample { k, y, u_prev: u1, y_d: &y_d });
///     let next = -plant.a[0] * y - plant.a[1] * y1 + plant.b[0] * u + plant.b[1] * u1;
///     (y1, y, u1) = (y, next, u);
/// }
/// // The integral action removes the error: y = 5 µm at u = 5/gain of (2.2).
/// assert!((y - 5.0).abs() < 1e-6, "y = {y}");
/// assert!((u1 - 5.0 / plant.static_gain()).abs() < 1e-5);
/// // What the lab plots beside u: the PID's terms (`p_term, i_term, d_term`).
/// assert_eq!(pid.signals().len(), 3);
/// ```
///
/// Contract: [`Controller::step`] is called once per sample, in order, never
/// allocates and never blocks; it may return any f64 (the runner's
/// [`crate::safety::Guard`] clamps it to the actuator range, limits its slew
/// and holds the last value if it is not finite, and tells the law the value
/// really applied through the next [`Sample::u_prev`]).
///
/// A law is `Clone` (a `#[derive(Clone)]` on its struct is enough; the
/// blanket [`CloneController`] does the rest): an [`crate::Experiment`]
/// builds its law once, when it is validated, and every run starts from a
/// copy of that one, never from a second build of the table.
pub trait Controller: Send + CloneController {
    /// The control input u_k for sample k, V.
    fn step(&mut self, s: &Sample<'_>) -> f64;

    /// How many samples of reference beyond y_{d,k} the law needs (1 for the
    /// one-step laws that use y_{d,k+1}; N_p for the predictive ones).
    fn preview(&self) -> usize {
        1
    }

    /// The current values of the law's internal signals, in the order of
    /// [`LawInfo::signals`] (updated by the last [`Controller::step`]).
    fn signals(&self) -> &[f64] {
        &[]
    }

    /// Back to the state right after construction.
    fn reset(&mut self);

    /// Changes the parameter `name` (a key of [`LawInfo::params`]) to
    /// `value` in place, keeping the law's state, between two samples; true
    /// if the law did. `value` was validated already (the runner builds the
    /// law with it first, see `runner::prepare_param`). Never allocates. The
    /// default changes nothing and returns false: the runner then replaces
    /// the law by one built with the new value, whose state starts at rest.
    fn set_param(&mut self, name: &str, value: f64) -> bool {
        let _ = (name, value);
        false
    }

    /// The law by its type, if it is one the runner's loop calls directly
    /// (inlined, its state in registers) rather than through the vtable;
    /// the same samples either way. The default: none.
    fn concrete(&mut self) -> Option<ConcreteLaw<'_>> {
        None
    }
}

/// One of core's laws by its type ([`Controller::concrete`]).
#[derive(Debug)]
pub enum ConcreteLaw<'a> {
    /// The PID (3.109).
    Pid(&'a mut pid::Pid),
}

/// Copies a law behind `dyn Controller`: implemented for every `Controller`
/// that is `Clone`, so a law never writes it by hand.
pub trait CloneController {
    /// A boxed copy, state included.
    fn clone_box(&self) -> Box<dyn Controller>;
}

impl<T: Controller + Clone + 'static> CloneController for T {
    fn clone_box(&self) -> Box<dyn Controller> {
        Box::new(self.clone())
    }
}

impl Clone for Box<dyn Controller> {
    fn clone(&self) -> Self {
        (**self).clone_box()
    }
}

/// The build context: everything a law's constructor may need besides its
/// own parameters (not the pole design of [`crate::tune::design`]).
#[derive(Debug)]
pub struct BuildContext<'w> {
    /// Sample time Ts, s.
    pub ts: f64,
    /// The actuator range the runner clamps to, V.
    pub u_min: f64,
    /// The actuator range the runner clamps to, V.
    pub u_max: f64,
    /// The reference's first value y_{d,0} (the stage starts at rest, so it is
    /// also the initial error e_0, used by Theorem 3.3's initial-zone check).
    pub y_d0: f64,
    /// Warnings found while building (guarantee conditions that fail).
    pub warnings: &'w mut Vec<Warning>,
}

/// A law as the registry knows it.
pub struct LawInfo {
    /// The `kind` name in the experiment file, e.g. `ppf-dsmc`.
    pub kind: &'static str,
    /// A human title.
    pub title: &'static str,
    /// Where it is in the thesis, e.g. `(3.47)–(3.74), Sec. 3.5`.
    pub equations: &'static str,
    /// Its parameters (defaults, ranges, docs).
    pub params: &'static [ParamSpec],
    /// The names (snake_case) of the signals [`Controller::signals`] returns.
    pub signals: &'static [&'static str],
    /// The specs of the signals whose meaning is this law's own (its
    /// sliding variable `s`); every other name's spec is the shared one of
    /// [`signals::signal_spec`]. See [`signals::law_signal_spec`].
    pub signal_specs: &'static [SignalSpec],
    /// Builds the law from a reader over its table; the registry calls
    /// [`ParamReader::finish`] afterwards to refuse unknown keys.
    pub build: BuildFn,
    /// The law's linear form on the nominal model, for
    /// [`crate::analysis::analyze`] (a nonlinear law says so, with its
    /// theorem numbers).
    pub linear: LinearFn,
}

/// A law's constructor: its parameters through a reader, and the build context.
pub type BuildFn =
    fn(&mut ParamReader<'_>, &mut BuildContext<'_>) -> Result<Box<dyn Controller>, ConfigError>;

/// A law's linear form: its parameters through a reader over its (validated)
/// table, and what else the analysis knows.
pub type LinearFn = fn(&mut ParamReader<'_>, &LinearContext<'_>) -> Result<Linear, ConfigError>;

impl core::fmt::Debug for LawInfo {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("LawInfo").field("kind", &self.kind).finish()
    }
}

/// Every law, in the thesis's order.
pub static LAWS: &[&LawInfo] = &[
    &pid::INFO,
    &mpc::INFO,
    &pseudo_mpc::INFO,
    &dsmc::INFO,
    &dismc::INFO,
    &ppf_dsmc::INFO,
    &fopid::INFO,
    &dfismc::INFO,
];

/// The law of that kind, if any.
pub fn law(kind: &str) -> Option<&'static LawInfo> {
    LAWS.iter().copied().find(|l| l.kind == kind)
}

/// Every kind name, comma separated (for error messages).
pub fn kinds() -> String {
    LAWS.iter().map(|l| l.kind).collect::<Vec<_>>().join(", ")
}

/// A built controller with its registry entry.
#[derive(Clone)]
pub struct Built {
    /// The law.
    pub controller: Box<dyn Controller>,
    /// Its registry entry.
    pub info: &'static LawInfo,
}

impl core::fmt::Debug for Built {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Built")
            .field("kind", &self.info.kind)
            .finish()
    }
}

/// Builds the controller described by a `[controller]` table (`kind` plus
/// the law's parameters).
pub fn build(table: &Params, cx: &mut BuildContext<'_>) -> Result<Built, ConfigError> {
    let kind = match table.get("kind") {
        Some(Value::Str(s)) => s.as_str(),
        Some(_) => {
            return Err(ConfigError::WrongType {
                path: "controller.kind".into(),
                expected: "a string",
            });
        }
        None => {
            return Err(ConfigError::Missing {
                path: "controller.kind".into(),
            });
        }
    };
    let info = law(kind).ok_or_else(|| {
        ConfigError::invalid(
            "controller.kind",
            alloc::format!(
                "unknown controller \"{kind}\" (expected one of: {})",
                kinds()
            ),
        )
    })?;
    build_law(info, table, cx)
}

/// Builds the law `info` from its table, and checks that it returns as many
/// signals as its entry names: the runner pairs [`Controller::signals`] with
/// [`LawInfo::signals`], so another count is a bug of the law, refused here
/// (never truncated or padded).
fn build_law(
    info: &'static LawInfo,
    table: &Params,
    cx: &mut BuildContext<'_>,
) -> Result<Built, ConfigError> {
    let mut r = ParamReader::new(table, "controller", &["kind"]);
    let controller = (info.build)(&mut r, cx)?;
    r.finish()?;
    let n = controller.signals().len();
    if n != info.signals.len() {
        return Err(ConfigError::invalid(
            "controller.kind",
            alloc::format!(
                "internal: \"{}\" returns {n} signals but its registry entry names {}",
                info.kind,
                info.signals.len()
            ),
        ));
    }
    Ok(Built { controller, info })
}

/// `sign` of (3.9): 1, 0 or −1 (0 exactly at 0, unlike `f64::signum`).
#[inline]
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use alloc::string::ToString;

    fn table(pairs: &[(&str, Value)]) -> Params {
        pairs
            .iter()
            .map(|(k, v)| (String::from(*k), v.clone()))
            .collect()
    }

    fn context(warnings: &mut Vec<Warning>) -> BuildContext<'_> {
        BuildContext {
            ts: 0.0005,
            u_min: -10.0,
            u_max: 10.0,
            y_d0: 1.0,
            warnings,
        }
    }

    /// Every law, in each of its variants, returns exactly as many signals
    /// as its registry entry names: when built and after each step.
    #[test]
    fn signals_match_registry_names() {
        let s = |x: &str| Value::Str(x.into());
        let mut cases: Vec<Params> = LAWS.iter().map(|l| table(&[("kind", s(l.kind))])).collect();
        cases.push(table(&[
            ("kind", s("pid")),
            ("feedforward", s("inverse-pi")),
        ]));
        cases.push(table(&[
            ("kind", s("dfismc")),
            ("fuzzy", Value::Bool(true)),
        ]));
        cases.push(table(&[("kind", s("fopid")), ("foi", s("short-memory"))]));
        cases.push(table(&[
            ("kind", s("ppf-dsmc")),
            ("zone", s("conventional")),
        ]));
        cases.push(table(&[
            ("kind", s("mpc")),
            ("disturbance_estimate", Value::Bool(false)),
        ]));
        for t in &cases {
            let mut w = Vec::new();
            let mut b = build(t, &mut context(&mut w)).unwrap();
            let want = b.info.signals.len();
            assert_eq!(b.controller.signals().len(), want, "{t:?} built");
            let y_d = alloc::vec![1.0; b.controller.preview() + 1];
            let mut u: f64 = 0.0;
            for k in 0..30 {
                let y = 0.02 * k as f64;
                u = b.controller.step(&Sample {
                    k,
                    y,
                    u_prev: u.clamp(-10.0, 10.0),
                    y_d: &y_d,
                });
                assert_eq!(b.controller.signals().len(), want, "{t:?} at {k}");
            }
        }
        assert!(cases.len() > LAWS.len());
    }

    #[derive(Clone)]
    struct TwoSignals;

    impl Controller for TwoSignals {
        fn step(&mut self, _: &Sample<'_>) -> f64 {
            0.0
        }
        fn signals(&self) -> &[f64] {
            &[0.0, 0.0]
        }
        fn reset(&mut self) {}
    }

    static THREE_NAMES: LawInfo = LawInfo {
        kind: "three-names",
        title: "",
        equations: "",
        params: &[],
        signals: &["a", "b", "c"],
        signal_specs: &[],
        build: |_, _| Ok(Box::new(TwoSignals)),
        linear: linear::nonlinear,
    };

    /// A law that returns fewer signals than its entry names is refused by
    /// name when built, not truncated at run time.
    #[test]
    fn signal_count_mismatch_refused() {
        let mut w = Vec::new();
        let t = table(&[("kind", Value::Str("three-names".into()))]);
        let e = build_law(&THREE_NAMES, &t, &mut context(&mut w))
            .err()
            .unwrap();
        assert_eq!(e.path(), "controller.kind");
        assert!(
            e.to_string()
                .contains("\"three-names\" returns 2 signals but its registry entry names 3"),
            "{e}"
        );
    }
}
