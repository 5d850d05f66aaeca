//! Determinism: the same experiment file gives the same trace, bit for bit.

use piezolab_core::runner::{self, RunOutput};
use piezolab_core::{Experiment, ExperimentFile};

/// The golden experiment (also checked by the wasm build).
const GOLDEN: &str = include_str!("../golden/experiment.toml");

fn run(text: &str) -> RunOutput {
    let file = ExperimentFile::from_toml(text).unwrap();
    runner::run(&Experiment::new(file).unwrap()).unwrap()
}

fn bits(col: &[f64]) -> Vec<u64> {
    col.iter().map(|x| x.to_bits()).collect()
}

/// The golden digest: the first word of the first line of
/// tests/golden/digest.txt that is not a comment.
fn golden() -> &'static str {
    include_str!("../golden/digest.txt")
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
        .and_then(|l| l.split_whitespace().next())
        .unwrap()
}

/// Two runs of the golden file give identical bits in every column, and the
/// same digest.
#[test]
fn two_runs_identical_bits() {
    let a = run(GOLDEN);
    let b = run(GOLDEN);
    assert_eq!(a.trace.len(), 1000);
    for (x, y) in [
        (&a.trace.y, &b.trace.y),
        (&a.trace.u, &b.trace.u),
        (&a.trace.e, &b.trace.e),
        (&a.trace.y_d, &b.trace.y_d),
    ] {
        assert_eq!(bits(x), bits(y));
    }
    assert_eq!(a.summary.digest, b.summary.digest);
    assert_eq!(a.summary.digest.len(), 16);
}

/// The seed matters: another seed gives other noise, hence another trace.
#[test]
fn seed_changes_the_trace() {
    let a = run(GOLDEN);
    let b = run(&GOLDEN.replace("seed = 1", "seed = 2"));
    assert_ne!(a.summary.digest, b.summary.digest);
    // Only the noise differs: the runs stay close (a few noise levels).
    let d = a
        .trace
        .y
        .iter()
        .zip(&b.trace.y)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    assert!(d > 0.0 && d < 0.1, "{d}");
}

/// Without noise, the seed does not matter (no other random draw in the stage).
#[test]
fn noise_free_run_independent_of_seed() {
    let quiet = GOLDEN.replace("noise_um = 0.003", "noise_um = 0.0");
    let a = run(&quiet);
    let b = run(&quiet.replace("seed = 1", "seed = 7"));
    assert_eq!(a.summary.digest, b.summary.digest);
}

/// The golden digest (tests/golden/digest.txt, 16 hex digits, as
/// `summary.digest`): the golden experiment's trace must hash to it, here
/// and in the wasm build. If this fails, something changed the trace: if the
/// change is deliberate, update digest.txt in the same commit and say why.
#[test]
fn golden_digest() {
    let want = golden();
    let out = run(GOLDEN);
    assert_eq!(out.trace.len(), 1000);
    assert_eq!(
        out.summary.digest, want,
        "the golden trace moved (RMSTE {} um)",
        out.summary.metrics.rmste_um
    );
}

/// The streamed digest is the trace's, row by row: the same experiment
/// gives one digest through `MeasuredLoop` with and without a trace.
#[test]
fn streamed_digest_is_the_traces() {
    let exp = Experiment::new(ExperimentFile::from_toml(GOLDEN).unwrap()).unwrap();
    let traced = runner::run(&exp).unwrap();
    let untraced = runner::run_untraced(&exp).unwrap();
    assert_eq!(format!("{:016x}", traced.trace.digest()), golden());
    assert_eq!(untraced.summary.digest, golden());
    assert!(untraced.trace.is_empty());
}
