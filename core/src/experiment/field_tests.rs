//! The fixed tables' specs and what the checks built on them refuse: each
//! refusal names its key, the spec's range and equation; absent keys mean
//! what the specs say; the rules between keys the docs state hold. (That
//! each list names its type's fields is checked at build time,
//! `params::keys_are_fields`.)
#![allow(clippy::unwrap_used)]

use alloc::string::{String, ToString};
use alloc::vec::Vec;

use crate::control::signals::{Plot, law_signal_spec, signal_spec};
use crate::error::ConfigError;
use crate::experiment::RUN_FIELDS;
use crate::params::{Absent, FieldSpec, ParamKind, ParamSpec, in_range};
use crate::reference::ReferenceConfig;
use crate::reference::{COMPONENT_FIELDS, REFERENCE_FIELDS, reference_fields};
use crate::stage::StageConfig;
use crate::stage::fields::{CREEP_FIELDS, DISTURBANCE_FIELDS, HYSTERESIS_FIELDS, STAGE_FIELDS};
use crate::stage::sim::HYSTERESIS_V_MAX as V_MAX;
use serde_json::{Map, Value as J, json};

/// A value of the spec's kind: the default, or for `Other` a sample the
/// table accepts.
fn sample(s: &ParamSpec, other: &J) -> J {
    match s.kind {
        ParamKind::Real { default, .. } => json!(default),
        ParamKind::Int { default, .. } => json!(default),
        ParamKind::Bool { default } => json!(default),
        ParamKind::Choice { default, .. } => json!(default),
        ParamKind::Other => other[s.name].clone(),
    }
}

fn full_stage() -> StageConfig {
    StageConfig {
        u_min_v: Some(0.0),
        u_max_v: Some(60.0),
        hysteresis: Some(crate::stage::HysteresisKind::BoucWen),
        creep: Some(true),
        noise_um: Some(0.001),
        disturbance: serde_json::from_value(json!([{"kind": "step", "amplitude_um": 1.0}]))
            .unwrap(),
        model: Some(Default::default()),
        prandtl_ishlinskii: Some(Default::default()),
        bouc_wen: Some(Default::default()),
        preisach: Some(Default::default()),
        maxwell_slip: Some(Default::default()),
        creep_model: Some(Default::default()),
        ..StageConfig::default()
    }
}

/// Every spec's default (the lab's first value) is accepted by the table.
#[test]
fn stage_spec_defaults_are_accepted() {
    let full = serde_json::to_value(full_stage()).unwrap();
    let mut o = Map::new();
    for f in STAGE_FIELDS {
        o.insert(f.spec.name.into(), sample(&f.spec, &full));
    }
    let s: StageConfig = serde_json::from_value(J::Object(o)).unwrap();
    s.validate().unwrap();
}

/// The choices' options are the enums' names (`Preset::NAMES`, …, held
/// to serde's by `names_are_the_file_keys`); an absent `preset` is the
/// spec's default.
#[test]
fn stage_choice_default_is_the_types() {
    let ParamKind::Choice { default, options } = STAGE_FIELDS[0].spec.kind else {
        panic!("preset is a choice")
    };
    assert_eq!((STAGE_FIELDS[0].spec.name, options.len()), ("preset", 2));
    assert_eq!(StageConfig::default().preset.name(), default);
}

/// An absent disturbance key: its required ones refused, the others at
/// their spec's default.
#[test]
fn disturbance_absent_keys() {
    check_absent(
        DISTURBANCE_FIELDS,
        json!({"kind": "impulse", "amplitude_um": 0.0}),
        |v| {
            serde_json::from_value::<crate::stage::DisturbanceConfig>(v)
                .map(|d| serde_json::to_value(d).unwrap())
                .map_err(|e| e.to_string())
        },
    );
}

