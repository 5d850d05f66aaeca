//! PPF-DSMC: discrete sliding mode control with a prescribed performance
//! function, Sec. 3.5, (3.47)–(3.74), with the one-step-delayed disturbance
//! estimate (2.16)–(2.17).
//!
//! The prescribed performance function μ_k (3.47) shapes a convergence zone
//! around the error; the sliding variable (3.63) is built on
//! τ_k = (δ̲_k μ_k + e_k)/(δ̄_k μ_k − e_k) (3.64), which is finite only while
//! e_k is inside the zone. Theorem 3.3 proves that it never leaves, under the
//! initial-zone condition and the switching-gain window (3.71)–(3.73); both
//! are checked at construction and reported as warnings when they fail.
//!
//! # Out of the zone
//! A real disturbance (a hit, hysteresis, the actuator clamp) can push the
//! error out of the zone, where τ_k is negative or infinite. This
//! implementation then forms τ_k from the error **saturated into the zone
//! shrunk by γ**: `ē_k = clamp(e_k, −δ̲_k μ_k + γ, δ̄_k μ_k − γ)`. Inside the
//! modified zone (3.60) ē_k = e_k, so the thesis's law is unchanged wherever
//! the theorem's assumption holds; outside, τ_k stays within the bounds (3.83)
//! that the proof derives from the zone, so u_k is as bounded as the proof
//! says it is. The law keeps commanding `e_{k+1} = F(τ_k) μ_{k+1}`, a point
//! strictly inside the next zone for every finite τ_k > 0, so it steers the
//! error back in at the next sample as far as the actuator and p̃ allow, and
//! is the thesis's law again once it is back: recovery needs no mode switch.
//! (A fall-back to plain DSMC was the alternative; it needs a second law, a
//! switching rule and a bump at re-entry, and buys nothing over this.)
//! The signal `in_zone` is 1 while e_k is strictly inside the zone, 0 when
//! it is out (and saturated).

use alloc::boxed::Box;
use alloc::format;

use super::dsmc::{finite_u, sample_finite};
use super::linear::{Form, Linear, LinearContext};
use super::signals::SignalSpec;
use super::theorems::ppf_bounds;
use super::{BuildContext, Controller, LawInfo, Sample, sign};
use crate::arx::{ArxModel, DisturbanceEstimator, MODEL_SPEC};
use crate::error::{ConfigError, Warning};
use crate::params::{Bound, ParamKind, ParamReader, ParamSpec};

