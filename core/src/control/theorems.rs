//! The numbers of the sliding-mode theorems, for the laws whose switching
//! term makes them nonlinear: Theorem 3.1 (DSMC) and Theorem 3.3 (PPF-DSMC).

use serde::Serialize;

use crate::control::ppf_dsmc;
use crate::metrics::MetricSpec;

/// The numbers of Theorem 3.1 for DSMC (3.1)–(3.12).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DsmcBounds {
    /// ε of (3.6), µm.
    pub epsilon_um: f64,
    /// K_sw, µm.
    pub k_sw: f64,
    /// γ = K_sw − ε (3.8); the theorem needs γ > 0.
    pub gamma_um: f64,
    /// True when γ > 0.
    pub theorem_applies: bool,
    /// The quasi-sliding band |S| < 2ε + γ (3.11), µm.
    pub band_um: f64,
    /// The ultimate error bound (2ε + γ)/(1 − λ) (3.12), µm.
    pub error_bound_um: f64,
}

/// The numbers of Theorem 3.3 for PPF-DSMC (3.47)–(3.108).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PpfBounds {
    /// `modified` or `conventional`.
    pub zone: &'static str,
    /// ε of (3.72), µm.
    pub epsilon_um: f64,
    /// K_sw, µm.
    pub k_sw: f64,
    /// K_min = ε + γ (3.72), µm.
    pub k_sw_min: f64,
    /// K_max (3.73), µm.
    pub k_sw_max: f64,
    /// True when K_min < K_max (the window (3.71) exists).
    pub window_open: bool,
    /// True when K_min < K_sw < K_max.
    pub k_sw_in_window: bool,
    /// e_0 = y_{d,0} (the stage starts at rest), µm.
    pub e0_um: f64,
    /// The initial zone: `(−δ̲0 μ0 + γ, δ̄0 μ0 − γ)` (Theorem 3.3), or
    /// `(−δ̲ μ0, δ̄ μ0)` (3.50) for the conventional zone, µm.
    pub initial_zone_um: [f64; 2],
    /// True when e_0 lies inside it.
    pub initial_zone_ok: bool,
    /// The zone at k → ∞, µm: `(−μ∞ + γ, μ∞ − γ)` (modified) or `(−δ̲ μ∞, δ̄ μ∞)`.
    pub final_zone_um: [f64; 2],
    /// Θ_min, Θ_max (3.95)–(3.96).
    pub theta: [f64; 2],
    /// The QSMB (3.76)–(3.77) at steady state with e = 0 (τ = δ̲/δ̄, Θ and Γ
    /// at their limits): [QSMB_N, QSMB_P]; QSMB_P is infinite (null) when
    /// Γ ≤ 2 K_sw Θ.
    pub steady_qsmb: [Option<f64>; 2],
    /// The steady-state offset μ∞(δ̄ − δ̲)/2 of the conventional zone (3.55),
    /// 0 for the modified zone (3.62), µm.
    pub offset_um: f64,
}

/// What each figure of [`DsmcBounds`] is, in its fields' order: the lab's
/// Analysis tab shows these labels and units instead of the keys.
pub static DSMC_BOUNDS_SPECS: &[MetricSpec] = &[
    MetricSpec::new(
        "epsilon_um",
        "ε",
        "µm",
        "(3.6)",
        "bound of the estimate error |p̃|",
    ),
    MetricSpec::new("k_sw", "K_sw", "µm", "(3.1)", "switching gain"),
    MetricSpec::new(
        "gamma_um",
        "γ = K_sw − ε",
        "µm",
        "(3.8)",
        "the theorem needs γ > 0",
    ),
    MetricSpec::new(
        "theorem_applies",
        "Theorem 3.1 applies",
        "",
        "(3.8)",
        "γ > 0",
    ),
    MetricSpec::new(
        "band_um",
        "quasi-sliding band 2ε + γ",
        "µm",
        "(3.11)",
        "|S| stays below it",
    ),
    MetricSpec::new(
        "error_bound_um",
        "ultimate error bound",
        "µm",
        "(3.12)",
        "(2ε + γ)/(1 − λ)",
    ),
];

/// What each figure of [`PpfBounds`] is, in its fields' order (see
/// [`DSMC_BOUNDS_SPECS`]).
pub static PPF_BOUNDS_SPECS: &[MetricSpec] = &[
    MetricSpec::new(
        "zone",
        "zone",
        "",
        "(3.50), (3.62)",
        "modified or conventional prescribed performance zone",
    ),
    MetricSpec::new(
        "epsilon_um",
        "ε",
        "µm",
        "(3.72)",
        "bound of the estimate error",
    ),
    MetricSpec::new("k_sw", "K_sw", "µm", "", "switching gain"),
    MetricSpec::new(
        "k_sw_min",
        "K_min = ε + γ",
        "µm",
        "(3.72)",
        "lower end of the K_sw window",
    ),
    MetricSpec::new(
        "k_sw_max",
        "K_max",
        "µm",
        "(3.73)",
        "upper end of the K_sw window",
    ),
    MetricSpec::new("window_open", "window open", "", "(3.71)", "K_min < K_max"),
    MetricSpec::new(
        "k_sw_in_window",
        "K_sw in the window",
        "",
        "(3.71)",
        "K_min < K_sw < K_max",
    ),
    MetricSpec::new(
        "e0_um",
        "e₀ = y_d,0",
        "µm",
        "",
        "the initial error (the stage starts at rest)",
    ),
    MetricSpec::new(
        "initial_zone_um",
        "initial zone",
        "µm",
        "Theorem 3.3",
        "where e₀ must lie",
    ),
    MetricSpec::new(
        "initial_zone_ok",
        "e₀ inside the initial zone",
        "",
        "Theorem 3.3",
        "",
    ),
    MetricSpec::new(
        "final_zone_um",
        "final zone (k → ∞)",
        "µm",
        "(3.62)",
        "the zone the error settles in",
    ),
    MetricSpec::new("theta", "Θ_min, Θ_max", "", "(3.95)–(3.96)", ""),
    MetricSpec::new(
        "steady_qsmb",
        "steady QSMB_N, QSMB_P",
        "µm",
        "(3.76)–(3.77)",
        "null: infinite",
    ),
    MetricSpec::new(
        "offset_um",
        "steady-state offset",
        "µm",
        "(3.55)",
        "μ∞(δ̄ − δ̲)/2, 0 for the modified zone",
    ),
];

