//! Particle swarm optimisation, (4.26)–(4.32) and the step-by-step procedure
//! of Sec. 4.4.3.
//!
//! The swarm is generic: a particle is a vector of real parameters, each
//! confined to its own range (the thesis's "safe zone", e.g. (4.33)–(4.37)).
//! The cost of a particle comes from an [`Evaluator`], one closed-loop run per
//! particle as in the thesis; nothing here knows whether the stage behind the
//! evaluator is simulated or real.
//!
//! Two ways to drive it: [`run`] does everything and reports each iteration
//! through a callback that may stop it; [`Swarm`] exposes the same procedure
//! one iteration at a time (for a host that wants to yield between
//! iterations, such as a Web Worker).

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt;

use serde::Serialize;

use crate::error::ConfigError;
use crate::params::{Bound, format_range};
use crate::rng::Rng;

/// The cost given to a particle whose run was refused, stopped or produced a
/// non-finite figure: large and finite, so the swarm's comparisons stay
/// ordinary numbers (never NaN) and such a particle never becomes a best.
pub const FAIL_COST: f64 = 1.0e12;

/// One searched parameter: its name (the key in the controller table) and its
/// range. Both ends must be finite; an open end is searched up to a hair's
/// breadth from it (1e-9 of the span), never on it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ParamRange {
    /// The controller key, e.g. `kp`.
    pub name: String,
    /// Lower end (open or closed, never [`Bound::None`]).
    pub min: Bound,
    /// Upper end (open or closed, never [`Bound::None`]).
    pub max: Bound,
}

fn bound_value(b: Bound) -> Option<f64> {
    match b {
        Bound::None => None,
        Bound::Closed(x) | Bound::Open(x) => Some(x),
    }
}

impl ParamRange {
    /// A range `min..max`, refused unless both ends are finite numbers with
    /// min < max. `path` names the option or key for the error.
    pub fn new(name: &str, min: Bound, max: Bound, path: &str) -> Result<Self, ConfigError> {
        let (Some(lo), Some(hi)) = (bound_value(min), bound_value(max)) else {
            return Err(ConfigError::invalid(
                path,
                "a searched range needs two finite ends",
            ));
        };
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(ConfigError::invalid(
                path,
                format!(
                    "the range {} is empty or not finite (need lo < hi)",
                    format_range(min, max)
                ),
            ));
        }
        Ok(Self {
            name: name.to_string(),
            min,
            max,
        })
    }

    /// The closed range `[lo, hi]`.
    pub fn closed(name: &str, lo: f64, hi: f64) -> Result<Self, ConfigError> {
        Self::new(name, Bound::Closed(lo), Bound::Closed(hi), name)
    }

    /// The lower end's value.
    pub fn lo(&self) -> f64 {
        bound_value(self.min).unwrap_or(0.0)
    }

    /// The upper end's value.
    pub fn hi(&self) -> f64 {
        bound_value(self.max).unwrap_or(0.0)
    }

    /// The closed interval the swarm really searches (open ends pulled in).
    fn search(&self) -> (f64, f64) {
        let (lo, hi) = (self.lo(), self.hi());
        let eps = 1e-9 * (hi - lo);
        let a = if matches!(self.min, Bound::Open(_)) {
            lo + eps
        } else {
            lo
        };
        let b = if matches!(self.max, Bound::Open(_)) {
            hi - eps
        } else {
            hi
        };
        (a, b)
    }

    /// The range as text, e.g. `(0, 0.5]`.
    pub fn display(&self) -> String {
        format_range(self.min, self.max)
    }
}

/// The swarm's settings.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PsoConfig {
    /// NumofPo, the number of particles (Table 4.1: 5 or 15). 1..=1000.
    pub population: usize,
    /// NumofIter, the iterations after the initial evaluation (Table 4.1: 15). 0..=10000.
    pub iterations: usize,
    /// c1, the cognitive coefficient of (4.30), in [0, 4] (Sec. 4.4.3).
    pub c1: f64,
    /// c2, the social coefficient of (4.30), in [0, 4].
    pub c2: f64,
    /// Velocity limit of step 2c as a fraction of each range's span:
    /// `|V| ≤ v_max_fraction·(hi − lo)`, in (0, 1]. The thesis gives no value.
    pub v_max_fraction: f64,
    /// Seed of every random draw (initial positions, R1, R2, J).
    pub seed: u64,
}

