//! One run on a stage in real time: core's closed loop on the real-time
//! thread, its rows streamed to the record on disk and to the telemetry,
//! its safety inputs (e-stop, stop, the watchdog, parameter changes) taken
//! at sample boundaries. `hw-bridge serve` (the hub) and `hw-bridge run
//! --paced / --backend / --record-dir` both run experiments through it.
//!
//! On the real-time thread, per sample: e-stop flag → trip; stop flag →
//! stop; watchdog (the controlling client's last frame older than the
//! limit) → trip; a prepared parameter change → applied; then core's
//! [`ClosedLoop::step`] (read, guard, law, guard, write) and its row into
//! the metrics, the digest, the record queue and the telemetry queue. None
//! of it allocates, locks or waits: everything crosses through lock-free
//! SPSC queues and atomics. A trip or stop ramps u to the safe value at the
//! slew limit, then parks the stage (core's [`piezolab_core::safety`]).

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use piezolab_core::ConfigError;
use piezolab_core::experiment::Experiment;
use piezolab_core::params::Value;
use piezolab_core::runner::{
    self, Applied, ClosedLoop, MeasuredLoop, ParamChange, Phase, Row, Sink, Summary, prepare_param,
};
use piezolab_core::safety::TripReason;
use piezolab_core::session::Watchdog;
use piezolab_core::stage::{Stage, StageInfo};
use serde_json::json;

use crate::BridgeError;
use crate::backend::{self, Backend};
use crate::realtime::{self, Body, Flag, Flow, RtConfig, RtHandle, Tick, Timing};
use crate::record::{self, RecordEnd, RecordFiles, Recorder, RowSink};

/// What to run, where, and how.
#[derive(Debug)]
pub struct Plan {
    /// The validated experiment.
    pub exp: Experiment,
    /// The stage behind it.
    pub backend: Backend,
    /// Paced in real time at Ts (false: as fast as the stage answers).
    pub paced: bool,
    /// Record every sample here (`NAME.csv`, `NAME.json`).
    pub record_dir: Option<PathBuf>,
    /// A short tag for the record's name (e.g. `r3`).
    pub record_tag: String,
    /// Trip when the controlling client is silent this long (None: no
    /// client, no watchdog: `hw-bridge run`).
    pub watchdog: Option<Duration>,
}

/// The watchdog's food: when the controlling client was last heard from,
/// ns since an epoch (an atomic: fed from the socket tasks without a lock,
/// read on the real-time thread). The limit and the comparison are core's
/// [`Watchdog`].
#[derive(Debug)]
pub struct Heartbeat {
    epoch: Instant,
    last_ns: AtomicU64,
}

impl Default for Heartbeat {
    fn default() -> Self {
        Self::new()
    }
}

impl Heartbeat {
    /// Heard from now.
    pub fn new() -> Self {
        let hb = Self {
            epoch: Instant::now(),
            last_ns: AtomicU64::new(0),
        };
        hb.feed();
        hb
    }

    /// The client was heard from now.
    pub fn feed(&self) {
        self.feed_at(Instant::now());
    }

    /// The client counts as heard from at `at` (the first sample: the
    /// watchdog watches from the moment the loop drives the stage).
    pub fn feed_at(&self, at: Instant) {
        self.last_ns.fetch_max(self.ns(at), Ordering::Relaxed);
    }

    fn ns(&self, at: Instant) -> u64 {
        u64::try_from(at.saturating_duration_since(self.epoch).as_nanos()).unwrap_or(u64::MAX)
    }

    fn last_ns(&self) -> u64 {
        self.last_ns.load(Ordering::Relaxed)
    }
}

/// A run's safety inputs, made before the run is built: an e-stop or a stop
/// raised while it starts is read before its first sample. A tuning's
/// particle runs share their tuning's (a stop ends them all).
#[derive(Clone, Debug)]
pub struct Safety {
    /// Emergency stop: trips at the next sample (or before the first).
    pub estop: Flag,
    /// Stop: ends the run at the next sample (ramp, park).
    pub stop: Flag,
    /// The session's watchdog tripped: trips at the next sample.
    pub watchdog: Flag,
    /// The controlling client's liveness.
    pub heartbeat: Arc<Heartbeat>,
}

impl Safety {
    /// Lowered flags over `heartbeat`.
    pub fn new(heartbeat: Arc<Heartbeat>) -> Self {
        Self {
            estop: Flag::new(),
            stop: Flag::new(),
            watchdog: Flag::new(),
            heartbeat,
        }
    }

