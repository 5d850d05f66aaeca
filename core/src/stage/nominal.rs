//! The `nominal` preset: the stage IS the ARX model (2.1), the plant the
//! theorems speak of. Forces enter as p_k; no hysteresis, creep or
//! quantisation; sensor noise only if `noise_um` is given.

use super::{Stage, StageConfig, StageError, StageInfo, StageLimits};
use crate::arx::{ArxModel, MAX_ORDER};
use crate::error::ConfigError;
use crate::rng::Rng;

/// The nominal preset's actuator range, V: wide enough never to bind on the
/// thesis's trajectories (spec: -10..100 V).
pub const NOMINAL_U_RANGE: (f64, f64) = (-10.0, 100.0);

/// `y_{k+1} = −Σ a_i y_{k−i+1} + Σ b_j u_{k−j+1} + p_k` (2.1) with p_k the
/// experiment's external forces at t = kTs.
#[derive(Clone, Debug)]
pub struct NominalStage {
    a: [f64; MAX_ORDER],
    b: [f64; MAX_ORDER],
    n: usize,
    m: usize,
    /// `y[i] = y_{k−i}`.
    y: [f64; MAX_ORDER],
    /// `u[j] = u_{k−j}` once written.
    u: [f64; MAX_ORDER],
    k: usize,
    ts: f64,
    cfg_forces: alloc::vec::Vec<super::DisturbanceConfig>,
    /// Extra pulses from [`Stage::hit`]: (until_k, amplitude).
    hit: (usize, f64),
    noise: f64,
    rng: Rng,
    range: (f64, f64),
}

impl NominalStage {
    /// The nominal plant of `cfg` (its `model`, default (2.2)) at rest.
    pub fn new(cfg: &StageConfig, ts: f64) -> Result<Self, ConfigError> {
        use super::HysteresisKind;
        cfg.validate()?;
        if let Some(h) = cfg.hysteresis
            && h != HysteresisKind::None
        {
            return Err(ConfigError::invalid(
                "stage.hysteresis",
                "the nominal preset is the linear model (2.1); use preset = \"ps1h80\" for hysteresis",
            ));
        }
        if cfg.creep == Some(true) {
            return Err(ConfigError::invalid(
                "stage.creep",
                "the nominal preset is the linear model (2.1); use preset = \"ps1h80\" for creep",
            ));
        }
        // Validated with `cfg` when given; (2.2) is valid.
        let model = cfg.model.clone().unwrap_or_else(ArxModel::thesis);
        let mut a = [0.0; MAX_ORDER];
        let mut b = [0.0; MAX_ORDER];
        a[..model.n()].copy_from_slice(&model.a);
        b[..model.m()].copy_from_slice(&model.b);
        Ok(Self {
            a,
            b,
            n: model.n(),
            m: model.m(),
            y: [0.0; MAX_ORDER],
            u: [0.0; MAX_ORDER],
            k: 0,
            ts,
            cfg_forces: cfg.disturbance.clone(),
            hit: (0, 0.0),
            noise: cfg.noise_um.unwrap_or(0.0),
            rng: Rng::stream(cfg.seed, 1),
            range: cfg.u_range(),
        })
    }

    /// `p − Σᵢ aᵢ yᵢ + Σⱼ bⱼ uⱼ` of (2.1), the terms in that order, for
    /// n = N and m = M.
    #[inline(always)]
    fn arx<const N: usize, const M: usize>(&self, p: f64) -> f64 {
        let mut y_next = p;
        for i in 0..N {
            y_next -= self.a[i] * self.y[i];
        }
        for j in 0..M {
            y_next += self.b[j] * self.u[j];
        }
        y_next
    }

    /// [`NominalStage::arx`] for any order.
    #[inline]
    fn arx_general(&self, p: f64) -> f64 {
        let mut y_next = p;
        for i in 0..self.n {
            y_next -= self.a[i] * self.y[i];
        }
        for j in 0..self.m {
            y_next += self.b[j] * self.u[j];
        }
        y_next
    }

    fn p(&self, k: usize) -> f64 {
        let t = k as f64 * self.ts;
        let mut p: f64 = self.cfg_forces.iter().map(|d| d.value(t)).sum();
        if k < self.hit.0 {
            p += self.hit.1;
        }
        p
    }
}

/// The nominal stage's travel, ±µm (a kilometre: no linear model of a
/// piezo stage gets there unless it diverges). A reading past it trips the
/// run, so e stays below ~1e9 µm and every metric finite (e² summed over
/// the longest run < 1e26; the ITAE (4.25) < 1e18 µm·s²).
pub const NOMINAL_TRAVEL_UM: f64 = 1e9;

impl Stage for NominalStage {
    fn info(&self) -> StageInfo {
        StageInfo {
            name: "sim:nominal",
            limits: StageLimits {
                u_min_v: self.range.0,
                u_max_v: self.range.1,
                u_safe_v: self.range.0.max(0.0).min(self.range.1),
                // The linear model of the theorems has no slew limit and no
                // travel of its own; a diverging loop trips once |y| passes
                // NOMINAL_TRAVEL_UM, before y overflows and the metrics with it.
                slew_v_per_s: f64::INFINITY,
                y_min_um: -NOMINAL_TRAVEL_UM,
                y_max_um: NOMINAL_TRAVEL_UM,
            },
            timing: super::StageTiming::Simulated,
        }
    }

    #[inline(always)]
    fn read(&mut self) -> Result<f64, StageError> {
        let mut y = self.y[0];
        if self.noise > 0.0 {
            y += self.noise * self.rng.normal();
        }
        Ok(y)
    }

    #[inline(always)]
    fn write(&mut self, u_v: f64) -> Result<(), StageError> {
        self.u.copy_within(0..MAX_ORDER - 1, 1);
        self.u[0] = u_v;
        let p = self.p(self.k);
        // The thesis's order (2, 2) with its loops unrolled; the same sums
        // in the same order as the general loops.
        let y_next = if (self.n, self.m) == (2, 2) {
            self.arx::<2, 2>(p)
        } else {
            self.arx_general(p)
        };
        self.y.copy_within(0..MAX_ORDER - 1, 1);
        self.y[0] = y_next;
        self.k += 1;
        Ok(())
    }

    fn concrete(&mut self) -> Option<super::Concrete<'_>> {
        Some(super::Concrete::Nominal(self))
    }

    fn hit(&mut self, amplitude_um: f64, duration_s: f64) -> bool {
        let width = libm::round(duration_s / self.ts).max(1.0) as usize;
        self.hit = (self.k + width, amplitude_um);
        true
    }
}
