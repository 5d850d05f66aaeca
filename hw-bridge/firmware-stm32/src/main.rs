//! piezolab's board firmware for the NUCLEO-H743ZI2: the hardware glue.
//!
//! The thesis's future work (b) asks to "implement the developed control
//! methods on an embedded system". Everything that does not touch hardware
//! (the device and lab protocols, the laws, the safety guard, the run's
//! bookkeeping) is the `piezolab-firmware` library, tested on the host;
//! this crate only connects its [`Board`] to an STM32H743ZI (a Cortex-M7
//! at 400 MHz with a double-precision FPU: core computes in f64 as on the
//! host, bit for bit):
//!
//! - clocks ([`clocks`]): 400 MHz from the ST-LINK's 8 MHz MCO (HSE
//!   bypass), USB's 48 MHz from HSI48 trimmed by the USB start-of-frame;
//! - the stage ([`analog`]): DAC1 on PA4 out, ADC1 on PA3 in, scaled by
//!   [`analog::CAPS`];
//! - the sample clock ([`sample_clock`]): TIM2's interrupt at the highest
//!   priority calls [`Board::tick`]; the board is shared with the tasks
//!   through a critical-section mutex;
//! - USB ([`usb`]): a WebUSB vendor interface for the lab (controller
//!   mode) and a CDC-ACM serial port for `hw-bridge` (DAQ mode);
//! - housekeeping and heavy work (below): [`Board::poll`] at 1 kHz in the
//!   USB executor, each [`Job`] run in thread mode, outside any critical
//!   section;
//! - safety ([`safety`]): the independent watchdog, fed only while
//!   [`Board::healthy`] holds, and panic and fault handlers that park the
//!   output and let the watchdog reset the chip.
//!
//! # Priorities
//! TIM2 (the tick) P0; embassy-time's TIM12 P1; the USB interrupt P2; the
//! USB executor, on UART4's vector, P3 (USB, `poll`, the watchdog); thread
//! mode last ([`Job::run`]). A job that takes long therefore never delays
//! a tick, USB or the watchdog; a tick delays everything by its own length.
//!
//! # A reset parks the output
//! During and after any reset (power-up, the watchdog, the reset button)
//! the DAC is off and PA4 is high-impedance: the 1 MΩ pull-down at the
//! amplifier's input holds it at 0 V, which is the safe code's voltage,
//! so the piezo sees 0 V throughout. The first thing [`main`] does, on the
//! reset clock before any other setup, is to enable the DAC at the safe
//! code ([`analog::hold_safe`]); the loop starts only when the host
//! configures a run.
#![no_std]
#![no_main]

extern crate alloc;

mod analog;
mod clocks;
mod safety;
mod sample_clock;
mod usb;

use alloc::boxed::Box;
use alloc::collections::VecDeque;
use core::sync::atomic::{AtomicBool, AtomicU32, Ordering};

use cortex_m_rt::entry;
use embassy_executor::{Executor, InterruptExecutor};
use embassy_stm32::interrupt;
use embassy_stm32::interrupt::{InterruptExt, Priority};
use embassy_stm32::peripherals::IWDG1;
use embassy_stm32::wdg::IndependentWatchdog;
use embassy_sync::blocking_mutex::raw::CriticalSectionRawMutex;
use embassy_sync::channel::Channel;
use embassy_time::Timer;
use piezolab_firmware::{Board, BoardFacts, Job};
use static_cell::StaticCell;

use sample_clock::{now_us, with_board};

/// The heap's size, bytes: the library's lab buffers (a frame in of up to
/// 64 KiB, 48 KiB of telemetry out), the experiment, the law (2.5 to
/// 18 KB at core's defaults, the QEMU figures), a run's summary. Half of
/// the 512 KiB AXI SRAM; the stack has most of the other half.
const HEAP_BYTES: usize = 256 * 1024;

/// How often the housekeeping task polls the board and may feed the
/// watchdog, ms.
const POLL_MS: u64 = 1;
/// How often the watchdog is fed (while the board is healthy), in polls.
const FEED_EVERY_POLLS: u32 = 5;
/// The longest a job may run before the firmware counts as hung, parks
/// and lets the watchdog reset it, µs. Generous: while a job runs the tick
/// still drives the loop with its guard, so only a job stuck for good
/// should end here, never a slow one.
const JOB_DEADLINE_US: u32 = 10_000_000;

/// The board's facts, as the device protocol reports them.
const FACTS: BoardFacts = BoardFacts {
    name: "board:nucleo-h743zi2",
    caps: analog::CAPS,
};

// TLSF: every alloc and free takes O(1) time inside the allocator's
// critical section (interrupts masked, the tick's too), so heap use in
// the tasks delays a tick by a bounded time (as in firmware-qemu).
#[global_allocator]
static HEAP: embedded_alloc::TlsfHeap = embedded_alloc::TlsfHeap::empty();

/// The executor of USB, `poll` and the watchdog (P3, on UART4's vector).
static USB_EXECUTOR: InterruptExecutor = InterruptExecutor::new();
/// Thread mode's executor: the jobs.
static THREAD_EXECUTOR: StaticCell<Executor> = StaticCell::new();
/// Jobs from `poll` to thread mode (capacity 2: one running, one waiting;
/// the housekeeping task keeps any further ones in order).
static JOBS: Channel<CriticalSectionRawMutex, Job, 2> = Channel::new();
/// Whether a job runs, and since when (µs since boot, the low 32 bits:
/// differences wrap correctly for 71 minutes, far past the deadline).
static JOB_RUNNING: AtomicBool = AtomicBool::new(false);
static JOB_STARTED_US: AtomicU32 = AtomicU32::new(0);

