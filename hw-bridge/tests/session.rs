//! `hw-bridge serve`'s session, from outside: WebSocket clients of the lab
//! protocol run experiments on the simulated stage and watch them; the
//! watchdog, the e-stop, control hand-over and bad frames.
#![allow(clippy::unwrap_used)]

use std::time::{Duration, Instant};

use futures_util::SinkExt;
use piezolab_core::protocol::lab::{self, ClientMsg, ErrorCode, Role, ServerMsg};
use piezolab_core::runner::Digest;
use piezolab_core::safety::TripReason;
use tokio_tungstenite::tungstenite::Message;

mod common;

use common::lab::{Lab, experiment};
use common::serve::Bridge;
use common::{file, json, tmpdir};

/// What a client saw of one run.
#[derive(Debug, Default)]
struct Seen {
    columns: Vec<String>,
    rows: u64,
    digest: Digest,
    gaps: u64,
    trips: Vec<(u64, u16, String)>,
    summary: Option<serde_json::Value>,
    timing: u64,
}

impl Seen {
    /// Takes one message; true once the run's Summary came.
    fn take(&mut self, m: &ServerMsg) -> bool {
        match m {
            ServerMsg::RunStarted { columns, .. } => self.columns = columns.clone(),
            ServerMsg::Telemetry {
                first_k,
                cols,
                values,
                ..
            } => {
                if *first_k != self.rows {
                    self.gaps += 1;
                }
                for row in values.chunks(usize::from(*cols)) {
                    self.digest
                        .push_values(row[0], row[1], row[2], row[3], &row[4..]);
                    self.rows += 1;
                }
            }
            ServerMsg::Trip {
                k, reason, message, ..
            } => self.trips.push((*k, *reason, message.clone())),
            ServerMsg::Timing { .. } => self.timing += 1,
            ServerMsg::Summary { json, .. } => {
                self.summary = Some(serde_json::from_str(json).unwrap());
                return true;
            }
            _ => {}
        }
        false
    }

    fn summary(&self) -> &serde_json::Value {
        self.summary.as_ref().unwrap()
    }
}

/// Watches until the Summary; the controller also sends a Heartbeat every
/// 100 ms (as the lab does) unless `silent`.
async fn watch(c: &mut Lab, silent: bool) -> Seen {
    let mut seen = Seen::default();
    for m in std::mem::take(&mut c.pushed) {
        if seen.take(&m) {
            return seen;
        }
    }
    let mut beat = tokio::time::interval(Duration::from_millis(100));
    loop {
        tokio::select! {
            _ = beat.tick(), if !silent => { c.send(&ClientMsg::Heartbeat).await; }
            m = c.recv() => if seen.take(&m) { return seen; },
        }
    }
}

/// A client runs an experiment and receives every sample; an observer does
/// too; the digest of what they received, the Summary's digest and `hw-bridge
/// run --json`'s of the same file are one.
#[tokio::test]
async fn a_run_reaches_every_client_whole() {
    let text = experiment(0.5, 5e-4);
    let path = file("exp.toml", &text);
    let want = json(&["run", path.to_str().unwrap(), "--json"]);
    let b = Bridge::start(&[]);
    let (mut c, role) = Lab::hello(&b).await;
    assert_eq!(role, Role::Controller);
    let (mut o, role) = Lab::hello(&b).await;
    assert_eq!(role, Role::Observer);
    c.request(ClientMsg::Load { text: text.clone() })
        .await
        .unwrap();
    c.request(ClientMsg::Start).await.unwrap();
    let (mine, theirs) = tokio::join!(watch(&mut c, false), watch(&mut o, true));
    for seen in [&mine, &theirs] {
        assert_eq!(seen.rows, 1000);
        assert_eq!(seen.gaps, 0);
        assert_eq!(&seen.columns[..4], ["y_d_um", "y_um", "u_v", "e_um"]);
        assert_eq!(seen.summary()["digest"], want["digest"]);
        assert_eq!(seen.digest.hex(), want["digest"].as_str().unwrap());
        assert_eq!(seen.summary()["metrics"], want["metrics"]);
        assert!(seen.trips.is_empty(), "{:?}", seen.trips);
        assert!(seen.timing > 0, "no Timing message");
        let t = &seen.summary()["timing"];
        assert!(t["rate_hz"].as_f64().unwrap() > 1500.0, "{t}");
    }
}

