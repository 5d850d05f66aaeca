//! NMSS MPC (2.24)–(2.42), and the polynomial form (2.43)–(2.52) of every
//! NMSS law, shared with [`super::pseudo_mpc`].
//!
//! The law is the first row of the unconstrained solution (2.39): with the
//! NMSS state (2.25) `x_k = [y_k … y_{k−n+1}, u_{k−1} … u_{k−m+1}, δ_k]`,
//! `u_k = −Q^{r1} x_k − R^{r1} Y_{dF} − q_p p̂_k` (2.42). The gains Q, R (2.40)–(2.41)
//! are computed once at construction; a control step is a few dot products
//! over fixed arrays.
//!
//! # The disturbance estimate (2.16)–(2.17)
//! The thesis's NMSS model has no disturbance input; its integral state δ
//! (2.30) removes a constant disturbance in steady state (2.54)–(2.55). Like
//! every model-based law here, the MPC also uses the one-step-delayed estimate
//! p̂_k (2.16): the prediction (2.31) gets the known input p̂_k, held constant
//! over the horizon, entering the NMSS model where p_k enters (2.1) (the
//! y-row with +1 and, through (2.30), the δ-row with −1):
//! `X_F = F x_k + H U_F + G Y_dF + E p̂_k`, `E = [e; Ae + e; …; Σ_{j<N_p} A^j e]`.
//! Minimising (2.38) then adds `−q_p p̂_k` to (2.39), with
//! `q_p = first row of (λu + Hᵀλx H)⁻¹ Hᵀ λx E` (computed with Q and R). On the
//! nominal plant without disturbance p̂ ≡ 0, so the closed loop (2.49)–(2.52)
//! is unchanged; [`Rst::disturbance_numerator`] gives the response to p.
//!
//! # Anti-windup
//! δ (2.30) is integrated conditionally: it is held when the last input was
//! clamped by the actuator range and the error would push further into the
//! clamp (`K_I·e` of the clamped sign). Inside the range the law is exactly
//! (2.42); the NMSS state always holds the inputs really applied.

use alloc::boxed::Box;
use alloc::format;
use alloc::vec;
use alloc::vec::Vec;

use nalgebra::{DMatrix, DVector};

use super::linear::{Form, Linear, LinearContext};
use super::{BuildContext, Controller, LawInfo, Sample};
use crate::arx::{ArxModel, DisturbanceEstimator, MAX_ORDER, MODEL_SPEC};
use crate::error::{ConfigError, Warning};
use crate::params::{Bound, ParamKind, ParamReader, ParamSpec};

/// The largest prediction horizon N_p (fixed arrays: a step never allocates).
pub const MAX_HORIZON: usize = 20;

const HORIZON: ParamSpec = ParamSpec {
    name: "horizon",
    symbol: "N_p",
    kind: ParamKind::Int {
        default: 10,
        min: 1,
        max: MAX_HORIZON as i64,
    },
    unit: "samples",
    equation: "(2.31)",
    doc: "prediction horizon: the law previews y_d up to k + N_p",
};
const WEIGHT_X: ParamSpec = ParamSpec::real(
    "weight_x",
    "λx",
    1.0,
    Bound::Open(0.0),
    Bound::Closed(1.0e6),
    "",
    "(2.38)",
    "state weight, λx = weight_x·I (positive definite)",
);
const WEIGHT_U: ParamSpec = ParamSpec::real(
    "weight_u",
    "λu",
    0.1,
    Bound::Open(0.0),
    Bound::Closed(1.0e6),
    "",
    "(2.38)",
    "input weight, λu = weight_u·I (positive definite); only weight_u/weight_x matters",
);

/// The `disturbance_estimate` key shared by the NMSS laws.
pub(crate) const DISTURBANCE_ESTIMATE: ParamSpec = ParamSpec {
    name: "disturbance_estimate",
    symbol: "p̂",
    kind: ParamKind::Bool { default: true },
    unit: "",
    equation: "(2.16)–(2.17)",
    doc: "use the one-step-delayed disturbance estimate p̂_k (false: the thesis's NMSS law alone)",
};

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "mpc",
    title: "NMSS MPC",
    equations: "(2.24)–(2.42)",
    params: &[
        HORIZON,
        WEIGHT_X,
        WEIGHT_U,
        DISTURBANCE_ESTIMATE,
        MODEL_SPEC,
    ],
    signals: &["delta", "p_hat"],
    signal_specs: &[],
    build,
    linear,
};

