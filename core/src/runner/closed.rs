//! The closed loop in constant memory: one sample a [`ClosedLoop::step`],
//! the reference produced on the fly ([`Preview`]), the [`Guard`] between
//! the law and the stage, the park ramp after a trip or a stop, and live
//! parameter changes ([`ParamChange`]) swapped in between samples.

use alloc::boxed::Box;
use alloc::vec;
use alloc::vec::Vec;

use super::param_change::{Applied, ParamChange, same_range};
use super::preview::Preview;
use super::sink::Sink;
use crate::control::{self, BuildContext, ConcreteLaw, Controller, LawInfo, Sample};
use crate::error::{ConfigError, Warning};
use crate::experiment::Experiment;
use crate::safety::{Guard, Limits, Ramp, TripReason};
use crate::stage::{Concrete, Stage, StageError, StageInfo};

/// Why a running sample did not run ([`running_sample`]).
#[derive(Debug)]
enum Miss {
    /// The stage failed on read or write: the sample is lost.
    Lost(StageError),
    /// The reading trips the guard (y recorded in the first ramp row).
    Trip(TripReason, f64),
}

/// One running sample k: read y_k, check it, the law's raw u_k, the
/// guard's applied u_k, write it, commit it, and the reference on to k + 1;
/// `(y_{d,k}, y_k, u_k)`. Generic over the stage and the law, so that
/// [`ClosedLoop::run_running`] calls core's simulated stages and laws by
/// their type.
#[inline(always)]
fn running_sample<S: Stage + ?Sized, C: Controller + ?Sized>(
    stage: &mut S,
    ctrl: &mut C,
    guard: &mut Guard,
    preview: &mut Preview,
    k: usize,
) -> Result<(f64, f64, f64), Miss> {
    let y = stage.read().map_err(Miss::Lost)?;
    if let Err(r) = guard.check(y) {
        return Err(Miss::Trip(r, y));
    }
    let y_d = preview.window();
    let y_d0 = y_d[0];
    let s = Sample {
        k,
        y,
        u_prev: guard.last(),
        y_d,
    };
    let raw = ctrl.step(&s);
    let u = guard.limit(raw);
    stage.write(u).map_err(Miss::Lost)?;
    guard.commit(u);
    preview.advance();
    Ok((y_d0, y, u))
}

/// The row of running sample k: its values and the law's signals. With
/// `EXACT` the caller checked that the law's signals are as many as its
/// entry names (`n_signals`), and for a law called by its type their count
/// is then a constant: the digest's and the trace's loops over them unroll.
#[inline(always)]
fn run_row<'a, C: Controller + ?Sized, const EXACT: bool>(
    ctrl: &'a C,
    law: &LawInfo,
    n_signals: usize,
    k: usize,
    y_d0: f64,
    y: f64,
    u: f64,
) -> Row<'a> {
    let sig = ctrl.signals();
    // `control::build` refused a law whose count differs from its
    // entry's names; a law that changed its count mid-run is a bug.
    debug_assert_eq!(sig.len(), n_signals, "{}", law.kind);
    let signals = if EXACT {
        sig
    } else {
        &sig[..sig.len().min(n_signals)]
    };
    Row {
        k,
        phase: Phase::Run,
        y_d: y_d0,
        y,
        u,
        e: y_d0 - y,
        signals,
    }
}

/// What a run of running samples needs besides the stage and the law
/// ([`run_samples`]).
#[derive(Clone, Copy)]
struct Span {
    /// The first sample to run.
    k0: usize,
    /// The sample before which to stop (at most the run's length).
    until: usize,
    n_signals: usize,
    law: &'static LawInfo,
}

/// Running samples `span.k0 .. span.until` on `stage` with `ctrl`, each row
/// to `f`; the next sample's index, the miss that stopped them, if one did
/// (nothing of that sample ran), and the sink.
///
/// Inlined with the sink by value: a caller whose sink is a local of its
/// own (the [`super::MeasuredLoop`]'s metrics and digest) has the sink's running
/// values kept in registers across the samples, instead of stored and
/// reloaded every sample.
#[inline(always)]
fn run_samples<S: Stage + ?Sized, C: Controller + ?Sized, F: Sink, const EXACT: bool>(
    stage: &mut S,
    ctrl: &mut C,
    guard: &mut Guard,
    preview: &mut Preview,
    mut f: F,
    span: Span,
) -> (usize, Option<Miss>, F) {
    let mut k = span.k0;
    while k < span.until {
        match running_sample(stage, ctrl, guard, preview, k) {
            Ok((y_d0, y, u)) => {
                f.push(&run_row::<C, EXACT>(
                    ctrl,
                    span.law,
                    span.n_signals,
                    k,
                    y_d0,
                    y,
                    u,
                ));
                k += 1;
            }
            Err(m) => return (k, Some(m), f),
        }
    }
    (k, None, f)
}