    /// True once any of the flags is raised.
    pub fn raised(&self) -> bool {
        self.estop.is_raised() || self.stop.is_raised() || self.watchdog.is_raised()
    }
}

/// The run's safety and tuning inputs, shared with the hub.
pub struct Controls {
    /// Emergency stop: trips at the next sample.
    pub estop: Flag,
    /// Stop: ends the run at the next sample (ramp, park).
    pub stop: Flag,
    /// The session's watchdog: trips at the next sample.
    pub watchdog: Flag,
    /// The controlling client's liveness.
    pub heartbeat: Arc<Heartbeat>,
    /// The last sample the real-time thread started (for the e-stop's log).
    progress: AtomicU64,
    info: StageInfo,
    params: Mutex<ParamQueue>,
}

impl std::fmt::Debug for Controls {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Controls").finish_non_exhaustive()
    }
}

/// The hub's end of the parameter queue (behind a lock the real-time
/// thread never takes).
struct ParamQueue {
    tx: rtrb::Producer<ParamChange>,
    /// Changes given back by the real-time thread, dropped here.
    spent: rtrb::Consumer<ParamChange>,
    /// Names and values sent, in order, for the events.
    sent: VecDeque<(String, f64)>,
    /// The experiment with every change sent so far (each change builds
    /// on the last).
    exp: Experiment,
}

impl Controls {
    /// The sample the real-time thread ran last.
    pub fn progress(&self) -> u64 {
        self.progress.load(Ordering::Relaxed)
    }

    /// Validates a parameter change through the law's `ParamSpec` and
    /// builds the changed law here, off the real-time thread, which swaps
    /// it in at its next sample.
    pub fn set_param(&self, name: &str, value: f64) -> Result<(), ConfigError> {
        let mut q = self.params.lock().unwrap_or_else(PoisonError::into_inner);
        while q.spent.pop().is_ok() {}
        if q.tx.is_full() {
            return Err(ConfigError::invalid(
                format!("controller.{name}"),
                "too many parameter changes at once: wait for the last one to apply",
            ));
        }
        // An integer parameter arrives as a whole f64: core's reader takes it.
        let change = prepare_param(&q.exp, &self.info, name, Value::Float(value))?;
        // The experiment keeps the table (the base of the next change),
        // validated for its simulated stage; refused, nothing was sent.
        q.exp.set_controller(change.table().clone())?;
        if q.tx.push(change).is_err() {
            return Err(ConfigError::invalid(
                format!("controller.{name}"),
                "the run has ended",
            ));
        }
        q.sent.push_back((name.to_string(), value));
        Ok(())
    }
}

/// What happened on the real-time thread, for the clients.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// The loop tripped at sample `k` (code: [`TripReason::code`]).
    Trip {
        /// The sample.
        k: u64,
        /// The stable code.
        code: u16,
        /// What it means.
        message: String,
    },
    /// A parameter change took effect.
    Param {
        /// The key.
        name: String,
        /// The value.
        value: f64,
        /// True: the law kept its state; false: it was rebuilt.
        live: bool,
    },
}

/// What the real-time thread reports, allocation-free.
#[derive(Clone, Copy, Debug)]
enum RawEvent {
    Trip { k: u64, code: u16, late_ns: u64 },
    Param { live: bool, taken: bool },
}

/// How a run ended.
#[derive(Debug)]
pub struct Outcome {
    /// The `run --json` object (with `timing` and `trips`).
    pub summary: Summary,
    /// The same as JSON text.
    pub json: String,
    /// The run tripped.
    pub tripped: bool,
    /// Where it was recorded.
    pub record: Option<RecordFiles>,
    /// Why the record is incomplete (a full disk, …), if it is; the summary's
    /// warnings say it too.
    pub record_error: Option<String>,
}

/// The real-time thread's work.
struct LiveBody {
    lp: MeasuredLoop,
    controls: Arc<Controls>,
    telemetry: rtrb::Producer<f64>,
    telemetry_dropped: u64,
    record: Option<RowSink>,
    paced: bool,
    events: rtrb::Producer<RawEvent>,
    params: rtrb::Consumer<ParamChange>,
    spent: rtrb::Producer<ParamChange>,
    watchdog_ns: Option<u64>,
    /// How far past the watchdog's limit its trip was taken, ns.
    watchdog_late_ns: u64,
    trip_seen: bool,
}

