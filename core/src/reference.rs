//! Desired trajectories y_d: every reference kind of the experiment format.

use alloc::string::String;
use alloc::vec::Vec;
use core::f64::consts::TAU;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::params::{Bound, FieldSpec, ParamSpec};

/// One sine component of a multisine.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SineComponent {
    /// Amplitude A, µm.
    pub amplitude_um: f64,
    /// Frequency f, Hz.
    pub frequency_hz: f64,
    /// Phase φ, rad.
    #[serde(default = "default_phase_rad")]
    pub phase_rad: f64,
}

/// The `[reference]` table: the desired output y_d.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ReferenceConfig {
    /// `from_um` before `at_s`, `to_um` from then on.
    Step {
        /// Value before the step, µm.
        #[serde(default = "default_from_um")]
        from_um: f64,
        /// Value after the step, µm.
        to_um: f64,
        /// Step time, s.
        #[serde(default = "default_at_s")]
        at_s: f64,
    },
    /// `A sin(2πft + φ) + offset`.
    Sine {
        /// A, µm.
        amplitude_um: f64,
        /// f, Hz.
        frequency_hz: f64,
        /// φ, rad.
        #[serde(default = "default_phase_rad")]
        phase_rad: f64,
        /// Offset, µm.
        #[serde(default = "default_offset_um")]
        offset_um: f64,
    },
    /// `offset + Σ A sin(2πft + φ)`.
    Multisine {
        /// Offset, µm.
        #[serde(default = "default_offset_um")]
        offset_um: f64,
        /// The components (`[[reference.component]]`).
        component: Vec<SineComponent>,
    },
    /// `(A + A′t) sin(2π(f + f′t)t + φ) + offset`, literally as the thesis
    /// writes it (Fig. 2.11, 3.19, 3.27).
    Chirp {
        /// A, µm.
        amplitude_um: f64,
        /// A′, µm/s.
        #[serde(default = "default_amplitude_rate")]
        amplitude_rate_um_per_s: f64,
        /// f, Hz.
        frequency_hz: f64,
        /// f′, Hz/s.
        #[serde(default = "default_frequency_rate")]
        frequency_rate_hz_per_s: f64,
        /// φ, rad.
        #[serde(default = "default_phase_rad")]
        phase_rad: f64,
        /// Offset, µm.
        #[serde(default = "default_offset_um")]
        offset_um: f64,
    },
    /// Rises linearly from `low_um` to `high_um` over each period, then drops.
    Sawtooth {
        /// Low end, µm.
        low_um: f64,
        /// High end, µm.
        high_um: f64,
        /// Repetition frequency, Hz.
        frequency_hz: f64,
    },
    /// Rises from `low_um` to `high_um` over half a period and falls back.
    Triangle {
        /// Low end, µm.
        low_um: f64,
        /// High end, µm.
        high_um: f64,
        /// Repetition frequency, Hz.
        frequency_hz: f64,
    },
    /// Given samples, one a sample period; the last one is held.
    Samples {
        /// Inline values, µm.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        values_um: Option<Vec<f64>>,
        /// A CSV file (one column, or `t_s,y_d_um`), read by the host, which
        /// replaces it by `values_um` before the run.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        file: Option<String>,
    },
}

impl Default for ReferenceConfig {
    /// The thesis's standard sine 4 sin(2π·10t − π/2) + 6.
    fn default() -> Self {
        Self::Sine {
            amplitude_um: 4.0,
            frequency_hz: 10.0,
            phase_rad: -core::f64::consts::FRAC_PI_2,
            offset_um: 6.0,
        }
    }
}

/// Checks `x`, the value of `f`'s key in `[reference]` (or under
/// `prefix`), against the spec's range.
fn check(prefix: &str, f: &FieldSpec, x: f64) -> Result<(), ConfigError> {
    f.spec
        .check_real(alloc::format!("{prefix}.{}", f.spec.name), x)
        .map(|_| ())
}

/// As [`check`], for a key whose non-finite value is refused as "not a
/// finite number" before its range applies.
fn check_finite(prefix: &str, f: &FieldSpec, x: f64) -> Result<(), ConfigError> {
    if !x.is_finite() {
        return Err(ConfigError::invalid(
            alloc::format!("{prefix}.{}", f.spec.name),
            "not a finite number",
        ));
    }
    check(prefix, f, x)
}

