//! The hub: `hw-bridge serve`'s sockets, its fan-out and its runs on the
//! real-time thread, driving core's lab session
//! ([`piezolab_core::session::Session`], where every rule lives: roles and
//! hand-over, the queue and its memory bound, Start / Stop / EStop, the
//! watchdog, exactly one reply per request).
//!
//! What the hub adds is I/O:
//! - Each client's socket: frames in (decoded, handed to the session with
//!   the time they arrived), frames out through a bounded per-client queue
//!   (a client that is hopelessly behind is dropped; telemetry to it is
//!   dropped and counted instead).
//! - The controller's watchdog food: every frame of the controlling client
//!   feeds an atomic the real-time thread reads, before any lock and any
//!   parsing, so no other client's work can delay it.
//! - Files (`Load`, `Tune`) are decoded and read on the blocking pool, one
//!   at a time, never under the session's lock: a client's big file takes
//!   neither the loop's nor another client's time.
//! - Runs: the session's [`RunCmd::Start`] makes the run's safety flags at
//!   once, before the run is built, so an e-stop or a stop that follows is
//!   read before its first sample; the run itself is [`super::live`]'s
//!   real-time thread, which no socket and no lock of this module blocks.
//!
//! SIGINT/SIGTERM ([`Hub::shutdown`]): the session stops the run (ramp,
//! park), its summary goes to every client, and the clients' queues are
//! written out before the process exits.

use core::ops::ControlFlow;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::ws::Message;
use futures_util::future::BoxFuture;
use futures_util::{SinkExt, StreamExt};
use piezolab_core::experiment::{Experiment, ExperimentFile, MAX_SAMPLES};
use piezolab_core::protocol::lab::{
    self, ClientMsg, ErrorCode, MAX_FRAME, RunInfo, ServerMsg, StageFacts, error,
};
use piezolab_core::runner::Summary;
use piezolab_core::session::{self, Admitted, Output, RunCmd, RunEvent, Session};
use piezolab_core::tune::{
    self, EvalError, Evaluator, FAIL_COST, Objective, ParamRange, Progress, TuneRequest, TuneSpec,
};
use tokio::sync::{Notify, Semaphore, mpsc};

use super::SessionConfig;
use super::live::{self, Controls, Heartbeat, LiveRun, Plan, Safety};
use crate::http::{ClientInfo, SessionHandler, WebSocket, log};

/// Frames waiting for one client before it counts as hopelessly behind:
/// telemetry beyond it is dropped for that client (counted), a control
/// message beyond it disconnects the client.
const CLIENT_QUEUE: usize = 4096;
/// How often telemetry is batched into frames.
const TELEMETRY_PERIOD: Duration = Duration::from_millis(20);
/// How often timing statistics go out during a run.
const TIMING_PERIOD: Duration = Duration::from_millis(100);
/// How often the session's clock ticks (its watchdog; the real-time loop
/// checks the same watchdog at every sample).
const TICK_PERIOD: Duration = Duration::from_millis(20);
/// The queue's memory in all, bytes (as [`job_bytes`] counts it).
pub const MAX_QUEUE_BYTES: usize = 256 << 20;
/// The queue's memory for one client, bytes.
pub const MAX_CLIENT_BYTES: usize = 64 << 20;
/// How long shutdown waits for the clients' last frames to go out.
const FLUSH_TIMEOUT: Duration = Duration::from_secs(2);

/// One frame for a client: encoded once, shared by every receiver and sent
/// as it is (a reference-counted buffer: no copy per client).
type Frame = Bytes;

/// What a queued job is, for the hub.
#[derive(Debug)]
pub enum Job {
    /// One run of the experiment.
    Run(Experiment),
    /// A PSO tuning of its controller on the stage.
    Tune(Experiment, Box<TuneSpec>),
}

/// The memory a queued job holds, bytes: the parsed experiment keeps about
/// twice its text (an 8 MB file with a long inline reference measured
/// about 17 MB queued), plus a little for the laws.
pub fn job_bytes(text_len: usize) -> usize {
    text_len.saturating_mul(2).saturating_add(16 << 10)
}

/// How a run on the stage failed: the `Error` push that says why.
enum Failure {
    /// Before its first sample: nothing moved.
    Start(ServerMsg),
    /// After it had started.
    Run(ServerMsg),
}

