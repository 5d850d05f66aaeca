//! Connection-level defences: the idle timeout on every byte stream, the
//! accept loop's backoff when the process runs out of descriptors, and the
//! once-per-episode log lines that keep a flood from becoming a log flood.

use std::future::Future;
use std::io;
use std::pin::Pin;
use std::task::{Context, Poll};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::time::{Instant, Sleep};

use super::log;

/// A byte stream that fails with [`io::ErrorKind::TimedOut`] once neither
/// direction has moved a byte for `timeout`.
///
/// Progress either way (a read that returns data, a write that takes some)
/// restarts the clock, so a WebSocket that only sends telemetry, or only
/// receives commands, stays up; a peer that neither sends nor drains its
/// receive window is cut. The clock is only looked at while someone waits on
/// the stream (a pending read or write), which hyper always does on an HTTP
/// connection and a session does on its WebSocket (it must keep reading, to
/// see pongs and Close).
#[derive(Debug)]
pub struct IdleTimeout<T> {
    inner: T,
    timeout: Duration,
    /// When a byte last moved, either way.
    last: Instant,
    /// One timer per direction: a pending read and a pending write may be
    /// polled by different tasks (a split WebSocket), and a timer wakes only
    /// the task that polled it last.
    read_timer: Pin<Box<Sleep>>,
    write_timer: Pin<Box<Sleep>>,
}

impl<T> IdleTimeout<T> {
    /// Wraps `inner`; the clock starts now.
    pub fn new(inner: T, timeout: Duration) -> Self {
        let last = Instant::now();
        Self {
            inner,
            timeout,
            last,
            read_timer: Box::pin(tokio::time::sleep_until(last + timeout)),
            write_timer: Box::pin(tokio::time::sleep_until(last + timeout)),
        }
    }
}

