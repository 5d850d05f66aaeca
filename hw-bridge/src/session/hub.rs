//! The hub: every WebSocket client of `hw-bridge serve`, who controls the
//! stage, the queue of experiments, and the run on the stage.
//!
//! - Roles: the first client to say Hello controls the stage; the others
//!   observe (they see every run live). Control passes on by `Release`, or
//!   when the controlling client disconnects; either first stops the run on
//!   the stage (ramp to the safe output at the slew limit, park). The next
//!   client in order of arrival gets control and a `Role` message.
//! - Queue: any client may `Load` an experiment. It is validated by core
//!   (a refusal names the key), appended, and the queue goes to everyone.
//!   The controlling client's `Start` runs the queue in order, one run after
//!   another, until it is empty or `Stop` / `EStop` pauses it. Every run's
//!   telemetry, timing, trips and summary go to every client.
//! - Safety: any client's `EStop` trips the running loop at its next sample;
//!   the controlling client's silence longer than the watchdog while a run
//!   drives the stage trips it too (every frame it sends feeds the
//!   watchdog; the lab sends `Heartbeat` every 100 ms). SIGINT/SIGTERM stop
//!   and park before the process exits ([`Hub::shutdown`]).
//! - Bad frames get an `Error` reply and the connection stays up; every
//!   request gets exactly one `Ack` or `Error` with its seq.
//!
//! Threads: the WebSocket tasks and the run supervisor are async (tokio);
//! the loop itself runs on its own real-time thread ([`super::live`]),
//! which no socket and no lock of this module can block.

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use axum::body::Bytes;
use axum::extract::ws::Message;
use futures_util::future::BoxFuture;
use futures_util::{SinkExt, StreamExt};
use piezolab_core::experiment::{Experiment, ExperimentFile, MAX_SAMPLES};
use piezolab_core::protocol::lab::{
    self, ClientMsg, ErrorCode, MAX_FRAME, Role, RunInfo, ServerMsg, StageFacts, error,
};
use piezolab_core::tune::{
    self, EvalError, Evaluator, FAIL_COST, Flow, Objective, ParamRange, Progress, TuneRequest,
    TuneSpec,
};
use tokio::sync::{Notify, mpsc};

use super::live::{self, Controls, LiveRun, Plan};
use crate::serve::SessionConfig;
use crate::server::{ClientInfo, SessionHandler, WebSocket, log};
use piezolab_core::runner::Summary;

/// Frames waiting for one client before it counts as hopelessly behind:
/// telemetry beyond it is dropped for that client (counted), a control
/// message beyond it disconnects the client.
const CLIENT_QUEUE: usize = 4096;
/// The most runs waiting at once (the protocol's limit).
const MAX_QUEUE: usize = lab::MAX_QUEUE;
/// How often telemetry is batched into frames.
const TELEMETRY_PERIOD: Duration = Duration::from_millis(20);
/// How often timing statistics go out during a run.
const TIMING_PERIOD: Duration = Duration::from_millis(100);

/// One frame for a client: encoded once, shared by every receiver and sent
/// as it is (a reference-counted buffer: no copy per client).
type Frame = Bytes;

/// A connected client.
struct Client {
    tx: mpsc::Sender<Frame>,
    hello: bool,
    /// Telemetry frames dropped because the client was behind.
    lagged: u64,
}

/// A validated job waiting in the queue.
struct Queued {
    info: RunInfo,
    exp: Experiment,
    /// Some: a PSO tuning of the experiment's controller on the stage.
    tune: Option<TuneSpec>,
}

/// The run on the stage.
struct Running {
    info: RunInfo,
    controls: Arc<Controls>,
}

/// Everything the hub knows, behind one lock (never held across an await
/// and never touched by the real-time thread).
#[derive(Default)]
struct State {
    clients: BTreeMap<u32, Client>,
    /// Clients in order of their Hello: the first one controls.
    order: VecDeque<u32>,
    controller: Option<u32>,
    queue: VecDeque<Queued>,
    running: Option<Running>,
    /// True until the controller says Start, and again after Stop/EStop.
    paused: bool,
    next_run: u32,
    shutting_down: bool,
}