/// Theorem 3.1's numbers for DSMC with λ, K_sw and the estimate-error bound ε.
pub fn dsmc_bounds(lambda: f64, k_sw: f64, epsilon: f64) -> DsmcBounds {
    let gamma = k_sw - epsilon;
    let band = 2.0 * epsilon + gamma;
    DsmcBounds {
        epsilon_um: epsilon,
        k_sw,
        gamma_um: gamma,
        theorem_applies: gamma > 0.0,
        band_um: band,
        error_bound_um: band / (1.0 - lambda),
    }
}

/// Theorem 3.3's numbers for the PPF-DSMC parameters `p`, ε and e_0.
pub fn ppf_bounds(p: &ppf_dsmc::PpfParams, epsilon: f64, e0: f64) -> PpfBounds {
    let modified = p.zone == ppf_dsmc::Zone::Modified;
    let (du, dl, mu0, g, lam) = (p.delta_upper0, p.delta_lower0, p.mu0, p.gamma, p.lambda);
    let k_sw_min = epsilon + g;
    let k_sw_max = p.k_sw_max();
    let initial = if modified {
        [-dl * mu0 + g, du * mu0 - g]
    } else {
        [-dl * mu0, du * mu0]
    };
    let final_zone = if modified {
        [-p.mu_inf + g, p.mu_inf - g]
    } else {
        [-dl * p.mu_inf, du * p.mu_inf]
    };
    // (3.95)–(3.96) with (δ̄ + δ̲) the initial values.
    let w0 = (du + dl) * mu0;
    let theta = [
        lam * g / (w0 - g) + 2.0 - lam,
        lam * (w0 - g) / g + 2.0 - lam,
    ];
    // Steady state with e = 0: τ = δ̲_∞/δ̄_∞ (3.64), Θ = λτ + 2 − λ (3.78),
    // Γ = (δ̄_∞ + δ̲_∞) μ∞ (3.98).
    let (d_up, d_lo) = if modified { (1.0, 1.0) } else { (du, dl) };
    let tau = d_lo / d_up;
    let th = lam * tau + 2.0 - lam;
    let gam = (d_up + d_lo) * p.mu_inf;
    let k = p.k_sw;
    let qn = -2.0 * k * th * th / (gam + 2.0 * k * th);
    let qp_den = gam - 2.0 * k * th;
    let qp = (qp_den > 0.0).then(|| 2.0 * k * th * th / qp_den);
    PpfBounds {
        zone: if modified { "modified" } else { "conventional" },
        epsilon_um: epsilon,
        k_sw: k,
        k_sw_min,
        k_sw_max,
        window_open: k_sw_min < k_sw_max,
        k_sw_in_window: k_sw_min < k && k < k_sw_max,
        e0_um: e0,
        initial_zone_ok: initial[0] < e0 && e0 < initial[1],
        initial_zone_um: initial,
        final_zone_um: final_zone,
        theta,
        steady_qsmb: [Some(qn), qp],
        offset_um: if modified {
            0.0
        } else {
            p.mu_inf * (du - dl) / 2.0
        },
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use alloc::string::String;
    use alloc::vec::Vec;

    /// Every figure the bounds serialise has its spec, in the fields' order.
    #[cfg(feature = "text")]
    #[test]
    fn every_bound_has_its_spec() {
        let keys = |v: serde_json::Value| -> Vec<String> {
            v.as_object()
                .map(|o| o.keys().cloned().collect())
                .unwrap_or_default()
        };
        let specs = |s: &[MetricSpec]| -> Vec<String> {
            let mut k: Vec<String> = s.iter().map(|m| m.key.into()).collect();
            k.sort();
            k
        };
        let mut d = keys(serde_json::to_value(dsmc_bounds(0.5, 0.1, 0.01)).unwrap());
        d.sort();
        assert_eq!(d, specs(DSMC_BOUNDS_SPECS));
        let p = ppf_bounds(&ppf_dsmc::PpfParams::table_3_1(), 0.0, 2.0);
        let mut k = keys(serde_json::to_value(p).unwrap());
        k.sort();
        assert_eq!(k, specs(PPF_BOUNDS_SPECS));
    }
}
