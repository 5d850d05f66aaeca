//! The lab session as a state machine with no I/O and no clock of its own
//! (in the manner of quinn-proto): the one copy of the session's rules,
//! driven by `hw-bridge serve`'s hub (many WebSocket clients) and by the
//! board in controller mode (one page on WebUSB).
//!
//! It sits on [`protocol`](crate::protocol) (the messages it reads and
//! writes) and imports nothing else of core: what a queued job is (an
//! [`Experiment`](crate::experiment::Experiment), a tuning) is the host's
//! type `P`, validated by the host outside whatever lock guards the session.
//!
//! ## Inputs, each with the time now (µs, the host's clock)
//! - [`Session::connect`], [`Session::disconnect`]: a client's connection.
//! - [`Session::request`]: one decoded [`ClientMsg`] with its `seq`.
//! - [`Session::loaded`], [`Session::param_done`]: the end of work the
//!   session handed out ([`Output::Parse`], [`Output::SetParam`]).
//! - [`Session::run_event`]: what the run on the stage did ([`RunEvent`]).
//! - [`Session::tick`]: time passed (the watchdog); [`Session::shutdown`].
//!
//! ## Outputs ([`Session::poll`], in order)
//! Messages to one client or to every client that said Hello, work for the
//! host (parse a file, prepare a parameter change) and commands to the run
//! ([`RunCmd`]: start, stop, e-stop, the watchdog's trip).
//!
//! ## The rules
//! - `Hello` first, in the protocol's version; the first client to say it
//!   controls the stage, the others observe. Control passes on by
//!   `Release`, `TakeControl` when free, or the controller's disconnect;
//!   leaving control stops the run first. At most one client controls.
//! - Every request gets exactly one `Ack` or `Error` with its seq, after
//!   the state messages it caused.
//! - The queue: any client may `Load` or `Tune`; the session reserves the
//!   file's memory before the host parses it, and refuses past
//!   [`Config::max_queue_bytes`] in all or [`Config::max_client_bytes`] for
//!   one client (`Busy`). `Cancel`: its owner or the controller.
//! - Only the controller's `Start` moves the stage: it arms the runs
//!   waiting at that moment, which then run in order; a run queued later
//!   waits for the next `Start`. `Stop` (controller), `EStop` (anyone), a
//!   trip, a failed start and leaving control disarm the queue.
//! - A run is commanded from the moment the session hands out its
//!   [`RunCmd::Start`], before the host has built it: `Stop` and `EStop`
//!   reach a run that is still starting (the host keeps their flags from
//!   that moment, and its loop reads them before its first sample).
//! - The watchdog: while a run is live, the controller must be heard at
//!   least every [`Config::watchdog_us`]; at a tick past it, the session
//!   commands [`RunCmd::Watchdog`]. It counts from the run's first sample.
//! - Shutdown: no new jobs; the run is stopped (ramp, park); its end goes
//!   to every client as usual, so every client that saw it start sees how
//!   it ended.

mod watchdog;

pub use watchdog::Watchdog;

use alloc::collections::{BTreeMap, VecDeque};
use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;

use crate::protocol::lab::{self, ClientMsg, ErrorCode, Role, RunInfo, ServerMsg, StageFacts};

/// A client's id, chosen by the host (unique for the host's lifetime).
pub type ClientId = u32;

/// The session's fixed settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// What the host calls itself in refusals (`bridge`, `board`).
    pub noun: &'static str,
    /// The backend `Welcome` names, e.g. `sim:ps1h80`.
    pub backend: String,
    /// The stage's limits, as `Welcome` gives them.
    pub stage: StageFacts,
    /// The largest frame the host accepts, bytes (`Welcome`).
    pub max_frame: u32,
    /// The controller's watchdog, µs (0: off). `Welcome` gives it in ms.
    pub watchdog_us: u64,
    /// The most runs waiting at once (at most [`lab::MAX_QUEUE`]).
    pub max_queue: usize,
    /// The most memory the waiting jobs and the files being read may take
    /// in all, bytes (as the host counts them: [`Admitted::bytes`]).
    pub max_queue_bytes: usize,
    /// The same for one client's jobs and files.
    pub max_client_bytes: usize,
    /// One host on a private link (a board's page): it always controls;
    /// `TakeControl` and `Release` answer `Role(Controller)` and change
    /// nothing; its disconnect empties the queue.
    pub one_host: bool,
}