/// [`run_samples`] with core's laws called by their type
/// ([`Controller::concrete`]), any other through the vtable.
#[inline(always)]
fn run_samples_on<S: Stage + ?Sized, F: Sink>(
    stage: &mut S,
    ctrl: &mut dyn Controller,
    guard: &mut Guard,
    preview: &mut Preview,
    f: F,
    span: Span,
) -> (usize, Option<Miss>, F) {
    match ctrl.concrete() {
        Some(ConcreteLaw::Pid(c)) if c.signals().len() == span.n_signals => {
            run_samples::<_, _, _, true>(stage, c, guard, preview, f, span)
        }
        _ => run_samples::<_, _, _, false>(stage, ctrl, guard, preview, f, span),
    }
}

/// Which part of a run a row belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// The experiment: the law drove the stage.
    Run,
    /// The ramp to the safe output after a trip or a stop: the law did not run.
    Ramp,
}

/// One sample as the stage saw it.
#[derive(Clone, Copy, Debug)]
pub struct Row<'a> {
    /// The sample index (t = k·Ts).
    pub k: usize,
    /// Run or ramp.
    pub phase: Phase,
    /// y_{d,k}, µm.
    pub y_d: f64,
    /// y_k as read, µm.
    pub y: f64,
    /// u_k as applied, V.
    pub u: f64,
    /// e_k = y_{d,k} − y_k, µm.
    pub e: f64,
    /// The law's signals, in the order of [`ClosedLoop::signal_names`]
    /// (NaN in ramp rows).
    pub signals: &'a [f64],
}

/// Where a [`ClosedLoop`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    /// The law drives the stage.
    Running,
    /// After a trip or a stop: u ramps to the safe value, a sample a step.
    Ramping,
    /// The ramp ended (or could not run) and [`Stage::park`] was called.
    Parked,
    /// Every sample ran; the stage holds the last u (a caller that wants it
    /// parked calls [`ClosedLoop::stop`] and steps on).
    Done,
}

/// A request taken at the next step.
#[derive(Clone, Debug)]
enum Pending {
    Stop,
    Trip(TripReason),
}

/// The closed loop of one experiment on one stage, in constant memory.
///
/// Per [`ClosedLoop::step`], in the [`State::Running`] state: read y_k;
/// check it ([`Guard::check`]: a non-finite reading or one outside the
/// travel trips); the law's raw u_k; the guard's applied u_k (hold, clamp,
/// slew); write it, held until the next sample. The reference comes from a
/// [`Preview`] ring. Nothing grows with the run's length, and `step` never
/// allocates.
///
/// Trips and stops:
/// - A bad reading at sample k trips at k; that same step is the first ramp
///   row (y_k recorded, u_k one slew step toward the safe value).
/// - [`ClosedLoop::trip`] (watchdog, e-stop) and [`ClosedLoop::stop`] take
///   effect at the next step, which is the first ramp row.
/// - A stage error on read or write loses sample k (no row) and trips at k.
///   When the link is gone ([`TripReason::link_lost`]: a link error, or the
///   device tripped by itself and ramps on its own) the loop calls
///   [`Stage::park`] at once; otherwise the next step ramps. Any stage
///   error during the ramp parks at once.
/// - The ramp moves u to `u_safe` by the slew step, one row a step
///   ([`Phase::Ramp`], the law's signals NaN); the step that reaches it
///   calls [`Stage::park`] once: [`State::Parked`].
///
/// At the end of a run ([`State::Done`]) the stage keeps the last u: the
/// simulation's trace ends exactly as before. A caller driving a real stage
/// parks it by [`ClosedLoop::stop`] and stepping until [`State::Parked`].
///
/// ```
/// use piezolab_core::runner::{ClosedLoop, Phase};
/// use piezolab_core::{Experiment, ExperimentFile};
///
/// let file = ExperimentFile::parse("[run]\nduration_s = 0.01\nsteady_state_from_s = 0.005\n")?;
/// let exp = Experiment::new(file)?;
/// // Step by step on the file's simulated stage: one row a sample, then None.
/// let mut cl = ClosedLoop::new_sim(&exp)?;
/// let mut rows = 0;
/// while let Some(row) = cl.step() {
///     assert_eq!(row.phase, Phase::Run);
///     assert_eq!(row.e, row.y_d - row.y);
///     rows += 1;
/// }
/// assert_eq!(rows, exp.samples());
/// # Ok::<(), piezolab_core::ConfigError>(())
/// ```
pub struct ClosedLoop {
    stage: Box<dyn Stage>,
    info: StageInfo,
    ctrl: Box<dyn Controller>,
    law: &'static LawInfo,
    preview: Preview,
    guard: Guard,
    ramp: Ramp,
    state: State,
    pending: Option<Pending>,
    trip: Option<(usize, TripReason)>,
    stopped_at: Option<usize>,
    park_error: Option<StageError>,
    k: usize,
    n: usize,
    run_rows: usize,
    ts: f64,
    nan_signals: Vec<f64>,
    warnings: Vec<Warning>,
}

impl core::fmt::Debug for ClosedLoop {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ClosedLoop")
            .field("law", &self.law.kind)
            .field("stage", &self.info.name)
            .field("k", &self.k)
            .field("n", &self.n)
            .field("state", &self.state)
            .finish()
    }
}

