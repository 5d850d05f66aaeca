//! Bouc-Wen (1.8) hysteresis model.
//!
//! (1.8): Φ = α k x + (1 − α) D k z, ż = D⁻¹ (A ẋ − β |ẋ| |z|^{n−1} z − γ ẋ |z|^n).
//!
//! **Rate independence.** ż is homogeneous of degree one in ẋ, so on a
//! monotone stretch of input z depends on x only:
//! dz/dx = g(z, s) = D⁻¹ (A − β s |z|^{n−1} z − γ |z|^n), s = sign ẋ.
//! [`BoucWen::update`] integrates this over the input increment with RK4 in
//! steps of at most `h_max = min(v_max/1000, 0.25/L)` (L the Lipschitz
//! constant of g on the state bound), so a large increment is subdivided and
//! the result does not depend on how the input was sampled (up to ~1e-9 V). g
//! has a kink at z = 0 (|z|); a step that crosses z = 0 is split exactly there
//! (the x needed to reach z = 0, ∫ dζ/g, by 3-point Gauss-Legendre on the
//! smooth side), so RK4 keeps its order. No allocation; ~30 ns an update on
//! the simulated stage's small increments (one RK4 step, x86-64 release).
//!
//! **Bounded state.** With A > 0, β > 0 and β + γ > 0, the interval
//! |z| ≤ z_max = (A/(β+γ))^{1/n} is invariant: at z = ±z_max, g = 0 going
//! outward and g ≥ 0 going back. (1.8) only asks β + γ ≠ 0; β + γ < 0 or
//! β ≤ 0 let z escape (finite-time blow-up for n > 1), which a simulated stage
//! cannot have, so they are refused (the bounded class of Ikhouane, Mañosa &
//! Rodellar, "Dynamic properties of the hysteretic Bouc-Wen model", Systems &
//! Control Letters 56, 2007). n = 1 is allowed (the thesis writes n > 1; n = 1
//! is the usual choice for piezo stacks).
//!
//! **Orientation.** Φ of (1.8) is a restoring force: its loop in (x, Φ) runs
//! clockwise. A piezo stack's displacement lags the voltage (counter-clockwise
//! loop), so the effective voltage uses the piezo form of the model (Low &
//! Guo, J. MEMS 4(4), 1995; Rakotondrabe, IEEE T-ASE 8(2), 2011: y = d v − h):
//! H = v_c + k (α x − (1 − α) D z), x = v − v_c, i.e. (1.8) with the
//! hysteretic part subtracted. H rises with v iff α/(1 − α) ≥ max D g =
//! A·max(1, 2β/(β+γ)); other values are refused. The input is centred at
//! v_c = v_max/2 and the virgin state z = 0 is at v_c, as for the other models.
//!
//! **Default parameters** (dimensionless A, D; x, z in V; β, γ in V⁻ⁿ):
//!
//! | key | default | why |
//! |---|---|---|
//! | `alpha` | 0.6 | share of the linear part; with β = γ, H stays monotone for α ≥ 0.5 |
//! | `a` (A) | 1 | z in volts: z grows like x right after a turning point |
//! | `beta` | 0.095 V⁻¹ | with γ: z_max = A/(β+γ) ≈ 5.3 V; sets the loop width, ≈ 12 % of v_max |
//! | `gamma` | 0.095 V⁻¹ | β = γ: the branches leave a turning point with the same slope (symmetric loop ends) |
//! | `n` | 1 | smooth transition; the common choice for piezo stacks |
//! | `d` (D) | 1 | scale of z; redundant with A for n = 1 |
//! | `k` | from the contract | chosen so the steady major loop 0 → v_max → 0 spans [0, v_max] |

use serde::{Deserialize, Serialize};

use super::{check, check_v_max, out_of_range};
use crate::error::ConfigError;
use crate::stage::fields::{BW_A, BW_ALPHA, BW_BETA, BW_D, BW_K, BW_N};

