//! DISMC: the chattering-free discrete integral sliding mode controller of
//! Sec. 3.4, (3.23)–(3.28), with the one-step-delayed disturbance estimate
//! (2.16)–(2.17).

use alloc::boxed::Box;

use super::dsmc::{finite_u, sample_finite};
use super::linear::{Form, Linear, LinearContext};
use super::signals::SignalSpec;
use super::{BuildContext, Controller, LawInfo, Sample};
use crate::arx::{ArxModel, DisturbanceEstimator, MODEL_SPEC};
use crate::error::ConfigError;
use crate::params::{Bound, ParamReader, ParamSpec};
use crate::poly::Poly;

const KI: ParamSpec = ParamSpec::real(
    "ki",
    "K_I",
    1000.0,
    Bound::Open(0.0),
    Bound::None,
    "1/s",
    "(3.24)",
    "integral gain of ε_k = ε_{k−1} + K_I Ts e_k; error pole 1/(1 + K_I Ts) (3.46)",
);
const CHI: ParamSpec = ParamSpec::real(
    "chi",
    "χ",
    0.9,
    Bound::Open(0.0),
    Bound::Open(1.0),
    "",
    "(3.27)",
    "reaching law S_{k+1} = χ S_k; the second pole of (3.46)",
);

/// This law's own meaning of the signal `s`: its sliding variable (3.23).
const SLIDING: SignalSpec = SignalSpec::panel(
    "s",
    "S_k",
    "µm",
    "(3.23)",
    "the integral sliding variable of DISMC, S_k = e_k + ε_k",
);

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "dismc",
    title: "DISMC",
    equations: "(3.23)–(3.28)",
    params: &[KI, CHI, MODEL_SPEC],
    signals: &["s", "epsilon", "p_hat"],
    signal_specs: &[SLIDING],
    build,
    linear,
};

fn build(
    r: &mut ParamReader<'_>,
    d: &mut BuildContext<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    let ki = r.real(&KI)?;
    let chi = r.real(&CHI)?;
    let model = ArxModel::read(r)?;
    Ok(Box::new(Dismc::new(
        &model, ki, chi, d.ts, d.u_min, d.u_max,
    )))
}

/// DISMC's linear form (3.28): the one-step inversion with
/// `G = −[e − (1 − χ)(e + ε)]/(1 + K_I Ts)`, `ε = K_I Ts e/(1 − q)`, i.e.
/// `D = (1 + K_I Ts)(1 − q)`, `N = −[χ(1 − q) − (1 − χ) K_I Ts]`; its error
/// obeys (3.46) with the poles of [`poles`].
fn linear(r: &mut ParamReader<'_>, cx: &LinearContext<'_>) -> Result<Linear, ConfigError> {
    let ki = r.real(&KI)?;
    let chi = r.real(&CHI)?;
    let ts = cx.ts;
    let kt = ki * ts;
    let d = Poly::delta().scale(1.0 + kt);
    let n = Poly::delta()
        .scale(chi)
        .sub(&Poly::constant((1.0 - chi) * kt))
        .scale(-1.0);
    let [p1, p2] = poles(ki, chi, ts);
    // (z − p1)(z − p2): e_{k+1} = (p1 + p2) e_k − p1 p2 e_{k−1}.
    Ok(Linear::new("(3.28)", Form::Inversion { n, d })
        .with_recursion("(3.46)", alloc::vec![p1 + p2, -p1 * p2]))
}

/// The two closed-loop poles of DISMC on the nominal plant, from the state
/// equation (3.46) of `[e_k, S_k]`: `[1/(1 + K_I Ts), χ]`.
///
/// (3.46) prints the state vector's second entry as χ_k; it is S_k (the
/// matrix is upper triangular with the second row `[0, χ]` from (3.31)).
pub fn poles(ki: f64, chi: f64, ts: f64) -> [f64; 2] {
    [1.0 / (1.0 + ki * ts), chi]
}

/// A bound on the integral ε far beyond any physical error (the stages here
/// travel 30 µm): it never acts on a real run and only keeps the state finite
/// when the law is fed absurd errors.
const EPS_LIMIT_UM: f64 = 1.0e9;

/// DISMC (3.28): `S_k = e_k + ε_k` (3.23), `ε_k = ε_{k−1} + K_I Ts e_k` (3.24),
/// reaching law `S_{k+1} = χ S_k` (3.27), solved for u with p̃ neglected:
/// `u_k = (1/b1)[y_{d,k+1} + Σ a_i y_{k−i+1} − Σ_{j≥2} b_j u_{k−j+1} − p̂_k] − [e_k − (1 − χ) S_k] / (b1 (1 + K_I Ts))`.
///
/// No switching term: on the nominal plant the error obeys (3.38) and S
/// (3.31), the triangular system (3.46) with poles [`poles`].
#[derive(Clone, Debug)]
pub struct Dismc {
    est: DisturbanceEstimator,
    /// K_I Ts.
    kits: f64,
    chi: f64,
    /// 1/b1 and 1/(b1 (1 + K_I Ts)), computed once.
    inv_b1: f64,
    inv_b1k: f64,
    lo: f64,
    hi: f64,
    /// ε_{k−1}.
    eps: f64,
    sig: [f64; 3],
}

