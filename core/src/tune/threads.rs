//! The swarm's runs on several threads (`std` only): a [`BatchEvaluator`]
//! whose jobs go to copies of one evaluator, one per thread, and the
//! tuning of a file on its simulated stage through it ([`tune_threads`]).
//!
//! The speculative schedule that keeps the result bit for bit the one of
//! the sequential swarm is the core's ([`Swarm::step_batched`](super::Swarm::step_batched));
//! here are only the threads. They live for one tuning
//! ([`std::thread::scope`]): the calling thread runs jobs too, and all pull
//! them from one queue, so a short run (stopped early) leaves no thread
//! idle while jobs wait.

use alloc::collections::VecDeque;
use alloc::string::ToString;
use alloc::vec::Vec;
use core::ops::ControlFlow;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::mpsc::{self, Receiver};
use std::sync::{Condvar, Mutex, PoisonError};

use super::evaluator::{BatchEvaluator, EvalError, Evaluator, Job};
use super::memo::CostMemo;
use super::pso::Speculation;
use super::{Progress, SimEvaluator, TuneError, TuneSpec, Tuned};
use crate::experiment::{Experiment, ExperimentFile};

/// One job: its index in the batch, the position, the bound.
type Work = (usize, Vec<f64>, f64);
/// One answer: the job's index and the answer.
type Answer = (usize, Result<f64, EvalError>);

/// The jobs waiting, shared by every thread.
#[derive(Default)]
struct Queue {
    state: Mutex<(VecDeque<Work>, bool)>,
    ready: Condvar,
}

impl Queue {
    fn push(&self, jobs: impl Iterator<Item = Work>) {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        s.0.extend(jobs);
        self.ready.notify_all();
    }

    /// The next job, without waiting.
    fn try_pop(&self) -> Option<Work> {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        s.0.pop_front()
    }

    /// The next job, waiting for one; None once the queue is closed.
    fn pop(&self) -> Option<Work> {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        loop {
            if let Some(w) = s.0.pop_front() {
                return Some(w);
            }
            if s.1 {
                return None;
            }
            s = self.ready.wait(s).unwrap_or_else(PoisonError::into_inner);
        }
    }

    fn close(&self) {
        let mut s = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        s.1 = true;
        self.ready.notify_all();
    }
}

/// Runs one job, a panic of the evaluator being a fatal answer (true: the
/// evaluator is not to be used again).
fn answer<E: Evaluator>(eval: &mut E, (i, params, bound): &Work) -> (Answer, bool) {
    match catch_unwind(AssertUnwindSafe(|| eval.evaluate_below(params, *bound))) {
        Ok(a) => ((*i, a), false),
        Err(_) => (
            (
                *i,
                Err(EvalError::Fatal("the evaluator panicked".to_string())),
            ),
            true,
        ),
    }
}

/// The queue's side on the calling thread: the [`BatchEvaluator`].
struct Pool<'q, E> {
    own: Option<E>,
    queue: &'q Queue,
    answers: Receiver<Answer>,
    /// Threads still running jobs.
    helpers: usize,
    memo: CostMemo,
    width: usize,
}

impl<E> Drop for Pool<'_, E> {
    /// Closing the queue ends the threads (also when the swarm panics).
    fn drop(&mut self) {
        self.queue.close();
    }
}

