//! The byte-level codec both protocols share: a bounded [`Reader`], a
//! [`Writer`] and the [`DecodeError`] every decoder returns.
//!
//! Every number is little-endian; every float is IEEE-754 binary64. The
//! reader never panics, never indexes out of range and hands out borrowed
//! slices only; a declared length is checked against its maximum and against
//! the bytes that remain *before* anyone allocates for it, so a decoder built
//! on it allocates at most in proportion to its input.

use alloc::vec::Vec;
use core::fmt;

/// Why a frame could not be decoded. Offsets (`at`) count bytes from the
/// start of the frame: the WebSocket message for the lab protocol, the
/// COBS-decoded frame (its `seq` byte is byte 0) for the device protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// The frame ended inside a field.
    Truncated {
        /// Where the field that did not fit starts.
        at: usize,
        /// How many more bytes it needed.
        need: usize,
    },
    /// A frame, a length or a count above its maximum.
    TooLarge {
        /// What was too large, e.g. "lab frame", "experiment text".
        what: &'static str,
        /// Its declared or observed size (bytes, or items for a count).
        len: usize,
        /// The largest size allowed.
        max: usize,
        /// Where the length was declared (or where the frame overflowed).
        at: usize,
    },
    /// A message kind this end does not know (or that the other direction uses).
    UnknownKind {
        /// The kind byte.
        kind: u8,
        /// Where the kind byte is.
        at: usize,
    },
    /// A string that is not valid UTF-8.
    BadUtf8 {
        /// Which string.
        what: &'static str,
        /// The offset of the first byte that is not part of a valid character.
        at: usize,
    },
    /// A field whose value is outside its set: a flag other than 0 or 1, an
    /// unknown enum code, a reserved byte that is not 0, a telemetry batch
    /// whose length is not a multiple of its columns.
    BadValue {
        /// Which field.
        what: &'static str,
        /// The refused value.
        value: u64,
        /// Where the field is.
        at: usize,
    },
    /// Bytes after the end of the message.
    TrailingBytes {
        /// Where the message ended.
        at: usize,
        /// How many bytes follow it.
        len: usize,
    },
    /// A protocol version this end does not speak.
    BadVersion {
        /// The version the frame declared.
        got: u16,
        /// The version this end speaks.
        want: u16,
    },
    /// The frame's CRC-16 does not match its bytes (device protocol).
    Checksum {
        /// The CRC the frame carried.
        got: u16,
        /// The CRC of the bytes received.
        want: u16,
    },
    /// A COBS-encoded frame with a zero byte inside a code group (device
    /// protocol): the link lost or corrupted bytes.
    Cobs {
        /// The offset of the zero in the encoded frame.
        at: usize,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Truncated { at, need } => write!(
                f,
                "truncated frame: the field at byte {at} needs {need} more byte(s)"
            ),
            Self::TooLarge { what, len, max, at } => {
                write!(f, "{what} too large at byte {at}: {len}, at most {max}")
            }
            Self::UnknownKind { kind, at } => {
                write!(f, "unknown message kind 0x{kind:02x} at byte {at}")
            }
            Self::BadUtf8 { what, at } => write!(f, "{what} is not valid UTF-8 at byte {at}"),
            Self::BadValue { what, value, at } => {
                write!(f, "bad {what} at byte {at}: {value}")
            }
            Self::TrailingBytes { at, len } => {
                write!(
                    f,
                    "{len} trailing byte(s) after the message, from byte {at}"
                )
            }
            Self::BadVersion { got, want } => {
                write!(
                    f,
                    "protocol version {got} not supported, this end speaks {want}"
                )
            }
            Self::Checksum { got, want } => write!(
                f,
                "CRC-16 mismatch: the frame carries 0x{got:04x}, its bytes give 0x{want:04x}"
            ),
            Self::Cobs { at } => write!(f, "broken COBS encoding: a zero at byte {at}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for DecodeError {}

/// The width of a length prefix.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Prefix {
    /// One byte: lengths up to 255.
    U8,
    /// Two bytes, little-endian: up to 65 535.
    U16,
    /// Four bytes, little-endian: up to 4 294 967 295 (the lab protocol).
    U32,
}

impl Prefix {
    /// The largest length the prefix can carry.
    pub const fn max(self) -> usize {
        match self {
            Self::U8 => u8::MAX as usize,
            Self::U16 => u16::MAX as usize,
            // Saturates on a 16-bit target; no target of ours has one.
            Self::U32 => {
                if usize::BITS >= 32 {
                    u32::MAX as usize
                } else {
                    usize::MAX
                }
            }
        }
    }
}

/// A bounded reader over one frame. Every method returns a
/// [`DecodeError`] instead of reading past the end.
#[derive(Clone, Debug)]
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `buf`.
    pub const fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    /// The offset of the next byte to read.
    pub const fn position(&self) -> usize {
        self.pos
    }

    /// How many bytes are left.
    pub const fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    /// The next `n` bytes, borrowed.
    pub fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let at = self.pos;
        let rest = self.buf.get(at..).unwrap_or(&[]);
        match rest.get(..n) {
            Some(bytes) => {
                self.pos = at + n;
                Ok(bytes)
            }
            None => Err(DecodeError::Truncated {
                at,
                need: n - rest.len(),
            }),
        }
    }

    /// The next `N` bytes, copied into an array.
    pub fn array<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        let bytes = self.take(N)?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    /// One byte.
    pub fn u8(&mut self) -> Result<u8, DecodeError> {
        Ok(self.array::<1>()?[0])
    }

    /// A little-endian `u16`.
    pub fn u16(&mut self) -> Result<u16, DecodeError> {
        self.array().map(u16::from_le_bytes)
    }

    /// A little-endian `u32`.
    pub fn u32(&mut self) -> Result<u32, DecodeError> {
        self.array().map(u32::from_le_bytes)
    }

    /// A little-endian `u64`.
    pub fn u64(&mut self) -> Result<u64, DecodeError> {
        self.array().map(u64::from_le_bytes)
    }

    /// A little-endian two's-complement `i32`.
    pub fn i32(&mut self) -> Result<i32, DecodeError> {
        self.array().map(i32::from_le_bytes)
    }

    /// An IEEE-754 binary64, little-endian, bit for bit (NaN payloads kept).
    pub fn f64(&mut self) -> Result<f64, DecodeError> {
        self.array().map(f64::from_le_bytes)
    }

    /// A flag byte: 0 is false, 1 is true, anything else is a
    /// [`DecodeError::BadValue`] naming `what`.
    pub fn bool(&mut self, what: &'static str) -> Result<bool, DecodeError> {
        let at = self.pos;
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(DecodeError::BadValue {
                what,
                value: v.into(),
                at,
            }),
        }
    }

    /// A byte that must be 0 (reserved for a later version).
    pub fn zero(&mut self, what: &'static str) -> Result<(), DecodeError> {
        let at = self.pos;
        match self.u8()? {
            0 => Ok(()),
            v => Err(DecodeError::BadValue {
                what,
                value: v.into(),
                at,
            }),
        }
    }

    /// A length prefix of `width`, checked against `max` (else
    /// [`DecodeError::TooLarge`]) and against `remaining() / item` (else
    /// [`DecodeError::Truncated`]): a caller may then allocate `len` items
    /// of at least `item` wire bytes each, as the input pays for them.
    pub fn len(
        &mut self,
        width: Prefix,
        what: &'static str,
        max: usize,
        item: usize,
    ) -> Result<usize, DecodeError> {
        let at = self.pos;
        let len = match width {
            Prefix::U8 => usize::from(self.u8()?),
            Prefix::U16 => usize::from(self.u16()?),
            // A u32 that does not fit usize is above any max.
            Prefix::U32 => usize::try_from(self.u32()?).unwrap_or(usize::MAX),
        };
        if len > max {
            return Err(DecodeError::TooLarge { what, len, max, at });
        }
        let bytes = len.saturating_mul(item);
        if bytes > self.remaining() {
            return Err(DecodeError::Truncated {
                at: self.pos,
                need: bytes - self.remaining(),
            });
        }
        Ok(len)
    }

    /// A length-prefixed byte string of at most `max` bytes, borrowed.
    pub fn bytes(
        &mut self,
        width: Prefix,
        what: &'static str,
        max: usize,
    ) -> Result<&'a [u8], DecodeError> {
        let len = self.len(width, what, max, 1)?;
        self.take(len)
    }

    /// A length-prefixed UTF-8 string of at most `max` bytes, borrowed.
    pub fn str(
        &mut self,
        width: Prefix,
        what: &'static str,
        max: usize,
    ) -> Result<&'a str, DecodeError> {
        let bytes = self.bytes(width, what, max)?;
        let start = self.pos - bytes.len();
        core::str::from_utf8(bytes).map_err(|e| DecodeError::BadUtf8 {
            what,
            at: start + e.valid_up_to(),
        })
    }

    /// Ends the message: any byte left is a [`DecodeError::TrailingBytes`].
    pub fn finish(&self) -> Result<(), DecodeError> {
        match self.remaining() {
            0 => Ok(()),
            len => Err(DecodeError::TrailingBytes { at: self.pos, len }),
        }
    }
}

