//! Lab-protocol frames over a byte stream: the board's WebUSB bulk
//! endpoints, which carry bytes in packets of any size with no message
//! boundaries (a WebSocket keeps them; USB does not).
//!
//! Each lab frame (header and payload exactly as on the WebSocket, see
//! [`super::lab`]) travels as COBS of `frame ‖ CRC-16` followed by one
//! 0x00, the framing and checksum of the device protocol
//! ([`super::device::crc16`]), so that a receiver that joins mid-stream or
//! loses a packet is back in step at the next 0x00 and a damaged frame is
//! refused, not misread.
//!
//! [`encode`] appends one framed frame to a buffer; a [`StreamDecoder`]
//! takes the bytes as they come, in any chunks, and hands each complete
//! frame (checksum verified, CRC removed) to its caller. Its buffer grows
//! to the largest frame seen, never past its limit.

use alloc::vec::Vec;

use super::DecodeError;
use super::device::crc16;

/// Bytes a framed frame of `len` bytes takes on the stream at most.
pub const fn framed_len(len: usize) -> usize {
    cobs::max_encoding_length(len + 2) + 1
}

/// Appends `frame` to `out` as COBS of `frame ‖ CRC-16 (LE)`, then 0x00.
/// A reused `out` with room allocates nothing.
pub fn encode(frame: &[u8], out: &mut Vec<u8>) {
    let crc = crc16(frame).to_le_bytes();
    let start = out.len();
    out.resize(start + framed_len(frame.len()), 0);
    let mut enc = cobs::CobsEncoder::new(out.get_mut(start..).unwrap_or_default());
    // The destination was sized by max_encoding_length: neither push can fail.
    let pushed = enc.push(frame).and_then(|()| enc.push(&crc)).is_ok();
    let n = if pushed { enc.finalize() } else { 0 };
    out.truncate(start + n);
    out.push(0);
}

/// An incremental decoder of framed lab frames (see the module doc).
#[derive(Debug)]
pub struct StreamDecoder {
    buf: Vec<u8>,
    max: usize,
    /// Encoded bytes seen in this frame (for error offsets).
    seen: usize,
    /// Decoded bytes of an oversized frame (counted, not kept).
    overflow: Option<usize>,
    state: cobs::DecoderState,
}

impl StreamDecoder {
    /// A decoder that takes frames of at most `max_frame` bytes (the lab
    /// frame, CRC not counted); a longer one is refused at its 0x00 with
    /// [`DecodeError::TooLarge`] and never buffered past the limit.
    pub fn new(max_frame: usize) -> Self {
        Self {
            buf: Vec::new(),
            max: max_frame.saturating_add(2),
            seen: 0,
            overflow: None,
            state: cobs::DecoderState::Idle,
        }
    }

    /// Drops the frame in progress; the next byte starts a new one.
    pub fn reset(&mut self) {
        self.buf.clear();
        self.seen = 0;
        self.overflow = None;
        self.state = cobs::DecoderState::Idle;
    }

    /// Decoded bytes held for the frame in progress.
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    /// Takes a chunk of the stream, calling `f` with every frame that ends
    /// in it: the lab frame (CRC checked and removed), or why it was
    /// refused. Empty frames (0x00 0x00) are skipped.
    pub fn feed(&mut self, bytes: &[u8], mut f: impl FnMut(Result<&[u8], DecodeError>)) {
        use cobs::DecodeResult as R;
        for &byte in bytes {
            let at = self.seen;
            self.seen = self.seen.saturating_add(1);
            match self.state.feed(byte) {
                Ok(R::NoData) if byte == 0 => self.reset(),
                Ok(R::NoData) => {}
                Ok(R::DataStart) => self.buf.clear(),
                Ok(R::DataContinue(b)) => match &mut self.overflow {
                    Some(n) => *n = n.saturating_add(1),
                    None if self.buf.len() < self.max => self.buf.push(b),
                    None => self.overflow = Some(self.buf.len() + 1),
                },
                Ok(R::DataComplete) => {
                    match self.overflow {
                        Some(len) => f(Err(self.too_large(len))),
                        None => f(check(&self.buf)),
                    }
                    self.reset();
                }
                Err(_) => {
                    f(Err(match self.overflow {
                        Some(len) => self.too_large(len),
                        None => DecodeError::Cobs { at },
                    }));
                    self.reset();
                }
            }
        }
    }

    fn too_large(&self, len: usize) -> DecodeError {
        DecodeError::TooLarge {
            what: "lab frame",
            len: len.saturating_sub(2),
            max: self.max - 2,
            at: self.max,
        }
    }
}