const MU0: ParamSpec = ParamSpec::real(
    "mu0",
    "μ0",
    10.0,
    Bound::Open(0.0),
    Bound::None,
    "µm",
    "(3.47)–(3.48)",
    "initial value of the performance function (Table 3.1: 10)",
);
const MU_INF: ParamSpec = ParamSpec::real(
    "mu_inf",
    "μ∞",
    0.5,
    Bound::Open(0.0),
    Bound::None,
    "µm",
    "(3.48)",
    "final value of the performance function, 0 < μ∞ < μ0 (Table 3.1: 0.5)",
);
const KAPPA: ParamSpec = ParamSpec::real(
    "kappa",
    "κ",
    0.05,
    Bound::Open(0.0),
    Bound::Open(1.0),
    "",
    "(3.48)",
    "rate of μ_{k+1} = (1 − κ) μ_k + κ μ∞ and of the δ's (3.56)–(3.57) (Table 3.1: 0.05)",
);
const DELTA_UPPER0: ParamSpec = ParamSpec::real(
    "delta_upper0",
    "δ̄0",
    2.0,
    Bound::Open(0.0),
    Bound::None,
    "",
    "(3.57), (3.59)",
    "upper bound factor of the zone: initial δ̄0 ≥ 1 (modified) or constant δ̄ (conventional) (Table 3.1: 2)",
);
const DELTA_LOWER0: ParamSpec = ParamSpec::real(
    "delta_lower0",
    "δ̲0",
    1.0,
    Bound::Open(0.0),
    Bound::None,
    "",
    "(3.56), (3.58)",
    "lower bound factor of the zone: initial δ̲0 ≥ 1 (modified) or constant δ̲ (conventional) (Table 3.1: 1)",
);
const LAMBDA: ParamSpec = ParamSpec::real(
    "lambda",
    "λ",
    0.1,
    Bound::Open(0.0),
    Bound::Open(1.0),
    "",
    "(3.63)",
    "damping of the sliding variable S_k = τ_k − λ τ_{k−1} + λ − 1 (Table 3.1: 0.1)",
);
const K_SW: ParamSpec = ParamSpec::real(
    "k_sw",
    "K_sw",
    0.02,
    Bound::Closed(0.0),
    Bound::None,
    "µm",
    "(3.71)–(3.73)",
    "switching gain; Theorem 3.3 wants ε + γ < K_sw < K_max (Table 3.1: 0.02)",
);
const GAMMA: ParamSpec = ParamSpec::real(
    "gamma",
    "γ",
    0.001,
    Bound::Open(0.0),
    Bound::None,
    "µm",
    "(3.60)",
    "margin of the modified zone (3.60), 0 < γ ≪ (δ̄0 + δ̲0) μ0 (not in Table 3.1); \
     also how far inside the zone an out-of-zone error is saturated",
);
const ZONE: ParamSpec = ParamSpec {
    name: "zone",
    symbol: "zone",
    kind: ParamKind::Choice {
        default: "modified",
        options: &["modified", "conventional"],
    },
    unit: "",
    equation: "(3.50), (3.60)",
    doc: "modified: δ̄_k, δ̲_k → 1, no steady-state offset (3.62); conventional: constant δ̄, δ̲, offset μ∞(δ̄ − δ̲)/2 (3.55)",
};

/// This law's own meaning of the signal `s`: its sliding variable (3.63).
const SLIDING: SignalSpec = SignalSpec::panel(
    "s",
    "S_k",
    "",
    "(3.63)",
    "the sliding variable of PPF-DSMC on the transformed error, S_k = τ_k − λ τ_{k−1} + λ − 1",
);

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "ppf-dsmc",
    title: "PPF-DSMC",
    equations: "(3.47)–(3.74)",
    params: &[
        MU0,
        MU_INF,
        KAPPA,
        DELTA_UPPER0,
        DELTA_LOWER0,
        LAMBDA,
        K_SW,
        GAMMA,
        ZONE,
        MODEL_SPEC,
    ],
    signals: &[
        "s",
        "tau",
        "mu",
        "p_hat",
        "in_zone",
        "zone_upper",
        "zone_lower",
    ],
    signal_specs: &[SLIDING],
    build,
    linear,
};

/// The convergence zone.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Zone {
    /// (3.56)–(3.61): δ̄_k, δ̲_k decay to 1, margin γ; no offset (3.62).
    Modified,
    /// (3.50)–(3.54): constant δ̄, δ̲; offset μ∞(δ̄ − δ̲)/2 (3.55).
    Conventional,
}

/// The parameters of a PPF-DSMC, as read and checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PpfParams {
    /// μ0, µm.
    pub mu0: f64,
    /// μ∞, µm.
    pub mu_inf: f64,
    /// κ.
    pub kappa: f64,
    /// δ̄0 (the constant δ̄ of the conventional zone).
    pub delta_upper0: f64,
    /// δ̲0 (the constant δ̲ of the conventional zone).
    pub delta_lower0: f64,
    /// λ.
    pub lambda: f64,
    /// K_sw, µm.
    pub k_sw: f64,
    /// γ, µm.
    pub gamma: f64,
    /// The zone.
    pub zone: Zone,
}

impl PpfParams {
    /// Table 3.1 with the examples' γ = 0.001 and the modified zone.
    pub fn table_3_1() -> Self {
        Self {
            mu0: 10.0,
            mu_inf: 0.5,
            kappa: 0.05,
            delta_upper0: 2.0,
            delta_lower0: 1.0,
            lambda: 0.1,
            k_sw: 0.02,
            gamma: 0.001,
            zone: Zone::Modified,
        }
    }