/// The key path of the table in the experiment file.
pub const PATH: &str = "stage.bouc_wen";

/// Parameters of the Bouc-Wen (1.8) model (a `[stage.bouc_wen]` table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoucWenParams {
    /// α of (1.8), the share of the linear part, in (0, 1); typical 0.5–0.8,
    /// default 0.6. Must satisfy α/(1 − α) ≥ A·max(1, 2β/(β+γ)) (H monotone in v).
    pub alpha: f64,
    /// A of (1.8), dimensionless, > 0; typical 0.5–2, default 1.
    pub a: f64,
    /// β of (1.8), V⁻ⁿ, > 0; typical 0.02–0.5, default 0.095.
    pub beta: f64,
    /// γ of (1.8), V⁻ⁿ, with β + γ > 0; typical −β < γ ≤ β, default 0.095.
    pub gamma: f64,
    /// n of (1.8), the smoothness of the transition, ≥ 1 (at most 10);
    /// typical 1–3, default 1.
    pub n: f64,
    /// D of (1.8), dimensionless, > 0; typical 0.5–2, default 1.
    pub d: f64,
    /// k of (1.8), V/V, > 0. Absent: chosen so that the steady major loop
    /// spans [0, v_max].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub k: Option<f64>,
}

impl BoucWenParams {
    /// The defaults (what an absent key or table means): the one place
    /// they are written; the field specs (`stage::fields`) read these values.
    pub const DEFAULT: Self = Self {
        alpha: 0.6,
        a: 1.0,
        beta: 0.095,
        gamma: 0.095,
        n: 1.0,
        d: 1.0,
        k: None,
    };
}

impl Default for BoucWenParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The most RK4 sub-steps one update takes (only reached for inputs far out of range).
const MAX_STEPS: usize = 100_000;

/// The most RK4 sub-steps one update may take for an input jump across the
/// whole range [0, v_max], the work bound of a sample: parameters whose step
/// `h_max = min(v_max/1000, 0.25/L)` would need more are refused (about
/// 60 µs a sample at ~30 ns a step; the defaults need 1000 for a full-range
/// jump and one for the simulated stage's usual small increments).
pub const MAX_UPDATE_STEPS: usize = 2000;

/// The Bouc-Wen model (1.8) with its state z.
#[derive(Clone, Debug, PartialEq)]
pub struct BoucWen {
    centre: f64,
    /// k α.
    lin: f64,
    /// k (1 − α) D.
    hys: f64,
    a: f64,
    beta: f64,
    gamma: f64,
    n: f64,
    inv_d: f64,
    h_max: f64,
    x_cap: f64,
    z_max: f64,
    x: f64,
    z: f64,
    last: f64,
}

impl BoucWen {
    /// The model of `params` for inputs in [0, v_max]; errors name keys under
    /// `stage.bouc_wen`.
    pub fn new(params: &BoucWenParams, v_max: f64) -> Result<Self, ConfigError> {
        Self::new_at(params, v_max, PATH)
    }