fn build(
    r: &mut ParamReader<'_>,
    d: &mut BuildContext<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    let horizon = r.int(&HORIZON)? as usize;
    let wx = r.real(&WEIGHT_X)?;
    let wu = r.real(&WEIGHT_U)?;
    let use_p = r.bool(&DISTURBANCE_ESTIMATE)?;
    let model = ArxModel::read(r)?;
    let mut c = Mpc::new(&model, horizon, wx, wu)?;
    if !use_p {
        c.without_disturbance_estimate();
    }
    // Remark 2.1: the weights do not guarantee stability; (2.52) must have its
    // roots inside the unit circle. A guarantee condition: a warning.
    if !is_stable(&c.polynomials().characteristic(&model)) {
        d.warnings.push(Warning {
            code: "mpc-unstable-design",
            path: "controller",
            message: format!(
                "controller: the MPC with horizon {horizon}, weight_x {wx}, weight_u {wu} is unstable \
                 on its own model: the characteristic polynomial (2.52) has a root on or outside \
                 the unit circle (Remark 2.1)"
            ),
        });
    }
    Ok(Box::new(c))
}

/// The MPC's linear form: the NMSS law (2.43) with the polynomials
/// (2.44)–(2.46) of [`Mpc::polynomials`], on the nominal model.
/// `disturbance_estimate = false` is not reflected yet: q_p (which only
/// shapes W_pin and W_pout, never P) is kept, as the analysis always did.
fn linear(r: &mut ParamReader<'_>, cx: &LinearContext<'_>) -> Result<Linear, ConfigError> {
    let horizon = r.int(&HORIZON)? as usize;
    let m = Mpc::new(cx.model, horizon, r.real(&WEIGHT_X)?, r.real(&WEIGHT_U)?)?;
    Ok(Linear::new("(2.43)–(2.52)", Form::Nmss(m.polynomials())))
}

/// Whether every root z of `zᴺ D(z⁻¹)` lies strictly inside the unit circle,
/// for `D = d0 + d1 z⁻¹ + … + dN z⁻ᴺ` (d0 ≠ 0): the Schur-Cohn step-down
/// recursion (every reflection coefficient of modulus < 1). No root finding.
pub fn is_stable(d: &[f64]) -> bool {
    let mut a: Vec<f64> = d.to_vec();
    while a.len() > 1 && a[a.len() - 1] == 0.0 {
        a.pop();
    }
    if a.is_empty() || a[0] == 0.0 || a.iter().any(|x| !x.is_finite()) {
        return false;
    }
    let mut b = vec![0.0; a.len()];
    while a.len() > 1 {
        let k = a.len() - 1;
        let rho = a[k] / a[0];
        if rho.abs() >= 1.0 {
            return false;
        }
        let den = 1.0 - rho * rho;
        for i in 0..k {
            b[i] = (a[i] - rho * a[k - i]) / den;
        }
        a.truncate(k);
        a.copy_from_slice(&b[..k]);
    }
    true
}

/// Polynomial product (coefficients of z⁻⁰, z⁻¹, …).
pub(crate) fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let mut c = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            c[i + j] += x * y;
        }
    }
    c
}

/// Polynomial sum (coefficients of z⁻⁰, z⁻¹, …).
pub(crate) fn poly_add(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut c = vec![0.0; a.len().max(b.len())];
    for (i, x) in a.iter().enumerate() {
        c[i] += x;
    }
    for (i, x) in b.iter().enumerate() {
        c[i] += x;
    }
    c
}

/// `A(z⁻¹) = 1 + a1 z⁻¹ + … + an z⁻ⁿ` (2.23), coefficients from z⁰.
pub(crate) fn a_poly(model: &ArxModel) -> Vec<f64> {
    let mut a = vec![1.0];
    a.extend_from_slice(&model.a);
    a
}

