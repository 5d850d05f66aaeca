//! The lab protocol at the JS edge: every server message becomes the plain
//! object the lab reads (natively through serde, the same type the wasm
//! export serialises, and in headless Chromium through the export), and
//! requests written as the lab writes them become core's frames (in
//! Chromium: they are JS objects). The stage link is the full module's
//! (feature `tools`).
#![cfg(feature = "tools")]

use piezolab_core::protocol::lab::{
    self, ErrorCode, Role, RunInfo, ServerMsg, StageFacts, encode_telemetry,
};
use serde_json::{Value, json};

#[cfg(target_arch = "wasm32")]
use wasm_bindgen_test::{wasm_bindgen_test, wasm_bindgen_test_configure};
#[cfg(target_arch = "wasm32")]
wasm_bindgen_test_configure!(run_in_browser);

/// One message of every server kind, and the object the lab reads for it.
fn server_messages() -> Vec<(ServerMsg, Value)> {
    let run = |run, owner, kind: &str| RunInfo {
        run,
        owner,
        controller_kind: kind.into(),
        samples: 4000,
        ts_s: 5e-4,
    };
    vec![
        (
            ServerMsg::Welcome {
                version: 1,
                client: 3,
                role: Role::Controller,
                backend: "sim:ps1h80".into(),
                stage: StageFacts {
                    limits: piezolab_core::stage::StageLimits {
                        u_min_v: -10.0,
                        u_max_v: 100.0,
                        u_safe_v: 0.0,
                        slew_v_per_s: 1.5e5,
                        y_min_um: -3.0,
                        y_max_um: 33.0,
                    },
                    min_ts_s: 0.0,
                },
                watchdog_ms: 500,
                max_frame: 8 << 20,
            },
            json!({"kind": "welcome", "version": 1, "client": 3, "role": "controller",
                   "backend": "sim:ps1h80",
                   "stage": {"u_min_v": -10.0, "u_max_v": 100.0, "u_safe_v": 0.0,
                             "slew_v_per_s": 1.5e5, "y_min_um": -3.0, "y_max_um": 33.0,
                             "min_ts_s": 0.0},
                   "watchdog_ms": 500, "max_frame": 8 << 20}),
        ),
        (ServerMsg::Ack { seq: 9 }, json!({"kind": "ack", "seq": 9})),
        (
            ServerMsg::Error {
                seq: 4,
                code: ErrorCode::Refused,
                path: "controller.kp".into(),
                message: "controller.kp = -1: out of range".into(),
            },
            json!({"kind": "error", "seq": 4, "code": "refused", "code_value": 8,
                   "path": "controller.kp", "message": "controller.kp = -1: out of range"}),
        ),
        (
            ServerMsg::Error {
                seq: 5,
                code: ErrorCode::Other(77),
                path: String::new(),
                message: "newer".into(),
            },
            json!({"kind": "error", "seq": 5, "code": "other", "code_value": 77,
                   "path": "", "message": "newer"}),
        ),
        (
            ServerMsg::Role {
                role: Role::Observer,
            },
            json!({"kind": "role", "role": "observer"}),
        ),
        (
            ServerMsg::Queue {
                running: Some(run(1, 3, "pid")),
                waiting: vec![run(2, 4, "ppf-dsmc")],
            },
            json!({"kind": "queue",
                   "running": {"run": 1, "owner": 3, "controller_kind": "pid", "samples": 4000.0, "ts_s": 5e-4},
                   "waiting": [{"run": 2, "owner": 4, "controller_kind": "ppf-dsmc", "samples": 4000.0, "ts_s": 5e-4}]}),
        ),
        (
            ServerMsg::Queue {
                running: None,
                waiting: vec![],
            },
            json!({"kind": "queue", "running": null, "waiting": []}),
        ),
        (
            ServerMsg::RunStarted {
                run: 1,
                samples: 4000,
                ts_s: 5e-4,
                columns: ["y_d_um", "y_um", "u_v", "e_um", "p_term"]
                    .map(String::from)
                    .to_vec(),
            },
            json!({"kind": "runStarted", "run": 1, "samples": 4000.0, "ts_s": 5e-4,
                   "columns": ["y_d_um", "y_um", "u_v", "e_um", "p_term"]}),
        ),
        (
            ServerMsg::Telemetry {
                run: 1,
                first_k: 200,
                cols: 2,
                values: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            },
            json!({"kind": "telemetry", "run": 1, "first_k": 200.0, "cols": 2, "rows": 3}),
        ),
        (
            ServerMsg::Trip {
                run: 1,
                k: 1234,
                reason: 3,
                message: "e-stop from client 4".into(),
            },
            json!({"kind": "trip", "run": 1, "k": 1234.0, "reason": 3, "message": "e-stop from client 4"}),
        ),
        (
            ServerMsg::Timing {
                run: 1,
                rate_hz: 2000.0,
                p50_us: 1.5,
                p99_us: 4.0,
                p999_us: 9.5,
                max_us: 30.0,
                overruns: 2,
                samples: 1999,
            },
            json!({"kind": "timing", "run": 1, "rate_hz": 2000.0, "p50_us": 1.5, "p99_us": 4.0,
                   "p999_us": 9.5, "max_us": 30.0, "overruns": 2.0, "samples": 1999.0}),
        ),
        (
            ServerMsg::Summary {
                run: 1,
                json: "{\"digest\":\"00\"}".into(),
            },
            json!({"kind": "summary", "run": 1, "json": "{\"digest\":\"00\"}"}),
        ),
        (
            ServerMsg::ParamSet {
                run: 1,
                name: "kp".into(),
                value: 0.2,
                live: true,
            },
            json!({"kind": "paramSet", "run": 1, "name": "kp", "value": 0.2, "live": true}),
        ),
        (
            ServerMsg::TuneProgress {
                run: 3,
                iteration: 2,
                iterations: 15,
                evaluations: 15,
                best_cost: 0.125,
            },
            json!({"kind": "tuneProgress", "run": 3, "iteration": 2, "iterations": 15,
                   "evaluations": 15, "best_cost": 0.125}),
        ),
        (
            ServerMsg::TuneResult {
                run: 3,
                json: "{\"best_cost\":0.1}".into(),
            },
            json!({"kind": "tuneResult", "run": 3, "json": "{\"best_cost\":0.1}"}),
        ),
    ]
}

