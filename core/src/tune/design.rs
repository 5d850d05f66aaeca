//! Design helpers: parameters chosen from a specification instead of guessed.
//!
//! Pseudo MPC (Sec. 2.5) places the n + m roots of the closed-loop
//! characteristic polynomial D_ref (2.61)–(2.62). A user thinks in settling
//! time and damping, so [`pseudo_mpc_poles`] maps those onto poles:
//!
//! - the dominant pair is the continuous-time pair of damping ζ and natural
//!   frequency ω_n with the 2 % settling time t_s ≈ 4/(ζ ω_n), that is
//!   ζ ω_n = 4/t_s, sampled by z = e^{s T_s}:
//!   ζ < 1 gives z = e^{−ζω_n T_s}(cos ω_d T_s ± j sin ω_d T_s),
//!   ω_d = ω_n √(1 − ζ²); ζ ≥ 1 gives two real poles
//!   z = e^{−ω_n(ζ ∓ √(ζ² − 1)) T_s};
//! - the remaining n + m − 2 poles are real and fast, z_f = e^{−4 ζ ω_n T_s}
//!   (four times the dominant decay rate), so they do not shape the response.

use alloc::format;
use alloc::vec::Vec;
use core::f64::consts::PI;

pub use crate::control::pseudo_mpc::Pole;
use crate::error::ConfigError;
use crate::params::Value;

/// The poles as the experiment file's `poles` list: a real pole as a number,
/// a complex pair as `[re, im]` (spec: "a complex pair as `[re, im]`").
pub fn poles_value(poles: &[Pole]) -> Value {
    Value::List(
        poles
            .iter()
            .map(|p| match *p {
                Pole::Real(x) => Value::Float(x),
                Pole::Pair { re, im } => {
                    Value::List(alloc::vec![Value::Float(re), Value::Float(im)])
                }
            })
            .collect(),
    )
}

/// Poles for a pseudo MPC of `count` = n + m closed-loop poles (2.61) at
/// sample time `ts` with the 2 % settling time `settling_s` and damping
/// `damping` (see the module doc for the mapping). Refused: a settling time
/// not above 2 Ts (the pair would need poles nearer 0 than sampling can
/// express meaningfully), a damping outside (0, 10], a pair whose damped
/// frequency reaches Nyquist (ω_d T_s ≥ π), or fewer than 2 poles.
pub fn pseudo_mpc_poles(
    settling_s: f64,
    damping: f64,
    ts: f64,
    count: usize,
) -> Result<Vec<Pole>, ConfigError> {
    if !(ts.is_finite() && ts > 0.0) {
        return Err(ConfigError::OutOfRange {
            path: "run.sample_time_s".into(),
            value: ts,
            range: "(0, inf)".into(),
            equation: "",
        });
    }
    if !(settling_s.is_finite() && settling_s > 2.0 * ts) {
        return Err(ConfigError::OutOfRange {
            path: "design.settling_s".into(),
            value: settling_s,
            range: format!("({}, inf) (more than 2 samples)", 2.0 * ts),
            equation: "(2.61)",
        });
    }
    if !(damping.is_finite() && damping > 0.0 && damping <= 10.0) {
        return Err(ConfigError::OutOfRange {
            path: "design.damping".into(),
            value: damping,
            range: "(0, 10]".into(),
            equation: "(2.61)",
        });
    }
    if count < 2 {
        return Err(ConfigError::invalid(
            "controller.model",
            format!("the pseudo MPC has n + m = {count} poles; the design needs at least 2"),
        ));
    }
    let sigma = 4.0 / settling_s; // ζ ω_n
    let wn = sigma / damping;
    let mut out = Vec::with_capacity(count - 1);
    if damping < 1.0 {
        let wd = wn * libm::sqrt(1.0 - damping * damping);
        if wd * ts >= PI {
            return Err(ConfigError::invalid(
                "design.settling_s",
                format!(
                    "with damping {damping} the pair's damped frequency {:.1} Hz reaches Nyquist {:.1} Hz; give a longer settling time or more damping",
                    wd / (2.0 * PI),
                    0.5 / ts
                ),
            ));
        }
        let r = libm::exp(-sigma * ts);
        out.push(Pole::Pair {
            re: r * libm::cos(wd * ts),
            im: r * libm::sin(wd * ts),
        });
    } else {
        let d = libm::sqrt(damping * damping - 1.0);
        out.push(Pole::Real(libm::exp(-wn * (damping - d) * ts)));
        out.push(Pole::Real(libm::exp(-wn * (damping + d) * ts)));
    }
    let fast = libm::exp(-4.0 * sigma * ts);
    for _ in 2..count {
        out.push(Pole::Real(fast));
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// ζ < 1: the dominant pair maps back to the asked ζ and ω_n by s = ln(z)/Ts.
    #[test]
    fn pair_maps_back() {
        let ts = 0.0005;
        let p = pseudo_mpc_poles(0.004, 0.7, ts, 4).unwrap();
        assert_eq!(p.iter().map(Pole::count).sum::<usize>(), 4);
        let Pole::Pair { re, im } = p[0] else {
            panic!("{p:?}")
        };
        let r = libm::sqrt(re * re + im * im);
        let sigma = -libm::log(r) / ts;
        let wd = libm::atan2(im, re) / ts;
        assert!((sigma - 1000.0).abs() < 1e-6);
        let wn = libm::sqrt(sigma * sigma + wd * wd);
        assert!((sigma / wn - 0.7).abs() < 1e-9);
        assert_eq!(p[1], Pole::Real(libm::exp(-2.0)));
    }

    /// ζ ≥ 1 gives real poles only, all inside the unit circle.
    #[test]
    fn overdamped_real() {
        let p = pseudo_mpc_poles(0.01, 1.5, 0.0005, 4).unwrap();
        assert!(
            p.iter()
                .all(|p| matches!(p, Pole::Real(x) if *x > 0.0 && *x < 1.0))
        );
        assert_eq!(p.len(), 4);
    }

    /// A settling time of two samples or less is refused, naming the key.
    #[test]
    fn too_fast_refused() {
        let e = pseudo_mpc_poles(0.001, 0.7, 0.0005, 4).unwrap_err();
        assert_eq!(e.path(), "design.settling_s");
    }
}