/// The extra consumers of each row, on the real-time thread.
struct Fanout<'a> {
    telemetry: &'a mut rtrb::Producer<f64>,
    telemetry_dropped: &'a mut u64,
    record: Option<&'a mut RowSink>,
    paced: bool,
}

impl Sink for Fanout<'_> {
    fn push(&mut self, row: &Row<'_>) {
        if let Some(r) = self.record.as_deref_mut() {
            let k = row.k as u64;
            if self.paced {
                r.push(k, row.y_d, row.y, row.u, row.e, row.signals);
            } else {
                r.push_wait(k, row.y_d, row.y, row.u, row.e, row.signals);
            }
        }
        // Telemetry carries the experiment's rows; the ramp is in the record.
        if row.phase != Phase::Run {
            return;
        }
        let width = 4 + row.signals.len();
        match self.telemetry.write_chunk_uninit(width) {
            Ok(chunk) => {
                chunk.fill_from_iter(
                    [row.y_d, row.y, row.u, row.e]
                        .into_iter()
                        .chain(row.signals.iter().copied()),
                );
            }
            Err(_) => *self.telemetry_dropped += 1,
        }
    }
}

impl Body for LiveBody {
    fn tick(&mut self, tick: &Tick) -> Flow {
        let cl = self.lp.closed_loop_mut();
        if self.controls.estop.is_raised() {
            cl.trip(TripReason::EStop);
        }
        if self.controls.stop.is_raised() {
            cl.stop();
        }
        if self.controls.watchdog.is_raised() {
            cl.trip(TripReason::Watchdog);
        }
        self.controls.progress.store(tick.k, Ordering::Relaxed);
        if tick.k == 0 {
            self.controls.heartbeat.feed_at(tick.deadline);
        }
        // The watchdog looks at the sample's deadline: it trips at the
        // first sample whose deadline is past the limit, so its latency is
        // under one sample of the schedule (a stalled thread runs that
        // sample late, as every other).
        if let Some(limit) = self.watchdog_ns
            && !self.trip_seen
        {
            let hb = &self.controls.heartbeat;
            let (last, now) = (hb.last_ns(), hb.ns(tick.deadline));
            if Watchdog::expired_since(limit, last, now) {
                self.watchdog_late_ns = now.saturating_sub(last) - limit;
                cl.trip(TripReason::Watchdog);
            }
        }
        if let Ok(mut change) = self.params.pop() {
            let applied = cl.apply(&mut change);
            let _ = self.events.push(RawEvent::Param {
                live: applied == Applied::Live,
                taken: applied != Applied::Refused,
            });
            // Dropped by the hub's thread, not here.
            let _ = self.spent.push(change);
        }
        let mut fan = Fanout {
            telemetry: &mut self.telemetry,
            telemetry_dropped: &mut self.telemetry_dropped,
            record: self.record.as_mut(),
            paced: self.paced,
        };
        self.lp.step_with(&mut fan);
        if !self.trip_seen
            && let Some((k, r)) = self.lp.closed_loop().trip_info()
        {
            self.trip_seen = true;
            let _ = self.events.push(RawEvent::Trip {
                k: k as u64,
                code: r.code(),
                late_ns: self.watchdog_late_ns,
            });
        }
        if self.lp.done() {
            Flow::Stop
        } else {
            Flow::Continue
        }
    }
}

/// A run in progress.
pub struct LiveRun {
    rt: RtHandle<LiveBody>,
    controls: Arc<Controls>,
    columns: Vec<String>,
    telemetry: rtrb::Consumer<f64>,
    events: rtrb::Consumer<RawEvent>,
    recorder: Option<Recorder>,
    ts: f64,
    watchdog_ms: u128,
    /// Whether anyone read the telemetry ([`LiveRun::drain_telemetry`]).
    telemetry_read: bool,
}

impl std::fmt::Debug for LiveRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveRun")
            .field("columns", &self.columns)
            .finish_non_exhaustive()
    }
}

impl LiveRun {
    /// Opens the stage, builds the loop, starts the record and the
    /// real-time thread. Blocking (opening a serial device): call it off
    /// the async runtime.
    pub fn start(plan: Plan) -> Result<Self, BridgeError> {
        Self::start_with(plan, Safety::new(Arc::new(Heartbeat::new())))
    }

