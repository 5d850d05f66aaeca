//! A converter's code scale and rounding: what a DAC or an ADC does to a
//! value. The simulated stage quantises its input and its reading through
//! these; the device protocol sends codes of the same [`Scale`]
//! ([`crate::protocol::device::Caps`]).

/// A converter's code scale: `x = offset + code · per_code`, codes in
/// `[0, 2^bits − 1]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scale {
    /// Converter resolution, 1 to 31 bits.
    pub bits: u8,
    /// One code step, in the value's unit (V or µm).
    pub per_code: f64,
    /// The value of code 0.
    pub offset: f64,
}

/// libm's `round` adds this, with the sign of x, then truncates.
const HALF_BELOW: f64 = 0.5 - 0.25 * f64::EPSILON;

/// `libm::round`: to the nearest integer, half away from zero, bit for
/// bit, always inlined (the simulated stage rounds three times a sample).
/// It is libm's own definition, `trunc(x + copysign(0.5 − ε/4, x))`, with a
/// cheaper exact trunc: the integer conversion below 2⁵² (above it every
/// f64 is an integer), the sign put back (−0.3 truncates to −0). libm's
/// software trunc is exact too, so the bits are libm's (a test checks it
/// natively; the browser's and the Cortex-M's digest tests the other
/// targets). In the lab's wasm libm's calls and software trunc cost a
/// tenth of a run.
#[inline(always)]
pub fn round(x: f64) -> f64 {
    let y = x + HALF_BELOW.copysign(x);
    if y.abs() < 4_503_599_627_370_496.0 {
        (y as i64 as f64).copysign(y)
    } else {
        y
    }
}

/// `round(x) as i64`, without the float truncation: `as` truncates the
/// same way (saturating, NaN to 0).
#[inline(always)]
fn round_to_i64(x: f64) -> i64 {
    (x + HALF_BELOW.copysign(x)) as i64
}

impl Scale {
    /// The largest code, `2^bits − 1` (bits clamped to 1..=31).
    pub const fn max_code(&self) -> i32 {
        let bits = if self.bits < 1 {
            1
        } else if self.bits > 31 {
            31
        } else {
            self.bits
        };
        ((1u32 << bits) - 1) as i32
    }

    /// Whether conversions are meaningful: a finite, non-zero step and a
    /// finite offset.
    pub fn is_usable(&self) -> bool {
        self.per_code.is_finite() && self.per_code != 0.0 && self.offset.is_finite()
    }

    /// The value of `code`: `offset + code · per_code` (no clamping).
    #[inline]
    pub fn from_code(&self, code: i32) -> f64 {
        self.offset + f64::from(code) * self.per_code
    }

    /// The code nearest `x`: `(x − offset) / per_code` rounded half away
    /// from zero (`libm::round`), then clamped to `[0, max_code()]`.
    /// ±∞ clamp to the ends; NaN gives code 0 (callers never pass NaN:
    /// core's guard trips on a non-finite output before it is written).
    #[inline]
    pub fn to_code(&self, x: f64) -> i32 {
        let q = round_to_i64((x - self.offset) / self.per_code);
        // `as` saturates (NaN → 0), then the clamp keeps the code range.
        q.clamp(0, i64::from(self.max_code())) as i32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`round`], libm's definition of it and [`round_to_i64`] are
    /// `libm::round`'s, bit for bit: ties both ways, ±0 and −0.3, both sides
    /// of 2⁵², beyond i64, ±∞, NaN, random bits.
    #[test]
    fn round_definition_is_libm() {
        let definition = |x: f64| libm::trunc(x + (0.5 - 0.25 * f64::EPSILON).copysign(x));
        let mut xs = alloc::vec![
            0.0,
            -0.0,
            -0.3,
            0.3,
            -4503599627370495.5,
            4503599627370496.0,
            -4503599627370497.0,
            9.3e18,
            -9.3e18,
            0.5,
            -0.5,
            1.5,
            -2.5,
            0.49999999999999994,
            -0.49999999999999994,
            4503599627370495.5,
            4503599627370497.0,
            1e300,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut rng = crate::rng::Rng::new(3);
        for _ in 0..100_000 {
            let k = libm::round(rng.range(-70_000.0, 70_000.0));
            xs.push(k + 0.5);
            xs.push(k - 0.5);
            xs.push(rng.range(-1e6, 1e6));
            xs.push(f64::from_bits(rng.next_u64()));
        }
        for x in xs.into_iter().filter(|x| !x.is_nan()) {
            assert_eq!(definition(x).to_bits(), libm::round(x).to_bits(), "{x:e}");
            assert_eq!(round(x).to_bits(), libm::round(x).to_bits(), "{x:e}");
            assert_eq!(round_to_i64(x), libm::round(x) as i64, "{x:e}");
        }
        assert!(definition(f64::NAN).is_nan() && round(f64::NAN).is_nan());
        assert_eq!(round_to_i64(f64::NAN), 0);
    }

    /// Rounding is half away from zero; out of range clamps; NaN gives 0.
    #[test]
    fn code_conversion_rules() {
        let s = Scale {
            bits: 4,
            per_code: 1.0,
            offset: 0.0,
        };
        assert_eq!(s.max_code(), 15);
        assert_eq!(
            [
                2.5,
                2.49,
                3.5,
                -0.4,
                -0.6,
                15.4,
                99.0,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NAN
            ]
            .map(|x| s.to_code(x)),
            [3, 2, 4, 0, 0, 15, 15, 15, 0, 0]
        );
        let wide = Scale {
            bits: 31,
            per_code: 1.0,
            offset: 0.0,
        };
        assert_eq!(wide.max_code(), i32::MAX);
        assert_eq!(wide.to_code(1e300), i32::MAX);
        assert!(!Scale { per_code: 0.0, ..s }.is_usable());
    }
}