#[entry]
fn main() -> ! {
    // Before clocks, USB or the heap: the output at its safe code.
    analog::hold_safe();
    init_heap();
    enable_caches();

    let p = embassy_stm32::init(clocks::config());
    // Below the tick: embassy-time's timer (TIM12, on the vector it shares
    // with TIM8's break) and the USB executor.
    interrupt::TIM8_BRK_TIM12.set_priority(Priority::P1);
    interrupt::UART4.set_priority(Priority::P3);

    let stage = analog::BoardStage::new(p.ADC1, p.PA3, p.DAC1, p.PA4);
    let board = Board::new(Box::new(stage), FACTS);
    sample_clock::install(board, p.TIM2);

    let mut watchdog = IndependentWatchdog::new(p.IWDG1, safety::WATCHDOG_TIMEOUT_US);
    watchdog.unleash();

    let spawner = USB_EXECUTOR.start(interrupt::UART4);
    spawner.spawn(usb::run(p.USB_OTG_FS, p.PA12, p.PA11).expect("spawned once"));
    spawner.spawn(housekeeping(watchdog).expect("spawned once"));

    THREAD_EXECUTOR
        .init(Executor::new())
        .run(|spawner| spawner.spawn(jobs().expect("spawned once")))
}

/// The USB executor's vector.
#[allow(unsafe_code)]
#[interrupt]
unsafe fn UART4() {
    // SAFETY: the executor's own interrupt, started in `main` before the
    // interrupt can be pended (it is pended only by the executor itself).
    unsafe { USB_EXECUTOR.on_interrupt() }
}

/// Every [`POLL_MS`]: [`Board::poll`], its jobs to thread mode in order,
/// and the watchdog fed every [`FEED_EVERY_POLLS`] polls while the board
/// is healthy and no job has overrun [`JOB_DEADLINE_US`]. A sample clock
/// that stopped ticking, a hung job or a hung USB executor all starve the
/// watchdog, which then resets the chip (parked, see the crate doc); the
/// first two also park the board at once ([`Board::park`]).
#[embassy_executor::task]
async fn housekeeping(mut watchdog: IndependentWatchdog<'static, IWDG1>) {
    let mut backlog: VecDeque<Job> = VecDeque::new();
    let mut polls: u32 = 0;
    let mut parked = false;
    loop {
        let now = now_us();
        if let Some(job) = with_board(|b| b.poll(now)) {
            backlog.push_back(job);
        }
        while let Some(job) = backlog.pop_front() {
            if let Err(embassy_sync::channel::TrySendError::Full(job)) = JOBS.try_send(job) {
                backlog.push_front(job);
                break;
            }
        }
        polls += 1;
        if polls >= FEED_EVERY_POLLS {
            polls = 0;
            let now = now_us();
            let job_ok = !JOB_RUNNING.load(Ordering::Acquire)
                || (now as u32).wrapping_sub(JOB_STARTED_US.load(Ordering::Relaxed))
                    < JOB_DEADLINE_US;
            if parked {
                // Unhealthy once: the reset comes, whatever follows.
            } else if job_ok && with_board(|b| b.healthy(now)) {
                watchdog.pet();
            } else {
                // Park now, not when the reset comes up to 50 ms later.
                with_board(Board::park);
                parked = true;
            }
        }
        Timer::after_millis(POLL_MS).await;
    }
}

/// Thread mode: runs each job outside any critical section (the tick and
/// USB preempt it), then hands its result back to the board.
#[embassy_executor::task]
async fn jobs() {
    loop {
        let job = JOBS.receive().await;
        JOB_STARTED_US.store(now_us() as u32, Ordering::Relaxed);
        JOB_RUNNING.store(true, Ordering::Release);
        let done = job.run();
        let now = now_us();
        with_board(|b| b.complete(done, now));
        JOB_RUNNING.store(false, Ordering::Release);
    }
}

/// Gives the heap its block, [`HEAP_BYTES`] of RAM.
fn init_heap() {
    use core::mem::MaybeUninit;
    static mut MEMORY: [MaybeUninit<u8>; HEAP_BYTES] = [MaybeUninit::uninit(); HEAP_BYTES];
    #[allow(unsafe_code)]
    // SAFETY: called once, first thing in `main`, before any allocation;
    // MEMORY is used by nothing else.
    unsafe {
        HEAP.init(core::ptr::addr_of_mut!(MEMORY) as usize, HEAP_BYTES);
    }
}

/// The Cortex-M7's instruction and data caches: code runs from flash at
/// 4 wait states otherwise. Safe with the data cache on because nothing
/// here uses DMA (USB OTG FS moves packets through its FIFO registers,
/// the ADC is read by the CPU); peripherals are device memory, never
/// cached.
fn enable_caches() {
    if let Some(mut cp) = cortex_m::Peripherals::take() {
        cp.SCB.enable_icache();
        cp.SCB.enable_dcache(&mut cp.CPUID);
    }
}
