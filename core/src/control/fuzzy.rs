//! Mamdani fuzzy tuning of DFISMC (Sec. 4.5.2): one input |e_k|, two outputs
//! K_I and α, five triangular membership functions (4.54) per variable named
//! PZ, PS, PM, PL, PH, one rule per input set, and the centre-of-gravity
//! defuzzification (4.55)–(4.56).
//!
//! # The rule table
//! The printed table (4.53) sets "K_I is PZ" in every rule (and numbers every
//! rule 1), which would make K_I constant: it cannot be what was meant
//! (THESIS-NOTES.md). Its α column is legible and monotone, and is kept as
//! printed: |e| PZ → α PH, PS → PL, PM → PM, PL → PS, PH → PZ (a large error
//! gets a small α, a small error an α near 1).
//!
//! For K_I the text gives the direction: "large K_I yields faster response
//! along with large overshoot" (Fig. 4.19), and the fuzzy block should give
//! "small overshoot and quick response" (Sec. 4.5.1, Fig. 4.24). So K_I rises
//! with |e|: |e| PZ → K_I PZ, …, PH → K_I PH. Far from the set-point the law
//! closes the gap fast (large K_I, error dynamics (4.51) ≈ e_k/(1 + K_I Ts));
//! near it K_I falls so the approach is gentle and the overshoot that a model
//! error (4.52) causes stays small (Fig. 4.18); the small α at large |e|
//! weighs old errors less (4.12), which also damps the overshoot (Fig. 4.23),
//! and α → 1 near the set-point restores the plain integral.
//!
//! Both columns are configurable (`ki_rule`, `alpha_rule`).
//!
//! # The membership functions
//! Fig. 4.20–4.22 are not in the text. Defaults (all configurable in
//! `[controller.fuzzy]`): input |e| centres 0, 0.5, 1, 1.5, 2 µm, widths 1 µm
//! (each triangle reaches its neighbours' centres); the input is clamped to
//! [c_PZ, c_PH], so an error beyond 2 µm is "PH" and the rule base always
//! fires. Outputs: see [`FuzzyConfig::around`].

use alloc::format;
use alloc::string::String;

use crate::error::ConfigError;
use crate::params::{Params, Value};

/// The names of the five fuzzy sets, in order (4.53).
pub const SET_NAMES: [&str; 5] = ["PZ", "PS", "PM", "PL", "PH"];

/// The triangular membership function (4.54) of centre `c` and width `w`
/// (the support is `[c − w/2, c + w/2]`, the peak 1 at c).
#[inline]
pub fn triangle(x: f64, c: f64, w: f64) -> f64 {
    if x >= c - 0.5 * w && x <= c {
        (2.0 * x - 2.0 * c + w) / w
    } else if x > c && x <= c + 0.5 * w {
        (2.0 * c - 2.0 * x + w) / w
    } else {
        0.0
    }
}

/// Five triangular sets PZ..PH of one variable: centres and widths of (4.54).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sets {
    /// c_r, strictly increasing.
    pub centres: [f64; 5],
    /// w_r > 0.
    pub widths: [f64; 5],
}

/// The whole fuzzy block: three variables and the two rule columns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FuzzyConfig {
    /// Input |e_k|, µm.
    pub input: Sets,
    /// Output K_I, 1/s.
    pub ki: Sets,
    /// Output α.
    pub alpha: Sets,
    /// Rule r (input set r) sets K_I to output set `ki_rule[r]` (0 = PZ … 4 = PH).
    pub ki_rule: [usize; 5],
    /// Rule r sets α to output set `alpha_rule[r]`.
    pub alpha_rule: [usize; 5],
}

impl FuzzyConfig {
    /// The default block, built around a nominal (K_I, α) of the law:
    /// K_I centres `ki·(0.2, 0.4, 0.6, 0.8, 1)`, widths `0.4·ki` (so `ki` is
    /// the K_I of a large error, the fast end, and the slow end is `ki/5`);
    /// α centres evenly from `alpha − 0.2·min(alpha, 1)` (PZ; 0.8 for α = 1,
    /// always > 0) to `alpha` (PH), widths twice the spacing. Rule columns as
    /// argued in the module doc: K_I rising with |e|, α as printed in (4.53).
    pub fn around(ki: f64, alpha: f64) -> Self {
        let a0 = alpha - 0.2 * alpha.min(1.0);
        let da = (alpha - a0) / 4.0;
        let aw = (2.0 * da).max(1e-6);
        Self {
            input: Sets {
                centres: [0.0, 0.5, 1.0, 1.5, 2.0],
                widths: [1.0; 5],
            },
            ki: Sets {
                centres: [0.2 * ki, 0.4 * ki, 0.6 * ki, 0.8 * ki, ki],
                widths: [0.4 * ki; 5],
            },
            alpha: Sets {
                centres: [a0, a0 + da, a0 + 2.0 * da, a0 + 3.0 * da, alpha],
                widths: [aw; 5],
            },
            ki_rule: [0, 1, 2, 3, 4],
            // (4.53) as printed: PZ → PH, PS → PL, PM → PM, PL → PS, PH → PZ.
            alpha_rule: [4, 3, 2, 1, 0],
        }
    }

