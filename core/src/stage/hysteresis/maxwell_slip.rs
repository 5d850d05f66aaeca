//! Maxwell slip (1.6)–(1.7) hysteresis model.
//!
//! n elasto-slide elements in parallel: element i is a block on a surface
//! with Coulomb friction μ_i N_i, pulled through a spring of stiffness k_i.
//! (1.6): the block stays while k_i |x − x_i| < μ_i N_i and moves with x
//! otherwise; (1.7): F = Σ k_i (x − x_i). Writing δ_i = μ_i N_i / k_i (the
//! spring stretch at which element i slips), the block position is exactly the
//! play operator (1.3), x_i = f_δi(x, x_i), and each spring force is a stop
//! operator. The update applies this element by element (O(n), under 1 ns an
//! element, no allocation); the rule is rate independent because it only
//! compares positions.
//!
//! **Effective voltage.** F(x) of (1.7) is a friction force: its loop runs
//! clockwise in (x, F). For a piezo stack the elasto-slide elements model the
//! hysteretic voltage drop in series with the stack (Goldfarb & Celanovic, "A
//! lumped parameter electromechanical model for describing the nonlinear
//! behavior of piezoelectric actuators", ASME J. Dyn. Syst. Meas. Control
//! 119, 1997): the stack sees v − F. Here, explicitly, with x the centred
//! input voltage (x = v − v_c, v_c = v_max/2, elements relaxed there):
//! H = v_c + a (x − F\[x\]), with a chosen so that the major loop spans
//! [0, v_max]. Counter-clockwise, and increasing in v iff Σ k_i < 1 (each
//! stuck element lowers the slope by k_i). Note that this H is a
//! Prandtl-Ishlinskii operator with K = a(1 − Σ k_i), d_i = a k_i, r_i = δ_i
//! (tested below): the two models differ in their parameters, not in the loops
//! they can make.
//!
//! **Default parameters** (generated elements):
//!
//! | key | default | why |
//! |---|---|---|
//! | `elements` | 8 | a smooth loop (8 slope changes a branch) at ~5 ns an update |
//! | `slip_max_v` | 0.4·v_max (26 V) | slip stretches δ_i = i·δ_max/n, so small minor loops (≥ 2δ_1 = 6.5 V) still open |
//! | `loop_width` | 0.12 | widest gap of the major loop, fraction of v_max (10–15 % typical of piezo stacks); sets Σ k_i (0.34 with the defaults) |
//!
//! Generated elements share the stiffness equally (k_i = Σk/n) and have break
//! forces μ_i N_i = k_i δ_i. Explicit `stiffness` and `break_force_v` replace them.

use alloc::format;
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use super::prandtl_ishlinskii::play;
use super::{check, check_count, check_v_max, out_of_range};
use crate::error::ConfigError;
use crate::stage::fields::{MS_ELEMENTS, MS_LOOP_WIDTH, MS_SLIP_MAX_V};

/// The key path of the table in the experiment file.
pub const PATH: &str = "stage.maxwell_slip";

/// Parameters of the Maxwell slip (1.6)–(1.7) model (a `[stage.maxwell_slip]` table).
///
/// Either generated elements (`elements`, `slip_max_v`, `loop_width`) or
/// explicit ones (`stiffness` with `break_force_v`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaxwellSlipParams {
    /// Number n of elasto-slide elements when generated; typical 4–20,
    /// allowed 1–256, default 8. Ignored when `stiffness` is given.
    pub elements: usize,
    /// Largest slip stretch δ_n = μ_n N_n / k_n, V, > 0; typical
    /// 0.2–0.5·v_max; absent: 0.4·v_max.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slip_max_v: Option<f64>,
    /// The widest gap between ascending and descending branch of the major
    /// loop, as a fraction of v_max; typical 0.05–0.2, default 0.12. Generated
    /// elements only.
    pub loop_width: f64,
    /// Explicit spring stiffnesses k_i, V/V (effective volts per volt), > 0,
    /// with Σ k_i < 1. Empty: generated.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub stiffness: Vec<f64>,
    /// Explicit break forces μ_i N_i, V (in effective volts), ≥ 0, one per
    /// element.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub break_force_v: Vec<f64>,
}

/// The number of elements of the default model.
pub const DEFAULT_ELEMENTS: usize = 8;

