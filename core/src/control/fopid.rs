//! Fractional PI^αD^β, (4.19)–(4.23), positional as the thesis writes it:
//! `u_k = K_P e_k + u^{fI}_k + u^{fD}_k`, with the fractional integral either
//! the thesis's recursive one (4.16)–(4.18) scaled by K_I (4.21) or the
//! short-memory one it improves on ((4.11) truncated to N samples), and the
//! Grünwald-Letnikov derivative (4.4) scaled by K_D (4.22, misprint
//! corrected: the sum runs over e(t − jTs); THESIS-NOTES.md).
//!
//! Ranges. The PSO safe zone (4.33)–(4.37) is a tuning zone, not a validity
//! range; the law accepts gains ≥ 0, 0 < α ≤ 2 (the weights (4.18) are
//! defined for any α > 0; above 2 nothing in the thesis), 0 ≤ β ≤ 1 (β = 0:
//! the "derivative" term is K_D e_k; β = 1: the backward difference), and a
//! memory of 1..=10000 samples (the integer N of (4.16)–(4.18), also the
//! length of the sum (4.22)).
//!
//! Time base (`time_base`, an extension of the format). As printed, the
//! weights (4.23) carry Ts^α and the derivative (4.22) Ts^−β with Ts in
//! seconds. With Ts = 0.5 ms that makes Table 4.1's gains unusable: row 1's
//! integral (K_I Ts^α ≈ 5·10⁻⁴ per sample) needs seconds to remove a step
//! error (71 % of a 5 µm step after 3 s on the nominal plant, the example
//! below), and row 2's
//! derivative (K_D Ts^−β ≈ 2.4) destabilises the nominal plant — while the
//! thesis reports smooth, fast steps (Fig. 4.8, 4.10), and compares against a
//! PID (3.109) whose gains are per sample inside the same safe zone
//! (4.33)–(4.35) (Fig. 4.11). With Ts = 1 (time counted in samples) all three
//! rows of Table 4.1 settle in 8–13 ms on the nominal plant. So the default
//! is `time_base = "samples"` (Ts = 1 in (4.4) and (4.18)); `"seconds"` gives
//! the printed scaling. The two are the same law with rescaled gains:
//! K_I(seconds) = K_I(samples)/Ts^α, K_D(seconds) = K_D(samples)·Ts^β.
//!
//! ```
//! use piezolab_core::{Experiment, ExperimentFile, runner};
//!
//! // Table 4.1 row 1 (the defaults) scaled in seconds as printed, on the
//! // nominal plant (2.2): after 3 s y holds 71.3 % of the 5 µm step.
//! let file = ExperimentFile::parse(
//!     r#"
//! [run]
//! duration_s = 3.0
//! [stage]
//! preset = "nominal"
//! [reference]
//! kind = "step"
//! to_um = 5.0
//! at_s = 0.0
//! [controller]
//! kind = "fopid"
//! time_base = "seconds"
//! "#,
//! )?;
//! let out = runner::run(&Experiment::new(file)?)?;
//! let reached = out.trace.y.last().copied().unwrap_or(0.0) / 5.0;
//! assert!((reached - 0.713).abs() < 5e-4, "{reached}");
//! # Ok::<(), piezolab_core::ConfigError>(())
//! ```
//!
//! Anti-windup (not in the thesis). The positional form holds an integral
//! state u^{fI}; the runner clamps u to the actuator range and reports the
//! value applied as u_{k−1}. When the previous output was clamped (the
//! applied u_{k−1} differs from what the law returned) and this sample's
//! integral increment would push further into the limit, the increment is
//! skipped (conditional integration); the FOI's error history still records
//! e_k, so the fractional weights stay those of (4.21). The short-memory
//! integral is a bounded window sum with no state to wind up, so it is left
//! as it is.

use alloc::boxed::Box;

