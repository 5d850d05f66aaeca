//! DFISMC, discrete-time fractional-order integral sliding mode control
//! (4.38)–(4.50), with the fuzzy tuning of K_I and α (4.53)–(4.56).
//!
//! Fractional variable `Λ_k = e_k + Ξ_k` (4.38), with the recursive FOI of
//! the error scaled by K_I, `Ξ_k = Ξ_{k−1} + K_I(Σ_{j=2}^{N} Ω_j ẽ_{k−N+j} +
//! Ω_1 e_{k−N+1})` (4.39) and `Ξ_0 = K_I Ω_N e_0` (the thesis writes ω_N e_0;
//! with K_I it is what the recursion gives from a history at rest, and the
//! control law depends only on increments of Ξ, never on Ξ itself). Sliding
//! variable `S_{k+1} = Λ_{k+1} − Λ_k` (4.45), reaching law `S_{k+1} = 0`
//! (4.47), control law (4.48) with the one-step-delayed disturbance estimate
//! p̂_k (2.16). On the nominal plant the error obeys (4.49):
//! `e_{k+1} = [(1 + K_I Ω̃_N) e_k + K_I Σ_{j=2}^{N−1} Ω̃_j e_{k−N+j}] / (1 + K_I Ω_N)`,
//! Ω̃_j = Ω_j − Ω_{j−1} (4.50); see [`error_dynamics`].
//!
//! Implementation: the increment of (4.39) is written as one weighted sum of
//! the last N errors ([`increment_weights`]), split into the newest error's
//! weight Ω_N and the part over e_k..e_{k−N+2}, which is known at sample k.
//! That part is computed once per sample and serves both the control law at
//! k and the update of Ξ at k + 1, so a step costs one dot product of N − 1
//! terms.
//!
//! Fuzzy tuning. With `fuzzy` on, every sample takes (K_I, α) from the
//! Mamdani block of [`super::fuzzy`] on |e_k|. Recomputing the weights
//! (4.18) for a new α takes `pow` calls per weight: [`increment_weights`]
//! needs about 15 µs at N = 100 (release build, one core here), far over the
//! 1 µs budget of a step; so the weights are precomputed at construction on a grid of α
//! over the block's output range (step 0.005, coarsened so the tables hold at
//! most 2^20 numbers: at N = 10000, at most 104 grid points), and α_k is
//! rounded to the nearest grid value. The signal `alpha_fuzzy` reports the α
//! really used. K_I enters (4.48) as a factor and is used as inferred. Ξ is
//! advanced with the (K_I, α) the previous sample designed u_{k−1} with, so
//! `S_k` measures how far the plant missed that design (model error, p̃).

use alloc::boxed::Box;
use alloc::format;
use alloc::vec::Vec;

use super::fractional::{Window, dot, increment_weights};
use super::fuzzy::{FuzzyConfig, FuzzyTuner};
use super::linear::{Form, Linear, LinearContext};
use super::signals::SignalSpec;
use super::{BuildContext, Controller, LawInfo, Sample};
use crate::arx::{ArxModel, DisturbanceEstimator, MODEL_SPEC};
use crate::error::{ConfigError, Warning};
use crate::params::{Bound, ParamKind, ParamReader, ParamSpec, Value};
use crate::poly::Poly;

const KI: ParamSpec = ParamSpec::real(
    "ki",
    "K_I",
    1000.0,
    Bound::Open(0.0),
    Bound::None,
    "1/s^α",
    "(4.39)",
    "gain of the fractional integral; α = 1 gives e_{k+1} = e_k/(1 + K_I Ts) (4.51); with fuzzy on, the K_I of a large error (fuzzy PH)",
);
const ALPHA: ParamSpec = ParamSpec::real(
    "alpha",
    "α",
    0.95,
    Bound::Open(0.0),
    Bound::Closed(2.0),
    "",
    "(4.39)",
    "order of the fractional integral; with fuzzy on, the α of a small error (fuzzy PH)",
);
const MEMORY: ParamSpec = ParamSpec {
    name: "memory",
    symbol: "N",
    kind: ParamKind::Int {
        default: 100,
        min: 1,
        max: 10_000,
    },
    unit: "samples",
    equation: "(4.39)",
    doc: "memory length N of the recursive fractional integral",
};
const FUZZY: ParamSpec = ParamSpec {
    name: "fuzzy",
    symbol: "",
    kind: ParamKind::Bool { default: false },
    unit: "",
    equation: "(4.53)–(4.56)",
    doc: "schedule K_I and α on |e_k| by the fuzzy block; true, false, or a [controller.fuzzy] table of membership centres/widths and rule columns (implies true)",
};

