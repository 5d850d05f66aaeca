//! Tracking metrics exactly as the experiment format defines them.
//!
//! Two ways to the same figures: the batch functions over whole columns
//! ([`compute`], [`rmste`], …) and [`StreamMetrics`], which takes one sample
//! at a time in constant memory (what a run of hours needs). Both sum in the
//! same order (k = 0, 1, …, from 0.0), so they agree to the bit.
//!
//! # Step figures, against MATLAB's `stepinfo` and python-control's `step_info`
//!
//! For a step reference from `from` to `to` at `at_s` (sample k₀ =
//! round(at_s/Ts)), with size `S = to − from`, every figure is read from the
//! samples k ≥ k₀ and every time is counted from the step (t = (k − k₀)·Ts):
//!
//! | figure | here | `stepinfo` (MATLAB) | `step_info` (python-control) |
//! |---|---|---|---|
//! | final value | the commanded `to` | `yfinal`: the response's steady state (data: its last sample) | `yfinal`: DC gain (data: last sample) |
//! | `overshoot_pct` | 100·max(sgn S·(y − to))/\|S\|, ≥ 0 | `Overshoot`: 100·(max y − yfinal)/(yfinal − yinit) | `Overshoot`: the same as MATLAB |
//! | `settling_time_s` | after the last sample with \|y − to\| > 2 % of \|S\| | `SettlingTime`: \|y − yfinal\| stays below 2 % of its peak (= \|S\| from rest) | `SettlingTime`: \|y − yfinal\| stays below 2 % of \|yfinal\| |
//! | `rise_time_s` | first sample ≥ 90 % of S minus first sample ≥ 10 % of S (in S's direction) | `RiseTime`, 10–90 % of yfinal − yinit (interpolated) | `RiseTime`, 10–90 %, at sample times |
//! | `peak_time_s` | the first sample of the largest sgn S·(y − from) | `PeakTime`: time of max \|y\| | `PeakTime`: time of max \|y\| |
//!
//! So on a loop that tracks its step without steady-state error, from rest
//! (`from` = 0, the step at t = 0), the figures equal `step_info`'s on the
//! same samples, and `stepinfo`'s up to its interpolation (less than one Ts
//! for the times). They differ by design where the loop does not reach `to`:
//! here the band and the overshoot are about the reference the controller
//! was asked to track (what a tracking error means), not about where the
//! response happened to end. Times are at sample resolution (multiples of
//! Ts); `settling_time_s`, `rise_time_s` and `peak_time_s` are None when the
//! response never settles or never reaches 90 % of the step.

use serde::{Deserialize, Serialize};

/// The figures of one run. In JSON, `rmste_ss_um` and `maxte_ss_um` are
/// `null` when no steady-state sample was recorded (a run that stopped
/// before `steady_state_from_s`): a 0.0 there would claim a perfect steady
/// state that was never seen. Every other figure is a finite number.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(into = "MetricsJson", from = "MetricsJson")]
pub struct Metrics {
    /// RMS of e over the whole run, µm.
    pub rmste_um: f64,
    /// max |e| over the whole run, µm.
    pub maxte_um: f64,
    /// RMSTE (2.95) from `steady_state_from_s` on, µm.
    pub rmste_ss_um: f64,
    /// max |e| from `steady_state_from_s` on, µm.
    pub maxte_ss_um: f64,
    /// ITAE (4.25): `Ts Σ_k kTs |e_k|`, µm·s².
    pub itae: f64,
    /// Step references only: overshoot past the final value, % of the step.
    pub overshoot_pct: Option<f64>,
    /// Step references only: time from the step until y stays within 2 % of
    /// the step size around the final value, s; None if it never settles.
    pub settling_time_s: Option<f64>,
    /// Step references only (an extension of the experiment format): the
    /// 10–90 % rise time, s, from the first sample past 10 % of the step to
    /// the first past 90 % (see the module doc); None if y never reaches
    /// 90 %.
    pub rise_time_s: Option<f64>,
    /// Step references only (an extension): time from the step to the
    /// first sample of the largest excursion in the step's direction, s.
    pub peak_time_s: Option<f64>,
    /// Smallest applied u, V.
    pub u_min_v: f64,
    /// Largest applied u, V.
    pub u_max_v: f64,
    /// Samples of the steady-state window (from k_ss on) that were
    /// recorded: 0 when the run stopped before it, and then the `_ss`
    /// figures are no figures (0.0 here, `null` in JSON).
    pub steady_state_samples: usize,
}