/// For each key: absent, a required key is refused, any other takes its
/// spec's default (`Default`) or is left out (`Derived`).
fn check_absent(fields: &[FieldSpec], full: J, parse: impl Fn(J) -> Result<J, String>) {
    let mut all = full.as_object().unwrap().clone();
    for f in fields {
        if !all.contains_key(f.spec.name) {
            all.insert(f.spec.name.into(), sample(&f.spec, &full));
        }
    }
    for f in fields {
        let mut o = all.clone();
        o.remove(f.spec.name);
        let r = parse(J::Object(o));
        match f.absent {
            Absent::Required => assert!(r.is_err(), "{} absent must be refused", f.spec.name),
            Absent::Default => {
                let v = r.unwrap();
                let want = sample(&f.spec, &J::Null);
                assert_eq!(v[f.spec.name], want, "default of {}", f.spec.name);
            }
            Absent::Derived => {
                r.unwrap();
            }
        }
    }
}

fn other_samples(kind: &str) -> J {
    match kind {
        "multisine" => json!({"component": [{"amplitude_um": 1.0, "frequency_hz": 2.0}]}),
        "samples" => json!({"values_um": [1.0, 2.0], "file": "y.csv"}),
        _ => json!({}),
    }
}

/// Every reference kind has specs (their keys are its fields at build
/// time), each required key refused when absent and each default the one
/// the type applies.
#[test]
fn reference_specs_match_every_kind() {
    let kinds: Vec<_> = REFERENCE_FIELDS.iter().map(|(k, _)| *k).collect();
    assert_eq!(
        kinds,
        [
            "step",
            "sine",
            "multisine",
            "chirp",
            "sawtooth",
            "triangle",
            "samples"
        ]
    );
    for (kind, fields) in REFERENCE_FIELDS {
        let other = other_samples(kind);
        let mut o = Map::new();
        o.insert("kind".into(), json!(kind));
        for f in *fields {
            o.insert(f.spec.name.into(), sample(&f.spec, &other));
        }
        let r: ReferenceConfig = serde_json::from_value(J::Object(o.clone())).unwrap();
        assert_eq!(r.kind(), *kind);
        check_absent(fields, J::Object(o), |v| {
            serde_json::from_value::<ReferenceConfig>(v)
                .map(|r| serde_json::to_value(r).unwrap())
                .map_err(|e| e.to_string())
        });
    }
    assert!(reference_fields("chirp").is_some());
    assert!(reference_fields("chirps").is_none());
}

/// An absent key of a multisine component: its required ones refused,
/// the phase at its spec's default.
#[test]
fn component_absent_keys() {
    let full = json!({"amplitude_um": 1.0, "frequency_hz": 2.0, "phase_rad": 0.5});
    check_absent(COMPONENT_FIELDS, full, |v| {
        serde_json::from_value::<crate::reference::SineComponent>(v)
            .map(|r| serde_json::to_value(r).unwrap())
            .map_err(|e| e.to_string())
    });
}

/// `[stage]`'s and a disturbance's refusals name the key and the spec's
/// range; a key of any finite value, and a disturbance's width of inf,
/// are "not a finite number".
#[test]
fn stage_refusals_name_key_and_range() {
    let msg = |s: StageConfig| s.validate().unwrap_err().to_string();
    let stage = |v: J| serde_json::from_value::<StageConfig>(v).unwrap();
    assert_eq!(
        msg(stage(json!({"noise_um": -1.0}))),
        "stage.noise_um = -1: out of range, allowed [0, inf)"
    );
    let s = StageConfig {
        u_max_v: Some(f64::INFINITY),
        ..StageConfig::default()
    };
    assert_eq!(msg(s), "stage.u_max_v: not a finite number");
    let with = |d: J| {
        let mut d0 = json!({"kind": "impulse", "amplitude_um": 1.0});
        d0.as_object_mut()
            .unwrap()
            .extend(d.as_object().unwrap().clone());
        stage(json!({ "disturbance": [{"kind": "step", "amplitude_um": 1.0}, d0] }))
    };
    assert_eq!(
        msg(with(json!({"duration_s": -0.5}))),
        "stage.disturbance[1].duration_s = -0.5: out of range, allowed [0, inf)"
    );
    let mut s = with(json!({}));
    s.disturbance[1].duration_s = f64::INFINITY;
    assert_eq!(
        msg(s),
        "stage.disturbance[1].duration_s: not a finite number"
    );
    let mut s = with(json!({}));
    s.disturbance[1].at_s = f64::NAN;
    assert_eq!(msg(s), "stage.disturbance[1].at_s: not a finite number");
    assert!(
        with(json!({"at_s": -1e6, "frequency_hz": -1e6, "duration_s": 0.0}))
            .validate()
            .is_ok()
    );
}