/// Malformed, truncated, unknown and text frames each get an Error and the
/// connection stays up; a request before Hello is out of order.
#[tokio::test]
async fn bad_frames_get_errors_and_the_socket_stays_up() {
    let b = Bridge::start(&[]);
    let mut c = Lab::connect(&b).await;
    // Before Hello.
    let err = c.request(ClientMsg::Start).await.unwrap_err();
    assert_eq!(err.0, ErrorCode::OutOfOrder);
    let mut hello = Vec::new();
    ClientMsg::Hello {
        version: lab::VERSION,
        name: "x".into(),
    }
    .encode(5, &mut hello);
    let mut unknown = hello.clone();
    unknown[0] = 0xEE;
    for bad in [
        vec![],
        vec![1, 2, 3],
        hello[..hello.len() - 1].to_vec(),
        unknown,
        vec![0xFF; 4096],
    ] {
        c.send_raw(bad.clone()).await;
        let m = c.recv().await;
        assert!(matches!(m, ServerMsg::Error { .. }), "{bad:?}: {m:?}");
    }
    c.ws.send(Message::text("hello")).await.unwrap();
    assert!(matches!(c.recv().await, ServerMsg::Error { .. }));
    // A bad experiment is refused naming its key.
    c.request(ClientMsg::Hello {
        version: lab::VERSION,
        name: "x".into(),
    })
    .await
    .unwrap();
    let (code, message) = c
        .request(ClientMsg::Load {
            text: "[run]\nsample_time_s = -1\n".into(),
        })
        .await
        .unwrap_err();
    assert_eq!(code, ErrorCode::Refused);
    assert!(message.contains("sample_time_s"), "{message}");
    // Still up.
    c.request(ClientMsg::QueueStatus).await.unwrap();
}

/// A controlling client that goes silent while driving trips the watchdog
/// within a sample of its limit; the output then ramps to the safe value
/// at the slew limit, and the record holds every sample, ramp included.
#[tokio::test]
async fn a_silent_controller_trips_the_watchdog() {
    let dir = tmpdir("rec");
    let b = Bridge::start(&[
        "--watchdog-ms",
        "200",
        "--record-dir",
        dir.to_str().unwrap(),
    ]);
    let (mut c, _) = Lab::hello(&b).await;
    c.request(ClientMsg::Load {
        text: experiment(5.0, 5e-4),
    })
    .await
    .unwrap();
    c.request(ClientMsg::Start).await.unwrap();
    let seen = watch(&mut c, true).await;
    assert_eq!(seen.trips.len(), 1, "{:?}", seen.trips);
    let (k, code, message) = &seen.trips[0];
    assert_eq!(*code, TripReason::WATCHDOG);
    // Silent since the run began (the watchdog watches from sample 0):
    // 200 ms is 400 samples at 2 kHz; the first sample past it trips.
    assert!((400..=402).contains(k), "tripped at {k}");
    let after: f64 = message
        .split("tripped ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(after <= 2.0, "{message}");
    eprintln!("watchdog: tripped at sample {k}, {after} samples after the limit");
    assert_eq!(seen.summary()["samples"].as_u64(), Some(*k));
    // The record: every run row, then the ramp down to u_safe = 0 V.
    let csv = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "csv"))
        .unwrap();
    let text = std::fs::read_to_string(csv).unwrap();
    let u: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(3).unwrap().parse().unwrap())
        .collect();
    assert!(u.len() as u64 > *k, "no ramp rows recorded");
    let slew = 1.5e5 * 5e-4;
    for w in u[*k as usize..].windows(2) {
        assert!(w[1] <= w[0] && w[0] - w[1] <= slew + 1e-9, "{w:?}");
    }
    assert_eq!(*u.last().unwrap(), 0.0);
}

