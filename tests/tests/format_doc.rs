//! `docs/experiment-format.md` cannot drift from core: its key tables are
//! generated here from core's specs (`experiment::RUN_FIELDS`, `stage::fields::STAGE_FIELDS`,
//! the stage's model tables, `REFERENCE_FIELDS`, every law's `ParamSpec`s and
//! signals, `metrics::METRIC_SPECS`), and the committed document must equal
//! the document with its generated blocks rendered afresh. The hand-written
//! parts are checked against core too: the sub-tables without specs
//! (`[controller.model]`, `[controller.fuzzy]`) against the keys core's
//! refusal lists, the `run --json` keys against `runner::Summary`, the CSV
//! header against `runner::csv_header`, and every TOML block of the
//! document is an experiment core accepts.
//!
//! After a change of a spec, `PIEZOLAB_BLESS=1 cargo test -p piezolab-tests
//! --test format_doc` rewrites the generated blocks (and only those).

use std::collections::BTreeSet;
use std::fmt::Write;

use piezolab_core::control::LAWS;
use piezolab_core::control::signals::law_signal_spec;
use piezolab_core::experiment::RUN_FIELDS;
use piezolab_core::metrics::METRIC_SPECS;
use piezolab_core::params::{
    Absent, Bound, FieldSpec, ParamKind, ParamSpec, format_range, in_range,
};
use piezolab_core::reference::{COMPONENT_FIELDS, REFERENCE_FIELDS};
use piezolab_core::stage::fields::{
    CREEP_FIELDS, DISTURBANCE_FIELDS, HYSTERESIS_FIELDS, STAGE_FIELDS,
};
use piezolab_core::{ConfigError, Experiment, ExperimentFile};

const DOC: &str = "docs/experiment-format.md";

fn doc_path() -> std::path::PathBuf {
    piezolab_tests::repo_root().join(DOC)
}

/// A cell of a Markdown table: no line breaks, `|` escaped.
fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

fn code(s: &str) -> String {
    if s.is_empty() {
        String::new()
    } else {
        format!("`{s}`")
    }
}

fn kind_name(k: &ParamKind) -> &'static str {
    match k {
        ParamKind::Real { .. } => "real",
        ParamKind::Int { .. } => "integer",
        ParamKind::Bool { .. } => "boolean",
        ParamKind::Choice { .. } => "string",
        ParamKind::Other => "table or list",
    }
}

/// The allowed values, as core's refusals state them.
fn range(k: &ParamKind) -> String {
    match *k {
        ParamKind::Real { min, max, .. } => match (min, max) {
            (Bound::None, Bound::None) => "any finite".into(),
            _ => format_range(min, max),
        },
        ParamKind::Int { min, max, .. } => format!("{min}..={max}"),
        ParamKind::Bool { .. } => "`true`, `false`".into(),
        ParamKind::Choice { options, .. } => options
            .iter()
            .map(|o| format!("`\"{o}\"`"))
            .collect::<Vec<_>>()
            .join(", "),
        ParamKind::Other => "see the meaning".into(),
    }
}

/// The default, or `None` for a parameter without one.
fn default_of(k: &ParamKind) -> Option<String> {
    match *k {
        ParamKind::Real { default, .. } => Some(format!("{default}")),
        ParamKind::Int { default, .. } => Some(format!("{default}")),
        ParamKind::Bool { default } => Some(format!("{default}")),
        ParamKind::Choice { default, .. } => Some(format!("\"{default}\"")),
        ParamKind::Other => None,
    }
}

/// What an absent key of a fixed table means.
fn absent(f: &FieldSpec) -> String {
    let d = default_of(&f.spec.kind);
    match f.absent {
        Absent::Required => "required".into(),
        Absent::Default => d.map(|d| code(&d)).unwrap_or_else(|| "none".into()),
        Absent::Derived => {
            let shown = match f.spec.kind {
                ParamKind::Real { default, min, max } => in_range(default, min, max),
                ParamKind::Other => false,
                _ => true,
            };
            match d.filter(|_| shown) {
                Some(d) => format!("derived ({} on the default stage)", code(&d)),
                None => "derived".into(),
            }
        }
    }
}

const FIELD_HEAD: &str = "| key | type | if absent | allowed | unit | equation | meaning |\n\
                          |---|---|---|---|---|---|---|\n";

