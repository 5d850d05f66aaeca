//! Instructions per control step of every law of core's registry, on the
//! emulated Cortex-M7 (hardware f64), counted on QEMU's `-icount` clock
//! ([`fw::Counter`]).
//!
//! For each law of `control::LAWS`, its default experiment (the standard
//! sine on the ps1h80 stage, 2 s at Ts = 0.5 ms: 4000 samples) runs in a
//! `runner::ClosedLoop` whose simulated stage sits inside a timing wrapper
//! ([`Timed`]). Per sample it counts:
//! - `law`: from the end of `Stage::read` to the start of `Stage::write`:
//!   the guard's check of y_k, the law's `step` and the guard's clamp and
//!   slew limit: the computation between an ADC reading and the DAC update
//!   on a board;
//! - `loop`: the whole `ClosedLoop::step` less the time inside the
//!   simulated stage: `law` plus the preview's next reference value, the
//!   guard's commit and the row: what a board's sample interrupt computes
//!   (its ADC and DAC transfers are not in it);
//! - `stage`: the simulated stage's `read` and `write` (the ps1h80 model:
//!   hysteresis, creep, noise), which a board does not run.
//!
//! It prints one line a law, each run's digest (which `cargo xtask test`
//! may compare with the native runs), the heap each law took, and exits
//! with status 0 (1 if a default experiment is refused or trips).
#![no_std]
#![no_main]

extern crate alloc;

use alloc::boxed::Box;
use alloc::string::ToString;
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m_rt::entry;
use cortex_m_semihosting::hprintln;
use fw::Counter;
use piezolab_core::control::LAWS;
use piezolab_core::error::ConfigError;
use piezolab_core::experiment::Experiment;
use piezolab_core::params::Value;
use piezolab_core::runner::{ClosedLoop, Digest, Sink};
use piezolab_core::stage::{Stage, StageError, StageInfo};
use piezolab_firmware_qemu as fw;

/// Ticks spent inside the simulated stage so far (wrapping).
static STAGE_TICKS: AtomicU32 = AtomicU32::new(0);
/// Ticks of the last sample's law window (read end to write start).
static LAW_TICKS: AtomicU32 = AtomicU32::new(0);

/// A stage that forwards to the simulated one and counts time around it.
struct Timed {
    inner: Box<dyn Stage>,
    read_end: u32,
    read_ticks: u32,
}

impl Stage for Timed {
    fn info(&self) -> StageInfo {
        self.inner.info()
    }

    fn read(&mut self) -> Result<f64, StageError> {
        let t0 = Counter::now();
        let r = self.inner.read();
        let t1 = Counter::now();
        // Two stores inside the law window: the measurement's own cost.
        self.read_ticks = t1.wrapping_sub(t0);
        self.read_end = t1;
        r
    }

    fn write(&mut self, u_v: f64) -> Result<(), StageError> {
        let t2 = Counter::now();
        let r = self.inner.write(u_v);
        let t3 = Counter::now();
        LAW_TICKS.store(t2.wrapping_sub(self.read_end), Ordering::Relaxed);
        let stage = self.read_ticks.wrapping_add(t3.wrapping_sub(t2));
        STAGE_TICKS.store(
            STAGE_TICKS.load(Ordering::Relaxed).wrapping_add(stage),
            Ordering::Relaxed,
        );
        r
    }

    fn park(&mut self) -> Result<(), StageError> {
        self.inner.park()
    }
}

/// Per-sample figures of one law's run, in timer ticks.
#[derive(Default)]
struct Stats {
    samples: u64,
    law_sum: u64,
    law_max: u32,
    loop_sum: u64,
    loop_max: u32,
    stage_sum: u64,
}

/// What one run gave.
struct Measured {
    stats: Stats,
    digest: Digest,
    /// The most heap the run took (experiment, stage, law, loop), bytes.
    heap: usize,
    /// The stack's depth while stepping (from its top, `main` included), bytes.
    stack: usize,
    /// Ran every sample, untripped.
    ok: bool,
}

