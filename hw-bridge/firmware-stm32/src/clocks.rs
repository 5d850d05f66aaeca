//! The clock tree: 400 MHz from the ST-LINK's 8 MHz, USB from HSI48.
//!
//! - HSE in bypass mode: the Nucleo feeds PH0 with the 8 MHz MCO of its
//!   ST-LINK (no crystal is fitted), a full-swing square wave.
//! - PLL1: 8 MHz / 2 = 4 MHz × 200 = 800 MHz VCO; P / 2 = 400 MHz for
//!   the core, Q / 8 = 100 MHz for SPI (the upgrade's external
//!   converters). 400 MHz, not 480: voltage scale 1 serves it on every
//!   silicon revision (480 MHz needs scale 0 and revision V), and the
//!   sample clock's headroom does not need the last 20 %.
//! - AHB 200 MHz, the four APBs 100 MHz each; the APB timers (TIM2 of the
//!   sample clock, TIM12 of embassy-time) count at 200 MHz.
//! - PLL2: 4 MHz × 100 = 400 MHz VCO; P / 16 = 25 MHz for the ADC's
//!   kernel clock (under the 36 MHz of revision Y at 16 bits; revision V
//!   halves it inside).
//! - USB OTG FS: 48 MHz from HSI48, trimmed to the host's start-of-frame
//!   by the clock recovery system (CRS), so no PLL needs to hit 48 MHz.

use embassy_stm32::Config;
use embassy_stm32::rcc::{
    AHBPrescaler, APBPrescaler, Hse, HseMode, Hsi48Config, Pll, PllDiv, PllMul, PllPreDiv,
    PllSource, Sysclk, VoltageScale, mux,
};
use embassy_stm32::time::Hertz;

/// embassy-stm32's configuration for the clocks above.
pub fn config() -> Config {
    let mut config = Config::default();
    let rcc = &mut config.rcc;
    rcc.hse = Some(Hse {
        freq: Hertz::mhz(8),
        mode: HseMode::Bypass,
    });
    rcc.hsi48 = Some(Hsi48Config {
        sync_from_usb: true,
    });
    rcc.pll1 = Some(Pll {
        source: PllSource::HSE,
        prediv: PllPreDiv::DIV2,
        mul: PllMul::MUL200,
        fracn: None,
        divp: Some(PllDiv::DIV2),
        divq: Some(PllDiv::DIV8),
        divr: None,
    });
    rcc.pll2 = Some(Pll {
        source: PllSource::HSE,
        prediv: PllPreDiv::DIV2,
        mul: PllMul::MUL100,
        fracn: None,
        divp: Some(PllDiv::DIV16),
        divq: None,
        divr: None,
    });
    rcc.sys = Sysclk::PLL1_P;
    rcc.d1c_pre = AHBPrescaler::DIV1;
    rcc.ahb_pre = AHBPrescaler::DIV2;
    rcc.apb1_pre = APBPrescaler::DIV2;
    rcc.apb2_pre = APBPrescaler::DIV2;
    rcc.apb3_pre = APBPrescaler::DIV2;
    rcc.apb4_pre = APBPrescaler::DIV2;
    rcc.voltage_scale = VoltageScale::Scale1;
    rcc.mux.usbsel = mux::Usbsel::HSI48;
    rcc.mux.adcsel = mux::Adcsel::PLL2_P;
    config
}
