//! Every `hw-bridge` command that README.md shows in a code block works from
//! a bare clone: run from the repository root with the built binary, it
//! exits 0. A usage line (a synopsis with placeholders such as `FILE` or
//! `[--json]`) cannot be run as it stands: its subcommand's `--help` must
//! exit 0 and name every option the line shows.
//!
//! Skipped, and printed as skipped: `serve` and `emulate-stage` (they run
//! until stopped) and any command that names a device (`serial:PATH`, a
//! `/dev/` path: it needs hardware or an emulator's pty).
#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::BIN;

/// The repository's root, where README's commands run.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A command of a README code block: its arguments after the binary, and
/// the line it was on.
#[derive(Debug)]
struct Shown {
    line: usize,
    text: String,
    args: Vec<String>,
}

/// Every `hw-bridge …` and `cargo run … -p piezolab-hw-bridge -- …` line of
/// the fenced code blocks of `md` (blocks marked `json`, `text` or `toml`
/// are output or file contents, not commands). A line that starts with
/// white space continues the command above it.
fn commands(md: &str) -> Vec<Shown> {
    let mut out: Vec<Shown> = Vec::new();
    let mut fence: Option<String> = None;
    for (i, line) in md.lines().enumerate() {
        if let Some(rest) = line.trim_start().strip_prefix("```") {
            fence = match fence {
                None => Some(rest.trim().to_string()),
                Some(_) => None,
            };
            continue;
        }
        let Some(lang) = &fence else { continue };
        if matches!(lang.as_str(), "json" | "text" | "toml") {
            continue;
        }
        if line.starts_with(char::is_whitespace)
            && !line.trim().is_empty()
            && let Some(last) = out.last_mut().filter(|s| s.line + 1 == i)
        {
            last.text.push(' ');
            last.text.push_str(line.trim());
            last.args
                .extend(line.split_whitespace().map(str::to_string));
            last.line = i;
            continue;
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        let args = if words.first() == Some(&"hw-bridge") {
            &words[1..]
        } else if words.starts_with(&["cargo", "run"])
            && words.windows(2).any(|w| w == ["-p", "piezolab-hw-bridge"])
        {
            match words.iter().position(|w| *w == "--") {
                Some(p) => &words[p + 1..],
                None => &words[words.len()..],
            }
        } else {
            continue;
        };
        out.push(Shown {
            line: i,
            text: line.trim().to_string(),
            args: args.iter().map(|s| s.to_string()).collect(),
        });
    }
    out
}

/// A usage line: it has a placeholder (an upper-case word such as `FILE`,
/// `PATH`, `N`) or optional or alternative parts (`[`, `|`, `...`).
fn is_synopsis(args: &[String]) -> bool {
    args.iter().any(|a| {
        a.contains('[')
            || a.contains('|')
            || a.contains("...")
            || a.contains('…')
            || a.split(|c: char| !c.is_ascii_alphanumeric() && c != '_')
                .any(|w| !w.is_empty() && w.chars().all(|c| c.is_ascii_uppercase() || c == '_'))
    })
}

/// Why a command is not run, or `None` to run it.
fn skip_reason(args: &[String]) -> Option<&'static str> {
    match args.first().map(String::as_str) {
        Some("serve") => return Some("serve runs until stopped"),
        Some("emulate-stage") => return Some("emulate-stage runs until stopped"),
        _ => {}
    }
    args.iter()
        .any(|a| a.contains("serial:") || a.starts_with("/dev/"))
        .then_some("needs a device (serial:PATH)")
}

/// Runs `args` from the repository root, killed after `limit`.
fn run_from_root(args: &[String], limit: Duration) -> (Option<i32>, String) {
    let mut child = Command::new(BIN)
        .args(args)
        .current_dir(root())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let out = child.wait_with_output().unwrap();
            return (status.code(), String::from_utf8_lossy(&out.stderr).into());
        }
        if t0.elapsed() > limit {
            child.kill().unwrap();
            child.wait().unwrap();
            return (None, format!("still running after {limit:?}"));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Every concrete `hw-bridge` command of README's code blocks exits 0 when
/// run from the repository root; every usage line's subcommand has a
/// `--help` naming each of its options.
#[test]
fn every_readme_command_works_from_the_repository_root() {
    let md = std::fs::read_to_string(root().join("README.md")).unwrap();
    let shown = commands(&md);
    let (mut ran, mut checked, mut failed) = (0, 0, Vec::new());
    for s in &shown {
        let at = format!("README.md line {}: {}", s.line + 1, s.text);
        if let Some(why) = skip_reason(&s.args)
            && !is_synopsis(&s.args)
        {
            eprintln!("skipped ({why}): {at}");
            continue;
        }
        if is_synopsis(&s.args) {
            checked += 1;
            let sub = s.args[0].clone();
            let out = Command::new(BIN).args([&sub, "--help"]).output().unwrap();
            let help = String::from_utf8_lossy(&out.stdout).to_string()
                + &String::from_utf8_lossy(&out.stderr);
            if out.status.code() != Some(0) {
                failed.push(format!("{at}: `{sub} --help` exit {:?}", out.status.code()));
                continue;
            }
            for opt in s.args.iter().filter_map(|a| {
                let o = a.trim_start_matches('[');
                o.starts_with("--").then(|| {
                    o.trim_end_matches(|c: char| !c.is_ascii_alphanumeric())
                        .split('=')
                        .next()
                        .unwrap()
                        .to_string()
                })
            }) {
                if !help.contains(&opt) {
                    failed.push(format!("{at}: `{sub} --help` does not name {opt}"));
                }
            }
            continue;
        }
        ran += 1;
        let (code, err) = run_from_root(&s.args, Duration::from_secs(300));
        if code != Some(0) {
            failed.push(format!("{at}: exit {code:?}: {}", err.trim()));
        }
    }
    eprintln!("{ran} commands run, {checked} usage lines checked against --help");
    assert!(failed.is_empty(), "{}", failed.join("\n"));
    assert!(ran >= 1, "README shows no runnable hw-bridge command");
}

/// The extraction itself: a block's commands, a continued line, the cargo
/// spelling, and the blocks that are not commands.
#[test]
fn commands_are_read_from_code_blocks() {
    let md = "text `hw-bridge no`\n```\nhw-bridge run a.toml --json\n\
              cargo run --release -p piezolab-hw-bridge -- identify --json\n\
              hw-bridge serve [--port 8080]\n        [--www DIR]\ncargo xtask test\n```\n\
              ```json\nhw-bridge not-a-command\n```\n";
    let c = commands(md);
    let args: Vec<Vec<&str>> = c
        .iter()
        .map(|s| s.args.iter().map(String::as_str).collect())
        .collect();
    assert_eq!(
        args,
        [
            vec!["run", "a.toml", "--json"],
            vec!["identify", "--json"],
            vec!["serve", "[--port", "8080]", "[--www", "DIR]"],
        ]
    );
    assert!(!is_synopsis(&c[0].args));
    assert!(is_synopsis(&c[2].args));
    assert_eq!(skip_reason(&c[2].args), Some("serve runs until stopped"));
    let dev: Vec<String> = ["run", "x.toml", "--backend", "serial:/dev/pts/3"]
        .map(String::from)
        .to_vec();
    assert_eq!(skip_reason(&dev), Some("needs a device (serial:PATH)"));
}
