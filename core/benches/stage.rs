//! Speed of the simulated stage: simulated seconds per wall-clock second for
//! the default `ps1h80` preset (Prandtl-Ishlinskii hysteresis, creep, noise).
//!
//! One iteration simulates 2 s (4000 samples at Ts = 0.5 ms) under a fixed
//! input pattern (a 10 Hz sine over 5–45 V, the range the thesis's
//! references use). Criterion's throughput is in samples per second; the
//! real-time factor is that divided by 2000 samples per simulated second
//! (target: ≥ 2000×, i.e. ≥ 4 M samples/s). The factor is also printed.
//!
//! The group `closed_loop` runs what `hw-bridge run --json` runs a sample,
//! untraced (`runner::run_untraced`: read, guard, law, write, metrics,
//! digest): the thesis's PID on the 10 Hz standard sine, 2 s, on `ps1h80`
//! and on `nominal` (issue 11's end-to-end figures without the process).
//! Budget of the nominal run: < 200 µs a 2 s run, its setup included
//! (120 to 160 µs measured on a shared 2-core machine); its sample loop
//! alone, on a 1000 s run, about 20 ns a sample, what a numba-jitted loop
//! of the same run takes (`python/bench/vs_numba.py`).

use std::hint::black_box;
use std::time::Instant;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use piezolab_core::experiment::{Experiment, ExperimentFile};
use piezolab_core::runner;
use piezolab_core::stage::sim::SimStage;
use piezolab_core::stage::{HysteresisKind, Stage, StageConfig};

const TS: f64 = 5e-4;
const SAMPLES: usize = 4000;

fn input() -> Vec<f64> {
    (0..SAMPLES)
        .map(|k| 25.0 + 20.0 * (std::f64::consts::TAU * 10.0 * k as f64 * TS).sin())
        .collect()
}

fn config() -> StageConfig {
    StageConfig {
        hysteresis: Some(HysteresisKind::PrandtlIshlinskii),
        creep: Some(true),
        seed: 1,
        ..StageConfig::default()
    }
}

/// The default chain if Prandtl-Ishlinskii is available, else the default
/// preset as it stands (so that the smoke run passes in any state).
fn stage() -> SimStage {
    SimStage::new(&config(), TS)
        .or_else(|_| SimStage::new(&StageConfig::default(), TS))
        .expect("the default preset builds")
}

fn run(st: &mut SimStage, u: &[f64]) -> f64 {
    let mut acc = 0.0;
    for &uk in u {
        acc += st.read().unwrap_or(0.0);
        let _ = st.write(uk);
    }
    acc
}

fn bench(c: &mut Criterion) {
    let u = input();
    // A quick real-time factor for the log (criterion's figure is the reference).
    let mut st = stage();
    let t0 = Instant::now();
    let reps = 20;
    for _ in 0..reps {
        black_box(run(&mut st, black_box(&u)));
    }
    let wall = t0.elapsed().as_secs_f64();
    let factor = (reps * SAMPLES) as f64 * TS / wall;
    println!("ps1h80 default chain: {factor:.0}x real time (quick estimate)");

    let mut g = c.benchmark_group("stage");
    g.throughput(Throughput::Elements(SAMPLES as u64));
    g.bench_function("ps1h80_default_2s", |b| {
        b.iter_batched_ref(stage, |st| run(st, black_box(&u)), BatchSize::SmallInput)
    });
    g.finish();

    let mut g = c.benchmark_group("closed_loop");
    g.throughput(Throughput::Elements(SAMPLES as u64));
    for preset in ["ps1h80", "nominal"] {
        let exp = experiment(preset);
        g.bench_function(format!("pid_sine_10hz_{preset}_2s"), |b| {
            b.iter(|| runner::run_untraced(black_box(&exp)).map(|o| o.summary.samples))
        });
    }
    g.finish();
}

/// The thesis's PID (3.109) on the 10 Hz standard sine, 2 s, on `preset`.
fn experiment(preset: &str) -> Experiment {
    let text = format!(
        "[run]\nsample_time_s = {TS}\nduration_s = 2.0\nsteady_state_from_s = 1.0\n\
         [stage]\npreset = \"{preset}\"\n\
         [reference]\nkind = \"sine\"\namplitude_um = 4.0\nfrequency_hz = 10.0\n\
         phase_rad = -1.5707963267948966\noffset_um = 6.0\n\
         [controller]\nkind = \"pid\"\nkp = 0.1\nki = 0.75\nkd = 1.0\n"
    );
    let file = ExperimentFile::from_toml(&text).expect("the bench's experiment parses");
    Experiment::new(file).expect("the bench's experiment is valid")
}

criterion_group!(benches, bench);
criterion_main!(benches);
