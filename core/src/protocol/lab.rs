//! The lab protocol: the lab (browser) ⇄ the bridge, one WebSocket binary
//! message per frame. Byte layouts, kinds and rules: see the module
//! [`protocol`](super) documentation (PROTOCOL.md).
//!
//! Every frame starts with the 8-byte header `u8 kind, u8 version, u16
//! reserved (0), u32 seq`. A client chooses `seq` for each request; the
//! bridge answers every request with exactly one [`ServerMsg::Ack`] or
//! [`ServerMsg::Error`] carrying that `seq` in its header, after any state
//! messages the request caused. Every other server message is a push and
//! carries `seq` 0.

use alloc::borrow::ToOwned;
use alloc::string::{String, ToString};
use alloc::vec::Vec;

use serde::Serialize;
use serde::ser::{SerializeMap, Serializer};

use super::wire::{DecodeError, Prefix, Reader, Writer};
use crate::error::ConfigError;
use crate::stage::{StageInfo, StageLimits, StageTiming};

/// The protocol version this code speaks (the header's `version` byte and
/// [`ClientMsg::Hello`]'s `version`).
pub const VERSION: u16 = 1;

/// The largest frame either end accepts, bytes (8 MiB: an experiment text
/// may carry a long recorded reference).
pub const MAX_FRAME: usize = 8 * 1024 * 1024;

/// Header length, bytes.
pub const HEADER_LEN: usize = 8;

/// The offset of the first value in a telemetry frame: a multiple of 8, so
/// a JavaScript client can view the values in place as a `Float64Array`
/// over the message's `ArrayBuffer`.
pub const TELEMETRY_VALUES_OFFSET: usize = 32;

/// The longest client name or backend description, bytes.
pub const MAX_NAME: usize = 256;
/// The longest parameter name, controller kind, column name or key path, bytes.
pub const MAX_KEY: usize = 256;
/// The longest error or trip message, bytes.
pub const MAX_MESSAGE: usize = 4096;
/// The longest experiment text or summary JSON, bytes (whatever fits a frame).
pub const MAX_TEXT: usize = MAX_FRAME - HEADER_LEN - 8;
/// The most runs a queue message lists.
pub const MAX_QUEUE: usize = 4096;
/// The most columns a run has (telemetry's `cols` is a `u8`).
pub const MAX_COLUMNS: usize = u8::MAX as usize;

/// What a client may do with the stage. Serialises as `"observer"` or
/// `"controller"`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Watches telemetry, may queue experiments and trip the e-stop.
    Observer,
    /// Drives the stage: start, stop, live parameters; feeds the watchdog.
    Controller,
}

impl Role {
    fn code(self) -> u8 {
        match self {
            Self::Observer => 0,
            Self::Controller => 1,
        }
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let at = r.position();
        match r.u8()? {
            0 => Ok(Self::Observer),
            1 => Ok(Self::Controller),
            v => Err(DecodeError::BadValue {
                what: "role",
                value: v.into(),
                at,
            }),
        }
    }
}

/// Why the bridge refused a request ([`ServerMsg::Error`]'s `code`, a `u16`
/// on the wire).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorCode {
    /// 1: the frame could not be decoded (bad UTF-8, bad flag, trailing bytes…).
    Malformed,
    /// 2: the frame ended inside a field.
    Truncated,
    /// 3: the frame, a string or a count is above its maximum.
    TooLarge,
    /// 4: a message kind this end does not know.
    UnknownKind,
    /// 5: a protocol version this end does not speak.
    BadVersion,
    /// 6: a request out of order, e.g. anything before `Hello`.
    OutOfOrder,
    /// 7: a request only the controlling client may make.
    NotController,
    /// 8: a bad experiment or parameter; `path` and `message` come from
    /// core's [`ConfigError`].
    Refused,
    /// 9: the stage is busy (e.g. another client controls it).
    Busy,
    /// 10: no such run or parameter.
    NotFound,
    /// 11: the bridge failed (the message says how); the request may be retried.
    Internal,
    /// A code this version does not know (kept, never a decode failure).
    /// Constructing it with a known code decodes as the named variant.
    Other(u16),
}

impl ErrorCode {
    /// The code on the wire.
    pub const fn code(self) -> u16 {
        match self {
            Self::Malformed => 1,
            Self::Truncated => 2,
            Self::TooLarge => 3,
            Self::UnknownKind => 4,
            Self::BadVersion => 5,
            Self::OutOfOrder => 6,
            Self::NotController => 7,
            Self::Refused => 8,
            Self::Busy => 9,
            Self::NotFound => 10,
            Self::Internal => 11,
            Self::Other(c) => c,
        }
    }

    /// The code for a wire value; unknown values give [`ErrorCode::Other`].
    pub const fn from_code(code: u16) -> Self {
        match code {
            1 => Self::Malformed,
            2 => Self::Truncated,
            3 => Self::TooLarge,
            4 => Self::UnknownKind,
            5 => Self::BadVersion,
            6 => Self::OutOfOrder,
            7 => Self::NotController,
            8 => Self::Refused,
            9 => Self::Busy,
            10 => Self::NotFound,
            11 => Self::Internal,
            c => Self::Other(c),
        }
    }

    /// The code's name as the lab's JavaScript reads it (PROTOCOL.md's names,
    /// camelCase); `"other"` for a code this version does not know.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Malformed => "malformed",
            Self::Truncated => "truncated",
            Self::TooLarge => "tooLarge",
            Self::UnknownKind => "unknownKind",
            Self::BadVersion => "badVersion",
            Self::OutOfOrder => "outOfOrder",
            Self::NotController => "notController",
            Self::Refused => "refused",
            Self::Busy => "busy",
            Self::NotFound => "notFound",
            Self::Internal => "internal",
            Self::Other(_) => "other",
        }
    }

    /// The code that answers a frame that failed to decode.
    pub const fn of_decode_error(err: &DecodeError) -> Self {
        match err {
            DecodeError::Truncated { .. } => Self::Truncated,
            DecodeError::TooLarge { .. } => Self::TooLarge,
            DecodeError::UnknownKind { .. } => Self::UnknownKind,
            DecodeError::BadVersion { .. } => Self::BadVersion,
            DecodeError::BadUtf8 { .. }
            | DecodeError::BadValue { .. }
            | DecodeError::TrailingBytes { .. }
            | DecodeError::Checksum { .. }
            | DecodeError::Cobs { .. } => Self::Malformed,
        }
    }
}

