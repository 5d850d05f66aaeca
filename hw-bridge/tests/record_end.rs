//! How a run ends when nobody listens and when the disk gives out: the
//! telemetry warning only where someone streamed (issue 20, defect 7), and
//! the summary on stdout whatever the record's disk does (defect 6).
#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;
use std::process::Command;

use piezolab_core::experiment::Experiment;
use piezolab_hw_bridge::backend::Backend;
use piezolab_hw_bridge::session::{LiveRun, Plan};

use common::lab::Lab;
use common::serve::{Bridge, make_www};
use common::{BIN, file, tmpdir};

/// The thesis's PID on its sine (the `sine-pid` example) at 2 kHz for
/// `seconds`; the telemetry queue holds 4096 rows (2.05 s).
fn experiment(seconds: f64) -> (std::path::PathBuf, Experiment) {
    let text = format!(
        "[run]\nsample_time_s = 0.0005\nduration_s = {seconds}\nsteady_state_from_s = {}\n\n\
         [reference]\nkind = \"sine\"\namplitude_um = 4.0\nfrequency_hz = 1.0\n\
         phase_rad = -1.5707963267948966\noffset_um = 6.0\n\n\
         [controller]\nkind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0\n",
        seconds / 2.0
    );
    let p = file("e.toml", &text);
    let f = piezolab_hw_bridge::run::load(&p).unwrap();
    (p, Experiment::new(f).unwrap())
}

fn live(exp: Experiment) -> LiveRun {
    LiveRun::start(Plan {
        exp,
        backend: Backend::Sim,
        paced: false,
        record_dir: None,
        record_tag: "t".into(),
        watchdog: None,
    })
    .unwrap()
}

fn telemetry_warnings(w: &[String]) -> Vec<&String> {
    w.iter().filter(|w| w.contains("telemetry queue")).collect()
}

/// A run whose telemetry nobody reads (`hw-bridge run --paced`: 4 s of
/// rows through a 2 s queue) warns of no lost telemetry: nothing was lost.
/// (It warned "N rows did not fit the telemetry queue (the record has
/// them)" on every such run, with no record at all.)
#[test]
fn unread_telemetry_is_no_warning() {
    let (_, exp) = experiment(4.0);
    let out = live(exp).finish().unwrap();
    assert_eq!(out.summary.samples, 8000, "{:?}", out.summary.warnings);
    assert_eq!(
        telemetry_warnings(&out.summary.warnings),
        [] as [&String; 0]
    );
}

/// A reader that falls behind is still warned about, and without a record
/// the warning does not claim one has the rows.
#[test]
fn a_reader_that_falls_behind_is_warned() {
    let (_, exp) = experiment(4.0);
    let mut run = live(exp);
    let mut rows = Vec::new();
    run.drain_telemetry(&mut rows, 1);
    while !run.is_finished() {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let out = run.finish().unwrap();
    let w = telemetry_warnings(&out.summary.warnings);
    assert_eq!(w.len(), 1, "{:?}", out.summary.warnings);
    assert!(!w[0].contains("the record has them"), "{}", w[0]);
}

/// `hw-bridge run FILE --json --record-dir DIR` under a file-size limit of
/// `limit` bytes (RLIMIT_FSIZE, set by util-linux's `prlimit`: the record's
/// files hit it as they would a full disk, and no root is needed).
fn run_limited(exp: &Path, dir: &Path, limit: Option<u64>) -> std::process::Output {
    let mut cmd = match limit {
        Some(n) => {
            let mut c = Command::new("prlimit");
            c.arg(format!("--fsize={n}:{n}")).arg("--").arg(BIN);
            c
        }
        None => Command::new(BIN),
    };
    cmd.arg("run")
        .arg(exp)
        .args(["--json", "--record-dir"])
        .arg(dir)
        .output()
        .unwrap()
}

fn only_entry(dir: &Path, ext: &str) -> std::path::PathBuf {
    let names: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    let hits: Vec<_> = names
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    assert_eq!(hits.len(), 1, "{names:?}");
    hits[0].clone()
}

/// The full-disk tests need util-linux's `prlimit` (always there on
/// Debian): without it they fail saying so, rather than pass having
/// tested nothing.
fn need_prlimit() {
    assert!(
        Command::new("prlimit").arg("--version").output().is_ok(),
        "util-linux's prlimit is needed to fill the disk for this test"
    );
}

/// A disk that fills during the run (here a file-size limit below what the
/// CSV and the final JSON need, above the "running" JSON) costs the record,
/// never the summary: the summary reaches stdout (with the record's failure
/// among its warnings), the status is 1 with one line naming the record,
/// the JSON no longer says "running" but "failed" and what was not
/// written, the CSV holds whole rows, and no temporary file is left. (It
/// printed nothing, left the JSON "running" and an empty `.tmp`.)
#[test]
fn full_disk_keeps_the_summary() {
    need_prlimit();
    let (exp, _) = experiment(1.0);
    // The sizes on this machine, from a run with room.
    let free = tmpdir("free");
    let out = run_limited(&exp, &free, None);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let clean: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let json_bytes = std::fs::metadata(only_entry(&free, "json")).unwrap().len();
    let csv_bytes = std::fs::metadata(only_entry(&free, "csv")).unwrap().len();
    // Below the final JSON (the running one is shorter by the summary,
    // the timing and the trips), far below the CSV.
    let limit = json_bytes - 64;
    assert!(csv_bytes > 4 * limit, "{csv_bytes} {limit}");

    let full = tmpdir("full");
    let out = run_limited(&exp, &full, Some(limit));
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(1), "{err}");
    let last = err.lines().last().unwrap();
    assert!(last.starts_with("hw-bridge: the record failed: "), "{err}");
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "{text:?}");
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(summary["samples"], clean["samples"]);
    assert_eq!(summary["digest"], clean["digest"]);
    let warnings = summary["warnings"].as_array().unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.as_str().unwrap().starts_with("the record failed: ")),
        "{warnings:?}"
    );

    let json = only_entry(&full, "json");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(doc["status"], "failed", "{doc}");
    let why = doc["error"].as_str().unwrap();
    assert!(why.contains(".csv") && why.contains(".json"), "{why}");
    // The limit is under one page: the rows that fit in it are not whole
    // pages of rows, so the CSV keeps only whole rows (here its header).
    let written = doc["rows_written"].as_u64().unwrap();
    let dropped = doc["rows_dropped"].as_u64().unwrap();
    assert_eq!(written + dropped, 2000, "{doc}");
    assert!(dropped > 0, "{doc}");
    let csv = std::fs::read_to_string(only_entry(&full, "csv")).unwrap();
    assert!(csv.ends_with('\n'), "a torn row");
    assert_eq!(csv.lines().count() as u64, written + 1);
    let names: Vec<_> = std::fs::read_dir(&full)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

