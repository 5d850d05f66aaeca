//! The search space: which parameters of a law a swarm may search, over
//! which ranges, checked against each parameter's own allowed range.

use alloc::format;
use alloc::vec::Vec;

use crate::control::LawInfo;
use crate::error::ConfigError;
use crate::params::{Bound, ParamKind, ParamSpec, format_range, in_range};

use super::ParamRange;

/// The pseudo MPC's design parameters (module [`design`](super::design)): a swarm may
/// search the settling time and damping that place the poles instead of the
/// poles themselves; they are written into the file as the `poles` they give
/// (a searched one alone takes the other's default).
pub static PSEUDO_MPC_DESIGN: [ParamSpec; 2] = [
    ParamSpec::real(
        "settling_s",
        "t_s",
        0.004,
        Bound::Open(0.0),
        Bound::None,
        "s",
        "(2.61)",
        "design helper: 2 % settling time of the dominant pole pair, t_s ≈ 4/(ζω_n)",
    ),
    ParamSpec::real(
        "damping",
        "ζ",
        0.8,
        Bound::Open(0.0),
        Bound::Closed(10.0),
        "",
        "(2.61)",
        "design helper: damping ζ of the dominant pole pair",
    ),
];

/// The default searched ranges of [`PSEUDO_MPC_DESIGN`]: 2–20 ms (4 to 40
/// samples at 2 kHz) and ζ in [0.5, 1.5].
pub const PSEUDO_MPC_DESIGN_RANGES: [(&str, f64, f64); 2] =
    [("settling_s", 0.002, 0.02), ("damping", 0.5, 1.5)];

pub(super) fn design_specs(info: &LawInfo) -> &'static [ParamSpec] {
    if info.kind == "pseudo-mpc" {
        &PSEUDO_MPC_DESIGN
    } else {
        &[]
    }
}

pub(super) fn is_design(info: &LawInfo, name: &str) -> bool {
    design_specs(info).iter().any(|p| p.name == name)
}

/// The spec of a law's numeric parameter `name` that a swarm may search (its
/// own parameters, and for the pseudo MPC the design parameters
/// [`PSEUDO_MPC_DESIGN`]); refused, listing the tunable ones, otherwise.
pub fn param_spec(info: &LawInfo, name: &str) -> Result<&'static ParamSpec, ConfigError> {
    let spec = info
        .params
        .iter()
        .chain(design_specs(info))
        .find(|p| p.name == name)
        .ok_or_else(|| ConfigError::UnknownKey {
            path: format!("tune.{name}"),
            expected: tunable(info).join(", "),
        })?;
    match spec.kind {
        ParamKind::Real { .. } | ParamKind::Int { .. } => Ok(spec),
        _ => Err(ConfigError::invalid(
            format!("tune.{name}"),
            format!(
                "{} of \"{}\" is not a number and cannot be tuned",
                name, info.kind
            ),
        )),
    }
}

/// The names of a law's numeric parameters (the ones a swarm can search).
pub fn tunable(info: &LawInfo) -> Vec<&'static str> {
    info.params
        .iter()
        .chain(design_specs(info))
        .filter(|p| matches!(p.kind, ParamKind::Real { .. } | ParamKind::Int { .. }))
        .map(|p| p.name)
        .collect()
}

fn spec_bounds(spec: &ParamSpec) -> (Bound, Bound) {
    match spec.kind {
        ParamKind::Real { min, max, .. } => (min, max),
        ParamKind::Int { min, max, .. } => (Bound::Closed(min as f64), Bound::Closed(max as f64)),
        _ => (Bound::None, Bound::None),
    }
}

