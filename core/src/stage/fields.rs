//! The schema of `[stage]` and its sub-tables (`[[stage.disturbance]]`,
//! the hysteresis and creep models): one [`FieldSpec`] per key, with its
//! default, range, unit and doc, beside the types they describe
//! ([`super::StageConfig`], [`super::DisturbanceConfig`] and the models'
//! parameters). The lab builds its stage panel from these.

use crate::params::{Bound, FieldSpec, ParamKind, ParamSpec};

use super::creep::CreepParams;
use super::creep::MAX_ELEMENTS as CREEP_MAX_ELEMENTS;
use super::hysteresis::{BoucWenParams, MaxwellSlipParams, PiParams, PreisachParams};
use super::hysteresis::{maxwell_slip, prandtl_ishlinskii as pi, preisach};
use super::sim::HYSTERESIS_V_MAX as V_MAX;
use super::{DisturbanceConfig, DisturbanceKind, HysteresisKind, Preset, StageConfig};

const ANY: Bound = Bound::None;
const ZERO: Bound = Bound::Closed(0.0);

/// `stage.noise_um`, checked by `StageConfig::validate`.
pub(crate) const NOISE: FieldSpec = FieldSpec::derived(ParamSpec::real(
    "noise_um",
    "",
    crate::stage::sim::PS1H80_NOISE_UM,
    ZERO,
    ANY,
    "µm RMS",
    "",
    "sensor noise; absent: the preset's (ps1h80: 0.002, nominal: 0)",
));

/// `stage.u_min_v`, checked by `StageConfig::validate` (any finite number).
pub(crate) const U_MIN: FieldSpec = FieldSpec::derived(ParamSpec::real(
    "u_min_v",
    "u_min",
    crate::stage::sim::PS1H80_U_RANGE.0,
    ANY,
    ANY,
    "V",
    "",
    "lower end of the actuator range (the output clamp); absent: the preset's (ps1h80: 0)",
));

/// `stage.u_max_v`, checked as [`U_MIN`], and above it.
pub(crate) const U_MAX: FieldSpec = FieldSpec::derived(ParamSpec::real(
    "u_max_v",
    "u_max",
    crate::stage::sim::PS1H80_U_RANGE.1,
    ANY,
    ANY,
    "V",
    "",
    "upper end of the actuator range, above u_min_v; absent: the preset's (ps1h80: 65)",
));