/// The default run of the law `kind`, with `memory` (the fractional laws'
/// N) if given, on the timed simulated stage.
fn measure(kind: &str, memory: Option<i64>) -> Result<Measured, ConfigError> {
    fw::heap_reset_peak();
    let before = fw::heap_used();
    let mut file = fw::default_experiment(kind);
    if let Some(n) = memory {
        file.controller.insert("memory".to_string(), Value::Int(n));
    }
    let exp = Experiment::new(file)?;
    let inner = exp.sim_stage();
    let timed = Timed {
        inner,
        read_end: 0,
        read_ticks: 0,
    };
    let mut cl = ClosedLoop::new(&exp, Box::new(timed))?;
    fw::stack_paint();
    let mut digest = Digest::new();
    let mut st = Stats::default();
    loop {
        let s0 = STAGE_TICKS.load(Ordering::Relaxed);
        let t0 = Counter::now();
        let row = cl.step();
        let t1 = Counter::now();
        let Some(row) = row else { break };
        let stage = STAGE_TICKS.load(Ordering::Relaxed).wrapping_sub(s0);
        let step = t1.wrapping_sub(t0).wrapping_sub(stage);
        let law = LAW_TICKS.load(Ordering::Relaxed);
        digest.push(&row);
        st.samples += 1;
        st.law_sum += u64::from(law);
        st.law_max = st.law_max.max(law);
        st.loop_sum += u64::from(step);
        st.loop_max = st.loop_max.max(step);
        st.stage_sum += u64::from(stage);
    }
    Ok(Measured {
        stats: st,
        digest,
        heap: fw::heap_peak() - before,
        stack: fw::stack_peak(),
        ok: cl.trip_info().is_none() && cl.run_rows() == exp.samples(),
    })
}

/// The runs measured: every law of the registry at its defaults, then the
/// two fractional laws with the memory N that keeps their default 50 ms
/// (N = 100 at 2 kHz) at 20 kHz and at 100 kHz: their cost grows with N.
fn runs() -> impl Iterator<Item = (&'static str, Option<i64>)> {
    LAWS.iter().map(|l| (l.kind, None)).chain([
        ("fopid", Some(1000)),
        ("fopid", Some(5000)),
        ("dfismc", Some(1000)),
        ("dfismc", Some(5000)),
    ])
}

#[entry]
fn main() -> ! {
    fw::init_heap();
    let mut core = match cortex_m::Peripherals::take() {
        Some(p) => p,
        None => fw::exit(false),
    };
    let (dwt_has, dwt_cycles) = fw::probe_dwt(&mut core);
    let c = Counter::start();
    hprintln!(
        "dwt: CTRL says the cycle counter is {}; CYCCNT counted {} over 2000000 instructions{}",
        if dwt_has { "present" } else { "absent" },
        dwt_cycles,
        if dwt_cycles == 0 {
            " (QEMU does not model it)"
        } else {
            ""
        }
    );
    hprintln!(
        "calibration: {:.4} timer ticks per instruction ({}), a timer read pair {} ticks",
        c.ticks_per_insn,
        if c.counts_instructions() {
            "QEMU -icount: the counts below are guest instructions"
        } else {
            "NOT an -icount ratio: the counts below follow the host's clock and mean nothing"
        },
        c.read_ticks
    );
    hprintln!(
        "instructions per sample, default experiment of each law (4000 samples; 480 MHz, 1 instruction a cycle assumed for kHz)"
    );
    hprintln!(
        "{:<12} {:>9} {:>8} {:>9} {:>8} {:>10} {:>8} {:>7} {:>7}  digest",
        "law",
        "law_mean",
        "law_max",
        "loop_mean",
        "loop_max",
        "stage_mean",
        "max_kHz",
        "heap_B",
        "stack_B"
    );
    let mut all_ok = c.counts_instructions();
    let mut count = 0;
    for (kind, memory) in runs() {
        count += 1;
        let name = match memory {
            Some(n) => alloc::format!("{kind} N={n}"),
            None => kind.to_string(),
        };
        match measure(kind, memory) {
            Ok(m) => {
                let st = &m.stats;
                let n = st.samples.max(1) as f64;
                let loop_max = c.insns(u64::from(st.loop_max));
                hprintln!(
                    "{:<12} {:>9.1} {:>8.0} {:>9.1} {:>8.0} {:>10.1} {:>8.1} {:>7} {:>7}  {}{}",
                    name,
                    c.insns(st.law_sum) / n,
                    c.insns(u64::from(st.law_max)),
                    c.insns(st.loop_sum) / n,
                    loop_max,
                    c.insns(st.stage_sum) / n,
                    480.0e3 / loop_max,
                    m.heap,
                    m.stack,
                    m.digest.hex(),
                    if m.ok {
                        ""
                    } else {
                        "  (tripped or stopped early)"
                    }
                );
                all_ok &= m.ok;
            }
            Err(e) => {
                hprintln!("{:<12} refused: {}", name, e);
                all_ok = false;
            }
        }
    }
    hprintln!("runs: {}", count);
    fw::print_image_size();
    fw::exit(all_ok)
}
