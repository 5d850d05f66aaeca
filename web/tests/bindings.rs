//! The JS-facing bindings in headless Chromium: the registry, refusals with
//! their key path, runs with typed-array columns, and the stepping protocol
//! the lab's worker uses for animated runs. Of the full module (feature
//! `tools`): its tools are among the bindings.
#![cfg(all(target_arch = "wasm32", feature = "tools"))]

use js_sys::{Array, Float64Array, Object, Reflect};
use piezolab_web as web;
use wasm_bindgen::{JsCast, JsValue};
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};

wasm_bindgen_test_configure!(run_in_browser);

fn get(o: &JsValue, k: &str) -> JsValue {
    Reflect::get(o, &k.into()).unwrap()
}

fn col(o: &JsValue, k: &str) -> Vec<f64> {
    get(o, k).dyn_into::<Float64Array>().unwrap().to_vec()
}

/// The registry lists every law of core's LAWS with its parameters and signals.
#[wasm_bindgen_test]
fn registry_lists_every_law() {
    let laws: Array = web::laws().unwrap().dyn_into().unwrap();
    let kinds: Vec<String> = laws
        .iter()
        .map(|l| get(&l, "kind").as_string().unwrap())
        .collect();
    let core: Vec<&str> = piezolab_core::control::LAWS
        .iter()
        .map(|l| l.kind)
        .collect();
    assert_eq!(kinds, core);
    let pid = laws.get(0);
    let params: Array = get(&pid, "params").dyn_into().unwrap();
    let kp = params.get(0);
    assert_eq!(get(&kp, "name").as_string().unwrap(), "kp");
    assert_eq!(get(&kp, "equation").as_string().unwrap(), "(3.109)");
    assert_eq!(get(&get(&kp, "kind"), "type").as_string().unwrap(), "real");
}

/// A refused value crosses as a JS Error with core's message and the key path.
#[wasm_bindgen_test]
fn refusal_names_the_key() {
    let e = web::validate("[controller]\nkind = \"pid\"\nkp = -1.0\n").unwrap_err();
    let err: js_sys::Error = e.dyn_into().unwrap();
    assert_eq!(get(&err, "path").as_string().unwrap(), "controller.kp");
    let msg = String::from(err.message());
    assert!(msg.starts_with("controller.kp = -1: out of range"), "{msg}");
    let e = web::to_json("[run]\nsample_time = 1\n").unwrap_err();
    assert_eq!(get(&e, "path").as_string().unwrap(), "run.sample_time");
}

/// A valid file reports its sample count; TOML and JSON print the same file.
#[wasm_bindgen_test]
fn validate_and_round_trip() {
    let v = web::validate("").unwrap();
    assert_eq!(get(&v, "samples").as_f64().unwrap(), 4000.0);
    let json = web::default_experiment();
    let toml = web::to_toml(&json).unwrap();
    assert_eq!(web::to_json(&toml).unwrap(), json);
}

/// The trace CSV written in slices (the lab's export of a long run) is the
/// one-string CSV; validate names the lab's trace limit.
#[wasm_bindgen_test]
fn csv_rows_make_the_csv() {
    let r = web::run("").unwrap();
    let n = r.len();
    let mut s = String::new();
    let mut from = 0;
    while from < n {
        s.push_str(&r.csv_rows(from, from + 1500));
        from += 1500;
    }
    assert_eq!(s, r.csv());
    let v = web::validate("").unwrap();
    assert_eq!(get(&v, "max_trace_samples").as_f64().unwrap(), 10_000_000.0);
}

/// A run's columns are the trace, and its summary's digest is the native path's.
#[wasm_bindgen_test]
fn run_columns_and_summary() {
    let r = web::run("").unwrap();
    let s = r.summary().unwrap();
    assert_eq!(get(&s, "samples").as_f64().unwrap(), 4000.0);
    assert_eq!(
        get(&s, "digest").as_string().unwrap(),
        web::testing::digest("").unwrap()
    );
    let c: JsValue = r.columns().into();
    let y_d = col(&c, "y_d");
    let y = col(&c, "y");
    let e = col(&c, "e");
    assert_eq!(y.len(), 4000);
    for k in 0..y.len() {
        assert_eq!(e[k].to_bits(), (y_d[k] - y[k]).to_bits());
    }
    let sig: Object = get(&c, "signals").dyn_into().unwrap();
    assert_eq!(col(&sig, "p_term").len(), 4000);
    assert!(
        r.csv()
            .starts_with("t_s,y_d_um,y_um,u_v,e_um,p_term,i_term,d_term\n")
    );
}

