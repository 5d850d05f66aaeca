//! Least-squares ARX identification (Sec. 2.3.2).
//!
//! The thesis identifies its nominal model (2.2) by applying "a square voltage
//! with random amplitude from 0-5V" to the open-loop stage, sampling at 2 kHz
//! and fitting the second-order model (2.1) by least squares. This module is
//! that procedure: the excitation generator [`random_steps`], the fit
//! [`fit_arx`] for any orders (n, m), a reader for measured data
//! ([`parse_csv`], header `t_s,u_v,y_um`), and [`identify_sim`], which runs
//! the excitation on a simulated stage.
//!
//! Model and signs as in (2.1): `y_{k+1} = −Σ_{i=1}^{n} a_i y_{k−i+1} +
//! Σ_{j=1}^{m} b_j u_{k−j+1}`, `a` the coefficients of A(z⁻¹) (2.23).

use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use crate::arx::{ArxModel, MAX_ORDER};
use crate::error::ConfigError;
use crate::rng::Rng;
use crate::stage::{self, StageConfig};

/// The random-step ("square wave of random amplitude") excitation of
/// Sec. 2.3.2: levels uniform in `[low_v, high_v]`, each held for a time
/// uniform in `[hold_min_s, hold_max_s]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Excitation {
    /// Lowest level, V (thesis: 0).
    pub low_v: f64,
    /// Highest level, V (thesis: 5).
    pub high_v: f64,
    /// Shortest hold of a level, s.
    pub hold_min_s: f64,
    /// Longest hold of a level, s.
    pub hold_max_s: f64,
    /// Length of the record, s.
    pub duration_s: f64,
    /// Seed of the levels and holds.
    pub seed: u64,
}

impl Default for Excitation {
    /// Sec. 2.3.2: levels 0–5 V. The thesis does not give the hold time; we
    /// hold each level 10–50 ms (20–100 samples at 2 kHz): longer than the
    /// stage's settling (≈ 4/(ζωₙ) ≈ 4 ms for (2.2)), so every step shows
    /// the whole transient and its static level, and short enough to give
    /// ≈ 170 steps in the 5 s record.
    fn default() -> Self {
        Self {
            low_v: 0.0,
            high_v: 5.0,
            hold_min_s: 0.01,
            hold_max_s: 0.05,
            duration_s: 5.0,
            seed: 1,
        }
    }
}

fn out_of_range(path: &str, value: f64, range: String) -> ConfigError {
    ConfigError::OutOfRange {
        path: path.into(),
        value,
        range,
        equation: "",
    }
}

impl Excitation {
    /// Checks every value (paths `excitation.<key>`) for sample time `ts`.
    pub fn validate(&self, ts: f64) -> Result<(), ConfigError> {
        for (k, x) in [("low_v", self.low_v), ("high_v", self.high_v)] {
            if !x.is_finite() {
                return Err(ConfigError::invalid(
                    format!("excitation.{k}"),
                    "not a finite number",
                ));
            }
        }
        if self.high_v < self.low_v {
            return Err(out_of_range(
                "excitation.high_v",
                self.high_v,
                format!("[excitation.low_v = {}, inf)", self.low_v),
            ));
        }
        if !(self.hold_min_s.is_finite() && self.hold_min_s > 0.0) {
            return Err(out_of_range(
                "excitation.hold_min_s",
                self.hold_min_s,
                "(0, inf)".into(),
            ));
        }
        if !(self.hold_max_s.is_finite() && self.hold_max_s >= self.hold_min_s) {
            return Err(out_of_range(
                "excitation.hold_max_s",
                self.hold_max_s,
                format!("[excitation.hold_min_s = {}, inf)", self.hold_min_s),
            ));
        }
        let n = self.duration_s / ts;
        if !(self.duration_s.is_finite()
            && n >= 1.0
            && n <= crate::experiment::MAX_TRACE_SAMPLES as f64)
        {
            return Err(out_of_range(
                "excitation.duration_s",
                self.duration_s,
                format!(
                    "[{ts}, {}] (1 to {} samples at Ts = {ts} s)",
                    ts * crate::experiment::MAX_TRACE_SAMPLES as f64,
                    crate::experiment::MAX_TRACE_SAMPLES
                ),
            ));
        }
        Ok(())
    }
}