/// `B(z⁻¹) = b1 z⁻¹ + … + bm z⁻ᵐ` (2.22), coefficients from z⁰ (the first is 0).
pub(crate) fn b_poly(model: &ArxModel) -> Vec<f64> {
    let mut b = vec![0.0];
    b.extend_from_slice(&model.b);
    b
}

/// The controller polynomials of an NMSS law in the form (2.43)–(2.46):
/// `L(z⁻¹) u_k = −S(z⁻¹) y_k − R(z⁻¹) y_{d,k+N_p} + K_I δ_k − q_p p̂_k`.
///
/// The closed loop on the nominal model is (2.49)–(2.51), with the
/// characteristic polynomial (2.52) = (2.56), see [`Rst::characteristic`].
#[derive(Clone, Debug, PartialEq)]
pub struct Rst {
    /// `[l0, l1, …, l_{m−1}]` of L (2.46), `l0 = 1`, `l_i = q_{n+i}`.
    pub l: Vec<f64>,
    /// `[q1, …, qn]` of S (2.44): `S = q1 + q2 z⁻¹ + … + qn z⁻ⁿ⁺¹`.
    pub s: Vec<f64>,
    /// The first row of **R**, `[r1, …, r_{N_p}]`: `r_i` multiplies `y_{d,k+i}`
    /// in (2.42). In the polynomial (2.45) the order is reversed:
    /// `R(z⁻¹) = r_{N_p} + r_{N_p−1} z⁻¹ + … + r1 z⁻ᴺᵖ⁺¹`, so that
    /// `z^{N_p} R(z⁻¹) y_{d,k} = Σ r_i y_{d,k+i}`.
    pub r: Vec<f64>,
    /// `K_I = −q_{n+m}` (2.46): the law adds `+K_I δ_k`, as in (2.43) and (2.80).
    pub k_i: f64,
    /// The gain on the disturbance estimate p̂_k (2.16): the law adds `−q_p p̂_k`
    /// (0 for a law that does not use it).
    pub q_p: f64,
    /// N_p.
    pub horizon: usize,
}

impl Rst {
    /// The characteristic polynomial (2.52) = (2.56),
    /// `K_I B + (1 − z⁻¹)[S B + L A]`, coefficients of z⁰, z⁻¹, … (degree n + m).
    pub fn characteristic(&self, model: &ArxModel) -> Vec<f64> {
        characteristic(self, model)
    }

    /// The numerator of W_c (2.49), `[K_I − (1 − z⁻¹) z^{N_p} R(z⁻¹)] B(z⁻¹)`,
    /// which has positive powers of z (the law previews y_d): element `i` is the
    /// coefficient of `z^{N_p − 1 − i}`, i = 0 ..= N_p + m − 1, so that
    /// `D(z⁻¹) y_k = Σ_i c_i y_{d,k+N_p−1−i}`.
    pub fn wc_numerator(&self, model: &ArxModel) -> Vec<f64> {
        let np = self.horizon;
        // z^{N_p} R(z⁻¹) = Σ r_i z^i. As coefficients of z^{N_p−1−i'} after the
        // (1 − z⁻¹) factor: first build (Σ r_i z^i)(1 − z⁻¹) from z^{N_p} down to z⁰,
        // then it multiplies B, whose first power is z⁻¹, so the product starts
        // at z^{N_p−1}.
        let mut zr = vec![0.0; np + 1]; // zr[j] = coefficient of z^{N_p − j}
        for j in 0..np {
            let i = np - j; // power z^i, coefficient r_i
            zr[j] += self.r.get(i - 1).copied().unwrap_or(0.0);
            zr[j + 1] -= self.r.get(i - 1).copied().unwrap_or(0.0);
        }
        // −zr · B: B = Σ b_j z^{−j}; coefficient of z^{N_p − j − jb}, and the
        // product's first power is z^{N_p − 1}: index (j + jb − 1).
        let mut c = vec![0.0; np + model.m()];
        for (j, x) in zr.iter().enumerate() {
            for (jb, b) in model.b.iter().enumerate() {
                c[j + jb] -= x * b; // power N_p − j − (jb + 1) = N_p − 1 − (j + jb)
            }
        }
        // + K_I B: power z^{−(jb+1)} is index N_p + jb.
        for (jb, b) in model.b.iter().enumerate() {
            c[np + jb] += self.k_i * b;
        }
        c
    }