/// An error code serialises as two keys, its [`ErrorCode::name`] as
/// `code` and its number as `code_value`: the fields it gives
/// [`ServerMsg::Error`]'s object.
impl Serialize for ErrorCode {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(2))?;
        m.serialize_entry("code", self.name())?;
        m.serialize_entry("code_value", &self.code())?;
        m.end()
    }
}

/// A count as a JS number (an f64: exact up to 2^53), never refused.
fn js_number<S: Serializer>(x: &u64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_f64(*x as f64)
}

/// The stage's facts as the lab needs them ([`ServerMsg::Welcome`]): its
/// limits (their keys flattened into this object) and the shortest sample
/// time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct StageFacts {
    /// The stage's limits.
    #[serde(flatten)]
    pub limits: StageLimits,
    /// The shortest sample time the backend serves, s (0: a simulation, any Ts).
    pub min_ts_s: f64,
}

impl StageFacts {
    /// The facts of a stage, from the [`StageInfo`] its backend reports; a
    /// device-paced stage's `min_ts_s` is its sample time.
    pub fn from_info(info: &StageInfo) -> Self {
        Self {
            limits: info.limits,
            min_ts_s: match info.timing {
                StageTiming::Simulated => 0.0,
                StageTiming::HostPaced { min_ts_s } => min_ts_s,
                StageTiming::DevicePaced { ts_s } => ts_s,
            },
        }
    }

    fn write(&self, w: &mut Writer<'_>) {
        let l = &self.limits;
        for v in [
            l.u_min_v,
            l.u_max_v,
            l.u_safe_v,
            l.slew_v_per_s,
            l.y_min_um,
            l.y_max_um,
            self.min_ts_s,
        ] {
            w.f64(v);
        }
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(Self {
            limits: StageLimits {
                u_min_v: r.f64()?,
                u_max_v: r.f64()?,
                u_safe_v: r.f64()?,
                slew_v_per_s: r.f64()?,
                y_min_um: r.f64()?,
                y_max_um: r.f64()?,
            },
            min_ts_s: r.f64()?,
        })
    }
}

/// One run in the queue ([`ServerMsg::Queue`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunInfo {
    /// The run's id, unique for the bridge's lifetime.
    pub run: u32,
    /// The client that queued it.
    pub owner: u32,
    /// The controller kind, e.g. `ppf-dsmc`.
    pub controller_kind: String,
    /// Its length, samples.
    #[serde(serialize_with = "js_number")]
    pub samples: u64,
    /// Its sample time, s.
    pub ts_s: f64,
}

/// The fewest wire bytes a [`RunInfo`] takes (its string empty).
const RUN_INFO_MIN: usize = 4 + 4 + 4 + 8 + 8;

impl RunInfo {
    fn write(&self, w: &mut Writer<'_>) {
        w.u32(self.run);
        w.u32(self.owner);
        w.str(Prefix::U32, &self.controller_kind);
        w.u64(self.samples);
        w.f64(self.ts_s);
    }

    fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(Self {
            run: r.u32()?,
            owner: r.u32()?,
            controller_kind: r.str(Prefix::U32, "controller kind", MAX_KEY)?.to_owned(),
            samples: r.u64()?,
            ts_s: r.f64()?,
        })
    }
}

/// A message from a lab client to the bridge.
///
/// ```
/// use piezolab_core::protocol::lab::{ClientMsg, ServerMsg};
///
/// // A request is one frame; decoding gives back its seq and itself.
/// let m = ClientMsg::SetParam { name: "kp".into(), value: 0.2 };
/// let mut frame = Vec::new();
/// m.encode(7, &mut frame);
/// assert_eq!(ClientMsg::decode(&frame), Ok((7, m)));
/// // A bridge's answer, the same way; a cut frame is refused, not guessed.
/// let ack = ServerMsg::Ack { seq: 7 };
/// let mut frame = Vec::new();
/// ack.encode(&mut frame);
/// assert_eq!(ServerMsg::decode(&frame), Ok(ack));
/// assert!(ServerMsg::decode(&frame[..frame.len() - 1]).is_err());
/// ```
#[derive(Clone, Debug, PartialEq)]
pub enum ClientMsg {
    /// 0x01: the first message of a connection.
    Hello {
        /// The protocol version the client speaks ([`VERSION`]).
        version: u16,
        /// A name for the bridge's log and the queue, e.g. `lab 3`.
        name: String,
    },
    /// 0x02: an experiment file (TOML or JSON, the shared experiment format),
    /// validated by the bridge through core and appended to the queue.
    Load {
        /// The file's text.
        text: String,
    },
    /// 0x03: run the queue (or resume it after `Stop`). Controller only.
    Start,
    /// 0x04: stop the current run (ramp to the safe output, park) and pause
    /// the queue. Controller only.
    Stop,
    /// 0x05: emergency stop, from any client: trips the loop at the next sample.
    EStop,
    /// 0x06: change a parameter of the running law, validated by its
    /// `ParamSpec`. Controller only.
    SetParam {
        /// The parameter's name, as in the law's `ParamSpec`.
        name: String,
        /// The new value, in the parameter's unit.
        value: f64,
    },
    /// 0x07: ask to control the stage.
    TakeControl,
    /// 0x08: give control up.
    Release,
    /// 0x09: feeds the controlling client's watchdog.
    Heartbeat,
    /// 0x0A: ask for a [`ServerMsg::Queue`].
    QueueStatus,
    /// 0x0B: drop a queued run (its owner or the controller).
    Cancel {
        /// The run's id.
        run: u32,
    },
    /// 0x0C: queue a PSO tuning (4.26)–(4.32) of the experiment's controller
    /// on the bridge's stage: every particle is a real run (the lab's PSO
    /// tab on a stage). Queued and run like a `Load`.
    Tune {
        /// The experiment file (TOML or JSON).
        text: String,
        /// The tuning request as JSON (core's `tune::TuneRequest`:
        /// population, iterations, objective, seed, c1, c2, params with
        /// ranges, start_from_file); `{}` for the defaults.
        request: String,
    },
}

