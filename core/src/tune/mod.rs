//! Tuning: particle swarm optimisation of any law's parameters on a stage
//! (Sec. 4.4.3), and design helpers that choose parameters from a
//! specification (pseudo MPC poles from a settling time and a damping).
//!
//! - [`pso`]: the swarm itself, generic over a parameter vector and an
//!   [`Evaluator`].
//! - [`SimEvaluator`]: the provided evaluator, one run of an experiment on
//!   its simulated stage per particle.
//! - [`tune`] / [`tune_with`]: an experiment file in, a tuned experiment file
//!   out, with the cost history (what `hw-bridge tune` and the lab call).
//! - [`design`]: pole choice for the pseudo MPC.
//! - [`autotune`]: plug and run, identification then tuning (Sec. 5.2 (e)).

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use crate::control::{self, LawInfo};
use crate::error::ConfigError;
use crate::experiment::{Experiment, ExperimentFile};
use crate::metrics::Metrics;
use crate::params::{Bound, ParamKind, ParamSpec, Params, Value, format_range, in_range};
use crate::reference::ReferenceConfig;
use crate::runner::{ClosedLoop, Sink, StreamMetrics};
use crate::safety::TripReason;
use crate::stage::StageError;

pub mod autotune;
pub mod design;
pub mod pso;

pub use pso::{
    EvalError, Evaluator, FAIL_COST, Flow, ParamRange, Progress, PsoConfig, PsoResult, Swarm,
    TuneError,
};

/// What the swarm minimises, computed from one run's [`Metrics`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Objective {
    /// ITAE (4.25) over the whole run: the thesis's choice (Sec. 4.4.3).
    #[default]
    Itae,
    /// RMSTE (2.95) from `run.steady_state_from_s` on.
    Rmste,
    /// The maximum |e| from `run.steady_state_from_s` on.
    Maxte,
}

impl Objective {
    /// The objective named `itae`, `rmste` or `maxte`.
    pub fn parse(s: &str) -> Result<Self, ConfigError> {
        match s {
            "itae" => Ok(Self::Itae),
            "rmste" => Ok(Self::Rmste),
            "maxte" => Ok(Self::Maxte),
            _ => Err(ConfigError::invalid(
                "tune.objective",
                format!("unknown objective \"{s}\" (expected one of: itae, rmste, maxte)"),
            )),
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Itae => "itae",
            Self::Rmste => "rmste",
            Self::Maxte => "maxte",
        }
    }

    /// The cost of a run with these metrics.
    pub fn cost(self, m: &Metrics) -> f64 {
        match self {
            Self::Itae => m.itae,
            Self::Rmste => m.rmste_ss_um,
            Self::Maxte => m.maxte_ss_um,
        }
    }
}

fn law_of(file: &ExperimentFile) -> Result<&'static LawInfo, ConfigError> {
    let kind = match file.controller.get("kind") {
        Some(Value::Str(s)) => s.as_str(),
        _ => {
            return Err(ConfigError::Missing {
                path: "controller.kind".into(),
            });
        }
    };
    control::law(kind).ok_or_else(|| {
        ConfigError::invalid(
            "controller.kind",
            format!(
                "unknown controller \"{kind}\" (expected one of: {})",
                control::kinds()
            ),
        )
    })
}

/// The pseudo MPC's design parameters (module [`design`]): a swarm may
/// search the settling time and damping that place the poles instead of the
/// poles themselves; they are written into the file as the `poles` they give
/// (a searched one alone takes the other's default).
pub static PSEUDO_MPC_DESIGN: [ParamSpec; 2] = [
    ParamSpec::real(
        "settling_s",
        "t_s",
        0.004,
        Bound::Open(0.0),
        Bound::None,
        "s",
        "(2.61)",
        "design helper: 2 % settling time of the dominant pole pair, t_s ≈ 4/(ζω_n)",
    ),
    ParamSpec::real(
        "damping",
        "ζ",
        0.8,
        Bound::Open(0.0),
        Bound::Closed(10.0),
        "",
        "(2.61)",
        "design helper: damping ζ of the dominant pole pair",
    ),
];

/// The default searched ranges of [`PSEUDO_MPC_DESIGN`]: 2–20 ms (4 to 40
/// samples at 2 kHz) and ζ in [0.5, 1.5].
pub const PSEUDO_MPC_DESIGN_RANGES: [(&str, f64, f64); 2] =
    [("settling_s", 0.002, 0.02), ("damping", 0.5, 1.5)];