/// `[reference]`'s refusals name the key and the spec's range; a key of
/// any finite value, and a step time or a sine's frequency of inf, are
/// "not a finite number".
#[test]
fn reference_refusals_name_key_and_range() {
    let msg = |v: J| {
        let r: ReferenceConfig = serde_json::from_value(v).unwrap();
        r.validate().unwrap_err().to_string()
    };
    let step = |at: f64| ReferenceConfig::Step {
        from_um: 0.0,
        to_um: 1.0,
        at_s: at,
    };
    assert_eq!(
        msg(json!({"kind": "step", "to_um": 1.0, "at_s": -1.0})),
        "reference.at_s = -1: out of range, allowed [0, inf)"
    );
    let e = step(f64::INFINITY).validate().unwrap_err().to_string();
    assert_eq!(e, "reference.at_s: not a finite number");
    assert_eq!(
        msg(json!({"kind": "sine", "amplitude_um": 1.0, "frequency_hz": -1.0})),
        "reference.frequency_hz = -1: out of range, allowed [0, inf)"
    );
    assert_eq!(
        msg(json!({"kind": "sawtooth", "low_um": 0.0, "high_um": 1.0, "frequency_hz": 0.0})),
        "reference.frequency_hz = 0: out of range, allowed (0, inf)"
    );
    let tri = ReferenceConfig::Triangle {
        low_um: 0.0,
        high_um: 1.0,
        frequency_hz: f64::INFINITY,
    };
    assert_eq!(
        tri.validate().unwrap_err().to_string(),
        "reference.frequency_hz = inf: out of range, allowed (0, inf)"
    );
    let mut m: ReferenceConfig = serde_json::from_value(json!({"kind": "multisine",
        "component": [{"amplitude_um": 1.0, "frequency_hz": 2.0}, {"amplitude_um": 1.0, "frequency_hz": 2.0}]}))
    .unwrap();
    if let ReferenceConfig::Multisine { component, .. } = &mut m {
        component[1].phase_rad = f64::NAN;
    }
    assert_eq!(
        m.validate().unwrap_err().to_string(),
        "reference.component[1].phase_rad: not a finite number"
    );
    let chirp = json!({"kind": "chirp", "amplitude_um": -1e6, "frequency_hz": -1e6,
        "frequency_rate_hz_per_s": -1e6, "amplitude_rate_um_per_s": 1e6});
    let r: ReferenceConfig = serde_json::from_value(chirp).unwrap();
    assert!(r.validate().is_ok());
}

