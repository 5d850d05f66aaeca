//! The nominal ARX model (2.1) and the one-step-delayed disturbance estimate
//! (2.16)–(2.17) shared by every model-based law.

use alloc::format;
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::params::{ParamReader, ParamSpec, Value};

/// The largest model order (n or m) a controller accepts. Histories are
/// fixed arrays of this size, so a control step never allocates.
pub const MAX_ORDER: usize = 8;

/// The nominal model (2.1): `y_{k+1} = −Σ a_i y_{k−i+1} + Σ b_j u_{k−j+1} + p_k`,
/// that is `A(z⁻¹) y = B(z⁻¹) u` with `A = 1 + a1 z⁻¹ + … + an z⁻ⁿ` (2.23) and
/// `B = b1 z⁻¹ + … + bm z⁻ᵐ` (2.22). Signs as in (2.1): the file's `a` are the
/// coefficients of A, not of the recursion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArxModel {
    /// `[a1, …, an]`, µm/µm.
    pub a: Vec<f64>,
    /// `[b1, …, bm]`, µm/V.
    pub b: Vec<f64>,
}

impl Default for ArxModel {
    /// The thesis's identified model (2.2).
    fn default() -> Self {
        Self::thesis()
    }
}

/// The spec of the `model` sub-table every model-based law accepts.
pub const MODEL_SPEC: ParamSpec = ParamSpec {
    name: "model",
    symbol: "A, B",
    kind: crate::params::ParamKind::Other,
    unit: "",
    equation: "(2.1)",
    doc: "nominal model the law is designed on: a = [a1..an], b = [b1..bm]; default (2.2)",
};

/// The largest |coefficient| of a model a controller takes: a piezo
/// stage's ARX coefficients are of order 1 ((2.2): 0.1993, 0.3411, …).
pub const MAX_COEFFICIENT: f64 = 1e6;

/// The smallest |b1| a controller takes: every law divides by b1 ((3.10)),
/// so a smaller one turns into gains beyond any finite figure.
pub const MIN_B1: f64 = 1e-9;

impl ArxModel {
    /// The identified model (2.2) of the PS1H80 stage at Ts = 0.5 ms:
    /// `y_{k+1} = −0.1993 y_k − 0.3411 y_{k−1} + 0.4283 u_k + 0.2873 u_{k−1}`.
    pub fn thesis() -> Self {
        Self {
            a: alloc::vec![0.1993, 0.3411],
            b: alloc::vec![0.4283, 0.2873],
        }
    }

    /// n, the order of A.
    pub fn n(&self) -> usize {
        self.a.len()
    }

    /// m, the order of B.
    pub fn m(&self) -> usize {
        self.b.len()
    }

    /// Static gain B(1)/A(1) in µm/V (infinite when A(1) = 0).
    pub fn static_gain(&self) -> f64 {
        let a1: f64 = 1.0 + self.a.iter().sum::<f64>();
        let b1: f64 = self.b.iter().sum();
        b1 / a1
    }