impl ReferenceConfig {
    /// The kind name as in the file.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Step { .. } => "step",
            Self::Sine { .. } => "sine",
            Self::Multisine { .. } => "multisine",
            Self::Chirp { .. } => "chirp",
            Self::Sawtooth { .. } => "sawtooth",
            Self::Triangle { .. } => "triangle",
            Self::Samples { .. } => "samples",
        }
    }

    /// Checks every value against its kind's specs ([`REFERENCE_FIELDS`],
    /// [`COMPONENT_FIELDS`]); `samples` must have been resolved to
    /// `values_um`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        const R: &str = "reference";
        match self {
            Self::Step {
                from_um,
                to_um,
                at_s,
            } => {
                check(R, &STEP_FROM, *from_um)?;
                check(R, &STEP_TO, *to_um)?;
                check_finite(R, &STEP_AT, *at_s)?;
            }
            Self::Sine {
                amplitude_um,
                frequency_hz,
                phase_rad,
                offset_um,
            } => {
                check(R, &REF_AMPLITUDE, *amplitude_um)?;
                check_finite(R, &SINE_FREQUENCY, *frequency_hz)?;
                check(R, &REF_PHASE, *phase_rad)?;
                check(R, &REF_OFFSET, *offset_um)?;
            }
            Self::Multisine {
                offset_um,
                component,
            } => {
                check(R, &REF_OFFSET, *offset_um)?;
                if component.is_empty() {
                    return Err(ConfigError::invalid(
                        "reference.component",
                        "a multisine needs at least one [[reference.component]]",
                    ));
                }
                for (i, c) in component.iter().enumerate() {
                    let p = alloc::format!("reference.component[{i}]");
                    check(&p, &COMPONENT_AMPLITUDE, c.amplitude_um)?;
                    check(&p, &COMPONENT_FREQUENCY, c.frequency_hz)?;
                    check(&p, &REF_PHASE, c.phase_rad)?;
                }
            }
            Self::Chirp {
                amplitude_um,
                amplitude_rate_um_per_s,
                frequency_hz,
                frequency_rate_hz_per_s,
                phase_rad,
                offset_um,
            } => {
                check(R, &REF_AMPLITUDE, *amplitude_um)?;
                check(R, &CHIRP_AMPLITUDE_RATE, *amplitude_rate_um_per_s)?;
                check(R, &CHIRP_FREQUENCY, *frequency_hz)?;
                check(R, &CHIRP_FREQUENCY_RATE, *frequency_rate_hz_per_s)?;
                check(R, &REF_PHASE, *phase_rad)?;
                check(R, &REF_OFFSET, *offset_um)?;
            }
            Self::Sawtooth {
                low_um,
                high_um,
                frequency_hz,
            }
            | Self::Triangle {
                low_um,
                high_um,
                frequency_hz,
            } => {
                check(R, &REF_LOW, *low_um)?;
                check(R, &REF_HIGH, *high_um)?;
                check(R, &REF_REPEAT, *frequency_hz)?;
            }
            Self::Samples { values_um, file } => match (values_um, file) {
                (Some(v), _) => {
                    if v.is_empty() {
                        return Err(ConfigError::invalid(
                            "reference.values_um",
                            "empty reference: give at least one value",
                        ));
                    }
                    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                        return Err(ConfigError::invalid(
                            alloc::format!("reference.values_um[{i}]"),
                            "not a finite number",
                        ));
                    }
                }
                (None, Some(_)) => {
                    return Err(ConfigError::invalid(
                        "reference.file",
                        "the file must be read by the host before the run",
                    ));
                }
                (None, None) => {
                    return Err(ConfigError::Missing {
                        path: "reference.values_um".into(),
                    });
                }
            },
        }
        Ok(())
    }

    /// y_d at sample k of period `ts` (s).
    pub fn value(&self, k: usize, ts: f64) -> f64 {
        let t = k as f64 * ts;
        match self {
            Self::Step {
                from_um,
                to_um,
                at_s,
            } => {
                // Compare in samples so that a step "at 0.01 s" lands on the
                // same sample on every target.
                if k as f64 >= libm::round(at_s / ts) {
                    *to_um
                } else {
                    *from_um
                }
            }
            Self::Sine {
                amplitude_um,
                frequency_hz,
                phase_rad,
                offset_um,
            } => amplitude_um * sine_at(frequency_hz * ts, *phase_rad, k) + offset_um,
            Self::Multisine {
                offset_um,
                component,
            } => {
                let mut sum = 0.0;
                for c in component {
                    sum += c.amplitude_um * sine_at(c.frequency_hz * ts, c.phase_rad, k);
                }
                offset_um + sum
            }
            Self::Chirp {
                amplitude_um,
                amplitude_rate_um_per_s,
                frequency_hz,
                frequency_rate_hz_per_s,
                phase_rad,
                offset_um,
            } => {
                (amplitude_um + amplitude_rate_um_per_s * t)
                    * libm::sin(TAU * (frequency_hz + frequency_rate_hz_per_s * t) * t + phase_rad)
                    + offset_um
            }
            Self::Sawtooth {
                low_um,
                high_um,
                frequency_hz,
            } => {
                let x = t * frequency_hz;
                let frac = x - libm::floor(x);
                low_um + (high_um - low_um) * frac
            }
            Self::Triangle {
                low_um,
                high_um,
                frequency_hz,
            } => {
                let x = t * frequency_hz;
                let frac = x - libm::floor(x);
                let tri = if frac < 0.5 {
                    2.0 * frac
                } else {
                    2.0 - 2.0 * frac
                };
                low_um + (high_um - low_um) * tri
            }
            Self::Samples { values_um, .. } => match values_um {
                Some(v) if !v.is_empty() => v[k.min(v.len() - 1)],
                _ => 0.0,
            },
        }
    }

    /// `n` samples of y_d (k = 0..n), for the runner's preview buffer.
    pub fn samples(&self, n: usize, ts: f64) -> Vec<f64> {
        let mut s = Sampler::new(self.clone(), ts);
        (0..n).map(|k| s.value(k)).collect()
    }

    /// For a step: (from, to, at_s), used by the step metrics.
    pub fn as_step(&self) -> Option<(f64, f64, f64)> {
        match self {
            Self::Step {
                from_um,
                to_um,
                at_s,
            } => Some((*from_um, *to_um, *at_s)),
            _ => None,
        }
    }
}