impl Default for PsoConfig {
    /// The thesis's first row of Table 4.1 (5 particles, 15 iterations);
    /// c1 = c2 = 1.5 and a velocity limit of 20 % of the span, which the
    /// thesis does not give (it only says 0 ≤ c1, c2 ≤ 4).
    fn default() -> Self {
        Self {
            population: 5,
            iterations: 15,
            c1: 1.5,
            c2: 1.5,
            v_max_fraction: 0.2,
            seed: 1,
        }
    }
}

impl PsoConfig {
    /// Checks every setting; errors name the setting as `pso.<name>`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(1..=1000).contains(&self.population) {
            return Err(ConfigError::OutOfRange {
                path: "pso.population".into(),
                value: self.population as f64,
                range: "1..=1000".into(),
                equation: "(4.28)",
            });
        }
        if self.iterations > 10_000 {
            return Err(ConfigError::OutOfRange {
                path: "pso.iterations".into(),
                value: self.iterations as f64,
                range: "0..=10000".into(),
                equation: "(4.29)",
            });
        }
        for (name, c) in [("c1", self.c1), ("c2", self.c2)] {
            if !(c.is_finite() && (0.0..=4.0).contains(&c)) {
                return Err(ConfigError::OutOfRange {
                    path: format!("pso.{name}"),
                    value: c,
                    range: "[0, 4]".into(),
                    equation: "(4.30)",
                });
            }
        }
        let f = self.v_max_fraction;
        if !(f.is_finite() && f > 0.0 && f <= 1.0) {
            return Err(ConfigError::OutOfRange {
                path: "pso.v_max_fraction".into(),
                value: f,
                range: "(0, 1]".into(),
                equation: "",
            });
        }
        Ok(())
    }
}

/// Why an evaluation gave no cost.
#[derive(Clone, Debug, PartialEq)]
pub enum EvalError {
    /// This particle's parameters were refused, or its run failed in a way
    /// that only concerns this particle: it gets [`FAIL_COST`] and the swarm
    /// goes on.
    Refused(String),
    /// The evaluator cannot go on (a real stage's link is gone): the swarm
    /// stops and reports it.
    Fatal(String),
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Refused(m) => write!(f, "particle refused: {m}"),
            Self::Fatal(m) => write!(f, "evaluation failed: {m}"),
        }
    }
}

/// The objective of the swarm: one closed-loop run with the given parameter
/// values (in the order of the swarm's ranges), returning the cost to
/// minimise. The set of evaluators is open (the simulated stage, a real stage
/// through the bridge, a test function), hence a trait.
pub trait Evaluator {
    /// The cost of `params`; lower is better.
    fn evaluate(&mut self, params: &[f64]) -> Result<f64, EvalError>;

    /// The cost of `params` when the caller only acts on a cost below
    /// `bound` (the swarm passes the particle's own best, P_best,i's cost:
    /// a cost at or above it changes neither best). An evaluator may stop
    /// the run as soon as the cost is known to be ≥ `bound` and return any
    /// value ≥ `bound` instead; the swarm's result is then the same, bit for
    /// bit. `bound` is +∞ when the exact cost is needed. The default runs
    /// [`Evaluator::evaluate`] to the end.
    fn evaluate_below(&mut self, params: &[f64], bound: f64) -> Result<f64, EvalError> {
        let _ = bound;
        self.evaluate(params)
    }
}

/// Why the swarm stopped without a result.
#[derive(Clone, Debug, PartialEq)]
pub enum TuneError {
    /// The settings or the experiment were refused.
    Config(ConfigError),
    /// The evaluator failed for good ([`EvalError::Fatal`]).
    Evaluator(String),
}

impl fmt::Display for TuneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Config(e) => write!(f, "{e}"),
            Self::Evaluator(m) => write!(f, "evaluation failed: {m}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for TuneError {}

impl From<ConfigError> for TuneError {
    fn from(e: ConfigError) -> Self {
        Self::Config(e)
    }
}

/// What the swarm reports after the initial evaluation (iteration 0) and
/// after each iteration.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Progress {
    /// 0 after the initial evaluation (Step 1), then 1..=iterations.
    pub iteration: usize,
    /// The number of iterations planned.
    pub iterations: usize,
    /// Closed-loop runs so far.
    pub evaluations: usize,
    /// The global best cost so far.
    pub best_cost: f64,
    /// The global best position G_best (4.29), in the order of the ranges.
    pub best: Vec<f64>,
}