/// Checks a decoded `frame ‖ CRC` and returns the frame.
fn check(raw: &[u8]) -> Result<&[u8], DecodeError> {
    let Some(n) = raw.len().checked_sub(2) else {
        return Err(DecodeError::Truncated {
            at: raw.len(),
            need: 2 - raw.len(),
        });
    };
    let (frame, crc) = raw.split_at(n);
    let got = u16::from_le_bytes([crc[0], crc[1]]);
    let want = crc16(frame);
    if got == want {
        Ok(frame)
    } else {
        Err(DecodeError::Checksum { got, want })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::lab::{ClientMsg, ServerMsg};
    use alloc::string::String;
    use alloc::vec;
    use proptest::prelude::*;

    fn frames(stream: &[u8], chunk: usize, max: usize) -> Vec<Result<Vec<u8>, DecodeError>> {
        let mut d = StreamDecoder::new(max);
        let mut out = Vec::new();
        for c in stream.chunks(chunk.max(1)) {
            d.feed(c, |r| out.push(r.map(<[u8]>::to_vec)));
        }
        out
    }

    /// A lab frame survives the stream whole, in chunks of any size, and
    /// decodes to the message that was sent.
    #[test]
    fn lab_frames_round_trip_in_any_chunking() {
        let mut hello = Vec::new();
        ClientMsg::Hello {
            version: 1,
            name: String::from("lab"),
        }
        .encode(7, &mut hello);
        let mut ack = Vec::new();
        ServerMsg::Ack { seq: 7 }.encode(&mut ack);
        let mut stream = Vec::new();
        encode(&hello, &mut stream);
        encode(&ack, &mut stream);
        assert!(stream.len() <= framed_len(hello.len()) + framed_len(ack.len()));
        for chunk in [1, 2, 3, 7, 64, 1000] {
            let got = frames(&stream, chunk, 1024);
            assert_eq!(
                got,
                vec![Ok(hello.clone()), Ok(ack.clone())],
                "chunk {chunk}"
            );
        }
        assert_eq!(ClientMsg::decode(&hello).map(|(s, _)| s), Ok(7));
    }

    /// A flipped byte is refused by its checksum (or COBS), and the next
    /// frame is read again.
    #[test]
    fn damage_is_refused_and_the_stream_resyncs() {
        let mut stream = Vec::new();
        encode(b"first frame", &mut stream);
        let second = stream.len();
        encode(b"second", &mut stream);
        stream[3] ^= 0x40;
        let got = frames(&stream, 5, 64);
        assert_eq!(got.len(), 2);
        assert!(got[0].is_err(), "{:?}", got[0]);
        assert_eq!(got[1], Ok(b"second".to_vec()));
        // Joining mid-frame: the tail of a frame is garbage up to its 0x00.
        let got = frames(&stream[second - 4..], 3, 64);
        assert_eq!(got.last(), Some(&Ok(b"second".to_vec())));
    }

    /// A frame past the limit is refused at its end, naming the limit, and
    /// is never buffered past it.
    #[test]
    fn oversized_frames_are_refused_without_growing() {
        let big = vec![0xAB; 5000];
        let mut stream = Vec::new();
        encode(&big, &mut stream);
        encode(b"ok", &mut stream);
        let mut d = StreamDecoder::new(100);
        let mut out = Vec::new();
        let mut most = 0;
        for c in stream.chunks(64) {
            d.feed(c, |r| out.push(r.map(<[u8]>::to_vec)));
            most = most.max(d.buffered());
        }
        assert!(most <= 102, "buffered {most}");
        assert!(
            matches!(
                out[0],
                Err(DecodeError::TooLarge {
                    len: 5000,
                    max: 100,
                    ..
                })
            ),
            "{:?}",
            out[0]
        );
        assert_eq!(out[1], Ok(b"ok".to_vec()));
    }

    proptest! {
        /// Any frames, any chunking: what comes out is what went in.
        #[test]
        fn any_frames_round_trip(
            fs in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..300), 1..6),
            chunk in 1usize..80,
        ) {
            let mut stream = Vec::new();
            for f in &fs {
                encode(f, &mut stream);
            }
            let got = frames(&stream, chunk, 300);
            let want: Vec<_> = fs.iter().cloned().map(Ok).collect();
            prop_assert_eq!(got, want);
        }

        /// Random bytes never panic and never buffer past the limit.
        #[test]
        fn garbage_is_bounded(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
            let mut d = StreamDecoder::new(50);
            d.feed(&bytes, |_| {});
            prop_assert!(d.buffered() <= 52);
        }
    }
}
