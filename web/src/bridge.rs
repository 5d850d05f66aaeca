//! The lab protocol at the JS edge (the lab ⇄ `hw-bridge serve`): requests
//! from small JS objects, frames decoded into plain JS objects. Every byte
//! layout is core's (`piezolab_core::protocol::lab`, PROTOCOL.md); the JS
//! side never sees one.
//!
//! - `encodeClient({kind: "load", text}, seq)` → `Uint8Array`, one
//!   WebSocket binary message. Kinds: `hello` (`name`, optional `version`),
//!   `load` (`text`), `start`, `stop`, `estop`, `setParam` (`name`,
//!   `value`), `takeControl`, `release`, `heartbeat`, `queueStatus`,
//!   `cancel` (`run`), `tune` (`text`, optional `request`).
//! - `decodeServer(bytes)` → `{kind: "welcome" | "ack" | "error" | "role" |
//!   "queue" | "runStarted" | "telemetry" | "trip" | "timing" | "summary" |
//!   "paramSet" | "tuneProgress" | "tuneResult", …}` with core's field names; a telemetry batch's values are
//!   one `Float64Array` (row-major, `rows × cols`), copied out of the frame
//!   in one go. A frame that does not decode throws a JS `Error` with core's
//!   message and, as `code`, the error code a bridge would answer it with.
//!
//! Requests are read by [`request`]; the decoded objects are core's
//! serialisation of [`ServerMsg`] (and of a [`TelemetryView`] read in
//! place), so the native tests check them too.

use js_sys::{Float64Array, Reflect, Uint8Array};
use piezolab_core::protocol::DecodeError;
use piezolab_core::protocol::lab::{self, ClientMsg, ErrorCode, ServerMsg, TelemetryView};
use wasm_bindgen::prelude::*;

/// The request kinds, as JS names them (`{kind: "setParam", …}`), each the
/// [`ClientMsg`] of the same name.
pub const REQUEST_KINDS: [&str; 12] = [
    "hello",
    "load",
    "start",
    "stop",
    "estop",
    "setParam",
    "takeControl",
    "release",
    "heartbeat",
    "queueStatus",
    "cancel",
    "tune",
];

/// Reads a request from its JS object: `{kind: "hello", name, version?}`
/// (`version` defaults to [`lab::VERSION`]), `{kind: "load", text}`,
/// `{kind: "setParam", name, value}`, `{kind: "cancel", run}`,
/// `{kind: "tune", text, request?}` (`request`: core's `TuneRequest` as
/// JSON text, default `{}`), or `{kind}` alone for the others. Other
/// properties are ignored.
///
/// Read with `Reflect` rather than serde-wasm-bindgen, whose reader of a
/// tagged enum adds 35 KB to the module.
pub fn request(o: &JsValue) -> Result<ClientMsg, String> {
    if !o.is_object() {
        return Err("a request is an object {kind, …}".into());
    }
    let field = |k: &str| {
        Reflect::get(o, &k.into())
            .ok()
            .filter(|v| !v.is_undefined())
    };
    let string = |k: &str| {
        field(k)
            .and_then(|v| v.as_string())
            .ok_or_else(|| format!("`{k}` must be a string"))
    };
    let number = |k: &str| {
        field(k)
            .and_then(|v| v.as_f64())
            .ok_or_else(|| format!("`{k}` must be a number"))
    };
    let integer = |k: &str, max: u32| {
        number(k).and_then(|x| {
            if x.fract() == 0.0 && (0.0..=f64::from(max)).contains(&x) {
                Ok(x as u32)
            } else {
                Err(format!("`{k}` must be an integer in [0, {max}], not {x}"))
            }
        })
    };
    Ok(match string("kind")?.as_str() {
        "hello" => ClientMsg::Hello {
            version: match field("version") {
                Some(_) => integer("version", u16::MAX.into())? as u16,
                None => lab::VERSION,
            },
            name: string("name")?,
        },
        "load" => ClientMsg::Load {
            text: string("text")?,
        },
        "start" => ClientMsg::Start,
        "stop" => ClientMsg::Stop,
        "estop" => ClientMsg::EStop,
        "setParam" => ClientMsg::SetParam {
            name: string("name")?,
            value: number("value")?,
        },
        "takeControl" => ClientMsg::TakeControl,
        "release" => ClientMsg::Release,
        "heartbeat" => ClientMsg::Heartbeat,
        "queueStatus" => ClientMsg::QueueStatus,
        "cancel" => ClientMsg::Cancel {
            run: integer("run", u32::MAX)?,
        },
        "tune" => ClientMsg::Tune {
            text: string("text")?,
            request: match field("request") {
                Some(_) => string("request")?,
                None => "{}".into(),
            },
        },
        k => {
            return Err(format!(
                "unknown kind `{k}`, expected one of {}",
                REQUEST_KINDS.join(", ")
            ));
        }
    })
}

/// A frame that did not decode, as a JS `Error`: core's message, and as
/// `code` the name of the error code a bridge answers such a frame with.
fn decode_refusal(e: &DecodeError) -> JsValue {
    let err = js_sys::Error::new(&e.to_string());
    // Setting a property on a fresh Error object cannot fail.
    let _ = Reflect::set(
        &err,
        &"code".into(),
        &ErrorCode::of_decode_error(e).name().into(),
    );
    err.into()
}

/// The protocol version this build speaks (`lab::VERSION`).
#[wasm_bindgen(js_name = protocolVersion)]
pub fn protocol_version() -> u16 {
    lab::VERSION
}

/// Encodes a request (a small JS object, see the module doc) with header
/// `seq` as one frame. Throws on an unknown kind or a missing field.
#[wasm_bindgen(js_name = encodeClient)]
pub fn encode_client(msg: JsValue, seq: u32) -> Result<Vec<u8>, JsValue> {
    let m = request(&msg).map_err(|e| js_sys::Error::new(&format!("not a lab request: {e}")))?;
    let mut out = Vec::new();
    m.encode(seq, &mut out);
    Ok(out)
}

/// Decodes one frame from the bridge into a plain JS object (core's
/// serialisation of [`ServerMsg`]). A telemetry batch is read in place by core's
/// [`TelemetryView`] and its values copied out in one go into `values`, a
/// `Float64Array`. Throws a JS `Error` with `code` on a bad frame.
#[wasm_bindgen(js_name = decodeServer)]
pub fn decode_server(frame: &[u8]) -> Result<JsValue, JsValue> {
    if let Some(t) = TelemetryView::decode(frame).map_err(|e| decode_refusal(&e))? {
        let o = crate::to_js(&t)?;
        // One copy of the values' bytes into a fresh ArrayBuffer, viewed as
        // f64: the frame's values are IEEE-754 little-endian, which is how
        // every JS engine that runs this wasm lays out a Float64Array (wasm
        // memory is little-endian and wasm-bindgen's own f64 slices rely on
        // the same).
        let bytes = Uint8Array::from(t.as_le_bytes());
        let values = Float64Array::new(&bytes.buffer());
        let _ = Reflect::set(&o, &"values".into(), &values);
        return Ok(o);
    }
    let m = ServerMsg::decode(frame).map_err(|e| decode_refusal(&e))?;
    crate::to_js(&m)
}
