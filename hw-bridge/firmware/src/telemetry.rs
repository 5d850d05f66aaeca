//! The rows the sample clock produced and the link has not taken yet: a
//! ring of whole rows, allocated once per run, filled by the interrupt
//! without allocating, drained by thread mode into `Telemetry` frames.
//!
//! The ring always holds consecutive samples `[first_k, first_k + len)`:
//! when it is full, the oldest row is dropped and counted, so a link that
//! cannot keep up (a 20 kHz run of eight columns is about 1.3 MB/s, past
//! what full-speed USB carries) shows gaps in the telemetry, never a row
//! out of place. The run's summary is computed on the board from every
//! sample, whatever the telemetry lost.

use alloc::vec;
use alloc::vec::Vec;

use piezolab_core::runner::{Row, Sink};

/// Rows the ring holds.
pub const RING_ROWS: usize = 512;

/// Whole rows `y_d, y, u, e, signals…` of consecutive samples.
#[derive(Debug)]
pub struct Ring {
    values: Vec<f64>,
    cols: usize,
    /// The slot of the oldest row.
    head: usize,
    len: usize,
    first_k: u64,
    dropped: u64,
}

impl Ring {
    /// An empty ring for rows of `cols` values (≥ 4).
    pub fn new(cols: usize) -> Self {
        let cols = cols.max(4);
        Self {
            values: vec![0.0; cols * RING_ROWS],
            cols,
            head: 0,
            len: 0,
            first_k: 0,
            dropped: 0,
        }
    }

    /// Values per row.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Rows waiting.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when no row waits.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Rows dropped because the link did not take them in time.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// The sample index of the oldest row waiting.
    pub fn first_k(&self) -> u64 {
        self.first_k
    }

    /// The oldest rows, contiguous in memory: at most `max_rows`, and not
    /// past the ring's wrap (the rest comes at the next call).
    pub fn oldest(&self, max_rows: usize) -> &[f64] {
        let rows = self.len.min(max_rows).min(RING_ROWS - self.head);
        let at = self.head * self.cols;
        self.values
            .get(at..at + rows * self.cols)
            .unwrap_or_default()
    }

    /// Drops the `rows` oldest rows (they were sent).
    pub fn pop(&mut self, rows: usize) {
        let rows = rows.min(self.len);
        self.head = (self.head + rows) % RING_ROWS;
        self.len -= rows;
        self.first_k += rows as u64;
    }

    fn put(&mut self, k: u64, row: &Row<'_>) {
        if self.len == 0 {
            self.first_k = k;
        } else if k != self.first_k + self.len as u64 {
            // Not the next sample (never, from one loop): start over rather
            // than misplace it.
            self.dropped += self.len as u64;
            self.len = 0;
            self.first_k = k;
        }
        if self.len == RING_ROWS {
            self.pop(1);
            self.dropped += 1;
        }
        let slot = (self.head + self.len) % RING_ROWS;
        let at = slot * self.cols;
        if let Some(dst) = self.values.get_mut(at..at + self.cols) {
            let base = [row.y_d, row.y, row.u, row.e];
            for (i, d) in dst.iter_mut().enumerate() {
                *d = match i {
                    0..4 => base[i],
                    _ => row.signals.get(i - 4).copied().unwrap_or(f64::NAN),
                };
            }
        }
        self.len += 1;
    }
}

impl Sink for Ring {
    fn push(&mut self, row: &Row<'_>) {
        self.put(row.k as u64, row);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use piezolab_core::runner::Phase;

    fn row(k: usize, signals: &[f64]) -> Row<'_> {
        Row {
            k,
            phase: Phase::Run,
            y_d: k as f64,
            y: 1.0,
            u: 2.0,
            e: 3.0,
            signals,
        }
    }

    #[test]
    fn rows_come_out_in_order_across_the_wrap() {
        let mut r = Ring::new(5);
        let mut next = 0u64;
        for k in 0..2000 {
            r.push(&row(k, &[9.0]));
            if k % 7 == 0 {
                while !r.is_empty() {
                    let first = r.first_k();
                    let v = r.oldest(64);
                    let n = v.len() / 5;
                    assert!(n > 0);
                    for i in 0..n {
                        assert_eq!(v[i * 5], (first + i as u64) as f64);
                        assert_eq!(v[i * 5 + 4], 9.0);
                    }
                    assert_eq!(first, next);
                    next += n as u64;
                    r.pop(n);
                }
            }
        }
        assert_eq!(r.dropped(), 0);
    }

    #[test]
    fn a_full_ring_drops_its_oldest_rows_and_counts_them() {
        let mut r = Ring::new(4);
        for k in 0..(RING_ROWS + 10) {
            r.push(&row(k, &[]));
        }
        assert_eq!(r.len(), RING_ROWS);
        assert_eq!(r.dropped(), 10);
        assert_eq!(r.first_k(), 10);
        assert_eq!(r.oldest(1)[0], 10.0);
    }
}