/// What a figure of [`Metrics`] is, for a front end's table: its JSON key,
/// a short label, its unit, the thesis's equation and a one-line doc.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MetricSpec {
    /// The key in `run --json`'s `metrics`.
    pub key: &'static str,
    /// A column heading.
    pub label: &'static str,
    /// Its unit (`""`: a count).
    pub unit: &'static str,
    /// The thesis's equation, if any.
    pub equation: &'static str,
    /// What it measures.
    pub doc: &'static str,
}

impl MetricSpec {
    /// A figure's spec from its key, label, unit, equation and doc.
    pub const fn new(
        key: &'static str,
        label: &'static str,
        unit: &'static str,
        equation: &'static str,
        doc: &'static str,
    ) -> Self {
        Self {
            key,
            label,
            unit,
            equation,
            doc,
        }
    }
}

/// Every figure of [`Metrics`], in the order a table shows them (the
/// steady-state figures first: the thesis's tables compare those).
pub static METRIC_SPECS: &[MetricSpec] = &[
    MetricSpec::new(
        "rmste_ss_um",
        "RMSTE ss",
        "µm",
        "(2.95)",
        "RMS tracking error from steady_state_from_s on",
    ),
    MetricSpec::new(
        "maxte_ss_um",
        "MAXTE ss",
        "µm",
        "",
        "max |e| from steady_state_from_s on",
    ),
    MetricSpec::new(
        "rmste_um",
        "RMSTE",
        "µm",
        "",
        "RMS tracking error over the whole run",
    ),
    MetricSpec::new("maxte_um", "MAXTE", "µm", "", "max |e| over the whole run"),
    MetricSpec::new(
        "itae",
        "ITAE",
        "µm·s²",
        "(4.25)",
        "time-weighted absolute error, Ts Σ kTs |e_k|",
    ),
    MetricSpec::new(
        "overshoot_pct",
        "Overshoot",
        "%",
        "",
        "overshoot past the final value, % of the step (step references)",
    ),
    MetricSpec::new(
        "settling_time_s",
        "Settling",
        "s",
        "",
        "2 % settling time from the step (step references)",
    ),
    MetricSpec::new(
        "rise_time_s",
        "Rise",
        "s",
        "",
        "10–90 % rise time (step references)",
    ),
    MetricSpec::new(
        "peak_time_s",
        "Peak at",
        "s",
        "",
        "time from the step to the peak (step references)",
    ),
    MetricSpec::new("u_min_v", "u min", "V", "", "smallest applied u"),
    MetricSpec::new("u_max_v", "u max", "V", "", "largest applied u"),
    MetricSpec::new(
        "steady_state_samples",
        "ss samples",
        "",
        "",
        "samples recorded from steady_state_from_s on (0: the _ss figures are none)",
    ),
];

/// [`Metrics`] as JSON spells it: the `_ss` figures null without a
/// steady-state sample.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
struct MetricsJson {
    rmste_um: f64,
    maxte_um: f64,
    rmste_ss_um: Option<f64>,
    maxte_ss_um: Option<f64>,
    itae: f64,
    overshoot_pct: Option<f64>,
    settling_time_s: Option<f64>,
    #[serde(default)]
    rise_time_s: Option<f64>,
    #[serde(default)]
    peak_time_s: Option<f64>,
    u_min_v: f64,
    u_max_v: f64,
    #[serde(default)]
    steady_state_samples: Option<usize>,
}

impl From<Metrics> for MetricsJson {
    fn from(m: Metrics) -> Self {
        let ss = |x: f64| (m.steady_state_samples > 0).then_some(x);
        Self {
            rmste_um: m.rmste_um,
            maxte_um: m.maxte_um,
            rmste_ss_um: ss(m.rmste_ss_um),
            maxte_ss_um: ss(m.maxte_ss_um),
            itae: m.itae,
            overshoot_pct: m.overshoot_pct,
            settling_time_s: m.settling_time_s,
            rise_time_s: m.rise_time_s,
            peak_time_s: m.peak_time_s,
            u_min_v: m.u_min_v,
            u_max_v: m.u_max_v,
            steady_state_samples: Some(m.steady_state_samples),
        }
    }
}

