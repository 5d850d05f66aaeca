//! The device protocol: the bridge ⇄ a DAQ microcontroller over a serial
//! byte stream. Byte layouts, timing and duties: see the module
//! [`protocol`](super) documentation (PROTOCOL.md).
//!
//! A frame is `u8 seq, u8 kind, payload, u16 CRC-16/IBM-3740` (the CRC
//! little-endian, over seq, kind and payload), COBS-encoded and ended by a
//! 0x00 byte. Every message is a small `Copy` value: encoding and decoding
//! allocate nothing but the output `Vec` the caller owns and reuses.

use alloc::vec::Vec;
use core::marker::PhantomData;

use super::wire::{DecodeError, Reader, Sink, Writer};
use crate::safety::Limits;
use crate::stage::StageLimits;
use crate::stage::converter::Scale;

/// The protocol version this code speaks ([`HostMsg::Hello`], [`DeviceMsg::HelloAck`]).
pub const VERSION: u16 = 1;

/// The largest decoded frame (seq, kind, payload and CRC), bytes. Every
/// message of this version takes at most 64.
pub const MAX_FRAME: usize = 512;

/// The largest encoded frame on the wire, bytes: COBS adds one byte per 254
/// (at least one), plus the 0x00 delimiter.
pub const MAX_ENCODED: usize = cobs::max_encoding_length(MAX_FRAME) + 1;

/// The frame checksum: CRC-16/IBM-3740, also known as CRC-16/CCITT-FALSE
/// (poly 0x1021, init 0xFFFF, not reflected, no final xor; check value of
/// `"123456789"` is 0x29B1). Not reflected, so an STM32's CRC unit computes
/// it with its polynomial set to 0x1021 and no bit reversal.
static CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_IBM_3740);

/// The CRC-16/IBM-3740 of `bytes` (see [`MAX_FRAME`]'s frame layout).
pub fn crc16(bytes: &[u8]) -> u16 {
    CRC16.checksum(bytes)
}

/// How values travel ([`Caps::encoding`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// 0: as converter codes, `i32` (`x = offset + code · per_code`).
    Codes,
    /// 1: as the `f64` itself: an emulated stage gives bit-identical
    /// results through the link.
    F64,
}

/// A value on the link: a converter code (see [`Scale`]) or the physical
/// value itself.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// Tag 0: a DAC or ADC code.
    Code(i32),
    /// Tag 1: the value, in V (outputs) or µm (readings).
    F64(f64),
}

impl Scale {
    /// `x` as a [`Value`] of `encoding`.
    pub fn value(&self, x: f64, encoding: Encoding) -> Value {
        match encoding {
            Encoding::Codes => Value::Code(self.to_code(x)),
            Encoding::F64 => Value::F64(x),
        }
    }

    /// The physical value of `v`: a code through [`Scale::from_code`], an
    /// `f64` as it is.
    pub fn to_f64(&self, v: Value) -> f64 {
        match v {
            Value::Code(c) => self.from_code(c),
            Value::F64(x) => x,
        }
    }
}

/// What the device can do, agreed in the handshake ([`DeviceMsg::HelloAck`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Caps {
    /// DAC resolution, 1 to 31 bits.
    pub dac_bits: u8,
    /// One DAC code step at the amplifier output, V.
    pub dac_v_per_code: f64,
    /// The output of DAC code 0, V.
    pub dac_offset_v: f64,
    /// ADC resolution, 1 to 31 bits.
    pub adc_bits: u8,
    /// One ADC code step of the position sensor, µm.
    pub adc_um_per_code: f64,
    /// The position of ADC code 0, µm.
    pub adc_offset_um: f64,
    /// The shortest sample time the device serves, ns.
    pub min_ts_ns: u32,
    /// How values travel.
    pub encoding: Encoding,
}

impl Caps {
    /// The output (DAC) scale, V.
    pub const fn dac(&self) -> Scale {
        Scale {
            bits: self.dac_bits,
            per_code: self.dac_v_per_code,
            offset: self.dac_offset_v,
        }
    }

    /// The reading (ADC) scale, µm.
    pub const fn adc(&self) -> Scale {
        Scale {
            bits: self.adc_bits,
            per_code: self.adc_um_per_code,
            offset: self.adc_offset_um,
        }
    }

    /// An output `u_v` (V) as it travels.
    pub fn u_value(&self, u_v: f64) -> Value {
        self.dac().value(u_v, self.encoding)
    }

    /// The output (V) a value stands for.
    pub fn u_volts(&self, v: Value) -> f64 {
        self.dac().to_f64(v)
    }

    /// A reading `y_um` (µm) as it travels.
    pub fn y_value(&self, y_um: f64) -> Value {
        self.adc().value(y_um, self.encoding)
    }

    /// The reading (µm) a value stands for.
    pub fn y_um(&self, v: Value) -> f64 {
        self.adc().to_f64(v)
    }
}

