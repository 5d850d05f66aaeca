//! The analog front end: DAC1 channel 1 on PA4 out, ADC1 on PA3 in, as a
//! core [`Stage`].
//!
//! These are the NUCLEO-H743ZI2's on-chip converters, enough to close the
//! loop on a bench: a 12-bit DAC (4096 codes over 150 V at the piezo,
//! 37 mV a code, about 17 nm at the PS1H80's 0.4646 µm/V) and a 16-bit SAR
//! ADC (1.5 nm a code over 100 µm, its noise well above that). The
//! upgrade is a 16-bit SPI DAC and ADC beside the MCU, as on the
//! Stabilizer board; only this module would change.
//!
//! The chain the [`CAPS`] constant describes:
//! - Out: DAC1_OUT1 (PA4), 0 to VREF+ = 3.3 V (VREF+ is VDDA on the
//!   Nucleo), into the amplifier's input stage: a non-inverting op-amp
//!   with a gain of 10 / 3.3 (0 to 10 V), then the piezo amplifier's gain
//!   of 15 (0 to 150 V), as the thesis's PH301. A 1 MΩ pull-down to GND at
//!   the op-amp input holds 0 V whenever PA4 floats (see [`hold_safe`]).
//! - In: the sensor conditioner's 0 to 10 V output (10 µm/V, as the
//!   SAB101 of the thesis: 0 to 100 µm, its zero trimmed so that the
//!   stage's travel lies inside) over a divider of ratio 0.33 (6.7 kΩ over
//!   3.3 kΩ, 100 nF at the pin for the sampling capacitor) into ADC1_INP15
//!   (PA3, Arduino A0).

use embassy_stm32::Peri;
use embassy_stm32::adc::{Adc, AdcConfig, Resolution, SampleTime};
use embassy_stm32::pac;
use embassy_stm32::pac::dac::vals::Mode;
use embassy_stm32::peripherals::{ADC1, DAC1, PA3, PA4};
use piezolab_core::protocol::device::{Caps, Encoding};
use piezolab_core::stage::{Stage, StageError, StageInfo, StageLimits, StageTiming};

/// The piezo voltage at DAC full scale (VREF+), V: 3.3 V × (10 / 3.3) × 15.
const AMP_FULL_SCALE_V: f64 = 150.0;
/// The position at ADC full scale (VREF+), µm: 3.3 V / 0.33 × 10 µm/V.
const SENSOR_FULL_SCALE_UM: f64 = 100.0;

/// The converters as core's device protocol reports them. Both scales are
/// `VREF+ / 2^bits` a code (the reference manual's transfer functions),
/// exact binary fractions.
pub const CAPS: Caps = Caps {
    dac_bits: 12,
    // 150 / 4096 = 0.036 621 093 75 V a code.
    dac_v_per_code: AMP_FULL_SCALE_V / 4096.0,
    dac_offset_v: 0.0,
    adc_bits: 16,
    // 100 / 65536 ≈ 1.53 nm a code.
    adc_um_per_code: SENSOR_FULL_SCALE_UM / 65536.0,
    adc_offset_um: 0.0,
    // 20 kHz at most. A tick costs one conversion (about 1 to 2 µs, see
    // `BoardStage::read`) plus the law: core's laws take 380 to 2,200
    // instructions a sample at their defaults (the QEMU `steps` table),
    // under 6 µs at 400 MHz, which leaves most of each 50 µs to USB and
    // thread mode. The same bound as `emulate-stage --realtime`.
    min_ts_ns: 50_000,
    // The converters' own codes (5 bytes a value instead of 9).
    encoding: Encoding::Codes,
};

/// The DAC code a parked stage holds: 0 V at the piezo, no field across
/// the ceramic. Also what the panic and fault handlers write.
pub const DAC_SAFE_CODE: u16 = 0;
/// The output [`DAC_SAFE_CODE`] stands for, V.
const U_SAFE_V: f64 = CAPS.dac_offset_v + DAC_SAFE_CODE as f64 * CAPS.dac_v_per_code;
/// The ADC's sampling time: 16.5 cycles of its 25 MHz kernel clock
/// (12.5 MHz inside rev. V silicon) charges the sampling capacitor from the
/// pin's 100 nF; with the 16-bit conversion the whole read stays
/// under 2 µs.
const ADC_SAMPLE_TIME: SampleTime = SampleTime::CYCLES16_5;