fn design_specs(info: &LawInfo) -> &'static [ParamSpec] {
    if info.kind == "pseudo-mpc" {
        &PSEUDO_MPC_DESIGN
    } else {
        &[]
    }
}

fn is_design(info: &LawInfo, name: &str) -> bool {
    design_specs(info).iter().any(|p| p.name == name)
}

/// The spec of a law's numeric parameter `name` that a swarm may search (its
/// own parameters, and for the pseudo MPC the design parameters
/// [`PSEUDO_MPC_DESIGN`]); refused, listing the tunable ones, otherwise.
pub fn param_spec(info: &LawInfo, name: &str) -> Result<&'static ParamSpec, ConfigError> {
    let spec = info
        .params
        .iter()
        .chain(design_specs(info))
        .find(|p| p.name == name)
        .ok_or_else(|| ConfigError::UnknownKey {
            path: format!("tune.{name}"),
            expected: tunable(info).join(", "),
        })?;
    match spec.kind {
        ParamKind::Real { .. } | ParamKind::Int { .. } => Ok(spec),
        _ => Err(ConfigError::invalid(
            format!("tune.{name}"),
            format!(
                "{} of \"{}\" is not a number and cannot be tuned",
                name, info.kind
            ),
        )),
    }
}

/// The names of a law's numeric parameters (the ones a swarm can search).
pub fn tunable(info: &LawInfo) -> Vec<&'static str> {
    info.params
        .iter()
        .chain(design_specs(info))
        .filter(|p| matches!(p.kind, ParamKind::Real { .. } | ParamKind::Int { .. }))
        .map(|p| p.name)
        .collect()
}

fn spec_bounds(spec: &ParamSpec) -> (Bound, Bound) {
    match spec.kind {
        ParamKind::Real { min, max, .. } => (min, max),
        ParamKind::Int { min, max, .. } => (Bound::Closed(min as f64), Bound::Closed(max as f64)),
        _ => (Bound::None, Bound::None),
    }
}

/// A searched range for `spec` between `lo` and `hi`, checked against the
/// parameter's own allowed range. An end that coincides with an open end of
/// the parameter's range is made open (so `kp=0:0.5` for `K_P > 0` searches
/// (0, 0.5]).
pub fn range_for(spec: &ParamSpec, lo: f64, hi: f64) -> Result<ParamRange, ConfigError> {
    let (smin, smax) = spec_bounds(spec);
    let min = if smin == Bound::Open(lo) {
        Bound::Open(lo)
    } else {
        Bound::Closed(lo)
    };
    let max = if smax == Bound::Open(hi) {
        Bound::Open(hi)
    } else {
        Bound::Closed(hi)
    };
    let path = format!("tune.{}", spec.name);
    let r = ParamRange::new(spec.name, min, max, &path)?;
    check_range(spec, &r)?;
    Ok(r)
}

fn check_range(spec: &ParamSpec, r: &ParamRange) -> Result<(), ConfigError> {
    let (smin, smax) = spec_bounds(spec);
    // An end may sit on an open end of the parameter's range only if it is open itself.
    let on_open_end = |x: f64| smin == Bound::Open(x) || smax == Bound::Open(x);
    for (x, own) in [(r.lo(), r.min), (r.hi(), r.max)] {
        if !(in_range(x, smin, smax) || (on_open_end(x) && own == Bound::Open(x))) {
            return Err(ConfigError::OutOfRange {
                path: format!("tune.{}", spec.name),
                value: x,
                range: format_range(smin, smax),
                equation: spec.equation,
            });
        }
    }
    Ok(())
}

/// PPF-DSMC's default search box for the parameters its validation ties
/// together, chosen so that every point is a valid law, whatever the zone:
/// δ̄0, δ̲0 ≥ 1 (the modified zone (3.58)–(3.59)), max μ∞ = 2 < min μ0 = 2.5
/// ((3.48)), max γ = 0.004 < min μ∞ = 0.125 (the zone's final half width
/// (3.60); the conventional (3.50) one, (δ̄ + δ̲)μ∞/2, is no smaller). Each
/// range holds Table 3.1's value; the other parameters (λ, κ) keep their own
/// open ranges, with no cross-constraint.
pub const PPF_DSMC_RANGES: [(&str, f64, f64); 6] = [
    ("mu0", 2.5, 40.0),
    ("mu_inf", 0.125, 2.0),
    ("delta_upper0", 1.0, 8.0),
    ("delta_lower0", 1.0, 4.0),
    ("k_sw", 0.001, 0.08),
    ("gamma", 0.0001, 0.004),
];

