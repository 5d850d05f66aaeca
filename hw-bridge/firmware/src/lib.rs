//! # piezolab-firmware
//!
//! The board firmware without its hardware: everything a microcontroller
//! between the piezo amplifier and the displacement sensor does that does
//! not touch a register. The thesis's future work (b), "implement the
//! developed control methods on an embedded system", with the very core the
//! lab runs in the browser. The glue (`hw-bridge/firmware-stm32`, a
//! NUCLEO-H743ZI2) is thin: converters behind core's [`Stage`] trait, a
//! timer interrupt, USB, the hardware watchdog. The same library, compiled
//! to wasm, is the device side of the lab's WebUSB test double.
//!
//! ## Two modes, one stage
//! - **Controller mode** (the WebUSB vendor interface): the board speaks
//!   the lab protocol of `hw-bridge serve` (core's `protocol::lab`, framed
//!   for a byte stream by `protocol::stream`): the page loads an
//!   experiment file, starts and stops it and watches the telemetry, and
//!   the board runs the law itself, one sample per tick of its own clock,
//!   through core's [`ClosedLoop`] with its safety guard: the same steps,
//!   bit for bit, as every other host.
//! - **DAQ mode** (the CDC-ACM interface): the board is the serial device
//!   of `hw-bridge --backend serial:PATH`, core's device protocol, run by
//!   [`piezolab_device_side::DeviceSide`].
//!
//! One stage, so one mode at a time: the stage passes from one to the other
//! only when its holder is idle and parked (DAQ mode: not driving, not
//! streaming, not ramping; controller mode: no run). A request of the other
//! mode meanwhile is refused as busy, by code, never half-done.
//!
//! ## Interrupt and thread mode
//! [`Board::tick`] is the sample clock (the highest-priority interrupt):
//! one sample, no allocation, bounded time. Everything else runs in thread
//! mode: [`Board::lab_receive`], [`Board::daq_receive`] and
//! [`Board::poll`] are cheap and can hold the lock the interrupt shares;
//! the heavy work (parsing an experiment file, designing a law, writing a
//! summary as JSON) comes out of [`Board::poll`] as a [`Job`] that the
//! glue runs outside that lock and hands back with [`Board::complete`],
//! so the clock never waits for it. [`Board::service`] does all three in a
//! row, for callers with no interrupt (tests, the wasm double).
//!
//! ## Safety, on the board, whatever the host sends
//! - Controller mode: core's [`Guard`](piezolab_core::safety::Guard) clamps
//!   and slew-limits every output and trips on travel or a non-finite
//!   reading; after every run, stop or trip the output ramps to the stage's
//!   safe value at the slew limit. The host watchdog: a run whose host has
//!   been silent for [`WATCHDOG_MS`] trips (`Watchdog`), as does
//!   [`Board::lab_closed`] (the cable is gone). `EStop` trips at the next
//!   sample.
//! - DAQ mode: the device's own duties (PROTOCOL.md: clamp, slew, travel,
//!   its watchdog, ramps).
//! - The firmware itself hanging: [`Board::healthy`] tells the glue
//!   whether the clock still ticks; the glue feeds the hardware watchdog
//!   only while it does, and a reset leaves the output at its safe value.
#![no_std]
#![deny(clippy::unwrap_used)]

extern crate alloc;

pub mod jitter;
pub mod telemetry;

use alloc::boxed::Box;
use alloc::collections::VecDeque;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

use piezolab_core::error::ConfigError;
use piezolab_core::experiment::{Experiment, ExperimentFile};
use piezolab_core::params::Value;
use piezolab_core::protocol::device::{Caps, HostMsg};
use piezolab_core::protocol::lab::{
    self, ClientMsg, ErrorCode, RunInfo, ServerMsg, StageFacts, error,
};
use piezolab_core::protocol::stream::{self, StreamDecoder};
use piezolab_core::runner::{Applied, ClosedLoop, MeasuredLoop, ParamChange, State, prepare_param};
use piezolab_core::safety::TripReason;
use piezolab_core::session::{self, Admitted, Output, RunCmd, RunEvent, Session, Ticket, Watchdog};
use piezolab_core::stage::{self, Stage};
use piezolab_device_side::DeviceSide;

use jitter::Jitter;
use telemetry::Ring;

/// The board's USB vendor id: pid.codes, the open-hardware vendor id
/// (its product ids are given to open projects).
pub const USB_VID: u16 = 0x1209;

/// The class code of the board's WebUSB interface (vendor-specific): the
/// lab asks the browser for devices of [`USB_VID`] with such an interface.
pub const VENDOR_CLASS: u8 = 0xFF;

/// The host watchdog of controller mode: a run whose host has said nothing
/// (the lab sends a heartbeat every 100 ms) for this long trips, ms. As
/// `hw-bridge serve`'s default.
pub const WATCHDOG_MS: u32 = 500;

