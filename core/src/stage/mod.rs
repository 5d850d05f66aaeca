//! Stages: the [`Stage`] trait, the simulated PS1H80 stage and the nominal
//! ARX plant the theorems speak of.
//!
//! The set of stages is open (a real stage behind `hw-bridge`, a test stage),
//! so a stage is a small trait; the simulated models inside are concrete types.

use alloc::boxed::Box;
use core::fmt;

use crate::error::ConfigError;

pub mod config;
pub mod converter;
pub mod creep;
pub mod fields;
pub mod hysteresis;
pub mod nominal;
pub mod sim;
pub mod test_stage;

pub use config::{DisturbanceConfig, DisturbanceKind, HysteresisKind, Preset, StageConfig};

/// A stage's fixed facts: its name, the limits the loop enforces on it and
/// who keeps its time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageInfo {
    /// A short name, e.g. `sim:ps1h80`, `serial`.
    pub name: &'static str,
    /// The limits the loop enforces on it.
    pub limits: StageLimits,
    /// What the stage promises about time.
    pub timing: StageTiming,
}

/// A stage's limits: the output range, its safe value, the slew rate and
/// the travel, in V, V/s and µm. The one type that holds them: the stage
/// reports them ([`StageInfo`]), the guard enforces them
/// ([`crate::safety::Limits`], with the slew step per sample it derives),
/// the lab protocol tells them to a client and the device protocol to a
/// DAQ. Checked by [`StageLimits::checked`] before any loop uses them.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct StageLimits {
    /// The lowest output the loop lets through, V: every u is clamped to
    /// `[u_min_v, u_max_v]`.
    pub u_min_v: f64,
    /// The highest output the loop lets through, V.
    pub u_max_v: f64,
    /// The output a parked stage holds, V (inside `[u_min_v, u_max_v]`;
    /// 0 V for a piezo: no field across the ceramic).
    pub u_safe_v: f64,
    /// The largest rate of change of u the loop lets through, V/s
    /// (`f64::INFINITY`: no slew limit). The loop limits every step to
    /// `slew_v_per_s · Ts`, and a park ramps at this rate.
    pub slew_v_per_s: f64,
    /// The stage's travel, µm: a reading outside `[y_min_um, y_max_um]`
    /// trips the loop (the sensor or the stage is not what the law assumes).
    /// May be `-inf`.
    pub y_min_um: f64,
    /// The upper end of the travel, µm (see `y_min_um`; may be `inf`).
    pub y_max_um: f64,
}

impl StageLimits {
    /// These limits if they are consistent, refused (naming the stage
    /// field) unless the output range is finite and ordered, the safe value
    /// lies in it, the slew rate is positive (infinity allowed) and the
    /// travel is ordered (infinite ends allowed).
    pub fn checked(self) -> Result<Self, ConfigError> {
        let bad = |path: &str, reason: &str| Err(ConfigError::invalid(path, reason));
        if !(self.u_min_v.is_finite() && self.u_max_v.is_finite() && self.u_min_v <= self.u_max_v) {
            return bad(
                "stage.u_max_v",
                "the stage's output range must be finite with u_min_v <= u_max_v",
            );
        }
        if !(self.u_safe_v >= self.u_min_v && self.u_safe_v <= self.u_max_v) {
            return bad(
                "stage.u_safe_v",
                "the stage's safe output must lie inside its output range",
            );
        }
        if !positive_or_inf(self.slew_v_per_s) {
            return Err(slew_refused());
        }
        if self.y_min_um.is_nan() || self.y_max_um.is_nan() || self.y_min_um >= self.y_max_um {
            return bad(
                "stage.y_max_um",
                "the stage's travel must have y_min_um < y_max_um",
            );
        }
        Ok(self)
    }

    /// `u` clamped into the output range, V.
    #[inline]
    pub fn clamp_u(&self, u: f64) -> f64 {
        u.clamp(self.u_min_v, self.u_max_v)
    }
}

/// True for a positive slew limit (per second or per sample; infinity: none).
pub(crate) fn positive_or_inf(slew: f64) -> bool {
    !(slew.is_nan() || slew <= 0.0)
}

