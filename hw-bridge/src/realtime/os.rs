//! What the OS is asked for on behalf of the real-time thread: SCHED_FIFO,
//! locked memory, a pre-faulted stack. Each refusal becomes ONE warning line
//! on stderr per process (a server that runs many experiments says it once)
//! and, every time, an entry in [`super::RtSetup::warnings`] for the run's
//! summary.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

use nix::errno::Errno;
use nix::sys::mman::{MlockAllFlags, mlockall};
use nix::sys::resource::{RLIM_INFINITY, Resource, UsageWho, getrlimit, getrusage, setrlimit};
use thread_priority::{
    RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    set_thread_priority_and_policy, thread_native_id,
};

/// Bytes of stack touched before the loop starts (the thread is spawned
/// with [`STACK_BYTES`]): the body's first samples take no page fault on
/// their stack, even where memory could not be locked.
pub(crate) const PREFAULT_STACK_BYTES: usize = 256 * 1024;
/// The real-time thread's stack size.
pub(crate) const STACK_BYTES: usize = 2 * 1024 * 1024;

/// Puts the calling thread under SCHED_FIFO at `priority` (1–99).
/// Err: the warning to give.
pub(crate) fn set_fifo(priority: u8) -> Result<(), String> {
    let value = ThreadPriorityValue::try_from(priority.clamp(1, 99))
        .map_err(|e| fifo_warning(&format!("priority {priority}: {e}")))?;
    set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| {
        let why = match e {
            thread_priority::Error::OS(n) => errno_name(n),
            other => other.to_string(),
        };
        fifo_warning(&why)
    })
}

fn fifo_warning(why: &str) -> String {
    format!(
        "SCHED_FIFO refused ({why}): the loop runs at normal priority; expect jitter \
         and overruns under load (allow it with CAP_SYS_NICE or an rtprio limit, e.g. \
         `ulimit -r 99` / limits.conf)"
    )
}

/// Locks the process's memory, current and future (`mlockall(MCL_CURRENT |
/// MCL_FUTURE)`), once per process; later calls return the first answer.
///
/// Only tried where the lock cannot later make allocations fail: under a
/// finite `RLIMIT_MEMLOCK` (the usual 8 MB for a user), MCL_FUTURE would
/// turn the first allocation past the limit into an out-of-memory abort. So
/// memory is locked only with CAP_IPC_LOCK (which lifts the limit) or an
/// unlimited limit, which is first asked for (allowed with
/// CAP_SYS_RESOURCE); otherwise it is not locked and the warning says so.
pub(crate) fn lock_memory() -> Result<(), String> {
    static ONCE: OnceLock<Result<(), String>> = OnceLock::new();
    ONCE.get_or_init(|| {
        let (soft, hard) =
            getrlimit(Resource::RLIMIT_MEMLOCK).map_err(|e| mlock_warning(&errno_desc(e)))?;
        if soft != RLIM_INFINITY && !has_capability(CAP_IPC_LOCK) {
            setrlimit(Resource::RLIMIT_MEMLOCK, RLIM_INFINITY, RLIM_INFINITY).map_err(|e| {
                let limit = if hard == RLIM_INFINITY {
                    format!("{} KiB", soft / 1024)
                } else {
                    format!("{} KiB (hard {} KiB)", soft / 1024, hard / 1024)
                };
                mlock_warning(&format!(
                    "RLIMIT_MEMLOCK is {limit} and raising it was refused ({})",
                    errno_desc(e)
                ))
            })?;
        }
        mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE)
            .map_err(|e| mlock_warning(&errno_desc(e)))
    })
    .clone()
}

fn mlock_warning(why: &str) -> String {
    format!(
        "mlockall refused ({why}): memory is not locked; a page fault or swap-in can \
         stall a sample by milliseconds (allow it with CAP_IPC_LOCK and an unlimited \
         memlock limit, `ulimit -l unlimited`)"
    )
}

/// CAP_IPC_LOCK's bit in the capability sets (linux/capability.h).
const CAP_IPC_LOCK: u32 = 14;

/// True when the process's effective capabilities hold `cap` (read from
/// `/proc/self/status`; false where that cannot be read).
fn has_capability(cap: u32) -> bool {
    std::fs::read_to_string("/proc/self/status").is_ok_and(|s| cap_eff_has(&s, cap))
}

