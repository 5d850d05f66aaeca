//! Preisach (1.1) hysteresis model on a discretised hysteron grid.
//!
//! (1.1): Pr(t) = ∬ μ(α, β) δ_P\[α, β, u(t)\] dα dβ over α ≥ β, with relays
//! δ_P ∈ {−1, +1} that switch up when u reaches α and down when u reaches β.
//!
//! **Discretisation.** The Preisach triangle 0 ≤ β ≤ α ≤ v_max is cut into a
//! `grid` × `grid` lattice of cells of side Δ = v_max/grid; each cell becomes
//! one hysteron at its centroid (off-diagonal squares: ((i+½)Δ, (j+½)Δ);
//! diagonal triangles: α = (i+⅔)Δ, β = (i+⅓)Δ) with weight μ(α, β) × cell
//! area. 20 × 20 gives 210 hysterons.
//!
//! **Smoothed relays** (`smooth = true`, the default). With ideal relays the
//! output is a staircase: a 20-cell grid jumps by up to ~v_max/20 at once
//! (1.5 µm of the 30 µm stage), which a simulated sensor would show as
//! steps. Each relay is therefore given ramps of half-width ε = Δ/2 around
//! its thresholds: s ← max(lo(v), min(hi(v), s)) with
//! lo(v) = clamp((v − α)/ε, −1, 1), hi(v) = clamp((v − β)/ε, −1, 1) (a
//! Krasnosel'skii-Pokrovskii-type hysteron). ε → 0 is the ideal relay of
//! (1.1) (`smooth = false`). The smoothed model keeps the Preisach
//! properties: it is rate independent, has the wiping-out property (a new
//! extremum beyond a past one erases that one and everything after it) and
//! congruent minor loops (tested below).
//!
//! **Weights.** μ(α, β) = exp(−(α−β)²/(2 w²)) · exp(−((α+β)/2 − v_c)²/(2 c²)):
//! a bump along the diagonal (narrow relays dominate, as identified piezo
//! Preisach densities do), optionally concentrated around mid-range (`c`).
//!
//! **Normalisation.** Relay part P = Σ μ_ij s_ij, mapped linearly so that
//! its major loop 0 → v_max → 0 spans [0, v_max]; a reversible (linear) part
//! is added, H = κ v + (1 − κ) P_norm, with κ chosen so that the widest gap
//! of the major loop equals `loop_width` (the relay part alone is wider).
//! The reversible part also gives the branches a nonzero slope right after a
//! turning point, as a piezo stack has.
//!
//! **Virgin state.** Demagnetised: relays with α + β < v_max up, with
//! α + β > v_max down, the cells on the line half (s = 0), i.e. the
//! interface line L(t) of an AC-demagnetised Preisach plane centred at v_c.
//! The first input is then applied to every relay.
//!
//! **Cost.** After the first update only the relays whose threshold ramps lie
//! in the input increment are visited: going up, the rows of α in (v₀, v₁];
//! going down, the columns of β in [v₁, v₀): O(grid) per small step (one or
//! two rows or columns, ~10–20 relays for 20 × 20, with one ramp evaluation
//! a row or column; ~35 ns measured on x86-64, release), O(grid²) for a
//! jump over the whole range. Every 64
//! turning points the sum is formed afresh so that rounding cannot drift.
//!
//! **Default parameters:**
//!
//! | key | default | why |
//! |---|---|---|
//! | `grid` | 20 | 210 hysterons: a smooth enough loop at O(grid) per step |
//! | `width_v` | 0.35·v_max | a relay part wide enough that the reversible share is κ ≈ 0.63: right after a turning point the slope is κ (the smoothed relays near the diagonal carry little weight), close to PI's K = 0.64; with 0.15·v_max κ would be 0.13 and the small-signal gain of the stage a seventh of its large-signal gain |
//! | `centre_spread_v` | none | uniform along the diagonal: a symmetric loop |
//! | `loop_width` | 0.12 | the widest gap of the major loop, fraction of v_max (10–15 % typical of piezo stacks) |
//! | `smooth` | true | continuous output (see above) |

use alloc::format;
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use super::prandtl_ishlinskii::{fmax, fmin};
use super::{check, check_count, check_v_max, out_of_range};
use crate::error::ConfigError;
use crate::stage::fields::{PR_CENTRE_SPREAD_V, PR_GRID, PR_LOOP_WIDTH, PR_WIDTH_V};