/// A job the host validated ([`Session::loaded`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Admitted<P> {
    /// The host's job (an experiment, a tuning).
    pub job: P,
    /// The queue's label, e.g. `pid` or `pid (tune)`.
    pub controller_kind: String,
    /// Samples on the stage.
    pub samples: u64,
    /// Sample time, s.
    pub ts_s: f64,
    /// What the job takes in memory while it waits, bytes (the host's
    /// estimate; bounded by the config).
    pub bytes: usize,
}

/// A request whose reply waits for the host's work ([`Output::Parse`]).
pub type Ticket = u64;

/// What the run on the stage did.
#[derive(Clone, Debug, PartialEq)]
pub enum RunEvent {
    /// The run is built and its loop drives the stage (its first sample).
    Started {
        /// The run.
        run: u32,
        /// Its telemetry columns, for the `RunStarted` every client gets;
        /// `None`: a job whose parts announce themselves (a tuning's
        /// particle runs), no `RunStarted` of its own.
        columns: Option<Vec<String>>,
    },
    /// It could not start (the stage, the record): nothing moved.
    Failed {
        /// The run.
        run: u32,
        /// What every client is told (an `Error` push, seq 0).
        msg: ServerMsg,
    },
    /// The loop tripped (it ramps to safe and parks).
    Tripped {
        /// The run.
        run: u32,
        /// The sample.
        k: u64,
        /// The trip's code.
        code: u16,
        /// What happened.
        message: String,
    },
    /// A parameter change took effect.
    Param {
        /// The run.
        run: u32,
        /// The key.
        name: String,
        /// The value.
        value: f64,
        /// Changed live (false: the law was rebuilt).
        live: bool,
    },
    /// A push the job makes on its own (a tuning's progress, its particle
    /// runs' messages), sent to everyone.
    Push {
        /// The run (the job) it belongs to.
        run: u32,
        /// The message.
        msg: ServerMsg,
    },
    /// The run is over and the stage parked: what every client is told
    /// (its `Summary`, a tuning's `TuneResult`, or an `Error` push if it
    /// failed, which disarms the queue).
    Ended {
        /// The run.
        run: u32,
        /// The message.
        msg: ServerMsg,
    },
}

/// A command to the run on the stage.
#[derive(Clone, Debug, PartialEq)]
pub enum RunCmd<P> {
    /// Build and start this run (the session counts it as running from now).
    Start {
        /// Its queue entry.
        info: RunInfo,
        /// The host's job.
        job: P,
    },
    /// Stop it: ramp to safe at the slew limit, park.
    Stop {
        /// The run.
        run: u32,
    },
    /// Emergency stop: trip it at its next sample (or before its first).
    EStop {
        /// The run.
        run: u32,
    },
    /// The controller went silent: trip it (`Watchdog`).
    Watchdog {
        /// The run.
        run: u32,
    },
}

/// What the session asks of its host.
#[derive(Clone, Debug, PartialEq)]
pub enum Output<P> {
    /// A message for one client (a reply carries its request's seq).
    Send {
        /// The client.
        to: ClientId,
        /// The message.
        msg: ServerMsg,
    },
    /// A message for every client that said Hello ([`Session::joined`]).
    Broadcast(ServerMsg),
    /// Read this `Load` or `Tune` (outside any lock the session shares)
    /// and hand the result to [`Session::loaded`] with the ticket.
    Parse {
        /// The request's client.
        client: ClientId,
        /// The request's seq.
        seq: u32,
        /// Names the reservation.
        ticket: Ticket,
        /// The request, with its text.
        msg: ClientMsg,
    },
    /// Prepare this parameter change for run `run` and hand the result to
    /// [`Session::param_done`].
    SetParam {
        /// The request's client.
        client: ClientId,
        /// The request's seq.
        seq: u32,
        /// The run on the stage.
        run: u32,
        /// The key.
        name: String,
        /// The value.
        value: f64,
    },
    /// A command to the run.
    Run(RunCmd<P>),
}

