//! The `hw-bridge` command line contract: `run`'s output and error format
//! (experiment format, "What a run reports"), the examples, and `identify`.
//! `serve` has its own file, `server.rs`.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;

use common::{BIN, examples_dir, file, refused, run, tmpdir};

/// `hw-bridge run FILE --json` on a refused file (see [`common::refused`]).
fn refused_run(path: &Path) -> String {
    refused(&["run", path.to_str().unwrap(), "--json"])
}

/// A short experiment (PID on the standard sine) with `extra` appended.
fn short(extra: &str) -> String {
    format!("[run]\nduration_s = 0.05\nsteady_state_from_s = 0.01\n{extra}")
}

/// An unknown key names the key with its table and lists what is accepted.
#[test]
fn unknown_key() {
    let line = refused_run(&file("u.toml", "[run]\nduration = 1.0\n"));
    assert!(line.contains("run.duration: unknown key"), "{line}");
    assert!(line.contains("duration_s"), "{line}");
    let line = refused_run(&file("u.toml", "[controller]\nkind = \"pid\"\nkpp = 1.0\n"));
    assert!(line.contains("controller.kpp: unknown key"), "{line}");
}

/// A value of the wrong type names the key and the expected type.
#[test]
fn wrong_type() {
    let line = refused_run(&file("t.toml", "[run]\nduration_s = \"long\"\n"));
    assert!(line.contains("run.duration_s"), "{line}");
    assert!(line.contains("invalid type"), "{line}");
    let line = refused_run(&file(
        "t.toml",
        "[controller]\nkind = \"pid\"\nkp = \"big\"\n",
    ));
    assert!(line.contains("controller.kp: wrong type"), "{line}");
}

/// A number outside its range names the key, the value and the range.
#[test]
fn out_of_range() {
    let line = refused_run(&file("r.toml", "[run]\nsample_time_s = -1.0\n"));
    assert!(line.contains("run.sample_time_s = -1"), "{line}");
    assert!(line.contains("out of range"), "{line}");
    let line = refused_run(&file("r.toml", "[stage]\nnoise_um = -0.5\n"));
    assert!(
        line.contains("stage.noise_um = -0.5: out of range"),
        "{line}"
    );
}

/// A missing experiment file, and a missing reference CSV, name the file.
#[test]
fn missing_file() {
    let dir = tmpdir("missing");
    let line = refused_run(&dir.join("nope.toml"));
    assert!(line.contains("nope.toml"), "{line}");
    assert!(line.contains("No such file"), "{line}");
    let p = dir.join("ref.toml");
    std::fs::write(&p, "[reference]\nkind = \"samples\"\nfile = \"gone.csv\"\n").unwrap();
    let line = refused_run(&p);
    assert!(line.contains("reference.file"), "{line}");
    assert!(line.contains("gone.csv"), "{line}");
}

/// An empty reference, inline or from an empty CSV, is refused as such.
#[test]
fn empty_reference() {
    let line = refused_run(&file(
        "e.toml",
        "[reference]\nkind = \"samples\"\nvalues_um = []\n",
    ));
    assert!(line.contains("reference.values_um"), "{line}");
    assert!(line.contains("empty reference"), "{line}");
    for csv in ["", "y_d_um\n", "t_s,y_d_um\n\n"] {
        let p = file(
            "e.toml",
            "[reference]\nkind = \"samples\"\nfile = \"empty.csv\"\n",
        );
        std::fs::write(p.parent().unwrap().join("empty.csv"), csv).unwrap();
        let line = refused_run(&p);
        assert!(line.contains("reference.file"), "{line}");
        assert!(line.contains("empty.csv"), "{line}");
        assert!(line.contains("empty reference"), "{line}");
    }
}

/// A TOML syntax error gives the parser's reason and the line.
#[test]
fn invalid_toml() {
    let line = refused_run(&file("s.toml", "[run\nduration_s = 1.0\n"));
    assert!(line.contains("toml:"), "{line}");
    assert!(line.contains("expected `]`"), "{line}");
    assert!(line.contains("line 1"), "{line}");
    let line = refused_run(&file("s.toml", "[run]\nduration_s = \n"));
    assert!(line.contains("line 2"), "{line}");
}