/// The excitation of `exc` sampled every `ts`: round(duration/ts) values,
/// each level held for round(hold/ts) ≥ 1 samples. Deterministic in
/// `exc.seed`. Never panics: an invalid `exc` (see [`Excitation::validate`])
/// gives a degenerate but finite signal.
pub fn random_steps(exc: &Excitation, ts: f64) -> Vec<f64> {
    let n = libm::round(exc.duration_s / ts);
    let n = if n.is_finite() && n >= 1.0 {
        (n as usize).min(crate::experiment::MAX_TRACE_SAMPLES)
    } else {
        0
    };
    let mut rng = Rng::new(exc.seed);
    let mut u = Vec::with_capacity(n);
    while u.len() < n {
        let level = rng.range(exc.low_v, exc.high_v);
        let hold = libm::round(rng.range(exc.hold_min_s, exc.hold_max_s) / ts);
        let hold = if hold.is_finite() && hold >= 1.0 {
            hold.min(n as f64) as usize
        } else {
            1
        };
        for _ in 0..hold.min(n - u.len()) {
            u.push(if level.is_finite() { level } else { 0.0 });
        }
    }
    u
}

/// An identified model with its figures of merit.
#[derive(Clone, Debug, PartialEq)]
pub struct ArxFit {
    /// The least-squares model (2.1).
    pub model: ArxModel,
    /// Fit of the SIMULATED output: `100·(1 − ‖y − ŷ‖/‖y − ȳ‖)`, % (100 is a
    /// perfect fit), where ŷ is the model run on u alone from the data's first
    /// max(n, m) outputs (MATLAB's `compare`; what Fig. 2.4 shows).
    pub fit_pct: f64,
    /// The same figure for the one-step-ahead prediction (ŷ_{k+1} from the
    /// measured y_k, y_{k−1}, …), %.
    pub one_step_fit_pct: f64,
    /// RMS of the one-step residual `y_{k+1} − φ_kᵀθ`, µm.
    pub residual_rms_um: f64,
    /// Number of equations (rows) of the least-squares problem.
    pub samples: usize,
}

/// The model (2.1) run on `u` from initial outputs `y_init` (taken as the
/// first `y_init.len()` outputs; inputs before `u[0]` are zero): the simulated
/// output of Fig. 2.4, as long as `u`.
pub fn simulate(model: &ArxModel, u: &[f64], y_init: &[f64]) -> Vec<f64> {
    let mut y = Vec::with_capacity(u.len());
    for k in 0..u.len() {
        if k < y_init.len() {
            y.push(y_init[k]);
            continue;
        }
        // y_k = −Σ a_i y_{k−i} + Σ b_j u_{k−j}.
        let mut s = 0.0;
        for (i, a) in model.a.iter().enumerate() {
            if k > i {
                s -= a * y[k - 1 - i];
            }
        }
        for (j, b) in model.b.iter().enumerate() {
            if k > j {
                s += b * u[k - 1 - j];
            }
        }
        y.push(s);
    }
    y
}

/// The lowest fit reported, %: a model whose simulated output diverges (an
/// unstable fit) or a constant record that the model misses has a fit of
/// −∞ in the NRMSE formula; it is reported as this floor, a finite number.
pub const FIT_FLOOR_PCT: f64 = -1e12;

/// `100·(1 − ‖y − ŷ‖/‖y − ȳ‖)` over the given pairs, %.
fn fit_figure(y: &[f64], y_hat: &[f64]) -> f64 {
    let n = y.len().min(y_hat.len());
    if n == 0 {
        return 0.0;
    }
    let mean = y[..n].iter().sum::<f64>() / n as f64;
    let mut err = 0.0;
    let mut var = 0.0;
    for k in 0..n {
        err += (y[k] - y_hat[k]) * (y[k] - y_hat[k]);
        var += (y[k] - mean) * (y[k] - mean);
    }
    if var == 0.0 {
        return if err == 0.0 { 100.0 } else { FIT_FLOOR_PCT };
    }
    // An unstable model's simulated output overflows (err = inf or NaN):
    // the fit is then the floor, not a NaN that JSON would print as null.
    let fit = 100.0 * (1.0 - libm::sqrt(err / var));
    if fit.is_nan() {
        FIT_FLOOR_PCT
    } else {
        fit.max(FIT_FLOOR_PCT)
    }
}