/// The run's settings ([`HostMsg::Configure`]); the device enforces the
/// clamp, slew, travel and watchdog itself too.
///
/// On the wire the limits are six f64 in the order `u_min_v`, `u_max_v`,
/// `u_safe_v`, the slew step per sample (V), `y_min_um`, `y_max_um`: the
/// guard's [`Limits`], whose step is sent and decoded bit for bit (the
/// stage's slew rate is that step over [`Config::ts_s`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    /// The sample time, ns (≥ [`Caps::min_ts_ns`]).
    pub ts_ns: u32,
    /// Silence from the host this long trips the device and parks it, ms (0: off).
    pub watchdog_ms: u16,
    /// The limits the device enforces, with the slew step per sample.
    pub limits: Limits,
}

impl Config {
    /// A configuration as the wire gives it: the limits with a slew step
    /// of `step` V a sample, kept bit for bit ([`Limits::per_sample`]:
    /// the stage's slew rate is the step over [`Config::ts_s`]; `stage`'s
    /// own is not read). Not checked ([`Limits::checked`]).
    pub fn per_sample(ts_ns: u32, watchdog_ms: u16, stage: StageLimits, step: f64) -> Self {
        Self {
            ts_ns,
            watchdog_ms,
            limits: Limits::per_sample(stage, step, f64::from(ts_ns) / 1e9),
        }
    }

    /// The sample time, s: `ts_ns / 1e9`.
    pub fn ts_s(&self) -> f64 {
        f64::from(self.ts_ns) / 1e9
    }
}

/// Why the device refused a frame ([`DeviceMsg::Nak`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NakCode {
    /// 1: the frame decoded but its payload was not valid.
    Malformed,
    /// 2: a message kind the device does not know.
    UnknownKind,
    /// 3: a protocol version the device does not speak.
    BadVersion,
    /// 4: the request needs a `Configure` first.
    NotConfigured,
    /// 5: the configuration is outside what the device can do.
    Refused,
    /// 6: not now (e.g. `Configure` while streaming).
    Busy,
    /// A code this version does not know (kept, never a decode failure).
    Other(u16),
}

impl NakCode {
    /// The code on the wire.
    pub const fn code(self) -> u16 {
        match self {
            Self::Malformed => 1,
            Self::UnknownKind => 2,
            Self::BadVersion => 3,
            Self::NotConfigured => 4,
            Self::Refused => 5,
            Self::Busy => 6,
            Self::Other(c) => c,
        }
    }

    /// The code for a wire value; unknown values give [`NakCode::Other`].
    pub const fn from_code(code: u16) -> Self {
        match code {
            1 => Self::Malformed,
            2 => Self::UnknownKind,
            3 => Self::BadVersion,
            4 => Self::NotConfigured,
            5 => Self::Refused,
            6 => Self::Busy,
            c => Self::Other(c),
        }
    }
}

/// Why the device tripped and parked itself ([`DeviceMsg::Fault`]); the
/// bridge reports the code as `StageError::Device(code)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultCode {
    /// 1: the host went silent for longer than `watchdog_ms`.
    Watchdog,
    /// 2: a reading outside `[y_min_um, y_max_um]`.
    Travel,
    /// 3: a sensor reading that is saturated or missing.
    Sensor,
    /// 4: the device missed its own sampling deadline.
    Overrun,
    /// 5: the host asked for an output the device had to refuse outright.
    BadOutput,
    /// 6: a device-side failure (power, amplifier fault input).
    Internal,
    /// A code this version does not know (kept, never a decode failure).
    Other(u16),
}

impl FaultCode {
    /// The code on the wire.
    pub const fn code(self) -> u16 {
        match self {
            Self::Watchdog => 1,
            Self::Travel => 2,
            Self::Sensor => 3,
            Self::Overrun => 4,
            Self::BadOutput => 5,
            Self::Internal => 6,
            Self::Other(c) => c,
        }
    }

    /// The code for a wire value; unknown values give [`FaultCode::Other`].
    pub const fn from_code(code: u16) -> Self {
        match code {
            1 => Self::Watchdog,
            2 => Self::Travel,
            3 => Self::Sensor,
            4 => Self::Overrun,
            5 => Self::BadOutput,
            6 => Self::Internal,
            c => Self::Other(c),
        }
    }
}

/// The device's link counters since `Hello` ([`DeviceMsg::Stats`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Host frames received and decoded.
    pub frames_rx: u32,
    /// Host frames dropped: CRC, COBS or size errors.
    pub frames_bad: u32,
    /// Host frames missing by sequence number.
    pub seq_gaps: u32,
    /// Ticks at which the output for the previous tick had not been applied
    /// yet (the output was held).
    pub late: u32,
    /// `SetOutput`s discarded: their `k` was not newer than the output last
    /// applied, or newer than the last sample.
    pub stale: u32,
    /// Ticks the device itself started late.
    pub overruns: u32,
}