/// The safe zone (4.33)–(4.37) of Sec. 4.4.4 for the fractional PI^αD^β:
/// 0 < K_P ≤ 0.5, 0 < K_I ≤ 1, 0 < K_D ≤ 1, 0.9 < α ≤ 1, 0 < β ≤ 1.
pub const FOPID_SAFE_ZONE: [(&str, f64, f64); 5] = [
    ("kp", 0.0, 0.5),
    ("ki", 0.0, 1.0),
    ("kd", 0.0, 1.0),
    ("alpha", 0.9, 1.0),
    ("beta", 0.0, 1.0),
];

/// The default ranges a swarm searches for a law:
/// - `fopid`: the safe zone (4.33)–(4.37), lower ends open as printed;
/// - `pid`: the same restrictions (4.33)–(4.35) on K_P, K_I, K_D, as for the
///   PSO-tuned PID of Fig. 4.11;
/// - every other law: each real parameter over its own allowed range, where
///   an unbounded end is replaced by a documented finite one: an absent upper
///   end becomes 4 × the default (or lower end + 1 when the default is not
///   positive), an absent lower end becomes default − max(4|default|, 1).
///   Integer and non-numeric parameters (horizon, memory, model, poles) are
///   left as the file has them;
/// - `pseudo-mpc` also searches its poles through the design parameters
///   [`PSEUDO_MPC_DESIGN`] over [`PSEUDO_MPC_DESIGN_RANGES`];
/// - `ppf-dsmc`: its parameters tied by cross-constraints over the box
///   [`PPF_DSMC_RANGES`], inside which every particle is a valid law.
pub fn default_ranges(info: &LawInfo) -> Result<Vec<ParamRange>, ConfigError> {
    let zone: &[(&str, f64, f64)] = match info.kind {
        "fopid" => &FOPID_SAFE_ZONE,
        "pid" => &FOPID_SAFE_ZONE[..3],
        _ => &[],
    };
    if !zone.is_empty() {
        return zone
            .iter()
            .map(|(name, lo, hi)| {
                let spec = param_spec(info, name)?;
                let r = ParamRange::new(
                    name,
                    Bound::Open(*lo),
                    Bound::Closed(*hi),
                    &format!("tune.{name}"),
                )?;
                check_range(spec, &r)?;
                Ok(r)
            })
            .collect();
    }
    let mut out = Vec::new();
    for spec in info.params {
        let ParamKind::Real { default, min, max } = spec.kind else {
            continue;
        };
        if info.kind == "ppf-dsmc"
            && let Some((_, lo, hi)) = PPF_DSMC_RANGES.iter().find(|r| r.0 == spec.name)
        {
            let r = ParamRange::closed(spec.name, *lo, *hi)?;
            check_range(spec, &r)?;
            out.push(r);
            continue;
        }
        let min = match min {
            Bound::None => Bound::Closed(default - (4.0 * default.abs()).max(1.0)),
            b => b,
        };
        let lo = match min {
            Bound::Closed(x) | Bound::Open(x) => x,
            Bound::None => 0.0,
        };
        let max = match max {
            Bound::None if default > lo && default > 0.0 => Bound::Closed(4.0 * default),
            Bound::None => Bound::Closed(lo + 1.0),
            b => b,
        };
        out.push(ParamRange::new(
            spec.name,
            min,
            max,
            &format!("tune.{}", spec.name),
        )?);
    }
    for (name, lo, hi) in PSEUDO_MPC_DESIGN_RANGES {
        if is_design(info, name) {
            out.push(ParamRange::closed(name, lo, hi)?);
        }
    }
    if out.is_empty() {
        return Err(ConfigError::invalid(
            "tune.params",
            format!(
                "\"{}\" has no real parameter to tune by default; name them with ranges",
                info.kind
            ),
        ));
    }
    Ok(out)
}

/// Checks that every range names a numeric parameter of the law, once, and
/// lies inside the parameter's own allowed range.
pub fn check_ranges(info: &LawInfo, ranges: &[ParamRange]) -> Result<(), ConfigError> {
    for (i, r) in ranges.iter().enumerate() {
        let spec = param_spec(info, &r.name)?;
        check_range(spec, r)?;
        if ranges[..i].iter().any(|o| o.name == r.name) {
            return Err(ConfigError::invalid(
                format!("tune.{}", r.name),
                "given twice",
            ));
        }
    }
    Ok(())
}

fn is_int(info: &LawInfo, name: &str) -> bool {
    info.params
        .iter()
        .any(|p| p.name == name && matches!(p.kind, ParamKind::Int { .. }))
}