/// The keys of `[stage]` (`stage::StageConfig`), in the order the lab shows them.
pub static STAGE_FIELDS: &[FieldSpec] = &[
    FieldSpec::given(ParamSpec::choice(
        "preset",
        Preset::Ps1h80.name(),
        &Preset::NAMES,
        "Sec. 2.3.1, (2.1)",
        "ps1h80: the thesis's PS1H80 set-up (Sec. 2.3.1); nominal: the ARX model (2.1) itself",
    )),
    FieldSpec::derived(ParamSpec::choice(
        "hysteresis",
        HysteresisKind::PrandtlIshlinskii.name(),
        &HysteresisKind::NAMES,
        "(1.1)–(1.8)",
        "hysteresis model; absent: the preset's (ps1h80: prandtl-ishlinskii, nominal: none). \
         Prandtl-Ishlinskii (1.2)–(1.5), Bouc-Wen (1.8), Preisach (1.1), Maxwell slip (1.6)–(1.7)",
    )),
    FieldSpec::derived(ParamSpec {
        name: "creep",
        symbol: "",
        kind: ParamKind::Bool { default: true },
        unit: "",
        equation: "Sec. 1.2.2",
        doc: "slow drift under constant input; absent: the preset's (ps1h80: on, nominal: off)",
    }),
    NOISE,
    U_MIN,
    U_MAX,
    FieldSpec::given(ParamSpec {
        name: "seed",
        symbol: "",
        // A file takes any u64; the range stated is 0..=2^53 − 1, the integers
        // a JS number (the lab's field) holds exactly.
        kind: ParamKind::Int {
            default: 0,
            min: 0,
            max: (1 << 53) - 1,
        },
        unit: "",
        equation: "",
        doc: "every random draw of the run comes from it (a file takes any 64-bit unsigned integer)",
    }),
    FieldSpec::given(ParamSpec::other(
        "disturbance",
        "p",
        "",
        "Sec. 2.6.3, 3.5.6",
        "external forces ([[stage.disturbance]], see DISTURBANCE_FIELDS)",
    )),
    FieldSpec::derived(ParamSpec::other(
        "model",
        "",
        "",
        "(2.1), (2.2)",
        "the plant {a, b} of the nominal preset; absent: (2.2)",
    )),
    FieldSpec::derived(ParamSpec::other(
        "prandtl_ishlinskii",
        "",
        "",
        "(1.2)–(1.5)",
        "Prandtl-Ishlinskii parameters; absent: generated for the stage's range",
    )),
    FieldSpec::derived(ParamSpec::other(
        "bouc_wen",
        "",
        "",
        "(1.8)",
        "Bouc-Wen parameters; absent: the defaults",
    )),
    FieldSpec::derived(ParamSpec::other(
        "preisach",
        "",
        "",
        "(1.1)",
        "Preisach parameters; absent: the defaults",
    )),
    FieldSpec::derived(ParamSpec::other(
        "maxwell_slip",
        "",
        "",
        "(1.6)–(1.7)",
        "Maxwell-slip parameters; absent: generated",
    )),
    FieldSpec::derived(ParamSpec::other(
        "creep_model",
        "",
        "",
        "Sec. 1.2.2",
        "creep model parameters; absent: the defaults",
    )),
];

crate::params::keys_are_fields! {
    STAGE_FIELDS, StageConfig {
        preset, u_min_v, u_max_v, hysteresis, creep, noise_um, seed, disturbance, model,
        prandtl_ishlinskii, bouc_wen, preisach, maxwell_slip, creep_model,
    }
}

// The stage's model sub-tables. The stage's build applies each key's range
// from these (`hysteresis::check`); the rules between keys and with the range the
// models are normalised to (v_max = 65 V, `stage::sim::HYSTERESIS_V_MAX`)
// are in the docs. A derived key's default is its value on that range.

/// `loop_width` of a model, with its default and its doc.
const fn loop_width(default: f64, doc: &'static str) -> FieldSpec {
    FieldSpec::given(ParamSpec::real(
        "loop_width",
        "",
        default,
        ZERO,
        Bound::Open(1.0),
        "",
        "",
        doc,
    ))
}

pub(crate) const PI_OPERATORS: FieldSpec = FieldSpec::given(ParamSpec {
    name: "operators",
    symbol: "N",
    kind: ParamKind::Int {
        default: crate::stage::hysteresis::prandtl_ishlinskii::DEFAULT_OPERATORS as i64,
        min: 1,
        max: pi::MAX_OPERATORS as i64,
    },
    unit: "",
    equation: "(1.5)",
    doc: "number of play operators when generated (typical 5–20); ignored with thresholds_v",
});

pub(crate) const PI_R_MAX_V: FieldSpec = FieldSpec::derived(ParamSpec::real(
    "r_max_v",
    "r_N",
    pi::R_MAX_FRACTION * V_MAX,
    Bound::Open(0.0),
    ANY,
    "V",
    "(1.3)",
    "largest generated threshold, r_j = j·r_N/N, r_1 below half the range; absent: 0.4 of the range",
));

pub(crate) const PI_DENSITY_SCALE_V: FieldSpec = FieldSpec::derived(ParamSpec::real(
    "density_scale_v",
    "",
    pi::DENSITY_SCALE_FRACTION * V_MAX,
    Bound::Open(0.0),
    ANY,
    "V",
    "(1.4)",
    "decay scale of the generated density d(r) ∝ exp(−r/scale) (large: uniform); absent: 0.15 of the range",
));