use super::fractional;
use super::fractional::{GlDerivative, RecursiveFoi, ShortMemoryFoi};
use super::linear::{Form, Linear, LinearContext};
use super::{BuildContext, Controller, LawInfo, Sample};
use crate::error::ConfigError;
use crate::params::{Bound, ParamKind, ParamReader, ParamSpec};
use crate::poly::Poly;
use alloc::vec::Vec;

const KP: ParamSpec = ParamSpec::real(
    "kp",
    "K_P",
    0.3635,
    Bound::Closed(0.0),
    Bound::None,
    "V/µm",
    "(4.20)",
    "proportional gain; default Table 4.1 row 1",
);
const KI: ParamSpec = ParamSpec::real(
    "ki",
    "K_I",
    0.8845,
    Bound::Closed(0.0),
    Bound::None,
    "V/µm",
    "(4.21)",
    "gain of the fractional integral (per sample^α, or per s^α with time_base = seconds); default Table 4.1 row 1",
);
const KD: ParamSpec = ParamSpec::real(
    "kd",
    "K_D",
    0.4924,
    Bound::Closed(0.0),
    Bound::None,
    "V/µm",
    "(4.22)",
    "gain of the Grünwald-Letnikov derivative (per sample^−β, or s^β with time_base = seconds); default Table 4.1 row 1",
);
const ALPHA: ParamSpec = ParamSpec::real(
    "alpha",
    "α",
    0.9875,
    Bound::Open(0.0),
    Bound::Closed(2.0),
    "",
    "(4.23)",
    "order of the fractional integral (PSO safe zone (4.36): 0.9 < α ≤ 1)",
);
const BETA: ParamSpec = ParamSpec::real(
    "beta",
    "β",
    0.1125,
    Bound::Closed(0.0),
    Bound::Closed(1.0),
    "",
    "(4.22)",
    "order of the fractional derivative (PSO safe zone (4.37): 0 < β ≤ 1)",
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
    equation: "(4.16)",
    doc: "memory length N = [L/Ts] of the fractional integral and derivative",
};
const TIME_BASE: ParamSpec = ParamSpec {
    name: "time_base",
    symbol: "Ts",
    kind: ParamKind::Choice {
        default: "samples",
        options: &["samples", "seconds"],
    },
    unit: "",
    equation: "(4.4), (4.18)",
    doc: "the Ts of the weights: \"samples\" (Ts = 1: K_I, K_D per sample, the scale of Table 4.1, the PSO safe zone (4.33)-(4.37) and the PID (3.109)) or \"seconds\" (Ts in s, as (4.4) and (4.18) print it)",
};
const FOI: ParamSpec = ParamSpec {
    name: "foi",
    symbol: "",
    kind: ParamKind::Choice {
        default: "recursive",
        options: &["recursive", "short-memory"],
    },
    unit: "",
    equation: "(4.16)–(4.18)",
    doc: "fractional integral: the thesis's recursive one (4.16)–(4.18) or the short-memory (4.11) it improves on",
};

/// Registry entry.
pub static INFO: LawInfo = LawInfo {
    kind: "fopid",
    title: "Fractional PI^αD^β",
    equations: "(4.19)–(4.23)",
    params: &[KP, KI, KD, ALPHA, BETA, MEMORY, FOI, TIME_BASE],
    signals: &["p_term", "i_term", "d_term"],
    signal_specs: &[],
    build,
    linear,
};

fn build(
    r: &mut ParamReader<'_>,
    d: &mut BuildContext<'_>,
) -> Result<Box<dyn Controller>, ConfigError> {
    let (p, per_sample) = read_params(r)?;
    Ok(Box::new(Fopid::new(p, if per_sample { 1.0 } else { d.ts })))
}