/// The searched values by name (integers rounded).
fn values_table(info: &LawInfo, ranges: &[ParamRange], values: &[f64]) -> Params {
    ranges
        .iter()
        .zip(values)
        .map(|(r, &x)| {
            let v = if is_int(info, &r.name) {
                Value::Int(libm::round(x) as i64)
            } else {
                Value::Float(x)
            };
            (r.name.clone(), v)
        })
        .collect()
}

/// Writes the values into a controller table; design parameters become the
/// `poles` they give (sample time `ts`).
fn write_values(
    table: &mut Params,
    info: &LawInfo,
    ranges: &[ParamRange],
    values: &[f64],
    ts: f64,
) -> Result<(), ConfigError> {
    let mut design_asked = false;
    let mut d = [0.0; 2];
    for (i, spec) in design_specs(info).iter().enumerate() {
        if let ParamKind::Real { default, .. } = spec.kind {
            d[i] = default;
        }
    }
    for (name, v) in values_table(info, ranges, values) {
        if is_design(info, &name) {
            design_asked = true;
            let x = v.as_f64().unwrap_or(f64::NAN);
            if name == "settling_s" {
                d[0] = x;
            } else {
                d[1] = x;
            }
        } else {
            table.insert(name, v);
        }
    }
    if design_asked {
        let mut r = crate::params::ParamReader::new(table, "controller", &[]);
        let model = crate::model::ArxModel::read(&mut r)?;
        let poles = design::pseudo_mpc_poles(d[0], d[1], ts, model.n() + model.m())?;
        table.insert("poles".into(), design::poles_value(&poles));
    }
    Ok(())
}

/// The file with the controller's parameters named by `ranges` set to
/// `values` (integers rounded; the pseudo MPC's design parameters written as
/// the poles they give).
pub fn apply(
    file: &ExperimentFile,
    ranges: &[ParamRange],
    values: &[f64],
) -> Result<ExperimentFile, ConfigError> {
    let info = law_of(file)?;
    let mut out = file.clone();
    write_values(
        &mut out.controller,
        info,
        ranges,
        values,
        file.run.sample_time_s,
    )?;
    Ok(out)
}

/// The provided [`Evaluator`]: writes a particle's values into the
/// experiment's controller table and runs the experiment on its simulated
/// stage; the cost is the chosen [`Objective`] of the run. A refused particle
/// (a value the law refuses, such as μ∞ ≥ μ0) is [`EvalError::Refused`]; a run
/// that diverges still has a finite trace (the runner clamps u to the
/// actuator range), so it simply costs much.
///
/// Through [`Evaluator::evaluate_below`] a run stops early once its cost is
/// sure to reach the bound: ITAE and the steady-state maximum only grow as
/// samples come, and the steady-state RMSTE is at least
/// √(Σe² so far / steady-state samples of the whole run). Every sum is
/// taken in the same order as the run's metrics, so the bound is never
/// above the cost the whole run would give (a sum of non-negative terms, a
/// maximum, a division and a square root are monotone in IEEE arithmetic).
#[derive(Clone, Debug)]
pub struct SimEvaluator {
    /// The experiment, its reference replaced by shared samples once
    /// [`SimEvaluator::share_reference`] made them.
    exp: Experiment,
    /// The experiment's own reference.
    reference: ReferenceConfig,
    /// The number of shared reference samples, when in use.
    table: Option<usize>,
    info: &'static LawInfo,
    ranges: Vec<ParamRange>,
    objective: Objective,
    /// The metrics of the last run (None before the first, after a refusal,
    /// or after a run stopped early by [`Evaluator::evaluate_below`]).
    pub last: Option<Metrics>,
}

/// Samples between two checks of a run's cost against its bound.
const BOUND_CHECK_EVERY: usize = 64;

/// The longest run whose reference the evaluator samples once for every
/// particle (8 MB of samples); longer runs compute it as they go.
const SHARED_REFERENCE_MAX: usize = 1 << 20;

impl SimEvaluator {
    /// An evaluator of the validated experiment `exp` over `ranges` (which
    /// must name numeric parameters of its controller).
    pub fn new(
        exp: Experiment,
        ranges: &[ParamRange],
        objective: Objective,
    ) -> Result<Self, ConfigError> {
        let info = law_of(&exp.file)?;
        check_ranges(info, ranges)?;
        Ok(Self {
            reference: exp.file.reference.clone(),
            table: None,
            exp,
            info,
            ranges: ranges.to_vec(),
            objective,
            last: None,
        })
    }