/// A message from the bridge to a lab client.
///
/// It serialises as the plain object the lab's JavaScript reads (web's
/// `decodeServer`): `kind` the variant in camelCase, the fields as here,
/// counts (`u64`) as JS numbers, an error's code as its name `code` and
/// number `code_value`, a telemetry batch as its `rows` without its values
/// (the lab takes those in one typed array, see [`TelemetryView`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "camelCase")]
pub enum ServerMsg {
    /// 0x81: the answer to `Hello` (a push: seq 0; the `Ack` follows).
    Welcome {
        /// The protocol version the bridge speaks.
        version: u16,
        /// This client's id.
        client: u32,
        /// This client's role.
        role: Role,
        /// The backend, e.g. `sim:ps1h80` or `serial:/dev/ttyACM0`.
        backend: String,
        /// The stage's limits.
        stage: StageFacts,
        /// The controller's watchdog: silent this long while driving trips the loop, ms.
        watchdog_ms: u32,
        /// The largest frame the bridge accepts, bytes.
        max_frame: u32,
    },
    /// 0x82: the request with this `seq` was done.
    Ack {
        /// The request's seq (in the header).
        seq: u32,
    },
    /// 0x83: the request with this `seq` was refused (seq 0: a frame too short to carry one).
    Error {
        /// The request's seq (in the header).
        seq: u32,
        /// Why.
        #[serde(flatten)]
        code: ErrorCode,
        /// The key path at fault (e.g. `controller.lambda`), or empty.
        path: String,
        /// A message for people.
        message: String,
    },
    /// 0x84: this client's role changed.
    Role {
        /// The new role.
        role: Role,
    },
    /// 0x85: the queue (after `QueueStatus`, and whenever it changes).
    Queue {
        /// The run on the stage, if any.
        running: Option<RunInfo>,
        /// The runs waiting, in order.
        waiting: Vec<RunInfo>,
    },
    /// 0x86: a run began; telemetry follows.
    RunStarted {
        /// The run's id.
        run: u32,
        /// Its length, samples.
        #[serde(serialize_with = "js_number")]
        samples: u64,
        /// Its sample time, s.
        ts_s: f64,
        /// The telemetry columns: `y_d_um, y_um, u_v, e_um`, then the law's signals.
        columns: Vec<String>,
    },
    /// 0x87: a batch of samples, row-major: row `r` is sample `first_k + r`.
    #[serde(serialize_with = "telemetry_object")]
    Telemetry {
        /// The run's id.
        run: u32,
        /// The sample index of the first row.
        #[serde(serialize_with = "js_number")]
        first_k: u64,
        /// Values per row (≥ 1), the run's column count.
        cols: u8,
        /// `rows · cols` values; `values.len()` is a multiple of `cols`.
        values: Vec<f64>,
    },
    /// 0x88: the loop tripped: the output ramps to the safe value and the stage parks.
    Trip {
        /// The run's id.
        run: u32,
        /// The sample at which it tripped.
        #[serde(serialize_with = "js_number")]
        k: u64,
        /// The trip reason's code (core's `safety::TripReason`).
        reason: u16,
        /// What happened, for people.
        message: String,
    },
    /// 0x89: the real-time loop's timing so far.
    Timing {
        /// The run's id.
        run: u32,
        /// The loop rate, Hz.
        rate_hz: f64,
        /// Median period jitter, µs.
        p50_us: f64,
        /// 99th percentile period jitter, µs.
        p99_us: f64,
        /// 99.9th percentile period jitter, µs.
        p999_us: f64,
        /// Largest period jitter, µs.
        max_us: f64,
        /// Periods that overran their deadline.
        #[serde(serialize_with = "js_number")]
        overruns: u64,
        /// Samples measured.
        #[serde(serialize_with = "js_number")]
        samples: u64,
    },
    /// 0x8A: a run ended; its summary.
    Summary {
        /// The run's id.
        run: u32,
        /// The `hw-bridge run --json` object, as text.
        json: String,
    },
    /// 0x8B: a parameter of a run's law changed.
    ParamSet {
        /// The run's id.
        run: u32,
        /// The parameter's name.
        name: String,
        /// Its new value.
        value: f64,
        /// true: changed live; false: the law was rebuilt and its state reset.
        live: bool,
    },
    /// 0x8C: a tuning's progress, after each iteration.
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
    /// 0x8D: a tuning's result as JSON (`hw-bridge tune --json`'s object).
    TuneResult {
        /// The tuning's run id.
        run: u32,
        /// The result.
        json: String,
    },
}

/// What a telemetry batch's object says of it: the same from a decoded
/// [`ServerMsg::Telemetry`] and from a [`TelemetryView`] read in place.
#[derive(Serialize)]
struct TelemetryHead {
    run: u32,
    #[serde(serialize_with = "js_number")]
    first_k: u64,
    cols: u8,
    rows: usize,
}

/// [`ServerMsg::Telemetry`]'s object (its `kind` is the enum's tag).
fn telemetry_object<S: Serializer>(
    run: &u32,
    first_k: &u64,
    cols: &u8,
    values: &[f64],
    s: S,
) -> Result<S::Ok, S::Error> {
    TelemetryHead {
        run: *run,
        first_k: *first_k,
        cols: *cols,
        rows: values.len() / usize::from((*cols).max(1)),
    }
    .serialize(s)
}

/// A telemetry batch read in place serialises as [`ServerMsg::Telemetry`]'s
/// object: `{kind: "telemetry", run, first_k, cols, rows}`.
impl Serialize for TelemetryView<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        #[derive(Serialize)]
        #[serde(tag = "kind", rename_all = "camelCase")]
        enum Tagged {
            Telemetry(TelemetryHead),
        }
        Tagged::Telemetry(TelemetryHead {
            run: self.run,
            first_k: self.first_k,
            cols: self.cols,
            rows: self.rows(),
        })
        .serialize(s)
    }
}

mod kind {
    pub const HELLO: u8 = 0x01;
    pub const LOAD: u8 = 0x02;
    pub const START: u8 = 0x03;
    pub const STOP: u8 = 0x04;
    pub const ESTOP: u8 = 0x05;
    pub const SET_PARAM: u8 = 0x06;
    pub const TAKE_CONTROL: u8 = 0x07;
    pub const RELEASE: u8 = 0x08;
    pub const HEARTBEAT: u8 = 0x09;
    pub const QUEUE_STATUS: u8 = 0x0A;
    pub const CANCEL: u8 = 0x0B;
    pub const TUNE: u8 = 0x0C;