/// An e-stop from any client (here an observer) trips the run at the next
/// sample after it was raised.
#[tokio::test]
async fn estop_takes_effect_within_one_sample() {
    let b = Bridge::start(&[]);
    let (mut c, _) = Lab::hello(&b).await;
    let (mut o, _) = Lab::hello(&b).await;
    c.request(ClientMsg::Load {
        text: experiment(5.0, 5e-4),
    })
    .await
    .unwrap();
    c.request(ClientMsg::Start).await.unwrap();
    let controller = tokio::spawn(async move { watch(&mut c, false).await });
    // Let it run a little, then stop it from the observer.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(300) {
        o.recv().await;
    }
    o.request(ClientMsg::EStop).await.unwrap();
    let seen = controller.await.unwrap();
    assert_eq!(seen.trips.len(), 1);
    let (k, code, _) = &seen.trips[0];
    assert_eq!(*code, TripReason::ESTOP);
    let line = b.wait_log("EMERGENCY STOP");
    let raised: u64 = line
        .lines()
        .find(|l| l.contains("EMERGENCY STOP"))
        .and_then(|l| l.rsplit(' ').next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        *k >= raised && *k - raised <= 1,
        "raised after {raised}, tripped at {k}"
    );
    eprintln!("e-stop: raised after sample {raised}, tripped at sample {k}");
}

/// Control passes on when the controller releases it or disconnects, and a
/// run it drives is stopped (parked) first; an observer cannot start runs.
#[tokio::test]
async fn control_passes_on_and_parks_first() {
    let b = Bridge::start(&[]);
    let (mut a, _) = Lab::hello(&b).await;
    let (mut o, role) = Lab::hello(&b).await;
    assert_eq!(role, Role::Observer);
    assert_eq!(
        o.request(ClientMsg::Start).await.unwrap_err().0,
        ErrorCode::NotController
    );
    a.request(ClientMsg::Load {
        text: experiment(5.0, 5e-4),
    })
    .await
    .unwrap();
    a.request(ClientMsg::Start).await.unwrap();
    // Wait until the run is on, then the controller disconnects.
    loop {
        if matches!(a.recv().await, ServerMsg::Telemetry { .. }) {
            break;
        }
    }
    drop(a);
    let mut seen = Seen::default();
    let mut role = None;
    while seen.summary.is_none() || role.is_none() {
        let m = o.recv().await;
        if let ServerMsg::Role { role: r } = m {
            role = Some(r);
        }
        seen.take(&m);
    }
    assert_eq!(role, Some(Role::Controller));
    let s = seen.summary();
    assert!(s["samples"].as_u64().unwrap() < 10_000, "{s}");
    assert!(
        s["warnings"].to_string().contains("stopped at sample"),
        "{s}"
    );
    b.wait_log("disconnected while run 1 drives the stage: stopping it");
}

/// Ten observers while the loop runs at 10 kHz: each receives every sample,
/// and the loop keeps its schedule (overruns are this machine's own, see
/// `rt-bench`; here only a gross loss would fail).
#[tokio::test]
async fn ten_observers_at_10_khz() {
    let b = Bridge::start(&[]);
    let (mut c, _) = Lab::hello(&b).await;
    let mut observers = Vec::new();
    for _ in 0..10 {
        observers.push(Lab::hello(&b).await.0);
    }
    c.request(ClientMsg::Load {
        text: experiment(1.0, 1e-4),
    })
    .await
    .unwrap();
    c.request(ClientMsg::Start).await.unwrap();
    let t0 = Instant::now();
    let mut tasks = Vec::new();
    for mut o in observers {
        tasks.push(tokio::spawn(async move { watch(&mut o, true).await }));
    }
    let mine = watch(&mut c, false).await;
    let wall = t0.elapsed();
    for t in tasks {
        let seen = t.await.unwrap();
        assert_eq!(seen.rows, 10_000);
        assert_eq!(seen.gaps, 0);
        assert_eq!(seen.digest.hex(), mine.digest.hex());
    }
    let timing = &mine.summary()["timing"];
    let overruns = timing["overruns"].as_u64().unwrap();
    eprintln!(
        "10 observers at 10 kHz: {} rows each in {wall:?} ({:.0} rows/s to every observer), timing {timing}",
        mine.rows,
        mine.rows as f64 / wall.as_secs_f64()
    );
    assert!(overruns < 2_000, "{timing}");
}

