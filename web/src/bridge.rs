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
//! Requests are read by [`request`]; the decoded objects are [`ServerView`],
//! a plain serde type, so that the native tests check them too.

use js_sys::{Float64Array, Reflect, Uint8Array};
use piezolab_core::protocol::DecodeError;
use piezolab_core::protocol::lab::{
    self, ClientMsg, ErrorCode, Role, RunInfo, ServerMsg, StageFacts, TelemetryView,
};
use serde::Serialize;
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

/// A role as JS sees it.
fn role(r: Role) -> &'static str {
    match r {
        Role::Observer => "observer",
        Role::Controller => "controller",
    }
}

/// An error code as JS sees it (the names of PROTOCOL.md, camelCase).
pub fn code_name(c: ErrorCode) -> &'static str {
    match c {
        ErrorCode::Malformed => "malformed",
        ErrorCode::Truncated => "truncated",
        ErrorCode::TooLarge => "tooLarge",
        ErrorCode::UnknownKind => "unknownKind",
        ErrorCode::BadVersion => "badVersion",
        ErrorCode::OutOfOrder => "outOfOrder",
        ErrorCode::NotController => "notController",
        ErrorCode::Refused => "refused",
        ErrorCode::Busy => "busy",
        ErrorCode::NotFound => "notFound",
        ErrorCode::Internal => "internal",
        ErrorCode::Other(_) => "other",
    }
}

/// [`StageFacts`] as a JS object (core's field names).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StageView {
    /// The lowest output, V.
    pub u_min_v: f64,
    /// The highest output, V.
    pub u_max_v: f64,
    /// The output a parked stage holds, V.
    pub u_safe_v: f64,
    /// The slew limit, V/s.
    pub slew_v_per_s: f64,
    /// The lower travel limit, µm.
    pub y_min_um: f64,
    /// The upper travel limit, µm.
    pub y_max_um: f64,
    /// The shortest sample time served, s (0: a simulation).
    pub min_ts_s: f64,
}

impl From<&StageFacts> for StageView {
    fn from(s: &StageFacts) -> Self {
        Self {
            u_min_v: s.u_min_v,
            u_max_v: s.u_max_v,
            u_safe_v: s.u_safe_v,
            slew_v_per_s: s.slew_v_per_s,
            y_min_um: s.y_min_um,
            y_max_um: s.y_max_um,
            min_ts_s: s.min_ts_s,
        }
    }
}

/// [`RunInfo`] as a JS object. Counts of samples cross as JS numbers
/// (exact up to 2^53).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunView<'a> {
    /// The run's id.
    pub run: u32,
    /// The client that queued it.
    pub owner: u32,
    /// The controller kind, e.g. `pid`.
    pub controller_kind: &'a str,
    /// Its length, samples.
    pub samples: f64,
    /// Its sample time, s.
    pub ts_s: f64,
}

impl<'a> From<&'a RunInfo> for RunView<'a> {
    fn from(r: &'a RunInfo) -> Self {
        Self {
            run: r.run,
            owner: r.owner,
            controller_kind: &r.controller_kind,
            samples: r.samples as f64,
            ts_s: r.ts_s,
        }
    }
}

