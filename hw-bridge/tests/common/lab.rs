//! The lab protocol's client side, for the tests that drive a running
//! `hw-bridge serve` ([`super::serve::Bridge`]) over its WebSocket: one
//! client for every test file, and the short experiment they run.
#![allow(dead_code, clippy::unwrap_used)]

use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use piezolab_core::protocol::lab::{self, ClientMsg, ErrorCode, Role, ServerMsg};
use tokio_tungstenite::MaybeTlsStream;
use tokio_tungstenite::tungstenite::{Error as WsError, Message};

use super::serve::Bridge;

/// The client's socket.
pub type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// How long [`Lab::recv`] waits for a message before the test fails.
pub const RECV_TIMEOUT: Duration = Duration::from_secs(20);

/// A refused request: the Error's code and message.
pub type Refusal = (ErrorCode, String);

/// A lab-protocol client, authorised (the bridge's token and origin).
pub struct Lab {
    pub ws: Ws,
    /// The sequence number of the last request sent (1, 2, …).
    pub seq: u32,
    /// Every server message received, in order (clear it to start over).
    pub seen: Vec<ServerMsg>,
    /// The messages that came while [`Lab::reply`] waited for a reply, in
    /// order, not yet taken ([`Lab::take_pushed`]).
    pub pushed: Vec<ServerMsg>,
}

impl Lab {
    /// Opens the WebSocket (no Hello yet); the handshake's error if the
    /// bridge refuses it.
    pub async fn try_connect(b: &Bridge) -> Result<Self, WsError> {
        let req = b.ws_request(&b.token_query(), Some(&b.origin()), None);
        let (ws, _) = tokio_tungstenite::connect_async(req).await?;
        Ok(Self {
            ws,
            seq: 0,
            seen: Vec::new(),
            pushed: Vec::new(),
        })
    }

    /// Opens the WebSocket (no Hello yet).
    pub async fn connect(b: &Bridge) -> Self {
        Self::try_connect(b).await.unwrap()
    }

    /// Says Hello on a fresh connection: its first message must be the
    /// Welcome, then the Ack. Returns the role.
    pub async fn say_hello(&mut self) -> Role {
        assert!(self.seen.is_empty(), "Hello on a used connection");
        self.request(ClientMsg::Hello {
            version: lab::VERSION,
            name: "test client".into(),
        })
        .await
        .unwrap();
        match self.seen.first() {
            Some(ServerMsg::Welcome { role, .. }) => *role,
            other => panic!("the first reply to Hello is not a Welcome: {other:?}"),
        }
    }

    /// Connects and says Hello; returns the client and its role.
    pub async fn hello(b: &Bridge) -> (Self, Role) {
        let mut c = Self::connect(b).await;
        let role = c.say_hello().await;
        (c, role)
    }

    /// As [`Lab::hello`], on a socket whose receive buffer is `bytes`
    /// (the kernel's autotuning off): a reader that stops reading backs
    /// the bridge's writer up once the bridge's own send buffer is full.
    pub async fn hello_with_rcvbuf(b: &Bridge, bytes: u32) -> (Self, Role) {
        let sock = tokio::net::TcpSocket::new_v4().unwrap();
        sock.set_recv_buffer_size(bytes).unwrap();
        let tcp = sock.connect(b.addr).await.unwrap();
        let req = b.ws_request(&b.token_query(), Some(&b.origin()), None);
        let (ws, _) = tokio_tungstenite::client_async(req, MaybeTlsStream::Plain(tcp))
            .await
            .unwrap();
        let mut c = Self {
            ws,
            seq: 0,
            seen: Vec::new(),
            pushed: Vec::new(),
        };
        let role = c.say_hello().await;
        (c, role)
    }

    /// Sends `bytes` as one binary message, as they are.
    pub async fn send_raw(&mut self, bytes: Vec<u8>) {
        self.ws.send(Message::binary(bytes)).await.unwrap();
    }

    /// Sends `m` with the next sequence number; returns that number.
    pub async fn send(&mut self, m: &ClientMsg) -> u32 {
        self.seq += 1;
        let mut v = Vec::new();
        m.encode(self.seq, &mut v);
        self.send_raw(v).await;
        self.seq
    }

    /// The next server message within `t` (pings skipped), kept in
    /// [`Lab::seen`]; None on timeout or a closed socket.
    pub async fn recv_within(&mut self, t: Duration) -> Option<ServerMsg> {
        loop {
            let m = tokio::time::timeout(t, self.ws.next()).await.ok()??.ok()?;
            if let Message::Binary(b) = m {
                let m = ServerMsg::decode(&b).unwrap();
                self.seen.push(m.clone());
                return Some(m);
            }
        }
    }

