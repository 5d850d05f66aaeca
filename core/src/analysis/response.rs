//! The closed loop of an RST law on the nominal model: its poles, its
//! frequency responses (2.49)–(2.51), its time responses and its error
//! dynamics.

use alloc::string::{String, ToString};
use alloc::vec;
use alloc::vec::Vec;
use core::f64::consts::{FRAC_1_SQRT_2, PI};

use serde::Serialize;

use crate::arx::ArxModel;

use super::Options;
use crate::poly::{Complex, Poly, roots};

/// Magnitude and phase of a frequency response over the grid.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Bode {
    /// 20 log10 |W|, dB (floored at −400 dB).
    pub magnitude_db: Vec<f64>,
    /// arg W, degrees, unwrapped along the grid.
    pub phase_deg: Vec<f64>,
}

/// The three closed-loop frequency responses (2.49)–(2.51).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Frequency {
    /// The grid, Hz.
    pub hz: Vec<f64>,
    /// W_c = y / y_d (2.49).
    pub wc: Bode,
    /// W_pin = y / p_in (2.50), input disturbance.
    pub wpin: Bode,
    /// W_pout = y / p_out (2.51), output disturbance.
    pub wpout: Bode,
}

/// The linear closed loop of a law on the nominal model: its polynomials,
/// poles and responses (the loop that runs is [`crate::runner::ClosedLoop`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LinearLoop {
    /// Where the controller polynomials come from.
    pub equation: String,
    /// R of `R u = T y_d − S y`.
    pub r: Poly,
    /// S.
    pub s: Poly,
    /// T.
    pub t: Poly,
    /// A of the nominal model.
    pub a: Poly,
    /// B of the nominal model.
    pub b: Poly,
    /// P = A R + B S (2.52)/(2.56).
    pub characteristic: Poly,
    /// The roots of P in z, largest modulus first.
    pub poles: Vec<Complex>,
    /// The largest pole modulus.
    pub spectral_radius: f64,
    /// True when every pole lies strictly inside the unit circle.
    pub stable: bool,
    /// W_c(1), the static gain from y_d to y (1 for every law with integral
    /// action (2.53)); in JSON `null` when it is not finite (a closed-loop
    /// pole at z = 1: the loop has no static gain).
    #[serde(serialize_with = "finite_or_null")]
    pub dc_gain: f64,
    /// The tracking bandwidth: the lowest frequency where |W_c| falls to
    /// 1/√2 (−3 dB) of |W_c(1)|, Hz; None when it does not fall below up to Nyquist.
    pub bandwidth_hz: Option<f64>,
    /// |W_c|, |W_pin|, |W_pout| and phases over the grid.
    pub frequency: Frequency,
}

impl LinearLoop {
    pub(super) fn from_rst(
        equation: String,
        model: &ArxModel,
        r: Poly,
        s: Poly,
        t: Poly,
        ts: f64,
        o: &Options,
    ) -> Self {
        let a = Poly::a_of(&model.a);
        let b = Poly::b_of(&model.b);
        // Terms that cancel in theory (the inversion laws' A R + B S = B T)
        // leave rounding residue at the ends: drop it, relative to the largest.
        let characteristic = a.mul(&r).add(&b.mul(&s)).trimmed_rel(1e-13);
        let poles = characteristic.z_roots();
        let spectral_radius = poles.iter().fold(0.0f64, |m, p| m.max(p.abs()));
        let mut cl = Self {
            equation,
            r,
            s,
            t,
            a,
            b,
            characteristic,
            stable: spectral_radius < 1.0,
            poles,
            spectral_radius,
            dc_gain: 0.0,
            bandwidth_hz: None,
            frequency: Frequency {
                hz: Vec::new(),
                wc: Bode::empty(),
                wpin: Bode::empty(),
                wpout: Bode::empty(),
            },
        };
        cl.dc_gain = cl.wc(0.0, ts).abs();
        cl.bandwidth_hz = cl.bandwidth(ts);
        let hz = grid(o.f_min_hz, 0.5 / ts, o.points);
        let (num_c, num_in, num_out) = cl.numerators();
        cl.frequency = Frequency {
            wc: bode(&num_c, &cl.characteristic, &hz, ts),
            wpin: bode(&num_in, &cl.characteristic, &hz, ts),
            wpout: bode(&num_out, &cl.characteristic, &hz, ts),
            hz,
        };
        cl
    }