    /// Gives every particle's run the reference as samples computed once:
    /// `len` values of `reference.value(k, ts)`, k = 0..len, the very calls
    /// a run's preview makes, so each run sees the same bits without
    /// computing a sine a sample. Only where that pays (not for a step or a
    /// list of samples) and for runs of at most [`SHARED_REFERENCE_MAX`]
    /// samples; `len` ≥ samples + preview + 1 covers every value a run asks
    /// for (past the list's end a samples reference holds its last value,
    /// which only the ramp after a trip would read, and a trip costs
    /// [`FAIL_COST`] whatever the ramp does).
    fn share_reference(&mut self, len: usize) {
        let worth = !matches!(
            self.reference,
            ReferenceConfig::Step { .. } | ReferenceConfig::Samples { .. }
        );
        if !worth || len > SHARED_REFERENCE_MAX {
            return;
        }
        let values = self.reference.samples(len, self.exp.ts);
        self.exp.file.reference = ReferenceConfig::Samples {
            values_um: Some(values),
            file: None,
        };
        self.table = Some(len);
    }

    /// The cost of `params`, or a value ≥ `bound` as soon as the cost is
    /// sure to reach it (`bound` = +∞: the whole run, the exact cost).
    fn run(&mut self, params: &[f64], bound: f64) -> Result<f64, EvalError> {
        self.last = None;
        write_values(
            &mut self.exp.file.controller,
            self.info,
            &self.ranges,
            params,
            self.exp.ts,
        )
        .map_err(|e| EvalError::Refused(e.to_string()))?;
        // Only the controller table changed since the experiment was
        // validated: `ClosedLoop::new_sim` builds (and so validates) the
        // controller again, and the stage from the unchanged, validated
        // `[stage]`. The cost needs the metrics only: no trace, no digest.
        let mut cl =
            ClosedLoop::new_sim(&self.exp).map_err(|e| EvalError::Refused(e.to_string()))?;
        let need = self.exp.samples + cl.preview() + 1;
        if self.table.is_none_or(|len| len < need) {
            let had = self.table;
            self.share_reference(need.max(self.exp.samples + 64));
            if self.table != had {
                cl = ClosedLoop::new_sim(&self.exp)
                    .map_err(|e| EvalError::Refused(e.to_string()))?;
            }
        }
        let exp = &self.exp;
        // The metrics see the experiment's own reference (a step's figures).
        let mut m = StreamMetrics::new(exp.ts, exp.k_ss, self.reference.as_step());
        let check = bound < f64::INFINITY;
        // Σe² over the steady-state samples so far, as `m` sums it, and how
        // many steady-state samples the whole run has (RMSTE's bound).
        let mut sum_e2_ss = 0.0;
        let n_ss = exp.samples.saturating_sub(exp.k_ss);
        loop {
            if let Some(row) = cl.step() {
                if check && row.k >= exp.k_ss && row.phase == crate::runner::Phase::Run {
                    sum_e2_ss += row.e * row.e;
                }
                m.push(&row);
            }
            if cl.finished() {
                break;
            }
            if check && cl.k() % BOUND_CHECK_EVERY == 0 && cl.trip_info().is_none() {
                let so_far = m.metrics();
                let reached = match self.objective {
                    Objective::Itae => so_far.itae,
                    Objective::Maxte => so_far.maxte_ss_um,
                    Objective::Rmste if n_ss > 0 => libm::sqrt(sum_e2_ss / n_ss as f64),
                    Objective::Rmste => 0.0,
                };
                if reached >= bound {
                    return Ok(reached);
                }
            }
        }
        match cl.trip_info() {
            None => {}
            // A link that failed ends the tuning; any other trip (out of
            // travel, a non-finite output) ends this particle only, with
            // the failure cost.
            Some((_, TripReason::Stage(e))) if *e != StageError::NotFinite => {
                return Err(EvalError::Fatal(e.to_string()));
            }
            Some((k, r)) => {
                return Err(EvalError::Refused(format!(
                    "the run tripped at sample {k}: {r}"
                )));
            }
        }
        let metrics = m.metrics();
        self.last = Some(metrics);
        Ok(self.objective.cost(&metrics))
    }
}

impl Evaluator for SimEvaluator {
    fn evaluate(&mut self, params: &[f64]) -> Result<f64, EvalError> {
        self.run(params, f64::INFINITY)
    }

    /// Stops the run once its cost is sure to reach `bound` (see
    /// [`SimEvaluator`]); the simulated stage never loses its link, so a
    /// run stopped early could not have ended the tuning either.
    fn evaluate_below(&mut self, params: &[f64], bound: f64) -> Result<f64, EvalError> {
        self.run(params, bound)
    }
}