/// The fractional PI^αD^β's linear form (4.19)–(4.23): `R = 1 − q`,
/// `S = T = (1 − q)(K_P + K_D G(q)) + K_I F(q)` with G the Grünwald-Letnikov
/// sum (4.4) and F the recursive integral's increment (4.17) (exact from
/// the first sample, the history being at rest); with
/// `foi = "short-memory"`, `R = 1`, `S = T = K_P + K_D G + K_I W(q)`, W the
/// truncated (4.11). Degree ≈ N: one root per sample of memory. The
/// weights use the law's `time_base` (Ts = 1 for `"samples"`).
fn linear(r: &mut ParamReader<'_>, cx: &LinearContext<'_>) -> Result<Linear, ConfigError> {
    let (p, per_sample) = read_params(r)?;
    let memory = p.memory.max(1);
    let ts = if per_sample { 1.0 } else { cx.ts };
    // u^fD = K_D Ts^{−β} Σ_{j=0}^{N} (−1)^j C(β, j) e_{k−j} (4.22), (4.4).
    let gl = fractional::gl_coefficients(p.beta, memory);
    let d = Poly::new(&gl).scale(p.kd * libm::pow(ts, -p.beta));
    let pd = d.add(&Poly::constant(p.kp));
    let (r, s, eq) = match p.foi {
        FoiKind::ShortMemory => {
            // ζ_k = Σ_j Ω_j e_{k−N+j} (4.11) truncated: an FIR, R = 1.
            let w = fractional::omega(p.alpha, memory, ts);
            let fir: Vec<f64> = w.iter().rev().copied().collect();
            let s = pd.add(&Poly::new(&fir).scale(p.ki));
            (
                Poly::constant(1.0),
                s,
                "(4.19)–(4.22), short-memory integral",
            )
        }
        FoiKind::Recursive => {
            // (1 − q) u^fI = K_I F(q) e (4.21): F from the increment
            // weights of (4.17), exact from k = 0 (history at rest).
            let v = fractional::increment_weights(p.alpha, memory, ts);
            let f: Vec<f64> = v.iter().rev().copied().collect();
            let s = Poly::delta().mul(&pd).add(&Poly::new(&f).scale(p.ki));
            (
                Poly::delta(),
                s,
                "(4.19)–(4.23), recursive integral (4.16)–(4.17)",
            )
        }
    };
    let t = s.clone();
    Ok(Linear::new(eq, Form::Rst { r, s, t }))
}

/// The law's parameters from its table, and whether its weights count time
/// in samples (`time_base = "samples"`, Ts = 1) rather than seconds.
fn read_params(r: &mut ParamReader<'_>) -> Result<(FopidParams, bool), ConfigError> {
    let kp = r.real(&KP)?;
    let ki = r.real(&KI)?;
    let kd = r.real(&KD)?;
    let alpha = r.real(&ALPHA)?;
    let beta = r.real(&BETA)?;
    let memory = r.int(&MEMORY)? as usize;
    let foi = if r.choice(&FOI)? == 0 {
        FoiKind::Recursive
    } else {
        FoiKind::ShortMemory
    };
    let per_sample = r.choice(&TIME_BASE)? == 0;
    let p = FopidParams {
        kp,
        ki,
        kd,
        alpha,
        beta,
        memory,
        foi,
    };
    Ok((p, per_sample))
}

/// Which fractional integral the law uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FoiKind {
    /// The thesis's recursive FOI (4.16)–(4.18).
    Recursive,
    /// (4.11) truncated to the last N samples (ref. \[49\] of the thesis).
    ShortMemory,
}

/// The parameters of (4.19)–(4.23).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FopidParams {
    /// K_P ≥ 0, V/µm.
    pub kp: f64,
    /// K_I ≥ 0.
    pub ki: f64,
    /// K_D ≥ 0.
    pub kd: f64,
    /// α in (0, 2].
    pub alpha: f64,
    /// β in [0, 1].
    pub beta: f64,
    /// N ≥ 1, samples.
    pub memory: usize,
    /// The integral's approximation.
    pub foi: FoiKind,
}

