//! The determinism golden on the emulated Cortex-M7: builds
//! `tests/golden/experiment.toml` in code, runs it untraced with
//! `runner::run_untraced`, prints `digest: <16 hex digits>` and exits with
//! status 0 (1 if the experiment is refused or the run trips).
//! `cargo xtask test` compares the digest with `tests/golden/digest.txt`.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use cortex_m_semihosting::hprintln;
use piezolab_core::experiment::Experiment;
use piezolab_core::runner;
use piezolab_firmware_qemu as fw;

#[entry]
fn main() -> ! {
    fw::init_heap();
    fw::stack_paint();
    let exp = match Experiment::new(fw::golden_experiment()) {
        Ok(e) => e,
        Err(e) => {
            hprintln!("firmware: the golden experiment is refused: {}", e);
            fw::exit(false)
        }
    };
    let out = match runner::run_untraced(&exp) {
        Ok(o) => o,
        Err(e) => {
            hprintln!("firmware: {}", e);
            fw::exit(false)
        }
    };
    let s = &out.summary;
    hprintln!("controller: {}", s.controller);
    hprintln!("samples: {}", s.samples);
    hprintln!("rmste_um: {}", s.metrics.rmste_um);
    hprintln!("digest: {}", s.digest);
    fw::print_image_size();
    hprintln!("heap_peak_bytes: {}", fw::heap_peak());
    hprintln!("stack_peak_bytes: {}", fw::stack_peak());
    let ok = s.trips.is_empty() && s.samples == exp.samples();
    if !ok {
        hprintln!("firmware: the run stopped early: {:?}", s.warnings);
    }
    fw::exit(ok)
}