    /// As [`Self::new`], with errors naming keys under `path`.
    pub fn new_at(p: &BoucWenParams, v_max: f64, path: &str) -> Result<Self, ConfigError> {
        use alloc::format;
        check_v_max(v_max)?;
        check(path, &BW_ALPHA, p.alpha)?;
        let a = check(path, &BW_A, p.a)?;
        let d = check(path, &BW_D, p.d)?;
        check(path, &BW_N, p.n)?;
        BW_BETA.spec.check_real_noted(
            format!("{path}.beta"),
            p.beta,
            ": β ≤ 0 lets z escape its bound",
        )?;
        if !(p.gamma.is_finite() && p.beta + p.gamma > 0.0) {
            return Err(out_of_range(
                format!("{path}.gamma"),
                p.gamma,
                format!(
                    "(−β, inf) = ({}, inf): (1.8) needs β + γ ≠ 0, a bounded z needs β + γ > 0",
                    -p.beta
                ),
                "(1.8)",
            ));
        }
        let (beta, gamma, n) = (p.beta, p.gamma, p.n);
        let bg = beta + gamma;
        let z_max = libm::pow(a / bg, 1.0 / n);
        let dg_max = a * f64::max(1.0, 2.0 * beta / bg);
        let ratio = p.alpha / (1.0 - p.alpha);
        if ratio < dg_max {
            return Err(ConfigError::invalid(
                format!("{path}.alpha"),
                format!(
                    "with α = {} the effective voltage would fall while v rises: needs α/(1 − α) ≥ A·max(1, 2β/(β+γ)) = {dg_max:.4} (1.8)",
                    p.alpha
                ),
            ));
        }
        // Lipschitz constant of g on |z| ≤ z_max, and the rate at which z
        // settles on ±z_max.
        let lip = n * (beta + gamma.abs()) * libm::pow(z_max, n - 1.0) / d;
        let settle = n * a / (d * z_max);
        let half = 0.5 * v_max;
        let h_max = f64::min(v_max / 1000.0, 0.25 / lip);
        // Past this stretch of monotone input z is on ±z_max to e^−60.
        let x_cap = z_max * d * bg / (2.0 * beta * a) + 60.0 / settle;
        // The work bound: the sub-steps of the largest update, a jump of the
        // whole range (the stretch integrated is capped at x_cap).
        let worst = libm::ceil(f64::min(v_max, x_cap) / h_max);
        if worst.is_nan() || worst > MAX_UPDATE_STEPS as f64 {
            // L grows with β + |γ| (and with n through z_max^(n−1)): name the larger.
            let key = if gamma.abs() >= beta { "gamma" } else { "beta" };
            return Err(ConfigError::invalid(
                format!("{path}.{key}"),
                format!(
                    "makes one sample cost up to {worst:.0} RK4 steps (Lipschitz constant L = n(β+|γ|)z_max^(n−1)/D = {lip:.4e}, step 0.25/L), more than the {MAX_UPDATE_STEPS} allowed: lower β + |γ| or n, or raise D (1.8)"
                ),
            ));
        }
        let mut m = Self {
            centre: half,
            lin: 0.0,
            hys: 0.0,
            a,
            beta,
            gamma,
            n,
            inv_d: 1.0 / d,
            h_max,
            x_cap,
            z_max,
            x: 0.0,
            z: 0.0,
            last: half,
        };
        let k = match p.k {
            Some(k) => check(path, &BW_K, k)?,
            None => {
                // Steady major loop between x = ±v_c: z(v_c) = z_c (odd symmetry gives
                // z(−v_c) = −z_c); H(v_max) − H(0) = 2k(α v_c − (1 − α) D z_c) = v_max.
                m.integrate(half);
                let mut zc = m.z;
                for _ in 0..50 {
                    m.integrate(-2.0 * half);
                    m.integrate(2.0 * half);
                    let done = (m.z - zc).abs() <= 1e-13 * z_max;
                    zc = m.z;
                    if done {
                        break;
                    }
                }
                m.x = 0.0;
                m.z = 0.0;
                let span = p.alpha * half - (1.0 - p.alpha) * d * zc;
                if span.is_nan() || span <= 0.0 {
                    return Err(ConfigError::invalid(
                        format!("{path}.alpha"),
                        "the hysteretic part cancels the linear part: no normalised gain k exists (1.8)",
                    ));
                }
                half / span
            }
        };
        m.lin = k * p.alpha;
        m.hys = k * (1.0 - p.alpha) * d;
        Ok(m)
    }

