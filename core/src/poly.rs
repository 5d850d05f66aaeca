//! Polynomials in the backward shift q = z⁻¹ (with a few positive powers of
//! z for preview), complex numbers, and a deterministic root finder.
//!
//! Everything is plain f64 arithmetic through `libm`, so roots and frequency
//! responses are bit-identical on every target.

use alloc::vec;
use alloc::vec::Vec;
use core::ops::{Add, Div, Mul, Neg, Sub};

use serde::Serialize;

/// A complex number.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Complex {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

impl Complex {
    /// re + j·im.
    pub const fn new(re: f64, im: f64) -> Self {
        Self { re, im }
    }

    /// e^{jθ}.
    pub fn cis(theta: f64) -> Self {
        let (s, c) = libm::sincos(theta);
        Self::new(c, s)
    }

    /// |z|.
    pub fn abs(self) -> f64 {
        libm::hypot(self.re, self.im)
    }

    /// arg z in (−π, π].
    pub fn arg(self) -> f64 {
        libm::atan2(self.im, self.re)
    }

    /// The conjugate.
    pub fn conj(self) -> Self {
        Self::new(self.re, -self.im)
    }

    /// 1/z.
    pub fn recip(self) -> Self {
        Complex::new(1.0, 0.0) / self
    }

    /// True when both parts are finite.
    pub fn is_finite(self) -> bool {
        self.re.is_finite() && self.im.is_finite()
    }
}

impl Add for Complex {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.re + o.re, self.im + o.im)
    }
}

impl Sub for Complex {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.re - o.re, self.im - o.im)
    }
}

impl Mul for Complex {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Self::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
}

impl Mul<f64> for Complex {
    type Output = Self;
    fn mul(self, k: f64) -> Self {
        Self::new(self.re * k, self.im * k)
    }
}

impl Div for Complex {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        // Smith's algorithm: no overflow for large parts.
        if o.re.abs() >= o.im.abs() {
            let r = o.im / o.re;
            let d = o.re + o.im * r;
            Self::new((self.re + self.im * r) / d, (self.im - self.re * r) / d)
        } else {
            let r = o.re / o.im;
            let d = o.re * r + o.im;
            Self::new((self.re * r + self.im) / d, (self.im * r - self.re) / d)
        }
    }
}

impl Neg for Complex {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.re, -self.im)
    }
}

/// `Σ c[i] q^(lo + i)` with q = z⁻¹: a polynomial in z⁻¹ that may start at a
/// negative power (a positive power of z, for reference preview).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Poly {
    /// The power of q of `c[0]`.
    pub lo: i32,
    /// Coefficients, lowest power first.
    pub c: Vec<f64>,
}

impl Poly {
    /// `Σ c[i] q^i`.
    pub fn new(c: &[f64]) -> Self {
        Self {
            lo: 0,
            c: c.to_vec(),
        }
    }

    /// The constant k.
    pub fn constant(k: f64) -> Self {
        Self::new(&[k])
    }

    /// `k q^p` (p < 0 is a positive power of z).
    pub fn monomial(k: f64, p: i32) -> Self {
        Self { lo: p, c: vec![k] }
    }

    /// 1 − q, the difference operator.
    pub fn delta() -> Self {
        Self::new(&[1.0, -1.0])
    }

    /// A(q) = 1 + a1 q + … + an qⁿ (2.23).
    pub fn a_of(a: &[f64]) -> Self {
        let mut c = vec![1.0];
        c.extend_from_slice(a);
        Self::new(&c)
    }

    /// B(q) = b1 q + … + bm qᵐ (2.22).
    pub fn b_of(b: &[f64]) -> Self {
        Self {
            lo: 1,
            c: b.to_vec(),
        }
    }

    /// The highest power of q.
    pub fn hi(&self) -> i32 {
        self.lo + self.c.len() as i32 - 1
    }

    /// The coefficient of q^p.
    pub fn coef(&self, p: i32) -> f64 {
        let i = p - self.lo;
        if i < 0 || i as usize >= self.c.len() {
            0.0
        } else {
            self.c[i as usize]
        }
    }