    pub const WELCOME: u8 = 0x81;
    pub const ACK: u8 = 0x82;
    pub const ERROR: u8 = 0x83;
    pub const ROLE: u8 = 0x84;
    pub const QUEUE: u8 = 0x85;
    pub const RUN_STARTED: u8 = 0x86;
    pub const TELEMETRY: u8 = 0x87;
    pub const TRIP: u8 = 0x88;
    pub const TIMING: u8 = 0x89;
    pub const SUMMARY: u8 = 0x8A;
    pub const PARAM_SET: u8 = 0x8B;
    pub const TUNE_PROGRESS: u8 = 0x8C;
    pub const TUNE_RESULT: u8 = 0x8D;
}

fn header(w: &mut Writer<'_>, kind: u8, seq: u32) {
    w.u8(kind);
    w.u8(VERSION as u8);
    w.u16(0);
    w.u32(seq);
}

/// Reads and checks the header: size, version, reserved bytes. Returns the
/// kind and seq; the reader stands at the payload.
fn read_header(r: &mut Reader<'_>, frame_len: usize) -> Result<(u8, u32), DecodeError> {
    if frame_len > MAX_FRAME {
        return Err(DecodeError::TooLarge {
            what: "lab frame",
            len: frame_len,
            max: MAX_FRAME,
            at: 0,
        });
    }
    let kind = r.u8()?;
    let version = r.u8()?;
    if u16::from(version) != VERSION {
        return Err(DecodeError::BadVersion {
            got: version.into(),
            want: VERSION,
        });
    }
    let at = r.position();
    let reserved = r.u16()?;
    if reserved != 0 {
        return Err(DecodeError::BadValue {
            what: "reserved header bytes",
            value: reserved.into(),
            at,
        });
    }
    let seq = r.u32()?;
    Ok((kind, seq))
}

/// An [`ServerMsg::Error`] reply to request `seq` (0: a push), naming the
/// key `path` at fault (or empty): what every end refuses with.
pub fn error(seq: u32, code: ErrorCode, path: &str, message: &str) -> ServerMsg {
    ServerMsg::Error {
        seq,
        code,
        path: path.into(),
        message: message.into(),
    }
}

/// A [`ServerMsg::Timing`] push of run `run`: its timing so far as core's
/// summary says it, over `samples` periods measured.
pub fn timing(run: u32, t: &crate::runner::TimingSummary, samples: u64) -> ServerMsg {
    ServerMsg::Timing {
        run,
        rate_hz: t.rate_hz,
        p50_us: t.jitter_us.p50,
        p99_us: t.jitter_us.p99,
        p999_us: t.jitter_us.p999,
        max_us: t.jitter_us.max,
        overruns: t.overruns,
        samples,
    }
}

/// True for a `Load` or `Tune` frame, read from its header alone: the
/// requests that carry a whole experiment file, which an end with a
/// real-time loop (a board) may refuse cheaply while a run is live rather
/// than copy and parse the file beside its sample clock.
pub fn carries_file(frame: &[u8]) -> bool {
    matches!(frame.first(), Some(&kind::LOAD | &kind::TUNE))
}

/// The `seq` of a frame's header, or 0 if it is too short to have one: the
/// seq an error reply to a frame that failed to decode echoes.
pub fn seq_of(frame: &[u8]) -> u32 {
    match frame.get(4..8) {
        Some(&[a, b, c, d]) => u32::from_le_bytes([a, b, c, d]),
        _ => 0,
    }
}

/// The reply to a frame that failed to decode: an [`ServerMsg::Error`] with
/// the code of [`ErrorCode::of_decode_error`] and the error's text, so every
/// end answers a bad frame the same way (the connection stays up). `seq` is
/// [`seq_of`] the frame.
pub fn error_reply(seq: u32, err: &DecodeError) -> ServerMsg {
    ServerMsg::Error {
        seq,
        code: ErrorCode::of_decode_error(err),
        path: String::new(),
        message: err.to_string(),
    }
}

/// The reply to an experiment or parameter that core refused: an
/// [`ErrorCode::Refused`] with the error's key path and its text.
pub fn refusal(seq: u32, err: &ConfigError) -> ServerMsg {
    ServerMsg::Error {
        seq,
        code: ErrorCode::Refused,
        path: err.path().to_owned(),
        message: err.to_string(),
    }
}

fn string(r: &mut Reader<'_>, what: &'static str, max: usize) -> Result<String, DecodeError> {
    r.str(Prefix::U32, what, max).map(ToOwned::to_owned)
}

impl ClientMsg {
    fn kind(&self) -> u8 {
        match self {
            Self::Hello { .. } => kind::HELLO,
            Self::Load { .. } => kind::LOAD,
            Self::Start => kind::START,
            Self::Stop => kind::STOP,
            Self::EStop => kind::ESTOP,
            Self::SetParam { .. } => kind::SET_PARAM,
            Self::TakeControl => kind::TAKE_CONTROL,
            Self::Release => kind::RELEASE,
            Self::Heartbeat => kind::HEARTBEAT,
            Self::QueueStatus => kind::QUEUE_STATUS,
            Self::Cancel { .. } => kind::CANCEL,
            Self::Tune { .. } => kind::TUNE,
        }
    }

    /// Appends the frame of this request with header `seq` to `out`.
    pub fn encode(&self, seq: u32, out: &mut Vec<u8>) {
        let mut w = Writer::new(out);
        header(&mut w, self.kind(), seq);
        match self {
            Self::Hello { version, name } => {
                w.u16(*version);
                w.str(Prefix::U32, name);
            }
            Self::Load { text } => w.str(Prefix::U32, text),
            Self::SetParam { name, value } => {
                w.str(Prefix::U32, name);
                w.f64(*value);
            }
            Self::Cancel { run } => w.u32(*run),
            Self::Tune { text, request } => {
                w.str(Prefix::U32, text);
                w.str(Prefix::U32, request);
            }
            Self::Start
            | Self::Stop
            | Self::EStop
            | Self::TakeControl
            | Self::Release
            | Self::Heartbeat
            | Self::QueueStatus => {}
        }
    }

