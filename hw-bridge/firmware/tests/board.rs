//! The board's logic on the host, with the simulated stage behind the
//! trait: the lab protocol in controller mode (the golden run, the trips,
//! the watchdog, live parameters, refusals), DAQ mode and the hand-over
//! of the stage between the two.
#![allow(clippy::unwrap_used)]

use piezolab_core::experiment::{Experiment, ExperimentFile};
use piezolab_core::protocol::device::{self, DeviceMsg, Encoding, HostMsg, NakCode};
use piezolab_core::protocol::lab::{ClientMsg, ErrorCode, ServerMsg};
use piezolab_core::protocol::stream::{self, StreamDecoder};
use piezolab_core::runner;
use piezolab_core::safety::TripReason;
use piezolab_core::stage::{self, Stage, StageConfig, StageError, StageInfo, StageTiming};
use piezolab_firmware::{Board, BoardFacts, MAX_FRAME, WATCHDOG_MS};

const GOLDEN: &str = include_str!("../../../tests/golden/experiment.toml");
const GOLDEN_DIGEST_FILE: &str = include_str!("../../../tests/golden/digest.txt");

/// The golden digest: the file's one line that is not a comment.
fn golden_digest() -> &'static str {
    GOLDEN_DIGEST_FILE
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .unwrap()
}

/// A host on the lab link, with a board behind it and a clock.
struct Host {
    board: Board,
    rx: StreamDecoder,
    seq: u32,
    now_us: u64,
    got: Vec<ServerMsg>,
    /// Read what the board sends (false: a host that stopped reading).
    reading: bool,
}

impl Host {
    fn new(sim: bool) -> Self {
        let st = stage::build(&StageConfig::default(), 0.0005).unwrap();
        let facts = BoardFacts {
            name: "board:test",
            caps: piezolab_device_side::sim_caps(Encoding::F64, 10_000),
        };
        let board = if sim {
            Board::simulated(st, facts, ExperimentFile::parse)
        } else {
            Board::new(st, facts)
        };
        Self {
            board,
            rx: StreamDecoder::new(1 << 20),
            seq: 0,
            now_us: 0,
            got: Vec::new(),
            reading: true,
        }
    }

    fn send(&mut self, msg: ClientMsg) -> u32 {
        let seq = self.receive(msg);
        self.board.service(self.now_us);
        self.drain();
        seq
    }

    /// Puts `msg` on the link only: the board hears it, nothing handles
    /// it yet (no poll). Returns its seq.
    fn receive(&mut self, msg: ClientMsg) -> u32 {
        self.seq += 1;
        let mut frame = Vec::new();
        msg.encode(self.seq, &mut frame);
        let mut wire = Vec::new();
        stream::encode(&frame, &mut wire);
        // In USB-sized packets.
        for p in wire.chunks(64) {
            self.board.lab_receive(p, self.now_us);
        }
        self.seq
    }

    fn drain(&mut self) {
        if !self.reading {
            return;
        }
        let out = self.board.lab_outgoing().to_vec();
        self.board.lab_consume(out.len());
        let got = &mut self.got;
        self.rx
            .feed(&out, |f| got.push(ServerMsg::decode(f.unwrap()).unwrap()));
    }

    /// `n` ticks of the board's own clock, servicing as the glue would.
    fn ticks(&mut self, n: usize) {
        for i in 0..n {
            let period_us = u64::from(self.board.tick_period_ns()).div_ceil(1000);
            self.now_us += period_us;
            self.board.tick(self.now_us);
            if i % 16 == 0 {
                self.board.service(self.now_us);
                self.drain();
            }
        }
        self.board.service(self.now_us);
        self.drain();
    }

    /// Ticks until a Summary arrives (at most `max` ticks), feeding the
    /// watchdog every 100 ms of board time.
    fn run_to_summary(&mut self, max: usize) -> serde_json::Value {
        let mut last_beat = self.now_us;
        for _ in 0..max / 100 {
            self.ticks(100);
            if self.now_us - last_beat >= 100_000 {
                last_beat = self.now_us;
                self.send(ClientMsg::Heartbeat);
            }
            if let Some(j) = self.summary() {
                return j;
            }
        }
        panic!("no summary after {max} ticks: {:?}", self.kinds());
    }