impl From<MetricsJson> for Metrics {
    fn from(j: MetricsJson) -> Self {
        // Older JSON has no count: a figure given means a window recorded.
        let n = j
            .steady_state_samples
            .unwrap_or(usize::from(j.rmste_ss_um.is_some()));
        Self {
            rmste_um: j.rmste_um,
            maxte_um: j.maxte_um,
            rmste_ss_um: j.rmste_ss_um.unwrap_or(0.0),
            maxte_ss_um: j.maxte_ss_um.unwrap_or(0.0),
            itae: j.itae,
            overshoot_pct: j.overshoot_pct,
            settling_time_s: j.settling_time_s,
            rise_time_s: j.rise_time_s,
            peak_time_s: j.peak_time_s,
            u_min_v: j.u_min_v,
            u_max_v: j.u_max_v,
            steady_state_samples: n,
        }
    }
}

/// RMSTE (2.95) of `e[k_ss..]`: `sqrt(Σ_{k=k_ss}^{N} e_k² / (N − k_ss))`.
pub fn rmste(e: &[f64], k_ss: usize) -> f64 {
    let tail = &e[k_ss.min(e.len())..];
    if tail.is_empty() {
        return 0.0;
    }
    libm::sqrt(tail.iter().fold(0.0, |s, x| s + x * x) / tail.len() as f64)
}

/// The larger of a running extreme `m` and `x`, keeping `m` when `x` is
/// NaN (as `f64::max` does) or equal: a comparison the compiler keeps
/// inline. `f64::max` is a call to `fmax` in wasm, four of them a sample
/// in the streamed metrics. The batch and the stream share it,
/// so they agree bit for bit (signed zeros included).
#[inline(always)]
fn larger(m: f64, x: f64) -> f64 {
    if x > m { x } else { m }
}

/// The smaller of a running extreme `m` and `x` (see [`larger`]).
#[inline(always)]
fn smaller(m: f64, x: f64) -> f64 {
    if x < m { x } else { m }
}

/// MAXTE: max |e| of `e[k_ss..]`.
pub fn maxte(e: &[f64], k_ss: usize) -> f64 {
    e[k_ss.min(e.len())..]
        .iter()
        .fold(0.0, |m, x| larger(m, x.abs()))
}

/// ITAE (4.25): `Ts Σ_{k=0}^{M} kTs |e_k|`.
pub fn itae(e: &[f64], ts: f64) -> f64 {
    ts * e
        .iter()
        .enumerate()
        .fold(0.0, |s, (k, x)| s + k as f64 * ts * x.abs())
}

/// Overshoot (%) and 2 % settling time (s, from the step) of a step from
/// `from` to `to` at sample `k_step`.
pub fn step_response(y: &[f64], ts: f64, from: f64, to: f64, k_step: usize) -> (f64, Option<f64>) {
    let size = to - from;
    let after = &y[k_step.min(y.len())..];
    if size == 0.0 || after.is_empty() {
        return (0.0, Some(0.0));
    }
    let dir = size.signum();
    let peak = after
        .iter()
        .fold(f64::MIN, |m, &v| larger(m, dir * (v - to)));
    let overshoot = (peak / size.abs() * 100.0).max(0.0);
    let band = 0.02 * size.abs();
    // The last sample outside the band; settled right after it.
    let settling = match after.iter().rposition(|&v| (v - to).abs() > band) {
        None => Some(0.0),
        Some(i) if i + 1 >= after.len() => None,
        Some(i) => Some((i + 1) as f64 * ts),
    };
    (overshoot, settling)
}

/// The 10–90 % rise time and the peak time (s, from the step) of a step
/// from `from` to `to` at sample `k_step`, by the module doc's definitions:
/// `(rise_time_s, peak_time_s)`. A zero step gives `(Some(0), Some(0))`;
/// a response that never reaches 90 % has no rise time.
pub fn step_times(
    y: &[f64],
    ts: f64,
    from: f64,
    to: f64,
    k_step: usize,
) -> (Option<f64>, Option<f64>) {
    let size = to - from;
    let after = &y[k_step.min(y.len())..];
    if size == 0.0 || after.is_empty() {
        return (Some(0.0), Some(0.0));
    }
    let mut t = StepTimes::new(from, size);
    for (i, &v) in after.iter().enumerate() {
        t.push(i, v);
    }
    t.result(ts)
}