/// Called when `inner` returned Pending: Ready(error) if the stream has been
/// idle for the whole timeout, else Pending with `timer` armed at the
/// deadline (so the waiting task is woken to look again).
fn expired(
    timer: &mut Pin<Box<Sleep>>,
    last: Instant,
    timeout: Duration,
    cx: &mut Context<'_>,
) -> Poll<io::Error> {
    let deadline = last + timeout;
    if timer.deadline() != deadline {
        timer.as_mut().reset(deadline);
    }
    match timer.as_mut().poll(cx) {
        Poll::Ready(()) => Poll::Ready(io::Error::new(
            io::ErrorKind::TimedOut,
            format!("idle for {} ms", timeout.as_millis()),
        )),
        Poll::Pending => Poll::Pending,
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for IdleTimeout<T> {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let before = buf.filled().len();
        match Pin::new(&mut this.inner).poll_read(cx, buf) {
            Poll::Ready(r) => {
                if buf.filled().len() > before {
                    this.last = Instant::now();
                }
                Poll::Ready(r)
            }
            Poll::Pending => expired(&mut this.read_timer, this.last, this.timeout, cx).map(Err),
        }
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for IdleTimeout<T> {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        match Pin::new(&mut this.inner).poll_write(cx, buf) {
            Poll::Ready(r) => {
                if matches!(r, Ok(n) if n > 0) {
                    this.last = Instant::now();
                }
                Poll::Ready(r)
            }
            Poll::Pending => expired(&mut this.write_timer, this.last, this.timeout, cx).map(Err),
        }
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        match Pin::new(&mut this.inner).poll_write_vectored(cx, bufs) {
            Poll::Ready(r) => {
                if matches!(r, Ok(n) if n > 0) {
                    this.last = Instant::now();
                }
                Poll::Ready(r)
            }
            Poll::Pending => expired(&mut this.write_timer, this.last, this.timeout, cx).map(Err),
        }
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        match Pin::new(&mut this.inner).poll_flush(cx) {
            Poll::Ready(r) => Poll::Ready(r),
            Poll::Pending => expired(&mut this.write_timer, this.last, this.timeout, cx).map(Err),
        }
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        match Pin::new(&mut this.inner).poll_shutdown(cx) {
            Poll::Ready(r) => Poll::Ready(r),
            Poll::Pending => expired(&mut this.write_timer, this.last, this.timeout, cx).map(Err),
        }
    }
}

/// First pause after a failed accept.
pub const BACKOFF_MIN: Duration = Duration::from_millis(10);
/// Longest pause between accepts while they keep failing.
pub const BACKOFF_MAX: Duration = Duration::from_secs(1);

/// Whether an accept error means the process (or system) is out of
/// descriptors or memory: retrying at once would fail again at once.
pub fn out_of_resources(e: &io::Error) -> bool {
    use nix::errno::Errno;
    e.raw_os_error().is_some_and(|n| {
        [Errno::EMFILE, Errno::ENFILE, Errno::ENOBUFS, Errno::ENOMEM]
            .iter()
            .any(|&x| x as i32 == n)
    })
}

/// Whether an accept error concerns only the one connection being accepted
/// (it was reset or aborted before we took it): take the next one at once.
/// Each such error consumes a pending connection, so it cannot spin.
pub fn per_connection(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionAborted
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::Interrupted
    )
}

/// Exponential backoff of the accept loop, 10 ms → 1 s, with one log line
/// when an episode of failures starts and one when accepting works again.
#[derive(Debug, Default)]
pub struct AcceptBackoff {
    /// The pause after the last failure; `None` outside an episode.
    delay: Option<Duration>,
    failures: u64,
    since: Option<Instant>,
}

impl AcceptBackoff {
    /// Records a failed accept; returns how long to pause before the next.
    pub fn failed(&mut self, e: &io::Error) -> Duration {
        let delay = match self.delay {
            None => {
                let why = if out_of_resources(e) {
                    "out of file descriptors or memory"
                } else {
                    "failing"
                };
                log(format_args!(
                    "accept: {e} ({why}): pausing new connections, retrying from {} ms up to every {} ms",
                    BACKOFF_MIN.as_millis(),
                    BACKOFF_MAX.as_millis()
                ));
                self.since = Some(Instant::now());
                BACKOFF_MIN
            }
            Some(d) => (d * 2).min(BACKOFF_MAX),
        };
        self.failures += 1;
        self.delay = Some(delay);
        delay
    }

    /// Records a successful accept (ends an episode, with its summary line).
    pub fn succeeded(&mut self) {
        if self.delay.take().is_some() {
            let ms = self.since.take().map_or(0, |t| t.elapsed().as_millis());
            log(format_args!(
                "accept: working again after {} failed attempts over {ms} ms",
                self.failures
            ));
            self.failures = 0;
        }
    }
}

/// The connection cap's episodes: one line when the cap is first hit, one
/// when a connection is admitted again (with how many were turned away).
#[derive(Debug, Default)]
pub struct CapEpisode {
    refused: Option<u64>,
}

impl CapEpisode {
    /// A connection was turned away because `cap` connections are open.
    pub fn refused(&mut self, cap: usize) {
        match &mut self.refused {
            Some(n) => *n += 1,
            None => {
                log(format_args!(
                    "{cap} lab sessions open (the limit): refusing new WebSocket upgrades \
                     (503) until one ends"
                ));
                self.refused = Some(1);
            }
        }
    }

    /// A connection was admitted.
    pub fn admitted(&mut self) {
        if let Some(n) = self.refused.take() {
            log(format_args!(
                "below the session limit again ({n} upgrades were refused)"
            ));
        }
    }
}

/// How long a lingering connection reads and discards what its client
/// still sends (see [`Linger`]).
pub const LINGER_TIME: Duration = Duration::from_secs(2);
/// The most bytes a lingering connection reads and discards.
pub const LINGER_BYTES: usize = 64 << 20;

/// A TCP stream that, when dropped with its flag set, lingers: its write
/// side is shut (FIN after everything written) and what the client still
/// sends is read and discarded, for at most [`LINGER_TIME`] and
/// [`LINGER_BYTES`], before the socket closes. Closing a socket with unread
/// bytes makes the kernel send a reset, and a reset can make the client's
/// kernel discard what it had received but not yet delivered: the last
/// messages before a refusal (see [`super::ws`]) would be lost.
#[derive(Debug)]
pub struct Linger {
    stream: Option<tokio::net::TcpStream>,
    flag: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Linger {
    /// Wraps `stream`; it lingers on drop if `flag` is set by then.
    pub fn new(
        stream: tokio::net::TcpStream,
        flag: std::sync::Arc<std::sync::atomic::AtomicBool>,
    ) -> Self {
        Self {
            stream: Some(stream),
            flag,
        }
    }

    fn stream(&mut self) -> io::Result<&mut tokio::net::TcpStream> {
        self.stream
            .as_mut()
            .ok_or_else(|| io::Error::from(io::ErrorKind::NotConnected))
    }
}

impl Drop for Linger {
    fn drop(&mut self) {
        if !self.flag.load(std::sync::atomic::Ordering::Relaxed) {
            return;
        }
        let (Some(mut s), Ok(rt)) = (self.stream.take(), tokio::runtime::Handle::try_current())
        else {
            return;
        };
        rt.spawn(async move {
            use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
            let _ = s.shutdown().await;
            let mut buf = vec![0u8; 64 * 1024];
            let mut total = 0;
            let _ = tokio::time::timeout(LINGER_TIME, async {
                while total < LINGER_BYTES {
                    match s.read(&mut buf).await {
                        Ok(0) | Err(_) => break,
                        Ok(n) => total += n,
                    }
                }
            })
            .await;
        });
    }
}

impl AsyncRead for Linger {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        match self.get_mut().stream() {
            Ok(s) => Pin::new(s).poll_read(cx, buf),
            Err(e) => Poll::Ready(Err(e)),
        }
    }
}

impl AsyncWrite for Linger {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        match self.get_mut().stream() {
            Ok(s) => Pin::new(s).poll_write(cx, buf),
            Err(e) => Poll::Ready(Err(e)),
        }
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        match self.get_mut().stream() {
            Ok(s) => Pin::new(s).poll_write_vectored(cx, bufs),
            Err(e) => Poll::Ready(Err(e)),
        }
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.as_ref().is_some_and(|s| s.is_write_vectored())
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        match self.get_mut().stream() {
            Ok(s) => Pin::new(s).poll_flush(cx),
            Err(e) => Poll::Ready(Err(e)),
        }
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        match self.get_mut().stream() {
            Ok(s) => Pin::new(s).poll_shutdown(cx),
            Err(e) => Poll::Ready(Err(e)),
        }
    }
}