    /// The numerator of the response of y to the disturbance p_k of (2.1)
    /// (`A y = B u + z⁻¹ p`), with the estimate (2.16)–(2.17) exact on the
    /// nominal model (`p̂_k = (2z⁻¹ − z⁻²) p_k`):
    /// `D(z⁻¹) y_k = (1 − z⁻¹) z⁻¹ [L − q_p B' (2 − z⁻¹)] p_k`, where `B' = z B`
    /// (coefficients of z⁰, z⁻¹, …). With `q_p = 0` this is (2.51)'s numerator
    /// for an output disturbance entering as p.
    pub fn disturbance_numerator(&self, model: &ArxModel) -> Vec<f64> {
        let bp = &model.b; // B' = b1 + b2 z⁻¹ + …
        let qb: Vec<f64> = poly_mul(bp, &[2.0, -1.0])
            .iter()
            .map(|x| -self.q_p * x)
            .collect();
        let inner = poly_add(&self.l, &qb);
        let mut num = vec![0.0];
        num.extend(poly_mul(&inner, &[1.0, -1.0]));
        num
    }
}

/// The closed-loop characteristic polynomial (2.52) = (2.56) of an NMSS law
/// on a model: `K_I B + (1 − z⁻¹)[S B + L A]`, coefficients of z⁰, z⁻¹, …,
/// trimmed to degree n + m.
pub fn characteristic(rst: &Rst, model: &ArxModel) -> Vec<f64> {
    let a = a_poly(model);
    let b = b_poly(model);
    let sb_la = poly_add(&poly_mul(&rst.s, &b), &poly_mul(&rst.l, &a));
    let kb: Vec<f64> = b.iter().map(|x| rst.k_i * x).collect();
    let mut d = poly_add(&kb, &poly_mul(&sb_la, &[1.0, -1.0]));
    d.truncate(model.n() + model.m() + 1);
    d
}

/// The NMSS model (2.24)–(2.30) of an ARX model, `x_{k+1} = A x_k + b u_k +
/// d y_{d,k+1} + e p_k`, state (2.25) of dimension n + m.
#[derive(Clone, Debug)]
pub struct Nmss {
    /// **A** (2.26).
    pub a: DMatrix<f64>,
    /// **b** (2.27).
    pub b: DVector<f64>,
    /// **d** (2.28).
    pub d: DVector<f64>,
    /// Where the disturbance p_k of (2.1) enters: +1 in the y_k row, −1 in the
    /// δ row (2.30). Not in the thesis's (2.24), see the module doc.
    pub e: DVector<f64>,
}

impl Nmss {
    /// Builds (2.26)–(2.28) for general n ≥ m ≥ 1. For m = 1 there is no past
    /// input in the state and **b** is `[b1, 0, …, 0, −b1]`: the column of u
    /// entries of (2.26) and the `1` of (2.27) are absent.
    pub fn new(model: &ArxModel) -> Self {
        let (n, m) = (model.n(), model.m());
        let dim = n + m;
        let id = dim - 1; // δ
        let mut a = DMatrix::zeros(dim, dim);
        for i in 0..n {
            a[(0, i)] = -model.a[i];
        }
        for j in 0..m - 1 {
            // the state's u_{k−1−j} multiplies b_{j+2}
            a[(0, n + j)] = model.b[j + 1];
        }
        for i in 1..n {
            a[(i, i - 1)] = 1.0;
        }
        for j in 1..m.saturating_sub(1) {
            a[(n + j, n + j - 1)] = 1.0;
        }
        // δ_{k+1} = δ_k + y_{d,k+1} − y_{k+1} (2.30): minus the y-row, plus 1.
        for c in 0..id {
            a[(id, c)] = -a[(0, c)];
        }
        a[(id, id)] = 1.0;
        let mut b = DVector::zeros(dim);
        b[0] = model.b[0];
        if m > 1 {
            b[n] = 1.0;
        }
        b[id] = -model.b[0];
        let mut d = DVector::zeros(dim);
        d[id] = 1.0;
        let mut e = DVector::zeros(dim);
        e[0] = 1.0;
        e[id] = -1.0;
        Self { a, b, d, e }
    }
}