    /// [`LiveRun::start`] with safety inputs made beforehand: whatever
    /// they say when the loop begins is taken at its first sample.
    pub fn start_with(plan: Plan, safety: Safety) -> Result<Self, BridgeError> {
        let exp = plan.exp;
        let stage: Box<dyn Stage> = backend::open(&plan.backend, &exp)?;
        let cl = ClosedLoop::new(&exp, stage)?;
        let info = *cl.stage_info();
        let signals = cl.signal_names();
        let lp = MeasuredLoop::untraced_from(cl, &exp);
        let columns = runner::telemetry_columns(signals);
        let exp_json: serde_json::Value =
            serde_json::from_str(&exp.file().to_json()).unwrap_or(serde_json::Value::Null);
        let (recorder, record) = match &plan.record_dir {
            Some(dir) => {
                let label = format!("{}-{}", plan.record_tag, exp.controller_kind());
                let meta = json!({
                    "experiment": exp_json,
                    "backend": plan.backend.to_string(),
                    "stage": info.name,
                    "paced": plan.paced,
                });
                let (r, s) =
                    Recorder::start(dir, &label, &record::csv_columns(signals), exp.ts(), meta)
                        .map_err(|e| BridgeError::Other(e.to_string()))?;
                (Some(r), Some(s))
            }
            None => (None, None),
        };
        // One second of telemetry rows; a consumer that falls further behind
        // loses telemetry (counted), never recorded samples.
        let width = columns.len();
        let rows = ((1.0 / exp.ts()).ceil() as usize).clamp(4096, 1 << 18);
        let (telemetry_tx, telemetry) = rtrb::RingBuffer::<f64>::new(rows * width);
        let (events_tx, events) = rtrb::RingBuffer::new(64);
        let (params_tx, params_rx) = rtrb::RingBuffer::new(4);
        let (spent_tx, spent_rx) = rtrb::RingBuffer::new(8);
        let controls = Arc::new(Controls {
            estop: safety.estop,
            stop: safety.stop,
            watchdog: safety.watchdog,
            heartbeat: safety.heartbeat,
            progress: AtomicU64::new(0),
            info,
            params: Mutex::new(ParamQueue {
                tx: params_tx,
                spent: spent_rx,
                sent: VecDeque::new(),
                exp: exp.clone(),
            }),
        });
        let body = LiveBody {
            lp,
            controls: Arc::clone(&controls),
            telemetry: telemetry_tx,
            telemetry_dropped: 0,
            record,
            paced: plan.paced,
            events: events_tx,
            params: params_rx,
            spent: spent_tx,
            watchdog_ns: plan
                .watchdog
                .map(|w| u64::try_from(w.as_nanos()).unwrap_or(u64::MAX)),
            watchdog_late_ns: 0,
            trip_seen: false,
        };
        let period = Duration::from_secs_f64(exp.ts());
        let cfg = if plan.paced {
            RtConfig::paced(period)
        } else {
            RtConfig {
                period,
                ..RtConfig::unpaced()
            }
        };
        let rt = realtime::spawn(cfg, body).map_err(|e| BridgeError::Other(e.to_string()))?;
        Ok(Self {
            rt,
            controls,
            columns,
            telemetry,
            events,
            recorder,
            ts: exp.ts(),
            watchdog_ms: plan.watchdog.map_or(0, |w| w.as_millis()),
            telemetry_read: false,
        })
    }

    /// The run's safety and tuning inputs.
    pub fn controls(&self) -> Arc<Controls> {
        Arc::clone(&self.controls)
    }

    /// The telemetry columns: `y_d_um, y_um, u_v, e_um`, then the law's signals.
    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    /// Moves up to `max_rows` whole rows of telemetry into `out`; returns
    /// how many.
    pub fn drain_telemetry(&mut self, out: &mut Vec<f64>, max_rows: usize) -> usize {
        self.telemetry_read = true;
        let width = self.columns.len();
        let rows = (self.telemetry.slots() / width).min(max_rows);
        if rows == 0 {
            return 0;
        }
        if let Ok(chunk) = self.telemetry.read_chunk(rows * width) {
            let (a, b) = chunk.as_slices();
            out.extend_from_slice(a);
            out.extend_from_slice(b);
            chunk.commit_all();
        }
        rows
    }

