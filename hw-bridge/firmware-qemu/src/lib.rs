//! piezolab's core on an emulated Cortex-M7: the glue the two QEMU binaries
//! share (`golden`: the determinism golden; `steps`: instructions per
//! control step of every law).
//!
//! The machine is QEMU's `mps2-an500` (a Cortex-M7 with the FPv5
//! double-precision FPU, 4 MiB of code memory at 0, 4 MiB of RAM at
//! 0x2000_0000) with semihosting: the firmware prints on the host's
//! stdout and exits with a status. The only machine-specific parts are the
//! heap, the exit, the fault handler and one timer: none of it is a real
//! board's glue.
//!
//! What it provides:
//! - a heap for core's `alloc` ([`init_heap`], [`heap_peak`]);
//! - [`golden_experiment`]: `tests/golden/experiment.toml`, built in code
//!   (core without its `text` feature parses no TOML);
//! - [`Counter`]: guest instructions, counted on QEMU's virtual clock;
//! - [`stack_paint`] / [`stack_peak`]: the stack's high-water mark;
//! - [`exit`] and a panic handler that prints and exits with failure.
#![no_std]

extern crate alloc;

use core::alloc::{GlobalAlloc, Layout};
use core::sync::atomic::{AtomicUsize, Ordering};

use alloc::string::ToString;
use cortex_m_semihosting::{debug, hprintln};
use piezolab_core::experiment::{ExperimentFile, RunConfig};
use piezolab_core::params::{Params, Value};
use piezolab_core::reference::ReferenceConfig;
use piezolab_core::stage::{HysteresisKind, Preset, StageConfig};

/// The heap's size, bytes. The golden run (untraced) and each law's
/// default run need far less ([`heap_peak`] prints what they took).
pub const HEAP_BYTES: usize = 1024 * 1024;

/// `tests/golden/experiment.toml`, field for field: the thesis's PID
/// (3.109) with KP = 0.1, KI = 0.75, KD = 1 on 4 sin(2π·10 t − π/2) + 6 µm,
/// on the full default ps1h80 chain (Prandtl-Ishlinskii hysteresis, creep,
/// 3 nm noise, seed 1), Ts = 0.5 ms for 0.5 s, steady state from 0.25 s.
///
/// Its digest under QEMU is compared with `tests/golden/digest.txt` by
/// `cargo xtask test`; a field that differed from the file would move the
/// digest, so the comparison also checks this construction.
pub fn golden_experiment() -> ExperimentFile {
    let mut controller = Params::new();
    controller.insert("kind".to_string(), Value::Str("pid".to_string()));
    controller.insert("kp".to_string(), Value::Float(0.1));
    controller.insert("ki".to_string(), Value::Float(0.75));
    controller.insert("kd".to_string(), Value::Float(1.0));
    ExperimentFile {
        run: RunConfig {
            sample_time_s: 0.0005,
            duration_s: 0.5,
            steady_state_from_s: 0.25,
        },
        stage: StageConfig {
            preset: Preset::Ps1h80,
            hysteresis: Some(HysteresisKind::PrandtlIshlinskii),
            creep: Some(true),
            noise_um: Some(0.003),
            seed: 1,
            ..StageConfig::default()
        },
        reference: ReferenceConfig::Sine {
            amplitude_um: 4.0,
            frequency_hz: 10.0,
            // -1.5707963267948966 in the file: the same f64.
            phase_rad: -core::f64::consts::FRAC_PI_2,
            offset_um: 6.0,
        },
        controller,
    }
}

/// The default experiment of the law `kind` (every key at its default:
/// the standard sine on the ps1h80 stage, 2 s at Ts = 0.5 ms), as an
/// experiment file holding only `[controller] kind = "…"` gives it.
pub fn default_experiment(kind: &str) -> ExperimentFile {
    let mut f = ExperimentFile::default();
    f.controller
        .insert("kind".to_string(), Value::Str(kind.to_string()));
    f
}