/// The first rows of Q, R (2.40)–(2.41) and of the disturbance gain, for
/// λx = wx·I, λu = wu·I.
fn mpc_gains(
    model: &ArxModel,
    np: usize,
    wx: f64,
    wu: f64,
) -> Result<(Vec<f64>, Vec<f64>, f64), ConfigError> {
    let sys = Nmss::new(model);
    let dim = sys.a.nrows();
    // Powers A^0 .. A^{N_p}.
    let mut pw: Vec<DMatrix<f64>> = Vec::with_capacity(np + 1);
    pw.push(DMatrix::identity(dim, dim));
    for i in 1..=np {
        let next = &sys.a * &pw[i - 1];
        pw.push(next);
    }
    // F (2.35), H (2.36), G (2.37), E (disturbance held over the horizon).
    let rows = dim * np;
    let mut f = DMatrix::zeros(rows, dim);
    let mut h = DMatrix::zeros(rows, np);
    let mut g = DMatrix::zeros(rows, np);
    let mut e = DMatrix::zeros(rows, 1);
    let mut acc = DVector::zeros(dim);
    for i in 0..np {
        f.view_mut((i * dim, 0), (dim, dim)).copy_from(&pw[i + 1]);
        for j in 0..=i {
            let ab = &pw[i - j] * &sys.b;
            let ad = &pw[i - j] * &sys.d;
            h.view_mut((i * dim, j), (dim, 1)).copy_from(&ab);
            g.view_mut((i * dim, j), (dim, 1)).copy_from(&ad);
        }
        acc += &pw[i] * &sys.e;
        e.view_mut((i * dim, 0), (dim, 1)).copy_from(&acc);
    }
    let ht = h.transpose();
    let mut mm = &ht * &h * wx;
    for i in 0..np {
        mm[(i, i)] += wu;
    }
    let chol = mm.cholesky().ok_or_else(|| {
        ConfigError::invalid(
            "controller.weight_u",
            "λu + Hᵀλx H is not positive definite (2.40)",
        )
    })?;
    let q = chol.solve(&(&ht * &f * wx));
    let r = chol.solve(&(&ht * &g * wx));
    let qp = chol.solve(&(&ht * &e * wx));
    let q1: Vec<f64> = (0..dim).map(|c| q[(0, c)]).collect();
    let r1: Vec<f64> = (0..np).map(|c| r[(0, c)]).collect();
    let qp1 = qp[(0, 0)];
    if q1.iter().chain(r1.iter()).any(|x| !x.is_finite()) || !qp1.is_finite() {
        return Err(ConfigError::invalid(
            "controller.model",
            "the MPC gains (2.40)–(2.41) are not finite for this model and weights",
        ));
    }
    Ok((q1, r1, qp1))
}

/// The feedback part shared by the NMSS laws (MPC and pseudo MPC): the nominal
/// model with the disturbance estimate, the integral state δ (2.30) and
/// `−S y − (L − 1) u + K_I δ − q_p p̂` of (2.43)/(2.80).
#[derive(Clone, Debug)]
pub(crate) struct NmssFeedback {
    pub(crate) est: DisturbanceEstimator,
    pub(crate) s: [f64; MAX_ORDER],
    /// `l[i] = l_{i+1}`, i < m − 1.
    pub(crate) l: [f64; MAX_ORDER],
    pub(crate) k_i: f64,
    pub(crate) q_p: f64,
    pub(crate) delta: f64,
    /// The law's own (unclamped) output at k − 1, for the anti-windup.
    pub(crate) raw_prev: f64,
}

impl NmssFeedback {
    pub(crate) fn new(model: &ArxModel, s: &[f64], l: &[f64], k_i: f64, q_p: f64) -> Self {
        let mut ss = [0.0; MAX_ORDER];
        let mut ll = [0.0; MAX_ORDER];
        ss[..s.len()].copy_from_slice(s);
        ll[..l.len()].copy_from_slice(l);
        Self {
            est: DisturbanceEstimator::new(model),
            s: ss,
            l: ll,
            k_i,
            q_p,
            delta: 0.0,
            raw_prev: 0.0,
        }
    }

