//! What stands between a control law and the amplifier: the output clamp,
//! the slew-rate limit, the travel and sensor checks that trip the loop, and
//! the ramp that parks the output at its safe value.
//!
//! The same code runs in the host's closed loop ([`crate::runner::ClosedLoop`])
//! and, later, in the DAQ's firmware: it is `no_std`, keeps no heap, and
//! every method here is O(1) with no allocation (a [`TripReason`] built
//! from a [`StageError::Link`] carries the error's message, allocated by
//! whoever produced that error, not here).
//!
//! Choices made here (not from the thesis, which clamps the actuator
//! voltage and says no more, Sec. 2.3.1):
//! - The law's raw u goes through, in this order: non-finite → hold the last
//!   applied u; clamp to `[u_min, u_max]`; limit the step from the last
//!   applied u to ±`slew_per_sample`; clamp again (only binds before the
//!   first sample, when the start value may lie outside the range). Within
//!   the limits the law's u passes bit for bit.
//! - A reading that is not finite, or outside the travel `[y_min, y_max]`,
//!   trips; the loop then ramps u to `u_safe` at the slew limit, one sample a
//!   step, and parks the stage ([`crate::stage::Stage::park`]).
//! - The park ramp moves by at most one slew step a sample and lands exactly
//!   on `u_safe` (the last step is shortened, never overshoots).

use core::fmt;

use crate::error::ConfigError;
use crate::stage::{StageError, StageLimits, positive_or_inf, slew_refused};

/// The limits the guard enforces: a stage's [`StageLimits`] and the slew
/// step per sample derived from them and the sample time. Built once,
/// checked once ([`Limits::new`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// The stage's limits.
    pub stage: StageLimits,
    /// Largest change of u from one sample to the next, V:
    /// `slew_v_per_s · Ts` (`f64::INFINITY`: no slew limit).
    pub slew_per_sample: f64,
}

impl Limits {
    /// The limits of a stage sampled every `ts` seconds, refused (naming
    /// the field) unless `ts` is positive and the stage's limits pass
    /// [`StageLimits::checked`].
    pub fn new(stage: &StageLimits, ts: f64) -> Result<Self, ConfigError> {
        if !(ts.is_finite() && ts > 0.0) {
            return Err(ConfigError::OutOfRange {
                path: "run.sample_time_s".into(),
                value: ts,
                range: "(0, inf)".into(),
                equation: "",
            });
        }
        Self {
            stage: *stage,
            slew_per_sample: stage.slew_v_per_s * ts,
        }
        .checked()
    }

    /// Limits given with their slew step per sample, as a DAQ device
    /// receives them in its configuration: the stage's slew rate is that
    /// step over the sample time `ts` (s), the step itself is kept as
    /// given, bit for bit. `stage`'s own slew rate is not read. Not checked
    /// ([`Limits::checked`]).
    pub fn per_sample(stage: StageLimits, slew_per_sample: f64, ts: f64) -> Self {
        Self {
            stage: StageLimits {
                slew_v_per_s: slew_per_sample / ts,
                ..stage
            },
            slew_per_sample,
        }
    }

    /// These limits if they are consistent: the stage's pass
    /// [`StageLimits::checked`] and the slew step is positive (infinity
    /// allowed).
    pub fn checked(self) -> Result<Self, ConfigError> {
        self.stage.checked()?;
        if !positive_or_inf(self.slew_per_sample) {
            return Err(slew_refused());
        }
        Ok(self)
    }

    /// Samples a full park ramp takes at most from anywhere in the range
    /// (1 with no slew limit): a bound for buffers that record the ramp.
    pub fn max_ramp_samples(&self) -> usize {
        let span = self.stage.u_max_v - self.stage.u_min_v;
        if span <= 0.0 || !self.slew_per_sample.is_finite() {
            return 1;
        }
        let n = libm::ceil(span / self.slew_per_sample);
        if n >= usize::MAX as f64 {
            usize::MAX
        } else {
            n as usize + 1
        }
    }
}