/// A message from the host (the bridge) to the device.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HostMsg {
    /// 0x01: open a session: the device stops streaming, parks, forgets its
    /// configuration and answers `HelloAck` (or `Nak(BadVersion)`).
    Hello {
        /// The protocol version the host speaks ([`VERSION`]).
        version: u16,
    },
    /// 0x02: set the run's limits and sample time (`Ack` or `Nak`).
    Configure(Config),
    /// 0x03: apply `u` (clamped and slew-limited by the device) and hold it.
    /// Not acknowledged: the next `Sample`'s `u_applied` says what was
    /// applied. While streaming, only a `k` newer than the output last
    /// applied and not newer than the last sample is applied (see the
    /// timing rules); others are stale.
    SetOutput {
        /// The sample this output answers (streaming) or the host's step count.
        k: u32,
        /// The output.
        u: Value,
    },
    /// 0x04: sample once now and answer one `Sample` (host-paced mode).
    Read,
    /// 0x05: sample every `ts_ns` on the device's clock, one `Sample` per tick (`Ack`).
    StreamStart,
    /// 0x06: stop streaming and hold the output (`Ack`).
    StreamStop,
    /// 0x07: ramp to `u_safe_v` at the slew limit and hold it (`Ack`).
    Park,
    /// 0x08: feeds the device's watchdog (`Ack`).
    Heartbeat,
    /// 0x09: ask for a `Stats`.
    GetStats,
}

/// A message from the device to the host.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DeviceMsg {
    /// 0x81: the answer to `Hello`.
    HelloAck {
        /// The protocol version the device speaks.
        version: u16,
        /// Its converters, scales and speed.
        caps: Caps,
    },
    /// 0x82: one sample: the reading at tick `k` and the output in effect
    /// when it was taken.
    Sample {
        /// The tick (streaming: counts from 0 at `StreamStart`; host-paced:
        /// counts `Read`s since `Configure`).
        k: u32,
        /// The reading.
        y: Value,
        /// The output on the DAC when `y` was sampled.
        u_applied: Value,
        /// [`Stats::late`] so far, modulo 65 536: a change since the last
        /// sample means the output was held.
        late: u16,
    },
    /// 0x83: the host frame with this seq was done.
    Ack {
        /// The host frame's seq.
        seq: u8,
    },
    /// 0x84: the host frame with this seq was refused.
    Nak {
        /// The host frame's seq.
        seq: u8,
        /// Why.
        code: NakCode,
    },
    /// 0x85: the device tripped and is parking itself (sent once per trip).
    Fault {
        /// Why.
        code: FaultCode,
    },
    /// 0x86: the answer to `GetStats`.
    Stats(Stats),
}

mod kind {
    pub const HELLO: u8 = 0x01;
    pub const CONFIGURE: u8 = 0x02;
    pub const SET_OUTPUT: u8 = 0x03;
    pub const READ: u8 = 0x04;
    pub const STREAM_START: u8 = 0x05;
    pub const STREAM_STOP: u8 = 0x06;
    pub const PARK: u8 = 0x07;
    pub const HEARTBEAT: u8 = 0x08;
    pub const GET_STATS: u8 = 0x09;

    pub const HELLO_ACK: u8 = 0x81;
    pub const SAMPLE: u8 = 0x82;
    pub const ACK: u8 = 0x83;
    pub const NAK: u8 = 0x84;
    pub const FAULT: u8 = 0x85;
    pub const STATS: u8 = 0x86;
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for super::HostMsg {}
    impl Sealed for super::DeviceMsg {}
}