/// The refusal of a slew limit that is not positive.
pub(crate) fn slew_refused() -> ConfigError {
    ConfigError::invalid(
        "stage.slew_v_per_s",
        "the stage's slew limit must be positive (infinity: none)",
    )
}

/// Who keeps time for a stage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StageTiming {
    /// A simulation: `write` advances the model by Ts, at any Ts. Runs as
    /// fast as the host can, or paced by the caller.
    Simulated,
    /// A real stage whose `read` and `write` return at once: the caller
    /// paces the loop against its own clock, at Ts ≥ `min_ts_s`.
    HostPaced {
        /// The shortest sample time the link can serve, s.
        min_ts_s: f64,
    },
    /// A real stage that samples on its own clock (a streaming DAQ): `read`
    /// blocks until the device's next sample, at most one sample time.
    DevicePaced {
        /// The device's sample time, s.
        ts_s: f64,
    },
}

/// Why a stage could not be read or written.
#[derive(Clone, Debug, PartialEq)]
pub enum StageError {
    /// The link to a real stage failed (device gone, I/O error); the message says which.
    Link(alloc::string::String),
    /// A real stage did not answer within its deadline.
    Timeout,
    /// The stage reported a value that is not a finite number.
    NotFinite,
    /// The sample deadline was missed (real-time stages only).
    Overrun,
    /// The device reported a fault of its own (its code; see the device
    /// protocol), e.g. its own trip or watchdog.
    Device(u16),
}

impl fmt::Display for StageError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Link(m) => write!(f, "stage link: {m}"),
            Self::Timeout => f.write_str("the stage did not answer in time"),
            Self::NotFinite => f.write_str("stage returned a non-finite reading"),
            Self::Overrun => f.write_str("sample deadline missed"),
            Self::Device(c) => write!(f, "the device reported fault {c}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for StageError {}

/// A positioning stage, sampled every Ts.
///
/// Contract, per sample k: the loop calls [`Stage::read`] once (y_k, µm),
/// computes u_k, clamps and slew-limits it to the limits of [`Stage::info`],
/// then calls [`Stage::write`] once; the stage MUST hold u_k until the next
/// sample (zero order hold). A simulated stage advances its time by Ts in
/// `write`; a real one returns at once and the caller paces the loop (see
/// [`StageTiming`]). Neither method blocks longer than one sample. An error
/// means the sample is lost: the caller trips, parks the stage and keeps
/// what it recorded.
pub trait Stage: Send {
    /// Fixed facts: name, limits, timing.
    fn info(&self) -> StageInfo;

    /// The sensor reading y_k, µm.
    fn read(&mut self) -> Result<f64, StageError>;

    /// Applies u_k (already clamped and slew-limited), V, held until the next sample.
    fn write(&mut self, u_v: f64) -> Result<(), StageError>;

    /// Makes the stage safe and leaves it so: hold [`StageLimits::u_safe_v`]
    /// and stop driving. The loop first ramps u to the safe value at the
    /// slew limit, sample by sample, then calls this once; it is also the
    /// last resort when the loop cannot ramp (the link is gone, the process
    /// exits). A device with its own safety ramps by itself. MUST be safe to
    /// call more than once. The default writes the safe value.
    fn park(&mut self) -> Result<(), StageError> {
        let safe = self.info().limits.u_safe_v;
        self.write(safe)
    }

    /// Hits the stage with an external force pulse now (the lab's button):
    /// an output-equivalent displacement of `amplitude_um` for `duration_s`.
    /// Returns false if the stage cannot be hit (a real stage).
    fn hit(&mut self, amplitude_um: f64, duration_s: f64) -> bool {
        let _ = (amplitude_um, duration_s);
        false
    }

    /// The simulated stage this is, if it is one of core's: the runner
    /// then runs its samples with the stage's calls inlined rather than
    /// through the vtable. Only core's simulated stages answer;
    /// the default, and every other stage, is `None`.
    fn concrete(&mut self) -> Option<Concrete<'_>> {
        None
    }
}

