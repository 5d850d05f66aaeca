//! The real-time thread: runs a body once per sample time Ts against an
//! absolute monotonic deadline, measures its own jitter and overruns, and is
//! never blocked by the network or the disk.
//!
//! ```text
//!            commands: Flag (atomics), rtrb queues          snapshots: TimingWatch
//!  server ───────────────────────────────► [ rt thread ] ──► stats thread ──► telemetry
//!                                          body(&Tick)  ──► rtrb queues / record::RowSink ──► hub, disk
//! ```
//!
//! * Schedule: deadline_k = t0 + k·Ts on `CLOCK_MONOTONIC`, slept to with
//!   `clock_nanosleep(TIMER_ABSTIME)` ([`pacer`]); t0 is one period after the
//!   thread's setup.
//! * Jitter: the wake-up latency, actual start − the deadline waited for,
//!   of every sample, in a histogram allocated before the loop
//!   ([`Timing`]); one value per wake-up, as `cyclictest` counts.
//!   `hw-bridge rt-bench --against-cyclictest` runs the two side by side
//!   ([`bench`]).
//! * Overrun: a sample whose body ended after the next period's deadline.
//! * A stall (a wake-up one period late or more, or an overrun): the
//!   periods already over are skipped, not run. The thread runs ONE sample,
//!   for the latest period that is due, and goes on from there on the same
//!   absolute schedule; [`Tick::missed`] says how many periods it skipped
//!   and [`LoopUsage::missed_periods`] counts them. Why not run the missed
//!   samples back to back (catch-up): those n samples would read the same
//!   frozen plant within microseconds and write n outputs in a burst, each
//!   computed by a law that believes Ts passed since the last: integrators
//!   and disturbance estimates would advance n steps on one measurement,
//!   and the guard's slew limit, which is per sample, would let the output
//!   move n slew steps at once. Skipped, the plant has held the last output
//!   (as a DAC does) and the law sees one step whose real length was
//!   (n + 1)·Ts: one perturbation, and the output never moves more than two
//!   slew steps in any Ts of wall time (see `no_burst_after_a_stall`). The
//!   sample index [`Tick::k`] still counts every sample run, 0, 1, 2, …, so
//!   records stay whole; [`Tick::deadline`] is the period's real time.
//! * Unpaced ([`RtConfig::paced`] false): the same body, back to back,
//!   never sleeping; `rate_hz` is what was achieved, jitter is zero.
//! * Real-time scheduling where the OS allows ([`RtSetup`]): SCHED_FIFO for
//!   the thread, `mlockall(MCL_CURRENT | MCL_FUTURE)` for the process, a
//!   pre-faulted stack; a refusal is one warning line on stderr and an entry
//!   in [`RtSetup::warnings`].
//! * Data leaves the thread only through lock-free SPSC queues ([`queue`],
//!   [`crate::record::RowSink`]); commands enter through [`Flag`]s and
//!   queues. An emergency stop is a [`Flag`] the body reads at the top of
//!   every sample: raised at any time during sample k−1, it is seen by sample
//!   k, within one sample.
//! * Live statistics: a helper thread drains the per-sample lateness from a
//!   queue and publishes a [`Timing`] about every 100 ms ([`TimingWatch`]);
//!   the real-time thread computes no percentile while it runs.

pub mod bench;
mod os;
mod pacer;
pub mod queue;
mod stats;

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub use queue::Flag;
pub use stats::{Timing, TimingWatch};

use stats::{Counters, LateStats};

