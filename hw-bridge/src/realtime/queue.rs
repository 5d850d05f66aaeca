//! The only ways in and out of the real-time thread: lock-free single-producer
//! single-consumer queues (rtrb) and atomic flags.
//!
//! Pushing and popping never lock, never allocate and never wait: a full
//! queue refuses the value and counts it, so a slow consumer (the network,
//! the disk) costs data it can see in [`Tx::dropped`], never a sample's
//! deadline.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// A bounded SPSC queue of `capacity` values, allocated once here.
pub fn spsc<T>(capacity: usize) -> (Tx<T>, Rx<T>) {
    let (p, c) = rtrb::RingBuffer::new(capacity.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    (
        Tx {
            inner: p,
            dropped: Arc::clone(&dropped),
        },
        Rx { inner: c, dropped },
    )
}

/// The producing end (one thread).
pub struct Tx<T> {
    inner: rtrb::Producer<T>,
    dropped: Arc<AtomicU64>,
}

impl<T> Tx<T> {
    /// Pushes `v`; when the queue is full, drops it, counts it and returns false.
    #[inline]
    pub fn push(&mut self, v: T) -> bool {
        match self.inner.push(v) {
            Ok(()) => true,
            Err(_) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Free slots now.
    pub fn slots(&self) -> usize {
        self.inner.slots()
    }

    /// Values dropped because the queue was full, so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// True when the consumer is gone.
    pub fn is_abandoned(&self) -> bool {
        self.inner.is_abandoned()
    }
}

/// The consuming end (one thread).
pub struct Rx<T> {
    inner: rtrb::Consumer<T>,
    dropped: Arc<AtomicU64>,
}

impl<T> Rx<T> {
    /// The oldest value, if any.
    #[inline]
    pub fn pop(&mut self) -> Option<T> {
        self.inner.pop().ok()
    }

    /// Values waiting now.
    pub fn len(&self) -> usize {
        self.inner.slots()
    }

    /// True when no value is waiting.
    pub fn is_empty(&self) -> bool {
        self.inner.is_empty()
    }

    /// Values the producer dropped because the queue was full, so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// True when the producer is gone (what is waiting can still be popped).
    pub fn is_abandoned(&self) -> bool {
        self.inner.is_abandoned()
    }
}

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

    /// Lowers the flag.
    pub fn lower(&self) {
        self.0.store(false, Ordering::Release);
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

    /// Values arrive in order; a full queue drops and counts, never blocks.
    #[test]
    fn full_queue_drops_and_counts() {
        let (mut tx, mut rx) = spsc::<u32>(3);
        assert!(tx.push(1) && tx.push(2) && tx.push(3));
        assert!(!tx.push(4));
        assert_eq!(tx.dropped(), 1);
        assert_eq!(rx.dropped(), 1);
        assert_eq!(
            (rx.pop(), rx.pop(), rx.pop(), rx.pop()),
            (Some(1), Some(2), Some(3), None)
        );
    }

    /// A flag raised on one thread is seen on another.
    #[test]
    fn flag_crosses_threads() {
        let f = Flag::new();
        let g = f.clone();
        std::thread::spawn(move || g.raise()).join().unwrap();
        assert!(f.is_raised());
        f.lower();
        assert!(!f.is_raised());
    }
}