pub(crate) const PI_LOOP_WIDTH: FieldSpec = loop_width(
    super::hysteresis::DEFAULT_LOOP_WIDTH,
    "the widest gap between the major loop's branches, as a fraction of the range (typical 0.05–0.2; 0: a linear stage); generated operators only",
);

pub(crate) const PI_THRESHOLDS_V: FieldSpec = FieldSpec::derived(ParamSpec::other(
    "thresholds_v",
    "r_j",
    "V",
    "(1.3)",
    "explicit thresholds, > 0 and strictly increasing, at most 256, with weights; absent: generated",
));

pub(crate) const PI_WEIGHTS: FieldSpec = FieldSpec::derived(ParamSpec::other(
    "weights",
    "d_j",
    "",
    "(1.4)",
    "explicit densities ≥ 0, one per threshold; absent: generated",
));

pub(crate) const PI_LINEAR_GAIN: FieldSpec = FieldSpec::derived(ParamSpec::real(
    "linear_gain",
    "K",
    PI_DEFAULT_GAIN,
    Bound::Open(0.0),
    ANY,
    "V/V",
    "(1.4)",
    "the linear term of (1.5); absent: chosen so that the major loop spans the range",
));

pub(crate) const PI_CENTRE_V: FieldSpec = FieldSpec::derived(ParamSpec::real(
    "centre_v",
    "v_c",
    0.5 * V_MAX,
    ANY,
    ANY,
    "V",
    "",
    "the operators' input is v − v_c (the virgin state); absent: half the range; 0: the literal (1.5)",
));

/// The keys of `[stage.prandtl_ishlinskii]` (`PiParams`), (1.2)–(1.5).
pub static PRANDTL_ISHLINSKII_FIELDS: &[FieldSpec] = &[
    PI_OPERATORS,
    PI_R_MAX_V,
    PI_DENSITY_SCALE_V,
    PI_LOOP_WIDTH,
    PI_THRESHOLDS_V,
    PI_WEIGHTS,
    PI_LINEAR_GAIN,
    PI_CENTRE_V,
];

/// K of the default Prandtl-Ishlinskii model on the default range (a test
/// checks it against the model's own choice).
const PI_DEFAULT_GAIN: f64 = 0.6383829174010156;

/// k of the default Bouc-Wen model on the default range (checked as
/// [`PI_DEFAULT_GAIN`]).
const BW_GAIN: f64 = 1.8683785791705234;

pub(crate) const BW_ALPHA: FieldSpec = FieldSpec::given(ParamSpec::real(
    "alpha",
    "α",
    crate::stage::hysteresis::BoucWenParams::DEFAULT.alpha,
    Bound::Open(0.0),
    Bound::Open(1.0),
    "",
    "(1.8)",
    "share of the linear part (typical 0.5–0.8); α/(1 − α) ≥ A·max(1, 2β/(β+γ)) keeps H rising with v",
));

pub(crate) const BW_A: FieldSpec = FieldSpec::given(ParamSpec::real(
    "a",
    "A",
    crate::stage::hysteresis::BoucWenParams::DEFAULT.a,
    Bound::Open(0.0),
    ANY,
    "",
    "(1.8)",
    "A of (1.8) (typical 0.5–2)",
));

pub(crate) const BW_BETA: FieldSpec = FieldSpec::given(ParamSpec::real(
    "beta",
    "β",
    crate::stage::hysteresis::BoucWenParams::DEFAULT.beta,
    Bound::Open(0.0),
    ANY,
    "V⁻ⁿ",
    "(1.8)",
    "β of (1.8), with γ the loop width (typical 0.02–0.5); β ≤ 0 lets z escape its bound",
));

pub(crate) const BW_GAMMA: FieldSpec = FieldSpec::given(ParamSpec::real(
    "gamma",
    "γ",
    crate::stage::hysteresis::BoucWenParams::DEFAULT.gamma,
    ANY,
    ANY,
    "V⁻ⁿ",
    "(1.8)",
    "γ of (1.8), above −β (a bounded z); β = γ: a symmetric loop",
));