/// The largest lab frame the board takes (a `Load`'s experiment file with
/// its inline reference, say), bytes: what 1 MB of RAM can spare.
pub const MAX_FRAME: usize = 64 * 1024;

/// Bytes of framed lab frames the board holds for the link.
pub const LAB_TX_CAPACITY: usize = 48 * 1024;

/// Of those, what telemetry may fill: the rest stays for replies and the
/// summary, which are never crowded out by samples.
pub const TELEMETRY_TX_SHARE: usize = 32 * 1024;

/// Rows per `Telemetry` frame.
pub const ROWS_PER_FRAME: usize = 64;

/// Runs the board keeps waiting behind the one on the stage.
pub const MAX_WAITING: usize = 4;

/// The sample clock's period when nothing runs, ns: the watchdogs and the
/// DAQ device's ramps still need a clock.
pub const IDLE_TICK_NS: u32 = 1_000_000;

/// How often a run reports its timing, µs.
const TIMING_EVERY_US: u64 = 100_000;

/// What the board says of itself.
#[derive(Clone, Copy, Debug)]
pub struct BoardFacts {
    /// Its name in the lab (`Welcome.backend`), e.g. `board:nucleo-h743zi2`.
    pub name: &'static str,
    /// Its converters, as DAQ mode announces them (`HelloAck`).
    pub caps: Caps,
}

/// How the board reads an experiment file: core's
/// [`ExperimentFile::parse`] on the board; the lab's wasm passes its own
/// (one typed reader of the schema instead of two, the same errors).
pub type Parser = fn(&str) -> Result<ExperimentFile, ConfigError>;

/// A run waiting for the stage.
#[derive(Debug)]
struct Queued {
    info: RunInfo,
    exp: Experiment,
}

/// The run on the stage.
struct Live {
    info: RunInfo,
    exp: Experiment,
    lp: MeasuredLoop,
    ring: Ring,
    jitter: Jitter,
    /// Every sample of the experiment ran: the ramp to safe that follows
    /// is stepped on the closed loop alone (telemetry, not the digest or
    /// the metrics, as `hw-bridge` parks a finished run).
    ended: bool,
    trip_sent: bool,
    last_timing_us: u64,
    /// The last sample time the clock ticked at, µs.
    last_tick_us: u64,
}

/// A command that stops a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Halt {
    /// Ramp to safe and park.
    Stop,
    /// Trip: e-stop.
    EStop,
    /// Trip: the host's watchdog.
    Watchdog,
}

impl Halt {
    /// Applies it to a loop.
    fn apply(self, cl: &mut ClosedLoop) {
        match self {
            Self::Stop => cl.stop(),
            Self::EStop => cl.trip(TripReason::EStop),
            Self::Watchdog => cl.trip(TripReason::Watchdog),
        }
    }
}

/// Who holds the stage.
enum Holder {
    /// Nobody: it holds its last (safe) output.
    Idle(Box<dyn Stage>),
    /// DAQ mode.
    Daq(Box<DeviceSide<Box<dyn Stage>>>),
    /// Controller mode, a run.
    Run(Box<Live>),
    /// A [`Job`] has it (a run being built or summarised): no tick uses it.
    Lent,
}

/// Heavy work for thread mode, outside the lock the interrupt shares
/// ([`Board::poll`]); [`Job::run`] gives the [`Done`] to hand back.
pub struct Job(JobKind);

enum JobKind {
    Parse {
        seq: u32,
        ticket: Ticket,
        text: String,
        parse: Parser,
    },
    Build {
        queued: Box<Queued>,
        stage: Box<dyn Stage>,
        sim: bool,
    },
    Prepare {
        seq: u32,
        run: u32,
        exp: Box<Experiment>,
        info: stage::StageInfo,
        name: String,
        value: f64,
    },
    Summarise {
        live: Box<Live>,
    },
}

/// A finished [`Job`], for [`Board::complete`].
pub struct Done(DoneKind);

enum DoneKind {
    Parsed {
        seq: u32,
        ticket: Ticket,
        bytes: usize,
        result: Result<Box<Experiment>, ConfigError>,
    },
    Built {
        queued: Box<Queued>,
        result: Result<Box<Live>, (ConfigError, Box<dyn Stage>)>,
    },
    Prepared {
        seq: u32,
        run: u32,
        name: String,
        value: f64,
        /// The change, and the experiment with its new table (validated).
        result: Result<(ParamChange, Box<Experiment>), ConfigError>,
    },
    Summarised {
        run: u32,
        json: String,
        stage: Box<dyn Stage>,
    },
}