/// Samples in one block of a sampled sine (see [`sine_at`]).
pub const SINE_BLOCK: usize = 64;

/// The phase of sample `64m` of a sine of `cycles` cycles a sample and
/// phase `phase`, as (sin, cos): `2π·frac(cycles·64m) + φ`, reduced to one
/// period before the sine.
#[inline]
fn block_anchor(cycles: f64, phase: f64, m: usize) -> (f64, f64) {
    let x = cycles * (m * SINE_BLOCK) as f64;
    libm::sincos(TAU * (x - libm::floor(x)) + phase)
}

/// (sin, cos) of the phase advance over `j` samples, `2π·cycles·j`.
#[inline]
fn block_offset(cycles: f64, j: usize) -> (f64, f64) {
    libm::sincos(TAU * (cycles * j as f64))
}

/// `sin(2π f k Ts + φ)` as every sampled sine of a reference is defined,
/// with `cycles` = f·Ts: for k = 64m + j, the angle-addition formula
/// `sin θₘ cos δⱼ + cos θₘ sin δⱼ`, θₘ the phase of the block's first
/// sample ([`block_anchor`]) and δⱼ the advance over j samples
/// ([`block_offset`]). [`Sampler`] keeps the block's (sin θₘ, cos θₘ) and a
/// table of the 64 advances, so a sample costs two multiplies and an add
/// instead of a `sin` of a growing argument (the sine was a third
/// of a run on the nominal stage). The same bits either way; within a few
/// ulp of `sin(2π f k Ts + φ)`.
pub fn sine_at(cycles: f64, phase: f64, k: usize) -> f64 {
    let (sm, cm) = block_anchor(cycles, phase, k / SINE_BLOCK);
    let (sj, cj) = block_offset(cycles, k % SINE_BLOCK);
    sm * cj + cm * sj
}

/// One sine of a [`Sampler`]: its advances over a block and the current
/// block's anchor.
#[derive(Clone, Debug)]
struct SineTable {
    cycles: f64,
    phase: f64,
    amplitude: f64,
    /// (sin δⱼ, cos δⱼ), j = 0..64.
    advance: [(f64, f64); SINE_BLOCK],
    /// The block m whose anchor `anchor` holds (usize::MAX: none yet).
    block: usize,
    anchor: (f64, f64),
}