    /// The numerators B T, B R, A R of W_c, W_pin, W_pout.
    pub fn numerators(&self) -> (Poly, Poly, Poly) {
        (
            self.b.mul(&self.t),
            self.b.mul(&self.r),
            self.a.mul(&self.r),
        )
    }

    /// W_c at frequency f (Hz), sample time ts.
    pub fn wc(&self, f: f64, ts: f64) -> Complex {
        let z = Complex::cis(2.0 * PI * f * ts);
        self.b.mul(&self.t).eval_z(z) / self.characteristic.eval_z(z)
    }

    fn bandwidth(&self, ts: f64) -> Option<f64> {
        let dc = self.dc_gain;
        if !(dc.is_finite() && dc > 0.0) {
            return None;
        }
        let target = dc * FRAC_1_SQRT_2;
        let nyq = 0.5 / ts;
        let n = 4000;
        let mut prev = 0.0;
        for i in 1..=n {
            let f = nyq * i as f64 / n as f64;
            if self.wc(f, ts).abs() < target {
                let (mut lo, mut hi) = (prev, f);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if self.wc(mid, ts).abs() < target {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                return Some(0.5 * (lo + hi));
            }
            prev = f;
        }
        None
    }

    /// The response of y to the reference samples `y_d` (k = 0..), the loop
    /// at rest before k = 0 and the reference held at its last value past the end.
    pub fn response(&self, y_d: &[f64]) -> Vec<f64> {
        filter(&self.b.mul(&self.t), &self.characteristic, y_d)
    }
}

impl Bode {
    fn empty() -> Self {
        Self {
            magnitude_db: Vec::new(),
            phase_deg: Vec::new(),
        }
    }
}

/// The error dynamics of a law on the nominal plant: a recursion
/// `e_{k+1} = Σ c_i e_{k−i}`, or (for the laws without one) the error
/// transfer function 1 − W_c.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ErrorDynamics {
    /// Where it comes from, e.g. `(3.46)`.
    pub equation: String,
    /// The characteristic polynomial in z, highest power first, monic.
    pub polynomial: Vec<f64>,
    /// Its roots, largest modulus first.
    pub poles: Vec<Complex>,
    /// The largest pole modulus.
    pub spectral_radius: f64,
    /// True when every pole lies strictly inside the unit circle.
    pub stable: bool,
    /// The unit impulse response (Fig. 4.16): for a recursion, e_0 = 1 with
    /// zero past; for 1 − W_c, e for a unit impulse of y_d.
    pub impulse: Vec<f64>,
}

impl ErrorDynamics {
    /// From a recursion `e_{k+1} = Σ_i c[i] e_{k−i}`.
    pub fn recursion(equation: &str, c: &[f64], samples: usize) -> Self {
        let mut polynomial = vec![1.0];
        polynomial.extend(c.iter().map(|x| -x));
        let poles = roots(&polynomial);
        let spectral_radius = poles.iter().fold(0.0f64, |m, p| m.max(p.abs()));
        let mut impulse = Vec::with_capacity(samples);
        for k in 0..samples {
            let e = if k == 0 {
                1.0
            } else {
                c.iter()
                    .enumerate()
                    .filter(|(i, _)| *i < k)
                    .map(|(i, ci)| ci * impulse[k - 1 - i])
                    .sum()
            };
            impulse.push(e);
        }
        cut_at_overflow(&mut impulse);
        Self {
            equation: equation.to_string(),
            polynomial,
            stable: spectral_radius < 1.0,
            poles,
            spectral_radius,
            impulse,
        }
    }
}