/// A connected client's socket end.
struct Client {
    tx: mpsc::Sender<Frame>,
    /// Telemetry frames dropped because the client was behind.
    lagged: u64,
}

/// A run the session commanded: its flags from the start, its controls
/// once built.
struct Slot {
    safety: Safety,
    controls: Option<Arc<Controls>>,
    /// The run is a tuning: its particles' parameters are the swarm's.
    tuning: bool,
}

/// The session and the sockets it talks to, behind one lock (never held
/// across an await, never while parsing, never touched by the real-time
/// thread).
struct Core {
    session: Session<Job>,
    clients: BTreeMap<u32, Client>,
    runs: BTreeMap<u32, Slot>,
}

/// The session layer of `hw-bridge serve` (see the module doc).
pub struct Hub {
    cfg: SessionConfig,
    core: Mutex<Core>,
    /// The controlling client (0: none), mirrored out of the lock for the
    /// watchdog's food.
    controller: AtomicU32,
    /// The controller's last frame, read by the real-time thread.
    heartbeat: Arc<Heartbeat>,
    /// Files are read one at a time: at most one core goes to parsing.
    parse_slots: Semaphore,
    /// Wakes [`Hub::shutdown`] when the stage is parked.
    idle: Notify,
    epoch: Instant,
    /// One clone per client writer still running (for the flush at shutdown).
    writers: Arc<()>,
}

impl std::fmt::Debug for Hub {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Hub")
            .field("backend", &self.cfg.backend.to_string())
            .finish()
    }
}

impl Hub {
    /// A hub driving `cfg.backend`; `facts` are the stage's limits as the
    /// lab shows them.
    pub fn new(cfg: SessionConfig, facts: StageFacts) -> Arc<Self> {
        let scfg = session::Config {
            noun: "bridge",
            backend: cfg.backend.to_string(),
            stage: facts,
            max_frame: u32::try_from(MAX_FRAME).unwrap_or(u32::MAX),
            watchdog_us: u64::try_from(cfg.watchdog.as_micros()).unwrap_or(u64::MAX),
            max_queue: lab::MAX_QUEUE,
            max_queue_bytes: MAX_QUEUE_BYTES,
            max_client_bytes: MAX_CLIENT_BYTES,
            one_host: false,
        };
        Arc::new(Self {
            cfg,
            core: Mutex::new(Core {
                session: Session::new(scfg),
                clients: BTreeMap::new(),
                runs: BTreeMap::new(),
            }),
            controller: AtomicU32::new(0),
            heartbeat: Arc::new(Heartbeat::new()),
            parse_slots: Semaphore::new(1),
            idle: Notify::new(),
            epoch: Instant::now(),
            writers: Arc::new(()),
        })
    }

    fn lock(&self) -> MutexGuard<'_, Core> {
        // A panic elsewhere must not take the e-stop with it.
        self.core.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The session's clock: µs since the hub began.
    fn now_us(&self) -> u64 {
        self.us(Instant::now())
    }

    fn us(&self, at: Instant) -> u64 {
        u64::try_from(at.saturating_duration_since(self.epoch).as_micros()).unwrap_or(u64::MAX)
    }