    pub(crate) fn reset(&mut self) {
        self.est.reset();
        self.delta = 0.0;
        self.raw_prev = 0.0;
    }

    /// Takes in sample k: the disturbance estimate (2.16)–(2.17) and δ_k (2.30),
    /// integrated conditionally (module doc).
    #[inline]
    pub(crate) fn begin(&mut self, s: &Sample<'_>) {
        self.est.update(s.y, s.u_prev);
        let e = s.e();
        let push = self.k_i * e;
        let clamped_high = s.u_prev < self.raw_prev && push > 0.0;
        let clamped_low = s.u_prev > self.raw_prev && push < 0.0;
        if !(clamped_high || clamped_low) {
            self.delta += e;
        }
    }

    /// `−Σ q_i y_{k−i+1} − Σ l_i u_{k−i} + K_I δ_k − q_p p̂_k` (2.42)/(2.80).
    #[inline]
    pub(crate) fn feedback(&self) -> f64 {
        let mut u = self.k_i * self.delta - self.q_p * self.est.p_hat();
        for i in 0..self.est.n {
            u -= self.s[i] * self.est.y(i);
        }
        for i in 0..self.est.m - 1 {
            u -= self.l[i] * self.est.u(i);
        }
        u
    }

    /// Keeps a finite output and remembers it for the anti-windup.
    #[inline]
    pub(crate) fn finish(&mut self, u: f64) -> f64 {
        let u = if u.is_finite() { u } else { self.raw_prev };
        self.raw_prev = u;
        u
    }
}

/// Conventional NMSS MPC (2.24)–(2.42) with the disturbance estimate as a
/// known input of the prediction (module doc).
#[derive(Clone, Debug)]
pub struct Mpc {
    fb: NmssFeedback,
    r: [f64; MAX_HORIZON],
    rst: Rst,
    sig: [f64; 2],
}

impl Mpc {
    /// The MPC of `model` with horizon N_p and λx = weight_x·I, λu = weight_u·I
    /// (2.38): Q, R (2.40)–(2.41) solved here, once.
    pub fn new(
        model: &ArxModel,
        horizon: usize,
        weight_x: f64,
        weight_u: f64,
    ) -> Result<Self, ConfigError> {
        model.validate("controller.model")?;
        if horizon == 0 || horizon > MAX_HORIZON {
            return Err(ConfigError::OutOfRange {
                path: "controller.horizon".into(),
                value: horizon as f64,
                range: format!("1..={MAX_HORIZON}"),
                equation: "(2.31)",
            });
        }
        for (name, w) in [("weight_x", weight_x), ("weight_u", weight_u)] {
            if !(w.is_finite() && w > 0.0) {
                return Err(ConfigError::OutOfRange {
                    path: format!("controller.{name}"),
                    value: w,
                    range: "(0, inf)".into(),
                    equation: "(2.38)",
                });
            }
        }
        let (n, m) = (model.n(), model.m());
        let (q, r1, q_p) = mpc_gains(model, horizon, weight_x, weight_u)?;
        let mut l = vec![1.0];
        l.extend_from_slice(&q[n..n + m - 1]);
        let rst = Rst {
            l,
            s: q[..n].to_vec(),
            r: r1.clone(),
            k_i: -q[n + m - 1],
            q_p,
            horizon,
        };
        let mut r = [0.0; MAX_HORIZON];
        r[..horizon].copy_from_slice(&r1);
        Ok(Self {
            fb: NmssFeedback::new(model, &rst.s, &rst.l[1..], rst.k_i, q_p),
            r,
            rst,
            sig: [0.0; 2],
        })
    }

    /// L, S, R, K_I of (2.43)–(2.46) and q_p.
    pub fn polynomials(&self) -> Rst {
        self.rst.clone()
    }

    /// Drops the disturbance estimate: q_p = 0, the thesis's NMSS law (2.42) alone.
    pub fn without_disturbance_estimate(&mut self) {
        self.rst.q_p = 0.0;
        self.fb.q_p = 0.0;
    }
}

