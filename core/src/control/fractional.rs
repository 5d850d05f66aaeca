//! Fractional calculus in discrete time: Grünwald-Letnikov derivative (4.4)
//! and the fractional integrals (4.11), (4.16)–(4.18).
//!
//! Samples are numbered as in the thesis: the first sample pushed is e_1, the
//! k-th is e_k. Before the first sample the signal is zero (the stage starts
//! at rest), which is also what the finite sums of (4.4) and (4.11) assume.
//!
//! The operators used in a control loop ([`GlDerivative`], [`RecursiveFoi`],
//! [`ShortMemoryFoi`]) keep their history in a [`Window`] sized at
//! construction and never allocate afterwards; [`ExactFoi`] grows with every
//! sample and is a reference for tests and plots only.

use alloc::vec;
use alloc::vec::Vec;

/// The weight scale `Ts^α / Γ(α + 1)` of (4.12) and (4.18).
pub fn foi_scale(alpha: f64, ts: f64) -> f64 {
    libm::pow(ts, alpha) / libm::tgamma(alpha + 1.0)
}

/// `(d + 1)^α − d^α`, the unscaled weight of a sample d steps old in (4.12).
#[inline]
fn age_weight(alpha: f64, d: usize) -> f64 {
    let d = d as f64;
    libm::pow(d + 1.0, alpha) - libm::pow(d, alpha)
}

/// The weights Ω_1..Ω_N of (4.18), `Ω_j = [(N − j + 1)^α − (N − j)^α] Ts^α/Γ(α+1)`,
/// returned as `omega[j − 1]` (Ω_N, the newest sample's weight, last).
pub fn omega(alpha: f64, n: usize, ts: f64) -> Vec<f64> {
    let scale = foi_scale(alpha, ts);
    (1..=n).map(|j| age_weight(alpha, n - j) * scale).collect()
}

/// The Grünwald-Letnikov coefficients `(−1)^j C(β, j)`, j = 0..=n, of (4.4)–(4.5),
/// by the recursion `c_0 = 1`, `c_j = c_{j−1}(1 − (β + 1)/j)` (no Γ of large
/// arguments, which would overflow).
pub fn gl_coefficients(beta: f64, n: usize) -> Vec<f64> {
    let mut c = vec![0.0; n + 1];
    c[0] = 1.0;
    for j in 1..=n {
        c[j] = c[j - 1] * (1.0 - (beta + 1.0) / j as f64);
    }
    c
}

/// The last `len` samples of a signal, oldest first, in one contiguous slice.
///
/// A ring buffer written twice (at `pos` and `pos + len`), so the window is
/// always `buf[pos + 1 ..= pos + len]` and a weighted sum is one plain loop
/// over two slices. Sized at construction; `push` never allocates.
#[derive(Clone, Debug)]
pub struct Window {
    buf: Vec<f64>,
    pos: usize,
    len: usize,
}

impl Window {
    /// A window of `len ≥ 1` zeros (a signal at rest before its first sample).
    pub fn new(len: usize) -> Self {
        let len = len.max(1);
        Self {
            buf: vec![0.0; 2 * len],
            pos: len - 1,
            len,
        }
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Never: a window holds at least one sample.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Appends the newest sample, dropping the oldest.
    #[inline]
    pub fn push(&mut self, x: f64) {
        self.pos += 1;
        if self.pos == self.len {
            self.pos = 0;
        }
        self.buf[self.pos] = x;
        self.buf[self.pos + self.len] = x;
    }

    /// The samples, oldest first (the newest last).
    #[inline]
    pub fn as_slice(&self) -> &[f64] {
        &self.buf[self.pos + 1..=self.pos + self.len]
    }

    /// The sample `d` steps old (0: the newest), d < len.
    #[inline]
    pub fn ago(&self, d: usize) -> f64 {
        self.buf[self.pos + self.len - d]
    }

    /// Back to zeros.
    pub fn reset(&mut self) {
        self.buf.fill(0.0);
        self.pos = self.len - 1;
    }
}

/// `Σ a_i b_i` over the shorter of the two slices, in four interleaved
/// partial sums combined as `(s0 + s1) + (s2 + s3)` plus the remainder: a
/// fixed order written out (no reassociation left to the compiler), so the
/// same bits on every target, and four independent add chains instead of one
/// (about 3× faster at N = 100 than a single running sum).
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut s = [0.0; 4];
    let mut ca = a.chunks_exact(4);
    let mut cb = b.chunks_exact(4);
    for (x, y) in (&mut ca).zip(&mut cb) {
        s[0] += x[0] * y[0];
        s[1] += x[1] * y[1];
        s[2] += x[2] * y[2];
        s[3] += x[3] * y[3];
    }
    let mut tail = 0.0;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail += x * y;
    }
    (s[0] + s[1]) + (s[2] + s[3]) + tail
}

