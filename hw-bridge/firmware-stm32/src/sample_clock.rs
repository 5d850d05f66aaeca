//! The sample clock: TIM2's update interrupt, at the highest priority,
//! calls [`Board::tick`] every [`Board::tick_period_ns`]; and the one place
//! the [`Board`] lives, shared between that interrupt and the tasks.
//!
//! The board sits in a `critical_section::Mutex<RefCell<…>>`: every access
//! masks interrupts (cortex-m's single-core critical section), so the tick
//! can never find it borrowed. The cost is that each access delays the
//! next tick by its own length, so every section holds one short call into
//! [`Board`] (a USB packet's bytes, a poll) and never a [`Job`]'s run.
//!
//! [`Job`]: piezolab_firmware::Job

use core::cell::RefCell;

use critical_section::Mutex;
use embassy_stm32::Peri;
use embassy_stm32::interrupt;
use embassy_stm32::interrupt::{InterruptExt, Priority};
use embassy_stm32::pac;
use embassy_stm32::peripherals::TIM2;
use embassy_stm32::timer::low_level::{RoundTo, Timer};
use piezolab_firmware::Board;

/// The board, once [`install`] has run.
static BOARD: Mutex<RefCell<Option<Board>>> = Mutex::new(RefCell::new(None));
/// TIM2, once [`install`] has run.
static CLOCK: Mutex<RefCell<Option<SampleClock>>> = Mutex::new(RefCell::new(None));

/// Microseconds since boot: embassy-time's 1 MHz count (its driver runs on
/// TIM12), read lock-free, valid in any interrupt.
pub fn now_us() -> u64 {
    embassy_time::Instant::now().as_micros()
}

/// TIM2 (32 bit, counting the 200 MHz APB1 timer clock) and the period it
/// runs at.
struct SampleClock {
    timer: Timer<'static, TIM2>,
    /// The period programmed, ns; 0 while stopped.
    period_ns: u32,
}

impl SampleClock {
    /// Reprograms the timer if the board wants another period (0: stop).
    fn follow(&mut self, period_ns: u32) {
        if period_ns == self.period_ns {
            return;
        }
        if period_ns == 0 {
            self.timer.enable_update_interrupt(false);
            self.timer.stop();
            self.period_ns = 0;
            return;
        }
        // Not clamped to CAPS.min_ts_ns: a run's Ts is what its law was
        // designed for, and running it at another would silently change
        // the loop. A clock too fast for the tick starves the tasks, the
        // watchdog goes unfed and the reset parks the output.
        let f = u64::from(self.timer.get_clock_frequency().0);
        // 5 ns a clock at 200 MHz: a 32-bit period reaches 21 s.
        let clocks = (u64::from(period_ns) * f).div_ceil(1_000_000_000);
        // Rounded up, as `clocks`: a period never shorter than asked.
        // ARR is preloaded: while running, the new period starts at the
        // next update, so no period is ever cut short or runs to 2^32.
        self.timer.set_period_clocks(clocks, RoundTo::Slower);
        if self.period_ns == 0 {
            self.timer.generate_update_event();
            self.timer.reset();
            self.timer.clear_update_interrupt();
            self.timer.enable_update_interrupt(true);
            self.timer.start();
        }
        self.period_ns = period_ns;
    }
}

/// Installs the board and TIM2 (stopped) and enables TIM2's interrupt at
/// the highest priority, P0: every other interrupt in use runs at P1 or
/// below, so a tick waits only for a critical section, never for code.
pub fn install(board: Board, tim: Peri<'static, TIM2>) {
    let timer = Timer::new(tim);
    timer.set_autoreload_preload(true);
    critical_section::with(|cs| {
        let mut clock = SampleClock {
            timer,
            period_ns: 0,
        };
        clock.follow(board.tick_period_ns());
        BOARD.borrow_ref_mut(cs).replace(board);
        CLOCK.borrow_ref_mut(cs).replace(clock);
    });
    interrupt::TIM2.set_priority(Priority::P0);
    #[allow(unsafe_code)]
    // SAFETY: TIM2's handler below touches only the statics of this module,
    // through critical sections; nothing else masks TIM2 by priority tricks.
    unsafe {
        interrupt::TIM2.enable();
    }
}

/// Runs `f` on the board inside one critical section, then follows the
/// period the board now wants (the contract: re-read it after every call).
/// Keep `f` short: one call into the board.
///
/// # Panics
/// Before [`install`] (the tasks start after it).
pub fn with_board<R>(f: impl FnOnce(&mut Board) -> R) -> R {
    critical_section::with(|cs| {
        let mut slot = BOARD.borrow_ref_mut(cs);
        let board = slot
            .as_mut()
            .expect("the board is installed before any task runs");
        let r = f(board);
        let period = board.tick_period_ns();
        if let Some(clock) = CLOCK.borrow_ref_mut(cs).as_mut() {
            clock.follow(period);
        }
        r
    })
}

/// The tick: one sample of the board, bounded, no allocation (the board's
/// contract), plus clearing the flag.
#[interrupt]
fn TIM2() {
    let now = now_us();
    critical_section::with(|cs| {
        // UIF is write-0-to-clear: the read-modify-write rewrites the
        // other flags as 1, which leaves them alone.
        pac::TIM2.sr().modify(|w| w.set_uif(false));
        if let Some(board) = BOARD.borrow_ref_mut(cs).as_mut() {
            board.tick(now);
        }
    });
}
