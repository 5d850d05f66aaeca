//! The sample clock's period jitter on the board, in a fixed histogram of
//! whole microseconds (the board's clock counts µs): percentiles for the
//! lab's `Timing` and the summary's `timing`, with no allocation per
//! sample. (`hw-bridge` uses hdrhistogram; its std and its allocations per
//! resize are what a 20 kHz interrupt cannot have.)

use piezolab_core::runner::{JitterUs, TimingSummary};

/// Jitter bins, 1 µs each; a larger jitter counts in the last bin, and
/// its exact value is kept as the maximum.
pub const BINS: usize = 256;

/// The jitter of a sample clock of period `period_us`.
#[derive(Clone, Debug)]
pub struct Jitter {
    bins: [u32; BINS],
    period_us: u64,
    last_us: Option<u64>,
    samples: u64,
    max_us: u64,
    overruns: u64,
}

impl Jitter {
    /// An empty histogram for a clock of period `period_us` (≥ 1).
    pub fn new(period_us: u64) -> Self {
        Self {
            bins: [0; BINS],
            period_us: period_us.max(1),
            last_us: None,
            samples: 0,
            max_us: 0,
            overruns: 0,
        }
    }

    /// One tick at `now_us`: its period's distance from the nominal one.
    /// A period longer than two nominal ones is an overrun (a tick missed).
    pub fn tick(&mut self, now_us: u64) {
        if let Some(last) = self.last_us {
            let dt = now_us.saturating_sub(last);
            let j = dt.abs_diff(self.period_us);
            let bin = usize::try_from(j).unwrap_or(BINS - 1).min(BINS - 1);
            if let Some(b) = self.bins.get_mut(bin) {
                *b = b.saturating_add(1);
            }
            self.samples += 1;
            self.max_us = self.max_us.max(j);
            if dt >= 2 * self.period_us {
                self.overruns += 1;
            }
        }
        self.last_us = Some(now_us);
    }

    /// Periods measured.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Periods that overran (longer than two nominal ones).
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// The `q`-quantile (0–1) of the jitter, µs (the upper edge of its bin).
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.samples == 0 {
            return 0.0;
        }
        let want = libm::ceil(q.clamp(0.0, 1.0) * self.samples as f64) as u64;
        let mut seen = 0u64;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += u64::from(n);
            if seen >= want.max(1) {
                return if i == BINS - 1 {
                    self.max_us as f64
                } else {
                    i as f64
                };
            }
        }
        self.max_us as f64
    }

    /// The largest jitter, µs.
    pub fn max_us(&self) -> f64 {
        self.max_us as f64
    }

    /// As core's summary says it (`run --json`'s `timing`).
    pub fn summary(&self) -> TimingSummary {
        TimingSummary {
            rate_hz: 1e6 / self.period_us as f64,
            jitter_us: JitterUs {
                p50: self.quantile_us(0.5),
                p99: self.quantile_us(0.99),
                p999: self.quantile_us(0.999),
                max: self.max_us(),
            },
            overruns: self.overruns,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_steady_clock_has_no_jitter() {
        let mut j = Jitter::new(50);
        for k in 0..1000 {
            j.tick(k * 50);
        }
        assert_eq!(j.samples(), 999);
        assert_eq!(j.quantile_us(0.999), 0.0);
        assert_eq!(j.max_us(), 0.0);
        assert_eq!(j.overruns(), 0);
        assert_eq!(j.summary().rate_hz, 20000.0);
    }

    #[test]
    fn late_ticks_show_in_the_tail_and_as_overruns() {
        let mut j = Jitter::new(50);
        let mut t = 0;
        for k in 0..1000u64 {
            t += if k % 100 == 99 { 53 } else { 50 };
            if k == 500 {
                t += 1000;
            }
            j.tick(t);
        }
        assert_eq!(j.quantile_us(0.5), 0.0);
        assert_eq!(j.quantile_us(0.99), 3.0);
        assert_eq!(j.max_us(), 1000.0);
        assert_eq!(j.overruns(), 1);
    }
}
