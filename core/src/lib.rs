//! # piezolab-core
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
//! - [`experiment`]: the experiment file (the public contract), validated.
//! - [`stage`]: the [`stage::Stage`] trait and the simulated stage.
//! - [`control`]: the [`control::Controller`] trait and every law of the thesis.
//! - [`reference`], [`metrics`], [`runner`]: the closed loop and its figures;
//!   [`safety`]: the output clamp, slew limit, trips and park ramp.
//! - [`ident`]: least-squares ARX identification; [`tune`]: PSO; [`analysis`]:
//!   closed-loop analysis of the linear laws.
//! - [`protocol`]: the bridge's messages (lab ⇄ bridge, bridge ⇄ device),
//!   their byte layouts and their codec.
#![no_std]
#![deny(clippy::unwrap_used)]

extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod analysis;
pub mod control;
pub mod csv;
pub mod error;
pub mod experiment;
pub mod ident;
pub mod metrics;
pub mod model;
pub mod params;
pub mod protocol;
pub mod reference;
pub mod rng;
pub mod runner;
pub mod safety;
pub mod stage;
pub mod tune;

pub use error::{ConfigError, Warning};
pub use experiment::{Experiment, ExperimentFile};
pub use runner::{RunOutput, Trace};
