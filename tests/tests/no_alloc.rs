//! No allocation per control step: a counting global allocator proves that
//! `runner::Loop::step` (stage read, control law, clamp, stage write, trace
//! row) allocates nothing after the first step, for every available law of
//! `piezolab_core::control::LAWS` on the nominal and the ps1h80 stages.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use piezolab_core::control::LAWS;
use piezolab_core::experiment::{ExperimentFile, RunConfig};
use piezolab_core::params::{Params, Value};
use piezolab_core::reference::{ReferenceConfig, SineComponent};
use piezolab_core::runner::Loop;
use piezolab_core::stage::{DisturbanceConfig, DisturbanceKind, Preset, StageConfig};
use piezolab_core::{ConfigError, Experiment};

/// Allocations (alloc, alloc_zeroed, realloc) made by a measuring thread.
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// True on the thread that is measuring: other test-harness threads may
    /// allocate meanwhile and must not be counted.
    static MEASURING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    // `try_with`: never panic inside the allocator, even during thread teardown.
    if MEASURING.try_with(Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

/// Forwards every call to [`System`] and counts the allocations.
struct Counting;

// SAFETY: every method forwards its arguments unchanged to `System`, which
// implements `GlobalAlloc` soundly, and returns System's result unchanged, so
// each of GlobalAlloc's contracts (layout honoured, pointers from this
// allocator only freed or resized by it, no unwinding) holds because it holds
// for System. The only extra work is a relaxed atomic increment and a read of
// a const-initialised thread-local `Cell<bool>` (no destructor, no lazy
// initialisation, so it never allocates or recurses into the allocator).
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
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    MEASURING.with(|m| m.set(true));
    f();
    MEASURING.with(|m| m.set(false));
    ALLOCATIONS.load(Ordering::Relaxed) - before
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

/// Every available law, every stage: zero allocations across `step()` after
/// the first (construction and the first step may allocate).
#[test]
fn no_allocation_per_step() {
    let mut checked = 0;
    for info in LAWS {
        for preset in [Preset::Nominal, Preset::Ps1h80] {
            let exp = match experiment(info.kind, preset) {
                Ok(e) => e,
                Err(e) if e.to_string().contains("not available") => continue,
                Err(e) => panic!("{}: {e}", info.kind),
            };
            let mut l = Loop::new(&exp).expect("validated");
            assert!(l.step());
            let mut steps = 0;
            let n = allocations_in(|| {
                while l.step() {
                    steps += 1;
                }
            });
            assert_eq!(steps, exp.samples - 2);
            assert_eq!(
                n, 0,
                "{} on {preset:?}: {n} allocations in {steps} steps",
                info.kind
            );
            checked += 1;
        }
    }
    assert!(checked >= 2, "no law available");
    // The counter does count: a Vec on this thread is seen.
    let n = allocations_in(|| drop(std::hint::black_box(vec![1u8; 16])));
    assert_eq!(n, 1);
}
