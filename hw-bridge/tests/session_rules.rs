//! The session's rules against the real bridge (`hw-bridge serve`, the sim
//! backend and `serial:` through `emulate-stage`) over WebSocket: the
//! defects of issue 20 (an e-stop or a stop just after Start, a Load
//! after a run, big files beside a run, SIGTERM mid-run) and a short slice
//! of random interleavings of three clients.
#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::{Duration, Instant};

use piezolab_core::protocol::lab::{self, ClientMsg, ErrorCode, Role, ServerMsg};
use piezolab_core::safety::TripReason;

mod common;

use common::emulator::Emulator;
use common::lab::{Lab, experiment};
use common::serve::Bridge;

/// The two backends: sim, and serial through an emulator (kept alive).
fn backends() -> Vec<(Option<Emulator>, Vec<String>)> {
    let emu = Emulator::quiet(&["--stay"]);
    let serial = vec!["--backend".to_string(), emu.backend()];
    vec![(None, vec![]), (Some(emu), serial)]
}

fn args(a: &[String]) -> Vec<&str> {
    a.iter().map(String::as_str).collect()
}

/// Defect 1: an e-stop from an observer sent right after the controller's
/// Start (while the run is being built) trips that run at once, and the
/// controller's own Stop right after Start stops it: neither is lost, with
/// the sim backend and with `serial:` (whose start takes longer).
#[tokio::test]
async fn defect1_estop_or_stop_right_after_start_is_never_lost() {
    for (_emu, extra) in backends() {
        let b = Bridge::start(&args(&extra));
        let (mut c, _) = Lab::hello(&b).await;
        let (mut o, _) = Lab::hello(&b).await;
        // EStop from the observer, sent as soon as the Start is taken: its
        // Ack is the bridge's word that the Start came first (two sockets
        // have no order of their own; an e-stop that arrives before the
        // Start rightly leaves the next Start free to run).
        c.request(ClientMsg::Load {
            text: experiment(5.0, 1e-3),
        })
        .await
        .unwrap();
        let start = c.send(&ClientMsg::Start).await;
        c.reply(start).await.unwrap();
        let estop = o.send(&ClientMsg::EStop).await;
        o.reply(estop).await.unwrap();
        let s = c.summary_of(None).await;
        let samples = s["samples"].as_u64().unwrap();
        assert!(
            samples < 100,
            "{extra:?}: the e-stop was lost: {samples} samples"
        );
        assert!(
            c.trips().iter().any(|t| t.1 == TripReason::ESTOP),
            "{extra:?}: no e-stop trip: {:?}",
            c.trips()
        );
        // The controller's Stop, sent as soon as its Start.
        c.seen.clear();
        c.request(ClientMsg::Load {
            text: experiment(5.0, 1e-3),
        })
        .await
        .unwrap();
        let start = c.send(&ClientMsg::Start).await;
        let stop = c.send(&ClientMsg::Stop).await;
        c.reply(start).await.unwrap();
        c.reply(stop).await.unwrap();
        let s = c.summary_of(None).await;
        let samples = s["samples"].as_u64().unwrap();
        assert!(
            samples < 100,
            "{extra:?}: the stop was lost: {samples} samples"
        );
    }
}

/// Defect 2: after a run that ended without a trip, an observer's Load
/// does not start a run; it waits for the controller's Start.
#[tokio::test]
async fn defect2_an_observers_load_after_a_run_waits_for_start() {
    let b = Bridge::start(&[]);
    let (mut c, _) = Lab::hello(&b).await;
    let (mut o, _) = Lab::hello(&b).await;
    c.request(ClientMsg::Load {
        text: experiment(0.05, 5e-4),
    })
    .await
    .unwrap();
    c.request(ClientMsg::Start).await.unwrap();
    let s = c.summary_of(None).await;
    assert!(s["trips"].as_array().is_none_or(|t| t.is_empty()), "{s}");
    o.request(ClientMsg::Load {
        text: experiment(0.05, 5e-4),
    })
    .await
    .unwrap();
    let until = Instant::now() + Duration::from_millis(800);
    while let Some(_m) = o
        .recv_within(until.saturating_duration_since(Instant::now()))
        .await
    {}
    assert_eq!(
        o.started().len(),
        1,
        "the observer's Load ran with no Start"
    );
    c.request(ClientMsg::Start).await.unwrap();
    loop {
        if matches!(o.recv().await, ServerMsg::Summary { .. }) && o.started().len() == 2 {
            break;
        }
    }
}

