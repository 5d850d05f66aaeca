//! Claim 7, Fig. 5.1: on one common complicated reference, the thesis's advanced laws
//! (pseudo MPC, PPF-DSMC, DFISMC) each track better than the PID and the fractional PID.
//!
//! The reference is the multisine of Fig. 3.29 (`multisine-ppf-dsmc.toml`:
//! 0.5 cos(2π5t) + 1.5 sin(2π10t) + 0.7 cos(2π25t) + 1.3 cos(2π30t) + 6 µm) on the simulated
//! PS1H80 stage; every law runs with the parameters of its own example file in
//! `examples/`, unchanged: nothing is tuned for this test.

use piezolab_core::{Experiment, ExperimentFile, runner};
use piezolab_tests::spec_examples;

fn example(name: &str) -> ExperimentFile {
    let path = spec_examples().join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    ExperimentFile::from_toml(&text).unwrap()
}

/// The multisine experiment of Fig. 3.29 with the controller of example `file`.
fn on_multisine(file: &str) -> runner::RunOutput {
    let mut exp = example("multisine-ppf-dsmc.toml");
    exp.controller = example(file).controller;
    runner::run(&Experiment::new(exp).unwrap()).unwrap()
}

/// The laws of Fig. 5.1, each with its example's parameters.
const ADVANCED: [(&str, &str); 3] = [
    ("pseudo-mpc", "step-pseudo-mpc.toml"),
    ("ppf-dsmc", "multisine-ppf-dsmc.toml"),
    ("dfismc", "sawtooth-dfismc.toml"),
];
/// PID (K_P, K_I, K_D) = (0.1, 0.75, 1) and fractional PID, Table 4.1 row 1.
const CONVENTIONAL: [(&str, &str); 2] = [("pid", "sine-pid.toml"), ("fopid", "step-fopid.toml")];

/// Claim 7, Fig. 5.1: pseudo MPC, PPF-DSMC and DFISMC each have a lower steady-state RMSTE
/// (2.95) than both PID and fractional PID on the Fig. 3.29 multisine.
#[test]
fn claim7_advanced_laws_track_better_than_pid_and_fopid_fig_5_1() {
    let rmste = |file: &str| on_multisine(file).summary.metrics.rmste_ss_um;
    let conventional: Vec<(&str, f64)> = CONVENTIONAL
        .iter()
        .map(|(kind, file)| (*kind, rmste(file)))
        .collect();
    for (kind, file) in ADVANCED {
        let r = rmste(file);
        for (ck, cr) in &conventional {
            assert!(
                r < *cr,
                "{kind}: RMSTE {r:.4} µm not below {ck}'s {cr:.4} µm"
            );
        }
    }
}
