//! Property tests over EVERY law in `piezolab_core::control::LAWS`: random
//! valid parameters (drawn from each law's own `ParamSpec` list), random
//! references of several kinds, on the nominal and the ps1h80 stages, short
//! runs, sometimes with a hit. Properties: u is always finite and within the
//! actuator range, the law never returns a non-finite u (the runner would
//! have to hold), its signals are finite, nothing panics, and the same inputs
//! give bit-identical traces. Far-too-large gains may drive the ps1h80 out of
//! its travel: the loop then trips and ramps to the safe output, which is
//! fine and counted; the properties hold for every row that ran.
//!
//! A law that refuses a random combination with a `ConfigError` is fine (a
//! cross-parameter condition a single range cannot state) and counted; a law
//! whose own defaults are refused fails the test.
//!
//! The RNG is deterministic (fixed seed), so CI runs the same cases every time.

use piezolab_core::control::{self, BuildContext, Controller, LAWS, LawInfo, Sample};
use piezolab_core::experiment::{ExperimentFile, RunConfig};
use piezolab_core::params::{Bound, ParamKind, Params, Value};
use piezolab_core::reference::{ReferenceConfig, SineComponent};
use piezolab_core::safety::TripReason;
use piezolab_core::stage::{DisturbanceConfig, DisturbanceKind, Preset, StageConfig};
use piezolab_core::{Experiment, runner};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// Cases per law and stage: few, the runs are debug builds in CI.
const CASES: u32 = 20;
/// Samples per run (0.1 s at 2 kHz).
const SAMPLES: f64 = 200.0;

