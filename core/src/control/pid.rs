//! The thesis's discrete-time PID, incremental form (3.109).

use alloc::boxed::Box;

use super::{Controller, Design, LawInfo, Sample};
use crate::error::ConfigError;
use crate::params::{Bound, ParamReader, ParamSpec};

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

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "pid",
    title: "PID (incremental)",
    equations: "(3.109)",
    params: &[KP, KI, KD],
    signals: &["p_term", "i_term", "d_term"],
    build,
};

fn build(r: &mut ParamReader<'_>, _d: &mut Design<'_>) -> Result<Box<dyn Controller>, ConfigError> {
    Ok(Box::new(Pid::new(r.real(&KP)?, r.real(&KI)?, r.real(&KD)?)))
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
        }
    }
}

impl Controller for Pid {
    fn step(&mut self, s: &Sample<'_>) -> f64 {
        let e = s.e();
        let p = self.kp * (e - self.e1);
        let i = self.ki * self.e1;
        let d = self.kd * (e - 2.0 * self.e1 + self.e2);
        self.e2 = self.e1;
        self.e1 = e;
        self.sig = [p, i, d];
        // Anti-windup for free: the increment is added to the input really
        // applied (after the clamp), not to the law's own unclamped output, so
        // the integral cannot wind up past the actuator range.
        s.u_prev + p + i + d
    }

    fn signals(&self) -> &[f64] {
        &self.sig
    }

    fn reset(&mut self) {
        self.e1 = 0.0;
        self.e2 = 0.0;
        self.sig = [0.0; 3];
    }
}

#[cfg(test)]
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
}