fn cap_eff_has(status: &str, cap: u32) -> bool {
    status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|hex| u64::from_str_radix(hex.trim(), 16).ok())
        .is_some_and(|set| cap < 64 && set & (1 << cap) != 0)
}

/// Sets the calling thread's timer slack to 1 ns. A normal thread's
/// timers may fire up to 50 µs late by default (the kernel groups wake-ups
/// to save power); SCHED_FIFO threads have no slack, so this matters where
/// SCHED_FIFO was refused. Unprivileged; an error is ignored (the default
/// slack stays, and the jitter shows it).
pub(crate) fn no_timer_slack() {
    let _ = nix::sys::prctl::set_timerslack(1);
}

/// Prints `warning` on stderr as one line, the first time this `kind` of
/// warning is given in the process.
pub(crate) fn warn_once(kind: &AtomicBool, warning: &str) {
    if !kind.swap(true, Ordering::Relaxed) {
        eprintln!("hw-bridge: warning: {warning}");
    }
}

/// Whether the SCHED_FIFO warning was printed already.
pub(crate) static FIFO_WARNED: AtomicBool = AtomicBool::new(false);
/// Whether the mlockall warning was printed already.
pub(crate) static MLOCK_WARNED: AtomicBool = AtomicBool::new(false);

/// Touches [`PREFAULT_STACK_BYTES`] of the calling thread's stack, so that
/// those pages are mapped before the first sample.
#[inline(never)]
pub(crate) fn prefault_stack() {
    let mut buf = [0u8; PREFAULT_STACK_BYTES];
    // black_box: the compiler must assume the buffer is read, so every page
    // of it is really written.
    std::hint::black_box(&mut buf);
}

/// What the kernel counts for the calling thread, read before and after
/// the loop (never inside it): page faults and context switches
/// (`getrusage(RUSAGE_THREAD)`), time spent runnable but not running
/// (`/proc/thread-self/schedstat`), migrations, policy and priority
/// (`/proc/thread-self/sched`), the CPU it is on (`/proc/thread-self/stat`).
/// A field the kernel does not give stays 0 (or None).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct ThreadSnapshot {
    pub(crate) minflt: u64,
    pub(crate) majflt: u64,
    pub(crate) nvcsw: u64,
    pub(crate) nivcsw: u64,
    pub(crate) run_delay_ns: u64,
    pub(crate) migrations: u64,
    /// The scheduling policy (0 SCHED_OTHER, 1 SCHED_FIFO, 2 SCHED_RR).
    pub(crate) policy: Option<u32>,
    /// The kernel's prio (99 − rtprio for a real-time thread).
    pub(crate) prio: Option<u32>,
    pub(crate) cpu: Option<u32>,
    /// User + system CPU time, ns.
    pub(crate) cpu_ns: u64,
    /// The timer slack (`prctl(PR_GET_TIMERSLACK)`), ns.
    pub(crate) timer_slack_ns: Option<u64>,
}

impl ThreadSnapshot {
    /// Reads the counters for the start of a span: the files first (their
    /// reads allocate, and a first allocation can fault), `getrusage` last,
    /// so that the span counts none of the reading's own faults.
    pub(crate) fn start() -> Self {
        let mut s = Self::default();
        s.read_files();
        s.read_rusage();
        s
    }

    /// Reads the counters for the end of a span: `getrusage` first, then
    /// the files.
    pub(crate) fn end() -> Self {
        let mut s = Self::default();
        s.read_rusage();
        s.read_files();
        s
    }

    fn read_rusage(&mut self) {
        if let Ok(u) = getrusage(UsageWho::RUSAGE_THREAD) {
            let n = |v: i64| u64::try_from(v).unwrap_or(0);
            self.minflt = n(u.minor_page_faults());
            self.majflt = n(u.major_page_faults());
            self.nvcsw = n(u.voluntary_context_switches());
            self.nivcsw = n(u.involuntary_context_switches());
            let ns =
                |t: nix::sys::time::TimeVal| n(t.tv_sec()) * 1_000_000_000 + n(t.tv_usec()) * 1000;
            self.cpu_ns = ns(u.user_time()) + ns(u.system_time());
        }
    }

