//! Pseudo MPC (Sec. 2.5): the NMSS law (2.80) with its feedback polynomials
//! L, S, K_I placed by pole placement (2.56)–(2.66) and its feedforward
//! polynomial R estimated on line by RLS (2.78)–(2.79) in the
//! disturbance-robust form (2.94).
//!
//! # Choices where the thesis is silent or misprinted
//! - (2.79) reads `P_{k−2}` in its last factor; the RLS update is `P_{k−1}`
//!   (THESIS-NOTES). (2.80)'s σ_k is δ_k (2.30).
//! - (2.69) prints `+Σ ε̃ r_i`; with the law's `−Σ r_i y_{d,k+i}` (2.42)/(2.80)
//!   and (2.67) the closed loop is `y_{k+1} = Γ_k − Φ_kᵀθ_0`. The update (2.94),
//!   `θ̂_k = θ̂_{k−1} − P_{k−1}Φ_{k−1} e_k / (1 + Φ_{k−1}ᵀP_{k−1}Φ_{k−1})`, is the
//!   least-squares step for that sign (y too high, e < 0: the r_i on a rising
//!   reference grow, u falls), so it is implemented as printed.
//! - Φ_k (2.71), (2.73) needs `y_d` from k + 1 − m to k + N_p: the law previews
//!   N_p samples ([`Controller::preview`]) and keeps m past values. Before the
//!   run the reference is taken as constant at its first value, so Φ only sees
//!   changes of the reference during the run (a constant y_d gives Φ = 0 and
//!   r̂ never moves, as in Fig. 2.7).
//! - Table 2.1 is missing: defaults are N_p = 5, `rls_lambda` = 1 (P_0 = I),
//!   r̂_0 = 0 (any R keeps W_c(1) = 1, since R enters (2.49) through
//!   (1 − z⁻¹)), and the poles [0.3, 0.3, 0.2, 0.2] for the model (2.2)
//!   (for another model: ⌈(n+m)/2⌉ poles at 0.3, the rest at 0.2).
//! - The feedforward `−Σ r̂_{i,k} y_{d,k+i}` of (2.80) is applied in
//!   incremental form, `−Σ_{t≤k} Σ_i r̂_{i,t} ỹ_{d,t+i}` with ỹ of (2.68): for a
//!   constant R it differs from (2.80) by a constant that the integral state
//!   removes, so the closed loop (2.49), (2.67) is the same; but with R changing
//!   on line, the literal form injects `−Δr̂·y_d` into u at every update (with
//!   the thesis's 8 µm offsets, an 8 V kick per unit of Δr̂: simulated, it
//!   turned an RLS correction at a step into an 88 % overshoot, and the
//!   multisine diverged). The incremental form is what (2.69)–(2.73) model:
//!   R acting on the increments ỹ_d.
//! - The disturbance estimate (2.16)–(2.17) enters as `−q_p p̂_k` with
//!   `q_p = L(1)/B(1)`: with p̂ ≈ p (Assumption 2.1) the response of y to p,
//!   `(1 − z⁻¹) z⁻¹ [L − q_p B z] / D` ([`Rst::disturbance_numerator`]), then
//!   has a double zero at z = 1, so a slowly varying disturbance is rejected
//!   to second order, not only in steady state by the integral. It is also
//!   the value the conventional MPC's optimal known-input gain tends to
//!   (1.73 at N_p = 10 against L(1)/B(1) = 1.77 for (2.2)). The one-step
//!   cancellation 1/b1 of (3.5) was tried first: against a 20 Hz force it
//!   removed only a third of the error, and at a force step it overshot to
//!   1.7 times the force (p̂ doubles a step at its first sample).
//!   `disturbance_estimate = false` gives the thesis's (2.80) alone.
//! - δ is integrated conditionally under actuator saturation, as in
//!   [`super::mpc`].
//! - Theorem 2.1 is checked with tolerances: (ii) `|Σ b_j| > 1e-9 Σ |b_j|`;
//!   (i) the Sylvester matrix of `zⁿA(z⁻¹)` and `zᵐB(z⁻¹)` (each scaled
//!   to unit largest coefficient) has a reciprocal condition number
//!   σ_min/σ_max > 1e-9 (a common root, i.e. a pole-zero cancellation,
//!   makes it singular).

