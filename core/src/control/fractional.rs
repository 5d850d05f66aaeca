//! Fractional calculus in discrete time: Grünwald-Letnikov derivative (4.4)
//! and the fractional integrals (4.11), (4.16)–(4.18).