pub(crate) const BW_N: FieldSpec = FieldSpec::given(ParamSpec::real(
    "n",
    "n",
    crate::stage::hysteresis::BoucWenParams::DEFAULT.n,
    Bound::Closed(1.0),
    Bound::Closed(10.0),
    "",
    "(1.8)",
    "smoothness of the transition (typical 1–3)",
));

pub(crate) const BW_D: FieldSpec = FieldSpec::given(ParamSpec::real(
    "d",
    "D",
    crate::stage::hysteresis::BoucWenParams::DEFAULT.d,
    Bound::Open(0.0),
    ANY,
    "",
    "(1.8)",
    "D of (1.8), the scale of z (typical 0.5–2)",
));

pub(crate) const BW_K: FieldSpec = FieldSpec::derived(ParamSpec::real(
    "k",
    "k",
    BW_GAIN,
    Bound::Open(0.0),
    ANY,
    "V/V",
    "(1.8)",
    "the gain of (1.8); absent: chosen so that the steady major loop spans the range",
));

/// The keys of `[stage.bouc_wen]` (`BoucWenParams`), (1.8).
pub static BOUC_WEN_FIELDS: &[FieldSpec] = &[BW_ALPHA, BW_A, BW_BETA, BW_GAMMA, BW_N, BW_D, BW_K];

pub(crate) const PR_GRID: FieldSpec = FieldSpec::given(ParamSpec {
    name: "grid",
    symbol: "",
    kind: ParamKind::Int {
        default: crate::stage::hysteresis::PreisachParams::DEFAULT.grid as i64,
        min: 2,
        max: preisach::MAX_GRID as i64,
    },
    unit: "",
    equation: "(1.1)",
    doc: "cells per side of the Preisach triangle, grid·(grid+1)/2 relays (typical 10–40)",
});

pub(crate) const PR_WIDTH_V: FieldSpec = FieldSpec::derived(ParamSpec::real(
    "width_v",
    "w",
    preisach::WIDTH_FRACTION * V_MAX,
    Bound::Open(0.0),
    ANY,
    "V",
    "(1.1)",
    "width of the weight bump across the diagonal; absent: 0.35 of the range",
));

pub(crate) const PR_CENTRE_SPREAD_V: FieldSpec = FieldSpec::derived(ParamSpec::real(
    "centre_spread_v",
    "c",
    // No value gives the absent key's uniform weight: the default stated
    // is outside the range, as Absent::Derived says.
    0.0,
    Bound::Open(0.0),
    ANY,
    "V",
    "(1.1)",
    "spread of the weight along the diagonal around half the range; absent: uniform",
));

pub(crate) const PR_LOOP_WIDTH: FieldSpec = loop_width(
    super::hysteresis::DEFAULT_LOOP_WIDTH,
    "the widest gap between the major loop's branches, as a fraction of the range (typical 0.05–0.2); at most the relays' own width (the refusal says how much)",
);

pub(crate) const PR_SMOOTH: FieldSpec = FieldSpec::given(ParamSpec {
    name: "smooth",
    symbol: "",
    kind: ParamKind::Bool {
        default: crate::stage::hysteresis::PreisachParams::DEFAULT.smooth,
    },
    unit: "",
    equation: "(1.1)",
    doc: "relays with ramps of half a cell (a continuous output); off: the ideal relays of (1.1), a staircase",
});

/// The keys of `[stage.preisach]` (`PreisachParams`), (1.1).
pub static PREISACH_FIELDS: &[FieldSpec] = &[
    PR_GRID,
    PR_WIDTH_V,
    PR_CENTRE_SPREAD_V,
    PR_LOOP_WIDTH,
    PR_SMOOTH,
];

