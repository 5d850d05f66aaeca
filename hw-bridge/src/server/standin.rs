//! [`EchoStandIn`]: the session handler `serve` uses until the session hub
//! (control, queue, watchdog, telemetry) replaces it.

use axum::extract::ws::{Message, WebSocket};
use futures_util::future::BoxFuture;

use super::{ClientInfo, SessionHandler, log};

/// THE STAND-IN for the session layer: it drives no stage. It answers each
/// binary message with the same bytes, ignores text, answers Close with
/// Close (the WebSocket layer does), and logs the client's arrival and departure. It exists so the
/// server's checks can be tested end to end (an authorised client gets an
/// echo, a refused one gets nothing); the session hub replaces it in
/// `serve.rs` and nothing else changes.
#[derive(Debug, Default)]
pub struct EchoStandIn;

impl SessionHandler for EchoStandIn {
    fn connected(&self, mut ws: WebSocket, client: ClientInfo) -> BoxFuture<'static, ()> {
        Box::pin(async move {
            log(format_args!(
                "client {} connected from {} (origin {}, idle timeout {} ms)",
                client.id,
                client.peer,
                client.origin,
                client.idle_timeout.as_millis()
            ));
            // Pings are answered by the WebSocket layer while we read.
            while let Some(Ok(msg)) = ws.recv().await {
                match msg {
                    Message::Binary(b) => {
                        if ws.send(Message::Binary(b)).await.is_err() {
                            break;
                        }
                    }
                    // The Close reply goes out on the next read, which then
                    // ends the stream.
                    Message::Close(_) | Message::Text(_) | Message::Ping(_) | Message::Pong(_) => {}
                }
            }
            log(format_args!("client {} disconnected", client.id));
        })
    }
}
