//! The reference with preview, one value a sample, in a fixed ring.

use alloc::vec;
use alloc::vec::Vec;

use crate::reference::{ReferenceConfig, Sampler};

/// The reference with preview, produced one value a sample.
///
/// Holds the `preview + 1` values `y_{d,k} … y_{d,k+preview}` in a ring
/// written twice (at `i` and `i + preview + 1`), so the window is always one
/// contiguous slice. Each value is [`ReferenceConfig::value`]`(k, ts)`, the
/// same call [`ReferenceConfig::samples`] makes, so the window at k equals
/// `samples(..)[k..=k + preview]` value for value (a `samples` list holds
/// its last value past its end, as `value` does).
#[derive(Clone, Debug)]
pub struct Preview {
    reference: Sampler,
    buf: Vec<f64>,
    w: usize,
    head: usize,
    next_k: usize,
}

impl Preview {
    /// The window at k = 0 of `reference` sampled every `ts`, `preview`
    /// samples ahead.
    pub fn new(reference: ReferenceConfig, ts: f64, preview: usize) -> Self {
        let w = preview + 1;
        let mut buf = vec![0.0; 2 * w];
        let mut reference = Sampler::new(reference, ts);
        for j in 0..w {
            let v = reference.value(j);
            buf[j] = v;
            buf[j + w] = v;
        }
        Self {
            reference,
            buf,
            w,
            head: 0,
            next_k: w,
        }
    }

    /// `y_{d,k} … y_{d,k+preview}` of the current sample k.
    #[inline(always)]
    pub fn window(&self) -> &[f64] {
        &self.buf[self.head..self.head + self.w]
    }

    /// On to sample k + 1 (computes `y_{d,k+1+preview}`). Never allocates.
    #[inline(always)]
    pub fn advance(&mut self) {
        let v = self.reference.value(self.next_k);
        self.buf[self.head] = v;
        self.buf[self.head + self.w] = v;
        self.head += 1;
        if self.head == self.w {
            self.head = 0;
        }
        self.next_k += 1;
    }

    /// Samples of preview beyond y_{d,k}.
    pub fn preview(&self) -> usize {
        self.w - 1
    }
}