#[derive(Clone, Debug)]
enum Integral {
    Recursive(RecursiveFoi),
    Short(ShortMemoryFoi),
}

/// The fractional PI^αD^β (4.19)–(4.23). Construction allocates the
/// histories (N + 1 samples each); a step never allocates and costs O(N).
#[derive(Clone, Debug)]
pub struct Fopid {
    p: FopidParams,
    integral: Integral,
    deriv: GlDerivative,
    /// u^{fI}_{k−1} (4.21).
    u_i: f64,
    /// What the law returned last (to detect the actuator clamp).
    last_u: f64,
    sig: [f64; 3],
}

impl Fopid {
    /// The law at rest with parameters `p` (taken as valid); `ts` is the Ts
    /// of the weights (4.4), (4.18): 1 for `time_base = "samples"`, the
    /// sample time in seconds for `"seconds"`.
    pub fn new(p: FopidParams, ts: f64) -> Self {
        let integral = match p.foi {
            FoiKind::Recursive => Integral::Recursive(RecursiveFoi::new(p.alpha, p.memory, ts)),
            FoiKind::ShortMemory => Integral::Short(ShortMemoryFoi::new(p.alpha, p.memory, ts)),
        };
        Self {
            deriv: GlDerivative::new(p.beta, p.memory, ts),
            integral,
            p,
            u_i: 0.0,
            last_u: 0.0,
            sig: [0.0; 3],
        }
    }
}

impl Controller for Fopid {
    fn step(&mut self, s: &Sample<'_>) -> f64 {
        let e = s.e();
        let up = self.p.kp * e; // (4.20)
        let ui = match &mut self.integral {
            Integral::Recursive(f) => {
                // (4.21): u^fI_k = u^fI_{k−1} + K_I [Σ Ω_j ẽ + Ω_1 e_{k−N+1}].
                let inc = self.p.ki * f.push_increment(e);
                // Anti-windup: skip the increment while the last output was
                // clamped on the side this increment pushes towards.
                let clamped_high = self.last_u > s.u_prev;
                let clamped_low = self.last_u < s.u_prev;
                if !((clamped_high && inc > 0.0) || (clamped_low && inc < 0.0)) {
                    f.accept(inc);
                    self.u_i += inc;
                }
                self.u_i
            }
            Integral::Short(f) => self.p.ki * f.push(e),
        };
        let ud = self.p.kd * self.deriv.push(e); // (4.22)
        self.sig = [up, ui, ud];
        let u = up + ui + ud; // (4.19)
        if u.is_finite() {
            self.last_u = u;
            u
        } else {
            // Unreachable with finite e and finite gains; hold the applied input.
            self.last_u = s.u_prev;
            s.u_prev
        }
    }

    fn signals(&self) -> &[f64] {
        &self.sig
    }