/// This law's own meaning of the signal `s`: its sliding variable (4.45).
const SLIDING: SignalSpec = SignalSpec::panel(
    "s",
    "S_k",
    "µm",
    "(4.45)",
    "the sliding variable of DFISMC, the increment of the fractional variable: S_k = Λ_k − Λ_{k−1}",
);

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "dfismc",
    title: "DFISMC with fuzzy tuning",
    equations: "(4.38)–(4.56)",
    params: &[KI, ALPHA, MEMORY, FUZZY, MODEL_SPEC],
    signals: &["s", "lambda_var", "foi", "ki_fuzzy", "alpha_fuzzy", "p_hat"],
    signal_specs: &[SLIDING],
    build,
    linear,
};

/// The α grid step of the fuzzy weight tables.
pub const ALPHA_GRID_STEP: f64 = 0.005;
/// The most weights the fuzzy tables may hold (8 MB of f64).
pub const MAX_TABLE_ENTRIES: usize = 1 << 20;

fn build(
    r: &mut ParamReader<'_>,
    d: &mut BuildContext<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    let ki = r.real(&KI)?;
    let alpha = r.real(&ALPHA)?;
    let memory = r.int(&MEMORY)? as usize;
    let fuzzy_path = r.path("fuzzy");
    let fuzzy = match r.raw(&FUZZY) {
        None | Some(Value::Bool(false)) => None,
        Some(Value::Bool(true)) => Some(FuzzyConfig::around(ki, alpha)),
        Some(Value::Table(t)) => Some(FuzzyConfig::around(ki, alpha).read_table(t, &fuzzy_path)?),
        Some(_) => {
            return Err(ConfigError::WrongType {
                path: fuzzy_path,
                expected: "true, false or a table of membership functions",
            });
        }
    };
    if let Some(f) = &fuzzy {
        f.validate(&fuzzy_path)?;
    }
    let model = ArxModel::read(r)?;
    let c = Dfismc::new(
        DfismcParams {
            ki,
            alpha,
            memory,
            fuzzy,
        },
        &model,
        d.ts,
    );
    for w in c.stability_warnings(d.ts) {
        d.warnings.push(w);
    }
    Ok(Box::new(c))
}

/// DFISMC's linear form at the fixed K_I and α of the file (4.48): the
/// one-step inversion with `D = 1`, `N = Σ c_i q^i` (`e_{k+1} = Σ c_i e_{k−i}`
/// = −G e_k, G = −Σ c_i q^i), whose error obeys (4.49) once N samples have
/// passed.
fn linear(r: &mut ParamReader<'_>, cx: &LinearContext<'_>) -> Result<Linear, ConfigError> {
    let ki = r.real(&KI)?;
    let alpha = r.real(&ALPHA)?;
    let memory = r.int(&MEMORY)? as usize;
    let c = error_dynamics(ki, alpha, memory, cx.ts);
    let n = Poly::new(&c).scale(-1.0);
    let d = Poly::constant(1.0);
    let mut l = Linear::new("(4.48)", Form::Inversion { n, d }).with_recursion("(4.49)", c);
    if matches!(r.raw(&FUZZY), Some(Value::Bool(true) | Value::Table(_))) {
        l = l.with_note(format!(
            "dfismc: fuzzy tuning (4.53)–(4.56) varies K_I and α with |e_k|; the analysis is \
             at the fixed K_I = {ki}, α = {alpha} of the file"
        ));
    }
    Ok(l.with_note(
        "dfismc: (4.49) holds once N samples have passed; the recursive integral (4.16) \
         behaves as the exact one (4.11) before",
    ))
}

