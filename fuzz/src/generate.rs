//! Structure-aware generation: experiment files built from the schema (the
//! `[run]`, `[stage]` and `[reference]` tables of the experiment format)
//! and from each law's [`ParamSpec`]s, with values mostly valid, sometimes
//! at or past a bound, sometimes of the wrong type; written as TOML or JSON.
//! And measured-data CSVs for `identify --csv`.

use piezolab_core::control::LAWS;
use piezolab_core::params::{Bound, FieldSpec, ParamKind, ParamSpec};
use piezolab_core::reference::{COMPONENT_FIELDS, REFERENCE_FIELDS, reference_fields};
use piezolab_core::stage::HysteresisKind;

use crate::rng::Rng;

/// A value of the generated tree.
#[derive(Clone, Debug)]
pub enum V {
    /// A float (may be NaN or infinite: TOML spells them, JSON cannot).
    F(f64),
    /// An integer.
    I(i64),
    /// A string.
    S(String),
    /// A boolean.
    B(bool),
    /// An array.
    L(Vec<V>),
    /// A table, keys in order.
    T(Vec<(String, V)>),
}

/// Floats that break things: zero, signs, extremes, non-finite.
pub const INTERESTING: [f64; 16] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    1e-300,
    -1e-12,
    1e-6,
    0.5,
    2e154,
    1e308,
    -1e308,
    f64::MAX,
    f64::MIN_POSITIVE,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NAN,
];

fn interesting(r: &mut Rng) -> f64 {
    *r.pick(&INTERESTING)
}

/// A float near `typical` (a factor 0.1–10 either sign now and then), at
/// times an interesting one.
fn real(r: &mut Rng, typical: f64) -> V {
    if r.chance(0.02) {
        return V::F(interesting(r));
    }
    let scale = if typical == 0.0 { 1.0 } else { typical };
    let x = scale * r.range(-1.0, 1.0).exp();
    V::F(if r.chance(0.02) { -x } else { x })
}

/// A value of the wrong type, or a strange one.
fn junk(r: &mut Rng) -> V {
    match r.below(6) {
        0 => V::S(
            r.pick(&["", "x", "\u{1b}[2J", "a\nb", "1.0", "nan"])
                .to_string(),
        ),
        1 => V::B(r.chance(0.5)),
        2 => V::L(vec![V::F(1.0), V::S("x".into())]),
        3 => V::T(vec![("k".into(), V::I(1))]),
        4 => V::I(*r.pick(&[i64::MIN, -1, 0, i64::MAX])),
        _ => V::F(interesting(r)),
    }
}

fn bound_value(b: Bound) -> Option<f64> {
    match b {
        Bound::Open(x) | Bound::Closed(x) => Some(x),
        Bound::None => None,
    }
}

/// A value for a law's parameter: inside its range mostly, at a bound,
/// just past it, or of the wrong type.
fn param_value(r: &mut Rng, spec: &ParamSpec, kind: &str) -> V {
    if r.chance(0.01) {
        return junk(r);
    }
    match spec.kind {
        ParamKind::Real { default, min, max } => {
            let lo = bound_value(min);
            let hi = bound_value(max);
            match r.below(40) {
                0 => V::F(lo.or(hi).unwrap_or(default)),
                1 => V::F(hi.or(lo).unwrap_or(default)),
                2 => V::F(lo.map_or(default, |x| x - 1e-9 * (1.0 + x.abs()))),
                3 => V::F(interesting(r)),
                4..=11 => match (lo, hi) {
                    (Some(a), Some(b)) => V::F(r.range(a, b)),
                    _ => real(r, default),
                },
                12..=25 => V::F(default),
                _ => match real(r, default) {
                    // Near the default, kept inside the range.
                    V::F(x) => V::F(match (lo, hi) {
                        (Some(a), _) if x <= a => default,
                        (_, Some(b)) if x >= b => default,
                        _ => x,
                    }),
                    v => v,
                },
            }
        }
        ParamKind::Int { default, min, max } => V::I(match r.below(24) {
            0 => min,
            1 => max,
            2 => max.saturating_add(1),
            3 => min.saturating_sub(1),
            _ => {
                let span = (max - min).clamp(0, 40);
                (default + r.below(span as usize + 1) as i64 - span / 2).clamp(min, max)
            }
        }),
        ParamKind::Bool { .. } => V::B(r.chance(0.5)),
        ParamKind::Choice { options, .. } => {
            if r.chance(0.9) {
                V::S(r.pick(options).to_string())
            } else {
                V::S("nope".into())
            }
        }
        ParamKind::Other => other_param(r, spec.name, kind),
    }
}

