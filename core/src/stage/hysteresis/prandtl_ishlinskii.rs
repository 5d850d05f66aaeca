//! Prandtl-Ishlinskii (1.2)–(1.5) hysteresis model and its analytic inverse.
//!
//! The discrete PI model (1.5) is a linear term plus a weighted sum of play
//! (back-lash) operators (1.2)–(1.3):
//!
//! ```text
//! w_j(0) = f_rj(u(0), 0),   w_j(t) = f_rj(u(t), w_j(t_i))        (1.2)
//! f_r(u, w) = max(u − r, min(u + r, w))                         (1.3)
//! H[u]   = K u + Σ_j d_j w_j,  d_j ≥ 0, K > 0                   (1.5)
//! ```
//!
//! **Centred input.** The classical PI operator is point-symmetric about its
//! virgin state (thesis, below (1.5)). So that the major loop of the stage's
//! range 0 → v_max → 0 is closed at both ends and spans [0, v_max] (the
//! normalisation contract of [`super`]), the operators act on the centred input
//! u = v − v_c with v_c = v_max/2 by default, and the output is
//! H = v_c + K u + Σ d_j w_j. The virgin state w_j = 0 is the demagnetised
//! state at v = v_c: an input path that starts at v_c shows the initial loading
//! curve (Fig. 1.2a) H = v_c + φ(v − v_c), φ(s) = K s + Σ d_j (s − r_j)⁺, between
//! the two branches. A path that starts at 0 V (the simulated stage at rest)
//! is, by (1.2), w_j(0) = f_rj(−v_c, 0): the lower corner of the major loop,
//! where a stack that has been cycled before rests. Set `centre_v = 0` to get
//! the literal uncentred (1.5), whose initial loading curve starts at 0 V (and
//! whose loop then does not close at 0 V).
//!
//! **Default parameters** (for v_max = 65 V, i.e. 30 µm / 0.4646 µm/V):
//!
//! | key | default | why |
//! |---|---|---|
//! | `operators` | 10 | enough for a smooth loop (10 slope changes a branch); the update is O(1) between turning points, so N costs little |
//! | `r_max_v` | 0.4·v_max (26 V) | thresholds r_j = j·r_max/N, j = 1..N, over 80 % of the half range v_max/2; a minor loop opens once it is wider than 2r_1 = 5.2 V |
//! | `density_scale_v` | 0.15·v_max (9.75 V) | d_j ∝ exp(−r_j/scale): identified piezo densities decay with r; gives a pointed, leaf-shaped loop |
//! | `loop_width` | 0.12 | the widest gap between the branches of the major loop (at mid-range), as a fraction of v_max: 10–15 % is typical for open-loop piezo stacks; 12 % ≈ 3.6 µm on 30 µm |
//! | `linear_gain` | from the contract | K = 1 − Σ d_j (1 − 2r_j/v_max)⁺ so that the major loop spans [0, v_max]; 0.64 with the defaults |
//!
//! The densities are scaled so that the maximal gap is exactly `loop_width`:
//! at the loop centre the gap is 2 Σ d_j min(r_j, v_c − r_j) (from (1.3) on
//! the two branches), divided by v_max.
//!
//! Right after a turning point only the linear term moves: the slope is K
//! (0.64 with the defaults) until the input has come back by 2r_1, then it
//! grows operator by operator. So the small-signal gain of the stage is below
//! its large-signal (major-loop) gain, as on real piezo stacks.

use alloc::format;
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use super::{check, check_count, check_v_max, out_of_range};
use crate::error::ConfigError;
use crate::stage::fields::{
    PI_DENSITY_SCALE_V, PI_LINEAR_GAIN, PI_LOOP_WIDTH, PI_OPERATORS, PI_R_MAX_V,
};

/// The key path of the table in the experiment file.
pub const PATH: &str = "stage.prandtl_ishlinskii";

/// Parameters of the Prandtl-Ishlinskii (1.2)–(1.5) model (a `[stage.prandtl_ishlinskii]` table).
///
/// Either generated operators (`operators`, `r_max_v`, `density_scale_v`,
/// `loop_width`) or explicit ones (`thresholds_v` with `weights`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PiParams {
    /// Number N of play operators in (1.5) when generated; typical 5–20,
    /// allowed 1–256. Ignored when `thresholds_v` is given.
    pub operators: usize,
    /// Largest threshold r_N, V; thresholds r_j = j·r_max/N. Typical
    /// 0.2–0.5·v_max; absent: 0.4·v_max. Must be > 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r_max_v: Option<f64>,
    /// Decay scale of the generated density d(r) ∝ exp(−r/scale), V; typical
    /// 0.05–1·v_max (large: uniform density); absent: 0.15·v_max. Must be > 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub density_scale_v: Option<f64>,
    /// The widest gap between ascending and descending branch of the major
    /// loop, as a fraction of v_max (dimensionless); typical 0.05–0.2,
    /// default 0.12. 0 gives a linear stage. Generated densities only.
    pub loop_width: f64,
    /// Explicit thresholds r_j, V, strictly increasing, > 0 (the r = 0
    /// operator is the linear term K). Empty: generated.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub thresholds_v: Vec<f64>,
    /// Explicit densities d_j ≥ 0 (dimensionless, V/V), one per threshold.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub weights: Vec<f64>,
    /// K of (1.5), V/V, > 0. Absent: chosen so that the major loop spans
    /// [0, v_max] (K = 1 − Σ d_j (1 − 2r_j/v_max)⁺, for the loop centred at
    /// v_max/2); typical 0.5–0.9.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub linear_gain: Option<f64>,
    /// Centre v_c of the operators' input u = v − v_c (the virgin,
    /// demagnetised point), V. Absent: v_max/2. 0: the literal uncentred (1.5).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub centre_v: Option<f64>,
}

