//! Mamdani fuzzy tuning of DFISMC: triangular membership functions (4.54),
//! centre-of-gravity defuzzification (4.55)–(4.56).