impl ClosedLoop {
    /// The loop of a validated experiment on its own simulated stage.
    pub fn new_sim(exp: &Experiment) -> Result<Self, ConfigError> {
        Self::new(exp, exp.sim_stage())
    }

    /// The loop of a validated experiment on the given stage: the law is
    /// built for the stage's actuator range, the guard from its limits.
    pub fn new(exp: &Experiment, stage: Box<dyn Stage>) -> Result<Self, ConfigError> {
        Self::try_new(exp, stage).map_err(|(e, _)| e)
    }

    /// [`ClosedLoop::new`], giving the stage back with the refusal (a
    /// board's converters outlive a refused experiment).
    pub fn try_new(
        exp: &Experiment,
        stage: Box<dyn Stage>,
    ) -> Result<Self, (ConfigError, Box<dyn Stage>)> {
        let info = stage.info();
        let limits = match Limits::new(&info.limits, exp.ts()) {
            Ok(l) => l,
            Err(e) => return Err((e, stage)),
        };
        // The law the experiment built, for the simulated stage's range; a
        // stage of another range (a real one) gets the law designed for its
        // own range, from the same validated table.
        let (built, mut warnings) = if same_range(exp, &info) {
            let (law, warnings) = exp.law();
            (law.clone(), warnings.to_vec())
        } else {
            let mut warnings = Vec::new();
            let mut cx = BuildContext {
                ts: exp.ts(),
                u_min: info.limits.u_min_v,
                u_max: info.limits.u_max_v,
                y_d0: exp.file().reference.value(0, exp.ts()),
                warnings: &mut warnings,
            };
            match control::build(&exp.file().controller, &mut cx) {
                Ok(b) => (b, warnings),
                Err(e) => return Err((e, stage)),
            }
        };
        // The experiment's own warnings (its reference), which no law's design gives.
        warnings.extend(
            exp.warnings()
                .iter()
                .filter(|w| crate::experiment::REFERENCE_WARNINGS.contains(&w.code))
                .cloned(),
        );
        let preview = Preview::new(
            exp.file().reference.clone(),
            exp.ts(),
            built.controller.preview(),
        );
        // The stage starts at rest, u = 0 (the experiment format's start).
        let guard = Guard::new(limits, 0.0);
        Ok(Self {
            stage,
            info,
            ramp: guard.ramp(),
            ctrl: built.controller,
            law: built.info,
            preview,
            guard,
            state: State::Running,
            pending: None,
            trip: None,
            stopped_at: None,
            park_error: None,
            k: 0,
            n: exp.samples(),
            run_rows: 0,
            ts: exp.ts(),
            nan_signals: vec![f64::NAN; built.info.signals.len()],
            warnings,
        })
    }

    /// Gives the stage back (a board's converters outlive its runs). Call
    /// it once the loop is [`State::Parked`] or [`State::Done`]: the stage
    /// holds the last output applied.
    pub fn into_stage(self) -> Box<dyn Stage> {
        self.stage
    }

    /// The next sample's index (past `len()` while a ramp after the end runs).
    pub fn k(&self) -> usize {
        self.k
    }

    /// Samples of the run, N.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True for a run of no sample (never: experiments have at least one).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Ts, s.
    pub fn ts(&self) -> f64 {
        self.ts
    }

    /// Samples of reference preview the law reads beyond y_{d,k}: the run
    /// asks for y_d up to sample `len() + preview()`.
    pub fn preview(&self) -> usize {
        self.preview.preview()
    }