/// A big experiment file refused at its end (an unknown key after a long
/// inline reference): megabytes to read.
fn big_refused_file(values: usize) -> String {
    let mut s = String::from(
        r#"{"run": {"sample_time_s": 0.0005, "duration_s": 1.0}, "controller": {"kind": "pid"},
"reference": {"kind": "samples", "values_um": ["#,
    );
    for i in 0..values {
        if i > 0 {
            s.push(',');
        }
        s.push_str("1.2345");
    }
    s.push_str(r#"]}, "not_a_key": 1}"#);
    s
}

/// Defect 3: two observers sending large files (refused at their end)
/// while the controller's run drives the stage never trip it: files are
/// read off the session's lock, one at a time, and the controller's
/// heartbeats reach the watchdog meanwhile.
#[tokio::test]
async fn defect3_big_files_from_observers_never_trip_the_controllers_run() {
    let b = Bridge::start(&["--watchdog-ms", "300"]);
    let (mut c, _) = Lab::hello(&b).await;
    let file = big_refused_file(800_000);
    assert!(file.len() > 5_000_000);
    let mut observers = Vec::new();
    for _ in 0..2 {
        observers.push(Lab::hello(&b).await.0);
    }
    c.request(ClientMsg::Load {
        text: experiment(4.0, 5e-4),
    })
    .await
    .unwrap();
    c.request(ClientMsg::Start).await.unwrap();
    loop {
        if matches!(c.recv().await, ServerMsg::RunStarted { .. }) {
            break;
        }
    }
    let senders: Vec<_> = observers
        .into_iter()
        .map(|mut o| {
            let f = file.clone();
            tokio::spawn(async move {
                let mut refused = 0;
                for _ in 0..2 {
                    let r = o.request(ClientMsg::Load { text: f.clone() }).await;
                    assert_eq!(r.map_err(|e| e.0), Err(ErrorCode::Refused));
                    refused += 1;
                }
                refused
            })
        })
        .collect();
    let s = c.summary_of(None).await;
    assert!(
        s["trips"].as_array().is_none_or(|t| t.is_empty()),
        "the controller's run tripped: {}",
        s["trips"]
    );
    assert_eq!(s["samples"].as_u64(), Some(8000));
    for t in senders {
        assert_eq!(t.await.unwrap(), 2);
    }
}

/// Defect 4: the queue's memory is bounded in bytes per client: a client
/// that sends file after file without waiting (each held while it waits to
/// be read) is refused `Busy`, naming the bound, past 64 MiB; every request
/// still gets its one reply, and the connection stays up.
#[tokio::test]
async fn defect4_a_client_past_its_memory_bound_is_refused_busy() {
    let b = Bridge::start(&[]);
    let (mut c, _) = Lab::hello(&b).await;
    let file = big_refused_file(1_150_000);
    assert!(file.len() > 8_000_000 && file.len() < lab::MAX_TEXT);
    let mut seqs = Vec::new();
    for _ in 0..10 {
        seqs.push(c.send(&ClientMsg::Load { text: file.clone() }).await);
    }
    // Replies in any order: a refusal past the bound comes at once, a
    // file's after it is read.
    let reply_of = |c: &Lab, seq: u32| {
        c.seen.iter().find_map(|m| match m {
            ServerMsg::Ack { seq: s } if *s == seq => Some(Ok(())),
            ServerMsg::Error { seq: s, code, .. } if *s == seq => Some(Err(*code)),
            _ => None,
        })
    };
    let deadline = Instant::now() + Duration::from_secs(120);
    while seqs.iter().any(|&s| reply_of(&c, s).is_none()) {
        assert!(Instant::now() < deadline, "replies missing: {}", b.stderr());
        c.recv().await;
    }
    let mut busy = 0;
    for &seq in &seqs {
        match reply_of(&c, seq).unwrap() {
            Err(ErrorCode::Busy) => busy += 1,
            Err(ErrorCode::Refused) => {}
            other => panic!("request {seq}: {other:?}"),
        }
    }
    assert!(busy > 0, "ten 8 MB files in flight and none refused busy");
    let msg = c
        .seen
        .iter()
        .find_map(|m| match m {
            ServerMsg::Error {
                code: ErrorCode::Busy,
                message,
                ..
            } => Some(message.clone()),
            _ => None,
        })
        .unwrap();
    assert!(msg.contains("MiB"), "{msg}");
    c.request(ClientMsg::Heartbeat).await.unwrap();
}

/// Defect 10: SIGTERM to `serve` mid-run: the run is stopped and parked,
/// and every client that saw it start gets its Summary before the
/// connection closes, a client that reads slowly too.
///
/// The observer reads nothing for 3 s before the signal (a small receive
/// buffer of its own, so that its socket is soon full): 3 s of 20 kHz
/// rows, about 3 MB, are more than the bridge's send buffer holds (with 1 s
/// they all fitted and the old shutdown passed), so the bridge's writer
/// for it is blocked and its frames, at the end the Summary, wait in its
/// queue. The observer reads again only once the
/// bridge has had time to park and exit: a bridge that exits as soon as
/// the stage is parked, with the Summary still queued, loses it; one that
/// flushes every client before it exits delivers it.
#[tokio::test]
async fn defect10_sigterm_mid_run_sends_every_client_the_summary() {
    const STALL_S: u64 = 3;
    let dir = common::tmpdir("rules-term");
    let mut b = Bridge::start(&["--record-dir", dir.to_str().unwrap()]);
    let (mut c, _) = Lab::hello(&b).await;
    let (mut o, _) = Lab::hello_with_rcvbuf(&b, 4096).await;
    // 20 kHz: about 1 MB/s of telemetry to each client.
    c.request(ClientMsg::Load {
        text: experiment(60.0, 5e-5),
    })
    .await
    .unwrap();
    c.request(ClientMsg::Start).await.unwrap();
    for l in [&mut c, &mut o] {
        loop {
            if matches!(l.recv().await, ServerMsg::Telemetry { .. }) {
                break;
            }
        }
    }
    // The observer stalls; the controller keeps its run alive.
    let stall = Instant::now() + Duration::from_secs(STALL_S);
    while Instant::now() < stall {
        c.send(&ClientMsg::Heartbeat).await;
        let beat = Instant::now() + Duration::from_millis(100);
        while let Some(left) = beat.checked_duration_since(Instant::now()) {
            if c.recv_within(left).await.is_none() {
                break;
            }
        }
    }
    // Still running: the signal, not a trip, ends it.
    assert!(
        c.trips().is_empty()
            && !c
                .seen
                .iter()
                .any(|m| matches!(m, ServerMsg::Summary { .. })),
        "the run ended before the signal: {:?} {}",
        c.trips(),
        b.stderr()
    );
    let ok = Command::new("kill")
        .args(["-TERM", &b.child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let summary_of = |l: &Lab| {
        l.seen.iter().find_map(|m| match m {
            ServerMsg::Summary { json, .. } => Some(json.clone()),
            _ => None,
        })
    };
    // The controller reads on; the observer only after a pause longer
    // than a park and an exit take.
    while c.recv_within(Duration::from_secs(10)).await.is_some() {}
    tokio::time::sleep(Duration::from_millis(500)).await;
    while o.recv_within(Duration::from_secs(10)).await.is_some() {}
    for (who, l) in [("controller", &c), ("observer", &o)] {
        let s: serde_json::Value = serde_json::from_str(
            &summary_of(l)
                .unwrap_or_else(|| panic!("the {who} got no Summary before the socket closed")),
        )
        .unwrap();
        assert!(s["samples"].as_u64().unwrap() < 1_200_000, "{s}");
    }
    let status = b.child.wait().unwrap();
    assert_eq!(status.code(), Some(0));
}

/// A tiny xorshift: the interleavings are random but replayable by seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

/// A short slice of the property test against the real bridge: three
/// clients send random requests (each waits for its reply), with the sim
/// backend and with `serial:`; every request gets exactly one reply, at
/// most one client holds control, and every run a client saw start ends
/// (Summary) for it once everything is stopped.
#[tokio::test]
async fn random_interleavings_over_websocket() {
    for (_emu, extra) in backends() {
        let b = Bridge::start(&args(&extra));
        let mut clients = Vec::new();
        for _ in 0..3 {
            clients.push(Lab::hello(&b).await.0);
        }
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut roles: Vec<Role> = Vec::new();
        let mut requests = 0;
        let deadline = Instant::now() + Duration::from_secs(3);
        while Instant::now() < deadline {
            let i = (rng.next() % 3) as usize;
            let msg = match rng.next() % 10 {
                0 | 1 => ClientMsg::Load {
                    text: experiment(0.05, 1e-3),
                },
                2 | 3 => ClientMsg::Start,
                4 => ClientMsg::Stop,
                5 => ClientMsg::EStop,
                6 => ClientMsg::TakeControl,
                7 => ClientMsg::Release,
                8 => ClientMsg::Cancel {
                    run: (rng.next() % 8) as u32,
                },
                _ => ClientMsg::Heartbeat,
            };
            let c = &mut clients[i];
            let seq = c.send(&msg).await;
            // Exactly one reply: the first; a second would show below.
            c.reply(seq).await.ok();
            requests += 1;
            roles.clear();
            for c in &clients {
                let last = c.seen.iter().rev().find_map(|m| match m {
                    ServerMsg::Welcome { role, .. } | ServerMsg::Role { role } => Some(*role),
                    _ => None,
                });
                roles.extend(last);
            }
            let n = roles.iter().filter(|r| **r == Role::Controller).count();
            assert!(
                n <= 1,
                "{extra:?}: {n} controllers after {requests} requests"
            );
        }
        // Stop everything, let every run end, and count.
        for c in clients.iter_mut() {
            let _ = c.request(ClientMsg::EStop).await;
        }
        for c in clients.iter_mut() {
            while c.recv_within(Duration::from_millis(600)).await.is_some() {}
        }
        for (n, c) in clients.iter().enumerate() {
            let mut replies: std::collections::BTreeMap<u32, usize> = Default::default();
            for m in &c.seen {
                if let ServerMsg::Ack { seq } | ServerMsg::Error { seq, .. } = m
                    && *seq != 0
                {
                    *replies.entry(*seq).or_default() += 1;
                }
            }
            assert!(
                replies.values().all(|&k| k == 1),
                "{extra:?}: client {n}: a request answered twice"
            );
            assert_eq!(
                replies.len() as u32,
                c.seq,
                "{extra:?}: client {n}: a reply missing"
            );
            for run in c.started() {
                assert!(
                    c.seen
                        .iter()
                        .any(|m| matches!(m, ServerMsg::Summary { run: r, .. } if *r == run)),
                    "{extra:?}: client {n} saw run {run} start and never end"
                );
            }
        }
        println!(
            "websocket interleavings {extra:?}: {requests} random requests from 3 clients, {} runs",
            clients.iter().map(|c| c.started().len()).max().unwrap_or(0)
        );
    }
}
