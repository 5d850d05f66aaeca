//! The simulated PS1H80-030U stage (Sec. 2.3.1) as a physical chain:
//!
//! control voltage u → DAQ output (16 bit) → amplifier (gain, 6 kHz pole,
//! 0–150 V saturation) → hysteresis → creep → mass-spring-damper → external
//! forces → sensor (noise, 2 nm resolution, 16-bit DAQ input).
//!
//! Each sample period the input is held (zero-order hold) and the chain is
//! integrated over [`SUBSTEPS`] sub-steps, spaced so that the amplifier output
//! covers equal parts of its move in each (see `substep_grid`). The linear
//! parts are discretised exactly over each sub-step: the amplifier pole by
//! its exponential, the mechanics by transition matrices computed once at
//! construction (scaling and squaring, plain arithmetic). Between
//! the amplifier and the mechanics sits the (nonlinear) hysteresis, evaluated
//! once per sub-step: over a sub-step its output is taken to follow the
//! amplifier's exponential between its values at the two ends,
//! `h(t) = h₀ + (h₁ − h₀)(1 − e^{−t/τₐ})/(1 − e^{−Δ/τₐ})`, and the mechanics'
//! response to that shape is also precomputed. The scheme is exact for a linear
//! stage (`hysteresis = "none"`) and about second-order accurate otherwise; the
//! sub-step convergence test (tests/tests/stage.rs) measures what doubling the
//! sub-steps changes: from 8 to 16, at most 1.2 nm (3.4e-5 of the peak) on a
//! 10 Hz, 40 V sine with 5 V steps, below the sensor's 2 nm resolution.
//!
//! See [`SimStage`] for the preset's constants and the choices behind them.

use super::converter::{Scale, round};
use super::creep::Creep;
use super::hysteresis::{Decay, Hysteresis, PathSink};
use super::{HysteresisKind, Stage, StageConfig, StageError, StageInfo, StageLimits};
use crate::error::ConfigError;
use crate::rng::Rng;

/// Sub-steps of the integration per sample period (see the module doc).
pub const SUBSTEPS: usize = 8;

/// The most sub-steps [`SimStage::with_substeps`] accepts.
pub const MAX_SUBSTEPS: usize = 1024;

/// The default actuator range of the `ps1h80` preset (the runner's clamp), V
/// of control voltage: 0 to 65 V, the 30 µm travel at the small-signal gain
/// 0.46 µm/V of (2.2) (the spec's default; see [`SimStage`]).
pub const PS1H80_U_RANGE: (f64, f64) = (0.0, 65.0);

/// The PS1H80's travel (30 µm) with a 10 % margin on each side, µm: a
/// reading outside it trips the loop.
pub const PS1H80_TRAVEL_UM: (f64, f64) = (-3.0, 33.0);
/// The slew limit of the piezo voltage, V/s: an amplifier's 0.3 A into the
/// stack's ≈ 2 µF (dV/dt = I/C). At the thesis's Ts = 0.5 ms it allows 75 V
/// a sample, more than the whole range, so it never binds there; at 20 kHz
/// it allows 7.5 V a sample.
pub const PS1H80_SLEW_V_PER_S: f64 = 1.5e5;
/// The upper end of the hysteresis models' major loop, V: the default
/// actuator range's, fixed (it is the stack's, not the controller's clamp).
pub const HYSTERESIS_V_MAX: f64 = PS1H80_U_RANGE.1;

/// The amplifier's voltage gain, V at the piezo per V of DAQ output: the PH301
/// maps the DAQ's 0–10 V onto 0–150 V.
pub const AMP_GAIN: f64 = 15.0;
/// The amplifier's bandwidth, Hz (a first-order pole; Sec. 2.3.1).
pub const AMP_BANDWIDTH_HZ: f64 = 6000.0;
/// The amplifier's output range, V (saturation; Sec. 2.3.1).
pub const AMP_RANGE_V: (f64, f64) = (0.0, 150.0);
/// The DAQ's analog range, V, both ways (AIO-163202F-PE: ±10 V, 16 bit).
pub const DAQ_RANGE_V: f64 = 10.0;
/// The DAQ's resolution, bits.
pub const DAQ_BITS: u32 = 16;
/// The sensor's resolution, µm (Sec. 2.3.1: 2 nm).
pub const SENSOR_RESOLUTION_UM: f64 = 0.002;
/// The signal conditioner's scale, µm per V (SAB101: 0–100 µm to 0–10 V).
pub const CONDITIONER_UM_PER_V: f64 = 10.0;
/// The default sensor noise, RMS µm: fitted to Fig. 2.6 (Sec. 2.6.1), where
/// the pseudo MPC holds a 5 µm step with a steady RMSTE of 0.0035 µm and a
/// MAXTE of 0.01 µm, "almost same as noise level"; the same law on this
/// chain gives 0.0037 µm and 0.013 µm with 2 nm RMS (with the former 3 nm:
/// 0.0050 and 0.017 µm). 2 nm is also the sensor's stated resolution
/// (Sec. 2.3.1).
pub const PS1H80_NOISE_UM: f64 = 0.002;

/// The mass-spring-damper of the stage: `ẍ + 2ζωₙẋ + ωₙ²x = ωₙ²(K·v_eff + f)`
/// with v_eff the effective voltage out of hysteresis and creep (V) and f the
/// external force as output-equivalent displacement (µm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mechanics {
    /// ωₙ, rad/s.
    pub wn_rad_s: f64,
    /// ζ.
    pub zeta: f64,
    /// K, µm per V of effective voltage.
    pub gain_um_per_v: f64,
}

