//! The real-time thread and the recorder through the binary: the jitter
//! benchmark's report, a complete record, and a record killed with SIGKILL
//! mid-run (no torn row, consecutive samples, nothing lost that was seen);
//! and core's closed loop on the real-time thread through a stall.
#![allow(clippy::unwrap_used)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use piezolab_core::runner::{ClosedLoop, State};
use piezolab_core::safety::TripReason;
use piezolab_core::stage::{Stage, StageError, StageInfo};
use piezolab_core::{Experiment, ExperimentFile};
use piezolab_hw_bridge::realtime::{self, Body, Flow, RtConfig, Tick};

mod common;

use common::{BIN, json, tmpdir};

/// The rows of a record CSV: asserts the header, that every line is a whole
/// row (ends with a newline, all columns, each a number), and that the rows
/// are k = 0, 1, 2, … with t = k·ts written as core writes it. Returns the
/// row count.
fn check_rows(csv: &str, ts: f64) -> usize {
    assert!(
        csv.ends_with('\n'),
        "torn last row: {:?}",
        csv.lines().last()
    );
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t_s,y_d_um,y_um,u_v,e_um,phase"));
    let mut n = 0;
    for (k, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 6, "row {k}: {line:?}");
        assert_eq!(f[0], format!("{}", k as f64 * ts), "row {k}: {line:?}");
        for x in &f[1..] {
            x.parse::<f64>()
                .unwrap_or_else(|_| panic!("row {k}: {line:?}"));
        }
        n += 1;
    }
    n
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// `rt-bench --json` reports the timing object the summary carries, and
/// what the OS granted.
#[test]
fn rt_bench_reports_timing() {
    let v = json(&[
        "rt-bench",
        "--rate-hz",
        "2000",
        "--seconds",
        "0.05",
        "--json",
        "--no-rt",
    ]);
    assert_eq!(v["timing"]["samples"], 100);
    for key in ["p50", "p99", "p999", "max"] {
        assert!(
            v["timing"]["jitter_us"][key].as_f64().unwrap() >= 0.0,
            "{v}"
        );
    }
    assert!(v["timing"]["rate_hz"].as_f64().unwrap() > 0.0, "{v}");
    assert!(v["timing"]["overruns"].is_u64(), "{v}");
    assert_eq!(v["fifo"], false);
    assert_eq!(v["memory_locked"], false);
    // What explains a stall: the thread's counters and the machine's.
    assert_eq!(v["usage"]["policy"], "SCHED_OTHER", "{v}");
    assert_eq!(v["usage"]["fifo_priority"], 0, "{v}");
    assert_eq!(v["usage"]["timer_slack_ns"], 1, "{v}");
    for key in [
        "missed_periods",
        "minor_faults",
        "major_faults",
        "involuntary_switches",
    ] {
        assert!(v["usage"][key].is_u64(), "{key}: {v}");
    }
    assert!(v["usage"]["cpu_us"].as_f64().unwrap() > 0.0, "{v}");
    assert!(
        v["machine"]["steal_ms"]
            .as_array()
            .is_some_and(|a| !a.is_empty()),
        "{v}"
    );
}