/// `[run]`'s refusals: each key's range as its spec states it, at the
/// key's path, and the rules between keys that the docs state (at most
/// MAX_SAMPLES samples, the steady state below the duration).
#[test]
fn run_refusals_name_key_and_range() {
    use crate::experiment::{Experiment, ExperimentFile, MAX_SAMPLES};
    let new = |run: J| {
        let f = ExperimentFile {
            run: serde_json::from_value(run).unwrap(),
            ..ExperimentFile::default()
        };
        Experiment::new(f).map(|_| ())
    };
    let msg = |run: J| new(run).unwrap_err().to_string();
    assert_eq!(
        msg(json!({"duration_s": 0.0})),
        "run.duration_s = 0: out of range, allowed (0, inf)"
    );
    assert_eq!(
        msg(json!({"sample_time_s": 1.5})),
        "run.sample_time_s = 1.5: out of range, allowed [1e-6, 1]"
    );
    assert!(
        new(json!({"sample_time_s": 1e-6, "duration_s": 1e-3, "steady_state_from_s": 0.0})).is_ok()
    );
    assert_eq!(
        msg(json!({"steady_state_from_s": -0.5})),
        "run.steady_state_from_s = -0.5: out of range, allowed [0, 2) (run.duration_s) (2.95)"
    );
    let path = |r: Result<(), ConfigError>| r.unwrap_err().path().to_string();
    let max = MAX_SAMPLES as f64;
    assert!(new(json!({"sample_time_s": 1.0, "duration_s": max})).is_ok());
    let e = new(json!({"sample_time_s": 1.0, "duration_s": max + 1.0}));
    assert_eq!(path(e), "run.duration_s");
    let e = new(json!({"duration_s": 1.0, "steady_state_from_s": 1.0}));
    assert_eq!(path(e), "run.steady_state_from_s");
    assert!(new(json!({"duration_s": 1.0, "steady_state_from_s": 0.999})).is_ok());
    let doc = |n: &str| {
        RUN_FIELDS
            .iter()
            .find(|f| f.spec.name == n)
            .unwrap()
            .spec
            .doc
    };
    assert!(doc("duration_s").contains("72,000,000"));
    assert_eq!(MAX_SAMPLES, 72_000_000);
    assert!(doc("steady_state_from_s").contains("below duration_s"));
}

use crate::stage::HysteresisKind;
use crate::stage::hysteresis::Hysteresis;

/// A `[stage]` that uses the table `table` (its model chosen, creep on).
fn stage_using(table: &str, v: J) -> J {
    let mut s = json!({ table: v, "creep": true });
    if let Some(h) = HysteresisKind::ALL
        .iter()
        .find(|h| h.table() == Some(table))
    {
        s["hysteresis"] = json!(h.name());
    }
    s
}

fn experiment_with(stage: J) -> Result<(), ConfigError> {
    let f = crate::experiment::ExperimentFile {
        stage: serde_json::from_value(stage).unwrap(),
        ..crate::experiment::ExperimentFile::default()
    };
    crate::experiment::Experiment::new(f).map(|_| ())
}

/// Every hysteresis model but the linear one has a table of specs, in
/// `HysteresisKind::ALL`'s order (each table's keys are its type's fields,
/// at build time).
#[test]
fn every_model_has_its_specs() {
    let kinds: Vec<_> = HYSTERESIS_FIELDS.iter().map(|(k, _)| *k).collect();
    let want: Vec<_> = HysteresisKind::ALL
        .into_iter()
        .filter(|k| k.table().is_some())
        .collect();
    assert_eq!(kinds, want);
}

/// A derived real's default is the value the model takes when the key is
/// absent, on the default range: the model built with it is the same,
/// bit for bit (a default outside the key's range says that no value
/// gives the absent key's model).
#[test]
fn model_derived_defaults_are_the_models() {
    for (kind, fields) in HYSTERESIS_FIELDS {
        let table = kind.table().unwrap();
        let model = |v: J| {
            let s: StageConfig = serde_json::from_value(json!({ table: v })).unwrap();
            alloc::format!("{:?}", Hysteresis::new(*kind, &s, V_MAX).unwrap())
        };
        let absent = model(json!({}));
        for f in *fields {
            let ParamKind::Real { default, min, max } = f.spec.kind else {
                continue;
            };
            if f.absent != Absent::Derived || !in_range(default, min, max) {
                continue;
            }
            let given = model(json!({ f.spec.name: default }));
            assert_eq!(given, absent, "{table}.{}", f.spec.name);
        }
    }
}