fn runner() -> TestRunner {
    let cfg = Config {
        cases: CASES,
        failure_persistence: None,
        ..Config::default()
    };
    TestRunner::new_with_rng(cfg, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
}

/// The law of `info` at its defaults, designed for Ts = 0.5 ms, u in 0..65 V
/// and y_{d,0} = `y_d0`.
fn default_law(info: &LawInfo, y_d0: f64) -> Box<dyn Controller> {
    let mut def = Params::new();
    def.insert("kind".into(), Value::Str(info.kind.into()));
    let mut warnings = Vec::new();
    let mut cx = BuildContext {
        ts: 0.0005,
        u_min: 0.0,
        u_max: 65.0,
        y_d0,
        warnings: &mut warnings,
    };
    match control::build(&def, &mut cx) {
        Ok(b) => b.controller,
        Err(e) => panic!("{}: {e}", info.kind),
    }
}

/// A value of `kind` from a uniform draw `t` in [0, 1] (and `pick` for
/// choices). Unbounded sides reach ten times the default's size (at least
/// 10) beyond it, so gains range from tiny to far too large.
fn draw(kind: &ParamKind, t: f64, pick: usize) -> Option<Value> {
    match *kind {
        ParamKind::Real { default, min, max } => {
            let span = 10.0 * default.abs().max(1.0);
            let (lo, lo_open) = match min {
                Bound::None => (default - span, false),
                Bound::Closed(x) => (x, false),
                Bound::Open(x) => (x, true),
            };
            let (hi, hi_open) = match max {
                Bound::None => (default.max(lo) + span, false),
                Bound::Closed(x) => (x, false),
                Bound::Open(x) => (x, true),
            };
            // Keep clear of open ends by a relative hair.
            let eps = 1e-3 * (hi - lo);
            let a = if lo_open { lo + eps } else { lo };
            let b = if hi_open { hi - eps } else { hi };
            Some(Value::Float(a + (b - a) * t))
        }
        ParamKind::Int { default, min, max } => {
            // Keep integer parameters (horizons, memories) small: short, fast runs.
            let hi = max.min(min.max(default).saturating_mul(2).max(min + 4));
            let n = (hi - min + 1).max(1) as f64;
            Some(Value::Int(min + ((t * n) as i64).min(hi - min)))
        }
        ParamKind::Bool { .. } => Some(Value::Bool(t < 0.5)),
        ParamKind::Choice { options, .. } => {
            Some(Value::Str(options[pick % options.len()].to_string()))
        }
        ParamKind::Other => None,
    }
}

fn controller_table(info: &LawInfo, draws: &[(f64, usize)]) -> Params {
    let mut p = Params::new();
    p.insert("kind".into(), Value::Str(info.kind.into()));
    for (spec, &(t, pick)) in info.params.iter().zip(draws) {
        // One key in four is left out (its default applies), so that
        // combinations with keys that only go with others get drawn too.
        if pick % 4 == 0 {
            continue;
        }
        if let Some(v) = draw(&spec.kind, t, pick / 4) {
            p.insert(spec.name.into(), v);
        }
    }
    p
}

/// A reference of kind `kind % 6`, kept inside the stages' travel (0–20 µm).
fn reference(kind: usize, a: f64, b: f64, c: f64) -> ReferenceConfig {
    let level = 1.0 + 12.0 * a;
    let f = 1.0 + 79.0 * b;
    match kind % 6 {
        0 => ReferenceConfig::Step {
            from_um: 0.0,
            to_um: level,
            at_s: 0.02 * c,
        },
        1 => ReferenceConfig::Sine {
            amplitude_um: 4.0 * c,
            frequency_hz: f,
            phase_rad: -std::f64::consts::FRAC_PI_2,
            offset_um: level,
        },
        2 => ReferenceConfig::Multisine {
            offset_um: level,
            component: vec![
                SineComponent {
                    amplitude_um: 2.0 * c,
                    frequency_hz: f,
                    phase_rad: 0.3,
                },
                SineComponent {
                    amplitude_um: 1.0,
                    frequency_hz: 3.0 * f,
                    phase_rad: 1.0,
                },
            ],
        },
        3 => ReferenceConfig::Chirp {
            amplitude_um: 4.0 * c,
            amplitude_rate_um_per_s: -5.0,
            frequency_hz: f,
            frequency_rate_hz_per_s: 100.0,
            phase_rad: -std::f64::consts::FRAC_PI_2,
            offset_um: level,
        },
        4 => ReferenceConfig::Sawtooth {
            low_um: 0.5,
            high_um: 0.5 + level,
            frequency_hz: f,
        },
        _ => ReferenceConfig::Triangle {
            low_um: 1.0,
            high_um: 1.0 + level,
            frequency_hz: f,
        },
    }
}

/// A hit of `amp` µm for 5 ms at 40 ms, or none when `amp` is 0.
fn hit(amp: f64) -> Vec<DisturbanceConfig> {
    if amp == 0.0 {
        return Vec::new();
    }
    vec![DisturbanceConfig {
        kind: DisturbanceKind::Impulse,
        at_s: 0.04,
        amplitude_um: amp,
        duration_s: 0.005,
        frequency_hz: 1.0,
    }]
}

fn file(preset: Preset, seed: u64, r: ReferenceConfig, ctrl: Params) -> ExperimentFile {
    ExperimentFile {
        run: RunConfig {
            sample_time_s: 0.0005,
            duration_s: SAMPLES * 0.0005,
            steady_state_from_s: 0.05,
        },
        stage: StageConfig {
            preset,
            seed,
            ..StageConfig::default()
        },
        reference: r,
        controller: ctrl,
    }
}

#[derive(Default, Debug)]
struct Tally {
    ran: usize,
    refused: usize,
    tripped: usize,
}

/// The properties for one law on one stage; returns what happened.
fn check_law(info: &'static LawInfo, preset: Preset) -> Tally {
    // A law's own defaults must be valid.
    let mut def = Params::new();
    def.insert("kind".into(), Value::Str(info.kind.into()));
    if let Err(e) = Experiment::new(file(preset, 1, ReferenceConfig::default(), def)) {
        panic!("{}: the defaults are refused: {e}", info.kind);
    }
    let n = info.params.len();
    let strat = (
        prop::collection::vec((0.0f64..=1.0, 0usize..32), n),
        (0usize..6, 0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0),
        0u64..1000,
        prop_oneof![Just(0.0), -5.0f64..5.0],
    );
    let mut tally = Tally::default();
    let tally_cell = std::cell::RefCell::new(&mut tally);
    let mut r = runner();
    let result = r.run(&strat, |(draws, (kind, a, b, c), seed, amp)| {
        let mut f = file(
            preset,
            seed,
            reference(kind, a, b, c),
            controller_table(info, &draws),
        );
        f.stage.disturbance = hit(amp);
        let exp = match Experiment::new(f) {
            Ok(e) => e,
            Err(_) => {
                tally_cell.borrow_mut().refused += 1;
                return Ok(());
            }
        };
        let info_stage = piezolab_core::stage::build(&exp.file().stage, exp.ts())
            .expect("stage")
            .info()
            .limits;
        let one = runner::run(&exp).expect("built once already");
        let two = runner::run(&exp).expect("built once already");
        let t = &one.trace;
        match &one.trip {
            None => prop_assert_eq!(t.len(), exp.samples()),
            Some((k, TripReason::Travel { .. })) => {
                prop_assert_eq!(t.run_len, *k);
                tally_cell.borrow_mut().tripped += 1;
            }
            Some((k, r)) => prop_assert!(false, "{}: tripped at {}: {}", info.kind, k, r),
        }
        for (k, &u) in t.u.iter().enumerate() {
            prop_assert!(
                u.is_finite() && u >= info_stage.u_min_v && u <= info_stage.u_max_v,
                "{}: u[{}] = {} outside [{}, {}]",
                info.kind,
                k,
                u,
                info_stage.u_min_v,
                info_stage.u_max_v
            );
        }
        prop_assert!(
            !one.summary
                .warnings
                .iter()
                .any(|w| w.contains("non-finite")),
            "{}: {:?}",
            info.kind,
            one.summary.warnings
        );
        prop_assert!(one.stopped.is_none(), "{:?}", one.stopped);
        // What the lab plots is finite too.
        for (name, col) in t.signal_names.iter().zip(&t.signals) {
            prop_assert!(
                col[..t.run_len].iter().all(|x| x.is_finite()),
                "{}: signal {} not finite",
                info.kind,
                name
            );
        }
        // Same inputs, same outputs, to the bit.
        prop_assert_eq!(t.digest(), two.trace.digest());
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        prop_assert_eq!(bits(&t.u), bits(&two.trace.u));
        prop_assert_eq!(bits(&t.y), bits(&two.trace.y));
        tally_cell.borrow_mut().ran += 1;
        Ok(())
    });
    if let Err(e) = result {
        panic!("{} on {:?}: {e}", info.kind, preset);
    }
    tally
}

fn every_law(preset: Preset) {
    for info in LAWS {
        let t = check_law(info, preset);
        eprintln!(
            "{:>12} on {preset:?}: {} runs ({} tripped out of travel), {} random combinations refused",
            info.kind, t.ran, t.tripped, t.refused
        );
        assert!(t.ran > 0, "{} on {preset:?}: no run", info.kind);
    }
}

/// Every law on the nominal plant (2.1): finite, in range, deterministic.
#[test]
fn every_law_on_nominal() {
    every_law(Preset::Nominal);
}

/// Every law on the simulated PS1H80 stage: finite, in range, deterministic.
#[test]
fn every_law_on_ps1h80() {
    every_law(Preset::Ps1h80);
}

/// Every law, fed directly with wild measurements (far outside the
/// stage's travel, jumping every sample), returns a finite u by itself: the
/// runner's hold on a non-finite u is a safety net, not the law's job.
#[test]
fn raw_output_finite_for_wild_measurements() {
    for info in LAWS {
        let mut c = default_law(info, 5.0);
        let yd: Vec<f64> = (0..c.preview() + 1)
            .map(|i| 5.0 + i as f64 * 0.01)
            .collect();
        // xorshift64: a fixed sequence of uniform draws in [-1, 1).
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut uniform = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        };
        let mut u_prev = 0.0;
        for k in 0..300 {
            let y = match k % 4 {
                0 => 1.0e3 * uniform(),
                1 => 30.0 * uniform(),
                2 => 0.0,
                _ => 1.0e3,
            };
            let u = c.step(&Sample {
                k,
                y,
                u_prev,
                y_d: &yd,
            });
            assert!(u.is_finite(), "{}: u = {u} at k = {k} (y = {y})", info.kind);
            u_prev = u.clamp(0.0, 65.0);
        }
    }
}