use alloc::boxed::Box;
use alloc::format;
use alloc::vec;
use alloc::vec::Vec;

use nalgebra::{DMatrix, DVector};

use super::linear::{Form, Linear, LinearContext};
use super::mpc::{DISTURBANCE_ESTIMATE, MAX_HORIZON, NmssFeedback, Rst, a_poly, b_poly, poly_mul};
use super::{BuildContext, Controller, LawInfo, Sample};
use crate::arx::{ArxModel, MAX_ORDER, MODEL_SPEC};
use crate::error::ConfigError;
use crate::params::{Bound, ParamKind, ParamReader, ParamSpec, Value};

const HORIZON: ParamSpec = ParamSpec {
    name: "horizon",
    symbol: "N_p",
    kind: ParamKind::Int {
        default: 5,
        min: 1,
        max: MAX_HORIZON as i64,
    },
    unit: "samples",
    equation: "(2.73)",
    doc: "length of the feedforward polynomial R and of the reference preview",
};
const POLES: ParamSpec = ParamSpec {
    name: "poles",
    symbol: "D_ref",
    kind: ParamKind::Other,
    unit: "",
    equation: "(2.61)",
    doc: "n + m closed-loop poles inside the unit disc; a complex pair as [re, im] \
          (re ± j·im, counts 2); default [0.3, 0.3, 0.2, 0.2]",
};
const RLS_LAMBDA: ParamSpec = ParamSpec::real(
    "rls_lambda",
    "λ",
    1.0,
    Bound::Open(0.0),
    Bound::Closed(1.0e6),
    "",
    "(2.79)",
    "RLS initial covariance P_0 = λI: the adaptation speed of R",
);

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "pseudo-mpc",
    title: "Pseudo MPC",
    equations: "(2.62)–(2.94)",
    params: &[HORIZON, POLES, RLS_LAMBDA, DISTURBANCE_ESTIMATE, MODEL_SPEC],
    signals: &SIGNALS,
    signal_specs: &[],
    build,
    linear,
};

/// The signals: r̂_1 … r̂_20 (the trace always has [`MAX_HORIZON`] r columns;
/// those past N_p stay 0), then p̂_k, δ_k and the feedforward part of u_k.
const SIGNALS: [&str; MAX_HORIZON + 3] = [
    "r_1", "r_2", "r_3", "r_4", "r_5", "r_6", "r_7", "r_8", "r_9", "r_10", "r_11", "r_12", "r_13",
    "r_14", "r_15", "r_16", "r_17", "r_18", "r_19", "r_20", "p_hat", "delta", "u_ff",
];

/// One closed-loop pole of D_ref (2.61).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pole {
    /// A real pole.
    Real(f64),
    /// The complex pair re ± j·im (two poles).
    Pair {
        /// Real part.
        re: f64,
        /// Imaginary part.
        im: f64,
    },
}

impl Pole {
    /// How many poles it stands for.
    pub fn count(&self) -> usize {
        match self {
            Pole::Real(_) => 1,
            Pole::Pair { .. } => 2,
        }
    }

    /// |p|².
    fn mod2(&self) -> f64 {
        match *self {
            Pole::Real(p) => p * p,
            Pole::Pair { re, im } => re * re + im * im,
        }
    }
}

/// The default poles for a model of orders n, m: ⌈(n+m)/2⌉ at 0.3, the rest
/// at 0.2 ([0.3, 0.3, 0.2, 0.2] for (2.2)).
pub fn default_poles(model: &ArxModel) -> Vec<Pole> {
    let nm = model.n() + model.m();
    (0..nm)
        .map(|i| Pole::Real(if i < nm.div_ceil(2) { 0.3 } else { 0.2 }))
        .collect()
}