/// One of core's simulated stages, by its type ([`Stage::concrete`]).
#[derive(Debug)]
pub enum Concrete<'a> {
    /// The `ps1h80` chain.
    Sim(&'a mut sim::SimStage),
    /// The `nominal` ARX model.
    Nominal(&'a mut nominal::NominalStage),
}

impl<S: Stage + ?Sized> Stage for Box<S> {
    fn info(&self) -> StageInfo {
        (**self).info()
    }
    fn read(&mut self) -> Result<f64, StageError> {
        (**self).read()
    }
    fn write(&mut self, u_v: f64) -> Result<(), StageError> {
        (**self).write(u_v)
    }
    fn park(&mut self) -> Result<(), StageError> {
        (**self).park()
    }
    fn hit(&mut self, amplitude_um: f64, duration_s: f64) -> bool {
        (**self).hit(amplitude_um, duration_s)
    }
    fn concrete(&mut self) -> Option<Concrete<'_>> {
        (**self).concrete()
    }
}

/// The hit a user types (the lab's "Hit the stage" fields, the argument of
/// [`Stage::hit`]): an output-equivalent force pulse of `amplitude_um` for
/// `duration_s`. The bounds are a user's, not the stage's: a pulse larger
/// than any stage's travel, or longer than a lesson's run, is a typing slip.
pub static HIT_FIELDS: &[crate::params::FieldSpec] = &[
    crate::params::FieldSpec {
        spec: crate::params::ParamSpec::real(
            "amplitude_um",
            "",
            0.5,
            crate::params::Bound::Closed(-100.0),
            crate::params::Bound::Closed(100.0),
            "µm",
            "",
            "the pulse's output-equivalent displacement (negative pushes down)",
        ),
        absent: crate::params::Absent::Default,
    },
    crate::params::FieldSpec {
        spec: crate::params::ParamSpec::real(
            "duration_s",
            "",
            0.01,
            crate::params::Bound::Open(0.0),
            crate::params::Bound::Closed(10.0),
            "s",
            "",
            "how long the pulse lasts (at least one sample)",
        ),
        absent: crate::params::Absent::Default,
    },
];

/// The open-loop sweep a user types (the lab's u–y tab, Fig. 1.2): `cycles`
/// raised cosines u = peak·(1 − cos 2πft)/2 of `peak_v` at `frequency_hz`,
/// fed to [`drive_open_loop`] (which clamps u to the stage's safe range).
/// At most [`SWEEP_MAX_SAMPLES`] samples.
pub static SWEEP_FIELDS: &[crate::params::FieldSpec] = &[
    crate::params::FieldSpec {
        spec: crate::params::ParamSpec::real(
            "peak_v",
            "",
            60.0,
            crate::params::Bound::Open(0.0),
            crate::params::Bound::Closed(1000.0),
            "V",
            "",
            "the first cycle's peak input (the stage clamps u to its safe range)",
        ),
        absent: crate::params::Absent::Default,
    },
    crate::params::FieldSpec {
        spec: crate::params::ParamSpec::real(
            "frequency_hz",
            "f",
            1.0,
            crate::params::Bound::Open(0.0),
            crate::params::Bound::Closed(1000.0),
            "Hz",
            "",
            "cycles a second; cycles/f is the sweep's duration",
        ),
        absent: crate::params::Absent::Default,
    },
    crate::params::FieldSpec {
        spec: crate::params::ParamSpec {
            name: "cycles",
            symbol: "",
            kind: crate::params::ParamKind::Int {
                default: 4,
                min: 1,
                max: 100,
            },
            unit: "",
            equation: "",
            doc: "raised-cosine cycles (with shrinking, each smaller than the last)",
        },
        absent: crate::params::Absent::Default,
    },
];

/// The most samples of one open-loop sweep (the lab's u–y tab): 2,000,000,
/// 16 MB per column.
pub const SWEEP_MAX_SAMPLES: usize = 2_000_000;

