//! Particle swarm optimisation, (4.26)–(4.32) and the step-by-step procedure
//! of Sec. 4.4.3.
//!
//! The swarm is generic: a particle is a vector of real parameters, each
//! confined to its own range (the thesis's "safe zone", e.g. (4.33)–(4.37)).
//! The cost of a particle comes from an [`Evaluator`] (`tune/evaluator.rs`), one closed-loop run per
//! particle as in the thesis; nothing here knows whether the stage behind the
//! evaluator is simulated or real.
//!
//! Two ways to drive it: [`run`] does everything and reports each iteration
//! through a callback that may stop it; [`Swarm`] exposes the same procedure
//! one iteration at a time (for a host that wants to yield between
//! iterations, such as a Web Worker). [`run_batched`] and
//! [`Swarm::step_batched`] are the same procedure with several runs at once
//! ([`BatchEvaluator`]: speculation, exact for an evaluator whose answer
//! depends on the particle alone); the threads are the host's (`std`:
//! `tune::with_threads`).

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt;
use core::ops::ControlFlow;

use serde::Serialize;

use super::evaluator::{BatchEvaluator, EvalError, Evaluator, FAIL_COST, Job};
use crate::error::ConfigError;
use crate::params::{Absent, Bound, FieldSpec, ParamKind, ParamSpec, format_range};
use crate::rng::Rng;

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

/// The swarm's settings a user types (the lab's Tune fields, `hw-bridge
/// tune`'s flags): population and iterations as [`PsoConfig::validate`]
/// checks them, the seed as the lab's tuner takes it (a u32), the objective
/// of (4.24)–(4.25). The lab builds and checks its fields from these.
pub static PSO_FIELDS: &[FieldSpec] = &[
    FieldSpec {
        spec: ParamSpec {
            name: "population",
            symbol: "NumofPo",
            kind: ParamKind::Int {
                default: 5,
                min: 1,
                max: 1000,
            },
            unit: "",
            equation: "(4.28)",
            doc: "particles of the swarm (Table 4.1: 5 or 15), one closed-loop run each per iteration",
        },
        absent: Absent::Default,
    },
    FieldSpec {
        spec: ParamSpec {
            name: "iterations",
            symbol: "NumofIter",
            kind: ParamKind::Int {
                default: 15,
                min: 0,
                max: 10_000,
            },
            unit: "",
            equation: "(4.29)",
            doc: "iterations after the initial evaluation (Table 4.1: 15)",
        },
        absent: Absent::Default,
    },
    FieldSpec {
        spec: ParamSpec::choice(
            "objective",
            "itae",
            &["itae", "rmste", "maxte"],
            "(4.25)",
            "the figure the swarm minimises: ITAE (4.25), RMSTE (2.95) or MAXTE (2.96)",
        ),
        absent: Absent::Default,
    },
    FieldSpec {
        spec: ParamSpec {
            name: "seed",
            symbol: "",
            kind: ParamKind::Int {
                default: 1,
                min: 0,
                max: u32::MAX as i64,
            },
            unit: "",
            equation: "",
            doc: "seed of every random draw of the swarm: the same seed gives the same tuning",
        },
        absent: Absent::Default,
    },
];

/// Asks `eval` for the runs `jobs` (no call for none), counted in `counts`;
/// an evaluator that does not answer each job once ends the swarm.
fn ask(
    eval: &mut dyn BatchEvaluator,
    jobs: &[Job<'_>],
    out: &mut Vec<Result<f64, EvalError>>,
    counts: &mut Speculation,
) -> Result<(), TuneError> {
    if !jobs.is_empty() {
        eval.evaluate_batch(jobs, out);
        counts.batches += 1;
        counts.runs += jobs.len();
    }
    if out.len() != jobs.len() {
        return Err(TuneError::Evaluator(format!(
            "the batch evaluator gave {} answers for {} runs",
            out.len(),
            jobs.len()
        )));
    }
    Ok(())
}

/// What the batched swarm's speculation cost ([`Swarm::speculation`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Speculation {
    /// Calls of [`BatchEvaluator::evaluate_batch`].
    pub batches: usize,
    /// Runs asked of the batch evaluator.
    pub runs: usize,
    /// Of those, runs whose answer was thrown away: G_best changed before
    /// the particle's turn and moved its position.
    pub wasted: usize,
    /// Answers the evaluator knew without a run ([`BatchEvaluator::known`]).
    pub known: usize,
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
    /// Particle evaluations (closed-loop runs asked of the evaluator; a
    /// simulated one answers a position it ran before from its memo).
    pub evaluations: usize,
    /// True when the callback stopped the swarm early.
    pub stopped: bool,
}

