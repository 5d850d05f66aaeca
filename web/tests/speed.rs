//! The native side of the lab's speed figure: wall time of the default
//! experiment (2 s at 2 kHz on the simulated PS1H80 stage, PID on the
//! standard sine, as the JSON text the lab's worker runs) through the same
//! path as the browser's `run`. A
//! measurement, not a budget check (budgets live in core's criterion
//! benches): run it in release and compare with the e2e test's browser figure,
//!
//! `cargo test -p piezolab-web --release --test speed -- --ignored --nocapture`
//! (`NATIVE=1 node tests/e2e/wasm-ab.mjs …` runs it between the browser's
//! rounds and prints the wasm/native ratio).
#![cfg(not(target_arch = "wasm32"))]

use std::time::Instant;

/// 300 runs of the default experiment timed in batches of 10 (as the e2e
/// test times the browser), after 30 runs of warm-up: median and best batch.
#[test]
#[ignore = "a measurement: run in release with --ignored --nocapture"]
fn native_run_time() {
    let text = &piezolab_web::default_experiment();
    for _ in 0..30 {
        piezolab_web::testing::digest(text).unwrap();
    }
    let mut batches: Vec<f64> = (0..30)
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..10 {
                let d = piezolab_web::testing::digest(text).unwrap();
                assert_eq!(d.len(), 16);
            }
            t0.elapsed().as_secs_f64() * 1e3 / 10.0
        })
        .collect();
    batches.sort_by(f64::total_cmp);
    println!(
        "native: default 2 s experiment (4000 samples) median {:.3} ms, best batch {:.3} ms ({} runs in batches of 10)",
        batches[batches.len() / 2],
        batches[0],
        batches.len() * 10
    );
}