/// How long before each deadline the thread stops sleeping and spins
/// (capped at half the period, see [`RtConfig::spin`]).
///
/// Measured with `hw-bridge rt-bench` on the 2-core development VM
/// (SCHED_FIFO granted, 10 s runs): a thread woken by `clock_nanosleep`
/// starts a median 21–23 µs late at 10 and 20 kHz, 30–40 µs at 2 kHz (the
/// VM's timer path; SCHED_FIFO and `/dev/cpu_dma_latency` = 0 do not
/// shorten it), so with no spin the median alone exceeds the issue's 20 µs
/// budget. Waking 25 µs early and spinning the rest brings the median to
/// 0.1 µs at 10 and 20 kHz and halves p99 and the overruns at 20 kHz
/// (p99 181 → 82 µs, overruns 5.3 % → 1.7 % with other builds running). It
/// costs the spin on one core each sample: 50 % of a core at 20 kHz, 5 % at
/// 2 kHz. It does not remove the tail: the millisecond stalls seen under
/// load come from the kernel (PREEMPT_NONE here) and the hypervisor, and
/// hit a spinning thread too.
pub const DEFAULT_SPIN: Duration = Duration::from_micros(25);

/// SCHED_FIFO priority of the real-time thread (1–99): above ordinary
/// threads and below the kernel's highest (migration, watchdog at 99), as
/// `cyclictest` is commonly run.
pub const DEFAULT_FIFO_PRIORITY: u8 = 80;

/// Puts the calling thread (a helper of the loop, such as the recorder's
/// writer) under SCHED_FIFO at `priority`, below the loop's, where the OS
/// allows; silently stays as it is where not (the loop's own refusal is the
/// one warned about). Returns whether it was granted.
pub(crate) fn try_fifo(priority: u8) -> bool {
    os::no_timer_slack();
    os::set_fifo(priority).is_ok()
}

/// How the real-time thread runs.
#[derive(Clone, Debug, PartialEq)]
pub struct RtConfig {
    /// The sample time Ts (typically 50 µs to 1 ms: 20 kHz to 1 kHz). Must
    /// be > 0 when `paced`.
    pub period: Duration,
    /// True: one sample per `period` on the absolute schedule. False: the
    /// same body, back to back, as fast as it goes.
    pub paced: bool,
    /// Ask for SCHED_FIFO at [`RtConfig::fifo_priority`] (a warning where refused).
    pub realtime_priority: bool,
    /// Ask for `mlockall(MCL_CURRENT | MCL_FUTURE)` (a warning where
    /// refused). Process-wide and for the rest of the process: every later
    /// allocation is resident at once (size buffers accordingly).
    pub lock_memory: bool,
    /// SCHED_FIFO priority, 1–99 (default [`DEFAULT_FIFO_PRIORITY`]).
    pub fifo_priority: u8,
    /// Spin this long before each deadline instead of sleeping (0 to a few
    /// tens of µs; default [`DEFAULT_SPIN`]). Capped at half the period, so
    /// that the thread leaves its core at least half of every period.
    pub spin: Duration,
    /// Spin with the CPU's pause hint (`std::hint::spin_loop`, x86's
    /// `PAUSE`) between clock reads (default true). Under a hypervisor a
    /// pause loop can make the host deschedule the vCPU (pause-loop
    /// exiting); measured on the development VM with `rt-bench
    /// --against-cyclictest --spin-no-pause`, leaving it out did not shorten
    /// the tail, so the hint stays (it spares the sibling hyper-thread).
    pub spin_pause: bool,
}

impl Default for RtConfig {
    /// Paced at 2 kHz (the thesis's rate, Sec. 5.2), real-time priority and
    /// locked memory asked for, [`DEFAULT_SPIN`].
    fn default() -> Self {
        Self {
            period: Duration::from_micros(500),
            paced: true,
            realtime_priority: true,
            lock_memory: true,
            fifo_priority: DEFAULT_FIFO_PRIORITY,
            spin: DEFAULT_SPIN,
            spin_pause: true,
        }
    }
}

impl RtConfig {
    /// Paced at `period`, everything else default.
    pub fn paced(period: Duration) -> Self {
        Self {
            period,
            ..Self::default()
        }
    }

    /// As fast as possible, everything else default (priority and locked
    /// memory are still asked for: the same thread, only not sleeping).
    pub fn unpaced() -> Self {
        Self {
            paced: false,
            ..Self::default()
        }
    }
}