    /// The smallest and largest K_I the block can output (the defuzzified
    /// value (4.56) is a weighted mean of the output centres).
    pub fn ki_range(&self) -> (f64, f64) {
        range_of(&self.ki.centres, &self.ki_rule)
    }

    /// The smallest and largest α the block can output (4.55).
    pub fn alpha_range(&self) -> (f64, f64) {
        range_of(&self.alpha.centres, &self.alpha_rule)
    }

    /// Checks every set and rule; `path` is the table's dotted path.
    pub fn validate(&self, path: &str) -> Result<(), ConfigError> {
        check_sets(&self.input, path, "e_centres_um", "e_widths_um")?;
        check_sets(&self.ki, path, "ki_centres", "ki_widths")?;
        check_sets(&self.alpha, path, "alpha_centres", "alpha_widths")?;
        // Neighbouring input sets must overlap, so that some rule fires for
        // every |e| in [c_PZ, c_PH] and (4.55) never divides by zero.
        let (c, w) = (&self.input.centres, &self.input.widths);
        for r in 0..4 {
            if c[r + 1] - c[r] >= 0.5 * (w[r] + w[r + 1]) {
                return Err(ConfigError::invalid(
                    format!("{path}.e_widths_um[{r}]"),
                    format!(
                        "input sets {} and {} do not overlap (c{} − c{} = {} >= (w{} + w{})/2 = {}); every |e| must fire a rule (4.54)",
                        SET_NAMES[r],
                        SET_NAMES[r + 1],
                        r + 2,
                        r + 1,
                        c[r + 1] - c[r],
                        r + 1,
                        r + 2,
                        0.5 * (w[r] + w[r + 1])
                    ),
                ));
            }
        }
        if let Some(i) = self.ki.centres.iter().position(|&x| x <= 0.0) {
            return Err(ConfigError::OutOfRange {
                path: format!("{path}.ki_centres[{i}]"),
                value: self.ki.centres[i],
                range: String::from("(0, inf)"),
                equation: "(4.39)",
            });
        }
        if let Some(i) = self
            .alpha
            .centres
            .iter()
            .position(|&x| !(x > 0.0 && x <= 2.0))
        {
            return Err(ConfigError::OutOfRange {
                path: format!("{path}.alpha_centres[{i}]"),
                value: self.alpha.centres[i],
                range: String::from("(0, 2]"),
                equation: "(4.18)",
            });
        }
        Ok(())
    }

    /// Reads a `[controller.fuzzy]` table over `self` (absent keys keep their
    /// value): `e_centres_um`, `e_widths_um`, `ki_centres`, `ki_widths`,
    /// `alpha_centres`, `alpha_widths` (5 numbers each), `ki_rule`,
    /// `alpha_rule` (5 set names each, the output set of rules PZ..PH).
    /// Does not validate (call [`FuzzyConfig::validate`]).
    pub fn read_table(mut self, t: &Params, path: &str) -> Result<Self, ConfigError> {
        for (k, v) in t {
            let p = format!("{path}.{k}");
            match k.as_str() {
                "e_centres_um" => self.input.centres = five_numbers(v, &p)?,
                "e_widths_um" => self.input.widths = five_numbers(v, &p)?,
                "ki_centres" => self.ki.centres = five_numbers(v, &p)?,
                "ki_widths" => self.ki.widths = five_numbers(v, &p)?,
                "alpha_centres" => self.alpha.centres = five_numbers(v, &p)?,
                "alpha_widths" => self.alpha.widths = five_numbers(v, &p)?,
                "ki_rule" => self.ki_rule = five_sets(v, &p)?,
                "alpha_rule" => self.alpha_rule = five_sets(v, &p)?,
                _ => {
                    return Err(ConfigError::UnknownKey {
                        path: p,
                        expected: String::from(
                            "e_centres_um, e_widths_um, ki_centres, ki_widths, alpha_centres, alpha_widths, ki_rule, alpha_rule",
                        ),
                    });
                }
            }
        }
        Ok(self)
    }
}

fn range_of(centres: &[f64; 5], rule: &[usize; 5]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for &s in rule {
        lo = lo.min(centres[s]);
        hi = hi.max(centres[s]);
    }
    (lo, hi)
}

