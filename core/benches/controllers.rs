//! One control step per law: criterion's time per iteration is ns/step.
//!
//! Every law of `control::LAWS` that builds is measured, with its defaults
//! except the sizes the budgets name: `memory = 100` for fopid and dfismc,
//! `horizon = 10` for mpc and pseudo-mpc. Each iteration is one
//! `Controller::step` on changing inputs (a measured y that tracks a 10 Hz
//! sine with a small error, the applied u fed back, the reference window
//! moving with k), so no branch or cache sees the same sample twice in a row.
//!
//! Budgets on one core: pid, dsmc, dismc, ppf-dsmc < 50 ns; fopid and dfismc
//! (memory 100) < 1 µs; mpc and pseudo-mpc (horizon 10) < 2 µs. The benches
//! are listed in the order of the thesis's Fig. 5.2 (PID, fractional PID,
//! pseudo MPC, PPF-DSMC, DFISMC), then the other laws (MPC, DSMC, DISMC).
//! Smoke run: `cargo bench -p piezolab-core --bench controllers -- --test`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use piezolab_core::control::{self, BuildContext, Controller, Sample};
use piezolab_core::params::{Params, Value};

const TS: f64 = 5e-4;
/// Length of the input pattern (one period of the 10 Hz sine is 200 samples).
const N: usize = 4000;

/// Fig. 5.2's order first, then the rest of the registry.
const ORDER: &[&str] = &[
    "pid",
    "fopid",
    "pseudo-mpc",
    "ppf-dsmc",
    "dfismc",
    "mpc",
    "dsmc",
    "dismc",
];

fn table(kind: &str) -> Params {
    let mut p = Params::new();
    p.insert("kind".into(), Value::Str(kind.into()));
    match kind {
        "fopid" | "dfismc" => {
            p.insert("memory".into(), Value::Int(100));
        }
        "mpc" | "pseudo-mpc" => {
            p.insert("horizon".into(), Value::Int(10));
        }
        _ => {}
    }
    p
}

/// The law of `kind`, built from `table(kind)` or, if that is refused, its
/// defaults; None if it does not build at all (a stub).
fn build(kind: &str) -> Option<(Box<dyn Controller>, &'static str)> {
    let mut warnings = Vec::new();
    let mut d = BuildContext {
        ts: TS,
        u_min: 0.0,
        u_max: 65.0,
        y_d0: 2.0,
        warnings: &mut warnings,
    };
    match control::build(&table(kind), &mut d) {
        Ok(b) => Some((b.controller, "")),
        Err(e) => {
            eprintln!("{kind}: {e}; benchmarking its defaults");
            let mut only_kind = Params::new();
            only_kind.insert("kind".into(), Value::Str(kind.into()));
            control::build(&only_kind, &mut d)
                .ok()
                .map(|b| (b.controller, " (defaults)"))
        }
    }
}

fn bench(c: &mut Criterion) {
    let yd: Vec<f64> = (0..N + 64)
        .map(|k| 6.0 - 4.0 * (std::f64::consts::TAU * 10.0 * k as f64 * TS).cos())
        .collect();
    // A measured output that lags the reference a little, with a ripple.
    let y: Vec<f64> = (0..N)
        .map(|k| yd[k.saturating_sub(1)] + 0.01 * (0.37 * k as f64).sin())
        .collect();
    let mut g = c.benchmark_group("control_step");
    let kinds = ORDER.iter().copied().chain(
        control::LAWS
            .iter()
            .map(|l| l.kind)
            .filter(|k| !ORDER.contains(k)),
    );
    for (i, kind) in kinds.enumerate() {
        let Some((mut ctrl, note)) = build(kind) else {
            panic!("{kind}: its defaults are refused");
        };
        let need = ctrl.preview() + 1;
        if need > 64 {
            eprintln!("{kind}: preview {need} too long for this bench, skipped");
            continue;
        }
        let mut k = 0usize;
        let mut u_prev = 0.0f64;
        g.bench_function(format!("{}_{kind}{note}", i + 1), |b| {
            b.iter(|| {
                let s = Sample {
                    k,
                    y: black_box(y[k % N]),
                    u_prev,
                    y_d: black_box(&yd[k % N..k % N + need]),
                };
                let u = ctrl.step(&s);
                u_prev = if u.is_finite() {
                    u.clamp(0.0, 65.0)
                } else {
                    u_prev
                };
                k += 1;
                black_box(u)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
