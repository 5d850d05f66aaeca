//! Issue 13, one test a finding, each with the smallest file that showed it:
//! numbers that were not numbers, work without bound, files that blocked or
//! were ignored, syntax that was accepted or echoed raw, and a tuning that
//! refused its own particles. Every refusal is exit status 2 and one line.

mod common;

use common::{file, json, refused, run, tmpdir};

/// Every number of a JSON value, with its path; and the paths holding null.
fn numbers_and_nulls(v: &serde_json::Value, path: &str, nulls: &mut Vec<String>) {
    match v {
        serde_json::Value::Null => nulls.push(path.to_string()),
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                numbers_and_nulls(x, &format!("{path}.{k}"), nulls);
            }
        }
        serde_json::Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                numbers_and_nulls(x, &format!("{path}[{i}]"), nulls);
            }
        }
        _ => {}
    }
}

/// A step to 2e154 µm (RMSTE and ITAE overflowed to null) is refused,
/// naming the key; so is a samples reference of 1e308.
#[test]
fn huge_references_refused() {
    let p = file("s.toml", "[reference]\nkind = \"step\"\nto_um = 2e154\n");
    let line = refused(&["run", p.to_str().unwrap(), "--json"]);
    assert!(
        line.starts_with("hw-bridge: reference.to_um = 2e154: out of range"),
        "{line}"
    );
    let p = file(
        "v.toml",
        "[reference]\nkind = \"samples\"\nvalues_um = [1e308]\n",
    );
    let line = refused(&["run", p.to_str().unwrap(), "--json"]);
    assert!(line.contains("reference.values_um[0] = 1e308"), "{line}");
}

