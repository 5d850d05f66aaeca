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
//! Each law's file gives its linear form through its registry entry
//! ([`LawInfo::linear`](crate::control::LawInfo::linear), a
//! [`Linear`](crate::control::linear::Linear)), in
//! one of these shapes ([`Form`]):
//! - R, S, T directly (`pid` (3.109), `fopid` (4.19)–(4.23));
//! - an NMSS law (2.43) (`mpc`, `pseudo-mpc`): `R = (1 − q)L − q_p(1 − q)(2 − q)B`,
//!   `S = (1 − q)S + K_I + q_p(1 − q)(2 − q)A`, `T = K_I − (1 − q)Σ r_i q^{−i}`;
//!   the q_p terms are the disturbance estimate p̂_k = (2 − q)(A y − B u)
//!   (2.16)–(2.17): they cancel in P (so P is (2.52)) and shape only the
//!   disturbance responses;
//! - a one-step inversion law (`dsmc` (its linear part, K_sw = 0), `dismc`,
//!   `dfismc` (α and K_I fixed)): `b1 u_k = y_{d,k+1} + Σ a_i y_{k−i+1} −
//!   Σ_{j≥2} b_j u_{k−j+1} − p̂_k + (N/D) e_k`, which gives
//!   `R = D q⁻¹(1 − q)² B`, `T = D q⁻¹ + N`, `S = D q⁻¹ − D q⁻¹(1 − q)² A + N`
//!   and `P = B T`: W_c = 1 (perfect tracking with one sample of preview),
//!   the error obeys `T e = 0` (its error dynamics: (3.19), (3.46), (4.49)),
//!   and the zeros of B are closed-loop poles (the law inverts the plant, so a
//!   model with a zero outside the unit circle gives an unbounded u);
//! - nonlinear (`ppf-dsmc`).
//!
//! For `dsmc` and `ppf-dsmc` the switching term makes the law nonlinear; the
//! report gives the numbers of Theorems 3.1 and 3.3 instead
//! ([`crate::control::theorems`]):
//! the quasi-sliding band and the error bound (3.11)–(3.12), the K_sw window
//! (3.71)–(3.73), the initial-zone check, the offset (3.55).
//!
//! Inside, one file per concern: `linear` (the shapes and their R, S, T),
//! `rst` (each shape's R, S and T), `response` (the closed loop's poles and
//! responses); the
//! polynomial arithmetic is [`crate::poly`].

use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

use serde::Serialize;

use crate::arx::ArxModel;
use crate::control::linear::{Form, LinearContext, RunEnd};
use crate::control::theorems::{DsmcBounds, PpfBounds};
use crate::control::{self};
use crate::error::ConfigError;
use crate::experiment::Experiment;
use crate::params::ParamReader;
use crate::poly::{Complex, Poly};
use crate::stage::Preset;

mod response;
mod rst;

pub use response::{Bode, ErrorDynamics, Frequency, LinearLoop, filter};

use response::error_of_loop;
use rst::{inversion_rst, nmss_rst};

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
    pub closed_loop: Option<LinearLoop>,
    /// The error dynamics.
    pub error_dynamics: Option<ErrorDynamics>,
    /// Theorem 3.1's numbers (dsmc).
    pub dsmc: Option<DsmcBounds>,
    /// Theorem 3.3's numbers (ppf-dsmc).
    pub ppf_dsmc: Option<PpfBounds>,
    /// What the analysis assumed or could not do.
    pub notes: Vec<String>,
}

/// The nominal model of the experiment and where it comes from: a
/// model-based law's `controller.model`; otherwise the `nominal` stage's
/// `stage.model`; otherwise (2.2).
fn nominal_model(exp: &Experiment, uses_model: bool) -> Result<(ArxModel, String), ConfigError> {
    let table = &exp.file().controller;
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
    if let Some(m) = &exp.file().stage.model
        && exp.file().stage.preset == Preset::Nominal
    {
        return Ok((m.clone(), "stage.model".to_string()));
    }
    Ok((ArxModel::thesis(), "(2.2)".to_string()))
}

/// A run of the experiment on its own stage, and the last finite value of
/// each of its signals.
fn run_end(exp: &Experiment) -> Result<RunEnd, ConfigError> {
    let out = crate::runner::run(exp)?;
    let last = (out.trace.signal_names.iter())
        .zip(&out.trace.signals)
        .filter_map(|(name, xs)| Some((name.clone(), *xs.iter().rev().find(|x| x.is_finite())?)))
        .collect();
    Ok(RunEnd {
        samples: out.summary.samples,
        stage: out.summary.stage.clone(),
        last,
    })
}

/// The longest fractional memory N (`controller.memory` of `fopid` and
/// `dfismc`) an analysis takes: the closed loop's characteristic polynomial
/// then has degree ≈ N + n, whose roots take about a second at N = 1000.
pub const MAX_ANALYSIS_MEMORY: usize = 1000;