/// The key table of a fixed table of the format.
fn field_table(fields: &[FieldSpec]) -> String {
    let mut s = String::from(FIELD_HEAD);
    for f in fields {
        let p = &f.spec;
        writeln!(
            s,
            "| `{}` | {} | {} | {} | {} | {} | {} |",
            p.name,
            kind_name(&p.kind),
            cell(&absent(f)),
            cell(&range(&p.kind)),
            cell(p.unit),
            cell(p.equation),
            cell(p.doc)
        )
        .unwrap();
    }
    s
}

/// The key table of a law's `[controller]` parameters.
fn param_table(params: &[ParamSpec]) -> String {
    let mut s = String::from(
        "| key | symbol | type | default | allowed | unit | equation | meaning |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for p in params {
        let d = default_of(&p.kind).map(|d| code(&d));
        writeln!(
            s,
            "| `{}` | {} | {} | {} | {} | {} | {} | {} |",
            p.name,
            cell(p.symbol),
            kind_name(&p.kind),
            cell(&d.unwrap_or_else(|| "see the meaning".into())),
            cell(&range(&p.kind)),
            cell(p.unit),
            cell(p.equation),
            cell(p.doc)
        )
        .unwrap();
    }
    s
}

/// Every generated block: its name in the document and its text.
fn blocks() -> Vec<(String, String)> {
    let mut v = vec![
        ("run".to_string(), field_table(RUN_FIELDS)),
        ("stage".to_string(), field_table(STAGE_FIELDS)),
    ];
    for (kind, fields) in HYSTERESIS_FIELDS {
        let table = kind.table().expect("a model with a table");
        v.push((format!("stage.{table}"), field_table(fields)));
    }
    v.push(("stage.creep_model".into(), field_table(CREEP_FIELDS)));
    v.push(("stage.disturbance".into(), field_table(DISTURBANCE_FIELDS)));
    for (kind, fields) in REFERENCE_FIELDS {
        v.push((format!("reference.{kind}"), field_table(fields)));
    }
    v.push(("reference.component".into(), field_table(COMPONENT_FIELDS)));

    let mut laws = String::from("| kind | law | thesis | keys |\n|---|---|---|---|\n");
    for l in LAWS {
        let keys: Vec<String> = l.params.iter().map(|p| code(p.name)).collect();
        writeln!(
            laws,
            "| `{}` | {} | {} | {} |",
            l.kind,
            cell(l.title),
            cell(l.equations),
            keys.join(", ")
        )
        .unwrap();
    }
    v.push(("controller".into(), laws));
    for l in LAWS {
        v.push((format!("controller.{}", l.kind), param_table(l.params)));
        let mut s = String::from(
            "| `--csv` column | symbol | unit | equation | meaning |\n|---|---|---|---|---|\n",
        );
        for n in l.signals {
            let sp = law_signal_spec(l, n).expect("every signal has a spec");
            writeln!(
                s,
                "| `{}` | {} | {} | {} | {} |",
                sp.name,
                cell(sp.symbol),
                cell(sp.unit),
                cell(sp.equation),
                cell(sp.doc)
            )
            .unwrap();
        }
        if l.signals.is_empty() {
            s = "No signals of its own: the trace has the five common columns.\n".into();
        }
        v.push((format!("signals.{}", l.kind), s));
    }
    let mut m =
        String::from("| key | label | unit | equation | meaning |\n|---|---|---|---|---|\n");
    for s in METRIC_SPECS {
        writeln!(
            m,
            "| `{}` | {} | {} | {} | {} |",
            s.key,
            cell(s.label),
            cell(s.unit),
            cell(s.equation),
            cell(s.doc)
        )
        .unwrap();
    }
    v.push(("metrics".into(), m));
    v
}

const BEGIN: &str = "<!-- BEGIN GENERATED ";
const END: &str = "<!-- END GENERATED -->";

