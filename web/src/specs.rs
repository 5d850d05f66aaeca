//! The specs of the experiment file's fixed tables, of the laws' signals and
//! of the run's figures, forwarded from core (`stage::fields::STAGE_FIELDS`,
//! `control::signals::law_signal_spec`, `metrics::METRIC_SPECS`, …):
//! the lab builds its stage and reference panels and draws each signal from
//! these, as it builds the controller panel from `laws()`; it guesses nothing
//! from a key's or a signal's name.

use piezolab_core::control::{self, signals};
use piezolab_core::params::FieldSpec;
use piezolab_core::stage::fields;
use piezolab_core::{experiment, reference};
use serde::Serialize;
use wasm_bindgen::prelude::*;

use crate::to_js;

/// The fixed tables' specs (see [`field_specs`]).
#[derive(Serialize)]
pub struct FieldSpecs {
    /// `[run]`.
    pub run: &'static [FieldSpec],
    /// `[stage]`.
    pub stage: &'static [FieldSpec],
    /// One `[[stage.disturbance]]`.
    pub disturbance: &'static [FieldSpec],
    /// `[reference]`, per kind: `[[kind, [spec…]], …]` in core's order.
    pub reference: &'static [(&'static str, &'static [FieldSpec])],
    /// One `[[reference.component]]` of a multisine.
    pub component: &'static [FieldSpec],
    /// Each hysteresis model's parameter table, in core's order.
    pub hysteresis: Vec<ModelTable>,
    /// `[stage.creep_model]`.
    pub creep: ModelTable,
    /// The Tune tab's swarm settings (core's `tune::pso::PSO_FIELDS`).
    pub pso: &'static [FieldSpec],
    /// The "Hit the stage" fields (core's `stage::HIT_FIELDS`).
    pub hit: &'static [FieldSpec],
    /// The open-loop sweep's fields (core's `stage::SWEEP_FIELDS`).
    pub sweep: &'static [FieldSpec],
    /// The most samples of one sweep (core's `stage::SWEEP_MAX_SAMPLES`).
    pub sweep_max_samples: usize,
}

/// One of the stage's model sub-tables: the model it belongs to (a
/// `stage.hysteresis` name, or `""` for creep), its `[stage]` key, its keys.
#[derive(Serialize)]
pub struct ModelTable {
    /// The `stage.hysteresis` name of the model, `""` for creep.
    pub kind: &'static str,
    /// The `[stage]` key of the table, e.g. `bouc_wen`.
    pub table: &'static str,
    /// The table's keys.
    pub fields: &'static [FieldSpec],
}

/// The specs of the fixed tables, as core declares them.
pub fn field_specs_native() -> FieldSpecs {
    FieldSpecs {
        run: experiment::RUN_FIELDS,
        stage: fields::STAGE_FIELDS,
        disturbance: fields::DISTURBANCE_FIELDS,
        reference: reference::REFERENCE_FIELDS,
        component: reference::COMPONENT_FIELDS,
        hysteresis: fields::HYSTERESIS_FIELDS
            .iter()
            .filter_map(|(k, fields)| {
                Some(ModelTable {
                    kind: k.name(),
                    table: k.table()?,
                    fields,
                })
            })
            .collect(),
        creep: ModelTable {
            kind: "",
            table: "creep_model",
            fields: fields::CREEP_FIELDS,
        },
        pso: piezolab_core::tune::pso::PSO_FIELDS,
        hit: piezolab_core::stage::HIT_FIELDS,
        sweep: piezolab_core::stage::SWEEP_FIELDS,
        sweep_max_samples: piezolab_core::stage::SWEEP_MAX_SAMPLES,
    }
}

/// Every law's signals with their specs, in the law's column order:
/// `[(kind, [spec…])]`. A signal core has no spec for (a new law's, not yet
/// declared; core's tests refuse that) gets a panel of its own, no unit.
pub fn signal_specs_native() -> Vec<(&'static str, Vec<signals::SignalSpec>)> {
    control::LAWS
        .iter()
        .map(|l| {
            let specs = l
                .signals
                .iter()
                .map(|&n| {
                    signals::law_signal_spec(l, n).unwrap_or(signals::SignalSpec {
                        name: n,
                        symbol: "",
                        unit: "",
                        equation: "",
                        doc: "",
                        plot: signals::Plot::Panel { group: n },
                    })
                })
                .collect();
            (l.kind, specs)
        })
        .collect()
}

/// The fixed tables' specs: `{run: [spec], stage: [spec], disturbance:
/// [spec], reference: [[kind, [spec]]], component: [spec], hysteresis:
/// [{kind, table, fields: [spec]}], creep: {kind, table, fields}}`, each spec a
/// controller parameter's (`name, symbol, kind, unit, equation, doc`) plus
/// `absent` (`default`, `derived` or `required`).
#[wasm_bindgen(js_name = fieldSpecs)]
pub fn field_specs() -> Result<JsValue, JsValue> {
    to_js(&field_specs_native())
}