/// What the progress callback answers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Go on with the next iteration.
    Continue,
    /// Stop now and return the best found so far.
    Stop,
}

/// The swarm's result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PsoResult {
    /// G_best at the end (Step 3), in the order of the ranges.
    pub best: Vec<f64>,
    /// Its cost.
    pub best_cost: f64,
    /// The global best cost after the initial evaluation and after each
    /// iteration (Fig. 4.7): `history[i]` is after iteration i. Never increases.
    pub history: Vec<f64>,
    /// The global best position at the same moments.
    pub best_history: Vec<Vec<f64>>,
    /// Closed-loop runs made.
    pub evaluations: usize,
    /// True when the callback stopped the swarm early.
    pub stopped: bool,
}

/// The swarm, one iteration at a time.
#[derive(Clone, Debug)]
pub struct Swarm {
    ranges: Vec<ParamRange>,
    cfg: PsoConfig,
    rng: Rng,
    /// X_i (4.26).
    x: Vec<Vec<f64>>,
    /// V_i (4.27).
    v: Vec<Vec<f64>>,
    /// P_best,i (4.28) and its cost.
    pbest: Vec<Vec<f64>>,
    pbest_cost: Vec<f64>,
    /// G_best (4.29) and its cost.
    gbest: Vec<f64>,
    gbest_cost: f64,
    history: Vec<f64>,
    best_history: Vec<Vec<f64>>,
    iteration: usize,
    initialised: bool,
    evaluations: usize,
}

impl Swarm {
    /// A swarm over `ranges` with settings `cfg`. Initial positions are drawn
    /// uniformly in the ranges (Step 1a); if `start` is given (for instance
    /// the experiment's own values), particle 0 starts there instead, clamped
    /// into the ranges, so the result is never worse than the start.
    pub fn new(
        ranges: Vec<ParamRange>,
        cfg: PsoConfig,
        start: Option<&[f64]>,
    ) -> Result<Self, ConfigError> {
        cfg.validate()?;
        if ranges.is_empty() {
            return Err(ConfigError::invalid(
                "pso.params",
                "nothing to tune: give at least one parameter range",
            ));
        }
        for (i, r) in ranges.iter().enumerate() {
            // Re-check: the fields are public.
            ParamRange::new(&r.name, r.min, r.max, &format!("pso.params[{i}]"))?;
        }
        if let Some(s) = start
            && s.len() != ranges.len()
        {
            return Err(ConfigError::invalid(
                "pso.start",
                format!("has {} values for {} ranges", s.len(), ranges.len()),
            ));
        }
        let mut rng = Rng::new(cfg.seed);
        let d = ranges.len();
        let mut x = Vec::with_capacity(cfg.population);
        let mut v = Vec::with_capacity(cfg.population);
        for i in 0..cfg.population {
            let mut xi = Vec::with_capacity(d);
            let mut vi = Vec::with_capacity(d);
            for (j, r) in ranges.iter().enumerate() {
                let (lo, hi) = r.search();
                let vmax = cfg.v_max_fraction * (hi - lo);
                let pos = match start {
                    Some(s) if i == 0 && s[j].is_finite() => s[j].clamp(lo, hi),
                    _ => rng.range(lo, hi),
                };
                xi.push(pos);
                vi.push(rng.range(-vmax, vmax));
            }
            x.push(xi);
            v.push(vi);
        }
        Ok(Self {
            pbest: x.clone(),
            pbest_cost: alloc::vec![FAIL_COST; cfg.population],
            gbest: x[0].clone(),
            gbest_cost: f64::INFINITY,
            history: Vec::with_capacity(cfg.iterations + 1),
            best_history: Vec::with_capacity(cfg.iterations + 1),
            ranges,
            cfg,
            rng,
            x,
            v,
            iteration: 0,
            initialised: false,
            evaluations: 0,
        })
    }

    /// The ranges searched.
    pub fn ranges(&self) -> &[ParamRange] {
        &self.ranges
    }

    /// The settings.
    pub fn config(&self) -> &PsoConfig {
        &self.cfg
    }

    /// True once every planned iteration ran.
    pub fn done(&self) -> bool {
        self.initialised && self.iteration >= self.cfg.iterations
    }