/// The parameters of (4.38)–(4.56).
#[derive(Clone, Debug, PartialEq)]
pub struct DfismcParams {
    /// K_I > 0 (fixed, or the fuzzy block's default fast end).
    pub ki: f64,
    /// α in (0, 2] (fixed, or the fuzzy block's default α near the set-point).
    pub alpha: f64,
    /// N ≥ 1.
    pub memory: usize,
    /// The fuzzy block, validated, or None for fixed (K_I, α).
    pub fuzzy: Option<FuzzyConfig>,
}

/// The coefficients c_0..c_{N−2} of the error dynamics (4.49) on the nominal
/// plant without disturbance-estimate error: `e_{k+1} = Σ_i c_i e_{k−i}`,
/// with `c_0 = (1 + K_I Ω̃_N)/(1 + K_I Ω_N)` and
/// `c_i = K_I Ω̃_{N−i}/(1 + K_I Ω_N)` for i = 1..N−2 (Ω̃_j = Ω_j − Ω_{j−1}
/// (4.50)). N = 1 gives the single `1/(1 + K_I Ts^α/Γ(α+1))`. With α = 1 every
/// Ω_j = Ts, so c_0 = 1/(1 + K_I Ts) and the rest vanish: DISMC's (4.51).
pub fn error_dynamics(ki: f64, alpha: f64, memory: usize, ts: f64) -> Vec<f64> {
    let n = memory.max(1);
    let v = increment_weights(alpha, n, ts); // v[n−1] = Ω_N (age 0 of e_{k+1})
    let den = 1.0 + ki * v[n - 1];
    if n == 1 {
        return alloc::vec![1.0 / den];
    }
    // e_{k−i} has age i + 1 relative to e_{k+1}: weight v[n − 2 − i].
    (0..n - 1)
        .map(|i| {
            let own = if i == 0 { 1.0 } else { 0.0 };
            (own - ki * v[n - 2 - i]) / den
        })
        .collect()
}

/// Precomputed weights for one or more α values.
#[derive(Clone, Debug)]
struct Tables {
    /// α of each table.
    alphas: Vec<f64>,
    /// Ω_N of each table (the weight of the newest error).
    v0: Vec<f64>,
    /// The weights of e_{k−N+2}..e_k (window order), `r` per table.
    coef: Vec<f64>,
    /// N − 1.
    r: usize,
    lo: f64,
    step: f64,
}

impl Tables {
    fn new(alphas: Vec<f64>, n: usize, ts: f64) -> Self {
        let r = n.max(1) - 1;
        let mut v0 = Vec::with_capacity(alphas.len());
        let mut coef = Vec::with_capacity(alphas.len() * r);
        for &a in &alphas {
            let v = increment_weights(a, n.max(1), ts);
            v0.push(v[r]);
            coef.extend_from_slice(&v[..r]);
        }
        let lo = alphas[0];
        let step = if alphas.len() > 1 {
            (alphas[alphas.len() - 1] - lo) / (alphas.len() - 1) as f64
        } else {
            1.0
        };
        Self {
            alphas,
            v0,
            coef,
            r,
            lo,
            step,
        }
    }

    /// The table nearest to α.
    #[inline]
    fn index(&self, alpha: f64) -> usize {
        if self.alphas.len() == 1 {
            return 0;
        }
        let x = libm::round((alpha - self.lo) / self.step);
        if x <= 0.0 {
            0
        } else {
            (x as usize).min(self.alphas.len() - 1)
        }
    }

    #[inline]
    fn coef(&self, i: usize) -> &[f64] {
        &self.coef[i * self.r..(i + 1) * self.r]
    }
}

/// The grid of α values for a fuzzy output range [lo, hi] and memory n.
fn alpha_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if hi <= lo {
        return alloc::vec![lo];
    }
    let mut count = libm::ceil((hi - lo) / ALPHA_GRID_STEP) as usize + 1;
    count = count.min((MAX_TABLE_ENTRIES / n.max(1)).max(2));
    let step = (hi - lo) / (count - 1) as f64;
    (0..count)
        .map(|i| {
            if i + 1 == count {
                hi
            } else {
                lo + step * i as f64
            }
        })
        .collect()
}