    fn summary(&self) -> Option<serde_json::Value> {
        self.got.iter().find_map(|m| match m {
            ServerMsg::Summary { json, .. } => Some(serde_json::from_str(json).unwrap()),
            _ => None,
        })
    }

    fn kinds(&self) -> Vec<String> {
        self.got
            .iter()
            .map(|m| {
                format!("{m:?}")
                    .split([' ', '{', '('])
                    .next()
                    .unwrap()
                    .to_string()
            })
            .collect()
    }

    fn acked(&self, seq: u32) -> bool {
        self.got
            .iter()
            .any(|m| matches!(m, ServerMsg::Ack { seq: s } if *s == seq))
    }

    fn error_of(&self, seq: u32) -> Option<(ErrorCode, String, String)> {
        self.got.iter().find_map(|m| match m {
            ServerMsg::Error {
                seq: s,
                code,
                path,
                message,
            } if *s == seq => Some((*code, path.clone(), message.clone())),
            _ => None,
        })
    }

    /// Every telemetry row: (k, y_d, y, u, e).
    fn rows(&self) -> Vec<(u64, [f64; 4])> {
        let mut out = Vec::new();
        for m in &self.got {
            if let ServerMsg::Telemetry {
                first_k,
                cols,
                values,
                ..
            } = m
            {
                for (r, row) in values.chunks(usize::from(*cols)).enumerate() {
                    out.push((first_k + r as u64, [row[0], row[1], row[2], row[3]]));
                }
            }
        }
        out
    }

    fn hello(&mut self) {
        let s = self.send(ClientMsg::Hello {
            version: piezolab_core::protocol::lab::VERSION,
            name: "test".into(),
        });
        assert!(self.acked(s), "{:?}", self.got);
    }

    fn load_and_start(&mut self, text: &str) {
        let s = self.send(ClientMsg::Load { text: text.into() });
        assert!(self.acked(s), "{:?}", self.error_of(s));
        let s = self.send(ClientMsg::Start);
        assert!(self.acked(s));
    }
}

fn short(controller: &str, duration_s: f64) -> String {
    at_ts(controller, duration_s, 0.0005)
}

fn at_ts(controller: &str, duration_s: f64, ts: f64) -> String {
    let ss = duration_s / 2.0;
    format!(
        "[run]\nsample_time_s = {ts}\nduration_s = {duration_s}\nsteady_state_from_s = {ss}\n\n\
         [stage]\npreset = \"ps1h80\"\n\n\
         [reference]\nkind = \"step\"\nto_um = 5.0\n\n[controller]\n{controller}\n"
    )
}

/// The golden experiment, loaded and run over the lab link on the board
/// (simulated stage), gives the golden digest: the board runs the same
/// core, bit for bit. Every sample arrives as telemetry, in order.
#[test]
fn the_golden_run_on_the_board_gives_the_golden_digest() {
    let mut h = Host::new(true);
    h.hello();
    assert!(
        matches!(h.got[0], ServerMsg::Welcome { ref backend, max_frame, .. }
        if backend == "board:test" && max_frame as usize == MAX_FRAME)
    );
    h.load_and_start(GOLDEN);
    let exp = Experiment::new(ExperimentFile::parse(GOLDEN).unwrap()).unwrap();
    let j = h.run_to_summary(exp.samples() + 2000);
    assert_eq!(j["digest"], golden_digest(), "{j}");
    assert_eq!(j["samples"], exp.samples());
    assert!(j["timing"]["rate_hz"].as_f64().unwrap() == 2000.0, "{j}");
    let rows = h.rows();
    // The run's rows, then the ramp to safe after its end.
    assert!(rows.len() >= exp.samples(), "{} rows", rows.len());
    for (i, (k, _)) in rows.iter().enumerate() {
        assert_eq!(*k, i as u64);
    }
    assert_eq!(h.board.mode(), "idle");
    assert_eq!(h.board.output_v(), 0.0);
}