impl Job {
    /// Does the work (thread mode; may take milliseconds and allocate).
    pub fn run(self) -> Done {
        Done(match self.0 {
            JobKind::Parse {
                seq,
                ticket,
                text,
                parse,
            } => DoneKind::Parsed {
                seq,
                ticket,
                // The parsed experiment keeps about twice its text.
                bytes: text.len().saturating_mul(2),
                result: parse(&text).and_then(Experiment::new).map(Box::new),
            },
            JobKind::Build { queued, stage, sim } => {
                let result = build_live(&queued, stage, sim);
                DoneKind::Built { queued, result }
            }
            JobKind::Prepare {
                seq,
                run,
                exp,
                info,
                name,
                value,
            } => {
                // An integer parameter arrives as a whole f64: core's reader takes it.
                let mut exp = exp;
                let result =
                    prepare_param(&exp, &info, &name, Value::Float(value)).and_then(|change| {
                        exp.set_controller(change.table().clone())?;
                        Ok((change, exp))
                    });
                DoneKind::Prepared {
                    seq,
                    run,
                    name,
                    value,
                    result,
                }
            }
            JobKind::Summarise { live } => {
                let run = live.info.run;
                let timing = live.jitter.summary();
                let dropped = live.ring.dropped();
                let (out, stage) = live.lp.finish_with_stage();
                let mut summary = out.summary;
                summary.timing = Some(timing);
                if dropped > 0 {
                    summary.warnings.push(format!(
                        "the link did not take {dropped} rows of telemetry in time; the \
                         summary counts every sample"
                    ));
                }
                let json = serde_json::to_string(&summary)
                    .unwrap_or_else(|e| format!("{{\"error\":\"the summary: {e}\"}}"));
                DoneKind::Summarised { run, json, stage }
            }
        })
    }
}

/// The loop of a run on the board's stage (on a simulated board: on the
/// experiment's own simulated stage, as `hw-bridge --backend sim`).
fn build_live(
    q: &Queued,
    stage: Box<dyn Stage>,
    sim: bool,
) -> Result<Box<Live>, (ConfigError, Box<dyn Stage>)> {
    let stage = if sim { q.exp.sim_stage() } else { stage };
    let cl = ClosedLoop::try_new(&q.exp, stage)?;
    let cols = 4 + cl.signal_names().len();
    // Untraced: the board keeps no trace; the metrics and the digest stream.
    let lp = MeasuredLoop::untraced_from(cl, &q.exp);
    let period_us = (libm::round(q.exp.ts() * 1e6) as u64).max(1);
    Ok(Box::new(Live {
        info: q.info.clone(),
        exp: q.exp.clone(),
        lp,
        ring: Ring::new(cols),
        jitter: Jitter::new(period_us),
        ended: false,
        trip_sent: false,
        last_timing_us: 0,
        last_tick_us: 0,
    }))
}

/// The board: both modes over one stage (see the crate doc).
pub struct Board {
    facts: BoardFacts,
    info: stage::StageInfo,
    holder: Holder,
    /// Controller mode runs each experiment on its own simulated stage.
    sim: bool,
    parse: Parser,
    // ---- the lab link (controller mode)
    lab_rx: StreamDecoder,
    lab_tx: Vec<u8>,
    scratch: Vec<u8>,
    /// The lab session (core's, as `hw-bridge serve`'s): roles, the
    /// queue, Start / Stop / EStop, the watchdog, one reply per request.
    session: Session<Box<Experiment>>,
    /// The link's client (a new one after the link closes).
    client: u32,
    lab_heard_us: u64,
    lab_dropped: u64,
    /// Frames decoded but not handled yet (handled by `poll`).
    inbox: VecDeque<(u32, ClientMsg)>,
    /// Heavy work the session asked for, in order.
    jobs: VecDeque<JobKind>,
    /// A request whose [`Job`] is out: the next one waits for it.
    job_out: bool,
    // ---- the run the session started
    /// Commanded, waiting for the stage to be free (DAQ mode may hold it).
    pending: Option<Box<Queued>>,
    /// A stop or e-stop that came while the run was being built.
    halt: Option<Halt>,
    /// Reads DAQ frames while a run holds the stage (each answered `Nak(Busy)`).
    daq_rx_refusal: piezolab_core::protocol::device::FrameDecoder<HostMsg>,
    daq_tx: Vec<u8>,
    // ---- the clock
    last_tick_us: Option<u64>,
}

impl Board {
    /// A board whose converters are `stage` (holding its safe output).
    pub fn new(stage: Box<dyn Stage>, facts: BoardFacts) -> Self {
        Self::with_parser(stage, facts, false, ExperimentFile::parse)
    }

    /// A simulated board: each run of controller mode uses the
    /// experiment's own simulated stage (its `[stage]` section, built for
    /// its sample time), as `hw-bridge --backend sim` does; `stage` is what
    /// DAQ mode and the `Welcome` see. For the lab's WebUSB test double and
    /// the host tests; `parse` reads the experiment files.
    pub fn simulated(stage: Box<dyn Stage>, facts: BoardFacts, parse: Parser) -> Self {
        Self::with_parser(stage, facts, true, parse)
    }