/// The document with every generated block rendered from core; an error
/// names a block that is missing, unknown, repeated or unclosed.
fn render(doc: &str) -> Result<String, String> {
    let blocks = blocks();
    let mut out = String::new();
    let mut seen = BTreeSet::new();
    let mut rest = doc;
    while let Some(i) = rest.find(BEGIN) {
        let after = &rest[i + BEGIN.len()..];
        let close = after.find(" -->").ok_or("an unclosed BEGIN marker")?;
        let name = &after[..close];
        let body = &after[close + " -->".len()..];
        let end = body
            .find(END)
            .ok_or_else(|| format!("block {name}: no END marker"))?;
        let text = &blocks
            .iter()
            .find(|(n, _)| n == name)
            .ok_or_else(|| format!("block {name}: core has no such table"))?
            .1;
        if !seen.insert(name.to_string()) {
            return Err(format!("block {name}: twice"));
        }
        out.push_str(&rest[..i]);
        write!(out, "{BEGIN}{name} -->\n{text}{END}").unwrap();
        rest = &body[end + END.len()..];
    }
    out.push_str(rest);
    let missing: Vec<&str> = blocks
        .iter()
        .map(|(n, _)| n.as_str())
        .filter(|n| !seen.contains(*n))
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "no block for: {} (add `{BEGIN}NAME -->` … `{END}` where it belongs)",
            missing.join(", ")
        ));
    }
    Ok(out)
}

fn doc() -> String {
    std::fs::read_to_string(doc_path()).expect("docs/experiment-format.md")
}

/// The committed document is its own rendering: every key table is core's.
#[test]
fn the_format_document_is_generated_from_cores_specs() {
    let doc = doc();
    let want = render(&doc).unwrap_or_else(|e| panic!("{DOC}: {e}"));
    if std::env::var_os("PIEZOLAB_BLESS").is_some() {
        std::fs::write(doc_path(), &want).unwrap();
        return;
    }
    if doc != want {
        let line = doc
            .lines()
            .zip(want.lines())
            .position(|(a, b)| a != b)
            .unwrap_or_else(|| doc.lines().count().min(want.lines().count()));
        panic!(
            "{DOC} differs from core's specs from line {}:\n  document: {:?}\n  core:     {:?}\n\
             rerun with PIEZOLAB_BLESS=1 to rewrite the generated blocks",
            line + 1,
            doc.lines().nth(line).unwrap_or(""),
            want.lines().nth(line).unwrap_or("")
        );
    }
}

/// The renderer catches what it should: an edited cell, a missing block and
/// an unknown one.
#[test]
fn a_stale_or_missing_block_is_caught() {
    let doc = render(&doc()).unwrap();
    let edited = doc.replacen("| `duration_s` | real |", "| `duration_s` | integer |", 1);
    assert!(edited != doc, "the run table lists duration_s");
    assert!(
        render(&edited).unwrap() == doc,
        "an edited cell is rendered back"
    );
    let i = doc.find(&format!("{BEGIN}metrics -->")).unwrap();
    let j = i + doc[i..].find(END).unwrap() + END.len();
    let without = format!("{}{}", &doc[..i], &doc[j..]);
    assert!(render(&without).unwrap_err().contains("metrics"));
    let unknown = format!("{doc}\n{BEGIN}stage.nonsense -->\n{END}\n");
    assert!(render(&unknown).unwrap_err().contains("stage.nonsense"));
}

/// The keys a sub-table accepts, as core's refusal of an unknown key lists
/// them (`expected one of: a, b`).
fn accepted_keys(toml: &str) -> BTreeSet<String> {
    let file = ExperimentFile::from_toml(toml).expect("parses");
    match Experiment::new(file).map(|_| ()) {
        Err(ConfigError::UnknownKey { expected, .. }) => {
            expected.split(", ").map(str::to_string).collect()
        }
        other => panic!("not an unknown-key refusal: {other:?}"),
    }
}

/// The keys listed in the document's table under the heading that contains
/// `heading` (rows starting "| `key` |").
fn documented_keys(heading: &str) -> BTreeSet<String> {
    let doc = doc();
    let i = doc
        .lines()
        .position(|l| l.starts_with('#') && l.contains(heading))
        .unwrap_or_else(|| panic!("{DOC}: no heading with {heading}"));
    doc.lines()
        .skip(i + 1)
        .take_while(|l| !l.starts_with('#'))
        .filter_map(|l| l.strip_prefix("| `"))
        .map(|l| l[..l.find('`').unwrap()].to_string())
        .collect()
}

