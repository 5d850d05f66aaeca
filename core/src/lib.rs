//! # piezolab-core
//!
//! ```
//! use piezolab_core::{Experiment, ExperimentFile, runner};
//!
//! // An experiment file (TOML or JSON, the format every front end shares):
//! // the thesis's PID (3.109) at its defaults tracking a 5 µm step.
//! let file = ExperimentFile::parse(
//!     r#"
//! [run]
//! duration_s = 0.1
//! steady_state_from_s = 0.05
//!
//! [reference]
//! kind = "step"
//! to_um = 5.0
//! at_s = 0.01
//!
//! [controller]
//! kind = "pid"
//! "#,
//! )?;
//! // Validated once; a refusal names the key, the value and the equation.
//! let exp = Experiment::new(file)?;
//! assert_eq!(exp.samples(), 200); // round(0.1 s / 0.5 ms)
//!
//! // Run on the simulated stage: core reads no clock, Ts is the file's.
//! let out = runner::run(&exp)?;
//! let m = &out.summary.metrics;
//! assert!(m.overshoot_pct.is_some() && m.rmste_ss_um < 0.1);
//!
//! // The trace's digest: the same bits natively, in wasm and on the board.
//! assert_eq!(out.summary.digest.len(), 16);
//! assert_eq!(out.summary.digest, runner::run(&exp)?.summary.digest);
//!
//! // A value outside its range is refused with its key.
//! let bad = ExperimentFile::parse("[controller]\nkind = \"pid\"\nkp = -1.0\n")?;
//! assert_eq!(Experiment::new(bad).unwrap_err().path(), "controller.kp");
//! # Ok::<(), piezolab_core::ConfigError>(())
//! ```
//!
//! The controller core and the simulated stage of piezolab: discrete-time
//! tracking control of piezo-actuated nano-positioning stages, after the
//! doctoral thesis in `shared/seed/` (equation numbers such as (3.74) are its
//! own).
//!
//! The crate is `no_std` with `alloc`; every transcendental function goes
//! through [`libm`], so a run gives the same bits natively, in WebAssembly and
//! on a microcontroller. The core never reads a clock: the caller passes the
//! sample time and paces real time.
//!
//! ## The map: floors
//!
//! Each module stands on a floor and imports only from the floors below its
//! own, never from its own floor or above (`tests/tests/floors.rs` reads
//! every `crate::` path outside `#[cfg(test)]` and holds this table). Read
//! it bottom up: each floor is what the one above it is built from.
//!
//! | floor | modules | what they hold |
//! |---|---|---|
//! | 9 | `session` | the lab's sans-IO session: a run, its safety and its messages, with no socket |
//! | 8 | `protocol`, `tune`, `analysis` | users of runs: the bridge's messages and codec; PSO tuning; closed-loop analysis of the laws on the nominal model |
//! | 7 | `runner`, `ident` | the closed loop of an experiment and its trace; least-squares ARX identification |
//! | 6 | `experiment` | the experiment file (the public contract), validated once |
//! | 5 | `control`, `safety` | every law of the thesis, its parameters and its linear form; the output clamp, slew limit, trips and park ramp |
//! | 4 | `stage` | the [`stage::Stage`] trait, the simulated stage (hysteresis, creep, noise, the converters' scale and rounding) |
//! | 3 | `arx`, `reference`, `metrics`, `csv` | the ARX model `A(q) y = B(q) u` (2.1); the reference signals; the figures of a trace; the one CSV reader |
//! | 2 | `params` | the parameter reader: values, specs and ranges, with no table's schema (each schema sits beside its type) |
//! | 1 | `poly`, `rng` | pure math: polynomials in q and their roots; the deterministic random numbers |
//! | 0 | `error` | the errors and warnings every floor returns |
#![no_std]
#![deny(clippy::unwrap_used)]

extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod analysis;
pub mod arx;
pub mod control;
pub mod csv;
pub mod error;
pub mod experiment;
pub mod ident;
pub mod metrics;
pub mod params;
pub mod poly;
pub mod protocol;
pub mod reference;
pub mod rng;
pub mod runner;
pub mod safety;
pub mod session;
pub mod stage;
pub mod tune;

pub use error::{ConfigError, Warning};
pub use experiment::{Experiment, ExperimentFile};
pub use runner::{RunOutput, Trace};