    fn new_session(facts: &BoardFacts, info: &stage::StageInfo) -> Session<Box<Experiment>> {
        let mut s = Session::new(session::Config {
            noun: "board",
            backend: facts.name.to_string(),
            stage: StageFacts::from_info(info),
            max_frame: MAX_FRAME as u32,
            watchdog_us: u64::from(WATCHDOG_MS) * 1000,
            max_queue: MAX_WAITING,
            max_queue_bytes: MAX_WAITING * 2 * MAX_FRAME,
            max_client_bytes: MAX_WAITING * 2 * MAX_FRAME,
            one_host: true,
        });
        s.connect(0, 1);
        s
    }

    fn with_parser(stage: Box<dyn Stage>, facts: BoardFacts, sim: bool, parse: Parser) -> Self {
        let info = stage.info();
        Self {
            session: Self::new_session(&facts, &info),
            facts,
            info,
            holder: Holder::Idle(stage),
            sim,
            parse,
            lab_rx: StreamDecoder::new(MAX_FRAME),
            lab_tx: Vec::with_capacity(LAB_TX_CAPACITY),
            scratch: Vec::with_capacity(ROWS_PER_FRAME * 8 * 16 + 64),
            client: 1,
            lab_heard_us: 0,
            lab_dropped: 0,
            inbox: VecDeque::new(),
            jobs: VecDeque::new(),
            job_out: false,
            pending: None,
            halt: None,
            daq_rx_refusal: Default::default(),
            daq_tx: Vec::new(),
            last_tick_us: None,
        }
    }

    /// The board's facts.
    pub fn facts(&self) -> &BoardFacts {
        &self.facts
    }

    /// The output on the stage, V (as last written).
    pub fn output_v(&self) -> f64 {
        match &self.holder {
            Holder::Daq(d) => d.output_v(),
            Holder::Run(l) => l.lp.closed_loop().guard().last(),
            Holder::Idle(_) | Holder::Lent => self.info.limits.u_safe_v,
        }
    }