    /// Decodes one frame into its header `seq` and the request. Never
    /// panics; allocates only for the strings the frame carries.
    pub fn decode(frame: &[u8]) -> Result<(u32, Self), DecodeError> {
        let mut r = Reader::new(frame);
        let (kind, seq) = read_header(&mut r, frame.len())?;
        let msg = match kind {
            kind::HELLO => Self::Hello {
                version: r.u16()?,
                name: string(&mut r, "client name", MAX_NAME)?,
            },
            kind::LOAD => Self::Load {
                text: string(&mut r, "experiment text", MAX_TEXT)?,
            },
            kind::START => Self::Start,
            kind::STOP => Self::Stop,
            kind::ESTOP => Self::EStop,
            kind::SET_PARAM => Self::SetParam {
                name: string(&mut r, "parameter name", MAX_KEY)?,
                value: r.f64()?,
            },
            kind::TAKE_CONTROL => Self::TakeControl,
            kind::RELEASE => Self::Release,
            kind::HEARTBEAT => Self::Heartbeat,
            kind::QUEUE_STATUS => Self::QueueStatus,
            kind::CANCEL => Self::Cancel { run: r.u32()? },
            kind::TUNE => Self::Tune {
                text: string(&mut r, "experiment text", MAX_TEXT)?,
                request: string(&mut r, "tuning request", MAX_MESSAGE)?,
            },
            kind => return Err(DecodeError::UnknownKind { kind, at: 0 }),
        };
        r.finish()?;
        Ok((seq, msg))
    }
}

impl ServerMsg {
    fn kind(&self) -> u8 {
        match self {
            Self::Welcome { .. } => kind::WELCOME,
            Self::Ack { .. } => kind::ACK,
            Self::Error { .. } => kind::ERROR,
            Self::Role { .. } => kind::ROLE,
            Self::Queue { .. } => kind::QUEUE,
            Self::RunStarted { .. } => kind::RUN_STARTED,
            Self::Telemetry { .. } => kind::TELEMETRY,
            Self::Trip { .. } => kind::TRIP,
            Self::Timing { .. } => kind::TIMING,
            Self::Summary { .. } => kind::SUMMARY,
            Self::ParamSet { .. } => kind::PARAM_SET,
            Self::TuneProgress { .. } => kind::TUNE_PROGRESS,
            Self::TuneResult { .. } => kind::TUNE_RESULT,
        }
    }

    /// The header `seq`: the request's for `Ack` and `Error`, 0 for a push.
    pub fn seq(&self) -> u32 {
        match self {
            Self::Ack { seq } | Self::Error { seq, .. } => *seq,
            _ => 0,
        }
    }