    /// The refusals that no single range can state: μ∞ < μ0 (3.48),
    /// δ0 ≥ 1 for the modified zone (3.58)–(3.59), and a γ that leaves the
    /// zone non-empty for every k ((3.60); (3.50) for the conventional zone,
    /// where γ is only the saturation margin). Each names the key under `section`.
    pub fn check(&self, section: &str) -> Result<(), ConfigError> {
        let path = |k: &str| {
            if section.is_empty() {
                alloc::string::String::from(k)
            } else {
                format!("{section}.{k}")
            }
        };
        if self.mu_inf >= self.mu0 {
            return Err(ConfigError::OutOfRange {
                path: path("mu_inf"),
                value: self.mu_inf,
                range: format!("(0, mu0 = {})", self.mu0),
                equation: "(3.48)",
            });
        }
        if self.zone == Zone::Modified {
            if self.delta_upper0 < 1.0 {
                return Err(ConfigError::OutOfRange {
                    path: path("delta_upper0"),
                    value: self.delta_upper0,
                    range: "[1, inf) with zone = \"modified\"".into(),
                    equation: "(3.59)",
                });
            }
            if self.delta_lower0 < 1.0 {
                return Err(ConfigError::OutOfRange {
                    path: path("delta_lower0"),
                    value: self.delta_lower0,
                    range: "[1, inf) with zone = \"modified\"".into(),
                    equation: "(3.58)",
                });
            }
        }
        // The zone's half width tends to μ∞ (modified: δ's → 1) or to
        // (δ̄ + δ̲)μ∞/2 (conventional); γ must stay below it.
        let (g_max, eq) = match self.zone {
            Zone::Modified => (self.mu_inf, "(3.60)"),
            Zone::Conventional => (
                0.5 * (self.delta_upper0 + self.delta_lower0) * self.mu_inf,
                "(3.50)",
            ),
        };
        if self.gamma >= g_max {
            return Err(ConfigError::OutOfRange {
                path: path("gamma"),
                value: self.gamma,
                range: format!("(0, {g_max}) (the zone's final half width)"),
                equation: eq,
            });
        }
        Ok(())
    }

    /// K_max of (3.73).
    pub fn k_sw_max(&self) -> f64 {
        let g = self.gamma;
        let w0 = (self.delta_upper0 + self.delta_lower0) * self.mu0;
        self.mu_inf * (1.0 - self.lambda) / (self.lambda * (w0 - g) / g + (2.0 - self.lambda))
    }

    /// The guarantee conditions of Theorem 3.3 that fail, as warnings: the
    /// initial zone `−δ̲0 μ0 + γ < e0 < δ̄0 μ0 − γ` (for the conventional zone
    /// (3.50), `−δ̲ μ0 < e0 < δ̄ μ0`) and, for the modified zone the theorem
    /// is stated for, the switching-gain window (3.71)–(3.73). ε of (3.72) is
    /// unknown at design time: the window's lower end is taken as γ (ε = 0),
    /// so a K_sw inside it covers |p̃_k| ≤ ε < K_sw − γ.
    pub fn warnings(&self, e0: f64, out: &mut alloc::vec::Vec<Warning>) {
        let (du, dl, mu0, g) = (self.delta_upper0, self.delta_lower0, self.mu0, self.gamma);
        let (lo, hi, what) = match self.zone {
            Zone::Modified => (-dl * mu0 + g, du * mu0 - g, "Theorem 3.3"),
            Zone::Conventional => (-dl * mu0, du * mu0, "(3.50)"),
        };
        if !(lo < e0 && e0 < hi) {
            out.push(Warning {
                code: "ppf-initial-zone",
                path: "controller.zone",
                message: format!(
                    "ppf-dsmc: the initial error e0 = {} um (y_d at k = 0, the stage at rest) \
                     is not inside the initial zone ({}, {}) um required by {what}; \
                     the error starts out of the zone and is saturated into it until it enters",
                    num(e0),
                    num(lo),
                    num(hi)
                ),
            });
        }
        if self.zone != Zone::Modified {
            return;
        }
        let lam = self.lambda;
        let k_max = self.k_sw_max();
        let a = lam * (du + dl) * mu0;
        let b = self.mu_inf * (1.0 - lam);
        if k_max <= g {
            let why = if a >= b {
                format!(
                    "lambda (delta_upper0 + delta_lower0) mu0 = {} >= mu_inf (1 - lambda) = {}, \
                     so no gamma > 0 opens it (Table 3.1's values ask for 3 + 1.8 gamma < 0.45: impossible)",
                    num(a),
                    num(b)
                )
            } else {
                format!(
                    "gamma = {} is too large: the window opens for gamma < {}",
                    num(g),
                    num((b - a) / (2.0 - 2.0 * lam))
                )
            };
            out.push(Warning {
                code: "ksw-window-empty",
                path: "controller.k_sw",
                message: format!(
                    "ppf-dsmc: the switching-gain window (3.71)-(3.73) is empty: \
                     K_max = {} (3.73) <= K_min = epsilon + gamma >= gamma = {} (3.72); {why}. \
                     Theorem 3.3's guarantee does not apply; the law runs anyway (k_sw = {})",
                    num(k_max),
                    num(g),
                    num(self.k_sw)
                ),
            });
        } else if self.k_sw <= g || self.k_sw >= k_max {
            out.push(Warning {
                code: "ksw-outside-window",
                path: "controller.k_sw",
                message: format!(
                    "ppf-dsmc: k_sw = {} is outside the switching-gain window (3.71)-(3.73) \
                     (epsilon + gamma, K_max) = ({} + epsilon, {}); \
                     Theorem 3.3's guarantee does not apply",
                    num(self.k_sw),
                    num(g),
                    num(k_max)
                ),
            });
        }
    }
}

