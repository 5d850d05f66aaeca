//! DSMC: the discrete sliding mode controller of Sec. 3.3, (3.1)–(3.10),
//! with the one-step-delayed disturbance estimate (2.16)–(2.17).

use alloc::boxed::Box;

use super::linear::{Form, Linear, LinearContext};
use super::signals::SignalSpec;
use super::theorems::dsmc_bounds;
use super::{BuildContext, Controller, LawInfo, Sample, sign};
use crate::arx::{ArxModel, DisturbanceEstimator, MODEL_SPEC};
use crate::error::ConfigError;
use crate::params::{Bound, ParamReader, ParamSpec};
use crate::poly::Poly;

const LAMBDA: ParamSpec = ParamSpec::real(
    "lambda",
    "λ",
    0.1,
    Bound::Open(0.0),
    Bound::Open(1.0),
    "",
    "(3.1)",
    "pole of the error on the sliding surface S = 0: e_{k+1} = λ e_k",
);
const K_SW: ParamSpec = ParamSpec::real(
    "k_sw",
    "K_sw",
    0.02,
    Bound::Closed(0.0),
    Bound::None,
    "µm",
    "(3.7)–(3.8)",
    "switching gain K_sw = γ + ε: covers a disturbance-estimate error |p̃| ≤ ε",
);

/// This law's own meaning of the signal `s`: its sliding variable (3.1).
const SLIDING: SignalSpec = SignalSpec::panel(
    "s",
    "S_k",
    "µm",
    "(3.1)",
    "the sliding variable of DSMC, S_k = e_k − λ e_{k−1}",
);

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "dsmc",
    title: "DSMC",
    equations: "(3.1)–(3.10)",
    params: &[LAMBDA, K_SW, MODEL_SPEC],
    signals: &["s", "p_hat", "u_sw"],
    signal_specs: &[SLIDING],
    build,
    linear,
};

fn build(
    r: &mut ParamReader<'_>,
    d: &mut BuildContext<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    let lambda = r.real(&LAMBDA)?;
    let k_sw = r.real(&K_SW)?;
    let model = ArxModel::read(r)?;
    Ok(Box::new(Dsmc::new(&model, lambda, k_sw, d.u_min, d.u_max)))
}

/// DSMC's linear part (K_sw = 0): the one-step inversion with `N/D = −λ`
/// (3.10), whose error obeys (3.19); the switching term keeps |S| in the
/// band of Theorem 3.1 (3.11)–(3.12), whose numbers come with it.
fn linear(r: &mut ParamReader<'_>, cx: &LinearContext<'_>) -> Result<Linear, ConfigError> {
    let lambda = r.real(&LAMBDA)?;
    let k_sw = r.real(&K_SW)?;
    let inversion = Form::Inversion {
        n: Poly::constant(-lambda),
        d: Poly::constant(1.0),
    };
    let mut l = Linear::new("(3.10) with K_sw = 0", inversion)
        .with_recursion("(3.19): e_{k+1} = λ e_k + S_{k+1}", alloc::vec![lambda])
        .with_note(
            "dsmc: the closed loop is the linear part (K_sw = 0); the switching term keeps |S| \
             in the band (3.11) instead",
        );
    l.dsmc = Some(dsmc_bounds(lambda, k_sw, cx.epsilon_um));
    Ok(l)
}

/// The last line of defence of every sliding-mode law here: a non-finite
/// value (only reachable through absurd inputs such as |y| ≈ 1e308 or a
/// model with b1 ≈ 1e-300) holds the last applied input; anything else is
/// clamped to the actuator range the runner clamps to anyway.
#[inline]
pub(crate) fn finite_u(u: f64, u_prev: f64, lo: f64, hi: f64) -> f64 {
    if u.is_nan() {
        if u_prev.is_finite() {
            u_prev.clamp(lo, hi)
        } else {
            lo.max(0.0).min(hi)
        }
    } else {
        u.clamp(lo, hi)
    }
}

/// True when every input of the sample is a finite number (the runner
/// guarantees it; a law used directly may not get it).
#[inline]
pub(crate) fn sample_finite(s: &Sample<'_>) -> bool {
    s.y.is_finite() && s.u_prev.is_finite() && s.y_d[0].is_finite() && s.y_d_ahead(1).is_finite()
}

/// DSMC (3.10): sliding variable `S_k = e_k − λ e_{k−1}` (3.1) and
/// `u_k = (1/b1)[−λ e_k + y_{d,k+1} + Σ a_i y_{k−i+1} − Σ_{j≥2} b_j u_{k−j+1} − p̂_k + K_sw sign(S_k)]`.
///
/// On the nominal plant this gives `S_{k+1} = −p̃_k − K_sw sign(S_k)` (3.13):
/// S reaches the band |S| < 2ε + γ (3.11) in one step, and e its ultimate
/// bound (2ε + γ)/(1 − λ) (3.12) (Theorem 3.1).
#[derive(Clone, Debug)]
pub struct Dsmc {
    est: DisturbanceEstimator,
    lambda: f64,
    k_sw: f64,
    /// 1/b1, computed once: a multiplication per step instead of a division.
    inv_b1: f64,
    lo: f64,
    hi: f64,
    /// e_{k−1}; `None` before the first sample.
    e1: Option<f64>,
    sig: [f64; 3],
}