/// Least-squares fit of (2.1) with orders n (outputs) and m (inputs), 1 ≤ m ≤ n
/// ≤ [`MAX_ORDER`], to `u` (V) and `y` (µm) sampled together.
///
/// The regression `y_{k+1} = φ_kᵀθ`, `φ_k = [−y_k … −y_{k−n+1}, u_k … u_{k−m+1}]`,
/// `θ = [a; b]`, one row for every k with a full past, is solved by Householder
/// QR (nalgebra) of the column-scaled regressor matrix, never by the normal
/// equations (which square its condition number). Refused: fewer rows than
/// twice the parameter count, non-finite data, and excitation that leaves
/// the regressor rank-deficient (condition number above 1e9 after scaling:
/// e.g. a constant u, whose lagged copies are the same column).
///
/// There is no offset term, as in (2.1): the data should start from rest
/// (y = 0 at u = 0), as the simulated stage does; subtract a real record's
/// resting values first.
///
/// ```
/// use piezolab_core::ident::fit_arx;
/// use piezolab_core::arx::ArxModel;
///
/// // Data from the nominal plant (2.2) driven by a square wave: the fit
/// // gives back its coefficients.
/// let p = ArxModel::thesis();
/// let u: Vec<f64> = (0..400).map(|k| if (k / 25) % 2 == 0 { 1.0 } else { -1.0 }).collect();
/// let mut y = vec![0.0; u.len()];
/// for k in 1..u.len() {
///     let y2 = if k >= 2 { y[k - 2] } else { 0.0 };
///     let u2 = if k >= 2 { u[k - 2] } else { 0.0 };
///     y[k] = -p.a[0] * y[k - 1] - p.a[1] * y2 + p.b[0] * u[k - 1] + p.b[1] * u2;
/// }
/// let fit = fit_arx(&u, &y, 2, 2)?;
/// for (got, want) in fit.model.a.iter().chain(&fit.model.b).zip(p.a.iter().chain(&p.b)) {
///     assert!((got - want).abs() < 1e-9, "{got} vs {want}");
/// }
/// assert!(fit.fit_pct > 99.999);
/// # Ok::<(), piezolab_core::ConfigError>(())
/// ```
pub fn fit_arx(u: &[f64], y: &[f64], n: usize, m: usize) -> Result<ArxFit, ConfigError> {
    if !(1..=MAX_ORDER).contains(&n) {
        return Err(out_of_range(
            "ident.n",
            n as f64,
            format!("1..={MAX_ORDER} (2.1)"),
        ));
    }
    if !(1..=n).contains(&m) {
        return Err(out_of_range(
            "ident.m",
            m as f64,
            format!("1..=n = {n} (m <= n, (2.1))"),
        ));
    }
    if u.len() != y.len() {
        return Err(ConfigError::invalid(
            "ident.data",
            format!(
                "u has {} samples and y {}: they must match",
                u.len(),
                y.len()
            ),
        ));
    }
    for (name, v) in [("u", u), ("y", y)] {
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(ConfigError::invalid(
                format!("ident.data.{name}[{k}]"),
                "not a finite number",
            ));
        }
    }
    let p = n + m;
    let lag = n.max(m);
    let rows = u.len().saturating_sub(lag);
    if rows < 2 * p {
        return Err(ConfigError::invalid(
            "ident.data",
            format!(
                "too little data: {} samples give {rows} equations for {p} parameters (n = {n}, m = {m}); at least {} samples are needed",
                u.len(),
                2 * p + lag
            ),
        ));
    }
    // Row r is k = lag − 1 + r: predicts y_{k+1} from y_k.. and u_k...
    let phi_at = |r: usize, c: usize| -> f64 {
        let k = lag - 1 + r;
        if c < n { -y[k - c] } else { u[k - (c - n)] }
    };
    let mut scale = [0.0f64; 2 * MAX_ORDER];
    for (c, s) in scale.iter_mut().enumerate().take(p) {
        let mut ss = 0.0;
        for r in 0..rows {
            let x = phi_at(r, c);
            ss += x * x;
        }
        *s = libm::sqrt(ss);
    }
    if let Some(c) = scale[..p].iter().position(|s| *s == 0.0) {
        let what = if c < n { "y" } else { "u" };
        return Err(ConfigError::invalid(
            "ident.data",
            format!("{what} is zero throughout: the regressor is rank-deficient; excite the stage"),
        ));
    }
    let phi = DMatrix::from_fn(rows, p, |r, c| phi_at(r, c) / scale[c]);
    let mut rhs = DVector::from_fn(rows, |r, _| y[lag + r]);
    let qr = phi.clone().qr();
    let r_mat = qr.r();
    let sv = nalgebra::SVD::try_new(r_mat.clone(), false, false, 1e-15, 10_000)
        .map(|s| s.singular_values)
        .ok_or_else(|| ConfigError::invalid("ident.data", "the rank check did not converge"))?;
    let smax = sv.iter().copied().fold(0.0, f64::max);
    let smin = sv.iter().copied().fold(f64::INFINITY, f64::min);
    if smin.is_nan() || smin <= 1e-9 * smax {
        return Err(ConfigError::invalid(
            "ident.data",
            format!(
                "the excitation is not rich enough for n = {n}, m = {m}: the regressor is rank-deficient (condition number {:.1e}); use a signal with more levels and steps, such as the random steps of Sec. 2.3.2",
                smax / smin
            ),
        ));
    }
    qr.q_tr_mul(&mut rhs);
    let top = DVector::from_fn(p, |i, _| rhs[i]);
    let theta_s = r_mat
        .solve_upper_triangular(&top)
        .ok_or_else(|| ConfigError::invalid("ident.data", "singular regressor"))?;
    let theta: Vec<f64> = (0..p).map(|c| theta_s[c] / scale[c]).collect();
    let model = ArxModel {
        a: theta[..n].to_vec(),
        b: theta[n..].to_vec(),
    };
    // One-step residuals and fit.
    let mut res2 = 0.0;
    let mut one_step = Vec::with_capacity(rows);
    for r in 0..rows {
        let mut pred = 0.0;
        for (c, th) in theta.iter().enumerate() {
            pred += phi_at(r, c) * th;
        }
        let e = y[lag + r] - pred;
        res2 += e * e;
        one_step.push(pred);
    }
    let one_step_fit_pct = fit_figure(&y[lag..], &one_step);
    let sim = simulate(&model, u, &y[..lag]);
    let fit_pct = fit_figure(&y[lag..], &sim[lag..]);
    Ok(ArxFit {
        model,
        fit_pct,
        one_step_fit_pct,
        residual_rms_um: libm::sqrt(res2 / rows as f64),
        samples: rows,
    })
}