/// The key path of the table in the experiment file.
pub const PATH: &str = "stage.preisach";

/// Parameters of the Preisach (1.1) model (a `[stage.preisach]` table).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PreisachParams {
    /// Cells per side of the Preisach triangle; grid·(grid+1)/2 hysterons.
    /// Typical 10–40, allowed 2–100, default 20.
    pub grid: usize,
    /// Width w of the weight bump across the diagonal, V, > 0; typical
    /// 0.05–1·v_max; absent: 0.35·v_max.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub width_v: Option<f64>,
    /// Spread c of the weight along the diagonal around v_max/2, V, > 0;
    /// typical 0.2–1·v_max; absent: uniform along the diagonal.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub centre_spread_v: Option<f64>,
    /// The widest gap between ascending and descending branch of the major
    /// loop, as a fraction of v_max; typical 0.05–0.2, default 0.12. At most
    /// the relay part's own width (an error says how much that is).
    pub loop_width: f64,
    /// Relays with ramps of half a cell (continuous output, default true) or
    /// ideal relays of (1.1) (a staircase output).
    pub smooth: bool,
}

impl PreisachParams {
    /// The defaults (what an absent key or table means): the one place
    /// they are written; the field specs (`stage::fields`) read these values.
    pub const DEFAULT: Self = Self {
        grid: 20,
        width_v: None,
        centre_spread_v: None,
        loop_width: super::DEFAULT_LOOP_WIDTH,
        smooth: true,
    };
}

impl Default for PreisachParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Largest grid accepted (5050 hysterons).
pub const MAX_GRID: usize = 100;

/// An absent `width_v` is this fraction of v_max.
pub const WIDTH_FRACTION: f64 = 0.35;

/// Every this many turning points the relay sum is formed afresh.
const RESUM_TURNS: u32 = 64;

/// The Preisach model (1.1) with its relay states.
#[derive(Clone, Debug, PartialEq)]
pub struct Preisach {
    g: usize,
    cell: f64,
    eps: f64,
    inv_eps: f64,
    alpha: Vec<f64>,
    beta: Vec<f64>,
    mu: Vec<f64>,
    s: Vec<f64>,
    virgin: Vec<f64>,
    sum: f64,
    started: bool,
    v: f64,
    dir: i8,
    turns: u32,
    /// H = lin·v + scale·(P − p0).
    lin: f64,
    scale: f64,
    p0: f64,
    last: f64,
    centre: f64,
}

#[inline]
fn idx(i: usize, j: usize) -> usize {
    i * (i + 1) / 2 + j
}

impl Preisach {
    /// The model of `params` for inputs in [0, v_max]; errors name keys under
    /// `stage.preisach`.
    pub fn new(params: &PreisachParams, v_max: f64) -> Result<Self, ConfigError> {
        Self::new_at(params, v_max, PATH)
    }