/// `D_ref(z⁻¹) = Π (1 − p z⁻¹)` (2.61), coefficients `[1, d1, …]`.
pub fn d_ref(poles: &[Pole]) -> Vec<f64> {
    let mut d = vec![1.0];
    for p in poles {
        d = match *p {
            Pole::Real(p) => poly_mul(&d, &[1.0, -p]),
            Pole::Pair { re, im } => poly_mul(&d, &[1.0, -2.0 * re, re * re + im * im]),
        };
    }
    d
}

fn read_poles(r: &mut ParamReader<'_>, model: &ArxModel) -> Result<Vec<Pole>, ConfigError> {
    let path = r.path("poles");
    let Some(v) = r.raw(&POLES) else {
        return Ok(default_poles(model));
    };
    let Value::List(items) = v else {
        return Err(ConfigError::WrongType {
            path,
            expected: "an array of poles (numbers, or [re, im] for a complex pair)",
        });
    };
    let mut out = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        let p = match item {
            Value::List(pair) => {
                let num = |j: usize| pair.get(j).and_then(Value::as_f64);
                match (pair.len(), num(0), num(1)) {
                    (2, Some(re), Some(im)) => Pole::Pair { re, im },
                    _ => {
                        return Err(ConfigError::WrongType {
                            path: format!("{path}[{i}]"),
                            expected: "a number, or [re, im] for the pair re ± j·im",
                        });
                    }
                }
            }
            other => match other.as_f64() {
                Some(x) => Pole::Real(x),
                None => {
                    return Err(ConfigError::WrongType {
                        path: format!("{path}[{i}]"),
                        expected: "a number, or [re, im] for the pair re ± j·im",
                    });
                }
            },
        };
        out.push(p);
    }
    Ok(out)
}

fn build(
    r: &mut ParamReader<'_>,
    _d: &mut BuildContext<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    let horizon = r.int(&HORIZON)? as usize;
    let lambda = r.real(&RLS_LAMBDA)?;
    let use_p = r.bool(&DISTURBANCE_ESTIMATE)?;
    let model = ArxModel::read(r)?;
    let poles = read_poles(r, &model)?;
    let mut c = PseudoMpc::new(&model, horizon, &poles, lambda)?;
    if !use_p {
        c.without_disturbance_estimate();
    }
    Ok(Box::new(c))
}

/// The pseudo MPC's linear form: the NMSS law (2.43) with the pole-placed
/// polynomials (2.56)–(2.66). Its R's r_i are the RLS estimate: r̂_0 = 0 at
/// the start of a run or, with the analysis option `adapted` (the context's
/// `end_of_run`), the r̂ a run of the experiment ends with (2.74); they never move the poles.
/// `disturbance_estimate = false` is not reflected yet: q_p (which only
/// shapes W_pin and W_pout, never P) is kept, as the analysis always did.
fn linear(r: &mut ParamReader<'_>, cx: &LinearContext<'_>) -> Result<Linear, ConfigError> {
    let horizon = r.int(&HORIZON)? as usize;
    let lambda = r.real(&RLS_LAMBDA)?;
    let poles = read_poles(r, cx.model)?;
    let mut p = PseudoMpc::new(cx.model, horizon, &poles, lambda)?.polynomials();
    let Some(end_of_run) = cx.end_of_run else {
        return Ok(
            Linear::new("(2.43), (2.56)–(2.66) with r̂_0", Form::Nmss(p)).with_note(
                "pseudo-mpc: W_c uses the RLS estimate r̂_0 = 0 of the start of a run; r̂ adapts \
             on line (2.94) and changes W_c's numerator only, never the poles",
            ),
        );
    };
    // r̂ at the end of a run: the trace's last finite r_i (2.74).
    let end = end_of_run()?;
    for (i, ri) in p.r.iter_mut().enumerate() {
        if let Some(last) = end.last(&format!("r_{}", i + 1)) {
            *ri = last;
        }
    }
    let note = format!(
        "pseudo-mpc: W_c uses the RLS estimate r̂ at the end of a run of the experiment \
         ({} samples on {}); the poles do not depend on it",
        end.samples, end.stage
    );
    Ok(Linear::new(
        "(2.43), (2.56)–(2.66) with r̂ at the end of the run",
        Form::Nmss(p),
    )
    .with_note(note))
}