/// The calibrated mechanics of the `ps1h80` preset: f_n = ωₙ/2π = 591.89 Hz,
/// ζ = 0.2819, K = 0.7194 µm/V, fitted so that the identification of
/// Sec. 2.3.2 gives (2.2) (see [`SimStage`], "Calibration"); close to the
/// resonance of (2.2) itself (580.4 Hz, ζ = 0.295, THESIS-NOTES).
pub const PS1H80_MECHANICS: Mechanics = Mechanics {
    wn_rad_s: 2.0 * core::f64::consts::PI * 591.89,
    zeta: 0.2819,
    gain_um_per_v: 0.7194,
};

/// The parts of the chain that the experiment file does not reach, gathered
/// so that calibration and diagnosis (docs/calibration.md) can change or
/// switch off one of them at a time. [`Chain::PS1H80`] is the preset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chain {
    /// The mechanics.
    pub mechanics: Mechanics,
    /// The amplifier's first-order pole, Hz; `f64::INFINITY` takes it out
    /// (the amplifier output follows the DAQ at once).
    pub amp_bandwidth_hz: f64,
    /// The DAQ's 16-bit output and input and the sensor's 2 nm resolution;
    /// false: no quantisation anywhere (diagnosis only).
    pub quantise: bool,
    /// The sensor noise's corner, Hz: the noise is white noise through a
    /// first-order low-pass at this frequency, scaled to keep `noise_um`
    /// RMS; `f64::INFINITY`: white.
    pub noise_corner_hz: f64,
    /// The amplifier's output noise, RMS V at the piezo, drawn once a sample
    /// and held: a real motion of the stage, filtered by the mechanics.
    pub amp_noise_v: f64,
}

impl Chain {
    /// The `ps1h80` preset's chain.
    pub const PS1H80: Chain = Chain {
        mechanics: PS1H80_MECHANICS,
        amp_bandwidth_hz: AMP_BANDWIDTH_HZ,
        quantise: true,
        noise_corner_hz: f64::INFINITY,
        amp_noise_v: 0.0,
    };
}

/// Stream ids of [`Rng::stream`] for the stage's random sources.
const STREAM_SENSOR: u64 = 1;
const STREAM_AMPLIFIER: u64 = 2;

type M4 = [[f64; 4]; 4];

fn mat_mul(a: &M4, b: &M4) -> M4 {
    let mut c = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            let mut s = 0.0;
            for k in 0..4 {
                s += a[i][k] * b[k][j];
            }
            c[i][j] = s;
        }
    }
    c
}

/// e^{M} of a 4×4 matrix by scaling and squaring with a Taylor series (plain
/// arithmetic only: the same bits on every target).
fn expm4(m: &M4) -> M4 {
    let mut norm = 0.0;
    for row in m {
        let s: f64 = row.iter().map(|x| x.abs()).sum();
        norm = f64::max(norm, s);
    }
    let mut squarings = 0;
    let mut scale = 1.0;
    while norm * scale > 0.25 && squarings < 60 {
        scale *= 0.5;
        squarings += 1;
    }
    let mut a = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            a[i][j] = m[i][j] * scale;
        }
    }
    // Taylor series to order 18: the remainder is below 0.25^19/19! ≈ 1e-28.
    let mut e = [[0.0; 4]; 4];
    let mut term = [[0.0; 4]; 4];
    for i in 0..4 {
        e[i][i] = 1.0;
        term[i][i] = 1.0;
    }
    for k in 1..=18 {
        term = mat_mul(&term, &a);
        let inv = 1.0 / k as f64;
        for row in term.iter_mut() {
            for x in row.iter_mut() {
                *x *= inv;
            }
        }
        for i in 0..4 {
            for j in 0..4 {
                e[i][j] += term[i][j];
            }
        }
    }
    for _ in 0..squarings {
        e = mat_mul(&e, &e);
    }
    e
}

/// The exact discretisation of the mechanics over one sub-step of `h` s with
/// the amplifier time constant `tau`: `x⁺ = Φx + Γ₀ d₀ + Γ₁ Δd` for a drive
/// that starts at d₀ and moves by Δd along the amplifier's exponential.
/// States: x₁ = position (µm), x₂ = velocity/ωₙ (µm), which keeps the matrix
/// balanced.
#[derive(Clone, Copy, Debug)]
struct Discrete {
    phi: [[f64; 2]; 2],
    g0: [f64; 2],
    g1: [f64; 2],
}

impl Discrete {
    fn new(mech: &Mechanics, h: f64, tau: f64) -> Self {
        let wn = mech.wn_rad_s;
        let z = mech.zeta;
        // ż = M z with z = (x₁, x₂, q, w): ẋ = A x + B (q − w), q̇ = 0, ẇ = −w/τ.
        // A drive a + b(1 − e^{−t/τ}) is q = a + b, w(0) = b.
        let m: M4 = [
            [0.0, wn * h, 0.0, 0.0],
            [-wn * h, -2.0 * z * wn * h, wn * h, -wn * h],
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, -h / tau],
        ];
        let e = expm4(&m);
        // Response to b: columns q and w together; per unit of Δd = b(1 − e^{−h/τ}).
        let rise = -libm::expm1(-h / tau);
        Self {
            phi: [[e[0][0], e[0][1]], [e[1][0], e[1][1]]],
            g0: [e[0][2], e[1][2]],
            g1: [(e[0][2] + e[0][3]) / rise, (e[1][2] + e[1][3]) / rise],
        }
    }
}