/// A message of one direction of the device protocol: [`HostMsg`] or
/// [`DeviceMsg`] (sealed). [`encode_frame`] and [`FrameDecoder`] take either.
pub trait Message: sealed::Sealed + Copy + Sized {
    /// The kind byte.
    fn kind(&self) -> u8;
    /// Writes the payload (after seq and kind).
    fn write_payload<S: Sink + ?Sized>(&self, w: &mut Writer<'_, S>);
    /// Reads the payload of `kind`; the reader stands after the kind byte.
    fn read_payload(kind: u8, r: &mut Reader<'_>) -> Result<Self, DecodeError>;
}

fn write_value<S: Sink + ?Sized>(w: &mut Writer<'_, S>, v: Value) {
    match v {
        Value::Code(c) => {
            w.u8(0);
            w.i32(c);
        }
        Value::F64(x) => {
            w.u8(1);
            w.f64(x);
        }
    }
}

fn read_value(r: &mut Reader<'_>) -> Result<Value, DecodeError> {
    let at = r.position();
    match r.u8()? {
        0 => r.i32().map(Value::Code),
        1 => r.f64().map(Value::F64),
        v => Err(DecodeError::BadValue {
            what: "value tag",
            value: v.into(),
            at,
        }),
    }
}

fn read_bits(r: &mut Reader<'_>, what: &'static str) -> Result<u8, DecodeError> {
    let at = r.position();
    match r.u8()? {
        b @ 1..=31 => Ok(b),
        b => Err(DecodeError::BadValue {
            what,
            value: b.into(),
            at,
        }),
    }
}

impl Message for HostMsg {
    fn kind(&self) -> u8 {
        match self {
            Self::Hello { .. } => kind::HELLO,
            Self::Configure(_) => kind::CONFIGURE,
            Self::SetOutput { .. } => kind::SET_OUTPUT,
            Self::Read => kind::READ,
            Self::StreamStart => kind::STREAM_START,
            Self::StreamStop => kind::STREAM_STOP,
            Self::Park => kind::PARK,
            Self::Heartbeat => kind::HEARTBEAT,
            Self::GetStats => kind::GET_STATS,
        }
    }

    fn write_payload<S: Sink + ?Sized>(&self, w: &mut Writer<'_, S>) {
        match *self {
            Self::Hello { version } => w.u16(version),
            Self::Configure(c) => {
                w.u32(c.ts_ns);
                w.u16(c.watchdog_ms);
                let l = &c.limits.stage;
                for v in [
                    l.u_min_v,
                    l.u_max_v,
                    l.u_safe_v,
                    c.limits.slew_per_sample,
                    l.y_min_um,
                    l.y_max_um,
                ] {
                    w.f64(v);
                }
            }
            Self::SetOutput { k, u } => {
                w.u32(k);
                write_value(w, u);
            }
            Self::Read
            | Self::StreamStart
            | Self::StreamStop
            | Self::Park
            | Self::Heartbeat
            | Self::GetStats => {}
        }
    }

    fn read_payload(kind: u8, r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(match kind {
            kind::HELLO => Self::Hello { version: r.u16()? },
            kind::CONFIGURE => {
                let (ts_ns, watchdog_ms) = (r.u32()?, r.u16()?);
                let (u_min_v, u_max_v, u_safe_v) = (r.f64()?, r.f64()?, r.f64()?);
                let step = r.f64()?;
                let (y_min_um, y_max_um) = (r.f64()?, r.f64()?);
                let stage = StageLimits {
                    u_min_v,
                    u_max_v,
                    u_safe_v,
                    slew_v_per_s: f64::NAN, // derived from the step below
                    y_min_um,
                    y_max_um,
                };
                Self::Configure(Config::per_sample(ts_ns, watchdog_ms, stage, step))
            }
            kind::SET_OUTPUT => Self::SetOutput {
                k: r.u32()?,
                u: read_value(r)?,
            },
            kind::READ => Self::Read,
            kind::STREAM_START => Self::StreamStart,
            kind::STREAM_STOP => Self::StreamStop,
            kind::PARK => Self::Park,
            kind::HEARTBEAT => Self::Heartbeat,
            kind::GET_STATS => Self::GetStats,
            kind => return Err(DecodeError::UnknownKind { kind, at: 1 }),
        })
    }
}

impl Message for DeviceMsg {
    fn kind(&self) -> u8 {
        match self {
            Self::HelloAck { .. } => kind::HELLO_ACK,
            Self::Sample { .. } => kind::SAMPLE,
            Self::Ack { .. } => kind::ACK,
            Self::Nak { .. } => kind::NAK,
            Self::Fault { .. } => kind::FAULT,
            Self::Stats(_) => kind::STATS,
        }
    }

    fn write_payload<S: Sink + ?Sized>(&self, w: &mut Writer<'_, S>) {
        match *self {
            Self::HelloAck { version, caps } => {
                w.u16(version);
                w.u8(caps.dac_bits);
                w.f64(caps.dac_v_per_code);
                w.f64(caps.dac_offset_v);
                w.u8(caps.adc_bits);
                w.f64(caps.adc_um_per_code);
                w.f64(caps.adc_offset_um);
                w.u32(caps.min_ts_ns);
                w.u8(match caps.encoding {
                    Encoding::Codes => 0,
                    Encoding::F64 => 1,
                });
            }
            Self::Sample {
                k,
                y,
                u_applied,
                late,
            } => {
                w.u32(k);
                write_value(w, y);
                write_value(w, u_applied);
                w.u16(late);
            }
            Self::Ack { seq } => w.u8(seq),
            Self::Nak { seq, code } => {
                w.u8(seq);
                w.u16(code.code());
            }
            Self::Fault { code } => w.u16(code.code()),
            Self::Stats(s) => {
                for v in [
                    s.frames_rx,
                    s.frames_bad,
                    s.seq_gaps,
                    s.late,
                    s.stale,
                    s.overruns,
                ] {
                    w.u32(v);
                }
            }
        }
    }

    fn read_payload(kind: u8, r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(match kind {
            kind::HELLO_ACK => {
                let version = r.u16()?;
                let dac_bits = read_bits(r, "DAC bits (1 to 31)")?;
                let dac_v_per_code = r.f64()?;
                let dac_offset_v = r.f64()?;
                let adc_bits = read_bits(r, "ADC bits (1 to 31)")?;
                let adc_um_per_code = r.f64()?;
                let adc_offset_um = r.f64()?;
                let min_ts_ns = r.u32()?;
                let at = r.position();
                let encoding = match r.u8()? {
                    0 => Encoding::Codes,
                    1 => Encoding::F64,
                    v => {
                        return Err(DecodeError::BadValue {
                            what: "value encoding",
                            value: v.into(),
                            at,
                        });
                    }
                };
                Self::HelloAck {
                    version,
                    caps: Caps {
                        dac_bits,
                        dac_v_per_code,
                        dac_offset_v,
                        adc_bits,
                        adc_um_per_code,
                        adc_offset_um,
                        min_ts_ns,
                        encoding,
                    },
                }
            }
            kind::SAMPLE => Self::Sample {
                k: r.u32()?,
                y: read_value(r)?,
                u_applied: read_value(r)?,
                late: r.u16()?,
            },
            kind::ACK => Self::Ack { seq: r.u8()? },
            kind::NAK => Self::Nak {
                seq: r.u8()?,
                code: NakCode::from_code(r.u16()?),
            },
            kind::FAULT => Self::Fault {
                code: FaultCode::from_code(r.u16()?),
            },
            kind::STATS => Self::Stats(Stats {
                frames_rx: r.u32()?,
                frames_bad: r.u32()?,
                seq_gaps: r.u32()?,
                late: r.u32()?,
                stale: r.u32()?,
                overruns: r.u32()?,
            }),
            kind => return Err(DecodeError::UnknownKind { kind, at: 1 }),
        })
    }
}

/// A decoded frame under construction, on the stack.
struct Raw {
    buf: [u8; MAX_FRAME],
    len: usize,
}

impl Sink for Raw {
    fn put(&mut self, bytes: &[u8]) {
        // Every message is far below MAX_FRAME (a test checks the largest);
        // were one not, its frame would be cut and fail its CRC at the peer.
        let end = self.len + bytes.len();
        if let Some(dst) = self.buf.get_mut(self.len..end) {
            dst.copy_from_slice(bytes);
            self.len = end;
        }
    }
}

fn raw_frame<M: Message>(seq: u8, msg: &M) -> Raw {
    let mut raw = Raw {
        buf: [0; MAX_FRAME],
        len: 0,
    };
    let mut w = Writer::new(&mut raw);
    w.u8(seq);
    w.u8(msg.kind());
    msg.write_payload(&mut w);
    let crc = crc16(raw.buf.get(..raw.len).unwrap_or_default());
    raw.put(&crc.to_le_bytes());
    raw
}

/// Encodes one frame into `dest`: COBS of `seq, kind, payload, CRC`, then
/// 0x00. Returns its length, or `None` if `dest` is shorter than needed
/// ([`MAX_ENCODED`] always suffices). Allocation-free, for firmware.
pub fn encode_frame_to_slice<M: Message>(seq: u8, msg: &M, dest: &mut [u8]) -> Option<usize> {
    let raw = raw_frame(seq, msg);
    let n = cobs::try_encode(raw.buf.get(..raw.len)?, dest).ok()?;
    *dest.get_mut(n)? = 0;
    Some(n + 1)
}

/// Appends one encoded frame (COBS of `seq, kind, payload, CRC`, then 0x00)
/// to `out`. A reused `out` with room allocates nothing.
pub fn encode_frame<M: Message>(seq: u8, msg: &M, out: &mut Vec<u8>) {
    let raw = raw_frame(seq, msg);
    let body = raw.buf.get(..raw.len).unwrap_or_default();
    let start = out.len();
    out.resize(start + cobs::max_encoding_length(body.len()), 0);
    // The destination was sized by max_encoding_length: encoding cannot fail.
    let n = cobs::try_encode(body, out.get_mut(start..).unwrap_or_default()).unwrap_or(0);
    out.truncate(start + n);
    out.push(0);
}

/// Decodes one COBS-decoded frame (`seq, kind, payload, CRC`): checks the
/// CRC, then the message. Returns the frame's seq and message.
pub fn decode_raw<M: Message>(raw: &[u8]) -> Result<(u8, M), DecodeError> {
    let Some(body_len) = raw.len().checked_sub(2).filter(|&n| n >= 2) else {
        return Err(DecodeError::Truncated {
            at: raw.len(),
            need: 4 - raw.len(),
        });
    };
    let (body, crc) = raw.split_at(body_len);
    let got = u16::from_le_bytes([crc[0], crc[1]]);
    let want = crc16(body);
    if got != want {
        return Err(DecodeError::Checksum { got, want });
    }
    let mut r = Reader::new(body);
    let seq = r.u8()?;
    let kind = r.u8()?;
    let msg = M::read_payload(kind, &mut r)?;
    r.finish()?;
    Ok((seq, msg))
}

/// An incremental frame decoder over a byte stream, with a fixed
/// [`MAX_FRAME`]-byte buffer: it never allocates.
///
/// Feed it every byte received. At each 0x00 it yields the frame that ended
/// (or why it was refused); empty frames (0x00 0x00) are skipped. A frame
/// longer than [`MAX_FRAME`] is dropped with a [`DecodeError::TooLarge`]
/// at its 0x00; garbage ends at the next 0x00, where the decoder is back in
/// step with the sender.
#[derive(Debug)]
pub struct FrameDecoder<M> {
    buf: [u8; MAX_FRAME],
    len: usize,
    /// Encoded bytes seen in this frame (for error offsets).
    seen: usize,
    /// Decoded bytes of an oversized frame (counted, not kept).
    overflow: Option<usize>,
    state: cobs::DecoderState,
    _msg: PhantomData<fn() -> M>,
}

impl<M: Message> Default for FrameDecoder<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M: Message> FrameDecoder<M> {
    /// A decoder waiting for a frame.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_FRAME],
            len: 0,
            seen: 0,
            overflow: None,
            state: cobs::DecoderState::Idle,
            _msg: PhantomData,
        }
    }