/// DFISMC (4.48) with optional fuzzy tuning. Construction allocates the
/// weight tables and the error history; a step never allocates.
#[derive(Clone, Debug)]
pub struct Dfismc {
    p: DfismcParams,
    est: DisturbanceEstimator,
    tuner: Option<FuzzyTuner>,
    tables: Tables,
    /// e_{k−N+2}..e_k.
    hist: Window,
    started: bool,
    xi: f64,
    lambda_prev: f64,
    prev_ki: f64,
    prev_v0: f64,
    prev_part: f64,
    sig: [f64; 6],
}

impl Dfismc {
    /// The law at rest (parameters and model taken as valid), sample time `ts`.
    pub fn new(p: DfismcParams, model: &ArxModel, ts: f64) -> Self {
        let n = p.memory.max(1);
        let (tuner, alphas) = match &p.fuzzy {
            Some(f) => {
                let (lo, hi) = f.alpha_range();
                (Some(FuzzyTuner::new(*f)), alpha_grid(lo, hi, n))
            }
            None => (None, alloc::vec![p.alpha]),
        };
        Self {
            est: DisturbanceEstimator::new(model),
            tuner,
            tables: Tables::new(alphas, n, ts),
            hist: Window::new(n.saturating_sub(1).max(1)),
            started: false,
            xi: 0.0,
            lambda_prev: 0.0,
            prev_ki: 0.0,
            prev_v0: 0.0,
            prev_part: 0.0,
            sig: [0.0; 6],
            p,
        }
    }

    /// Warnings when the error dynamics (4.49) is not shown stable by the
    /// sufficient test Σ|c_i| < 1 (it always holds for 0 < α ≤ 1, where every
    /// c_i > 0 and Σ c_i = 1 − K_I Ω_1/(1 + K_I Ω_N); it may fail for α > 1).
    /// With fuzzy tuning the corners of the (K_I, α) output range are tested.
    pub fn stability_warnings(&self, ts: f64) -> Vec<Warning> {
        let mut corners: Vec<(f64, f64)> = Vec::new();
        match &self.p.fuzzy {
            None => corners.push((self.p.ki, self.p.alpha)),
            Some(f) => {
                let (k0, k1) = f.ki_range();
                let (a0, a1) = f.alpha_range();
                corners.extend_from_slice(&[(k0, a0), (k0, a1), (k1, a0), (k1, a1)]);
            }
        }
        let mut out = Vec::new();
        for (ki, alpha) in corners {
            let c = error_dynamics(ki, alpha, self.p.memory, ts);
            let l1: f64 = c.iter().map(|x| x.abs()).sum();
            if l1.partial_cmp(&1.0) != Some(core::cmp::Ordering::Less) {
                out.push(Warning {
                    code: "dfismc-error-dynamics",
                    path: if self.p.fuzzy.is_some() {
                        "controller.fuzzy"
                    } else {
                        "controller.ki"
                    },
                    message: format!(
                        "DFISMC error dynamics (4.49) with K_I = {ki}, α = {alpha}, N = {}: Σ|c_i| = {l1:.4} >= 1, stability not shown (sufficient test); the analysis gives its poles",
                        self.p.memory
                    ),
                });
            }
        }
        out
    }

    /// The parameters it runs with.
    pub fn params(&self) -> &DfismcParams {
        &self.p
    }

    /// The α values of the precomputed weight tables.
    pub fn alpha_grid(&self) -> &[f64] {
        &self.tables.alphas
    }
}

impl Controller for Dfismc {
    fn step(&mut self, s: &Sample<'_>) -> f64 {
        let e = s.e();
        self.est.update(s.y, s.u_prev);
        let (ki, alpha) = match &self.tuner {
            Some(t) => t.infer(e),
            None => (self.p.ki, self.p.alpha),
        };
        let idx = self.tables.index(alpha);
        let v0 = self.tables.v0[idx];
        // Ξ_k (4.39) with the (K_I, α) that designed u_{k−1}; Ξ_0 = K_I Ω_N e_0.
        if self.started {
            self.xi += self.prev_ki * (self.prev_v0 * e + self.prev_part);
        } else {
            self.xi = ki * v0 * e;
            self.started = true;
        }
        let lambda = e + self.xi; // (4.38)
        let s_var = lambda - self.lambda_prev; // (4.45), Λ_{−1} = 0 (at rest)
        self.lambda_prev = lambda;
        // The part of the next increment known now: Σ over e_{k−N+2}..e_k.
        self.hist.push(e);
        let part = dot(self.tables.coef(idx), self.hist.as_slice());
        // S_{k+1} = 0 (4.47) ⇔ e_{k+1} = (e_k − K_I·part)/(1 + K_I Ω_N) =: e*.
        let e_star = (e - ki * part) / (1.0 + ki * v0);
        let p_hat = self.est.p_hat(); // (2.16)
        // (4.48): e_{k+1} = y_{d,k+1} + known − b1 u_k − p̂_k, solved for u_k.
        let u = (s.y_d_ahead(1) + self.est.known() - p_hat - e_star) / self.est.b1();
        self.prev_ki = ki;
        self.prev_v0 = v0;
        self.prev_part = part;
        self.sig = [s_var, lambda, self.xi, ki, self.tables.alphas[idx], p_hat];
        if u.is_finite() { u } else { s.u_prev }
    }