/// The connections that have not (yet) become an authorised WebSocket:
/// every HTTP connection, from its accept until its `/ws` upgrade passes
/// the checks. They have a budget of their own, apart from the lab's
/// sessions, so that connections which never authenticate cannot keep the
/// lab's clients out: at the budget, the oldest of them is closed to make
/// room for the newest (a flood churns its own connections only), and each
/// has a deadline (see [`super::ServerConfig::unauthenticated_deadline`]).
#[derive(Debug)]
pub struct Unauthenticated {
    max: usize,
    inner: std::sync::Mutex<UnauthInner>,
}

#[derive(Debug, Default)]
struct UnauthInner {
    next: u64,
    /// In order of accept: each connection's eviction signal.
    live: std::collections::BTreeMap<u64, tokio::sync::oneshot::Sender<()>>,
    /// Evictions in the current episode (None: not at the budget).
    evicted: Option<u64>,
}

/// One connection's place in [`Unauthenticated`]; it leaves the budget
/// when dropped or [`Unauthenticated::authorised`].
#[derive(Debug)]
pub struct UnauthSlot {
    /// The connection's id in the budget.
    pub id: u64,
    owner: std::sync::Arc<Unauthenticated>,
}

/// Resolves `Ok` when its connection is evicted; `Err` once it has left
/// the budget (authorised), which is no reason to close.
pub type Evicted = tokio::sync::oneshot::Receiver<()>;

impl UnauthSlot {
    /// Whether connection `id` is still counted in this slot's budget.
    pub fn owner_has(&self, id: u64) -> bool {
        self.owner.contains(id)
    }
}

impl Drop for UnauthSlot {
    fn drop(&mut self) {
        self.owner.leave(self.id);
    }
}

