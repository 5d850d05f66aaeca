//! A law's linear form: what its registry entry ([`LawInfo::linear`]) says
//! about the law on the nominal model, for the analysis
//! ([`crate::analysis`], which turns each shape into the closed loop's R, S
//! and T). A law gives its polynomials from its own parameters and this
//! context; it never runs an experiment itself.
//!
//! [`LawInfo::linear`]: super::LawInfo::linear

use alloc::string::String;
use alloc::vec::Vec;

use crate::arx::ArxModel;
use crate::error::ConfigError;
use crate::params::ParamReader;
use crate::poly::Poly;

use super::mpc;
use super::theorems::{DsmcBounds, PpfBounds};

/// What a law's [`LinearFn`](super::LinearFn) may use besides its own
/// parameters: facts of the experiment, never the experiment itself.
#[derive(Clone, Copy)]
pub struct LinearContext<'a> {
    /// The controller's kind.
    pub kind: &'a str,
    /// The sample time Ts, s.
    pub ts: f64,
    /// The reference's first value y_{d,0}, µm.
    pub y_d0: f64,
    /// ε of (3.6), the bound on the disturbance-estimate error |p̃_k|, µm.
    pub epsilon_um: f64,
    /// The nominal model analysed on: a model-based law's own
    /// `controller.model`, otherwise the `nominal` stage's `stage.model`,
    /// otherwise (2.2).
    pub model: &'a ArxModel,
    /// The end of a run of the experiment on its own stage, run when a law
    /// calls it; `Some` when the analysis is asked for the form adapted
    /// during a run (the pseudo MPC's r̂), otherwise `None`.
    pub end_of_run: Option<&'a dyn Fn() -> Result<RunEnd, ConfigError>>,
}

impl core::fmt::Debug for LinearContext<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("LinearContext")
            .field("kind", &self.kind)
            .field("ts", &self.ts)
            .field("y_d0", &self.y_d0)
            .field("epsilon_um", &self.epsilon_um)
            .field("model", self.model)
            .field("end_of_run", &self.end_of_run.is_some())
            .finish()
    }
}

/// What a run of the experiment ended with, for a law whose linear form
/// moves during a run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunEnd {
    /// The samples of the run.
    pub samples: usize,
    /// The stage it ran on.
    pub stage: String,
    /// Each signal of the trace with its last finite value (a run that
    /// trips ends on NaN signal rows); a signal with none is left out.
    pub last: Vec<(String, f64)>,
}

impl RunEnd {
    /// The last finite value of the signal `name`.
    pub fn last(&self, name: &str) -> Option<f64> {
        self.last.iter().find(|(n, _)| n == name).map(|(_, x)| *x)
    }
}

/// The controller polynomials of a law, in one of the shapes of the
/// [analysis](crate::analysis).
#[derive(Clone, Debug, PartialEq)]
pub enum Form {
    /// `R(q) u_k = T(q) y_{d,k} − S(q) y_k` given directly.
    Rst {
        /// R.
        r: Poly,
        /// S.
        s: Poly,
        /// T.
        t: Poly,
    },
    /// An NMSS law (2.43) with its disturbance-estimate gain q_p.
    Nmss(mpc::Rst),
    /// A one-step inversion law with the feedback term `(N/D) e_k`.
    Inversion {
        /// N.
        n: Poly,
        /// D.
        d: Poly,
    },
    /// No linear closed loop (a switching term, a time-varying gain).
    Nonlinear,
}

/// What a law says about itself on the nominal model.
#[derive(Clone, Debug, PartialEq)]
pub struct Linear {
    /// Where the controller polynomials come from, e.g. `(3.28)`.
    pub equation: String,
    /// The polynomials.
    pub form: Form,
    /// The law's own error recursion `e_{k+1} = Σ c_i e_{k−i}` and its
    /// equation, if it has one (otherwise the analysis gives 1 − W_c).
    pub error_recursion: Option<(&'static str, Vec<f64>)>,
    /// Theorem 3.1's numbers, for DSMC.
    pub dsmc: Option<DsmcBounds>,
    /// Theorem 3.3's numbers, for PPF-DSMC.
    pub ppf_dsmc: Option<PpfBounds>,
    /// What the analysis assumes about the law.
    pub notes: Vec<String>,
}

/// The [`LinearFn`](super::LinearFn) of a law with no linear form to
/// give (a new law's first commit): the report says so and nothing else.
pub fn nonlinear(_: &mut ParamReader<'_>, cx: &LinearContext<'_>) -> Result<Linear, ConfigError> {
    let kind = cx.kind;
    Ok(Linear::new("", Form::Nonlinear).with_note(alloc::format!(
        "{kind}: no linear form given; no linear closed loop"
    )))
}

impl Linear {
    /// The form `form` from `equation`, with nothing else said.
    pub fn new(equation: impl Into<String>, form: Form) -> Self {
        Self {
            equation: equation.into(),
            form,
            error_recursion: None,
            dsmc: None,
            ppf_dsmc: None,
            notes: Vec::new(),
        }
    }

    /// With the error recursion `e_{k+1} = Σ c_i e_{k−i}` of `equation`.
    pub fn with_recursion(mut self, equation: &'static str, c: Vec<f64>) -> Self {
        self.error_recursion = Some((equation, c));
        self
    }

    /// With the note `note`.
    pub fn with_note(mut self, note: impl Into<String>) -> Self {
        self.notes.push(note.into());
        self
    }
}
