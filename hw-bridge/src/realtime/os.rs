//! What the OS is asked for on behalf of the real-time thread: SCHED_FIFO,
//! locked memory, a pre-faulted stack. Each refusal becomes ONE warning line
//! on stderr per process (a server that runs many experiments says it once)
//! and, every time, an entry in [`super::RtSetup::warnings`] for the run's
//! summary.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

use nix::errno::Errno;
use nix::sys::mman::{MlockAllFlags, mlockall};
use nix::sys::resource::{RLIM_INFINITY, Resource, getrlimit, setrlimit};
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