/// The session layer of `hw-bridge serve` (see the module doc).
pub struct Hub {
    cfg: SessionConfig,
    facts: StageFacts,
    backend: String,
    state: Mutex<State>,
    /// Wakes the supervisor: the queue, the pause or the controller changed.
    wake: Notify,
    /// Wakes [`Hub::shutdown`] when the stage is parked.
    idle: Notify,
}

impl std::fmt::Debug for Hub {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Hub")
            .field("backend", &self.backend)
            .finish()
    }
}

impl Hub {
    /// A hub driving `cfg.backend`; `facts` are the stage's limits as the
    /// lab shows them.
    pub fn new(cfg: SessionConfig, facts: StageFacts) -> Arc<Self> {
        let backend = cfg.backend.to_string();
        Arc::new(Self {
            cfg,
            facts,
            backend,
            state: Mutex::new(State {
                paused: true,
                next_run: 1,
                ..State::default()
            }),
            wake: Notify::new(),
            idle: Notify::new(),
        })
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic elsewhere must not take the e-stop with it.
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Starts the supervisor that runs the queue (call once, inside the runtime).
    pub fn start(self: &Arc<Self>) {
        let hub = Arc::clone(self);
        tokio::spawn(async move { hub.supervise().await });
    }

    /// Stops the run on the stage (ramp, park) and waits until it is parked
    /// and recorded; nothing runs after it. For SIGINT/SIGTERM.
    pub async fn shutdown(&self) {
        let wait = {
            let mut st = self.lock();
            st.shutting_down = true;
            st.paused = true;
            match &st.running {
                Some(r) => {
                    r.controls.stop.raise();
                    true
                }
                None => false,
            }
        };
        self.wake.notify_one();
        if wait {
            loop {
                let notified = self.idle.notified();
                if self.lock().running.is_none() {
                    break;
                }
                notified.await;
            }
        }
        log(format_args!("stage parked; closing"));
    }

    /// Sends one frame to one client; false if the client is gone or so far
    /// behind that it is dropped.
    fn send_to(st: &mut State, id: u32, frame: &Frame) -> bool {
        let Some(c) = st.clients.get(&id) else {
            return false;
        };
        match c.tx.try_send(frame.clone()) {
            Ok(()) => true,
            Err(mpsc::error::TrySendError::Full(_)) => {
                log(format_args!(
                    "client {id} is {CLIENT_QUEUE} frames behind: disconnected"
                ));
                st.clients.remove(&id);
                false
            }
            Err(mpsc::error::TrySendError::Closed(_)) => false,
        }
    }

    /// Sends a frame to every client that said Hello.
    fn broadcast(st: &mut State, frame: &Frame) {
        let ids: Vec<u32> = st
            .clients
            .iter()
            .filter(|(_, c)| c.hello)
            .map(|(id, _)| *id)
            .collect();
        for id in ids {
            Self::send_to(st, id, frame);
        }
    }

    /// Telemetry to everyone: a client that is behind loses this frame
    /// (counted), never the connection (the record on disk is complete).
    fn broadcast_lossy(st: &mut State, frame: &Frame) {
        for c in st.clients.values_mut().filter(|c| c.hello) {
            if c.tx.try_send(frame.clone()).is_err() {
                c.lagged += 1;
            }
        }
    }

    fn queue_msg(st: &State) -> Frame {
        encode(&ServerMsg::Queue {
            running: st.running.as_ref().map(|r| r.info.clone()),
            waiting: st.queue.iter().map(|q| q.info.clone()).collect(),
        })
    }

    /// Gives control to the first client in order, if nobody has it.
    fn hand_over(st: &mut State) {
        if st.controller.is_some() {
            return;
        }
        if let Some(&next) = st.order.front() {
            st.controller = Some(next);
            log(format_args!("client {next} now controls the stage"));
            let f = encode(&ServerMsg::Role {
                role: Role::Controller,
            });
            Self::send_to(st, next, &f);
        }
    }

    /// The controller leaves control (`released`: by Release, and it stays
    /// connected; else it disconnected): the run on the stage stops first
    /// (ramp and park), the queue pauses, control passes on.
    fn leave_control(&self, st: &mut State, id: u32, released: bool) {
        if st.controller != Some(id) {
            return;
        }
        let why = if released {
            "released control"
        } else {
            "disconnected"
        };
        if let Some(r) = &st.running {
            log(format_args!(
                "client {id} {why} while run {} drives the stage: stopping it",
                r.info.run
            ));
            r.controls.stop.raise();
        }
        st.paused = true;
        st.controller = None;
        st.order.retain(|&c| c != id);
        if released {
            // Back of the line: it may take control again later.
            st.order.push_back(id);
            let f = encode(&ServerMsg::Role {
                role: Role::Observer,
            });
            Self::send_to(st, id, &f);
        }
        Self::hand_over(st);
    }

    /// Handles one request; returns the reply that ends it (Ack or Error).
    fn request(&self, id: u32, seq: u32, msg: ClientMsg) -> ServerMsg {
        let mut st = self.lock();
        let hello = st.clients.get(&id).is_some_and(|c| c.hello);
        // Every frame of the controlling client feeds the watchdog.
        if st.controller == Some(id)
            && let Some(r) = &st.running
        {
            r.controls.heartbeat.feed();
        }
        if !hello && !matches!(msg, ClientMsg::Hello { .. }) {
            return error(seq, ErrorCode::OutOfOrder, "", "say Hello first");
        }
        let is_controller = st.controller == Some(id);
        match msg {
            ClientMsg::Hello { version, name } => {
                if hello {
                    return error(seq, ErrorCode::OutOfOrder, "", "Hello was said already");
                }
                if version != lab::VERSION {
                    return error(
                        seq,
                        ErrorCode::BadVersion,
                        "",
                        &format!(
                            "this bridge speaks protocol version {}, the client {version}",
                            lab::VERSION
                        ),
                    );
                }
                let Some(c) = st.clients.get_mut(&id) else {
                    return error(seq, ErrorCode::Internal, "", "client gone");
                };
                c.hello = true;
                st.order.push_back(id);
                log(format_args!("client {id} is {}", printable(&name)));
                let role = if st.controller.is_none() {
                    st.controller = Some(id);
                    Role::Controller
                } else {
                    Role::Observer
                };
                let welcome = encode(&ServerMsg::Welcome {
                    version: lab::VERSION,
                    client: id,
                    role,
                    backend: self.backend.clone(),
                    stage: self.facts,
                    watchdog_ms: u32::try_from(self.cfg.watchdog.as_millis()).unwrap_or(u32::MAX),
                    max_frame: u32::try_from(MAX_FRAME).unwrap_or(u32::MAX),
                });
                Self::send_to(&mut st, id, &welcome);
                let q = Self::queue_msg(&st);
                Self::send_to(&mut st, id, &q);
                ServerMsg::Ack { seq }
            }
            ClientMsg::Load { text } => match Self::admit(&st, seq, &text) {
                Ok(exp) => {
                    let samples = exp.samples() as u64;
                    let kind = exp.controller_kind();
                    self.enqueue(st, id, exp, None, kind, samples);
                    ServerMsg::Ack { seq }
                }
                Err(reply) => reply,
            },
            ClientMsg::Start => {
                if !is_controller {
                    return not_controller(seq);
                }
                st.paused = false;
                drop(st);
                self.wake.notify_one();
                ServerMsg::Ack { seq }
            }
            ClientMsg::Stop => {
                if !is_controller {
                    return not_controller(seq);
                }
                st.paused = true;
                if let Some(r) = &st.running {
                    r.controls.stop.raise();
                }
                ServerMsg::Ack { seq }
            }
            ClientMsg::EStop => {
                // Any client, controller or not: a class shares one stage.
                st.paused = true;
                match &st.running {
                    Some(r) => {
                        r.controls.estop.raise();
                        log(format_args!(
                            "client {id}: EMERGENCY STOP of run {} raised after sample {}",
                            r.info.run,
                            r.controls.progress()
                        ));
                    }
                    None => log(format_args!("client {id}: emergency stop (no run)")),
                }
                ServerMsg::Ack { seq }
            }
            ClientMsg::SetParam { name, value } => {
                if !is_controller {
                    return not_controller(seq);
                }
                let Some(r) = &st.running else {
                    return error(seq, ErrorCode::NotFound, "", "no run on the stage");
                };
                match r.controls.set_param(&name, value) {
                    Ok(()) => ServerMsg::Ack { seq },
                    Err(e) => lab::refusal(seq, &e),
                }
            }
            ClientMsg::TakeControl => {
                if is_controller {
                    return ServerMsg::Ack { seq };
                }
                if st.controller.is_some() {
                    return error(
                        seq,
                        ErrorCode::Busy,
                        "",
                        "another client controls the stage: it must release it first",
                    );
                }
                st.order.retain(|&c| c != id);
                st.order.push_front(id);
                Self::hand_over(&mut st);
                ServerMsg::Ack { seq }
            }
            ClientMsg::Release => {
                if !is_controller {
                    return not_controller(seq);
                }
                self.leave_control(&mut st, id, true);
                drop(st);
                self.wake.notify_one();
                ServerMsg::Ack { seq }
            }
            ClientMsg::Heartbeat => ServerMsg::Ack { seq },
            ClientMsg::QueueStatus => {
                let q = Self::queue_msg(&st);
                Self::send_to(&mut st, id, &q);
                ServerMsg::Ack { seq }
            }
            ClientMsg::Tune { text, request } => {
                let exp = match Self::admit(&st, seq, &text) {
                    Ok(e) => e,
                    Err(reply) => return reply,
                };
                let req: TuneRequest = match serde_json::from_str(&request) {
                    Ok(r) => r,
                    Err(e) => {
                        return error(
                            seq,
                            ErrorCode::Refused,
                            "tune",
                            &format!("the tuning request: {e}"),
                        );
                    }
                };
                let spec = match req.spec(exp.file()) {
                    Ok(s) => s,
                    Err(e) => return lab::refusal(seq, &e),
                };
                // Every particle, and the tuned file's closing run.
                let runs = spec.pso.population * (spec.pso.iterations + 1) + 1;
                let total = exp.samples().saturating_mul(runs);
                if total > MAX_SAMPLES {
                    return error(
                        seq,
                        ErrorCode::Refused,
                        "tune",
                        &format!(
                            "{runs} runs of {} samples: a tuning on the stage holds at most \
                             {MAX_SAMPLES} samples in all, as one run does (one hour at 20 kHz)",
                            exp.samples()
                        ),
                    );
                }
                let kind = format!("{} (tune)", exp.controller_kind());
                self.enqueue(st, id, exp, Some(spec), kind, total as u64);
                ServerMsg::Ack { seq }
            }
            ClientMsg::Cancel { run } => {
                let Some(i) = st.queue.iter().position(|q| q.info.run == run) else {
                    return error(
                        seq,
                        ErrorCode::NotFound,
                        "",
                        &format!("run {run} is not queued"),
                    );
                };
                if st.queue[i].info.owner != id && !is_controller {
                    return error(
                        seq,
                        ErrorCode::NotController,
                        "",
                        "only its owner or the controlling client may cancel a run",
                    );
                }
                st.queue.remove(i);
                let q = Self::queue_msg(&st);
                Self::broadcast(&mut st, &q);
                ServerMsg::Ack { seq }
            }
        }
    }

    /// The checks every queued job passes first: the bridge is not
    /// shutting down, the queue has room, core validates the experiment
    /// (at most `MAX_SAMPLES`, one hour at 20 kHz). Err: the reply.
    fn admit(st: &State, seq: u32, text: &str) -> Result<Experiment, ServerMsg> {
        if st.shutting_down {
            return Err(error(
                seq,
                ErrorCode::Busy,
                "",
                "the bridge is shutting down",
            ));
        }
        if st.queue.len() >= MAX_QUEUE {
            return Err(error(seq, ErrorCode::Busy, "", "the queue is full"));
        }
        ExperimentFile::parse(text)
            .and_then(Experiment::new)
            .map_err(|e| lab::refusal(seq, &e))
    }

    /// Appends an admitted job to the queue, tells every client, wakes the
    /// supervisor.
    fn enqueue(
        &self,
        mut st: MutexGuard<'_, State>,
        owner: u32,
        exp: Experiment,
        tune: Option<TuneSpec>,
        controller_kind: String,
        samples: u64,
    ) {
        let run = st.next_run;
        st.next_run = st.next_run.wrapping_add(1).max(1);
        let info = RunInfo {
            run,
            owner,
            controller_kind,
            samples,
            ts_s: exp.ts(),
        };
        st.queue.push_back(Queued { info, exp, tune });
        let q = Self::queue_msg(&st);
        Self::broadcast(&mut st, &q);
        drop(st);
        self.wake.notify_one();
    }

    /// Runs the queue: one run at a time, while unpaused and controlled.
    async fn supervise(self: Arc<Self>) {
        loop {
            let notified = self.wake.notified();
            let next = {
                let mut st = self.lock();
                if st.running.is_none()
                    && !st.paused
                    && !st.shutting_down
                    && st.controller.is_some()
                {
                    st.queue.pop_front()
                } else {
                    None
                }
            };
            match next {
                Some(mut q) => match q.tune.take() {
                    Some(spec) => self.tune_one(q.info, q.exp, spec).await,
                    None => {
                        let _ = self.run_one(q.info.run, q.info, q.exp).await;
                    }
                },
                None => notified.await,
            }
        }
    }

    /// Runs one experiment on the stage, streaming it to every client as
    /// run `run` (a tuning's particles are runs of their own, each under
    /// the tuning's `info`); returns how it ended (None: it did not start
    /// or failed).
    async fn run_one(
        self: &Arc<Self>,
        run: u32,
        info: RunInfo,
        exp: Experiment,
    ) -> Option<live::Outcome> {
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
        let started = tokio::task::spawn_blocking(move || LiveRun::start(plan)).await;
        let mut live = match started {
            Ok(Ok(l)) => l,
            Ok(Err(e)) => {
                log(format_args!("run {run} could not start: {}", e.one_line()));
                let f = encode(&ServerMsg::Error {
                    seq: 0,
                    code: ErrorCode::Internal,
                    path: String::new(),
                    message: format!("run {run} could not start: {}", e.one_line()),
                });
                let mut st = self.lock();
                st.paused = true;
                Self::broadcast(&mut st, &f);
                let qm = Self::queue_msg(&st);
                Self::broadcast(&mut st, &qm);
                return None;
            }
            Err(e) => {
                log(format_args!("run {run}: start task failed: {e}"));
                return None;
            }
        };
        let columns = live.columns().to_vec();
        let cols = u8::try_from(columns.len()).unwrap_or(u8::MAX);
        {
            let mut st = self.lock();
            st.running = Some(Running {
                info: info.clone(),
                controls: live.controls(),
            });
            let f = encode(&ServerMsg::RunStarted {
                run,
                samples,
                ts_s,
                columns,
            });
            Self::broadcast(&mut st, &f);
            let qm = Self::queue_msg(&st);
            Self::broadcast(&mut st, &qm);
            // A run started with nobody controlling (the controller left
            // between Start and now) stops at once.
            if st.controller.is_none() {
                live.controls().stop.raise();
            }
        }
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
                let f = encode(&match ev {
                    live::Event::Trip { k, code, message } => {
                        log(format_args!(
                            "run {run} tripped at sample {k} (code {code}): {message}"
                        ));
                        ServerMsg::Trip {
                            run,
                            k,
                            reason: code,
                            message,
                        }
                    }
                    live::Event::Param { name, value, live } => ServerMsg::ParamSet {
                        run,
                        name,
                        value,
                        live,
                    },
                });
                Self::broadcast(&mut self.lock(), &f);
            }
            since_timing += TELEMETRY_PERIOD;
            if since_timing >= TIMING_PERIOD || finished {
                since_timing = Duration::ZERO;
                if let Some(t) = live.live_timing() {
                    let f = encode(&lab::timing(run, &live::timing_summary(&t), t.samples));
                    Self::broadcast(&mut self.lock(), &f);
                }
            }
            if finished {
                break;
            }
        }
        let outcome = tokio::task::spawn_blocking(move || live.finish()).await;
        let mut st = self.lock();
        st.running = None;
        let result = match outcome {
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
                if out.tripped && info.run == run {
                    st.paused = true;
                }
                let f = encode(&ServerMsg::Summary {
                    run,
                    json: out.json.clone(),
                });
                Self::broadcast(&mut st, &f);
                Some(out)
            }
            Ok(Err(e)) => {
                st.paused = true;
                log(format_args!("run {run} failed: {}", e.one_line()));
                let f = encode(&ServerMsg::Error {
                    seq: 0,
                    code: ErrorCode::Internal,
                    path: String::new(),
                    message: format!("run {run} failed: {}", e.one_line()),
                });
                Self::broadcast(&mut st, &f);
                None
            }
            Err(e) => {
                log(format_args!("run {run}: finish task failed: {e}"));
                None
            }
        };
        let lagged: Vec<(u32, u64)> = st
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
        let qm = Self::queue_msg(&st);
        Self::broadcast(&mut st, &qm);
        drop(st);
        self.idle.notify_waiters();
        result
    }

    /// Runs a tuning on the stage: every particle a real run (its own run
    /// id, streamed like any run), a trip the failure cost, a Stop or an
    /// EStop the end of the tuning with the best so far; progress after each
    /// iteration and the result to every client.
    async fn tune_one(self: &Arc<Self>, info: RunInfo, exp: Experiment, spec: TuneSpec) {
        let run = info.run;
        log(format_args!(
            "tuning {run}: {} particles, {} iterations, objective {:?}",
            spec.pso.population, spec.pso.iterations, spec.objective
        ));
        let hub = Arc::clone(self);
        let handle = tokio::runtime::Handle::current();
        let job = tokio::task::spawn_blocking(move || {
            let mut eval = HubEvaluator {
                hub: Arc::clone(&hub),
                handle: handle.clone(),
                info: info.clone(),
                file: exp.file().clone(),
                ranges: spec.ranges.clone(),
                objective: spec.objective,
                best: None,
            };
            let mut progress = |p: &Progress| {
                let f = encode(&ServerMsg::TuneProgress {
                    run,
                    iteration: u32::try_from(p.iteration).unwrap_or(u32::MAX),
                    iterations: u32::try_from(p.iterations).unwrap_or(u32::MAX),
                    evaluations: u32::try_from(p.evaluations).unwrap_or(u32::MAX),
                    best_cost: p.best_cost,
                });
                let mut st = hub.lock();
                Self::broadcast(&mut st, &f);
                if st.paused || st.shutting_down {
                    Flow::Stop
                } else {
                    Flow::Continue
                }
            };
            let tuned = tune::tune_with(exp.file(), &spec, &mut eval, &mut progress)
                .map_err(crate::tune::tune_error)?;
            // The tuned file, once more on the stage, for its figures; after
            // a Stop, no further run: the figures of the best particle's run
            // (a run of the same values).
            let summary = if hub.lock().paused {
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
        let mut st = self.lock();
        let f = match job {
            Ok(Ok(json)) => {
                log(format_args!("tuning {run} done"));
                encode(&ServerMsg::TuneResult { run, json })
            }
            Ok(Err(e)) => {
                log(format_args!("tuning {run} failed: {}", e.one_line()));
                encode(&ServerMsg::Error {
                    seq: 0,
                    code: ErrorCode::Internal,
                    path: String::new(),
                    message: format!("tuning {run} failed: {}", e.one_line()),
                })
            }
            Err(e) => {
                log(format_args!("tuning {run}: task failed: {e}"));
                return;
            }
        };
        Self::broadcast(&mut st, &f);
    }

    /// One client's connection, to its end.
    async fn client(self: Arc<Self>, ws: WebSocket, info: ClientInfo) {
        let id = info.id;
        let (tx, mut rx) = mpsc::channel::<Frame>(CLIENT_QUEUE);
        self.lock().clients.insert(
            id,
            Client {
                tx,
                hello: false,
                lagged: 0,
            },
        );
        log(format_args!(
            "client {id} connected from {} (origin {})",
            info.peer,
            printable(&info.origin)
        ));
        let (mut sink, mut stream) = ws.split();
        // The writer: frames for this client, and a ping more often than the
        // server's idle timeout so a quiet observer is never cut.
        let ping_every = (info.idle_timeout / 3).max(Duration::from_millis(100));
        let writer = tokio::spawn(async move {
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
            let bytes = match msg {
                Ok(Message::Binary(b)) => b,
                Ok(Message::Text(_)) => {
                    self.reply(
                        id,
                        error(
                            0,
                            ErrorCode::Malformed,
                            "",
                            "text frames are not part of the protocol: send binary frames",
                        ),
                    );
                    continue;
                }
                Ok(Message::Close(_)) | Err(_) => break,
                // Pings and pongs prove the socket alive, not the client:
                // only its own frames feed the watchdog (a frozen page's
                // browser still answers pings).
                Ok(Message::Ping(_) | Message::Pong(_)) => continue,
            };
            let reply = match ClientMsg::decode(&bytes) {
                Ok((seq, msg)) => self.request(id, seq, msg),
                Err(e) => lab::error_reply(lab::seq_of(&bytes), &e),
            };
            if !self.reply(id, reply) {
                break;
            }
        }
        {
            let mut st = self.lock();
            self.leave_control(&mut st, id, false);
            st.order.retain(|&c| c != id);
            st.clients.remove(&id);
        }
        self.wake.notify_one();
        writer.abort();
        log(format_args!("client {id} disconnected"));
    }

    fn reply(&self, id: u32, msg: ServerMsg) -> bool {
        let f = encode(&msg);
        Self::send_to(&mut self.lock(), id, &f)
    }
}

/// The bridge's evaluator for a tuning through the hub: each particle is a
/// run on the stage, queued ahead of nothing (the tuning holds the stage),
/// streamed to every client, with the session's safety (watchdog, e-stop).
struct HubEvaluator {
    hub: Arc<Hub>,
    handle: tokio::runtime::Handle,
    info: RunInfo,
    file: ExperimentFile,
    ranges: Vec<ParamRange>,
    objective: Objective,
    /// The cheapest particle so far: its cost and its run's summary.
    best: Option<(f64, Summary)>,
}

impl HubEvaluator {
    /// One particle run, on this blocking thread.
    fn particle(&mut self, exp: Experiment) -> Result<live::Outcome, crate::BridgeError> {
        let run = {
            let mut st = self.hub.lock();
            let r = st.next_run;
            st.next_run = st.next_run.wrapping_add(1).max(1);
            r
        };
        let hub = Arc::clone(&self.hub);
        let info = self.info.clone();
        self.handle
            .block_on(async move { hub.run_one(run, info, exp).await })
            .ok_or_else(|| {
                crate::BridgeError::Other(format!("particle run {run} did not run on the stage"))
            })
    }
}

impl Evaluator for HubEvaluator {
    fn evaluate(&mut self, params: &[f64]) -> Result<f64, EvalError> {
        let exp = tune::apply(&self.file, &self.ranges, params)
            .and_then(Experiment::new)
            .map_err(|e| EvalError::Refused(e.to_string()))?;
        // A Stop or an EStop (both pause the queue) ends the tuning with the
        // best so far: no particle runs after it, and the one it cut short
        // has the failure cost; the swarm stops at the end of the iteration.
        let stopped = || EvalError::Refused("the tuning was stopped".into());
        if self.hub.lock().paused {
            return Err(stopped());
        }
        let out = self
            .particle(exp)
            .map_err(|e| EvalError::Fatal(e.one_line()))?;
        if self.hub.lock().paused {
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
                    self.info.run, t.k, t.reason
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

fn not_controller(seq: u32) -> ServerMsg {
    error(
        seq,
        ErrorCode::NotController,
        "",
        "only the controlling client may do that (TakeControl when it is free)",
    )
}

/// A client-chosen name made safe for one log line: control characters
/// escaped, cut at 64 characters.
fn printable(s: &str) -> String {
    s.chars().take(64).flat_map(char::escape_default).collect()
}