    /// Checks the model for use by a controller (coefficients within
    /// [`MAX_COEFFICIENT`], |b1| at least [`MIN_B1`]): 1 ≤ m ≤ n ≤ [`MAX_ORDER`]
    /// (2.1), finite coefficients, b1 ≠ 0 (every law divides by it, e.g. (3.10)).
    pub fn validate(&self, path: &str) -> Result<(), ConfigError> {
        if self.a.is_empty() || self.a.len() > MAX_ORDER {
            return Err(ConfigError::invalid(
                format!("{path}.a"),
                format!(
                    "needs 1 to {MAX_ORDER} coefficients, got {} (2.23)",
                    self.a.len()
                ),
            ));
        }
        if self.b.is_empty() || self.b.len() > self.a.len() {
            return Err(ConfigError::invalid(
                format!("{path}.b"),
                format!(
                    "needs 1 to n = {} coefficients (m <= n, (2.1)), got {}",
                    self.a.len(),
                    self.b.len()
                ),
            ));
        }
        for (name, v) in [("a", &self.a), ("b", &self.b)] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(ConfigError::invalid(
                    format!("{path}.{name}[{i}]"),
                    "not a finite number",
                ));
            }
            // A bound on the work's figures: the laws' and the analysis's
            // polynomials multiply the coefficients (a1 = 1e308 overflowed).
            if let Some(i) = v.iter().position(|x| x.abs() > MAX_COEFFICIENT) {
                return Err(ConfigError::OutOfRange {
                    path: format!("{path}.{name}[{i}]"),
                    value: v[i],
                    range: format!("|x| <= {MAX_COEFFICIENT:e}"),
                    equation: "(2.1)",
                });
            }
        }
        if self.b[0].abs() < MIN_B1 {
            return Err(ConfigError::OutOfRange {
                path: format!("{path}.b[0]"),
                value: self.b[0],
                range: format!("|b1| >= {MIN_B1:e} (every law divides by b1)"),
                equation: "(3.5)",
            });
        }
        Ok(())
    }

    /// Reads the optional `model` sub-table of a controller (default (2.2)).
    pub fn read(r: &mut ParamReader<'_>) -> Result<Self, ConfigError> {
        let path = r.path("model");
        let model = match r.raw(&MODEL_SPEC) {
            None => Self::thesis(),
            Some(Value::Table(t)) => {
                let mut m = Self {
                    a: Vec::new(),
                    b: Vec::new(),
                };
                for (k, v) in t {
                    let dst = match k.as_str() {
                        "a" => &mut m.a,
                        "b" => &mut m.b,
                        _ => {
                            return Err(ConfigError::UnknownKey {
                                path: format!("{path}.{k}"),
                                expected: "a, b".into(),
                            });
                        }
                    };
                    let Value::List(l) = v else {
                        return Err(ConfigError::WrongType {
                            path: format!("{path}.{k}"),
                            expected: "an array of numbers",
                        });
                    };
                    for (i, x) in l.iter().enumerate() {
                        dst.push(x.as_f64().ok_or_else(|| ConfigError::WrongType {
                            path: format!("{path}.{k}[{i}]"),
                            expected: "a number",
                        })?);
                    }
                }
                if m.a.is_empty() && m.b.is_empty() {
                    return Err(ConfigError::Missing {
                        path: format!("{path}.a"),
                    });
                }
                m
            }
            Some(_) => {
                return Err(ConfigError::WrongType {
                    path,
                    expected: "a table with a = [..] and b = [..]",
                });
            }
        };
        model.validate(&path)?;
        Ok(model)
    }
}

/// The disturbance estimator (2.16)–(2.17): the nominal model in fixed
/// arrays with the plant's past, giving the one-step-delayed estimate p̂_k.
/// (It is not the nominal stage, `stage::Preset::Nominal`.) Every model-based
/// law owns one and calls [`DisturbanceEstimator::update`] once at the start
/// of each sample.
#[derive(Clone, Debug)]
pub struct DisturbanceEstimator {
    /// `a1..an` in `a[0..n]`.
    pub a: [f64; MAX_ORDER],
    /// `b1..bm` in `b[0..m]`.
    pub b: [f64; MAX_ORDER],
    /// n.
    pub n: usize,
    /// m.
    pub m: usize,
    /// `y[i] = y_{k−i}`, i = 0..n.
    y: [f64; MAX_ORDER + 1],
    /// `u[i] = u_{k−1−i}`, the applied (clamped) inputs, i = 0..m.
    u: [f64; MAX_ORDER + 1],
    /// p_{k−1} (2.17).
    p1: f64,
    /// p_{k−2}.
    p2: f64,
}

impl DisturbanceEstimator {
    /// An estimator at rest (all past outputs and inputs zero: the stage
    /// starts at rest, y = 0, u = 0). The model must have been validated.
    pub fn new(model: &ArxModel) -> Self {
        let mut a = [0.0; MAX_ORDER];
        let mut b = [0.0; MAX_ORDER];
        let n = model.n().min(MAX_ORDER);
        let m = model.m().min(MAX_ORDER);
        a[..n].copy_from_slice(&model.a[..n]);
        b[..m].copy_from_slice(&model.b[..m]);
        Self {
            a,
            b,
            n,
            m,
            y: [0.0; MAX_ORDER + 1],
            u: [0.0; MAX_ORDER + 1],
            p1: 0.0,
            p2: 0.0,
        }
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.y = [0.0; MAX_ORDER + 1];
        self.u = [0.0; MAX_ORDER + 1];
        self.p1 = 0.0;
        self.p2 = 0.0;
    }

