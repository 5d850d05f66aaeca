//! Closed-loop analysis of the laws on the nominal model (2.1).
//!
//! Every linear law is written as a two-degree-of-freedom controller
//! `R(q) u_k = T(q) y_{d,k} − S(q) y_k` in the backward shift q = z⁻¹ (T may
//! hold positive powers of z: reference preview). On the nominal plant
//! `A y = B (u + p_in)`, measured as `y + p_out`, the closed loop is
//!
//! - characteristic polynomial `P = A R + B S` — (2.52)/(2.56) for the NMSS
//!   laws, where `R = (1 − q)L`, `S = (1 − q)S_mpc + K_I`;
//! - `W_c = B T / P` (2.49), `W_pin = B R / P` (2.50), `W_pout = A R / P` (2.51).
//!
//! The laws and their R, S, T:
//! - `pid` (3.109): `R = 1 − q`, `S = T = (K_P + K_D) + (K_I − K_P − 2K_D) q + K_D q²`.
//! - `fopid` (4.19)–(4.23): `R = 1 − q`, `S = T = (1 − q)(K_P + K_D G(q)) + K_I F(q)`
//!   with G the Grünwald-Letnikov sum (4.4) and F the recursive integral's
//!   increment (4.17) (exact from the first sample, the history being at
//!   rest); with `foi = "short-memory"`, `R = 1`, `S = T = K_P + K_D G + K_I W(q)`,
//!   W the truncated (4.11). Degree ≈ N: one root per sample of memory. The
//!   weights use the law's `time_base` (Ts = 1 for `"samples"`, the default).
//! - `mpc`, `pseudo-mpc` (2.43): `R = (1 − q)L − q_p(1 − q)(2 − q)B`,
//!   `S = (1 − q)S + K_I + q_p(1 − q)(2 − q)A`, `T = K_I − (1 − q)Σ r_i q^{−i}`;
//!   the q_p terms are the disturbance estimate p̂_k = (2 − q)(A y − B u)
//!   (2.16)–(2.17): they cancel in P (so P is (2.52)) and shape only the
//!   disturbance responses. For the pseudo MPC, R's r_i are the RLS estimate
//!   r̂_0 (zero) at the start of a run; they never move the poles.
//! - the one-step inversion laws `dsmc` (its linear part, K_sw = 0), `dismc`,
//!   `dfismc` (α and K_I fixed): `b1 u_k = y_{d,k+1} + Σ a_i y_{k−i+1} −
//!   Σ_{j≥2} b_j u_{k−j+1} − p̂_k + (N/D) e_k`, which gives
//!   `R = D q⁻¹(1 − q)² B`, `T = D q⁻¹ + N`, `S = D q⁻¹ − D q⁻¹(1 − q)² A + N`
//!   and `P = B T`: W_c = 1 (perfect tracking with one sample of preview),
//!   the error obeys `T e = 0` (its error dynamics: (3.19), (3.46), (4.49)),
//!   and the zeros of B are closed-loop poles (the law inverts the plant, so a
//!   model with a zero outside the unit circle gives an unbounded u).
//!
//! For `dsmc` and `ppf-dsmc` the switching term makes the law nonlinear; the
//! report gives the numbers of Theorems 3.1 and 3.3 instead: the
//! quasi-sliding band and the error bound (3.11)–(3.12), the K_sw window
//! (3.71)–(3.73), the initial-zone check, the offset (3.55).

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec;
use alloc::vec::Vec;
use core::f64::consts::{FRAC_1_SQRT_2, PI};

use serde::Serialize;

use crate::control::{self, dfismc, dismc, fractional, mpc, ppf_dsmc, pseudo_mpc};
use crate::error::ConfigError;
use crate::experiment::Experiment;
use crate::model::ArxModel;
use crate::params::{ParamKind, ParamReader, Value};
use crate::stage::Preset;

pub mod poly;

pub use poly::{Complex, Poly, from_roots, roots};