/// A pole of an identified model, a root of zⁿ A(z⁻¹) (2.23).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Pole {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
    /// Modulus |z|.
    pub abs: f64,
}

/// The roots of zⁿ + a1 zⁿ⁻¹ + … + an, i.e. the poles of 1/A(z⁻¹) (2.23),
/// by the core's root finder (conjugate pairs with `+j` first, by
/// decreasing modulus).
pub fn poles(a: &[f64]) -> Vec<Pole> {
    let mut monic = Vec::with_capacity(a.len() + 1);
    monic.push(1.0);
    monic.extend_from_slice(a);
    crate::poly::roots(&monic)
        .into_iter()
        .map(|z| Pole {
            re: z.re,
            im: z.im,
            abs: z.abs(),
        })
        .collect()
}

/// The report of one identification, what `hw-bridge identify --json`
/// prints and what the lab shows (its keys are the bridge's: the lab adds
/// only the data columns `u`, `y`, `y_model` beside them).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IdentReport {
    /// Where the data came from: `sim:<preset>` or `csv:<file>`.
    pub source: String,
    /// [n, m].
    pub order: [usize; 2],
    /// Ts of the data, s.
    pub sample_time_s: f64,
    /// Equations of the least-squares problem.
    pub samples: usize,
    /// The model in the experiment format's sign convention (2.1).
    pub model: ArxModel,
    /// Fit of the simulated output (NRMSE), %: [`ArxFit::fit_pct`].
    pub fit_pct: f64,
    /// Fit of the one-step-ahead prediction, %.
    pub one_step_fit_pct: f64,
    /// RMS of the one-step residual, µm.
    pub residual_rms_um: f64,
    /// B(1)/A(1), µm/V.
    pub static_gain_um_per_v: f64,
    /// Roots of zⁿ A(z⁻¹) (2.23), see [`poles`].
    pub poles: Vec<Pole>,
    /// Every pole strictly inside the unit circle.
    pub stable: bool,
}