/// Every law's signals: `{kind: [{name, symbol, unit, equation, doc, plot:
/// {type: "panel", group} | {type: "error-upper"} | {type: "error-lower"}}]}`.
#[wasm_bindgen(js_name = signalSpecs)]
pub fn signal_specs() -> Result<JsValue, JsValue> {
    let m: std::collections::BTreeMap<_, _> = signal_specs_native().into_iter().collect();
    to_js(&m)
}

/// The run's figures: `[{key, label, unit, equation, doc}]`, in the order
/// the lab's metrics table shows them (core's `metrics::METRIC_SPECS`).
#[wasm_bindgen(js_name = metricSpecs)]
pub fn metric_specs() -> Result<JsValue, JsValue> {
    to_js(&piezolab_core::metrics::METRIC_SPECS)
}

/// The figures of the Analysis tab's theorems: `{dsmc: [spec], ppf_dsmc:
/// [spec]}`, each `{key, label, unit, equation, doc}` (core's
/// `control::theorems::DSMC_BOUNDS_SPECS`, `PPF_BOUNDS_SPECS`).
#[wasm_bindgen(js_name = analysisSpecs)]
pub fn analysis_specs() -> Result<JsValue, JsValue> {
    use piezolab_core::control::theorems;
    #[derive(Serialize)]
    struct Specs {
        dsmc: &'static [piezolab_core::metrics::MetricSpec],
        ppf_dsmc: &'static [piezolab_core::metrics::MetricSpec],
    }
    to_js(&Specs {
        dsmc: theorems::DSMC_BOUNDS_SPECS,
        ppf_dsmc: theorems::PPF_BOUNDS_SPECS,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every law is listed with as many signal specs as it has signals, none
    /// of them the fallback.
    #[test]
    fn every_law_has_its_signal_specs() {
        let s = signal_specs_native();
        assert_eq!(s.len(), control::LAWS.len());
        for ((kind, specs), l) in s.iter().zip(control::LAWS) {
            assert_eq!(*kind, l.kind);
            assert_eq!(specs.len(), l.signals.len(), "{kind}");
            assert!(specs.iter().all(|x| !x.doc.is_empty()), "{kind}");
        }
    }

    /// Each law's `s` crosses with that law's own equation.
    #[test]
    fn each_law_sends_its_own_sliding_variable() {
        let s = signal_specs_native();
        let eq = |kind: &str| {
            let (_, specs) = s.iter().find(|(k, _)| *k == kind).expect("law");
            specs.iter().find(|x| x.name == "s").expect("s").equation
        };
        assert_eq!(eq("dsmc"), "(3.1)");
        assert_eq!(eq("dismc"), "(3.23)");
        assert_eq!(eq("ppf-dsmc"), "(3.63)");
        assert_eq!(eq("dfismc"), "(4.45)");
    }

    /// Every hysteresis model but the linear one crosses with its table.
    #[test]
    fn model_tables_cross() {
        let f = field_specs_native();
        let kinds: Vec<_> = f.hysteresis.iter().map(|t| (t.kind, t.table)).collect();
        assert_eq!(
            kinds,
            [
                ("prandtl-ishlinskii", "prandtl_ishlinskii"),
                ("bouc-wen", "bouc_wen"),
                ("preisach", "preisach"),
                ("maxwell-slip", "maxwell_slip")
            ]
        );
        assert!(f.hysteresis.iter().all(|t| !t.fields.is_empty()));
        assert_eq!(f.creep.fields.len(), 4);
    }

    /// The Tune, hit and sweep fields reach the lab with core's names.
    #[test]
    fn tool_fields_cross() {
        let f = field_specs_native();
        let names = |x: &[FieldSpec]| x.iter().map(|s| s.spec.name).collect::<Vec<_>>();
        assert_eq!(
            names(f.pso),
            ["population", "iterations", "objective", "seed"]
        );
        assert_eq!(names(f.hit), ["amplitude_um", "duration_s"]);
        assert_eq!(names(f.sweep), ["peak_v", "frequency_hz", "cycles"]);
        assert_eq!(f.sweep_max_samples, 2_000_000);
    }

    /// The chirp's rate fields reach the lab with their rate units.
    #[test]
    fn chirp_units_cross() {
        let f = field_specs_native();
        let (_, chirp) = f
            .reference
            .iter()
            .find(|(k, _)| *k == "chirp")
            .expect("chirp");
        let units: Vec<_> = chirp.iter().map(|s| (s.spec.name, s.spec.unit)).collect();
        assert!(units.contains(&("amplitude_rate_um_per_s", "µm/s")));
        assert!(units.contains(&("frequency_rate_hz_per_s", "Hz/s")));
    }
}