/// A bad line in a reference CSV names the file and the line.
#[test]
fn bad_reference_csv_line() {
    let p = file(
        "b.toml",
        "[reference]\nkind = \"samples\"\nfile = \"b.csv\"\n",
    );
    std::fs::write(p.parent().unwrap().join("b.csv"), "1.0\n2.0\nabc\n").unwrap();
    let line = refused_run(&p);
    assert!(line.contains("b.csv line 3"), "{line}");
    assert!(line.contains("\"abc\" is not a finite number"), "{line}");
}

/// The exact messages, snapshot style: a change of wording shows up here.
#[test]
fn messages_snapshot() {
    let cases = [
        (
            "[run]\nduration = 1.0\n",
            "hw-bridge: run.duration: unknown key (expected one of: sample_time_s, duration_s, steady_state_from_s)",
        ),
        (
            "[controller]\nkind = \"pid\"\nkp = \"big\"\n",
            "hw-bridge: controller.kp: wrong type, expected a number",
        ),
        (
            "[run]\nsample_time_s = -1.0\n",
            "hw-bridge: run.sample_time_s = -1: out of range, allowed [1e-6, 1]",
        ),
        (
            "[reference]\nkind = \"samples\"\nvalues_um = []\n",
            "hw-bridge: reference.values_um: empty reference: give at least one value",
        ),
        (
            "[run\n",
            "hw-bridge: toml: unclosed table, expected `]` (line 1)",
        ),
        (
            "[controller]\nkind = \"nope\"\n",
            "hw-bridge: controller.kind: unknown controller \"nope\" (expected one of: pid, mpc, pseudo-mpc, dsmc, dismc, ppf-dsmc, fopid, dfismc)",
        ),
    ];
    for (text, want) in cases {
        assert_eq!(refused_run(&file("snap.toml", text)), want, "for {text:?}");
    }
}

/// `run --json` prints one JSON object with exactly the spec's keys plus the
/// documented extensions (`stage`, `digest`, `metrics.steady_state_samples`);
/// `samples` = round(D/Ts).
#[test]
fn run_json_keys_and_samples() {
    // D/Ts = 0.0123/0.0005 = 24.6 → 25 samples.
    let p = file(
        "j.toml",
        "[run]\nduration_s = 0.0123\nsteady_state_from_s = 0.005\n",
    );
    let out = run(&["run", p.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "{text}");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "controller",
            "digest",
            "metrics",
            "samples",
            "stage",
            "warnings"
        ]
    );
    let mut mk: Vec<&str> = v["metrics"]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    mk.sort_unstable();
    assert_eq!(
        mk,
        [
            "itae",
            "maxte_ss_um",
            "maxte_um",
            "overshoot_pct",
            "peak_time_s",
            "rise_time_s",
            "rmste_ss_um",
            "rmste_um",
            "settling_time_s",
            "steady_state_samples",
            "u_max_v",
            "u_min_v"
        ]
    );
    assert_eq!(v["controller"], "pid");
    assert_eq!(v["samples"], 25);
    assert!(v["warnings"].is_array());
    // Not a step reference: the step figures are null.
    assert!(v["metrics"]["overshoot_pct"].is_null());
    assert!(v["metrics"]["settling_time_s"].is_null());
    assert!(v["metrics"]["rise_time_s"].is_null() && v["metrics"]["peak_time_s"].is_null());
    assert!(v["metrics"]["rmste_um"].as_f64().unwrap() > 0.0);
    assert_eq!(v["digest"].as_str().unwrap().len(), 16);
}