/// One sample period of the mechanics, folded over its sub-steps.
///
/// With Φᵢ, g0ᵢ, g1ᵢ the sub-steps' exact discretisations ([`Discrete`]),
/// K the gain and hᵢ the hysteresis output at the end of sub-step i (h₀ at
/// the sample's start), the sub-step recursion
/// `xᵢ = Φᵢ xᵢ₋₁ + g0ᵢ (K(hᵢ₋₁ + c) + f) + g1ᵢ K (hᵢ − hᵢ₋₁)`
/// is linear in x₀, c, f and the hᵢ; with Pᵢ = Φₙ ⋯ Φᵢ₊₁ (Pₙ = I) it is
///
/// `xₙ = P₀ x₀ + G (K c + f) + Σᵢ₌₀ⁿ Wᵢ hᵢ`, `G = Σᵢ Pᵢ g0ᵢ`,
/// `W₀ = K P₁ (g0₁ − g1₁)`, `Wᵢ = K (Pᵢ g1ᵢ + Pᵢ₊₁ (g0ᵢ₊₁ − g1ᵢ₊₁))`,
/// `Wₙ = K g1ₙ`.
///
/// The same scheme, exactly (the hysteresis is still evaluated at every
/// sub-step end, in order), folded once at construction: a sample costs
/// one 2×2 product and n + 1 independent multiply-adds instead of n
/// dependent 2×2 steps (the sub-step chain was a third of a
/// simulated run). Only the rounding differs from the sequential form.
#[derive(Clone, Debug)]
struct Sample {
    /// P₀ = Φₙ ⋯ Φ₁.
    phi: [[f64; 2]; 2],
    /// G·K (per V of creep output c).
    gc: [f64; 2],
    /// G (per µm of force f).
    gf: [f64; 2],
    /// W₀ … Wₙ.
    w: alloc::vec::Vec<[f64; 2]>,
    /// e^{−tᵢ/τₐ} at each sub-step end tᵢ (i = 1..n): the amplifier output
    /// there is `target + (v₀ − target)·e^{−tᵢ/τₐ}`.
    decay: Decay,
}

impl Sample {
    /// Folds the sub-steps `(discretisation, e^{−tᵢ/τₐ})`, in order, at gain `k`.
    fn fold(disc: &[(Discrete, f64)], k: f64) -> Self {
        type M2 = [[f64; 2]; 2];
        let mul = |a: &M2, b: &M2| -> M2 {
            [
                [
                    a[0][0] * b[0][0] + a[0][1] * b[1][0],
                    a[0][0] * b[0][1] + a[0][1] * b[1][1],
                ],
                [
                    a[1][0] * b[0][0] + a[1][1] * b[1][0],
                    a[1][0] * b[0][1] + a[1][1] * b[1][1],
                ],
            ]
        };
        let apply = |a: &M2, v: [f64; 2]| -> [f64; 2] {
            [
                a[0][0] * v[0] + a[0][1] * v[1],
                a[1][0] * v[0] + a[1][1] * v[1],
            ]
        };
        let n = disc.len();
        // p[i] = Pᵢ, from Pₙ = I down to P₀.
        let mut p = alloc::vec![[[1.0, 0.0], [0.0, 1.0]]; n + 1];
        for i in (0..n).rev() {
            p[i] = mul(&p[i + 1], &disc[i].0.phi);
        }
        let mut g = [0.0; 2];
        let mut w = alloc::vec![[0.0; 2]; n + 1];
        for i in 1..=n {
            let d = &disc[i - 1].0;
            let pg0 = apply(&p[i], d.g0);
            let pg1 = apply(&p[i], d.g1);
            g = [g[0] + pg0[0], g[1] + pg0[1]];
            // hᵢ enters sub-step i through g1 and sub-step i + 1 through g0 − g1.
            w[i] = [w[i][0] + k * pg1[0], w[i][1] + k * pg1[1]];
            w[i - 1] = [
                w[i - 1][0] + k * (pg0[0] - pg1[0]),
                w[i - 1][1] + k * (pg0[1] - pg1[1]),
            ];
        }
        Self {
            phi: p[0],
            gc: [g[0] * k, g[1] * k],
            gf: g,
            decay: Decay::new(disc.iter().map(|d| d.1).collect()),
            w,
        }
    }
}