/// What to tune and how.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TuneSpec {
    /// The parameters searched and their ranges (see [`default_ranges`]).
    pub ranges: Vec<ParamRange>,
    /// The swarm's settings.
    pub pso: PsoConfig,
    /// The cost.
    pub objective: Objective,
    /// Start particle 0 at the file's own values (clamped into the ranges),
    /// so the result is never worse than the file; off by default (the
    /// thesis draws every particle at random).
    pub start_from_file: bool,
}

impl TuneSpec {
    /// The defaults for the file's controller: its [`default_ranges`], the
    /// thesis's swarm (5 particles, 15 iterations), ITAE.
    pub fn defaults(file: &ExperimentFile) -> Result<Self, ConfigError> {
        Ok(Self {
            ranges: default_ranges(law_of(file)?)?,
            pso: PsoConfig::default(),
            objective: Objective::Itae,
            start_from_file: false,
        })
    }
}

/// One searched range as a host sends it: `lo..hi` for the parameter `name`
/// (an end on an open end of the parameter's range is made open, see
/// [`range_for`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeRequest {
    /// The controller key.
    pub name: String,
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

/// A tuning request as the lab or the bridge sends it (JSON): every field
/// optional, the thesis's defaults otherwise (5 particles, 15 iterations,
/// ITAE, the law's [`default_ranges`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuneRequest {
    /// Particles.
    pub population: Option<usize>,
    /// Iterations.
    pub iterations: Option<usize>,
    /// The cost.
    pub objective: Option<Objective>,
    /// Seed of the swarm.
    pub seed: Option<u64>,
    /// c1 of (4.30).
    pub c1: Option<f64>,
    /// c2 of (4.30).
    pub c2: Option<f64>,
    /// The searched ranges; empty: the law's defaults.
    pub params: Vec<RangeRequest>,
    /// Start one particle at the file's values.
    pub start_from_file: bool,
}

impl TuneRequest {
    /// The checked [`TuneSpec`] for `file`'s controller.
    pub fn spec(&self, file: &ExperimentFile) -> Result<TuneSpec, ConfigError> {
        let info = law_of(file)?;
        let ranges = if self.params.is_empty() {
            default_ranges(info)?
        } else {
            self.params
                .iter()
                .map(|r| range_for(param_spec(info, &r.name)?, r.lo, r.hi))
                .collect::<Result<Vec<_>, _>>()?
        };
        check_ranges(info, &ranges)?;
        let d = PsoConfig::default();
        let pso = PsoConfig {
            population: self.population.unwrap_or(d.population),
            iterations: self.iterations.unwrap_or(d.iterations),
            c1: self.c1.unwrap_or(d.c1),
            c2: self.c2.unwrap_or(d.c2),
            seed: self.seed.unwrap_or(d.seed),
            v_max_fraction: d.v_max_fraction,
        };
        pso.validate()?;
        Ok(TuneSpec {
            ranges,
            pso,
            objective: self.objective.unwrap_or_default(),
            start_from_file: self.start_from_file,
        })
    }
}

/// A finished tuning.
#[derive(Clone, Debug, Serialize)]
pub struct Tuned {
    /// The controller's kind.
    pub controller: String,
    /// The cost minimised.
    pub objective: Objective,
    /// The ranges searched.
    pub ranges: Vec<ParamRange>,
    /// The best values, by name.
    pub best: Params,
    /// Their cost.
    pub best_cost: f64,
    /// The swarm's record: cost history per iteration, evaluations, stop flag.
    pub pso: PsoResult,
    /// The experiment file with the best values written in.
    pub file: ExperimentFile,
}

/// Tunes the file's controller on its simulated stage (one run per
/// particle, [`SimEvaluator`]).
pub fn tune(
    file: &ExperimentFile,
    spec: &TuneSpec,
    progress: &mut dyn FnMut(&Progress) -> Flow,
) -> Result<Tuned, TuneError> {
    let exp = Experiment::new(file.clone())?;
    let mut eval = SimEvaluator::new(exp, &spec.ranges, spec.objective)?;
    tune_with(file, spec, &mut eval, progress)
}

