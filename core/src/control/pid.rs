//! The thesis's discrete-time PID, incremental form (3.109), optionally with
//! the inverse Prandtl-Ishlinskii feedforward of Fig. 1.10.
//!
//! # Feedback with inverse feedforward (Fig. 1.10, Sec. 1.3.2.1)
//! With `feedforward = "inverse-pi"` an inverse PI compensator sits between
//! the PID and the plant: the PID's output is read as the desired *effective*
//! voltage h_d (the hysteresis output of the stage model, normalised to the
//! actuator range, see `stage::hysteresis`), and the law returns the actuator
//! voltage `u_k = H⁻¹[h_d,k]` (Krejčí-Kuhnen analytic inverse). If the inverse
//! is exact, the cascade inverse → hysteresis is the identity and the PID sees
//! a linear plant; otherwise the residual is the model error the feedback must
//! remove, which is why the scheme is "very sensitive to the modelling error"
//! (Sec. 1.3.2.1).
//! - The inverse is built on the default PI model of the `ps1h80` stage
//!   (`PiParams::default()`) on `[0, v_max]`, `v_max = BuildContext::u_max` (the
//!   stage's actuator range, as the stage's hysteresis uses). It matches a
//!   stage with default `[stage.prandtl_ishlinskii]` parameters; a stage with
//!   other hysteresis parameters or another model is a model error.
//! - `feedforward_model` scales the inverse's model loop width
//!   (`loop_width` = 0.12·factor): 1 is the stage's own model, 0 no
//!   compensation at all (H⁻¹ = identity), 0.5 half the hysteresis, 1.5 50 %
//!   too much: the lab's handle on model error.
//! - The incremental form then accumulates on the PID's own previous h_d (not
//!   on the applied u, which is in actuator volts), clamped to the actuator
//!   range `[u_min, u_max]` (the effective voltage has the same range): the
//!   anti-windup of the plain form, carried over.

use alloc::boxed::Box;
use alloc::format;

use super::linear::{Form, Linear, LinearContext};
use super::{BuildContext, Controller, LawInfo, Sample};
use crate::error::ConfigError;
use crate::params::{Bound, ParamKind, ParamReader, ParamSpec};
use crate::poly::Poly;
use crate::stage::hysteresis::{InversePi, PiParams};

const KP: ParamSpec = ParamSpec::real(
    "kp",
    "K_P",
    0.1,
    Bound::Closed(0.0),
    Bound::None,
    "V/µm",
    "(3.109)",
    "proportional gain, on e_k − e_{k−1}",
);
const KI: ParamSpec = ParamSpec::real(
    "ki",
    "K_I",
    0.75,
    Bound::Closed(0.0),
    Bound::None,
    "V/µm",
    "(3.109)",
    "integral gain per sample, on e_{k−1}",
);
const KD: ParamSpec = ParamSpec::real(
    "kd",
    "K_D",
    1.0,
    Bound::Closed(0.0),
    Bound::None,
    "V/µm",
    "(3.109)",
    "derivative gain, on e_k − 2e_{k−1} + e_{k−2}",
);

const FEEDFORWARD: ParamSpec = ParamSpec {
    name: "feedforward",
    symbol: "H⁻¹",
    kind: ParamKind::Choice {
        default: "none",
        options: &["none", "inverse-pi"],
    },
    unit: "",
    equation: "Fig. 1.10",
    doc: "inverse Prandtl-Ishlinskii compensator ahead of the plant (PID output = desired effective voltage)",
};
const FEEDFORWARD_MODEL: ParamSpec = ParamSpec::real(
    "feedforward_model",
    "",
    1.0,
    Bound::Closed(0.0),
    Bound::Closed(2.0),
    "",
    "(1.5)",
    "inverse-pi only: the inverse's hysteresis (loop width) relative to the stage's model; 1 = exact",
);

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "pid",
    title: "PID (incremental)",
    equations: "(3.109), Fig. 1.10",
    params: &[KP, KI, KD, FEEDFORWARD, FEEDFORWARD_MODEL],
    signals: &["p_term", "i_term", "d_term"],
    signal_specs: &[],
    build,
    linear,
};