fn frame(m: &ServerMsg) -> Vec<u8> {
    let mut f = Vec::new();
    m.encode(&mut f);
    f
}

/// Every server message, after a trip through core's bytes, is the object
/// the lab reads.
#[test]
fn server_messages_become_plain_objects() {
    for (msg, want) in server_messages() {
        let decoded = ServerMsg::decode(&frame(&msg)).expect("decodes");
        let got = serde_json::to_value(&decoded).expect("serialises");
        assert_eq!(got, want);
    }
}

/// A telemetry batch read in place gives the same object as the decoded
/// message, and its bytes hold the values bit for bit (NaN included).
#[test]
fn telemetry_in_place_is_the_message() {
    let values = [0.5, -1.0, f64::NAN, 7.25, f64::INFINITY, 0.0];
    let mut f = Vec::new();
    encode_telemetry(&mut f, 9, 4000, 3, &values);
    let view = lab::TelemetryView::decode(&f)
        .expect("valid")
        .expect("telemetry");
    let m = ServerMsg::decode(&f).expect("decodes");
    assert_eq!(
        serde_json::to_value(view).expect("serialises"),
        serde_json::to_value(&m).expect("serialises")
    );
    let bits: Vec<u64> = view
        .as_le_bytes()
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    assert_eq!(bits, values.map(f64::to_bits));
}

/// Every error code has a name; unknown ones are "other" with their number.
#[test]
fn error_codes_have_names() {
    let mut names = Vec::new();
    for c in 1..=11 {
        let n = ErrorCode::from_code(c).name();
        assert_ne!(n, "other", "code {c}");
        names.push(n);
    }
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), 11, "names are distinct");
    assert_eq!(ErrorCode::from_code(0).name(), "other");
}