impl SineTable {
    /// The anchor of block m (once every [`SINE_BLOCK`] samples; out of
    /// line, so that [`SineTable::value`] inlines into the sample loop).
    #[cold]
    #[inline(never)]
    fn reanchor(&mut self, m: usize) {
        self.anchor = block_anchor(self.cycles, self.phase, m);
        self.block = m;
    }

    fn new(amplitude: f64, frequency_hz: f64, phase: f64, ts: f64) -> Self {
        let cycles = frequency_hz * ts;
        Self {
            cycles,
            phase,
            amplitude,
            advance: core::array::from_fn(|j| block_offset(cycles, j)),
            block: usize::MAX,
            anchor: (0.0, 1.0),
        }
    }

    /// `amplitude · sine_at(cycles, phase, k)`, bit for bit.
    #[inline(always)]
    fn value(&mut self, k: usize) -> f64 {
        let m = k / SINE_BLOCK;
        if m != self.block {
            self.reanchor(m);
        }
        let (sm, cm) = self.anchor;
        let (sj, cj) = self.advance[k % SINE_BLOCK];
        self.amplitude * (sm * cj + cm * sj)
    }
}

/// A reference sampled every `ts`, sample after sample: the values of
/// [`ReferenceConfig::value`] bit for bit, with the sines' tables kept
/// (built once; [`Sampler::value`] never allocates). The runner's preview
/// and the tuner's reference samples use it.
#[derive(Clone, Debug)]
pub struct Sampler {
    reference: ReferenceConfig,
    ts: f64,
    sines: Vec<SineTable>,
}

impl Sampler {
    /// The sampler of `reference` at sample time `ts`.
    pub fn new(reference: ReferenceConfig, ts: f64) -> Self {
        let sines = match &reference {
            ReferenceConfig::Sine {
                amplitude_um,
                frequency_hz,
                phase_rad,
                ..
            } => alloc::vec![SineTable::new(*amplitude_um, *frequency_hz, *phase_rad, ts)],
            ReferenceConfig::Multisine { component, .. } => component
                .iter()
                .map(|c| SineTable::new(c.amplitude_um, c.frequency_hz, c.phase_rad, ts))
                .collect(),
            _ => Vec::new(),
        };
        Self {
            reference,
            ts,
            sines,
        }
    }

    /// y_d at sample k: [`ReferenceConfig::value`]`(k, ts)`, fastest when k
    /// goes up one at a time.
    #[inline(always)]
    pub fn value(&mut self, k: usize) -> f64 {
        match &self.reference {
            ReferenceConfig::Sine { offset_um, .. } => self.sines[0].value(k) + offset_um,
            ReferenceConfig::Multisine { offset_um, .. } => {
                let mut sum = 0.0;
                for s in &mut self.sines {
                    sum += s.value(k);
                }
                offset_um + sum
            }
            r => Self::other(r, k, self.ts),
        }
    }

    /// The references without a table, out of line (see [`SineTable::reanchor`]).
    #[inline(never)]
    fn other(r: &ReferenceConfig, k: usize, ts: f64) -> f64 {
        r.value(k, ts)
    }
}

// ---------------------------------------------------------------- schema

const ANY: Bound = Bound::None;
const ZERO: Bound = Bound::Closed(0.0);

const REF_AMPLITUDE: FieldSpec = FieldSpec::required(ParamSpec::real(
    "amplitude_um",
    "A",
    4.0,
    ANY,
    ANY,
    "µm",
    "",
    "amplitude",
));
const REF_PHASE: FieldSpec = FieldSpec::given(ParamSpec::real(
    "phase_rad",
    "φ",
    0.0,
    ANY,
    ANY,
    "rad",
    "",
    "phase",
));
const REF_OFFSET: FieldSpec = FieldSpec::given(ParamSpec::real(
    "offset_um",
    "",
    0.0,
    ANY,
    ANY,
    "µm",
    "",
    "offset",
));
const REF_LOW: FieldSpec = FieldSpec::required(ParamSpec::real(
    "low_um", "", 2.0, ANY, ANY, "µm", "", "low end",
));
const REF_HIGH: FieldSpec = FieldSpec::required(ParamSpec::real(
    "high_um", "", 10.0, ANY, ANY, "µm", "", "high end",
));
const REF_REPEAT: FieldSpec = FieldSpec::required(ParamSpec::real(
    "frequency_hz",
    "f",
    5.0,
    Bound::Open(0.0),
    ANY,
    "Hz",
    "",
    "repetition frequency",
));