pub(crate) const MS_ELEMENTS: FieldSpec = FieldSpec::given(ParamSpec {
    name: "elements",
    symbol: "n",
    kind: ParamKind::Int {
        default: crate::stage::hysteresis::maxwell_slip::DEFAULT_ELEMENTS as i64,
        min: 1,
        max: maxwell_slip::MAX_ELEMENTS as i64,
    },
    unit: "",
    equation: "(1.7)",
    doc: "number of elasto-slide elements when generated (typical 4–20); ignored with stiffness",
});

pub(crate) const MS_SLIP_MAX_V: FieldSpec = FieldSpec::derived(ParamSpec::real(
    "slip_max_v",
    "δ_n",
    maxwell_slip::SLIP_MAX_FRACTION * V_MAX,
    Bound::Open(0.0),
    ANY,
    "V",
    "(1.6)",
    "largest slip stretch μ_n N_n / k_n; absent: 0.4 of the range",
));

pub(crate) const MS_LOOP_WIDTH: FieldSpec = loop_width(
    super::hysteresis::DEFAULT_LOOP_WIDTH,
    "the widest gap between the major loop's branches, as a fraction of the range (typical 0.05–0.2); generated elements only",
);

pub(crate) const MS_STIFFNESS: FieldSpec = FieldSpec::derived(ParamSpec::other(
    "stiffness",
    "k_i",
    "V/V",
    "(1.7)",
    "explicit spring stiffnesses, each in (0, 1), Σ k_i < 1, at most 256, with break_force_v; absent: generated",
));

pub(crate) const MS_BREAK_FORCE_V: FieldSpec = FieldSpec::derived(ParamSpec::other(
    "break_force_v",
    "μ_i N_i",
    "V",
    "(1.6)",
    "explicit break forces ≥ 0, one per element; absent: generated",
));

/// The keys of `[stage.maxwell_slip]` (`MaxwellSlipParams`), (1.6)–(1.7).
pub static MAXWELL_SLIP_FIELDS: &[FieldSpec] = &[
    MS_ELEMENTS,
    MS_SLIP_MAX_V,
    MS_LOOP_WIDTH,
    MS_STIFFNESS,
    MS_BREAK_FORCE_V,
];

/// The parameter table of each hysteresis model, in `HysteresisKind::ALL`'s
/// order (the linear stage has none); its `[stage]` key is
/// `HysteresisKind::table`.
pub static HYSTERESIS_FIELDS: &[(crate::stage::HysteresisKind, &[FieldSpec])] = &[
    (
        crate::stage::HysteresisKind::PrandtlIshlinskii,
        PRANDTL_ISHLINSKII_FIELDS,
    ),
    (crate::stage::HysteresisKind::BoucWen, BOUC_WEN_FIELDS),
    (crate::stage::HysteresisKind::Preisach, PREISACH_FIELDS),
    (
        crate::stage::HysteresisKind::MaxwellSlip,
        MAXWELL_SLIP_FIELDS,
    ),
];

pub(crate) const CREEP_RATE_PER_DECADE: FieldSpec = FieldSpec::given(ParamSpec::real(
    "rate_per_decade",
    "γ",
    crate::stage::creep::CreepParams::DEFAULT.rate_per_decade,
    ZERO,
    Bound::Closed(0.1),
    "",
    "",
    "drift per decade of time, as a fraction of the step (typical 0.01–0.02)",
));

pub(crate) const CREEP_TAU_MIN_S: FieldSpec = FieldSpec::given(ParamSpec::real(
    "tau_min_s",
    "τ_min",
    crate::stage::creep::CreepParams::DEFAULT.tau_min_s,
    Bound::Closed(0.002),
    Bound::Closed(1000.0),
    "s",
    "",
    "the fastest element's time constant: creep shows about this long after a step",
));

pub(crate) const CREEP_TAU_MAX_S: FieldSpec = FieldSpec::given(ParamSpec::real(
    "tau_max_s",
    "τ_max",
    crate::stage::creep::CreepParams::DEFAULT.tau_max_s,
    ANY,
    Bound::Closed(1e7),
    "s",
    "",
    "the slowest element's time constant, above tau_min_s: creep stops after a few of these",
));