    /// `"idle"`, `"daq"`, `"run"` or `"busy"` (a job has the stage).
    pub fn mode(&self) -> &'static str {
        match self.holder {
            Holder::Idle(_) => "idle",
            Holder::Daq(_) => "daq",
            Holder::Run(_) => "run",
            Holder::Lent => "busy",
        }
    }

    /// Replies and pushes dropped because the host stopped reading (the
    /// transmit buffer was full); telemetry rows the link lost are counted
    /// in the run's summary.
    pub fn lab_dropped(&self) -> u64 {
        self.lab_dropped
    }

    // ------------------------------------------------------------ the clock

    /// The period the sample clock must run at now, ns: the run's sample
    /// time, DAQ mode's configured one, else [`IDLE_TICK_NS`].
    pub fn tick_period_ns(&self) -> u32 {
        match &self.holder {
            Holder::Run(l) => {
                let ns = libm::round(l.exp.ts() * 1e9);
                if ns >= 1.0 && ns <= f64::from(u32::MAX) {
                    ns as u32
                } else {
                    IDLE_TICK_NS
                }
            }
            Holder::Daq(d) => d.tick_period_ns().unwrap_or(IDLE_TICK_NS),
            Holder::Idle(_) | Holder::Lent => IDLE_TICK_NS,
        }
    }

    /// One tick of the sample clock at `now_us`: in a run, one sample of
    /// the closed loop (the watchdog first); in DAQ mode, the device's
    /// tick. Never allocates; bounded time.
    pub fn tick(&mut self, now_us: u64) {
        self.last_tick_us = Some(now_us);
        match &mut self.holder {
            Holder::Daq(d) => d.tick(now_us),
            Holder::Run(l) => {
                let limit = u64::from(WATCHDOG_MS) * 1000;
                if Watchdog::expired_since(limit, self.lab_heard_us, now_us) {
                    l.lp.closed_loop_mut().trip(TripReason::Watchdog);
                }
                l.jitter.tick(now_us);
                l.last_tick_us = now_us;
                step_live(l);
            }
            Holder::Idle(_) | Holder::Lent => {}
        }
    }

    /// True while the sample clock has ticked within the last ten periods
    /// (or nothing has needed it yet): the glue feeds the hardware watchdog
    /// only while this holds.
    pub fn healthy(&self, now_us: u64) -> bool {
        match self.last_tick_us {
            None => true,
            Some(t) => {
                let period_us = u64::from(self.tick_period_ns().div_ceil(1000)).max(1);
                now_us.saturating_sub(t) <= 10 * period_us.max(u64::from(IDLE_TICK_NS / 1000))
            }
        }
    }

    /// Last resort (a fault of the glue's, a reset coming): the output to
    /// its safe value now, without a ramp; every run ends.
    pub fn park(&mut self) {
        match &mut self.holder {
            Holder::Idle(s) => {
                let _ = s.park();
            }
            Holder::Daq(d) => {
                let _ = d.stage_mut().park();
            }
            Holder::Run(l) => {
                l.lp.closed_loop_mut().trip(TripReason::EStop);
                let _ = l.lp.stage_mut().park();
            }
            Holder::Lent => {}
        }
        self.session.halt(self.last_tick_us.unwrap_or(0));
        self.drive();
    }

    // ------------------------------------------------------------ the lab link

    /// Bytes from the WebUSB vendor interface (any chunking): each
    /// complete frame is decoded now and handled by the next
    /// [`Board::poll`] (a `Stop` or `EStop` while a job is out too, and at
    /// the latest before a run being built takes its first sample). Feeds
    /// the host watchdog.
    pub fn lab_receive(&mut self, bytes: &[u8], now_us: u64) {
        self.lab_heard_us = now_us;
        let mut replies: Vec<ServerMsg> = Vec::new();
        let inbox = &mut self.inbox;
        // A file is taken between runs only: copying and reading it would
        // share the processor with a running law's sample clock.
        let running = matches!(self.holder, Holder::Run(_) | Holder::Lent);
        self.lab_rx.feed(bytes, |r| match r {
            Ok(frame) if running && lab::carries_file(frame) => replies.push(error(
                lab::seq_of(frame),
                ErrorCode::Busy,
                "",
                "the board takes a new experiment between runs only: wait for the run's \
                 summary (or stop it)",
            )),
            Ok(frame) => match ClientMsg::decode(frame) {
                Ok((seq, msg)) => inbox.push_back((seq, msg)),
                Err(e) => replies.push(lab::error_reply(lab::seq_of(frame), &e)),
            },
            Err(e) => replies.push(lab::error_reply(0, &e)),
        });
        for m in replies {
            self.send(&m);
        }
    }

    /// The host went away (the cable, the page): a run trips (`Watchdog`,
    /// the host's silence made sure), the session ends, the queue empties.
    pub fn lab_closed(&mut self) {
        if let Holder::Run(l) = &mut self.holder {
            l.lp.closed_loop_mut().trip(TripReason::Watchdog);
        }
        let now = self.last_tick_us.unwrap_or(0);
        self.session.disconnect(now, self.client);
        self.inbox.clear();
        self.drive();
        // The next page is a new client.
        self.client = self.client.wrapping_add(1).max(1);
        self.session.connect(now, self.client);
        self.lab_rx.reset();
        self.lab_tx.clear();
    }

    /// Framed lab frames waiting for the vendor IN endpoint.
    pub fn lab_outgoing(&self) -> &[u8] {
        &self.lab_tx
    }

    /// The first `n` bytes of [`Board::lab_outgoing`] were sent.
    pub fn lab_consume(&mut self, n: usize) {
        let n = n.min(self.lab_tx.len());
        self.lab_tx.drain(..n);
    }

    // ------------------------------------------------------------ DAQ mode

    /// Bytes from the CDC-ACM interface (device protocol). The stage passes
    /// to DAQ mode if nobody holds it; while a run holds it, every frame is
    /// refused `Nak(Busy)`.
    pub fn daq_receive(&mut self, bytes: &[u8], now_us: u64) {
        if let Holder::Idle(_) = self.holder
            && let Holder::Idle(stage) = core::mem::replace(&mut self.holder, Holder::Lent)
        {
            let d = DeviceSide::new(stage, self.facts.caps).holding(self.info.limits.u_safe_v);
            self.holder = Holder::Daq(Box::new(d));
        }
        match &mut self.holder {
            Holder::Daq(d) => d.receive(bytes, now_us),
            _ => {
                let tx = &mut self.daq_tx;
                self.daq_rx_refusal.feed(bytes, |r| {
                    let seq = match r {
                        Ok((seq, _)) => seq,
                        Err(_) => 0,
                    };
                    if tx.len() < piezolab_device_side::TX_CAPACITY {
                        piezolab_core::protocol::device::encode_frame(
                            0,
                            &piezolab_core::protocol::device::DeviceMsg::Nak {
                                seq,
                                code: piezolab_core::protocol::device::NakCode::Busy,
                            },
                            tx,
                        );
                    }
                });
            }
        }
    }

    /// Encoded device frames waiting for the CDC-ACM IN endpoint.
    pub fn daq_outgoing(&self) -> &[u8] {
        match &self.holder {
            Holder::Daq(d) if self.daq_tx.is_empty() => d.outgoing(),
            _ => &self.daq_tx,
        }
    }

    /// The first `n` bytes of [`Board::daq_outgoing`] were sent.
    pub fn daq_consume(&mut self, n: usize) {
        match &mut self.holder {
            Holder::Daq(d) if self.daq_tx.is_empty() => d.consume(n),
            _ => {
                let n = n.min(self.daq_tx.len());
                self.daq_tx.drain(..n);
            }
        }
    }

    // ------------------------------------------------------------ thread mode

    /// Thread-mode housekeeping at `now_us`: DAQ mode's watchdog, a run's
    /// trip, timing and telemetry, the end of a run, the requests
    /// received. Returns the heavy work to run outside the lock
    /// ([`Job::run`], then [`Board::complete`]).
    pub fn poll(&mut self, now_us: u64) -> Option<Job> {
        if let Holder::Daq(d) = &mut self.holder {
            d.poll(now_us);
            // An idle DAQ device gives the stage back when the lab asks for it.
            if d.is_idle() && self.wants_stage() {
                self.reclaim_from_daq();
            }
        }
        self.session.tick(now_us);
        self.drive();
        self.report_live(now_us);
        if self.job_out {
            // A run being built still hears its stop or e-stop.
            self.handle_halts(now_us);
            return None;
        }
        if let Some(job) = self.finish_run() {
            return Some(job);
        }
        loop {
            if let Some(kind) = self.jobs.pop_front() {
                self.job_out = true;
                return Some(Job(kind));
            }
            let Some((seq, msg)) = self.inbox.pop_front() else {
                break;
            };
            self.handle(seq, msg, now_us);
        }
        self.next_from_queue()
    }

    /// Hands back a finished [`Job`].
    pub fn complete(&mut self, done: Done, now_us: u64) {
        self.job_out = false;
        match done.0 {
            DoneKind::Parsed {
                seq,
                ticket,
                bytes,
                result,
            } => {
                let result = match result.and_then(|e| self.fits(e)) {
                    Ok(exp) => Ok(Admitted {
                        controller_kind: exp.controller_kind(),
                        samples: exp.samples() as u64,
                        ts_s: exp.ts(),
                        bytes,
                        job: exp,
                    }),
                    Err(e) => Err(lab::refusal(seq, &e)),
                };
                self.session
                    .loaded(now_us, self.client, seq, ticket, result);
            }
            DoneKind::Built { queued, result } => match result {
                Ok(mut live) => {
                    let columns = live_columns(&live);
                    live.last_timing_us = now_us;
                    let run = live.info.run;
                    // A stop or an e-stop that came while it was built acts
                    // before its first sample: those still in the inbox
                    // too, for the sample clock may tick before the next
                    // poll.
                    self.handle_halts(now_us);
                    if let Some(h) = self.halt.take() {
                        h.apply(live.lp.closed_loop_mut());
                    }
                    self.info = *live.lp.closed_loop().stage_info();
                    self.holder = Holder::Run(live);
                    // The host watchdog counts from the run's start.
                    self.lab_heard_us = now_us;
                    self.session.run_event(
                        now_us,
                        RunEvent::Started {
                            run,
                            columns: Some(columns),
                        },
                    );
                }
                Err((e, stage)) => {
                    self.halt = None;
                    self.holder = Holder::Idle(stage);
                    let mut m = lab::refusal(0, &e);
                    if let ServerMsg::Error { message, .. } = &mut m {
                        *message = format!("run {}: {message}", queued.info.run);
                    }
                    let run = queued.info.run;
                    self.session
                        .run_event(now_us, RunEvent::Failed { run, msg: m });
                }
            },
            DoneKind::Prepared {
                seq,
                run,
                name,
                value,
                result,
            } => {
                let client = self.client;
                let reply = match result {
                    Err(e) => Err(lab::refusal(seq, &e)),
                    Ok((mut change, exp)) => match &mut self.holder {
                        Holder::Run(l) if l.info.run == run => {
                            match l.lp.closed_loop_mut().apply(&mut change) {
                                Applied::Refused => Err(error(
                                    seq,
                                    ErrorCode::Refused,
                                    "",
                                    "the change no longer applies",
                                )),
                                applied => {
                                    l.exp = *exp;
                                    self.session.run_event(
                                        now_us,
                                        RunEvent::Param {
                                            run,
                                            name,
                                            value,
                                            live: applied == Applied::Live,
                                        },
                                    );
                                    Ok(())
                                }
                            }
                        }
                        _ => Err(error(seq, ErrorCode::NotFound, "", "the run has ended")),
                    },
                };
                self.session.param_done(now_us, client, seq, reply);
            }
            DoneKind::Summarised { run, json, stage } => {
                // A stop that came while it was summarised was for this
                // run, which has ended: never for the next.
                self.halt = None;
                self.info = stage.info();
                self.holder = Holder::Idle(stage);
                self.session.run_event(
                    now_us,
                    RunEvent::Ended {
                        run,
                        msg: ServerMsg::Summary { run, json },
                    },
                );
            }
        }
        self.drive();
    }

    /// [`Board::poll`], [`Job::run`] and [`Board::complete`] until no work
    /// is left: for a caller with no interrupt to protect.
    pub fn service(&mut self, now_us: u64) {
        while let Some(job) = self.poll(now_us) {
            let done = job.run();
            self.complete(done, now_us);
        }
    }

    // ------------------------------------------------------------ internals

    /// An experiment this board can run: its sample time no shorter than
    /// the converters and the sample clock serve (a real board's
    /// `min_ts_s`; a simulated one runs any).
    fn fits(&self, exp: Box<Experiment>) -> Result<Box<Experiment>, ConfigError> {
        if let stage::StageTiming::HostPaced { min_ts_s } = self.info.timing
            && exp.ts() < min_ts_s * (1.0 - 1e-12)
        {
            return Err(ConfigError::invalid(
                "run.sample_time_s",
                format!(
                    "{} s is shorter than this board serves: at least {} s ({} kHz at most)",
                    exp.ts(),
                    min_ts_s,
                    1e-3 / min_ts_s
                ),
            ));
        }
        Ok(exp)
    }

    /// Controller mode would take the stage: the session started a run.
    fn wants_stage(&self) -> bool {
        self.pending.is_some()
    }

    fn reclaim_from_daq(&mut self) {
        if let Holder::Daq(_) = self.holder
            && let Holder::Daq(d) = core::mem::replace(&mut self.holder, Holder::Lent)
        {
            self.holder = Holder::Idle(d.into_stage());
        }
    }

    /// A request from the lab, for the session (a tuning is refused here:
    /// the board does not tune).
    fn handle(&mut self, seq: u32, msg: ClientMsg, now_us: u64) {
        if self.session.joined(self.client) {
            match msg {
                // A new page on the same link (a reload): the old one is
                // gone, as if the link had closed (its run stops, its
                // queue empties), and the new one starts a session.
                ClientMsg::Hello { .. } => {
                    self.session.disconnect(now_us, self.client);
                    self.drive();
                    self.client = self.client.wrapping_add(1).max(1);
                    self.session.connect(now_us, self.client);
                }
                ClientMsg::Tune { .. } => {
                    self.send(&error(
                        seq,
                        ErrorCode::Refused,
                        "",
                        "the board does not tune: a tuning runs hundreds of experiments and is \
                         hw-bridge's work (hw-bridge tune FILE --backend serial:PATH, with this \
                         board in DAQ mode)",
                    ));
                    return;
                }
                ClientMsg::EStop => {
                    if let Holder::Daq(d) = &mut self.holder {
                        d.park();
                    }
                }
                _ => {}
            }
        }
        self.session.request(now_us, self.client, seq, msg);
        self.drive();
    }

    /// Handles every `Stop` and `EStop` waiting in the inbox now, ahead of
    /// the other requests (which keep their order): while a run is built
    /// they reach it before its first sample ([`Board::halt_run`]).
    fn handle_halts(&mut self, now_us: u64) {
        let is_halt = |m: &ClientMsg| matches!(m, ClientMsg::Stop | ClientMsg::EStop);
        while let Some(i) = self.inbox.iter().position(|(_, m)| is_halt(m)) {
            if let Some((seq, msg)) = self.inbox.remove(i) {
                self.handle(seq, msg, now_us);
            }
        }
    }

    /// Carries out the session's outputs: frames to the link, work for
    /// thread mode, commands to the run.
    fn drive(&mut self) {
        while let Some(out) = self.session.poll() {
            match out {
                Output::Send { to, msg } => {
                    if to == self.client {
                        self.send(&msg);
                    }
                }
                Output::Broadcast(msg) => {
                    if self.session.joined(self.client) {
                        self.send(&msg);
                    }
                }
                Output::Parse {
                    seq, ticket, msg, ..
                } => {
                    if let ClientMsg::Load { text } = msg {
                        self.jobs.push_back(JobKind::Parse {
                            seq,
                            ticket,
                            text,
                            parse: self.parse,
                        });
                    }
                }
                Output::SetParam {
                    client,
                    seq,
                    run,
                    name,
                    value,
                } => match &self.holder {
                    Holder::Run(l) if l.info.run == run => {
                        self.jobs.push_back(JobKind::Prepare {
                            seq,
                            run,
                            exp: Box::new(l.exp.clone()),
                            info: self.info,
                            name,
                            value,
                        });
                    }
                    _ => self.session.param_done(
                        0,
                        client,
                        seq,
                        Err(error(seq, ErrorCode::NotFound, "", "no run on the stage")),
                    ),
                },
                Output::Run(RunCmd::Start { info, job }) => {
                    self.pending = Some(Box::new(Queued { info, exp: *job }));
                }
                Output::Run(RunCmd::Stop { run }) => self.halt_run(run, Halt::Stop),
                Output::Run(RunCmd::EStop { run }) => self.halt_run(run, Halt::EStop),
                Output::Run(RunCmd::Watchdog { run }) => self.halt_run(run, Halt::Watchdog),
            }
        }
    }

    /// Stops or trips run `run`, wherever it is: live, being built, or
    /// waiting for the stage.
    fn halt_run(&mut self, run: u32, why: Halt) {
        match &mut self.holder {
            Holder::Run(l) if l.info.run == run => {
                why.apply(l.lp.closed_loop_mut());
                return;
            }
            Holder::Lent if self.pending.is_none() => {
                // Being built: applied before its first sample. A trip
                // outranks a stop.
                if self.halt.is_none() || self.halt == Some(Halt::Stop) {
                    self.halt = Some(why);
                }
                return;
            }
            _ => {}
        }
        if self.pending.as_ref().is_some_and(|q| q.info.run == run) {
            self.pending = None;
            let m = error(
                0,
                ErrorCode::Internal,
                "",
                &format!("run {run} was stopped before its first sample"),
            );
            self.session.run_event(
                self.last_tick_us.unwrap_or(0),
                RunEvent::Failed { run, msg: m },
            );
        }
    }

    /// Builds the run the session started once the stage is free.
    fn next_from_queue(&mut self) -> Option<Job> {
        if self.pending.is_none() || !matches!(self.holder, Holder::Idle(_)) {
            return None;
        }
        let queued = self.pending.take()?;
        let Holder::Idle(stage) = core::mem::replace(&mut self.holder, Holder::Lent) else {
            return None;
        };
        self.job_out = true;
        Some(Job(JobKind::Build {
            queued,
            stage,
            sim: self.sim,
        }))
    }

    /// A run that has parked goes out to be summarised.
    fn finish_run(&mut self) -> Option<Job> {
        let Holder::Run(l) = &self.holder else {
            return None;
        };
        if l.lp.closed_loop().state() != State::Parked || !l.ring.is_empty() {
            return None;
        }
        let Holder::Run(live) = core::mem::replace(&mut self.holder, Holder::Lent) else {
            return None;
        };
        self.job_out = true;
        Some(Job(JobKind::Summarise { live }))
    }

    /// A run's trip, timing and telemetry to the link.
    fn report_live(&mut self, now_us: u64) {
        let Holder::Run(l) = &mut self.holder else {
            return;
        };
        let run = l.info.run;
        let mut out: Vec<ServerMsg> = Vec::new();
        if !l.trip_sent
            && let Some((k, r)) = l.lp.closed_loop().trip_info()
        {
            l.trip_sent = true;
            self.session.run_event(
                now_us,
                RunEvent::Tripped {
                    run,
                    k: k as u64,
                    code: r.code(),
                    message: r.to_string(),
                },
            );
        }
        if now_us.saturating_sub(l.last_timing_us) >= TIMING_EVERY_US && l.jitter.samples() > 0 {
            l.last_timing_us = now_us;
            out.push(lab::timing(run, &l.jitter.summary(), l.jitter.samples()));
        }
        // Telemetry, while its share of the buffer has room.
        loop {
            let values = l.ring.oldest(ROWS_PER_FRAME);
            let cols = l.ring.cols();
            if values.is_empty() {
                break;
            }
            let rows = values.len() / cols;
            self.scratch.clear();
            lab::encode_telemetry(&mut self.scratch, run, l.ring.first_k(), cols as u8, values);
            if self.lab_tx.len() + stream::framed_len(self.scratch.len()) > TELEMETRY_TX_SHARE {
                break;
            }
            stream::encode(&self.scratch, &mut self.lab_tx);
            l.ring.pop(rows);
        }
        for m in out {
            self.send(&m);
        }
    }

    /// Frames a reply or push into the transmit buffer; one that does not
    /// fit (a host that stopped reading) is dropped and counted.
    fn send(&mut self, m: &ServerMsg) {
        self.scratch.clear();
        m.encode(&mut self.scratch);
        if self.lab_tx.len() + stream::framed_len(self.scratch.len()) > LAB_TX_CAPACITY {
            self.lab_dropped += 1;
            return;
        }
        stream::encode(&self.scratch, &mut self.lab_tx);
    }
}

/// One sample of a run: the experiment through [`MeasuredLoop`] (metrics, digest,
/// telemetry), then, once every sample ran, the ramp to safe on the closed
/// loop alone.
fn step_live(l: &mut Live) {
    if !l.ended {
        l.lp.step_with(&mut l.ring);
        if l.lp.done() {
            l.ended = true;
        }
        return;
    }
    let cl = l.lp.closed_loop_mut();
    if cl.state() == State::Done {
        cl.stop();
    }
    if let Some(row) = cl.step() {
        use piezolab_core::runner::Sink;
        l.ring.push(&row);
    }
}

/// The telemetry columns of a run (PROTOCOL.md, `RunStarted`).
fn live_columns(l: &Live) -> Vec<String> {
    piezolab_core::runner::telemetry_columns(l.lp.closed_loop().signal_names())
}