const STEP_FROM: FieldSpec = FieldSpec::given(ParamSpec::real(
    "from_um",
    "",
    0.0,
    ANY,
    ANY,
    "µm",
    "",
    "value before the step",
));
const STEP_TO: FieldSpec = FieldSpec::required(ParamSpec::real(
    "to_um",
    "",
    5.0,
    ANY,
    ANY,
    "µm",
    "",
    "value after the step",
));
const STEP_AT: FieldSpec = FieldSpec::given(ParamSpec::real(
    "at_s",
    "",
    0.0,
    ZERO,
    ANY,
    "s",
    "",
    "step time",
));
const SINE_FREQUENCY: FieldSpec = FieldSpec::required(ParamSpec::real(
    "frequency_hz",
    "f",
    10.0,
    ZERO,
    ANY,
    "Hz",
    "",
    "frequency; the thesis's standard sine is 4 sin(2π·10t − π/2) + 6",
));
const CHIRP_AMPLITUDE_RATE: FieldSpec = FieldSpec::given(ParamSpec::real(
    "amplitude_rate_um_per_s",
    "A′",
    0.0,
    ANY,
    ANY,
    "µm/s",
    "Fig. 2.11",
    "growth of the amplitude: (A + A′t) sin(2π(f + f′t)t + φ) + offset",
));
const CHIRP_FREQUENCY: FieldSpec = FieldSpec::required(ParamSpec::real(
    "frequency_hz",
    "f",
    1.0,
    ANY,
    ANY,
    "Hz",
    "Fig. 2.11",
    "frequency at t = 0",
));
const CHIRP_FREQUENCY_RATE: FieldSpec = FieldSpec::given(ParamSpec::real(
    "frequency_rate_hz_per_s",
    "f′",
    0.0,
    ANY,
    ANY,
    "Hz/s",
    "Fig. 2.11",
    "sweep rate of the frequency, as the thesis writes the chirp (Fig. 2.11, 3.19, 3.27)",
));
const COMPONENT_AMPLITUDE: FieldSpec = FieldSpec::required(ParamSpec::real(
    "amplitude_um",
    "A",
    1.0,
    ANY,
    ANY,
    "µm",
    "",
    "amplitude",
));
const COMPONENT_FREQUENCY: FieldSpec = FieldSpec::required(ParamSpec::real(
    "frequency_hz",
    "f",
    1.0,
    ANY,
    ANY,
    "Hz",
    "",
    "frequency",
));

// An absent key takes its spec's default.
fn default_from_um() -> f64 {
    STEP_FROM.spec.real_default()
}
fn default_at_s() -> f64 {
    STEP_AT.spec.real_default()
}
fn default_phase_rad() -> f64 {
    REF_PHASE.spec.real_default()
}
fn default_offset_um() -> f64 {
    REF_OFFSET.spec.real_default()
}
fn default_amplitude_rate() -> f64 {
    CHIRP_AMPLITUDE_RATE.spec.real_default()
}
fn default_frequency_rate() -> f64 {
    CHIRP_FREQUENCY_RATE.spec.real_default()
}

const STEP_FIELDS: &[FieldSpec] = &[STEP_FROM, STEP_TO, STEP_AT];
const SINE_FIELDS: &[FieldSpec] = &[REF_AMPLITUDE, SINE_FREQUENCY, REF_PHASE, REF_OFFSET];
const MULTISINE_FIELDS: &[FieldSpec] = &[
    REF_OFFSET,
    FieldSpec::required(ParamSpec::other(
        "component",
        "",
        "",
        "",
        "the sine components ([[reference.component]], see COMPONENT_FIELDS), at least one",
    )),
];
const CHIRP_FIELDS: &[FieldSpec] = &[
    REF_AMPLITUDE,
    CHIRP_AMPLITUDE_RATE,
    CHIRP_FREQUENCY,
    CHIRP_FREQUENCY_RATE,
    REF_PHASE,
    REF_OFFSET,
];
const RAMP_FIELDS: &[FieldSpec] = &[REF_LOW, REF_HIGH, REF_REPEAT];
const SAMPLES_FIELDS: &[FieldSpec] = &[
    FieldSpec::derived(ParamSpec::other(
        "values_um",
        "y_d",
        "µm",
        "",
        "the samples, one a sample period (the last one is held); absent: read from file",
    )),
    FieldSpec::derived(ParamSpec::other(
        "file",
        "",
        "",
        "",
        "a CSV file (one column, or t_s,y_d_um), read by the host into values_um",
    )),
];