/// `x` to 6 significant digits, for messages (no 3.0000000000000004).
fn num(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let d = libm::floor(libm::log10(x.abs()));
    let scale = libm::pow(10.0, 5.0 - d);
    let r = libm::round(x * scale) / scale;
    if r.is_finite() { r } else { x }
}

fn build(
    r: &mut ParamReader<'_>,
    d: &mut BuildContext<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    let p = read_params(r)?;
    let model = ArxModel::read(r)?;
    p.check("controller")?;
    p.warnings(d.y_d0, d.warnings);
    Ok(Box::new(PpfDsmc::new(&model, p, d.u_min, d.u_max)))
}

/// PPF-DSMC is nonlinear (τ_k (3.64) and the switching term): no linear
/// closed loop; the numbers of Theorem 3.3 instead, with e_0 = y_{d,0}.
fn linear(r: &mut ParamReader<'_>, cx: &LinearContext<'_>) -> Result<Linear, ConfigError> {
    let p = read_params(r)?;
    let e0 = cx.y_d0;
    let mut l = Linear::new(INFO.equations, Form::Nonlinear).with_note(
        "ppf-dsmc: nonlinear (τ_k (3.64) and the switching term); no linear closed loop",
    );
    l.ppf_dsmc = Some(ppf_bounds(&p, cx.epsilon_um, e0));
    Ok(l)
}

/// The law's parameters from its table (unchecked: see [`PpfParams::check`]).
fn read_params(r: &mut ParamReader<'_>) -> Result<PpfParams, ConfigError> {
    Ok(PpfParams {
        mu0: r.real(&MU0)?,
        mu_inf: r.real(&MU_INF)?,
        kappa: r.real(&KAPPA)?,
        delta_upper0: r.real(&DELTA_UPPER0)?,
        delta_lower0: r.real(&DELTA_LOWER0)?,
        lambda: r.real(&LAMBDA)?,
        k_sw: r.real(&K_SW)?,
        gamma: r.real(&GAMMA)?,
        zone: if r.choice(&ZONE)? == 0 {
            Zone::Modified
        } else {
            Zone::Conventional
        },
    })
}