impl IdentReport {
    /// The report of `fit` to `data`, from `source`.
    pub fn new(source: impl Into<String>, fit: &ArxFit, data: &MeasuredData) -> Self {
        let poles = poles(&fit.model.a);
        Self {
            source: source.into(),
            order: [fit.model.n(), fit.model.m()],
            sample_time_s: data.ts,
            samples: fit.samples,
            static_gain_um_per_v: fit.model.static_gain(),
            stable: poles.iter().all(|p| p.abs < 1.0),
            poles,
            model: fit.model.clone(),
            fit_pct: fit.fit_pct,
            one_step_fit_pct: fit.one_step_fit_pct,
            residual_rms_um: fit.residual_rms_um,
        }
    }
}

/// Input/output data of an open-loop experiment.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeasuredData {
    /// The sample time, s.
    pub ts: f64,
    /// Input u_k, V.
    pub u: Vec<f64>,
    /// Output y_k, µm.
    pub y: Vec<f64>,
}

impl MeasuredData {
    /// The data as CSV with the header `t_s,u_v,y_um` (what [`parse_csv`] reads).
    pub fn to_csv(&self) -> String {
        use core::fmt::Write;
        let mut s = CSV_COLUMNS.join(",") + "\n";
        for k in 0..self.u.len().min(self.y.len()) {
            let _ = writeln!(s, "{},{},{}", k as f64 * self.ts, self.u[k], self.y[k]);
        }
        s
    }
}

/// The columns of identification data, in the order [`MeasuredData::to_csv`]
/// writes them (and a file without header must give them).
pub const CSV_COLUMNS: [&str; 3] = ["t_s", "u_v", "y_um"];

/// Reads measured data by core's one CSV reader ([`crate::csv`]: a
/// byte-order mark, CRLF, `,` `;` or tab separators, `#` comments and blank
/// lines skipped): a header naming the columns `t_s`, `u_v` and `y_um` (any
/// order; other columns are ignored), or no header and exactly those three
/// columns in that order; then one row a sample. Errors name the line (1 =
/// the first line of the text) and the column, with the path prefix `csv`.
/// The sampling must be uniform: every time step within 1 % of the median
/// step; `ts` is the mean step (t_last − t_first)/(N − 1).
pub fn parse_csv(text: &str) -> Result<MeasuredData, ConfigError> {
    let table = crate::csv::parse(text).map_err(|e| e.into_syntax("csv"))?;
    let hl = table.first_line();
    let [ct, cu, cy] = match &table.names {
        Some(names) => {
            let (Some(ct), Some(cu), Some(cy)) =
                (table.find("t_s"), table.find("u_v"), table.find("y_um"))
            else {
                return Err(csv_err(
                    hl,
                    None,
                    format!(
                        "header must name the columns t_s, u_v and y_um, got \"{}\"",
                        names.join(",")
                    ),
                ));
            };
            [ct, cu, cy]
        }
        None if table.width == 3 => [0, 1, 2],
        None => {
            return Err(csv_err(
                hl,
                None,
                format!(
                    "{} columns and no header: expected t_s,u_v,y_um",
                    table.width
                ),
            ));
        }
    };
    let (t, u, y) = (table.column(ct), table.column(cu), table.column(cy));
    if t.len() < 2 {
        return Err(csv_err(
            hl,
            None,
            format!("{} data rows: at least 2 are needed", t.len()),
        ));
    }
    let t_col = Some((ct + 1, "t_s"));
    // The typical step is the median one, so that a single jump is blamed on
    // its own line.
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let typical = steps[steps.len() / 2];
    if !(typical.is_finite() && typical > 0.0) {
        return Err(csv_err(
            table.line(1),
            t_col,
            format!("time must increase: typical step {typical} s"),
        ));
    }
    for k in 1..t.len() {
        let dt = t[k] - t[k - 1];
        if (dt - typical).abs() > 0.01 * typical {
            return Err(csv_err(
                table.line(k),
                t_col,
                format!(
                    "sampling is not uniform: step {dt} s here, {typical} s elsewhere (1 % allowed)"
                ),
            ));
        }
    }
    let ts = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    Ok(MeasuredData { ts, u, y })
}