/// The swarm, one iteration at a time.
///
/// ```
/// use piezolab_core::params::Bound;
/// use piezolab_core::tune::{EvalError, Evaluator, ParamRange, PsoConfig, Swarm};
///
/// // Any cost: here (x − 0.3)², whose minimum the swarm finds.
/// struct Bowl;
/// impl Evaluator for Bowl {
///     fn evaluate(&mut self, p: &[f64]) -> Result<f64, EvalError> {
///         Ok((p[0] - 0.3).powi(2))
///     }
/// }
/// let x = ParamRange::new("x", Bound::Closed(0.0), Bound::Closed(1.0), "pso.params[0]")?;
/// let cfg = PsoConfig { population: 10, iterations: 30, ..PsoConfig::default() };
/// let mut swarm = Swarm::new(vec![x], cfg, None)?;
/// while !swarm.done() {
///     swarm.step(&mut Bowl).expect("the cost never fails");
/// }
/// let best = swarm.result(false);
/// assert!((best.best[0] - 0.3).abs() < 1e-3, "{:?}", best.best);
/// # Ok::<(), piezolab_core::ConfigError>(())
/// ```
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
    /// J(k) of the current iteration (4.32).
    j: f64,
    /// R1, R2 of (4.30) of the current iteration: particle by particle,
    /// dimension by dimension, R1 then R2 (the order of the draws).
    draws: Vec<f64>,
    /// Each particle's next velocity and position (steps 2b–2e), computed
    /// before they are taken.
    next_v: Vec<Vec<f64>>,
    next_x: Vec<Vec<f64>>,
    /// G_best's changes so far (the batched step's check of a speculation).
    gbest_changes: usize,
    speculation: Speculation,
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
        let (next_v, next_x) = (v.clone(), x.clone());
        let draws = Vec::with_capacity(2 * cfg.population * d);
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
            j: 0.0,
            draws,
            next_v,
            next_x,
            gbest_changes: 0,
            speculation: Speculation::default(),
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

    /// The cost the swarm takes from an evaluator's answer: a finite cost
    /// (at most [`FAIL_COST`]), [`FAIL_COST`] for a refusal or a non-finite
    /// figure; a fatal error ends the swarm.
    fn score(answer: Result<f64, EvalError>) -> Result<f64, TuneError> {
        match answer {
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

    /// Step 1b–1c for particle i, whose initial position cost `c`:
    /// P_best,i = X_i with that cost, and G_best if it is the best so far.
    fn take_initial(&mut self, i: usize, c: f64) {
        self.evaluations += 1;
        self.pbest_cost[i] = c;
        if c < self.gbest_cost {
            self.gbest_cost = c;
            self.gbest.clone_from(&self.x[i]);
            self.gbest_changes += 1;
        }
    }

    /// Step 1: evaluates every particle at its initial position (1c),
    /// P_best = X (1b) and G_best = the best of them.
    fn initialise(&mut self, eval: &mut dyn Evaluator) -> Result<Progress, TuneError> {
        for i in 0..self.x.len() {
            // P_best,i takes this cost whatever it is: the exact one is needed.
            let c = Self::score(eval.evaluate_below(&self.x[i], f64::INFINITY))?;
            self.take_initial(i, c);
        }
        self.initialised = true;
        Ok(self.record())
    }

    /// The draws of one iteration of Step 2, in the order printed: J(k) =
    /// 0.5 + rand (4.32), one per iteration k; then for each particle in
    /// turn, for each dimension, R1 and R2 of (4.30) (diagonal: a fresh
    /// draw per dimension). No draw depends on a cost.
    fn draw_iteration(&mut self) {
        self.j = 0.5 + self.rng.uniform();
        self.draws.clear();
        for _ in 0..2 * self.x.len() * self.ranges.len() {
            self.draws.push(self.rng.uniform());
        }
    }

    /// Steps 2b–2e of particle i against the G_best of now: its next
    /// velocity and position, into `next_v[i]`, `next_x[i]`.
    fn propose(&mut self, i: usize) {
        let (c1, c2, j) = (self.cfg.c1, self.cfg.c2, self.j);
        let dims = self.ranges.len();
        for d in 0..dims {
            let (lo, hi) = self.ranges[d].search();
            let vmax = self.cfg.v_max_fraction * (hi - lo);
            let r1 = self.draws[2 * (i * dims + d)];
            let r2 = self.draws[2 * (i * dims + d) + 1];
            let xi = self.x[i][d];
            // 2b: velocity (4.30); 2c: restricted to [−v_max, v_max].
            let vel = j * self.v[i][d]
                + c1 * (self.pbest[i][d] - xi) * r1
                + c2 * (self.gbest[d] - xi) * r2;
            let vel = vel.clamp(-vmax, vmax);
            self.next_v[i][d] = vel;
            // 2d: position (4.31); 2e: kept inside the safe zone.
            self.next_x[i][d] = (xi + vel).clamp(lo, hi);
        }
    }

    /// Takes particle i's proposed velocity and position, then its cost
    /// `c` (2f): 2g and 2h.
    fn take(&mut self, i: usize, c: f64) {
        core::mem::swap(&mut self.v[i], &mut self.next_v[i]);
        core::mem::swap(&mut self.x[i], &mut self.next_x[i]);
        self.evaluations += 1;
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
            self.gbest_changes += 1;
        }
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
        self.draw_iteration();
        // Each particle in turn runs steps 2b–2h, one closed-loop run each,
        // as on the real stage; a G_best improved by one particle is seen
        // by the particles after it in the same iteration.
        for i in 0..self.x.len() {
            self.propose(i);
            // 2f: one closed-loop run. A cost ≥ P_best,i's (≥ G_best's)
            // changes nothing, so the run may stop once it is known to
            // reach it (the evaluator's choice).
            let c = Self::score(eval.evaluate_below(&self.next_x[i], self.pbest_cost[i]))?;
            self.take(i, c);
        }
        self.iteration += 1;
        Ok(self.record())
    }

    /// [`Swarm::step`] with runs made several at once: the same procedure,
    /// the same result bit for bit when the evaluator's answer is a function
    /// of the job alone (see [`BatchEvaluator`]). An answer is taken in
    /// particle order, so a fatal error ends the swarm at the particle the
    /// sequential swarm ends at, and a refusal costs [`FAIL_COST`] there.
    pub fn step_batched(&mut self, eval: &mut dyn BatchEvaluator) -> Result<Progress, TuneError> {
        if !self.initialised {
            return self.initialise_batched(eval);
        }
        if self.done() {
            return Ok(self.progress());
        }
        self.draw_iteration();
        let n = self.x.len();
        let width = eval.width().max(1);
        let mut answers: Vec<Option<Result<f64, EvalError>>> = (0..n).map(|_| None).collect();
        let mut ran = alloc::vec![false; n];
        let mut out = Vec::with_capacity(width);
        let mut kept = Vec::with_capacity(self.ranges.len());
        // Particles before `next` are taken.
        let mut next = 0;
        while next < n {
            // Speculate: the next particles' positions with the G_best of
            // now, until `width` of them need a run.
            let changes = self.gbest_changes;
            let (mut end, mut runs) = (next, 0);
            while end < n && runs < width {
                self.propose(end);
                answers[end] = eval.known(&self.next_x[end], self.pbest_cost[end]);
                ran[end] = answers[end].is_none();
                if ran[end] {
                    runs += 1;
                } else {
                    self.speculation.known += 1;
                }
                end += 1;
            }
            let jobs: Vec<Job<'_>> = (next..end)
                .filter(|&p| ran[p])
                .map(|p| Job {
                    particle: p,
                    params: &self.next_x[p],
                    bound: self.pbest_cost[p],
                })
                .collect();
            out.clear();
            ask(eval, &jobs, &mut out, &mut self.speculation)?;
            drop(jobs);
            let mut answered = out.drain(..);
            for p in next..end {
                if ran[p] {
                    answers[p] = answered.next();
                }
            }
            // Take the answers in particle order.
            while next < end {
                let p = next;
                if self.gbest_changes != changes {
                    // G_best moved since p's position was computed: compute
                    // it again; the answer stands only for the same bits.
                    kept.clone_from(&self.next_x[p]);
                    self.propose(p);
                    let same = kept
                        .iter()
                        .zip(&self.next_x[p])
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                    if !same {
                        self.speculation.wasted += (p..end).filter(|&q| ran[q]).count();
                        break;
                    }
                }
                let answer = answers[p].take().unwrap_or(Ok(FAIL_COST));
                let c = Self::score(answer)?;
                self.take(p, c);
                next += 1;
            }
        }
        self.iteration += 1;
        Ok(self.record())
    }

    /// Step 1 with runs made several at once: every initial position is
    /// known before any run, so all are asked in one batch.
    fn initialise_batched(&mut self, eval: &mut dyn BatchEvaluator) -> Result<Progress, TuneError> {
        let n = self.x.len();
        let mut answers: Vec<Option<Result<f64, EvalError>>> = (0..n)
            .map(|i| eval.known(&self.x[i], f64::INFINITY))
            .collect();
        let jobs: Vec<Job<'_>> = (0..n)
            .filter(|&i| answers[i].is_none())
            .map(|i| Job {
                particle: i,
                params: &self.x[i],
                bound: f64::INFINITY,
            })
            .collect();
        self.speculation.known += n - jobs.len();
        let mut out = Vec::with_capacity(jobs.len());
        ask(eval, &jobs, &mut out, &mut self.speculation)?;
        drop(jobs);
        let mut answered = out.into_iter();
        for a in answers.iter_mut().filter(|a| a.is_none()) {
            *a = answered.next();
        }
        for (i, a) in answers.into_iter().enumerate() {
            let c = Self::score(a.unwrap_or(Ok(FAIL_COST)))?;
            self.take_initial(i, c);
        }
        self.initialised = true;
        Ok(self.record())
    }

    /// What speculation cost so far (batched steps only).
    pub fn speculation(&self) -> Speculation {
        self.speculation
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
/// the initial evaluation). `progress` returning `ControlFlow::Break(())` ends the run
/// with the best found so far (`stopped = true`).
pub fn run(
    ranges: Vec<ParamRange>,
    cfg: PsoConfig,
    start: Option<&[f64]>,
    eval: &mut dyn Evaluator,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<PsoResult, TuneError> {
    let mut swarm = Swarm::new(ranges, cfg, start)?;
    drive(&mut swarm, &mut |s| s.step(eval), progress)
}

/// [`run`] with runs made several at once ([`Swarm::step_batched`]): the
/// same result, bit for bit, for an evaluator whose answer is a function of
/// the job alone. Also returns what speculation cost.
pub fn run_batched(
    ranges: Vec<ParamRange>,
    cfg: PsoConfig,
    start: Option<&[f64]>,
    eval: &mut dyn BatchEvaluator,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<(PsoResult, Speculation), TuneError> {
    let mut swarm = Swarm::new(ranges, cfg, start)?;
    let r = drive(&mut swarm, &mut |s| s.step_batched(eval), progress)?;
    Ok((r, swarm.speculation()))
}

/// Steps the swarm to the end or until `progress` stops it.
fn drive(
    swarm: &mut Swarm,
    step: &mut dyn FnMut(&mut Swarm) -> Result<Progress, TuneError>,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<PsoResult, TuneError> {
    loop {
        let p = step(swarm)?;
        if progress(&p).is_break() {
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
    use crate::tune::OneAtATime;

    /// The typed fields' ranges are the ones `PsoConfig::validate` and the
    /// objective's parser apply: each end is taken, one past it refused.
    #[test]
    fn pso_fields_are_what_validate_checks() {
        let int = |name: &str| {
            let f = PSO_FIELDS.iter().find(|f| f.spec.name == name).unwrap();
            match f.spec.kind {
                ParamKind::Int { min, max, .. } => (min, max),
                _ => panic!("{name} is not an integer"),
            }
        };
        let (lo, hi) = int("population");
        let with = |population: i64, iterations: i64| PsoConfig {
            population: population as usize,
            iterations: iterations as usize,
            ..PsoConfig::default()
        };
        assert!(with(lo, 0).validate().is_ok() && with(hi, 0).validate().is_ok());
        assert!(with(lo - 1, 0).validate().is_err() && with(hi + 1, 0).validate().is_err());
        let (lo, hi) = int("iterations");
        assert!(with(5, lo).validate().is_ok() && with(5, hi).validate().is_ok());
        assert!(with(5, hi + 1).validate().is_err());
        assert_eq!(int("seed"), (0, u32::MAX as i64));
        let f = PSO_FIELDS
            .iter()
            .find(|f| f.spec.name == "objective")
            .unwrap();
        let ParamKind::Choice { options, .. } = f.spec.kind else {
            panic!("objective")
        };
        let names: Vec<&str> = crate::tune::Objective::ALL
            .iter()
            .map(|o| o.name())
            .collect();
        assert_eq!(options, names.as_slice());
    }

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
        run(box3(), cfg, None, eval, &mut |_| ControlFlow::Continue(())).unwrap()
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
            &mut |_| ControlFlow::Continue(()),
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
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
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
            ControlFlow::Continue(())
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
            &mut |_| ControlFlow::Continue(()),
        )
        .unwrap();
        assert_eq!(r.best_cost, 0.0);
    }

    /// A pure evaluator: a bowl with its minimum at (0.3, 1.2, 5.5), a
    /// refused slab (0.5 < a < 0.6), a fatal pocket around `fatal_at` (if
    /// any), and an early stop: a cost at or above the bound is answered as
    /// a value between the bound and the cost, as a stopped run would.
    #[derive(Clone)]
    struct Pure {
        fatal_at: Option<f64>,
    }

    impl Evaluator for Pure {
        fn evaluate(&mut self, p: &[f64]) -> Result<f64, EvalError> {
            self.evaluate_below(p, f64::INFINITY)
        }
        fn evaluate_below(&mut self, p: &[f64], bound: f64) -> Result<f64, EvalError> {
            if let Some(f) = self.fatal_at
                && (p[0] - f).abs() < 0.05
            {
                return Err(EvalError::Fatal(format!("lost at {}", p[0])));
            }
            if p[0] > 0.5 && p[0] < 0.6 {
                return Err(EvalError::Refused("slab".into()));
            }
            let at = [0.3, 1.2, 5.5];
            let c: f64 = p.iter().zip(at).map(|(a, b)| (a - b) * (a - b)).sum();
            Ok(if c >= bound {
                bound + 0.5 * (c - bound)
            } else {
                c
            })
        }
    }

    /// [`Pure`] as a batch of `width` runs at once, optionally knowing every
    /// position it answered before (a memo); it records every job.
    struct PureBatch {
        eval: Pure,
        width: usize,
        memo: Option<crate::tune::CostMemo>,
        jobs: usize,
    }

    impl BatchEvaluator for PureBatch {
        fn width(&self) -> usize {
            self.width
        }
        fn known(&mut self, params: &[f64], bound: f64) -> Option<Result<f64, EvalError>> {
            self.memo.as_mut()?.lookup(params, bound).map(|(a, _)| a)
        }
        fn evaluate_batch(&mut self, jobs: &[Job<'_>], out: &mut Vec<Result<f64, EvalError>>) {
            // Answered last to first: the order of the answers' making must not matter.
            let mut answers: Vec<_> = jobs
                .iter()
                .rev()
                .map(|j| self.eval.clone().evaluate_below(j.params, j.bound))
                .collect();
            answers.reverse();
            for (j, a) in jobs.iter().zip(&answers) {
                if let Some(m) = self.memo.as_mut() {
                    m.answer(j.params, j.bound, a, ());
                }
            }
            self.jobs += jobs.len();
            out.extend(answers);
        }
    }

    /// The batched swarm gives the sequential swarm's result bit for bit
    /// (history, positions, evaluations; the same error where it fails), for
    /// many seeds, populations and widths, with and without a memo; G_best
    /// improvements do throw speculation away, and a memo does save runs.
    #[test]
    fn batched_is_sequential() {
        let mut wasted = 0;
        let mut known = 0;
        let mut failed = 0;
        for seed in 0..12 {
            for population in [1, 3, 7, 15] {
                for width in [1, 2, 3, 5, 16] {
                    for memo in [false, true] {
                        for fatal_at in [None, Some(-0.9)] {
                            let cfg = PsoConfig {
                                population,
                                iterations: 8,
                                seed,
                                ..PsoConfig::default()
                            };
                            let mut seq_eval = Pure { fatal_at };
                            let mut seen = Vec::new();
                            let seq = run(box3(), cfg.clone(), None, &mut seq_eval, &mut |p| {
                                seen.push(p.clone());
                                ControlFlow::Continue(())
                            });
                            let mut b = PureBatch {
                                eval: Pure { fatal_at },
                                width,
                                memo: memo.then(crate::tune::CostMemo::new),
                                jobs: 0,
                            };
                            let mut seen_b = Vec::new();
                            let bat = run_batched(box3(), cfg, None, &mut b, &mut |p| {
                                seen_b.push(p.clone());
                                ControlFlow::Continue(())
                            });
                            let ctx = (seed, population, width, memo, fatal_at);
                            assert_eq!(seen, seen_b, "{ctx:?}");
                            match (seq, bat) {
                                (Ok(s), Ok((r, spec))) => {
                                    assert_eq!(s, r, "{ctx:?}");
                                    for (a, b) in s.history.iter().zip(&r.history) {
                                        assert_eq!(a.to_bits(), b.to_bits());
                                    }
                                    assert_eq!(spec.runs, b.jobs);
                                    if !memo {
                                        // Each evaluation taken is a run not thrown away.
                                        assert_eq!(
                                            spec.runs - spec.wasted,
                                            r.evaluations,
                                            "{ctx:?}"
                                        );
                                    }
                                    assert!(
                                        spec.runs - spec.wasted + spec.known >= r.evaluations,
                                        "{ctx:?} {spec:?}"
                                    );
                                    if width == 1 && !memo {
                                        assert_eq!(spec.wasted, 0);
                                        assert_eq!(spec.runs, r.evaluations);
                                    }
                                    wasted += spec.wasted;
                                    known += spec.known;
                                }
                                (Err(e), Err(f)) => {
                                    assert_eq!(e, f, "{ctx:?}");
                                    failed += 1;
                                }
                                (s, b) => panic!("{ctx:?}: {s:?} vs {b:?}"),
                            }
                        }
                    }
                }
            }
        }
        assert!(wasted > 0, "no speculation was ever undone");
        assert!(known > 0, "the memo never answered");
        assert!(failed > 0, "the fatal pocket was never reached");
    }

    /// A stop from the callback ends the batched swarm where it ends the
    /// sequential one, with the same result.
    #[test]
    fn batched_callback_stops() {
        let stop_at = |p: &Progress| {
            if p.iteration == 3 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        };
        let cfg = PsoConfig {
            population: 9,
            ..PsoConfig::default()
        };
        let s = run(
            box3(),
            cfg.clone(),
            None,
            &mut Pure { fatal_at: None },
            &mut |p| stop_at(p),
        )
        .unwrap();
        let mut b = PureBatch {
            eval: Pure { fatal_at: None },
            width: 2,
            memo: None,
            jobs: 0,
        };
        let (r, _) = run_batched(box3(), cfg, None, &mut b, &mut |p| stop_at(p)).unwrap();
        assert!(r.stopped);
        assert_eq!(r.history.len(), 4);
        assert_eq!(s, r);
    }

    /// Through [`OneAtATime`] any evaluator, even one whose answers depend
    /// on its history, runs the sequential procedure: the same calls in the
    /// same order.
    #[test]
    fn one_at_a_time_is_sequential() {
        struct Drifting(Vec<Vec<f64>>);
        impl Evaluator for Drifting {
            fn evaluate(&mut self, p: &[f64]) -> Result<f64, EvalError> {
                self.0.push(p.to_vec());
                Ok(p[0] * p[0] + 1e-3 * self.0.len() as f64)
            }
        }
        let cfg = PsoConfig::default();
        let mut a = Drifting(Vec::new());
        let s = run(box3(), cfg.clone(), None, &mut a, &mut |_| {
            ControlFlow::Continue(())
        })
        .unwrap();
        let mut b = Drifting(Vec::new());
        let (r, spec) = run_batched(box3(), cfg, None, &mut OneAtATime(&mut b), &mut |_| {
            ControlFlow::Continue(())
        })
        .unwrap();
        assert_eq!(s, r);
        assert_eq!(a.0, b.0);
        assert_eq!(spec.wasted, 0);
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