    /// dz/dx = g(z, s) of (1.8) on a stretch with sign ẋ = s.
    #[inline]
    fn g(&self, z: f64, s: f64) -> f64 {
        let az = z.abs();
        let p = if self.n == 1.0 {
            1.0
        } else if self.n == 2.0 {
            az
        } else {
            libm::pow(az, self.n - 1.0)
        };
        (self.a - self.beta * s * p * z - self.gamma * p * az) * self.inv_d
    }

    #[inline]
    fn rk4(&self, z: f64, h: f64, s: f64) -> f64 {
        let k1 = self.g(z, s);
        let k2 = self.g(z + 0.5 * h * k1, s);
        let k3 = self.g(z + 0.5 * h * k2, s);
        let k4 = self.g(z + h * k3, s);
        z + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    }

    /// The signed input stretch that brings z to 0, ∫_z^0 dζ/g(ζ, s), by
    /// 3-point Gauss-Legendre on the smooth side of the kink.
    fn to_zero(&self, z: f64, s: f64) -> f64 {
        const T: f64 = 0.774_596_669_241_483_4; // √(3/5)
        let mid = 0.5 * z;
        let half = -0.5 * z;
        half * (5.0 / 9.0 / self.g(mid - half * T, s)
            + 8.0 / 9.0 / self.g(mid, s)
            + 5.0 / 9.0 / self.g(mid + half * T, s))
    }

    /// One RK4 step of signed size h, split where z crosses 0.
    #[inline]
    fn step(&self, z: f64, h: f64, s: f64) -> f64 {
        let z1 = self.rk4(z, h, s);
        if z * s < 0.0 && z1 * s > 0.0 {
            let x0 = self.to_zero(z, s);
            if x0.abs() < h.abs() {
                return self.rk4(0.0, h - x0, s);
            }
        }
        z1
    }

    /// Integrates dz/dx over an input increment dx.
    fn integrate(&mut self, dx: f64) {
        self.x += dx;
        if dx == 0.0 {
            return;
        }
        let s = if dx > 0.0 { 1.0 } else { -1.0 };
        let len = f64::min(dx.abs(), self.x_cap);
        let m = if len <= self.h_max {
            1
        } else {
            let steps = libm::ceil(len / self.h_max);
            if steps >= MAX_STEPS as f64 {
                MAX_STEPS
            } else {
                (steps as usize).max(1)
            }
        };
        let h = s * (len / m as f64);
        let mut z = self.z;
        for _ in 0..m {
            z = self.step(z, h, s);
        }
        self.z = z;
    }

    /// Advances to input `v` (V), integrating (1.8) over the increment, and
    /// returns H\[v\] = v_c + k(α x − (1 − α) D z) (V). A non-finite `v` leaves
    /// the state as it is and returns the last output.
    #[inline]
    pub fn update(&mut self, v: f64) -> f64 {
        if v.is_finite() {
            let x = v - self.centre;
            self.integrate(x - self.x);
            self.x = x;
            self.last = self.centre + self.lin * x - self.hys * self.z;
        }
        self.last
    }

    /// Back to the virgin state z = 0 at v = v_c.
    pub fn reset(&mut self) {
        self.x = 0.0;
        self.z = 0.0;
        self.last = self.centre;
    }

    /// The shape variable z of (1.8), V.
    pub fn z(&self) -> f64 {
        self.z
    }

    /// The bound (A/(β+γ))^{1/n} of |z|, V.
    pub fn z_max(&self) -> f64 {
        self.z_max
    }