/// What the body tells the thread after a sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Run the next sample.
    Continue,
    /// This was the last sample.
    Stop,
}

/// One sample's timing, handed to the body.
#[derive(Clone, Copy, Debug)]
pub struct Tick {
    /// The sample index k, 0, 1, 2, … : every sample run, in order (a
    /// skipped period has no sample, so no index).
    pub k: u64,
    /// The deadline of the period this sample runs in, t0 + p·Ts, with
    /// p = k + the periods skipped so far (unpaced: when the sample started).
    pub deadline: Instant,
    /// The wake-up latency, ns: actual start − the deadline the thread
    /// waited for (which is `deadline` unless periods were skipped, then
    /// it is `missed` periods earlier). Unpaced: 0.
    #[cfg_attr(not(test), allow(dead_code))] // the tests and rt-bench read it
    pub late_ns: u64,
    /// Periods skipped just before this sample because they were over
    /// when the thread woke up (a stall); 0 almost always.
    #[cfg_attr(not(test), allow(dead_code))] // the tests and rt-bench read it
    pub missed: u64,
}

/// What the kernel and the schedule counted for the real-time thread over
/// its loop (from its start to its end, the setup excluded): what explains
/// a stall, or shows there was none of ours. `rt-bench` prints it.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct LoopUsage {
    /// Periods skipped because they were over when the thread woke up.
    pub missed_periods: u64,
    /// Wake-ups that skipped at least one period.
    pub stalls: u64,
    /// Minor page faults taken by the thread during the loop (0 with
    /// locked, pre-faulted memory).
    pub minor_faults: u64,
    /// Major page faults (a read from disk) during the loop.
    pub major_faults: u64,
    /// Involuntary context switches: the thread was preempted.
    pub involuntary_switches: u64,
    /// Voluntary context switches (about one per sleep, one per sample).
    pub voluntary_switches: u64,
    /// Time the thread was runnable (woken) but not running, µs: another
    /// task or the kernel held its CPU (`/proc/thread-self/schedstat`).
    pub run_delay_us: f64,
    /// Times the thread moved to another CPU.
    pub migrations: u64,
    /// The thread's policy during the loop: "SCHED_FIFO", "SCHED_OTHER", …
    pub policy: &'static str,
    /// Its SCHED_FIFO priority (1–99), 0 when not real-time.
    pub fifo_priority: u32,
    /// The CPU it ended on.
    pub cpu: Option<u32>,
    /// CPU time the thread used during the loop (user + system), µs: the
    /// body and the spin before each deadline.
    pub cpu_us: f64,
    /// Wall time of the loop, from its first sample's start to its end, µs.
    pub wall_us: f64,
    /// The thread's timer slack, ns: 0 under SCHED_FIFO (the kernel gives
    /// real-time threads none), else 1 once the loop has set it.
    pub timer_slack_ns: Option<u64>,
}

/// The work done once per sample, on the real-time thread. A closure
/// `FnMut(&Tick) -> Flow` is a body; a struct implementing it gets its state
/// back from [`RtHandle::join`]. MUST NOT block, allocate or take a lock
/// shared with another thread: everything in or out goes through
/// [`queue`], [`Flag`]s and [`crate::record::RowSink`].
pub trait Body: Send + 'static {
    /// Runs sample `tick.k`.
    fn tick(&mut self, tick: &Tick) -> Flow;
}

impl<F: FnMut(&Tick) -> Flow + Send + 'static> Body for F {
    fn tick(&mut self, tick: &Tick) -> Flow {
        self(tick)
    }
}

/// What the OS granted the thread.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RtSetup {
    /// The thread runs under SCHED_FIFO.
    pub fifo: bool,
    /// The process's memory is locked (`mlockall`).
    pub memory_locked: bool,
    /// One line per refusal (what was refused, why, what it costs), for the
    /// run's summary; the same lines went to stderr once per process.
    pub warnings: Vec<String>,
}