/// A host that goes silent mid-run trips the board's watchdog within one
/// sample of WATCHDOG_MS; the output ramps to safe at the slew limit and
/// the summary names the trip.
#[test]
fn a_silent_host_trips_the_watchdog_and_the_stage_parks() {
    let mut h = Host::new(false);
    h.hello();
    h.load_and_start(&short("kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0", 5.0));
    // 2 s of board time with no word from the host.
    h.ticks(4000);
    let trip = h
        .got
        .iter()
        .find_map(|m| match m {
            ServerMsg::Trip { k, reason, .. } => Some((*k, *reason)),
            _ => None,
        })
        .unwrap();
    assert_eq!(trip.1, TripReason::WATCHDOG);
    // Silent for the limit trips (core's one Watchdog, `>=`): at the
    // first sample at or past it, within one sample either side of the
    // clock's phase against the run's start.
    let at_ms = trip.0 as f64 * 0.5;
    assert!(
        (f64::from(WATCHDOG_MS) - 0.5..=f64::from(WATCHDOG_MS) + 1.0).contains(&at_ms),
        "tripped at {at_ms} ms"
    );
    let j = h.summary().unwrap();
    assert_eq!(j["trips"][0]["code"], TripReason::WATCHDOG, "{j}");
    assert_eq!(h.board.output_v(), 0.0);
    assert_eq!(h.board.mode(), "idle");
}

/// Every output the board applies lies within the stage's range and moves
/// at most the slew limit per sample, whatever the law asks: a 20 kHz run
/// of a PID with gains that saturate at once (it overshoots past the
/// travel and trips, as it should); then the ramp ends at the safe value.
#[test]
fn outputs_are_clamped_and_slew_limited() {
    let mut h = Host::new(false);
    h.hello();
    let ts = 0.00005;
    h.load_and_start(&at_ts(
        "kind = \"pid\"\nkp = 50.0\nki = 50.0\nkd = 0.0",
        0.2,
        ts,
    ));
    let j = h.run_to_summary(20_000);
    let info = stage::build(&StageConfig::default(), ts)
        .unwrap()
        .info()
        .limits;
    let step = info.slew_v_per_s * ts;
    let rows = h.rows();
    let mut prev = 0.0;
    let mut top: f64 = 0.0;
    let mut slewed = 0;
    for (k, [_, _, u, _]) in &rows {
        assert!((info.u_min_v..=info.u_max_v).contains(u), "u = {u} at {k}");
        assert!(
            (u - prev).abs() <= step * (1.0 + 1e-12),
            "Δu = {} at {k}",
            u - prev
        );
        if (u - prev).abs() >= step * (1.0 - 1e-9) {
            slewed += 1;
        }
        prev = *u;
        top = top.max(*u);
    }
    assert!(
        top > 0.0 && slewed > 100,
        "the slew limit acted {slewed} times; {j}"
    );
    assert_eq!(rows.last().unwrap().1[2], info.u_safe_v);
    assert_eq!(h.board.output_v(), info.u_safe_v);
}

/// An emergency stop trips the run at the next sample and parks the stage.
#[test]
fn estop_trips_and_parks() {
    let mut h = Host::new(false);
    h.hello();
    h.load_and_start(&short("kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0", 1.0));
    h.ticks(300);
    let s = h.send(ClientMsg::EStop);
    assert!(h.acked(s));
    let j = h.run_to_summary(4000);
    assert_eq!(j["trips"][0]["code"], TripReason::ESTOP, "{j}");
    let k = j["trips"][0]["k"].as_u64().unwrap();
    assert!((300..=302).contains(&k), "tripped at {k}");
    assert_eq!(h.board.output_v(), 0.0);
}