/// The keys of `[reference]` of each kind (`reference::ReferenceConfig`),
/// without `kind` itself: the schema `ReferenceConfig::validate` checks
/// the table against.
pub static REFERENCE_FIELDS: &[(&str, &[FieldSpec])] = &[
    ("step", STEP_FIELDS),
    ("sine", SINE_FIELDS),
    ("multisine", MULTISINE_FIELDS),
    ("chirp", CHIRP_FIELDS),
    ("sawtooth", RAMP_FIELDS),
    ("triangle", RAMP_FIELDS),
    ("samples", SAMPLES_FIELDS),
];

/// The keys of one `[[reference.component]]` of a multisine
/// (`reference::SineComponent`).
pub static COMPONENT_FIELDS: &[FieldSpec] = &[COMPONENT_AMPLITUDE, COMPONENT_FREQUENCY, REF_PHASE];

use crate::params::keys_are_fields;
keys_are_fields! { STEP_FIELDS, ReferenceConfig::Step { from_um, to_um, at_s } }
keys_are_fields! {
    SINE_FIELDS, ReferenceConfig::Sine {
        amplitude_um, frequency_hz, phase_rad, offset_um,
    }
}
keys_are_fields! { MULTISINE_FIELDS, ReferenceConfig::Multisine { offset_um, component } }
keys_are_fields! {
    CHIRP_FIELDS, ReferenceConfig::Chirp {
        amplitude_um, amplitude_rate_um_per_s, frequency_hz, frequency_rate_hz_per_s, phase_rad,
        offset_um,
    }
}
keys_are_fields! { RAMP_FIELDS, ReferenceConfig::Sawtooth { low_um, high_um, frequency_hz } }
keys_are_fields! { RAMP_FIELDS, ReferenceConfig::Triangle { low_um, high_um, frequency_hz } }
keys_are_fields!(SAMPLES_FIELDS, ReferenceConfig::Samples { values_um, file });
keys_are_fields! { COMPONENT_FIELDS, SineComponent { amplitude_um, frequency_hz, phase_rad } }

/// The keys of `[reference]` of a kind, or `None` for an unknown kind.
pub fn reference_fields(kind: &str) -> Option<&'static [FieldSpec]> {
    REFERENCE_FIELDS
        .iter()
        .find(|(k, _)| *k == kind)
        .map(|(_, f)| *f)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The standard sine starts at its minimum 2 µm and peaks at 10 µm a quarter period later.
    #[test]
    fn standard_sine() {
        let r = ReferenceConfig::default();
        assert!((r.value(0, 0.0005) - 2.0).abs() < 1e-12);
        assert!((r.value(100, 0.0005) - 10.0).abs() < 1e-9); // t = 0.05 s
    }

    /// A step lands on the sample nearest its time.
    #[test]
    fn step_sample() {
        let r = ReferenceConfig::Step {
            from_um: 0.0,
            to_um: 5.0,
            at_s: 0.01,
        };
        assert_eq!(r.value(19, 0.0005), 0.0);
        assert_eq!(r.value(20, 0.0005), 5.0);
    }

    /// Sawtooth and triangle span [low, high].
    #[test]
    fn ramps_span() {
        let s = ReferenceConfig::Sawtooth {
            low_um: 2.0,
            high_um: 10.0,
            frequency_hz: 5.0,
        };
        let v = s.samples(2000, 0.0005);
        let (lo, hi) = v
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert!((lo - 2.0).abs() < 1e-9 && hi > 9.9 && hi <= 10.0);
        let t = ReferenceConfig::Triangle {
            low_um: 2.0,
            high_um: 10.0,
            frequency_hz: 5.0,
        };
        assert!((t.value(200, 0.0005) - 10.0).abs() < 1e-9); // half of 0.2 s period
    }

    /// An empty samples reference is refused.
    #[test]
    fn empty_samples_refused() {
        let r = ReferenceConfig::Samples {
            values_um: Some(Vec::new()),
            file: None,
        };
        assert_eq!(r.validate().unwrap_err().path(), "reference.values_um");
    }
}