/// An ARX model table (a, b) near the thesis's (2.2), at times unstable.
fn model(r: &mut Rng) -> V {
    let n = 1 + r.below(3);
    let m = 1 + r.below(n);
    let a: Vec<V> = (0..n).map(|i| real(r, [0.1993, 0.3411, 0.05][i])).collect();
    let b: Vec<V> = (0..m).map(|i| real(r, [0.1077, 0.1024, 0.01][i])).collect();
    V::T(vec![("a".into(), V::L(a)), ("b".into(), V::L(b))])
}

fn other_param(r: &mut Rng, name: &str, _kind: &str) -> V {
    match name {
        "model" => model(r),
        "poles" => {
            let n = r.below(5);
            V::L(
                (0..n)
                    .map(|_| {
                        if r.chance(0.3) {
                            V::L(vec![real(r, 0.3), real(r, 0.2)])
                        } else {
                            V::F(r.range(-1.2, 1.2))
                        }
                    })
                    .collect(),
            )
        }
        "fuzzy" => V::T(vec![
            (
                "centres".into(),
                V::L(vec![V::F(-1.0), V::F(0.0), V::F(1.0)]),
            ),
            ("widths".into(), V::L(vec![real(r, 0.5), real(r, 0.5)])),
        ]),
        _ => V::S(String::new()),
    }
}

/// The `[controller]` table of a law (or of no law).
fn controller(r: &mut Rng) -> V {
    let mut t = Vec::new();
    if r.chance(0.03) {
        t.push(("kind".into(), junk(r)));
        return V::T(t);
    }
    let info = r.pick(LAWS);
    t.push(("kind".into(), V::S(info.kind.into())));
    for spec in info.params {
        let known = !matches!(spec.kind, ParamKind::Other)
            || ["model", "poles", "fuzzy"].contains(&spec.name);
        if r.chance(0.6) && (known || r.chance(0.05)) {
            t.push((spec.name.into(), param_value(r, spec, info.kind)));
        }
    }
    if r.chance(0.03) {
        t.push(("no_such_key".into(), V::F(1.0)));
    }
    V::T(t)
}

fn run_table(r: &mut Rng) -> V {
    let mut t = Vec::new();
    let ts = if r.chance(0.97) {
        *r.pick(&[0.0005, 0.001, 0.0002, 0.002])
    } else {
        interesting(r)
    };
    t.push(("sample_time_s".into(), V::F(ts)));
    let d = if r.chance(0.97) {
        r.range(0.001, 0.3)
    } else {
        *r.pick(&[3600.0, 36_000.0, 1e9, -1.0, 0.0, f64::NAN, 1e-7])
    };
    t.push(("duration_s".into(), V::F(d)));
    if r.chance(0.98) {
        let ss = if r.chance(0.97) {
            d * r.range(0.0, 1.02)
        } else {
            interesting(r)
        };
        t.push(("steady_state_from_s".into(), V::F(ss)));
    }
    V::T(t)
}

fn hysteresis_table(r: &mut Rng, kind: &str) -> Option<(String, V)> {
    let t = match kind {
        "bouc-wen" => (
            "bouc_wen",
            vec![
                ("alpha", real(r, 0.6)),
                ("a", real(r, 1.0)),
                ("beta", real(r, 0.095)),
                ("gamma", real(r, 0.095)),
                ("n", real(r, 1.5)),
                ("d", real(r, 1.0)),
                ("k", real(r, 1.0)),
            ],
        ),
        "preisach" => (
            "preisach",
            vec![
                ("grid", V::I(r.below(120) as i64)),
                ("width_v", real(r, 5.0)),
                ("centre_spread_v", real(r, 5.0)),
            ],
        ),
        "prandtl-ishlinskii" => (
            "prandtl_ishlinskii",
            vec![
                ("operators", V::I(r.below(300) as i64)),
                ("r_max_v", real(r, 30.0)),
                ("density_scale_v", real(r, 10.0)),
            ],
        ),
        "maxwell-slip" => (
            "maxwell_slip",
            vec![
                ("elements", V::I(r.below(300) as i64)),
                ("slip_max_v", real(r, 10.0)),
                ("loop_width", real(r, 0.1)),
            ],
        ),
        _ => return None,
    };
    let (name, keys) = t;
    let keys = keys
        .into_iter()
        .filter(|_| r.chance(0.7))
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    Some((name.into(), V::T(keys)))
}

