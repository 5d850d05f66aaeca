//! The RST polynomials of each shape of a law's linear form
//! ([`Form`](crate::control::linear::Form), module doc of [`super`]).

use crate::arx::ArxModel;
use crate::control::mpc;
use crate::poly::Poly;

/// The RST polynomials of the one-step inversion laws for a feedback term
/// `(N/D) e_k` (module doc).
pub(super) fn inversion_rst(model: &ArxModel, n: &Poly, d: &Poly) -> (Poly, Poly, Poly) {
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
pub(super) fn nmss_rst(model: &ArxModel, p: &mpc::Rst) -> (Poly, Poly, Poly) {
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