/// Why the real-time thread could not start or did not end well.
#[derive(Debug, thiserror::Error)]
pub enum RtError {
    /// The configuration cannot be run.
    #[error("real-time loop: {0}")]
    Config(String),
    /// The OS would not start a thread.
    #[error("real-time loop: cannot start a thread: {0}")]
    Spawn(std::io::Error),
    /// The monotonic clock cannot be read.
    #[error("real-time loop: CLOCK_MONOTONIC: {0}")]
    Clock(nix::errno::Errno),
    /// The body panicked (the message, if it was a string).
    #[error("real-time loop: the body panicked: {0}")]
    Panicked(String),
}

fn policy_name(p: Option<u32>) -> &'static str {
    match p {
        Some(0) => "SCHED_OTHER",
        Some(1) => "SCHED_FIFO",
        Some(2) => "SCHED_RR",
        Some(3) => "SCHED_BATCH",
        Some(5) => "SCHED_IDLE",
        Some(6) => "SCHED_DEADLINE",
        Some(_) => "other",
        None => "unknown",
    }
}

impl LoopUsage {
    fn between(
        a: &os::ThreadSnapshot,
        b: &os::ThreadSnapshot,
        wall: Duration,
        missed: u64,
        stalls: u64,
    ) -> Self {
        let rt = matches!(b.policy, Some(1 | 2));
        Self {
            missed_periods: missed,
            stalls,
            minor_faults: b.minflt.saturating_sub(a.minflt),
            major_faults: b.majflt.saturating_sub(a.majflt),
            involuntary_switches: b.nivcsw.saturating_sub(a.nivcsw),
            voluntary_switches: b.nvcsw.saturating_sub(a.nvcsw),
            run_delay_us: b.run_delay_ns.saturating_sub(a.run_delay_ns) as f64 / 1000.0,
            migrations: b.migrations.saturating_sub(a.migrations),
            policy: policy_name(b.policy),
            fifo_priority: match (rt, b.prio) {
                (true, Some(p)) => 99u32.saturating_sub(p),
                _ => 0,
            },
            cpu: b.cpu,
            cpu_us: b.cpu_ns.saturating_sub(a.cpu_ns) as f64 / 1000.0,
            wall_us: wall.as_secs_f64() * 1e6,
            timer_slack_ns: b.timer_slack_ns,
        }
    }
}

/// The running thread. Dropping the handle without [`RtHandle::join`]
/// detaches the thread: it runs on until its body returns [`Flow::Stop`]
/// (a control loop is not cut off mid-run without its safe stop).
pub struct RtHandle<B> {
    thread: JoinHandle<(Timing, LoopUsage, B)>,
    stats: Option<JoinHandle<()>>,
    setup: RtSetup,
    stop: Flag,
    counters: Arc<Counters>,
    watch: TimingWatch,
}

impl<B> RtHandle<B> {
    /// What the OS granted.
    pub fn setup(&self) -> &RtSetup {
        &self.setup
    }

    /// The refusals, one line each (also in [`RtHandle::setup`]).
    pub fn warnings(&self) -> &[String] {
        &self.setup.warnings
    }

    /// Asks the thread to stop before its next sample (the sample running
    /// now completes). To stop a control loop safely, ask the body instead
    /// (a [`Flag`] it reads), so that it ramps the output down first.
    #[cfg_attr(not(test), allow(dead_code))] // the tests and rt-bench use it
    pub fn stop(&self) {
        self.stop.raise();
    }

    /// The live timing snapshots (about every 100 ms), for telemetry.
    #[cfg_attr(not(test), allow(dead_code))] // the tests and rt-bench use it
    pub fn timing_watch(&self) -> TimingWatch {
        self.watch.clone()
    }

    /// The latest live snapshot, if one was published yet.
    pub fn live_timing(&self) -> Option<Timing> {
        self.watch.latest().map(|(_, t)| t)
    }

    /// Samples run so far.
    #[cfg_attr(not(test), allow(dead_code))] // the tests and rt-bench use it
    pub fn samples(&self) -> u64 {
        self.counters.samples.load(Ordering::Relaxed)
    }