    /// Decoded bytes held for the frame in progress (at most [`MAX_FRAME`]).
    pub fn buffered(&self) -> usize {
        self.len
    }

    /// Drops the frame in progress; the next byte starts a new one.
    pub fn reset(&mut self) {
        self.len = 0;
        self.seen = 0;
        self.overflow = None;
        self.state = cobs::DecoderState::Idle;
    }

    /// Takes one byte. Returns `Some` at the 0x00 that ends a non-empty
    /// frame: its seq and message, or why it was refused.
    pub fn push(&mut self, byte: u8) -> Option<Result<(u8, M), DecodeError>> {
        use cobs::DecodeResult as R;
        let at = self.seen;
        self.seen = self.seen.saturating_add(1);
        let step = self.state.feed(byte);
        let out = match step {
            Ok(R::NoData) if byte == 0 => {
                // A 0x00 with no frame open: an empty frame, skipped.
                self.reset();
                return None;
            }
            Ok(R::NoData) => return None,
            Ok(R::DataStart) => {
                self.len = 0;
                return None;
            }
            Ok(R::DataContinue(b)) => {
                match (&mut self.overflow, self.buf.get_mut(self.len)) {
                    (Some(n), _) => *n = n.saturating_add(1),
                    (None, Some(slot)) => {
                        *slot = b;
                        self.len += 1;
                    }
                    (None, None) => self.overflow = Some(self.len + 1),
                }
                return None;
            }
            Ok(R::DataComplete) => match self.overflow {
                Some(len) => Err(DecodeError::TooLarge {
                    what: "device frame",
                    len,
                    max: MAX_FRAME,
                    at: MAX_FRAME,
                }),
                None => decode_raw(self.buf.get(..self.len).unwrap_or_default()),
            },
            Err(_) => match self.overflow {
                // An oversized frame that also broke its COBS: still too large.
                Some(len) => Err(DecodeError::TooLarge {
                    what: "device frame",
                    len,
                    max: MAX_FRAME,
                    at: MAX_FRAME,
                }),
                None => Err(DecodeError::Cobs { at }),
            },
        };
        self.reset();
        Some(out)
    }