fn csv_err(line: usize, col: Option<(usize, &str)>, reason: String) -> ConfigError {
    crate::csv::CsvError {
        line: Some(line),
        column: col.map(|c| c.0),
        name: col.map(|c| c.1.into()),
        reason,
    }
    .into_syntax("csv")
}

/// Identifies the simulated stage of `stage` open loop: the excitation `exc`
/// (clamped to the stage's actuator range) is written sample by sample, the
/// readings recorded (y_k read before u_k is written, as in the loop), and
/// (2.1) of orders (n, m) fitted to them. Returns the fit and the data.
pub fn identify_sim(
    stage: &StageConfig,
    exc: &Excitation,
    ts: f64,
    n: usize,
    m: usize,
) -> Result<(ArxFit, MeasuredData), ConfigError> {
    crate::experiment::check_sample_time(ts)?;
    exc.validate(ts)?;
    let mut st = stage::build(stage, ts)?;
    let mut u = random_steps(exc, ts);
    let y = stage::drive_open_loop(&mut *st, &mut u)
        .map_err(|e| ConfigError::invalid("stage", format!("{e}")))?;
    let fit = fit_arx(&u, &y, n, m)?;
    Ok((fit, MeasuredData { ts, u, y }))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use alloc::string::ToString;

    fn arx_data(model: &ArxModel, u: &[f64], noise: f64, seed: u64) -> Vec<f64> {
        let mut rng = Rng::new(seed);
        let clean = simulate(model, u, &[]);
        clean.iter().map(|y| y + noise * rng.normal()).collect()
    }

    /// Noise-free data of a known model give it back to 1e-9, with a fit of 100 %.
    #[test]
    fn exact_recovery_noise_free() {
        let model = ArxModel::thesis();
        let u = random_steps(&Excitation::default(), 5e-4);
        let y = arx_data(&model, &u, 0.0, 0);
        let fit = fit_arx(&u, &y, 2, 2).unwrap();
        for (g, w) in fit
            .model
            .a
            .iter()
            .chain(&fit.model.b)
            .zip(model.a.iter().chain(&model.b))
        {
            assert!((g - w).abs() < 1e-9, "{g} vs {w}");
        }
        assert!(fit.fit_pct > 99.999_999);
        assert!(fit.residual_rms_um < 1e-9);
    }

    /// A third-order model with m = 1 is recovered as well (general n, m).
    #[test]
    fn exact_recovery_other_orders() {
        let model = ArxModel {
            a: alloc::vec![-0.5, 0.2, 0.05],
            b: alloc::vec![0.3],
        };
        let u = random_steps(&Excitation::default(), 5e-4);
        let y = arx_data(&model, &u, 0.0, 0);
        let fit = fit_arx(&u, &y, 3, 1).unwrap();
        for (g, w) in fit.model.a.iter().zip(&model.a) {
            assert!((g - w).abs() < 1e-9);
        }
        assert!((fit.model.b[0] - 0.3).abs() < 1e-9);
    }

    /// Output noise of 3 nm RMS on the 0–5 V excitation leaves each
    /// coefficient within 0.02 and the static gain within 1 %; the residual
    /// RMS is about the noise's √(1 + a1² + a2²) ≈ 1.07 × 3 nm.
    #[test]
    fn approximate_recovery_noisy() {
        let model = ArxModel::thesis();
        let u = random_steps(&Excitation::default(), 5e-4);
        let y = arx_data(&model, &u, 0.003, 5);
        let fit = fit_arx(&u, &y, 2, 2).unwrap();
        for (g, w) in fit
            .model
            .a
            .iter()
            .chain(&fit.model.b)
            .zip(model.a.iter().chain(&model.b))
        {
            assert!((g - w).abs() < 0.02, "{g} vs {w}");
        }
        assert!((fit.model.static_gain() / model.static_gain() - 1.0).abs() < 0.01);
        assert!(fit.residual_rms_um > 0.002 && fit.residual_rms_um < 0.005);
    }

    /// Too little data is refused, saying how much is needed.
    #[test]
    fn too_little_data_refused() {
        let e = fit_arx(&[1.0, 2.0, 3.0, 1.0, 2.0], &[0.0; 5], 2, 2).unwrap_err();
        assert_eq!(e.path(), "ident.data");
        assert!(e.to_string().contains("too little data"), "{e}");
    }

    /// A constant input leaves u_k and u_{k−1} the same column: refused.
    #[test]
    fn constant_input_rank_deficient() {
        let model = ArxModel::thesis();
        let mut u = alloc::vec![1.0; 400];
        u[0] = 0.0;
        // From rest: u_{k-1} differs from u_k only in the first row; y settles.
        let y = arx_data(&model, &u, 0.0, 0);
        let u2 = alloc::vec![2.0; 400];
        let e = fit_arx(&u2, &y, 2, 2).unwrap_err();
        assert!(e.to_string().contains("rank-deficient"), "{e}");
        let e = fit_arx(&alloc::vec![0.0; 400], &y, 2, 2).unwrap_err();
        assert!(e.to_string().contains("rank-deficient"), "{e}");
    }

    /// Orders outside 1 ≤ m ≤ n ≤ 8 are refused with their key.
    #[test]
    fn bad_orders_refused() {
        let u = random_steps(&Excitation::default(), 5e-4);
        assert_eq!(fit_arx(&u, &u, 0, 0).unwrap_err().path(), "ident.n");
        assert_eq!(fit_arx(&u, &u, 2, 3).unwrap_err().path(), "ident.m");
        assert_eq!(fit_arx(&u, &u, 9, 1).unwrap_err().path(), "ident.n");
    }

    /// The generator holds levels in [low, high] for 20–100 samples at 2 kHz.
    #[test]
    fn random_steps_levels_and_holds() {
        let exc = Excitation::default();
        let u = random_steps(&exc, 5e-4);
        assert_eq!(u.len(), 10_000);
        assert!(u.iter().all(|x| (0.0..5.0).contains(x)));
        let mut run = 1;
        let mut runs = Vec::new();
        for w in u.windows(2) {
            if w[0] == w[1] {
                run += 1;
            } else {
                runs.push(run);
                run = 1;
            }
        }
        assert!(runs.iter().all(|r| (20..=100).contains(r)), "{runs:?}");
        assert!(runs.len() > 100);
    }

    /// CSV: a good file parses; a bad number names its line and column; a
    /// jump in time names its line.
    #[test]
    fn csv_errors_name_the_line() {
        let d = parse_csv("t_s,u_v,y_um\n0,1,0\n0.0005,1,0.4\n0.001,2,0.7\n").unwrap();
        assert_eq!(d.u, [1.0, 1.0, 2.0]);
        assert!((d.ts - 0.0005).abs() < 1e-15);
        let e = parse_csv("t_s,u_v,y_um\n0,1,0\n0.0005,x,0.4\n").unwrap_err();
        assert_eq!(e.path(), "csv line 3, column 2 (u_v)", "{e}");
        let e =
            parse_csv("t_s,u_v,y_um\n0,1,0\n0.0005,1,0.4\n0.001,1,0.4\n0.002,1,0.4\n").unwrap_err();
        assert_eq!(e.path(), "csv line 5, column 1 (t_s)", "{e}");
        let e = parse_csv("time,u,y\n0,1,0\n").unwrap_err();
        assert_eq!(e.path(), "csv line 1");
        let e = parse_csv("t_s,u_v,y_um\n0,1\n").unwrap_err();
        assert_eq!(e.path(), "csv line 2");
    }

    /// The shared reader's rules hold for identification data: a BOM,
    /// CRLF and `;`, a file without header, `1e` on line 1, and a line of
    /// text in the middle.
    #[test]
    fn csv_shared_rules() {
        let d = parse_csv("\u{feff}t_s;u_v;y_um\r\n0;1;0\r\n0.5;2;3\r\n").unwrap();
        assert_eq!(
            (d.ts, d.u.as_slice(), d.y.as_slice()),
            (0.5, &[1.0, 2.0][..], &[0.0, 3.0][..])
        );
        let d = parse_csv("0\t1\t0\n0.5\t2\t3\n").unwrap();
        assert_eq!(d.y, [0.0, 3.0]);
        let e = parse_csv("1e,1,0\n0.5,2,3\n").unwrap_err();
        assert_eq!(e.path(), "csv line 1, column 1", "{e}");
        let e = parse_csv("t_s,u_v,y_um\n0,1,0\nt_s,u_v,y_um\n1,1,0\n").unwrap_err();
        assert_eq!(e.path(), "csv line 3, column 1 (t_s)", "{e}");
        let e = parse_csv("0,1\n0.5,2\n").unwrap_err();
        assert_eq!(e.path(), "csv line 1", "{e}");
    }

    /// The poles of (2.2): −0.0997 ± 0.5755j, |z| = 0.584 (THESIS-NOTES.md).
    #[test]
    fn poles_of_thesis_model() {
        let p = poles(&[0.1993, 0.3411]);
        assert_eq!(p.len(), 2);
        assert!((p[0].re + 0.09965).abs() < 1e-9, "{p:?}");
        assert!((p[0].im - 0.57546).abs() < 1e-4, "{p:?}");
        assert!((p[0].abs - 0.584).abs() < 1e-3, "{p:?}");
        assert_eq!(p[1].im, -p[0].im);
    }

    /// Real roots: (z − 0.5)(z + 0.2) = z² − 0.3 z − 0.1, largest first.
    #[test]
    fn real_pair() {
        let p = poles(&[-0.3, -0.1]);
        assert!(
            (p[0].re - 0.5).abs() < 1e-12 && (p[1].re + 0.2).abs() < 1e-12,
            "{p:?}"
        );
        assert!(p.iter().all(|p| p.im == 0.0));
    }

    /// Third order, any n: (z − 0.5)(z² + 0.25) = z³ − 0.5z² + 0.25z − 0.125.
    #[test]
    fn third_order_poles() {
        let p = poles(&[-0.5, 0.25, -0.125]);
        assert_eq!(p.len(), 3);
        for w in [(0.0, 0.5), (0.0, -0.5), (0.5, 0.0)] {
            let near = |q: &Pole| (q.re - w.0).abs() < 1e-9 && (q.im - w.1).abs() < 1e-9;
            assert!(p.iter().any(near), "{w:?} not in {p:?}");
        }
    }

    /// The report of a fit of (2.2): its order, gain, stable poles, and the
    /// keys `identify --json` has always printed.
    #[test]
    fn report_of_the_thesis_model() {
        let model = ArxModel::thesis();
        let u = random_steps(&Excitation::default(), 5e-4);
        let y = arx_data(&model, &u, 0.0, 0);
        let fit = fit_arx(&u, &y, 2, 2).unwrap();
        let data = MeasuredData { ts: 5e-4, u, y };
        let r = IdentReport::new("sim:nominal", &fit, &data);
        assert_eq!(r.order, [2, 2]);
        assert!((r.static_gain_um_per_v - model.static_gain()).abs() < 1e-9);
        assert!(r.stable && r.poles.len() == 2);
        #[cfg(feature = "text")]
        {
            let v = serde_json::to_value(&r).unwrap();
            let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
            keys.sort_unstable();
            assert_eq!(
                keys,
                [
                    "fit_pct",
                    "model",
                    "one_step_fit_pct",
                    "order",
                    "poles",
                    "residual_rms_um",
                    "sample_time_s",
                    "samples",
                    "source",
                    "stable",
                    "static_gain_um_per_v"
                ]
            );
        }
    }

    /// to_csv and parse_csv round-trip.
    #[test]
    fn csv_roundtrip() {
        let d = MeasuredData {
            ts: 0.5,
            u: alloc::vec![1.0, 2.5, -3.0],
            y: alloc::vec![0.1, 0.2, 0.3],
        };
        let e = parse_csv(&d.to_csv()).unwrap();
        assert_eq!(e, d);
    }

    /// The fit figure is a finite number whatever the model did: an
    /// unstable fit's simulated output overflows (inf, then NaN) and a
    /// constant record that the model misses both give the stated floor,
    /// never NaN (which JSON would print as `"fit_pct": null`); a perfect
    /// model gives 100 %.
    #[test]
    fn fit_figure_is_finite() {
        let y = [1.0, 2.0, 3.0, 4.0];
        let diverged = [1.0, f64::INFINITY, f64::NAN, f64::NAN];
        assert_eq!(fit_figure(&y, &diverged), FIT_FLOOR_PCT);
        assert_eq!(fit_figure(&y, &[1.0, 1e300, -1e300, 1e300]), FIT_FLOOR_PCT);
        assert_eq!(fit_figure(&[2.0; 4], &[2.0, 2.0, 2.0, 3.0]), FIT_FLOOR_PCT);
        assert_eq!(fit_figure(&y, &y), 100.0);
    }
}
