//! The `[stage]` table of the experiment file.

use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use crate::arx::ArxModel;
use crate::error::ConfigError;
use crate::params::FieldSpec;

use super::fields::{DIST_AMPLITUDE, DIST_AT, DIST_DURATION, DIST_FREQUENCY, NOISE, U_MAX, U_MIN};

/// `[name(); N]` of `Self::ALL`, at compile time (a `const fn` cannot take
/// `name` as a function pointer): the choice options of an enum's key,
/// spelt by the enum itself.
macro_rules! names_of_all {
    ($n:literal) => {{
        let mut out = [""; $n];
        let mut i = 0;
        while i < $n {
            out[i] = Self::ALL[i].name();
            i += 1;
        }
        out
    }};
}

/// Which stage to simulate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// The thesis's PS1H80-030U set-up (Sec. 2.3.1), as a physical chain:
    /// what u is (the piezo voltage, 0–65 V by default), the chain's
    /// constants and its calibration against (2.2) are documented on
    /// [`super::sim::SimStage`].
    #[default]
    Ps1h80,
    /// The stage IS the ARX model (2.1) of `[stage.model]`; forces enter as p_k.
    Nominal,
}

/// The hysteresis model of the simulated stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HysteresisKind {
    /// A linear stage. On `ps1h80`: linear at the small-signal gain (the
    /// Prandtl-Ishlinskii model's slope after a reversal times the
    /// mechanics' gain, ≈ 0.46 µm/V, the gain of (2.2)), so a law designed
    /// on (2.2) controls it; see [`super::sim::small_signal_fraction`].
    None,
    /// Prandtl-Ishlinskii (1.2)–(1.5).
    PrandtlIshlinskii,
    /// Bouc-Wen (1.8).
    BoucWen,
    /// Preisach (1.1).
    Preisach,
    /// Maxwell slip (1.6)–(1.7).
    MaxwellSlip,
}

impl Preset {
    /// Every preset, in the order hosts list them.
    pub const ALL: [Self; 2] = [Self::Ps1h80, Self::Nominal];

    /// Every preset's name, in [`Self::ALL`]'s order (the `stage.preset`
    /// spec's options).
    pub const NAMES: [&'static str; 2] = names_of_all!(2);

    /// Its name as the `stage.preset` key spells it.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Ps1h80 => "ps1h80",
            Self::Nominal => "nominal",
        }
    }

    /// The preset named `s`, or a refusal under `path` listing every name:
    /// the one wording for every host's option or field.
    pub fn parse(s: &str, path: &str) -> Result<Self, ConfigError> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|p| p.name()).collect();
                ConfigError::invalid(
                    path,
                    alloc::format!(
                        "unknown preset \"{s}\" (expected one of: {})",
                        names.join(", ")
                    ),
                )
            })
    }
}

impl HysteresisKind {
    /// Every hysteresis model, in the order hosts list them.
    pub const ALL: [Self; 5] = [
        Self::None,
        Self::PrandtlIshlinskii,
        Self::BoucWen,
        Self::Preisach,
        Self::MaxwellSlip,
    ];

    /// Every model's name, in [`Self::ALL`]'s order (the `stage.hysteresis`
    /// spec's options).
    pub const NAMES: [&'static str; 5] = names_of_all!(5);

    /// The `[stage]` key of its parameter table (`stage.bouc_wen`, …), or
    /// `None` for the linear stage, which has none.
    pub fn table(self) -> Option<&'static str> {
        match self {
            Self::None => None,
            Self::PrandtlIshlinskii => Some("prandtl_ishlinskii"),
            Self::BoucWen => Some("bouc_wen"),
            Self::Preisach => Some("preisach"),
            Self::MaxwellSlip => Some("maxwell_slip"),
        }
    }

    /// Its name as the `stage.hysteresis` key spells it.
    pub const fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::PrandtlIshlinskii => "prandtl-ishlinskii",
            Self::BoucWen => "bouc-wen",
            Self::Preisach => "preisach",
            Self::MaxwellSlip => "maxwell-slip",
        }
    }
}

/// The kind of an external force.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DisturbanceKind {
    /// A rectangular pulse of `duration_s`.
    Impulse,
    /// A step from `at_s` on.
    Step,
    /// `amplitude sin(2πf(t − at))` from `at_s` on.
    Sine,
}