    /// Takes in sample k: the measured `y_k` and the input `u_{k−1}` that was
    /// really applied (after the actuator clamp). Shifts the histories and
    /// computes `p_{k−1} = y_k + Σ a_i y_{k−i} − Σ b_j u_{k−j}` (2.17).
    #[inline]
    pub fn update(&mut self, y_k: f64, u_prev: f64) {
        self.y.copy_within(0..MAX_ORDER, 1);
        self.y[0] = y_k;
        self.u.copy_within(0..MAX_ORDER, 1);
        self.u[0] = u_prev;
        let mut p = y_k;
        for i in 0..self.n {
            p += self.a[i] * self.y[i + 1];
        }
        for j in 0..self.m {
            p -= self.b[j] * self.u[j];
        }
        self.p2 = self.p1;
        self.p1 = p;
    }

    /// The estimate `p̂_k = 2 p_{k−1} − p_{k−2}` (2.16), whose error is
    /// O(Ts²) under Assumption 2.1 (2.18).
    #[inline]
    pub fn p_hat(&self) -> f64 {
        2.0 * self.p1 - self.p2
    }

    /// p_{k−1} (2.17), the last reconstructed disturbance.
    #[inline]
    pub fn p_prev(&self) -> f64 {
        self.p1
    }

    /// The known part of the one-step prediction of (2.19) without the
    /// current input: `Σ_{i=1}^{n} a_i y_{k−i+1} − Σ_{j=2}^{m} b_j u_{k−j+1}`.
    /// With it, `e_{k+1} = y_{d,k+1} + known() − b1 u_k − p̂_k − p̃_k`.
    #[inline]
    pub fn known(&self) -> f64 {
        let mut s = 0.0;
        for i in 0..self.n {
            s += self.a[i] * self.y[i];
        }
        for j in 1..self.m {
            s -= self.b[j] * self.u[j - 1];
        }
        s
    }

    /// `y_{k−i}`, i ≤ [`MAX_ORDER`].
    #[inline]
    pub fn y(&self, i: usize) -> f64 {
        self.y[i]
    }

    /// `u_{k−1−i}` (applied), i ≤ [`MAX_ORDER`].
    #[inline]
    pub fn u(&self, i: usize) -> f64 {
        self.u[i]
    }

    /// b1.
    #[inline]
    pub fn b1(&self) -> f64 {
        self.b[0]
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// On the nominal plant with a constant disturbance p, the estimate (2.16) is exact
    /// once two samples have passed.
    #[test]
    fn estimate_exact_for_constant_disturbance() {
        let model = ArxModel::thesis();
        let mut est = DisturbanceEstimator::new(&model);
        let (a, b) = (&model.a, &model.b);
        let p = 0.7;
        let (mut y0, mut y1, mut u0, mut u1) = (0.0, 0.0, 0.0, 0.0); // y_k, y_{k-1}, u_{k-1}, u_{k-2}
        for k in 0..50 {
            est.update(y0, u0);
            if k >= 3 {
                assert!(
                    (est.p_hat() - p).abs() < 1e-12,
                    "k={k} p_hat={}",
                    est.p_hat()
                );
            }
            let u = libm::sin(k as f64 * 0.3);
            let y_next = -a[0] * y0 - a[1] * y1 + b[0] * u + b[1] * u0 + p;
            y1 = y0;
            y0 = y_next;
            u1 = u0;
            u0 = u;
        }
        let _ = u1;
    }

    /// The static gain of (2.2) is 0.4646 µm/V (THESIS-NOTES).
    #[test]
    fn thesis_static_gain() {
        assert!((ArxModel::thesis().static_gain() - 0.4646).abs() < 1e-4);
    }

    /// b1 = 0 is refused with the equation that divides by it.
    #[test]
    fn zero_b1_refused() {
        let m = ArxModel {
            a: alloc::vec![0.1],
            b: alloc::vec![0.0],
        };
        let e = m.validate("controller.model").unwrap_err();
        assert_eq!(e.path(), "controller.model.b[0]");
    }
}