/// PPF-DSMC (3.74):
/// `u_k = (1/b1)[y_{d,k+1} + Σ a_i y_{k−i+1} − Σ_{j≥2} b_j u_{k−j+1} − p̂_k − F_k μ_{k+1}] + (1/b1) K_sw sign(S_k)`,
/// `F_k = (δ̄_{k+1}(λ τ_k + 1 − λ) − δ̲_{k+1}) / (λ τ_k + 2 − λ)`,
/// with τ_k (3.64), S_k (3.63), μ_k (3.47) and the δ's of the chosen zone.
///
/// The conventional zone uses the same law with constant δ̄, δ̲ (3.50): the
/// thesis derives (3.63)–(3.74) for the modified zone only; with δ̄_{k+1} =
/// δ̄ and δ̲_{k+1} = δ̲ the derivation (3.65)–(3.69) is unchanged, and τ is
/// (3.64) with the constant δ's and no γ margin (τ = 1 then means ϑ = 0 of
/// (3.54), hence the offset (3.55)). There γ only sets the out-of-zone
/// saturation margin (see the module doc).
#[derive(Clone, Debug)]
pub struct PpfDsmc {
    est: DisturbanceEstimator,
    p: PpfParams,
    /// 1/b1, computed once.
    inv_b1: f64,
    lo: f64,
    hi: f64,
    /// μ_k.
    mu: f64,
    /// δ̄_k.
    du: f64,
    /// δ̲_k.
    dl: f64,
    /// τ_{k−1}; `None` before the first sample.
    tau1: Option<f64>,
    sig: [f64; 7],
}

impl PpfDsmc {
    /// A PPF-DSMC at rest (k = 0: μ = μ0, δ's at δ0) on `model` (validated),
    /// with checked parameters (see [`PpfParams::check`]) and the actuator
    /// range `[lo, hi]`.
    pub fn new(model: &ArxModel, p: PpfParams, lo: f64, hi: f64) -> Self {
        let est = DisturbanceEstimator::new(model);
        Self {
            inv_b1: 1.0 / est.b1(),
            est,
            p,
            lo,
            hi,
            mu: p.mu0,
            du: p.delta_upper0,
            dl: p.delta_lower0,
            tau1: None,
            sig: [0.0; 7],
        }
    }
}

impl Controller for PpfDsmc {
    fn step(&mut self, s: &Sample<'_>) -> f64 {
        if !sample_finite(s) {
            return finite_u(f64::NAN, s.u_prev, self.lo, self.hi);
        }
        let p = &self.p;
        // Disturbance estimate (2.16)–(2.17) from the input really applied.
        self.est.update(s.y, s.u_prev);
        let p_hat = self.est.p_hat();
        let e = s.e();
        let (mu, du, dl, g, lam) = (self.mu, self.du, self.dl, p.gamma, p.lambda);
        // The zone at k: (3.60) with the γ margin, or (3.50) without.
        let (z_lo, z_hi) = match p.zone {
            Zone::Modified => (-dl * mu + g, du * mu - g),
            Zone::Conventional => (-dl * mu, du * mu),
        };
        let in_zone = z_lo < e && e < z_hi;
        // Out of the zone (see the module doc): τ from the error saturated
        // into the zone shrunk by γ, so both terms of (3.64) stay ≥ γ > 0 and
        // τ inside the bounds (3.83). Identity inside the modified zone.
        let e_bar = e.clamp(-dl * mu + g, du * mu - g);
        // (3.64), no logarithm needed (unlike ϑ of (3.61)).
        let tau = (dl * mu + e_bar) / (du * mu - e_bar);
        // (3.63). There is no τ_{−1}: the first sample takes τ_{−1} = τ_0, so
        // S_0 = (1 − λ)(τ_0 − 1), whose sign says which side of the zone's
        // centre e_0 is on (the thesis is silent; only the sign is used).
        let tau1 = self.tau1.unwrap_or(tau);
        let sv = tau - lam * tau1 + lam - 1.0;
        self.tau1 = Some(tau);
        // The performance function and the zone at k + 1: (3.47), and
        // (3.56)–(3.57) for the modified zone (constant δ's otherwise).
        let mu_next = (1.0 - p.kappa) * mu + p.kappa * p.mu_inf;
        let (du_next, dl_next) = match p.zone {
            Zone::Modified => (
                (1.0 - p.kappa) * du + p.kappa,
                (1.0 - p.kappa) * dl + p.kappa,
            ),
            Zone::Conventional => (du, dl),
        };
        // (3.68)–(3.69): the e_{k+1} that makes S_{k+1} = 0 (3.67), i.e.
        // τ_{k+1} = λ τ_k + 1 − λ, solved from (3.64) at k + 1.
        let theta = lam * tau + 2.0 - lam; // Θ_k (3.78), ≥ 2 − λ > 1
        let e_target = (du_next * (lam * tau + 1.0 - lam) - dl_next) / theta * mu_next;
        // Switching term (3.7), sign (3.9).
        let sw = p.k_sw * sign(sv);
        // (3.74) = (3.69) + (3.7).
        let u = (s.y_d_ahead(1) + self.est.known() - p_hat - e_target + sw) * self.inv_b1;
        self.sig = [
            sv,
            tau,
            mu,
            p_hat,
            if in_zone { 1.0 } else { 0.0 },
            z_hi,
            z_lo,
        ];
        self.mu = mu_next;
        self.du = du_next;
        self.dl = dl_next;
        finite_u(u, s.u_prev, self.lo, self.hi)
    }