/// The reciprocal condition number σ_min/σ_max of a square matrix.
fn rcond(m: DMatrix<f64>) -> f64 {
    let sv = m.svd(false, false).singular_values;
    let max = sv.iter().copied().fold(0.0, f64::max);
    let min = sv.iter().copied().fold(f64::INFINITY, f64::min);
    if max > 0.0 { min / max } else { 0.0 }
}

/// The tolerance of the checks of Theorem 2.1 (module doc).
pub const THEOREM_2_1_TOL: f64 = 1e-9;

/// Checks the conditions of Theorem 2.1: (i) A and B coprime, (ii) Σ b_j ≠ 0.
pub fn check_theorem_2_1(model: &ArxModel) -> Result<(), ConfigError> {
    let sum: f64 = model.b.iter().sum();
    let abs: f64 = model.b.iter().map(|b| b.abs()).sum();
    if sum.abs() <= THEOREM_2_1_TOL * abs {
        return Err(ConfigError::invalid(
            "controller.model.b",
            format!(
                "the static gain is zero (Σ b_j = {sum:e}): pole placement needs Σ b_j ≠ 0 \
                 (Theorem 2.1 (ii))"
            ),
        ));
    }
    let (n, m) = (model.n(), model.m());
    if m == 1 {
        return Ok(()); // B = b1 z⁻¹ shares no root with A (A(0) = 1).
    }
    // zⁿ A(z⁻¹) = zⁿ + a1 zⁿ⁻¹ + … (degree n) and z^{m} B(z⁻¹) = b1 z^{m−1} + … (degree m − 1):
    // the same coefficient lists, read in descending powers.
    let scale = |v: &[f64]| -> Vec<f64> {
        let mx = v.iter().map(|x| x.abs()).fold(0.0, f64::max);
        v.iter().map(|x| x / mx).collect()
    };
    let p = scale(&a_poly(model));
    let q = scale(&model.b);
    let size = n + m - 1;
    let mut s = DMatrix::zeros(size, size);
    for row in 0..m - 1 {
        for (j, c) in p.iter().enumerate() {
            s[(row, row + j)] = *c;
        }
    }
    for row in 0..n {
        for (j, c) in q.iter().enumerate() {
            s[(m - 1 + row, row + j)] = *c;
        }
    }
    let rc = rcond(s);
    if rc.is_nan() || rc <= THEOREM_2_1_TOL {
        return Err(ConfigError::invalid(
            "controller.model",
            format!(
                "A and B have a common root (Sylvester matrix reciprocal condition {rc:e} <= \
                 {THEOREM_2_1_TOL:e}): pole placement needs them coprime (Theorem 2.1 (i))"
            ),
        ));
    }
    Ok(())
}

