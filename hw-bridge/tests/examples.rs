//! The repository's `examples/`: every file validates and runs through
//! `hw-bridge run --json` with the digest pinned in `examples/digests.txt`,
//! says in its header what it shows and where in the thesis, and together
//! they cover every law, hysteresis model and reference kind.
//!
//! A change of a digest is deliberate: rerun with `PIEZOLAB_BLESS=1` to
//! rewrite the table, and say why in the commit.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use common::{example_files, examples_dir, run};
use piezolab_core::params::Value;
use piezolab_core::reference::REFERENCE_FIELDS;
use piezolab_core::stage::{HysteresisKind, Preset};
use piezolab_core::{Experiment, ExperimentFile};

/// The file's name, for the table and messages.
fn name(p: &Path) -> String {
    p.file_name().unwrap().to_str().unwrap().to_string()
}

/// The parsed file, its `samples` CSV read as `run` reads it.
fn load(p: &Path) -> ExperimentFile {
    piezolab_hw_bridge::run::load(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The pinned table: `name digest` per line, `#` lines are comments.
fn pinned() -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(examples_dir().join("digests.txt")).unwrap();
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let mut it = l.split_whitespace();
            let (n, d) = (it.next().unwrap(), it.next().unwrap());
            assert_eq!(it.next(), None, "digests.txt: {l}");
            (n.to_string(), d.to_string())
        })
        .collect()
}

const TABLE_HEADER: &str = "\
# The digest of `hw-bridge run FILE --json` for every experiment of this
# folder (hw-bridge/tests/examples.rs checks it). A change is deliberate:
# rerun that test with PIEZOLAB_BLESS=1 to rewrite this file, and say why.
";

/// Every example is accepted by core's validation, runs to its end (exit
/// 0, round(D/Ts) samples, finite figures) and gives its pinned digest.
#[test]
fn every_example_runs_with_its_pinned_digest() {
    let files = example_files();
    assert!(files.len() >= 9, "{} examples", files.len());
    let mut got = BTreeMap::new();
    for p in &files {
        let exp = Experiment::new(load(p)).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let out = run(&["run", p.to_str().unwrap(), "--json"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{}: {err}", p.display());
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(
            v["samples"].as_u64(),
            Some(exp.samples() as u64),
            "{}",
            name(p)
        );
        assert_eq!(v["controller"], exp.controller_kind().as_str());
        assert!(v.get("trips").is_none(), "{}: {}", name(p), v["trips"]);
        for (k, m) in v["metrics"].as_object().unwrap() {
            assert!(
                m.is_null() || m.as_f64().unwrap().is_finite(),
                "{}: {k}",
                name(p)
            );
        }
        got.insert(name(p), v["digest"].as_str().unwrap().to_string());
    }
    if std::env::var_os("PIEZOLAB_BLESS").is_some() {
        let mut text = String::from(TABLE_HEADER);
        for (n, d) in &got {
            text.push_str(&format!("{n} {d}\n"));
        }
        std::fs::write(examples_dir().join("digests.txt"), text).unwrap();
        return;
    }
    assert_eq!(
        got,
        pinned(),
        "a digest moved (left: now, right: examples/digests.txt); if deliberate, \
         rerun with PIEZOLAB_BLESS=1 and say why in the commit"
    );
}

/// Every example opens with a comment that says what it shows and where in
/// the thesis it comes from (a figure, a section or an equation number).
#[test]
fn every_example_has_a_header() {
    for p in example_files() {
        let text = std::fs::read_to_string(&p).unwrap();
        let head: Vec<&str> = text.lines().take_while(|l| l.starts_with('#')).collect();
        assert!(!head.is_empty(), "{}: no header comment", name(&p));
        let head = head.join(" ");
        let cites = ["Fig. ", "Sec. ", "("].iter().any(|c| head.contains(c));
        assert!(
            cites,
            "{}: the header names no figure or equation",
            name(&p)
        );
    }
}

/// Together the examples run every law of the registry, every hysteresis
/// model (each named by `stage.hysteresis`), both presets and every
/// reference kind.
#[test]
fn the_examples_cover_every_law_model_and_reference_kind() {
    let mut laws = BTreeSet::new();
    let mut models = BTreeSet::new();
    let mut presets = BTreeSet::new();
    let mut references = BTreeSet::new();
    for p in example_files() {
        let f = load(&p);
        match f.controller.get("kind") {
            Some(Value::Str(k)) => laws.insert(k.clone()),
            other => panic!("{}: controller.kind {other:?}", name(&p)),
        };
        if let Some(h) = f.stage.hysteresis {
            models.insert(h.name());
        }
        presets.insert(f.stage.preset.name());
        references.insert(f.reference.kind());
    }
    let want: BTreeSet<String> = piezolab_core::control::LAWS
        .iter()
        .map(|l| l.kind.to_string())
        .collect();
    assert_eq!(laws, want, "laws");
    let want: BTreeSet<&str> = HysteresisKind::ALL.iter().map(|h| h.name()).collect();
    assert_eq!(models, want, "hysteresis models");
    let want: BTreeSet<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
    assert_eq!(presets, want, "presets");
    let want: BTreeSet<&str> = REFERENCE_FIELDS.iter().map(|(k, _)| *k).collect();
    assert_eq!(references, want, "reference kinds");
}

/// The digest table names exactly the experiment files of the folder.
#[test]
fn the_digest_table_names_every_example() {
    let files: BTreeSet<String> = example_files().iter().map(|p| name(p)).collect();
    let table: BTreeSet<String> = pinned().into_keys().collect();
    assert_eq!(files, table);
}