/// The sub-tables core reads without specs are documented key for key.
#[test]
fn the_hand_written_tables_name_exactly_cores_keys() {
    let model = accepted_keys("[controller]\nkind = \"dsmc\"\n[controller.model]\nzz = [1.0]\n");
    assert_eq!(documented_keys("`[controller.model]`"), model);
    let fuzzy = accepted_keys("[controller]\nkind = \"dfismc\"\n[controller.fuzzy]\nzz = [1.0]\n");
    assert_eq!(documented_keys("`[controller.fuzzy]`"), fuzzy);
    let stage_model = ExperimentFile::from_toml("[stage]\n[stage.model]\nzz = [1.0]\n")
        .map(|f| Experiment::new(f).map(|_| ()));
    let e = match stage_model {
        Err(e) | Ok(Err(e)) => e.to_string(),
        Ok(Ok(())) => panic!("stage.model.zz accepted"),
    };
    for k in documented_keys("`[stage.model]`") {
        assert!(e.contains(&format!("`{k}`")) || e.contains(&k), "{k}: {e}");
    }
}

/// Every key `run --json` can print is in the document: the summary's
/// (with `timing` and `trips`, which appear only when they apply), the
/// timing's and a trip's; and the CSV header is core's.
#[test]
fn the_run_output_keys_are_documented() {
    use piezolab_core::runner::{self, JitterUs, TimingSummary, TripRecord};
    let exp = Experiment::new(ExperimentFile::default()).unwrap();
    let mut summary = runner::run_untraced(&exp).unwrap().summary;
    summary.timing = Some(TimingSummary {
        rate_hz: 2000.0,
        jitter_us: JitterUs {
            p50: 0.0,
            p99: 0.0,
            p999: 0.0,
            max: 0.0,
        },
        overruns: 0,
    });
    summary.trips = vec![TripRecord {
        k: 0,
        code: 0,
        reason: String::new(),
    }];
    let v = serde_json::to_value(&summary).unwrap();
    let mut keys = Vec::new();
    fn walk(v: &serde_json::Value, keys: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, x) in m {
                    keys.push(k.clone());
                    walk(x, keys);
                }
            }
            serde_json::Value::Array(a) => a.iter().for_each(|x| walk(x, keys)),
            _ => {}
        }
    }
    walk(&v, &mut keys);
    let doc = doc();
    for k in keys {
        assert!(
            doc.contains(&format!("`{k}`")) || doc.contains(&format!("\"{k}\"")),
            "{k}"
        );
    }
    let header = runner::csv_header::<&str>(&[]);
    assert!(doc.contains(&format!("`{header}`")), "{header}");
}

/// Every TOML block of the document is an experiment core accepts.
#[test]
fn the_documents_toml_blocks_are_valid_experiments() {
    let doc = doc();
    let mut n = 0;
    let mut rest = doc.as_str();
    while let Some(i) = rest.find("```toml\n") {
        let body = &rest[i + 8..];
        let end = body.find("```").expect("a closed block");
        let file = ExperimentFile::from_toml(&body[..end]).unwrap_or_else(|e| panic!("{e}"));
        Experiment::new(file).unwrap_or_else(|e| panic!("{e}"));
        n += 1;
        rest = &body[end + 3..];
    }
    assert!(n >= 1);
}

/// The `run --json` example of the document is `examples/sine-pid.toml`'s
/// output: its digest is the one pinned in `examples/digests.txt` and it
/// shows every metric core reports.
#[test]
fn the_json_example_is_sine_pids_output() {
    let doc = doc();
    let i = doc.find("```json\n").expect("a JSON block") + 8;
    let end = i + doc[i..].find("```").unwrap();
    let v: serde_json::Value = serde_json::from_str(&doc[i..end]).unwrap();
    let pinned = std::fs::read_to_string(piezolab_tests::spec_examples().join("digests.txt"))
        .unwrap()
        .lines()
        .find_map(|l| l.strip_prefix("sine-pid.toml ").map(str::to_string))
        .expect("sine-pid.toml in digests.txt");
    assert_eq!(v["digest"], pinned.as_str());
    let keys: BTreeSet<&str> = v["metrics"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    let want: BTreeSet<&str> = METRIC_SPECS.iter().map(|m| m.key).collect();
    assert_eq!(keys, want);
}
