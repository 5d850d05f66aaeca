//! Pacing against an absolute monotonic schedule: deadline_k = t0 + k·Ts.
//!
//! The thread sleeps with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`
//! to an absolute time, so that neither the body's duration nor a late
//! wake-up accumulates into drift: sample k is due at t0 + k·Ts whatever
//! happened before it. A relative sleep (`thread::sleep(Ts − elapsed)`)
//! drifts by every wake-up's lateness.
//!
//! The sleep can end a few µs before the deadline and the rest be spun
//! ([`Pacer::new`]'s `spin`): the kernel's wake-up latency (timer interrupt,
//! scheduler, cache refill) is then paid while spinning instead of after the
//! deadline, at the price of burning the spin time on a core each sample.
//! Whether that pays was measured with `hw-bridge rt-bench` (see
//! [`super::DEFAULT_SPIN`]).

use std::time::{Duration, Instant};

use nix::errno::Errno;
use nix::sys::time::TimeSpec;
use nix::time::{ClockId, ClockNanosleepFlags, clock_gettime, clock_nanosleep};

/// The absolute schedule of one real-time thread.
#[derive(Debug)]
pub(crate) struct Pacer {
    /// t0 as an `Instant` (what lateness is measured with).
    t0: Instant,
    /// t0 on `CLOCK_MONOTONIC` in ns (what the sleep targets). `Instant` is
    /// `CLOCK_MONOTONIC` on Linux; the pair is read clock first, so a sleep
    /// target is at most the ~50 ns between the two reads early, never late.
    t0_mono_ns: u128,
    /// Ts in ns.
    period_ns: u128,
    /// How long before each deadline to stop sleeping and spin.
    spin: Duration,
    /// Spin with the pause hint.
    pause: bool,
}

impl Pacer {
    /// A schedule whose sample 0 is due at now + `first_after`.
    pub(crate) fn new(
        period: Duration,
        spin: Duration,
        first_after: Duration,
        pause: bool,
    ) -> Result<Self, Errno> {
        let mono = clock_gettime(ClockId::CLOCK_MONOTONIC)?;
        let now = Instant::now();
        let mono_ns = timespec_ns(&mono);
        Ok(Self {
            t0: now + first_after,
            t0_mono_ns: mono_ns + first_after.as_nanos(),
            period_ns: period.as_nanos(),
            spin,
            pause,
        })
    }

    /// Sample k's deadline, t0 + k·Ts, computed from k (never accumulated).
    pub(crate) fn deadline(&self, k: u64) -> Instant {
        self.t0 + offset(self.period_ns, k)
    }

    /// Waits for period p's deadline (sleeps to deadline − spin on the
    /// absolute clock, spins the rest) and returns the wake-up: the period
    /// to run and how late the wake-up was. A wake-up one period late or
    /// more (a stall) skips the periods already over and runs the latest
    /// one that is due: [`Woken::period`] is p + [`Woken::missed`], its
    /// deadline at or before [`Woken::start`] and the next one after it
    /// (the same instant decides both, so that holds under any load).
    pub(crate) fn wait(&self, p: u64) -> Woken {
        let deadline = self.deadline(p);
        let now = Instant::now();
        if now < deadline {
            if deadline - now > self.spin {
                let due_ns = self.t0_mono_ns + offset(self.period_ns, p).as_nanos();
                let wake_ns = due_ns.saturating_sub(self.spin.as_nanos());
                sleep_until_mono_ns(wake_ns);
            }
            while Instant::now() < deadline {
                if self.pause {
                    std::hint::spin_loop();
                }
            }
        }
        self.woken(p, Instant::now())
    }

    /// The wake-up for period p at `start` (at or after p's deadline).
    fn woken(&self, p: u64, start: Instant) -> Woken {
        let late = start.saturating_duration_since(self.deadline(p)).as_nanos();
        let missed = u64::try_from(late / self.period_ns.max(1)).unwrap_or(u64::MAX);
        Woken {
            period: p.saturating_add(missed),
            missed,
            start,
            late_ns: u64::try_from(late).unwrap_or(u64::MAX),
        }
    }
}

/// One wake-up of the real-time thread.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Woken {
    /// The period whose sample runs now: deadline(period) ≤ start <
    /// deadline(period + 1).
    pub(crate) period: u64,
    /// Periods skipped: they were over before the thread woke up.
    pub(crate) missed: u64,
    /// When the sample starts.
    pub(crate) start: Instant,
    /// start − the deadline waited for, ns: the wake-up latency, counted
    /// once per wake-up as `cyclictest` counts it (a stall of n periods is
    /// one latency of about n·Ts, not n late samples).
    pub(crate) late_ns: u64,
}