    /// As [`Self::new`], with errors naming keys under `path`.
    pub fn new_at(p: &PreisachParams, v_max: f64, path: &str) -> Result<Self, ConfigError> {
        check_v_max(v_max)?;
        let g = check_count(path, &PR_GRID, p.grid)?;
        let w = check(
            path,
            &PR_WIDTH_V,
            p.width_v.unwrap_or(WIDTH_FRACTION * v_max),
        )?;
        let spread = match p.centre_spread_v {
            Some(c) => Some(check(path, &PR_CENTRE_SPREAD_V, c)?),
            None => None,
        };
        let lw = check(path, &PR_LOOP_WIDTH, p.loop_width)?;
        let cell = v_max / g as f64;
        let centre = 0.5 * v_max;
        let n = g * (g + 1) / 2;
        let (mut alpha, mut beta, mut mu, mut virgin) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for i in 0..g {
            for j in 0..=i {
                let (a, b, area) = if i == j {
                    let i = i as f64;
                    ((i + 2.0 / 3.0) * cell, (i + 1.0 / 3.0) * cell, 0.5)
                } else {
                    ((i as f64 + 0.5) * cell, (j as f64 + 0.5) * cell, 1.0)
                };
                let mut m = libm::exp(-0.5 * ((a - b) / w) * ((a - b) / w)) * area;
                if let Some(c) = spread {
                    let d = (0.5 * (a + b) - centre) / c;
                    m *= libm::exp(-0.5 * d * d);
                }
                alpha.push(a);
                beta.push(b);
                mu.push(m);
                // AC-demagnetised interface α + β = v_max, in cell units i + j + 1 = g.
                virgin.push(match (i + j + 1).cmp(&g) {
                    core::cmp::Ordering::Less => 1.0,
                    core::cmp::Ordering::Equal => 0.0,
                    core::cmp::Ordering::Greater => -1.0,
                });
            }
        }
        let mut m = Self {
            g,
            cell,
            eps: if p.smooth { 0.5 * cell } else { 0.0 },
            inv_eps: if p.smooth { 2.0 / cell } else { 0.0 },
            alpha,
            beta,
            mu,
            s: virgin.clone(),
            virgin,
            sum: 0.0,
            started: false,
            v: centre,
            dir: 0,
            turns: 0,
            lin: 0.0,
            scale: 1.0,
            p0: 0.0,
            last: centre,
            centre,
        };
        // The relay part's major loop (wiping-out: one cycle is the steady loop).
        m.relays(0.0);
        let p_hi = m.relays(v_max);
        let p_lo = m.relays(0.0);
        if p_hi - p_lo <= 0.0 {
            return Err(ConfigError::invalid(
                format!("{path}.width_v"),
                "the relays do not open a loop over [0, v_max] (1.1)",
            ));
        }
        // Widest gap of the normalised relay part, on a fine grid.
        const N: usize = 400;
        let mut up = [0.0f64; N + 1];
        for (k, u) in up.iter_mut().enumerate() {
            *u = m.relays(v_max * (k as f64 / N as f64));
        }
        let mut gap: f64 = 0.0;
        for k in (0..=N).rev() {
            let d = m.relays(v_max * (k as f64 / N as f64));
            gap = gap.max((d - up[k]) / (p_hi - p_lo));
        }
        if lw > gap {
            return Err(out_of_range(
                format!("{path}.loop_width"),
                lw,
                format!("[0, {gap:.4}]: the relay part alone is this wide; raise width_v"),
                "(1.1)",
            ));
        }
        let kappa = 1.0 - lw / gap;
        m.lin = kappa;
        m.scale = (1.0 - kappa) * v_max / (p_hi - p_lo);
        m.p0 = p_lo;
        m.reset();
        Ok(m)
    }

    /// The lower bound of a relay with up-threshold α at input v: its ramp
    /// from −1 at α − ε to +1 at α + ε, or the ideal relay's step.
    #[inline]
    fn ramp_up(&self, v: f64, alpha: f64) -> f64 {
        if self.eps > 0.0 {
            ((v - alpha) * self.inv_eps).clamp(-1.0, 1.0)
        } else if v >= alpha {
            1.0
        } else {
            -1.0
        }
    }

    /// The upper bound of a relay with down-threshold β at input v.
    #[inline]
    fn ramp_dn(&self, v: f64, beta: f64) -> f64 {
        if self.eps > 0.0 {
            ((v - beta) * self.inv_eps).clamp(-1.0, 1.0)
        } else if v <= beta {
            -1.0
        } else {
            1.0
        }
    }

    #[inline]
    fn lo(&self, k: usize, v: f64) -> f64 {
        self.ramp_up(v, self.alpha[k])
    }

    #[inline]
    fn hi(&self, k: usize, v: f64) -> f64 {
        self.ramp_dn(v, self.beta[k])
    }

    fn resum(&mut self) {
        self.sum = self.s.iter().zip(&self.mu).map(|(s, m)| s * m).sum();
    }