    /// Exact zero coefficients dropped at both ends (`lo` adjusted).
    pub fn trimmed(&self) -> Self {
        let Some(first) = self.c.iter().position(|&x| x != 0.0) else {
            return Self::constant(0.0);
        };
        let last = self.c.iter().rposition(|&x| x != 0.0).unwrap_or(first);
        Self {
            lo: self.lo + first as i32,
            c: self.c[first..=last].to_vec(),
        }
    }

    /// Coefficients below `rel` × the largest |coefficient| dropped at both
    /// ends: what cancels exactly in theory leaves rounding residue.
    pub fn trimmed_rel(&self, rel: f64) -> Self {
        let big = self.c.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let keep = |x: &f64| x.abs() > rel * big;
        let Some(first) = self.c.iter().position(keep) else {
            return Self::constant(0.0);
        };
        let last = self.c.iter().rposition(keep).unwrap_or(first);
        Self {
            lo: self.lo + first as i32,
            c: self.c[first..=last].to_vec(),
        }
    }

    /// The product.
    pub fn mul(&self, o: &Self) -> Self {
        if self.c.is_empty() || o.c.is_empty() {
            return Self::constant(0.0);
        }
        let mut c = vec![0.0; self.c.len() + o.c.len() - 1];
        for (i, x) in self.c.iter().enumerate() {
            for (j, y) in o.c.iter().enumerate() {
                c[i + j] += x * y;
            }
        }
        Self {
            lo: self.lo + o.lo,
            c,
        }
    }

    /// The sum.
    pub fn add(&self, o: &Self) -> Self {
        let lo = self.lo.min(o.lo);
        let hi = self.hi().max(o.hi());
        let c = (lo..=hi).map(|p| self.coef(p) + o.coef(p)).collect();
        Self { lo, c }
    }

    /// k times the polynomial.
    pub fn scale(&self, k: f64) -> Self {
        Self {
            lo: self.lo,
            c: self.c.iter().map(|x| x * k).collect(),
        }
    }

    /// The difference.
    pub fn sub(&self, o: &Self) -> Self {
        self.add(&o.scale(-1.0))
    }

    /// The value at z (q = 1/z).
    pub fn eval_z(&self, z: Complex) -> Complex {
        let q = z.recip();
        // Horner in q, then the q^lo factor.
        let mut acc = Complex::default();
        for &x in self.c.iter().rev() {
            acc = acc * q + Complex::new(x, 0.0);
        }
        let mut f = Complex::new(1.0, 0.0);
        let (base, n) = if self.lo >= 0 {
            (q, self.lo)
        } else {
            (z, -self.lo)
        };
        for _ in 0..n {
            f = f * base;
        }
        acc * f
    }

    /// The value at z = 1 (the sum of the coefficients).
    pub fn at_one(&self) -> f64 {
        self.c.iter().sum()
    }

    /// The nonzero roots in z: `Σ c[i] q^(lo+i) = 0` ⇔ `Σ c[i] z^(d−i) = 0`
    /// with d = len − 1, after exact zeros at the ends are dropped. Roots at
    /// z = 0 (trailing zeros) and at infinity are not roots of the
    /// characteristic equation in z⁻¹ form; see [`Poly::z_roots_with_zeros`].
    pub fn z_roots(&self) -> Vec<Complex> {
        let t = self.trimmed();
        roots(&t.c)
    }

    /// Roots in z of the monic-in-z form that keeps trailing zero
    /// coefficients as roots at z = 0 (deadbeat modes of a polynomial whose
    /// structural degree is known, e.g. D_ref of (2.61) with poles at 0).
    pub fn z_roots_with_zeros(&self) -> Vec<Complex> {
        let Some(first) = self.c.iter().position(|&x| x != 0.0) else {
            return Vec::new();
        };
        let c = &self.c[first..];
        let zeros = c.iter().rev().take_while(|&&x| x == 0.0).count();
        let mut r = roots(&c[..c.len() - zeros]);
        r.extend(core::iter::repeat_n(Complex::default(), zeros));
        r
    }
}