    /// True once the loop has ended ([`RtHandle::join`] will not wait).
    pub fn is_finished(&self) -> bool {
        self.thread.is_finished()
    }

    /// Waits for the loop to end; returns its exact timing and the body.
    pub fn join(self) -> Result<(Timing, B), RtError> {
        self.join_usage().map(|(t, _, b)| (t, b))
    }

    /// [`RtHandle::join`], with what the kernel counted for the thread.
    pub fn join_usage(mut self) -> Result<(Timing, LoopUsage, B), RtError> {
        let out = self
            .thread
            .join()
            .map_err(|p| RtError::Panicked(panic_message(&*p)));
        if let Some(s) = self.stats.take() {
            let _ = s.join();
        }
        out
    }
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_string()
    }
}

/// Starts the real-time thread running `body` once per sample; returns when
/// the thread is set up (priority, memory, stack) and about to run sample 0,
/// one period later.
pub fn spawn<B: Body>(cfg: RtConfig, body: B) -> Result<RtHandle<B>, RtError> {
    if cfg.paced && cfg.period.is_zero() {
        return Err(RtError::Config("the period must be > 0 when paced".into()));
    }
    // Allocated and touched here, before the loop: nothing on the hot path
    // allocates or takes a first-touch page fault.
    let late = LateStats::new().map_err(RtError::Config)?;
    let live_cap = if cfg.paced {
        let per_s = 1.0 / cfg.period.as_secs_f64();
        (per_s * 0.5).clamp(4096.0, 131_072.0) as usize
    } else {
        1
    };
    let (mut live_tx, mut live_rx) = rtrb::RingBuffer::<u64>::new(live_cap);
    while live_tx.push(0).is_ok() {}
    while live_rx.pop().is_ok() {}

    let counters = Arc::new(Counters::default());
    let stop = Flag::new();
    let watch = TimingWatch::default();
    let (setup_tx, setup_rx) = mpsc::sync_channel(1);

    let thread = {
        let counters = Arc::clone(&counters);
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("hw-bridge-rt".into())
            .stack_size(os::STACK_BYTES)
            .spawn(move || rt_main(cfg, body, setup_tx, stop, counters, live_tx, late))
            .map_err(RtError::Spawn)?
    };
    let (setup, t0) = match setup_rx.recv() {
        Ok(Ok(s)) => s,
        Ok(Err(e)) => {
            let _ = thread.join();
            return Err(e);
        }
        Err(_) => {
            return Err(match thread.join() {
                Err(p) => RtError::Panicked(panic_message(&*p)),
                Ok(_) => RtError::Config("the thread ended during setup".into()),
            });
        }
    };
    let stats = {
        let counters = Arc::clone(&counters);
        let watch = watch.clone();
        std::thread::Builder::new()
            .name("hw-bridge-rt-stats".into())
            .spawn(move || stats::live_loop(live_rx, counters, watch, t0))
            .map_err(RtError::Spawn)
    };
    let stats = match stats {
        Ok(s) => Some(s),
        Err(e) => {
            stop.raise();
            let _ = thread.join();
            return Err(e);
        }
    };
    Ok(RtHandle {
        thread,
        stats,
        setup,
        stop,
        counters,
        watch,
    })
}

type SetupReply = Result<(RtSetup, Instant), RtError>;