/// A searched range for `spec` between `lo` and `hi`, checked against the
/// parameter's own allowed range. An end that coincides with an open end of
/// the parameter's range is made open (so `kp=0:0.5` for `K_P > 0` searches
/// (0, 0.5]).
pub fn range_for(spec: &ParamSpec, lo: f64, hi: f64) -> Result<ParamRange, ConfigError> {
    let (smin, smax) = spec_bounds(spec);
    let min = if smin == Bound::Open(lo) {
        Bound::Open(lo)
    } else {
        Bound::Closed(lo)
    };
    let max = if smax == Bound::Open(hi) {
        Bound::Open(hi)
    } else {
        Bound::Closed(hi)
    };
    let path = format!("tune.{}", spec.name);
    let r = ParamRange::new(spec.name, min, max, &path)?;
    check_range(spec, &r)?;
    Ok(r)
}

fn check_range(spec: &ParamSpec, r: &ParamRange) -> Result<(), ConfigError> {
    let (smin, smax) = spec_bounds(spec);
    // An end may sit on an open end of the parameter's range only if it is open itself.
    let on_open_end = |x: f64| smin == Bound::Open(x) || smax == Bound::Open(x);
    for (x, own) in [(r.lo(), r.min), (r.hi(), r.max)] {
        if !(in_range(x, smin, smax) || (on_open_end(x) && own == Bound::Open(x))) {
            return Err(ConfigError::OutOfRange {
                path: format!("tune.{}", spec.name),
                value: x,
                range: format_range(smin, smax),
                equation: spec.equation,
            });
        }
    }
    Ok(())
}

/// PPF-DSMC's default search box for the parameters its validation ties
/// together, chosen so that every point is a valid law, whatever the zone:
/// δ̄0, δ̲0 ≥ 1 (the modified zone (3.58)–(3.59)), max μ∞ = 2 < min μ0 = 2.5
/// ((3.48)), max γ = 0.004 < min μ∞ = 0.125 (the zone's final half width
/// (3.60); the conventional (3.50) one, (δ̄ + δ̲)μ∞/2, is no smaller). Each
/// range holds Table 3.1's value; the other parameters (λ, κ) keep their own
/// open ranges, with no cross-constraint.
pub const PPF_DSMC_RANGES: [(&str, f64, f64); 6] = [
    ("mu0", 2.5, 40.0),
    ("mu_inf", 0.125, 2.0),
    ("delta_upper0", 1.0, 8.0),
    ("delta_lower0", 1.0, 4.0),
    ("k_sw", 0.001, 0.08),
    ("gamma", 0.0001, 0.004),
];

/// The safe zone (4.33)–(4.37) of Sec. 4.4.4 for the fractional PI^αD^β:
/// 0 < K_P ≤ 0.5, 0 < K_I ≤ 1, 0 < K_D ≤ 1, 0.9 < α ≤ 1, 0 < β ≤ 1.
pub const FOPID_SAFE_ZONE: [(&str, f64, f64); 5] = [
    ("kp", 0.0, 0.5),
    ("ki", 0.0, 1.0),
    ("kd", 0.0, 1.0),
    ("alpha", 0.9, 1.0),
    ("beta", 0.0, 1.0),
];

