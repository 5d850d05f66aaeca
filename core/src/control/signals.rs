//! What each controller signal is and where the lab draws it: the
//! signals' counterpart of the laws' [`ParamSpec`](crate::params::ParamSpec)s.
//! A law declares the signals whose meaning is its own in its registry
//! entry ([`LawInfo::signal_specs`]); the names that mean the same in every
//! law are here, once.

use serde::Serialize;

use super::LawInfo;

/// Where the lab draws a controller signal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum Plot {
    /// In a small panel of its own, shared with the signals of the same group
    /// (the predictions r̂_1 … r̂_20 of the pseudo MPC share one).
    Panel {
        /// The panel's name.
        group: &'static str,
    },
    /// On the tracking-error panel, as the upper bound of the prescribed
    /// performance zone (3.50)–(3.61) e must stay in.
    ErrorUpper,
    /// On the tracking-error panel, as the lower bound of that zone.
    ErrorLower,
}

/// What a controller signal (a column of the trace after `e`) is and how
/// to draw it: the signal's counterpart of a
/// [`ParamSpec`](crate::params::ParamSpec).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SignalSpec {
    /// The column name, e.g. `zone_upper`.
    pub name: &'static str,
    /// The thesis's symbol, e.g. `S_k`, or "".
    pub symbol: &'static str,
    /// Unit, or "" for dimensionless.
    pub unit: &'static str,
    /// The equation that defines it, or "".
    pub equation: &'static str,
    /// One line saying what it is.
    pub doc: &'static str,
    /// Where the lab draws it.
    pub plot: Plot,
}

impl SignalSpec {
    /// A signal drawn in a small panel of its own (its group is its name).
    pub const fn panel(
        name: &'static str,
        symbol: &'static str,
        unit: &'static str,
        equation: &'static str,
        doc: &'static str,
    ) -> Self {
        Self {
            name,
            symbol,
            unit,
            equation,
            doc,
            plot: Plot::Panel { group: name },
        }
    }
}

const fn sig(
    name: &'static str,
    symbol: &'static str,
    unit: &'static str,
    equation: &'static str,
    doc: &'static str,
) -> SignalSpec {
    SignalSpec::panel(name, symbol, unit, equation, doc)
}

/// The signal names that mean the same thing in every law that has them,
/// once. A name whose meaning is a law's own (the sliding variable `s`,
/// defined by each sliding-mode law differently) is not here: the law
/// declares it in its registry entry ([`LawInfo::signal_specs`]).
/// The pseudo MPC's `r_1` … `r_20` are the family `r_N` ([`signal_spec`]).
static SIGNALS: &[SignalSpec] = &[
    sig(
        "p_hat",
        "p̂_k",
        "µm",
        "(2.16)",
        "the disturbance estimate, output-equivalent",
    ),
    sig(
        "epsilon",
        "ε_k",
        "µm",
        "(3.24)",
        "the integral of the error in the sliding variable: ε_k = ε_{k−1} + K_I Ts e_k",
    ),
    sig("u_sw", "", "V", "(3.7)", "the switching term's share of u"),
    sig(
        "lambda_var",
        "Λ_k",
        "µm",
        "(4.38)",
        "the fractional variable Λ_k = e_k + Ξ_k, whose increment is the sliding variable",
    ),
    sig(
        "foi",
        "Ξ_k",
        "µm",
        "(4.39)",
        "the fractional-order integral of the error, scaled by K_I",
    ),
    sig(
        "ki_fuzzy",
        "K_I",
        "",
        "(4.53)–(4.56)",
        "K_I as the fuzzy block schedules it",
    ),
    sig(
        "alpha_fuzzy",
        "α",
        "",
        "(4.53)–(4.56)",
        "α as the fuzzy block schedules it",
    ),
    sig("p_term", "", "V", "", "the proportional term's share of u"),
    sig("i_term", "", "V", "", "the integral term's share of u"),
    sig("d_term", "", "V", "", "the derivative term's share of u"),
    sig("tau", "τ_k", "", "(3.64)", "the transformed error"),
    sig("mu", "μ_k", "µm", "(3.56)", "the performance function"),
    sig(
        "in_zone",
        "",
        "",
        "(3.50)–(3.61)",
        "1 while e is inside the prescribed zone, else 0",
    ),
    SignalSpec {
        plot: Plot::ErrorUpper,
        ..sig(
            "zone_upper",
            "",
            "µm",
            "(3.50)–(3.61)",
            "the upper bound of the prescribed performance zone",
        )
    },
    SignalSpec {
        plot: Plot::ErrorLower,
        ..sig(
            "zone_lower",
            "",
            "µm",
            "(3.50)–(3.61)",
            "the lower bound of the prescribed performance zone",
        )
    },
    sig("delta", "δ_k", "µm", "", "the integral of the error (Σ e)"),
    sig("u_ff", "", "V", "", "the feedforward part of u"),
];

/// The family `r_N`: the pseudo MPC's predicted references.
const R_FAMILY: SignalSpec = SignalSpec {
    plot: Plot::Panel { group: "r" },
    ..sig(
        "r",
        "r̂",
        "µm",
        "(2.74)",
        "a prediction of the pseudo MPC (those past N_p stay 0)",
    )
};

/// The spec of the signal `name` of the law `law`: the law's own
/// ([`LawInfo::signal_specs`]) if it declares one, else the
/// shared one ([`signal_spec`]); `None` for a name neither knows (a test
/// checks that every law's signals have one).
pub fn law_signal_spec(law: &LawInfo, name: &'static str) -> Option<SignalSpec> {
    law.signal_specs
        .iter()
        .find(|s| s.name == name)
        .copied()
        .or_else(|| signal_spec(name))
}

/// The shared spec of the signal `name` (one that means the same in every
/// law), with `name` as its name; `None` for a name no law shares.
pub fn signal_spec(name: &'static str) -> Option<SignalSpec> {
    if let Some(s) = SIGNALS.iter().find(|s| s.name == name) {
        return Some(*s);
    }
    let n = name.strip_prefix("r_")?;
    (!n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
        .then_some(SignalSpec { name, ..R_FAMILY })
}