    /// Takes a chunk of bytes, calling `f` with every frame that ends in it.
    pub fn feed(&mut self, bytes: &[u8], mut f: impl FnMut(Result<(u8, M), DecodeError>)) {
        for &b in bytes {
            if let Some(frame) = self.push(b) {
                f(frame);
            }
        }
    }
}

/// Numbers outgoing frames: 0, 1, …, 255, 0, …
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SeqCounter {
    next: u8,
}

impl SeqCounter {
    /// A counter whose first seq is 0.
    pub const fn new() -> Self {
        Self { next: 0 }
    }

    /// The seq for the next frame.
    pub fn next_seq(&mut self) -> u8 {
        let s = self.next;
        self.next = s.wrapping_add(1);
        s
    }
}

/// Counts frames lost on an incoming stream by their seq (which wraps at
/// 256). A serial link loses or corrupts frames but never reorders them, so
/// the distance from the expected seq is the number lost (256 or more lost
/// in a row look like fewer: the stream's other checks — sample indices,
/// the watchdog — catch that).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SeqTracker {
    expected: Option<u8>,
    received: u64,
    lost: u64,
}

impl SeqTracker {
    /// A tracker that takes its first frame's seq as the start.
    pub const fn new() -> Self {
        Self {
            expected: None,
            received: 0,
            lost: 0,
        }
    }

    /// Notes a frame with `seq`; returns how many frames were lost just before it.
    pub fn observe(&mut self, seq: u8) -> u8 {
        let gap = match self.expected {
            Some(e) => seq.wrapping_sub(e),
            None => 0,
        };
        self.expected = Some(seq.wrapping_add(1));
        self.received += 1;
        self.lost += u64::from(gap);
        gap
    }