/// The Grünwald-Letnikov derivative (4.4) of order β with the short-memory
/// principle: `D^β e_k = Ts^{−β} Σ_{j=0}^{N} (−1)^j C(β, j) e_{k−j}`, as in
/// (4.22) with its misprint corrected (the sum runs over e(t − jTs), not
/// e(t − N); THESIS-NOTES.md). Order 0 is the identity, order 1 the backward
/// difference over Ts.
#[derive(Clone, Debug)]
pub struct GlDerivative {
    /// `(−1)^j C(β, j)` in window order: `coef[i]` weighs the sample N − i steps old.
    coef: Vec<f64>,
    scale: f64,
    hist: Window,
}

impl GlDerivative {
    /// Order `beta`, memory of `n` past samples (N + 1 terms in all), sample time `ts`.
    pub fn new(beta: f64, n: usize, ts: f64) -> Self {
        let mut coef = gl_coefficients(beta, n);
        coef.reverse();
        Self {
            coef,
            scale: libm::pow(ts, -beta),
            hist: Window::new(n + 1),
        }
    }

    /// Takes in e_k and returns `D^β e_k`.
    #[inline]
    pub fn push(&mut self, e: f64) -> f64 {
        self.hist.push(e);
        self.scale * dot(&self.coef, self.hist.as_slice())
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.hist.reset();
    }
}

/// The exact discrete fractional integral (4.11)–(4.12) over the whole past:
/// `ζ_k = Σ_{j=1}^{k} [(k − j + 1)^α − (k − j)^α] Ts^α/Γ(α+1) e_j`.
///
/// REFERENCE ONLY, not for the control loop: it keeps every sample (the Vec
/// grows each step) and costs O(k) `pow` calls per sample.
#[derive(Clone, Debug)]
pub struct ExactFoi {
    alpha: f64,
    scale: f64,
    hist: Vec<f64>,
}

impl ExactFoi {
    /// Order `alpha`, sample time `ts`.
    pub fn new(alpha: f64, ts: f64) -> Self {
        Self {
            alpha,
            scale: foi_scale(alpha, ts),
            hist: Vec::new(),
        }
    }

    /// Takes in e_k and returns ζ_k (4.11).
    pub fn push(&mut self, e: f64) -> f64 {
        self.hist.push(e);
        let k = self.hist.len();
        let mut s = 0.0;
        for (i, x) in self.hist.iter().enumerate() {
            // j = i + 1, so k − j = k − 1 − i.
            s += age_weight(self.alpha, k - 1 - i) * x;
        }
        s * self.scale
    }
}

/// The short-memory fractional integral the thesis improves on (ref. \[49\] of the thesis): (4.11)
/// truncated to the last N samples, `ζ_k = Σ_{d=0}^{N−1} [(d + 1)^α − d^α]
/// Ts^α/Γ(α+1) e_{k−d}`. A finite sum of bounded weights: on a step it
/// saturates at `Ts^α N^α / Γ(α+1)` (Fig. 4.3), so a controller built on it
/// loses the integral's steady-state compensation.
#[derive(Clone, Debug)]
pub struct ShortMemoryFoi {
    /// Ω_1..Ω_N (4.18): in window order, Ω_j weighs the sample N − j steps old.
    w: Vec<f64>,
    hist: Window,
}

impl ShortMemoryFoi {
    /// Order `alpha`, memory `n` ≥ 1 samples, sample time `ts`.
    pub fn new(alpha: f64, n: usize, ts: f64) -> Self {
        let n = n.max(1);
        Self {
            w: omega(alpha, n, ts),
            hist: Window::new(n),
        }
    }

    /// Takes in e_k and returns ζ_k.
    #[inline]
    pub fn push(&mut self, e: f64) -> f64 {
        self.hist.push(e);
        dot(&self.w, self.hist.as_slice())
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.hist.reset();
    }
}