#[cfg(target_arch = "wasm32")]
mod browser {
    //! The exported functions in Chromium: what the lab's bridge.js calls.
    use super::*;
    use js_sys::{Float64Array, JSON, Reflect, Uint8Array};
    use piezolab_core::protocol::lab::ClientMsg;
    use piezolab_web::bridge;
    use wasm_bindgen::{JsCast, JsValue};

    fn js(v: &Value) -> JsValue {
        JSON::parse(&v.to_string()).unwrap()
    }

    fn client_frame(seq: u32, m: &ClientMsg) -> Vec<u8> {
        let mut f = Vec::new();
        m.encode(seq, &mut f);
        f
    }

    fn back(o: &JsValue) -> Value {
        serde_json::from_str(&String::from(JSON::stringify(o).unwrap())).unwrap()
    }

    fn get(o: &JsValue, k: &str) -> JsValue {
        Reflect::get(o, &k.into()).unwrap()
    }

    /// The lab's request objects (as JSON) and the message each one is.
    fn requests() -> Vec<(Value, ClientMsg)> {
        vec![
            (
                json!({"kind": "hello", "name": "lab"}),
                ClientMsg::Hello {
                    version: lab::VERSION,
                    name: "lab".into(),
                },
            ),
            (
                json!({"kind": "hello", "name": "x", "version": 7}),
                ClientMsg::Hello {
                    version: 7,
                    name: "x".into(),
                },
            ),
            (
                json!({"kind": "load", "text": "[run]\nduration_s = 1\n"}),
                ClientMsg::Load {
                    text: "[run]\nduration_s = 1\n".into(),
                },
            ),
            (json!({"kind": "start"}), ClientMsg::Start),
            (json!({"kind": "stop"}), ClientMsg::Stop),
            (json!({"kind": "estop"}), ClientMsg::EStop),
            (
                json!({"kind": "setParam", "name": "kp", "value": 0.25}),
                ClientMsg::SetParam {
                    name: "kp".into(),
                    value: 0.25,
                },
            ),
            (json!({"kind": "takeControl"}), ClientMsg::TakeControl),
            (json!({"kind": "release"}), ClientMsg::Release),
            (json!({"kind": "heartbeat"}), ClientMsg::Heartbeat),
            (json!({"kind": "queueStatus"}), ClientMsg::QueueStatus),
            (
                json!({"kind": "cancel", "run": 12}),
                ClientMsg::Cancel { run: 12 },
            ),
            (
                json!({"kind": "tune", "text": "", "request": "{\"population\": 4}"}),
                ClientMsg::Tune {
                    text: String::new(),
                    request: "{\"population\": 4}".into(),
                },
            ),
            (
                json!({"kind": "tune", "text": "[run]\n"}),
                ClientMsg::Tune {
                    text: "[run]\n".into(),
                    request: "{}".into(),
                },
            ),
        ]
    }

    /// encodeClient turns each of the lab's objects into core's frame of its
    /// message, with its seq; every kind is covered.
    #[wasm_bindgen_test]
    fn encode_client_writes_core_frames() {
        let mut kinds = Vec::new();
        for (i, (obj, msg)) in requests().into_iter().enumerate() {
            let seq = 7 + i as u32;
            let bytes = piezolab_web::bridge::encode_client(js(&obj), seq).unwrap();
            assert_eq!(bytes, client_frame(seq, &msg), "{obj}");
            assert_eq!(ClientMsg::decode(&bytes), Ok((seq, msg)), "{obj}");
            kinds.push(obj["kind"].as_str().unwrap().to_string());
        }
        kinds.dedup();
        assert_eq!(kinds, bridge::REQUEST_KINDS);
    }