impl Dismc {
    /// A DISMC at rest (ε_{−1} = 0) on `model` (validated), with K_I > 0,
    /// χ ∈ (0, 1), sample time `ts` and the actuator range `[lo, hi]`.
    pub fn new(model: &ArxModel, ki: f64, chi: f64, ts: f64, lo: f64, hi: f64) -> Self {
        let est = DisturbanceEstimator::new(model);
        let kits = ki * ts;
        Self {
            inv_b1: 1.0 / est.b1(),
            inv_b1k: 1.0 / (est.b1() * (1.0 + kits)),
            est,
            kits,
            chi,
            lo,
            hi,
            eps: 0.0,
            sig: [0.0; 3],
        }
    }
}

impl Controller for Dismc {
    fn step(&mut self, s: &Sample<'_>) -> f64 {
        if !sample_finite(s) {
            return finite_u(f64::NAN, s.u_prev, self.lo, self.hi);
        }
        // Disturbance estimate (2.16)–(2.17) from the input really applied.
        self.est.update(s.y, s.u_prev);
        let p_hat = self.est.p_hat();
        let e = s.e();
        // (3.24), kept finite by a bound that no physical error reaches.
        self.eps = (self.eps + self.kits * e).clamp(-EPS_LIMIT_UM, EPS_LIMIT_UM);
        // (3.23).
        let sv = e + self.eps;
        // (3.28): the model inversion to y_{d,k+1} (with p̂_k), minus the
        // correction that makes S_{k+1} = χ S_k (3.27) through (3.26).
        let u = (s.y_d_ahead(1) + self.est.known() - p_hat) * self.inv_b1
            - (e - (1.0 - self.chi) * sv) * self.inv_b1k;
        self.sig = [sv, self.eps, p_hat];
        finite_u(u, s.u_prev, self.lo, self.hi)
    }

    fn signals(&self) -> &[f64] {
        &self.sig
    }

    fn reset(&mut self) {
        self.est.reset();
        self.eps = 0.0;
        self.sig = [0.0; 3];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On the nominal plant (2.2) without disturbance, `[e_k, S_k]` follows the
    /// state equation (3.46) exactly: S_{k+1} = χ S_k and
    /// e_{k+1} = (e_k − (1 − χ) S_k)/(1 + K_I Ts).
    #[test]
    fn follows_state_equation() {
        let m = ArxModel::thesis();
        let (ki, chi, ts) = (1000.0, 0.8, 0.0005);
        let mut c = Dismc::new(&m, ki, chi, ts, -100.0, 100.0);
        let [p1, p2] = poles(ki, chi, ts);
        let (mut y0, mut y1, mut u0) = (0.0, 0.0, 0.0);
        let mut prev: Option<(f64, f64)> = None;
        for k in 0..40 {
            let yd = [5.0, 5.0];
            let u = c.step(&Sample {
                k,
                y: y0,
                u_prev: u0,
                y_d: &yd,
            });
            let (e, sv) = (5.0 - y0, c.signals()[0]);
            if let Some((ep, sp)) = prev {
                assert!((sv - p2 * sp).abs() < 1e-9, "k={k}");
                assert!((e - p1 * (ep - (1.0 - chi) * sp)).abs() < 1e-9, "k={k}");
            }
            prev = Some((e, sv));
            let y = -m.a[0] * y0 - m.a[1] * y1 + m.b[0] * u + m.b[1] * u0;
            y1 = y0;
            y0 = y;
            u0 = u;
        }
    }

    /// The poles of (3.46) lie in (0, 1) for every K_I > 0 and χ ∈ (0, 1).
    #[test]
    fn poles_stable() {
        for ki in [1e-3, 1.0, 1e3, 1e9] {
            let [a, b] = poles(ki, 0.5, 0.0005);
            assert!(a > 0.0 && a < 1.0 && b == 0.5);
        }
    }

    /// Absurd measurements never give a non-finite input; the integral stays finite.
    #[test]
    fn finite_for_huge_inputs() {
        let mut c = Dismc::new(&ArxModel::thesis(), 1e300, 0.9, 0.0005, 0.0, 65.0);
        let yd = [5.0, 5.0];
        for k in 0..20 {
            let y = if k % 2 == 0 { 1e300 } else { -f64::MAX };
            let u = c.step(&Sample {
                k,
                y,
                u_prev: 1.0,
                y_d: &yd,
            });
            assert!(u.is_finite() && (0.0..=65.0).contains(&u), "u={u}");
            assert!(c.signals()[..2].iter().all(|x| x.is_finite()));
        }
    }
}