/// `Π (1 − p_i q)` for the poles p (conjugate pairs give real coefficients;
/// imaginary rounding residue is dropped).
pub fn from_roots(poles: &[Complex]) -> Poly {
    let mut c = vec![Complex::new(1.0, 0.0)];
    for &p in poles {
        let mut next = vec![Complex::default(); c.len() + 1];
        for (i, &x) in c.iter().enumerate() {
            next[i] = next[i] + x;
            next[i + 1] = next[i + 1] - x * p;
        }
        c = next;
    }
    Poly::new(&c.iter().map(|x| x.re).collect::<Vec<_>>())
}

/// Roots of `c[0] z^d + c[1] z^(d−1) + … + c[d]` (`c[0] ≠ 0`, `c[d] ≠ 0` expected;
/// exact zeros at the ends are dropped first, a trailing zero being a root at 0).
///
/// Aberth–Ehrlich simultaneous iteration from deterministic starting points on
/// a circle of the Cauchy-bound radius, then a Newton polish of each root on
/// the original polynomial. Deterministic, no allocation per iteration beyond
/// the root vector, f64 throughout. Conjugate symmetry is restored at the end
/// (roots with |im| below 1e-7·|root| are made real; complex roots are
/// returned in conjugate pairs, positive imaginary part first). Roots are
/// sorted by decreasing modulus.
pub fn roots(coeffs: &[f64]) -> Vec<Complex> {
    let Some(first) = coeffs.iter().position(|&x| x != 0.0) else {
        return Vec::new();
    };
    let mut c: Vec<f64> = coeffs[first..].to_vec();
    let mut out = Vec::new();
    while c.len() > 1 && c[c.len() - 1] == 0.0 {
        c.pop();
        out.push(Complex::default());
    }
    let d = c.len() - 1;
    if d == 0 {
        return out;
    }
    let lead = c[0];
    let a: Vec<f64> = c.iter().map(|x| x / lead).collect();
    if d == 1 {
        out.push(Complex::new(-a[1], 0.0));
        return finish(out);
    }
    if d == 2 {
        let (b, cc) = (a[1], a[2]);
        let disc = b * b - 4.0 * cc;
        if disc >= 0.0 {
            // The numerically stable pair of formulas.
            let q = -0.5 * (b + libm::copysign(libm::sqrt(disc), b));
            if q == 0.0 {
                out.push(Complex::default());
                out.push(Complex::default());
            } else {
                out.push(Complex::new(q, 0.0));
                out.push(Complex::new(cc / q, 0.0));
            }
        } else {
            let im = 0.5 * libm::sqrt(-disc);
            out.push(Complex::new(-0.5 * b, im));
            out.push(Complex::new(-0.5 * b, -im));
        }
        return finish(out);
    }
    // Cauchy bound: every root has |z| ≤ 1 + max |a_i|.
    let bound = 1.0 + a[1..].iter().fold(0.0f64, |m, x| m.max(x.abs()));
    // Starting radius: the geometric mean of the roots' moduli, |a_d|^(1/d),
    // kept within the bound.
    let r0 = libm::pow(a[d].abs(), 1.0 / d as f64).clamp(1e-3, bound);
    let mut z: Vec<Complex> = (0..d)
        .map(|k| {
            // An angle offset breaks the symmetry with real coefficients.
            Complex::cis(2.0 * core::f64::consts::PI * k as f64 / d as f64 + 0.4) * r0
        })
        .collect();
    let eval = |x: Complex| -> (Complex, Complex) {
        let mut p = Complex::new(a[0], 0.0);
        let mut dp = Complex::default();
        for &ai in &a[1..] {
            dp = dp * x + p;
            p = p * x + Complex::new(ai, 0.0);
        }
        (p, dp)
    };
    let mut converged = vec![false; d];
    for _ in 0..500 {
        let mut all = true;
        for i in 0..d {
            if converged[i] {
                continue;
            }
            let (p, dp) = eval(z[i]);
            if p.abs() == 0.0 {
                converged[i] = true;
                continue;
            }
            let ratio = p / dp;
            let mut s = Complex::default();
            for j in 0..d {
                if j != i {
                    let diff = z[i] - z[j];
                    if diff.abs() > 0.0 {
                        s = s + diff.recip();
                    }
                }
            }
            let denom = Complex::new(1.0, 0.0) - ratio * s;
            let w = if denom.abs() > 0.0 && (ratio / denom).is_finite() {
                ratio / denom
            } else {
                ratio
            };
            if w.is_finite() {
                z[i] = z[i] - w;
            }
            if w.abs() <= 1e-15 * z[i].abs().max(1e-300) {
                converged[i] = true;
            } else {
                all = false;
            }
        }
        if all {
            break;
        }
    }
    // Newton polish on the monic polynomial.
    for zi in z.iter_mut() {
        for _ in 0..3 {
            let (p, dp) = eval(*zi);
            if dp.abs() == 0.0 {
                break;
            }
            let step = p / dp;
            if !step.is_finite() || step.abs() > 1e-6 * zi.abs().max(1e-12) {
                break;
            }
            *zi = *zi - step;
        }
    }
    out.extend(z);
    finish(out)
}

