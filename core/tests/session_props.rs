//! The lab session under random interleavings of three clients' requests,
//! the host's work and the run's events, its invariants checked after every
//! step (the list in `session_harness`), and the defects of issue 20 as
//! sequences of their own.

#![allow(clippy::unwrap_used)]

mod session_harness;

use std::sync::atomic::{AtomicU64, Ordering};

use piezolab_core::protocol::lab::{ClientMsg, ErrorCode, ServerMsg, VERSION};
use piezolab_core::session::{Output, RunCmd, RunEvent, Session};
use proptest::prelude::*;
use session_harness::{Act, Req, World, config};

static SEQUENCES: AtomicU64 = AtomicU64::new(0);
static STEPS: AtomicU64 = AtomicU64::new(0);

/// Plays choices (each an index into the actions possible at that step).
fn play(choices: &[u16]) -> World {
    let mut w = World::new();
    let mut acts = Vec::new();
    for &c in choices {
        acts.clear();
        w.actions(&mut acts);
        let a = acts[c as usize % acts.len()].clone();
        w.step(&a);
        assert!(
            w.broken.is_empty(),
            "broken {:?} after {a:?}: {w:?}",
            w.broken
        );
    }
    w
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random interleavings of up to 200 steps keep every invariant.
    #[test]
    fn random_interleavings_keep_the_session_rules(choices in proptest::collection::vec(any::<u16>(), 1..200)) {
        let w = play(&choices);
        SEQUENCES.fetch_add(1, Ordering::Relaxed);
        STEPS.fetch_add(w.steps, Ordering::Relaxed);
    }
}

/// A replayable sweep of 2,000 random interleavings (a fixed xorshift
/// seed), with the counts printed (`-- --nocapture`); the proptest's own
/// cases that ran by then are counted too.
#[test]
fn a_replayable_sweep_of_random_interleavings() {
    let mut seqs = 0;
    let mut steps = 0;
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    for _ in 0..2000 {
        let mut choices = Vec::new();
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        for _ in 0..(rng % 200 + 1) {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            choices.push(rng as u16);
        }
        steps += play(&choices).steps;
        seqs += 1;
    }
    println!(
        "session property test: {} + {seqs} sequences, {} + {steps} steps, invariants after every step",
        SEQUENCES.load(Ordering::Relaxed),
        STEPS.load(Ordering::Relaxed)
    );
}

fn session() -> Session<u32> {
    Session::new(config())
}

fn drain(s: &mut Session<u32>) -> Vec<Output<u32>> {
    std::iter::from_fn(|| s.poll()).collect()
}

fn hello(s: &mut Session<u32>, c: u32) {
    s.connect(0, c);
    s.request(
        0,
        c,
        100 + c,
        ClientMsg::Hello {
            version: VERSION,
            name: "lab".into(),
        },
    );
}

/// Loads a file for client `c` and answers its parse: the queued run's id.
fn load(s: &mut Session<u32>, c: u32, seq: u32) -> u32 {
    s.request(
        0,
        c,
        seq,
        ClientMsg::Load {
            text: "x".repeat(4),
        },
    );
    let ticket = drain(s)
        .into_iter()
        .find_map(|o| match o {
            Output::Parse { ticket, .. } => Some(ticket),
            _ => None,
        })
        .unwrap();
    s.loaded(
        0,
        c,
        seq,
        ticket,
        Ok(piezolab_core::session::Admitted {
            job: seq,
            controller_kind: "pid".into(),
            samples: 10,
            ts_s: 1e-3,
            bytes: 4,
        }),
    );
    let (w, _) = s.waiting();
    w.last().unwrap().run
}

fn starts(out: &[Output<u32>]) -> Vec<u32> {
    out.iter()
        .filter_map(|o| match o {
            Output::Run(RunCmd::Start { info, .. }) => Some(info.run),
            _ => None,
        })
        .collect()
}

/// Defect 1: an e-stop from an observer just after the controller's Start,
/// while the run is still being built, reaches that run (the host raises
/// its flag before the first sample).
#[test]
fn defect1_estop_reaches_a_run_that_is_still_starting() {
    let mut s = session();
    hello(&mut s, 1);
    hello(&mut s, 2);
    let run = load(&mut s, 1, 1);
    s.request(0, 1, 2, ClientMsg::Start);
    assert_eq!(starts(&drain(&mut s)), [run]);
    s.request(0, 2, 3, ClientMsg::EStop);
    let out = drain(&mut s);
    assert!(out.contains(&Output::Run(RunCmd::EStop { run })), "{out:?}");
    // And the controller's own Stop in the same window.
    let mut s = session();
    hello(&mut s, 1);
    let run = load(&mut s, 1, 1);
    s.request(0, 1, 2, ClientMsg::Start);
    drain(&mut s);
    s.request(0, 1, 3, ClientMsg::Stop);
    assert!(drain(&mut s).contains(&Output::Run(RunCmd::Stop { run })));
}