/// A model table's refusals, through `Experiment::new`: the key's path
/// and its spec's range and equation (a count as `[min, max]`), and the
/// rules between keys that the docs state.
#[test]
fn model_refusals_name_key_and_range() {
    let msg = |table: &str, v: J| {
        experiment_with(stage_using(table, v))
            .unwrap_err()
            .to_string()
    };
    let cases = [
        (
            "bouc_wen",
            json!({"alpha": 1.0}),
            "stage.bouc_wen.alpha = 1: out of range, allowed (0, 1) (1.8)",
        ),
        (
            "bouc_wen",
            json!({"beta": 0.0}),
            "stage.bouc_wen.beta = 0: out of range, allowed (0, inf): β ≤ 0 lets z escape its bound (1.8)",
        ),
        (
            "bouc_wen",
            json!({"n": 11.0}),
            "stage.bouc_wen.n = 11: out of range, allowed [1, 10] (1.8)",
        ),
        (
            "preisach",
            json!({"grid": 1}),
            "stage.preisach.grid = 1: out of range, allowed [2, 100] (1.1)",
        ),
        (
            "preisach",
            json!({"width_v": 0.0}),
            "stage.preisach.width_v = 0: out of range, allowed (0, inf) (1.1)",
        ),
        (
            "maxwell_slip",
            json!({"elements": 257}),
            "stage.maxwell_slip.elements = 257: out of range, allowed [1, 256] (1.7)",
        ),
        (
            "maxwell_slip",
            json!({"loop_width": 1.0}),
            "stage.maxwell_slip.loop_width = 1: out of range, allowed [0, 1)",
        ),
        (
            "prandtl_ishlinskii",
            json!({"operators": 0}),
            "stage.prandtl_ishlinskii.operators = 0: out of range, allowed [1, 256] (1.5)",
        ),
        (
            "prandtl_ishlinskii",
            json!({"linear_gain": -1.0}),
            "stage.prandtl_ishlinskii.linear_gain = -1: out of range, allowed (0, inf) (1.4)",
        ),
        (
            "prandtl_ishlinskii",
            json!({"density_scale_v": 0.0}),
            "stage.prandtl_ishlinskii.density_scale_v = 0: out of range, allowed (0, inf) (1.4)",
        ),
        (
            "creep_model",
            json!({"rate_per_decade": 0.2}),
            "stage.creep_model.rate_per_decade = 0.2: out of range, allowed [0, 0.1]",
        ),
        (
            "creep_model",
            json!({"tau_min_s": 0.001}),
            "stage.creep_model.tau_min_s = 0.001: out of range, allowed [0.002, 1000]",
        ),
        (
            "creep_model",
            json!({"tau_min_s": 10.0, "tau_max_s": 10.0}),
            "stage.creep_model.tau_max_s = 10: out of range, allowed (tau_min_s = 10, 1e7]",
        ),
        (
            "creep_model",
            json!({"elements_per_decade": 9}),
            "stage.creep_model.elements_per_decade = 9: out of range, allowed 1..=8",
        ),
    ];
    for (table, v, want) in cases {
        assert_eq!(msg(table, v.clone()), want, "{table}: {v}");
    }
    // The bounds themselves: a closed one is accepted.
    assert!(experiment_with(stage_using("bouc_wen", json!({"n": 10.0}))).is_ok());
    assert!(experiment_with(stage_using("preisach", json!({"grid": 100}))).is_ok());
    assert!(experiment_with(stage_using("creep_model", json!({"rate_per_decade": 0.0}))).is_ok());
    // The rules between keys that the docs state.
    let at = |table: &str, v: J| {
        experiment_with(stage_using(table, v)).map_err(|e| e.path().to_string())
    };
    assert_eq!(
        at("bouc_wen", json!({"gamma": -0.095})),
        Err("stage.bouc_wen.gamma".into())
    );
    assert_eq!(
        at("prandtl_ishlinskii", json!({"r_max_v": 400.0})),
        Err("stage.prandtl_ishlinskii.r_max_v".into())
    );
}

/// The chirp's rates carry their own units (the lab once showed "s").
#[test]
fn chirp_rates_have_rate_units() {
    let f = reference_fields("chirp").unwrap();
    let unit = |n: &str| f.iter().find(|f| f.spec.name == n).unwrap().spec.unit;
    assert_eq!(unit("amplitude_rate_um_per_s"), "µm/s");
    assert_eq!(unit("frequency_rate_hz_per_s"), "Hz/s");
    assert_eq!(unit("frequency_hz"), "Hz");
}