/// The number of play operators N of the default model.
pub const DEFAULT_OPERATORS: usize = 10;

impl PiParams {
    /// The defaults (what an absent key or table means): the one place
    /// they are written; the field specs (`stage::fields`) read these values.
    pub const DEFAULT: Self = Self {
        operators: DEFAULT_OPERATORS,
        r_max_v: None,
        density_scale_v: None,
        loop_width: super::DEFAULT_LOOP_WIDTH,
        thresholds_v: Vec::new(),
        weights: Vec::new(),
        linear_gain: None,
        centre_v: None,
    };
}

impl Default for PiParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Largest number of play operators accepted.
pub const MAX_OPERATORS: usize = 256;

/// An absent `r_max_v` is this fraction of v_max.
pub const R_MAX_FRACTION: f64 = 0.4;

/// An absent `density_scale_v` is this fraction of v_max.
pub const DENSITY_SCALE_FRACTION: f64 = 0.15;

/// max by comparison: the same bits on every target (`f64::max` may return
/// either zero for max(−0, +0), differently on x86-64 and wasm).
#[inline(always)]
pub(crate) fn fmax(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// min by comparison (see [`fmax`]).
#[inline(always)]
pub(crate) fn fmin(a: f64, b: f64) -> f64 {
    if a < b { a } else { b }
}

/// The play operator (1.3): f_r(u, w) = max(u − r, min(u + r, w)).
#[inline(always)]
pub fn play(u: f64, r: f64, w: f64) -> f64 {
    fmax(u - r, fmin(u + r, w))
}

/// A bank of play operators with weights: y = k u + Σ d_j f_rj(u, w_j), the
/// common form of the PI model (1.5) and of its inverse.
/// A bank of play operators with weights: y = k u + Σ d_j f_rj(u, w_j), the
/// common form of the PI model (1.5) and of its inverse.
///
/// Evaluated incrementally, with the same result as applying (1.3) to every
/// operator: after the last turning point of the input, the operators that
/// slide (w_j = u ∓ r_j) are exactly those with the smallest thresholds (the
/// memory curve r ↦ w(r) is 1-Lipschitz, so w_j ± r_j is monotone in r_j).
/// The bank keeps their number p, the sum S of d_j w_j over the stuck ones and
/// prefix sums of d_j and d_j r_j, so that between turning points an update
/// costs O(1) plus one comparison per operator that starts to slide:
/// y = k u + D_p u ∓ DR_p + S. At a turning point the sliding states are
/// written back (O(p)); every 64 turning points S is summed afresh (O(N)),
/// so rounding cannot drift.
/// The operators caught between two turning points, and the order of the
/// sums, do not depend on how finely the input is sampled: the output is
/// rate independent to the last bit.
#[derive(Clone, Debug, PartialEq)]
struct PlayBank {
    k: f64,
    r: Vec<f64>,
    d: Vec<f64>,
    w: Vec<f64>,
    /// Σ_{j<p} d_j, for p = 0..=N.
    dsum: Vec<f64>,
    /// Σ_{j<p} d_j r_j, for p = 0..=N.
    drsum: Vec<f64>,
    /// Number of sliding operators (a prefix).
    p: usize,
    /// Direction since the last turning point: +1 up, −1 down, 0 none yet.
    dir: i8,
    /// Last input.
    u: f64,
    /// Σ_{j≥p} d_j w_j.
    stuck: f64,
    /// Turning points so far (wrapping).
    turns: u32,
}

/// The path length [`PlayBank::update_path`] takes without a branch a
/// point when it can ([`PlayBank::path_fast`]): the stage's sub-steps.
const FAST_POINTS: usize = crate::stage::sim::SUBSTEPS;

/// Every this many turning points the stuck sum of a [`PlayBank`] is summed afresh.
const RESUM_TURNS: u32 = 64;

impl PlayBank {
    fn new(k: f64, r: &[f64], d: &[f64]) -> Self {
        let n = r.len();
        let mut dsum = Vec::with_capacity(n + 1);
        let mut drsum = Vec::with_capacity(n + 1);
        let (mut a, mut b) = (0.0, 0.0);
        dsum.push(a);
        drsum.push(b);
        for (&r, &d) in r.iter().zip(d) {
            a += d;
            b += d * r;
            dsum.push(a);
            drsum.push(b);
        }
        Self {
            k,
            r: r.to_vec(),
            d: d.to_vec(),
            w: alloc::vec![0.0; n],
            dsum,
            drsum,
            p: 0,
            dir: 0,
            u: 0.0,
            stuck: 0.0,
            turns: 0,
        }
    }

    /// A turning point at the last input: the sliding operators stop, their
    /// states are written back and join the stuck sum (every
    /// [`RESUM_TURNS`]-th turn the sum is formed afresh, so rounding cannot drift).
    #[inline(never)]
    fn turn(&mut self, dir: i8) {
        let u = self.u;
        let p = self.p;
        if self.dir > 0 {
            for (w, &r) in self.w[..p].iter_mut().zip(&self.r) {
                *w = u - r;
            }
            self.stuck += self.dsum[p] * u - self.drsum[p];
        } else if self.dir < 0 {
            for (w, &r) in self.w[..p].iter_mut().zip(&self.r) {
                *w = u + r;
            }
            self.stuck += self.dsum[p] * u + self.drsum[p];
        }
        self.turns = self.turns.wrapping_add(1);
        if self.turns.is_multiple_of(RESUM_TURNS) {
            self.stuck = self.w.iter().zip(&self.d).map(|(w, d)| d * w).sum();
        }
        self.p = 0;
        self.dir = dir;
    }

    /// Advances every operator to u by (1.2)–(1.3) and returns k u + Σ d_j w_j.
    /// Always inlined: the stage's sub-step loop calls it eight times a
    /// sample, and the call itself cost as much as the update.
    #[inline(always)]
    fn update(&mut self, u: f64) -> f64 {
        let n = self.r.len();
        if u > self.u {
            if self.dir <= 0 {
                self.turn(1);
            }
            // (1.3) going up: operator p slides once u − r_p ≥ w_p.
            while self.p < n && u - self.r[self.p] >= self.w[self.p] {
                self.stuck -= self.d[self.p] * self.w[self.p];
                self.p += 1;
            }
        } else if u < self.u {
            if self.dir >= 0 {
                self.turn(-1);
            }
            // (1.3) going down: operator p slides once u + r_p ≤ w_p.
            while self.p < n && u + self.r[self.p] <= self.w[self.p] {
                self.stuck -= self.d[self.p] * self.w[self.p];
                self.p += 1;
            }
        }
        self.u = u;
        let sliding = if self.dir > 0 {
            self.dsum[self.p] * u - self.drsum[self.p]
        } else {
            self.dsum[self.p] * u + self.drsum[self.p]
        };
        self.k * u + (sliding + self.stuck)
    }

    /// [`PlayBank::update`] at each point `target + dv·eᵢ` of a sample's
    /// sub-step path (`decay` = the eᵢ), plus `centre`, to `out`; a
    /// non-finite point leaves the state and repeats `last` (as
    /// [`PrandtlIshlinskii::update`] does). The same comparisons and the
    /// same arithmetic in the same order as one `update` a point, so the
    /// same bits; but the bank's state stays in locals across the points,
    /// and the turning point (at most one on a sample's monotone path) is
    /// taken out of the loop (in the lab's wasm the call a point
    /// was a quarter of a run).
    #[inline(always)]
    fn update_path(
        &mut self,
        centre: f64,
        last: &mut f64,
        target: f64,
        dv: f64,
        (decay, monotone): (&[f64], bool),
        out: &mut impl super::PathSink,
    ) {
        if monotone
            && let Ok(e) = <&[f64; FAST_POINTS]>::try_from(decay)
            && self.path_fast(centre, last, target, dv, e, out)
        {
            return;
        }
        let mut i = 0;
        while i < decay.len() {
            let decay = &decay[i..];
            let (taken, turn) = match self.dir {
                1.. => self.run_monotone::<1>(centre, last, target, dv, decay, out),
                ..=-1 => self.run_monotone::<-1>(centre, last, target, dv, decay, out),
                0 => self.run_monotone::<0>(centre, last, target, dv, decay, out),
            };
            i += taken;
            if turn == 0 {
                break;
            }
            self.turn(turn);
        }
    }

    /// [`PlayBank::update_path`] in the common case, without a branch a
    /// point, on a monotone `decay` ([`super::Decay::is_monotone`]: every
    /// factor in [0, 1], non-increasing). Then every point is finite when
    /// |target| + |dv| is (|target + dv·eᵢ| ≤ |target| + |dv| and rounding
    /// is monotone), and the points move one way, against the sign of dv
    /// (dv·eᵢ moves monotonically in i, and so do the sum and the
    /// difference rounded after it). The path is taken when it turns (if at
    /// all) at its first point and no operator starts to slide on it. Then p, the
    /// prefix sums and the stuck sum stay as they are over the path (a
    /// slide test that fails at the path's extreme point fails at every
    /// point before it: `u − r_p` and `u + r_p` are monotone in u), and
    /// each output is the same pure function of its point that
    /// [`PlayBank::run_monotone`] evaluates, in the same order of
    /// operations: the same bits, computed side by side.
    /// Returns false, having given no output, when the path is not of
    /// that kind; the state is then as before, or just past the turn at
    /// the first point, which is where the point-by-point loop takes it
    /// from.
    #[inline(always)]
    fn path_fast<const N: usize>(
        &mut self,
        centre: f64,
        last: &mut f64,
        target: f64,
        dv: f64,
        decay: &[f64; N],
        out: &mut impl super::PathSink,
    ) -> bool {
        if !(target.abs() + dv.abs()).is_finite() || N == 0 {
            return false;
        }
        let mut u = [0.0; N];
        for (u, &e) in u.iter_mut().zip(decay) {
            *u = (target + dv * e) - centre;
        }
        let (rising, falling) = (dv <= 0.0, dv >= 0.0);
        let up = self.u;
        let dir: i8 = if u[0] > up {
            1
        } else if u[0] < up {
            -1
        } else {
            self.dir
        };
        let monotone = match dir {
            1 => rising,
            -1 => falling,
            _ => false,
        };
        if !monotone {
            return false;
        }
        if dir != self.dir {
            // The turn the point-by-point loop takes at the first point.
            self.turn(dir);
        }
        let n = self.r.len();
        let p = self.p;
        let (rp, wp) = if p < n {
            (self.r[p], self.w[p])
        } else {
            (f64::INFINITY, 0.0)
        };
        let end = u[N - 1];
        let slides = if dir > 0 {
            end - rp >= wp
        } else {
            end + rp <= wp
        };
        if slides {
            return false;
        }
        let ds = self.dsum[p];
        let sdr = if dir > 0 {
            -self.drsum[p]
        } else {
            self.drsum[p]
        };
        let (k, stuck) = (self.k, self.stuck);
        let mut y = [0.0; N];
        for (y, &u) in y.iter_mut().zip(&u) {
            *y = centre + (k * u + ((ds * u + sdr) + stuck));
        }
        out.put_all(&y);
        self.u = end;
        *last = y[N - 1];
        true
    }

    /// The points of `decay` in order while none needs a turning point, the
    /// bank moving in direction `DIR` (0: not yet moved): how many it took,
    /// and the direction of the turn the next one needs (0 when it took
    /// them all). Between turning points only two things change: the
    /// operator p that starts to slide next, and the stuck sum, so the
    /// loop keeps p's prefix sums and its (r_p, w_p) at hand, (∞, 0) past
    /// the last operator, where `u − ∞ ≥ 0` and `u + ∞ ≤ 0` never hold;
    /// `D_p u ∓ DR_p` is taken as `D_p u + (∓DR_p)`, the same bits.
    #[inline(always)]
    fn run_monotone<const DIR: i8>(
        &mut self,
        centre: f64,
        last: &mut f64,
        target: f64,
        dv: f64,
        decay: &[f64],
        out: &mut impl super::PathSink,
    ) -> (usize, i8) {
        let n = self.r.len();
        let (r, w, d) = (&self.r[..n], &self.w[..n], &self.d[..n]);
        let (dsum, drsum) = (&self.dsum[..=n], &self.drsum[..=n]);
        let at = |p: usize| {
            let sdr = if DIR > 0 { -drsum[p] } else { drsum[p] };
            let (rp, wp) = if p < n {
                (r[p], w[p])
            } else {
                (f64::INFINITY, 0.0)
            };
            (dsum[p], sdr, rp, wp)
        };
        let k = self.k;
        let (mut p, mut up, mut stuck, mut y) = (self.p, self.u, self.stuck, *last);
        let (mut ds, mut sdr, mut rp, mut wp) = at(p);
        let mut taken = 0;
        let mut turn = 0;
        for &e in decay {
            let v = target + dv * e;
            if v.is_finite() {
                let u = v - centre;
                if u > up {
                    if DIR <= 0 {
                        turn = 1;
                        break;
                    }
                    // (1.3) going up: operator p slides once u − r_p ≥ w_p.
                    while u - rp >= wp {
                        stuck -= d[p] * wp;
                        p += 1;
                        (ds, sdr, rp, wp) = at(p);
                    }
                } else if u < up {
                    if DIR >= 0 {
                        turn = -1;
                        break;
                    }
                    // (1.3) going down: operator p slides once u + r_p ≤ w_p.
                    while u + rp <= wp {
                        stuck -= d[p] * wp;
                        p += 1;
                        (ds, sdr, rp, wp) = at(p);
                    }
                }
                up = u;
                y = centre + (k * u + ((ds * u + sdr) + stuck));
            }
            out.put(y);
            taken += 1;
        }
        self.p = p;
        self.u = up;
        self.stuck = stuck;
        *last = y;
        (taken, turn)
    }

    /// Back to the virgin state: every w_j = 0 at u = 0.
    fn reset(&mut self) {
        self.w.iter_mut().for_each(|w| *w = 0.0);
        self.p = 0;
        self.dir = 0;
        self.u = 0.0;
        self.stuck = 0.0;
        self.turns = 0;
    }
}

/// The checked operator set of a [`PiParams`] for a range [0, v_max].
struct PiSet {
    centre: f64,
    k: f64,
    r: Vec<f64>,
    d: Vec<f64>,
}

impl PiSet {
    fn build(p: &PiParams, v_max: f64, path: &str) -> Result<Self, ConfigError> {
        check_v_max(v_max)?;
        let half = 0.5 * v_max;
        let centre = match p.centre_v {
            None => half,
            Some(c) if c.is_finite() => c,
            Some(c) => {
                return Err(out_of_range(
                    format!("{path}.centre_v"),
                    c,
                    "a finite voltage",
                    "",
                ));
            }
        };
        let (r, d) = if p.thresholds_v.is_empty() {
            if !p.weights.is_empty() {
                return Err(ConfigError::invalid(
                    format!("{path}.weights"),
                    "explicit weights need explicit thresholds_v of the same length (1.5)",
                ));
            }
            let n = check_count(path, &PI_OPERATORS, p.operators)?;
            let r_max = check(
                path,
                &PI_R_MAX_V,
                p.r_max_v.unwrap_or(R_MAX_FRACTION * v_max),
            )?;
            let scale = check(
                path,
                &PI_DENSITY_SCALE_V,
                p.density_scale_v.unwrap_or(DENSITY_SCALE_FRACTION * v_max),
            )?;
            let g = check(path, &PI_LOOP_WIDTH, p.loop_width)?;
            let r: Vec<f64> = (1..=n).map(|j| j as f64 * r_max / n as f64).collect();
            let shape: Vec<f64> = r.iter().map(|&r| libm::exp(-r / scale)).collect();
            // Gap at the loop centre: 2 Σ d_j min(r_j, v_c − r_j)⁺ (from (1.3)
            // on both branches); it must be loop_width · v_max.
            let gap_per_unit: f64 = r
                .iter()
                .zip(&shape)
                .map(|(&r, &e)| 2.0 * e * fmax(0.0, fmin(r, half - r)))
                .sum::<f64>()
                / v_max;
            let a = if g == 0.0 {
                0.0
            } else if gap_per_unit > 0.0 {
                g / gap_per_unit
            } else {
                return Err(ConfigError::invalid(
                    format!("{path}.r_max_v"),
                    format!(
                        "every threshold is at or above v_max/2 = {half} V: no operator can open a loop (1.3)"
                    ),
                ));
            };
            (r, shape.iter().map(|e| a * e).collect())
        } else {
            let r = p.thresholds_v.clone();
            if p.weights.len() != r.len() {
                return Err(ConfigError::invalid(
                    format!("{path}.weights"),
                    format!(
                        "needs one weight per threshold: {} thresholds_v, {} weights (1.5)",
                        r.len(),
                        p.weights.len()
                    ),
                ));
            }
            if r.len() > MAX_OPERATORS {
                return Err(out_of_range(
                    format!("{path}.thresholds_v"),
                    r.len() as f64,
                    format!("at most {MAX_OPERATORS} operators"),
                    "(1.5)",
                ));
            }
            let mut prev = 0.0;
            for (i, &x) in r.iter().enumerate() {
                if !(x.is_finite() && x > prev) {
                    return Err(out_of_range(
                        format!("{path}.thresholds_v[{i}]"),
                        x,
                        format!("({prev}, inf): thresholds are > 0 and strictly increasing"),
                        "(1.3)",
                    ));
                }
                prev = x;
            }
            for (i, &x) in p.weights.iter().enumerate() {
                if !(x.is_finite() && x >= 0.0) {
                    return Err(out_of_range(
                        format!("{path}.weights[{i}]"),
                        x,
                        "[0, inf): the density d(r) is nonnegative",
                        "(1.4)",
                    ));
                }
            }
            (r, p.weights.clone())
        };
        let k = match p.linear_gain {
            Some(k) => check(path, &PI_LINEAR_GAIN, k)?,
            None => {
                // Major loop 0 → v_max: H(v_max) − H(0) = 2 (K v_c + Σ d_j (v_c − r_j)⁺) = v_max.
                let k = 1.0
                    - r.iter()
                        .zip(&d)
                        .map(|(&r, &d)| d * fmax(0.0, 1.0 - r / half))
                        .sum::<f64>();
                if k <= 1e-6 {
                    let key = if p.thresholds_v.is_empty() {
                        "loop_width"
                    } else {
                        "weights"
                    };
                    return Err(ConfigError::invalid(
                        format!("{path}.{key}"),
                        format!(
                            "the operators alone span more than the range: the normalised linear gain K would be {k:.4}, but (1.4) needs K > 0; lower the weights or the loop width"
                        ),
                    ));
                }
                k
            }
        };
        Ok(Self { centre, k, r, d })
    }
}

/// The Prandtl-Ishlinskii model (1.2)–(1.5) with its operator states.
///
/// Update cost: O(1) plus one comparison per operator that starts to slide
/// between turning points, O(p) at a turning point (see the bank's doc); no
/// allocation. Measured (N = 10, x86-64, release, a shared machine): ~5 ns
/// an update more than `H = v` on the simulated stage's kind of input (a
/// 10 Hz sine in 16 sub-steps a sample), ~10 ns when the input turns at every
/// update.
#[derive(Clone, Debug, PartialEq)]
pub struct PrandtlIshlinskii {
    centre: f64,
    bank: PlayBank,
    last: f64,
}

impl PrandtlIshlinskii {
    /// The model of `params` for inputs in [0, v_max]; errors name keys under
    /// `stage.prandtl_ishlinskii`.
    pub fn new(params: &PiParams, v_max: f64) -> Result<Self, ConfigError> {
        Self::new_at(params, v_max, PATH)
    }

    /// As [`Self::new`], with errors naming keys under `path`.
    pub fn new_at(params: &PiParams, v_max: f64, path: &str) -> Result<Self, ConfigError> {
        let s = PiSet::build(params, v_max, path)?;
        Ok(Self {
            centre: s.centre,
            bank: PlayBank::new(s.k, &s.r, &s.d),
            last: s.centre,
        })
    }

    /// [`Self::update`] at each point `target + dv·eᵢ` of `decay`, in order,
    /// each output handed to `out` (the simulated stage's sub-step path, see
    /// [`super::Hysteresis::update_path`]): the same bits, one call a sample.
    #[inline]
    pub fn update_path(
        &mut self,
        target: f64,
        dv: f64,
        decay: &super::Decay,
        out: &mut impl super::PathSink,
    ) {
        self.update_path_on(target, dv, decay.as_slice(), decay.is_monotone(), out);
    }

    /// [`Self::update_path`] on the factors of a [`super::Decay`] and its
    /// [`super::Decay::is_monotone`].
    #[inline(always)]
    pub(super) fn update_path_on(
        &mut self,
        target: f64,
        dv: f64,
        decay: &[f64],
        monotone: bool,
        out: &mut impl super::PathSink,
    ) {
        self.bank.update_path(
            self.centre,
            &mut self.last,
            target,
            dv,
            (decay, monotone),
            out,
        );
    }

    /// Advances to input `v` (V) by (1.2) and returns H\[v\] (V), (1.5).
    /// A non-finite `v` leaves the state as it is and returns the last output.
    #[inline]
    pub fn update(&mut self, v: f64) -> f64 {
        if v.is_finite() {
            self.last = self.centre + self.bank.update(v - self.centre);
        }
        self.last
    }

    /// Back to the virgin state w_j = 0 (the demagnetised point v = v_c).
    pub fn reset(&mut self) {
        self.bank.reset();
        self.last = self.centre;
    }

    /// The linear gain K of (1.5).
    pub fn linear_gain(&self) -> f64 {
        self.bank.k
    }

    /// The thresholds r_j, V.
    pub fn thresholds(&self) -> &[f64] {
        &self.bank.r
    }

    /// The densities d_j of (1.5).
    pub fn weights(&self) -> &[f64] {
        &self.bank.d
    }

    /// The centre v_c of the operators' input, V.
    pub fn centre(&self) -> f64 {
        self.centre
    }
}

/// The analytic inverse of a Prandtl-Ishlinskii model: again a PI operator
/// (Krejčí & Kuhnen, "Inverse control of systems with hysteresis and creep",
/// IEE Proc. Control Theory Appl. 148(3), 2001; Kuhnen, Eur. J. Control 9,
/// 2003). For H\[u\] = a_0 u + Σ_{j=1..n} a_j F_rj\[u\] with 0 < r_1 < … < r_n,
/// a_0 = K > 0, a_j = d_j ≥ 0, its inverse is
///
/// ```text
/// H⁻¹[y] = b_0 y + Σ_j b_j F_sj[y],
/// s_j = a_0 r_j + Σ_{i<j} a_i (r_j − r_i)            (= φ(r_j), the initial loading curve)
/// b_0 = 1/a_0,
/// b_j = −a_j / ((a_0 + Σ_{i≤j} a_i)(a_0 + Σ_{i<j} a_i))
/// ```
///
/// with virgin states z_j = 0 matching the model's w_j = 0 (both at the
/// centre v_c). For the exact model, H\[H⁻¹\[h\]\] = h along any path; with a
/// mismatched model the residual is the model error that the feedback loop of
/// Fig. 1.10 must remove (Sec. 1.3.2.1: inversion is "very sensitive to the
/// modelling error"). The output v is not clamped: a desired h outside the
/// model's range gives v outside [0, v_max].
#[derive(Clone, Debug, PartialEq)]
pub struct InversePi {
    centre: f64,
    bank: PlayBank,
    last: f64,
}

impl InversePi {
    /// The inverse of the PI model of `params` on [0, v_max]; errors name keys
    /// under `stage.prandtl_ishlinskii`.
    pub fn new(params: &PiParams, v_max: f64) -> Result<Self, ConfigError> {
        Self::new_at(params, v_max, PATH)
    }

    /// As [`Self::new`], with errors naming keys under `path`.
    pub fn new_at(params: &PiParams, v_max: f64, path: &str) -> Result<Self, ConfigError> {
        let s = PiSet::build(params, v_max, path)?;
        let a0 = s.k;
        let n = s.r.len();
        let mut sj = Vec::with_capacity(n);
        let mut bj = Vec::with_capacity(n);
        let mut slope_before = a0; // a_0 + Σ_{i<j} a_i
        for j in 0..n {
            let phi = a0 * s.r[j] + (0..j).map(|i| s.d[i] * (s.r[j] - s.r[i])).sum::<f64>();
            let slope_after = slope_before + s.d[j];
            sj.push(phi);
            bj.push(-s.d[j] / (slope_after * slope_before));
            slope_before = slope_after;
        }
        Ok(Self {
            centre: s.centre,
            bank: PlayBank::new(1.0 / a0, &sj, &bj),
            last: s.centre,
        })
    }

    /// Advances to the desired effective voltage `h_desired` (V) and returns
    /// the input v (V) with H\[v\] = h_desired for the model it inverts.
    /// A non-finite `h_desired` leaves the state as it is and returns the last v.
    #[inline]
    pub fn update(&mut self, h_desired: f64) -> f64 {
        if h_desired.is_finite() {
            self.last = self.centre + self.bank.update(h_desired - self.centre);
        }
        self.last
    }

    /// Back to the virgin state (matching a reset [`PrandtlIshlinskii`]).
    pub fn reset(&mut self) {
        self.bank.reset();
        self.last = self.centre;
    }

    /// The inverse's thresholds s_j, V.
    pub fn thresholds(&self) -> &[f64] {
        &self.bank.r
    }

    /// The inverse's weights b_j (nonpositive).
    pub fn weights(&self) -> &[f64] {
        &self.bank.d
    }

    /// The inverse's linear gain b_0 = 1/K.
    pub fn linear_gain(&self) -> f64 {
        self.bank.k
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::stage::hysteresis::testutil::*;

    const VMAX: f64 = 65.0;

    fn model() -> PrandtlIshlinskii {
        PrandtlIshlinskii::new(&PiParams::default(), VMAX).unwrap()
    }

    /// `update_path` gives the bits of one `update` a point, state included,
    /// on paths that turn at their first point, on flat paths, on paths with
    /// non-finite points and on many small and large random moves; with the
    /// stage's monotone decay (mostly the branch-free path) and with decays
    /// that are not monotone or not of its length (the point-by-point loop).
    #[test]
    fn update_path_is_update_per_point() {
        let monotone: Vec<f64> = (1..=8).map(|i| libm::exp(-(i as f64) * 0.4)).collect();
        let mut shuffled = monotone.clone();
        shuffled.swap(2, 5);
        use super::super::Decay;
        assert!(Decay::new(monotone.clone()).is_monotone());
        assert!(!Decay::new(shuffled.clone()).is_monotone());
        assert!(!Decay::new(alloc::vec![1.0, 1.5]).is_monotone());
        assert!(!Decay::new(alloc::vec![1.0, f64::NAN]).is_monotone());
        update_path_matches(&monotone, 3.0);
        update_path_matches(&monotone, 0.05);
        update_path_matches(&shuffled, 3.0);
        update_path_matches(&monotone[..5], 3.0);
    }

    /// [`update_path_is_update_per_point`] on one decay, with random moves
    /// of up to `step` V among its flat, tiny, large and non-finite ones.
    fn update_path_matches(decay: &[f64], step: f64) {
        let np = decay.len();
        let mut a = model();
        let mut b = model();
        let mut rng = crate::rng::Rng::new(7);
        let mut v = 0.0;
        let mut out = [0.0; 8];
        for k in 0..20_000 {
            let target = match k % 7 {
                0 => v,                    // flat: no point moves
                1 => v + 1e-13,            // a move within rounding
                2 => rng.range(0.0, VMAX), // a large move
                3 => f64::NAN,             // non-finite points
                _ => (v + rng.range(-step, step)).clamp(-5.0, 70.0),
            };
            let dv = if target.is_finite() { v - target } else { 0.0 };
            struct Out<'a>(&'a mut [f64; 8], usize);
            impl super::super::PathSink for Out<'_> {
                fn put(&mut self, h: f64) {
                    self.0[self.1] = h;
                    self.1 += 1;
                }
            }
            let mut o = Out(&mut out, 0);
            a.update_path(
                target,
                dv,
                &super::super::Decay::new(decay.to_vec()),
                &mut o,
            );
            assert_eq!(o.1, np);
            for (i, &e) in decay.iter().enumerate() {
                let want = b.update(target + dv * e);
                assert_eq!(out[i].to_bits(), want.to_bits(), "sample {k}, point {i}");
            }
            assert_eq!(a, b, "sample {k}");
            if target.is_finite() {
                v = target + dv * decay[np - 1];
            }
        }
    }

    /// The default major loop 0 → v_max → 0 spans [0, v_max] and is closed at both ends.
    #[test]
    fn major_loop_spans_range() {
        let mut m = model();
        let (up, down) = major_loop(|v| m.update(v), VMAX, 200);
        assert!(up[0].abs() < 1e-9, "{}", up[0]);
        assert!((up[200] - VMAX).abs() < 1e-9, "{}", up[200]);
        assert!(down[0].abs() < 1e-9, "{}", down[0]);
        // and is counter-clockwise: the ascending branch lies below.
        for i in 1..200 {
            assert!(up[i] < down[i], "{i}: {} {}", up[i], down[i]);
        }
    }

    /// The widest gap between the branches is the configured loop width (12 % of v_max).
    #[test]
    fn loop_width_as_configured() {
        let mut m = model();
        let (up, down) = major_loop(|v| m.update(v), VMAX, 200);
        let gap = max_gap(&up, &down) / VMAX;
        assert!((gap - 0.12).abs() < 1e-9, "{gap}");
        assert!((up[100] - down[100]).abs() / VMAX - 0.12 < 1e-9);
    }

    /// Minor loops lie inside the major loop.
    #[test]
    fn minor_loop_inside_major() {
        let mut m = model();
        let (up, down) = major_loop(|v| m.update(v), VMAX, 200);
        minor_inside_major(|v| m.update(v), &up, &down, VMAX, 200);
    }

    /// The initial loading curve from the virgin state (v_c) lies between the branches.
    #[test]
    fn initial_loading_curve_between_branches() {
        let mut m = model();
        let (up, down) = major_loop(|v| m.update(v), VMAX, 200);
        m.reset();
        initial_curve_between(|v| m.update(v), &up, &down, VMAX, 200);
    }

    /// With the literal uncentred (1.5) (centre 0), the initial loading curve starts at 0 V
    /// and the first descent ends above it (the loop does not close at 0 V).
    #[test]
    fn uncentred_initial_curve_from_zero() {
        let p = PiParams {
            centre_v: Some(0.0),
            ..PiParams::default()
        };
        let mut m = PrandtlIshlinskii::new(&p, VMAX).unwrap();
        assert_eq!(m.update(0.0), 0.0);
        m.update(VMAX);
        assert!(m.update(0.0) > 0.5);
    }

    /// Rate independence: the same turning points sampled at different rates give
    /// the same output, to the last bit.
    #[test]
    fn rate_independent() {
        let mut a = model();
        let mut b = model();
        rate_independence(|v| a.update(v), |v| b.update(v), VMAX, 0.0);
    }

    /// The incremental evaluation equals (1.3) applied to every operator, also
    /// along a path that turns at every step (sensor-noise dither).
    #[test]
    fn incremental_equals_direct() {
        let mut m = model();
        let (r, d) = (m.thresholds().to_vec(), m.weights().to_vec());
        let (k, c) = (m.linear_gain(), m.centre());
        let mut w = alloc::vec![0.0; r.len()];
        let path = wander_path(VMAX, 4000, 3);
        let dither = path
            .iter()
            .enumerate()
            .map(|(i, v)| v + if i % 2 == 0 { 0.05 } else { -0.05 } * (i % 7) as f64);
        let mut worst: f64 = 0.0;
        for v in path.iter().copied().chain(dither) {
            let u = v - c;
            let mut h = c + k * u;
            for j in 0..r.len() {
                w[j] = play(u, r[j], w[j]);
                h += d[j] * w[j];
            }
            worst = worst.max((m.update(v) - h).abs());
        }
        assert!(worst < 1e-10, "{worst}");
    }

    /// The output stays finite and within [−v_max, 2 v_max] for inputs in range.
    #[test]
    fn bounded_for_bounded_input() {
        let mut m = model();
        bounded(|v| m.update(v), VMAX);
    }

    /// PI(InversePi(h)) = h for the exact model, along an arbitrary path.
    #[test]
    fn inverse_exact() {
        let mut m = model();
        let mut inv = InversePi::new(&PiParams::default(), VMAX).unwrap();
        let mut worst: f64 = 0.0;
        for h in wander_path(VMAX, 3000, 7) {
            let v = inv.update(h);
            worst = worst.max((m.update(v) - h).abs());
        }
        assert!(worst < 1e-9, "{worst}");
    }

    /// InversePi(PI(v)) = v too (right and left inverse).
    #[test]
    fn inverse_is_left_inverse() {
        let mut m = model();
        let mut inv = InversePi::new(&PiParams::default(), VMAX).unwrap();
        let mut worst: f64 = 0.0;
        for v in wander_path(VMAX, 3000, 11) {
            worst = worst.max((inv.update(m.update(v)) - v).abs());
        }
        assert!(worst < 1e-9, "{worst}");
    }

    /// With a mismatched model (loop width 8 % instead of 12 %) the inversion leaves an error.
    #[test]
    fn inverse_mismatched_leaves_error() {
        let mut m = model();
        let wrong = PiParams {
            loop_width: 0.08,
            ..PiParams::default()
        };
        let mut inv = InversePi::new(&wrong, VMAX).unwrap();
        let mut worst: f64 = 0.0;
        for h in wander_path(VMAX, 3000, 7) {
            worst = worst.max((m.update(inv.update(h)) - h).abs());
        }
        assert!(worst > 0.5, "{worst}");
        assert!(worst < 0.1 * VMAX, "{worst}");
    }

    /// The inverse's parameters follow the construction: b_0 = 1/K, s_1 = K r_1, b_j ≤ 0.
    #[test]
    fn inverse_parameters() {
        let m = model();
        let inv = InversePi::new(&PiParams::default(), VMAX).unwrap();
        assert!((inv.linear_gain() * m.linear_gain() - 1.0).abs() < 1e-15);
        assert!((inv.thresholds()[0] - m.linear_gain() * m.thresholds()[0]).abs() < 1e-12);
        assert!(inv.weights().iter().all(|&b| b <= 0.0));
        assert!(inv.thresholds().windows(2).all(|w| w[0] < w[1]));
    }

    /// Explicit thresholds and weights are used as given, K normalised.
    #[test]
    fn explicit_operators() {
        let p = PiParams {
            thresholds_v: alloc::vec![5.0, 10.0],
            weights: alloc::vec![0.2, 0.1],
            ..PiParams::default()
        };
        let m = PrandtlIshlinskii::new(&p, VMAX).unwrap();
        let k = 1.0 - 0.2 * (1.0 - 5.0 / 32.5) - 0.1 * (1.0 - 10.0 / 32.5);
        assert!((m.linear_gain() - k).abs() < 1e-15);
        assert_eq!(m.thresholds(), &[5.0, 10.0]);
    }

    /// Bad parameters are refused with the key path.
    #[test]
    fn bad_parameters_refused() {
        let cases: [(PiParams, &str); 6] = [
            (
                PiParams {
                    operators: 0,
                    ..PiParams::default()
                },
                "stage.prandtl_ishlinskii.operators",
            ),
            (
                PiParams {
                    loop_width: 0.9,
                    ..PiParams::default()
                },
                "stage.prandtl_ishlinskii.loop_width",
            ),
            (
                PiParams {
                    r_max_v: Some(-1.0),
                    ..PiParams::default()
                },
                "stage.prandtl_ishlinskii.r_max_v",
            ),
            (
                PiParams {
                    thresholds_v: alloc::vec![1.0, 1.0],
                    weights: alloc::vec![0.1, 0.1],
                    ..PiParams::default()
                },
                "stage.prandtl_ishlinskii.thresholds_v[1]",
            ),
            (
                PiParams {
                    thresholds_v: alloc::vec![1.0],
                    weights: alloc::vec![-0.1],
                    ..PiParams::default()
                },
                "stage.prandtl_ishlinskii.weights[0]",
            ),
            (
                PiParams {
                    thresholds_v: alloc::vec![1.0],
                    ..PiParams::default()
                },
                "stage.prandtl_ishlinskii.weights",
            ),
        ];
        for (p, path) in cases {
            let e = PrandtlIshlinskii::new(&p, VMAX).unwrap_err();
            assert_eq!(e.path(), path, "{e}");
            assert_eq!(InversePi::new(&p, VMAX).unwrap_err().path(), path);
        }
    }

    proptest::proptest! {
        /// No NaN and bounded output for any valid generated parameters and any input path.
        #[test]
        fn finite_for_valid_parameters(
            n in 1usize..40,
            r_frac in 0.01f64..0.49,
            scale_frac in 0.01f64..5.0,
            g in 0.0f64..0.25,
            seed in 0u64..1000,
        ) {
            let p = PiParams {
                operators: n,
                r_max_v: Some(r_frac * VMAX),
                density_scale_v: Some(scale_frac * VMAX),
                loop_width: g,
                ..PiParams::default()
            };
            if let Ok(mut m) = PrandtlIshlinskii::new(&p, VMAX) {
                let mut inv = InversePi::new(&p, VMAX).unwrap();
                for v in wander_path(VMAX, 300, seed) {
                    let h = m.update(v);
                    proptest::prop_assert!(h.is_finite() && h > -VMAX && h < 2.0 * VMAX);
                    let u = inv.update(v);
                    proptest::prop_assert!(u.is_finite());
                }
            }
        }
    }
}
