//! PSO speed: population 15, 15 iterations (15 × 16 = 240 closed-loop runs:
//! the initial evaluation, then 15 iterations of 15 particles) on a 2 s
//! experiment at 2 kHz (4000 samples a run).
//!
//! Budget (issue 11): at most 100 ms per tuning. Measured on the default
//! `ps1h80` stage (the physical chain: hysteresis, creep, amplifier, sensor
//! noise) with (a) the PID on the standard 10 Hz sine, (b) the fractional
//! PI^αD^β (memory 100) on the step of Fig. 4.8, its safe zone
//! (4.33)–(4.37), and (c) the PID on the `nominal` stage, for comparison;
//! each on one core (`tune`, group `pso_15x15_2s_2khz`) and on two threads
//! (`tune_threads`, group `pso_15x15_2s_2khz_2threads`: the same result bit
//! for bit, the runs speculated two at a time). A position visited again is
//! answered from the evaluator's memo in both.
//! Smoke run: `cargo bench -p piezolab-core --bench pso -- --test`.

use core::ops::ControlFlow;
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use piezolab_core::ExperimentFile;
use piezolab_core::params::Value;
use piezolab_core::reference::ReferenceConfig;
use piezolab_core::stage::Preset;
use piezolab_core::tune::{self, PsoConfig, TuneSpec};

fn spec(file: &ExperimentFile) -> TuneSpec {
    TuneSpec {
        pso: PsoConfig {
            population: 15,
            iterations: 15,
            ..PsoConfig::default()
        },
        ..TuneSpec::defaults(file).expect("default ranges")
    }
}

fn pid_sine(preset: Preset) -> ExperimentFile {
    let mut f = ExperimentFile::default(); // PID on the standard sine, 2 s at 2 kHz
    f.stage.preset = preset;
    f
}

fn fopid_step() -> ExperimentFile {
    let mut f = ExperimentFile {
        reference: ReferenceConfig::Step {
            from_um: 0.0,
            to_um: 5.0,
            at_s: 0.0,
        },
        ..ExperimentFile::default()
    };
    let c = &mut f.controller;
    c.insert("kind".into(), Value::Str("fopid".into()));
    c.insert("memory".into(), Value::Int(100));
    f
}

fn cases() -> [(&'static str, ExperimentFile); 3] {
    [
        ("pid_sine_ps1h80", pid_sine(Preset::Ps1h80)),
        ("fopid_step_ps1h80", fopid_step()),
        ("pid_sine_nominal", pid_sine(Preset::Nominal)),
    ]
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("pso_15x15_2s_2khz");
    g.sample_size(10);
    for (name, file) in cases() {
        let s = spec(&file);
        g.bench_function(name, |b| {
            b.iter(|| {
                let t = tune::tune(black_box(&file), &s, &mut |_| ControlFlow::Continue(()))
                    .expect("tuning runs");
                assert_eq!(t.pso.evaluations, 240);
                black_box(t.best_cost)
            })
        });
    }
    g.finish();
}

fn bench_threads(c: &mut Criterion) {
    let mut g = c.benchmark_group("pso_15x15_2s_2khz_2threads");
    g.sample_size(10);
    for (name, file) in cases() {
        let s = spec(&file);
        // The same result as one core, and what speculation cost (printed once).
        let one = tune::tune(&file, &s, &mut |_| ControlFlow::Continue(())).expect("tuning runs");
        let (two, sp) = tune::tune_threads(&file, &s, 2, &mut |_| ControlFlow::Continue(()))
            .expect("tuning runs");
        assert_eq!(one.pso, two.pso, "{name}: threads changed the result");
        eprintln!(
            "{name}: 240 evaluations: {} runs in {} batches, {} thrown away by speculation, {} known",
            sp.runs, sp.batches, sp.wasted, sp.known
        );
        g.bench_function(name, |b| {
            b.iter(|| {
                let (t, _) =
                    tune::tune_threads(black_box(&file), &s, 2, &mut |_| ControlFlow::Continue(()))
                        .expect("tuning runs");
                assert_eq!(t.pso.evaluations, 240);
                black_box(t.best_cost)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench, bench_threads);
criterion_main!(benches);