/// A record run to its end holds every sample, and its JSON is the summary.
#[test]
fn record_demo_complete() {
    let dir = tmpdir("record-complete");
    let out = Command::new(BIN)
        .args(["record-demo", "--record-dir"])
        .arg(&dir)
        .args(["--rate-hz", "5000", "--seconds", "0.2", "--no-rt"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let mut lines = stdout.lines();
    let csv_path = lines.next().unwrap().to_string();
    let report: serde_json::Value = serde_json::from_str(lines.next().unwrap()).unwrap();
    let json_path = csv_path.strip_suffix(".csv").unwrap().to_string() + ".json";
    let doc = read_json(Path::new(&json_path));
    assert_eq!(doc["status"], "finished");
    let ts = doc["ts_s"].as_f64().unwrap();
    let n = check_rows(&std::fs::read_to_string(&csv_path).unwrap(), ts);
    assert_eq!(n, 1000);
    assert_eq!(doc["rows_written"], 1000);
    assert_eq!(doc["rows_dropped"], 0);
    assert_eq!(doc["timing"]["samples"], 1000);
    assert_eq!(report["rows_written"], 1000);
}

/// `kill -9` mid-run: the CSV holds no torn row, its rows are consecutive
/// from k = 0, and it holds at least every row that was seen in it just
/// before the kill. The JSON still says "running" (the run never ended).
#[test]
fn record_survives_kill_9() {
    let dir = tmpdir("record-kill9");
    let mut child = Command::new(BIN)
        .args(["record-demo", "--record-dir"])
        .arg(&dir)
        .args(["--rate-hz", "20000", "--seconds", "600", "--no-rt"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    let csv_path = first.trim_end().to_string();
    let json_path = csv_path.strip_suffix(".csv").unwrap().to_string() + ".json";
    // Wait until the file holds more than 1000 rows (a bound only so that a
    // broken recorder fails the test instead of hanging it).
    let give_up = Instant::now() + Duration::from_secs(120);
    let seen = loop {
        let text = std::fs::read_to_string(&csv_path).unwrap_or_default();
        let rows = text.matches('\n').count().saturating_sub(1);
        if rows > 1000 {
            break rows;
        }
        assert!(Instant::now() < give_up, "only {rows} rows after 120 s");
        std::thread::sleep(Duration::from_millis(5));
    };
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(!status.success());
    let doc = read_json(Path::new(&json_path));
    assert_eq!(doc["status"], "running");
    let ts = doc["ts_s"].as_f64().unwrap();
    let n = check_rows(&std::fs::read_to_string(&csv_path).unwrap(), ts);
    assert!(n >= seen, "{n} rows after the kill, {seen} seen before");
}

/// A stage that logs every output with the instant it was written, stalls
/// its `stall_at`-th read by `stall`, counts parks, and slews at 2000 V/s
/// (1 V a sample at 2 kHz), so that the guard's slew limit binds.
struct StallingStage {
    inner: Box<dyn Stage>,
    reads: u64,
    stall_at: u64,
    stall: Duration,
    log: Arc<Mutex<StageLog>>,
}

#[derive(Default)]
struct StageLog {
    writes: Vec<(Instant, f64)>,
    parks: u32,
}

impl Stage for StallingStage {
    fn info(&self) -> StageInfo {
        let mut info = self.inner.info();
        info.limits.slew_v_per_s = 2000.0;
        info
    }
    fn read(&mut self) -> Result<f64, StageError> {
        self.reads += 1;
        if self.reads == self.stall_at {
            std::thread::sleep(self.stall);
        }
        self.inner.read()
    }
    fn write(&mut self, u_v: f64) -> Result<(), StageError> {
        self.log.lock().unwrap().writes.push((Instant::now(), u_v));
        self.inner.write(u_v)
    }
    fn park(&mut self) -> Result<(), StageError> {
        self.log.lock().unwrap().parks += 1;
        self.inner.park()
    }
}

/// Core's closed loop on the paced real-time thread, with a 5 ms stall
/// (ten periods at 2 kHz) in one read and an e-stop later: the periods the
/// stall covered are skipped, not run in a burst, so the output never gets
/// four writes in one Ts of wall time (with a catch-up, ten samples write
/// within microseconds, each one slew step); the guard still limits every
/// step to one slew step; the e-stop still ramps to the safe value and
/// parks the stage once.
#[test]
fn a_stall_is_skipped_and_the_guard_still_holds() {
    let toml = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/sine-dsmc.toml"
    ))
    .unwrap()
    .replace("duration_s = 1.0", "duration_s = 0.5");
    let exp = Experiment::new(ExperimentFile::from_toml(&toml).unwrap()).unwrap();
    let ts = Duration::from_secs_f64(exp.ts());
    let log = Arc::new(Mutex::new(StageLog::default()));
    let stage = StallingStage {
        inner: exp.sim_stage(),
        reads: 0,
        stall_at: 100,
        stall: Duration::from_millis(5),
        log: Arc::clone(&log),
    };
    let cl = ClosedLoop::new(&exp, Box::new(stage)).unwrap();
    let limits = *cl.guard().limits();
    struct Live {
        cl: ClosedLoop,
        estop_at: u64,
    }
    impl Body for Live {
        fn tick(&mut self, t: &Tick) -> Flow {
            if t.k == self.estop_at {
                self.cl.trip(TripReason::EStop);
            }
            match self.cl.step() {
                Some(_) => Flow::Continue,
                None => Flow::Stop,
            }
        }
    }
    let cfg = RtConfig {
        realtime_priority: false,
        lock_memory: false,
        ..RtConfig::paced(ts)
    };
    let h = realtime::spawn(cfg, Live { cl, estop_at: 300 }).unwrap();
    let (_, usage, live) = h.join_usage().unwrap();
    assert_eq!(live.cl.state(), State::Parked);
    assert!(matches!(live.cl.trip_info(), Some((_, TripReason::EStop))));
    let log = log.lock().unwrap();
    assert_eq!(log.parks, 1);
    let w = &log.writes;
    assert!(w.len() > 300, "{}", w.len());
    let step = limits.slew_per_sample * (1.0 + 1e-12);
    for p in w.windows(2) {
        assert!(
            (p[1].1 - p[0].1).abs() <= step,
            "{:?} -> {:?}",
            p[0].1,
            p[1].1
        );
    }
    for q in w.windows(4) {
        assert!(
            q[3].0 - q[0].0 > ts,
            "four writes within {:?}",
            q[3].0 - q[0].0
        );
    }
    assert_eq!(w.last().unwrap().1, limits.stage.u_safe_v);
    assert!(usage.missed_periods >= 9, "{usage:?}");
}