    /// Moves the relays to input v and returns the relay sum P = Σ μ s.
    fn relays(&mut self, v: f64) -> f64 {
        if !self.started {
            // First input: every relay, from the virgin state.
            for k in 0..self.s.len() {
                let s = self.s[k];
                self.s[k] = fmax(self.lo(k, v), fmin(self.hi(k, v), s));
            }
            self.resum();
            self.started = true;
            self.v = v;
            return self.sum;
        }
        let v0 = self.v;
        let last = (self.g - 1) as f64;
        // Index ranges are widened by 1e-9 cells against rounding; a relay
        // visited needlessly is left as it is.
        if v > v0 {
            if self.dir < 0 {
                self.turned();
            }
            self.dir = 1;
            // Rows whose α-ramp meets (v0, v]: off-diagonal ramps are
            // [iΔ, (i+1)Δ], the diagonal one [(i+1/6)Δ, (i+7/6)Δ], so
            // v0/Δ − 7/6 < i < v/Δ.
            let i0 =
                (libm::floor(v0 / self.cell - 7.0 / 6.0 - 1e-9) + 1.0).clamp(0.0, last) as usize;
            let i1 = (libm::ceil(v / self.cell + 1e-9) - 1.0).clamp(0.0, last) as usize;
            for i in i0..=i1 {
                let base = idx(i, 0);
                // Every off-diagonal relay of a row has the same α.
                let l = self.ramp_up(v, self.alpha[base]);
                for k in base..base + i {
                    let (s, n) = (self.s[k], fmax(l, self.s[k]));
                    self.sum += self.mu[k] * (n - s);
                    self.s[k] = n;
                }
                let k = base + i;
                let (s, n) = (self.s[k], fmax(self.ramp_up(v, self.alpha[k]), self.s[k]));
                self.sum += self.mu[k] * (n - s);
                self.s[k] = n;
            }
        } else if v < v0 {
            if self.dir > 0 {
                self.turned();
            }
            self.dir = -1;
            // Columns whose β-ramp meets [v, v0): off-diagonal ramps are
            // [jΔ, (j+1)Δ], the diagonal one [(j−1/6)Δ, (j+5/6)Δ], so
            // v/Δ − 1 < j < v0/Δ + 1/6.
            let j0 = (libm::floor(v / self.cell - 1.0 - 1e-9) + 1.0).clamp(0.0, last) as usize;
            let j1 =
                (libm::ceil(v0 / self.cell + 1.0 / 6.0 + 1e-9) - 1.0).clamp(0.0, last) as usize;
            for j in j0..=j1 {
                let k = idx(j, j);
                let (s, n) = (self.s[k], fmin(self.ramp_dn(v, self.beta[k]), self.s[k]));
                self.sum += self.mu[k] * (n - s);
                self.s[k] = n;
                if j + 1 < self.g {
                    // Every off-diagonal relay of a column has the same β.
                    let h = self.ramp_dn(v, self.beta[idx(j + 1, j)]);
                    for i in j + 1..self.g {
                        let k = idx(i, j);
                        let (s, n) = (self.s[k], fmin(h, self.s[k]));
                        self.sum += self.mu[k] * (n - s);
                        self.s[k] = n;
                    }
                }
            }
        }
        self.v = v;
        self.sum
    }

    fn turned(&mut self) {
        self.turns = self.turns.wrapping_add(1);
        if self.turns.is_multiple_of(RESUM_TURNS) {
            self.resum();
        }
    }

    /// Advances to input `v` (V) and returns H\[v\] (V). A non-finite `v` leaves
    /// the state as it is and returns the last output.
    pub fn update(&mut self, v: f64) -> f64 {
        if v.is_finite() {
            let p = self.relays(v);
            self.last = self.lin * v + self.scale * (p - self.p0);
        }
        self.last
    }

    /// Back to the virgin (demagnetised) state.
    pub fn reset(&mut self) {
        self.s.copy_from_slice(&self.virgin);
        self.resum();
        self.started = false;
        self.v = self.centre;
        self.dir = 0;
        self.turns = 0;
        self.last = self.centre;
    }

    /// Number of hysterons.
    pub fn hysterons(&self) -> usize {
        self.s.len()
    }