pub(crate) const CREEP_ELEMENTS_PER_DECADE: FieldSpec = FieldSpec::given(ParamSpec {
    name: "elements_per_decade",
    symbol: "ρ",
    kind: ParamKind::Int {
        default: crate::stage::creep::CreepParams::DEFAULT.elements_per_decade as i64,
        min: 1,
        max: 8,
    },
    unit: "",
    equation: "",
    doc: CREEP_COUNT_DOC,
});

/// The keys of `[stage.creep_model]` (`stage::creep::CreepParams`), Sec. 1.2.2.
pub static CREEP_FIELDS: &[FieldSpec] = &[
    CREEP_RATE_PER_DECADE,
    CREEP_TAU_MIN_S,
    CREEP_TAU_MAX_S,
    CREEP_ELEMENTS_PER_DECADE,
];

const CREEP_COUNT_DOC: &str = "elements per decade of time constant; at most 32 elements in all";
const _: () = assert!(CREEP_MAX_ELEMENTS == 32);

// The real keys of one `[[stage.disturbance]]`: `StageConfig::validate`
// checks them, and their defaults are `DisturbanceConfig`'s serde defaults.

pub(crate) const DIST_AT: FieldSpec = FieldSpec::given(ParamSpec::real(
    "at_s",
    "",
    0.0,
    ANY,
    ANY,
    "s",
    "",
    "start time",
));

pub(crate) const DIST_AMPLITUDE: FieldSpec = FieldSpec::required(ParamSpec::real(
    "amplitude_um",
    "",
    0.0,
    ANY,
    ANY,
    "µm",
    "",
    "amplitude, as output-equivalent displacement (the static deflection it would cause)",
));

pub(crate) const DIST_DURATION: FieldSpec = FieldSpec::given(ParamSpec::real(
    "duration_s",
    "",
    0.01,
    ZERO,
    ANY,
    "s",
    "",
    "width of an impulse",
));

pub(crate) const DIST_FREQUENCY: FieldSpec = FieldSpec::given(ParamSpec::real(
    "frequency_hz",
    "f",
    1.0,
    ANY,
    ANY,
    "Hz",
    "",
    "frequency of a sine",
));

/// The keys of one `[[stage.disturbance]]` (`stage::DisturbanceConfig`).
pub static DISTURBANCE_FIELDS: &[FieldSpec] = &[
    FieldSpec::required(ParamSpec::choice(
        "kind",
        DisturbanceKind::Impulse.name(),
        &DisturbanceKind::NAMES,
        "",
        "impulse: a pulse of duration_s; step: from at_s on; sine: amplitude·sin(2πf(t − at_s))",
    )),
    DIST_AT,
    DIST_AMPLITUDE,
    DIST_DURATION,
    DIST_FREQUENCY,
];

crate::params::keys_are_fields! {
    DISTURBANCE_FIELDS, DisturbanceConfig {
        kind, at_s, amplitude_um, duration_s, frequency_hz,
    }
}

crate::params::keys_are_fields! {
    PRANDTL_ISHLINSKII_FIELDS, PiParams {
        operators, r_max_v, density_scale_v, loop_width, thresholds_v, weights, linear_gain,
        centre_v,
    }
}
crate::params::keys_are_fields! {
    BOUC_WEN_FIELDS, BoucWenParams {
        alpha, a, beta, gamma, n, d, k,
    }
}
crate::params::keys_are_fields! {
    PREISACH_FIELDS, PreisachParams {
        grid, width_v, centre_spread_v, loop_width, smooth,
    }
}
crate::params::keys_are_fields! {
    MAXWELL_SLIP_FIELDS, MaxwellSlipParams {
        elements, slip_max_v, loop_width, stiffness, break_force_v,
    }
}
crate::params::keys_are_fields! {
    CREEP_FIELDS, CreepParams {
        rate_per_decade, tau_min_s, tau_max_s, elements_per_decade,
    }
}