fn check_sets(s: &Sets, path: &str, ck: &str, wk: &str) -> Result<(), ConfigError> {
    for i in 0..5 {
        if !s.centres[i].is_finite() {
            return Err(ConfigError::invalid(
                format!("{path}.{ck}[{i}]"),
                "not a finite number",
            ));
        }
        if !(s.widths[i].is_finite() && s.widths[i] > 0.0) {
            return Err(ConfigError::OutOfRange {
                path: format!("{path}.{wk}[{i}]"),
                value: s.widths[i],
                range: String::from("(0, inf)"),
                equation: "(4.54)",
            });
        }
        if i > 0 && s.centres[i] <= s.centres[i - 1] {
            return Err(ConfigError::invalid(
                format!("{path}.{ck}[{i}]"),
                format!(
                    "centres must increase PZ < PS < PM < PL < PH, got {} after {} (4.54)",
                    s.centres[i],
                    s.centres[i - 1]
                ),
            ));
        }
    }
    Ok(())
}

fn five_numbers(v: &Value, path: &str) -> Result<[f64; 5], ConfigError> {
    let Value::List(l) = v else {
        return Err(ConfigError::WrongType {
            path: path.into(),
            expected: "an array of 5 numbers",
        });
    };
    if l.len() != 5 {
        return Err(ConfigError::invalid(
            path,
            format!("needs 5 numbers (PZ, PS, PM, PL, PH), got {}", l.len()),
        ));
    }
    let mut out = [0.0; 5];
    for (i, x) in l.iter().enumerate() {
        out[i] = x.as_f64().ok_or_else(|| ConfigError::WrongType {
            path: format!("{path}[{i}]"),
            expected: "a number",
        })?;
    }
    Ok(out)
}

fn five_sets(v: &Value, path: &str) -> Result<[usize; 5], ConfigError> {
    let Value::List(l) = v else {
        return Err(ConfigError::WrongType {
            path: path.into(),
            expected: "an array of 5 set names",
        });
    };
    if l.len() != 5 {
        return Err(ConfigError::invalid(
            path,
            format!(
                "needs 5 set names, the outputs of the rules for |e| PZ, PS, PM, PL, PH; got {}",
                l.len()
            ),
        ));
    }
    let mut out = [0; 5];
    for (i, x) in l.iter().enumerate() {
        let name = match x {
            Value::Str(s) => s.as_str(),
            _ => {
                return Err(ConfigError::WrongType {
                    path: format!("{path}[{i}]"),
                    expected: "a set name (PZ, PS, PM, PL or PH)",
                });
            }
        };
        out[i] = SET_NAMES.iter().position(|n| *n == name).ok_or_else(|| {
            ConfigError::invalid(
                format!("{path}[{i}]"),
                format!("unknown set \"{name}\" (expected one of: PZ, PS, PM, PL, PH) (4.53)"),
            )
        })?;
    }
    Ok(out)
}

/// The inference: fuzzify |e_k| with the input sets, fire rule r with
/// strength MF_r(|e_k|), defuzzify each output by (4.55)–(4.56):
/// `y = Σ_r MF_r w_{r,y} c_{r,y} / Σ_r MF_r w_{r,y}`, where (c, w) is the
/// output set rule r selects (the centre of gravity of the scaled symmetric
/// triangles).
#[derive(Clone, Debug)]
pub struct FuzzyTuner {
    cfg: FuzzyConfig,
    /// Per rule: (w c, w) of the K_I set it selects.
    ki_wc: [(f64, f64); 5],
    /// Per rule: (w c, w) of the α set it selects.
    alpha_wc: [(f64, f64); 5],
}

impl FuzzyTuner {
    /// The tuner of a validated block.
    pub fn new(cfg: FuzzyConfig) -> Self {
        let pick = |s: &Sets, rule: &[usize; 5]| {
            let mut o = [(0.0, 0.0); 5];
            for r in 0..5 {
                let (c, w) = (s.centres[rule[r]], s.widths[rule[r]]);
                o[r] = (w * c, w);
            }
            o
        };
        Self {
            ki_wc: pick(&cfg.ki, &cfg.ki_rule),
            alpha_wc: pick(&cfg.alpha, &cfg.alpha_rule),
            cfg,
        }
    }

    /// The block it runs.
    pub fn config(&self) -> &FuzzyConfig {
        &self.cfg
    }