    /// The events since the last call.
    pub fn drain_events(&mut self) -> Vec<Event> {
        let mut out = Vec::new();
        while let Ok(ev) = self.events.pop() {
            match ev {
                RawEvent::Trip { k, code, late_ns } => out.push(Event::Trip {
                    k,
                    code,
                    message: if code == TripReason::WATCHDOG {
                        format!(
                            "{} for longer than {} ms; tripped {:.1} samples after the limit",
                            TripReason::describe_code(code),
                            self.watchdog_ms,
                            late_ns as f64 * 1e-9 / self.ts
                        )
                    } else {
                        TripReason::describe_code(code).to_string()
                    },
                }),
                RawEvent::Param { live, taken } => {
                    let sent = self
                        .controls
                        .params
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .sent
                        .pop_front();
                    if let (Some((name, value)), true) = (sent, taken) {
                        out.push(Event::Param { name, value, live });
                    }
                }
            }
        }
        out
    }

    /// The latest live timing (about every 100 ms).
    pub fn live_timing(&self) -> Option<Timing> {
        self.rt.live_timing()
    }

    /// True once the loop has ended (the stage is parked or the run done).
    pub fn is_finished(&self) -> bool {
        self.rt.is_finished()
    }

    /// Waits for the loop to end, closes the record, returns the summary.
    pub fn finish(mut self) -> Result<Outcome, BridgeError> {
        let rt_warnings = self.rt.warnings().to_vec();
        let (timing, usage, body) = self
            .rt
            .join_usage()
            .map_err(|e| BridgeError::Other(e.to_string()))?;
        let LiveBody {
            lp,
            telemetry_dropped,
            record,
            ..
        } = body;
        drop(record);
        let mut out = lp.finish();
        let s = &mut out.summary;
        s.warnings.extend(rt_warnings);
        // Only a reader of the telemetry (the hub) can have missed rows; a
        // run nobody streams (`hw-bridge run --paced`) fills the queue and
        // loses nothing.
        if telemetry_dropped > 0 && self.telemetry_read {
            s.warnings.push(format!(
                "{telemetry_dropped} rows did not fit the telemetry queue ({})",
                if self.recorder.is_some() {
                    "the record has them"
                } else {
                    "the summary counts every sample; nothing records them"
                }
            ));
        }
        if usage.missed_periods > 0 {
            s.warnings
                .push(skipped_warning(usage.missed_periods, usage.stalls));
        }
        s.timing = Some(timing.summary());
        let tripped = out.trip.is_some();
        let json = serde_json::to_string(&out.summary)
            .map_err(|e| BridgeError::Other(format!("summary: {e}")))?;
        let mut json = json;
        let mut record_error = None;
        let record = match self.recorder.take() {
            Some(r) => {
                let files = r.files().clone();
                let end = RecordEnd {
                    summary: serde_json::from_str(&json).unwrap_or(serde_json::Value::Null),
                    timing: Some(timing),
                    trips: serde_json::to_value(&out.summary.trips)
                        .unwrap_or(serde_json::Value::Null),
                };
                // A failing disk costs the record, never the summary: the
                // run's end still reaches stdout and every client, saying
                // what the record lost (the record's JSON says it too).
                if let Err(e) = r.finish(end) {
                    let e = e.to_string();
                    out.summary.warnings.push(format!("the record failed: {e}"));
                    json = serde_json::to_string(&out.summary)
                        .map_err(|e| BridgeError::Other(format!("summary: {e}")))?;
                    record_error = Some(e);
                }
                Some(files)
            }
            None => None,
        };
        Ok(Outcome {
            summary: out.summary,
            json,
            tripped,
            record,
            record_error,
        })
    }
}

/// The summary's word on the periods a paced run skipped: after a wake-up
/// one period late or more the loop runs one sample for the period that is
/// due, not the missed ones in a burst (see [`crate::realtime`]), so the
/// run took longer than its samples × Ts and its law saw longer steps.
fn skipped_warning(periods: u64, stalls: u64) -> String {
    format!(
        "{periods} sample periods were skipped after {stalls} late wake-ups: \
         each ran one sample for the period then due, so those steps lasted \
         longer than Ts (the record has every sample run; its t counts samples)"
    )
}

#[cfg(test)]
mod tests {
    use super::skipped_warning;

    #[test]
    fn the_skipped_warning_names_both_counts() {
        let w = skipped_warning(12, 3);
        assert!(
            w.starts_with("12 sample periods were skipped after 3 late wake-ups"),
            "{w}"
        );
    }
}