/// Why the loop stopped driving the stage and parked it.
///
/// [`TripReason::code`] is the stable number that goes into records and
/// onto the wire; [`fmt::Display`] is the sentence for people.
#[derive(Clone, Debug, PartialEq)]
pub enum TripReason {
    /// A reading outside the stage's travel, µm.
    Travel {
        /// The reading that tripped, µm.
        y_um: f64,
    },
    /// A reading that is not a finite number.
    SensorNotFinite,
    /// The stage could not be read or written (the sample was lost).
    Stage(StageError),
    /// The controlling client went silent while driving (the bridge's watchdog).
    Watchdog,
    /// An emergency stop.
    EStop,
    /// A reason of the host's own, by its code (at least [`TripReason::HOST_MIN`]).
    Host(u16),
}

impl TripReason {
    /// [`TripReason::Travel`].
    pub const TRAVEL: u16 = 1;
    /// [`TripReason::SensorNotFinite`].
    pub const SENSOR_NOT_FINITE: u16 = 2;
    /// [`TripReason::Watchdog`].
    pub const WATCHDOG: u16 = 3;
    /// [`TripReason::EStop`].
    pub const ESTOP: u16 = 4;
    /// [`TripReason::Stage`] with [`StageError::Link`].
    pub const STAGE_LINK: u16 = 16;
    /// [`TripReason::Stage`] with [`StageError::Timeout`].
    pub const STAGE_TIMEOUT: u16 = 17;
    /// [`TripReason::Stage`] with [`StageError::NotFinite`].
    pub const STAGE_NOT_FINITE: u16 = 18;
    /// [`TripReason::Stage`] with [`StageError::Overrun`].
    pub const STAGE_OVERRUN: u16 = 19;
    /// [`TripReason::Stage`] with [`StageError::Device`] (the device's own
    /// code is in the message).
    pub const STAGE_DEVICE: u16 = 20;
    /// The smallest code of a [`TripReason::Host`] reason: core's codes are
    /// all below it, so a host picks its own from here on.
    pub const HOST_MIN: u16 = 256;

    /// The stable code: see the associated constants. `Host(c)` gives `c`.
    pub fn code(&self) -> u16 {
        match self {
            Self::Travel { .. } => Self::TRAVEL,
            Self::SensorNotFinite => Self::SENSOR_NOT_FINITE,
            Self::Watchdog => Self::WATCHDOG,
            Self::EStop => Self::ESTOP,
            Self::Stage(e) => match e {
                StageError::Link(_) => Self::STAGE_LINK,
                StageError::Timeout => Self::STAGE_TIMEOUT,
                StageError::NotFinite => Self::STAGE_NOT_FINITE,
                StageError::Overrun => Self::STAGE_OVERRUN,
                StageError::Device(_) => Self::STAGE_DEVICE,
            },
            Self::Host(c) => *c,
        }
    }

    /// What a trip code means, without the details only the reason itself
    /// holds (the reading, the device's code): for a host that learns of a
    /// trip by its code alone, e.g. from the real-time thread, which sends
    /// the code and never formats. The full sentence is the reason's
    /// `Display`.
    pub fn describe_code(code: u16) -> &'static str {
        match code {
            Self::TRAVEL => "a reading outside the stage's travel",
            Self::SENSOR_NOT_FINITE => "the sensor gave a non-finite reading",
            Self::WATCHDOG => "watchdog: the controlling client went silent",
            Self::ESTOP => "emergency stop",
            Self::STAGE_LINK => "the link to the stage failed",
            Self::STAGE_TIMEOUT => "the stage did not answer in time",
            Self::STAGE_NOT_FINITE => "the stage returned a non-finite reading",
            Self::STAGE_OVERRUN => "a sample deadline was missed",
            Self::STAGE_DEVICE => "the device reported a fault",
            _ => "stopped by the host",
        }
    }

    /// True when the stage can no longer be driven sample by sample (its
    /// link is gone, or the device tripped by itself and ramps on its own):
    /// the loop then parks at once instead of ramping.
    pub fn link_lost(&self) -> bool {
        matches!(
            self,
            Self::Stage(StageError::Link(_)) | Self::Stage(StageError::Device(_))
        )
    }
}