/// The simulated stage of the `ps1h80` preset: the thesis's PS1H80-030U with
/// a PH301 amplifier, SAB101 conditioner and AIO-163202F-PE DAQ (Sec. 2.3.1).
///
/// # What u is
/// The thesis calls u "control voltage" and identifies (2.2) with a static
/// gain of 0.4646 µm/V, yet the stage travels 30 µm, the DAQ outputs 0–10 V
/// and the amplifier 0–150 V: 30 µm at 0.4646 µm/V needs ≈ 65 V, more than the
/// DAQ and less than the amplifier gives. We take u to be the voltage at the
/// piezo (the amplifier's output, in the units of (2.2)): the controller's u
/// is sent to the DAQ as u/[`AMP_GAIN`] (±10 V, 16 bit, so one LSB is
/// 4.6 mV of u, ≈ 2 nm), the amplifier multiplies by 15 (0–10 V → 0–150 V)
/// and saturates at 0 and 150 V. The default actuator range 0–65 V
/// ([`PS1H80_U_RANGE`]) is 30 µm at 0.4646 µm/V; `u_min_v`/`u_max_v` override it
/// (the amplifier still saturates at 0 and 150 V). The identification's
/// "0–5 V" (Sec. 2.3.2) is then 0–5 V at the piezo, ≈ 0–2.3 µm. With
/// the calibrated chain the major-loop gain is 0.72 µm/V (see Calibration),
/// so the 65 V range is ample (≈ 47 µm on the major loop).
///
/// # The chain
/// - Amplifier: first-order pole at 6 kHz ([`AMP_BANDWIDTH_HZ`]).
/// - Hysteresis (`hysteresis`, default prandtl-ishlinskii): acts on the
///   amplifier output, with its major loop over `[0, v_max]`, v_max =
///   [`HYSTERESIS_V_MAX`] = 65 V, the default range: a property of the
///   stack, so overriding the actuator range does not change the stage.
/// - Creep (`creep`, default on; [`super::creep::CreepParams`]): the bank of
///   [`super::creep`], 1.5 % of the step per decade by default.
/// - Mechanics: [`Mechanics`], calibrated ([`PS1H80_MECHANICS`]).
/// - External forces (`[[stage.disturbance]]`, [`Stage::hit`]): added to the
///   drive of the mechanics as output-equivalent displacement, so a static
///   force of A µm deflects by A µm; evaluated at the start of each sample and
///   held over it.
/// - Sensor: Gaussian noise of `noise_um` RMS (default 0.002 µm, stream 1 of
///   the seed), rounded to the sensor's 2 nm resolution, then the conditioner
///   (10 µm/V) and the DAQ input (±10 V, 16 bit, ≈ 3.05 nm a code).
///
/// # Calibration
/// The target: the thesis's own identification (Sec. 2.3.2, our
/// [`crate::ident::identify_sim`] with the default
/// [`crate::ident::Excitation`]: random levels 0–5 V held 10–50 ms, 5 s at
/// 2 kHz, least squares, n = m = 2) run on this default chain (hysteresis,
/// creep, noise, quantisation all on) gives back (2.2).
///
/// Why the mechanics are not simply those of (2.2) (ωₙ = 2π·580.4 rad/s,
/// ζ = 0.295, K = 0.4646 µm/V, THESIS-NOTES): three effects bias the
/// identification. The Prandtl-Ishlinskii model's play operators do not
/// engage on 0–5 V excursions from rest, so the small-signal gain is its
/// linear term (0.64 of the major-loop slope): K is raised by 1/0.64. The
/// 6 kHz amplifier pole moves weight from b1 to b2 (to about (0.400, 0.314),
/// THESIS-NOTES). Creep's slow rise, which a second-order ARX model can only
/// absorb by pulling its poles: with the creep bank's fastest element at
/// 0.1 s (the former default) a1 dropped from 0.20 to 0.10, and the
/// calibration compensated it with f_n = 600.45 Hz, ζ = 0.26, mechanics
/// whose closed loop differed from (2.2) enough to make DSMC with λ = 0.1
/// overshoot 18 % (docs/calibration.md). With the fastest element at 0.5 s
/// ([`super::creep::CreepParams`]) the bias is small and the calibrated
/// mechanics stay near (2.2)'s.
///
/// Procedure (`calibrate_ps1h80` in tests/tests/calibration.rs, ignored by
/// default, run with `--ignored --nocapture`): Nelder-Mead over (f_n, ζ, K)
/// minimising, summed over three excitation seeds, the squared relative
/// distance of the identified (a1, a2, b1, b2) to (2.2) plus the squared
/// relative static-gain error. Result: f_n = 591.89 Hz, ζ = 0.2819,
/// K = 0.7194 µm/V ([`PS1H80_MECHANICS`]). Identified with the default
/// excitation (seed 1): a = (0.2035, 0.3339), b = (0.4145, 0.3002), static
/// gain 0.4649 µm/V (every coefficient within 4.5 % of (2.2)),
/// simulated-output fit 98.2 %, one-step residual 0.018 µm (before: a =
/// (0.2056, 0.3425), b = (0.4288, 0.2901), fit 97.2 %, residual 0.026 µm).
/// The test `calibration_identifies_thesis_model` asserts every coefficient
/// within 0.02 and the gain within 3 %.
///
/// Consequence, by design: the stage's gain is amplitude dependent, as the
/// thesis observes (Sec. 2.3.2): 0.46 µm/V on small excursions, 0.72 µm/V on
/// the major loop (≈ 47 µm at 65 V; the nominal 30 µm are reached at ≈ 42 V
/// on the major loop; no end stop is modelled). The thesis's references
/// (≤ 13 µm) stay well inside the range.
#[derive(Clone, Debug)]
pub struct SimStage {
    /// The sample's mechanics, folded over the sub-steps (see [`Sample`]).
    sample: Sample,
    hyst: Hysteresis,
    creep: Option<Creep>,
    /// Mechanical state (position µm, velocity/ωₙ µm).
    x: [f64; 2],
    /// Amplifier output, V.
    v: f64,
    /// Hysteresis output at `v`, V.
    h: f64,
    k: usize,
    ts: f64,
    forces: alloc::vec::Vec<super::DisturbanceConfig>,
    /// A pulse from [`Stage::hit`]: (first sample after it, amplitude µm).
    hit: (usize, f64),
    noise: f64,
    rng: Rng,
    range: (f64, f64),
    /// [`Chain::quantise`].
    quantise: bool,
    /// Coloured sensor noise: (pole ρ, input scale √(1 − ρ²), state); ρ = 0: white.
    colour: (f64, f64, f64),
    /// [`Chain::amp_noise_v`] and its stream.
    amp_noise: (f64, Rng),
}

/// The end of sub-step `i` (1..=n) of a sample of `ts` s: the grid on which
/// the amplifier output covers equal parts of its move,
/// `1 − e^{−tᵢ/τₐ} = (i/n)(1 − e^{−Ts/τₐ})`, so t_n = Ts.
///
/// Within a sample the only thing that moves fast is the amplifier output
/// (the input is held, forces are held, creep is slow), and it moves along
/// its exponential, 95 % of the way within 3τₐ = 80 µs. The hysteresis
/// models are rate independent: their output depends on the path of v, not
/// on its timing. Sub-steps equal in time would put the whole move of v in
/// the first one; sub-steps equal in v resolve the hysteresis along the move
/// (8 sub-steps: the first ends after 3.5 µs, the seventh after 55 µs, the
/// last one spans the quiet rest of the sample).
fn substep_grid(i: usize, n: usize, ts: f64, tau: f64) -> f64 {
    if i >= n {
        return ts;
    }
    let total = -libm::expm1(-ts / tau);
    -tau * libm::log1p(-(i as f64 / n as f64) * total)
}

/// The slope of the preset's Prandtl-Ishlinskii model right after a
/// reversal, as a fraction of its major-loop slope: its linear term K of
/// (1.5) (0.64 with the defaults). `hysteresis = "none"` scales the
/// mechanics' gain by it, so the linear stage is the small-signal stage.
pub fn small_signal_fraction() -> f64 {
    super::hysteresis::PrandtlIshlinskii::new(
        &super::hysteresis::PiParams::default(),
        HYSTERESIS_V_MAX,
    )
    .map_or(1.0, |m| m.linear_gain())
}