/// The default ranges a swarm searches for a law:
/// - `fopid`: the safe zone (4.33)–(4.37), lower ends open as printed;
/// - `pid`: the same restrictions (4.33)–(4.35) on K_P, K_I, K_D, as for the
///   PSO-tuned PID of Fig. 4.11;
/// - every other law: each real parameter over its own allowed range, where
///   an unbounded end is replaced by a documented finite one: an absent upper
///   end becomes 4 × the default (or lower end + 1 when the default is not
///   positive), an absent lower end becomes default − max(4|default|, 1).
///   Integer and non-numeric parameters (horizon, memory, model, poles) are
///   left as the file has them;
/// - `pseudo-mpc` also searches its poles through the design parameters
///   [`PSEUDO_MPC_DESIGN`] over [`PSEUDO_MPC_DESIGN_RANGES`];
/// - `ppf-dsmc`: its parameters tied by cross-constraints over the box
///   [`PPF_DSMC_RANGES`], inside which every particle is a valid law.
pub fn default_ranges(info: &LawInfo) -> Result<Vec<ParamRange>, ConfigError> {
    let zone: &[(&str, f64, f64)] = match info.kind {
        "fopid" => &FOPID_SAFE_ZONE,
        "pid" => &FOPID_SAFE_ZONE[..3],
        _ => &[],
    };
    if !zone.is_empty() {
        return zone
            .iter()
            .map(|(name, lo, hi)| {
                let spec = param_spec(info, name)?;
                let r = ParamRange::new(
                    name,
                    Bound::Open(*lo),
                    Bound::Closed(*hi),
                    &format!("tune.{name}"),
                )?;
                check_range(spec, &r)?;
                Ok(r)
            })
            .collect();
    }
    let mut out = Vec::new();
    for spec in info.params {
        let ParamKind::Real { default, min, max } = spec.kind else {
            continue;
        };
        if info.kind == "ppf-dsmc"
            && let Some((_, lo, hi)) = PPF_DSMC_RANGES.iter().find(|r| r.0 == spec.name)
        {
            let r = ParamRange::closed(spec.name, *lo, *hi)?;
            check_range(spec, &r)?;
            out.push(r);
            continue;
        }
        let min = match min {
            Bound::None => Bound::Closed(default - (4.0 * default.abs()).max(1.0)),
            b => b,
        };
        let lo = match min {
            Bound::Closed(x) | Bound::Open(x) => x,
            Bound::None => 0.0,
        };
        let max = match max {
            Bound::None if default > lo && default > 0.0 => Bound::Closed(4.0 * default),
            Bound::None => Bound::Closed(lo + 1.0),
            b => b,
        };
        out.push(ParamRange::new(
            spec.name,
            min,
            max,
            &format!("tune.{}", spec.name),
        )?);
    }
    for (name, lo, hi) in PSEUDO_MPC_DESIGN_RANGES {
        if is_design(info, name) {
            out.push(ParamRange::closed(name, lo, hi)?);
        }
    }
    if out.is_empty() {
        return Err(ConfigError::invalid(
            "tune.params",
            format!(
                "\"{}\" has no real parameter to tune by default; name them with ranges",
                info.kind
            ),
        ));
    }
    Ok(out)
}

/// Checks that every range names a numeric parameter of the law, once, and
/// lies inside the parameter's own allowed range.
pub fn check_ranges(info: &LawInfo, ranges: &[ParamRange]) -> Result<(), ConfigError> {
    for (i, r) in ranges.iter().enumerate() {
        let spec = param_spec(info, &r.name)?;
        check_range(spec, r)?;
        if ranges[..i].iter().any(|o| o.name == r.name) {
            return Err(ConfigError::invalid(
                format!("tune.{}", r.name),
                "given twice",
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::control;
    use alloc::string::ToString;

    /// The PID's default ranges are the safe zone (4.33)–(4.35), lower ends open.
    #[test]
    fn pid_default_ranges() {
        let r = default_ranges(control::law("pid").unwrap()).unwrap();
        let names: Vec<_> = r.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["kp", "ki", "kd"]);
        assert_eq!(r[0].display(), "(0, 0.5]");
    }

    /// A range naming an unknown parameter is refused, listing the tunable ones.
    #[test]
    fn unknown_param_refused() {
        let info = control::law("pid").unwrap();
        let r = [ParamRange::closed("kx", 0.0, 1.0).unwrap()];
        let e = check_ranges(info, &r).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("tune.kx: unknown key (expected one of: kp, ki, kd"),
            "{e}"
        );
    }

    /// A range outside the parameter's own range is refused with its equation.
    #[test]
    fn range_outside_spec_refused() {
        let spec = &control::law("pid").unwrap().params[0];
        let e = range_for(spec, -1.0, 0.5).unwrap_err();
        assert_eq!(e.path(), "tune.kp");
        assert!(e.to_string().contains("(3.109)"), "{e}");
    }
}