/// Solves (2.62) by (2.63)–(2.66): `K_I B + B1 S + A1 L = D_ref`, with
/// `B1 = (1 − z⁻¹)B` (2.57), `A1 = (1 − z⁻¹)A` (2.58). Returns the polynomials
/// with `r` empty and `q_p` 0 (set by the caller).
///
/// `d_ref` must have degree n + m (2.61). Theorem 2.1 is checked first.
pub fn place_poles(model: &ArxModel, d_ref: &[f64]) -> Result<Rst, ConfigError> {
    let (n, m) = (model.n(), model.m());
    let size = n + m + 1;
    if d_ref.len() != size {
        return Err(ConfigError::invalid(
            "controller.poles",
            format!(
                "needs n + m = {} poles for this model (2.61), got {}",
                n + m,
                d_ref.len().saturating_sub(1)
            ),
        ));
    }
    check_theorem_2_1(model)?;
    let a1 = poly_mul(&a_poly(model), &[1.0, -1.0]); // degree n + 1
    let b = b_poly(model); // degree m, b0 = 0
    let b1 = poly_mul(&b, &[1.0, -1.0]); // degree m + 1
    // M_c (2.66), unknowns p_c = [l0 … l_{m−1}, q1 … qn, K_I] (2.64): column of
    // l_j is A1 shifted by j, of q_i is B1 shifted by i − 1, of K_I is B.
    let mut mc = DMatrix::zeros(size, size);
    for j in 0..m {
        for (i, c) in a1.iter().enumerate() {
            mc[(i + j, j)] = *c;
        }
    }
    for i in 0..n {
        for (r, c) in b1.iter().enumerate() {
            mc[(r + i, m + i)] = *c;
        }
    }
    for (r, c) in b.iter().enumerate() {
        mc[(r, size - 1)] = *c;
    }
    let dc = DVector::from_column_slice(d_ref); // (2.65)
    let pc = mc.clone().lu().solve(&dc).ok_or_else(|| {
        ConfigError::invalid(
            "controller.model",
            "the pole-placement matrix M_c (2.66) is singular: A and B are not coprime or \
             Σ b_j = 0 (Theorem 2.1)",
        )
    })?;
    if pc.iter().any(|x| !x.is_finite()) {
        return Err(ConfigError::invalid(
            "controller.model",
            "the pole-placement solution (2.63) is not finite (Theorem 2.1)",
        ));
    }
    Ok(Rst {
        l: pc.as_slice()[..m].to_vec(),
        s: pc.as_slice()[m..m + n].to_vec(),
        r: Vec::new(),
        k_i: pc[size - 1],
        q_p: 0.0,
        horizon: 0,
    })
}

/// Pseudo MPC (2.80): pole-placed L, S, K_I and RLS-estimated R (2.94).
#[derive(Clone, Debug)]
pub struct PseudoMpc {
    fb: NmssFeedback,
    b: [f64; MAX_ORDER],
    m: usize,
    np: usize,
    lambda: f64,
    rst: Rst,
    /// r̂ (2.74), then p̂, δ: the signals.
    sig: [f64; MAX_HORIZON + 3],
    /// P_{k−1} (2.79).
    p: [[f64; MAX_HORIZON]; MAX_HORIZON],
    /// Φ_{k−1} (2.73).
    phi: [f64; MAX_HORIZON],
    phi_nonzero: bool,
    /// `hist[i] = y_{d,k−i}`, i = 1 ..= m (index 0 unused).
    hist: [f64; MAX_ORDER + 1],
    started: bool,
    /// `Σ_t Σ_i r̂_{i,t} ỹ_{d,t+i}`: the feedforward in incremental form.
    ff: f64,
}

