//! Tracking metrics exactly as the experiment format defines them.

use serde::{Deserialize, Serialize};

/// The figures of one run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// RMS of e over the whole run, µm.
    pub rmste_um: f64,
    /// max |e| over the whole run, µm.
    pub maxte_um: f64,
    /// RMSTE (2.95) from `steady_state_from_s` on, µm.
    pub rmste_ss_um: f64,
    /// max |e| from `steady_state_from_s` on, µm.
    pub maxte_ss_um: f64,
    /// ITAE (4.25): `Ts Σ_k kTs |e_k|`, µm·s².
    pub itae: f64,
    /// Step references only: overshoot past the final value, % of the step.
    pub overshoot_pct: Option<f64>,
    /// Step references only: time from the step until y stays within 2 % of
    /// the step size around the final value, s; None if it never settles.
    pub settling_time_s: Option<f64>,
    /// Smallest applied u, V.
    pub u_min_v: f64,
    /// Largest applied u, V.
    pub u_max_v: f64,
}

/// RMSTE (2.95) of `e[k_ss..]`: `sqrt(Σ_{k=k_ss}^{N} e_k² / (N − k_ss))`.
pub fn rmste(e: &[f64], k_ss: usize) -> f64 {
    let tail = &e[k_ss.min(e.len())..];
    if tail.is_empty() {
        return 0.0;
    }
    libm::sqrt(tail.iter().map(|x| x * x).sum::<f64>() / tail.len() as f64)
}

/// MAXTE: max |e| of `e[k_ss..]`.
pub fn maxte(e: &[f64], k_ss: usize) -> f64 {
    e[k_ss.min(e.len())..]
        .iter()
        .fold(0.0, |m, x| m.max(x.abs()))
}

/// ITAE (4.25): `Ts Σ_{k=0}^{M} kTs |e_k|`.
pub fn itae(e: &[f64], ts: f64) -> f64 {
    ts * e
        .iter()
        .enumerate()
        .map(|(k, x)| k as f64 * ts * x.abs())
        .sum::<f64>()
}

/// Overshoot (%) and 2 % settling time (s, from the step) of a step from
/// `from` to `to` at sample `k_step`.
pub fn step_response(y: &[f64], ts: f64, from: f64, to: f64, k_step: usize) -> (f64, Option<f64>) {
    let size = to - from;
    let after = &y[k_step.min(y.len())..];
    if size == 0.0 || after.is_empty() {
        return (0.0, Some(0.0));
    }
    let dir = size.signum();
    let peak = after.iter().fold(f64::MIN, |m, &v| m.max(dir * (v - to)));
    let overshoot = (peak / size.abs() * 100.0).max(0.0);
    let band = 0.02 * size.abs();
    // The last sample outside the band; settled right after it.
    let settling = match after.iter().rposition(|&v| (v - to).abs() > band) {
        None => Some(0.0),
        Some(i) if i + 1 >= after.len() => None,
        Some(i) => Some((i + 1) as f64 * ts),
    };
    (overshoot, settling)
}

/// Every metric of a trace.
pub fn compute(
    e: &[f64],
    y: &[f64],
    u: &[f64],
    ts: f64,
    k_ss: usize,
    step: Option<(f64, f64, f64)>,
) -> Metrics {
    let (overshoot_pct, settling_time_s) = match step {
        Some((from, to, at)) => {
            let k = libm::round(at / ts) as usize;
            let (o, s) = step_response(y, ts, from, to, k);
            (Some(o), s)
        }
        None => (None, None),
    };
    Metrics {
        rmste_um: rmste(e, 0),
        maxte_um: maxte(e, 0),
        rmste_ss_um: rmste(e, k_ss),
        maxte_ss_um: maxte(e, k_ss),
        itae: itae(e, ts),
        overshoot_pct,
        settling_time_s,
        u_min_v: u.iter().copied().fold(f64::INFINITY, f64::min),
        u_max_v: u.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// RMSTE (2.95) of a constant error is that error; the steady-state window starts at k_ss.
    #[test]
    fn rmste_window() {
        let e = [5.0, 5.0, 1.0, -1.0];
        assert_eq!(rmste(&e, 2), 1.0);
        assert_eq!(maxte(&e, 2), 1.0);
        assert_eq!(maxte(&e, 0), 5.0);
    }

    /// ITAE (4.25) weights by time: e = 1 for k = 0..3 at Ts = 1 gives 0+1+2.
    #[test]
    fn itae_weights_time() {
        assert_eq!(itae(&[1.0, 1.0, 1.0], 1.0), 3.0);
    }

    /// A response that overshoots by 10 % and settles after 3 samples.
    #[test]
    fn step_figures() {
        let y = [0.0, 0.5, 1.1, 1.05, 1.0, 1.0];
        let (o, s) = step_response(&y, 0.5, 0.0, 1.0, 0);
        assert!((o - 10.0).abs() < 1e-9);
        assert_eq!(s, Some(2.0)); // last outside the band is index 3 (1.05) → settled at k = 4
    }
}
