//! Creep of the piezo stack (Sec. 1.2.2): the slow drift of the displacement
//! under a constant input voltage (Fig. 1.2(b)).
//!
//! The thesis describes creep only qualitatively. Real stacks follow the
//! logarithmic law `y(t) ≈ y₀ (1 + γ log₁₀(t/t₀))` with γ of 1–2 % per decade
//! of time. A logarithm is not a finite-state system, so the model here is
//! its standard finite-state approximation: a bank of first-order elements
//! with time constants spread evenly over decades,
//!
//! `c(t) = Σᵢ gᵢ xᵢ(t)`, `τᵢ ẋᵢ = h(t) − xᵢ`, `τᵢ = τ_min · 10^{i/ρ}`, `gᵢ = γ/ρ`,
//!
//! driven by the hysteresis output h (effective voltage, V) and added to it:
//! the mechanics sees `h + c`. With ρ elements per decade, a step of h gives
//! `Σᵢ gᵢ (1 − e^{−t/τᵢ})`, whose slope in log₁₀ t is
//! `γ ln10 · (1/ρ) Σᵢ (t/τᵢ) e^{−t/τᵢ} ≈ γ` for τ_min ≪ t ≪ τ_max (the sum over a
//! log-spaced grid approximates ∫ e^{−x} dx = ρ/ln10 per unit of ln): the
//! drift per decade is γ of the step, with a ripple of a few per cent of γ for
//! ρ = 2.
//!
//! Every element is slow against the sample period (τ_min ≥ 2 ms by
//! validation, 0.5 s by default, against Ts = 0.5 ms): the bank is updated
//! once per sample, not per sub-step, by the exact discretisation for an
//! input held over the sample (`xᵢ += (1 − e^{−Ts/τᵢ})(h − xᵢ)`, factors
//! computed at construction), with h the hysteresis output at the end of the
//! sample; its output is then held over the next sample. That costs nine
//! multiply-adds a sample with the defaults (4 decades, 2 elements a decade).

use alloc::format;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::params::{Bound, FieldSpec, in_range};

use super::fields::{
    CREEP_ELEMENTS_PER_DECADE, CREEP_RATE_PER_DECADE, CREEP_TAU_MAX_S, CREEP_TAU_MIN_S,
};

/// The largest number of first-order elements of the bank (fixed array).
pub const MAX_ELEMENTS: usize = 32;

/// Parameters of the creep model (a `[stage.creep_model]` table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CreepParams {
    /// γ: drift per decade of time, as a fraction of the step (0.015 = 1.5 %
    /// of the step per decade); typical 0.01–0.02, allowed [0, 0.1].
    pub rate_per_decade: f64,
    /// The fastest element's time constant, s: creep starts being visible
    /// about this long after a step; default 0.5 s, allowed [0.002, 1000].
    /// Chosen (the thesis gives no creep data): 0.5 s keeps the fast end of
    /// the bank out of the identification's 10–50 ms holds (Sec. 2.3.2);
    /// with 0.1 s the 2nd-order ARX fit absorbed the creep by pulling a1 from
    /// 0.20 to 0.10, which the mechanics then had to compensate by a lower
    /// damping that made the sliding-mode laws ring (docs/calibration.md).
    pub tau_min_s: f64,
    /// The slowest element's time constant, s: creep stops after a few of
    /// these; default 1000 s, allowed (tau_min_s, 1e7].
    pub tau_max_s: f64,
    /// ρ: elements per decade of time constant; default 2, allowed 1..=8
    /// (at most 32 elements in all).
    pub elements_per_decade: u32,
}

impl CreepParams {
    /// The defaults (what an absent key or table means): the one place
    /// they are written; the field specs (`stage::fields`) read these values.
    pub const DEFAULT: Self = Self {
        rate_per_decade: 0.015,
        tau_min_s: 0.5,
        tau_max_s: 1000.0,
        elements_per_decade: 2,
    };
}

impl Default for CreepParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl CreepParams {
    /// Checks every value against its spec (`stage::fields`); errors name
    /// `stage.creep_model.<key>`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let path = |f: &FieldSpec| format!("stage.creep_model.{}", f.spec.name);
        let g = self.rate_per_decade;
        CREEP_RATE_PER_DECADE
            .spec
            .check_real(path(&CREEP_RATE_PER_DECADE), g)?;
        let t0 = self.tau_min_s;
        CREEP_TAU_MIN_S
            .spec
            .check_real(path(&CREEP_TAU_MIN_S), t0)?;
        // τ_max: above τ_min (a rule between keys) and within its spec.
        let t1 = self.tau_max_s;
        let (_, max) = CREEP_TAU_MAX_S.spec.real_limits();
        if !in_range(t1, Bound::Open(t0), max) {
            let hi = match max {
                Bound::Closed(x) | Bound::Open(x) => format!("{x:e}"),
                Bound::None => "inf".into(),
            };
            return Err(ConfigError::OutOfRange {
                path: path(&CREEP_TAU_MAX_S),
                value: t1,
                range: format!("(tau_min_s = {t0}, {hi}]"),
                equation: CREEP_TAU_MAX_S.spec.equation,
            });
        }
        let rho = self.elements_per_decade;
        let (lo, hi) = CREEP_ELEMENTS_PER_DECADE.spec.int_limits();
        if !(lo..=hi).contains(&i64::from(rho)) {
            return Err(ConfigError::OutOfRange {
                path: path(&CREEP_ELEMENTS_PER_DECADE),
                value: f64::from(rho),
                range: format!("{lo}..={hi}"),
                equation: CREEP_ELEMENTS_PER_DECADE.spec.equation,
            });
        }
        let n = self.count();
        if n > MAX_ELEMENTS {
            return Err(ConfigError::invalid(
                "stage.creep_model.elements_per_decade",
                format!(
                    "gives {n} elements over {:.1} decades (tau_min_s..tau_max_s); at most {MAX_ELEMENTS}",
                    libm::log10(t1 / t0)
                ),
            ));
        }
        Ok(())
    }

    /// Number of elements: one every 1/ρ decade from τ_min, up to τ_max
    /// inclusive (rounded to the nearest grid point).
    pub fn count(&self) -> usize {
        let decades = libm::log10(self.tau_max_s / self.tau_min_s);
        let n = libm::round(decades * f64::from(self.elements_per_decade)) + 1.0;
        if n.is_finite() && n >= 1.0 {
            n as usize
        } else {
            1
        }
    }
}

