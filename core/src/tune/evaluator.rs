//! What the swarm asks its cost of: an [`Evaluator`] (one run at a time)
//! or a [`BatchEvaluator`] (several at once), and how an evaluation fails.
//! The tuner's simulated evaluator is `tune::SimEvaluator`; the bridge's
//! real-stage one implements the same traits.

use alloc::string::String;
use alloc::vec::Vec;
use core::fmt;

/// The cost given to a particle whose run was refused, stopped or produced a
/// non-finite figure: large and finite, so the swarm's comparisons stay
/// ordinary numbers (never NaN) and such a particle never becomes a best.
pub const FAIL_COST: f64 = 1.0e12;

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

/// One closed-loop run asked of a [`BatchEvaluator`]: the answer wanted is
/// [`Evaluator::evaluate_below`]`(params, bound)`.
#[derive(Clone, Copy, Debug)]
pub struct Job<'a> {
    /// The particle (0..population); a host may use it to keep a particle
    /// on one worker.
    pub particle: usize,
    /// Its position, in the order of the swarm's ranges.
    pub params: &'a [f64],
    /// Only a cost below this matters (+∞: the exact cost is needed).
    pub bound: f64,
}

/// An evaluator that makes several runs at once (threads, several
/// simulated stages), for [`Swarm::step_batched`](super::Swarm::step_batched) and
/// [`run_batched`](super::pso::run_batched).
///
/// The swarm is asynchronous (a G_best improved by particle i is seen by
/// particle i + 1 in the same iteration), yet its random draws do not depend
/// on any cost, and particle i + 1's position depends on the others only
/// through G_best. So the swarm speculates: it computes the next particles'
/// positions as if G_best stayed, has them evaluated together, and takes the
/// answers in particle order; when one improves G_best, each later particle's
/// position is computed again, and its answer is kept only if that position
/// has the same bits, else it is evaluated again. The result is then the
/// sequential swarm's ([`run`](super::pso::run)) bit for bit, *provided the answer to a job is
/// a function of `params` and `bound` alone* (a simulated stage; never a real
/// one, whose runs differ: give it [`OneAtATime`]).
pub trait BatchEvaluator {
    /// How many runs it makes at once (≥ 1): the swarm speculates that many
    /// runs ahead.
    fn width(&self) -> usize;

    /// The answer to `evaluate_below(params, bound)` if it is known without
    /// a run (an evaluator's memo), else None; the default knows nothing.
    /// A known answer costs no run, so the swarm speculates past it.
    fn known(&mut self, params: &[f64], bound: f64) -> Option<Result<f64, EvalError>> {
        let _ = (params, bound);
        None
    }

    /// Evaluates every job, `out` receiving one answer per job, in the jobs'
    /// order (it arrives empty).
    fn evaluate_batch(&mut self, jobs: &[Job<'_>], out: &mut Vec<Result<f64, EvalError>>);
}

/// A plain [`Evaluator`] as a [`BatchEvaluator`] of width 1, the jobs run one
/// after the other: the batched swarm then runs exactly the sequential
/// procedure (nothing speculated), whatever the evaluator.
pub struct OneAtATime<'a>(pub &'a mut dyn Evaluator);

impl BatchEvaluator for OneAtATime<'_> {
    fn width(&self) -> usize {
        1
    }

    fn evaluate_batch(&mut self, jobs: &[Job<'_>], out: &mut Vec<Result<f64, EvalError>>) {
        for j in jobs {
            out.push(self.0.evaluate_below(j.params, j.bound));
        }
    }
}
