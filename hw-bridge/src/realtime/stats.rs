//! Timing statistics of the real-time thread: wake-up lateness (jitter) in
//! a pre-allocated histogram, overruns, the achieved rate; and the live
//! snapshot published for telemetry by a helper thread, off the hot path.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use piezolab_core::runner::{JitterUs, TimingSummary};
use serde::{Deserialize, Serialize};

/// The timing of a real-time run: what `run --json` and the summary carry
/// as `"timing"`, and what telemetry shows live.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Samples per second achieved: (samples − 1) over the time from the
    /// first sample's start to the last one's, Hz. Paced, this is 1/Ts
    /// less the periods skipped after stalls; unpaced, it is as fast as the
    /// body goes.
    pub rate_hz: f64,
    /// Wake-up latency, actual start − the deadline waited for, per sample
    /// (every sample is a wake-up: a stall is one late sample, and the
    /// periods it covered are skipped), µs; all zero when unpaced (there is
    /// no deadline). The percentiles come from a
    /// histogram with 3 significant digits (each is within 0.1 % of the
    /// exact order statistic); `max` is exact.
    pub jitter_us: JitterUs,
    /// Samples whose body ended after the next sample's deadline.
    pub overruns: u64,
    /// Samples run.
    pub samples: u64,
}

impl Timing {
    /// What a run's summary carries of it (core's [`TimingSummary`]: all
    /// but the sample count, which the summary holds already).
    pub fn summary(&self) -> TimingSummary {
        TimingSummary {
            rate_hz: self.rate_hz,
            jitter_us: self.jitter_us,
            overruns: self.overruns,
        }
    }
}

/// Lateness histogram: 1 ns to 1 s at 3 significant digits, allocated once
/// (about 180 KB); recording never allocates (values above 1 s saturate).
pub(crate) struct LateStats {
    hist: Histogram<u64>,
    max_ns: u64,
}

impl LateStats {
    pub(crate) fn new() -> Result<Self, String> {
        let mut hist =
            Histogram::new_with_bounds(1, 1_000_000_000, 3).map_err(|e| format!("{e:?}"))?;
        // The counts come zeroed from the allocator, on pages not mapped
        // yet: writing them all now maps them, so that the first value in
        // each bucket takes no page fault on the real-time thread (where
        // memory is not locked; mlockall maps them anyway).
        hist.reset();
        Ok(Self { hist, max_ns: 0 })
    }

    /// Records one sample's lateness, ns. O(1), no allocation.
    #[inline]
    pub(crate) fn record(&mut self, late_ns: u64) {
        self.hist.saturating_record(late_ns);
        self.max_ns = self.max_ns.max(late_ns);
    }

    /// Adds another histogram's values to this one (to pool runs; off
    /// the hot path: may allocate).
    pub(crate) fn add(&mut self, other: &LateStats) -> Result<(), String> {
        self.hist.add(&other.hist).map_err(|e| format!("{e:?}"))?;
        self.max_ns = self.max_ns.max(other.max_ns);
        Ok(())
    }

    /// The percentiles so far (zeros before the first sample).
    pub(crate) fn jitter(&self) -> JitterUs {
        if self.hist.is_empty() {
            return JitterUs::default();
        }
        let us = |ns: u64| ns as f64 / 1000.0;
        JitterUs {
            p50: us(self.hist.value_at_quantile(0.5)),
            p99: us(self.hist.value_at_quantile(0.99)),
            p999: us(self.hist.value_at_quantile(0.999)),
            max: us(self.max_ns),
        }
    }
}

/// (samples − 1) / (last start − first start), Hz; 0 with fewer than 2 samples.
pub(crate) fn rate_hz(samples: u64, span: Duration) -> f64 {
    if samples < 2 || span.is_zero() {
        return 0.0;
    }
    (samples - 1) as f64 / span.as_secs_f64()
}

/// What the real-time thread shares with the statistics thread and the
/// handle: atomics only (the hot path takes no lock).
#[derive(Debug, Default)]
pub(crate) struct Counters {
    /// Samples run so far.
    pub(crate) samples: AtomicU64,
    /// Overruns so far.
    pub(crate) overruns: AtomicU64,
    /// Periods skipped so far (see [`super::Tick::missed`]).
    pub(crate) missed: AtomicU64,
    /// Lateness values the live queue had no room for (the statistics
    /// thread was starved); the final [`Timing`] is exact regardless.
    pub(crate) live_lost: AtomicU64,
    /// The real-time loop has ended.
    pub(crate) done: AtomicBool,
}