/// `Controller::reset` returns every law to its state right after
/// construction: the same inputs after a reset give the same outputs and
/// signals, to the bit.
#[test]
fn reset_restores_the_fresh_law() {
    for info in LAWS {
        let mut c = default_law(info, 2.0);
        let n = 300;
        let yd: Vec<f64> = (0..n + c.preview() + 1)
            .map(|k| 6.0 - 4.0 * (std::f64::consts::TAU * 10.0 * k as f64 * 0.0005).cos())
            .collect();
        let pass = |c: &mut dyn Controller| -> Vec<u64> {
            let mut out = Vec::new();
            let mut u_prev = 0.0;
            for k in 0..n {
                let y = 0.9 * yd[k] + 0.05 * (0.7 * k as f64).sin();
                let u = c.step(&Sample {
                    k,
                    y,
                    u_prev,
                    y_d: &yd[k..k + c.preview() + 1],
                });
                out.push(u.to_bits());
                out.extend(c.signals().iter().map(|x| x.to_bits()));
                u_prev = if u.is_finite() {
                    u.clamp(0.0, 65.0)
                } else {
                    u_prev
                };
            }
            out
        };
        let first = pass(&mut *c);
        c.reset();
        let second = pass(&mut *c);
        assert!(
            first == second,
            "{}: reset does not restore the fresh law",
            info.kind
        );
    }
}