/// The running state of [`step_times`], shared by the batch and the stream.
#[derive(Clone, Copy, Debug)]
struct StepTimes {
    from: f64,
    size: f64,
    dir: f64,
    first10: Option<usize>,
    first90: Option<usize>,
    peak: f64,
    peak_at: usize,
}

impl StepTimes {
    fn new(from: f64, size: f64) -> Self {
        Self {
            from,
            size,
            dir: size.signum(),
            first10: None,
            first90: None,
            peak: f64::MIN,
            peak_at: 0,
        }
    }

    /// Sample `i` (counted from the step) reads `y`.
    #[inline]
    fn push(&mut self, i: usize, y: f64) {
        // Progress along the step, as a fraction of it (1 = at `to`).
        let x = self.dir * (y - self.from);
        let frac = x / self.size.abs();
        if self.first10.is_none() && frac >= 0.1 {
            self.first10 = Some(i);
        }
        if self.first90.is_none() && frac >= 0.9 {
            self.first90 = Some(i);
        }
        // Strictly greater: the first sample of the peak.
        if x > self.peak {
            self.peak = x;
            self.peak_at = i;
        }
    }

    fn result(&self, ts: f64) -> (Option<f64>, Option<f64>) {
        let rise = match (self.first10, self.first90) {
            (Some(a), Some(b)) => Some((b - a) as f64 * ts),
            _ => None,
        };
        (rise, Some(self.peak_at as f64 * ts))
    }
}

/// The smallest or largest u of `n` samples: with none taken, the stage is
/// still at rest, u = 0 (the experiment format's start), not ±∞.
fn u_range(x: f64, n: usize) -> f64 {
    if n == 0 { 0.0 } else { x }
}

/// Every metric of a trace.
pub fn compute(
    e: &[f64],
    y: &[f64],
    u: &[f64],
    ts: f64,
    k_ss: usize,
    step: Option<(f64, f64, f64)>,
) -> Metrics {
    let (overshoot_pct, settling_time_s, rise_time_s, peak_time_s) = match step {
        Some((from, to, at)) => {
            let k = libm::round(at / ts) as usize;
            let (o, s) = step_response(y, ts, from, to, k);
            let (r, p) = step_times(y, ts, from, to, k);
            (Some(o), s, r, p)
        }
        None => (None, None, None, None),
    };
    Metrics {
        rmste_um: rmste(e, 0),
        maxte_um: maxte(e, 0),
        rmste_ss_um: rmste(e, k_ss),
        maxte_ss_um: maxte(e, k_ss),
        itae: itae(e, ts),
        overshoot_pct,
        settling_time_s,
        rise_time_s,
        peak_time_s,
        u_min_v: u_range(u.iter().copied().fold(f64::INFINITY, smaller), u.len()),
        u_max_v: u_range(u.iter().copied().fold(f64::NEG_INFINITY, larger), u.len()),
        steady_state_samples: e.len().saturating_sub(k_ss),
    }
}

/// The step figures of [`step_response`], one sample at a time.
#[derive(Clone, Copy, Debug)]
struct StepStream {
    to: f64,
    size: f64,
    dir: f64,
    band: f64,
    k_step: usize,
    /// Samples from `k_step` on.
    after: usize,
    peak: f64,
    /// The last sample (counted from `k_step`) outside the band.
    last_out: Option<usize>,
    /// Rise and peak times.
    times: StepTimes,
}

/// Every figure of [`compute`], computed as samples stream in, in constant
/// memory: push e_k, y_k, u_k for k = 0, 1, … and read [`StreamMetrics::metrics`]
/// at any time. The result equals [`compute`] over the same columns bit for
/// bit (same operations, same order).
#[derive(Clone, Copy, Debug)]
pub struct StreamMetrics {
    ts: f64,
    k_ss: usize,
    n: usize,
    sum_e2: f64,
    max_e: f64,
    n_ss: usize,
    sum_e2_ss: f64,
    max_e_ss: f64,
    itae_sum: f64,
    /// `n as f64`, counted in f64 (exact below 2⁵³ samples; saves the
    /// integer conversion a sample).
    k_f64: f64,
    u_min: f64,
    u_max: f64,
    step: Option<StepStream>,
}