    /// Appends this message's frame to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        if let Self::Telemetry {
            run,
            first_k,
            cols,
            values,
        } = self
        {
            return encode_telemetry(out, *run, *first_k, *cols, values);
        }
        let mut w = Writer::new(out);
        header(&mut w, self.kind(), self.seq());
        match self {
            Self::Welcome {
                version,
                client,
                role,
                backend,
                stage,
                watchdog_ms,
                max_frame,
            } => {
                w.u16(*version);
                w.u32(*client);
                w.u8(role.code());
                w.str(Prefix::U32, backend);
                stage.write(&mut w);
                w.u32(*watchdog_ms);
                w.u32(*max_frame);
            }
            Self::Ack { .. } => {}
            Self::Error {
                code,
                path,
                message,
                ..
            } => {
                w.u16(code.code());
                w.str(Prefix::U32, path);
                w.str(Prefix::U32, message);
            }
            Self::Role { role } => w.u8(role.code()),
            Self::Queue { running, waiting } => {
                match running {
                    Some(run) => {
                        w.u8(1);
                        run.write(&mut w);
                    }
                    None => w.u8(0),
                }
                w.len(Prefix::U32, waiting.len());
                for run in waiting {
                    run.write(&mut w);
                }
            }
            Self::RunStarted {
                run,
                samples,
                ts_s,
                columns,
            } => {
                w.u32(*run);
                w.u64(*samples);
                w.f64(*ts_s);
                w.len(Prefix::U32, columns.len());
                for c in columns {
                    w.str(Prefix::U32, c);
                }
            }
            Self::Trip {
                run,
                k,
                reason,
                message,
            } => {
                w.u32(*run);
                w.u64(*k);
                w.u16(*reason);
                w.str(Prefix::U32, message);
            }
            Self::Timing {
                run,
                rate_hz,
                p50_us,
                p99_us,
                p999_us,
                max_us,
                overruns,
                samples,
            } => {
                w.u32(*run);
                for v in [rate_hz, p50_us, p99_us, p999_us, max_us] {
                    w.f64(*v);
                }
                w.u64(*overruns);
                w.u64(*samples);
            }
            Self::Summary { run, json } => {
                w.u32(*run);
                w.str(Prefix::U32, json);
            }
            Self::TuneProgress {
                run,
                iteration,
                iterations,
                evaluations,
                best_cost,
            } => {
                w.u32(*run);
                w.u32(*iteration);
                w.u32(*iterations);
                w.u32(*evaluations);
                w.f64(*best_cost);
            }
            Self::TuneResult { run, json } => {
                w.u32(*run);
                w.str(Prefix::U32, json);
            }
            Self::ParamSet {
                run,
                name,
                value,
                live,
            } => {
                w.u32(*run);
                w.str(Prefix::U32, name);
                w.f64(*value);
                w.bool(*live);
            }
            Self::Telemetry { .. } => {} // encoded above
        }
    }

    /// Decodes one frame. Never panics; allocates only in proportion to
    /// what the frame carries (every length is checked against the bytes
    /// left before allocating).
    pub fn decode(frame: &[u8]) -> Result<Self, DecodeError> {
        let mut r = Reader::new(frame);
        let (kind, seq) = read_header(&mut r, frame.len())?;
        // Only replies carry a seq; a push with one is not canonical.
        if seq != 0 && !matches!(kind, kind::ACK | kind::ERROR) {
            return Err(DecodeError::BadValue {
                what: "seq of a push (must be 0)",
                value: seq.into(),
                at: 4,
            });
        }
        let msg = match kind {
            kind::WELCOME => Self::Welcome {
                version: r.u16()?,
                client: r.u32()?,
                role: Role::read(&mut r)?,
                backend: string(&mut r, "backend", MAX_NAME)?,
                stage: StageFacts::read(&mut r)?,
                watchdog_ms: r.u32()?,
                max_frame: r.u32()?,
            },
            kind::ACK => Self::Ack { seq },
            kind::ERROR => Self::Error {
                seq,
                code: ErrorCode::from_code(r.u16()?),
                path: string(&mut r, "error path", MAX_KEY)?,
                message: string(&mut r, "error message", MAX_MESSAGE)?,
            },
            kind::ROLE => Self::Role {
                role: Role::read(&mut r)?,
            },
            kind::QUEUE => {
                let at = r.position();
                let running = match r.u8()? {
                    0 => None,
                    1 => Some(RunInfo::read(&mut r)?),
                    v => {
                        return Err(DecodeError::BadValue {
                            what: "running flag",
                            value: v.into(),
                            at,
                        });
                    }
                };
                let n = r.len(Prefix::U32, "queue length", MAX_QUEUE, RUN_INFO_MIN)?;
                let mut waiting = Vec::with_capacity(n);
                for _ in 0..n {
                    waiting.push(RunInfo::read(&mut r)?);
                }
                Self::Queue { running, waiting }
            }
            kind::RUN_STARTED => {
                let run = r.u32()?;
                let samples = r.u64()?;
                let ts_s = r.f64()?;
                let n = r.len(Prefix::U32, "column count", MAX_COLUMNS, 4)?;
                let mut columns = Vec::with_capacity(n);
                for _ in 0..n {
                    columns.push(string(&mut r, "column name", MAX_KEY)?);
                }
                Self::RunStarted {
                    run,
                    samples,
                    ts_s,
                    columns,
                }
            }
            kind::TELEMETRY => {
                let view = TelemetryView::read(&mut r)?;
                Self::Telemetry {
                    run: view.run,
                    first_k: view.first_k,
                    cols: view.cols,
                    values: view.iter().collect(),
                }
            }
            kind::TRIP => Self::Trip {
                run: r.u32()?,
                k: r.u64()?,
                reason: r.u16()?,
                message: string(&mut r, "trip message", MAX_MESSAGE)?,
            },
            kind::TIMING => Self::Timing {
                run: r.u32()?,
                rate_hz: r.f64()?,
                p50_us: r.f64()?,
                p99_us: r.f64()?,
                p999_us: r.f64()?,
                max_us: r.f64()?,
                overruns: r.u64()?,
                samples: r.u64()?,
            },
            kind::SUMMARY => Self::Summary {
                run: r.u32()?,
                json: string(&mut r, "summary JSON", MAX_TEXT)?,
            },
            kind::PARAM_SET => Self::ParamSet {
                run: r.u32()?,
                name: string(&mut r, "parameter name", MAX_KEY)?,
                value: r.f64()?,
                live: r.bool("live flag")?,
            },
            kind::TUNE_PROGRESS => Self::TuneProgress {
                run: r.u32()?,
                iteration: r.u32()?,
                iterations: r.u32()?,
                evaluations: r.u32()?,
                best_cost: r.f64()?,
            },
            kind::TUNE_RESULT => Self::TuneResult {
                run: r.u32()?,
                json: string(&mut r, "tuning result JSON", MAX_TEXT)?,
            },
            kind => return Err(DecodeError::UnknownKind { kind, at: 0 }),
        };
        r.finish()?;
        Ok(msg)
    }
}

/// Appends a [`ServerMsg::Telemetry`] frame straight from a slice, with no
/// intermediate allocation (the bridge's telemetry path): `values` holds
/// `values.len() / cols` rows, row-major, the first being sample `first_k`.
///
/// `cols` must be at least 1 and divide `values.len()`; a batch that breaks
/// this is still written, and refused by every decoder as a
/// [`DecodeError::BadValue`].
pub fn encode_telemetry(out: &mut Vec<u8>, run: u32, first_k: u64, cols: u8, values: &[f64]) {
    debug_assert!(
        cols > 0 && values.len().is_multiple_of(usize::from(cols)),
        "telemetry: {} values in rows of {cols}",
        values.len()
    );
    out.reserve(TELEMETRY_VALUES_OFFSET + 8 * values.len());
    let mut w = Writer::new(out);
    header(&mut w, kind::TELEMETRY, 0);
    w.u32(run);
    w.u8(cols);
    w.raw(&[0; 3]);
    w.u64(first_k);
    w.len(Prefix::U32, values.len());
    w.u32(0);
    for v in values {
        w.f64(*v);
    }
}

/// A telemetry frame decoded in place: its values stay in the frame's bytes
/// (IEEE-754 little-endian, row-major), read one by one or copied out in
/// one go. The wasm glue uses it to fill a `Float64Array` without an
/// intermediate `Vec`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TelemetryView<'a> {
    /// The run's id.
    pub run: u32,
    /// The sample index of the first row.
    pub first_k: u64,
    /// Values per row (≥ 1).
    pub cols: u8,
    bytes: &'a [u8],
}

impl<'a> TelemetryView<'a> {
    /// Decodes a telemetry frame in place; `Ok(None)` for a valid header of
    /// another kind (decode that with [`ServerMsg::decode`]). Never allocates.
    pub fn decode(frame: &'a [u8]) -> Result<Option<Self>, DecodeError> {
        let mut r = Reader::new(frame);
        let (kind, seq) = read_header(&mut r, frame.len())?;
        if kind != kind::TELEMETRY {
            return Ok(None);
        }
        if seq != 0 {
            return Err(DecodeError::BadValue {
                what: "seq of a push (must be 0)",
                value: seq.into(),
                at: 4,
            });
        }
        let view = Self::read(&mut r)?;
        r.finish()?;
        Ok(Some(view))
    }