/// Rounds `x` to a multiple of `q`, given `1/q` (a multiplication, not a
/// division, on the sample path).
#[inline(always)]
fn quantise(x: f64, q: f64, inv_q: f64) -> f64 {
    round(x * inv_q) * q
}

/// The DAQ's output channel at the piezo: ±[`DAQ_RANGE_V`] in
/// 2^[`DAQ_BITS`] codes times the amplifier's gain, as a converter scale of
/// the device protocol (offset binary: code 0 is −150 V, code 32768 is 0 V,
/// one code 4.6 mV). The simulated stage rounds u to it with
/// [`Scale::to_code`], the very rounding a host applies when it sends codes
/// to an emulated or real device with these caps (`piezolab_device_side::sim_caps`),
/// so that a run over codes gives the in-process run's bits (one fact in one
/// place: the former two's-complement rounding of its own agreed
/// with the protocol's only where no rounding tie fell).
pub const DAC_SCALE: Scale = Scale {
    bits: DAQ_BITS as u8,
    per_code: AMP_GAIN * DAQ_RANGE_V / (1u32 << (DAQ_BITS - 1)) as f64,
    offset: -AMP_GAIN * DAQ_RANGE_V,
};

/// The DAQ's input channel in µm: ±[`DAQ_RANGE_V`] in 2^[`DAQ_BITS`] codes
/// after the conditioner's [`CONDITIONER_UM_PER_V`] (code 0 is −100 µm, one
/// code ≈ 3.05 nm), the scale the emulated device announces.
pub const ADC_SCALE: Scale = Scale {
    bits: DAQ_BITS as u8,
    per_code: CONDITIONER_UM_PER_V * DAQ_RANGE_V / (1u32 << (DAQ_BITS - 1)) as f64,
    offset: -CONDITIONER_UM_PER_V * DAQ_RANGE_V,
};

/// `x` on the grid of `scale`: the value of its nearest code (clamped to
/// the converter's range).
#[inline(always)]
fn convert(scale: &Scale, x: f64) -> f64 {
    scale.from_code(scale.to_code(x))
}

/// 1.5·2⁵²: `(x + M) − M` is x rounded to the nearest integer, ties to
/// even, for |x| < 2⁵¹ (the sum lies where one ulp is 1), in two additions
/// instead of a float-to-integer round trip.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;

/// x rounded to the nearest integer, ties to even; exact for |x| < 2⁵¹
/// (callers check that range and the ties they must not take).
#[inline(always)]
fn nearest(x: f64) -> f64 {
    (x + ROUND_MAGIC) - ROUND_MAGIC
}

/// How far from the nearest integer a code's quotient may lie for
/// [`code_fast`] to take it: 0.5 less 10⁻⁶. The quotient by a
/// multiplication with 1/per_code and the one by the division differ by
/// under 1.5·2⁻⁵²·|q| ≤ 2·10⁻¹¹ for |q| ≤ 2¹⁷ (the converters' codes), so
/// both have the same nearest integer when one lies more than 10⁻⁶ away
/// from a half-integer, and both the protocol's rounding half away from
/// zero and [`nearest`] give it.
const CODE_MARGIN: f64 = 0.5 - 1e-6;

/// The code [`Scale::to_code`] gives for `x`, as a float, when the quotient
/// `(x − offset)·inv` (`inv` ≈ 1/per_code) is clear of a rounding tie and
/// inside the code range; `None` otherwise (the caller then divides). No
/// division and no float-integer conversion on the sample path:
/// the same codes, the check off the dependency chain.
#[inline(always)]
fn code_fast(scale: &Scale, inv: f64, x: f64) -> Option<f64> {
    let q = (x - scale.offset) * inv;
    let c = nearest(q);
    if (q - c).abs() < CODE_MARGIN && c >= 0.0 && c <= f64::from(scale.max_code()) {
        Some(c)
    } else {
        None
    }
}

/// [`convert`] through [`code_fast`] where it applies: the same bits
/// (`from_code` of the same code is `offset + code·per_code`).
#[inline(always)]
fn convert_fast(scale: &Scale, inv: f64, x: f64) -> f64 {
    match code_fast(scale, inv, x) {
        Some(c) => scale.offset + c * scale.per_code,
        None => convert(scale, x),
    }
}

/// 1/per_code of [`DAC_SCALE`] (any value within an ulp or two does:
/// [`code_fast`] checks its margin).
const DAC_INV: f64 = 1.0 / DAC_SCALE.per_code;
/// 1/per_code of [`ADC_SCALE`].
const ADC_INV: f64 = 1.0 / ADC_SCALE.per_code;

/// The sensor and the DAQ input: `y` rounded to the sensor's resolution,
/// then to the ADC's grid, as `convert(ADC, quantise(y, ..))` gives it.
/// The resolution's rounding by [`nearest`] where the product is clear of
/// a tie (ties to even and half away from zero differ only there, and a
/// zero's sign does not survive the ADC's offset), the code by
/// [`code_fast`]; the exact path otherwise.
#[inline(always)]
fn sense(y: f64) -> f64 {
    const INV_RES: f64 = 1.0 / SENSOR_RESOLUTION_UM;
    let s = y * INV_RES;
    let m = nearest(s);
    if (s - m).abs() < 0.5
        && let Some(c) = code_fast(&ADC_SCALE, ADC_INV, m * SENSOR_RESOLUTION_UM)
    {
        return ADC_SCALE.offset + c * ADC_SCALE.per_code;
    }
    convert(&ADC_SCALE, quantise(y, SENSOR_RESOLUTION_UM, INV_RES))
}

/// `xₙ`'s sum of [`Sample`] as the hᵢ come: `n += Wᵢ hᵢ`, in order.
struct Fold<'a> {
    n: [f64; 2],
    w: core::slice::Iter<'a, [f64; 2]>,
    last: f64,
}