    fn signals(&self) -> &[f64] {
        &self.sig
    }

    fn reset(&mut self) {
        self.est.reset();
        self.mu = self.p.mu0;
        self.du = self.p.delta_upper0;
        self.dl = self.p.delta_lower0;
        self.tau1 = None;
        self.sig = [0.0; 7];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::string::ToString;
    use alloc::vec::Vec;

    /// Runs the law on the nominal plant (2.2) to a constant y_d with force p(k);
    /// returns the rows of (e, signals).
    fn run(c: &mut PpfDsmc, yd: f64, p: impl Fn(usize) -> f64, n: usize) -> Vec<(f64, [f64; 7])> {
        let m = ArxModel::thesis();
        let (mut y0, mut y1, mut u0) = (0.0, 0.0, 0.0);
        let mut out = Vec::new();
        for k in 0..n {
            let ydv = [yd, yd];
            let u = c.step(&Sample {
                k,
                y: y0,
                u_prev: u0,
                y_d: &ydv,
            });
            let mut sig = [0.0; 7];
            sig.copy_from_slice(c.signals());
            out.push((yd - y0, sig));
            let y = -m.a[0] * y0 - m.a[1] * y1 + m.b[0] * u + m.b[1] * u0 + p(k);
            y1 = y0;
            y0 = y;
            u0 = u;
        }
        out
    }

    /// With Table 3.1's values the window (3.71)–(3.73) is empty and the
    /// warning says so with the numbers (THESIS-NOTES: 3 + 1.8γ < 0.45).
    #[test]
    fn table_3_1_window_empty() {
        let mut w = Vec::new();
        PpfParams::table_3_1().warnings(5.0, &mut w);
        assert_eq!(w.len(), 1, "{w:?}");
        assert_eq!(w[0].code, "ksw-window-empty");
        assert!(
            w[0].message.contains("= 3 >= mu_inf (1 - lambda) = 0.45"),
            "{}",
            w[0].message
        );
    }

    /// Parameters inside the theorem's conditions give no warning; an initial
    /// error outside the zone gives one.
    #[test]
    fn conditions_met_or_not() {
        let p = PpfParams {
            mu0: 2.0,
            mu_inf: 1.0,
            delta_upper0: 1.0,
            delta_lower0: 1.0,
            gamma: 0.05,
            k_sw: 0.07,
            ..PpfParams::table_3_1()
        };
        let mut w = Vec::new();
        p.warnings(1.5, &mut w);
        assert!(w.is_empty(), "{w:?}");
        p.warnings(1.99, &mut w);
        assert_eq!(w[0].code, "ppf-initial-zone");
    }

    /// Refusals name the key, the range and the equation.
    #[test]
    fn refusals() {
        let mut p = PpfParams::table_3_1();
        p.mu_inf = 10.0;
        let e = p.check("controller").expect_err("refused").to_string();
        assert_eq!(
            e,
            "controller.mu_inf = 10: out of range, allowed (0, mu0 = 10) (3.48)"
        );
        let mut p = PpfParams::table_3_1();
        p.delta_lower0 = 0.5;
        assert_eq!(
            p.check("controller").expect_err("refused").path(),
            "controller.delta_lower0"
        );
        p.zone = Zone::Conventional;
        assert!(p.check("controller").is_ok());
    }

    /// Through the registry, a refusal names the key path of the experiment
    /// file, and the warnings land in `BuildContext::warnings`.
    #[test]
    fn registry_refuses_and_warns() {
        use crate::params::{Params, Value};
        let mut t = Params::new();
        t.insert("kind".into(), Value::Str("ppf-dsmc".into()));
        let mut w = Vec::new();
        let mut d = BuildContext {
            ts: 0.0005,
            u_min: 0.0,
            u_max: 65.0,
            y_d0: 5.0,
            warnings: &mut w,
        };
        assert!(super::super::build(&t, &mut d).is_ok());
        assert_eq!(w.len(), 1);
        t.insert("kappa".into(), Value::Float(1.0));
        let mut d = BuildContext {
            ts: 0.0005,
            u_min: 0.0,
            u_max: 65.0,
            y_d0: 5.0,
            warnings: &mut w,
        };
        let e = super::super::build(&t, &mut d).expect_err("refused");
        assert_eq!(
            e.to_string(),
            "controller.kappa = 1: out of range, allowed (0, 1) (3.48)"
        );
    }

    /// Modified zone, no disturbance: the error stays in the zone and goes to
    /// zero (3.62); conventional zone: it settles at μ∞(δ̄ − δ̲)/2 (3.55).
    #[test]
    fn offset_conventional_not_modified() {
        let mut c = PpfDsmc::new(&ArxModel::thesis(), PpfParams::table_3_1(), -100.0, 100.0);
        let rows = run(&mut c, 5.0, |_| 0.0, 600);
        assert!(rows.iter().all(|r| r.1[4] == 1.0));
        assert!(rows[599].0.abs() < 0.03, "{}", rows[599].0);
        let p = PpfParams {
            zone: Zone::Conventional,
            ..PpfParams::table_3_1()
        };
        let mut c = PpfDsmc::new(&ArxModel::thesis(), p, -100.0, 100.0);
        let rows = run(&mut c, 5.0, |_| 0.0, 600);
        let off = 0.5 * (2.0 - 1.0) / 2.0;
        assert!((rows[599].0 - off).abs() < 0.03, "{}", rows[599].0);
    }

    /// A large hit pushes the error out of the zone: τ, S and u stay finite,
    /// `in_zone` drops to 0 and the error re-enters within a few samples.
    #[test]
    fn out_of_zone_recovers() {
        let mut c = PpfDsmc::new(&ArxModel::thesis(), PpfParams::table_3_1(), -100.0, 100.0);
        let rows = run(
            &mut c,
            5.0,
            |k| if (400..405).contains(&k) { 20.0 } else { 0.0 },
            600,
        );
        assert!(
            rows.iter()
                .all(|r| r.0.is_finite() && r.1.iter().all(|x| x.is_finite()))
        );
        let out: Vec<usize> = (0..600).filter(|&k| rows[k].1[4] == 0.0).collect();
        assert!(!out.is_empty() && out[0] >= 400, "{out:?}");
        assert!(out.last().is_some_and(|&k| k < 420), "{out:?}");
        assert!(rows[599].0.abs() < 0.03);
    }

    /// Absurd measurements never give a non-finite input or signal.
    #[test]
    fn finite_for_huge_inputs() {
        let mut c = PpfDsmc::new(&ArxModel::thesis(), PpfParams::table_3_1(), 0.0, 65.0);
        let yd = [5.0, 5.0];
        for k in 0..20 {
            let y = if k % 2 == 0 { 1e300 } else { -1e300 };
            let u = c.step(&Sample {
                k,
                y,
                u_prev: 1.0,
                y_d: &yd,
            });
            assert!(u.is_finite() && (0.0..=65.0).contains(&u), "u={u}");
            assert!(c.signals()[..3].iter().all(|x| x.is_finite()));
        }
    }
}