impl StreamMetrics {
    /// Figures of a run sampled every `ts`, whose steady state starts at
    /// sample `k_ss`, with the step `(from, to, at_s)` for a step reference.
    pub fn new(ts: f64, k_ss: usize, step: Option<(f64, f64, f64)>) -> Self {
        let step = step.map(|(from, to, at)| {
            let size = to - from;
            StepStream {
                to,
                size,
                dir: size.signum(),
                band: 0.02 * size.abs(),
                k_step: libm::round(at / ts) as usize,
                after: 0,
                peak: f64::MIN,
                last_out: None,
                times: StepTimes::new(from, size),
            }
        });
        Self {
            ts,
            k_ss,
            n: 0,
            sum_e2: 0.0,
            max_e: 0.0,
            n_ss: 0,
            sum_e2_ss: 0.0,
            max_e_ss: 0.0,
            itae_sum: 0.0,
            k_f64: 0.0,
            u_min: f64::INFINITY,
            u_max: f64::NEG_INFINITY,
            step,
        }
    }

    /// Takes sample k = [`StreamMetrics::count`]: its error e_k, output y_k
    /// and applied input u_k.
    #[inline(always)]
    pub fn push_sample(&mut self, e: f64, y: f64, u: f64) {
        let k = self.n;
        let e2 = e * e;
        let ea = e.abs();
        self.sum_e2 += e2;
        self.max_e = larger(self.max_e, ea);
        if k >= self.k_ss {
            self.n_ss += 1;
            self.sum_e2_ss += e2;
            self.max_e_ss = larger(self.max_e_ss, ea);
        }
        self.itae_sum += self.k_f64 * self.ts * ea;
        self.k_f64 += 1.0;
        self.u_min = smaller(self.u_min, u);
        self.u_max = larger(self.u_max, u);
        if let Some(s) = &mut self.step
            && k >= s.k_step
        {
            s.peak = larger(s.peak, s.dir * (y - s.to));
            if (y - s.to).abs() > s.band {
                s.last_out = Some(s.after);
            }
            s.times.push(s.after, y);
            s.after += 1;
        }
        self.n += 1;
    }

    /// Samples taken.
    pub fn count(&self) -> usize {
        self.n
    }