/// Drives a stage open loop (no controller): for each u_k, reads y_k, then
/// applies u_k clamped to the stage's safe range, written back into `u` so
/// the caller keeps what was really applied. Returns the readings. Used by
/// identification (Sec. 2.3.2) and the lab's open-loop sweep (Fig. 1.2).
pub fn drive_open_loop(
    stage: &mut dyn Stage,
    u: &mut [f64],
) -> Result<alloc::vec::Vec<f64>, StageError> {
    let limits = stage.info().limits;
    let mut y = alloc::vec::Vec::with_capacity(u.len());
    for uk in u.iter_mut() {
        y.push(stage.read()?);
        *uk = limits.clamp_u(*uk);
        stage.write(*uk)?;
    }
    Ok(y)
}

/// Builds the simulated stage a `[stage]` table describes, sampled every
/// `ts`: validated once, by the preset's constructor.
pub fn build(cfg: &StageConfig, ts: f64) -> Result<Box<dyn Stage>, ConfigError> {
    Ok(SimPlan::new(cfg, ts)?.into_stage())
}

/// A simulated stage built once, at rest, from a `[stage]` table (the one
/// validation of that table): each run starts from a copy
/// ([`SimPlan::stage`]), so no run validates or folds the stage again.
#[derive(Clone, Debug)]
pub struct SimPlan {
    proto: SimProto,
    info: StageInfo,
}

// One per experiment, never in an array: boxing the larger variant would
// only add an allocation per run.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum SimProto {
    Ps1h80(sim::SimStage),
    Nominal(nominal::NominalStage),
}

impl SimPlan {
    /// The stage of `cfg` sampled every `ts`, or the first value it refuses.
    pub fn new(cfg: &StageConfig, ts: f64) -> Result<Self, ConfigError> {
        let proto = match cfg.preset {
            Preset::Ps1h80 => SimProto::Ps1h80(sim::SimStage::new(cfg, ts)?),
            Preset::Nominal => SimProto::Nominal(nominal::NominalStage::new(cfg, ts)?),
        };
        let info = match &proto {
            SimProto::Ps1h80(s) => s.info(),
            SimProto::Nominal(s) => s.info(),
        };
        Ok(Self { proto, info })
    }

    /// The stage's fixed facts.
    pub fn info(&self) -> StageInfo {
        self.info
    }

    /// A fresh stage at rest: a copy of the one built.
    pub fn stage(&self) -> Box<dyn Stage> {
        self.clone().into_stage()
    }

    fn into_stage(self) -> Box<dyn Stage> {
        match self.proto {
            SimProto::Ps1h80(s) => Box::new(s),
            SimProto::Nominal(s) => Box::new(s),
        }
    }
}

/// The small-signal static gain of the stage `cfg` describes, µm/V: what the
/// identification of Sec. 2.3.2 sees and what a law designed on (2.1) needs
/// its model's static gain to match. `ps1h80`: the mechanics' K times the
/// hysteresis model's slope after a reversal (Prandtl-Ishlinskii: its linear
/// term K of (1.5); `none`: [`sim::small_signal_fraction`]); `nominal`: its
/// model's static gain. `None` where the model has no closed-form slope
/// (Bouc-Wen, Preisach, Maxwell slip) or its parameters are invalid.
pub fn small_signal_gain(cfg: &StageConfig) -> Option<f64> {
    match cfg.preset {
        Preset::Nominal => Some(
            cfg.model
                .clone()
                .unwrap_or_else(crate::arx::ArxModel::thesis)
                .static_gain(),
        ),
        Preset::Ps1h80 => {
            let k = sim::PS1H80_MECHANICS.gain_um_per_v;
            match cfg.hysteresis.unwrap_or(HysteresisKind::PrandtlIshlinskii) {
                HysteresisKind::None => Some(k * sim::small_signal_fraction()),
                HysteresisKind::PrandtlIshlinskii => {
                    let d = hysteresis::PiParams::default();
                    let p = cfg.prandtl_ishlinskii.as_ref().unwrap_or(&d);
                    hysteresis::PrandtlIshlinskii::new(p, sim::HYSTERESIS_V_MAX)
                        .ok()
                        .map(|m| k * m.linear_gain())
                }
                _ => None,
            }
        }
    }
}
