//! The input contract (issue 13), checked on each case's outcome:
//!
//! - a refusal (exit status 2) is one line, without control characters, at
//!   most [`MAX_LINE_CHARS`] long, that names a key or a line: `<where>: <why>`
//!   with `<where>` a key path, an option, or `toml`/`json` with a line;
//! - an output is one JSON line in which every field that promises a number
//!   holds one: `null` only where the output documents it (a figure that
//!   does not apply, an analysis that does not exist for the law).
//!
//! No panic, and bounded time and memory, are the runner's checks.

use piezolab_hw_bridge::BridgeError;
use piezolab_hw_bridge::error::MAX_LINE_CHARS;
use serde_json::Value;

/// How a case ended, when it kept the contract.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// The subcommand's output (exit status 0).
    Output,
    /// A refused input (exit status 2), with the key or line it names.
    Refused(String),
    /// Another failure (exit status 1: a tuning stopped by its evaluator).
    Failed,
}

/// Keys whose value may be `null` in an output, with why:
/// - `overshoot_pct`, `settling_time_s`: step references only (the spec);
///   `rise_time_s`, `peak_time_s` (extensions): the same, and no rise time
///   when y never reaches 90 % of the step;
/// - `closed_loop`, `error_dynamics`, `dsmc`, `ppf_dsmc`: analyses that a
///   law does not have (core `analysis::Report`); `bandwidth_hz`: a |W_c|
///   that does not fall 3 dB below Nyquist; `dc_gain`: W_c(1) of a loop
///   with a pole at z = 1; `steady_qsmb` (an array of
///   options): a quasi-sliding-mode band that does not exist;
/// - `rmste_ss_um`, `maxte_ss_um`: checked apart, only with no
///   steady-state sample.
const NULLABLE: [&str; 10] = [
    "bandwidth_hz",
    "dc_gain",
    "overshoot_pct",
    "settling_time_s",
    "rise_time_s",
    "peak_time_s",
    "closed_loop",
    "error_dynamics",
    "dsmc",
    "ppf_dsmc",
];

/// Checks an error line (see the module doc).
pub fn check_error(e: &BridgeError) -> Result<Outcome, String> {
    let line = e.one_line();
    if line.is_empty() {
        return Err("an empty error line".into());
    }
    if line.chars().any(char::is_control) {
        return Err(format!("control characters in the error line: {line:?}"));
    }
    let n = line.chars().count();
    if n > MAX_LINE_CHARS + 1 {
        return Err(format!("an error line of {n} characters"));
    }
    if e.exit_code() != 2 {
        return Ok(Outcome::Failed);
    }
    let Some((at, why)) = line.split_once(": ") else {
        return Err(format!("a refusal that names nothing: {line}"));
    };
    let at = at.trim();
    // `file`: a top-level key of that name is a key (unknown); as the place
    // of a syntax error it named nothing.
    let placeless = ["?", "file", ".", "toml", "json"].contains(&at)
        && !why.contains("line ")
        && !why.starts_with("unknown key");
    if at.is_empty() || placeless {
        return Err(format!("a refusal that names no key or line: {line}"));
    }
    // The key without its index or line, for the statistics.
    let key = at.split(['[', ' ']).next().unwrap_or(at).to_string();
    Ok(Outcome::Refused(key))
}

/// Checks an output (see the module doc).
pub fn check_output(text: &str) -> Result<Outcome, String> {
    if text.contains('\n') {
        return Err("an output of more than one line".into());
    }
    let v: Value =
        serde_json::from_str(text).map_err(|e| format!("an output that is not JSON: {e}"))?;
    walk(&v, "").map(|()| Outcome::Output)
}

fn walk(v: &Value, path: &str) -> Result<(), String> {
    match v {
        Value::Object(map) => {
            for (k, x) in map {
                let p = format!("{path}.{k}");
                if x.is_null() {
                    let ss_empty =
                        map.get("steady_state_samples").and_then(Value::as_u64) == Some(0);
                    let ok = NULLABLE.contains(&k.as_str())
                        || (ss_empty && (k == "rmste_ss_um" || k == "maxte_ss_um"));
                    if !ok {
                        return Err(format!("null where a number is promised: {p}"));
                    }
                }
                walk(x, &p)?;
            }
            Ok(())
        }
        Value::Array(xs) => {
            for (i, x) in xs.iter().enumerate() {
                if x.is_null() && !path.ends_with(".steady_qsmb") {
                    return Err(format!("null in an array: {path}[{i}]"));
                }
                walk(x, &format!("{path}[{i}]"))?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use piezolab_core::ConfigError;

    /// A refusal naming a key passes; one naming `?` or `file`, or raw
    /// control characters, does not.
    #[test]
    fn refusals() {
        let ok = BridgeError::Config(ConfigError::invalid("run.duration_s", "bad"));
        assert_eq!(
            check_error(&ok),
            Ok(Outcome::Refused("run.duration_s".into()))
        );
        let bad = BridgeError::Config(ConfigError::invalid("?", "bad"));
        assert!(check_error(&bad).is_err());
        let bad = BridgeError::Config(ConfigError::invalid("file", "bad"));
        assert!(check_error(&bad).is_err());
        let key = BridgeError::Config(ConfigError::UnknownKey {
            path: "file".into(),
            expected: "run, stage".into(),
        });
        assert!(check_error(&key).is_ok());
        let line = BridgeError::Config(ConfigError::Syntax {
            path: "toml".into(),
            reason: "oops (line 3)".into(),
        });
        assert_eq!(check_error(&line), Ok(Outcome::Refused("toml".into())));
    }

    /// Nulls only where documented.
    #[test]
    fn outputs() {
        assert!(check_output(r#"{"metrics":{"rmste_um":null}}"#).is_err());
        assert!(check_output(r#"{"metrics":{"overshoot_pct":null}}"#).is_ok());
        assert!(check_output(r#"{"m":{"rmste_ss_um":null,"steady_state_samples":0}}"#).is_ok());
        assert!(check_output(r#"{"m":{"rmste_ss_um":null,"steady_state_samples":3}}"#).is_err());
        assert!(check_output(r#"{"impulse":[1.0,null]}"#).is_err());
    }
}