/// Defect 2: after a run ends, an observer's Load does not run until the
/// controller says Start again.
#[test]
fn defect2_a_load_after_a_finished_run_waits_for_start() {
    let mut s = session();
    hello(&mut s, 1);
    hello(&mut s, 2);
    let run = load(&mut s, 1, 1);
    s.request(0, 1, 2, ClientMsg::Start);
    drain(&mut s);
    s.run_event(
        0,
        RunEvent::Started {
            run,
            columns: Some(vec![]),
        },
    );
    s.run_event(
        0,
        RunEvent::Ended {
            run,
            msg: ServerMsg::Summary {
                run,
                json: "{}".into(),
            },
        },
    );
    drain(&mut s);
    let theirs = load(&mut s, 2, 3);
    assert!(
        starts(&drain(&mut s)).is_empty(),
        "an observer's Load moved the stage"
    );
    s.request(0, 1, 4, ClientMsg::Start);
    assert_eq!(starts(&drain(&mut s)), [theirs]);
}

/// Defect 4: the queue's memory is bounded per client and in all; past it,
/// a Load is refused with an Error before its file is read.
#[test]
fn defect4_queue_memory_is_bounded_in_bytes() {
    let mut s = session();
    let cfg = config();
    hello(&mut s, 1);
    hello(&mut s, 2);
    drain(&mut s);
    let big = "x".repeat(cfg.max_client_bytes + 1);
    s.request(0, 2, 7, ClientMsg::Load { text: big });
    let out = drain(&mut s);
    assert!(
        matches!(&out[..], [Output::Send { to: 2, msg: ServerMsg::Error { seq: 7, code: ErrorCode::Busy, message, .. } }] if message.contains("MiB")),
        "{out:?}"
    );
    assert_eq!(s.queue_bytes(None), 0);
}

/// Defect 10: on shutdown mid-run the run is stopped and its summary goes
/// to every client that saw it start.
#[test]
fn defect10_shutdown_stops_the_run_and_every_client_gets_its_summary() {
    let mut s = session();
    hello(&mut s, 1);
    hello(&mut s, 2);
    let run = load(&mut s, 1, 1);
    s.request(0, 1, 2, ClientMsg::Start);
    s.run_event(
        0,
        RunEvent::Started {
            run,
            columns: Some(vec![]),
        },
    );
    drain(&mut s);
    s.shutdown(0);
    assert!(drain(&mut s).contains(&Output::Run(RunCmd::Stop { run })));
    s.run_event(
        0,
        RunEvent::Ended {
            run,
            msg: ServerMsg::Summary {
                run,
                json: "{}".into(),
            },
        },
    );
    let out = drain(&mut s);
    assert!(out.contains(&Output::Broadcast(ServerMsg::Summary {
        run,
        json: "{}".into()
    })));
    assert!(s.idle());
    // No new job after it.
    s.request(0, 2, 9, ClientMsg::Load { text: "x".into() });
    assert!(matches!(
        &drain(&mut s)[..],
        [Output::Send {
            msg: ServerMsg::Error {
                code: ErrorCode::Busy,
                ..
            },
            ..
        }]
    ));
}

/// A silent controller trips at the first tick at or past its watchdog.
#[test]
fn a_silent_controller_trips_at_its_limit() {
    let mut s = session();
    hello(&mut s, 1);
    let run = load(&mut s, 1, 1);
    s.request(0, 1, 2, ClientMsg::Start);
    s.run_event(
        10,
        RunEvent::Started {
            run,
            columns: Some(vec![]),
        },
    );
    drain(&mut s);
    s.tick(10 + session_harness::WATCHDOG_US - 1);
    assert!(drain(&mut s).is_empty());
    s.tick(10 + session_harness::WATCHDOG_US);
    assert_eq!(drain(&mut s), [Output::Run(RunCmd::Watchdog { run })]);
}

/// The harness's own regression: a named sequence of actions.
#[test]
fn a_release_while_starting_stops_the_run() {
    let mut w = World::new();
    for a in [
        Act::Connect(1),
        Act::Request(1, Req::Hello),
        Act::Connect(2),
        Act::Request(2, Req::Hello),
        Act::Request(1, Req::Load),
    ] {
        w.step(&a);
    }
    let t = *w.parsing.keys().next().unwrap();
    for a in [
        Act::Parsed(t, true),
        Act::Request(1, Req::Start),
        Act::Request(1, Req::Release),
        Act::Request(2, Req::Start),
    ] {
        w.step(&a);
    }
    let run = *w.runs.keys().next().unwrap();
    w.step(&Act::Started(run));
    assert!(w.runs[&run].halted);
    assert!(w.broken.is_empty(), "{:?}", w.broken);
}

/// The shortest trace of defect 1 (an e-stop while the run starts): what
/// the model checker gave, at depth 8, for a session that sends the e-stop
/// only to a live run ("no sample of any run follows an e-stop until a new
/// Start", path of 6 actions). No invariant may break.
#[test]
fn trace_estop_while_starting() {
    let mut w = World::new();
    for c in 1..=3 {
        w.step(&Act::Connect(c));
        w.step(&Act::Request(c, Req::Hello));
    }
    w.step(&Act::Request(1, Req::Load));
    let t = *w.parsing.keys().next().unwrap();
    w.step(&Act::Parsed(t, true));
    w.step(&Act::Request(1, Req::Start));
    let run = *w.runs.keys().next().unwrap();
    w.step(&Act::Request(2, Req::EStop));
    w.step(&Act::Started(run));
    let mut acts = Vec::new();
    w.actions(&mut acts);
    if acts.contains(&Act::Sample(run)) {
        w.step(&Act::Sample(run));
    }
    assert!(w.broken.is_empty(), "{:?}", w.broken);
}