    /// k of (1.8) (given or normalised).
    pub fn k(&self) -> f64 {
        self.lin + self.hys * self.inv_d
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::stage::hysteresis::testutil::*;

    const VMAX: f64 = 65.0;

    fn model() -> BoucWen {
        BoucWen::new(&BoucWenParams::default(), VMAX).unwrap()
    }

    /// The steady major loop 0 → v_max → 0 spans [0, v_max], counter-clockwise.
    #[test]
    fn major_loop_spans_range() {
        let mut m = model();
        let (up, down) = major_loop_cycles(|v| m.update(v), VMAX, 200, 3);
        assert!(up[0].abs() < 1e-6, "{}", up[0]);
        assert!((up[200] - VMAX).abs() < 1e-6, "{}", up[200]);
        assert!(down[0].abs() < 1e-6, "{}", down[0]);
        for i in 1..200 {
            assert!(up[i] < down[i], "{i}: {} {}", up[i], down[i]);
        }
    }

    /// The default loop width is about 12 % of v_max.
    #[test]
    fn loop_width_default() {
        let mut m = model();
        let (up, down) = major_loop_cycles(|v| m.update(v), VMAX, 200, 3);
        let gap = max_gap(&up, &down) / VMAX;
        assert!((0.11..0.13).contains(&gap), "{gap}");
    }

    /// Minor loops whose turning points lie inside the range lie inside the
    /// major loop (ascending and descending trajectories of (1.8) are integral
    /// curves of dz/dx = g(z, ±1) and cannot cross those of the major loop).
    #[test]
    fn minor_loop_inside_major() {
        let mut m = model();
        let (up, down) = major_loop_cycles(|v| m.update(v), VMAX, 200, 3);
        let plans: [&[usize]; 2] = [
            &[0, 160, 60, 140, 80, 120, 100, 190, 10, 150, 50],
            &[100, 20, 80, 30, 60, 40, 50, 199, 1],
        ];
        let (worst, at) = minor_loops(|v| m.update(v), &up, &down, VMAX, 200, &plans);
        assert!(worst < 1e-7, "{worst} V at {at} V");
    }

    /// Unlike PI and Preisach, Bouc-Wen has no exact wiping-out: z reaches ±z_c
    /// only asymptotically, so a branch that starts inside the loop and runs to
    /// a corner of the range ends a little outside the major loop's corner
    /// (here 12 mV of 65 V; it shrinks as e^(−range/z_max)).
    #[test]
    fn corner_overshoot_small() {
        let mut m = model();
        let (up, down) = major_loop_cycles(|v| m.update(v), VMAX, 200, 3);
        let plans: [&[usize]; 2] = [&[0, 100, 50, 200], &[100, 150, 0]];
        let (worst, at) = minor_loops(|v| m.update(v), &up, &down, VMAX, 200, &plans);
        assert!(worst > 1e-4 && worst < 0.02, "{worst} V at {at} V");
        assert!(at == 0.0 || at == VMAX, "{at}");
    }

    /// The initial loading curve from the virgin state lies between the branches
    /// (within 10 mV at the top corner: z reaches z_c only asymptotically, so the
    /// virgin curve ends a hair above the loop's corner).
    #[test]
    fn initial_loading_curve_between_branches() {
        let mut m = model();
        let (up, down) = major_loop_cycles(|v| m.update(v), VMAX, 200, 3);
        m.reset();
        let mut strictly = false;
        for i in 100..=200 {
            let h = m.update(VMAX * (i as f64 / 200.0));
            assert!(
                h >= up[i] - 1e-7 && h <= down[i] + 0.01,
                "{i}: {h} {} {}",
                up[i],
                down[i]
            );
            let margin = 0.1 * (down[i] - up[i]);
            strictly |= h > up[i] + margin && h < down[i] - margin;
        }
        assert!(strictly);
    }

    /// Rate independence: the same turning points sampled at different rates give
    /// the same output (to 1e-9 V).
    #[test]
    fn rate_independent() {
        let mut a = model();
        let mut b = model();
        rate_independence(|v| a.update(v), |v| b.update(v), VMAX, 1e-9);
    }

    /// One jump over the whole range equals the same path in 1000 small steps.
    #[test]
    fn large_increments_subdivided() {
        let mut a = model();
        let mut b = model();
        a.update(0.0);
        b.update(0.0);
        let ha = a.update(VMAX);
        let mut hb = 0.0;
        for i in 1..=1000 {
            hb = b.update(VMAX * (i as f64 / 1000.0));
        }
        assert!((ha - hb).abs() < 1e-9, "{ha} {hb}");
    }

    /// |z| ≤ (A/(β+γ))^{1/n} along arbitrary paths, for several (β, γ, n).
    #[test]
    fn state_bounded() {
        for (beta, gamma, n) in [
            (0.095, 0.095, 1.0),
            (0.2, -0.1, 1.0),
            (0.05, 0.2, 2.0),
            (0.3, 0.0, 3.5),
        ] {
            let p = BoucWenParams {
                beta,
                gamma,
                n,
                alpha: 0.8,
                ..BoucWenParams::default()
            };
            let mut m = BoucWen::new(&p, VMAX).unwrap();
            let bound = libm::pow(1.0 / (beta + gamma), 1.0 / n);
            assert!((m.z_max() - bound).abs() < 1e-12);
            let mut seen: f64 = 0.0;
            for v in wander_path(VMAX, 3000, 5)
                .into_iter()
                .chain([0.0, VMAX, 0.0, 10.0 * VMAX])
            {
                m.update(v);
                seen = seen.max(m.z().abs());
                assert!(m.z().abs() <= bound * (1.0 + 1e-12), "{} > {bound}", m.z());
            }
            assert!(seen > 0.99 * bound, "{seen} {bound}");
        }
    }

    /// The output stays finite and bounded for inputs in range.
    #[test]
    fn bounded_for_bounded_input() {
        let mut m = model();
        bounded(|v| m.update(v), VMAX);
    }

    /// Bad parameters are refused with the key path.
    #[test]
    fn bad_parameters_refused() {
        let d = BoucWenParams::default;
        let cases = [
            (BoucWenParams { alpha: 1.0, ..d() }, "stage.bouc_wen.alpha"),
            (BoucWenParams { alpha: 0.3, ..d() }, "stage.bouc_wen.alpha"),
            (BoucWenParams { n: 0.5, ..d() }, "stage.bouc_wen.n"),
            (BoucWenParams { d: 0.0, ..d() }, "stage.bouc_wen.d"),
            (BoucWenParams { a: -1.0, ..d() }, "stage.bouc_wen.a"),
            (
                BoucWenParams {
                    k: Some(0.0),
                    ..d()
                },
                "stage.bouc_wen.k",
            ),
            (
                BoucWenParams {
                    gamma: -0.095,
                    ..d()
                },
                "stage.bouc_wen.gamma",
            ),
            (BoucWenParams { beta: 0.0, ..d() }, "stage.bouc_wen.beta"),
            (
                BoucWenParams {
                    beta: f64::NAN,
                    ..d()
                },
                "stage.bouc_wen.beta",
            ),
        ];
        for (p, path) in cases {
            let e = BoucWen::new(&p, VMAX).unwrap_err();
            assert_eq!(e.path(), path, "{e}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        /// No NaN, bounded z and output, for any valid parameters and input path.
        #[test]
        fn finite_for_valid_parameters(
            alpha in 0.5f64..0.95,
            a in 0.2f64..3.0,
            beta in 0.005f64..1.0,
            gamma_frac in -0.95f64..1.0,
            n in 1.0f64..4.0,
            d in 0.2f64..3.0,
            seed in 0u64..1000,
        ) {
            let p = BoucWenParams { alpha, a, beta, gamma: gamma_frac * beta, n, d, k: None };
            if let Ok(mut m) = BoucWen::new(&p, VMAX) {
                for v in wander_path(VMAX, 200, seed) {
                    let h = m.update(v);
                    proptest::prop_assert!(h.is_finite() && h > -VMAX && h < 2.0 * VMAX, "{v} -> {h}");
                    proptest::prop_assert!(m.z().abs() <= m.z_max() * (1.0 + 1e-9));
                }
            }
        }
    }
}