    fn read_files(&mut self) {
        self.timer_slack_ns = nix::sys::prctl::get_timerslack()
            .ok()
            .and_then(|v| u64::try_from(v).ok());
        if let Ok(t) = std::fs::read_to_string("/proc/thread-self/schedstat") {
            self.run_delay_ns = t
                .split_whitespace()
                .nth(1)
                .and_then(|v| v.parse().ok())
                .unwrap_or(0);
        }
        if let Ok(t) = std::fs::read_to_string("/proc/thread-self/sched") {
            self.migrations = sched_field(&t, "se.nr_migrations").unwrap_or(0);
            self.policy = sched_field(&t, "policy").and_then(|v| u32::try_from(v).ok());
            self.prio = sched_field(&t, "prio").and_then(|v| u32::try_from(v).ok());
        }
        if let Ok(t) = std::fs::read_to_string("/proc/thread-self/stat") {
            self.cpu = stat_cpu(&t);
        }
    }
}

/// A `name : value` line of `/proc/*/sched`.
fn sched_field(text: &str, name: &str) -> Option<u64> {
    text.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        (k.trim() == name).then(|| v.trim().parse().ok())?
    })
}

/// The `processor` field (39th) of `/proc/*/stat`; the command name in
/// parentheses may hold spaces, so fields count from its closing one.
fn stat_cpu(text: &str) -> Option<u32> {
    let rest = &text[text.rfind(')')? + 1..];
    rest.split_whitespace().nth(36)?.parse().ok()
}

fn errno_desc(e: Errno) -> String {
    format!("{e:?}: {}", e.desc())
}

fn errno_name(n: i32) -> String {
    errno_desc(Errno::from_raw(n))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The warnings say what was refused, why, and what it costs.
    #[test]
    fn warnings_name_the_refusal_and_the_cost() {
        let w = fifo_warning(&errno_name(libc_eperm()));
        assert!(w.starts_with("SCHED_FIFO refused (EPERM"), "{w}");
        assert!(w.contains("normal priority"), "{w}");
        assert!(w.contains("jitter"), "{w}");
        let w = mlock_warning("EPERM: Operation not permitted");
        assert!(w.starts_with("mlockall refused (EPERM"), "{w}");
        assert!(w.contains("page fault"), "{w}");
    }

    fn libc_eperm() -> i32 {
        Errno::EPERM as i32
    }

    /// CapEff is parsed as the hexadecimal set it is.
    #[test]
    fn capability_bits() {
        let status = "Name:\tx\nCapPrm:\t0000000000000000\nCapEff:\t000001fffeffffff\n";
        assert!(cap_eff_has(status, CAP_IPC_LOCK));
        assert!(!cap_eff_has(status, 24));
        assert!(!cap_eff_has("CapEff:\t0000000000000000\n", CAP_IPC_LOCK));
        assert!(!cap_eff_has("", CAP_IPC_LOCK));
    }

    /// The kernel's per-thread counters parse; this thread's are read.
    #[test]
    fn thread_snapshot_fields() {
        let sched = "x (1, #threads: 2)\n---\nse.nr_migrations                             :                    7\npolicy                                       :                    1\nprio                                         :                   19\n";
        assert_eq!(sched_field(sched, "se.nr_migrations"), Some(7));
        assert_eq!(sched_field(sched, "policy"), Some(1));
        assert_eq!(sched_field(sched, "prio"), Some(19));
        assert_eq!(sched_field(sched, "nope"), None);
        let stat = "42 (a b) S 1 42 42 0 -1 4194560 100 0 0 0 5 3 0 0 20 0 1 0 9 1000 50 \
                    18446744073709551615 1 1 0 0 0 0 0 0 0 0 0 0 17 1 0 0 0 0 0";
        assert_eq!(stat_cpu(stat), Some(1));
        let me = ThreadSnapshot::end();
        assert_eq!(me.policy, Some(0));
        assert!(me.cpu.is_some());
    }

    /// Pre-faulting a stack well within the thread's stack size completes.
    #[test]
    fn prefault_fits_the_stack() {
        std::thread::Builder::new()
            .stack_size(STACK_BYTES)
            .spawn(prefault_stack)
            .unwrap()
            .join()
            .unwrap();
    }
}