/// The bank of first-order creep elements, with its state.
#[derive(Clone, Debug)]
pub struct Creep {
    /// `1 − e^{−Ts/τᵢ}`.
    alpha: [f64; MAX_ELEMENTS],
    /// `xᵢ`, V.
    x: [f64; MAX_ELEMENTS],
    /// `gᵢ = γ/ρ`.
    g: f64,
    n: usize,
    /// `c = g Σ xᵢ`, the current creep output, V.
    out: f64,
}

impl Creep {
    /// The bank of validated `p`, updated every `ts` seconds, at rest.
    pub fn new(p: &CreepParams, ts: f64) -> Result<Self, ConfigError> {
        p.validate()?;
        let n = p.count();
        let rho = f64::from(p.elements_per_decade);
        let mut alpha = [0.0; MAX_ELEMENTS];
        for (i, a) in alpha.iter_mut().enumerate().take(n) {
            let tau = p.tau_min_s * libm::pow(10.0, i as f64 / rho);
            *a = -libm::expm1(-ts / tau);
        }
        Ok(Self {
            alpha,
            x: [0.0; MAX_ELEMENTS],
            g: p.rate_per_decade / rho,
            n,
            out: 0.0,
        })
    }

    /// The creep output c (V of effective voltage) held over the current sample.
    #[inline]
    pub fn output(&self) -> f64 {
        self.out
    }

    /// Advances the bank by one sample with the input `h` (V) it reached and
    /// returns the new output c.
    #[inline]
    pub fn update(&mut self, h: f64) -> f64 {
        let mut s = 0.0;
        let n = self.n.min(MAX_ELEMENTS);
        for (x, a) in self.x[..n].iter_mut().zip(&self.alpha[..n]) {
            *x += a * (h - *x);
            s += *x;
        }
        self.out = self.g * s;
        self.out
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True for a bank of no element (never: validation gives at least one).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.x = [0.0; MAX_ELEMENTS];
        self.out = 0.0;
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Under a held unit input the bank drifts by γ (±10 %) per decade of
    /// time for every decade well inside [τ_min, τ_max] (the log(t) law).
    #[test]
    fn drift_per_decade_is_gamma() {
        // The law holds for τ_min ≪ t ≪ τ_max: a bank from 0.1 s, read from 0.1 s.
        let p = CreepParams {
            tau_min_s: 0.1,
            ..CreepParams::default()
        };
        // The update is exact for any step: 1 ms steps, 2000 s of time.
        let ts = 1e-3;
        let mut c = Creep::new(&p, ts).unwrap();
        let mut t = 0.0;
        let mut at = [0.0; 6]; // c at 0.1, 1, 10, 100 s, 1000 s
        let marks = [0.1, 1.0, 10.0, 100.0];
        let mut j = 0;
        for k in 1..=100_000 {
            let out = c.update(1.0);
            t = k as f64 * ts;
            if j < marks.len() && (t - marks[j]).abs() < 1e-9 {
                at[j] = out;
                j += 1;
            }
        }
        assert!(t > 99.0);
        for w in at[..marks.len()].windows(2) {
            let d = w[1] - w[0];
            assert!(
                (d - p.rate_per_decade).abs() < 0.1 * p.rate_per_decade,
                "drift per decade {d}, gamma {}",
                p.rate_per_decade
            );
        }
    }

    /// With γ = 0 the bank is silent.
    #[test]
    fn zero_rate_no_drift() {
        let p = CreepParams {
            rate_per_decade: 0.0,
            ..CreepParams::default()
        };
        let mut c = Creep::new(&p, 5e-4).unwrap();
        for _ in 0..1000 {
            assert_eq!(c.update(3.0), 0.0);
        }
    }

    /// Out-of-range values are refused with the key path.
    #[test]
    fn bad_values_named() {
        let bad = [
            (
                CreepParams {
                    rate_per_decade: -0.1,
                    ..CreepParams::default()
                },
                "stage.creep_model.rate_per_decade",
            ),
            (
                CreepParams {
                    tau_min_s: f64::NAN,
                    ..CreepParams::default()
                },
                "stage.creep_model.tau_min_s",
            ),
            (
                CreepParams {
                    tau_max_s: 0.001,
                    ..CreepParams::default()
                },
                "stage.creep_model.tau_max_s",
            ),
            (
                CreepParams {
                    elements_per_decade: 0,
                    ..CreepParams::default()
                },
                "stage.creep_model.elements_per_decade",
            ),
            (
                CreepParams {
                    elements_per_decade: 8,
                    tau_min_s: 0.002,
                    tau_max_s: 1e7,
                    ..CreepParams::default()
                },
                "stage.creep_model.elements_per_decade",
            ),
        ];
        for (p, path) in bad {
            assert_eq!(p.validate().unwrap_err().path(), path);
        }
    }
}