    /// One closed-loop run of particle i; only a cost below `bound` matters
    /// (see [`Evaluator::evaluate_below`]).
    fn cost(&mut self, eval: &mut dyn Evaluator, i: usize, bound: f64) -> Result<f64, TuneError> {
        self.evaluations += 1;
        match eval.evaluate_below(&self.x[i], bound) {
            Ok(c) if c.is_finite() => Ok(c.min(FAIL_COST)),
            Ok(_) | Err(EvalError::Refused(_)) => Ok(FAIL_COST),
            Err(EvalError::Fatal(m)) => Err(TuneError::Evaluator(m)),
        }
    }

    fn progress(&self) -> Progress {
        Progress {
            iteration: self.iteration,
            iterations: self.cfg.iterations,
            evaluations: self.evaluations,
            best_cost: self.gbest_cost,
            best: self.gbest.clone(),
        }
    }

    fn record(&mut self) -> Progress {
        self.history.push(self.gbest_cost);
        self.best_history.push(self.gbest.clone());
        self.progress()
    }

    /// Step 1: evaluates every particle at its initial position (1c),
    /// P_best = X (1b) and G_best = the best of them.
    fn initialise(&mut self, eval: &mut dyn Evaluator) -> Result<Progress, TuneError> {
        for i in 0..self.x.len() {
            // P_best,i takes this cost whatever it is: the exact one is needed.
            let c = self.cost(eval, i, f64::INFINITY)?;
            self.pbest_cost[i] = c;
            if c < self.gbest_cost {
                self.gbest_cost = c;
                self.gbest.clone_from(&self.x[i]);
            }
        }
        self.initialised = true;
        Ok(self.record())
    }

    /// The next stage of the procedure: the initial evaluation (Step 1) on
    /// the first call, then one iteration of Step 2 per call. Returns the
    /// progress after it; once [`Swarm::done`], returns the final progress
    /// without evaluating anything.
    pub fn step(&mut self, eval: &mut dyn Evaluator) -> Result<Progress, TuneError> {
        if !self.initialised {
            return self.initialise(eval);
        }
        if self.done() {
            return Ok(self.progress());
        }
        // 2a: G_best(k) = G_best(k−1) (it is kept in place).
        // J(k) = 0.5 + rand (4.32): one draw per iteration k, as printed.
        let j = 0.5 + self.rng.uniform();
        let (c1, c2) = (self.cfg.c1, self.cfg.c2);
        // Each particle in turn runs steps 2b–2h, one closed-loop run each,
        // as on the real stage; a G_best improved by one particle is seen
        // by the particles after it in the same iteration.
        for i in 0..self.x.len() {
            for d in 0..self.ranges.len() {
                let (lo, hi) = self.ranges[d].search();
                let vmax = self.cfg.v_max_fraction * (hi - lo);
                // R1, R2 of (4.30): diagonal, a fresh draw per dimension.
                let r1 = self.rng.uniform();
                let r2 = self.rng.uniform();
                let xi = self.x[i][d];
                // 2b: velocity (4.30); 2c: restricted to [−v_max, v_max].
                let vel = j * self.v[i][d]
                    + c1 * (self.pbest[i][d] - xi) * r1
                    + c2 * (self.gbest[d] - xi) * r2;
                let vel = vel.clamp(-vmax, vmax);
                self.v[i][d] = vel;
                // 2d: position (4.31); 2e: kept inside the safe zone.
                self.x[i][d] = (xi + vel).clamp(lo, hi);
            }
            // 2f: one closed-loop run. A cost ≥ P_best,i's (≥ G_best's)
            // changes nothing below, so the run may stop once it is known
            // to reach it (the evaluator's choice).
            let bound = self.pbest_cost[i];
            let c = self.cost(eval, i, bound)?;
            // 2g and 2h as printed update the bests when the new ITAE is
            // ≥ the old one, and 2h says "personal best" for the global best
            // (THESIS-NOTES): the text minimises the ITAE, so a best is
            // replaced only by a strictly lower cost, and 2h updates G_best.
            if c < self.pbest_cost[i] {
                self.pbest_cost[i] = c;
                self.pbest[i].clone_from(&self.x[i]);
            }
            if c < self.gbest_cost {
                self.gbest_cost = c;
                self.gbest.clone_from(&self.x[i]);
            }
        }
        self.iteration += 1;
        Ok(self.record())
    }