impl DisturbanceKind {
    /// Every kind, in the order hosts list them.
    pub const ALL: [Self; 3] = [Self::Impulse, Self::Step, Self::Sine];

    /// Every kind's name, in [`Self::ALL`]'s order (the
    /// `stage.disturbance.kind` spec's options).
    pub const NAMES: [&'static str; 3] = names_of_all!(3);

    /// Its name as the `kind` key of a `[[stage.disturbance]]` spells it.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Impulse => "impulse",
            Self::Step => "step",
            Self::Sine => "sine",
        }
    }
}

/// One `[[stage.disturbance]]`: an external force, as output-equivalent
/// displacement (µm of static deflection it would cause).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceConfig {
    /// Impulse, step or sine.
    pub kind: DisturbanceKind,
    /// Start time, s.
    #[serde(default = "default_at_s")]
    pub at_s: f64,
    /// Amplitude, µm (output-equivalent).
    pub amplitude_um: f64,
    /// Impulse width, s.
    #[serde(default = "default_impulse_s")]
    pub duration_s: f64,
    /// Sine frequency, Hz.
    #[serde(default = "default_sine_hz")]
    pub frequency_hz: f64,
}

// An absent key takes its spec's default (`stage::fields`).
fn default_at_s() -> f64 {
    DIST_AT.spec.real_default()
}
fn default_impulse_s() -> f64 {
    DIST_DURATION.spec.real_default()
}
fn default_sine_hz() -> f64 {
    DIST_FREQUENCY.spec.real_default()
}

impl DisturbanceConfig {
    /// The force at time t, µm.
    pub fn value(&self, t: f64) -> f64 {
        if t < self.at_s {
            return 0.0;
        }
        match self.kind {
            DisturbanceKind::Impulse => {
                if t < self.at_s + self.duration_s {
                    self.amplitude_um
                } else {
                    0.0
                }
            }
            DisturbanceKind::Step => self.amplitude_um,
            DisturbanceKind::Sine => {
                self.amplitude_um
                    * libm::sin(core::f64::consts::TAU * self.frequency_hz * (t - self.at_s))
            }
        }
    }
}

/// The `[stage]` table. Absent keys take the preset's values.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StageConfig {
    /// `ps1h80` (default) or `nominal`.
    pub preset: Preset,
    /// Lower end of the actuator range (the output clamp), V; preset's if absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub u_min_v: Option<f64>,
    /// Upper end of the actuator range (the output clamp), V; preset's if absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub u_max_v: Option<f64>,
    /// Hysteresis model; preset's if absent (ps1h80: prandtl-ishlinskii; nominal: none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hysteresis: Option<HysteresisKind>,
    /// Creep on or off; preset's if absent (ps1h80: on; nominal: off).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub creep: Option<bool>,
    /// Sensor noise, RMS µm; preset's if absent (ps1h80: 0.002; nominal: 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_um: Option<f64>,
    /// The seed of every random draw of the run.
    pub seed: u64,
    /// External forces.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub disturbance: Vec<DisturbanceConfig>,
    /// The plant of the `nominal` preset; default (2.2).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<ArxModel>,
    /// Prandtl-Ishlinskii parameters (`[stage.prandtl_ishlinskii]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prandtl_ishlinskii: Option<super::hysteresis::PiParams>,
    /// Bouc-Wen parameters (`[stage.bouc_wen]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bouc_wen: Option<super::hysteresis::BoucWenParams>,
    /// Preisach parameters (`[stage.preisach]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preisach: Option<super::hysteresis::PreisachParams>,
    /// Maxwell-slip parameters (`[stage.maxwell_slip]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub maxwell_slip: Option<super::hysteresis::MaxwellSlipParams>,
    /// Creep model parameters (`[stage.creep_model]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub creep_model: Option<super::creep::CreepParams>,
}

#[cfg(all(test, feature = "std"))]
std::thread_local! {
    /// How many times [`StageConfig::validate`] ran on this thread (the
    /// "validated once" tests count them).
    pub(crate) static VALIDATIONS: core::cell::Cell<usize> = const { core::cell::Cell::new(0) };
}