/// Analyses a validated experiment's controller on the nominal model: the
/// law's linear form from its registry entry ([`LawInfo::linear`]), then
/// its closed loop, error dynamics and theorem numbers.
///
/// [`LawInfo::linear`]: crate::control::LawInfo::linear
///
/// ```
/// use piezolab_core::analysis::{Options, analyze};
/// use piezolab_core::{Experiment, ExperimentFile};
///
/// // The PID (3.109) at its defaults on the nominal model (2.2).
/// let exp = Experiment::new(ExperimentFile::parse("[controller]\nkind = \"pid\"\n")?)?;
/// let report = analyze(&exp, &Options::default())?;
/// let cl = report.closed_loop.expect("the PID is linear");
/// assert!(cl.stable);
/// assert!((cl.dc_gain - 1.0).abs() < 1e-12); // integral action: W_c(1) = 1
/// # Ok::<(), piezolab_core::ConfigError>(())
/// ```
pub fn analyze(exp: &Experiment, o: &Options) -> Result<Report, ConfigError> {
    o.validate()?;
    let kind = exp.controller_kind();
    let info = control::law(&kind).ok_or_else(|| {
        ConfigError::invalid("controller.kind", format!("unknown controller \"{kind}\""))
    })?;
    // The work bound of an analysis: a fractional law's polynomials have
    // degree ≈ its memory N, and their roots cost O(N²)–O(N³) (tens of
    // seconds at N = 10000); refused past MAX_ANALYSIS_MEMORY, naming the key.
    if matches!(info.kind, "fopid" | "dfismc") {
        let memory = match exp.file().controller.get("memory") {
            Some(v) => v.as_f64().unwrap_or(0.0),
            None => 0.0,
        };
        if memory > MAX_ANALYSIS_MEMORY as f64 {
            return Err(ConfigError::OutOfRange {
                path: "controller.memory".into(),
                value: memory,
                range: format!(
                    "1..={MAX_ANALYSIS_MEMORY} for the analysis (its polynomials have degree ≈ N; a run takes up to 10000)"
                ),
                equation: "(4.16)",
            });
        }
    }
    let uses_model = info.params.iter().any(|p| p.name == "model");
    let (model, model_source) = nominal_model(exp, uses_model)?;
    let ts = exp.ts();
    let mut reader = ParamReader::new(&exp.file().controller, "controller", &["kind"]);
    let end_of_run = || run_end(exp);
    let cx = LinearContext {
        kind: &kind,
        ts,
        y_d0: exp.file().reference.value(0, ts),
        epsilon_um: o.epsilon_um,
        model: &model,
        end_of_run: o.adapted.then_some(&end_of_run as &dyn Fn() -> _),
    };
    let lin = (info.linear)(&mut reader, &cx)?;
    let inversion = matches!(lin.form, Form::Inversion { .. });
    let closed_loop = match lin.form {
        Form::Rst { r, s, t } => Some((r, s, t)),
        Form::Nmss(p) => Some(nmss_rst(&model, &p)),
        Form::Inversion { n, d } => Some(inversion_rst(&model, &n, &d)),
        Form::Nonlinear => None,
    }
    .map(|(r, s, t)| LinearLoop::from_rst(lin.equation, &model, r, s, t, ts, o));
    let error_dynamics = match (&lin.error_recursion, &closed_loop) {
        (Some((eq, c)), _) => Some(ErrorDynamics::recursion(eq, c, o.impulse_samples)),
        (None, Some(cl)) => Some(error_of_loop(cl, o.impulse_samples)),
        (None, None) => None,
    };
    let mut notes = lin.notes;
    if let Some(cl) = &closed_loop
        && uses_model
        && inversion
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
        dsmc: lin.dsmc,
        ppf_dsmc: lin.ppf_dsmc,
        notes,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::control::ppf_dsmc;
    use crate::experiment::ExperimentFile;
    use crate::params::Value;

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

    /// Every law of the registry gives the analysis its linear form: a closed
    /// loop and error dynamics for each linear one, Theorem 3.3's numbers for
    /// the nonlinear PPF-DSMC.
    #[test]
    fn every_law_analysed() {
        for info in control::LAWS {
            let r = analyze(&exp(&[("kind", s(info.kind))]), &Options::default()).unwrap();
            assert_eq!(r.controller, info.kind);
            let linear = r.closed_loop.is_some() && r.error_dynamics.is_some();
            assert!(linear != r.ppf_dsmc.is_some(), "{}", info.kind);
        }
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
        let b = crate::control::theorems::ppf_bounds(&ppf_dsmc::PpfParams::table_3_1(), 0.0, 2.0);
        assert!(!b.window_open);
        assert!(b.initial_zone_ok);
        assert_eq!(b.offset_um, 0.0);
    }
}