impl MaxwellSlipParams {
    /// The defaults (what an absent key or table means): the one place
    /// they are written; the field specs (`stage::fields`) read these values.
    pub const DEFAULT: Self = Self {
        elements: DEFAULT_ELEMENTS,
        slip_max_v: None,
        loop_width: super::DEFAULT_LOOP_WIDTH,
        stiffness: Vec::new(),
        break_force_v: Vec::new(),
    };
}

impl Default for MaxwellSlipParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Largest number of elements accepted.
pub const MAX_ELEMENTS: usize = 256;

/// An absent `slip_max_v` is this fraction of v_max.
pub const SLIP_MAX_FRACTION: f64 = 0.4;

/// The Maxwell slip model (1.6)–(1.7) with its block positions.
#[derive(Clone, Debug, PartialEq)]
pub struct MaxwellSlip {
    centre: f64,
    gain: f64,
    k: Vec<f64>,
    delta: Vec<f64>,
    xb: Vec<f64>,
    last: f64,
}

impl MaxwellSlip {
    /// The model of `params` for inputs in [0, v_max]; errors name keys under
    /// `stage.maxwell_slip`.
    pub fn new(params: &MaxwellSlipParams, v_max: f64) -> Result<Self, ConfigError> {
        Self::new_at(params, v_max, PATH)
    }

    /// As [`Self::new`], with errors naming keys under `path`.
    pub fn new_at(p: &MaxwellSlipParams, v_max: f64, path: &str) -> Result<Self, ConfigError> {
        check_v_max(v_max)?;
        let half = 0.5 * v_max;
        let generated = p.stiffness.is_empty();
        let (k, delta) = if generated {
            if !p.break_force_v.is_empty() {
                return Err(ConfigError::invalid(
                    format!("{path}.break_force_v"),
                    "explicit break forces need explicit stiffness of the same length (1.6)",
                ));
            }
            let n = check_count(path, &MS_ELEMENTS, p.elements)?;
            let dmax = check(
                path,
                &MS_SLIP_MAX_V,
                p.slip_max_v.unwrap_or(SLIP_MAX_FRACTION * v_max),
            )?;
            let g = check(path, &MS_LOOP_WIDTH, p.loop_width)?;
            let delta: Vec<f64> = (1..=n).map(|i| i as f64 * dmax / n as f64).collect();
            // With unit total stiffness: the force at x = 0 on the ascending
            // branch of the major loop (from −v_c, every spring at −δ_i) and at
            // x = v_c; F scales with Σk, so Σk follows from the loop width.
            // (An element with δ ≥ v_c never slips within the range: e = x.)
            let f0: f64 = delta
                .iter()
                .map(|&d| if d >= half { 0.0 } else { f64::min(half - d, d) } / n as f64)
                .sum();
            let fc: f64 = delta.iter().map(|&d| f64::min(d, half) / n as f64).sum();
            // gap/v_max = a Σk 2 f0 / v_max with a = v_c/(v_c − Σk fc).
            let ktot = if g == 0.0 {
                0.0
            } else if f0 > 0.0 {
                2.0 * half * g / (2.0 * f0 + 2.0 * g * fc)
            } else {
                return Err(ConfigError::invalid(
                    format!("{path}.slip_max_v"),
                    "no element slips back before mid-range: the loop does not open (1.6)",
                ));
            };
            if ktot >= 1.0 {
                return Err(ConfigError::invalid(
                    format!("{path}.loop_width"),
                    format!(
                        "needs a total stiffness Σk = {ktot:.3} ≥ 1: H would fall while v rises; lower loop_width or raise slip_max_v"
                    ),
                ));
            }
            (alloc::vec![ktot / n as f64; n], delta)
        } else {
            if p.break_force_v.len() != p.stiffness.len() {
                return Err(ConfigError::invalid(
                    format!("{path}.break_force_v"),
                    format!(
                        "needs one break force per element: {} stiffness, {} break_force_v (1.6)",
                        p.stiffness.len(),
                        p.break_force_v.len()
                    ),
                ));
            }
            if p.stiffness.len() > MAX_ELEMENTS {
                return Err(out_of_range(
                    format!("{path}.stiffness"),
                    p.stiffness.len() as f64,
                    format!("at most {MAX_ELEMENTS} elements"),
                    "(1.7)",
                ));
            }
            for (i, &k) in p.stiffness.iter().enumerate() {
                if !(k.is_finite() && k > 0.0) {
                    return Err(out_of_range(
                        format!("{path}.stiffness[{i}]"),
                        k,
                        "(0, 1)",
                        "(1.7)",
                    ));
                }
            }
            for (i, &f) in p.break_force_v.iter().enumerate() {
                if !(f.is_finite() && f >= 0.0) {
                    return Err(out_of_range(
                        format!("{path}.break_force_v[{i}]"),
                        f,
                        "[0, inf)",
                        "(1.6)",
                    ));
                }
            }
            let ktot: f64 = p.stiffness.iter().sum();
            if ktot >= 1.0 {
                return Err(out_of_range(
                    format!("{path}.stiffness"),
                    ktot,
                    "Σk in (0, 1): otherwise H falls while v rises",
                    "(1.7)",
                ));
            }
            let delta = p
                .stiffness
                .iter()
                .zip(&p.break_force_v)
                .map(|(k, f)| f / k)
                .collect();
            (p.stiffness.clone(), delta)
        };
        let n = k.len();
        let mut m = Self {
            centre: half,
            gain: 1.0,
            k,
            delta,
            xb: alloc::vec![0.0; n],
            last: half,
        };
        // Normalise on the steady major loop (one cycle: play operators wipe out).
        m.update(0.0);
        m.update(v_max);
        m.update(0.0);
        let hi = m.update(v_max);
        let lo = m.update(0.0);
        m.gain = v_max / (hi - lo);
        m.reset();
        Ok(m)
    }