impl PathSink for Fold<'_> {
    #[inline(always)]
    fn put(&mut self, h: f64) {
        if let Some(w) = self.w.next() {
            self.n[0] += w[0] * h;
            self.n[1] += w[1] * h;
        }
        self.last = h;
    }

    /// The same sums in the same order as `put` of each, the weights'
    /// bounds checked once.
    #[inline(always)]
    fn put_all<const N: usize>(&mut self, h: &[f64; N]) {
        let w = self.w.as_slice();
        let Some((head, rest)) = w.split_first_chunk::<N>() else {
            for &h in h {
                self.put(h);
            }
            return;
        };
        let [mut n0, mut n1] = self.n;
        for (w, &h) in head.iter().zip(h) {
            n0 += w[0] * h;
            n1 += w[1] * h;
        }
        self.n = [n0, n1];
        self.w = rest.iter();
        if let Some(&h) = h.last() {
            self.last = h;
        }
    }
}

impl SimStage {
    /// Builds the stage of `cfg` at rest, sampled every `ts`, with
    /// [`SUBSTEPS`] sub-steps and the calibrated mechanics.
    pub fn new(cfg: &StageConfig, ts: f64) -> Result<Self, ConfigError> {
        Self::with(cfg, ts, SUBSTEPS, &PS1H80_MECHANICS)
    }

    /// As [`SimStage::new`] with `substeps` sub-steps a sample (1..=1024; for
    /// the convergence test).
    pub fn with_substeps(cfg: &StageConfig, ts: f64, substeps: usize) -> Result<Self, ConfigError> {
        Self::with(cfg, ts, substeps, &PS1H80_MECHANICS)
    }

    /// As [`SimStage::new`] with other mechanics (for calibration).
    pub fn with(
        cfg: &StageConfig,
        ts: f64,
        substeps: usize,
        mech: &Mechanics,
    ) -> Result<Self, ConfigError> {
        let chain = Chain {
            mechanics: *mech,
            ..Chain::PS1H80
        };
        Self::with_chain(cfg, ts, substeps, &chain)
    }

    /// As [`SimStage::new`] with another [`Chain`] (for calibration and
    /// diagnosis: one part changed or switched off at a time).
    pub fn with_chain(
        cfg: &StageConfig,
        ts: f64,
        substeps: usize,
        chain: &Chain,
    ) -> Result<Self, ConfigError> {
        let mech = &chain.mechanics;
        cfg.validate()?;
        if !(ts.is_finite() && ts > 0.0) {
            return Err(ConfigError::OutOfRange {
                path: "run.sample_time_s".into(),
                value: ts,
                range: "(0, inf)".into(),
                equation: "",
            });
        }
        if !(1..=MAX_SUBSTEPS).contains(&substeps) {
            return Err(ConfigError::OutOfRange {
                path: "stage.substeps".into(),
                value: substeps as f64,
                range: alloc::format!("1..={MAX_SUBSTEPS}"),
                equation: "",
            });
        }
        for (name, x) in [
            ("wn_rad_s", mech.wn_rad_s),
            ("zeta", mech.zeta),
            ("gain_um_per_v", mech.gain_um_per_v),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(ConfigError::OutOfRange {
                    path: alloc::format!("stage.mechanics.{name}"),
                    value: x,
                    range: "(0, inf)".into(),
                    equation: "",
                });
            }
        }
        if cfg.model.is_some() {
            return Err(ConfigError::invalid(
                "stage.model",
                "only the nominal preset is an ARX model (2.1); the ps1h80 stage is a physical chain (use preset = \"nominal\")",
            ));
        }
        let (lo, hi) = cfg.u_range();
        if hi <= AMP_RANGE_V.0 {
            return Err(ConfigError::OutOfRange {
                path: "stage.u_max_v".into(),
                value: hi,
                range: "(0, inf): the ps1h80 amplifier gives 0 to 150 V".into(),
                equation: "",
            });
        }
        let v_max = HYSTERESIS_V_MAX;
        let kind = cfg.hysteresis.unwrap_or(HysteresisKind::PrandtlIshlinskii);
        let hyst = Hysteresis::new(kind, cfg, v_max)?;
        // `hysteresis = "none"`: the linear stage at the small-signal gain,
        // the gain the identification of Sec. 2.3.2 sees (K_lin·K ≈ 0.46 µm/V,
        // (2.2)'s), not the major loop's K (0.72 µm/V, 1.55 times the model:
        // beyond what DSMC, DISMC or MPC designed on (2.2) tolerate).
        let gain = if kind == HysteresisKind::None {
            mech.gain_um_per_v * small_signal_fraction()
        } else {
            mech.gain_um_per_v
        };
        let creep = if cfg.creep.unwrap_or(true) {
            let p = cfg.creep_model.clone().unwrap_or_default();
            Some(Creep::new(&p, ts)?)
        } else {
            None
        };
        if chain.amp_bandwidth_hz.is_nan() || chain.amp_bandwidth_hz <= 0.0 {
            return Err(ConfigError::OutOfRange {
                path: "stage.amp_bandwidth_hz".into(),
                value: chain.amp_bandwidth_hz,
                range: "(0, inf]".into(),
                equation: "",
            });
        }
        // No pole: a time constant far below every sub-step (0.1 ns).
        let tau = if chain.amp_bandwidth_hz.is_finite() {
            1.0 / (core::f64::consts::TAU * chain.amp_bandwidth_hz)
        } else {
            1e-10
        };
        let mut disc = alloc::vec::Vec::with_capacity(substeps);
        let mut t0 = 0.0;
        for i in 1..=substeps {
            let t1 = substep_grid(i, substeps, ts, tau);
            disc.push((Discrete::new(mech, t1 - t0, tau), libm::exp(-t1 / tau)));
            t0 = t1;
        }
        let sample = Sample::fold(&disc, gain);
        let mut s = Self {
            sample,
            hyst,
            creep,
            x: [0.0; 2],
            v: 0.0,
            h: 0.0,
            k: 0,
            ts,
            forces: cfg.disturbance.clone(),
            hit: (0, 0.0),
            noise: cfg.noise_um.unwrap_or(PS1H80_NOISE_UM),
            rng: Rng::stream(cfg.seed, STREAM_SENSOR),
            range: (lo, hi),
            quantise: chain.quantise,
            colour: {
                let rho = if chain.noise_corner_hz.is_finite() {
                    libm::exp(-core::f64::consts::TAU * chain.noise_corner_hz * ts)
                } else {
                    0.0
                };
                (rho, libm::sqrt(1.0 - rho * rho), 0.0)
            },
            amp_noise: (chain.amp_noise_v, Rng::stream(cfg.seed, STREAM_AMPLIFIER)),
        };
        s.h = s.hyst.update(0.0);
        Ok(s)
    }

    /// The true position (before the sensor), µm.
    pub fn position_um(&self) -> f64 {
        self.x[0]
    }

    /// The amplifier's output voltage, V.
    pub fn amplifier_v(&self) -> f64 {
        self.v
    }

    /// The effective voltage out of hysteresis and creep, V.
    pub fn effective_v(&self) -> f64 {
        self.h + self.creep.as_ref().map_or(0.0, Creep::output)
    }

    fn force(&self) -> f64 {
        let t = self.k as f64 * self.ts;
        let mut f = 0.0;
        for d in &self.forces {
            f += d.value(t);
        }
        if self.k < self.hit.0 {
            f += self.hit.1;
        }
        f
    }
}