    fn reset(&mut self) {
        match &mut self.integral {
            Integral::Recursive(f) => f.reset(),
            Integral::Short(f) => f.reset(),
        }
        self.deriv.reset();
        self.u_i = 0.0;
        self.last_u = 0.0;
        self.sig = [0.0; 3];
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use alloc::string::ToString;

    const TS: f64 = 0.0005;

    fn params(foi: FoiKind) -> FopidParams {
        FopidParams {
            kp: 0.3,
            ki: 50.0,
            kd: 0.2,
            alpha: 0.9,
            beta: 0.5,
            memory: 20,
            foi,
        }
    }

    /// Drives the law open loop with a constant error and no clamp.
    fn open_loop(c: &mut Fopid, n: usize) -> f64 {
        let yd = [1.0, 1.0];
        let mut u = 0.0;
        for k in 0..n {
            u = c.step(&Sample {
                k,
                y: 0.0,
                u_prev: u,
                y_d: &yd,
            });
        }
        u
    }

    /// With α = β = 1 the law is a positional PID: K_P e + K_I Ts Σe + K_D Δe/Ts.
    #[test]
    fn integer_orders_give_pid() {
        let p = FopidParams {
            alpha: 1.0,
            beta: 1.0,
            ..params(FoiKind::Recursive)
        };
        let mut c = Fopid::new(p, TS);
        let mut sum = 0.0;
        let mut prev = 0.0;
        let mut u = 0.0;
        for k in 0..60 {
            let e = libm::sin(0.1 * k as f64);
            let yd = [e, e];
            u = c.step(&Sample {
                k,
                y: 0.0,
                u_prev: u,
                y_d: &yd,
            });
            sum += e;
            let want = p.kp * e + p.ki * TS * sum + p.kd * (e - prev) / TS;
            assert!((u - want).abs() < 1e-9 * (1.0 + want.abs()), "k={k}");
            prev = e;
        }
    }

    /// With a constant error the recursive integral keeps growing; the short-memory one stops.
    #[test]
    fn short_memory_integral_saturates() {
        let mut r = Fopid::new(params(FoiKind::Recursive), TS);
        let mut s = Fopid::new(params(FoiKind::ShortMemory), TS);
        open_loop(&mut r, 100);
        open_loop(&mut s, 100);
        let (ir, is) = (r.signals()[1], s.signals()[1]);
        open_loop(&mut r, 100);
        open_loop(&mut s, 100);
        assert!(r.signals()[1] > 1.5 * ir);
        assert_eq!(s.signals()[1], is);
    }

    /// While the output is clamped high the integral does not grow (conditional integration).
    #[test]
    fn anti_windup_freezes_integral_when_clamped() {
        let mut c = Fopid::new(params(FoiKind::Recursive), TS);
        let yd = [1.0, 1.0];
        let mut u_applied = 0.0;
        let mut i_at_clamp = None;
        for k in 0..200 {
            let u = c.step(&Sample {
                k,
                y: 0.0,
                u_prev: u_applied,
                y_d: &yd,
            });
            u_applied = u.min(0.35); // an actuator limit the P term alone nearly reaches
            if k == 50 {
                i_at_clamp = Some(c.signals()[1]);
            }
        }
        assert_eq!(c.signals()[1], i_at_clamp.unwrap());
    }

    /// Bad values are refused naming the key, the value, the range and the equation.
    #[test]
    fn refusals_name_key_and_equation() {
        use crate::params::{Params, Value};
        let build = |k: &str, v: Value| {
            let mut t = Params::new();
            t.insert("kind".into(), Value::Str("fopid".into()));
            t.insert(k.into(), v);
            let mut w = alloc::vec::Vec::new();
            let mut d = BuildContext {
                ts: TS,
                u_min: 0.0,
                u_max: 65.0,
                y_d0: 0.0,
                warnings: &mut w,
            };
            crate::control::build(&t, &mut d)
                .err()
                .map(|e| e.to_string())
        };
        assert_eq!(
            build("alpha", Value::Float(0.0)).unwrap(),
            "controller.alpha = 0: out of range, allowed (0, 2] (4.23)"
        );
        assert_eq!(
            build("beta", Value::Float(1.5)).unwrap(),
            "controller.beta = 1.5: out of range, allowed [0, 1] (4.22)"
        );
        assert_eq!(
            build("memory", Value::Int(0)).unwrap(),
            "controller.memory = 0: out of range, allowed 1..=10000 (4.16)"
        );
        assert!(
            build("foi", Value::Str("exact".into()))
                .unwrap()
                .contains("recursive, short-memory")
        );
        assert_eq!(build("kp", Value::Float(0.2)), None);
    }

    /// Reset brings the law back to its initial state: the same inputs give the same outputs.
    #[test]
    fn reset_repeats() {
        let mut c = Fopid::new(params(FoiKind::Recursive), TS);
        let a = open_loop(&mut c, 37);
        c.reset();
        let b = open_loop(&mut c, 37);
        assert_eq!(a.to_bits(), b.to_bits());
    }
}