    fn signals(&self) -> &[f64] {
        &self.sig
    }

    fn reset(&mut self) {
        self.est.reset();
        self.hist.reset();
        self.started = false;
        self.xi = 0.0;
        self.lambda_prev = 0.0;
        self.prev_ki = 0.0;
        self.prev_v0 = 0.0;
        self.prev_part = 0.0;
        self.sig = [0.0; 6];
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use alloc::string::ToString;

    const TS: f64 = 0.0005;

    /// Closed loop on the nominal ARX plant (2.2), no disturbance: returns e_k.
    fn nominal_run(c: &mut Dfismc, yd: &[f64]) -> Vec<f64> {
        let m = ArxModel::thesis();
        let (a, b) = (&m.a, &m.b);
        let (mut y0, mut y1, mut u1) = (0.0, 0.0, 0.0);
        let mut es = Vec::new();
        for k in 0..yd.len() - 1 {
            let u = c.step(&Sample {
                k,
                y: y0,
                u_prev: u1,
                y_d: &yd[k..],
            });
            es.push(yd[k] - y0);
            let y_next = -a[0] * y0 - a[1] * y1 + b[0] * u + b[1] * u1;
            y1 = y0;
            y0 = y_next;
            u1 = u;
        }
        es
    }

    fn fixed(ki: f64, alpha: f64, memory: usize) -> Dfismc {
        Dfismc::new(
            DfismcParams {
                ki,
                alpha,
                memory,
                fuzzy: None,
            },
            &ArxModel::thesis(),
            TS,
        )
    }

    /// α = 1: the coefficients of (4.49) reduce to DISMC's (4.51), 1/(1 + K_I Ts) and zeros.
    #[test]
    fn alpha_one_gives_dismc_coefficients() {
        let c = error_dynamics(1000.0, 1.0, 50, TS);
        assert_eq!(c.len(), 49);
        assert!((c[0] - 1.0 / 1.5).abs() < 1e-12);
        assert!(c[1..].iter().all(|x| x.abs() < 1e-12));
    }

    /// For α < 1 every coefficient is positive and they sum to 1 − K_I Ω_1/(1 + K_I Ω_N) < 1.
    #[test]
    fn alpha_below_one_coefficients_positive_sum_below_one() {
        let (ki, alpha, n) = (1000.0, 0.8, 100);
        let c = error_dynamics(ki, alpha, n, TS);
        assert!(c.iter().all(|&x| x > 0.0));
        let om = super::super::fractional::omega(alpha, n, TS);
        let want = 1.0 - ki * om[0] / (1.0 + ki * om[n - 1]);
        let sum: f64 = c.iter().sum();
        assert!((sum - want).abs() < 1e-12, "{sum} vs {want}");
    }

    /// On the nominal plant with a constant set-point, the simulated error follows (4.49)
    /// once the disturbance estimate is exact (p̂ = 0 here: no disturbance, model exact).
    #[test]
    fn simulated_error_follows_4_49() {
        let (ki, alpha, n) = (800.0, 0.85, 30);
        let mut ctl = fixed(ki, alpha, n);
        let yd = alloc::vec![3.0; 200];
        let es = nominal_run(&mut ctl, &yd);
        let c = error_dynamics(ki, alpha, n, TS);
        for k in 5..es.len() - 1 {
            let mut pred = 0.0;
            for (i, ci) in c.iter().enumerate() {
                if k >= i {
                    pred += ci * es[k - i];
                }
            }
            assert!(
                (es[k + 1] - pred).abs() < 1e-9,
                "k={k}: {} vs {pred}",
                es[k + 1]
            );
        }
    }

    /// With fuzzy tuning the weights come from the α grid, and the reported α is a grid value.
    #[test]
    fn fuzzy_alpha_on_grid() {
        let f = FuzzyConfig::around(1000.0, 1.0);
        let mut c = Dfismc::new(
            DfismcParams {
                ki: 1000.0,
                alpha: 1.0,
                memory: 100,
                fuzzy: Some(f),
            },
            &ArxModel::thesis(),
            TS,
        );
        assert_eq!(c.alpha_grid().len(), 41);
        let yd = alloc::vec![5.0; 50];
        let _ = nominal_run(&mut c, &yd);
        let a = c.signals()[4];
        assert!(c.alpha_grid().contains(&a));
    }

    fn build_table(pairs: &[(&str, Value)]) -> Result<crate::control::Built, ConfigError> {
        let mut t = crate::params::Params::new();
        t.insert("kind".into(), Value::Str("dfismc".into()));
        for (k, v) in pairs {
            t.insert((*k).into(), v.clone());
        }
        let mut w = Vec::new();
        let mut d = BuildContext {
            ts: TS,
            u_min: 0.0,
            u_max: 65.0,
            y_d0: 0.0,
            warnings: &mut w,
        };
        crate::control::build(&t, &mut d)
    }

    /// Bad values are refused naming the key, the value, the range and the equation.
    #[test]
    fn refusals_name_key_and_equation() {
        let e = build_table(&[("alpha", Value::Float(2.5))]).err().unwrap();
        assert_eq!(
            e.to_string(),
            "controller.alpha = 2.5: out of range, allowed (0, 2] (4.39)"
        );
        let e = build_table(&[("memory", Value::Int(0))]).err().unwrap();
        assert_eq!(e.path(), "controller.memory");
        let e = build_table(&[("fuzzy", Value::Str("yes".into()))])
            .err()
            .unwrap();
        assert_eq!(e.path(), "controller.fuzzy");
        let mut f = crate::params::Params::new();
        f.insert("ki_centers".into(), Value::Float(1.0));
        let e = build_table(&[("fuzzy", Value::Table(f))]).err().unwrap();
        assert_eq!(e.path(), "controller.fuzzy.ki_centers");
    }

    /// A `[controller.fuzzy]` table switches the fuzzy block on with its sets.
    #[test]
    fn fuzzy_table_implies_on() {
        let mut f = crate::params::Params::new();
        f.insert(
            "alpha_centres".into(),
            Value::List([0.9, 0.92, 0.94, 0.96, 0.98].map(Value::Float).to_vec()),
        );
        let mut b = build_table(&[("fuzzy", Value::Table(f))]).unwrap();
        let yd = [5.0, 5.0];
        b.controller.step(&Sample {
            k: 0,
            y: 0.0,
            u_prev: 0.0,
            y_d: &yd,
        });
        // |e| = 5 → PH → α PZ = 0.9 (4.53).
        assert!((b.controller.signals()[4] - 0.9).abs() < 1e-12);
    }

    /// α > 1 fails the sufficient stability test (Σ|c_i| ≈ 1.09 at α = 1.5, K_I = 1000):
    /// a warning, not a refusal; α ≤ 1 never warns.
    #[test]
    fn alpha_above_one_warns() {
        let w = fixed(1000.0, 1.5, 100).stability_warnings(TS);
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].code, "dfismc-error-dynamics");
        assert!(fixed(1000.0, 0.7, 100).stability_warnings(TS).is_empty());
        assert!(fixed(1000.0, 1.0, 100).stability_warnings(TS).is_empty());
    }

    /// Reset repeats the run bit for bit.
    #[test]
    fn reset_repeats() {
        let mut c = fixed(1000.0, 0.9, 40);
        let yd: Vec<f64> = (0..120).map(|k| libm::sin(0.05 * k as f64) + 4.0).collect();
        let a = nominal_run(&mut c, &yd);
        c.reset();
        let b = nominal_run(&mut c, &yd);
        assert_eq!(a, b);
    }
}
