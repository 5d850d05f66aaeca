//! The one host watchdog of every end that drives a stage for a remote
//! peer: the bridge's real-time loop (the controlling client), the board in
//! controller mode (the page) and the device in DAQ mode (the host).

/// Trips when its peer has been silent for at least `limit` (any time
/// unit, the same for the limit and every instant: the bridge counts ns,
/// the board and the device µs).
///
/// One comparison for every end: silent **for** the limit trips, so a peer
/// that must be heard "at least every `watchdog_ms`" (PROTOCOL.md) and is
/// heard exactly that late has already failed.
///
/// ```
/// use piezolab_core::session::Watchdog;
/// let mut w = Watchdog::new(500);
/// w.feed(1_000);
/// assert!(!w.expired(1_499));
/// assert!(w.expired(1_500));
/// assert!(!Watchdog::new(0).expired(u64::MAX)); // 0: off
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Watchdog {
    limit: u64,
    last: u64,
}

impl Watchdog {
    /// A watchdog of `limit` (0: never trips), last fed at instant 0.
    pub const fn new(limit: u64) -> Self {
        Self { limit, last: 0 }
    }

    /// The limit (0: off).
    pub const fn limit(&self) -> u64 {
        self.limit
    }

    /// The peer was heard at `now`. Instants only move forward: an older
    /// `now` than the last feed changes nothing.
    pub fn feed(&mut self, now: u64) {
        self.last = self.last.max(now);
    }

    /// When the peer was last heard.
    pub const fn last(&self) -> u64 {
        self.last
    }

    /// How long the peer has been silent at `now`.
    pub const fn silent(&self, now: u64) -> u64 {
        now.saturating_sub(self.last)
    }

    /// True when the peer has been silent at least the limit at `now`.
    pub const fn expired(&self, now: u64) -> bool {
        Self::expired_since(self.limit, self.last, now)
    }

    /// [`Watchdog::expired`] for a watchdog kept elsewhere (an atomic fed
    /// from another thread): silent since `last`, `limit` 0 off.
    pub const fn expired_since(limit: u64, last: u64, now: u64) -> bool {
        limit > 0 && now.saturating_sub(last) >= limit
    }
}

#[cfg(test)]
mod tests {
    use super::Watchdog;

    /// Exactly the limit trips; one unit less does not; feeding from the
    /// past never rewinds it.
    #[test]
    fn the_limit_itself_trips() {
        let mut w = Watchdog::new(10);
        assert!(!w.expired(9));
        assert!(w.expired(10));
        w.feed(20);
        w.feed(5);
        assert_eq!(w.last(), 20);
        assert!(!w.expired(29));
        assert!(w.expired(30));
    }
}