    /// The names of the law's signals (the columns after `e` in a row).
    pub fn signal_names(&self) -> &'static [&'static str] {
        self.law.signals
    }

    /// The law's registry entry.
    pub fn law(&self) -> &'static LawInfo {
        self.law
    }

    /// Where the loop is.
    pub fn state(&self) -> State {
        self.state
    }

    /// True once no more row will come: [`State::Done`] or [`State::Parked`].
    pub fn finished(&self) -> bool {
        matches!(self.state, State::Done | State::Parked)
    }

    /// The first trip and its sample, if the loop tripped.
    pub fn trip_info(&self) -> Option<(usize, &TripReason)> {
        self.trip.as_ref().map(|(k, r)| (*k, r))
    }

    /// The sample at which a [`ClosedLoop::stop`] took effect, if one did.
    pub fn stopped_at(&self) -> Option<usize> {
        self.stopped_at
    }

    /// The error [`Stage::park`] returned, if it failed.
    pub fn park_error(&self) -> Option<&StageError> {
        self.park_error.as_ref()
    }

    /// Run rows produced so far (the experiment's samples that ran).
    pub fn run_rows(&self) -> usize {
        self.run_rows
    }

    /// The stage's facts (read once at construction).
    pub fn stage_info(&self) -> &StageInfo {
        &self.info
    }

    /// The stage (to hit it, in the lab).
    pub fn stage_mut(&mut self) -> &mut dyn Stage {
        &mut *self.stage
    }

    /// The guard: its limits and what it held, clamped and slewed.
    pub fn guard(&self) -> &Guard {
        &self.guard
    }

    /// Guarantee conditions the law's build reported.
    pub fn warnings(&self) -> &[Warning] {
        &self.warnings
    }

    /// Trips the loop (watchdog, e-stop, a host reason): the next step is
    /// the first ramp row. A trip replaces a pending stop; the first trip is
    /// the one recorded. Ignored once parked; during a ramp it is recorded
    /// if it is the first trip, and the ramp goes on.
    pub fn trip(&mut self, reason: TripReason) {
        match self.state {
            State::Parked => {}
            State::Ramping => {
                if self.trip.is_none() {
                    self.trip = Some((self.k, reason));
                }
            }
            State::Running | State::Done => {
                if !matches!(self.pending, Some(Pending::Trip(_))) {
                    self.pending = Some(Pending::Trip(reason));
                }
            }
        }
    }

    /// Ends the run early (or parks the stage after the end): the next step
    /// is the first ramp row. Ignored while ramping or parked.
    pub fn stop(&mut self) {
        if matches!(self.state, State::Running | State::Done) && self.pending.is_none() {
            self.pending = Some(Pending::Stop);
        }
    }

    /// Swaps in a parameter change between samples, without allocating:
    /// first through [`Controller::set_param`] (the law keeps its state:
    /// [`Applied::Live`]), else by replacing the law with the rebuilt one
    /// ([`Applied::Rebuilt`]). `change` keeps the controller no longer
    /// used; drop it off the real-time thread.
    pub fn apply(&mut self, change: &mut ParamChange) -> Applied {
        if change.spent || change.kind != self.law.kind || change.preview != self.preview.preview()
        {
            return Applied::Refused;
        }
        change.spent = true;
        if let Some(x) = change.live_value
            && self.ctrl.set_param(&change.name, x)
        {
            return Applied::Live;
        }
        core::mem::swap(&mut self.ctrl, &mut change.controller);
        Applied::Rebuilt
    }

    /// One sample; `None` when no row came: the loop is finished, or the
    /// stage failed this sample ([`ClosedLoop::state`] and
    /// [`ClosedLoop::trip_info`] say which). Never allocates.
    ///
    /// Inlined into its callers' loops (the row then stays in registers),
    /// with everything but a running sample out of line.
    #[inline(always)]
    pub fn step(&mut self) -> Option<Row<'_>> {
        match self.state {
            State::Parked => None,
            State::Ramping => self.ramp_step(),
            State::Running | State::Done => match self.pending.take() {
                Some(p) => {
                    self.begin(p);
                    if self.state == State::Ramping {
                        self.ramp_step()
                    } else {
                        None
                    }
                }
                None if self.state == State::Done => None,
                None => self.run_step(),
            },
        }
    }

    #[cold]
    #[inline(never)]
    fn begin(&mut self, p: Pending) {
        match p {
            Pending::Stop => {
                self.stopped_at = Some(self.k);
                self.start_ramp();
            }
            Pending::Trip(r) => self.trip_at(r),
        }
    }

    /// Records the trip (the first one) at the current sample, then ramps,
    /// or parks at once when the link is gone.
    #[cold]
    #[inline(never)]
    fn trip_at(&mut self, r: TripReason) {
        let lost = r.link_lost();
        if self.trip.is_none() {
            self.trip = Some((self.k, r));
        }
        if lost {
            self.park();
        } else {
            self.start_ramp();
        }
    }

    fn start_ramp(&mut self) {
        self.ramp = self.guard.ramp();
        self.state = State::Ramping;
    }

    fn park(&mut self) {
        if let Err(e) = self.stage.park() {
            self.park_error = Some(e);
        }
        self.state = State::Parked;
    }

    /// A sample lost to a stage error: time moves on.
    #[cold]
    #[inline(never)]
    fn lose(&mut self, e: StageError) {
        self.trip_at(TripReason::Stage(e));
        self.k += 1;
        self.preview.advance();
    }

    #[inline(always)]
    fn run_step(&mut self) -> Option<Row<'_>> {
        let k = self.k;
        match running_sample(
            &mut *self.stage,
            &mut *self.ctrl,
            &mut self.guard,
            &mut self.preview,
            k,
        ) {
            Ok((y_d0, y, u)) => Some(self.ran(k, y_d0, y, u)),
            Err(m) => self.missed(m),
        }
    }

    /// The bookkeeping after a running sample k that wrote `u`, and its row.
    #[inline(always)]
    fn ran(&mut self, k: usize, y_d0: f64, y: f64, u: f64) -> Row<'_> {
        self.k += 1;
        self.run_rows += 1;
        if self.k >= self.n {
            self.state = State::Done;
        }
        run_row::<_, false>(&*self.ctrl, self.law, self.nan_signals.len(), k, y_d0, y, u)
    }

    /// What a running sample that did not run becomes: a lost sample, or a
    /// trip and the first ramp row.
    #[cold]
    #[inline(never)]
    fn missed(&mut self, m: Miss) -> Option<Row<'_>> {
        match m {
            Miss::Lost(e) => {
                self.lose(e);
                None
            }
            Miss::Trip(r, y) => {
                self.trip_at(r);
                self.ramp_with(y)
            }
        }
    }

    /// Runs samples while the loop runs undisturbed, each row to the sink `f`: the
    /// same samples [`ClosedLoop::step`] gives one at a time, with core's
    /// simulated stages called by their type rather than through the
    /// vtable ([`Stage::concrete`]). Stops at the first step that
    /// is not a plain running sample: a trip (its first ramp row goes to
    /// `f` too) or a lost sample, as `step` takes them; a pending stop and
    /// the end, which it leaves to the caller's next [`ClosedLoop::step`].
    /// Any other stage runs no sample here. Never allocates (unless `f` does).
    #[inline(always)]
    pub fn run_running<F: Sink + ?Sized>(&mut self, f: &mut F) {
        self.run_running_until(usize::MAX, f);
    }

    /// [`ClosedLoop::run_running`] that also stops before sample `until`
    /// (the tuner's evaluator checks its bound every few samples): the same
    /// rows, and the loop left as `step` would leave it at that sample.
    #[inline(always)]
    pub fn run_running_until<F: Sink + ?Sized>(&mut self, until: usize, f: &mut F) {
        self.run_running_owned(until, f);
    }

    /// [`ClosedLoop::run_running_until`] with the sink moved in and back
    /// out, so that the sample loop holds it by value (see [`run_samples`]).
    #[inline(always)]
    pub(super) fn run_running_owned<F: Sink>(&mut self, until: usize, f: F) -> F {
        if self.state != State::Running || self.pending.is_some() {
            return f;
        }
        let span = Span {
            k0: self.k,
            until: until.min(self.n),
            n_signals: self.nan_signals.len(),
            law: self.law,
        };
        let (ctrl, guard, preview) = (&mut *self.ctrl, &mut self.guard, &mut self.preview);
        let (k, miss, mut f) = match self.stage.concrete() {
            Some(Concrete::Sim(s)) => run_samples_on(s, ctrl, guard, preview, f, span),
            Some(Concrete::Nominal(s)) => run_samples_on(s, ctrl, guard, preview, f, span),
            None => (span.k0, None, f),
        };
        self.run_rows += k - span.k0;
        self.k = k;
        if self.k >= self.n {
            self.state = State::Done;
        }
        if let Some(m) = miss
            && let Some(row) = self.missed(m)
        {
            f.push(&row);
        }
        f
    }

    #[cold]
    #[inline(never)]
    fn ramp_step(&mut self) -> Option<Row<'_>> {
        match self.stage.read() {
            Ok(y) => self.ramp_with(y),
            Err(e) => {
                self.stage_error_in_ramp(e);
                None
            }
        }
    }

    fn stage_error_in_ramp(&mut self, e: StageError) {
        if self.trip.is_none() {
            self.trip = Some((self.k, TripReason::Stage(e)));
        }
        self.park();
    }

    /// A ramp row with the reading `y` of this sample.
    #[cold]
    #[inline(never)]
    fn ramp_with(&mut self, y: f64) -> Option<Row<'_>> {
        let k = self.k;
        let u = self.ramp.next_u();
        if let Err(e) = self.stage.write(u) {
            self.stage_error_in_ramp(e);
            return None;
        }
        self.guard.commit(u);
        let y_d0 = self.preview.window()[0];
        self.k += 1;
        self.preview.advance();
        if self.ramp.done() {
            self.park();
        }
        Some(Row {
            k,
            phase: Phase::Ramp,
            y_d: y_d0,
            y,
            u,
            e: y_d0 - y,
            signals: &self.nan_signals,
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::experiment::{ExperimentFile, RunConfig};
    use crate::params::{Params, Value};
    use crate::reference::ReferenceConfig;
    use crate::reference::SineComponent;
    use crate::runner::prepare_param;
    use crate::stage::{Preset, StageConfig};
    use alloc::sync::Arc;
    use alloc::vec::Vec;
    use core::sync::atomic::{AtomicUsize, Ordering};

    /// The simulated stage with other limits, scripted failures and a
    /// count of `park` calls.
    struct Scripted {
        inner: Box<dyn Stage>,
        info: StageInfo,
        k: usize,
        read_fail: Option<(usize, StageError, usize)>,
        write_fail: Option<(usize, StageError)>,
        nan_at: Option<usize>,
        parks: Arc<AtomicUsize>,
    }

    impl Scripted {
        fn new(exp: &Experiment) -> Self {
            let inner = exp.sim_stage();
            Self {
                info: inner.info(),
                inner,
                k: 0,
                read_fail: None,
                write_fail: None,
                nan_at: None,
                parks: Arc::new(AtomicUsize::new(0)),
            }
        }
    }

    impl Stage for Scripted {
        fn info(&self) -> StageInfo {
            self.info
        }
        fn read(&mut self) -> Result<f64, StageError> {
            // Fails `times` reads from sample `at` on.
            if let Some((at, e, times)) = &mut self.read_fail
                && self.k >= *at
                && *times > 0
            {
                *times -= 1;
                self.k += 1;
                return Err(e.clone());
            }
            if self.nan_at == Some(self.k) {
                return Ok(f64::NAN);
            }
            self.inner.read()
        }
        fn write(&mut self, u: f64) -> Result<(), StageError> {
            if let Some((at, e)) = &self.write_fail
                && self.k == *at
            {
                return Err(e.clone());
            }
            self.k += 1;
            self.inner.write(u)
        }
        fn park(&mut self) -> Result<(), StageError> {
            self.parks.fetch_add(1, Ordering::Relaxed);
            Ok(())
        }
    }

    fn nominal_exp(
        controller: &[(&str, Value)],
        reference: ReferenceConfig,
        n: usize,
    ) -> Experiment {
        let mut c = Params::new();
        for (k, v) in controller {
            c.insert((*k).into(), v.clone());
        }
        Experiment::new(ExperimentFile {
            run: RunConfig {
                sample_time_s: 0.0005,
                duration_s: n as f64 * 0.0005,
                steady_state_from_s: 0.0,
            },
            stage: StageConfig {
                preset: Preset::Nominal,
                ..StageConfig::default()
            },
            reference,
            controller: c,
        })
        .unwrap()
    }

    fn pid() -> Vec<(&'static str, Value)> {
        alloc::vec![("kind", Value::Str("pid".into()))]
    }

    fn step_ref() -> ReferenceConfig {
        ReferenceConfig::Step {
            from_um: 0.0,
            to_um: 10.0,
            at_s: 0.0,
        }
    }

    /// Runs to the end, collecting (k, phase, u) of every row.
    fn rows(cl: &mut ClosedLoop, limit: usize) -> Vec<(usize, Phase, f64, f64)> {
        let mut out = Vec::new();
        for _ in 0..limit {
            match cl.step().map(|r| (r.k, r.phase, r.u, r.y)) {
                Some(r) => out.push(r),
                None if cl.finished() => break,
                None => {}
            }
        }
        out
    }

    /// The preview window at every k equals `samples(..)[k..=k+P]`, bit for
    /// bit, for every reference kind (a `samples` list shorter than the run
    /// holds its last value), at several previews, past the run's end.
    #[test]
    fn preview_equals_samples() {
        let refs = [
            step_ref(),
            ReferenceConfig::Step {
                from_um: 1.0,
                to_um: -2.0,
                at_s: 0.0123,
            },
            ReferenceConfig::default(),
            ReferenceConfig::Multisine {
                offset_um: 6.0,
                component: alloc::vec![
                    SineComponent {
                        amplitude_um: 3.0,
                        frequency_hz: 10.0,
                        phase_rad: 0.0,
                    },
                    SineComponent {
                        amplitude_um: 1.0,
                        frequency_hz: 45.0,
                        phase_rad: 1.0,
                    },
                ],
            },
            ReferenceConfig::Chirp {
                amplitude_um: 4.0,
                amplitude_rate_um_per_s: -1.0,
                frequency_hz: 1.0,
                frequency_rate_hz_per_s: 50.0,
                phase_rad: 0.2,
                offset_um: 6.0,
            },
            ReferenceConfig::Sawtooth {
                low_um: 2.0,
                high_um: 10.0,
                frequency_hz: 7.0,
            },
            ReferenceConfig::Triangle {
                low_um: 2.0,
                high_um: 10.0,
                frequency_hz: 7.0,
            },
            ReferenceConfig::Samples {
                values_um: Some(alloc::vec![1.0, 2.5, -3.0, 4.0, 7.25]),
                file: None,
            },
            ReferenceConfig::Samples {
                values_um: Some(alloc::vec![3.0]),
                file: None,
            },
        ];
        let (n, ts) = (300, 0.0005);
        for r in &refs {
            for p in [0, 1, 2, 7, 30] {
                let whole = r.samples(n + p + 1, ts);
                let mut w = Preview::new(r.clone(), ts, p);
                assert_eq!(w.preview(), p);
                for k in 0..n {
                    let got: Vec<u64> = w.window().iter().map(|x| x.to_bits()).collect();
                    let want: Vec<u64> = whole[k..=k + p].iter().map(|x| x.to_bits()).collect();
                    assert_eq!(got, want, "{} preview {p} at k = {k}", r.kind());
                    w.advance();
                }
            }
        }
    }

    /// The loop and a prepared change move between threads (the bridge
    /// builds them off the real-time thread and hands them over).
    #[test]
    fn loop_and_change_are_send() {
        fn send<T: Send>() {}
        send::<ClosedLoop>();
        send::<ParamChange>();
        send::<TripReason>();
    }

    /// Every law's row carries exactly its named signals.
    #[test]
    fn rows_carry_the_named_signals() {
        for info in control::LAWS {
            let exp = nominal_exp(&[("kind", Value::Str(info.kind.into()))], step_ref(), 5);
            let mut cl = ClosedLoop::new_sim(&exp).unwrap();
            let r = cl.step().unwrap();
            assert_eq!(r.signals.len(), info.signals.len(), "{}", info.kind);
        }
    }

    /// A reading outside the travel trips at its sample: that row is the
    /// first of the ramp, which moves u to the safe value by the slew step
    /// and parks the stage once.
    #[test]
    fn travel_trip_ramps_and_parks() {
        let exp = nominal_exp(&pid(), step_ref(), 2000);
        let mut st = Scripted::new(&exp);
        let parks = st.parks.clone();
        st.info.limits.y_max_um = 5.0;
        st.info.limits.slew_v_per_s = 4000.0; // 2 V a sample
        let mut cl = ClosedLoop::new(&exp, Box::new(st)).unwrap();
        let rs = rows(&mut cl, 10_000);
        let (k, r) = cl.trip_info().unwrap();
        assert!(
            matches!(r, TripReason::Travel { y_um } if *y_um > 5.0),
            "{r}"
        );
        assert_eq!(r.code(), TripReason::TRAVEL);
        let first = rs.iter().position(|r| r.1 == Phase::Ramp).unwrap();
        assert_eq!(first, k);
        assert_eq!(rs[first].0, k);
        assert!(rs[first].3 > 5.0); // the tripping reading is recorded
        assert_eq!(cl.run_rows(), k);
        // Each ramp step is at most 2 V, the last one lands on 0.
        let mut u_prev = rs[k - 1].2;
        for r in &rs[k..] {
            assert_eq!(r.1, Phase::Ramp);
            assert!((u_prev - r.2).abs() <= 2.0 + 1e-12);
            u_prev = r.2;
        }
        assert_eq!(u_prev, 0.0);
        assert_eq!(cl.state(), State::Parked);
        assert!(cl.step().is_none());
        assert_eq!(parks.load(Ordering::Relaxed), 1);
    }

    /// A non-finite reading trips with its own reason.
    #[test]
    fn non_finite_reading_trips() {
        let exp = nominal_exp(&pid(), step_ref(), 100);
        let mut st = Scripted::new(&exp);
        let parks = st.parks.clone();
        st.nan_at = Some(40);
        let mut cl = ClosedLoop::new(&exp, Box::new(st)).unwrap();
        let rs = rows(&mut cl, 1000);
        assert_eq!(
            cl.trip_info().map(|(k, r)| (k, r.clone())),
            Some((40, TripReason::SensorNotFinite))
        );
        assert_eq!(rs.len(), 41); // no slew limit: one ramp row
        assert!(rs[40].3.is_nan());
        assert_eq!(rs[40].2, 0.0);
        assert_eq!(parks.load(Ordering::Relaxed), 1);
    }

    /// An e-stop takes effect at the next step; a stop ramps without a trip.
    #[test]
    fn estop_and_stop_take_effect_next_step() {
        let exp = nominal_exp(&pid(), step_ref(), 100);
        let mut cl = ClosedLoop::new_sim(&exp).unwrap();
        for _ in 0..30 {
            cl.step();
        }
        cl.stop();
        cl.trip(TripReason::EStop); // replaces the pending stop
        let r = cl.step().unwrap();
        assert_eq!((r.k, r.phase), (30, Phase::Ramp));
        assert!(r.signals.iter().all(|s| s.is_nan()));
        assert_eq!(
            cl.trip_info().map(|(k, r)| (k, r.code())),
            Some((30, TripReason::ESTOP))
        );
        assert_eq!(cl.state(), State::Parked);

        let mut cl = ClosedLoop::new_sim(&exp).unwrap();
        for _ in 0..30 {
            cl.step();
        }
        cl.stop();
        let r = cl.step().unwrap();
        assert_eq!((r.k, r.phase), (30, Phase::Ramp));
        assert!(cl.trip_info().is_none());
        assert_eq!(cl.stopped_at(), Some(30));
        assert_eq!(cl.state(), State::Parked);
    }

    /// At the end the stage keeps its last u (Done); a stop then ramps it
    /// down past the run's last sample and parks.
    #[test]
    fn done_holds_then_stop_parks() {
        let exp = nominal_exp(&pid(), step_ref(), 50);
        let mut st = Scripted::new(&exp);
        st.info.limits.slew_v_per_s = 2000.0; // 1 V a sample
        let mut cl = ClosedLoop::new(&exp, Box::new(st)).unwrap();
        let rs = rows(&mut cl, 1000);
        assert_eq!(rs.len(), 50);
        assert_eq!(cl.state(), State::Done);
        assert!(cl.step().is_none());
        let last = rs[49].2;
        cl.stop();
        let ramp = rows(&mut cl, 1000);
        assert_eq!(ramp[0].0, 50);
        assert_eq!(ramp.len(), libm::ceil(last / 1.0) as usize);
        assert!(ramp.iter().all(|r| r.1 == Phase::Ramp));
        assert_eq!(ramp.last().unwrap().2, 0.0);
        assert_eq!(cl.state(), State::Parked);
        assert_eq!(cl.run_rows(), 50);
    }

    /// A dead link loses its sample and parks at once: no ramp row.
    #[test]
    fn link_error_parks_at_once() {
        let exp = nominal_exp(&pid(), step_ref(), 100);
        let mut st = Scripted::new(&exp);
        let parks = st.parks.clone();
        st.read_fail = Some((37, StageError::Link("cable pulled".into()), usize::MAX));
        let mut cl = ClosedLoop::new(&exp, Box::new(st)).unwrap();
        let rs = rows(&mut cl, 1000);
        assert_eq!(rs.len(), 37);
        assert_eq!(cl.state(), State::Parked);
        assert_eq!(parks.load(Ordering::Relaxed), 1);
        let (k, r) = cl.trip_info().unwrap();
        assert_eq!((k, r.code()), (37, TripReason::STAGE_LINK));
        assert_eq!(alloc::format!("{r}"), "stage link: cable pulled");
    }

    /// A transient error loses its sample; the next step ramps.
    #[test]
    fn transient_error_then_ramp() {
        let exp = nominal_exp(&pid(), step_ref(), 100);
        let mut st = Scripted::new(&exp);
        st.read_fail = Some((20, StageError::Overrun, 1));
        let mut cl = ClosedLoop::new(&exp, Box::new(st)).unwrap();
        let rs = rows(&mut cl, 1000);
        assert_eq!(rs.len(), 21);
        assert_eq!(rs[20].0, 21); // sample 20 was lost
        assert_eq!(rs[20].1, Phase::Ramp);
        assert_eq!(
            cl.trip_info().map(|(k, r)| (k, r.code())),
            Some((20, TripReason::STAGE_OVERRUN))
        );
        // A write failure trips the same way.
        let mut st = Scripted::new(&exp);
        st.write_fail = Some((10, StageError::Timeout));
        let mut cl = ClosedLoop::new(&exp, Box::new(st)).unwrap();
        let rs = rows(&mut cl, 1000);
        assert_eq!(
            cl.trip_info().map(|(k, r)| (k, r.code())),
            Some((10, TripReason::STAGE_TIMEOUT))
        );
        assert_eq!(rs.iter().filter(|r| r.1 == Phase::Run).count(), 10);
    }

    /// PID's gains change live: the row after the change uses the new K_P on
    /// the kept e_{k−1} (bumpless), and the change holds the unused law.
    #[test]
    fn pid_gain_changes_live() {
        let exp = nominal_exp(&pid(), ReferenceConfig::default(), 400);
        let mut cl = ClosedLoop::new_sim(&exp).unwrap();
        let mut e_prev = 0.0;
        for _ in 0..200 {
            e_prev = cl.step().unwrap().e;
        }
        let mut ch = prepare_param(&exp, cl.stage_info(), "kp", Value::Float(0.3)).unwrap();
        assert_eq!(ch.name(), "kp");
        assert_eq!(ch.table().get("kp"), Some(&Value::Float(0.3)));
        assert_eq!(cl.apply(&mut ch), Applied::Live);
        assert!(ch.is_spent());
        assert_eq!(cl.apply(&mut ch), Applied::Refused);
        let r = cl.step().unwrap();
        assert_eq!(r.signals[0], 0.3 * (r.e - e_prev)); // p_term (3.109)
    }

    /// A law that cannot change in place is rebuilt between samples; its
    /// state starts at rest; the old law comes back in the change.
    #[test]
    fn other_laws_are_rebuilt() {
        let c = [("kind", Value::Str("dismc".into()))];
        let exp = nominal_exp(&c, ReferenceConfig::default(), 400);
        let mut cl = ClosedLoop::new_sim(&exp).unwrap();
        for _ in 0..100 {
            cl.step();
        }
        let mut ch = prepare_param(&exp, cl.stage_info(), "chi", Value::Float(0.5)).unwrap();
        assert_eq!(cl.apply(&mut ch), Applied::Rebuilt);
        assert!(cl.step().is_some());
        // Another law's change is refused and leaves the loop as it was.
        let pexp = nominal_exp(&pid(), ReferenceConfig::default(), 400);
        let mut other = prepare_param(&pexp, cl.stage_info(), "kp", Value::Float(0.2)).unwrap();
        assert_eq!(cl.apply(&mut other), Applied::Refused);
        assert!(!other.is_spent());
    }

    /// Out of range, unknown, `kind` and a new preview are refused, naming the key.
    #[test]
    fn bad_changes_refused() {
        let exp = nominal_exp(&pid(), ReferenceConfig::default(), 100);
        let info = ClosedLoop::new_sim(&exp).unwrap().info;
        let e = prepare_param(&exp, &info, "kp", Value::Float(-1.0)).unwrap_err();
        assert_eq!(e.path(), "controller.kp");
        assert_eq!(
            alloc::format!("{e}"),
            "controller.kp = -1: out of range, allowed [0, inf) (3.109)"
        );
        let e = prepare_param(&exp, &info, "kq", Value::Float(1.0)).unwrap_err();
        assert_eq!(e.path(), "controller.kq");
        let e = prepare_param(&exp, &info, "kind", Value::Str("dsmc".into())).unwrap_err();
        assert_eq!(e.path(), "controller.kind");
        let mpc = [("kind", Value::Str("mpc".into()))];
        let mexp = nominal_exp(&mpc, ReferenceConfig::default(), 100);
        let e = prepare_param(&mexp, &info, "horizon", Value::Int(3)).unwrap_err();
        assert_eq!(e.path(), "controller.horizon", "{e}");
    }
}