/// Conjugate symmetry and a stable order (decreasing modulus, then positive
/// imaginary part first).
fn finish(mut r: Vec<Complex>) -> Vec<Complex> {
    for z in r.iter_mut() {
        // A double real root splits into a pair about √ε ≈ 1e-8 apart: below
        // 1e-7 of the modulus a pair cannot be told from a double real root.
        if z.im.abs() <= 1e-7 * z.abs().max(1e-300) {
            z.im = 0.0;
        }
    }
    // Pair each root with positive imaginary part with its conjugate partner:
    // average the two so that the pair is exactly conjugate.
    let n = r.len();
    let mut used = vec![false; n];
    let mut out = Vec::with_capacity(n);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| {
        r[j].abs()
            .total_cmp(&r[i].abs())
            .then(r[i].re.total_cmp(&r[j].re))
            .then(r[j].im.total_cmp(&r[i].im))
    });
    for &i in &order {
        if used[i] {
            continue;
        }
        used[i] = true;
        if r[i].im == 0.0 {
            out.push(r[i]);
            continue;
        }
        // The nearest unused root to the conjugate.
        let target = r[i].conj();
        let partner = (0..n)
            .filter(|&j| !used[j])
            .min_by(|&a, &b| (r[a] - target).abs().total_cmp(&(r[b] - target).abs()));
        match partner {
            Some(j) if (r[j] - target).abs() <= 1e-6 * r[i].abs().max(1e-12) => {
                used[j] = true;
                let re = 0.5 * (r[i].re + r[j].re);
                let im = 0.5 * (r[i].im.abs() + r[j].im.abs());
                out.push(Complex::new(re, im));
                out.push(Complex::new(re, -im));
            }
            _ => out.push(r[i]),
        }
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn close(a: Complex, b: Complex, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    fn has(r: &[Complex], z: Complex, tol: f64) -> bool {
        r.iter().any(|x| close(*x, z, tol))
    }

    /// The largest relative residual |p(z)| / Σ|c_j||z|^(d−j) over the roots:
    /// the backward error of each root (machine precision is about 1e-16).
    fn worst_residual(c: &[f64], r: &[Complex]) -> f64 {
        let mut worst: f64 = 0.0;
        for z in r {
            let mut p = Complex::default();
            let mut s = 0.0;
            for (j, &cj) in c.iter().enumerate() {
                p = p * *z + Complex::new(cj, 0.0);
                s += cj.abs() * libm::pow(z.abs(), (c.len() - 1 - j) as f64);
            }
            worst = worst.max(p.abs() / s);
        }
        worst
    }

    /// (z − 1)(z − 2)(z − 3) has the roots 3, 2, 1, in that order.
    #[test]
    fn cubic_real_roots() {
        let r = roots(&[1.0, -6.0, 11.0, -6.0]);
        assert_eq!(r.len(), 3);
        for (x, want) in r.iter().zip([3.0, 2.0, 1.0]) {
            assert!(close(*x, Complex::new(want, 0.0), 1e-12), "{r:?}");
        }
    }

    /// z⁸ − 1: the eighth roots of unity, in exact conjugate pairs.
    #[test]
    fn roots_of_unity() {
        let mut c = vec![0.0; 9];
        c[0] = 1.0;
        c[8] = -1.0;
        let r = roots(&c);
        assert_eq!(r.len(), 8);
        for k in 0..8 {
            let z = Complex::cis(core::f64::consts::PI * k as f64 / 4.0);
            assert!(has(&r, z, 1e-12), "missing {z:?} in {r:?}");
        }
        for z in r.iter().filter(|z| z.im != 0.0) {
            assert!(r.contains(&z.conj()), "no exact conjugate of {z:?}");
        }
    }

    /// A double root and a root at zero are found.
    #[test]
    fn double_and_zero_roots() {
        // z (z − 0.5)² (z + 0.9) = z⁴ − 0.1 z³ − 0.65 z² + 0.225 z
        let r = roots(&[1.0, -0.1, -0.65, 0.225, 0.0]);
        assert_eq!(r.len(), 4);
        assert!(has(&r, Complex::new(0.0, 0.0), 0.0));
        assert!(has(&r, Complex::new(-0.9, 0.0), 1e-12));
        assert_eq!(
            r.iter()
                .filter(|z| close(**z, Complex::new(0.5, 0.0), 1e-6))
                .count(),
            2
        );
    }

    /// The roots of a degree-30 polynomial built from known poles inside the
    /// unit circle come back, each to machine-precision residual.
    #[test]
    fn high_degree_from_known_roots() {
        let mut poles = Vec::new();
        for k in 0..15 {
            let r = 0.3 + 0.6 * (k as f64 / 15.0);
            let th = 0.1 + 3.0 * (k as f64 / 15.0);
            poles.push(Complex::cis(th) * r);
            poles.push((Complex::cis(th) * r).conj());
        }
        let p = from_roots(&poles);
        let r = p.z_roots();
        assert_eq!(r.len(), 30);
        for z in &poles {
            let err = r.iter().map(|x| (*x - *z).abs()).fold(f64::MAX, f64::min);
            assert!(err < 1e-8, "missing {z:?} (nearest at {err})");
        }
        assert!(worst_residual(&p.c, &r) < 1e-14);
    }

    /// A degree-99 error polynomial of the DFISMC kind (z⁹⁹ − 0.9 z⁹⁸ − small
    /// tail): every root found is a root to machine precision (backward error).
    #[test]
    fn degree_99_backward_stable() {
        let mut c = vec![1.0, -0.9];
        for i in 0..98 {
            c.push(-1e-4 / (1.0 + i as f64));
        }
        let r = roots(&c);
        assert_eq!(r.len(), 99);
        assert!(worst_residual(&c, &r) < 1e-14);
        // Distinct roots: none found twice.
        for i in 0..r.len() {
            for j in 0..i {
                assert!((r[i] - r[j]).abs() > 1e-3);
            }
        }
    }

    /// The thesis's model (2.2): A has the poles −0.0997 ± 0.5755j (THESIS-NOTES).
    #[test]
    fn thesis_model_poles() {
        let a = Poly::a_of(&[0.1993, 0.3411]);
        let r = a.z_roots();
        assert!(close(r[0], Complex::new(-0.09965, 0.57547), 1e-4), "{r:?}");
        assert_eq!(r[0], r[1].conj());
    }

    /// Polynomial products and sums align powers; evaluation at z inverts q.
    #[test]
    fn poly_algebra() {
        let a = Poly::delta().mul(&Poly::monomial(2.0, -1)); // 2z − 2
        assert_eq!(a.lo, -1);
        assert_eq!(a.c, [2.0, -2.0]);
        let s = a.add(&Poly::constant(1.0));
        assert_eq!(s.c, [2.0, -1.0]);
        let z = Complex::new(0.5, 0.25);
        let v = a.eval_z(z);
        let want = z * 2.0 - Complex::new(2.0, 0.0);
        assert!(close(v, want, 1e-14));
    }
}
