//! What happens when the firmware fails: a panic or a fault parks the
//! output through the DAC's registers (no lock, no allocation, interrupts
//! off) and spins until the independent watchdog resets the chip; a
//! reset comes up parked (see [`crate::analog::hold_safe`]).
//!
//! `panic-halt` would stop with the DAC at its last code, the piezo
//! driven wherever the loop last put it, for as long as nobody notices.

use core::panic::PanicInfo;

use cortex_m_rt::{ExceptionFrame, exception};
use embassy_stm32::pac;
use embassy_stm32::pac::iwdg::vals::Key;

use crate::analog::hold_safe;

/// The independent watchdog's timeout, µs: about 50 ms (the LSI runs at
/// 32 kHz ± 10 %, so 45 to 55 ms). Ten times the feeding period (5 ms),
/// so a busy moment in the tasks does not reset the chip; short enough
/// that a hang leaves the piezo at a wrong voltage for at most that long.
pub const WATCHDOG_TIMEOUT_US: u32 = 50_000;

/// Parks the output and waits for the watchdog's reset. Interrupts go off
/// first so that no tick writes the DAC again. If the watchdog was not
/// started yet (a failure during start-up) it is started here with its
/// reset value, about 0.5 s; it cannot be stopped once started.
fn park_and_wait_for_reset() -> ! {
    cortex_m::interrupt::disable();
    hold_safe();
    pac::IWDG1.kr().write(|w| w.set_key(Key::START));
    loop {
        core::hint::spin_loop();
    }
}

#[panic_handler]
fn panic(_info: &PanicInfo<'_>) -> ! {
    park_and_wait_for_reset()
}

#[allow(unsafe_code)]
#[exception]
unsafe fn HardFault(_frame: &ExceptionFrame) -> ! {
    park_and_wait_for_reset()
}

/// Any interrupt without a handler of its own.
#[allow(unsafe_code)]
#[exception]
unsafe fn DefaultHandler(_irqn: i16) {
    park_and_wait_for_reset()
}
