//! Costs already known. A deterministic evaluator (the simulated stage: the
//! same experiment, the same noise seed, the same particle's bits) gives the
//! same answer for the same position every time, so a position the swarm
//! visits again need not run again. It happens often: a particle pushed
//! against the safe zone's edge is clamped onto the very bits it had, or
//! onto a corner another particle sits on (in the PID benchmarks of
//! `benches/pso.rs`, 91 and 133 of 240 runs).
//!
//! Never for a real stage: two runs of it differ.

use alloc::collections::BTreeMap;
use alloc::string::String;
use alloc::vec::Vec;

use super::EvalError;

/// The most positions kept; at that size the memo starts over (it only
/// saves time: what it returns is what a run would).
const MEMO_MAX: usize = 4096;

#[derive(Clone, Debug)]
enum Known<T> {
    /// The run went to the end: its exact cost, and what else it gave.
    Exact(f64, T),
    /// The run stopped once its cost reached this value (a lower bound).
    AtLeast(f64),
    /// The values were refused, or the run tripped.
    Refused(String),
}

/// What a deterministic evaluator answered, by the bits of the position.
#[derive(Clone, Debug)]
pub struct CostMemo<T = ()> {
    map: BTreeMap<Vec<u64>, Known<T>>,
    hits: usize,
}

impl<T> Default for CostMemo<T> {
    fn default() -> Self {
        Self {
            map: BTreeMap::new(),
            hits: 0,
        }
    }
}

fn key(params: &[f64]) -> Vec<u64> {
    params.iter().map(|x| x.to_bits()).collect()
}

impl<T: Clone> CostMemo<T> {
    /// An empty memo.
    pub fn new() -> Self {
        Self::default()
    }

    /// The answer of [`Evaluator::evaluate_below`](super::Evaluator::evaluate_below)`(params, bound)`
    /// if it is known: an exact cost (with what was kept beside it), a
    /// lower bound at or above `bound` (any value ≥ `bound` is a valid
    /// answer there), or a refusal.
    pub fn lookup(
        &mut self,
        params: &[f64],
        bound: f64,
    ) -> Option<(Result<f64, EvalError>, Option<T>)> {
        let hit = match self.map.get(&key(params))? {
            Known::Exact(c, t) => (Ok(*c), Some(t.clone())),
            Known::AtLeast(v) if *v >= bound => (Ok(*v), None),
            Known::AtLeast(_) => return None,
            Known::Refused(m) => (Err(EvalError::Refused(m.clone())), None),
        };
        self.hits += 1;
        Some(hit)
    }

    fn insert(&mut self, params: &[f64], known: Known<T>) {
        if self.map.len() >= MEMO_MAX {
            self.map.clear();
        }
        self.map.insert(key(params), known);
    }

    /// Keeps the exact cost of a run that went to the end.
    pub fn exact(&mut self, params: &[f64], cost: f64, extra: T) {
        self.insert(params, Known::Exact(cost, extra));
    }

    /// Keeps the value a run stopped at, a lower bound of its cost.
    pub fn at_least(&mut self, params: &[f64], value: f64) {
        self.insert(params, Known::AtLeast(value));
    }

    /// Keeps a refusal.
    pub fn refused(&mut self, params: &[f64], message: &str) {
        self.insert(params, Known::Refused(message.into()));
    }

    /// Keeps the answer of `evaluate_below(params, bound)` when only the
    /// contract of [`Evaluator::evaluate_below`](super::Evaluator::evaluate_below)
    /// is known: below `bound` (or for `bound` = +∞) the cost is exact, at or
    /// above it a lower bound; a refusal is kept, a fatal error never.
    pub fn answer(
        &mut self,
        params: &[f64],
        bound: f64,
        answer: &Result<f64, EvalError>,
        extra: T,
    ) {
        match answer {
            Ok(c) if c.is_nan() => {}
            Ok(c) if *c < bound || bound == f64::INFINITY => self.exact(params, *c, extra),
            Ok(c) => self.at_least(params, *c),
            Err(EvalError::Refused(m)) => self.refused(params, m),
            Err(EvalError::Fatal(_)) => {}
        }
    }

    /// Answers given from the memo so far.
    pub fn hits(&self) -> usize {
        self.hits
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// An exact cost answers any bound; a lower bound only a bound at or
    /// below it; a refusal always; a fatal error is never kept.
    #[test]
    fn answers_what_is_known() {
        let mut m: CostMemo = CostMemo::new();
        m.answer(&[1.0], f64::INFINITY, &Ok(2.0), ());
        assert_eq!(m.lookup(&[1.0], 0.5).unwrap().0, Ok(2.0));
        m.answer(&[2.0], 1.0, &Ok(1.5), ());
        assert_eq!(m.lookup(&[2.0], 1.2).unwrap().0, Ok(1.5));
        assert!(m.lookup(&[2.0], 1.6).is_none());
        m.answer(&[3.0], 1.0, &Err(EvalError::Refused("no".into())), ());
        assert!(matches!(
            m.lookup(&[3.0], 9.0).unwrap().0,
            Err(EvalError::Refused(_))
        ));
        m.answer(&[4.0], 1.0, &Err(EvalError::Fatal("gone".into())), ());
        assert!(m.lookup(&[4.0], 9.0).is_none());
        // -0.0 and 0.0 are different bits: never confused.
        m.answer(&[0.0], f64::INFINITY, &Ok(7.0), ());
        assert!(m.lookup(&[-0.0], 9.0).is_none());
        assert_eq!(m.hits(), 3);
    }
}
