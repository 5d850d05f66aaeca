//! The native side of `bench/overhead.py`: the same runs as
//! `Experiment.run` makes from Python, called from Rust on the same core
//! built with the same profile (this crate's `[profile.release]`), so the
//! difference is the Python call alone.
//!
//! `cargo run --release --locked --example native_run -- FILE REPS trace|untraced`
//! prints one line of JSON: the seconds of each call and the digest.

use std::time::Instant;

use piezolab_core::{Experiment, ExperimentFile, runner};

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [file, reps, mode] = args.as_slice() else {
        return Err("usage: native_run FILE REPS trace|untraced".into());
    };
    let text = std::fs::read_to_string(file).map_err(|e| format!("{file}: {e}"))?;
    let exp = Experiment::new(ExperimentFile::parse(&text).map_err(|e| e.to_string())?)
        .map_err(|e| e.to_string())?;
    let reps: usize = reps.parse().map_err(|_| "REPS: a count")?;
    let traced = mode == "trace";
    let mut secs = Vec::with_capacity(reps);
    let mut digest = String::new();
    for _ in 0..reps {
        let t = Instant::now();
        let out = if traced {
            runner::run(&exp)
        } else {
            runner::run_untraced(&exp)
        }
        .map_err(|e| e.to_string())?;
        secs.push(t.elapsed().as_secs_f64());
        digest = out.summary.digest;
    }
    let list: Vec<String> = secs.iter().map(|s| format!("{s:e}")).collect();
    println!(
        "{{\"secs\": [{}], \"digest\": \"{digest}\"}}",
        list.join(", ")
    );
    Ok(())
}