/// The record CSV in `dir` once it has more than `rows` rows (waits up to
/// 60 s); returns its path and the rows seen.
fn wait_record(dir: &std::path::Path, rows: usize) -> (std::path::PathBuf, usize) {
    let t0 = Instant::now();
    loop {
        let csv = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|x| x == "csv"));
        if let Some(p) = csv {
            let n = std::fs::read_to_string(&p)
                .unwrap_or_default()
                .matches('\n')
                .count()
                .saturating_sub(1);
            if n > rows {
                return (p, n);
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no record in {dir:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// `hw-bridge run FILE --json --paced --record-dir DIR`, stdout to `out`.
fn recorded_run(
    dir: &std::path::Path,
    exp: &std::path::Path,
    out: std::process::Stdio,
) -> std::process::Child {
    std::process::Command::new(common::BIN)
        .arg("run")
        .arg(exp)
        .args(["--json", "--paced", "--record-dir"])
        .arg(dir)
        .stdout(out)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap()
}

/// Sends SIGTERM to a process.
fn sigterm(pid: u32) {
    let ok = std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -TERM {pid}");
}

/// Every line a whole row of `cols` numbers, k = 0, 1, … at t = k·ts; the
/// u column of each row.
fn record_rows(text: &str, cols: usize, ts: f64) -> Vec<f64> {
    assert!(text.ends_with('\n'), "torn last row");
    let mut lines = text.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .starts_with("t_s,y_d_um,y_um,u_v,e_um")
    );
    lines
        .enumerate()
        .map(|(k, l)| {
            let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            assert_eq!(f.len(), cols, "row {k}: {l}");
            assert_eq!(f[0], k as f64 * ts, "row {k}: {l}");
            f[3]
        })
        .collect()
}

/// `kill -9` of `hw-bridge run --paced --record-dir` mid-run: the CSV holds
/// every row seen in it before the kill, consecutive from k = 0, and no
/// torn row.
#[test]
fn a_killed_run_keeps_its_record() {
    let dir = tmpdir("kill9");
    let exp = file("long.toml", &experiment(60.0, 5e-4));
    let mut child = recorded_run(&dir, &exp, std::process::Stdio::null());
    let (csv, seen) = wait_record(&dir, 1000);
    child.kill().unwrap();
    child.wait().unwrap();
    let rows = record_rows(&std::fs::read_to_string(csv).unwrap(), 8, 5e-4);
    assert!(
        rows.len() >= seen,
        "{} rows after the kill, {seen} before",
        rows.len()
    );
}

/// SIGTERM stops the run: the output ramps to the safe value, the stage is
/// parked, the record holds every sample (ramp included) and says finished,
/// and the status is 1 (the run stopped early).
#[test]
fn sigterm_parks_and_keeps_every_sample() {
    let dir = tmpdir("term");
    let exp = file("long.toml", &experiment(60.0, 5e-4));
    let child = recorded_run(&dir, &exp, std::process::Stdio::piped());
    let (csv, _) = wait_record(&dir, 1000);
    sigterm(child.id());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let run = summary["samples"].as_u64().unwrap() as usize;
    let u = record_rows(&std::fs::read_to_string(&csv).unwrap(), 8, 5e-4);
    assert!(u.len() > run, "no ramp after sample {run}");
    assert_eq!(*u.last().unwrap(), 0.0, "not parked at 0 V");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(csv.with_extension("json")).unwrap())
            .unwrap();
    assert_eq!(doc["status"], "finished");
    assert_eq!(doc["rows_written"].as_u64(), Some(u.len() as u64));
    assert_eq!(doc["rows_dropped"].as_u64(), Some(0));
}

/// The lab's PSO through the bridge: a queued tuning runs every particle on
/// the stage as a run of its own (streamed like any), reports its progress
/// after each iteration and its result to every client.
#[tokio::test]
async fn a_tuning_runs_its_particles_on_the_stage() {
    let b = Bridge::start(&[]);
    let (mut c, _) = Lab::hello(&b).await;
    let (o, _) = Lab::hello(&b).await;
    let request = r#"{"population": 2, "iterations": 1, "seed": 3, "objective": "rmste"}"#;
    // A bad request is refused naming what is wrong.
    let (code, message) = c
        .request(ClientMsg::Tune {
            text: experiment(0.05, 5e-4),
            request: r#"{"populaton": 2}"#.into(),
        })
        .await
        .unwrap_err();
    assert_eq!(code, ErrorCode::Refused);
    assert!(message.contains("populaton"), "{message}");
    c.request(ClientMsg::Tune {
        text: experiment(0.05, 5e-4),
        request: request.into(),
    })
    .await
    .unwrap();
    c.request(ClientMsg::Start).await.unwrap();
    let watch_tuning = |mut l: Lab, beat: bool| async move {
        let (mut progress, mut summaries) = (Vec::new(), 0);
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        let mut pending = std::mem::take(&mut l.pushed);
        pending.reverse();
        loop {
            let m = match pending.pop() {
                Some(m) => m,
                None => tokio::select! {
                    _ = tick.tick(), if beat => { l.send(&ClientMsg::Heartbeat).await; continue; }
                    m = l.recv() => m,
                },
            };
            match m {
                ServerMsg::TuneProgress {
                    iteration,
                    evaluations,
                    best_cost,
                    ..
                } => {
                    progress.push((iteration, evaluations, best_cost));
                }
                ServerMsg::Summary { .. } => summaries += 1,
                ServerMsg::TuneResult { json, .. } => {
                    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
                    return (progress, summaries, v);
                }
                _ => {}
            }
        }
    };
    let (mine, theirs) = tokio::join!(watch_tuning(c, true), watch_tuning(o, false));
    for (progress, summaries, result) in [mine, theirs] {
        assert_eq!(progress.iter().map(|p| p.0).collect::<Vec<_>>(), [0, 1]);
        assert_eq!(progress.last().unwrap().1, 4);
        // Four particles and the tuned file's closing run, each a run.
        assert_eq!(summaries, 5);
        assert_eq!(result["evaluations"], 4);
        assert_eq!(result["objective"], "rmste");
        let best = result["best_cost"].as_f64().unwrap();
        assert_eq!(best, progress.last().unwrap().2);
        assert!(best.is_finite() && best < 1.0, "{result}");
    }
}

/// SIGTERM to `serve` while a run drives the stage: the run is stopped, the
/// output ramps to the safe value, the stage is parked and the record
/// closed with every sample before the process exits.
#[tokio::test]
async fn sigterm_to_serve_parks_the_running_stage() {
    let dir = tmpdir("serve-term");
    let mut b = Bridge::start(&["--record-dir", dir.to_str().unwrap()]);
    let (mut c, _) = Lab::hello(&b).await;
    c.request(ClientMsg::Load {
        text: experiment(60.0, 5e-4),
    })
    .await
    .unwrap();
    c.request(ClientMsg::Start).await.unwrap();
    let beat = tokio::spawn(async move {
        loop {
            c.send(&ClientMsg::Heartbeat).await;
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
    let (csv, _) = tokio::task::spawn_blocking({
        let dir = dir.clone();
        move || wait_record(&dir, 1000)
    })
    .await
    .unwrap();
    sigterm(b.child.id());
    let status = tokio::task::spawn_blocking(move || b.child.wait().unwrap())
        .await
        .unwrap();
    beat.abort();
    assert_eq!(status.code(), Some(0));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(csv.with_extension("json")).unwrap())
            .unwrap();
    assert_eq!(doc["status"], "finished");
    let run = doc["summary"]["samples"].as_u64().unwrap() as usize;
    assert!(run < 120_000, "the run was not stopped: {run}");
    let u = record_rows(&std::fs::read_to_string(&csv).unwrap(), 8, 5e-4);
    assert!(u.len() > run, "no ramp after sample {run}");
    assert_eq!(*u.last().unwrap(), 0.0, "not parked at 0 V");
}

/// A Stop during a tuning on the stage ends it with the best so far: the
/// particle it cut short is the last run, and the result says stopped.
#[tokio::test]
async fn a_stopped_tuning_keeps_its_best() {
    let b = Bridge::start(&[]);
    let (mut c, _) = Lab::hello(&b).await;
    c.request(ClientMsg::Tune {
        text: experiment(0.2, 5e-4),
        request: r#"{"population": 2, "iterations": 5, "seed": 3}"#.into(),
    })
    .await
    .unwrap();
    c.request(ClientMsg::Start).await.unwrap();
    // After the initial evaluation, stop (as the lab's Stop button does).
    loop {
        if matches!(c.recv().await, ServerMsg::TuneProgress { .. }) {
            break;
        }
    }
    c.request(ClientMsg::Stop).await.unwrap();
    // The result is pushed to every client and may overtake the Stop's Ack.
    let mut early = c.take_pushed().into_iter().find_map(|m| match m {
        ServerMsg::TuneResult { json, .. } => Some(json),
        _ => None,
    });
    let mut started_after_stop = 0;
    let deadline = Instant::now() + Duration::from_secs(60);
    let result = loop {
        if let Some(json) = early.take() {
            break serde_json::from_str::<serde_json::Value>(&json).unwrap();
        }
        assert!(
            Instant::now() < deadline,
            "no TuneResult within 60 s of the Stop: {}",
            b.stderr()
        );
        match c.recv().await {
            ServerMsg::RunStarted { .. } => started_after_stop += 1,
            ServerMsg::TuneResult { json, .. } => {
                break serde_json::from_str::<serde_json::Value>(&json).unwrap();
            }
            ServerMsg::Error { message, .. } => panic!("{message}"),
            _ => {}
        }
        c.send(&ClientMsg::Heartbeat).await;
    };
    assert!(
        started_after_stop <= 1,
        "{started_after_stop} runs after the Stop"
    );
    assert_eq!(result["stopped"], true, "{result}");
    assert!(result["evaluations"].as_u64().unwrap() < 12, "{result}");
    assert!(result["best_cost"].as_f64().unwrap() < 1.0, "{result}");
    assert!(result["metrics"]["rmste_um"].as_f64().unwrap().is_finite());
}

/// A SetParam during a tuning is refused, saying why: the swarm sets every
/// particle's parameters itself (a change from outside would give the
/// particle's cost to parameters it does not report).
#[tokio::test]
async fn set_param_during_a_tuning_is_refused_with_its_reason() {
    let b = Bridge::start(&[]);
    let (mut c, _) = Lab::hello(&b).await;
    c.request(ClientMsg::Tune {
        text: experiment(0.5, 5e-4),
        request: r#"{"population": 2, "iterations": 1, "seed": 3}"#.into(),
    })
    .await
    .unwrap();
    c.request(ClientMsg::Start).await.unwrap();
    // A particle is on the stage once its samples stream.
    let mut pending = std::mem::take(&mut c.pushed);
    pending.reverse();
    loop {
        let m = match pending.pop() {
            Some(m) => m,
            None => c.recv().await,
        };
        if matches!(m, ServerMsg::Telemetry { .. }) {
            break;
        }
    }
    let (code, message) = c
        .request(ClientMsg::SetParam {
            name: "lambda".into(),
            value: 1.0,
        })
        .await
        .unwrap_err();
    assert_eq!(code, ErrorCode::Refused, "{message}");
    assert!(
        message.contains("is a tuning") && message.contains("itself"),
        "{message}"
    );
    c.request(ClientMsg::Stop).await.unwrap();
}