impl Controller for Mpc {
    fn step(&mut self, s: &Sample<'_>) -> f64 {
        self.fb.begin(s);
        let mut u = self.fb.feedback();
        // −Σ r_i y_{d,k+i} (2.42), the feedforward of the previewed reference.
        for i in 0..self.rst.horizon {
            u -= self.r[i] * s.y_d_ahead(i + 1);
        }
        self.sig = [self.fb.delta, self.fb.est.p_hat()];
        self.fb.finish(u)
    }

    fn preview(&self) -> usize {
        self.rst.horizon
    }

    fn signals(&self) -> &[f64] {
        &self.sig
    }

    fn reset(&mut self) {
        self.fb.reset();
        self.sig = [0.0; 2];
    }
}

/// The ARX model (2.1) as a plant for unit tests: `u_k ↦ y_{k+1}`, at rest.
#[cfg(test)]
pub(crate) fn arx_plant(model: &ArxModel) -> impl FnMut(f64) -> f64 {
    let (a, b) = (model.a.clone(), model.b.clone());
    let mut y = [0.0; MAX_ORDER];
    let mut u = [0.0; MAX_ORDER];
    move |uk| {
        u.copy_within(0..MAX_ORDER - 1, 1);
        u[0] = uk;
        let mut next = 0.0;
        for (i, ai) in a.iter().enumerate() {
            next -= ai * y[i];
        }
        for (j, bj) in b.iter().enumerate() {
            next += bj * u[j];
        }
        y.copy_within(0..MAX_ORDER - 1, 1);
        y[0] = next;
        next
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The NMSS model (2.24)–(2.30) reproduces the ARX recursion (2.1) and the
    /// integral (2.30), for m = n and for m = 1.
    #[test]
    fn nmss_matches_arx() {
        for model in [
            ArxModel::thesis(),
            ArxModel {
                a: vec![-0.5, 0.1, 0.05],
                b: vec![0.3],
            },
            ArxModel {
                a: vec![-0.5, 0.1, 0.05],
                b: vec![0.3, 0.2],
            },
        ] {
            let sys = Nmss::new(&model);
            let (n, m) = (model.n(), model.m());
            let mut x = DVector::zeros(n + m);
            let mut ys = vec![0.0; 40];
            let mut us = vec![0.0; 40];
            let mut delta = 0.0;
            for k in 0..39 {
                let u = libm::sin(0.37 * k as f64);
                let yd = libm::cos(0.1 * k as f64);
                let p = 0.01 * k as f64;
                us[k] = u;
                x = &sys.a * &x + &sys.b * u + &sys.d * yd + &sys.e * p;
                let mut y = p;
                for i in 0..n {
                    if k >= i {
                        y -= model.a[i] * ys[k - i];
                    }
                }
                for j in 0..m {
                    if k >= j {
                        y += model.b[j] * us[k - j];
                    }
                }
                ys[k + 1] = y;
                delta += yd - y;
                assert!((x[0] - y).abs() < 1e-12);
                assert!((x[n + m - 1] - delta).abs() < 1e-12);
                if m > 1 {
                    assert!((x[n] - u).abs() < 1e-12);
                }
            }
        }
    }

    /// The closed loop of the MPC on its own model: the characteristic
    /// polynomial (2.52) has all roots inside the unit disc (checked by the
    /// simulated step settling), and the static gain W_c(1) = 1 (2.53).
    #[test]
    fn mpc_tracks_a_step_on_its_model() {
        let model = ArxModel::thesis();
        let mut c = Mpc::new(&model, 10, 1.0, 0.1).unwrap();
        let mut est = arx_plant(&model);
        let yd = [5.0; 11];
        let mut u = 0.0;
        let mut y = 0.0;
        for k in 0..400 {
            u = c.step(&Sample {
                k,
                y,
                u_prev: u,
                y_d: &yd,
            });
            y = est(u);
        }
        assert!((y - 5.0).abs() < 1e-6, "y = {y}");
        let d = c.polynomials().characteristic(&model);
        let k_b1: f64 = model.b.iter().sum::<f64>() * c.polynomials().k_i;
        assert!(
            (d.iter().sum::<f64>() - k_b1).abs() < 1e-12,
            "D(1) = K_I B(1)"
        );
    }

    /// For m = 1 (no past input in the state (2.25)) and n = 3 the law is stable on
    /// its model and removes the error of a step (2.53).
    #[test]
    fn mpc_with_m_1() {
        let model = ArxModel {
            a: vec![-0.5, 0.1, 0.05],
            b: vec![0.3],
        };
        let mut c = Mpc::new(&model, 6, 1.0, 0.05).unwrap();
        assert!(is_stable(&c.polynomials().characteristic(&model)));
        assert_eq!(c.polynomials().l, vec![1.0]);
        let mut plant = arx_plant(&model);
        let yd = [2.0; 7];
        let (mut u, mut y) = (0.0, 0.0);
        for k in 0..300 {
            u = c.step(&Sample {
                k,
                y,
                u_prev: u,
                y_d: &yd,
            });
            y = plant(u);
        }
        assert!((y - 2.0).abs() < 1e-6, "y = {y}");
    }

    /// Q from (2.40) does not depend on the scale of the weights, only on their ratio.
    #[test]
    fn only_the_weight_ratio_matters() {
        let model = ArxModel::thesis();
        let a = Mpc::new(&model, 8, 1.0, 0.2).unwrap().polynomials();
        let b = Mpc::new(&model, 8, 5.0, 1.0).unwrap().polynomials();
        for (x, y) in a.s.iter().zip(&b.s).chain(a.r.iter().zip(&b.r)) {
            assert!((x - y).abs() < 1e-9);
        }
    }

    /// The Schur-Cohn test (2.52): roots 0.5, −0.9 stable; 0.5, 1.1 and a pair of
    /// modulus 1 not.
    #[test]
    fn schur_cohn_stability() {
        assert!(is_stable(&poly_mul(&[1.0, -0.5], &[1.0, 0.9])));
        assert!(!is_stable(&poly_mul(&[1.0, -0.5], &[1.0, -1.1])));
        assert!(!is_stable(&[1.0, 0.0, 1.0]));
        assert!(is_stable(&[1.0, -1.2, 0.81])); // 0.6 ± 0.67j, |z| = 0.9
        assert!(is_stable(&[2.0]));
    }

    /// A design that is unstable on its own model (a non-minimum-phase plant with
    /// an integrator, horizon 1) is built but warned about (Remark 2.1).
    #[test]
    fn unstable_design_is_a_warning() {
        use crate::params::{Params, Value};
        use alloc::string::ToString;
        let list = |v: &[f64]| Value::List(v.iter().map(|x| Value::Float(*x)).collect());
        let mut model = Params::new();
        model.insert("a".to_string(), list(&[-1.9, 0.9]));
        model.insert("b".to_string(), list(&[0.1, -0.2]));
        let mut t = Params::new();
        t.insert("kind".to_string(), Value::Str("mpc".to_string()));
        t.insert("horizon".to_string(), Value::Int(1));
        t.insert("model".to_string(), Value::Table(model));
        let mut warnings = Vec::new();
        let mut d = BuildContext {
            ts: 5e-4,
            u_min: -10.0,
            u_max: 100.0,
            y_d0: 0.0,
            warnings: &mut warnings,
        };
        super::super::build(&t, &mut d).unwrap();
        assert_eq!(warnings.len(), 1);
        assert_eq!(warnings[0].code, "mpc-unstable-design");
        // The default design on (2.2) is stable: no warning.
        let mut t = Params::new();
        t.insert("kind".to_string(), Value::Str("mpc".to_string()));
        let mut warnings = Vec::new();
        let mut d = BuildContext {
            ts: 5e-4,
            u_min: -10.0,
            u_max: 100.0,
            y_d0: 0.0,
            warnings: &mut warnings,
        };
        super::super::build(&t, &mut d).unwrap();
        assert!(warnings.is_empty());
    }

    /// Out-of-range horizons and weights are refused with the key and equation.
    #[test]
    fn bad_parameters_refused() {
        let model = ArxModel::thesis();
        let e = Mpc::new(&model, 21, 1.0, 1.0).unwrap_err();
        assert_eq!(e.path(), "controller.horizon");
        let e = Mpc::new(&model, 5, 1.0, 0.0).unwrap_err();
        assert_eq!(e.path(), "controller.weight_u");
    }
}