fn stage_table(r: &mut Rng) -> V {
    let mut t = Vec::new();
    let preset = if r.chance(0.02) {
        "bogus"
    } else if r.chance(0.5) {
        "nominal"
    } else {
        "ps1h80"
    };
    if r.chance(0.7) || preset == "nominal" {
        t.push(("preset".into(), V::S(preset.into())));
    }
    let coherent = r.chance(0.97);
    // Core's hysteresis kinds, and one bad name now and then.
    let mut kinds: Vec<&str> = HysteresisKind::ALL.iter().map(|h| h.name()).collect();
    kinds.push(if coherent { "none" } else { "" });
    let hyst = *r.pick(&kinds);
    if r.chance(0.4) && (preset != "nominal" || !coherent) {
        t.push(("hysteresis".into(), V::S(hyst.into())));
    }
    if r.chance(0.2) {
        t.push(("creep".into(), V::B(r.chance(0.5))));
    }
    if r.chance(0.2) {
        t.push(("noise_um".into(), real(r, 0.01)));
    }
    if r.chance(0.2) {
        t.push(("seed".into(), V::I(r.below(1000) as i64)));
    }
    if r.chance(0.1) {
        t.push(("u_min_v".into(), real(r, 1.0)));
    }
    if r.chance(0.1) {
        t.push(("u_max_v".into(), real(r, 65.0)));
    }
    if r.chance(0.4) && (preset == "nominal" || !coherent) {
        t.push(("model".into(), model(r)));
    }
    if r.chance(0.3)
        && let Some(h) = hysteresis_table(r, hyst)
    {
        t.push(h);
    }
    if r.chance(0.1) {
        t.push((
            "creep_model".into(),
            V::T(vec![
                ("rate_per_decade".into(), real(r, 0.01)),
                ("tau_min_s".into(), real(r, 0.01)),
            ]),
        ));
    }
    if r.chance(0.1) {
        let n = 1 + r.below(3);
        t.push((
            "disturbance".into(),
            V::L(
                (0..n)
                    .map(|_| {
                        V::T(vec![
                            (
                                "kind".into(),
                                V::S(
                                    r.pick(&[
                                        "impulse", "step", "sine", "impulse", "step", "sine", "x",
                                    ])
                                    .to_string(),
                                ),
                            ),
                            ("at_s".into(), real(r, 0.01)),
                            ("amplitude_um".into(), real(r, 1.0)),
                            ("duration_s".into(), real(r, 0.01)),
                            ("frequency_hz".into(), real(r, 10.0)),
                        ])
                    })
                    .collect(),
            ),
        ));
    }
    V::T(t)
}

/// The names of the files the runner lays out in its folder for
/// `reference.file` (see `targets::Files`).
pub const REFERENCE_FILES: [&str; 7] = [
    "good.csv",
    "two.csv",
    "bom.csv",
    "empty.csv",
    "fifo.csv",
    "folder",
    "missing.csv",
];

