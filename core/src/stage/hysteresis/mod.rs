//! Hysteresis models of the simulated stage: Prandtl-Ishlinskii (1.2)–(1.5),
//! Bouc-Wen (1.8), Preisach (1.1), Maxwell slip (1.6)–(1.7).