    fn read(r: &mut Reader<'a>) -> Result<Self, DecodeError> {
        let run = r.u32()?;
        let at = r.position();
        let cols = r.u8()?;
        if cols == 0 {
            return Err(DecodeError::BadValue {
                what: "telemetry column count",
                value: 0,
                at,
            });
        }
        for _ in 0..3 {
            r.zero("reserved telemetry byte")?;
        }
        let first_k = r.u64()?;
        let at = r.position();
        let n = r.len(Prefix::U32, "telemetry values", MAX_FRAME / 8, 8)?;
        if !n.is_multiple_of(usize::from(cols)) {
            return Err(DecodeError::BadValue {
                what: "telemetry value count (not a multiple of the columns)",
                value: n as u64,
                at,
            });
        }
        let at = r.position();
        let pad = r.u32()?;
        if pad != 0 {
            return Err(DecodeError::BadValue {
                what: "reserved telemetry bytes",
                value: pad.into(),
                at,
            });
        }
        let bytes = r.take(8 * n)?;
        Ok(Self {
            run,
            first_k,
            cols,
            bytes,
        })
    }

    /// The number of values (`rows() · cols`).
    pub fn len(&self) -> usize {
        self.bytes.len() / 8
    }

    /// Whether the batch holds no row.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// The number of rows (samples).
    pub fn rows(&self) -> usize {
        self.len() / usize::from(self.cols.max(1))
    }

    /// Value `i` in row-major order (row `i / cols`, column `i % cols`).
    pub fn get(&self, i: usize) -> Option<f64> {
        let b = self.bytes.get(8 * i..8 * i + 8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Some(f64::from_le_bytes(a))
    }

    /// The values in row-major order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = f64> + 'a {
        self.bytes.chunks_exact(8).map(|c| {
            let mut a = [0u8; 8];
            a.copy_from_slice(c);
            f64::from_le_bytes(a)
        })
    }

    /// Copies the values into `dst` (as many as fit); returns how many.
    pub fn copy_to(&self, dst: &mut [f64]) -> usize {
        let mut n = 0;
        for (d, v) in dst.iter_mut().zip(self.iter()) {
            *d = v;
            n += 1;
        }
        n
    }

    /// The values' bytes: `len()` IEEE-754 binary64 little-endian, row-major
    /// (on a little-endian host, such as wasm32, the host's own `f64` bytes).
    pub fn as_le_bytes(&self) -> &'a [u8] {
        self.bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::arb;
    use alloc::format;
    use alloc::vec;
    use proptest::prelude::*;

    fn client_frame(seq: u32, m: &ClientMsg) -> Vec<u8> {
        let mut f = Vec::new();
        m.encode(seq, &mut f);
        f
    }

