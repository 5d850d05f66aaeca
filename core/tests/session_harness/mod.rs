//! A world around core's lab session for the model checker and the
//! property test: three clients, the host's work (parsing, parameter
//! changes), a run executor that keeps the host's contract, and ghost
//! state that states the session's invariants over what it did.
//!
//! The executor's contract (what the bridge and the board do): a run
//! samples (moves the stage) only after its `Start` command, after it
//! reported `Started`, and never after a `Stop`, `EStop` or `Watchdog`
//! command reached it. What is checked is the session: that it sends those
//! commands to every run they concern, starts only runs the controller's
//! Start armed, and so on.

#![allow(dead_code, clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::hash::{Hash, Hasher};

use piezolab_core::protocol::lab::{ClientMsg, Role, ServerMsg, StageFacts, VERSION};
use piezolab_core::session::{Admitted, Config, Output, RunCmd, RunEvent, Session, Ticket};

/// Clients 1..=CLIENTS.
pub const CLIENTS: u32 = 3;
/// The watchdog, µs.
pub const WATCHDOG_US: u64 = 2;
/// Bytes of one loaded file (each job holds as many).
pub const FILE_BYTES: usize = 10;

/// The session under test: small bounds, so they are reached.
pub fn config() -> Config {
    Config {
        noun: "bridge",
        backend: "sim".into(),
        stage: StageFacts {
            limits: piezolab_core::stage::StageLimits {
                u_min_v: 0.0,
                u_max_v: 100.0,
                u_safe_v: 0.0,
                slew_v_per_s: 1e3,
                y_min_um: -1.0,
                y_max_um: 100.0,
            },
            min_ts_s: 0.0,
        },
        max_frame: 1 << 20,
        watchdog_us: WATCHDOG_US,
        max_queue: 4,
        max_queue_bytes: 3 * FILE_BYTES,
        max_client_bytes: 2 * FILE_BYTES,
        one_host: false,
    }
}

/// A request kind a client can send.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Req {
    Hello,
    Load,
    Start,
    Stop,
    EStop,
    SetParam,
    TakeControl,
    Release,
    Heartbeat,
    /// Cancel the first waiting run.
    Cancel,
}

pub const REQS: [Req; 10] = [
    Req::Hello,
    Req::Load,
    Req::Start,
    Req::Stop,
    Req::EStop,
    Req::SetParam,
    Req::TakeControl,
    Req::Release,
    Req::Heartbeat,
    Req::Cancel,
];

/// One step of the world.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Act {
    Connect(u32),
    Disconnect(u32),
    Request(u32, Req),
    /// The host finished parsing the oldest file of this ticket (ok or refused).
    Parsed(Ticket, bool),
    /// The host prepared the parameter change of this seq (ok or refused).
    Param(u32, bool),
    /// The executor built the run: its first sample.
    Started(u32),
    /// The run could not start.
    Failed(u32),
    /// The run moves the stage one more sample.
    Sample(u32),
    /// The run tripped.
    Trip(u32),
    /// The run ended (done, or parked after a stop).
    End(u32),
    /// Time passes one µs and the session ticks.
    Tick,
    /// SIGTERM.
    Shutdown,
}

/// The executor's view of a run.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub struct Exec {
    pub started: bool,
    /// A Stop, EStop or Watchdog command reached it.
    pub halted: bool,
    /// An acked Stop or EStop was made while it was on the stage.
    pub must_halt: bool,
    pub ended: bool,
    pub started_at: u64,
}

/// The world: the session, the host's outstanding work, the executor and
/// the ghost state.
#[derive(Clone)]
pub struct World {
    pub s: Session<u32>,
    pub now: u64,
    pub connected: [bool; CLIENTS as usize + 1],
    pub gone: [bool; CLIENTS as usize + 1],
    pub next_seq: u32,
    /// Requests without a reply: seq → client.
    pub outstanding: BTreeMap<u32, u32>,
    /// Files being parsed: ticket → (client, seq).
    pub parsing: BTreeMap<Ticket, (u32, u32)>,
    /// Parameter changes being prepared: seq → client.
    pub params: BTreeMap<u32, u32>,
    /// Runs the executor was told to start.
    pub runs: BTreeMap<u32, Exec>,
    /// Who believes it controls (from Welcome and Role).
    pub believes: BTreeSet<u32>,
    /// Runs armed by the controller's last acked Start (ids waiting then).
    pub authorized: BTreeSet<u32>,
    /// An EStop was acked and no Start since: nothing may sample.
    pub estop_latch: bool,
    /// When the controller was last heard or took control.
    pub heard: u64,
    /// Which runs each client saw start, and which it saw end.
    pub saw_start: BTreeMap<u32, BTreeSet<u32>>,
    pub saw_end: BTreeMap<u32, BTreeSet<u32>>,
    pub shut: bool,
    /// Broken invariants, by name (empty: all hold).
    pub broken: Vec<&'static str>,
    /// Steps taken.
    pub steps: u64,
}