fn build(
    r: &mut ParamReader<'_>,
    d: &mut BuildContext<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    let pid = Pid::new(r.real(&KP)?, r.real(&KI)?, r.real(&KD)?);
    let ff = r.choice(&FEEDFORWARD)?;
    let factor = r.real(&FEEDFORWARD_MODEL)?;
    if ff == 0 {
        if r.raw(&FEEDFORWARD_MODEL).is_some() {
            return Err(ConfigError::invalid(
                "controller.feedforward_model",
                "only used with feedforward = \"inverse-pi\" (Fig. 1.10)",
            ));
        }
        return Ok(Box::new(pid));
    }
    Ok(Box::new(pid.with_inverse_pi(factor, d.u_min, d.u_max)?))
}

/// The PID's linear form (3.109): `R = 1 − q`,
/// `S = T = C(q) = (K_P + K_D) + (K_I − K_P − 2K_D) q + K_D q²`. The inverse
/// Prandtl-Ishlinskii feedforward (Fig. 1.10) is nonlinear and left out.
fn linear(r: &mut ParamReader<'_>, _: &LinearContext<'_>) -> Result<Linear, ConfigError> {
    let (kp, ki, kd) = (r.real(&KP)?, r.real(&KI)?, r.real(&KD)?);
    let c = Poly::new(&[kp + kd, ki - kp - 2.0 * kd, kd]);
    let rst = Form::Rst {
        r: Poly::delta(),
        s: c.clone(),
        t: c,
    };
    let l = Linear::new("(3.109): (1 − q) u = C(q) e", rst);
    if r.choice(&FEEDFORWARD)? == 0 {
        return Ok(l);
    }
    Ok(l.with_note(
        "pid: the inverse Prandtl-Ishlinskii feedforward (Fig. 1.10) is nonlinear; the \
         closed loop is the PID (3.109) alone on the nominal (linear) model",
    ))
}

/// `u_k = u_{k−1} + K_P(e_k − e_{k−1}) + K_I e_{k−1} + K_D(e_k − 2e_{k−1} + e_{k−2})` (3.109).
#[derive(Clone, Debug)]
pub struct Pid {
    kp: f64,
    ki: f64,
    kd: f64,
    e1: f64,
    e2: f64,
    sig: [f64; 3],
    /// The inverse feedforward of Fig. 1.10, if any (module doc).
    ff: Option<Feedforward>,
}

/// The inverse PI compensator and the PID's own output h_d before it.
#[derive(Clone, Debug)]
struct Feedforward {
    inv: InversePi,
    h_prev: f64,
    lo: f64,
    hi: f64,
}

impl Pid {
    /// A PID at rest with gains K_P, K_I, K_D.
    pub fn new(kp: f64, ki: f64, kd: f64) -> Self {
        Self {
            kp,
            ki,
            kd,
            e1: 0.0,
            e2: 0.0,
            sig: [0.0; 3],
            ff: None,
        }
    }

    /// The PID with the inverse Prandtl-Ishlinskii compensator of Fig. 1.10
    /// ahead of the plant (module doc): the inverse of the default PI model on
    /// `[0, u_max]` with its loop width scaled by `model_factor` (1 = exact).
    pub fn with_inverse_pi(
        mut self,
        model_factor: f64,
        u_min: f64,
        u_max: f64,
    ) -> Result<Self, ConfigError> {
        if !(model_factor.is_finite() && model_factor >= 0.0) {
            return Err(ConfigError::OutOfRange {
                path: "controller.feedforward_model".into(),
                value: model_factor,
                range: "[0, 2]".into(),
                equation: "(1.5)",
            });
        }
        let mut params = PiParams::default();
        params.loop_width *= model_factor;
        let inv = InversePi::new_at(&params, u_max, "controller.feedforward_model").map_err(|e| {
            ConfigError::invalid(
                "controller.feedforward_model",
                format!("no inverse PI model for this value and the actuator range [{u_min}, {u_max}] V: {e}"),
            )
        })?;
        self.ff = Some(Feedforward {
            inv,
            h_prev: 0.0,
            lo: u_min,
            hi: u_max,
        });
        Ok(self)
    }
}

impl Controller for Pid {
    #[inline(always)]
    fn step(&mut self, s: &Sample<'_>) -> f64 {
        let e = s.e();
        let p = self.kp * (e - self.e1);
        let i = self.ki * self.e1;
        let d = self.kd * (e - 2.0 * self.e1 + self.e2);
        self.e2 = self.e1;
        self.e1 = e;
        self.sig = [p, i, d];
        match &mut self.ff {
            // Anti-windup for free: the increment is added to the input really
            // applied (after the clamp), not to the law's own unclamped output, so
            // the integral cannot wind up past the actuator range.
            None => s.u_prev + p + i + d,
            // Fig. 1.10: the PID's output is the desired effective voltage,
            // accumulated on its own clamped previous value; the inverse turns
            // it into the actuator voltage.
            Some(f) => {
                let h = (f.h_prev + p + i + d).clamp(f.lo, f.hi);
                let h = if h.is_finite() { h } else { f.h_prev };
                f.h_prev = h;
                f.inv.update(h)
            }
        }
    }