/// What the analysis is asked for besides the experiment.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Options {
    /// ε of (3.6), the bound on the disturbance-estimate error |p̃_k|, µm:
    /// used by the DSMC and PPF-DSMC numbers. 0 is the nominal plant.
    pub epsilon_um: f64,
    /// Points of the frequency grid (log-spaced from `f_min_hz` to Nyquist).
    pub points: usize,
    /// Lowest frequency of the grid, Hz.
    pub f_min_hz: f64,
    /// Length of the impulse responses, samples.
    pub impulse_samples: usize,
    /// Pseudo MPC: analyse with the RLS estimate r̂ reached at the END of a
    /// run of the experiment (on its own stage) instead of r̂_0 = 0.
    pub adapted: bool,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            epsilon_um: 0.0,
            points: 200,
            f_min_hz: 1.0,
            impulse_samples: 200,
            adapted: false,
        }
    }
}

impl Options {
    /// Checks every option.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.epsilon_um.is_finite() && self.epsilon_um >= 0.0) {
            return Err(ConfigError::OutOfRange {
                path: "analysis.epsilon_um".into(),
                value: self.epsilon_um,
                range: "[0, inf)".into(),
                equation: "(3.6)",
            });
        }
        if !(2..=100_000).contains(&self.points) {
            return Err(ConfigError::OutOfRange {
                path: "analysis.points".into(),
                value: self.points as f64,
                range: "2..=100000".into(),
                equation: "",
            });
        }
        if !(self.f_min_hz.is_finite() && self.f_min_hz > 0.0) {
            return Err(ConfigError::OutOfRange {
                path: "analysis.f_min_hz".into(),
                value: self.f_min_hz,
                range: "(0, Nyquist)".into(),
                equation: "",
            });
        }
        if self.impulse_samples > 1_000_000 {
            return Err(ConfigError::OutOfRange {
                path: "analysis.impulse_samples".into(),
                value: self.impulse_samples as f64,
                range: "0..=1000000".into(),
                equation: "",
            });
        }
        Ok(())
    }
}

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

/// The linear closed loop of a law on the nominal model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClosedLoop {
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

impl ClosedLoop {
    fn from_rst(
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

/// The numbers of Theorem 3.1 for DSMC (3.1)–(3.12).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DsmcBounds {
    /// ε of (3.6), µm.
    pub epsilon_um: f64,
    /// K_sw, µm.
    pub k_sw: f64,
    /// γ = K_sw − ε (3.8); the theorem needs γ > 0.
    pub gamma_um: f64,
    /// True when γ > 0.
    pub theorem_applies: bool,
    /// The quasi-sliding band |S| < 2ε + γ (3.11), µm.
    pub band_um: f64,
    /// The ultimate error bound (2ε + γ)/(1 − λ) (3.12), µm.
    pub error_bound_um: f64,
}

/// The numbers of Theorem 3.3 for PPF-DSMC (3.47)–(3.108).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PpfBounds {
    /// `modified` or `conventional`.
    pub zone: &'static str,
    /// ε of (3.72), µm.
    pub epsilon_um: f64,
    /// K_sw, µm.
    pub k_sw: f64,
    /// K_min = ε + γ (3.72), µm.
    pub k_sw_min: f64,
    /// K_max (3.73), µm.
    pub k_sw_max: f64,
    /// True when K_min < K_max (the window (3.71) exists).
    pub window_open: bool,
    /// True when K_min < K_sw < K_max.
    pub k_sw_in_window: bool,
    /// e_0 = y_{d,0} (the stage starts at rest), µm.
    pub e0_um: f64,
    /// The initial zone: `(−δ̲0 μ0 + γ, δ̄0 μ0 − γ)` (Theorem 3.3), or
    /// `(−δ̲ μ0, δ̄ μ0)` (3.50) for the conventional zone, µm.
    pub initial_zone_um: [f64; 2],
    /// True when e_0 lies inside it.
    pub initial_zone_ok: bool,
    /// The zone at k → ∞, µm: `(−μ∞ + γ, μ∞ − γ)` (modified) or `(−δ̲ μ∞, δ̄ μ∞)`.
    pub final_zone_um: [f64; 2],
    /// Θ_min, Θ_max (3.95)–(3.96).
    pub theta: [f64; 2],
    /// The QSMB (3.76)–(3.77) at steady state with e = 0 (τ = δ̲/δ̄, Θ and Γ
    /// at their limits): [QSMB_N, QSMB_P]; QSMB_P is infinite (null) when
    /// Γ ≤ 2 K_sw Θ.
    pub steady_qsmb: [Option<f64>; 2],
    /// The steady-state offset μ∞(δ̄ − δ̲)/2 of the conventional zone (3.55),
    /// 0 for the modified zone (3.62), µm.
    pub offset_um: f64,
}