/// A server message as a plain JS object: `kind` is the [`ServerMsg`]
/// variant in camelCase, the fields are core's (see there for units and
/// meaning); `u64` counts are JS numbers (exact up to 2^53). A telemetry
/// batch's values are added beside these fields as `values`, a
/// `Float64Array` (see [`decode_server`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "camelCase")]
pub enum ServerView<'a> {
    /// [`ServerMsg::Welcome`].
    Welcome {
        /// The protocol version the bridge speaks.
        version: u16,
        /// This client's id.
        client: u32,
        /// `"observer"` or `"controller"`.
        role: &'static str,
        /// The backend, e.g. `sim:ps1h80`.
        backend: &'a str,
        /// The stage's limits.
        stage: StageView,
        /// The controller's watchdog, ms.
        watchdog_ms: u32,
        /// The largest frame the bridge accepts, bytes.
        max_frame: u32,
    },
    /// [`ServerMsg::Ack`].
    Ack {
        /// The request's seq.
        seq: u32,
    },
    /// [`ServerMsg::Error`].
    Error {
        /// The request's seq (0: a frame too short to carry one).
        seq: u32,
        /// The code's name ([`code_name`]), e.g. `"refused"`.
        code: &'static str,
        /// The code's number on the wire.
        code_value: u16,
        /// The key path at fault, or empty.
        path: &'a str,
        /// A message for people.
        message: &'a str,
    },
    /// [`ServerMsg::Role`].
    Role {
        /// `"observer"` or `"controller"`.
        role: &'static str,
    },
    /// [`ServerMsg::Queue`].
    Queue {
        /// The run on the stage, or null.
        running: Option<RunView<'a>>,
        /// The runs waiting, in order.
        waiting: Vec<RunView<'a>>,
    },
    /// [`ServerMsg::RunStarted`].
    RunStarted {
        /// The run's id.
        run: u32,
        /// Its length, samples.
        samples: f64,
        /// Its sample time, s.
        ts_s: f64,
        /// The telemetry columns: `y_d_um, y_um, u_v, e_um`, then the law's signals.
        columns: &'a [String],
    },
    /// [`ServerMsg::Telemetry`] without its values.
    Telemetry {
        /// The run's id.
        run: u32,
        /// The sample index of the first row.
        first_k: f64,
        /// Values per row.
        cols: u8,
        /// Rows (samples) in the batch.
        rows: usize,
    },
    /// [`ServerMsg::Trip`].
    Trip {
        /// The run's id.
        run: u32,
        /// The sample at which it tripped.
        k: f64,
        /// The trip reason's code (core's `safety::TripReason`).
        reason: u16,
        /// What happened, for people.
        message: &'a str,
    },
    /// [`ServerMsg::Timing`].
    Timing {
        /// The run's id.
        run: u32,
        /// The loop rate, Hz.
        rate_hz: f64,
        /// Median period jitter, µs.
        p50_us: f64,
        /// 99th percentile, µs.
        p99_us: f64,
        /// 99.9th percentile, µs.
        p999_us: f64,
        /// Largest, µs.
        max_us: f64,
        /// Periods that overran their deadline.
        overruns: f64,
        /// Samples measured.
        samples: f64,
    },
    /// [`ServerMsg::Summary`].
    Summary {
        /// The run's id.
        run: u32,
        /// The `hw-bridge run --json` object, as text.
        json: &'a str,
    },
    /// [`ServerMsg::ParamSet`].
    ParamSet {
        /// The run's id.
        run: u32,
        /// The parameter's name.
        name: &'a str,
        /// Its new value.
        value: f64,
        /// true: changed live; false: the law was rebuilt.
        live: bool,
    },
    /// [`ServerMsg::TuneProgress`].
    TuneProgress {
        /// The tuning's run id.
        run: u32,
        /// Iterations done (0: the initial evaluation).
        iteration: u32,
        /// Iterations in all.
        iterations: u32,
        /// Particle runs so far.
        evaluations: u32,
        /// The best cost so far.
        best_cost: f64,
    },
    /// [`ServerMsg::TuneResult`].
    TuneResult {
        /// The tuning's run id.
        run: u32,
        /// `hw-bridge tune --json`'s object, as text.
        json: &'a str,
    },
}