/// The real keys of `fields` with their defaults, the typical value each
/// is drawn around.
fn reals(fields: &[FieldSpec]) -> impl Iterator<Item = (&'static str, f64)> + '_ {
    fields.iter().filter_map(|f| match f.spec.kind {
        ParamKind::Real { default, .. } => Some((f.spec.name, default)),
        _ => None,
    })
}

fn reference_table(r: &mut Rng) -> V {
    // Core's reference kinds and their keys (reference::REFERENCE_FIELDS): each
    // kind twice, `samples` twice more, and one unknown kind.
    let mut kinds: Vec<&str> = REFERENCE_FIELDS
        .iter()
        .chain(REFERENCE_FIELDS)
        .map(|(k, _)| *k)
        .collect();
    kinds.extend(["samples", "samples", "nope"]);
    let kind = *r.pick(&kinds);
    let mut t = vec![("kind".to_string(), V::S(kind.into()))];
    let mut put = |r: &mut Rng, k: &str, typical: f64| {
        if r.chance(0.95) {
            t.push((k.to_string(), real(r, typical)));
        }
    };
    match kind {
        "multisine" => {
            for (k, d) in reals(reference_fields(kind).unwrap_or(&[])) {
                put(r, k, d);
            }
            let n = if r.chance(0.05) { 0 } else { 1 + r.below(3) };
            let c = (0..n)
                .map(|_| {
                    V::T(
                        reals(COMPONENT_FIELDS)
                            .map(|(k, d)| (k.to_string(), real(r, d)))
                            .collect(),
                    )
                })
                .collect();
            t.push(("component".into(), V::L(c)));
        }
        "samples" => {
            let which = r.below(40);
            if which < 26 || which == 39 {
                let n = if r.chance(0.02) {
                    20_000
                } else {
                    1 + r.below(60)
                };
                let v = (0..n)
                    .map(|k| {
                        if r.chance(0.01) {
                            V::F(interesting(r))
                        } else {
                            V::F(5.0 + 3.0 * (k as f64 * 0.1).sin())
                        }
                    })
                    .collect();
                t.push(("values_um".into(), V::L(v)));
            }
            if which >= 26 {
                let name = if r.chance(0.7) {
                    "good.csv"
                } else {
                    r.pick(&REFERENCE_FILES)
                };
                t.push(("file".into(), V::S(name.to_string())));
            }
        }
        _ => match reference_fields(kind) {
            Some(fields) => {
                for (k, d) in reals(fields) {
                    put(r, k, d);
                }
            }
            None => put(r, "to_um", 1.0),
        },
    }
    if r.chance(0.02) {
        t.push(("bogus".into(), V::F(1.0)));
    }
    V::T(t)
}

/// A whole experiment file as a tree: each table present or not.
pub fn experiment(r: &mut Rng) -> V {
    let mut t = Vec::new();
    if r.chance(0.95) {
        t.push(("run".into(), run_table(r)));
    }
    if r.chance(0.6) {
        t.push(("stage".into(), stage_table(r)));
    }
    if r.chance(0.8) {
        t.push(("reference".into(), reference_table(r)));
    }
    if r.chance(0.95) {
        t.push(("controller".into(), controller(r)));
    }
    if r.chance(0.01) {
        t.push(("extra".into(), V::T(vec![])));
    }
    V::T(t)
}

fn toml_key(k: &str) -> String {
    if !k.is_empty()
        && k.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        k.to_string()
    } else {
        json_string(k)
    }
}

fn toml_float(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        // `{:?}` always writes a decimal point or an exponent: a TOML float.
        format!("{x:?}")
    }
}