    fn server_frame(m: &ServerMsg) -> Vec<u8> {
        let mut f = Vec::new();
        m.encode(&mut f);
        f
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(3000))]

        /// Every request decodes to itself (bytes and fields; NaN included).
        #[test]
        fn client_messages_round_trip((seq, m) in arb::client()) {
            let f = client_frame(seq, &m);
            let (seq2, m2) = ClientMsg::decode(&f).expect("decodes");
            prop_assert_eq!(seq2, seq);
            prop_assert_eq!(client_frame(seq2, &m2), f);
            prop_assert_eq!(format!("{m2:?}"), format!("{m:?}"));
        }

        /// Every server message decodes to itself; telemetry also through the view.
        #[test]
        fn server_messages_round_trip(m in arb::server()) {
            let f = server_frame(&m);
            let m2 = ServerMsg::decode(&f).expect("decodes");
            prop_assert_eq!(server_frame(&m2), f.clone());
            prop_assert_eq!(format!("{m2:?}"), format!("{m:?}"));
            prop_assert_eq!(seq_of(&f), m.seq());
            let view = TelemetryView::decode(&f).expect("header is valid");
            prop_assert_eq!(view.is_some(), matches!(m, ServerMsg::Telemetry { .. }));
            if let (Some(v), ServerMsg::Telemetry { values, .. }) = (view, &m) {
                let got: Vec<u64> = v.iter().map(f64::to_bits).collect();
                let want: Vec<u64> = values.iter().map(|x| x.to_bits()).collect();
                prop_assert_eq!(got, want);
            }
        }
    }

    /// The header's bytes, as PROTOCOL.md draws them.
    #[test]
    fn header_layout() {
        let f = client_frame(
            0x0403_0201,
            &ClientMsg::Hello {
                version: 1,
                name: "lab".into(),
            },
        );
        assert_eq!(
            f,
            [
                0x01, 1, 0, 0, 1, 2, 3, 4, 1, 0, 3, 0, 0, 0, b'l', b'a', b'b'
            ]
        );
        assert_eq!(seq_of(&f), 0x0403_0201);
        assert_eq!(seq_of(&f[..7]), 0);
        let ack = server_frame(&ServerMsg::Ack { seq: 9 });
        assert_eq!(ack, [0x82, 1, 0, 0, 9, 0, 0, 0]);
    }

    /// Telemetry: values at offset 32, rows implicit, the zero-copy encoder
    /// writes the same bytes as the message, the view reads them in place.
    #[test]
    fn telemetry_layout_and_view() {
        let values = [1.0, 2.0, 3.0, -4.0, f64::NAN, 6.5];
        let mut f = Vec::new();
        encode_telemetry(&mut f, 7, 1000, 3, &values);
        assert_eq!(f.len(), TELEMETRY_VALUES_OFFSET + 8 * values.len());
        assert_eq!(
            &f[..16],
            &[0x87, 1, 0, 0, 0, 0, 0, 0, 7, 0, 0, 0, 3, 0, 0, 0]
        );
        assert_eq!(&f[16..24], &1000u64.to_le_bytes());
        assert_eq!(&f[24..32], &[6, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(&f[32..40], &1.0f64.to_le_bytes());
        let m = ServerMsg::Telemetry {
            run: 7,
            first_k: 1000,
            cols: 3,
            values: values.to_vec(),
        };
        assert_eq!(server_frame(&m), f);
        let v = TelemetryView::decode(&f)
            .expect("valid")
            .expect("telemetry");
        assert_eq!(
            (v.run, v.first_k, v.cols, v.rows(), v.len()),
            (7, 1000, 3, 2, 6)
        );
        assert_eq!(v.get(3), Some(-4.0));
        assert!(v.get(4).is_some_and(f64::is_nan));
        assert_eq!(v.get(6), None);
        let mut dst = [0.0; 4];
        assert_eq!(v.copy_to(&mut dst), 4);
        assert_eq!(dst, [1.0, 2.0, 3.0, -4.0]);
        assert_eq!(v.as_le_bytes(), &f[32..]);
        // Another kind: no view, no error.
        assert_eq!(
            TelemetryView::decode(&server_frame(&ServerMsg::Ack { seq: 1 })),
            Ok(None)
        );
    }

    /// A batch whose length is not a multiple of its columns, or with no
    /// column, is refused at the field's offset.
    #[test]
    fn telemetry_shape_is_checked() {
        let mut f = Vec::new();
        encode_telemetry(&mut f, 1, 0, 3, &[1.0, 2.0, 3.0]);
        f[24] = 2; // n = 2 values in rows of 3
        f.truncate(32 + 16);
        assert_eq!(
            ServerMsg::decode(&f),
            Err(DecodeError::BadValue {
                what: "telemetry value count (not a multiple of the columns)",
                value: 2,
                at: 24
            })
        );
        f[12] = 0;
        assert!(matches!(
            TelemetryView::decode(&f),
            Err(DecodeError::BadValue {
                value: 0,
                at: 12,
                ..
            })
        ));
    }

    /// Each way a frame fails, with the error code its reply carries.
    #[test]
    fn bad_frames_get_the_right_error() {
        let hello = client_frame(5, &ClientMsg::Start);
        let cases: [(Vec<u8>, DecodeError, ErrorCode); 6] = [
            (
                vec![0x03, 1, 0],
                DecodeError::Truncated { at: 2, need: 1 },
                ErrorCode::Truncated,
            ),
            (
                [&[0x03, 2][..], &hello[2..]].concat(),
                DecodeError::BadVersion { got: 2, want: 1 },
                ErrorCode::BadVersion,
            ),
            (
                [&[0x03, 1, 1][..], &hello[3..]].concat(),
                DecodeError::BadValue {
                    what: "reserved header bytes",
                    value: 1,
                    at: 2,
                },
                ErrorCode::Malformed,
            ),
            (
                [&[0x82][..], &hello[1..]].concat(),
                DecodeError::UnknownKind { kind: 0x82, at: 0 },
                ErrorCode::UnknownKind,
            ),
            (
                [&hello[..], &[0]].concat(),
                DecodeError::TrailingBytes { at: 8, len: 1 },
                ErrorCode::Malformed,
            ),
            (
                vec![0x02, 1, 0, 0, 5, 0, 0, 0, 2, 0, 0, 0, 0xC3, 0x28],
                DecodeError::BadUtf8 {
                    what: "experiment text",
                    at: 12,
                },
                ErrorCode::Malformed,
            ),
        ];
        for (frame, err, code) in cases {
            assert_eq!(ClientMsg::decode(&frame), Err(err), "{frame:?}");
            let reply = error_reply(seq_of(&frame), &err);
            let ServerMsg::Error {
                code: c, message, ..
            } = &reply
            else {
                panic!("{reply:?}");
            };
            assert_eq!(*c, code);
            assert_eq!(*message, err.to_string());
        }
        // An oversized frame is refused before anything is read.
        let big = vec![0u8; MAX_FRAME + 1];
        assert_eq!(
            ServerMsg::decode(&big),
            Err(DecodeError::TooLarge {
                what: "lab frame",
                len: MAX_FRAME + 1,
                max: MAX_FRAME,
                at: 0
            })
        );
        // A push with a seq is not canonical.
        let mut role = server_frame(&ServerMsg::Role {
            role: Role::Observer,
        });
        role[4] = 1;
        assert!(matches!(
            ServerMsg::decode(&role),
            Err(DecodeError::BadValue {
                at: 4,
                value: 1,
                ..
            })
        ));
    }

    /// The reply a truncated SetParam gets, as a client shows it (snapshot).
    #[test]
    fn error_reply_text() {
        let mut f = client_frame(
            42,
            &ClientMsg::SetParam {
                name: "lambda".into(),
                value: 0.5,
            },
        );
        f.truncate(f.len() - 3);
        let err = ClientMsg::decode(&f).expect_err("truncated");
        assert_eq!(
            error_reply(seq_of(&f), &err),
            ServerMsg::Error {
                seq: 42,
                code: ErrorCode::Truncated,
                path: String::new(),
                message: "truncated frame: the field at byte 18 needs 3 more byte(s)".into(),
            }
        );
    }

    /// An unknown error code travels and comes back as itself.
    #[test]
    fn unknown_error_codes_are_kept() {
        for c in 0..=40u16 {
            assert_eq!(ErrorCode::from_code(c).code(), c);
        }
        let m = ServerMsg::Error {
            seq: 1,
            code: ErrorCode::Other(999),
            path: "x".into(),
            message: "from a newer bridge".into(),
        };
        assert_eq!(ServerMsg::decode(&server_frame(&m)), Ok(m));
    }

    /// A refused experiment carries core's key path and message.
    #[test]
    fn refusal_carries_the_config_error() {
        let err = ConfigError::OutOfRange {
            path: "controller.lambda".into(),
            value: 2.0,
            range: "(0, 1)".into(),
            equation: "(3.74)",
        };
        let ServerMsg::Error {
            seq,
            code,
            path,
            message,
        } = refusal(3, &err)
        else {
            panic!("not an error");
        };
        assert_eq!(
            (seq, code, path.as_str()),
            (3, ErrorCode::Refused, "controller.lambda")
        );
        assert_eq!(
            message,
            "controller.lambda = 2: out of range, allowed (0, 1) (3.74)"
        );
    }

    /// Stage facts come from the backend's StageInfo.
    #[test]
    fn stage_facts_from_info() {
        let info = StageInfo {
            name: "serial",
            limits: StageLimits {
                u_min_v: -10.0,
                u_max_v: 100.0,
                u_safe_v: 0.0,
                slew_v_per_s: 1.5e5,
                y_min_um: -3.0,
                y_max_um: 33.0,
            },
            timing: StageTiming::HostPaced { min_ts_s: 1e-3 },
        };
        let s = StageFacts::from_info(&info);
        assert_eq!(s.limits, info.limits);
        assert_eq!(s.min_ts_s, 1e-3);
        let sim = StageInfo {
            timing: StageTiming::Simulated,
            ..info
        };
        assert_eq!(StageFacts::from_info(&sim).min_ts_s, 0.0);
    }
}