    #[inline]
    fn signals(&self) -> &[f64] {
        &self.sig
    }

    fn concrete(&mut self) -> Option<super::ConcreteLaw<'_>> {
        Some(super::ConcreteLaw::Pid(self))
    }

    /// K_P, K_I and K_D change in place: (3.109) is incremental, so the
    /// next increment uses the new gains on the kept e_{k−1}, e_{k−2} and the
    /// applied u_{k−1}, and the output moves on without a jump (bumpless).
    fn set_param(&mut self, name: &str, value: f64) -> bool {
        match name {
            "kp" => self.kp = value,
            "ki" => self.ki = value,
            "kd" => self.kd = value,
            _ => return false,
        }
        true
    }

    fn reset(&mut self) {
        self.e1 = 0.0;
        self.e2 = 0.0;
        self.sig = [0.0; 3];
        if let Some(f) = &mut self.ff {
            f.inv.reset();
            f.h_prev = 0.0;
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// With a constant error the output ramps by K_I·e each sample after the first (3.109).
    #[test]
    fn integral_ramp() {
        let mut c = Pid::new(0.1, 0.5, 0.0);
        let yd = [1.0, 1.0];
        let mut u = 0.0;
        let mut us = [0.0; 4];
        for (k, out) in us.iter_mut().enumerate() {
            u = c.step(&Sample {
                k,
                y: 0.0,
                u_prev: u,
                y_d: &yd,
            });
            *out = u;
        }
        assert!((us[0] - 0.1).abs() < 1e-12); // kp·(1 − 0)
        assert!((us[1] - 0.6).abs() < 1e-12); // + ki·1
        assert!((us[2] - 1.1).abs() < 1e-12);
    }

    /// With feedforward_model = 0 the inverse is the identity (no hysteresis to
    /// undo), so the law is the plain PID accumulated on its own output.
    #[test]
    fn zero_model_inverse_is_plain_pid() {
        let mut a = Pid::new(0.1, 0.5, 0.2);
        let mut b = Pid::new(0.1, 0.5, 0.2)
            .with_inverse_pi(0.0, 0.0, 65.0)
            .unwrap();
        let (mut ua, mut ub) = (0.0, 0.0);
        for k in 0..50 {
            let yd = [3.0 + libm::sin(0.2 * k as f64), 0.0];
            let y = 0.5 * libm::sin(0.1 * k as f64);
            // The runner clamps to the actuator range.
            ua = a
                .step(&Sample {
                    k,
                    y,
                    u_prev: ua,
                    y_d: &yd,
                })
                .clamp(0.0, 65.0);
            ub = b
                .step(&Sample {
                    k,
                    y,
                    u_prev: ub,
                    y_d: &yd,
                })
                .clamp(0.0, 65.0);
            assert!((ua - ub).abs() < 1e-9, "k={k}: {ua} vs {ub}");
        }
    }

    /// The exact inverse followed by the stage's PI model is the identity (Fig. 1.10).
    #[test]
    fn exact_inverse_cancels_hysteresis() {
        use crate::stage::hysteresis::PrandtlIshlinskii;
        let mut c = Pid::new(0.0, 0.2, 0.0)
            .with_inverse_pi(1.0, 0.0, 65.0)
            .unwrap();
        let mut h = PrandtlIshlinskii::new(&PiParams::default(), 65.0).unwrap();
        let mut u = 0.0;
        let mut acc = 0.0;
        for k in 0..200 {
            let yd = [10.0 * libm::sin(0.05 * k as f64), 0.0];
            u = c.step(&Sample {
                k,
                y: 0.0,
                u_prev: u,
                y_d: &yd,
            });
            // The PID's own accumulated output h_d (clamped to the range).
            acc = (acc
                + 0.2
                    * if k == 0 {
                        0.0
                    } else {
                        10.0 * libm::sin(0.05 * (k - 1) as f64)
                    })
            .clamp(0.0, 65.0);
            assert!((h.update(u) - acc).abs() < 1e-9, "k={k}");
        }
    }
}