impl Default for World {
    fn default() -> Self {
        Self::new()
    }
}

impl fmt::Debug for World {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // The steps count is not state.
        write!(
            f,
            "{:?} now={} conn={:?} gone={:?} seq={} out={:?} parsing={:?} params={:?} runs={:?} \
             believes={:?} auth={:?} latch={} heard={} start={:?} end={:?} shut={} broken={:?}",
            self.s,
            self.now,
            self.connected,
            self.gone,
            self.next_seq,
            self.outstanding,
            self.parsing,
            self.params,
            self.runs,
            self.believes,
            self.authorized,
            self.estop_latch,
            self.heard,
            self.saw_start,
            self.saw_end,
            self.shut,
            self.broken
        )
    }
}

impl Hash for World {
    fn hash<H: Hasher>(&self, h: &mut H) {
        // Everything but the step count.
        self.s.hash(h);
        (self.now, self.connected, self.gone, self.next_seq).hash(h);
        (&self.outstanding, &self.parsing, &self.params, &self.runs).hash(h);
        (
            &self.believes,
            &self.authorized,
            self.estop_latch,
            self.heard,
        )
            .hash(h);
        (&self.saw_start, &self.saw_end, self.shut, &self.broken).hash(h);
    }
}

impl PartialEq for World {
    fn eq(&self, o: &Self) -> bool {
        let f = |w: &World| {
            let mut h = std::collections::hash_map::DefaultHasher::new();
            w.hash(&mut h);
            h.finish()
        };
        f(self) == f(o)
    }
}

impl Eq for World {}

impl World {
    pub fn new() -> Self {
        Self {
            s: Session::new(config()),
            now: 0,
            connected: [false; CLIENTS as usize + 1],
            gone: [false; CLIENTS as usize + 1],
            next_seq: 1,
            outstanding: BTreeMap::new(),
            parsing: BTreeMap::new(),
            params: BTreeMap::new(),
            runs: BTreeMap::new(),
            believes: BTreeSet::new(),
            authorized: BTreeSet::new(),
            estop_latch: false,
            heard: 0,
            saw_start: BTreeMap::new(),
            saw_end: BTreeMap::new(),
            shut: false,
            broken: Vec::new(),
            steps: 0,
        }
    }

    /// Every action possible now.
    pub fn actions(&self, out: &mut Vec<Act>) {
        for c in 1..=CLIENTS {
            let i = c as usize;
            if !self.connected[i] && !self.gone[i] {
                out.push(Act::Connect(c));
            }
            if self.connected[i] {
                out.push(Act::Disconnect(c));
                for r in REQS {
                    out.push(Act::Request(c, r));
                }
            }
        }
        for &t in self.parsing.keys() {
            out.push(Act::Parsed(t, true));
            out.push(Act::Parsed(t, false));
        }
        for &seq in self.params.keys() {
            out.push(Act::Param(seq, true));
            out.push(Act::Param(seq, false));
        }
        for (&run, e) in &self.runs {
            if e.ended {
                continue;
            }
            if !e.started {
                out.push(Act::Started(run));
                out.push(Act::Failed(run));
            } else {
                if !e.halted {
                    out.push(Act::Sample(run));
                    out.push(Act::Trip(run));
                }
                out.push(Act::End(run));
            }
        }
        out.push(Act::Tick);
        if !self.shut {
            out.push(Act::Shutdown);
        }
    }

    fn check(&mut self, ok: bool, what: &'static str) {
        if !ok && !self.broken.contains(&what) {
            self.broken.push(what);
        }
    }