/// Tunes the file's controller with any evaluator (a real stage, say). If
/// every particle failed, the refusal of the best position is returned.
pub fn tune_with(
    file: &ExperimentFile,
    spec: &TuneSpec,
    eval: &mut dyn Evaluator,
    progress: &mut dyn FnMut(&Progress) -> Flow,
) -> Result<Tuned, TuneError> {
    let info = law_of(file)?;
    check_ranges(info, &spec.ranges)?;
    let start: Option<Vec<f64>> = spec.start_from_file.then(|| {
        spec.ranges
            .iter()
            .map(|r| {
                file.controller
                    .get(&r.name)
                    .and_then(Value::as_f64)
                    .or_else(|| {
                        param_spec(info, &r.name)
                            .ok()
                            .and_then(|p| p.default_value())
                            .and_then(|v| v.as_f64())
                    })
                    .unwrap_or(f64::NAN)
            })
            .collect()
    });
    let result = pso::run(
        spec.ranges.clone(),
        spec.pso.clone(),
        start.as_deref(),
        eval,
        progress,
    )?;
    let tuned = apply(file, &spec.ranges, &result.best)?;
    if result.best_cost >= FAIL_COST {
        // Nothing ran: say why, through the validation of the best position.
        Experiment::new(tuned.clone())?;
    }
    let best = values_table(info, &spec.ranges, &result.best);
    Ok(Tuned {
        controller: info.kind.to_string(),
        objective: spec.objective,
        ranges: spec.ranges.clone(),
        best,
        best_cost: result.best_cost,
        pso: result,
        file: tuned,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn pid_file() -> ExperimentFile {
        let mut f = ExperimentFile::default();
        f.run.duration_s = 0.1;
        f.run.steady_state_from_s = 0.05;
        f.stage.preset = crate::stage::Preset::Nominal;
        f
    }

    /// The PID's default ranges are the safe zone (4.33)–(4.35), lower ends open.
    #[test]
    fn pid_default_ranges() {
        let r = default_ranges(control::law("pid").unwrap()).unwrap();
        let names: Vec<_> = r.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["kp", "ki", "kd"]);
        assert_eq!(r[0].display(), "(0, 0.5]");
    }

    /// The pseudo MPC searches its poles through settling time and damping:
    /// the tuned file holds the designed `poles` (and no design key), and it runs.
    #[test]
    fn pseudo_mpc_design_searched() {
        let mut f = pid_file();
        f.controller
            .insert("kind".into(), Value::Str("pseudo-mpc".into()));
        let info = control::law("pseudo-mpc").unwrap();
        let names: Vec<String> = default_ranges(info)
            .unwrap()
            .into_iter()
            .map(|r| r.name)
            .collect();
        assert_eq!(names, ["rls_lambda", "settling_s", "damping"]);
        let spec = TuneSpec {
            pso: PsoConfig {
                population: 3,
                iterations: 1,
                ..PsoConfig::default()
            },
            ..TuneSpec::defaults(&f).unwrap()
        };
        let t = tune(&f, &spec, &mut |_| Flow::Continue).unwrap();
        assert!(matches!(
            t.file.controller.get("poles"),
            Some(Value::List(_))
        ));
        assert!(!t.file.controller.contains_key("settling_s"));
        assert!(t.best.contains_key("damping"));
        let again = crate::runner::run(&Experiment::new(t.file.clone()).unwrap()).unwrap();
        assert_eq!(again.summary.metrics.itae, t.best_cost);
    }

    /// A range naming an unknown parameter is refused, listing the tunable ones.
    #[test]
    fn unknown_param_refused() {
        let info = control::law("pid").unwrap();
        let r = [ParamRange::closed("kx", 0.0, 1.0).unwrap()];
        let e = check_ranges(info, &r).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("tune.kx: unknown key (expected one of: kp, ki, kd"),
            "{e}"
        );
    }

    /// A range outside the parameter's own range is refused with its equation.
    #[test]
    fn range_outside_spec_refused() {
        let spec = &control::law("pid").unwrap().params[0];
        let e = range_for(spec, -1.0, 0.5).unwrap_err();
        assert_eq!(e.path(), "tune.kp");
        assert!(e.to_string().contains("(3.109)"), "{e}");
    }

    /// A JSON request with one range and a population gives the checked spec; an
    /// unknown field is refused.
    #[cfg(feature = "text")]
    #[test]
    fn request_from_json() {
        let f = pid_file();
        let r: TuneRequest = serde_json::from_str(
            r#"{"population": 7, "objective": "rmste", "params": [{"name": "kp", "lo": 0, "hi": 0.3}]}"#,
        )
        .unwrap();
        let s = r.spec(&f).unwrap();
        assert_eq!(s.pso.population, 7);
        assert_eq!(s.pso.iterations, 15);
        assert_eq!(s.objective, Objective::Rmste);
        assert_eq!(s.ranges.len(), 1);
        assert_eq!(s.ranges[0].display(), "[0, 0.3]");
        assert!(serde_json::from_str::<TuneRequest>(r#"{"populaton": 7}"#).is_err());
    }

    /// Stopping runs early at the particle's best changes nothing: the swarm
    /// through `evaluate_below` gives the result, bit for bit, of the same
    /// swarm whose every run goes to the end, for each objective.
    #[test]
    fn early_stop_changes_no_result() {
        struct Whole(SimEvaluator);
        impl Evaluator for Whole {
            fn evaluate(&mut self, p: &[f64]) -> Result<f64, EvalError> {
                self.0.evaluate(p)
            }
        }
        let f = pid_file();
        for objective in [Objective::Itae, Objective::Rmste, Objective::Maxte] {
            let spec = TuneSpec {
                pso: PsoConfig {
                    population: 6,
                    iterations: 6,
                    ..PsoConfig::default()
                },
                objective,
                ..TuneSpec::defaults(&f).unwrap()
            };
            let eval = || {
                SimEvaluator::new(Experiment::new(f.clone()).unwrap(), &spec.ranges, objective)
                    .unwrap()
            };
            let fast = tune_with(&f, &spec, &mut eval(), &mut |_| Flow::Continue).unwrap();
            let whole = tune_with(&f, &spec, &mut Whole(eval()), &mut |_| Flow::Continue).unwrap();
            assert_eq!(fast.pso, whole.pso, "{objective:?}");
            assert_eq!(fast.best_cost.to_bits(), whole.best_cost.to_bits());
            for (a, b) in fast.pso.history.iter().zip(&whole.pso.history) {
                assert_eq!(a.to_bits(), b.to_bits());
            }
        }
    }

    /// The reference sampled once for every particle gives each run the
    /// bits of a plain run, for a law that previews the reference (MPC) too.
    #[test]
    fn shared_reference_same_cost() {
        let mut f = pid_file();
        f.controller.insert("kind".into(), Value::Str("mpc".into()));
        let ranges = [ParamRange::closed("weight_u", 0.01, 1.0).unwrap()];
        let mut e = SimEvaluator::new(
            Experiment::new(f.clone()).unwrap(),
            &ranges,
            Objective::Itae,
        )
        .unwrap();
        for w in [0.05, 0.5] {
            let c = e.evaluate(&[w]).unwrap();
            let file = apply(&f, &ranges, &[w]).unwrap();
            let plain = crate::runner::run(&Experiment::new(file).unwrap()).unwrap();
            assert_eq!(c.to_bits(), plain.summary.metrics.itae.to_bits());
            assert_eq!(e.last, Some(plain.summary.metrics));
        }
        assert!(e.table.is_some());
    }

    /// A run whose cost reaches the bound may stop early with a value at or
    /// above it; below the bound the cost is exact.
    #[test]
    fn evaluate_below_bound() {
        let f = pid_file();
        let ranges = default_ranges(control::law("pid").unwrap()).unwrap();
        let mut e =
            SimEvaluator::new(Experiment::new(f).unwrap(), &ranges, Objective::Itae).unwrap();
        let p = [0.2, 0.5, 0.0];
        let exact = e.evaluate(&p).unwrap();
        assert_eq!(
            e.evaluate_below(&p, exact * 2.0).unwrap().to_bits(),
            exact.to_bits()
        );
        let cut = e.evaluate_below(&p, exact / 4.0).unwrap();
        assert!(cut >= exact / 4.0 && cut <= exact, "{cut} vs {exact}");
        assert!(e.last.is_none());
    }

    /// The simulated evaluator's cost is the run's ITAE, and the tuned file carries the best values.
    #[test]
    fn tune_pid_on_nominal() {
        let f = pid_file();
        let exp = Experiment::new(f.clone()).unwrap();
        let direct = crate::runner::run(&exp).unwrap().summary.metrics.itae;
        let spec = TuneSpec {
            pso: PsoConfig {
                population: 4,
                iterations: 3,
                ..PsoConfig::default()
            },
            start_from_file: true,
            ..TuneSpec::defaults(&f).unwrap()
        };
        let mut calls = 0;
        let t = tune(&f, &spec, &mut |_| {
            calls += 1;
            Flow::Continue
        })
        .unwrap();
        assert_eq!(calls, 4);
        assert!(t.best_cost <= direct, "{} > {direct}", t.best_cost);
        let again = crate::runner::run(&Experiment::new(t.file.clone()).unwrap())
            .unwrap()
            .summary
            .metrics
            .itae;
        assert_eq!(again, t.best_cost);
        assert_eq!(t.best.get("kp"), t.file.controller.get("kp"));
    }
}