impl PseudoMpc {
    /// The pseudo MPC of `model` with horizon N_p, the closed-loop poles of
    /// D_ref (2.61) (n + m of them, inside the unit disc) and P_0 = rls_lambda·I.
    pub fn new(
        model: &ArxModel,
        horizon: usize,
        poles: &[Pole],
        rls_lambda: f64,
    ) -> Result<Self, ConfigError> {
        model.validate("controller.model")?;
        if horizon == 0 || horizon > MAX_HORIZON {
            return Err(ConfigError::OutOfRange {
                path: "controller.horizon".into(),
                value: horizon as f64,
                range: format!("1..={MAX_HORIZON}"),
                equation: "(2.73)",
            });
        }
        if !(rls_lambda.is_finite() && rls_lambda > 0.0) {
            return Err(ConfigError::OutOfRange {
                path: "controller.rls_lambda".into(),
                value: rls_lambda,
                range: "(0, inf)".into(),
                equation: "(2.79)",
            });
        }
        let (n, m) = (model.n(), model.m());
        let count: usize = poles.iter().map(Pole::count).sum();
        if count != n + m {
            return Err(ConfigError::invalid(
                "controller.poles",
                format!(
                    "needs n + m = {} poles for this model (n = {n}, m = {m}), got {count} \
                     (a pair [re, im] counts 2) (2.61)",
                    n + m
                ),
            ));
        }
        for (i, p) in poles.iter().enumerate() {
            let r2 = p.mod2();
            if !(r2.is_finite() && r2 < 1.0) {
                return Err(ConfigError::OutOfRange {
                    path: format!("controller.poles[{i}]"),
                    value: libm::sqrt(r2),
                    range: "|p| < 1 (inside the unit disc)".into(),
                    equation: "(2.61), Assumption 2",
                });
            }
        }
        let mut rst = place_poles(model, &d_ref(poles))?;
        rst.horizon = horizon;
        rst.r = vec![0.0; horizon];
        // q_p = L(1)/B(1) (module doc): the disturbance response then has a
        // double zero at z = 1.
        rst.q_p = rst.l.iter().sum::<f64>() / model.b.iter().sum::<f64>();
        let mut b = [0.0; MAX_ORDER];
        b[..m].copy_from_slice(&model.b);
        let mut c = Self {
            fb: NmssFeedback::new(model, &rst.s, &rst.l[1..], rst.k_i, rst.q_p),
            b,
            m,
            np: horizon,
            lambda: rls_lambda,
            rst,
            sig: [0.0; MAX_HORIZON + 3],
            p: [[0.0; MAX_HORIZON]; MAX_HORIZON],
            phi: [0.0; MAX_HORIZON],
            phi_nonzero: false,
            hist: [0.0; MAX_ORDER + 1],
            started: false,
            ff: 0.0,
        };
        c.reset();
        Ok(c)
    }

    /// L, S, K_I (placed), R = the current r̂ (estimated), q_p = L(1)/B(1).
    pub fn polynomials(&self) -> Rst {
        let mut r = self.rst.clone();
        r.r.copy_from_slice(&self.sig[..self.np]);
        r
    }

    /// Drops the disturbance estimate: q_p = 0, the thesis's law (2.80) alone.
    pub fn without_disturbance_estimate(&mut self) {
        self.rst.q_p = 0.0;
        self.fb.q_p = 0.0;
    }

    /// The current estimate r̂_k (2.74).
    pub fn r_hat(&self) -> &[f64] {
        &self.sig[..self.np]
    }

    /// RLS step (2.94) with (2.79) (P_{k−1} in its last factor): uses Φ_{k−1}
    /// and e_k. O(N_p²), no allocation.
    #[inline]
    fn rls(&mut self, e: f64) {
        if !self.phi_nonzero || !e.is_finite() {
            return;
        }
        let np = self.np;
        let phi = &self.phi[..np];
        let mut v = [0.0; MAX_HORIZON];
        let mut den = 1.0;
        for (vi, (row, f)) in v.iter_mut().zip(self.p.iter().zip(phi)) {
            let acc: f64 = row[..np].iter().zip(phi).map(|(p, x)| p * x).sum();
            *vi = acc;
            den += f * acc;
        }
        if !(den.is_finite() && den >= 1.0) {
            return;
        }
        let v = &v[..np];
        let g = e / den;
        for (r, vi) in self.sig[..np].iter_mut().zip(v) {
            *r -= vi * g;
        }
        for (row, vi) in self.p.iter_mut().zip(v) {
            let vi = vi / den;
            for (p, vj) in row[..np].iter_mut().zip(v) {
                *p -= vi * vj;
            }
        }
    }

    /// y_{d,k+τ} for τ ∈ [−m, N_p].
    #[inline]
    fn yd_at(&self, s: &Sample<'_>, tau: isize) -> f64 {
        if tau >= 0 {
            s.y_d_ahead(tau as usize)
        } else {
            self.hist[(-tau) as usize]
        }
    }