    /// Takes one step; the invariants are checked after it.
    pub fn step(&mut self, a: &Act) {
        self.steps += 1;
        let now = self.now;
        match *a {
            Act::Connect(c) => {
                self.connected[c as usize] = true;
                self.s.connect(now, c);
            }
            Act::Disconnect(c) => {
                self.connected[c as usize] = false;
                self.gone[c as usize] = true;
                self.believes.remove(&c);
                self.outstanding.retain(|_, cl| *cl != c);
                self.params.retain(|_, cl| *cl != c);
                if self.s.controller() == Some(c) {
                    self.authorized.clear();
                }
                self.s.disconnect(now, c);
            }
            Act::Request(c, r) => self.request(c, r),
            Act::Parsed(t, ok) => {
                let Some((c, seq)) = self.parsing.remove(&t) else {
                    return;
                };
                let result = if ok {
                    Ok(Admitted {
                        job: seq,
                        controller_kind: "pid".into(),
                        samples: 10,
                        ts_s: 1e-3,
                        bytes: FILE_BYTES,
                    })
                } else {
                    Err(piezolab_core::protocol::lab::error(
                        seq,
                        piezolab_core::protocol::lab::ErrorCode::Refused,
                        "controller.kp",
                        "refused",
                    ))
                };
                self.s.loaded(now, c, seq, t, result);
            }
            Act::Param(seq, ok) => {
                let Some(c) = self.params.remove(&seq) else {
                    return;
                };
                let result = if ok {
                    Ok(())
                } else {
                    Err(piezolab_core::protocol::lab::error(
                        seq,
                        piezolab_core::protocol::lab::ErrorCode::Refused,
                        "controller.kp",
                        "refused",
                    ))
                };
                self.s.param_done(now, c, seq, result);
            }
            Act::Started(run) => {
                if let Some(e) = self.runs.get_mut(&run) {
                    e.started = true;
                    e.started_at = now;
                }
                self.s.run_event(
                    now,
                    RunEvent::Started {
                        run,
                        columns: Some(vec!["y_um".into()]),
                    },
                );
            }
            Act::Failed(run) => {
                if let Some(e) = self.runs.get_mut(&run) {
                    e.ended = true;
                }
                self.authorized.clear();
                self.s.run_event(
                    now,
                    RunEvent::Failed {
                        run,
                        msg: piezolab_core::protocol::lab::error(
                            0,
                            piezolab_core::protocol::lab::ErrorCode::Internal,
                            "",
                            "no stage",
                        ),
                    },
                );
            }
            Act::Sample(run) => {
                let e = self.runs.get(&run).cloned().unwrap_or_default();
                self.check(!e.must_halt, "a stop or e-stop after a Start is never lost");
                self.check(
                    !self.estop_latch,
                    "no sample of any run follows an e-stop until a new Start",
                );
            }
            Act::Trip(run) => {
                if let Some(e) = self.runs.get_mut(&run) {
                    e.halted = true;
                }
                self.authorized.clear();
                self.s.run_event(
                    now,
                    RunEvent::Tripped {
                        run,
                        k: 1,
                        code: 3,
                        message: "travel".into(),
                    },
                );
            }
            Act::End(run) => {
                if let Some(e) = self.runs.get_mut(&run) {
                    e.ended = true;
                }
                self.s.run_event(
                    now,
                    RunEvent::Ended {
                        run,
                        msg: ServerMsg::Summary {
                            run,
                            json: "{}".into(),
                        },
                    },
                );
            }
            Act::Tick => {
                self.now += 1;
                self.s.tick(self.now);
            }
            Act::Shutdown => {
                self.shut = true;
                self.authorized.clear();
                self.s.shutdown(now);
            }
        }
        self.drain();
        self.invariants();
    }

    fn request(&mut self, c: u32, r: Req) {
        let seq = self.next_seq;
        self.next_seq += 1;
        let msg = match r {
            Req::Hello => ClientMsg::Hello {
                version: VERSION,
                name: "lab".into(),
            },
            Req::Load => ClientMsg::Load {
                text: "x".repeat(FILE_BYTES),
            },
            Req::Start => ClientMsg::Start,
            Req::Stop => ClientMsg::Stop,
            Req::EStop => ClientMsg::EStop,
            Req::SetParam => ClientMsg::SetParam {
                name: "kp".into(),
                value: 1.0,
            },
            Req::TakeControl => ClientMsg::TakeControl,
            Req::Release => ClientMsg::Release,
            Req::Heartbeat => ClientMsg::Heartbeat,
            Req::Cancel => {
                let (mut w, _) = self.s.waiting();
                ClientMsg::Cancel {
                    run: w.next().map_or(1, |i| i.run),
                }
            }
        };
        if self.s.controller() == Some(c) {
            self.heard = self.now;
        }
        // What is on the stage and what waits when the request arrives.
        let on_stage: Vec<u32> = self
            .runs
            .iter()
            .filter(|(_, e)| !e.ended)
            .map(|(r, _)| *r)
            .collect();
        let waiting: BTreeSet<u32> = self.s.waiting().0.map(|i| i.run).collect();
        let was_controller = self.s.controller() == Some(c);
        if r == Req::Start && was_controller {
            // Acked (a controller said Hello): it arms what waits now,
            // and may start the first at once.
            self.authorized = waiting;
            self.estop_latch = false;
        }
        self.outstanding.insert(seq, c);
        self.s.request(self.now, c, seq, msg);
        let acked = self.drain_reply(seq);
        if acked {
            match r {
                Req::Stop | Req::EStop => {
                    if r == Req::EStop {
                        self.estop_latch = true;
                    }
                    self.authorized.clear();
                    for run in on_stage {
                        if let Some(e) = self.runs.get_mut(&run) {
                            e.must_halt = true;
                        }
                    }
                }
                Req::Release => self.authorized.clear(),
                _ => {}
            }
        }
    }