/// Every signal of every law has a spec; the zone bounds are drawn on the
/// error panel, nothing else is.
#[test]
fn every_law_signal_has_a_spec() {
    for l in crate::control::LAWS {
        for n in l.signals {
            let s = law_signal_spec(l, n).unwrap_or_else(|| panic!("{}: signal {n}", l.kind));
            assert_eq!(s.name, *n);
            let on_e = matches!(s.plot, Plot::ErrorUpper | Plot::ErrorLower);
            assert_eq!(on_e, n.starts_with("zone_"), "{n}");
            assert!(!s.doc.is_empty(), "{}: {n}", l.kind);
        }
        // A law's own spec is of a signal it has, and not a shared name.
        for s in l.signal_specs {
            assert!(l.signals.contains(&s.name), "{}: {}", l.kind, s.name);
            assert_eq!(signal_spec(s.name), None, "{}: {}", l.kind, s.name);
        }
    }
    assert_eq!(
        signal_spec("r_12").unwrap().plot,
        Plot::Panel { group: "r" }
    );
    assert_eq!(signal_spec("r_").map(|s| s.name), None);
    assert_eq!(signal_spec("nonsense"), None);
}

/// Each sliding-mode law's `s` is its own sliding variable, with the
/// thesis's equation: (3.1), (3.23), (3.63), (4.45); no shared `s`.
#[test]
fn each_sliding_variable_has_its_equation() {
    assert_eq!(signal_spec("s"), None);
    let s_of = |kind: &str| {
        let l = crate::control::law(kind).unwrap();
        law_signal_spec(l, "s").unwrap()
    };
    let want = [
        ("dsmc", "(3.1)", "µm"),
        ("dismc", "(3.23)", "µm"),
        ("ppf-dsmc", "(3.63)", ""),
        ("dfismc", "(4.45)", "µm"),
    ];
    for (kind, eq, unit) in want {
        let s = s_of(kind);
        assert_eq!((s.equation, s.unit, s.symbol), (eq, unit, "S_k"), "{kind}");
    }
    let with_s: Vec<_> = crate::control::LAWS
        .iter()
        .filter(|l| l.signals.contains(&"s"))
        .map(|l| l.kind)
        .collect();
    assert_eq!(with_s, want.map(|w| w.0));
}

/// Every integer a spec states is one a JS number holds exactly: the lab
/// reads the specs through serde-wasm-bindgen, which refuses wider ones
/// (a seed range up to i64::MAX once kept the lab from loading).
#[test]
fn spec_integers_fit_a_js_number() {
    const JS_MAX: i64 = (1 << 53) - 1;
    let tables = STAGE_FIELDS
        .iter()
        .chain(RUN_FIELDS)
        .chain(CREEP_FIELDS)
        .chain(HYSTERESIS_FIELDS.iter().flat_map(|(_, f)| f.iter()))
        .chain(DISTURBANCE_FIELDS)
        .chain(COMPONENT_FIELDS)
        .chain(REFERENCE_FIELDS.iter().flat_map(|(_, f)| f.iter()))
        .map(|f| f.spec);
    let laws = crate::control::LAWS
        .iter()
        .flat_map(|l| l.params.iter().copied());
    for s in tables.chain(laws) {
        if let ParamKind::Int { default, min, max } = s.kind {
            for x in [default, min, max] {
                assert!(x.abs() <= JS_MAX, "{} = {x}", s.name);
            }
        }
    }
}

/// A spec crosses to the lab as one flat object: the ParamSpec's keys and `absent`.
#[test]
fn field_spec_serialises_flat() {
    let v = serde_json::to_value(STAGE_FIELDS[3]).unwrap();
    assert_eq!(v["name"], "noise_um");
    assert_eq!(v["unit"], "µm RMS");
    assert_eq!(v["absent"], "derived");
    assert_eq!(v["kind"]["type"], "real");
    let z = serde_json::to_value(signal_spec("zone_upper").unwrap()).unwrap();
    assert_eq!(z["plot"]["type"], "error-upper");
}