/// A step reference reports overshoot and settling time as numbers.
#[test]
fn run_json_step_figures() {
    let p = file(
        "s.toml",
        &short("[reference]\nkind = \"step\"\nto_um = 5.0\nat_s = 0.005\n"),
    );
    let out = run(&["run", p.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["metrics"]["overshoot_pct"].is_number(), "{v}");
    // The extensions: rise within the run, the peak not before it.
    let m = &v["metrics"];
    let rise = m["rise_time_s"].as_f64().unwrap();
    let peak = m["peak_time_s"].as_f64().unwrap();
    assert!(rise >= 0.0 && rise <= peak && peak > 0.0, "{v}");
}

/// `--csv` writes the header and one row a sample, t_s = k·Ts.
#[test]
fn csv_header_and_rows() {
    let p = file("c.toml", &short(""));
    let csv = p.parent().unwrap().join("trace.csv");
    let out = run(&[
        "run",
        p.to_str().unwrap(),
        "--json",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        lines[0].starts_with("t_s,y_d_um,y_um,u_v,e_um"),
        "{}",
        lines[0]
    );
    assert_eq!(lines.len() - 1, 100); // 0.05 s / 0.5 ms
    assert_eq!(v["samples"], 100);
    let cols = lines[0].split(',').count();
    for l in &lines[1..] {
        assert_eq!(l.split(',').count(), cols, "{l}");
    }
    let t: f64 = lines[3].split(',').next().unwrap().parse().unwrap();
    assert!((t - 2.0 * 0.0005).abs() < 1e-15);
}

/// A `samples` reference from a CSV next to the experiment file (not the
/// current folder) becomes y_d, one value a sample, the last one held.
#[test]
fn samples_file_resolved_relative_to_experiment() {
    let p = file(
        "sf.toml",
        "[run]\nsample_time_s = 0.001\nduration_s = 0.005\nsteady_state_from_s = 0.0\n\
         [reference]\nkind = \"samples\"\nfile = \"ref.csv\"\n",
    );
    let dir = p.parent().unwrap();
    std::fs::write(dir.join("ref.csv"), "t_s,y_d_um\n0,1\n0.001,2\n0.002,3\n").unwrap();
    let csv = dir.join("out.csv");
    let out = Command::new(BIN)
        .args(["run", p.to_str().unwrap(), "--json", "--csv"])
        .arg(&csv)
        .current_dir(std::env::temp_dir())
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let yd: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(yd, [1.0, 2.0, 3.0, 3.0, 3.0]);
}

/// A JSON experiment file runs like its TOML spelling.
#[test]
fn json_file_runs() {
    let p = file(
        "x.json",
        r#"{"run": {"duration_s": 0.05, "steady_state_from_s": 0.01}}"#,
    );
    let t = file("x.toml", &short(""));
    let a = run(&["run", p.to_str().unwrap(), "--json"]);
    let b = run(&["run", t.to_str().unwrap(), "--json"]);
    assert_eq!(a.status.code(), Some(0));
    assert_eq!(a.stdout, b.stdout);
}

/// Without `--json`: a short human summary with the figures.
#[test]
fn human_summary() {
    let p = file("h.toml", &short(""));
    let out = run(&["run", p.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("pid on sim:ps1h80, 100 samples"), "{text}");
    assert!(text.contains("RMSTE"), "{text}");
}

/// Every example of the spec runs: exit 0 and the spec's JSON, with the
/// controller the file names and round(D/Ts) samples. (Every law of the
/// thesis is built now; a refusal here is a regression.)
#[test]
fn every_example_runs() {
    let dir = examples_dir();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(!files.is_empty());
    let mut failed = Vec::new();
    for p in &files {
        let out = run(&["run", p.to_str().unwrap(), "--json"]);
        if out.status.code() != Some(0) {
            failed.push(format!(
                "{}: exit {:?}: {}",
                p.display(),
                out.status.code(),
                String::from_utf8_lossy(&out.stderr).trim()
            ));
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let f = piezolab_core::ExperimentFile::parse(&std::fs::read_to_string(p).unwrap()).unwrap();
        let kind = match f.controller.get("kind") {
            Some(piezolab_core::params::Value::Str(k)) => k.clone(),
            other => panic!("{}: kind {other:?}", p.display()),
        };
        assert_eq!(v["controller"], kind.as_str(), "{}", p.display());
        let n = (f.run.duration_s / f.run.sample_time_s).round() as u64;
        assert_eq!(v["samples"].as_u64(), Some(n), "{}", p.display());
        assert!(
            v["metrics"]["rmste_um"].as_f64().unwrap().is_finite(),
            "{}",
            p.display()
        );
    }
    assert!(
        failed.is_empty(),
        "examples that do not run:\n{}",
        failed.join("\n")
    );
}

/// `identify --sim nominal` gives back the nominal plant (2.2) exactly, with
/// the documented JSON keys, its poles −0.0997 ± 0.5755j and a 100 % fit.
#[test]
fn identify_nominal_recovers_thesis_model() {
    let out = run(&["identify", "--sim", "nominal", "--duration", "1", "--json"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "fit_pct",
            "model",
            "one_step_fit_pct",
            "order",
            "poles",
            "residual_rms_um",
            "sample_time_s",
            "samples",
            "source",
            "stable",
            "static_gain_um_per_v"
        ]
    );
    assert_eq!(v["source"], "sim:nominal");
    assert_eq!(v["order"], serde_json::json!([2, 2]));
    assert_eq!(v["sample_time_s"], 0.0005);
    let a: Vec<f64> = serde_json::from_value(v["model"]["a"].clone()).unwrap();
    let b: Vec<f64> = serde_json::from_value(v["model"]["b"].clone()).unwrap();
    for (got, want) in a.iter().chain(&b).zip([0.1993, 0.3411, 0.4283, 0.2873]) {
        assert!((got - want).abs() < 1e-9, "{a:?} {b:?}");
    }
    assert!(v["fit_pct"].as_f64().unwrap() > 99.999);
    assert!((v["static_gain_um_per_v"].as_f64().unwrap() - 0.46455).abs() < 1e-4);
    assert_eq!(v["stable"], true);
    let p = v["poles"].as_array().unwrap();
    assert_eq!(p.len(), 2);
    assert!((p[0]["re"].as_f64().unwrap() + 0.0997).abs() < 1e-3);
    assert!((p[0]["im"].as_f64().unwrap() - 0.5755).abs() < 1e-3);
    assert!((p[0]["abs"].as_f64().unwrap() - 0.584).abs() < 1e-3);
}

/// The data written by `--out-csv` identify to the same model through
/// `--csv` (the CSV keeps every bit), with the orders asked for.
#[test]
fn identify_out_csv_round_trip() {
    let dir = tmpdir("ident");
    let csv = dir.join("data.csv");
    let sim = run(&[
        "identify",
        "--duration",
        "1",
        "--order",
        "3,2",
        "--seed",
        "7",
        "--json",
        "--out-csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(
        sim.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("t_s,u_v,y_um"), "{}", &text[..40]);
    assert_eq!(text.lines().count(), 1 + 2000);
    let meas = run(&[
        "identify",
        "--csv",
        csv.to_str().unwrap(),
        "--order",
        "3,2",
        "--json",
    ]);
    assert_eq!(
        meas.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&meas.stderr)
    );
    let a: serde_json::Value = serde_json::from_slice(&sim.stdout).unwrap();
    let b: serde_json::Value = serde_json::from_slice(&meas.stdout).unwrap();
    assert_eq!(a["model"], b["model"]);
    assert_eq!(a["order"], serde_json::json!([3, 2]));
    assert_eq!(a["model"]["a"].as_array().unwrap().len(), 3);
    assert!(b["source"].as_str().unwrap().starts_with("csv:"));
}

/// `identify`'s refusals: exit 2, one line naming the option or the file.
#[test]
fn identify_refusals() {
    let line = refused(&["identify", "--order", "2"]);
    assert!(line.contains("--order"), "{line}");
    let line = refused(&["identify", "--sim", "nope"]);
    assert!(line.contains("--sim: unknown preset \"nope\""), "{line}");
    let p = file("bad.csv", "t_s,u_v,y_um\n0,1,2\n0.0005,1,x\n");
    let line = refused(&["identify", "--csv", p.to_str().unwrap()]);
    assert!(line.contains("bad.csv"), "{line}");
    assert!(line.contains("line 3"), "{line}");
    let line = refused(&["identify", "--csv", "/nonexistent/m.csv"]);
    assert!(line.contains("m.csv"), "{line}");
}

/// An unwritable `--csv` path fails with status 1 and one line naming it,
/// before anything is printed.
#[test]
fn csv_unwritable_is_exit_1() {
    let p = file("w.toml", &short(""));
    let out = run(&[
        "run",
        p.to_str().unwrap(),
        "--json",
        "--csv",
        "/nonexistent-dir/trace.csv",
    ]);
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("/nonexistent-dir/trace.csv: cannot write"),
        "{err}"
    );
    assert!(out.stdout.is_empty());
}

/// A bad command line is refused input too: status 2, one line naming it.
#[test]
fn bad_command_line_is_one_line() {
    let line = refused(&["run"]);
    assert!(line.contains("<FILE>"), "{line}");
    let line = refused(&["run", "x.toml", "--bogus"]);
    assert!(line.contains("'--bogus'"), "{line}");
    let line = refused(&["identify", "--sim", "ps1h80", "--csv", "m.csv"]);
    assert!(line.contains("cannot be used with"), "{line}");
    let out = run(&["--version"]);
    assert_eq!(out.status.code(), Some(0));
}

/// The JSON spelling refuses an unknown key in the same words as TOML.
#[test]
fn json_unknown_key_same_words() {
    let line = refused_run(&file("u.json", r#"{"run": {"duration": 1.0}}"#));
    assert_eq!(
        line,
        "hw-bridge: run.duration: unknown key (expected one of: sample_time_s, duration_s, steady_state_from_s)"
    );
}