/// The same through `serve --record-dir` under the file-size limit: the
/// run's Summary reaches the controller and an observer, its warnings
/// saying the record failed, and the record's JSON says "failed".
#[tokio::test]
async fn full_disk_summary_reaches_every_client() {
    use piezolab_core::protocol::lab::{ClientMsg, ServerMsg};
    need_prlimit();
    let (exp, _) = experiment(1.0);
    let free = tmpdir("serve-free");
    let out = run_limited(&exp, &free, None);
    assert_eq!(out.status.code(), Some(0));
    let limit = std::fs::metadata(only_entry(&free, "json")).unwrap().len() - 64;
    let dir = tmpdir("serve-full");
    let www = make_www();
    let mut c = Command::new("prlimit");
    c.arg(format!("--fsize={limit}:{limit}"))
        .args(["--", BIN, "serve", "--port", "0", "--www"])
        .arg(&www)
        .arg("--record-dir")
        .arg(&dir);
    let b = Bridge::spawn(c, www);
    let (mut controller, _) = Lab::hello(&b).await;
    let (mut observer, _) = Lab::hello(&b).await;
    let text = std::fs::read_to_string(&exp).unwrap();
    controller.send(&ClientMsg::Load { text }).await;
    controller.send(&ClientMsg::Start).await;
    // The controller feeds the watchdog while it waits.
    let beat = tokio::spawn(async move {
        let mut every = tokio::time::interval(std::time::Duration::from_millis(100));
        loop {
            tokio::select! {
                m = controller.recv() => {
                    if let ServerMsg::Summary { json, .. } = m {
                        return json;
                    }
                }
                _ = every.tick() => {
                    controller.send(&ClientMsg::Heartbeat).await;
                }
            }
        }
    });
    let wait = std::time::Duration::from_secs(30);
    let seen_by_observer = tokio::time::timeout(wait, async {
        loop {
            if let ServerMsg::Summary { json, .. } = observer.recv().await {
                break json;
            }
        }
    })
    .await
    .expect("no Summary reached the observer");
    let seen_by_controller = tokio::time::timeout(wait, beat)
        .await
        .expect("no Summary reached the controller")
        .unwrap();
    assert_eq!(seen_by_observer, seen_by_controller);
    let summary: serde_json::Value = serde_json::from_str(&seen_by_observer).unwrap();
    assert_eq!(summary["samples"], 2000, "{summary}");
    let warnings = summary["warnings"].as_array().unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.as_str().unwrap().starts_with("the record failed: ")),
        "{warnings:?}"
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(only_entry(&dir, "json")).unwrap()).unwrap();
    assert_eq!(doc["status"], "failed", "{doc}");
    b.wait_log("run 1 done");
}