    /// (K_I, α) for an error e_k (its absolute value is the input).
    #[inline]
    pub fn infer(&self, e: f64) -> (f64, f64) {
        let c = &self.cfg.input.centres;
        // Clamp to [c_PZ, c_PH]: the outer sets act as shoulders.
        let x = e.abs().clamp(c[0], c[4]);
        let (mut kn, mut kd, mut an, mut ad) = (0.0, 0.0, 0.0, 0.0);
        let rules = c
            .iter()
            .zip(&self.cfg.input.widths)
            .zip(self.ki_wc.iter().zip(&self.alpha_wc));
        for ((&cr, &wr), (kwc, awc)) in rules {
            let mu = triangle(x, cr, wr);
            kn += mu * kwc.0;
            kd += mu * kwc.1;
            an += mu * awc.0;
            ad += mu * awc.1;
        }
        if kd > 0.0 && ad > 0.0 {
            (kn / kd, an / ad)
        } else {
            // Unreachable for a validated block (neighbours overlap); stay
            // finite anyway with the rule of the nearest set.
            let r = if x - c[0] < c[4] - x { 0 } else { 4 };
            (
                self.ki_wc[r].0 / self.ki_wc[r].1,
                self.alpha_wc[r].0 / self.alpha_wc[r].1,
            )
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// (4.54) peaks at 1 in the centre, is 0.5 half-way to the edge and 0 outside.
    #[test]
    fn triangle_shape() {
        assert_eq!(triangle(1.0, 1.0, 2.0), 1.0);
        assert_eq!(triangle(0.5, 1.0, 2.0), 0.5);
        assert_eq!(triangle(1.5, 1.0, 2.0), 0.5);
        assert_eq!(triangle(2.1, 1.0, 2.0), 0.0);
        assert_eq!(triangle(-0.1, 1.0, 2.0), 0.0);
    }

    /// At an input centre exactly one rule fires: the outputs are that rule's centres.
    #[test]
    fn centre_input_gives_rule_output() {
        let cfg = FuzzyConfig::around(1000.0, 1.0);
        cfg.validate("f").unwrap();
        let t = FuzzyTuner::new(cfg);
        let (ki, a) = t.infer(0.0);
        assert!((ki - 200.0).abs() < 1e-9, "small |e| → K_I PZ");
        assert!((a - 1.0).abs() < 1e-12, "small |e| → α PH (4.53)");
        let (ki, a) = t.infer(-7.0);
        assert!((ki - 1000.0).abs() < 1e-9, "large |e| → K_I PH");
        assert!((a - 0.8).abs() < 1e-12, "large |e| → α PZ (4.53)");
    }

    /// K_I rises and α falls monotonically with |e| under the default rules.
    #[test]
    fn default_schedule_monotone() {
        let t = FuzzyTuner::new(FuzzyConfig::around(1000.0, 1.0));
        let (mut k0, mut a0) = t.infer(0.0);
        for i in 1..=300 {
            let (k, a) = t.infer(i as f64 * 0.01);
            assert!(
                k >= k0 - 1e-9 && a <= a0 + 1e-12,
                "|e| = {}",
                i as f64 * 0.01
            );
            (k0, a0) = (k, a);
        }
    }

    /// Any α in (0, 2] gives a valid default block.
    #[test]
    fn default_block_valid_for_any_alpha() {
        for a in [1e-3, 0.05, 0.3, 0.95, 1.0, 2.0] {
            FuzzyConfig::around(1000.0, a).validate("f").unwrap();
        }
    }

    /// Non-overlapping input sets are refused with the key that leaves the gap.
    #[test]
    fn gap_refused() {
        let mut cfg = FuzzyConfig::around(1000.0, 1.0);
        cfg.input.widths[1] = 0.2;
        cfg.input.widths[0] = 0.2;
        let e = cfg.validate("controller.fuzzy").unwrap_err();
        assert_eq!(e.path(), "controller.fuzzy.e_widths_um[0]");
    }

    /// Rule columns are read by set name; an unknown name is refused.
    #[test]
    fn rules_read_by_name() {
        let mut t = Params::new();
        t.insert(
            "ki_rule".into(),
            Value::List(
                ["PH", "PL", "PM", "PS", "PZ"]
                    .iter()
                    .map(|s| Value::Str((*s).into()))
                    .collect(),
            ),
        );
        let cfg = FuzzyConfig::around(1000.0, 1.0)
            .read_table(&t, "controller.fuzzy")
            .unwrap();
        assert_eq!(cfg.ki_rule, [4, 3, 2, 1, 0]);
        t.insert(
            "alpha_rule".into(),
            Value::List(
                ["PH", "PL", "PM", "PS", "XX"]
                    .iter()
                    .map(|s| Value::Str((*s).into()))
                    .collect(),
            ),
        );
        let e = FuzzyConfig::around(1000.0, 1.0)
            .read_table(&t, "controller.fuzzy")
            .unwrap_err();
        assert_eq!(e.path(), "controller.fuzzy.alpha_rule[4]");
    }
}
