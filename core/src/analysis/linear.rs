//! A law's linear form as its registry entry ([`LawInfo::linear`]) gives it
//! to the analysis, and the RST polynomials of each shape.
//!
//! [`LawInfo::linear`]: crate::control::LawInfo::linear

use alloc::string::String;
use alloc::vec::Vec;

use crate::control::mpc;
use crate::experiment::Experiment;
use crate::model::ArxModel;

use super::{DsmcBounds, Options, Poly, PpfBounds};

/// What a law's [`LinearFn`](crate::control::LinearFn) may use besides its
/// own parameters.
#[derive(Clone, Copy, Debug)]
pub struct LinearContext<'a> {
    /// The validated experiment.
    pub exp: &'a Experiment,
    /// The analysis options (ε, the pseudo MPC's `adapted`, …).
    pub options: &'a Options,
    /// The nominal model analysed on: a model-based law's own
    /// `controller.model`, otherwise the `nominal` stage's `stage.model`,
    /// otherwise (2.2).
    pub model: &'a ArxModel,
}

/// The controller polynomials of a law, in one of the shapes of the
/// [module doc](super).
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

/// The [`LinearFn`](crate::control::LinearFn) of a law with no linear form to
/// give (a new law's first commit): the report says so and nothing else.
pub fn nonlinear(
    _: &mut crate::params::ParamReader<'_>,
    cx: &LinearContext<'_>,
) -> Result<Linear, crate::error::ConfigError> {
    let kind = cx.exp.controller_kind();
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

/// The RST polynomials of the one-step inversion laws for a feedback term
/// `(N/D) e_k` (module doc).
pub(super) fn inversion_rst(model: &ArxModel, n: &Poly, d: &Poly) -> (Poly, Poly, Poly) {
    let a = Poly::a_of(&model.a);
    let b = Poly::b_of(&model.b);
    let qinv = Poly::monomial(1.0, -1);
    let delta2 = Poly::delta().mul(&Poly::delta());
    let dq = d.mul(&qinv);
    let r = dq.mul(&delta2).mul(&b);
    let t = dq.add(n);
    let s = dq.sub(&dq.mul(&delta2).mul(&a)).add(n);
    (r, s, t)
}

/// The RST polynomials of an NMSS law (2.43) with the disturbance-estimate
/// gain q_p (module doc).
pub(super) fn nmss_rst(model: &ArxModel, p: &mpc::Rst) -> (Poly, Poly, Poly) {
    let a = Poly::a_of(&model.a);
    let b = Poly::b_of(&model.b);
    let delta = Poly::delta();
    let est = delta.mul(&Poly::new(&[2.0, -1.0])).scale(p.q_p);
    let l = Poly::new(&p.l);
    let s_mpc = Poly::new(&p.s);
    let r = delta.mul(&l).sub(&est.mul(&b));
    let s = delta
        .mul(&s_mpc)
        .add(&Poly::constant(p.k_i))
        .add(&est.mul(&a));
    // Σ r_i y_{d,k+i} = Σ r_i q^{−i} y_{d,k}.
    let mut pre = Poly::constant(0.0);
    for (i, ri) in p.r.iter().enumerate() {
        pre = pre.add(&Poly::monomial(*ri, -(i as i32 + 1)));
    }
    let t = Poly::constant(p.k_i).sub(&delta.mul(&pre));
    (r, s, t)
}