/// A connected client.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
struct Client {
    hello: bool,
}

/// A job waiting in the queue.
#[derive(Clone, Debug, PartialEq)]
struct Entry<P> {
    info: RunInfo,
    job: P,
    bytes: usize,
}

/// Where the run on the stage is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Phase {
    /// [`RunCmd::Start`] went out; no first sample yet.
    Starting,
    /// It drives the stage.
    Live,
}

/// The run on the stage.
#[derive(Clone, Debug, PartialEq)]
struct Current {
    info: RunInfo,
    phase: Phase,
    /// A stop, e-stop or watchdog trip went out to it.
    stopping: bool,
}

/// A file being read: its reservation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
struct Reservation {
    client: ClientId,
    bytes: usize,
}

/// The session (see the module doc).
#[derive(Clone, Debug)]
pub struct Session<P> {
    cfg: Config,
    clients: BTreeMap<ClientId, Client>,
    /// Clients in order of their Hello: the first one takes control next.
    order: VecDeque<ClientId>,
    controller: Option<ClientId>,
    /// The controller's watchdog (fed by its every request).
    watchdog: Watchdog,
    queue: VecDeque<Entry<P>>,
    /// The first `armed` waiting runs were armed by the controller's Start.
    armed: usize,
    current: Option<Current>,
    reserved: BTreeMap<Ticket, Reservation>,
    next_ticket: Ticket,
    next_run: u32,
    shutting_down: bool,
    out: VecDeque<Output<P>>,
}

/// The session's state without its config (the same for every state of a
/// host) and without pending outputs: what a model checker tells states
/// apart by.
impl<P: core::hash::Hash> core::hash::Hash for Session<P> {
    fn hash<H: core::hash::Hasher>(&self, h: &mut H) {
        fn info<H: core::hash::Hasher>(i: &RunInfo, h: &mut H) {
            (
                i.run,
                i.owner,
                &i.controller_kind,
                i.samples,
                i.ts_s.to_bits(),
            )
                .hash(h);
        }
        self.clients.hash(h);
        self.order.hash(h);
        self.controller.hash(h);
        self.watchdog.hash(h);
        self.queue.len().hash(h);
        for e in &self.queue {
            info(&e.info, h);
            e.job.hash(h);
            e.bytes.hash(h);
        }
        self.armed.hash(h);
        if let Some(c) = &self.current {
            info(&c.info, h);
            (c.phase, c.stopping).hash(h);
        }
        self.reserved.hash(h);
        (self.next_ticket, self.next_run, self.shutting_down).hash(h);
    }
}