/// A reference past the travel, but not absurdly, runs with a warning.
#[test]
fn reference_outside_travel_warned() {
    let p = file(
        "t.toml",
        "[run]\nduration_s = 0.01\nsteady_state_from_s = 0.005\n[reference]\nkind = \"step\"\nto_um = 1000.0\n",
    );
    let out = run(&["run", p.to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let w = v["warnings"].to_string();
    assert!(w.contains("outside the stage's travel"), "{w}");
}

/// The nominal stage a = [-10], b = [1] diverges: the run stops, and the
/// summary has no steady-state figures (null, not 0.0) and finite others.
#[test]
fn early_stop_has_no_steady_state_zero() {
    let p = file(
        "e.toml",
        "[stage]\npreset = \"nominal\"\n[stage.model]\na = [-10.0]\nb = [1.0]\n",
    );
    let out = run(&["run", p.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let m = &v["metrics"];
    assert_eq!(m["steady_state_samples"], 0);
    let mut nulls = Vec::new();
    numbers_and_nulls(m, "metrics", &mut nulls);
    nulls.sort();
    // Not a step reference: no step figures either.
    assert_eq!(
        nulls,
        [
            "metrics.maxte_ss_um",
            "metrics.overshoot_pct",
            "metrics.peak_time_s",
            "metrics.rise_time_s",
            "metrics.rmste_ss_um",
            "metrics.settling_time_s"
        ]
    );
    for k in ["rmste_um", "maxte_um", "itae", "u_min_v", "u_max_v"] {
        assert!(m[k].as_f64().is_some_and(f64::is_finite), "{k}: {m}");
    }
}

/// The impulse response of an unstable PID (kp = 1000) holds numbers only:
/// it stops where it would overflow.
#[test]
fn unstable_impulse_response_is_finite() {
    let p = file("k.toml", "[controller]\nkind = \"pid\"\nkp = 1000.0\n");
    let v = json(&["analyze", p.to_str().unwrap(), "--json"]);
    let ed = &v["error_dynamics"];
    assert_eq!(ed["stable"], false);
    let imp = ed["impulse"].as_array().unwrap();
    assert!(!imp.is_empty());
    assert!(imp.iter().all(|x| x.as_f64().is_some_and(f64::is_finite)));
}

/// Bouc-Wen gamma = 1e4 with k = 1000 (54 s for 4,000 samples) is refused
/// naming gamma.
#[test]
fn expensive_bouc_wen_refused() {
    let p = file(
        "b.toml",
        "[stage]\nhysteresis = \"bouc-wen\"\n[stage.bouc_wen]\ngamma = 1e4\nk = 1000\n",
    );
    let line = refused(&["run", p.to_str().unwrap(), "--json"]);
    assert!(
        line.starts_with("hw-bridge: stage.bouc_wen.gamma: makes one sample cost"),
        "{line}"
    );
}

/// An experiment file past the 4 MiB cap (a 50 MB values_um peaked at
/// 2.5 GB) is refused before it is parsed, naming the file and the cap.
#[test]
fn oversized_experiment_refused() {
    let mut text = String::from("[reference]\nkind = \"samples\"\nvalues_um = [");
    while text.len() < (4 << 20) + 10 {
        text.push_str("1.0, ");
    }
    text.push_str("1.0]\n");
    let p = file("big.toml", &text);
    let line = refused(&["run", p.to_str().unwrap(), "--json"]);
    assert!(line.contains("big.toml: larger than 4 MiB"), "{line}");
}

/// A FIFO as `reference.file` or as `identify --csv` is refused at once
/// (both blocked forever), naming the key.
#[test]
fn fifo_inputs_refused() {
    let d = tmpdir("fifo");
    let fifo = d.join("r.csv");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    if !made.is_ok_and(|s| s.success()) {
        eprintln!("skipped: mkfifo not available");
        return;
    }
    let p = d.join("f.toml");
    std::fs::write(&p, "[reference]\nkind = \"samples\"\nfile = \"r.csv\"\n").unwrap();
    let line = refused(&["run", p.to_str().unwrap(), "--json"]);
    assert!(line.starts_with("hw-bridge: reference.file: "), "{line}");
    assert!(line.contains("not a regular file"), "{line}");
    let line = refused(&["identify", "--csv", fifo.to_str().unwrap()]);
    assert!(line.starts_with("hw-bridge: --csv: "), "{line}");
}

/// values_um and file both given: refused naming the file key (the file was
/// silently ignored).
#[test]
fn values_and_file_refused() {
    let p = file(
        "vf.toml",
        "[reference]\nkind = \"samples\"\nvalues_um = [1.0]\nfile = \"r.csv\"\n",
    );
    let line = refused(&["run", p.to_str().unwrap(), "--json"]);
    assert_eq!(
        line,
        "hw-bridge: reference.file: given together with reference.values_um: give one of them"
    );
}

/// A reference shorter than the run says so in a warning.
#[test]
fn short_reference_warned() {
    let p = file(
        "sh.toml",
        "[run]\nduration_s = 0.01\nsteady_state_from_s = 0.005\n[reference]\nkind = \"samples\"\nvalues_um = [1.0, 2.0]\n",
    );
    let v = json(&["run", p.to_str().unwrap(), "--json"]);
    assert_eq!(
        v["warnings"][0],
        "reference.values_um: 2 values for a run of 20 samples: y_d holds the last value, 2 µm, from sample 2 on"
    );
}

/// JSON with trailing data is refused; JSON syntax errors name the line and
/// the column (they named `?` or `file`).
#[test]
fn json_syntax_named_by_line_and_column() {
    for (text, want) in [
        (
            "{}}",
            "hw-bridge: json line 1, column 3: JSON syntax: trailing characters",
        ),
        (
            "{} {}",
            "hw-bridge: json line 1, column 4: JSON syntax: trailing characters",
        ),
        (
            "{\n\"run\": {\"duration_s\": }\n}",
            "hw-bridge: json line 2, column 23: JSON syntax: expected value",
        ),
    ] {
        let p = file("j.json", text);
        assert_eq!(refused(&["run", p.to_str().unwrap()]), want, "{text:?}");
    }
}

/// A key with a newline is named, escaped, with the keys the table takes
/// (it gave "a; b.a: unknown key (expected one of: )").
#[test]
fn key_with_newline_named() {
    let p = file("n.toml", "\"a\\nb\" = 1\n");
    assert_eq!(
        refused(&["run", p.to_str().unwrap()]),
        "hw-bridge: \"a\\nb\": unknown key (expected one of: run, stage, reference, controller)"
    );
}

/// Control characters of the input are escaped (an ESC sequence reached the
/// terminal raw) and a long key is cut (a 1 MB key gave a 1 MB line).
#[test]
fn echoed_input_escaped_and_cut() {
    let p = file("c.toml", "[controller]\nkind = \"\\u001b[2J\"\n");
    let line = refused(&["run", p.to_str().unwrap()]);
    assert!(!line.contains('\u{1b}'), "{line:?}");
    assert!(line.contains("\\u{1b}[2J"), "{line}");
    let key = "k".repeat(1 << 20);
    let p = file("l.toml", &format!("[run]\n{key} = 1\n"));
    let line = refused(&["run", p.to_str().unwrap()]);
    assert!(line.starts_with("hw-bridge: run.kkkk"), "{}", &line[..40]);
    assert!(
        line.chars().count() <= 1000,
        "{} characters",
        line.chars().count()
    );
}

/// Absurd law parameters and frequencies are refused naming the key (a
/// K_sw of 1e308 overflowed the DSMC bound; a chirp at 1e308 Hz gave NaN).
#[test]
fn absurd_magnitudes_refused() {
    let p = file("d.toml", "[controller]\nkind = \"dsmc\"\nk_sw = 1e308\n");
    let line = refused(&["run", p.to_str().unwrap()]);
    assert!(
        line.starts_with("hw-bridge: controller.k_sw = 1e308: out of range"),
        "{line}"
    );
    let p = file(
        "f.toml",
        "[reference]\nkind = \"chirp\"\namplitude_um = 4.0\nfrequency_hz = 1e308\n",
    );
    let line = refused(&["run", p.to_str().unwrap()]);
    assert!(
        line.starts_with("hw-bridge: reference.frequency_hz = 1e308"),
        "{line}"
    );
}

/// `tune step-ppf-dsmc.toml --population 1 --iterations 1 --seed 1` exited 2
/// over controller.delta_lower0 = 0.386…, a value the swarm chose: every
/// particle of the default search space is now a valid PPF-DSMC.
#[test]
fn tune_ppf_dsmc_accepts_its_own_particles() {
    let p = file(
        "step-ppf-dsmc.toml",
        "[run]\nsample_time_s = 0.0005\nduration_s = 0.5\nsteady_state_from_s = 0.2\n\
         [reference]\nkind = \"step\"\nfrom_um = 0.0\nto_um = 5.0\nat_s = 0.0\n\
         [controller]\nkind = \"ppf-dsmc\"\nzone = \"modified\"\nmu0 = 10.0\nmu_inf = 0.5\n\
         delta_upper0 = 2.0\ndelta_lower0 = 1.0\nlambda = 0.1\nkappa = 0.05\nk_sw = 0.02\ngamma = 0.001\n",
    );
    for seed in ["1", "2", "3"] {
        let out = run(&[
            "tune",
            p.to_str().unwrap(),
            "--population",
            "1",
            "--iterations",
            "1",
            "--seed",
            seed,
            "--json",
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "seed {seed}: {err}");
    }
}

/// A refusal keeps its reason however long the echoed key: a nested key of
/// 10 000 characters is cut, the "unknown key" after it is whole (the line
/// was cut at 1 000 characters inside the key, so the reason was lost).
#[test]
fn long_nested_key_keeps_its_reason() {
    let key = "k".repeat(10_000);
    let p = file(
        "m.toml",
        &format!("[controller]\nkind = \"mpc\"\n\n[controller.model]\n{key} = 1\n"),
    );
    let line = refused(&["run", p.to_str().unwrap()]);
    assert!(
        line.starts_with("hw-bridge: controller.model.kkkk"),
        "{}",
        &line[..60]
    );
    assert!(line.contains("…: unknown key (expected one of: "), "{line}");
    assert!(line.ends_with(')'), "{line}");
    assert!(
        line.chars().count() <= 1000,
        "{} characters",
        line.chars().count()
    );
}