    /// The next server message; fails the test after [`RECV_TIMEOUT`].
    pub async fn recv(&mut self) -> ServerMsg {
        self.recv_within(RECV_TIMEOUT)
            .await
            .expect("a message within the receive timeout")
    }

    /// Waits for the reply to request `seq`: Ok on its Ack, Err on its
    /// Error. Every message before it goes to [`Lab::pushed`].
    pub async fn reply(&mut self, seq: u32) -> Result<(), Refusal> {
        loop {
            match self.recv().await {
                ServerMsg::Ack { seq: s } if s == seq => return Ok(()),
                ServerMsg::Error {
                    seq: s,
                    code,
                    message,
                    ..
                } if s == seq => return Err((code, message)),
                other => self.pushed.push(other),
            }
        }
    }

    /// Sends a request and waits for its reply ([`Lab::reply`]).
    pub async fn request(&mut self, m: ClientMsg) -> Result<(), Refusal> {
        let seq = self.send(&m).await;
        self.reply(seq).await
    }

    /// Takes [`Lab::pushed`].
    pub fn take_pushed(&mut self) -> Vec<ServerMsg> {
        std::mem::take(&mut self.pushed)
    }

    /// Waits for run `run`'s Summary (any run's if None) in [`Lab::seen`],
    /// sending a Heartbeat every 100 ms meanwhile (as the lab does), at most
    /// 30 s; a pushed Error fails.
    pub async fn summary_of(&mut self, run: Option<u32>) -> serde_json::Value {
        let mut beat = tokio::time::interval(Duration::from_millis(100));
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            assert!(
                Instant::now() < deadline,
                "no Summary in 30 s: {:?}",
                self.seen.last()
            );
            if let Some(m) = self
                .seen
                .iter()
                .find(|m| matches!(m, ServerMsg::Error { seq: 0, .. }))
            {
                panic!("the run failed: {m:?}");
            }
            if let Some(j) = self.seen.iter().find_map(|m| match m {
                ServerMsg::Summary { run: r, json } if run.is_none_or(|x| x == *r) => {
                    Some(serde_json::from_str(json).unwrap())
                }
                _ => None,
            }) {
                return j;
            }
            tokio::select! {
                _ = beat.tick() => { self.send(&ClientMsg::Heartbeat).await; }
                _ = self.recv() => {}
            }
        }
    }

    /// The trips in [`Lab::seen`]: (sample, reason code).
    pub fn trips(&self) -> Vec<(u64, u16)> {
        self.seen
            .iter()
            .filter_map(|m| match m {
                ServerMsg::Trip { k, reason, .. } => Some((*k, *reason)),
                _ => None,
            })
            .collect()
    }

    /// The runs whose start is in [`Lab::seen`].
    pub fn started(&self) -> Vec<u32> {
        self.seen
            .iter()
            .filter_map(|m| match m {
                ServerMsg::RunStarted { run, .. } => Some(*run),
                _ => None,
            })
            .collect()
    }
}

/// A PID run on the simulated stage (a 2 µm, 10 Hz sine about 5 µm) of
/// `duration_s` at sample time `ts`, as an experiment file's text.
pub fn experiment(duration_s: f64, ts: f64) -> String {
    format!(
        "[run]\nsample_time_s = {ts}\nduration_s = {duration_s}\nsteady_state_from_s = 0.0\n\n\
         [reference]\nkind = \"sine\"\namplitude_um = 2.0\nfrequency_hz = 10.0\noffset_um = 5.0\n\n\
         [controller]\nkind = \"pid\"\nkp = 0.1\nki = 0.05\nkd = 0.0\n"
    )
}

/// A Hello frame of the lab protocol, as bytes (for the tests that speak
/// raw frames on a bare socket).
pub fn hello(seq: u32) -> Vec<u8> {
    let mut v = Vec::new();
    ClientMsg::Hello {
        version: piezolab_core::protocol::lab::VERSION,
        name: "server test".into(),
    }
    .encode(seq, &mut v);
    v
}

/// The next binary message on a bare socket (pings and pongs skipped).
pub async fn next_binary<S>(ws: &mut S) -> Vec<u8>
where
    S: futures_util::Stream<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    loop {
        match ws.next().await {
            Some(Ok(Message::Binary(b))) => return b.to_vec(),
            Some(Ok(_)) => {}
            other => panic!("no binary message: {other:?}"),
        }
    }
}