impl<E: Evaluator> BatchEvaluator for Pool<'_, E> {
    fn width(&self) -> usize {
        self.width
    }

    /// A position answered before, in any batch, by any thread.
    fn known(&mut self, params: &[f64], bound: f64) -> Option<Result<f64, EvalError>> {
        self.memo.lookup(params, bound).map(|(a, _)| a)
    }

    fn evaluate_batch(&mut self, jobs: &[Job<'_>], out: &mut Vec<Result<f64, EvalError>>) {
        let mut got: Vec<Option<Result<f64, EvalError>>> = jobs.iter().map(|_| None).collect();
        let mut missing = jobs.len();
        if self.helpers > 0 {
            self.queue.push(
                jobs.iter()
                    .enumerate()
                    .map(|(i, j)| (i, j.params.to_vec(), j.bound)),
            );
            // This thread takes jobs from the queue too, until it is empty.
            while let Some(eval) = self.own.as_mut() {
                let Some(work) = self.queue.try_pop() else {
                    break;
                };
                let ((i, a), broken) = answer(eval, &work);
                got[i] = Some(a);
                missing -= 1;
                if broken {
                    self.own = None;
                }
            }
            while missing > 0 {
                let Ok((i, a)) = self.answers.recv() else {
                    break;
                };
                got[i] = Some(a);
                missing -= 1;
            }
        } else if let Some(eval) = self.own.as_mut() {
            for (i, j) in jobs.iter().enumerate() {
                let ((_, a), broken) = answer(eval, &(i, j.params.to_vec(), j.bound));
                got[i] = Some(a);
                if broken {
                    self.own = None;
                    break;
                }
            }
        }
        for (j, a) in jobs.iter().zip(got) {
            let a = a.unwrap_or_else(|| Err(EvalError::Fatal("no thread is left to run".into())));
            self.memo.answer(j.params, j.bound, &a, ());
            out.push(a);
        }
    }
}

/// Runs `f` with a [`BatchEvaluator`] of width `threads` made of copies of
/// `eval`, one on each of `threads − 1` new threads and one on this one;
/// the threads end with `f`. The answers are `eval`'s, so the batched swarm
/// gives the sequential result when `eval`'s answer is a function of the
/// position and bound alone (a simulated stage); repeated positions are
/// answered from a memo, whichever thread ran them.
pub fn with_threads<E, R>(
    eval: E,
    threads: usize,
    f: impl FnOnce(&mut dyn BatchEvaluator) -> R,
) -> R
where
    E: Evaluator + Clone + Send,
{
    let threads = threads.max(1);
    let (answers_tx, answers_rx) = mpsc::channel::<Answer>();
    let queue = Queue::default();
    std::thread::scope(|s| {
        for _ in 1..threads {
            let mut eval = eval.clone();
            let tx = answers_tx.clone();
            let queue = &queue;
            s.spawn(move || {
                while let Some(work) = queue.pop() {
                    let (a, broken) = answer(&mut eval, &work);
                    if tx.send(a).is_err() || broken {
                        // A job this thread cannot run: another takes it.
                        break;
                    }
                }
            });
        }
        drop(answers_tx);
        let mut pool = Pool {
            own: Some(eval),
            queue: &queue,
            answers: answers_rx,
            helpers: threads - 1,
            memo: CostMemo::new(),
            width: threads,
        };
        f(&mut pool)
    })
}

/// [`tune`](super::tune) with the runs on `threads` threads (the
/// simulated stage's runs are a function of the particle alone, so the
/// result is [`tune`](super::tune)'s bit for bit), and what speculation
/// cost. One thread: [`tune`](super::tune) itself.
pub fn tune_threads(
    file: &ExperimentFile,
    spec: &TuneSpec,
    threads: usize,
    progress: &mut dyn FnMut(&Progress) -> ControlFlow<()>,
) -> Result<(Tuned, Speculation), TuneError> {
    let exp = Experiment::new(file.clone())?;
    let mut eval = SimEvaluator::new(exp, &spec.ranges, spec.objective)?;
    if threads <= 1 {
        return Ok((
            super::tune_with(file, spec, &mut eval, progress)?,
            Speculation::default(),
        ));
    }
    with_threads(eval, threads, |batch| {
        super::tune_batched(file, spec, batch, progress)
    })
}