/// A stop or an e-stop that arrives while the run is being built (after
/// the controller's Start, before the first sample) wins: the glue's
/// sample clock ticks as soon as the run is live, before any further
/// poll, and not one sample moves the stage. An e-stop trips at sample 0,
/// a stop ends the run at once; either is answered.
#[test]
fn a_halt_during_the_build_acts_before_the_first_sample() {
    // The halt heard before a poll while the build is out, or after the
    // last poll, just before the build comes back.
    for (halt, before_poll) in [
        (ClientMsg::EStop, true),
        (ClientMsg::EStop, false),
        (ClientMsg::Stop, true),
        (ClientMsg::Stop, false),
    ] {
        let mut h = Host::new(false);
        h.hello();
        let s = h.send(ClientMsg::Load {
            text: short("kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0", 1.0),
        });
        assert!(h.acked(s));
        let start = h.receive(ClientMsg::Start);
        // The Start is handled and the run goes out to be built (thread mode).
        let job = h.board.poll(h.now_us).expect("the build of the run");
        let mut halted = 0;
        if before_poll {
            halted = h.receive(halt.clone());
        }
        assert!(h.board.poll(h.now_us).is_none());
        h.drain();
        // Heard while the build is out, answered at once.
        assert_eq!(h.acked(halted), before_poll, "{halt:?} {before_poll}");
        if !before_poll {
            halted = h.receive(halt.clone());
        }
        let done = job.run();
        h.board.complete(done, h.now_us);
        // The sample clock before any other poll.
        let mut outs = Vec::new();
        for _ in 0..20 {
            h.now_us += 500;
            h.board.tick(h.now_us);
            outs.push(h.board.output_v());
        }
        let j = h.run_to_summary(4000);
        assert!(
            h.acked(start) && h.acked(halted),
            "{halt:?} {before_poll}: {:?}",
            h.kinds()
        );
        assert!(
            outs.iter().all(|&u| u == 0.0),
            "{halt:?} {before_poll}: the stage moved after the halt: {outs:?}"
        );
        assert!(
            h.rows().iter().all(|(_, r)| r[2] == 0.0),
            "{halt:?} {before_poll}: {j}"
        );
        match halt {
            ClientMsg::EStop => {
                assert_eq!(j["trips"][0]["code"], TripReason::ESTOP, "{j}");
                assert_eq!(j["trips"][0]["k"], 0, "{j}");
            }
            _ => {
                assert_eq!(j["samples"], 0, "{j}");
                assert!(j.get("trips").is_none(), "{j}");
            }
        }
        assert_eq!(h.board.output_v(), 0.0);
    }
}

/// A stop that arrives while a run that has ended is being summarised is
/// that run's: the next run the controller starts runs to its end.
#[test]
fn a_stop_during_the_summary_leaves_the_next_run_alone() {
    let mut h = Host::new(false);
    h.hello();
    let file = short("kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0", 0.05);
    h.load_and_start(&file);
    // Sample until the run has parked, without a poll.
    let job = loop {
        h.now_us += 500;
        h.board.tick(h.now_us);
        if let Some(job) = h.board.poll(h.now_us) {
            break job;
        }
    };
    h.drain();
    assert!(h.summary().is_none(), "the job is the summary's");
    let stop = h.receive(ClientMsg::Stop);
    assert!(h.board.poll(h.now_us).is_none());
    let done = job.run();
    h.board.complete(done, h.now_us);
    h.board.service(h.now_us);
    h.drain();
    assert!(h.summary().is_some(), "{:?}", h.kinds());
    assert!(
        h.acked(stop) || h.error_of(stop).is_some(),
        "{:?}",
        h.kinds()
    );
    h.got.clear();
    h.load_and_start(&file);
    let j = h.run_to_summary(4000);
    assert_eq!(j["samples"], 100, "{j}");
    assert!(
        j.get("warnings")
            .is_none_or(|w| w.as_array().unwrap().is_empty()),
        "{j}"
    );
}

/// The cable pulled mid-run: the run trips at once and parks.
#[test]
fn a_closed_link_trips_the_run() {
    let mut h = Host::new(false);
    h.hello();
    h.load_and_start(&short("kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0", 5.0));
    h.ticks(200);
    h.board.lab_closed();
    h.reading = false;
    for _ in 0..2000 {
        h.now_us += 500;
        h.board.tick(h.now_us);
        h.board.service(h.now_us);
    }
    assert_eq!(h.board.mode(), "idle");
    assert_eq!(h.board.output_v(), 0.0);
}