impl Stage for SimStage {
    fn info(&self) -> StageInfo {
        StageInfo {
            name: "sim:ps1h80",
            limits: StageLimits {
                u_min_v: self.range.0,
                u_max_v: self.range.1,
                u_safe_v: self.range.0.max(0.0).min(self.range.1),
                slew_v_per_s: PS1H80_SLEW_V_PER_S,
                y_min_um: PS1H80_TRAVEL_UM.0,
                y_max_um: PS1H80_TRAVEL_UM.1,
            },
            timing: super::StageTiming::Simulated,
        }
    }

    #[inline(always)]
    fn read(&mut self) -> Result<f64, StageError> {
        let mut y = self.x[0];
        if self.noise > 0.0 {
            let w = self.rng.normal();
            let (rho, scale, n) = self.colour;
            let n = if rho > 0.0 { rho * n + scale * w } else { w };
            self.colour.2 = n;
            y += self.noise * n;
        }
        let y = if self.quantise { sense(y) } else { y };
        if y.is_finite() {
            Ok(y)
        } else {
            Err(StageError::NotFinite)
        }
    }

    #[inline]
    fn write(&mut self, u_v: f64) -> Result<(), StageError> {
        if !u_v.is_finite() {
            return Err(StageError::NotFinite);
        }
        let dac = if self.quantise {
            convert_fast(&DAC_SCALE, DAC_INV, u_v)
        } else {
            u_v
        };
        let dac = if self.amp_noise.0 > 0.0 {
            dac + self.amp_noise.0 * self.amp_noise.1.normal()
        } else {
            dac
        };
        let target = dac.clamp(AMP_RANGE_V.0, AMP_RANGE_V.1);
        let f = self.force();
        let c = self.creep.as_ref().map_or(0.0, Creep::output);
        // The amplifier's exponential towards `target`, sampled at the
        // sub-step ends, through the hysteresis in order (see [`Sample`]);
        // then the folded mechanics, whose n + 1 terms do not wait on each
        // other.
        // Each hᵢ goes into the sum as it comes, in order (h₀ first).
        let dv = self.v - target;
        let m = &self.sample;
        let [x0, x1] = self.x;
        let mut fold = Fold {
            n: [
                m.phi[0][0] * x0 + m.phi[0][1] * x1 + (m.gc[0] * c + m.gf[0] * f),
                m.phi[1][0] * x0 + m.phi[1][1] * x1 + (m.gc[1] * c + m.gf[1] * f),
            ],
            w: m.w.iter(),
            last: self.h,
        };
        fold.put(self.h);
        self.hyst.update_path(target, dv, &m.decay, &mut fold);
        let Fold {
            n: [n0, n1],
            last: h_end,
            ..
        } = fold;
        if let Some(cr) = &mut self.creep {
            cr.update(h_end);
        }
        self.x = [n0, n1];
        let decay = m.decay.as_slice();
        self.v = target + dv * decay[decay.len() - 1];
        self.h = h_end;
        self.k += 1;
        Ok(())
    }

