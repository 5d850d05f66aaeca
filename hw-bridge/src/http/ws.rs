//! The WebSocket a session gets: axum's, with the refusal of a message over
//! [`super::MAX_WS_MESSAGE`] as the lab protocol states it.
//!
//! A message longer than the protocol's `MAX_FRAME` is not read (holding it
//! would cost its size in memory, and nothing bounds that size): the
//! WebSocket layer stops at its frame header. The session then learns of it
//! as an error of the stream, as before, but first the client is sent an
//! `Error(TooLarge)` (seq 0: the frame's own header was not read) and a
//! Close with code 1009 (Message Too Big), and the connection is marked to
//! linger: when the session drops it, the rest of the message still in
//! flight is read and discarded (see [`super::net::Linger`]) so that the
//! client receives the Error and the close instead of a reset that would
//! discard them.

use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::task::{Context, Poll, ready};

use axum::extract::ws::{CloseFrame, Message};
use futures_util::{Sink, Stream};
use piezolab_core::protocol::DecodeError;
use piezolab_core::protocol::lab::{self, MAX_FRAME};

/// The WebSocket close code for a message too big to process (RFC 6455,
/// 7.4.1).
pub const CLOSE_TOO_BIG: u16 = 1009;

/// A session's WebSocket: a [`Stream`] of messages and a [`Sink`] for them,
/// as axum's (`split()` it as that one).
pub struct WebSocket {
    inner: axum::extract::ws::WebSocket,
    refusal: Refusal,
    linger: Arc<AtomicBool>,
}

impl std::fmt::Debug for WebSocket {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WebSocket").finish_non_exhaustive()
    }
}

/// Where the refusal of an oversized message stands.
enum Refusal {
    /// Nothing refused.
    None,
    /// Sending the Error (step 0), the Close (1), flushing (2), for a
    /// message of `len` bytes; the stream's error is given to the session
    /// after.
    Sending {
        step: u8,
        len: usize,
        err: Option<axum::Error>,
    },
    /// Done: the stream has ended.
    Done,
}

impl WebSocket {
    /// Wraps `inner`; `linger` is the connection's flag (set when an
    /// oversized message is refused).
    pub(crate) fn new(inner: axum::extract::ws::WebSocket, linger: Arc<AtomicBool>) -> Self {
        Self {
            inner,
            refusal: Refusal::None,
            linger,
        }
    }
}

/// The size a WebSocket-layer error says was too large, if it is that one.
fn too_large(e: &axum::Error) -> Option<usize> {
    use tokio_tungstenite::tungstenite::error::{CapacityError, Error};
    let source = std::error::Error::source(e)?;
    match source.downcast_ref::<Error>()? {
        Error::Capacity(CapacityError::MessageTooLong { size, .. }) => Some(*size),
        _ => None,
    }
}

/// The `Error(TooLarge)` frame for a message of `len` bytes.
pub fn too_large_reply(len: usize) -> Vec<u8> {
    let msg = lab::error_reply(
        0,
        &DecodeError::TooLarge {
            what: "lab frame",
            len,
            max: MAX_FRAME,
            at: 0,
        },
    );
    let mut out = Vec::new();
    msg.encode(&mut out);
    out
}

impl Stream for WebSocket {
    type Item = Result<Message, axum::Error>;

    fn poll_next(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        let this = self.get_mut();
        loop {
            match &mut this.refusal {
                Refusal::None => {
                    let item = ready!(Pin::new(&mut this.inner).poll_next(cx));
                    match item {
                        Some(Err(e)) => match too_large(&e) {
                            Some(len) => {
                                this.linger.store(true, Ordering::Relaxed);
                                this.refusal = Refusal::Sending {
                                    step: 0,
                                    len,
                                    err: Some(e),
                                };
                            }
                            None => return Poll::Ready(Some(Err(e))),
                        },
                        other => return Poll::Ready(other),
                    }
                }
                Refusal::Sending { step, len, err } => {
                    let mut inner = Pin::new(&mut this.inner);
                    let sent = match *step {
                        0 | 1 => match ready!(inner.as_mut().poll_ready(cx)) {
                            Ok(()) => {
                                let m = if *step == 0 {
                                    Message::Binary(too_large_reply(*len).into())
                                } else {
                                    Message::Close(Some(CloseFrame {
                                        code: CLOSE_TOO_BIG,
                                        reason: format!("message over {MAX_FRAME} bytes").into(),
                                    }))
                                };
                                inner.start_send(m)
                            }
                            Err(e) => Err(e),
                        },
                        _ => ready!(inner.poll_flush(cx)),
                    };
                    match sent {
                        Ok(()) if *step < 2 => *step += 1,
                        // Flushed, or the socket failed: either way the
                        // session hears of the refused message now.
                        _ => {
                            let e = err.take();
                            this.refusal = Refusal::Done;
                            return Poll::Ready(e.map(Err));
                        }
                    }
                }
                Refusal::Done => return Poll::Ready(None),
            }
        }
    }
}

impl Sink<Message> for WebSocket {
    type Error = axum::Error;

    fn poll_ready(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        Pin::new(&mut self.get_mut().inner).poll_ready(cx)
    }

    fn start_send(self: Pin<&mut Self>, item: Message) -> Result<(), Self::Error> {
        Pin::new(&mut self.get_mut().inner).start_send(item)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        Pin::new(&mut self.get_mut().inner).poll_flush(cx)
    }

    fn poll_close(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        Pin::new(&mut self.get_mut().inner).poll_close(cx)
    }
}