/// The threads worth using here: the machine's parallelism (1 if unknown).
pub fn available_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::params::Value;
    use crate::tune::tests::pid_file;
    use crate::tune::{Objective, PsoConfig, tune};

    fn spec(f: &ExperimentFile, population: usize, seed: u64) -> TuneSpec {
        TuneSpec {
            pso: PsoConfig {
                population,
                iterations: 5,
                seed,
                ..PsoConfig::default()
            },
            ..TuneSpec::defaults(f).unwrap()
        }
    }

    /// On threads, the tuning is the sequential one bit for bit: several
    /// seeds, laws, objectives and thread counts, progress included.
    #[test]
    fn threads_give_the_sequential_result() {
        let mut fopid = pid_file();
        fopid
            .controller
            .insert("kind".into(), Value::Str("fopid".into()));
        fopid.controller.insert("memory".into(), Value::Int(20));
        let mut wasted = 0;
        for (f, objective) in [
            (pid_file(), Objective::Itae),
            (pid_file(), Objective::Rmste),
            (fopid, Objective::Maxte),
        ] {
            for seed in [1, 7] {
                let s = TuneSpec {
                    objective,
                    ..spec(&f, 7, seed)
                };
                let mut seen = Vec::new();
                let a = tune(&f, &s, &mut |p| {
                    seen.push(p.clone());
                    ControlFlow::Continue(())
                })
                .unwrap();
                for threads in [2, 3] {
                    let mut seen_t = Vec::new();
                    let (b, spec) = tune_threads(&f, &s, threads, &mut |p| {
                        seen_t.push(p.clone());
                        ControlFlow::Continue(())
                    })
                    .unwrap();
                    assert_eq!(a.pso, b.pso, "{objective:?} seed {seed} threads {threads}");
                    assert_eq!(a.best_cost.to_bits(), b.best_cost.to_bits());
                    assert_eq!(a.file, b.file);
                    assert_eq!(seen, seen_t);
                    assert!(spec.runs > 0);
                    wasted += spec.wasted;
                }
            }
        }
        assert!(
            wasted > 0,
            "no speculation was undone: the redo path is untested"
        );
    }

    /// A stop from the callback ends the threaded tuning as the sequential.
    #[test]
    fn threads_stop() {
        let f = pid_file();
        let s = spec(&f, 6, 3);
        let stop = |p: &Progress| {
            if p.iteration == 2 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        };
        let a = tune(&f, &s, &mut |p| stop(p)).unwrap();
        let (b, _) = tune_threads(&f, &s, 2, &mut |p| stop(p)).unwrap();
        assert!(b.pso.stopped);
        assert_eq!(a.pso, b.pso);
    }

    /// An evaluator that panics on a thread gives a fatal error, in
    /// particle order, not a hang; a refusal costs FAIL_COST as in the
    /// sequential swarm.
    #[test]
    fn thread_failures() {
        #[derive(Clone)]
        struct Odd;
        impl Evaluator for Odd {
            fn evaluate(&mut self, p: &[f64]) -> Result<f64, EvalError> {
                if p[0] > 0.9 {
                    panic!("broken evaluator");
                }
                if p[0] > 0.5 {
                    return Err(EvalError::Refused("too high".into()));
                }
                Ok(p[0] * p[0])
            }
        }
        let ranges = alloc::vec![crate::tune::ParamRange::closed("a", 0.0, 1.0).unwrap()];
        let cfg = PsoConfig {
            population: 8,
            ..PsoConfig::default()
        };
        // Refusals only (a box below the panic).
        let low = alloc::vec![crate::tune::ParamRange::closed("a", 0.0, 0.8).unwrap()];
        let s = crate::tune::pso::run(low.clone(), cfg.clone(), None, &mut Odd, &mut |_| {
            ControlFlow::Continue(())
        })
        .unwrap();
        let (t, _) = with_threads(Odd, 2, |b| {
            crate::tune::pso::run_batched(low, cfg.clone(), None, b, &mut |_| {
                ControlFlow::Continue(())
            })
        })
        .unwrap();
        assert_eq!(s, t);
        // A panic (its message printed): a fatal error.
        let e = with_threads(Odd, 2, |b| {
            crate::tune::pso::run_batched(ranges, cfg, None, b, &mut |_| ControlFlow::Continue(()))
        });
        assert_eq!(
            e.unwrap_err(),
            TuneError::Evaluator("the evaluator panicked".into())
        );
    }
}