    fn concrete(&mut self) -> Option<super::Concrete<'_>> {
        Some(super::Concrete::Sim(self))
    }

    fn hit(&mut self, amplitude_um: f64, duration_s: f64) -> bool {
        if !(amplitude_um.is_finite() && duration_s.is_finite()) {
            return false;
        }
        let width = libm::round(duration_s / self.ts).max(1.0);
        let width = if width < 1e9 {
            width as usize
        } else {
            1_000_000_000
        };
        self.hit = (self.k + width, amplitude_um);
        true
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn linear() -> StageConfig {
        StageConfig {
            hysteresis: Some(HysteresisKind::None),
            creep: Some(false),
            noise_um: Some(0.0),
            ..StageConfig::default()
        }
    }

    /// The sub-step grid ends at Ts, increases, and splits the amplifier's
    /// move into equal parts.
    #[test]
    fn substep_grid_equal_moves() {
        let (ts, tau) = (5e-4, 1.0 / (core::f64::consts::TAU * AMP_BANDWIDTH_HZ));
        let n = 8;
        let t: alloc::vec::Vec<f64> = (0..=n)
            .map(|i| {
                if i == 0 {
                    0.0
                } else {
                    substep_grid(i, n, ts, tau)
                }
            })
            .collect();
        assert_eq!(t[n], ts);
        let moved = |t: f64| 1.0 - libm::exp(-t / tau);
        for w in t.windows(2) {
            assert!(w[1] > w[0]);
            let part = (moved(w[1]) - moved(w[0])) / moved(ts);
            assert!((part - 1.0 / n as f64).abs() < 1e-12, "{part}");
        }
    }

    /// The converters without a division give the codes of the division,
    /// bit for bit: on random values over and beyond the ranges, on the
    /// exact ties of the sensor's rounding and of both converters' codes,
    /// next to them, at ±0, ±∞, NaN and huge values.
    #[test]
    fn fast_conversions_are_exact() {
        let exact_sense = |y: f64| {
            convert(
                &ADC_SCALE,
                quantise(y, SENSOR_RESOLUTION_UM, 1.0 / SENSOR_RESOLUTION_UM),
            )
        };
        let mut xs = alloc::vec![
            0.0,
            -0.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            1e300,
            -1e300,
            4.0e15,
            -4.0e15,
            9.1e15,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
        ];
        let mut rng = crate::rng::Rng::new(11);
        for _ in 0..200_000 {
            xs.push(rng.range(-250.0, 250.0));
            xs.push(rng.range(-1e-3, 1e-3));
        }
        // Ties and their neighbours: the sensor's half-steps, the codes' half-steps.
        for c in (-70_000..70_000).step_by(7) {
            let half = f64::from(c) + 0.5;
            for x in [
                half * SENSOR_RESOLUTION_UM,
                half / (1.0 / SENSOR_RESOLUTION_UM),
                ADC_SCALE.offset + half * ADC_SCALE.per_code,
                DAC_SCALE.offset + half * DAC_SCALE.per_code,
            ] {
                xs.push(x);
                xs.push(f64::from_bits(x.to_bits() + 1));
                xs.push(f64::from_bits(x.to_bits().wrapping_sub(1)));
            }
        }
        for &x in &xs {
            assert_eq!(sense(x).to_bits(), exact_sense(x).to_bits(), "sense({x:e})");
            assert_eq!(
                convert_fast(&DAC_SCALE, DAC_INV, x).to_bits(),
                convert(&DAC_SCALE, x).to_bits(),
                "dac({x:e})"
            );
            assert_eq!(
                convert_fast(&ADC_SCALE, ADC_INV, x).to_bits(),
                convert(&ADC_SCALE, x).to_bits(),
                "adc({x:e})"
            );
        }
    }

    /// expm4 of a diagonal matrix gives the exponentials of its entries.
    #[test]
    fn expm_diagonal() {
        let mut m = [[0.0; 4]; 4];
        for (i, x) in [-1.0, 0.5, 2.0, -30.0].iter().enumerate() {
            m[i][i] = *x;
        }
        let e = expm4(&m);
        for (i, x) in [-1.0f64, 0.5, 2.0, -30.0].iter().enumerate() {
            let want = libm::exp(*x);
            assert!((e[i][i] - want).abs() <= 1e-13 * want.max(1e-300), "{i}");
        }
    }

    /// With the mechanics of (2.2) (THESIS-NOTES) the linear chain's sampled
    /// step response follows the ARX recursion (2.2) to within 0.4 µm on a
    /// 4.6 µm step (the difference is the 6 kHz amplifier pole and the
    /// quantisation), and settles at K·u.
    #[test]
    fn linear_chain_close_to_nominal() {
        let mech = Mechanics {
            wn_rad_s: core::f64::consts::TAU * 580.4,
            zeta: 0.295,
            // `hysteresis = "none"` runs at the small-signal fraction of K.
            gain_um_per_v: 0.4646 / small_signal_fraction(),
        };
        let mut s = SimStage::with(&linear(), 5e-4, SUBSTEPS, &mech).unwrap();
        let (mut y0, mut y1, mut u1) = (0.0, 0.0, 0.0);
        let u = 10.0;
        for _ in 0..40 {
            let y = s.read().unwrap();
            assert!((y - y0).abs() < 0.4, "{y} vs {y0}");
            s.write(u).unwrap();
            let next = -0.1993 * y0 - 0.3411 * y1 + 0.4283 * u + 0.2873 * u1;
            y1 = y0;
            y0 = next;
            u1 = u;
        }
        // Static gain 0.4646 µm/V (within the DAQ and sensor quantisation).
        let y = s.read().unwrap();
        assert!((y - 4.646).abs() < 0.01, "{y}");
    }

    /// A static force of A µm deflects the stage by A µm.
    #[test]
    fn static_force_deflects_by_its_amplitude() {
        let mut cfg = linear();
        cfg.disturbance.push(super::super::DisturbanceConfig {
            kind: super::super::DisturbanceKind::Step,
            at_s: 0.0,
            amplitude_um: 0.5,
            duration_s: 0.01,
            frequency_hz: 1.0,
        });
        let mut s = SimStage::new(&cfg, 5e-4).unwrap();
        for _ in 0..100 {
            s.write(0.0).unwrap();
        }
        assert!((s.position_um() - 0.5).abs() < 1e-9, "{}", s.position_um());
    }

    /// The amplifier saturates at 150 V whatever u asks for.
    #[test]
    fn amplifier_saturates() {
        let mut cfg = linear();
        cfg.u_max_v = Some(500.0);
        let mut s = SimStage::new(&cfg, 5e-4).unwrap();
        for _ in 0..50 {
            s.write(400.0).unwrap();
        }
        assert!(s.amplifier_v() <= 150.0 && s.amplifier_v() > 149.9);
    }

    /// Non-positive upper range is refused with its key.
    #[test]
    fn bad_range_refused() {
        let mut cfg = linear();
        cfg.u_max_v = Some(-1.0);
        cfg.u_min_v = Some(-5.0);
        assert_eq!(
            SimStage::new(&cfg, 5e-4).unwrap_err().path(),
            "stage.u_max_v"
        );
    }
}