fn grid(f_min: f64, f_max: f64, n: usize) -> Vec<f64> {
    let f_min = f_min.min(f_max);
    let ratio = f_max / f_min;
    (0..n)
        .map(|i| {
            if i + 1 == n {
                f_max
            } else {
                f_min * libm::pow(ratio, i as f64 / (n - 1) as f64)
            }
        })
        .collect()
}

fn bode(num: &Poly, den: &Poly, hz: &[f64], ts: f64) -> Bode {
    let mut magnitude_db = Vec::with_capacity(hz.len());
    let mut phase_deg = Vec::with_capacity(hz.len());
    let mut last: Option<f64> = None;
    for &f in hz {
        let z = Complex::cis(2.0 * PI * f * ts);
        let w = num.eval_z(z) / den.eval_z(z);
        let m = w.abs();
        magnitude_db.push(if m > 0.0 && m.is_finite() {
            (20.0 * libm::log10(m)).max(-400.0)
        } else {
            -400.0
        });
        let mut ph = w.arg() * 180.0 / PI;
        if let Some(p) = last {
            while ph - p > 180.0 {
                ph -= 360.0;
            }
            while ph - p < -180.0 {
                ph += 360.0;
            }
        }
        let ph = if ph.is_finite() { ph } else { 0.0 };
        last = Some(ph);
        phase_deg.push(ph);
    }
    Bode {
        magnitude_db,
        phase_deg,
    }
}

/// y = (num/den) x for the samples x (k = 0..), at rest before k = 0, x held
/// at its last value past the end (for preview terms).
pub fn filter(num: &Poly, den: &Poly, x: &[f64]) -> Vec<f64> {
    let den = den.trimmed();
    let shift = den.lo;
    let d0 = den.c[0];
    let mut y: Vec<f64> = Vec::with_capacity(x.len());
    let at = |i: i64| -> f64 {
        if i < 0 || x.is_empty() {
            0.0
        } else {
            x[(i as usize).min(x.len() - 1)]
        }
    };
    for k in 0..x.len() {
        let mut acc = 0.0;
        for (i, c) in num.c.iter().enumerate() {
            let p = (num.lo - shift) as i64 + i as i64;
            acc += c * at(k as i64 - p);
        }
        for (i, c) in den.c.iter().enumerate().skip(1) {
            if i <= k {
                acc -= c * y[k - i];
            }
        }
        y.push(acc / d0);
    }
    y
}

/// A figure that is not finite, written as `null` (serde_json would write
/// null anyway; this says so where the field is declared).
fn finite_or_null<S: serde::Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    if x.is_finite() {
        s.serialize_f64(*x)
    } else {
        s.serialize_none()
    }
}

/// Cuts an impulse response before its first value that is not finite: an
/// unstable loop's response grows as ρᵏ (ρ the spectral radius) and
/// overflows f64 within the window (ρ = 40 does in 200 samples); the
/// response is reported up to there, `stable` = false saying why.
fn cut_at_overflow(impulse: &mut Vec<f64>) {
    if let Some(k) = impulse.iter().position(|x| !x.is_finite()) {
        impulse.truncate(k);
    }
}

/// The error dynamics 1 − W_c of a closed loop, as an impulse response.
pub(super) fn error_of_loop(cl: &LinearLoop, samples: usize) -> ErrorDynamics {
    let bt = cl.b.mul(&cl.t);
    let num = cl.characteristic.sub(&bt);
    let mut x = vec![0.0; samples];
    if let Some(first) = x.first_mut() {
        *first = 1.0;
    }
    // Impulse at k = 0 only (not held past the end).
    let mut impulse = filter(&num, &cl.characteristic, &x);
    if samples > 1 {
        // `filter` holds the last sample past the end; with preview terms the
        // last few values would see a held 0, which is what an impulse is.
        impulse.truncate(samples);
    }
    cut_at_overflow(&mut impulse);
    let p = cl.characteristic.trimmed();
    let lead = p.c[0];
    ErrorDynamics {
        equation: "1 − W_c (2.49)".into(),
        polynomial: p.c.iter().map(|c| c / lead).collect(),
        poles: cl.poles.clone(),
        spectral_radius: cl.spectral_radius,
        stable: cl.stable,
        impulse,
    }
}