/// The stepping protocol: chunks taken frame by frame add up to the run, and
/// the session's summary is the instant run's.
#[wasm_bindgen_test]
fn session_chunks_add_up_to_the_run() {
    let whole = web::run("").unwrap();
    let wy = col(&whole.columns().into(), "y");
    let mut s = web::Session::new("").unwrap();
    let mut y = Vec::new();
    let mut running = true;
    while running {
        running = s.step(97);
        let c: JsValue = s.take().into();
        assert_eq!(get(&c, "k0").as_f64().unwrap() as usize, y.len());
        y.extend(col(&c, "y"));
    }
    assert_eq!(y.len(), wy.len());
    assert!(y.iter().zip(&wy).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert_eq!(s.finish().digest(), whole.digest());
}

/// Hitting the simulated stage during a run moves it: the trace differs from
/// an unhit run from the hit on, and not before.
#[wasm_bindgen_test]
fn hit_moves_the_stage() {
    let mut a = web::Session::new("").unwrap();
    let mut b = web::Session::new("").unwrap();
    a.step(1000);
    b.step(1000);
    assert!(b.hit(2.0, 0.01));
    a.step(200);
    b.step(200);
    let ya = col(&a.take().into(), "y");
    let yb = col(&b.take().into(), "y");
    assert!(
        ya[..1000]
            .iter()
            .zip(&yb)
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
    assert!(ya[1000..].iter().zip(&yb[1000..]).any(|(x, y)| x != y));
}

/// The open-loop drive reads the stage without a controller: a linear
/// nominal stage at rest answers a constant input with its static gain
/// B(1)/A(1) of (2.2), and the first reading is the rest position 0.
#[wasm_bindgen_test]
fn open_loop_drive_reads_the_stage() {
    let text = "[stage]\npreset = \"nominal\"\n";
    let u = vec![2.0; 400];
    let y = web::drive_open_loop(text, &u).unwrap().to_vec();
    assert_eq!(y.len(), 400);
    assert_eq!(y[0], 0.0);
    let m = piezolab_core::arx::ArxModel::thesis();
    let gain = m.static_gain();
    assert!(
        (y[399] - 2.0 * gain).abs() < 1e-9,
        "{} vs {}",
        y[399],
        2.0 * gain
    );
}

/// PSO one iteration a call (the worker's chunks): the cost history has one
/// entry after the initial evaluation and one per iteration, never rising;
/// stopping early reports `stopped`.
#[wasm_bindgen_test]
fn tuner_steps_and_stops() {
    let text =
        "[run]\nduration_s = 0.1\nsteady_state_from_s = 0.05\n[stage]\npreset = \"nominal\"\n";
    let mut t = web::Tuner::new(text, 4, 3, "itae", 1, JsValue::NULL).unwrap();
    let mut iterations = Vec::new();
    while !t.done() {
        let p = t.step().unwrap();
        iterations.push(get(&p, "iteration").as_f64().unwrap());
    }
    assert_eq!(iterations, [0.0, 1.0, 2.0, 3.0]);
    let r = t.result(false).unwrap();
    let hist: Vec<f64> = get(&get(&r, "pso"), "history")
        .dyn_into::<Array>()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(hist.len(), 4);
    assert!(hist.windows(2).all(|w| w[1] <= w[0]), "{hist:?}");
    assert!(get(&r, "file").as_string().unwrap().contains("\"kp\""));
    let mut t = web::Tuner::new(text, 4, 10, "itae", 1, JsValue::NULL).unwrap();
    t.step().unwrap();
    let r = t.result(true).unwrap();
    assert_eq!(get(&get(&r, "pso"), "stopped").as_bool(), Some(true));
}

/// A refused tuning option names its key.
#[wasm_bindgen_test]
fn tuner_refuses_a_bad_objective() {
    let e = web::Tuner::new("", 4, 3, "iae", 1, JsValue::NULL)
        .err()
        .unwrap();
    assert!(get(&e, "path").as_string().is_some());
}

/// Identification of the noise-free nominal stage gives back its model (2.2).
#[wasm_bindgen_test]
fn identify_recovers_the_nominal_model() {
    let r = web::identify("[stage]\npreset = \"nominal\"\n", 2, 2, 0.0, 5.0, 2.0, 1).unwrap();
    let a: Vec<f64> = get(&get(&r, "model"), "a")
        .dyn_into::<Array>()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        (a[0] - 0.1993).abs() < 1e-6 && (a[1] - 0.3411).abs() < 1e-6,
        "{a:?}"
    );
    assert_eq!(col(&r, "y").len(), col(&r, "y_model").len());
    // Core's IdentReport: the keys of `hw-bridge identify --json`.
    assert_eq!(get(&r, "source").as_string().unwrap(), "sim:nominal");
    assert_eq!(get(&r, "sample_time_s").as_f64(), Some(0.0005));
    assert_eq!(get(&r, "stable").as_bool(), Some(true));
    assert!(get(&r, "static_gain_um_per_v").as_f64().unwrap() > 0.4);
}

/// The analysis of the thesis's PID on (2.2) reports a stable closed loop.
#[wasm_bindgen_test]
fn analysis_of_the_pid() {
    let a = web::analyze("", 0.0).unwrap();
    let cl = get(&a, "closed_loop");
    assert_eq!(get(&cl, "stable").as_bool(), Some(true));
    let poles: Array = get(&cl, "poles").dyn_into().unwrap();
    assert!(poles.length() >= 2);
}

/// The lab's reference upload reads by core's rules, as `hw-bridge run`
/// does: `;` and CRLF at the run's Ts give the y_d column; the same file
/// at another rate is refused at its line with the key `reference.file`.
#[wasm_bindgen_test]
fn reference_csv_by_core_rules() {
    let v = web::reference_csv("t_s;y_d_um\r\n0;1\r\n0.0005;2\r\n", 0.0005, "")
        .unwrap()
        .to_vec();
    assert_eq!(v, [1.0, 2.0]);
    let e = web::reference_csv("t_s,y_d_um\n0,1\n0.001,2\n", 0.0005, "r.csv")
        .err()
        .unwrap();
    assert_eq!(get(&e, "path").as_string().unwrap(), "reference.file");
    let msg = get(&e, "message").as_string().unwrap();
    assert!(msg.contains("r.csv line 3, column 1 (t_s)"), "{msg}");
    let e = web::reference_csv("1e\n2\n", 0.0005, "").err().unwrap();
    let msg = get(&e, "message").as_string().unwrap();
    assert!(msg.contains("line 1") && msg.contains("malformed"), "{msg}");
}