    /// The spring force F of (1.7) at centred input x, moving the blocks by (1.6).
    #[inline]
    fn force(&mut self, x: f64) -> f64 {
        let mut f = 0.0;
        for ((xb, &k), &d) in self.xb.iter_mut().zip(&self.k).zip(&self.delta) {
            // (1.6): the block sticks while k|x − x_b| < μN (|x − x_b| < δ),
            // otherwise it slides with the spring at its break force: the
            // play operator (1.3) on the block position.
            *xb = play(x, d, *xb);
            f += k * (x - *xb);
        }
        f
    }

    /// Advances to input `v` (V) and returns H\[v\] = v_c + a (x − F) (V). A
    /// non-finite `v` leaves the state as it is and returns the last output.
    #[inline]
    pub fn update(&mut self, v: f64) -> f64 {
        if v.is_finite() {
            let x = v - self.centre;
            let f = self.force(x);
            self.last = self.centre + self.gain * (x - f);
        }
        self.last
    }

    /// Back to the virgin state: springs relaxed at v = v_c.
    pub fn reset(&mut self) {
        self.xb.iter_mut().for_each(|x| *x = 0.0);
        self.last = self.centre;
    }

    /// The spring stiffnesses k_i.
    pub fn stiffness(&self) -> &[f64] {
        &self.k
    }

    /// The slip stretches δ_i = μ_i N_i / k_i, V.
    pub fn slip(&self) -> &[f64] {
        &self.delta
    }