    /// Φ_k (2.73) with ε̃_{d,k+i} = Σ_j b_j (y_{d,k+1+i−j} − y_{d,k+i−j}) (2.71), (2.68).
    #[inline]
    fn regressor(&mut self, s: &Sample<'_>) {
        let mut any = false;
        for i in 1..=self.np {
            let mut eps = 0.0;
            for j in 1..=self.m {
                let t = (1 + i) as isize - j as isize;
                eps += self.b[j - 1] * (self.yd_at(s, t) - self.yd_at(s, t - 1));
            }
            self.phi[i - 1] = eps;
            any |= eps != 0.0;
        }
        self.phi_nonzero = any;
    }
}

impl Controller for PseudoMpc {
    fn step(&mut self, s: &Sample<'_>) -> f64 {
        if !self.started {
            // The reference is taken as constant before the run (module doc).
            self.hist = [s.y_d[0]; MAX_ORDER + 1];
            self.started = true;
        }
        self.fb.begin(s);
        // (2.94): the prediction error of the last step is −e_k.
        self.rls(s.e());
        // −Σ r̂_{i,k} y_{d,k+i} (2.80), in incremental form (module doc): the
        // feedforward accumulates Σ r̂_{i,k} ỹ_{d,k+i}, so that a change of r̂
        // does not inject Δr̂·y_d into u.
        let mut dff = 0.0;
        for i in 0..self.np {
            dff += self.sig[i] * (s.y_d_ahead(i + 1) - s.y_d_ahead(i));
        }
        if dff.is_finite() {
            self.ff += dff;
        }
        let u = self.fb.feedback() - self.ff;
        self.regressor(s);
        self.hist.copy_within(1..MAX_ORDER, 2);
        self.hist[1] = s.y_d[0];
        self.sig[MAX_HORIZON] = self.fb.est.p_hat();
        self.sig[MAX_HORIZON + 1] = self.fb.delta;
        self.sig[MAX_HORIZON + 2] = -self.ff;
        self.fb.finish(u)
    }

    fn preview(&self) -> usize {
        self.np
    }

    fn signals(&self) -> &[f64] {
        &self.sig
    }