/// The weights of the recursive FOI increment (4.17) written as one sum over
/// the samples themselves rather than their differences (summation by parts,
/// ẽ_j = e_j − e_{j−1}): `Σ_{j=2}^{N} Ω_j ẽ_{k−N+j} + Ω_1 e_{k−N+1} =
/// Σ_{m=1}^{N} (Ω_m − Ω_{m+1}) e_{k−N+m}` with Ω_{N+1} := 0. Returned in window
/// order: `v[m − 1] = Ω_m − Ω_{m+1}` weighs e_{k−N+m}, so `v[N − 1] = Ω_N`
/// (the newest sample) and `v[m − 1] = −Ω̃_{m+1}` of (4.50) otherwise.
pub fn increment_weights(alpha: f64, n: usize, ts: f64) -> Vec<f64> {
    let om = omega(alpha, n.max(1), ts); // om[j − 1] = Ω_j
    (0..om.len())
        .map(|i| om[i] - om.get(i + 1).copied().unwrap_or(0.0))
        .collect()
}

/// The thesis's recursive fractional integral (4.16)–(4.18):
/// `ζ_k = ζ_{k−1} + Σ_{j=2}^{N} Ω_j ẽ_{k−N+j} + Ω_1 e_{k−N+1}` for k ≥ N (4.17),
/// and the shorter sum of (4.16) for k < N.
///
/// Both branches are the one sum (4.17) over a history that is zero before
/// e_1: for k < N every term older than e_1 vanishes and ẽ_1 = e_1, which is
/// exactly (4.16). So ζ_k equals the exact FOI (4.11) for k ≤ N (Fig. 4.3),
/// and afterwards the oldest weight Ω_1 keeps adding e_{k−N+1}: on a step it
/// grows without bound like an integer integral.
#[derive(Clone, Debug)]
pub struct RecursiveFoi {
    /// The one-sum weights of the increment ([`increment_weights`]), window order.
    v: Vec<f64>,
    /// The last N samples e_{k−N+1}..e_k.
    hist: Window,
    zeta: f64,
}

impl RecursiveFoi {
    /// Order `alpha`, memory `n` ≥ 1 samples, sample time `ts`.
    pub fn new(alpha: f64, n: usize, ts: f64) -> Self {
        let n = n.max(1);
        Self {
            v: increment_weights(alpha, n, ts),
            hist: Window::new(n),
            zeta: 0.0,
        }
    }

    /// The increment `ζ_k − ζ_{k−1}` for the newest sample e_k (pushes it):
    /// `Σ_{j=2}^{N} Ω_j ẽ_{k−N+j} + Ω_1 e_{k−N+1}` (4.17), or (4.16) for k < N,
    /// computed as the equal sum `Σ_m (Ω_m − Ω_{m+1}) e_{k−N+m}` (one multiply
    /// a sample instead of a subtraction and a multiply; the tests check it
    /// against the difference form as printed).
    #[inline]
    pub fn push_increment(&mut self, e: f64) -> f64 {
        self.hist.push(e);
        dot(&self.v, self.hist.as_slice())
    }

    /// Takes in e_k and returns ζ_k.
    #[inline]
    pub fn push(&mut self, e: f64) -> f64 {
        let inc = self.push_increment(e);
        self.zeta += inc;
        self.zeta
    }

    /// Adds an increment computed by [`RecursiveFoi::push_increment`] to ζ
    /// (a caller may skip it, as an anti-windup does) and returns ζ_k.
    #[inline]
    pub fn accept(&mut self, inc: f64) -> f64 {
        self.zeta += inc;
        self.zeta
    }

    /// ζ_k, the current value.
    pub fn value(&self) -> f64 {
        self.zeta
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.hist.reset();
        self.zeta = 0.0;
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const TS: f64 = 0.0005;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
    }

    /// GL of order 0 is the identity (all coefficients but c_0 vanish).
    #[test]
    fn gl_order_zero_is_identity() {
        let mut d = GlDerivative::new(0.0, 20, TS);
        for k in 0..50 {
            let e = libm::sin(0.3 * k as f64) + 2.0;
            assert_eq!(d.push(e), e);
        }
    }

    /// GL of order 1 is the backward difference over Ts.
    #[test]
    fn gl_order_one_is_backward_difference() {
        let mut d = GlDerivative::new(1.0, 20, TS);
        let mut prev = 0.0;
        for k in 0..50 {
            let e = libm::sin(0.3 * k as f64) + 2.0;
            let g = d.push(e);
            assert!(close(g, (e - prev) / TS, 1e-12), "k={k}");
            prev = e;
        }
    }

    /// The coefficient recursion equals the Γ form (4.5) where Γ is finite.
    #[test]
    fn gl_recursion_matches_gamma_form() {
        let beta = 0.37;
        let c = gl_coefficients(beta, 12);
        for (j, cj) in c.iter().enumerate() {
            let j_f = j as f64;
            let binom = libm::tgamma(beta + 1.0)
                / (libm::tgamma(j_f + 1.0) * libm::tgamma(beta - j_f + 1.0));
            let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
            assert!(
                close(*cj, sign * binom, 1e-12),
                "j={j}: {cj} vs {}",
                sign * binom
            );
        }
    }