/// The thread: setup, then the loop.
fn rt_main<B: Body>(
    cfg: RtConfig,
    mut body: B,
    setup_tx: mpsc::SyncSender<SetupReply>,
    stop: Flag,
    counters: Arc<Counters>,
    mut live_tx: rtrb::Producer<u64>,
    mut late: LateStats,
) -> (Timing, LoopUsage, B) {
    // However the thread ends (a return, a panicking body), the statistics
    // thread is told, so that it ends too.
    struct DoneOnDrop(Arc<Counters>);
    impl Drop for DoneOnDrop {
        fn drop(&mut self) {
            self.0.done.store(true, Ordering::Release);
        }
    }
    let _done = DoneOnDrop(Arc::clone(&counters));
    let mut setup = RtSetup::default();
    if cfg.realtime_priority {
        match os::set_fifo(cfg.fifo_priority) {
            Ok(()) => setup.fifo = true,
            Err(w) => {
                os::warn_once(&os::FIFO_WARNED, &w);
                setup.warnings.push(w);
            }
        }
    }
    if cfg.lock_memory {
        match os::lock_memory() {
            Ok(()) => setup.memory_locked = true,
            Err(w) => {
                os::warn_once(&os::MLOCK_WARNED, &w);
                setup.warnings.push(w);
            }
        }
    }
    os::no_timer_slack();
    os::prefault_stack();
    let spin = cfg.spin.min(cfg.period / 2);
    let pacer = match pacer::Pacer::new(cfg.period, spin, cfg.period, cfg.spin_pause) {
        Ok(p) => p,
        Err(e) => {
            let _ = setup_tx.send(Err(RtError::Clock(e)));
            return (Timing::default(), LoopUsage::default(), body);
        }
    };
    let t0 = pacer.deadline(0);
    let _ = setup_tx.send(Ok((setup, t0)));
    drop(setup_tx);

    let paced = cfg.paced;
    let mut k: u64 = 0;
    // The next period to wait for (k + the periods skipped so far).
    let mut next: u64 = 0;
    let mut missed_total: u64 = 0;
    let mut stalls: u64 = 0;
    let mut overruns: u64 = 0;
    let mut first_start: Option<Instant> = None;
    let mut last_start = t0;
    let before = os::ThreadSnapshot::start();
    loop {
        if stop.is_raised() {
            break;
        }
        let (period, deadline, start, late_ns, missed) = if paced {
            let w = pacer.wait(next);
            let d = pacer.deadline(w.period);
            (w.period, d, w.start, w.late_ns, w.missed)
        } else {
            let now = Instant::now();
            (k, now, now, 0, 0)
        };
        if missed > 0 {
            missed_total += missed;
            stalls += 1;
            counters.missed.store(missed_total, Ordering::Relaxed);
        }
        first_start.get_or_insert(start);
        last_start = start;
        let flow = body.tick(&Tick {
            k,
            deadline,
            late_ns,
            missed,
        });
        if paced {
            if Instant::now() > pacer.deadline(period + 1) {
                overruns += 1;
                counters.overruns.store(overruns, Ordering::Relaxed);
            }
            late.record(late_ns);
            if live_tx.push(late_ns).is_err() {
                counters.live_lost.fetch_add(1, Ordering::Relaxed);
            }
        }
        next = period + 1;
        k += 1;
        counters.samples.store(k, Ordering::Relaxed);
        if flow == Flow::Stop {
            break;
        }
    }
    let after = os::ThreadSnapshot::end();
    counters.done.store(true, Ordering::Release);
    let wall = first_start.map_or(Duration::ZERO, |f| f.elapsed());
    let usage = LoopUsage::between(&before, &after, wall, missed_total, stalls);
    let span = first_start.map_or(Duration::ZERO, |f| last_start - f);
    let timing = Timing {
        rate_hz: stats::rate_hz(k, span),
        jitter_us: late.jitter(),
        overruns,
        samples: k,
    };
    (timing, usage, body)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use piezolab_core::runner::JitterUs;

    fn quiet(period: Duration) -> RtConfig {
        RtConfig {
            realtime_priority: false,
            lock_memory: false,
            ..RtConfig::paced(period)
        }
    }

    /// Each sample starts at or after its deadline, and `late_ns` is how
    /// much after.
    #[test]
    fn samples_start_at_or_after_their_deadline() {
        let h = spawn(quiet(Duration::from_micros(500)), |t: &Tick| {
            let now = Instant::now();
            assert!(now >= t.deadline);
            // late_ns counts from the deadline waited for, `missed`
            // periods before this one's.
            let late = now.duration_since(t.deadline).as_nanos() as u64 + t.missed * 500_000;
            assert!(late >= t.late_ns);
            if t.k == 99 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        })
        .unwrap();
        let (timing, _body) = h.join().unwrap();
        assert_eq!(timing.samples, 100);
        assert!(timing.rate_hz > 0.0);
    }

    /// A body struct gets its state back, and deadlines are exactly whole
    /// periods apart: (k + the periods skipped so far)·Ts from the first.
    #[test]
    fn struct_body_returns_its_state() {
        struct Rec(Vec<(u64, Instant, u64)>);
        impl Body for Rec {
            fn tick(&mut self, t: &Tick) -> Flow {
                self.0.push((t.k, t.deadline, t.missed));
                if self.0.len() == 50 {
                    Flow::Stop
                } else {
                    Flow::Continue
                }
            }
        }
        let period = Duration::from_micros(333);
        let h = spawn(quiet(period), Rec(Vec::with_capacity(50))).unwrap();
        let (timing, Rec(seen)) = h.join().unwrap();
        assert_eq!(timing.samples, 50);
        let (_, d0, _) = seen[0];
        let mut skipped = 0;
        for (i, (k, d, missed)) in seen.iter().enumerate().skip(1) {
            skipped += *missed as u32;
            assert_eq!(*k, i as u64);
            assert_eq!(*d - d0, period * (i as u32 + skipped));
        }
    }

    /// A stall (here an overrun: one sample works five periods) is counted
    /// and the periods it covered are skipped: the next sample runs once,
    /// for the period that is due, its latency measured from the deadline
    /// waited for; the sample index stays 0, 1, 2, … .
    #[test]
    fn overrun_counted_then_skipped() {
        let period = Duration::from_micros(200);
        let h = spawn(quiet(period), Starts::new(5, Duration::from_millis(1))).unwrap();
        let (timing, usage, b) = h.join_usage().unwrap();
        assert_eq!(timing.samples, 40);
        assert!(timing.overruns >= 1, "{timing:?}");
        let ks: Vec<u64> = b.seen.iter().map(|s| s.k).collect();
        assert_eq!(ks, (0..40).collect::<Vec<_>>());
        // Sample 5 took ≥ 1 ms: ≥ 4 of the periods after it were over.
        assert!(b.seen[6].missed >= 4, "{:?}", b.seen[6]);
        assert!(b.seen[6].late_ns >= 800_000, "{:?}", b.seen[6]);
        assert!(timing.jitter_us.max >= 800.0, "{timing:?}");
        let missed: u64 = b.seen.iter().map(|s| s.missed).sum();
        assert_eq!(usage.missed_periods, missed);
        assert!(usage.stalls >= 1 && usage.stalls <= missed, "{usage:?}");
    }

    /// After a stall the missed samples do not run in a burst: whatever
    /// the load, any three consecutive samples start more than one period
    /// apart (at most two in any window of Ts), and every sample starts
    /// within its period, deadline ≤ start < deadline + Ts. Running the
    /// missed samples back to back (catch-up) starts them microseconds
    /// apart, and a law's per-sample slew limit would let its output move
    /// one step per sample of the burst.
    #[test]
    fn no_burst_after_a_stall() {
        let period = Duration::from_micros(200);
        let h = spawn(quiet(period), Starts::new(5, Duration::from_millis(2))).unwrap();
        let (_, b) = h.join().unwrap();
        assert!(b.seen[6].missed >= 9, "{:?}", b.seen[6]);
        let start =
            |s: &Seen| s.deadline - period * s.missed as u32 + Duration::from_nanos(s.late_ns);
        for s in &b.seen {
            assert!(
                s.deadline <= start(s) && start(s) < s.deadline + period,
                "{s:?}"
            );
        }
        for w in b.seen.windows(3) {
            assert!(start(&w[2]) - start(&w[0]) > period, "{w:?}");
        }
    }

    #[derive(Debug)]
    struct Seen {
        k: u64,
        deadline: Instant,
        late_ns: u64,
        missed: u64,
    }

    /// Records every tick; sample `slow` works `work` (a sleep); 40 samples.
    struct Starts {
        seen: Vec<Seen>,
        slow: u64,
        work: Duration,
    }

    impl Starts {
        fn new(slow: u64, work: Duration) -> Self {
            Self {
                seen: Vec::with_capacity(40),
                slow,
                work,
            }
        }
    }

    impl Body for Starts {
        fn tick(&mut self, t: &Tick) -> Flow {
            self.seen.push(Seen {
                k: t.k,
                deadline: t.deadline,
                late_ns: t.late_ns,
                missed: t.missed,
            });
            if t.k == self.slow {
                std::thread::sleep(self.work);
            }
            if t.k == 39 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        }
    }

    /// Unpaced: the same body, no sleeping, zero jitter, an achieved rate.
    #[test]
    fn unpaced_runs_back_to_back() {
        let cfg = RtConfig {
            realtime_priority: false,
            lock_memory: false,
            ..RtConfig::unpaced()
        };
        let h = spawn(cfg, |t: &Tick| {
            assert_eq!(t.late_ns, 0);
            if t.k == 9_999 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        })
        .unwrap();
        let (timing, _) = h.join().unwrap();
        assert_eq!(timing.samples, 10_000);
        assert_eq!(timing.jitter_us, JitterUs::default());
        assert_eq!(timing.overruns, 0);
        assert!(timing.rate_hz > 0.0);
    }

    /// A flag raised from another thread is seen by the next sample: the body
    /// that checks it at the top of every sample reacts within one sample.
    #[test]
    fn flag_seen_by_the_next_sample() {
        let estop = Flag::new();
        let raised_at = Arc::new(std::sync::atomic::AtomicU64::new(u64::MAX));
        let body = {
            let estop = estop.clone();
            let raised_at = Arc::clone(&raised_at);
            move |t: &Tick| {
                if estop.is_raised() {
                    // The raiser wrote the sample count it saw before raising.
                    let at = raised_at.load(Ordering::Acquire);
                    assert!(t.k <= at + 1, "raised at {at}, seen at {}", t.k);
                    return Flow::Stop;
                }
                Flow::Continue
            }
        };
        let h = spawn(quiet(Duration::from_micros(200)), body).unwrap();
        while h.samples() < 100 {
            std::thread::sleep(Duration::from_millis(1));
        }
        // The sample running now is at most `samples()`.
        raised_at.store(h.samples(), Ordering::Release);
        estop.raise();
        let (timing, _) = h.join().unwrap();
        assert!(timing.samples >= 100);
    }

    /// `stop` ends the loop before its next sample; live snapshots appear.
    #[test]
    fn stop_and_live_snapshots() {
        let h = spawn(quiet(Duration::from_micros(100)), |_: &Tick| Flow::Continue).unwrap();
        let watch = h.timing_watch();
        while watch.latest().is_none() {
            std::thread::sleep(Duration::from_millis(5));
        }
        let (seq, live) = watch.latest().unwrap();
        assert!(seq >= 1);
        assert!(live.samples > 0);
        h.stop();
        let (timing, _) = h.join().unwrap();
        assert!(timing.samples >= live.samples);
    }

    /// A panicking body is an error from join, not a panic of the caller.
    #[test]
    fn panic_is_an_error() {
        let h = spawn(quiet(Duration::from_micros(100)), |t: &Tick| {
            if t.k == 3 {
                panic!("boom");
            }
            Flow::Continue
        })
        .unwrap();
        match h.join() {
            Err(RtError::Panicked(m)) => assert_eq!(m, "boom"),
            other => panic!("{:?}", other.map(|(t, _)| t)),
        }
    }

    /// A zero period cannot be paced.
    #[test]
    fn zero_period_refused() {
        let e = spawn(quiet(Duration::ZERO), |_: &Tick| Flow::Stop)
            .err()
            .unwrap();
        assert!(matches!(e, RtError::Config(_)));
    }
}
