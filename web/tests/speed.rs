//! The native side of the lab's speed figure: wall time of the default
//! experiment (2 s at 2 kHz on the simulated PS1H80 stage, PID on the
//! standard sine) through the same path as the browser's `run`. A
//! measurement, not a budget check (budgets live in core's criterion
//! benches): run it in release and compare with the e2e test's browser figure,
//!
//! `cargo test -p piezolab-web --release --test speed -- --ignored --nocapture`
#![cfg(not(target_arch = "wasm32"))]

use std::time::Instant;

/// Median and minimum of 200 runs of the default experiment, printed.
#[test]
#[ignore = "a measurement: run in release with --ignored --nocapture"]
fn native_run_time() {
    let text = "";
    let mut times: Vec<f64> = (0..230)
        .map(|_| {
            let t0 = Instant::now();
            let d = piezolab_web::testing::digest(text).unwrap();
            let dt = t0.elapsed().as_secs_f64() * 1e3;
            assert_eq!(d.len(), 16);
            dt
        })
        .skip(30)
        .collect();
    times.sort_by(f64::total_cmp);
    println!(
        "native: default 2 s experiment (4000 samples) median {:.3} ms, min {:.3} ms over {} runs",
        times[times.len() / 2],
        times[0],
        times.len()
    );
}