    /// The share κ of the reversible (linear) part.
    pub fn reversible(&self) -> f64 {
        self.lin
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::stage::hysteresis::testutil::*;

    const VMAX: f64 = 65.0;

    fn model() -> Preisach {
        Preisach::new(&PreisachParams::default(), VMAX).unwrap()
    }

    fn ideal() -> Preisach {
        let p = PreisachParams {
            smooth: false,
            ..PreisachParams::default()
        };
        Preisach::new(&p, VMAX).unwrap()
    }

    /// Visiting only the rows/columns in the increment equals updating every
    /// relay, also along a path that turns at every step.
    #[test]
    fn incremental_equals_full_update() {
        for mut m in [model(), ideal()] {
            let mut full = m.clone();
            let path = wander_path(VMAX, 3000, 4);
            let dither = path
                .iter()
                .enumerate()
                .map(|(i, v)| v + if i % 2 == 0 { 0.3 } else { -0.3 } * (i % 5) as f64);
            let mut worst: f64 = 0.0;
            for v in path.iter().copied().chain(dither) {
                let h = m.update(v);
                for k in 0..full.s.len() {
                    let s = full.s[k];
                    full.s[k] = fmax(full.lo(k, v), fmin(full.hi(k, v), s));
                }
                full.resum();
                let hf = full.lin * v + full.scale * (full.sum - full.p0);
                worst = worst.max((h - hf).abs());
            }
            assert!(worst < 1e-9, "{worst}");
        }
    }

    /// 20 × 20 grid: 210 hysterons.
    #[test]
    fn grid_size() {
        assert_eq!(model().hysterons(), 210);
    }

    /// The major loop spans [0, v_max], counter-clockwise, with the configured width.
    #[test]
    fn major_loop_spans_range() {
        for mut m in [model(), ideal()] {
            let (up, down) = major_loop(|v| m.update(v), VMAX, 200);
            assert!(
                up[0].abs() < 1e-9 && down[0].abs() < 1e-9,
                "{} {}",
                up[0],
                down[0]
            );
            assert!((up[200] - VMAX).abs() < 1e-9);
            for i in 1..200 {
                assert!(up[i] <= down[i] + 1e-12, "{i}");
            }
            let gap = max_gap(&up, &down) / VMAX;
            assert!((gap - 0.12).abs() < 0.005, "{gap}");
        }
    }

    /// Minor loops lie inside the major loop.
    #[test]
    fn minor_loop_inside_major() {
        for mut m in [model(), ideal()] {
            let (up, down) = major_loop(|v| m.update(v), VMAX, 200);
            minor_inside_major(|v| m.update(v), &up, &down, VMAX, 200);
        }
    }

    /// The initial loading curve from the demagnetised state lies between the branches.
    #[test]
    fn initial_loading_curve_between_branches() {
        let mut m = model();
        let (up, down) = major_loop(|v| m.update(v), VMAX, 200);
        m.reset();
        initial_curve_between(|v| m.update(v), &up, &down, VMAX, 200);
    }

    /// Wiping-out: once the input exceeds a past maximum, the extrema since
    /// that maximum no longer matter.
    #[test]
    fn wiping_out() {
        for smooth in [true, false] {
            let p = PreisachParams {
                smooth,
                ..PreisachParams::default()
            };
            let mut a = Preisach::new(&p, VMAX).unwrap();
            let mut b = Preisach::new(&p, VMAX).unwrap();
            // a: 0 → 40 → 15 → 33 → 22 → 50;  b: 0 → 50.
            for v in [0.0, 40.0, 15.0, 33.0, 22.0, 50.0] {
                a.update(v);
            }
            for v in [0.0, 50.0] {
                b.update(v);
            }
            for v in wander_path(VMAX, 500, 9) {
                let (ha, hb) = (a.update(v), b.update(v));
                assert!((ha - hb).abs() < 1e-9, "{v}: {ha} {hb}");
            }
        }
    }

    /// Without the larger maximum the inner extrema do matter (the test above can fail).
    #[test]
    fn memory_without_wiping() {
        let mut a = model();
        let mut b = model();
        for v in [0.0, 40.0, 15.0, 33.0] {
            a.update(v);
        }
        for v in [0.0, 33.0] {
            b.update(v);
        }
        assert!((a.update(30.0) - b.update(30.0)).abs() > 0.1);
    }

    /// Congruency: minor loops between the same input extrema, reached by
    /// different histories, have the same shape (second cycle).
    #[test]
    fn congruent_minor_loops() {
        let shape = |history: &[f64]| {
            let mut m = model();
            for &v in history {
                m.update(v);
            }
            let mut out = Vec::new();
            for cycle in 0..2 {
                let h0 = m.update(25.0);
                for k in 0..=50 {
                    let h = m.update(25.0 + 15.0 * (k as f64 / 50.0)) - h0;
                    if cycle == 1 {
                        out.push(h);
                    }
                }
                for k in (0..=50).rev() {
                    let h = m.update(25.0 + 15.0 * (k as f64 / 50.0)) - h0;
                    if cycle == 1 {
                        out.push(h);
                    }
                }
            }
            out
        };
        let a = shape(&[0.0, 60.0, 25.0]);
        let b = shape(&[0.0, 45.0, 5.0, 25.0]);
        let c = shape(&[65.0, 10.0, 25.0]);
        let rise = a[50];
        assert!(rise > 5.0, "{rise}");
        for (x, y) in a.iter().zip(&b).chain(a.iter().zip(&c)) {
            assert!((x - y).abs() < 1e-9, "{x} {y}");
        }
        // The loops are not all on the same absolute level (different histories).
        let level = |history: &[f64]| {
            let mut m = model();
            for &v in history {
                m.update(v);
            }
            m.update(25.0)
        };
        assert!((level(&[0.0, 60.0, 25.0]) - level(&[65.0, 10.0, 25.0])).abs() > 0.1);
    }

    /// Rate independence: the same turning points sampled at different rates give the same output.
    #[test]
    fn rate_independent() {
        for smooth in [true, false] {
            let p = PreisachParams {
                smooth,
                ..PreisachParams::default()
            };
            let mut a = Preisach::new(&p, VMAX).unwrap();
            let mut b = Preisach::new(&p, VMAX).unwrap();
            rate_independence(|v| a.update(v), |v| b.update(v), VMAX, 1e-9);
        }
    }

    /// The smoothed output is continuous: no step larger than the grid slope allows.
    #[test]
    fn smooth_output_has_no_steps() {
        let mut s = model();
        let mut i = ideal();
        let (mut ps, mut pi) = (s.update(0.0), i.update(0.0));
        let (mut js, mut ji): (f64, f64) = (0.0, 0.0);
        for k in 1..=6500 {
            let v = VMAX * (k as f64 / 6500.0);
            let (hs, hi) = (s.update(v), i.update(v));
            js = js.max((hs - ps).abs());
            ji = ji.max((hi - pi).abs());
            (ps, pi) = (hs, hi);
        }
        assert!(js < 0.05, "smooth jump {js}");
        assert!(ji > 0.3, "ideal relays should step: {ji}");
    }

    /// The output stays finite and bounded for inputs in range.
    #[test]
    fn bounded_for_bounded_input() {
        let mut m = model();
        bounded(|v| m.update(v), VMAX);
    }

    /// Bad parameters are refused with the key path.
    #[test]
    fn bad_parameters_refused() {
        let d = PreisachParams::default;
        let cases = [
            (PreisachParams { grid: 1, ..d() }, "stage.preisach.grid"),
            (PreisachParams { grid: 1000, ..d() }, "stage.preisach.grid"),
            (
                PreisachParams {
                    width_v: Some(0.0),
                    ..d()
                },
                "stage.preisach.width_v",
            ),
            (
                PreisachParams {
                    loop_width: 0.95,
                    ..d()
                },
                "stage.preisach.loop_width",
            ),
            (
                PreisachParams {
                    centre_spread_v: Some(f64::NAN),
                    ..d()
                },
                "stage.preisach.centre_spread_v",
            ),
        ];
        for (p, path) in cases {
            let e = Preisach::new(&p, VMAX).unwrap_err();
            assert_eq!(e.path(), path, "{e}");
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(32))]
        /// No NaN and bounded output for any valid parameters and input path.
        #[test]
        fn finite_for_valid_parameters(
            grid in 2usize..30,
            w in 0.01f64..1.0,
            spread in proptest::option::of(0.05f64..2.0),
            lw in 0.0f64..0.2,
            smooth in proptest::bool::ANY,
            seed in 0u64..1000,
        ) {
            let p = PreisachParams {
                grid,
                width_v: Some(w * VMAX),
                centre_spread_v: spread.map(|c| c * VMAX),
                loop_width: lw,
                smooth,
            };
            if let Ok(mut m) = Preisach::new(&p, VMAX) {
                for v in wander_path(VMAX, 200, seed) {
                    let h = m.update(v);
                    proptest::prop_assert!(h.is_finite() && h > -VMAX && h < 2.0 * VMAX, "{v} -> {h}");
                }
            }
        }
    }
}