    /// Frames received.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Frames lost so far.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Forgets the stream (after `Hello`: the next frame starts afresh).
    pub fn reset(&mut self) {
        *self = Self::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::arb;
    use alloc::format;
    use alloc::vec;
    use proptest::prelude::*;

    fn frame<M: Message>(seq: u8, m: &M) -> Vec<u8> {
        let mut f = Vec::new();
        encode_frame(seq, m, &mut f);
        f
    }

    /// Decodes a byte stream into every frame it holds.
    fn decode_all<M: Message>(bytes: &[u8]) -> Vec<Result<(u8, M), DecodeError>> {
        let mut d = FrameDecoder::<M>::new();
        let mut out = Vec::new();
        d.feed(bytes, |r| out.push(r));
        out
    }

    fn round_trip<M: Message + core::fmt::Debug>(seq: u8, m: M) -> Result<(), TestCaseError> {
        let f = frame(seq, &m);
        prop_assert!(f.len() <= MAX_ENCODED);
        prop_assert_eq!(f.iter().position(|&b| b == 0), Some(f.len() - 1));
        let got = decode_all::<M>(&f);
        prop_assert_eq!(
            format!("{got:?}"),
            format!("{:?}", [Ok::<_, DecodeError>((seq, m))])
        );
        let mut buf = [0u8; MAX_ENCODED];
        let n = encode_frame_to_slice(seq, &m, &mut buf);
        prop_assert_eq!(n.map(|n| &buf[..n]), Some(&f[..]));
        prop_assert_eq!(
            encode_frame_to_slice(seq, &m, &mut buf[..f.len() - 1]),
            None
        );
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(3000))]

        /// Every host message survives the frame: COBS, CRC and all.
        #[test]
        fn host_messages_round_trip((seq, m) in arb::host()) {
            round_trip(seq, m)?;
        }

        /// Every device message survives the frame.
        #[test]
        fn device_messages_round_trip((seq, m) in arb::device()) {
            round_trip(seq, m)?;
        }