/// Every bound a fixed table's spec states is applied: a value past it (or
/// at an open one) is refused by `Experiment::new` at the key's path, in
/// every table (a key whose check was forgotten fails here).
#[test]
fn every_stated_bound_is_refused_at_its_path() {
    use crate::experiment::{Experiment, ExperimentFile};
    use crate::params::Bound;
    // Each table as a file, with its required keys, and the key's path.
    let mut tables: Vec<(String, String, &[FieldSpec])> = alloc::vec![
        ("[run]\n".into(), "run.".into(), RUN_FIELDS),
        ("[stage]\n".into(), "stage.".into(), STAGE_FIELDS),
        (
            "[[stage.disturbance]]\nkind = \"sine\"\namplitude_um = 1.0\n".into(),
            "stage.disturbance[0].".into(),
            DISTURBANCE_FIELDS,
        ),
        (
            "[reference]\nkind = \"multisine\"\n[[reference.component]]\namplitude_um = 1.0\nfrequency_hz = 2.0\n".into(),
            "reference.component[0].".into(),
            COMPONENT_FIELDS,
        ),
        (
            "[stage]\ncreep = true\n[stage.creep_model]\n".into(),
            "stage.creep_model.".into(),
            CREEP_FIELDS,
        ),
    ];
    for (kind, fields) in REFERENCE_FIELDS {
        let mut head = alloc::format!("[reference]\nkind = \"{kind}\"\n");
        for f in *fields {
            if let (Absent::Required, ParamKind::Real { default, .. }) = (f.absent, f.spec.kind) {
                head += &alloc::format!("{} = {default:?}\n", f.spec.name);
            }
        }
        tables.push((head, "reference.".into(), fields));
    }
    for (h, fields) in HYSTERESIS_FIELDS {
        let t = h.table().unwrap();
        let head = alloc::format!("[stage]\nhysteresis = \"{}\"\n[stage.{t}]\n", h.name());
        tables.push((head, alloc::format!("stage.{t}."), fields));
    }
    let mut checked = 0;
    for (head, prefix, fields) in &tables {
        for f in fields.iter() {
            let past: Vec<String> = match f.spec.kind {
                ParamKind::Real { min, max, .. } => [(min, -1.0), (max, 1.0)]
                    .into_iter()
                    .flat_map(|(b, step)| match b {
                        Bound::None => Vec::new(),
                        Bound::Closed(x) => alloc::vec![alloc::format!("{:?}", x + step)],
                        Bound::Open(x) => {
                            alloc::vec![alloc::format!("{x:?}"), alloc::format!("{:?}", x + step)]
                        }
                    })
                    .collect(),
                // Below 0, an unsigned key is refused by its parse.
                ParamKind::Int { min, max, .. } if min > 0 => {
                    alloc::vec![(min - 1).to_string(), (max + 1).to_string()]
                }
                ParamKind::Int { max, .. } if f.spec.name != "seed" => {
                    alloc::vec![(max + 1).to_string()]
                }
                _ => Vec::new(),
            };
            for v in past {
                // Multisine components follow their table: the key goes first.
                // The key's own required value, if any, gives way to it.
                let own = alloc::format!("{} = ", f.spec.name);
                let head: String = head
                    .lines()
                    .filter(|l| !l.starts_with(&own))
                    .map(|l| alloc::format!("{l}\n"))
                    .collect();
                let text = match head.split_once("[[reference.component]]\n") {
                    Some((a, b)) => {
                        alloc::format!("{a}[[reference.component]]\n{} = {v}\n{b}", f.spec.name)
                    }
                    None => alloc::format!("{head}{} = {v}\n", f.spec.name),
                };
                let Err(e) = Experiment::new(ExperimentFile::parse(&text).unwrap()) else {
                    panic!("accepted: {text}");
                };
                assert_eq!(
                    e.path(),
                    alloc::format!("{prefix}{}", f.spec.name),
                    "{text}"
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 50, "{checked}");
}