    /// The output gain a.
    pub fn gain(&self) -> f64 {
        self.gain
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::stage::hysteresis::prandtl_ishlinskii::{PiParams, PrandtlIshlinskii};
    use crate::stage::hysteresis::testutil::*;

    const VMAX: f64 = 65.0;

    fn model() -> MaxwellSlip {
        MaxwellSlip::new(&MaxwellSlipParams::default(), VMAX).unwrap()
    }

    /// The major loop spans [0, v_max], counter-clockwise, with the configured width.
    #[test]
    fn major_loop_spans_range() {
        let mut m = model();
        let (up, down) = major_loop(|v| m.update(v), VMAX, 200);
        assert!(up[0].abs() < 1e-9 && down[0].abs() < 1e-9);
        assert!((up[200] - VMAX).abs() < 1e-9);
        for i in 1..200 {
            assert!(up[i] < down[i], "{i}");
        }
        let gap = max_gap(&up, &down) / VMAX;
        assert!((gap - 0.12).abs() < 1e-9, "{gap}");
    }

    /// Minor loops lie inside the major loop.
    #[test]
    fn minor_loop_inside_major() {
        let mut m = model();
        let (up, down) = major_loop(|v| m.update(v), VMAX, 200);
        minor_inside_major(|v| m.update(v), &up, &down, VMAX, 200);
    }

    /// The initial loading curve from relaxed springs lies between the branches.
    #[test]
    fn initial_loading_curve_between_branches() {
        let mut m = model();
        let (up, down) = major_loop(|v| m.update(v), VMAX, 200);
        m.reset();
        initial_curve_between(|v| m.update(v), &up, &down, VMAX, 200);
    }

    /// Rate independence: the same turning points sampled at different rates give the same output.
    #[test]
    fn rate_independent() {
        let mut a = model();
        let mut b = model();
        rate_independence(|v| a.update(v), |v| b.update(v), VMAX, 1e-12);
    }

    /// The force (1.7) of a single element saturates at its break force μN.
    #[test]
    fn single_element_force_saturates() {
        let p = MaxwellSlipParams {
            stiffness: alloc::vec![0.5],
            break_force_v: alloc::vec![2.0],
            ..MaxwellSlipParams::default()
        };
        let mut m = MaxwellSlip::new(&p, VMAX).unwrap();
        assert_eq!(m.slip(), &[4.0]);
        let c = 0.5 * VMAX;
        assert!((m.force(1.0) - 0.5).abs() < 1e-15); // stuck: k x
        assert!((m.force(20.0) - 2.0).abs() < 1e-15); // sliding: μN
        assert!((m.force(17.0) - 0.5).abs() < 1e-15); // back 3 V: stuck again
        assert!((m.force(-c) + 2.0).abs() < 1e-15);
    }

    /// H equals the PI model with K = a(1 − Σk), d_i = a k_i, r_i = δ_i.
    #[test]
    fn equals_prandtl_ishlinskii_with_mapped_parameters() {
        let mut m = model();
        let a = m.gain();
        let ktot: f64 = m.stiffness().iter().sum();
        let pi = PiParams {
            thresholds_v: m.slip().to_vec(),
            weights: m.stiffness().iter().map(|k| a * k).collect(),
            linear_gain: Some(a * (1.0 - ktot)),
            ..PiParams::default()
        };
        let mut p = PrandtlIshlinskii::new(&pi, VMAX).unwrap();
        let mut worst: f64 = 0.0;
        for v in wander_path(VMAX, 3000, 2) {
            worst = worst.max((m.update(v) - p.update(v)).abs());
        }
        assert!(worst < 1e-9, "{worst}");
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
        let d = MaxwellSlipParams::default;
        let cases = [
            (
                MaxwellSlipParams { elements: 0, ..d() },
                "stage.maxwell_slip.elements",
            ),
            (
                MaxwellSlipParams {
                    loop_width: 0.6,
                    ..d()
                },
                "stage.maxwell_slip.loop_width",
            ),
            (
                MaxwellSlipParams {
                    slip_max_v: Some(0.0),
                    ..d()
                },
                "stage.maxwell_slip.slip_max_v",
            ),
            (
                MaxwellSlipParams {
                    stiffness: alloc::vec![0.6, 0.6],
                    break_force_v: alloc::vec![1.0, 1.0],
                    ..d()
                },
                "stage.maxwell_slip.stiffness",
            ),
            (
                MaxwellSlipParams {
                    stiffness: alloc::vec![0.1],
                    break_force_v: alloc::vec![-1.0],
                    ..d()
                },
                "stage.maxwell_slip.break_force_v[0]",
            ),
            (
                MaxwellSlipParams {
                    stiffness: alloc::vec![0.1],
                    ..d()
                },
                "stage.maxwell_slip.break_force_v",
            ),
        ];
        for (p, path) in cases {
            let e = MaxwellSlip::new(&p, VMAX).unwrap_err();
            assert_eq!(e.path(), path, "{e}");
        }
    }

    proptest::proptest! {
        /// No NaN and bounded output for any valid parameters and input path.
        #[test]
        fn finite_for_valid_parameters(
            n in 1usize..40,
            dmax in 0.01f64..0.49,
            g in 0.0f64..0.3,
            seed in 0u64..1000,
        ) {
            let p = MaxwellSlipParams {
                elements: n,
                slip_max_v: Some(dmax * VMAX),
                loop_width: g,
                ..MaxwellSlipParams::default()
            };
            if let Ok(mut m) = MaxwellSlip::new(&p, VMAX) {
                for v in wander_path(VMAX, 300, seed) {
                    let h = m.update(v);
                    proptest::prop_assert!(h.is_finite() && h > -VMAX && h < 2.0 * VMAX, "{v} -> {h}");
                }
            }
        }
    }
}