    /// The figures of the samples taken so far.
    pub fn metrics(&self) -> Metrics {
        let rms = |sum: f64, n: usize| {
            if n == 0 {
                0.0
            } else {
                libm::sqrt(sum / n as f64)
            }
        };
        let (rise_time_s, peak_time_s) = match &self.step {
            None => (None, None),
            Some(s) if s.size == 0.0 || s.after == 0 => (Some(0.0), Some(0.0)),
            Some(s) => s.times.result(self.ts),
        };
        let (overshoot_pct, settling_time_s) = match &self.step {
            None => (None, None),
            Some(s) if s.size == 0.0 || s.after == 0 => (Some(0.0), Some(0.0)),
            Some(s) => {
                let overshoot = (s.peak / s.size.abs() * 100.0).max(0.0);
                let settling = match s.last_out {
                    None => Some(0.0),
                    Some(i) if i + 1 >= s.after => None,
                    Some(i) => Some((i + 1) as f64 * self.ts),
                };
                (Some(overshoot), settling)
            }
        };
        Metrics {
            rmste_um: rms(self.sum_e2, self.n),
            maxte_um: self.max_e,
            rmste_ss_um: rms(self.sum_e2_ss, self.n_ss),
            maxte_ss_um: self.max_e_ss,
            itae: self.ts * self.itae_sum,
            overshoot_pct,
            settling_time_s,
            rise_time_s,
            peak_time_s,
            u_min_v: u_range(self.u_min, self.n),
            u_max_v: u_range(self.u_max, self.n),
            steady_state_samples: self.n_ss,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// RMSTE (2.95) of a constant error is that error; the steady-state window starts at k_ss.
    #[test]
    fn rmste_window() {
        let e = [5.0, 5.0, 1.0, -1.0];
        assert_eq!(rmste(&e, 2), 1.0);
        assert_eq!(maxte(&e, 2), 1.0);
        assert_eq!(maxte(&e, 0), 5.0);
    }

    /// ITAE (4.25) weights by time: e = 1 for k = 0..3 at Ts = 1 gives 0+1+2.
    #[test]
    fn itae_weights_time() {
        assert_eq!(itae(&[1.0, 1.0, 1.0], 1.0), 3.0);
    }

    /// A response that overshoots by 10 % and settles after 3 samples.
    #[test]
    fn step_figures() {
        let y = [0.0, 0.5, 1.1, 1.05, 1.0, 1.0];
        let (o, s) = step_response(&y, 0.5, 0.0, 1.0, 0);
        assert!((o - 10.0).abs() < 1e-9);
        assert_eq!(s, Some(2.0)); // last outside the band is index 3 (1.05) → settled at k = 4
    }

    /// The streaming figures equal the batch ones bit for bit, step
    /// reference or not, steady state inside the run or past its end.
    #[test]
    fn stream_equals_batch() {
        let n = 500;
        let e: alloc::vec::Vec<f64> = (0..n)
            .map(|k| libm::sin(0.37 * k as f64) * libm::exp(-0.01 * k as f64))
            .collect();
        let y: alloc::vec::Vec<f64> = e.iter().map(|x| 5.0 - x).collect();
        let u: alloc::vec::Vec<f64> = (0..n).map(|k| libm::cos(0.11 * k as f64) * 9.0).collect();
        for (k_ss, step) in [
            (100, None),
            (0, Some((0.0, 5.0, 0.0))),
            (250, Some((0.0, 5.0, 0.01))),
            (10, Some((5.0, 5.0, 0.0))),
            (499, Some((2.0, 5.0, 10.0))),
        ] {
            let mut s = StreamMetrics::new(1e-3, k_ss, step);
            for k in 0..n {
                s.push_sample(e[k], y[k], u[k]);
            }
            let a = s.metrics();
            let b = compute(&e, &y, &u, 1e-3, k_ss, step);
            assert_eq!(alloc::format!("{a:?}"), alloc::format!("{b:?}"));
            assert_eq!(a.itae.to_bits(), b.itae.to_bits());
            assert_eq!(a.rmste_ss_um.to_bits(), b.rmste_ss_um.to_bits());
        }
    }

    /// The unit step response of ω²/(s² + 2ζωs + ω²), in closed form:
    /// 1 − e^{−ζωt}(cos ω_d t + ζ/√(1−ζ²) sin ω_d t), ω_d = ω√(1−ζ²).
    fn second_order(zeta: f64, w: f64, t: f64) -> f64 {
        let wd = w * libm::sqrt(1.0 - zeta * zeta);
        1.0 - libm::exp(-zeta * w * t)
            * (libm::cos(wd * t) + zeta / libm::sqrt(1.0 - zeta * zeta) * libm::sin(wd * t))
    }

    /// The first t in [lo, hi] where the response reaches `level`
    /// (bisection on the closed form, which rises monotonically up to the
    /// peak π/ω_d).
    fn crossing(zeta: f64, w: f64, level: f64) -> f64 {
        let wd = w * libm::sqrt(1.0 - zeta * zeta);
        let (mut lo, mut hi) = (0.0, core::f64::consts::PI / wd);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if second_order(zeta, w, mid) < level {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        hi
    }

    /// A sampled second-order step response (ζ = 0.3, ω = 2π·50 rad/s, a
    /// step of 5 µm from 1 µm at k = 20) gives the closed-form figures:
    /// overshoot 100·e^{−πζ/√(1−ζ²)} = 37.23 %, peak time π/ω_d, the 10–90 %
    /// rise time from the exact crossings, and the 2 % settling time from a
    /// 100× finer scan of the closed form, each within one sample; the stream
    /// gives the same.
    #[test]
    fn second_order_closed_form() {
        let (zeta, w, ts) = (0.3, 2.0 * core::f64::consts::PI * 50.0, 1e-5);
        let (from, to, k0) = (1.0, 6.0, 20);
        let n = 20_000;
        let y: alloc::vec::Vec<f64> = (0..n)
            .map(|k| {
                if k < k0 {
                    from
                } else {
                    from + (to - from) * second_order(zeta, w, (k - k0) as f64 * ts)
                }
            })
            .collect();
        let m = compute(
            &alloc::vec![0.0; n],
            &y,
            &alloc::vec![0.0; n],
            ts,
            0,
            Some((from, to, k0 as f64 * ts)),
        );
        let wd = w * libm::sqrt(1.0 - zeta * zeta);
        let os = 100.0 * libm::exp(-core::f64::consts::PI * zeta / libm::sqrt(1.0 - zeta * zeta));
        assert!(
            (m.overshoot_pct.unwrap() - os).abs() < 1e-3,
            "{m:?} vs {os}"
        );
        let tp = core::f64::consts::PI / wd;
        assert!((m.peak_time_s.unwrap() - tp).abs() <= ts, "{m:?} vs {tp}");
        let tr = crossing(zeta, w, 0.9) - crossing(zeta, w, 0.1);
        assert!((m.rise_time_s.unwrap() - tr).abs() <= ts, "{m:?} vs {tr}");
        // 2 % settling: after the last time |y − 1| > 0.02 on a fine grid.
        let fine = ts / 100.0;
        let last_out = (0..(n - k0) * 100)
            .rev()
            .find(|&j| (second_order(zeta, w, j as f64 * fine) - 1.0).abs() > 0.02)
            .unwrap();
        let tset = last_out as f64 * fine;
        assert!(
            (m.settling_time_s.unwrap() - tset).abs() <= ts,
            "{m:?} vs {tset}"
        );
        let mut s = StreamMetrics::new(ts, 0, Some((from, to, k0 as f64 * ts)));
        for &v in &y {
            s.push_sample(0.0, v, 0.0);
        }
        assert_eq!(s.metrics(), m);
    }

    /// A step down is measured in its own direction; a response that never
    /// reaches 90 % has no rise time (and none of the step: zero times).
    #[test]
    fn rise_and_peak_direction() {
        let y = [5.0, 4.0, 2.0, 0.8, 1.0, 1.0];
        // 5 → 1: 10 % at 4.6 (k = 1), 90 % at 1.4 (k = 3); peak 0.8 at k = 3.
        assert_eq!(step_times(&y, 0.5, 5.0, 1.0, 0), (Some(1.0), Some(1.5)));
        let slow = [0.0, 0.2, 0.5, 0.8, 0.85];
        assert_eq!(step_times(&slow, 1.0, 0.0, 1.0, 0).0, None);
        assert_eq!(step_times(&slow, 1.0, 2.0, 2.0, 0), (Some(0.0), Some(0.0)));
    }

    /// The specs name every key `run --json` writes in `metrics`, once
    /// each, and nothing else.
    #[test]
    #[cfg(feature = "text")]
    fn specs_name_every_metric() {
        let j = serde_json::to_value(Metrics::default()).unwrap();
        let mut keys: alloc::vec::Vec<&str> =
            j.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        let mut specs: alloc::vec::Vec<&str> = METRIC_SPECS.iter().map(|m| m.key).collect();
        keys.sort_unstable();
        specs.sort_unstable();
        assert_eq!(specs, keys);
        assert!(
            METRIC_SPECS
                .iter()
                .all(|m| !m.label.is_empty() && !m.doc.is_empty())
        );
    }

    /// A run that stopped before k_ss has no steady-state figures: JSON
    /// says null, not a perfect 0.0; once a window sample is in, numbers.
    #[test]
    #[cfg(feature = "text")]
    fn no_steady_state_sample_is_null() {
        let mut s = StreamMetrics::new(1e-3, 10, None);
        for _ in 0..5 {
            s.push_sample(3.0, 0.0, 1.0);
        }
        let m = s.metrics();
        assert_eq!(m.steady_state_samples, 0);
        let j = serde_json::to_value(m).unwrap();
        assert!(
            j["rmste_ss_um"].is_null() && j["maxte_ss_um"].is_null(),
            "{j}"
        );
        assert_eq!(j["rmste_um"], 3.0);
        assert_eq!(serde_json::from_value::<Metrics>(j).unwrap(), m);
        for _ in 0..6 {
            s.push_sample(2.0, 0.0, 1.0);
        }
        let j = serde_json::to_value(s.metrics()).unwrap();
        assert_eq!(
            (
                j["rmste_ss_um"].as_f64(),
                j["steady_state_samples"].as_u64()
            ),
            (Some(2.0), Some(1))
        );
    }
}