    /// With α = 1 the exact FOI is the rectangle rule Ts Σ e_j.
    #[test]
    fn exact_foi_order_one_is_sum() {
        let mut f = ExactFoi::new(1.0, TS);
        let mut s = 0.0;
        for k in 0..30 {
            let e = 1.0 + 0.1 * k as f64;
            s += TS * e;
            assert!(close(f.push(e), s, 1e-12));
        }
    }

    /// The recursive FOI equals the exact one (4.11) for the first N samples, any input.
    #[test]
    fn recursive_equals_exact_for_n_samples() {
        let n = 40;
        for &alpha in &[0.5, 0.9, 1.0, 1.3] {
            let mut r = RecursiveFoi::new(alpha, n, TS);
            let mut x = ExactFoi::new(alpha, TS);
            for k in 1..=n {
                let e = libm::cos(0.2 * k as f64) + 0.5;
                let (a, b) = (r.push(e), x.push(e));
                assert!(close(a, b, 1e-12), "alpha={alpha} k={k}: {a} vs {b}");
            }
        }
    }

    /// On a unit step the recursive FOI grows by Ω_1 each sample after N (integer-like),
    /// while the short-memory one stops at Ts^α N^α/Γ(α+1) (Fig. 4.3).
    #[test]
    fn step_recursive_grows_short_memory_saturates() {
        let (alpha, n) = (0.7, 50);
        let om = omega(alpha, n, TS);
        let mut r = RecursiveFoi::new(alpha, n, TS);
        let mut s = ShortMemoryFoi::new(alpha, n, TS);
        let (mut zr, mut zs) = (0.0, 0.0);
        for k in 1..=400 {
            let (a, b) = (r.push(1.0), s.push(1.0));
            if k > n + 1 {
                assert!(close(a - zr, om[0], 1e-9), "k={k}");
                assert!(close(b, zs, 1e-12), "k={k}");
            }
            zr = a;
            zs = b;
        }
        let sat = foi_scale(alpha, TS) * libm::pow(n as f64, alpha);
        assert!(close(zs, sat, 1e-12));
        assert!(zr > 5.0 * zs);
    }

    /// The weights Ω_j sum to Ts^α N^α/Γ(α+1) (telescoping (4.18)), Ω_N newest.
    #[test]
    fn omega_telescopes() {
        let om = omega(0.8, 30, TS);
        let total: f64 = om.iter().sum();
        assert!(close(
            total,
            foi_scale(0.8, TS) * libm::pow(30.0, 0.8),
            1e-12
        ));
        assert!(close(om[29], foi_scale(0.8, TS), 1e-15));
    }

    /// The recursive FOI's increment equals (4.17) as printed, in the difference form
    /// `Σ_{j=2}^{N} Ω_j ẽ_{k−N+j} + Ω_1 e_{k−N+1}` over a history at rest before e_1.
    #[test]
    fn increment_matches_printed_difference_form() {
        let (alpha, n) = (0.85, 25);
        let om = omega(alpha, n, TS); // om[j − 1] = Ω_j
        let mut r = RecursiveFoi::new(alpha, n, TS);
        let mut h = Window::new(n + 1); // e_{k−N}..e_k
        for k in 0..100 {
            let e = libm::sin(0.17 * k as f64) + 0.3;
            h.push(e);
            let h = h.as_slice();
            let mut printed = om[0] * h[1];
            for j in 2..=n {
                printed += om[j - 1] * (h[j] - h[j - 1]);
            }
            let a = r.push_increment(e);
            assert!(close(a, printed, 1e-12), "k={k}: {a} vs {printed}");
        }
    }

    /// The four-lane dot product equals the plain sum (to rounding) for every length.
    #[test]
    fn dot_matches_plain_sum() {
        for n in 0..13 {
            let a: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
            let b: Vec<f64> = (0..n).map(|i| 0.5 - i as f64 * 0.25).collect();
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!(close(dot(&a, &b), plain, 1e-14), "n={n}");
        }
    }

    /// The window holds the last samples oldest first.
    #[test]
    fn window_order() {
        let mut w = Window::new(3);
        for x in 1..=5 {
            w.push(x as f64);
        }
        assert_eq!(w.as_slice(), &[3.0, 4.0, 5.0]);
        assert_eq!(w.ago(0), 5.0);
        assert_eq!(w.ago(2), 3.0);
    }
}