impl fmt::Display for TripReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Travel { y_um } => {
                write!(f, "the reading y = {y_um} µm is outside the stage's travel")
            }
            Self::SensorNotFinite => f.write_str("the sensor gave a non-finite reading"),
            Self::Stage(e) => write!(f, "{e}"),
            Self::Watchdog => f.write_str("watchdog: the controlling client went silent"),
            Self::EStop => f.write_str("emergency stop"),
            Self::Host(c) => write!(f, "stopped by the host (code {c})"),
        }
    }
}

/// Turns the law's raw output into the output the stage may apply, and
/// checks every reading. Counts what it changed.
#[derive(Clone, Debug)]
pub struct Guard {
    limits: Limits,
    last: f64,
    held: u64,
    clamped: u64,
    slewed: u64,
}

impl Guard {
    /// A guard whose last applied output is `u_start` (clamped into the
    /// range): the value the stage holds before the first sample (0 V for
    /// a stage at rest, as the experiment format starts every run).
    pub fn new(limits: Limits, u_start: f64) -> Self {
        let last = if u_start.is_finite() {
            limits.stage.clamp_u(u_start)
        } else {
            limits.stage.u_safe_v
        };
        Self {
            limits,
            last,
            held: 0,
            clamped: 0,
            slewed: 0,
        }
    }

    /// The limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The last output applied ([`Guard::commit`]), V.
    #[inline]
    pub fn last(&self) -> f64 {
        self.last
    }

    /// Checks a reading: `Ok(y)` inside the travel, else the trip.
    #[inline]
    pub fn check(&self, y: f64) -> Result<f64, TripReason> {
        if !y.is_finite() {
            Err(TripReason::SensorNotFinite)
        } else if y < self.limits.stage.y_min_um || y > self.limits.stage.y_max_um {
            Err(TripReason::Travel { y_um: y })
        } else {
            Ok(y)
        }
    }

    /// The output to apply for the law's `raw` u: a non-finite value holds
    /// the last applied u; otherwise clamp, then slew-limit against the last
    /// applied u (module doc). Call [`Guard::commit`] once it is written.
    #[inline]
    pub fn limit(&mut self, raw: f64) -> f64 {
        let l = &self.limits;
        let s = &l.stage;
        if !raw.is_finite() {
            self.held += 1;
            return self.last;
        }
        let target = s.clamp_u(raw);
        if target != raw {
            self.clamped += 1;
        }
        let d = target - self.last;
        let u = if d > l.slew_per_sample {
            self.slewed += 1;
            self.last + l.slew_per_sample
        } else if d < -l.slew_per_sample {
            self.slewed += 1;
            self.last - l.slew_per_sample
        } else {
            target
        };
        s.clamp_u(u)
    }

    /// Records that `u` was applied (written to the stage).
    #[inline]
    pub fn commit(&mut self, u: f64) {
        self.last = u;
    }

    /// Samples whose raw u was not finite (the last u was held).
    pub fn held(&self) -> u64 {
        self.held
    }

    /// Samples whose raw u lay outside the range.
    pub fn clamped(&self) -> u64 {
        self.clamped
    }

    /// Samples whose step was cut by the slew limit.
    pub fn slewed(&self) -> u64 {
        self.slewed
    }

    /// A park ramp from the last applied output to the safe one.
    pub fn ramp(&self) -> Ramp {
        Ramp::new(self.last, &self.limits)
    }
}

/// Moves u toward the safe output by at most one slew step a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ramp {
    u: f64,
    target: f64,
    step: f64,
}

impl Ramp {
    /// A ramp from `from` (clamped into the range; a non-finite start goes
    /// straight to the safe value) to the stage's `u_safe_v`.
    pub fn new(from: f64, limits: &Limits) -> Self {
        let u = if from.is_finite() {
            limits.stage.clamp_u(from)
        } else {
            limits.stage.u_safe_v
        };
        Self {
            u,
            target: limits.stage.u_safe_v,
            step: limits.slew_per_sample,
        }
    }