/// Everything the analysis says about one experiment's controller.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// The controller's kind.
    pub controller: String,
    /// Ts, s.
    pub sample_time_s: f64,
    /// The nominal model analysed on.
    pub model: ArxModel,
    /// Where the model comes from: `controller.model`, `stage.model` or `(2.2)`.
    pub model_source: String,
    /// The nominal model's own poles (roots of A).
    pub plant_poles: Vec<Complex>,
    /// The nominal model's zeros (roots of B).
    pub plant_zeros: Vec<Complex>,
    /// The linear closed loop, for the linear laws.
    pub closed_loop: Option<ClosedLoop>,
    /// The error dynamics.
    pub error_dynamics: Option<ErrorDynamics>,
    /// Theorem 3.1's numbers (dsmc).
    pub dsmc: Option<DsmcBounds>,
    /// Theorem 3.3's numbers (ppf-dsmc).
    pub ppf_dsmc: Option<PpfBounds>,
    /// What the analysis assumed or could not do.
    pub notes: Vec<String>,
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

fn real(table: &crate::params::Params, info: &control::LawInfo, name: &str) -> f64 {
    if let Some(x) = table.get(name).and_then(Value::as_f64) {
        return x;
    }
    info.params
        .iter()
        .find(|p| p.name == name)
        .and_then(|p| match p.kind {
            ParamKind::Real { default, .. } => Some(default),
            ParamKind::Int { default, .. } => Some(default as f64),
            _ => None,
        })
        .unwrap_or(f64::NAN)
}

fn string(table: &crate::params::Params, info: &control::LawInfo, name: &str) -> String {
    if let Some(Value::Str(s)) = table.get(name) {
        return s.clone();
    }
    info.params
        .iter()
        .find(|p| p.name == name)
        .and_then(|p| match p.kind {
            ParamKind::Choice { default, .. } => Some(default.to_string()),
            _ => None,
        })
        .unwrap_or_default()
}

fn bool_of(table: &crate::params::Params, name: &str) -> bool {
    matches!(
        table.get(name),
        Some(Value::Bool(true)) | Some(Value::Table(_))
    )
}

/// The nominal model of the experiment and where it comes from: a
/// model-based law's `controller.model`; otherwise the `nominal` stage's
/// `stage.model`; otherwise (2.2).
fn nominal_model(exp: &Experiment, uses_model: bool) -> Result<(ArxModel, String), ConfigError> {
    let table = &exp.file.controller;
    if uses_model {
        let mut r = ParamReader::new(table, "controller", &[]);
        let m = ArxModel::read(&mut r)?;
        let src = if table.contains_key("model") {
            "controller.model"
        } else {
            "(2.2)"
        };
        return Ok((m, src.to_string()));
    }
    if let Some(m) = &exp.file.stage.model
        && exp.file.stage.preset == Preset::Nominal
    {
        return Ok((m.clone(), "stage.model".to_string()));
    }
    Ok((ArxModel::thesis(), "(2.2)".to_string()))
}

/// The RST polynomials of the one-step inversion laws for a feedback term
/// `(N/D) e_k` (module doc).
fn inversion_rst(model: &ArxModel, n: &Poly, d: &Poly) -> (Poly, Poly, Poly) {
    let a = Poly::a_of(&model.a);
    let b = Poly::b_of(&model.b);
    let qinv = Poly::monomial(1.0, -1);
    let delta2 = Poly::delta().mul(&Poly::delta());
    let dq = d.mul(&qinv);
    let r = dq.mul(&delta2).mul(&b);
    let t = dq.add(n);
    let s = dq.sub(&dq.mul(&delta2).mul(&a)).add(n);
    (r, s, t)
}