/// Ends the emulation with status 0 (`ok`) or 1.
pub fn exit(ok: bool) -> ! {
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    // Only reached without semihosting (a real board): stop here.
    loop {
        cortex_m::asm::bkpt();
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    hprintln!("firmware: panic: {}", info);
    exit(false)
}

// ---------------------------------------------------------------- the heap

/// The TLSF heap, counting what it holds and the most it ever held.
struct CountingHeap {
    heap: embedded_alloc::TlsfHeap,
    used: AtomicUsize,
    peak: AtomicUsize,
}

#[global_allocator]
static HEAP: CountingHeap = CountingHeap {
    heap: embedded_alloc::TlsfHeap::empty(),
    used: AtomicUsize::new(0),
    peak: AtomicUsize::new(0),
};

// SAFETY: every call forwards to `TlsfHeap`, a correct `GlobalAlloc`, with
// the caller's own arguments (so its contract is the caller's); the
// counters only read `layout.size()` and touch no allocated memory.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for CountingHeap {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract.
        let p = unsafe { self.heap.alloc(layout) };
        if !p.is_null() {
            let used = self.used.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            self.peak.fetch_max(used, Ordering::Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        self.used.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: the caller upholds `GlobalAlloc::dealloc`'s contract.
        unsafe { self.heap.dealloc(ptr, layout) }
    }
}

/// Gives the heap its memory, a static block of [`HEAP_BYTES`]. Call once,
/// first thing in `main`; a second call panics.
pub fn init_heap() {
    use core::mem::MaybeUninit;
    static mut MEMORY: [MaybeUninit<u8>; HEAP_BYTES] = [MaybeUninit::uninit(); HEAP_BYTES];
    static INIT: AtomicUsize = AtomicUsize::new(0);
    assert!(
        INIT.fetch_add(1, Ordering::Relaxed) == 0,
        "init_heap called twice"
    );
    // SAFETY: `MEMORY` is a static block of exactly `HEAP_BYTES` bytes that
    // nothing else names (it is local to this function), and the guard
    // above lets this run once, so the heap owns it alone for the rest of
    // the program; `init` is called before any allocation.
    #[allow(unsafe_code)]
    unsafe {
        HEAP.heap.init(&raw mut MEMORY as usize, HEAP_BYTES)
    }
}

/// Bytes the heap holds now (the sum of the live allocations' sizes).
pub fn heap_used() -> usize {
    HEAP.used.load(Ordering::Relaxed)
}

/// The most bytes the heap ever held at once (allocation sizes, without
/// the allocator's own headers and rounding).
pub fn heap_peak() -> usize {
    HEAP.peak.load(Ordering::Relaxed)
}

/// Starts a new high-water mark from what the heap holds now.
pub fn heap_reset_peak() {
    HEAP.peak.store(heap_used(), Ordering::Relaxed);
}

// -------------------------------------------------------------- the stack

const STACK_PAINT: u32 = 0x5A5A_A5A5;
/// Words below the current stack pointer left unpainted (the caller's
/// frame may still grow into them while painting).
const STACK_GUARD_WORDS: usize = 64;

// The linker script's symbols: only their addresses are taken.
#[allow(unsafe_code)]
unsafe extern "C" {
    /// cortex-m-rt: the first address past the static data (`.bss`,
    /// `.uninit`), where the stack's free space begins.
    static mut __sheap: u32;
    /// cortex-m-rt: the initial stack pointer (the top of the RAM).
    static _stack_start: u32;
    /// cortex-m-rt: the start of the image (the vector table, in flash).
    static __vector_table: u32;
    /// cortex-m-rt: where `.data`'s initial values are stored in flash.
    static __sidata: u32;
    /// cortex-m-rt: `.data` in RAM (the first static of the RAM).
    static __sdata: u32;
    /// cortex-m-rt: the end of `.data` in RAM.
    static __edata: u32;
}

/// What the image takes, bytes, from the linker's symbols.
#[derive(Clone, Copy, Debug)]
pub struct Sizes {
    /// Flash: vector table, code, constants and `.data`'s initial values.
    pub flash: usize,
    /// RAM for statics (`.data`, `.bss`, `.uninit`), the heap's block included.
    pub ram_static: usize,
    /// The heap's block, part of `ram_static`.
    pub heap_block: usize,
}

/// The image's [`Sizes`].
pub fn sizes() -> Sizes {
    let start = (&raw const __vector_table) as usize;
    let data = (&raw const __edata) as usize - (&raw const __sdata) as usize;
    let flash_end = (&raw const __sidata) as usize + data;
    Sizes {
        flash: flash_end - start,
        ram_static: (&raw const __sheap) as usize - (&raw const __sdata) as usize,
        heap_block: HEAP_BYTES,
    }
}

/// Prints the image's [`Sizes`] as `key: value` lines.
pub fn print_image_size() {
    let s = sizes();
    hprintln!("flash_bytes: {}", s.flash);
    hprintln!(
        "ram_static_bytes: {} (of which the heap's block {})",
        s.ram_static,
        s.heap_block
    );
}

/// Fills the free stack space (between the end of the static data and a
/// guard below the current stack pointer) with a pattern, for
/// [`stack_peak`]. Call once, early in `main`, before deep calls.
pub fn stack_paint() {
    let sp = cortex_m::register::msp::read() as usize;
    let bottom = (&raw const __sheap) as usize;
    let end = sp - STACK_GUARD_WORDS * 4;
    let mut p = bottom;
    while p < end {
        // SAFETY: [bottom, end) lies between the last static (`__sheap`
        // is past `.bss` and `.uninit`, the heap's block included) and the
        // live stack (every frame is above `sp`, and `end` is a guard
        // below it); no interrupt is enabled, so nothing else uses this
        // memory while it is painted. Word-aligned: `__sheap` is aligned
        // by cortex-m-rt's link.x, the stack pointer by the ABI.
        #[allow(unsafe_code)]
        unsafe {
            core::ptr::write_volatile(p as *mut u32, STACK_PAINT)
        };
        p += 4;
    }
}

/// The deepest the stack has been since [`stack_paint`], bytes from its
/// top (the first word from the bottom whose paint was overwritten).
pub fn stack_peak() -> usize {
    let top = (&raw const _stack_start) as usize;
    let mut p = (&raw const __sheap) as usize;
    while p < top {
        // SAFETY: [__sheap, _stack_start) is RAM (link.x) and word-aligned;
        // reading it races with nothing (no interrupt is enabled).
        #[allow(unsafe_code)]
        let w = unsafe { core::ptr::read_volatile(p as *const u32) };
        if w != STACK_PAINT {
            break;
        }
        p += 4;
    }
    top - p
}

// --------------------------------------------------- counting instructions

/// The CMSDK APB timer 0 of the MPS2 boards: `CTRL`, `VALUE`, `RELOAD`.
const TIMER0: usize = 0x4000_0000;
const TIMER_CTRL: usize = TIMER0;
const TIMER_VALUE: usize = TIMER0 + 0x4;
const TIMER_RELOAD: usize = TIMER0 + 0x8;

/// Guest instructions, counted on QEMU's virtual clock.
///
/// QEMU does not model the Cortex-M7's cycles. With `-icount shift=N` it
/// advances its virtual clock by exactly 2^N ns per guest instruction, and
/// the MPS2 board's CMSDK timer counts that clock at 25 MHz: the timer
/// counts instructions (1.6 ticks each at N = 6). [`Counter::calibrate`]
/// measures the ratio on a loop of a known instruction count instead of
/// trusting N; without `-icount` the timer follows the host's clock and the
/// calibration says so.
#[derive(Clone, Copy, Debug)]
pub struct Counter {
    /// Timer ticks per guest instruction, measured.
    pub ticks_per_insn: f64,
    /// Ticks of two back-to-back [`Counter::now`] reads (their own cost).
    pub read_ticks: u32,
}

impl Counter {
    /// Starts timer 0 free-running from 2^32 − 1 down, then calibrates.
    pub fn start() -> Self {
        // SAFETY: TIMER0 is the CMSDK APB timer of the mps2-an500 board
        // (QEMU maps it at 0x4000_0000); these are its 32-bit registers,
        // nothing else in the program uses timer 0, and its interrupt stays
        // disabled (CTRL bit 3 clear).
        #[allow(unsafe_code)]
        unsafe {
            core::ptr::write_volatile(TIMER_CTRL as *mut u32, 0);
            core::ptr::write_volatile(TIMER_RELOAD as *mut u32, u32::MAX);
            core::ptr::write_volatile(TIMER_VALUE as *mut u32, u32::MAX);
            core::ptr::write_volatile(TIMER_CTRL as *mut u32, 1);
        }
        let mut c = Self {
            ticks_per_insn: 1.0,
            read_ticks: 0,
        };
        c.calibrate();
        c
    }

    /// The timer's count of ticks since [`Counter::start`] (it wraps after
    /// 2^32 ticks: take differences with `wrapping_sub`).
    #[inline(always)]
    pub fn now() -> u32 {
        // SAFETY: as in `start`: a 32-bit read of the timer's VALUE register.
        #[allow(unsafe_code)]
        let v = unsafe { core::ptr::read_volatile(TIMER_VALUE as *const u32) };
        !v
    }

    /// Runs `n` iterations of a two-instruction loop (`subs`, `bne`: 2n
    /// instructions), returning the ticks it took.
    #[inline(never)]
    pub fn known_loop(n: u32) -> u32 {
        let t0 = Self::now();
        // SAFETY: register-only arithmetic and a backward branch; no
        // memory, no stack, the register is declared clobbered.
        #[allow(unsafe_code)]
        unsafe {
            core::arch::asm!(
                "2:",
                "subs {n}, {n}, #1",
                "bne 2b",
                n = inout(reg) n => _,
                options(nomem, nostack),
            );
        }
        Self::now().wrapping_sub(t0)
    }

    /// Measures [`Counter::ticks_per_insn`] on [`Counter::known_loop`]:
    /// the ticks of 2·10^6 instructions beyond those of 10^3 iterations
    /// (which cancels the loop's entry and the reads), and the cost of a
    /// read pair.
    pub fn calibrate(&mut self) {
        let small = Self::known_loop(1_000);
        let big = Self::known_loop(1_001_000);
        self.ticks_per_insn = f64::from(big.wrapping_sub(small)) / 2.0e6;
        let t0 = Self::now();
        let t1 = Self::now();
        self.read_ticks = t1.wrapping_sub(t0);
    }

    /// True when the calibration shows an instruction-counting clock: a
    /// ratio within 0.1 % of an `-icount` ratio 2^N · 25 MHz / 1 GHz.
    pub fn counts_instructions(&self) -> bool {
        (0..=12).any(|n| {
            let want = f64::from(1u32 << n) * 0.025;
            let r = self.ticks_per_insn / want - 1.0;
            -1e-3 < r && r < 1e-3
        })
    }

    /// `ticks` as instructions.
    pub fn insns(&self, ticks: u64) -> f64 {
        ticks as f64 / self.ticks_per_insn
    }
}

/// What QEMU's Cortex-M7 makes of the DWT cycle counter: `(implemented,
/// cycles counted over 2·10^6 instructions)`. Both false/0 when QEMU does
/// not model it (its DWT reads as zero).
pub fn probe_dwt(core: &mut cortex_m::Peripherals) -> (bool, u32) {
    core.DCB.enable_trace();
    let has = cortex_m::peripheral::DWT::has_cycle_counter();
    core.DWT.enable_cycle_counter();
    let c0 = cortex_m::peripheral::DWT::cycle_count();
    Counter::known_loop(1_000_000);
    let c1 = cortex_m::peripheral::DWT::cycle_count();
    (has, c1.wrapping_sub(c0))
}

/// A fault ends the emulation with failure, naming where it happened,
/// instead of spinning until the caller's timeout.
#[cortex_m_rt::exception]
#[allow(unsafe_code)]
unsafe fn HardFault(frame: &cortex_m_rt::ExceptionFrame) -> ! {
    hprintln!("firmware: hard fault at pc {:#010x}", frame.pc());
    exit(false)
}