/// A bad file is refused naming its key, before anything runs; requests
/// before Hello are out of order; tuning is refused with where to go.
#[test]
fn refusals_name_what_is_wrong() {
    let mut h = Host::new(false);
    let s = h.send(ClientMsg::Start);
    assert_eq!(h.error_of(s).unwrap().0, ErrorCode::OutOfOrder);
    h.hello();
    let s = h.send(ClientMsg::Load {
        text: short("kind = \"dsmc\"\nlambda = 7.0", 1.0),
    });
    let (code, path, msg) = h.error_of(s).unwrap();
    assert_eq!(code, ErrorCode::Refused, "{msg}");
    assert_eq!(path, "controller.lambda", "{msg}");
    let s = h.send(ClientMsg::Tune {
        text: GOLDEN.into(),
        request: "{}".into(),
    });
    let (code, _, msg) = h.error_of(s).unwrap();
    assert_eq!(code, ErrorCode::Refused);
    assert!(msg.contains("hw-bridge tune"), "{msg}");
    // A damaged frame gets an error, and the link goes on.
    h.board.lab_receive(&[1, 2, 3, 0], h.now_us);
    h.board.service(h.now_us);
    h.drain();
    assert!(
        h.got
            .iter()
            .any(|m| matches!(m, ServerMsg::Error { seq: 0, .. }))
    );
    h.hello();
}

/// A controller gain changed during a run goes live (the law keeps its
/// state) and the run goes on.
#[test]
fn a_parameter_changes_live() {
    let mut h = Host::new(false);
    h.hello();
    h.load_and_start(&short("kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0", 0.5));
    h.ticks(100);
    let s = h.send(ClientMsg::SetParam {
        name: "kp".into(),
        value: 0.2,
    });
    assert!(h.acked(s), "{:?}", h.error_of(s));
    assert!(
        h.got
            .iter()
            .any(|m| matches!(m, ServerMsg::ParamSet { live: true, value, .. } if *value == 0.2))
    );
    let s = h.send(ClientMsg::SetParam {
        name: "kp".into(),
        value: f64::NAN,
    });
    assert!(h.error_of(s).is_some());
    let j = h.run_to_summary(3000);
    assert!(j["trips"].as_array().is_none_or(|t| t.is_empty()), "{j}");
}

/// A host that stops reading loses telemetry, never the summary's
/// truth: the rows dropped are counted in a warning, and the digest is
/// the one `runner::run_untraced` gives natively for the same file.
#[test]
fn a_slow_link_drops_telemetry_not_the_summary() {
    let text = short("kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0", 2.0);
    let exp = Experiment::new(ExperimentFile::parse(&text).unwrap()).unwrap();
    let native = runner::run_untraced(&exp).unwrap().summary;
    let mut h = Host::new(true);
    h.hello();
    h.load_and_start(&text);
    h.reading = false;
    // Heartbeats still go out, only nothing is read: 1.5 s of samples.
    for _ in 0..30 {
        h.ticks(100);
        h.send(ClientMsg::Heartbeat);
    }
    h.reading = true;
    h.drain();
    let j = h.run_to_summary(4000);
    assert_eq!(j["digest"], native.digest.as_str());
    assert_eq!(j["samples"], 4000);
    let w = j["warnings"].to_string();
    assert!(w.contains("rows of telemetry"), "{j}");
    let rows = h.rows();
    assert!(rows.len() < 4000, "{} rows arrived", rows.len());
    assert!(
        rows.windows(2).all(|w| w[0].0 < w[1].0),
        "rows out of order"
    );
}

fn daq_frame(seq: u8, msg: &HostMsg) -> Vec<u8> {
    let mut v = Vec::new();
    device::encode_frame(seq, msg, &mut v);
    v
}

fn daq_replies(board: &mut Board) -> Vec<DeviceMsg> {
    let out = board.daq_outgoing().to_vec();
    board.daq_consume(out.len());
    let mut dec = device::FrameDecoder::<DeviceMsg>::new();
    let mut got = Vec::new();
    dec.feed(&out, |r| got.push(r.unwrap().1));
    got
}