fn json_string(s: &str) -> String {
    let mut o = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            c if c.is_control() => o.push_str(&format!("\\u{:04x}", c as u32)),
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

fn toml_inline(v: &V, o: &mut String) {
    match v {
        V::F(x) => o.push_str(&toml_float(*x)),
        V::I(i) => o.push_str(&i.to_string()),
        V::S(s) => o.push_str(&json_string(s)),
        V::B(b) => o.push_str(if *b { "true" } else { "false" }),
        V::L(l) => {
            o.push('[');
            for (i, x) in l.iter().enumerate() {
                if i > 0 {
                    o.push_str(", ");
                }
                toml_inline(x, o);
            }
            o.push(']');
        }
        V::T(t) => {
            o.push('{');
            for (i, (k, x)) in t.iter().enumerate() {
                if i > 0 {
                    o.push_str(", ");
                }
                o.push_str(&toml_key(k));
                o.push_str(" = ");
                toml_inline(x, o);
            }
            o.push('}');
        }
    }
}

/// The tree as TOML: top-level tables as `[name]` sections, their
/// sub-tables as `[name.sub]`, everything deeper inline.
pub fn to_toml(v: &V) -> String {
    let mut o = String::new();
    let V::T(top) = v else {
        toml_inline(v, &mut o);
        return o;
    };
    for (name, table) in top {
        let V::T(keys) = table else {
            o.push_str(&format!("{} = ", toml_key(name)));
            toml_inline(table, &mut o);
            o.push('\n');
            continue;
        };
        o.push_str(&format!("[{}]\n", toml_key(name)));
        let mut subs = Vec::new();
        for (k, x) in keys {
            if matches!(x, V::T(_)) {
                subs.push((k, x));
                continue;
            }
            o.push_str(&toml_key(k));
            o.push_str(" = ");
            toml_inline(x, &mut o);
            o.push('\n');
        }
        for (k, x) in subs {
            let V::T(sk) = x else { continue };
            o.push_str(&format!("[{}.{}]\n", toml_key(name), toml_key(k)));
            for (kk, xx) in sk {
                o.push_str(&toml_key(kk));
                o.push_str(" = ");
                toml_inline(xx, &mut o);
                o.push('\n');
            }
        }
    }
    o
}

/// The tree as JSON (a non-finite float is written as TOML spells it,
/// which JSON refuses: a syntax error to be named by line and column).
pub fn to_json(v: &V) -> String {
    let mut o = String::new();
    json(v, &mut o);
    o
}

fn json(v: &V, o: &mut String) {
    match v {
        V::F(x) if x.is_finite() => o.push_str(&format!("{x:?}")),
        V::F(x) => o.push_str(&toml_float(*x)),
        V::I(i) => o.push_str(&i.to_string()),
        V::S(s) => o.push_str(&json_string(s)),
        V::B(b) => o.push_str(if *b { "true" } else { "false" }),
        V::L(l) => {
            o.push('[');
            for (i, x) in l.iter().enumerate() {
                if i > 0 {
                    o.push(',');
                }
                json(x, o);
            }
            o.push(']');
        }
        V::T(t) => {
            o.push('{');
            for (i, (k, x)) in t.iter().enumerate() {
                if i > 0 {
                    o.push(',');
                }
                o.push_str(&json_string(k));
                o.push(':');
                json(x, o);
            }
            o.push('}');
        }
    }
}

/// A generated experiment file's text, TOML (mostly) or JSON.
pub fn experiment_text(r: &mut Rng) -> String {
    let v = experiment(r);
    if r.chance(0.25) {
        to_json(&v)
    } else {
        to_toml(&v)
    }
}

/// A measured-data CSV for `identify --csv`: a header (`t_s,u_v,y_um` in
/// some order, at times wrong), then rows of random steps through an ARX
/// model (stable or not), with now and then a bad cell, a missing cell, an
/// irregular time or a byte-order mark.
pub fn identify_csv(r: &mut Rng) -> String {
    let mut o = String::new();
    if r.chance(0.02) {
        o.push('\u{feff}');
    }
    let cols: [&str; 3] = match r.below(30) {
        0 => ["u_v", "t_s", "y_um"],
        1 => ["t_s", "u_v", "y"],
        _ => ["t_s", "u_v", "y_um"],
    };
    o.push_str(&cols.join(","));
    o.push('\n');
    let n = match r.below(10) {
        0 => r.below(8),
        1 => 2000,
        _ => 20 + r.below(400),
    };
    let ts = *r.pick(&[0.0005, 0.0005, 0.001, 0.0001, 1e-9, 1.0]);
    let a1 = r.range(-2.5, 2.5);
    let a2 = r.range(-1.2, 1.2);
    let b1 = r.range(-1.0, 1.0);
    // One defect a file at most, a third of the files.
    let defect = r.below(15);
    let at = r.below(n.max(1));
    let (mut y1, mut y2, mut u) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..n {
        if r.chance(0.1) {
            u = r.range(0.0, 100.0);
        }
        let y = -a1 * y1 - a2 * y2 + b1 * u;
        y2 = y1;
        y1 = y;
        let t = k as f64 * ts * if defect == 0 && k == at { 1.5 } else { 1.0 };
        let mut cells = [format!("{t}"), format!("{u}"), format!("{y}")];
        if cols[0] == "u_v" {
            cells.swap(0, 1);
        }
        if defect == 1 && k == at {
            cells[r.below(3)] = r.pick(&["x", "", "nan", "1e999", "-"]).to_string();
        }
        let line = if defect == 2 && k == at {
            cells[..2].join(",")
        } else {
            cells.join(",")
        };
        o.push_str(&line);
        o.push('\n');
    }
    o
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use piezolab_core::ExperimentFile;

    /// Most generated files parse: the generator speaks the schema (the
    /// rest are deliberate type errors and junk).
    #[test]
    fn generated_files_mostly_parse() {
        let mut r = Rng::new(3);
        let ok = (0..500)
            .filter(|_| ExperimentFile::parse(&experiment_text(&mut r)).is_ok())
            .count();
        assert!(ok > 250, "{ok} of 500 parsed");
    }

    /// The TOML writer's output is TOML: a default-ish tree round-trips.
    #[test]
    fn toml_writer_speaks_toml() {
        let v = V::T(vec![(
            "run".into(),
            V::T(vec![
                ("duration_s".into(), V::F(0.1)),
                ("sample_time_s".into(), V::F(0.001)),
            ]),
        )]);
        let f = ExperimentFile::parse(&to_toml(&v)).unwrap();
        assert_eq!(f.run.duration_s, 0.1);
        let f = ExperimentFile::parse(&to_json(&v)).unwrap();
        assert_eq!(f.run.sample_time_s, 0.001);
    }
}