    /// Drains the outputs; true if request `seq` was acked among them.
    fn drain_reply(&mut self, seq: u32) -> bool {
        let mut acked = false;
        while let Some(o) = self.s.poll() {
            if let Output::Send {
                msg: ServerMsg::Ack { seq: s },
                ..
            } = &o
                && *s == seq
            {
                acked = true;
            }
            self.output(o);
        }
        acked
    }

    fn drain(&mut self) {
        while let Some(o) = self.s.poll() {
            self.output(o);
        }
    }

    fn joined(&self) -> Vec<u32> {
        (1..=CLIENTS)
            .filter(|&c| self.connected[c as usize] && self.s.joined(c))
            .collect()
    }

    fn output(&mut self, o: Output<u32>) {
        match o {
            Output::Send { to, msg } => match &msg {
                ServerMsg::Ack { seq } | ServerMsg::Error { seq, .. } if *seq != 0 => {
                    let ok = self.outstanding.remove(seq) == Some(to);
                    self.check(ok, "every request gets exactly one reply");
                }
                ServerMsg::Welcome { role, .. } | ServerMsg::Role { role } => {
                    if *role == Role::Controller {
                        self.believes.insert(to);
                        self.heard = self.now;
                    } else {
                        self.believes.remove(&to);
                    }
                }
                _ => {}
            },
            Output::Broadcast(msg) => {
                let to = self.joined();
                match msg {
                    ServerMsg::RunStarted { run, .. } => {
                        for c in to {
                            self.saw_start.entry(c).or_default().insert(run);
                        }
                    }
                    ServerMsg::Summary { run, .. } | ServerMsg::TuneResult { run, .. } => {
                        for c in to {
                            self.saw_end.entry(c).or_default().insert(run);
                        }
                    }
                    ServerMsg::Error { seq, .. } => {
                        self.check(seq == 0, "a broadcast is never a reply");
                    }
                    _ => {}
                }
            }
            Output::Parse {
                client,
                seq,
                ticket,
                ..
            } => {
                self.parsing.insert(ticket, (client, seq));
            }
            Output::SetParam { client, seq, .. } => {
                self.params.insert(seq, client);
            }
            Output::Run(RunCmd::Start { info, .. }) => {
                let ok = self.authorized.remove(&info.run);
                self.check(ok, "only the controller's Start puts the stage in motion");
                self.check(
                    !self.runs.values().any(|e| !e.ended),
                    "one run on the stage at a time",
                );
                self.runs.insert(info.run, Exec::default());
            }
            Output::Run(
                RunCmd::Stop { run } | RunCmd::EStop { run } | RunCmd::Watchdog { run },
            ) => {
                if let Some(e) = self.runs.get_mut(&run) {
                    e.halted = true;
                }
            }
        }
    }

    fn invariants(&mut self) {
        self.check(self.believes.len() <= 1, "at most one controller");
        let agree = match self.s.controller() {
            Some(c) => self.believes.iter().all(|&b| b == c),
            None => self.believes.is_empty(),
        };
        self.check(agree, "the controller is who the session says");
        // Every request without a reply waits for the host's work.
        let waiting_work: BTreeSet<u32> = self
            .parsing
            .values()
            .map(|(_, s)| *s)
            .chain(self.params.keys().copied())
            .collect();
        let ok = self.outstanding.keys().all(|s| waiting_work.contains(s));
        self.check(ok, "every request gets exactly one reply");
        let cfg = config();
        self.check(
            self.s.queue_bytes(None) <= cfg.max_queue_bytes,
            "queue memory under its bound",
        );
        for c in 1..=CLIENTS {
            self.check(
                self.s.queue_bytes(Some(c)) <= cfg.max_client_bytes,
                "queue memory under its bound",
            );
        }
        // A silent controller: a live run not halted at a tick past the limit.
        let heard = self.heard;
        let now = self.now;
        let silent = self.runs.values().any(|e| {
            e.started
                && !e.halted
                && !e.ended
                && now.saturating_sub(heard.max(e.started_at)) >= WATCHDOG_US
        });
        self.check(!silent, "a silent controller always trips within its limit");
        // Every client that saw a run start and is still here saw it end.
        let ended: BTreeSet<u32> = self
            .runs
            .iter()
            .filter(|(_, e)| e.ended)
            .map(|(r, _)| *r)
            .collect();
        for c in self.joined() {
            let start = self.saw_start.get(&c).cloned().unwrap_or_default();
            let end = self.saw_end.get(&c).cloned().unwrap_or_default();
            let ok = start
                .iter()
                .filter(|r| ended.contains(r))
                .all(|r| end.contains(r));
            self.check(ok, "every client that saw a run start sees how it ended");
        }
    }
}
