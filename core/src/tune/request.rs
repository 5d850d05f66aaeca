//! What to tune and how: the checked [`TuneSpec`], and the [`TuneRequest`]
//! a host sends.

use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::experiment::ExperimentFile;

use super::{
    Objective, ParamRange, PsoConfig, check_ranges, default_ranges, law_of, param_spec, range_for,
};

/// What to tune and how.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TuneSpec {
    /// The parameters searched and their ranges (see [`default_ranges`]).
    pub ranges: Vec<ParamRange>,
    /// The swarm's settings.
    pub pso: PsoConfig,
    /// The cost.
    pub objective: Objective,
    /// Start particle 0 at the file's own values (clamped into the ranges),
    /// so the result is never worse than the file; off by default (the
    /// thesis draws every particle at random).
    pub start_from_file: bool,
}

impl TuneSpec {
    /// The defaults for the file's controller: its [`default_ranges`], the
    /// thesis's swarm (5 particles, 15 iterations), ITAE.
    pub fn defaults(file: &ExperimentFile) -> Result<Self, ConfigError> {
        Ok(Self {
            ranges: default_ranges(law_of(file)?)?,
            pso: PsoConfig::default(),
            objective: Objective::Itae,
            start_from_file: false,
        })
    }
}

/// One searched range as a host sends it: `lo..hi` for the parameter `name`
/// (an end on an open end of the parameter's range is made open, see
/// [`range_for`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeRequest {
    /// The controller key.
    pub name: String,
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

impl RangeRequest {
    /// Parses `NAME=LO:HI` (what `hw-bridge tune --param` takes); refused
    /// under `path` in the one wording every host shows.
    pub fn parse(s: &str, path: &str) -> Result<Self, ConfigError> {
        let bad = || {
            ConfigError::invalid(
                path,
                format!("\"{s}\": expected NAME=LO:HI such as kp=0:0.5"),
            )
        };
        let (name, range) = s.split_once('=').ok_or_else(bad)?;
        let (lo, hi) = range.split_once(':').ok_or_else(bad)?;
        Ok(Self {
            name: name.trim().into(),
            lo: lo.trim().parse().map_err(|_| bad())?,
            hi: hi.trim().parse().map_err(|_| bad())?,
        })
    }
}

/// A tuning request as the lab or the bridge sends it (JSON): every field
/// optional, the thesis's defaults otherwise (5 particles, 15 iterations,
/// ITAE, the law's [`default_ranges`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuneRequest {
    /// Particles.
    pub population: Option<usize>,
    /// Iterations.
    pub iterations: Option<usize>,
    /// The cost.
    pub objective: Option<Objective>,
    /// Seed of the swarm.
    pub seed: Option<u64>,
    /// c1 of (4.30).
    pub c1: Option<f64>,
    /// c2 of (4.30).
    pub c2: Option<f64>,
    /// The searched ranges; empty: the law's defaults.
    pub params: Vec<RangeRequest>,
    /// Start one particle at the file's values.
    pub start_from_file: bool,
}

impl TuneRequest {
    /// The checked [`TuneSpec`] for `file`'s controller.
    pub fn spec(&self, file: &ExperimentFile) -> Result<TuneSpec, ConfigError> {
        let info = law_of(file)?;
        let ranges = if self.params.is_empty() {
            default_ranges(info)?
        } else {
            self.params
                .iter()
                .map(|r| range_for(param_spec(info, &r.name)?, r.lo, r.hi))
                .collect::<Result<Vec<_>, _>>()?
        };
        check_ranges(info, &ranges)?;
        let d = PsoConfig::default();
        let pso = PsoConfig {
            population: self.population.unwrap_or(d.population),
            iterations: self.iterations.unwrap_or(d.iterations),
            c1: self.c1.unwrap_or(d.c1),
            c2: self.c2.unwrap_or(d.c2),
            seed: self.seed.unwrap_or(d.seed),
            v_max_fraction: d.v_max_fraction,
        };
        pso.validate()?;
        Ok(TuneSpec {
            ranges,
            pso,
            objective: self.objective.unwrap_or_default(),
            start_from_file: self.start_from_file,
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::tune::tests::pid_file;

    /// A JSON request with one range and a population gives the checked spec; an
    /// unknown field is refused.
    #[cfg(feature = "text")]
    #[test]
    fn request_from_json() {
        let f = pid_file();
        let r: TuneRequest = serde_json::from_str(
            r#"{"population": 7, "objective": "rmste", "params": [{"name": "kp", "lo": 0, "hi": 0.3}]}"#,
        )
        .unwrap();
        let s = r.spec(&f).unwrap();
        assert_eq!(s.pso.population, 7);
        assert_eq!(s.pso.iterations, 15);
        assert_eq!(s.objective, Objective::Rmste);
        assert_eq!(s.ranges.len(), 1);
        assert_eq!(s.ranges[0].display(), "[0, 0.3]");
        assert!(serde_json::from_str::<TuneRequest>(r#"{"populaton": 7}"#).is_err());
    }

    /// `NAME=LO:HI` parses into a range request; anything else is refused
    /// with the example, under the caller's key. An unknown objective names
    /// every known one, under the caller's key too.
    #[test]
    fn range_and_objective_text() {
        use crate::tune::Objective;
        use alloc::string::ToString;
        let r = RangeRequest::parse(" kp = 0 : 0.5", "--param").unwrap();
        assert_eq!((r.name.as_str(), r.lo, r.hi), ("kp", 0.0, 0.5));
        for bad in ["kp", "kp=1", "kp=a:1", "=:"] {
            let e = RangeRequest::parse(bad, "--param").unwrap_err();
            assert_eq!(e.path(), "--param");
            assert!(e.to_string().contains("NAME=LO:HI"), "{e}");
        }
        assert_eq!(Objective::parse("rmste").unwrap(), Objective::Rmste);
        let e = Objective::parse_at("iae", "--objective").unwrap_err();
        assert_eq!(
            e.to_string(),
            "--objective: unknown objective \"iae\" (expected one of: itae, rmste, maxte)"
        );
        for o in Objective::ALL {
            assert_eq!(Objective::parse(o.name()).unwrap(), o);
        }
    }
}