    /// A ramp from the output a stage holds, wherever it lies (outside the
    /// range too, e.g. held from before limits that do not allow it): it
    /// moves from `held` at the slew limit, never jumping into the range
    /// first as [`Ramp::new`] does. A non-finite `held` (nothing known)
    /// goes straight to the safe value.
    pub fn from_held(held: f64, limits: &Limits) -> Self {
        Self {
            u: if held.is_finite() {
                held
            } else {
                limits.stage.u_safe_v
            },
            target: limits.stage.u_safe_v,
            step: limits.slew_per_sample,
        }
    }

    /// The output of the next sample: one step closer to the safe value,
    /// landing on it exactly.
    #[inline]
    pub fn next_u(&mut self) -> f64 {
        let d = self.target - self.u;
        self.u = if d > self.step {
            self.u + self.step
        } else if d < -self.step {
            self.u - self.step
        } else {
            self.target
        };
        self.u
    }

    /// The output of the last sample, V.
    pub fn u(&self) -> f64 {
        self.u
    }

    /// True once the output is the safe value.
    pub fn done(&self) -> bool {
        self.u == self.target
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn info() -> StageLimits {
        StageLimits {
            u_min_v: 0.0,
            u_max_v: 65.0,
            u_safe_v: 0.0,
            slew_v_per_s: 1.5e5,
            y_min_um: -3.0,
            y_max_um: 33.0,
        }
    }

    /// A code's description is the reason's own sentence where the reason
    /// holds no detail, and every code core gives has a description of its
    /// own, not the host's.
    #[test]
    fn code_descriptions_agree_with_the_reasons() {
        for r in [
            TripReason::SensorNotFinite,
            TripReason::Watchdog,
            TripReason::EStop,
        ] {
            assert_eq!(TripReason::describe_code(r.code()), alloc::format!("{r}"));
        }
        let host = TripReason::describe_code(TripReason::HOST_MIN);
        for c in [1, 2, 3, 4, 16, 17, 18, 19, 20] {
            assert_ne!(TripReason::describe_code(c), host, "code {c}");
        }
    }

    /// At 20 kHz the ps1h80 slew rate allows 7.5 V a sample.
    #[test]
    fn slew_per_sample_is_rate_times_ts() {
        let l = Limits::new(&info(), 5e-5).unwrap();
        assert_eq!(l.slew_per_sample, 1.5e5 * 5e-5);
        assert_eq!(l.max_ramp_samples(), 10); // ceil(65 / 7.5) + 1
    }

    /// Inconsistent stage facts are refused, naming the field.
    #[test]
    fn bad_limits_refused() {
        let mut i = info();
        i.u_safe_v = 70.0;
        assert_eq!(Limits::new(&i, 1e-3).unwrap_err().path(), "stage.u_safe_v");
        let mut i = info();
        i.slew_v_per_s = f64::NAN;
        assert_eq!(
            Limits::new(&i, 1e-3).unwrap_err().path(),
            "stage.slew_v_per_s"
        );
        let mut i = info();
        i.y_min_um = 40.0;
        assert_eq!(Limits::new(&i, 1e-3).unwrap_err().path(), "stage.y_max_um");
        let mut i = info();
        i.u_min_v = f64::NEG_INFINITY;
        assert_eq!(Limits::new(&i, 1e-3).unwrap_err().path(), "stage.u_max_v");
    }

    /// Within the limits the law's u passes bit for bit; outside, clamp
    /// first, then the slew step from the last applied u.
    #[test]
    fn limit_clamps_then_slews() {
        let mut g = Guard::new(Limits::new(&info(), 5e-5).unwrap(), 0.0);
        let u = g.limit(3.25);
        assert_eq!(u, 3.25);
        g.commit(u);
        assert_eq!(g.limit(100.0), 3.25 + 7.5); // clamped to 65, then slewed
        assert_eq!((g.clamped(), g.slewed()), (1, 1));
        g.commit(10.75);
        assert_eq!(g.limit(-5.0), 3.25);
        assert_eq!((g.clamped(), g.slewed()), (2, 2));
    }

    /// A non-finite raw u holds the last applied u and is counted.
    #[test]
    fn non_finite_holds() {
        let mut g = Guard::new(Limits::new(&info(), 5e-4).unwrap(), 0.0);
        g.commit(12.0);
        assert_eq!(g.limit(f64::NAN), 12.0);
        assert_eq!(g.limit(f64::INFINITY), 12.0);
        assert_eq!(g.held(), 2);
        assert_eq!(g.clamped(), 0);
    }

    /// A start value outside the range is clamped in: every output stays
    /// inside the range whatever the slew limit.
    #[test]
    fn start_outside_range() {
        let mut i = info();
        i.u_min_v = 10.0;
        i.u_safe_v = 10.0;
        let mut g = Guard::new(Limits::new(&i, 5e-5).unwrap(), 0.0);
        assert_eq!(g.last(), 10.0);
        assert_eq!(g.limit(0.0), 10.0);
    }

    /// Readings: non-finite and out of travel trip, with stable codes.
    #[test]
    fn check_trips() {
        let g = Guard::new(Limits::new(&info(), 5e-4).unwrap(), 0.0);
        assert_eq!(g.check(5.0), Ok(5.0));
        assert_eq!(g.check(33.0), Ok(33.0));
        let t = g.check(33.5).unwrap_err();
        assert_eq!(t, TripReason::Travel { y_um: 33.5 });
        assert_eq!(t.code(), TripReason::TRAVEL);
        assert_eq!(g.check(f64::NAN).unwrap_err().code(), 2);
        assert_eq!(
            TripReason::Stage(StageError::Overrun).code(),
            TripReason::STAGE_OVERRUN
        );
        assert_eq!(TripReason::Host(300).code(), 300);
        assert!(TripReason::Stage(StageError::Link("gone".into())).link_lost());
        assert!(!TripReason::Stage(StageError::Timeout).link_lost());
        assert_eq!(
            alloc::format!("{}", TripReason::Travel { y_um: 40.0 }),
            "the reading y = 40 µm is outside the stage's travel"
        );
    }

    /// Limits given per sample are checked by the same rules as a stage's.
    #[test]
    fn per_sample_limits_are_checked() {
        let l = Limits::new(&info(), 5e-5).unwrap();
        assert_eq!(l.checked().unwrap(), l);
        let bad = Limits {
            slew_per_sample: 0.0,
            ..l
        };
        assert_eq!(bad.checked().unwrap_err().path(), "stage.slew_v_per_s");
        let mut bad = l;
        bad.stage.u_safe_v = -1.0;
        assert_eq!(bad.checked().unwrap_err().path(), "stage.u_safe_v");
        // Given per sample: the step is kept bit for bit, the rate derived.
        let p = Limits::per_sample(info(), 7.5, 5e-5);
        assert_eq!((p.slew_per_sample, p.stage.slew_v_per_s), (7.5, 7.5 / 5e-5));
        assert_eq!(p.checked().unwrap(), p);
        let bad = Limits::per_sample(info(), f64::NAN, 5e-5);
        assert_eq!(bad.checked().unwrap_err().path(), "stage.slew_v_per_s");
    }

    /// A ramp from a held output outside the range moves from it at the
    /// slew limit; [`Ramp::new`] would start from the range's edge.
    #[test]
    fn ramp_from_held_never_jumps() {
        let l = Limits::new(&info(), 5e-5).unwrap();
        let mut r = Ramp::from_held(80.0, &l);
        assert_eq!(r.next_u(), 72.5);
        assert_eq!(Ramp::new(80.0, &l).next_u(), 57.5);
        let mut r = Ramp::from_held(f64::NAN, &l);
        assert!(r.done());
        assert_eq!(r.next_u(), 0.0);
    }

    /// The park ramp moves by the slew step and lands on u_safe exactly.
    #[test]
    fn ramp_lands_on_safe() {
        let l = Limits::new(&info(), 5e-5).unwrap();
        let mut r = Ramp::new(20.0, &l);
        let us: alloc::vec::Vec<f64> = (0..4).map(|_| r.next_u()).collect();
        assert_eq!(us, [12.5, 5.0, 0.0, 0.0]);
        assert!(r.done());
        // No slew limit: one sample.
        let mut i = info();
        i.slew_v_per_s = f64::INFINITY;
        let mut r = Ramp::new(20.0, &Limits::new(&i, 5e-5).unwrap());
        assert_eq!(r.next_u(), 0.0);
        assert!(r.done());
    }
}
