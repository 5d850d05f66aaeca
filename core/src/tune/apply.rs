//! A particle's values written into an experiment file.

use crate::control::LawInfo;
use crate::error::ConfigError;
use crate::experiment::ExperimentFile;
use crate::params::{ParamKind, Params, Value};

use super::space::{design_specs, is_design};
use super::{ParamRange, design, law_of};

fn is_int(info: &LawInfo, name: &str) -> bool {
    info.params
        .iter()
        .any(|p| p.name == name && matches!(p.kind, ParamKind::Int { .. }))
}

/// The searched values by name (integers rounded).
pub(super) fn values_table(info: &LawInfo, ranges: &[ParamRange], values: &[f64]) -> Params {
    ranges
        .iter()
        .zip(values)
        .map(|(r, &x)| {
            let v = if is_int(info, &r.name) {
                Value::Int(libm::round(x) as i64)
            } else {
                Value::Float(x)
            };
            (r.name.clone(), v)
        })
        .collect()
}

/// Writes the values into a controller table; design parameters become the
/// `poles` they give (sample time `ts`).
pub(super) fn write_values(
    table: &mut Params,
    info: &LawInfo,
    ranges: &[ParamRange],
    values: &[f64],
    ts: f64,
) -> Result<(), ConfigError> {
    let mut design_asked = false;
    let mut d = [0.0; 2];
    for (i, spec) in design_specs(info).iter().enumerate() {
        if let ParamKind::Real { default, .. } = spec.kind {
            d[i] = default;
        }
    }
    for (name, v) in values_table(info, ranges, values) {
        if is_design(info, &name) {
            design_asked = true;
            let x = v.as_f64().unwrap_or(f64::NAN);
            if name == "settling_s" {
                d[0] = x;
            } else {
                d[1] = x;
            }
        } else {
            table.insert(name, v);
        }
    }
    if design_asked {
        let mut r = crate::params::ParamReader::new(table, "controller", &[]);
        let model = crate::arx::ArxModel::read(&mut r)?;
        let poles = design::pseudo_mpc_poles(d[0], d[1], ts, model.n() + model.m())?;
        table.insert("poles".into(), design::poles_value(&poles));
    }
    Ok(())
}

/// The file with the controller's parameters named by `ranges` set to
/// `values` (integers rounded; the pseudo MPC's design parameters written as
/// the poles they give).
pub fn apply(
    file: &ExperimentFile,
    ranges: &[ParamRange],
    values: &[f64],
) -> Result<ExperimentFile, ConfigError> {
    let info = law_of(file)?;
    let mut out = file.clone();
    write_values(
        &mut out.controller,
        info,
        ranges,
        values,
        file.run.sample_time_s,
    )?;
    Ok(out)
}