    /// An unknown kind, a missing field or a wrong type is refused, with
    /// what was wrong.
    #[wasm_bindgen_test]
    fn bad_requests_are_refused() {
        for (bad, why) in [
            (
                json!({"kind": "fly"}),
                "unknown kind `fly`, expected one of hello, load,",
            ),
            (json!({"kind": "load"}), "`text` must be a string"),
            (
                json!({"kind": "load", "txt": "x"}),
                "`text` must be a string",
            ),
            (
                json!({"kind": "cancel", "run": -1}),
                "`run` must be an integer in [0, 4294967295], not -1",
            ),
            (
                json!({"kind": "cancel", "run": 1.5}),
                "`run` must be an integer",
            ),
            (
                json!({"kind": "setParam", "name": "kp", "value": "big"}),
                "`value` must be a number",
            ),
            (
                json!({"kind": "hello", "name": "x", "version": 70000}),
                "`version` must be an integer in [0, 65535]",
            ),
            (json!({"text": "x"}), "`kind` must be a string"),
            (json!("load"), "a request is an object"),
        ] {
            let e = piezolab_web::bridge::encode_client(js(&bad), 1).unwrap_err();
            let msg = String::from(e.dyn_into::<js_sys::Error>().unwrap().message());
            assert!(
                msg.starts_with(&format!("not a lab request: {why}")),
                "{bad}: {msg}"
            );
        }
    }

    /// decodeServer gives the plain object of every message; a telemetry
    /// batch's values are a Float64Array with the values' bits.
    #[wasm_bindgen_test]
    fn decode_server_gives_plain_objects() {
        for (msg, want) in server_messages() {
            let o = piezolab_web::bridge::decode_server(&frame(&msg)).unwrap();
            let mut got = back(&o);
            if let ServerMsg::Telemetry { values, .. } = &msg {
                let v: Float64Array = get(&o, "values").dyn_into().unwrap();
                assert_eq!(v.to_vec(), *values);
                got.as_object_mut().unwrap().remove("values");
            }
            // Both sides through JS's JSON, which has one kind of number.
            assert_eq!(got, back(&js(&want)));
        }
        let values = [1.0, f64::NAN, -0.0, f64::NEG_INFINITY];
        let mut f = Vec::new();
        encode_telemetry(&mut f, 2, 0, 4, &values);
        // Through a Uint8Array, as bridge.js hands the socket's ArrayBuffer over.
        let u8s = Uint8Array::from(&f[..]);
        let o = piezolab_web::bridge::decode_server(&u8s.to_vec()).unwrap();
        let v: Float64Array = get(&o, "values").dyn_into().unwrap();
        let bits: Vec<u64> = v.to_vec().iter().map(|x| x.to_bits()).collect();
        assert_eq!(bits, values.map(f64::to_bits));
    }

    /// A bad frame throws core's message with the code a bridge would
    /// answer. An echoed request (what the bridge's stand-in for the session
    /// hub sends back) never decodes: its seq is refused on a push, its kind
    /// is a client kind.
    #[wasm_bindgen_test]
    fn bad_frames_throw_with_a_code() {
        let message = |e: JsValue| String::from(e.dyn_into::<js_sys::Error>().unwrap().message());
        let hello = |seq| {
            client_frame(
                seq,
                &ClientMsg::Hello {
                    version: 1,
                    name: "lab".into(),
                },
            )
        };
        let e = piezolab_web::bridge::decode_server(&hello(1)).unwrap_err();
        assert_eq!(get(&e, "code").as_string().unwrap(), "malformed");
        assert_eq!(message(e), "bad seq of a push (must be 0) at byte 4: 1");
        let e = piezolab_web::bridge::decode_server(&hello(0)).unwrap_err();
        assert_eq!(get(&e, "code").as_string().unwrap(), "unknownKind");
        assert_eq!(message(e), "unknown message kind 0x01 at byte 0");
        let e = piezolab_web::bridge::decode_server(&[0x82, 1, 0]).unwrap_err();
        assert_eq!(get(&e, "code").as_string().unwrap(), "truncated");
        assert_eq!(piezolab_web::bridge::protocol_version(), lab::VERSION);
    }
}