/// The latest live [`Timing`], readable from any thread: cloned cheaply,
/// updated about every 100 ms by the statistics thread while the loop runs.
/// Its lock is shared between that thread and readers only, never with the
/// real-time thread.
#[derive(Clone, Debug, Default)]
pub struct TimingWatch {
    latest: Arc<Mutex<Option<(u64, Timing)>>>,
}

impl TimingWatch {
    /// The latest snapshot and its sequence number (1, 2, … : a reader can
    /// tell a new one from the one it saw); None before the first.
    pub fn latest(&self) -> Option<(u64, Timing)> {
        *self.latest.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn publish(&self, t: Timing) {
        let mut g = self.latest.lock().unwrap_or_else(PoisonError::into_inner);
        let seq = g.map_or(1, |(s, _)| s + 1);
        *g = Some((seq, t));
    }
}

/// How often the statistics thread publishes a snapshot.
pub(crate) const LIVE_EVERY: Duration = Duration::from_millis(100);
/// How often it drains the lateness queue.
const DRAIN_EVERY: Duration = Duration::from_millis(10);

/// The statistics thread's loop: drains per-sample lateness from the real-time
/// thread's queue into its own histogram and publishes a [`Timing`] every
/// [`LIVE_EVERY`], until the loop is done.
pub(crate) fn live_loop(
    mut late: rtrb::Consumer<u64>,
    counters: Arc<Counters>,
    watch: TimingWatch,
    started: Instant,
) {
    let Ok(mut stats) = LateStats::new() else {
        return;
    };
    let mut next_publish = Instant::now() + LIVE_EVERY;
    loop {
        let done = counters.done.load(Ordering::Acquire);
        while let Ok(ns) = late.pop() {
            stats.record(ns);
        }
        let now = Instant::now();
        if done || now >= next_publish {
            let samples = counters.samples.load(Ordering::Relaxed);
            watch.publish(Timing {
                rate_hz: rate_hz(samples, now.saturating_duration_since(started)),
                jitter_us: stats.jitter(),
                overruns: counters.overruns.load(Ordering::Relaxed),
                samples,
            });
            next_publish = now + LIVE_EVERY;
        }
        if done {
            return;
        }
        std::thread::sleep(DRAIN_EVERY);
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Percentiles of a known distribution: 1000 samples of 1..=1000 µs.
    #[test]
    fn percentiles_of_a_known_distribution() {
        let mut s = LateStats::new().unwrap();
        for v in 1..=1000u64 {
            s.record(v * 1000);
        }
        let j = s.jitter();
        // 3 significant digits: within 0.1 %.
        assert!((j.p50 - 500.0).abs() <= 0.6, "{j:?}");
        assert!((j.p99 - 990.0).abs() <= 1.0, "{j:?}");
        assert!((j.p999 - 999.0).abs() <= 1.0, "{j:?}");
        assert_eq!(j.max, 1000.0);
    }

    /// Pooled histograms give the percentiles of all their values.
    #[test]
    fn pooled_percentiles() {
        let (mut a, mut b) = (LateStats::new().unwrap(), LateStats::new().unwrap());
        for v in 1..=500u64 {
            a.record(v * 1000);
            b.record((v + 500) * 1000);
        }
        a.add(&b).unwrap();
        let j = a.jitter();
        assert!((j.p50 - 500.0).abs() <= 0.6, "{j:?}");
        assert!((j.p999 - 999.0).abs() <= 1.0, "{j:?}");
        assert_eq!(j.max, 1000.0);
    }

    /// No sample: all zero, not NaN.
    #[test]
    fn empty_is_zero() {
        assert_eq!(LateStats::new().unwrap().jitter(), JitterUs::default());
        assert_eq!(rate_hz(1, Duration::from_secs(1)), 0.0);
    }

    /// A lateness above the histogram's 1 s bound saturates instead of
    /// failing, and max stays exact.
    #[test]
    fn huge_lateness_saturates() {
        let mut s = LateStats::new().unwrap();
        s.record(5_000_000_000);
        assert_eq!(s.jitter().max, 5_000_000.0);
    }

    /// The JSON shape the summary and the lab rely on.
    #[test]
    fn timing_json_shape() {
        let t = Timing {
            rate_hz: 20000.0,
            jitter_us: JitterUs {
                p50: 1.0,
                p99: 2.0,
                p999: 3.0,
                max: 4.0,
            },
            overruns: 0,
            samples: 10,
        };
        let v = serde_json::to_value(t).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"rate_hz": 20000.0, "jitter_us": {"p50": 1.0, "p99": 2.0, "p999": 3.0, "max": 4.0}, "overruns": 0, "samples": 10})
        );
    }
}