    /// Starts the session's clock (call once, inside the runtime).
    pub fn start(self: &Arc<Self>) {
        let hub = Arc::clone(self);
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(TICK_PERIOD);
            loop {
                tick.tick().await;
                let now = hub.now_us();
                hub.with(|s| s.tick(now));
            }
        });
    }

    /// Runs `f` on the session and carries out what it asks.
    fn with(self: &Arc<Self>, f: impl FnOnce(&mut Session<Job>)) {
        let mut core = self.lock();
        f(&mut core.session);
        self.drive(&mut core);
    }

    /// Carries out the session's outputs: sends, broadcasts, work for the
    /// blocking pool, commands to the runs.
    fn drive(self: &Arc<Self>, core: &mut Core) {
        while let Some(out) = core.session.poll() {
            match out {
                Output::Send { to, msg } => {
                    Self::send_to(core, to, &encode(&msg));
                }
                Output::Broadcast(msg) => Self::broadcast(core, &encode(&msg)),
                Output::Parse {
                    client,
                    seq,
                    ticket,
                    msg,
                } => {
                    let hub = Arc::clone(self);
                    tokio::spawn(async move {
                        let result = hub.parse(seq, msg).await;
                        let now = hub.now_us();
                        hub.with(|s| s.loaded(now, client, seq, ticket, result));
                    });
                }
                Output::SetParam {
                    client,
                    seq,
                    run,
                    name,
                    value,
                } => {
                    let slot = core.runs.get(&run);
                    let tuning = slot.is_some_and(|s| s.tuning);
                    let controls = slot.and_then(|s| s.controls.clone());
                    let hub = Arc::clone(self);
                    tokio::spawn(async move {
                        let result = match controls {
                            // PSO sets every particle's parameters itself: a
                            // change from outside would make the particle's
                            // cost belong to parameters it does not report.
                            _ if tuning => Err(error(
                                seq,
                                ErrorCode::Refused,
                                &name,
                                &format!(
                                    "run {run} is a tuning: it sets the law's parameters \
                                     itself, particle by particle; SetParam changes a run \
                                     started by Load"
                                ),
                            )),
                            None => Err(error(seq, ErrorCode::NotFound, "", "the run has ended")),
                            Some(c) => tokio::task::spawn_blocking(move || {
                                c.set_param(&name, value).map_err(|e| lab::refusal(seq, &e))
                            })
                            .await
                            .unwrap_or_else(|e| {
                                Err(error(seq, ErrorCode::Internal, "", &e.to_string()))
                            }),
                        };
                        let now = hub.now_us();
                        hub.with(|s| s.param_done(now, client, seq, result));
                    });
                }
                Output::Run(RunCmd::Start { info, job }) => {
                    let safety = Safety::new(Arc::clone(&self.heartbeat));
                    core.runs.insert(
                        info.run,
                        Slot {
                            safety: safety.clone(),
                            controls: None,
                            tuning: matches!(job, Job::Tune(..)),
                        },
                    );
                    let hub = Arc::clone(self);
                    tokio::spawn(async move { hub.run_job(info, job, safety).await });
                }
                Output::Run(RunCmd::Stop { run }) => {
                    if let Some(s) = core.runs.get(&run) {
                        s.safety.stop.raise();
                    }
                }
                Output::Run(RunCmd::EStop { run }) => {
                    if let Some(s) = core.runs.get(&run) {
                        s.safety.estop.raise();
                        let k = s.controls.as_ref().map(|c| c.progress());
                        match k {
                            Some(k) => log(format_args!(
                                "EMERGENCY STOP of run {run} raised after sample {k}"
                            )),
                            None => log(format_args!(
                                "EMERGENCY STOP of run {run} raised before its first sample"
                            )),
                        }
                    }
                }
                Output::Run(RunCmd::Watchdog { run }) => {
                    if let Some(s) = core.runs.get(&run) {
                        s.safety.watchdog.raise();
                    }
                }
            }
        }
        let c = core.session.controller().unwrap_or(0);
        if self.controller.swap(c, Ordering::Relaxed) != c {
            if c != 0 {
                log(format_args!("client {c} now controls the stage"));
            }
            self.heartbeat.feed();
        }
    }

    /// Decodes nothing (the frame was decoded), reads the file of a `Load`
    /// or `Tune` on the blocking pool, one at a time.
    async fn parse(&self, seq: u32, msg: ClientMsg) -> Result<Admitted<Job>, ServerMsg> {
        let _slot = self
            .parse_slots
            .acquire()
            .await
            .map_err(|e| error(seq, ErrorCode::Internal, "", &e.to_string()))?;
        tokio::task::spawn_blocking(move || admit(seq, msg))
            .await
            .unwrap_or_else(|e| Err(error(seq, ErrorCode::Internal, "", &e.to_string())))
    }

    /// Stops the run on the stage (ramp, park), waits until it is parked,
    /// recorded and its summary sent, then writes out every client's
    /// queue. For SIGINT/SIGTERM.
    pub async fn shutdown(self: &Arc<Self>) {
        let now = self.now_us();
        self.with(|s| s.shutdown(now));
        loop {
            let notified = self.idle.notified();
            if self.lock().session.idle() {
                break;
            }
            notified.await;
        }
        log(format_args!("stage parked; closing"));
        // Dropping the senders lets each writer send what it holds, then
        // close its socket.
        self.lock().clients.clear();
        let deadline = Instant::now() + FLUSH_TIMEOUT;
        while Arc::strong_count(&self.writers) > 1 && Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    /// Sends one frame to one client; false if the client is gone or so far
    /// behind that it is dropped.
    fn send_to(core: &mut Core, id: u32, frame: &Frame) -> bool {
        let Some(c) = core.clients.get(&id) else {
            return false;
        };
        match c.tx.try_send(frame.clone()) {
            Ok(()) => true,
            Err(mpsc::error::TrySendError::Full(_)) => {
                log(format_args!(
                    "client {id} is {CLIENT_QUEUE} frames behind: disconnected"
                ));
                core.clients.remove(&id);
                false
            }
            Err(mpsc::error::TrySendError::Closed(_)) => false,
        }
    }

    /// Sends a frame to every client that said Hello.
    fn broadcast(core: &mut Core, frame: &Frame) {
        let ids: Vec<u32> = core
            .clients
            .keys()
            .copied()
            .filter(|id| core.session.joined(*id))
            .collect();
        for id in ids {
            Self::send_to(core, id, frame);
        }
    }

    /// Telemetry to everyone: a client that is behind loses this frame
    /// (counted), never the connection (the record on disk is complete).
    fn broadcast_lossy(core: &mut Core, frame: &Frame) {
        let Core {
            session, clients, ..
        } = core;
        for (id, c) in clients.iter_mut() {
            if session.joined(*id) && c.tx.try_send(frame.clone()).is_err() {
                c.lagged += 1;
            }
        }
    }

    /// The session's run `info`: its job on the stage, its end to the
    /// session.
    async fn run_job(self: Arc<Self>, info: RunInfo, job: Job, safety: Safety) {
        let run = info.run;
        let ev = match job {
            Job::Run(exp) => match self.run_one(run, exp, &safety, true).await {
                Ok(out) => RunEvent::Ended {
                    run,
                    msg: ServerMsg::Summary {
                        run,
                        json: out.json,
                    },
                },
                Err(Failure::Start(msg)) => RunEvent::Failed { run, msg },
                Err(Failure::Run(msg)) => RunEvent::Ended { run, msg },
            },
            Job::Tune(exp, spec) => RunEvent::Ended {
                run,
                msg: self.tune_one(info, exp, *spec, safety).await,
            },
        };
        let now = self.now_us();
        {
            let mut core = self.lock();
            core.runs.remove(&run);
            core.session.run_event(now, ev);
            self.drive(&mut core);
        }
        self.idle.notify_waiters();
    }

    /// Sends a run's message: the session's event for the job itself, a
    /// push for a tuning's particle run.
    fn event(self: &Arc<Self>, job: bool, ev: RunEvent, push: impl FnOnce() -> ServerMsg) {
        let now = self.now_us();
        let run = match &ev {
            RunEvent::Started { run, .. }
            | RunEvent::Failed { run, .. }
            | RunEvent::Tripped { run, .. }
            | RunEvent::Param { run, .. }
            | RunEvent::Push { run, .. }
            | RunEvent::Ended { run, .. } => *run,
        };
        if job {
            self.with(|s| s.run_event(now, ev));
        } else {
            let msg = push();
            self.with(|s| s.run_event(now, RunEvent::Push { run, msg }));
        }
    }

    /// Runs one experiment on the stage, streaming it to every client as
    /// run `run` (`job`: the session's run itself; else a tuning's particle
    /// run). Err: the `Error` push that says why it failed.
    async fn run_one(
        self: &Arc<Self>,
        run: u32,
        exp: Experiment,
        safety: &Safety,
        job: bool,
    ) -> Result<live::Outcome, Failure> {
        let samples = exp.samples() as u64;
        let ts_s = exp.ts();
        let plan = Plan {
            exp,
            backend: self.cfg.backend.clone(),
            paced: true,
            record_dir: self.cfg.record_dir.clone(),
            record_tag: format!("r{run}"),
            watchdog: Some(self.cfg.watchdog),
        };
        let s = safety.clone();
        let started = tokio::task::spawn_blocking(move || LiveRun::start_with(plan, s)).await;
        let internal = |m: String| lab::error(0, ErrorCode::Internal, "", &m);
        let mut live = match started {
            Ok(Ok(l)) => l,
            Ok(Err(e)) => {
                log(format_args!("run {run} could not start: {}", e.one_line()));
                return Err(Failure::Start(internal(format!(
                    "run {run} could not start: {}",
                    e.one_line()
                ))));
            }
            Err(e) => {
                log(format_args!("run {run}: start task failed: {e}"));
                return Err(Failure::Start(internal(format!(
                    "run {run}: start task failed: {e}"
                ))));
            }
        };
        let columns = live.columns().to_vec();
        let cols = u8::try_from(columns.len()).unwrap_or(u8::MAX);
        if job && let Some(slot) = self.lock().runs.get_mut(&run) {
            slot.controls = Some(live.controls());
        }
        let pushed = columns.clone();
        self.event(
            job,
            RunEvent::Started {
                run,
                columns: Some(columns),
            },
            || ServerMsg::RunStarted {
                run,
                samples,
                ts_s,
                columns: pushed,
            },
        );
        log(format_args!("run {run} started ({samples} samples)"));
        let mut values: Vec<f64> = Vec::with_capacity(1 << 16);
        let mut frame: Vec<u8> = Vec::with_capacity(1 << 19);
        let mut next_k: u64 = 0;
        let mut tick = tokio::time::interval(TELEMETRY_PERIOD);
        let mut since_timing = Duration::ZERO;
        loop {
            tick.tick().await;
            let finished = live.is_finished();
            // Drain every row that is there, in frames of bounded size.
            loop {
                values.clear();
                let rows = live.drain_telemetry(&mut values, 8192);
                if rows == 0 {
                    break;
                }
                frame.clear();
                lab::encode_telemetry(&mut frame, run, next_k, cols, &values);
                next_k += rows as u64;
                let f = Bytes::copy_from_slice(&frame);
                Self::broadcast_lossy(&mut self.lock(), &f);
            }
            for ev in live.drain_events() {
                match ev {
                    live::Event::Trip { k, code, message } => {
                        log(format_args!(
                            "run {run} tripped at sample {k} (code {code}): {message}"
                        ));
                        let m = message.clone();
                        self.event(
                            job,
                            RunEvent::Tripped {
                                run,
                                k,
                                code,
                                message,
                            },
                            || ServerMsg::Trip {
                                run,
                                k,
                                reason: code,
                                message: m,
                            },
                        );
                    }
                    live::Event::Param { name, value, live } => {
                        let n = name.clone();
                        self.event(
                            job,
                            RunEvent::Param {
                                run,
                                name,
                                value,
                                live,
                            },
                            || ServerMsg::ParamSet {
                                run,
                                name: n,
                                value,
                                live,
                            },
                        );
                    }
                }
            }
            since_timing += TELEMETRY_PERIOD;
            if since_timing >= TIMING_PERIOD || finished {
                since_timing = Duration::ZERO;
                if let Some(t) = live.live_timing() {
                    let f = encode(&lab::timing(run, &t.summary(), t.samples));
                    Self::broadcast(&mut self.lock(), &f);
                }
            }
            if finished {
                break;
            }
        }
        let outcome = tokio::task::spawn_blocking(move || live.finish()).await;
        let lagged: Vec<(u32, u64)> = self
            .lock()
            .clients
            .iter_mut()
            .filter(|(_, c)| c.lagged > 0)
            .map(|(id, c)| (*id, std::mem::take(&mut c.lagged)))
            .collect();
        for (id, n) in lagged {
            log(format_args!(
                "client {id} was behind and missed {n} telemetry frames of run {run} \
                 (the record is complete)"
            ));
        }
        match outcome {
            Ok(Ok(out)) => {
                log(format_args!(
                    "run {run} done: {} samples, digest {}{}",
                    out.summary.samples,
                    out.summary.digest,
                    out.record
                        .as_ref()
                        .map(|r| format!(", recorded as {}", r.csv.display()))
                        .unwrap_or_default()
                ));
                if !job {
                    let m = ServerMsg::Summary {
                        run,
                        json: out.json.clone(),
                    };
                    let now = self.now_us();
                    self.with(|s| s.run_event(now, RunEvent::Push { run, msg: m }));
                }
                Ok(out)
            }
            Ok(Err(e)) => {
                log(format_args!("run {run} failed: {}", e.one_line()));
                Err(Failure::Run(internal(format!(
                    "run {run} failed: {}",
                    e.one_line()
                ))))
            }
            Err(e) => {
                log(format_args!("run {run}: finish task failed: {e}"));
                Err(Failure::Run(internal(format!(
                    "run {run}: finish task failed: {e}"
                ))))
            }
        }
    }

    /// Runs a tuning on the stage: every particle a real run (its own run
    /// id, streamed like any run), a trip the failure cost, a Stop or an
    /// EStop the end of the tuning with the best so far; progress after each
    /// iteration to every client. Returns the result (or the failure) for
    /// every client.
    async fn tune_one(
        self: &Arc<Self>,
        info: RunInfo,
        exp: Experiment,
        spec: TuneSpec,
        safety: Safety,
    ) -> ServerMsg {
        let run = info.run;
        log(format_args!(
            "tuning {run}: {} particles, {} iterations, objective {:?}",
            spec.pso.population, spec.pso.iterations, spec.objective
        ));
        let now = self.now_us();
        self.with(|s| s.run_event(now, RunEvent::Started { run, columns: None }));
        let hub = Arc::clone(self);
        let handle = tokio::runtime::Handle::current();
        let job = tokio::task::spawn_blocking(move || {
            let mut eval = HubEvaluator {
                hub: Arc::clone(&hub),
                handle: handle.clone(),
                run,
                safety: safety.clone(),
                file: exp.file().clone(),
                ranges: spec.ranges.clone(),
                objective: spec.objective,
                best: None,
            };
            let mut progress = |p: &Progress| {
                let msg = ServerMsg::TuneProgress {
                    run,
                    iteration: u32::try_from(p.iteration).unwrap_or(u32::MAX),
                    iterations: u32::try_from(p.iterations).unwrap_or(u32::MAX),
                    evaluations: u32::try_from(p.evaluations).unwrap_or(u32::MAX),
                    best_cost: p.best_cost,
                };
                let now = hub.now_us();
                hub.with(|s| s.run_event(now, RunEvent::Push { run, msg }));
                if safety.raised() {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            };
            let tuned = tune::tune_with(exp.file(), &spec, &mut eval, &mut progress)
                .map_err(crate::tune::tune_error)?;
            // The tuned file, once more on the stage, for its figures; after
            // a Stop, no further run: the figures of the best particle's run
            // (a run of the same values).
            let summary = if safety.raised() {
                eval.best.take().map(|(_, s)| s).ok_or_else(|| {
                    crate::BridgeError::Other(
                        "the tuning was stopped before any particle ran".into(),
                    )
                })?
            } else {
                eval.particle(Experiment::new(tuned.file.clone())?)?.summary
            };
            let report = crate::tune::report(tuned, &spec.pso, summary)?;
            crate::tune::json_line(&report)
        })
        .await;
        let failed = |m: String| {
            log(format_args!("tuning {run} failed: {m}"));
            lab::error(
                0,
                ErrorCode::Internal,
                "",
                &format!("tuning {run} failed: {m}"),
            )
        };
        match job {
            Ok(Ok(json)) => {
                log(format_args!("tuning {run} done"));
                ServerMsg::TuneResult { run, json }
            }
            Ok(Err(e)) => failed(e.one_line()),
            Err(e) => failed(format!("task failed: {e}")),
        }
    }

    /// One client's connection, to its end.
    async fn client(self: Arc<Self>, ws: WebSocket, info: ClientInfo) {
        let id = info.id;
        let (tx, mut rx) = mpsc::channel::<Frame>(CLIENT_QUEUE);
        {
            let now = self.now_us();
            let mut core = self.lock();
            core.clients.insert(id, Client { tx, lagged: 0 });
            core.session.connect(now, id);
        }
        log(format_args!(
            "client {id} connected from {} (origin {})",
            info.peer,
            printable(&info.origin)
        ));
        let (mut sink, mut stream) = ws.split();
        // The writer: frames for this client, and a ping more often than the
        // server's idle timeout so a quiet observer is never cut.
        let ping_every = (info.idle_timeout / 3).max(Duration::from_millis(100));
        let alive = Arc::clone(&self.writers);
        let writer = tokio::spawn(async move {
            let _alive = alive;
            let mut ping = tokio::time::interval(ping_every);
            ping.tick().await;
            loop {
                tokio::select! {
                    f = rx.recv() => match f {
                        Some(f) => {
                            if sink.send(Message::Binary(f)).await.is_err() {
                                break;
                            }
                        }
                        None => break,
                    },
                    _ = ping.tick() => {
                        if sink.send(Message::Ping(Vec::new().into())).await.is_err() {
                            break;
                        }
                    }
                }
            }
            let _ = sink.close().await;
        });
        while let Some(msg) = stream.next().await {
            let at = Instant::now();
            let bytes = match msg {
                Ok(Message::Binary(b)) => b,
                Ok(Message::Text(_)) => {
                    let m = error(
                        0,
                        ErrorCode::Malformed,
                        "",
                        "text frames are not part of the protocol: send binary frames",
                    );
                    if !self.reply(id, &m) {
                        break;
                    }
                    continue;
                }
                Ok(Message::Close(_)) | Err(_) => break,
                // Pings and pongs prove the socket alive, not the client:
                // only its own frames feed the watchdog (a frozen page's
                // browser still answers pings).
                Ok(Message::Ping(_) | Message::Pong(_)) => continue,
            };
            // The controller's every frame feeds the loop's watchdog at
            // once: no lock, no parse in between.
            if self.controller.load(Ordering::Relaxed) == id {
                self.heartbeat.feed_at(at);
            }
            // A file's frame is decoded on the blocking pool (megabytes of
            // UTF-8 to check), the rest here.
            let decoded = if lab::carries_file(&bytes) {
                let b = bytes.clone();
                tokio::task::spawn_blocking(move || ClientMsg::decode(&b))
                    .await
                    .unwrap_or_else(|_| ClientMsg::decode(&[]))
            } else {
                ClientMsg::decode(&bytes)
            };
            let now = self.us(at);
            match decoded {
                Ok((seq, msg)) => {
                    if let ClientMsg::Hello { name, .. } = &msg {
                        log(format_args!("client {id} is {}", printable(name)));
                    }
                    if matches!(msg, ClientMsg::Release) {
                        self.log_leaving(id, "released control");
                    }
                    self.with(|s| s.request(now, id, seq, msg));
                }
                Err(e) => {
                    if !self.reply(id, &lab::error_reply(lab::seq_of(&bytes), &e)) {
                        break;
                    }
                }
            }
            if !self.lock().clients.contains_key(&id) {
                break;
            }
        }
        self.log_leaving(id, "disconnected");
        {
            let now = self.now_us();
            let mut core = self.lock();
            core.session.disconnect(now, id);
            core.clients.remove(&id);
            self.drive(&mut core);
        }
        writer.abort();
        log(format_args!("client {id} disconnected"));
    }

    /// Logs that the controller leaves while a run drives the stage (the
    /// session stops it).
    fn log_leaving(&self, id: u32, why: &str) {
        let core = self.lock();
        if core.session.controller() == Some(id)
            && let Some((info, _)) = core.session.current()
        {
            log(format_args!(
                "client {id} {why} while run {} drives the stage: stopping it",
                info.run
            ));
        }
    }

    fn reply(&self, id: u32, msg: &ServerMsg) -> bool {
        Self::send_to(&mut self.lock(), id, &encode(msg))
    }
}

/// Reads and validates a `Load` or `Tune` (on the blocking pool): the
/// queue's job, or the refusal.
fn admit(seq: u32, msg: ClientMsg) -> Result<Admitted<Job>, ServerMsg> {
    let (text, request) = match msg {
        ClientMsg::Load { text } => (text, None),
        ClientMsg::Tune { text, request } => (text, Some(request)),
        _ => return Err(error(seq, ErrorCode::Internal, "", "not a file")),
    };
    let bytes = job_bytes(text.len());
    let exp = ExperimentFile::parse(&text)
        .and_then(Experiment::new)
        .map_err(|e| lab::refusal(seq, &e))?;
    drop(text);
    let Some(request) = request else {
        return Ok(Admitted {
            controller_kind: exp.controller_kind(),
            samples: exp.samples() as u64,
            ts_s: exp.ts(),
            bytes,
            job: Job::Run(exp),
        });
    };
    let req: TuneRequest = serde_json::from_str(&request).map_err(|e| {
        error(
            seq,
            ErrorCode::Refused,
            "tune",
            &format!("the tuning request: {e}"),
        )
    })?;
    let spec = req.spec(exp.file()).map_err(|e| lab::refusal(seq, &e))?;
    // Every particle, and the tuned file's closing run.
    let runs = spec.pso.population * (spec.pso.iterations + 1) + 1;
    let total = exp.samples().saturating_mul(runs);
    if total > MAX_SAMPLES {
        return Err(error(
            seq,
            ErrorCode::Refused,
            "tune",
            &format!(
                "{runs} runs of {} samples: a tuning on the stage holds at most \
                 {MAX_SAMPLES} samples in all, as one run does (one hour at 20 kHz)",
                exp.samples()
            ),
        ));
    }
    Ok(Admitted {
        controller_kind: format!("{} (tune)", exp.controller_kind()),
        samples: total as u64,
        ts_s: exp.ts(),
        bytes,
        job: Job::Tune(exp, Box::new(spec)),
    })
}

/// The bridge's evaluator for a tuning through the hub: each particle is a
/// run on the stage, streamed to every client, with the session's safety
/// (watchdog, e-stop, stop: the tuning's flags, shared by its particles).
struct HubEvaluator {
    hub: Arc<Hub>,
    handle: tokio::runtime::Handle,
    run: u32,
    safety: Safety,
    file: ExperimentFile,
    ranges: Vec<ParamRange>,
    objective: Objective,
    /// The cheapest particle so far: its cost and its run's summary.
    best: Option<(f64, Summary)>,
}

impl HubEvaluator {
    /// One particle run, on this blocking thread.
    fn particle(&mut self, exp: Experiment) -> Result<live::Outcome, crate::BridgeError> {
        let run = self.hub.lock().session.allocate_run();
        let hub = Arc::clone(&self.hub);
        let safety = self.safety.clone();
        self.handle
            .block_on(async move { hub.run_one(run, exp, &safety, false).await })
            .map_err(|f| match f {
                Failure::Start(ServerMsg::Error { message, .. })
                | Failure::Run(ServerMsg::Error { message, .. }) => {
                    crate::BridgeError::Other(message)
                }
                _ => crate::BridgeError::Other(format!("particle run {run} did not run")),
            })
    }
}

impl Evaluator for HubEvaluator {
    fn evaluate(&mut self, params: &[f64]) -> Result<f64, EvalError> {
        let exp = tune::apply(&self.file, &self.ranges, params)
            .and_then(Experiment::new)
            .map_err(|e| EvalError::Refused(e.to_string()))?;
        // A Stop or an EStop ends the tuning with the best so far: no
        // particle runs after it, and the one it cut short has the failure
        // cost; the swarm stops at the end of the iteration.
        let stopped = || EvalError::Refused("the tuning was stopped".into());
        if self.safety.raised() {
            return Err(stopped());
        }
        let out = self
            .particle(exp)
            .map_err(|e| EvalError::Fatal(e.one_line()))?;
        if self.safety.raised() {
            return Err(stopped());
        }
        match out.summary.trips.first() {
            None => {
                let cost = self.objective.cost(&out.summary.metrics);
                if self.best.as_ref().is_none_or(|(c, _)| cost < *c) {
                    self.best = Some((cost, out.summary));
                }
                Ok(cost)
            }
            // Any other trip fails this particle only (the stage is parked).
            Some(t) => {
                log(format_args!(
                    "tuning {}: a particle tripped at sample {}: {}; it costs {FAIL_COST:e}",
                    self.run, t.k, t.reason
                ));
                Err(EvalError::Refused(t.reason.clone()))
            }
        }
    }
}

impl SessionHandler for Arc<Hub> {
    fn connected(&self, ws: WebSocket, client: ClientInfo) -> BoxFuture<'static, ()> {
        Box::pin(Arc::clone(self).client(ws, client))
    }
}

fn encode(m: &ServerMsg) -> Frame {
    let mut v = Vec::new();
    m.encode(&mut v);
    Bytes::from(v)
}

/// A client-chosen name made safe for one log line: control characters
/// escaped, cut at 64 characters.
fn printable(s: &str) -> String {
    s.chars().take(64).flat_map(char::escape_default).collect()
}