/// DAQ mode: the board is the serial device of `hw-bridge --backend
/// serial:PATH`. While a lab run holds the stage, DAQ frames are refused
/// Busy; once the run has ended, DAQ mode takes the stage; and a lab run
/// waits until the DAQ host has parked it.
#[test]
fn one_stage_two_modes_never_at_once() {
    let mut h = Host::new(false);
    h.hello();
    h.load_and_start(&short("kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0", 0.2));
    h.ticks(50);
    h.board.daq_receive(
        &daq_frame(
            1,
            &HostMsg::Hello {
                version: device::VERSION,
            },
        ),
        h.now_us,
    );
    let r = daq_replies(&mut h.board);
    assert!(
        matches!(
            r[..],
            [DeviceMsg::Nak {
                seq: 1,
                code: NakCode::Busy
            }]
        ),
        "{r:?}"
    );
    h.run_to_summary(2000);
    // Now DAQ mode takes it.
    h.board.daq_receive(
        &daq_frame(
            2,
            &HostMsg::Hello {
                version: device::VERSION,
            },
        ),
        h.now_us,
    );
    h.ticks(5);
    let r = daq_replies(&mut h.board);
    assert!(
        r.iter().any(|m| matches!(m, DeviceMsg::HelloAck { .. })),
        "{r:?}"
    );
    assert_eq!(h.board.mode(), "daq");
    // A lab run waits while the DAQ host is in session but idle: it is
    // handed over at the next poll, and runs.
    h.got.clear();
    h.load_and_start(&short("kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0", 0.1));
    let j = h.run_to_summary(2000);
    assert_eq!(j["samples"], 200);
}

/// The hardware watchdog's signal: healthy while the clock ticks, not once
/// it stops.
#[test]
fn healthy_follows_the_clock() {
    let mut h = Host::new(false);
    assert!(h.board.healthy(0));
    h.ticks(10);
    assert!(h.board.healthy(h.now_us + 1000));
    assert!(!h.board.healthy(h.now_us + 100_000));
}

/// A file arriving while a run is live is refused at once, from its
/// header, without being read: reading it would share the processor with
/// the law's sample clock. Between runs it is taken.
#[test]
fn a_file_during_a_run_is_refused_busy() {
    let mut h = Host::new(false);
    h.hello();
    h.load_and_start(&short("kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0", 0.2));
    h.ticks(20);
    let s = h.send(ClientMsg::Load {
        text: GOLDEN.into(),
    });
    let (code, _, msg) = h.error_of(s).unwrap();
    assert_eq!(code, ErrorCode::Busy, "{msg}");
    assert!(msg.contains("between runs"), "{msg}");
    h.run_to_summary(2000);
    let s = h.send(ClientMsg::Load {
        text: GOLDEN.into(),
    });
    assert!(h.acked(s), "{:?}", h.error_of(s));
}

/// A real board serves sample times down to its converters' and clock's
/// limit: a faster experiment is refused at `Load`, naming the key.
#[test]
fn a_board_refuses_a_sample_time_it_cannot_serve() {
    struct Slow(Box<dyn Stage>);
    impl Stage for Slow {
        fn info(&self) -> StageInfo {
            StageInfo {
                timing: StageTiming::HostPaced { min_ts_s: 50e-6 },
                ..self.0.info()
            }
        }
        fn read(&mut self) -> Result<f64, StageError> {
            self.0.read()
        }
        fn write(&mut self, u_v: f64) -> Result<(), StageError> {
            self.0.write(u_v)
        }
    }
    let st = Slow(stage::build(&StageConfig::default(), 0.0005).unwrap());
    let facts = BoardFacts {
        name: "board:slow",
        caps: piezolab_device_side::sim_caps(Encoding::Codes, 50_000),
    };
    let mut h = Host::new(false);
    h.board = Board::new(Box::new(st), facts);
    h.hello();
    let s = h.send(ClientMsg::Load {
        text: at_ts(
            "kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0",
            0.01,
            0.00001,
        ),
    });
    let (code, path, msg) = h.error_of(s).unwrap();
    assert_eq!(
        (code, path.as_str()),
        (ErrorCode::Refused, "run.sample_time_s"),
        "{msg}"
    );
    assert!(msg.contains("20 kHz at most"), "{msg}");
    let s = h.send(ClientMsg::Load {
        text: at_ts(
            "kind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0",
            0.01,
            0.00005,
        ),
    });
    assert!(h.acked(s), "{:?}", h.error_of(s));
}