impl<P> Session<P> {
    /// A session with nobody connected and an empty queue.
    pub fn new(cfg: Config) -> Self {
        Self {
            watchdog: Watchdog::new(cfg.watchdog_us),
            cfg,
            clients: BTreeMap::new(),
            order: VecDeque::new(),
            controller: None,
            queue: VecDeque::new(),
            armed: 0,
            current: None,
            reserved: BTreeMap::new(),
            next_ticket: 1,
            next_run: 1,
            shutting_down: false,
            out: VecDeque::new(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The next output, in order; `None` when there is none.
    pub fn poll(&mut self) -> Option<Output<P>> {
        self.out.pop_front()
    }

    /// True if the client said Hello (it receives broadcasts).
    pub fn joined(&self, client: ClientId) -> bool {
        self.clients.get(&client).is_some_and(|c| c.hello)
    }

    /// The controlling client.
    pub fn controller(&self) -> Option<ClientId> {
        self.controller
    }

    /// The run on the stage and its phase.
    pub fn current(&self) -> Option<(&RunInfo, Phase)> {
        self.current.as_ref().map(|c| (&c.info, c.phase))
    }

    /// The runs waiting, in order, and how many of the first are armed.
    pub fn waiting(&self) -> (impl Iterator<Item = &RunInfo>, usize) {
        (self.queue.iter().map(|e| &e.info), self.armed)
    }

    /// Memory of the waiting jobs and the files being read, bytes: in all,
    /// and of `client`.
    pub fn queue_bytes(&self, client: Option<ClientId>) -> usize {
        let queued = self
            .queue
            .iter()
            .filter(|e| client.is_none_or(|c| e.info.owner == c))
            .map(|e| e.bytes);
        let reading = self
            .reserved
            .values()
            .filter(|r| client.is_none_or(|c| r.client == c))
            .map(|r| r.bytes);
        queued.chain(reading).sum()
    }

    /// True while no run is on the stage (starting or live).
    pub fn idle(&self) -> bool {
        self.current.is_none()
    }

    /// A fresh run id (a tuning's particle runs).
    pub fn allocate_run(&mut self) -> u32 {
        let r = self.next_run;
        self.next_run = self.next_run.wrapping_add(1).max(1);
        r
    }

    // ------------------------------------------------------------ inputs

    /// A client connected (it must say Hello before anything else).
    pub fn connect(&mut self, _now_us: u64, client: ClientId) {
        self.clients.insert(client, Client { hello: false });
    }

    /// A client's connection ended: if it controlled the stage, the run
    /// stops first and control passes on. Its queued runs stay; the files
    /// it was sending are dropped when read.
    pub fn disconnect(&mut self, now_us: u64, client: ClientId) {
        self.leave_control(now_us, client, false);
        self.order.retain(|&c| c != client);
        self.clients.remove(&client);
        if self.cfg.one_host {
            // Nobody is left to run the queue: it empties.
            self.queue.clear();
            self.armed = 0;
            self.broadcast_queue();
        }
    }

    /// The host's own emergency stop (a fault, a reset coming): the queue
    /// disarms and the run on the stage trips.
    pub fn halt(&mut self, _now_us: u64) {
        self.armed = 0;
        self.command_current(|run| RunCmd::EStop { run });
    }

    /// One request of `client`. Its reply is among the outputs, or comes
    /// after [`Session::loaded`] / [`Session::param_done`].
    pub fn request(&mut self, now_us: u64, client: ClientId, seq: u32, msg: ClientMsg) {
        let Some(c) = self.clients.get(&client) else {
            return;
        };
        let hello = c.hello;
        // Every frame of the controller feeds its watchdog.
        if self.controller == Some(client) {
            self.watchdog.feed(now_us);
        }
        if !hello && !matches!(msg, ClientMsg::Hello { .. }) {
            return self.reply_err(client, seq, ErrorCode::OutOfOrder, "say Hello first");
        }
        let is_controller = self.controller == Some(client);
        match msg {
            ClientMsg::Hello { version, .. } => self.hello(now_us, client, seq, hello, version),
            ClientMsg::Load { ref text } | ClientMsg::Tune { ref text, .. } => {
                let bytes = text.len();
                if let Err(m) = self.admit(client, bytes) {
                    return self.reply_err(client, seq, ErrorCode::Busy, &m);
                }
                let ticket = self.next_ticket;
                self.next_ticket += 1;
                self.reserved.insert(ticket, Reservation { client, bytes });
                self.out.push_back(Output::Parse {
                    client,
                    seq,
                    ticket,
                    msg,
                });
            }
            ClientMsg::Start => {
                if !is_controller {
                    return self.not_controller(client, seq);
                }
                self.armed = self.queue.len();
                self.next(now_us);
                self.ack(client, seq);
            }
            ClientMsg::Stop => {
                if !is_controller {
                    return self.not_controller(client, seq);
                }
                self.armed = 0;
                self.command_current(|run| RunCmd::Stop { run });
                self.ack(client, seq);
            }
            ClientMsg::EStop => {
                // Any client, controller or not: a class shares one stage.
                self.armed = 0;
                self.command_current(|run| RunCmd::EStop { run });
                self.ack(client, seq);
            }
            ClientMsg::SetParam { name, value } => {
                if !is_controller {
                    return self.not_controller(client, seq);
                }
                match &self.current {
                    Some(cur) if cur.phase == Phase::Live && !cur.stopping => {
                        let run = cur.info.run;
                        self.out.push_back(Output::SetParam {
                            client,
                            seq,
                            run,
                            name,
                            value,
                        });
                    }
                    _ => self.reply_err(client, seq, ErrorCode::NotFound, "no run on the stage"),
                }
            }
            ClientMsg::TakeControl => {
                if self.cfg.one_host || is_controller {
                    if self.cfg.one_host {
                        self.role(client, Role::Controller);
                    }
                    return self.ack(client, seq);
                }
                if self.controller.is_some() {
                    return self.reply_err(
                        client,
                        seq,
                        ErrorCode::Busy,
                        "another client controls the stage: it must release it first",
                    );
                }
                self.order.retain(|&c| c != client);
                self.order.push_front(client);
                self.hand_over(now_us);
                self.ack(client, seq);
            }
            ClientMsg::Release => {
                if !is_controller {
                    return self.not_controller(client, seq);
                }
                if self.cfg.one_host {
                    self.role(client, Role::Controller);
                } else {
                    self.leave_control(now_us, client, true);
                }
                self.ack(client, seq);
            }
            ClientMsg::Heartbeat => self.ack(client, seq),
            ClientMsg::QueueStatus => {
                let q = self.queue_msg();
                self.send(client, q);
                self.ack(client, seq);
            }
            ClientMsg::Cancel { run } => {
                let Some(i) = self.queue.iter().position(|e| e.info.run == run) else {
                    return self.reply_err(
                        client,
                        seq,
                        ErrorCode::NotFound,
                        &format!("run {run} is not queued"),
                    );
                };
                if self.queue[i].info.owner != client && !is_controller {
                    return self.reply_err(
                        client,
                        seq,
                        ErrorCode::NotController,
                        "only its owner or the controlling client may cancel a run",
                    );
                }
                self.queue.remove(i);
                if i < self.armed {
                    self.armed -= 1;
                }
                self.broadcast_queue();
                self.ack(client, seq);
            }
        }
    }

    /// The host read the file of ticket `ticket` (request `seq` of
    /// `client`): `Ok` queues it, `Err` is the refusal to send (an
    /// `Error` with the request's seq).
    pub fn loaded(
        &mut self,
        _now_us: u64,
        client: ClientId,
        seq: u32,
        ticket: Ticket,
        result: Result<Admitted<P>, ServerMsg>,
    ) {
        let Some(res) = self.reserved.remove(&ticket) else {
            return;
        };
        if !self.clients.contains_key(&client) || res.client != client {
            // The client is gone: nobody to answer, nothing queued for it.
            return;
        }
        let a = match result {
            Ok(a) => a,
            Err(m) => return self.send(client, m),
        };
        if let Err(m) = self.admit(client, a.bytes) {
            return self.reply_err(client, seq, ErrorCode::Busy, &m);
        }
        let run = self.allocate_run();
        let info = RunInfo {
            run,
            owner: client,
            controller_kind: a.controller_kind,
            samples: a.samples,
            ts_s: a.ts_s,
        };
        self.queue.push_back(Entry {
            info,
            job: a.job,
            bytes: a.bytes,
        });
        self.broadcast_queue();
        self.ack(client, seq);
    }

    /// The host prepared the parameter change of request `seq`: `Ok` acks
    /// it (its `ParamSet` follows as a [`RunEvent::Param`] or came before),
    /// `Err` is the refusal to send.
    pub fn param_done(
        &mut self,
        _now_us: u64,
        client: ClientId,
        seq: u32,
        result: Result<(), ServerMsg>,
    ) {
        if !self.clients.contains_key(&client) {
            return;
        }
        match result {
            Ok(()) => self.ack(client, seq),
            Err(m) => self.send(client, m),
        }
    }

    /// What the run did.
    pub fn run_event(&mut self, now_us: u64, ev: RunEvent) {
        let cur_run = self.current.as_ref().map(|c| c.info.run);
        match ev {
            RunEvent::Started { run, columns } => {
                let Some(cur) = self.current.as_mut().filter(|c| c.info.run == run) else {
                    return;
                };
                cur.phase = Phase::Live;
                let info = cur.info.clone();
                // The watchdog watches from the first sample.
                self.watchdog.feed(now_us);
                if let Some(columns) = columns {
                    self.out.push_back(Output::Broadcast(ServerMsg::RunStarted {
                        run,
                        samples: info.samples,
                        ts_s: info.ts_s,
                        columns,
                    }));
                }
                self.broadcast_queue();
                // Started with nobody controlling (the controller left
                // meanwhile; its Stop went out already): nothing to add.
            }
            RunEvent::Failed { run, msg } => {
                if cur_run != Some(run) {
                    return;
                }
                self.current = None;
                self.armed = 0;
                self.out.push_back(Output::Broadcast(msg));
                self.broadcast_queue();
            }
            RunEvent::Tripped {
                run,
                k,
                code,
                message,
            } => {
                if cur_run == Some(run) {
                    self.armed = 0;
                }
                self.out.push_back(Output::Broadcast(ServerMsg::Trip {
                    run,
                    k,
                    reason: code,
                    message,
                }));
            }
            RunEvent::Param {
                run,
                name,
                value,
                live,
            } => self.out.push_back(Output::Broadcast(ServerMsg::ParamSet {
                run,
                name,
                value,
                live,
            })),
            RunEvent::Push { msg, .. } => self.out.push_back(Output::Broadcast(msg)),
            RunEvent::Ended { run, msg } => {
                if cur_run != Some(run) {
                    return;
                }
                self.current = None;
                if matches!(msg, ServerMsg::Error { .. }) {
                    self.armed = 0;
                }
                self.out.push_back(Output::Broadcast(msg));
                self.broadcast_queue();
                self.next(now_us);
            }
        }
    }

    /// Time passed: the controller's watchdog.
    pub fn tick(&mut self, now_us: u64) {
        let Some(cur) = &self.current else {
            return;
        };
        if cur.phase == Phase::Live && !cur.stopping && self.watchdog.expired(now_us) {
            self.command_current(|run| RunCmd::Watchdog { run });
        }
    }

    /// The host is going away: no new jobs, the queue disarmed, the run
    /// stopped (ramp, park); its end reaches every client as usual.
    pub fn shutdown(&mut self, _now_us: u64) {
        self.shutting_down = true;
        self.armed = 0;
        self.command_current(|run| RunCmd::Stop { run });
    }

    // ------------------------------------------------------------ internals

    fn hello(&mut self, now_us: u64, client: ClientId, seq: u32, said: bool, version: u16) {
        if said {
            return self.reply_err(client, seq, ErrorCode::OutOfOrder, "Hello was said already");
        }
        if version != lab::VERSION {
            let m = format!(
                "this {} speaks protocol version {}, the client {version}",
                self.cfg.noun,
                lab::VERSION
            );
            return self.reply_err(client, seq, ErrorCode::BadVersion, &m);
        }
        if let Some(c) = self.clients.get_mut(&client) {
            c.hello = true;
        }
        self.order.push_back(client);
        let role = if self.controller.is_none() {
            self.controller = Some(client);
            self.watchdog.feed(now_us);
            Role::Controller
        } else {
            Role::Observer
        };
        let welcome = ServerMsg::Welcome {
            version: lab::VERSION,
            client,
            role,
            backend: self.cfg.backend.clone(),
            stage: self.cfg.stage,
            watchdog_ms: u32::try_from(self.cfg.watchdog_us / 1000).unwrap_or(u32::MAX),
            max_frame: self.cfg.max_frame,
        };
        self.send(client, welcome);
        let q = self.queue_msg();
        self.send(client, q);
        self.ack(client, seq);
    }

    /// Room for `bytes` more of `client`'s: Err is the refusal's message.
    fn admit(&self, client: ClientId, bytes: usize) -> Result<(), String> {
        if self.shutting_down {
            return Err(format!("the {} is shutting down", self.cfg.noun));
        }
        if self.queue.len() + self.reserved.len() >= self.cfg.max_queue {
            return Err("the queue is full".into());
        }
        let mib = |b: usize| b as f64 / (1024.0 * 1024.0);
        let mine = self.queue_bytes(Some(client));
        if mine.saturating_add(bytes) > self.cfg.max_client_bytes {
            return Err(format!(
                "this client's jobs would take {:.1} MiB, more than {:.1} MiB: wait for its \
                 runs or cancel some",
                mib(mine.saturating_add(bytes)),
                mib(self.cfg.max_client_bytes)
            ));
        }
        let all = self.queue_bytes(None);
        if all.saturating_add(bytes) > self.cfg.max_queue_bytes {
            return Err(format!(
                "the queue would take {:.1} MiB, more than {:.1} MiB: wait for runs to finish",
                mib(all.saturating_add(bytes)),
                mib(self.cfg.max_queue_bytes)
            ));
        }
        Ok(())
    }

    /// Starts the next armed run if the stage is free and controlled.
    fn next(&mut self, _now_us: u64) {
        if self.current.is_some()
            || self.armed == 0
            || self.controller.is_none()
            || self.shutting_down
        {
            return;
        }
        let Some(e) = self.queue.pop_front() else {
            self.armed = 0;
            return;
        };
        self.armed -= 1;
        self.current = Some(Current {
            info: e.info.clone(),
            phase: Phase::Starting,
            stopping: false,
        });
        self.out.push_back(Output::Run(RunCmd::Start {
            info: e.info,
            job: e.job,
        }));
    }

    /// Sends `cmd` to the run on the stage, starting or live.
    fn command_current(&mut self, cmd: impl FnOnce(u32) -> RunCmd<P>) {
        if let Some(cur) = &mut self.current {
            cur.stopping = true;
            let run = cur.info.run;
            self.out.push_back(Output::Run(cmd(run)));
        }
    }

    /// Gives control to the first client in order, if nobody has it.
    fn hand_over(&mut self, now_us: u64) {
        if self.controller.is_some() {
            return;
        }
        if let Some(&next) = self.order.front() {
            self.controller = Some(next);
            self.watchdog.feed(now_us);
            self.role(next, Role::Controller);
        }
    }

    /// The controller leaves control (`released`: it stays connected):
    /// the run stops first, the queue disarms, control passes on.
    fn leave_control(&mut self, now_us: u64, client: ClientId, released: bool) {
        if self.controller != Some(client) {
            return;
        }
        self.command_current(|run| RunCmd::Stop { run });
        self.armed = 0;
        self.controller = None;
        self.order.retain(|&c| c != client);
        if released {
            // Back of the line: it may take control again later.
            self.order.push_back(client);
            self.role(client, Role::Observer);
        }
        self.hand_over(now_us);
    }

    fn queue_msg(&self) -> ServerMsg {
        ServerMsg::Queue {
            running: self.current.as_ref().map(|c| c.info.clone()),
            waiting: self.queue.iter().map(|e| e.info.clone()).collect(),
        }
    }

    fn broadcast_queue(&mut self) {
        let q = self.queue_msg();
        self.out.push_back(Output::Broadcast(q));
    }

    fn send(&mut self, to: ClientId, msg: ServerMsg) {
        self.out.push_back(Output::Send { to, msg });
    }

    fn role(&mut self, to: ClientId, role: Role) {
        self.send(to, ServerMsg::Role { role });
    }

    fn ack(&mut self, to: ClientId, seq: u32) {
        self.send(to, ServerMsg::Ack { seq });
    }

    fn reply_err(&mut self, to: ClientId, seq: u32, code: ErrorCode, message: &str) {
        self.send(to, lab::error(seq, code, "", message));
    }

    fn not_controller(&mut self, to: ClientId, seq: u32) {
        self.reply_err(
            to,
            seq,
            ErrorCode::NotController,
            "only the controlling client may do that (TakeControl when it is free)",
        );
    }
}
