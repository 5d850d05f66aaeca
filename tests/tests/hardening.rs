//! Issue 13, core side: the tuning's default search space holds valid laws
//! only (`hw-bridge tune step-ppf-dsmc.toml --population 1 --iterations 1
//! --seed 1` was refused over a `delta_lower0` the swarm chose), and the
//! metrics of a run that records no steady-state sample.

use piezolab_core::control;
use piezolab_core::tune;
use piezolab_core::{Experiment, ExperimentFile};

/// Table 3.1's PPF-DSMC (the spec example `step-ppf-dsmc.toml`), in a zone.
fn ppf_file(zone: &str) -> ExperimentFile {
    ExperimentFile::parse(&format!(
        "[run]\nduration_s = 0.01\nsteady_state_from_s = 0.005\n\
         [reference]\nkind = \"step\"\nto_um = 5.0\n\
         [controller]\nkind = \"ppf-dsmc\"\nzone = \"{zone}\"\nmu0 = 10.0\nmu_inf = 0.5\n\
         delta_upper0 = 2.0\ndelta_lower0 = 1.0\nlambda = 0.1\nkappa = 0.05\nk_sw = 0.02\ngamma = 0.001\n"
    ))
    .unwrap()
}

/// Every corner of PPF-DSMC's default search box (and its centre) is a
/// valid experiment, in both zones: the swarm cannot pick a refused law.
#[test]
fn ppf_dsmc_search_box_is_valid_everywhere() {
    let info = control::law("ppf-dsmc").unwrap();
    let ranges = tune::default_ranges(info).unwrap();
    let n = ranges.len();
    for zone in ["modified", "conventional"] {
        let file = ppf_file(zone);
        for corner in 0..(1u32 << n) {
            let values: Vec<f64> = ranges
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    // Open ends: just inside.
                    let (lo, hi) = (r.lo(), r.hi());
                    let span = hi - lo;
                    if corner & (1 << i) == 0 {
                        lo + 1e-9 * span
                    } else {
                        hi - 1e-9 * span
                    }
                })
                .collect();
            let f = tune::apply(&file, &ranges, &values).unwrap();
            if let Err(e) = Experiment::new(f) {
                panic!("zone {zone}, corner {corner:#b} {values:?}: {e}");
            }
        }
    }
}

/// The command, in-process: one particle, one iteration, seed 1.
#[test]
fn ppf_dsmc_one_particle_tunes() {
    let file = ppf_file("modified");
    let info = control::law("ppf-dsmc").unwrap();
    for seed in 1..=5 {
        let spec = tune::TuneSpec {
            ranges: tune::default_ranges(info).unwrap(),
            pso: tune::PsoConfig {
                population: 1,
                iterations: 1,
                seed,
                ..tune::PsoConfig::default()
            },
            objective: tune::Objective::Itae,
            start_from_file: false,
        };
        let t = tune::tune(&file, &spec, &mut |_| core::ops::ControlFlow::Continue(()));
        assert!(t.is_ok(), "seed {seed}: {:?}", t.err());
    }
}
