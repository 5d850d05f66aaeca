//! The command-line contract of `hw-bridge tune`, `analyze` and `autotune`.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_hw-bridge");

fn tmpdir(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let d = std::env::temp_dir().join(format!(
        "hw-bridge-tune-{}-{}-{name}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn file(name: &str, text: &str) -> PathBuf {
    let p = tmpdir(name).join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// The example `name` of the repository's `examples/`.
fn example(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../examples")
        .join(name)
        .display()
        .to_string()
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

/// Runs and parses stdout as one JSON object; asserts success.
fn json(args: &[&str]) -> Value {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "stderr: {err}");
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "not one line of JSON");
    serde_json::from_str(&text).unwrap()
}

/// Runs a refused command: exit status 2, nothing on stdout, one line on stderr.
fn refused(args: &[&str]) -> String {
    let out = run(args);
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(out.stdout.is_empty());
    assert_eq!(err.lines().count(), 1, "not one line: {err:?}");
    err.trim_end().to_string()
}

const PID_NOMINAL: &str = "[run]\nduration_s = 0.1\nsteady_state_from_s = 0.05\n\
     [stage]\npreset = \"nominal\"\n[controller]\nkind = \"pid\"\n";

/// `tune --json`: the best values inside the safe zone (4.33)–(4.35), a
/// non-increasing history of iterations + 1 values, and a tuned file that,
/// written by `--out` and run, gives the reported cost.
#[test]
fn tune_json_and_out() {
    let f = file("pid.toml", PID_NOMINAL);
    let out = f.with_file_name("tuned.toml");
    let v = json(&[
        "tune",
        f.to_str().unwrap(),
        "--json",
        "--population",
        "3",
        "--iterations",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(v["controller"], "pid");
    assert_eq!(v["objective"], "itae");
    let h: Vec<f64> = v["history"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(h.len(), 3);
    assert!(h.windows(2).all(|w| w[1] <= w[0]));
    assert_eq!(v["evaluations"], 9);
    let names: Vec<&str> = v["params"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["kp", "ki", "kd"]);
    assert_eq!(v["params"][0]["range"], "(0, 0.5]");
    let kp = v["best"]["kp"].as_f64().unwrap();
    assert!(kp > 0.0 && kp <= 0.5);
    assert_eq!(v["file"]["controller"]["kp"], v["best"]["kp"]);
    assert!(v["toml"].as_str().unwrap().contains("[controller]"));
    let r = json(&["run", out.to_str().unwrap(), "--json"]);
    assert_eq!(r["metrics"]["itae"], v["best_cost"]);
    assert_eq!(v["metrics"]["itae"], v["best_cost"]);
}

/// `tune` on a fopid file searches the safe zone (4.33)–(4.37) by default.
#[test]
fn tune_fopid_default_safe_zone() {
    let f = file(
        "fo.toml",
        "[run]\nduration_s = 0.05\nsteady_state_from_s = 0.01\n[controller]\nkind = \"fopid\"\nmemory = 10\n",
    );
    let v = json(&[
        "tune",
        f.to_str().unwrap(),
        "--json",
        "--population",
        "2",
        "--iterations",
        "0",
    ]);
    let ranges: Vec<(String, String)> = v["params"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["name"].as_str().unwrap().to_string(),
                p["range"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let want = [
        ("kp", "(0, 0.5]"),
        ("ki", "(0, 1]"),
        ("kd", "(0, 1]"),
        ("alpha", "(0.9, 1]"),
        ("beta", "(0, 1]"),
    ];
    assert_eq!(ranges.len(), 5);
    for ((n, r), (wn, wr)) in ranges.iter().zip(want) {
        assert_eq!((n.as_str(), r.as_str()), (wn, wr));
    }
}

/// `--param` replaces the defaults: only the named parameters move.
#[test]
fn tune_param_option() {
    let f = file("pid.toml", PID_NOMINAL);
    let v = json(&[
        "tune",
        f.to_str().unwrap(),
        "--json",
        "--population",
        "2",
        "--iterations",
        "1",
        "--param",
        "ki=0.1:0.2",
    ]);
    assert_eq!(v["params"].as_array().unwrap().len(), 1);
    let ki = v["best"]["ki"].as_f64().unwrap();
    assert!((0.1..=0.2).contains(&ki));
    assert!(v["best"].get("kp").is_none());
}

/// Bad options are refused with exit status 2 and one line naming the option.
#[test]
fn tune_refusals() {
    let f = file("pid.toml", PID_NOMINAL);
    let p = f.to_str().unwrap();
    let l = refused(&["tune", p, "--param", "zz=0:1"]);
    assert!(
        l.contains("--param zz: unknown key (expected one of: kp, ki, kd"),
        "{l}"
    );
    let l = refused(&["tune", p, "--param", "kp=1:0"]);
    assert!(l.contains("tune.kp"), "{l}");
    let l = refused(&["tune", p, "--param", "kp=-1:0.5"]);
    assert!(l.contains("(3.109)"), "{l}");
    let l = refused(&["tune", p, "--param", "kp"]);
    assert!(l.contains("NAME=LO:HI"), "{l}");
    let l = refused(&["tune", p, "--objective", "iae"]);
    assert!(l.contains("--objective"), "{l}");
    let l = refused(&["tune", p, "--population", "0"]);
    assert!(l.contains("--population"), "{l}");
    let l = refused(&["tune", p, "--threads", "0"]);
    assert!(l.contains("--threads"), "{l}");
}

/// `tune --threads`: the runs on one thread or on three give the same
/// report, bit for bit (the speculative schedule of core's tune_threads).
#[test]
fn tune_threads_same_result() {
    let f = file("pid.toml", PID_NOMINAL);
    let p = f.to_str().unwrap();
    let args = |t: &'static str| {
        [
            "tune",
            p,
            "--json",
            "--population",
            "6",
            "--iterations",
            "4",
            "--threads",
            t,
        ]
    };
    let one = json(&args("1"));
    let three = json(&args("3"));
    assert_eq!(one, three);
    assert_eq!(one["evaluations"], 30);
}

/// `analyze --json` for the PID: a stable loop of 4 poles, W_c(1) = 1, a
/// grid up to Nyquist, a bandwidth, an error impulse response.
#[test]
fn analyze_pid_json() {
    let v = json(&[
        "analyze",
        &example("sine-pid.toml"),
        "--json",
        "--points",
        "50",
    ]);
    assert_eq!(v["controller"], "pid");
    let cl = &v["closed_loop"];
    assert_eq!(cl["stable"], true);
    assert_eq!(cl["poles"].as_array().unwrap().len(), 4);
    assert!((cl["dc_gain"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    let hz = cl["frequency"]["hz"].as_array().unwrap();
    assert_eq!(hz.len(), 50);
    assert_eq!(hz[49].as_f64().unwrap(), 1000.0);
    assert_eq!(
        cl["frequency"]["wc"]["magnitude_db"]
            .as_array()
            .unwrap()
            .len(),
        50
    );
    assert!(cl["bandwidth_hz"].as_f64().unwrap() > 0.0);
    assert_eq!(
        v["error_dynamics"]["impulse"].as_array().unwrap().len(),
        200
    );
}

/// `analyze` for PPF-DSMC with Table 3.1 reports the empty K_sw window.
#[test]
fn analyze_ppf_window() {
    let v = json(&["analyze", &example("step-ppf-dsmc.toml"), "--json"]);
    assert_eq!(v["ppf_dsmc"]["window_open"], false);
    assert_eq!(v["ppf_dsmc"]["initial_zone_ok"], true);
    assert!(v["closed_loop"].is_null());
}

/// Every example analyses without error.
#[test]
fn analyze_every_example() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "toml") {
            continue; // a samples reference's CSV, the digest table
        }
        n += 1;
        let v = json(&["analyze", p.to_str().unwrap(), "--json", "--points", "10"]);
        assert!(v["controller"].is_string(), "{}", p.display());
    }
    assert!(n >= 9, "{n} examples");
}

/// The pseudo MPC pole design: `--settling-s` and `--damping` write the
/// designed poles, and analysing the written file gives them back.
#[test]
fn analyze_pole_design() {
    let out = tmpdir("design").join("designed.toml");
    let v = json(&[
        "analyze",
        &example("step-pseudo-mpc.toml"),
        "--json",
        "--settling-s",
        "0.004",
        "--damping",
        "0.8",
        "--out",
        out.to_str().unwrap(),
    ]);
    let poles = v["design"]["poles"].as_array().unwrap();
    assert_eq!(poles.len(), 3); // one pair [re, im] and two real poles
    assert!(poles[0].is_array());
    let w = json(&["analyze", out.to_str().unwrap(), "--json"]);
    assert_eq!(w["closed_loop"]["poles"], v["closed_loop"]["poles"]);
    let re = poles[0][0].as_f64().unwrap();
    let got = w["closed_loop"]["poles"][0]["re"].as_f64().unwrap();
    assert!((re - got).abs() < 1e-9);
    let l = refused(&[
        "analyze",
        &example("sine-pid.toml"),
        "--settling-s",
        "0.004",
        "--damping",
        "0.8",
    ]);
    assert!(l.contains("pseudo-mpc"), "{l}");
    let l = refused(&[
        "analyze",
        &example("step-pseudo-mpc.toml"),
        "--settling-s",
        "0.0005",
        "--damping",
        "0.8",
    ]);
    assert!(l.contains("--settling-s"), "{l}");
}

/// Plug and run (future work (e)): `autotune` identifies the simulated
/// PS1H80 stage, tunes DISMC on the identified model by PSO on the standard
/// 10 Hz sine, and ends with a file that beats the thesis's hand-tuned PID
/// (K_P = 0.1, K_I = 0.75, K_D = 1): on the short tuning runs, and again when
/// the final file and the PID are run over the standard 2 s.
#[test]
fn autotune_beats_hand_tuned_pid() {
    let dir = tmpdir("auto");
    let out = dir.join("auto.toml");
    let v = json(&[
        "autotune",
        "--law",
        "dismc",
        "--population",
        "3",
        "--iterations",
        "3",
        "--duration",
        "0.5",
        "--ident-duration",
        "2",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(v["stage"], "sim:ps1h80");
    assert!(v["identified"]["fit_pct"].as_f64().unwrap() > 90.0);
    assert_eq!(v["beats_baseline"], true);
    assert!(v["tuned"]["cost"].as_f64().unwrap() < v["baseline_pid"]["cost"].as_f64().unwrap());
    assert_eq!(
        v["file"]["controller"]["model"]["a"]
            .as_array()
            .unwrap()
            .len(),
        2
    );
    // The standard 2 s run of the final file against the PID on the same file.
    let text = std::fs::read_to_string(&out).unwrap();
    let long = text.replace("duration_s = 0.5", "duration_s = 2.0");
    assert_ne!(long, text);
    let tuned = file("tuned2.toml", &long);
    let t = json(&["run", tuned.to_str().unwrap(), "--json"]);
    let at = long.find("[controller]").unwrap();
    let pid_text = format!(
        "{}[controller]\nkind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0\n",
        &long[..at]
    );
    let pid = file("pid2.toml", &pid_text);
    let p = json(&["run", pid.to_str().unwrap(), "--json"]);
    for m in ["itae", "rmste_ss_um", "maxte_ss_um"] {
        let (a, b) = (
            t["metrics"][m].as_f64().unwrap(),
            p["metrics"][m].as_f64().unwrap(),
        );
        assert!(a < b, "{m}: tuned {a} vs hand-tuned PID {b}");
    }
}

/// `autotune` refuses an unknown law and an unknown preset.
#[test]
fn autotune_refusals() {
    let l = refused(&["autotune", "--law", "lqr"]);
    assert!(l.contains("--law"), "{l}");
    let l = refused(&["autotune", "--law", "pid", "--sim", "pi"]);
    assert!(l.contains("--sim"), "{l}");
}

/// The pseudo MPC's poles are searched through the design parameters:
/// `--param settling_s=LO:HI` gives a file with the designed `poles`.
#[test]
fn tune_pseudo_mpc_design() {
    let v = json(&[
        "tune",
        &example("step-pseudo-mpc.toml"),
        "--json",
        "--population",
        "2",
        "--iterations",
        "1",
        "--param",
        "settling_s=0.003:0.01",
    ]);
    let t = v["best"]["settling_s"].as_f64().unwrap();
    assert!((0.003..=0.01).contains(&t));
    assert!(v["file"]["controller"]["poles"].is_array());
    assert!(v["file"]["controller"].get("settling_s").is_none());
}