/// The RST polynomials of an NMSS law (2.43) with the disturbance-estimate
/// gain q_p (module doc).
fn nmss_rst(model: &ArxModel, p: &mpc::Rst) -> (Poly, Poly, Poly) {
    let a = Poly::a_of(&model.a);
    let b = Poly::b_of(&model.b);
    let delta = Poly::delta();
    let est = delta.mul(&Poly::new(&[2.0, -1.0])).scale(p.q_p);
    let l = Poly::new(&p.l);
    let s_mpc = Poly::new(&p.s);
    let r = delta.mul(&l).sub(&est.mul(&b));
    let s = delta
        .mul(&s_mpc)
        .add(&Poly::constant(p.k_i))
        .add(&est.mul(&a));
    // Σ r_i y_{d,k+i} = Σ r_i q^{−i} y_{d,k}.
    let mut pre = Poly::constant(0.0);
    for (i, ri) in p.r.iter().enumerate() {
        pre = pre.add(&Poly::monomial(*ri, -(i as i32 + 1)));
    }
    let t = Poly::constant(p.k_i).sub(&delta.mul(&pre));
    (r, s, t)
}

/// The longest fractional memory N (`controller.memory` of `fopid` and
/// `dfismc`) an analysis takes: the closed loop's characteristic polynomial
/// then has degree ≈ N + n, whose roots take about a second at N = 1000.
pub const MAX_ANALYSIS_MEMORY: usize = 1000;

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
fn error_of_loop(cl: &ClosedLoop, samples: usize) -> ErrorDynamics {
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

/// Analyses a validated experiment's controller on the nominal model.
pub fn analyze(exp: &Experiment, o: &Options) -> Result<Report, ConfigError> {
    o.validate()?;
    let kind = exp.controller_kind();
    let info = control::law(&kind).ok_or_else(|| {
        ConfigError::invalid("controller.kind", format!("unknown controller \"{kind}\""))
    })?;
    let table = &exp.file.controller;
    let uses_model = info.params.iter().any(|p| p.name == "model");
    let (model, model_source) = nominal_model(exp, uses_model)?;
    let ts = exp.ts;
    let mut notes = Vec::new();
    let mut closed_loop = None;
    let mut error_dynamics = None;
    let mut dsmc_bounds = None;
    let mut ppf = None;
    let num = |name: &str| real(table, info, name);
    // The work bound of an analysis: a fractional law's polynomials have
    // degree ≈ its memory N, and their roots cost O(N²)–O(N³) (N = 10000
    // took 36 s); refused past MAX_ANALYSIS_MEMORY, naming the key.
    if matches!(info.kind, "fopid" | "dfismc") && num("memory") > MAX_ANALYSIS_MEMORY as f64 {
        return Err(ConfigError::OutOfRange {
            path: "controller.memory".into(),
            value: num("memory"),
            range: format!(
                "1..={MAX_ANALYSIS_MEMORY} for the analysis (its polynomials have degree ≈ N; a run takes up to 10000)"
            ),
            equation: "(4.16)",
        });
    }
    let inversion = |n: Poly, d: Poly, eq: &str| {
        let (r, s, t) = inversion_rst(&model, &n, &d);
        ClosedLoop::from_rst(eq.to_string(), &model, r, s, t, ts, o)
    };
    match info.kind {
        "pid" => {
            let (kp, ki, kd) = (num("kp"), num("ki"), num("kd"));
            let c = Poly::new(&[kp + kd, ki - kp - 2.0 * kd, kd]);
            let cl = ClosedLoop::from_rst(
                "(3.109): (1 − q) u = C(q) e".into(),
                &model,
                Poly::delta(),
                c.clone(),
                c,
                ts,
                o,
            );
            error_dynamics = Some(error_of_loop(&cl, o.impulse_samples));
            closed_loop = Some(cl);
            if matches!(table.get("feedforward"), Some(Value::Str(f)) if f != "none") {
                notes.push(
                    "pid: the inverse Prandtl-Ishlinskii feedforward (Fig. 1.10) is nonlinear; the \
                     closed loop is the PID (3.109) alone on the nominal (linear) model"
                        .into(),
                );
            }
        }
        "mpc" => {
            let m = mpc::Mpc::new(
                &model,
                num("horizon") as usize,
                num("weight_x"),
                num("weight_u"),
            )?;
            let p = m.polynomials();
            let (r, s, t) = nmss_rst(&model, &p);
            let cl = ClosedLoop::from_rst("(2.43)–(2.52)".into(), &model, r, s, t, ts, o);
            error_dynamics = Some(error_of_loop(&cl, o.impulse_samples));
            closed_loop = Some(cl);
        }
        "pseudo-mpc" => {
            let poles = read_poles(table, &model)?;
            let m = pseudo_mpc::PseudoMpc::new(
                &model,
                num("horizon") as usize,
                &poles,
                num("rls_lambda"),
            )?;
            let mut p = m.polynomials();
            let eq = if o.adapted {
                // r̂ at the end of a run: the trace's last r_i (2.74); the
                // last finite one (a run that trips ends on NaN signal rows).
                let out = crate::runner::run(exp)?;
                let tr = &out.trace;
                for (i, ri) in p.r.iter_mut().enumerate() {
                    let name = format!("r_{}", i + 1);
                    if let Some(col) = tr.signal_names.iter().position(|n| *n == name)
                        && let Some(last) = tr.signals[col].iter().rev().find(|x| x.is_finite())
                    {
                        *ri = *last;
                    }
                }
                notes.push(format!(
                    "pseudo-mpc: W_c uses the RLS estimate r̂ at the end of a run of the experiment \
                     ({} samples on {}); the poles do not depend on it",
                    out.summary.samples, out.summary.stage
                ));
                "(2.43), (2.56)–(2.66) with r̂ at the end of the run"
            } else {
                notes.push(
                    "pseudo-mpc: W_c uses the RLS estimate r̂_0 = 0 of the start of a run; r̂ adapts \
                     on line (2.94) and changes W_c's numerator only, never the poles"
                        .into(),
                );
                "(2.43), (2.56)–(2.66) with r̂_0"
            };
            let (r, s, t) = nmss_rst(&model, &p);
            let cl = ClosedLoop::from_rst(eq.into(), &model, r, s, t, ts, o);
            error_dynamics = Some(error_of_loop(&cl, o.impulse_samples));
            closed_loop = Some(cl);
        }
        "dsmc" => {
            let (lambda, k_sw) = (num("lambda"), num("k_sw"));
            closed_loop = Some(inversion(
                Poly::constant(-lambda),
                Poly::constant(1.0),
                "(3.10) with K_sw = 0",
            ));
            error_dynamics = Some(ErrorDynamics::recursion(
                "(3.19): e_{k+1} = λ e_k + S_{k+1}",
                &[lambda],
                o.impulse_samples,
            ));
            let eps = o.epsilon_um;
            let gamma = k_sw - eps;
            let band = 2.0 * eps + gamma;
            dsmc_bounds = Some(DsmcBounds {
                epsilon_um: eps,
                k_sw,
                gamma_um: gamma,
                theorem_applies: gamma > 0.0,
                band_um: band,
                error_bound_um: band / (1.0 - lambda),
            });
            notes.push(
                "dsmc: the closed loop is the linear part (K_sw = 0); the switching term keeps |S| \
                 in the band (3.11) instead"
                    .into(),
            );
        }
        "dismc" => {
            let (ki, chi) = (num("ki"), num("chi"));
            let kt = ki * ts;
            // G = −[e − (1 − χ)(e + ε)]/(1 + K_I Ts), ε = K_I Ts e/(1 − q):
            // D = (1 + K_I Ts)(1 − q), N = −[χ(1 − q) − (1 − χ) K_I Ts].
            let d = Poly::delta().scale(1.0 + kt);
            let n = Poly::delta()
                .scale(chi)
                .sub(&Poly::constant((1.0 - chi) * kt))
                .scale(-1.0);
            closed_loop = Some(inversion(n, d, "(3.28)"));
            let [p1, p2] = dismc::poles(ki, chi, ts);
            // (z − p1)(z − p2): e_{k+1} = (p1 + p2) e_k − p1 p2 e_{k−1}.
            error_dynamics = Some(ErrorDynamics::recursion(
                "(3.46)",
                &[p1 + p2, -p1 * p2],
                o.impulse_samples,
            ));
        }
        "dfismc" => {
            let (ki, alpha) = (num("ki"), num("alpha"));
            let memory = num("memory") as usize;
            let c = dfismc::error_dynamics(ki, alpha, memory, ts);
            // e_{k+1} = Σ c_i e_{k−i} = −G e_k with G = −Σ c_i q^i, D = 1.
            let n = Poly::new(&c).scale(-1.0);
            closed_loop = Some(inversion(n, Poly::constant(1.0), "(4.48)"));
            error_dynamics = Some(ErrorDynamics::recursion("(4.49)", &c, o.impulse_samples));
            if bool_of(table, "fuzzy") {
                notes.push(format!(
                    "dfismc: fuzzy tuning (4.53)–(4.56) varies K_I and α with |e_k|; the analysis is \
                     at the fixed K_I = {ki}, α = {alpha} of the file"
                ));
            }
            notes.push(
                "dfismc: (4.49) holds once N samples have passed; the recursive integral (4.16) \
                 behaves as the exact one (4.11) before"
                    .into(),
            );
        }
        "ppf-dsmc" => {
            let zone = string(table, info, "zone");
            let p = ppf_dsmc::PpfParams {
                mu0: num("mu0"),
                mu_inf: num("mu_inf"),
                kappa: num("kappa"),
                delta_upper0: num("delta_upper0"),
                delta_lower0: num("delta_lower0"),
                lambda: num("lambda"),
                k_sw: num("k_sw"),
                gamma: num("gamma"),
                zone: if zone == "conventional" {
                    ppf_dsmc::Zone::Conventional
                } else {
                    ppf_dsmc::Zone::Modified
                },
            };
            ppf = Some(ppf_bounds(
                &p,
                o.epsilon_um,
                exp.file.reference.value(0, ts),
            ));
            notes.push(
                "ppf-dsmc: nonlinear (τ_k (3.64) and the switching term); no linear closed loop"
                    .into(),
            );
        }
        "fopid" => {
            let (kp, ki, kd) = (num("kp"), num("ki"), num("kd"));
            let (alpha, beta) = (num("alpha"), num("beta"));
            let memory = (num("memory") as usize).max(1);
            // The Ts of the weights: 1 for `time_base = "samples"` (the
            // default), the sample time for `"seconds"` (control::fopid).
            let ts = if string(table, info, "time_base") == "seconds" {
                ts
            } else {
                1.0
            };
            // u^fD = K_D Ts^{−β} Σ_{j=0}^{N} (−1)^j C(β, j) e_{k−j} (4.22), (4.4).
            let gl = fractional::gl_coefficients(beta, memory);
            let d = Poly::new(&gl).scale(kd * libm::pow(ts, -beta));
            let pd = d.add(&Poly::constant(kp));
            let (r, s, eq) = if string(table, info, "foi") == "short-memory" {
                // ζ_k = Σ_j Ω_j e_{k−N+j} (4.11) truncated: an FIR, R = 1.
                let w = fractional::omega(alpha, memory, ts);
                let fir: Vec<f64> = w.iter().rev().copied().collect();
                let s = pd.add(&Poly::new(&fir).scale(ki));
                (
                    Poly::constant(1.0),
                    s,
                    "(4.19)–(4.22), short-memory integral",
                )
            } else {
                // (1 − q) u^fI = K_I F(q) e (4.21): F from the increment
                // weights of (4.17), exact from k = 0 (history at rest).
                let v = fractional::increment_weights(alpha, memory, ts);
                let f: Vec<f64> = v.iter().rev().copied().collect();
                let s = Poly::delta().mul(&pd).add(&Poly::new(&f).scale(ki));
                (
                    Poly::delta(),
                    s,
                    "(4.19)–(4.23), recursive integral (4.16)–(4.17)",
                )
            };
            let cl = ClosedLoop::from_rst(eq.into(), &model, r, s.clone(), s, exp.ts, o);
            error_dynamics = Some(error_of_loop(&cl, o.impulse_samples));
            closed_loop = Some(cl);
        }
        _ => notes.push(format!("{}: no analysis for this law", info.kind)),
    }
    if let Some(cl) = &closed_loop
        && uses_model
        && matches!(info.kind, "dsmc" | "dismc" | "dfismc")
    {
        let zeros = Poly::b_of(&model.b).z_roots();
        if zeros.iter().any(|z| z.abs() >= 1.0) {
            notes.push(
                "the model has a zero outside the unit circle: the inversion law's u is unbounded \
                 (the zeros of B are closed-loop poles)"
                    .into(),
            );
        }
        if !cl.stable {
            notes.push("the closed loop is unstable on the nominal model".into());
        }
    }
    Ok(Report {
        controller: info.kind.to_string(),
        sample_time_s: ts,
        plant_poles: Poly::a_of(&model.a).z_roots(),
        plant_zeros: Poly::b_of(&model.b).z_roots(),
        model,
        model_source,
        closed_loop,
        error_dynamics,
        dsmc: dsmc_bounds,
        ppf_dsmc: ppf,
        notes,
    })
}

/// The pseudo MPC's `poles` list (validated by the experiment), or its default.
fn read_poles(
    table: &crate::params::Params,
    model: &ArxModel,
) -> Result<Vec<pseudo_mpc::Pole>, ConfigError> {
    let Some(Value::List(items)) = table.get("poles") else {
        return Ok(pseudo_mpc::default_poles(model));
    };
    items
        .iter()
        .enumerate()
        .map(|(i, v)| match v {
            Value::List(p) if p.len() == 2 => match (p[0].as_f64(), p[1].as_f64()) {
                (Some(re), Some(im)) => Ok(pseudo_mpc::Pole::Pair { re, im }),
                _ => Err(ConfigError::WrongType {
                    path: format!("controller.poles[{i}]"),
                    expected: "a number, or [re, im]",
                }),
            },
            other => {
                other
                    .as_f64()
                    .map(pseudo_mpc::Pole::Real)
                    .ok_or_else(|| ConfigError::WrongType {
                        path: format!("controller.poles[{i}]"),
                        expected: "a number, or [re, im]",
                    })
            }
        })
        .collect()
}

/// Theorem 3.3's numbers for the PPF-DSMC parameters `p`, ε and e_0.
pub fn ppf_bounds(p: &ppf_dsmc::PpfParams, epsilon: f64, e0: f64) -> PpfBounds {
    let modified = p.zone == ppf_dsmc::Zone::Modified;
    let (du, dl, mu0, g, lam) = (p.delta_upper0, p.delta_lower0, p.mu0, p.gamma, p.lambda);
    let k_sw_min = epsilon + g;
    let k_sw_max = p.k_sw_max();
    let initial = if modified {
        [-dl * mu0 + g, du * mu0 - g]
    } else {
        [-dl * mu0, du * mu0]
    };
    let final_zone = if modified {
        [-p.mu_inf + g, p.mu_inf - g]
    } else {
        [-dl * p.mu_inf, du * p.mu_inf]
    };
    // (3.95)–(3.96) with (δ̄ + δ̲) the initial values.
    let w0 = (du + dl) * mu0;
    let theta = [
        lam * g / (w0 - g) + 2.0 - lam,
        lam * (w0 - g) / g + 2.0 - lam,
    ];
    // Steady state with e = 0: τ = δ̲_∞/δ̄_∞ (3.64), Θ = λτ + 2 − λ (3.78),
    // Γ = (δ̄_∞ + δ̲_∞) μ∞ (3.98).
    let (d_up, d_lo) = if modified { (1.0, 1.0) } else { (du, dl) };
    let tau = d_lo / d_up;
    let th = lam * tau + 2.0 - lam;
    let gam = (d_up + d_lo) * p.mu_inf;
    let k = p.k_sw;
    let qn = -2.0 * k * th * th / (gam + 2.0 * k * th);
    let qp_den = gam - 2.0 * k * th;
    let qp = (qp_den > 0.0).then(|| 2.0 * k * th * th / qp_den);
    PpfBounds {
        zone: if modified { "modified" } else { "conventional" },
        epsilon_um: epsilon,
        k_sw: k,
        k_sw_min,
        k_sw_max,
        window_open: k_sw_min < k_sw_max,
        k_sw_in_window: k_sw_min < k && k < k_sw_max,
        e0_um: e0,
        initial_zone_ok: initial[0] < e0 && e0 < initial[1],
        initial_zone_um: initial,
        final_zone_um: final_zone,
        theta,
        steady_qsmb: [Some(qn), qp],
        offset_um: if modified {
            0.0
        } else {
            p.mu_inf * (du - dl) / 2.0
        },
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::experiment::ExperimentFile;

    fn exp(controller: &[(&str, Value)]) -> Experiment {
        let mut f = ExperimentFile::default();
        f.stage.preset = Preset::Nominal;
        f.controller = controller
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        Experiment::new(f).unwrap()
    }

    fn s(x: &str) -> Value {
        Value::Str(x.into())
    }

    /// PID's characteristic polynomial is A(1 − q) + B C (3.109) and W_c(1) = 1 (integral action).
    #[test]
    fn pid_polynomial() {
        let e = exp(&[("kind", s("pid"))]);
        let r = analyze(&e, &Options::default()).unwrap();
        let cl = r.closed_loop.unwrap();
        assert_eq!(cl.characteristic.hi(), 4);
        assert!((cl.dc_gain - 1.0).abs() < 1e-12);
        assert!(cl.stable, "{:?}", cl.poles);
        assert!(cl.bandwidth_hz.is_some());
    }

    /// DISMC: the full closed loop's poles are (3.46)'s two poles plus the zero of B.
    #[test]
    fn dismc_poles_are_346_and_b_zero() {
        let e = exp(&[
            ("kind", s("dismc")),
            ("ki", Value::Float(1000.0)),
            ("chi", Value::Float(0.8)),
        ]);
        let r = analyze(&e, &Options::default()).unwrap();
        let cl = r.closed_loop.unwrap();
        let want = [
            Complex::new(0.8, 0.0),
            Complex::new(1.0 / 1.5, 0.0),
            Complex::new(-0.2873 / 0.4283, 0.0),
        ];
        assert_eq!(cl.poles.len(), 3, "{:?}", cl.poles);
        for w in want {
            assert!(
                cl.poles.iter().any(|p| (*p - w).abs() < 1e-9),
                "{w:?} not in {:?}",
                cl.poles
            );
        }
        assert!((cl.dc_gain - 1.0).abs() < 1e-12);
        assert_eq!(cl.bandwidth_hz, None);
        let ed = r.error_dynamics.unwrap();
        assert!((ed.impulse[1] - (0.8 + 1.0 / 1.5)).abs() < 1e-12);
    }

    /// The inversion laws reject a constant and a ramp input disturbance: W_pin has (1 − q)².
    #[test]
    fn estimator_gives_double_zero_at_one() {
        let e = exp(&[("kind", s("dsmc")), ("lambda", Value::Float(0.5))]);
        let cl = analyze(&e, &Options::default())
            .unwrap()
            .closed_loop
            .unwrap();
        let (_, n_in, _) = cl.numerators();
        assert!(n_in.at_one().abs() < 1e-12);
        let lo = cl.frequency.wpin.magnitude_db[0];
        let hi = cl.frequency.wpin.magnitude_db[10];
        // 40 dB per decade at low frequency.
        let decades = libm::log10(cl.frequency.hz[10] / cl.frequency.hz[0]);
        assert!(
            ((hi - lo) / decades - 40.0).abs() < 0.5,
            "{}",
            (hi - lo) / decades
        );
    }

    /// Table 3.1's PPF-DSMC has an empty K_sw window (THESIS-NOTES) and e0 = 2 inside the initial zone.
    #[test]
    fn ppf_table_3_1_window_empty() {
        let b = ppf_bounds(&ppf_dsmc::PpfParams::table_3_1(), 0.0, 2.0);
        assert!(!b.window_open);
        assert!(b.initial_zone_ok);
        assert_eq!(b.offset_um, 0.0);
    }
}