/// k·Ts as a Duration (saturating: 2^64 ns is 584 years).
fn offset(period_ns: u128, k: u64) -> Duration {
    let ns = period_ns.saturating_mul(u128::from(k));
    Duration::from_nanos(u64::try_from(ns).unwrap_or(u64::MAX))
}

fn timespec_ns(t: &TimeSpec) -> u128 {
    // CLOCK_MONOTONIC is never negative.
    let s = u128::try_from(t.tv_sec()).unwrap_or(0);
    let ns = u128::try_from(t.tv_nsec()).unwrap_or(0);
    s * 1_000_000_000 + ns
}

/// Sleeps until `CLOCK_MONOTONIC` reads `ns`. A signal (EINTR) sleeps again
/// to the same absolute time; any other error returns (the caller spins).
fn sleep_until_mono_ns(ns: u128) {
    let sec = i64::try_from(ns / 1_000_000_000).unwrap_or(i64::MAX);
    // < 1e9: fits.
    let nsec = (ns % 1_000_000_000) as i64;
    let target = TimeSpec::new(sec, nsec);
    loop {
        match clock_nanosleep(
            ClockId::CLOCK_MONOTONIC,
            ClockNanosleepFlags::TIMER_ABSTIME,
            &target,
        ) {
            Err(Errno::EINTR) => continue,
            _ => return,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Deadlines are t0 + k·Ts exactly, not a sum of periods.
    #[test]
    fn deadlines_are_absolute() {
        let p = Pacer::new(
            Duration::from_nanos(333_333),
            Duration::ZERO,
            Duration::ZERO,
            true,
        )
        .unwrap();
        let d0 = p.deadline(0);
        assert_eq!(p.deadline(3) - d0, Duration::from_nanos(999_999));
        assert_eq!(
            p.deadline(3_000_000_000) - d0,
            Duration::from_nanos(333_333 * 3_000_000_000)
        );
    }

    /// Waiting never returns before the deadline, with or without a spin.
    #[test]
    fn wait_reaches_the_deadline() {
        for spin in [Duration::ZERO, Duration::from_micros(20)] {
            let p = Pacer::new(
                Duration::from_micros(200),
                spin,
                Duration::from_micros(100),
                true,
            )
            .unwrap();
            let mut next = 0;
            for _ in 0..20 {
                let w = p.wait(next);
                assert!(w.start >= p.deadline(w.period));
                assert!(Instant::now() >= p.deadline(next));
                next = w.period + 1;
            }
        }
    }

    /// A deadline in the past returns at once, it does not sleep a whole
    /// period.
    #[test]
    fn past_deadline_returns() {
        let p = Pacer::new(
            Duration::from_secs(3600),
            Duration::ZERO,
            Duration::ZERO,
            true,
        )
        .unwrap();
        // Period 0 is due now: already past when wait runs, less than one
        // period late (nothing skipped).
        let w = p.wait(0);
        assert_eq!((w.period, w.missed), (0, 0));
        assert!(w.start >= p.deadline(0));
    }

    /// A wake-up n periods late (and a bit) skips the n periods that are
    /// over: it runs period p + n, whose deadline is past and whose next
    /// one is not; its latency is measured from the deadline waited for.
    #[test]
    fn a_stall_skips_the_periods_that_are_over() {
        let p = Pacer::new(
            Duration::from_micros(50),
            Duration::ZERO,
            Duration::ZERO,
            true,
        )
        .unwrap();
        let start = p.deadline(7) + Duration::from_micros(50 * 20 + 13);
        let w = p.woken(7, start);
        assert_eq!((w.period, w.missed), (27, 20));
        assert_eq!(w.late_ns, 1_013_000);
        assert!(p.deadline(w.period) <= start && start < p.deadline(w.period + 1));
        // On the deadline or under a period late: no skip.
        assert_eq!(p.woken(7, p.deadline(7)).missed, 0);
        let w = p.woken(7, p.deadline(8) - Duration::from_nanos(1));
        assert_eq!((w.period, w.missed), (7, 0));
        assert_eq!(p.woken(7, p.deadline(8)).missed, 1);
    }
}