impl StageConfig {
    /// The actuator range `(u_min_v, u_max_v)`, V: the keys given, the
    /// preset's range for the others ([`super::sim::PS1H80_U_RANGE`],
    /// [`super::nominal::NOMINAL_U_RANGE`]). Ordered once validated: the one
    /// place that rule is checked and worded.
    pub fn u_range(&self) -> (f64, f64) {
        let (lo, hi) = match self.preset {
            Preset::Ps1h80 => super::sim::PS1H80_U_RANGE,
            Preset::Nominal => super::nominal::NOMINAL_U_RANGE,
        };
        (self.u_min_v.unwrap_or(lo), self.u_max_v.unwrap_or(hi))
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<(), ConfigError> {
        #[cfg(all(test, feature = "std"))]
        VALIDATIONS.with(|n| n.set(n.get() + 1));
        for (f, v) in [(&U_MIN, self.u_min_v), (&U_MAX, self.u_max_v)] {
            if let Some(x) = v {
                f.spec
                    .check_real(alloc::format!("stage.{}", f.spec.name), x)?;
            }
        }
        let (lo, hi) = self.u_range();
        if lo >= hi {
            let given = if self.u_min_v.is_some() {
                ""
            } else {
                ", the preset's"
            };
            return Err(ConfigError::invalid(
                "stage.u_max_v",
                alloc::format!("must be above stage.u_min_v = {lo}{given}, got {hi}"),
            ));
        }
        if let Some(n) = self.noise_um {
            NOISE.spec.check_real("stage.noise_um", n)?;
        }
        for (i, d) in self.disturbance.iter().enumerate() {
            let reals = [
                (&DIST_AT, d.at_s),
                (&DIST_AMPLITUDE, d.amplitude_um),
                (&DIST_DURATION, d.duration_s),
                (&DIST_FREQUENCY, d.frequency_hz),
            ];
            let path = |f: &FieldSpec| alloc::format!("stage.disturbance[{i}].{}", f.spec.name);
            // Every value finite first (a width of inf is "not a finite
            // number"), then each against its spec's range.
            if let Some((f, _)) = reals.iter().find(|(_, x)| !x.is_finite()) {
                return Err(ConfigError::invalid(path(f), "not a finite number"));
            }
            for (f, x) in reals {
                f.spec.check_real(path(f), x)?;
            }
        }
        if let Some(m) = &self.model {
            m.validate("stage.model")?;
        }
        if let Some(c) = &self.creep_model {
            c.validate()?;
        }
        Ok(())
    }

    /// The sum of every external force at time t, µm.
    pub fn force(&self, t: f64) -> f64 {
        self.disturbance.iter().map(|d| d.value(t)).sum()
    }
}

#[cfg(all(test, feature = "text"))]
#[allow(clippy::unwrap_used)]
mod names_tests {
    use super::*;
    use alloc::string::ToString;

    /// Every preset's and hysteresis model's name is the one serde reads
    /// and writes, and `Preset::parse` reads it back.
    #[test]
    fn names_are_the_file_keys() {
        for p in Preset::ALL {
            assert_eq!(serde_json::to_value(p).unwrap(), p.name());
            assert_eq!(Preset::parse(p.name(), "x").unwrap(), p);
        }
        for h in HysteresisKind::ALL {
            assert_eq!(serde_json::to_value(h).unwrap(), h.name());
        }
        for k in DisturbanceKind::ALL {
            assert_eq!(serde_json::to_value(k).unwrap(), k.name());
        }
        // One more name than an enum has is refused.
        assert!(serde_json::from_value::<HysteresisKind>("dahl".into()).is_err());
        // Each model's table is the StageConfig key of its parameters.
        let tables: Vec<_> = HysteresisKind::ALL
            .iter()
            .filter_map(|h| h.table())
            .collect();
        let full = serde_json::to_value(StageConfig {
            prandtl_ishlinskii: Some(Default::default()),
            bouc_wen: Some(Default::default()),
            preisach: Some(Default::default()),
            maxwell_slip: Some(Default::default()),
            ..StageConfig::default()
        })
        .unwrap();
        for t in &tables {
            assert!(full.get(t).is_some(), "{t}");
        }
        assert_eq!(tables.len(), 4);
        let e = Preset::parse("nope", "--sim").unwrap_err();
        assert_eq!(
            e.to_string(),
            "--sim: unknown preset \"nope\" (expected one of: ps1h80, nominal)"
        );
    }
}