impl Unauthenticated {
    /// A budget of `max` (at least 1) connections.
    pub fn new(max: usize) -> std::sync::Arc<Self> {
        std::sync::Arc::new(Self {
            max: max.max(1),
            inner: std::sync::Mutex::default(),
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, UnauthInner> {
        self.inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Admits a new connection; at the budget, evicts the oldest first (one
    /// log line per episode).
    pub fn admit(self: &std::sync::Arc<Self>) -> (UnauthSlot, Evicted) {
        let mut g = self.lock();
        while g.live.len() >= self.max {
            let Some((_, tx)) = g.live.pop_first() else {
                break;
            };
            let _ = tx.send(());
            match &mut g.evicted {
                Some(n) => *n += 1,
                None => {
                    log(format_args!(
                        "{} unauthenticated connections open (their limit): closing the                          oldest for each new one",
                        self.max
                    ));
                    g.evicted = Some(1);
                }
            }
        }
        let id = g.next;
        g.next += 1;
        let (tx, rx) = tokio::sync::oneshot::channel();
        g.live.insert(id, tx);
        (
            UnauthSlot {
                id,
                owner: std::sync::Arc::clone(self),
            },
            rx,
        )
    }

    /// Connection `id` is now an authorised WebSocket: it leaves this
    /// budget (the session's own cap holds it from now on).
    pub fn authorised(&self, id: u64) {
        self.leave(id);
    }

    /// Whether connection `id` is still unauthenticated (and counted).
    pub fn contains(&self, id: u64) -> bool {
        self.lock().live.contains_key(&id)
    }

    /// How many are counted now.
    pub fn len(&self) -> usize {
        self.lock().live.len()
    }

    /// True when none is counted.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn leave(&self, id: u64) {
        let mut g = self.lock();
        g.live.remove(&id);
        if g.live.len() <= self.max / 2
            && let Some(n) = g.evicted.take()
        {
            log(format_args!(
                "unauthenticated connections below their limit again ({n} were closed to make room)"
            ));
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    /// A stream on which nothing moves fails after the timeout, on a read.
    #[tokio::test(start_paused = true)]
    async fn silent_stream_times_out() {
        let (a, _b) = tokio::io::duplex(64);
        let mut s = IdleTimeout::new(a, Duration::from_secs(5));
        let t0 = Instant::now();
        let err = s.read_u8().await.unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::TimedOut);
        assert_eq!(t0.elapsed(), Duration::from_secs(5));
    }

    /// Writes that make progress keep a stream whose reader waits alive:
    /// the timeout counts from the last byte either way.
    #[tokio::test(start_paused = true)]
    async fn progress_either_way_restarts_the_clock() {
        let (a, mut b) = tokio::io::duplex(1024);
        let (mut r, mut w) = tokio::io::split(IdleTimeout::new(a, Duration::from_secs(5)));
        let reader = tokio::spawn(async move { r.read_u8().await });
        for _ in 0..10 {
            tokio::time::sleep(Duration::from_secs(3)).await;
            w.write_all(b"x").await.unwrap();
        }
        // 30 s have passed with a write every 3 s: the read is still waiting.
        assert!(!reader.is_finished());
        let mut buf = [0; 10];
        b.read_exact(&mut buf).await.unwrap();
        // Then silence: the read fails 5 s after the last write.
        let t0 = Instant::now();
        let err = reader.await.unwrap().unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::TimedOut);
        assert_eq!(t0.elapsed(), Duration::from_secs(5));
    }

    /// A writer whose peer never drains is cut after the timeout.
    #[tokio::test(start_paused = true)]
    async fn undrained_write_times_out() {
        let (a, _b) = tokio::io::duplex(16);
        let mut s = IdleTimeout::new(a, Duration::from_secs(2));
        let err = s.write_all(&[0; 64]).await.unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::TimedOut);
    }

    /// The backoff doubles from 10 ms and stays at 1 s.
    #[test]
    fn backoff_doubles_to_one_second() {
        let mut b = AcceptBackoff::default();
        let e = io::Error::from_raw_os_error(nix::errno::Errno::EMFILE as i32);
        assert!(out_of_resources(&e));
        let d: Vec<u128> = (0..10).map(|_| b.failed(&e).as_millis()).collect();
        assert_eq!(d, [10, 20, 40, 80, 160, 320, 640, 1000, 1000, 1000]);
        b.succeeded();
        assert_eq!(b.failed(&e), BACKOFF_MIN);
    }

    /// At the budget the oldest is evicted, never the newest; leaving
    /// (authorised or closed) frees a place; an authorised one is no
    /// eviction.
    #[tokio::test]
    async fn unauthenticated_budget_evicts_the_oldest() {
        let u = Unauthenticated::new(3);
        let (a, mut a_ev) = u.admit();
        let (b, mut b_ev) = u.admit();
        let (c, _c_ev) = u.admit();
        assert_eq!(u.len(), 3);
        let (d, mut d_ev) = u.admit();
        assert_eq!((&mut a_ev).await, Ok(()));
        assert!(b_ev.try_recv().is_err());
        assert_eq!(u.len(), 3);
        assert!(!u.contains(a.id) && u.contains(d.id));
        u.authorised(b.id);
        assert!((&mut b_ev).await.is_err(), "authorised is not evicted");
        assert_eq!(u.len(), 2);
        drop(c);
        assert_eq!(u.len(), 1);
        assert!(d_ev.try_recv().is_err());
        drop((a, b));
        assert_eq!(u.len(), 1);
    }
}
