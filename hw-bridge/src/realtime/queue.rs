//! The ways in and out of the real-time thread besides rtrb's lock-free
//! single-producer single-consumer queues (used directly: the telemetry and
//! the record, [`crate::record::RowSink`]): atomic flags.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A flag raised by any thread and read by the real-time body at the top of
/// every sample: an emergency stop raised between samples k−1 and k is seen
/// by sample k, so it takes effect within one sample. Clone it to share.
#[derive(Clone, Debug, Default)]
pub struct Flag(Arc<AtomicBool>);

impl Flag {
    /// A lowered flag.
    pub fn new() -> Self {
        Self::default()
    }

    /// Raises the flag (Release: what the raiser wrote before is visible to
    /// the body that sees it raised).
    pub fn raise(&self) {
        self.0.store(true, Ordering::Release);
    }

    /// True when raised. One load: cheap enough for every sample.
    #[inline]
    pub fn is_raised(&self) -> bool {
        self.0.load(Ordering::Acquire)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A flag raised on one thread is seen on another.
    #[test]
    fn flag_crosses_threads() {
        let f = Flag::new();
        let g = f.clone();
        std::thread::spawn(move || g.raise()).join().unwrap();
        assert!(f.is_raised());
    }
}