/// Where a [`Writer`] puts its bytes.
pub trait Sink {
    /// Appends `bytes`.
    fn put(&mut self, bytes: &[u8]);
}

impl Sink for Vec<u8> {
    #[inline]
    fn put(&mut self, bytes: &[u8]) {
        self.extend_from_slice(bytes);
    }
}

/// Appends a message's fields to a [`Sink`], by default a `Vec<u8>`
/// (the writer never clears it: frames can be appended back to back).
#[derive(Debug)]
pub struct Writer<'a, S: Sink + ?Sized = Vec<u8>> {
    out: &'a mut S,
}

impl<'a, S: Sink + ?Sized> Writer<'a, S> {
    /// A writer appending to `out`.
    pub fn new(out: &'a mut S) -> Self {
        Self { out }
    }

    /// Raw bytes, no prefix.
    #[inline]
    pub fn raw(&mut self, bytes: &[u8]) {
        self.out.put(bytes);
    }

    /// One byte.
    #[inline]
    pub fn u8(&mut self, v: u8) {
        self.raw(&[v]);
    }

    /// A little-endian `u16`.
    #[inline]
    pub fn u16(&mut self, v: u16) {
        self.raw(&v.to_le_bytes());
    }

    /// A little-endian `u32`.
    #[inline]
    pub fn u32(&mut self, v: u32) {
        self.raw(&v.to_le_bytes());
    }