impl Dsmc {
    /// A DSMC at rest on `model` (validated), with λ ∈ (0, 1), K_sw ≥ 0 and
    /// the actuator range `[lo, hi]`.
    pub fn new(model: &ArxModel, lambda: f64, k_sw: f64, lo: f64, hi: f64) -> Self {
        let est = DisturbanceEstimator::new(model);
        Self {
            inv_b1: 1.0 / est.b1(),
            est,
            lambda,
            k_sw,
            lo,
            hi,
            e1: None,
            sig: [0.0; 3],
        }
    }
}

impl Controller for Dsmc {
    fn step(&mut self, s: &Sample<'_>) -> f64 {
        if !sample_finite(s) {
            return finite_u(f64::NAN, s.u_prev, self.lo, self.hi);
        }
        // Disturbance estimate (2.16)–(2.17): p_{k−1} is reconstructed from
        // y_k and the input really applied, p̂_k = 2p_{k−1} − p_{k−2}.
        self.est.update(s.y, s.u_prev);
        let p_hat = self.est.p_hat();
        let e = s.e();
        // (3.1). There is no e_{−1}: the first sample takes e_{−1} = e_0, so
        // S_0 = (1 − λ) e_0 has the sign of the initial error (the thesis is
        // silent; only the sign of S_0 matters, through (3.7)).
        let e1 = self.e1.unwrap_or(e);
        let sv = e - self.lambda * e1;
        self.e1 = Some(e);
        // Switching term (3.7); sign as in (3.9) (0 at S = 0).
        let sw = self.k_sw * sign(sv);
        // (3.10): the equivalent control (3.5) that puts S_{k+1} = 0 on the
        // model with the estimated disturbance, plus the switching term.
        let u = (-self.lambda * e + s.y_d_ahead(1) + self.est.known() - p_hat + sw) * self.inv_b1;
        self.sig = [sv, p_hat, sw * self.inv_b1];
        finite_u(u, s.u_prev, self.lo, self.hi)
    }

    fn signals(&self) -> &[f64] {
        &self.sig
    }

    /// λ and K_sw change in place: (3.10) holds no state that depends on
    /// them (the disturbance estimate and e_{k−1} are kept).
    fn set_param(&mut self, name: &str, value: f64) -> bool {
        match name {
            "lambda" => self.lambda = value,
            "k_sw" => self.k_sw = value,
            _ => return false,
        }
        true
    }

    fn reset(&mut self) {
        self.est.reset();
        self.e1 = None;
        self.sig = [0.0; 3];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs the law on the nominal plant (2.2) with disturbance `p(k)`; returns (e, S).
    fn run(
        c: &mut dyn Controller,
        yd: impl Fn(usize) -> f64,
        p: impl Fn(usize) -> f64,
        n: usize,
    ) -> (alloc::vec::Vec<f64>, alloc::vec::Vec<f64>) {
        let m = ArxModel::thesis();
        let (mut y0, mut y1, mut u0) = (0.0, 0.0, 0.0);
        let mut es = alloc::vec::Vec::new();
        let mut ss = alloc::vec::Vec::new();
        for k in 0..n {
            let ydv = [yd(k), yd(k + 1)];
            let u = c.step(&Sample {
                k,
                y: y0,
                u_prev: u0,
                y_d: &ydv,
            });
            es.push(ydv[0] - y0);
            ss.push(c.signals()[0]);
            let y = -m.a[0] * y0 - m.a[1] * y1 + m.b[0] * u + m.b[1] * u0 + p(k);
            y1 = y0;
            y0 = y;
            u0 = u;
        }
        (es, ss)
    }

    /// With K_sw = 0 and no disturbance, the error decays exactly as λ^k
    /// after the first step (S_{k+1} = 0 by (3.13) with p̃ = 0).
    #[test]
    fn error_decays_with_lambda() {
        let mut c = Dsmc::new(&ArxModel::thesis(), 0.5, 0.0, -100.0, 100.0);
        let (e, s) = run(&mut c, |_| 4.0, |_| 0.0, 20);
        for k in 1..19 {
            assert!((e[k + 1] - 0.5 * e[k]).abs() < 1e-9, "k={k}");
            assert!(s[k + 1].abs() < 1e-9);
        }
    }

    /// A constant disturbance is rejected: the estimate (2.16) is exact after
    /// two samples, so the error returns to λ^k decay (3.19).
    #[test]
    fn constant_disturbance_rejected() {
        let mut c = Dsmc::new(&ArxModel::thesis(), 0.2, 0.0, -100.0, 100.0);
        let (e, _) = run(&mut c, |_| 3.0, |k| if k >= 30 { 1.0 } else { 0.0 }, 80);
        assert!(e[79].abs() < 1e-9, "{}", e[79]);
    }

    /// Absurd measurements never give a non-finite input, and the law recovers.
    #[test]
    fn finite_for_huge_inputs() {
        let mut c = Dsmc::new(&ArxModel::thesis(), 0.1, 0.02, 0.0, 65.0);
        let yd = [5.0, 5.0];
        for (k, y) in [1e300, -1e308, f64::MAX, f64::NAN, f64::INFINITY, 0.0, 1.0]
            .into_iter()
            .enumerate()
        {
            let u = c.step(&Sample {
                k,
                y,
                u_prev: 1.0,
                y_d: &yd,
            });
            assert!(u.is_finite() && (0.0..=65.0).contains(&u), "y={y} u={u}");
        }
    }
}