/// The JS view of a decoded message.
pub fn view(m: &ServerMsg) -> ServerView<'_> {
    match m {
        ServerMsg::Welcome {
            version,
            client,
            role: r,
            backend,
            stage,
            watchdog_ms,
            max_frame,
        } => ServerView::Welcome {
            version: *version,
            client: *client,
            role: role(*r),
            backend,
            stage: stage.into(),
            watchdog_ms: *watchdog_ms,
            max_frame: *max_frame,
        },
        ServerMsg::Ack { seq } => ServerView::Ack { seq: *seq },
        ServerMsg::Error {
            seq,
            code,
            path,
            message,
        } => ServerView::Error {
            seq: *seq,
            code: code_name(*code),
            code_value: code.code(),
            path,
            message,
        },
        ServerMsg::Role { role: r } => ServerView::Role { role: role(*r) },
        ServerMsg::Queue { running, waiting } => ServerView::Queue {
            running: running.as_ref().map(RunView::from),
            waiting: waiting.iter().map(RunView::from).collect(),
        },
        ServerMsg::RunStarted {
            run,
            samples,
            ts_s,
            columns,
        } => ServerView::RunStarted {
            run: *run,
            samples: *samples as f64,
            ts_s: *ts_s,
            columns,
        },
        ServerMsg::Telemetry {
            run,
            first_k,
            cols,
            values,
        } => ServerView::Telemetry {
            run: *run,
            first_k: *first_k as f64,
            cols: *cols,
            rows: values.len() / usize::from((*cols).max(1)),
        },
        ServerMsg::Trip {
            run,
            k,
            reason,
            message,
        } => ServerView::Trip {
            run: *run,
            k: *k as f64,
            reason: *reason,
            message,
        },
        ServerMsg::Timing {
            run,
            rate_hz,
            p50_us,
            p99_us,
            p999_us,
            max_us,
            overruns,
            samples,
        } => ServerView::Timing {
            run: *run,
            rate_hz: *rate_hz,
            p50_us: *p50_us,
            p99_us: *p99_us,
            p999_us: *p999_us,
            max_us: *max_us,
            overruns: *overruns as f64,
            samples: *samples as f64,
        },
        ServerMsg::Summary { run, json } => ServerView::Summary { run: *run, json },
        ServerMsg::ParamSet {
            run,
            name,
            value,
            live,
        } => ServerView::ParamSet {
            run: *run,
            name,
            value: *value,
            live: *live,
        },
        ServerMsg::TuneProgress {
            run,
            iteration,
            iterations,
            evaluations,
            best_cost,
        } => ServerView::TuneProgress {
            run: *run,
            iteration: *iteration,
            iterations: *iterations,
            evaluations: *evaluations,
            best_cost: *best_cost,
        },
        ServerMsg::TuneResult { run, json } => ServerView::TuneResult { run: *run, json },
    }
}

/// The JS view of a telemetry batch decoded in place (its values go
/// separately, see [`decode_server`]).
pub fn telemetry_view(t: &TelemetryView<'_>) -> ServerView<'static> {
    ServerView::Telemetry {
        run: t.run,
        first_k: t.first_k as f64,
        cols: t.cols,
        rows: t.rows(),
    }
}

/// A frame that did not decode, as a JS `Error`: core's message, and as
/// `code` the name of the error code a bridge answers such a frame with.
fn decode_refusal(e: &DecodeError) -> JsValue {
    let err = js_sys::Error::new(&e.to_string());
    // Setting a property on a fresh Error object cannot fail.
    let _ = Reflect::set(
        &err,
        &"code".into(),
        &code_name(ErrorCode::of_decode_error(e)).into(),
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

/// Decodes one frame from the bridge into a plain JS object (see
/// [`ServerView`]). A telemetry batch is read in place by core's
/// [`TelemetryView`] and its values copied out in one go into `values`, a
/// `Float64Array`. Throws a JS `Error` with `code` on a bad frame.
#[wasm_bindgen(js_name = decodeServer)]
pub fn decode_server(frame: &[u8]) -> Result<JsValue, JsValue> {
    if let Some(t) = TelemetryView::decode(frame).map_err(|e| decode_refusal(&e))? {
        let o = crate::to_js(&telemetry_view(&t))?;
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
    crate::to_js(&view(&m))
}