    /// A little-endian `u64`.
    #[inline]
    pub fn u64(&mut self, v: u64) {
        self.raw(&v.to_le_bytes());
    }

    /// A little-endian two's-complement `i32`.
    #[inline]
    pub fn i32(&mut self, v: i32) {
        self.raw(&v.to_le_bytes());
    }

    /// An IEEE-754 binary64, little-endian, bit for bit.
    #[inline]
    pub fn f64(&mut self, v: f64) {
        self.raw(&v.to_le_bytes());
    }

    /// A flag byte, 0 or 1.
    #[inline]
    pub fn bool(&mut self, v: bool) {
        self.u8(u8::from(v));
    }

    /// A length prefix of `width`; a length above the prefix's range is
    /// written as its maximum (callers keep lengths within the reader's
    /// limits, which are all far below).
    pub fn len(&mut self, width: Prefix, len: usize) {
        let len = len.min(width.max());
        match width {
            Prefix::U8 => self.u8(len as u8),
            Prefix::U16 => self.u16(len as u16),
            Prefix::U32 => self.u32(len as u32),
        }
    }

    /// A length-prefixed byte string (cut to the prefix's range).
    pub fn bytes(&mut self, width: Prefix, bytes: &[u8]) {
        let bytes = bytes.get(..width.max()).unwrap_or(bytes);
        self.len(width, bytes.len());
        self.raw(bytes);
    }

