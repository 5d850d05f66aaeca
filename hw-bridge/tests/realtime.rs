//! The real-time thread and the recorder through the binary: the jitter
//! benchmark's report, a complete record, and a record killed with SIGKILL
//! mid-run (no torn row, consecutive samples, nothing lost that was seen).
#![allow(clippy::unwrap_used)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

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