        /// On a 16-bit and an 18-bit scale, a code's value converts back to
        /// the code, and a value converts to the nearest code.
        #[test]
        fn codes_round_trip(code in 0i32..65_536, x in -50.0..200.0f64) {
            let dac = Scale { bits: 16, per_code: 180.0 / 65_535.0, offset: -30.0 };
            prop_assert_eq!(dac.to_code(dac.from_code(code)), code);
            let c = dac.to_code(x);
            if (-30.0..=150.0).contains(&x) {
                prop_assert!((dac.from_code(c) - x).abs() <= dac.per_code / 2.0 + 1e-12);
            } else {
                prop_assert!(c == 0 || c == 65_535);
            }
            let adc = Scale { bits: 18, per_code: 36.0 / 262_143.0, offset: -3.0 };
            let code = code * 4;
            prop_assert_eq!(adc.to_code(adc.from_code(code)), code);
        }
    }

    /// The CRC is CRC-16/IBM-3740 (CCITT-FALSE): its check value.
    #[test]
    fn crc_is_ibm_3740() {
        assert_eq!(crc16(b"123456789"), 0x29B1);
    }

    /// A heartbeat frame, byte for byte as PROTOCOL.md describes it.
    #[test]
    fn frame_layout() {
        let crc = crc16(&[7, 0x08]).to_le_bytes();
        let raw = [7, 0x08, crc[0], crc[1]];
        assert!(
            !raw.contains(&0),
            "this CRC has no zero byte: COBS is one code byte"
        );
        assert_eq!(
            frame(7, &HostMsg::Heartbeat),
            [5, 7, 0x08, crc[0], crc[1], 0]
        );
        assert_eq!(MAX_ENCODED, 516);
    }

    /// Every message of this version fits 58 decoded bytes (Configure is
    /// the largest), far below MAX_FRAME.
    #[test]
    fn largest_message_fits() {
        let stage = StageLimits {
            u_min_v: 0.0,
            u_max_v: 100.0,
            u_safe_v: 0.0,
            slew_v_per_s: 1.5e5,
            y_min_um: -3.0,
            y_max_um: 33.0,
        };
        let cfg = HostMsg::Configure(Config::per_sample(50_000, 500, stage, 7.5));
        let raw = raw_frame(0, &cfg);
        assert_eq!(raw.len, 58);
        let sample = DeviceMsg::Sample {
            k: 1,
            y: Value::F64(1.0),
            u_applied: Value::F64(2.0),
            late: 0,
        };
        assert_eq!(raw_frame(0, &sample).len, 28);
        let codes = DeviceMsg::Sample {
            k: 1,
            y: Value::Code(1),
            u_applied: Value::Code(2),
            late: 0,
        };
        assert_eq!(raw_frame(0, &codes).len, 20);
        for m in arb::sample(arb::device(), 500) {
            assert!(raw_frame(m.0, &m.1).len <= 58);
        }
        for m in arb::sample(arb::host(), 500) {
            assert!(raw_frame(m.0, &m.1).len <= 58);
        }
    }

    /// An oversized frame is dropped with TooLarge at its 0x00, the buffer
    /// never grows past MAX_FRAME, and the next frame decodes.
    #[test]
    fn oversized_frames_are_dropped_and_the_stream_goes_on() {
        let mut bytes = vec![0x11; 2000];
        bytes.push(0);
        bytes.extend(frame(3, &HostMsg::Park));
        let mut d = FrameDecoder::<HostMsg>::new();
        let mut out = Vec::new();
        for &b in &bytes {
            if let Some(r) = d.push(b) {
                out.push(r);
            }
            assert!(d.buffered() <= MAX_FRAME);
        }
        assert_eq!(out.len(), 2);
        assert!(
            matches!(
                out[0],
                Err(DecodeError::TooLarge { what: "device frame", len, max: MAX_FRAME, .. }) if len > MAX_FRAME
            ),
            "{:?}",
            out[0]
        );
        assert_eq!(out[1], Ok((3, HostMsg::Park)));
    }

    /// A zero inside a COBS group, a bad CRC, a short frame, an unknown kind
    /// and trailing bytes are each an error; empty frames are skipped.
    #[test]
    fn broken_frames_are_errors() {
        // A group of 4 cut short by the delimiter.
        assert_eq!(
            decode_all::<HostMsg>(&[4, 1, 2, 0]),
            [Err(DecodeError::Cobs { at: 3 })]
        );
        // Empty frames: nothing.
        assert!(decode_all::<HostMsg>(&[0, 0, 0]).is_empty());
        let mut f = frame(1, &HostMsg::Read);
        f[2] ^= 0x01; // the kind byte: CRC no longer matches
        assert!(matches!(
            decode_all::<HostMsg>(&f)[..],
            [Err(DecodeError::Checksum { .. })]
        ));
        assert_eq!(
            decode_raw::<HostMsg>(&[1, 2]),
            Err(DecodeError::Truncated { at: 2, need: 2 })
        );
        // A device kind sent to the device.
        let f = frame(9, &DeviceMsg::Ack { seq: 1 });
        assert_eq!(
            decode_all::<HostMsg>(&f),
            [Err(DecodeError::UnknownKind { kind: 0x83, at: 1 })]
        );
        // Trailing bytes: a Read with a payload byte and a valid CRC.
        let body = [4u8, 0x04, 0xAA];
        let crc = crc16(&body).to_le_bytes();
        let raw = [body[0], body[1], body[2], crc[0], crc[1]];
        assert_eq!(
            decode_raw::<HostMsg>(&raw),
            Err(DecodeError::TrailingBytes { at: 2, len: 1 })
        );
        // A bad value tag.
        let body = [4u8, 0x03, 1, 0, 0, 0, 7, 0, 0, 0, 0];
        let crc = crc16(&body).to_le_bytes();
        let raw = [&body[..], &crc].concat();
        assert_eq!(
            decode_raw::<HostMsg>(&raw),
            Err(DecodeError::BadValue {
                what: "value tag",
                value: 7,
                at: 6
            })
        );
    }

    /// Frames split across reads decode the same as whole.
    #[test]
    fn frames_split_across_chunks() {
        let mut bytes = frame(0, &HostMsg::StreamStart);
        bytes.extend(frame(
            1,
            &HostMsg::SetOutput {
                k: 5,
                u: Value::Code(-3),
            },
        ));
        let mut d = FrameDecoder::<HostMsg>::new();
        let mut out = Vec::new();
        for chunk in bytes.chunks(3) {
            d.feed(chunk, |r| out.push(r));
        }
        assert_eq!(
            out,
            [
                Ok((0, HostMsg::StreamStart)),
                Ok((
                    1,
                    HostMsg::SetOutput {
                        k: 5,
                        u: Value::Code(-3)
                    }
                ))
            ]
        );
    }

    /// A scale gives a value of either encoding; an f64 value passes bit
    /// for bit.
    #[test]
    fn scale_values_of_both_encodings() {
        let s = Scale {
            bits: 4,
            per_code: 1.0,
            offset: 0.0,
        };
        assert_eq!(s.value(2.5, Encoding::Codes), Value::Code(3));
        assert_eq!(s.value(2.5, Encoding::F64), Value::F64(2.5));
        let x = f64::from_bits(0x7ff8_0000_dead_beef);
        assert_eq!(s.to_f64(Value::F64(x)).to_bits(), x.to_bits());
    }

    /// Caps convert outputs through the DAC scale and readings through the ADC's.
    #[test]
    fn caps_scales() {
        let caps = Caps {
            dac_bits: 16,
            dac_v_per_code: 0.002,
            dac_offset_v: -20.0,
            adc_bits: 16,
            adc_um_per_code: 0.001,
            adc_offset_um: -5.0,
            min_ts_ns: 50_000,
            encoding: Encoding::Codes,
        };
        assert_eq!(caps.u_value(0.0), Value::Code(10_000));
        assert_eq!(caps.u_volts(Value::Code(10_000)), 0.0);
        assert_eq!(caps.y_value(0.0), Value::Code(5_000));
        assert_eq!(caps.y_um(Value::Code(15_000)), 10.0);
    }

    /// Gaps are counted across the wrap at 256.
    #[test]
    fn seq_tracking_wraps() {
        let mut c = SeqCounter::new();
        let seqs: Vec<u8> = (0..300).map(|_| c.next_seq()).collect();
        assert_eq!((seqs[255], seqs[256], seqs[299]), (255, 0, 43));
        let mut t = SeqTracker::new();
        assert_eq!(t.observe(250), 0);
        assert_eq!(t.observe(251), 0);
        assert_eq!(t.observe(2), 6); // 252..=255, 0, 1 lost
        assert_eq!(t.observe(3), 0);
        assert_eq!((t.received(), t.lost()), (4, 6));
        t.reset();
        assert_eq!(t.observe(9), 0);
    }
}