/// Drives DAC1 channel 1 to [`DAC_SAFE_CODE`] now, with no driver, lock or
/// clock setup: register writes only, valid from reset (HSI clock, PA4 in
/// its reset analog mode) and from a panic or fault handler.
///
/// After any reset the DAC is off and PA4 floats (high impedance) until
/// this runs; the 1 MΩ pull-down at the amplifier's input holds it at
/// 0 V meanwhile, the same as the safe code, so a reset parks the output.
pub fn hold_safe() {
    pac::RCC.apb1lenr().modify(|w| w.set_dac12en(true));
    // Read back: the clock is on before the first DAC access.
    let _ = pac::RCC.apb1lenr().read();
    let dac = pac::DAC1;
    if !dac.cr().read().en(0) {
        // The mode can change only while the channel is off. Buffer off:
        // the output reaches 0 V (the buffer stops about 0.2 V short of
        // the rails), at an output impedance of about 15 kΩ that the
        // op-amp input and the 1 MΩ pull-down load by 1.5 %, a gain
        // error the loop and the identification absorb.
        dac.mcr().modify(|w| w.set_mode(0, Mode::NORMAL_EXT_BUFDIS));
    }
    dac.dhr12r(0).write(|w| w.set_dhr(DAC_SAFE_CODE));
    dac.cr().modify(|w| w.set_en(0, true));
}

/// Writes `code` (12 bits) to DAC1 channel 1; it reaches PA4 one APB1
/// clock later (no trigger) and holds until the next write.
fn dac_write(code: u16) {
    pac::DAC1.dhr12r(0).write(|w| w.set_dhr(code));
}

/// The board's stage: u out through DAC1 (PA4), y in through ADC1 (PA3).
pub struct BoardStage {
    adc: Adc<'static, ADC1>,
    pin: Peri<'static, PA3>,
    // Owned so that no other driver takes the DAC or its pin; the DAC
    // itself is written through its registers (`dac_write`), the path the
    // panic handler also takes. embassy's DAC driver would reset the
    // peripheral on creation, dropping the output that `hold_safe` holds.
    _dac: Peri<'static, DAC1>,
    _dac_pin: Peri<'static, PA4>,
}

impl BoardStage {
    /// Takes the converters, calibrates the ADC (16 bit, single-ended,
    /// software-triggered single conversions) and holds the safe code.
    pub fn new(
        adc: Peri<'static, ADC1>,
        pin: Peri<'static, PA3>,
        dac: Peri<'static, DAC1>,
        dac_pin: Peri<'static, PA4>,
    ) -> Self {
        let adc = Adc::new_with_config(
            adc,
            AdcConfig {
                resolution: Some(Resolution::BITS16),
                ..AdcConfig::default()
            },
        );
        hold_safe();
        BoardStage {
            adc,
            pin,
            _dac: dac,
            _dac_pin: dac_pin,
        }
    }
}

impl Stage for BoardStage {
    /// The limits controller mode's guard enforces on the board: those of
    /// the stage the thesis measured and this board is wired to, the
    /// PS1H80-030U behind a PH301 (core's preset constants, the simulated
    /// stage's own): its output range, its amplifier's slew limit
    /// (0.3 A into about 2 µF) and its travel with a 10 % margin, each
    /// inside what the converters can say (the travel one code inside the
    /// ADC's ends, so that a saturated converter, a sensor unplugged,
    /// reads outside and trips). DAQ mode takes its limits from the host's
    /// `Configure` instead.
    fn info(&self) -> StageInfo {
        use piezolab_core::stage::sim::{PS1H80_SLEW_V_PER_S, PS1H80_TRAVEL_UM, PS1H80_U_RANGE};
        let dac = CAPS.dac();
        let adc = CAPS.adc();
        StageInfo {
            name: "board:nucleo-h743zi2",
            limits: StageLimits {
                u_min_v: dac.from_code(0).max(PS1H80_U_RANGE.0),
                u_max_v: dac.from_code(dac.max_code()).min(PS1H80_U_RANGE.1),
                u_safe_v: U_SAFE_V,
                slew_v_per_s: PS1H80_SLEW_V_PER_S,
                y_min_um: adc.from_code(1).max(PS1H80_TRAVEL_UM.0),
                y_max_um: adc.from_code(adc.max_code() - 1).min(PS1H80_TRAVEL_UM.1),
            },
            timing: StageTiming::HostPaced {
                min_ts_s: f64::from(CAPS.min_ts_ns) * 1e-9,
            },
        }
    }

    /// One blocking conversion, started now, in the sample interrupt.
    /// Chosen over continuous conversion with the latest value read: the
    /// sample instant is then the timer's tick, the same every period,
    /// not up to one conversion earlier at a drifting phase, and the cost
    /// is bounded by the hardware (sampling plus 16-bit SAR, about 1 to
    /// 2 µs). A stuck converter would spin here; the sample clock then
    /// starves thread mode and the watchdog resets the chip.
    fn read(&mut self) -> Result<f64, StageError> {
        let code = self.adc.blocking_read(&mut self.pin, ADC_SAMPLE_TIME);
        Ok(CAPS.adc().from_code(i32::from(code)))
    }

    /// u (V) to the nearest code, clamped to 0..=4095 (core's rounding).
    fn write(&mut self, u_v: f64) -> Result<(), StageError> {
        let code = CAPS.dac().to_code(u_v);
        // to_code clamps to [0, 4095]: the conversion cannot fail.
        dac_write(u16::try_from(code).unwrap_or(DAC_SAFE_CODE));
        Ok(())
    }

    fn park(&mut self) -> Result<(), StageError> {
        dac_write(DAC_SAFE_CODE);
        Ok(())
    }
}