    /// A length-prefixed UTF-8 string (cut at a character boundary to the
    /// prefix's range, so it stays valid UTF-8).
    pub fn str(&mut self, width: Prefix, s: &str) {
        let mut end = s.len().min(width.max());
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        self.bytes(width, s.as_bytes().get(..end).unwrap_or_default());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::string::ToString;

    /// Every fixed-width field reads back what was written, little-endian.
    #[test]
    fn numbers_round_trip_little_endian() {
        let mut out = Vec::new();
        let mut w = Writer::new(&mut out);
        w.u8(0xAB);
        w.u16(0x1234);
        w.u32(0xDEAD_BEEF);
        w.u64(0x0102_0304_0506_0708);
        w.i32(-2);
        w.f64(-1.5);
        w.bool(true);
        assert_eq!(&out[1..3], &[0x34, 0x12]);
        let mut r = Reader::new(&out);
        assert_eq!(r.u8(), Ok(0xAB));
        assert_eq!(r.u16(), Ok(0x1234));
        assert_eq!(r.u32(), Ok(0xDEAD_BEEF));
        assert_eq!(r.u64(), Ok(0x0102_0304_0506_0708));
        assert_eq!(r.i32(), Ok(-2));
        assert_eq!(r.f64(), Ok(-1.5));
        assert_eq!(r.bool("flag"), Ok(true));
        assert_eq!(r.finish(), Ok(()));
    }

    /// Reading past the end says where and how much was missing, and moves nothing.
    #[test]
    fn truncation_is_an_error_with_its_offset() {
        let mut r = Reader::new(&[1, 2, 3]);
        assert_eq!(r.u8(), Ok(1));
        assert_eq!(r.u32(), Err(DecodeError::Truncated { at: 1, need: 2 }));
        assert_eq!(r.position(), 1);
        assert_eq!(r.u16(), Ok(0x0302));
        assert_eq!(r.u8(), Err(DecodeError::Truncated { at: 3, need: 1 }));
    }

    /// A declared length is refused against its maximum and the remaining
    /// input before anything is taken.
    #[test]
    fn lengths_are_checked_before_use() {
        let mut big = Vec::new();
        Writer::new(&mut big).u32(u32::MAX);
        let mut r = Reader::new(&big);
        assert_eq!(
            r.str(Prefix::U32, "name", 16),
            Err(DecodeError::TooLarge {
                what: "name",
                len: u32::MAX as usize,
                max: 16,
                at: 0
            })
        );
        let mut short = Vec::new();
        Writer::new(&mut short).str(Prefix::U16, "hello");
        short.truncate(5);
        let mut r = Reader::new(&short);
        assert_eq!(
            r.str(Prefix::U16, "name", 16),
            Err(DecodeError::Truncated { at: 2, need: 2 })
        );
        // A count of 8-byte items: 3 declared, 16 bytes left.
        let mut r = Reader::new(&[3, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
        assert_eq!(
            r.len(Prefix::U32, "values", 100, 8),
            Err(DecodeError::Truncated { at: 4, need: 8 })
        );
    }

    /// Strings of every prefix width round-trip; bad UTF-8 names its byte.
    #[test]
    fn strings_round_trip_and_utf8_is_checked() {
        for width in [Prefix::U8, Prefix::U16, Prefix::U32] {
            let mut out = Vec::new();
            Writer::new(&mut out).str(width, "µm/s");
            let mut r = Reader::new(&out);
            assert_eq!(r.str(width, "unit", 64), Ok("µm/s"));
            assert_eq!(r.finish(), Ok(()));
        }
        let bad = [3, b'a', 0xC3, 0x28];
        let mut r = Reader::new(&bad);
        assert_eq!(
            r.str(Prefix::U8, "unit", 64),
            Err(DecodeError::BadUtf8 {
                what: "unit",
                at: 2
            })
        );
    }

    /// A string longer than its prefix is cut at a character boundary.
    #[test]
    fn writer_cuts_oversized_strings_at_a_char_boundary() {
        let s = "é".repeat(200); // 400 bytes
        let mut out = Vec::new();
        Writer::new(&mut out).str(Prefix::U8, &s);
        assert_eq!(out[0], 254);
        let mut r = Reader::new(&out);
        assert_eq!(r.str(Prefix::U8, "s", 255).map(str::len), Ok(254));
    }

    /// Flags and reserved bytes accept only their values.
    #[test]
    fn flags_and_reserved_bytes_are_strict() {
        let mut r = Reader::new(&[2, 1]);
        assert_eq!(
            r.bool("live"),
            Err(DecodeError::BadValue {
                what: "live",
                value: 2,
                at: 0
            })
        );
        assert_eq!(
            r.zero("reserved"),
            Err(DecodeError::BadValue {
                what: "reserved",
                value: 1,
                at: 1
            })
        );
        let r = Reader::new(&[0; 3]);
        assert_eq!(
            r.finish(),
            Err(DecodeError::TrailingBytes { at: 0, len: 3 })
        );
    }

    /// The messages people will read in logs and in the lab (snapshot).
    #[test]
    fn display_texts() {
        let cases = [
            (
                DecodeError::Truncated { at: 12, need: 8 },
                "truncated frame: the field at byte 12 needs 8 more byte(s)",
            ),
            (
                DecodeError::TooLarge {
                    what: "lab frame",
                    len: 9_000_000,
                    max: 8_388_608,
                    at: 0,
                },
                "lab frame too large at byte 0: 9000000, at most 8388608",
            ),
            (
                DecodeError::UnknownKind { kind: 0x7f, at: 0 },
                "unknown message kind 0x7f at byte 0",
            ),
            (
                DecodeError::BadValue {
                    what: "role",
                    value: 9,
                    at: 16,
                },
                "bad role at byte 16: 9",
            ),
            (
                DecodeError::BadVersion { got: 2, want: 1 },
                "protocol version 2 not supported, this end speaks 1",
            ),
            (
                DecodeError::Checksum {
                    got: 0x1234,
                    want: 0xbeef,
                },
                "CRC-16 mismatch: the frame carries 0x1234, its bytes give 0xbeef",
            ),
            (
                DecodeError::TrailingBytes { at: 8, len: 3 },
                "3 trailing byte(s) after the message, from byte 8",
            ),
        ];
        for (err, text) in cases {
            assert_eq!(err.to_string(), text);
        }
    }
}