    /// The result so far (Step 3: G_best).
    pub fn result(&self, stopped: bool) -> PsoResult {
        PsoResult {
            best: self.gbest.clone(),
            best_cost: self.gbest_cost,
            history: self.history.clone(),
            best_history: self.best_history.clone(),
            evaluations: self.evaluations,
            stopped,
        }
    }
}

/// Runs the whole procedure of Sec. 4.4.3: the initial evaluation, then
/// `cfg.iterations` iterations, calling `progress` after each (iteration 0 is
/// the initial evaluation). `progress` returning [`Flow::Stop`] ends the run
/// with the best found so far (`stopped = true`).
pub fn run(
    ranges: Vec<ParamRange>,
    cfg: PsoConfig,
    start: Option<&[f64]>,
    eval: &mut dyn Evaluator,
    progress: &mut dyn FnMut(&Progress) -> Flow,
) -> Result<PsoResult, TuneError> {
    let mut swarm = Swarm::new(ranges, cfg, start)?;
    loop {
        let p = swarm.step(eval)?;
        if progress(&p) == Flow::Stop {
            return Ok(swarm.result(!swarm.done()));
        }
        if swarm.done() {
            return Ok(swarm.result(false));
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A quadratic bowl with its minimum at `at`.
    struct Bowl {
        at: Vec<f64>,
        calls: usize,
    }

    impl Evaluator for Bowl {
        fn evaluate(&mut self, p: &[f64]) -> Result<f64, EvalError> {
            self.calls += 1;
            Ok(p.iter().zip(&self.at).map(|(a, b)| (a - b) * (a - b)).sum())
        }
    }

    fn box3() -> Vec<ParamRange> {
        alloc::vec![
            ParamRange::closed("a", -1.0, 1.0).unwrap(),
            ParamRange::closed("b", 0.0, 2.0).unwrap(),
            ParamRange::closed("c", 5.0, 6.0).unwrap(),
        ]
    }

    fn go(cfg: PsoConfig, eval: &mut dyn Evaluator) -> PsoResult {
        run(box3(), cfg, None, eval, &mut |_| Flow::Continue).unwrap()
    }

    /// The swarm finds the minimum of a bowl inside the box, and the history is non-increasing.
    #[test]
    fn finds_bowl_minimum() {
        let mut b = Bowl {
            at: alloc::vec![0.3, 1.2, 5.5],
            calls: 0,
        };
        let cfg = PsoConfig {
            population: 15,
            iterations: 60,
            ..PsoConfig::default()
        };
        let r = go(cfg, &mut b);
        // J = 0.5 + rand (4.32) has mean 1: the swarm keeps exploring, so it
        // gets close, not to machine precision (the cost starts near 0.25).
        assert!(r.best_cost < 1e-3, "{r:?}");
        assert_eq!(r.history.len(), 61);
        assert!(r.history.windows(2).all(|w| w[1] <= w[0]));
        assert_eq!(b.calls, 15 * 61);
        assert_eq!(r.evaluations, b.calls);
    }

    /// A minimum outside the box ends on the box's edge: positions stay in the safe zone.
    #[test]
    fn stays_in_safe_zone() {
        struct Check(Bowl, Vec<ParamRange>);
        impl Evaluator for Check {
            fn evaluate(&mut self, p: &[f64]) -> Result<f64, EvalError> {
                for (x, r) in p.iter().zip(&self.1) {
                    assert!(*x >= r.lo() && *x <= r.hi(), "{x} outside {r:?}");
                }
                self.0.evaluate(p)
            }
        }
        let mut c = Check(
            Bowl {
                at: alloc::vec![3.0, -1.0, 5.5],
                calls: 0,
            },
            box3(),
        );
        let r = go(
            PsoConfig {
                population: 10,
                iterations: 40,
                ..PsoConfig::default()
            },
            &mut c,
        );
        assert!(
            (r.best[0] - 1.0).abs() < 1e-3 && r.best[1].abs() < 1e-3,
            "{r:?}"
        );
    }

    /// An open end is never searched on: (0, 1] keeps every particle above 0.
    #[test]
    fn open_end_excluded() {
        let ranges =
            alloc::vec![ParamRange::new("k", Bound::Open(0.0), Bound::Closed(1.0), "k").unwrap()];
        let mut b = Bowl {
            at: alloc::vec![-5.0],
            calls: 0,
        };
        let r = run(
            ranges,
            PsoConfig {
                iterations: 30,
                ..PsoConfig::default()
            },
            None,
            &mut b,
            &mut |_| Flow::Continue,
        )
        .unwrap();
        assert!(r.best[0] > 0.0 && r.best[0] < 1e-6, "{:?}", r.best);
    }

    /// The same seed gives the same result; another seed another search path.
    #[test]
    fn deterministic_by_seed() {
        let mk = |seed| {
            let mut b = Bowl {
                at: alloc::vec![0.1, 0.2, 5.3],
                calls: 0,
            };
            go(
                PsoConfig {
                    seed,
                    ..PsoConfig::default()
                },
                &mut b,
            )
        };
        assert_eq!(mk(3), mk(3));
        assert_ne!(mk(3).history, mk(4).history);
    }

    /// Refused particles get the finite FAIL_COST and never become the best.
    #[test]
    fn refused_particles_cost_fail() {
        struct HalfRefused;
        impl Evaluator for HalfRefused {
            fn evaluate(&mut self, p: &[f64]) -> Result<f64, EvalError> {
                if p[0] > 0.0 {
                    Err(EvalError::Refused("a > 0".into()))
                } else {
                    Ok(-p[0])
                }
            }
        }
        let r = go(PsoConfig::default(), &mut HalfRefused);
        assert!(r.best[0] <= 0.0);
        assert!(r.history.iter().all(|c| c.is_finite()));
    }

    /// A NaN cost counts as a failure, never as a best.
    #[test]
    fn nan_cost_is_fail() {
        struct Nan;
        impl Evaluator for Nan {
            fn evaluate(&mut self, _p: &[f64]) -> Result<f64, EvalError> {
                Ok(f64::NAN)
            }
        }
        let r = go(PsoConfig::default(), &mut Nan);
        assert_eq!(r.best_cost, FAIL_COST);
    }

    /// The callback sees every iteration and can stop the swarm early.
    #[test]
    fn callback_stops() {
        let mut b = Bowl {
            at: alloc::vec![0.0, 1.0, 5.0],
            calls: 0,
        };
        let mut seen = Vec::new();
        let r = run(
            box3(),
            PsoConfig::default(),
            None,
            &mut b,
            &mut |p: &Progress| {
                seen.push(p.iteration);
                if p.iteration == 3 {
                    Flow::Stop
                } else {
                    Flow::Continue
                }
            },
        )
        .unwrap();
        assert_eq!(seen, [0, 1, 2, 3]);
        assert!(r.stopped);
        assert_eq!(r.history.len(), 4);
        assert_eq!(b.calls, 5 * 4);
    }

    /// A fatal evaluator error ends the swarm with that error.
    #[test]
    fn fatal_error_ends() {
        struct Gone;
        impl Evaluator for Gone {
            fn evaluate(&mut self, _p: &[f64]) -> Result<f64, EvalError> {
                Err(EvalError::Fatal("link lost".into()))
            }
        }
        let e = run(box3(), PsoConfig::default(), None, &mut Gone, &mut |_| {
            Flow::Continue
        });
        assert_eq!(e, Err(TuneError::Evaluator("link lost".into())));
    }

    /// A start position is evaluated first, so the result is never worse than it.
    #[test]
    fn start_is_kept() {
        let mut b = Bowl {
            at: alloc::vec![0.5, 0.5, 5.5],
            calls: 0,
        };
        let r = run(
            box3(),
            PsoConfig {
                iterations: 0,
                ..PsoConfig::default()
            },
            Some(&[0.5, 0.5, 5.5]),
            &mut b,
            &mut |_| Flow::Continue,
        )
        .unwrap();
        assert_eq!(r.best_cost, 0.0);
    }

    /// Bad settings are refused with the setting's name.
    #[test]
    fn bad_settings_refused() {
        let e = Swarm::new(
            box3(),
            PsoConfig {
                population: 0,
                ..PsoConfig::default()
            },
            None,
        )
        .unwrap_err();
        assert_eq!(e.path(), "pso.population");
        let e = ParamRange::closed("kp", 1.0, 0.5).unwrap_err();
        assert_eq!(e.path(), "kp");
    }
}