    fn reset(&mut self) {
        self.fb.reset();
        self.sig = [0.0; MAX_HORIZON + 3];
        self.p = [[0.0; MAX_HORIZON]; MAX_HORIZON];
        for i in 0..self.np {
            self.p[i][i] = self.lambda;
        }
        self.phi = [0.0; MAX_HORIZON];
        self.phi_nonzero = false;
        self.hist = [0.0; MAX_ORDER + 1];
        self.started = false;
        self.ff = 0.0;
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::control::mpc::arx_plant;
    use alloc::string::ToString;

    fn thesis_poles() -> Vec<Pole> {
        vec![
            Pole::Real(0.3),
            Pole::Real(0.3),
            Pole::Real(0.2),
            Pole::Real(0.2),
        ]
    }

    /// The placed L, S, K_I give the characteristic polynomial (2.56) = D_ref (2.62),
    /// for (2.2), for m = 1 and for a complex pair.
    #[test]
    fn placed_polynomial_is_d_ref() {
        let cases = [
            (ArxModel::thesis(), thesis_poles()),
            (
                ArxModel {
                    a: vec![-0.6, 0.08],
                    b: vec![0.5],
                },
                vec![Pole::Pair { re: 0.4, im: 0.3 }, Pole::Real(0.1)],
            ),
            (
                ArxModel {
                    a: vec![-1.2, 0.5, -0.1],
                    b: vec![0.2, 0.1, -0.05],
                },
                vec![
                    Pole::Real(0.5),
                    Pole::Pair { re: 0.2, im: -0.6 },
                    Pole::Real(0.0),
                    Pole::Real(-0.3),
                    Pole::Real(0.1),
                ],
            ),
        ];
        for (model, poles) in cases {
            let c = PseudoMpc::new(&model, 5, &poles, 1.0).unwrap();
            let d = c.polynomials().characteristic(&model);
            let want = d_ref(&poles);
            assert_eq!(d.len(), want.len());
            for (x, y) in d.iter().zip(&want) {
                assert!((x - y).abs() < 1e-9, "{d:?} vs {want:?}");
            }
        }
    }

    /// A common factor of A and B is refused naming Theorem 2.1 (i); a zero static
    /// gain naming (ii).
    #[test]
    fn theorem_2_1_refusals() {
        // A = (1 − 0.5w)(1 + 0.2w), B = 0.4 w (1 − 0.5w).
        let common = ArxModel {
            a: vec![-0.3, -0.1],
            b: vec![0.4, -0.2],
        };
        let e = PseudoMpc::new(&common, 5, &thesis_poles(), 1.0).unwrap_err();
        assert!(e.to_string().contains("Theorem 2.1 (i)"), "{e}");
        let zero_gain = ArxModel {
            a: vec![0.1993, 0.3411],
            b: vec![0.4, -0.4],
        };
        let e = PseudoMpc::new(&zero_gain, 5, &thesis_poles(), 1.0).unwrap_err();
        assert!(e.to_string().contains("Theorem 2.1 (ii)"), "{e}");
    }

    /// The wrong number of poles, or a pole on the unit circle, is refused.
    #[test]
    fn bad_poles_refused() {
        let m = ArxModel::thesis();
        let e = PseudoMpc::new(&m, 5, &thesis_poles()[..3], 1.0).unwrap_err();
        assert!(e.to_string().contains("n + m = 4"), "{e}");
        assert!(e.to_string().contains("(2.61)"), "{e}");
        let mut p = thesis_poles();
        p[1] = Pole::Pair { re: 0.6, im: 0.8 };
        p.pop();
        let e = PseudoMpc::new(&m, 5, &p, 1.0).unwrap_err();
        assert_eq!(e.path(), "controller.poles[1]");
    }

    /// On its own model with a constant reference Φ = 0, so r̂ stays at its initial
    /// value (Fig. 2.7) and the step response is D_ref's: y reaches the set-point.
    #[test]
    fn constant_reference_leaves_r_unchanged() {
        let model = ArxModel::thesis();
        let mut c = PseudoMpc::new(&model, 5, &thesis_poles(), 1.0).unwrap();
        let mut plant = arx_plant(&model);
        let yd = [5.0; 6];
        let (mut u, mut y) = (0.0, 0.0);
        for k in 0..60 {
            u = c.step(&Sample {
                k,
                y,
                u_prev: u,
                y_d: &yd,
            });
            y = plant(u);
        }
        assert!((y - 5.0).abs() < 1e-9);
        assert!(c.r_hat().iter().all(|r| *r == 0.0));
    }

    /// On a sine the RLS (2.94) lowers the tracking error from the first period to
    /// a later one.
    #[test]
    fn rls_reduces_sine_error() {
        let model = ArxModel::thesis();
        let mut c = PseudoMpc::new(&model, 5, &thesis_poles(), 1.0).unwrap();
        let mut plant = arx_plant(&model);
        let yd = |k: usize| 4.0 * libm::sin(core::f64::consts::TAU * 50.0 * k as f64 * 5e-4);
        let (mut u, mut y) = (0.0, 0.0);
        let mut err = [0.0; 2];
        let mut buf = [0.0; 6];
        for k in 0..400 {
            for (i, b) in buf.iter_mut().enumerate() {
                *b = yd(k + i);
            }
            let e = buf[0] - y;
            if k < 40 {
                err[0] += e * e;
            } else if k >= 360 {
                err[1] += e * e;
            }
            u = c.step(&Sample {
                k,
                y,
                u_prev: u,
                y_d: &buf,
            });
            y = plant(u);
        }
        assert!(err[1] < 0.1 * err[0], "{err:?}");
    }
}
