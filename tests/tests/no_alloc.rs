//! No allocation per control step: a counting global allocator proves that
//! `runner::MeasuredLoop::step` (stage read, control law, clamp, stage write, trace
//! row) allocates nothing after the first step, for every available law of
//! `piezolab_core::control::LAWS` on the nominal and the ps1h80 stages; so
//! does `runner::ClosedLoop::step` (what the real-time thread runs), the
//! untraced `MeasuredLoop`, a trip's ramp, and `ClosedLoop::apply` of a parameter
//! change, live or rebuilt.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use piezolab_core::control::LAWS;
use piezolab_core::experiment::{ExperimentFile, RunConfig};
use piezolab_core::params::{Params, Value};
use piezolab_core::reference::{ReferenceConfig, SineComponent};
use piezolab_core::runner::{self, Applied, ClosedLoop, Digest, MeasuredLoop, Sink, StreamMetrics};
use piezolab_core::safety::TripReason;
use piezolab_core::stage::{DisturbanceConfig, DisturbanceKind, Preset, StageConfig};
use piezolab_core::{ConfigError, Experiment};

thread_local! {
    /// True on the thread that is measuring: other test-harness threads may
    /// allocate meanwhile and must not be counted.
    static MEASURING: Cell<bool> = const { Cell::new(false) };
    /// Allocations (alloc, alloc_zeroed, realloc) made by this thread while
    /// measuring: per thread, so tests measuring in parallel do not mix.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: never panic inside the allocator, even during thread teardown.
    if MEASURING.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
    }
}

/// Forwards every call to [`System`] and counts the allocations.
struct Counting;

// SAFETY: every method forwards its arguments unchanged to `System`, which
// implements `GlobalAlloc` soundly, and returns System's result unchanged, so
// each of GlobalAlloc's contracts (layout honoured, pointers from this
// allocator only freed or resized by it, no unwinding) holds because it holds
// for System. The only extra work is a read of a const-initialised
// thread-local `Cell<bool>` and an increment of a const-initialised
// thread-local `Cell<usize>` (no destructor, no lazy initialisation, so it
// never allocates or recurses into the allocator).
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged; the caller's contract is System's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from System through this wrapper, with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations_in(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    MEASURING.with(|m| m.set(true));
    f();
    MEASURING.with(|m| m.set(false));
    ALLOCATIONS.with(Cell::get) - before
}

fn experiment(kind: &str, preset: Preset) -> Result<Experiment, ConfigError> {
    let mut ctrl = Params::new();
    ctrl.insert("kind".into(), Value::Str(kind.into()));
    Experiment::new(ExperimentFile {
        run: RunConfig {
            sample_time_s: 0.0005,
            duration_s: 0.3,
            steady_state_from_s: 0.1,
        },
        stage: StageConfig {
            preset,
            // A hit, so that the laws' out-of-normal paths run too.
            disturbance: vec![DisturbanceConfig {
                kind: DisturbanceKind::Impulse,
                at_s: 0.1,
                amplitude_um: 3.0,
                duration_s: 0.01,
                frequency_hz: 1.0,
            }],
            ..StageConfig::default()
        },
        reference: ReferenceConfig::Multisine {
            offset_um: 6.0,
            component: vec![
                SineComponent {
                    amplitude_um: 3.0,
                    frequency_hz: 10.0,
                    phase_rad: 0.0,
                },
                SineComponent {
                    amplitude_um: 1.0,
                    frequency_hz: 45.0,
                    phase_rad: 1.0,
                },
            ],
        },
        controller: ctrl,
    })
}

/// Every law, every stage: zero allocations across `step()` after
/// the first (construction and the first step may allocate).
#[test]
fn no_allocation_per_step() {
    let mut checked = 0;
    for info in LAWS {
        for preset in [Preset::Nominal, Preset::Ps1h80] {
            let exp =
                experiment(info.kind, preset).unwrap_or_else(|e| panic!("{}: {e}", info.kind));
            let mut l = MeasuredLoop::new(&exp).expect("validated");
            assert!(l.step());
            let mut steps = 0;
            let n = allocations_in(|| {
                while l.step() {
                    steps += 1;
                }
            });
            assert_eq!(steps, exp.samples() - 2);
            assert_eq!(
                n, 0,
                "{} on {preset:?}: {n} allocations in {steps} steps",
                info.kind
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 2 * LAWS.len());
    // The counter does count: a Vec on this thread is seen.
    let n = allocations_in(|| drop(std::hint::black_box(vec![1u8; 16])));
    assert_eq!(n, 1);
}

/// `ClosedLoop::step` into the streaming sinks (metrics, digest), every law,
/// every stage, then a trip's ramp to the park: zero allocations after the
/// first step. The untraced `MeasuredLoop` likewise.
#[test]
fn no_allocation_closed_loop_and_sinks() {
    let mut checked = 0;
    for info in LAWS {
        for preset in [Preset::Nominal, Preset::Ps1h80] {
            let exp =
                experiment(info.kind, preset).unwrap_or_else(|e| panic!("{}: {e}", info.kind));
            let mut cl = ClosedLoop::new_sim(&exp).expect("validated");
            let mut m = StreamMetrics::new(exp.ts(), exp.k_ss(), None);
            let mut d = Digest::new();
            assert!(cl.step().is_some());
            let mut rows = 0;
            let n = allocations_in(|| {
                while !cl.finished() {
                    if let Some(r) = cl.step() {
                        m.push(&r);
                        d.push(&r);
                        rows += 1;
                    }
                    if rows == exp.samples() / 2 {
                        cl.trip(TripReason::EStop);
                    }
                }
            });
            assert!(cl.trip_info().is_some(), "{}", info.kind);
            assert_eq!(
                n, 0,
                "{} on {preset:?}: {n} allocations in {rows} rows",
                info.kind
            );
            let mut l = MeasuredLoop::untraced(&exp).expect("validated");
            assert!(l.step());
            let n = allocations_in(|| l.run_to_end());
            assert_eq!(n, 0, "{} on {preset:?}: untraced MeasuredLoop", info.kind);
            checked += 1;
        }
    }
    assert_eq!(checked, 2 * LAWS.len());
}

/// A parameter change prepared off the loop goes in without allocating,
/// live (PID's gains) or by swapping in the rebuilt law (DISMC).
#[test]
fn no_allocation_applying_a_change() {
    for (kind, key, value, how) in [
        ("pid", "kd", 0.5, Applied::Live),
        ("dismc", "chi", 0.5, Applied::Rebuilt),
    ] {
        let exp = experiment(kind, Preset::Ps1h80).expect("valid");
        let mut cl = ClosedLoop::new_sim(&exp).expect("validated");
        assert!(cl.step().is_some());
        let mut ch = runner::prepare_param(&exp, cl.stage_info(), key, Value::Float(value))
            .expect("in range");
        let mut got = Applied::Refused;
        let n = allocations_in(|| {
            got = cl.apply(&mut ch);
            for _ in 0..10 {
                assert!(cl.step().is_some());
            }
        });
        assert_eq!(got, how, "{kind}");
        assert_eq!(n, 0, "{kind}: {n} allocations");
        // The controller no longer used is dropped here, off the loop.
        drop(ch);
    }
}
