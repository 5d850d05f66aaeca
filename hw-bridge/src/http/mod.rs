//! The lab's HTTP server: static files, the `/ws` WebSocket upgrade, and
//! who may use them. It knows nothing of the stage: the session layer
//! (`crate::session`) implements [`SessionHandler`] on top of it, and the
//! `serve` subcommand (`crate::serve`) wires the two together.
//!
//! axum routes the requests (tower-http serves the files, gzip/brotli
//! compresses them), but the accept loop and the HTTP/1.1 connections are
//! our own (hyper's `http1` with upgrades), because `axum::serve` exposes
//! none of the limits below.
//!
//! # Checks (see [`auth`])
//! - Every request: `Host` names the loopback address or the listen address
//!   with the bound port, else 403 (DNS rebinding).
//! - `/ws` upgrade: an `Origin` that is the bridge's own or
//!   `--allow-origin`'s, else 403 (cross-site WebSocket hijacking); then the
//!   session token as the `token` query parameter, compared in constant
//!   time, else 403. A refusal logs one line on stderr with the peer and the
//!   reason; no response and no log line ever contains the token.
//! - Files: see [`files`] (no path out of the folder, links included).
//!
//! # Limits
//! | what | limit | beyond it |
//! |---|---|---|
//! | request line + headers | [`MAX_HEAD_BYTES`] | 431 and close |
//! | request body | [`MAX_BODY_BYTES`] | 413 |
//! | methods on files | `GET`, `HEAD` | 405 |
//! | time to send a request's head | [`ServerConfig::header_timeout`] (also the keep-alive wait between requests) | close |
//! | no byte either way, any connection, WebSockets included | [`ServerConfig::idle_timeout`] | close |
//! | connections not (yet) an authorised WebSocket: every HTTP connection, a `/ws` before its checks | [`ServerConfig::max_unauthenticated`] | the oldest of them is closed for each new one, one log line per episode |
//! | life of such a connection | [`ServerConfig::unauthenticated_deadline`] | closed after its current response |
//! | authorised WebSocket sessions | [`ServerConfig::max_connections`] | the upgrade is refused with 503, one log line per episode |
//! | accept failing (out of descriptors: EMFILE, ENFILE, ENOBUFS, ENOMEM) | — | pause 10 ms, doubling to 1 s, one log line per episode |
//! | WebSocket message or frame | [`MAX_WS_MESSAGE`] | not read: `Error(TooLarge)`, close code 1009, the rest of it read and discarded ([`ws`]) |
//!
//! The idle timeout applies to upgraded WebSockets too: **a session handler
//! must keep reading its socket and send a Ping more often than
//! [`ClientInfo::idle_timeout`]** (a third of it is a good period), so that a
//! live client that has nothing to say (an observer) is never cut. Bytes
//! moving either way count, so the session's own pings and telemetry keep a
//! socket up even when the peer has vanished without a FIN: a session that
//! must notice a vanished peer (the controlling client) checks that its
//! pongs come back, as its watchdog does for commands.
//!
//! # Shutdown order
//! 1. The caller's `shutdown` future resolves (in `hw-bridge serve`: SIGINT or
//!    SIGTERM).
//! 2. [`serve`] stops accepting, closes the listening socket, tells every
//!    HTTP connection to close after its current response, and returns at
//!    once: it waits for no client.
//! 3. The caller, the session layer, parks the stage (output ramped to the
//!    safe value at the slew limit), then closes its WebSockets and flushes
//!    its records. The server holds no WebSocket state: the sessions it
//!    started are the session layer's to end.
//! 4. The caller drops the runtime and the process exits.

use std::fmt;
use std::io::{self, Write};
use std::net::SocketAddr;
use std::num::NonZeroUsize;
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use axum::Router;
use axum::extract::ws::WebSocketUpgrade;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::{ConnectInfo, Extension, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, Uri, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{any, get};
use futures_util::future::BoxFuture;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{Semaphore, watch};
use tower::ServiceExt;
use tower_http::compression::CompressionLayer;
use tower_http::limit::RequestBodyLimitLayer;

pub mod auth;
pub mod files;
pub mod net;
pub mod ws;

pub use auth::{Origin, Token};
pub use files::WwwRoot;
pub use ws::WebSocket;

use auth::Gate;
use net::{AcceptBackoff, CapEpisode, IdleTimeout, Linger, UnauthSlot, Unauthenticated};

/// Largest WebSocket message and frame accepted from a client, in bytes:
/// the lab protocol's `MAX_FRAME`. A longer one is refused as the protocol
/// states (see [`ws`]: `Error(TooLarge)`, close code 1009).
pub const MAX_WS_MESSAGE: usize = piezolab_core::protocol::lab::MAX_FRAME;

/// Largest request line plus headers, in bytes (hyper's read buffer; hyper
/// answers 431 and closes beyond it). The lab's longest request, the page
/// URL with its 64-digit token, is well under 1 KiB.
pub const MAX_HEAD_BYTES: usize = 16 * 1024;

/// Largest request body, in bytes: the server takes no uploads (413 beyond).
pub const MAX_BODY_BYTES: usize = 1024;

/// Default [`ServerConfig::header_timeout`].
pub const DEFAULT_HEADER_TIMEOUT: Duration = Duration::from_secs(10);

/// Default [`ServerConfig::idle_timeout`].
pub const DEFAULT_IDLE_TIMEOUT: Duration = Duration::from_secs(30);

/// Default [`ServerConfig::max_connections`].
// Evaluated at compile time: the `expect` cannot fire at run time.
pub const DEFAULT_MAX_CONNECTIONS: NonZeroUsize = NonZeroUsize::new(128).expect("not zero");

/// Default [`ServerConfig::max_unauthenticated`].
// Evaluated at compile time: the `expect` cannot fire at run time.
pub const DEFAULT_MAX_UNAUTHENTICATED: NonZeroUsize = NonZeroUsize::new(32).expect("not zero");

/// Default [`ServerConfig::unauthenticated_deadline`].
pub const DEFAULT_UNAUTHENTICATED_DEADLINE: Duration = Duration::from_secs(5);

/// What the server needs to run. Build with [`ServerConfig::new`], then
/// adjust the limits.
#[derive(Clone, Debug)]
pub struct ServerConfig {
    /// The folder of the lab's files.
    pub www: WwwRoot,
    /// The session token every WebSocket upgrade must carry.
    pub token: Token,
    /// Origins whose pages may open `/ws`, besides the bridge's own
    /// (`--allow-origin`). Exact match on scheme, host and port.
    pub allow_origins: Vec<Origin>,
    /// Longest time a client may take to send a request line and its
    /// headers, counted from when the server starts waiting for them (so it
    /// is also the keep-alive wait between requests). Default 10 s; 1 s to a
    /// minute is sensible; must not be zero.
    pub header_timeout: Duration,
    /// A connection on which no byte moved either way for this long is
    /// closed, WebSockets included (their session pings to stay up).
    /// Default 30 s; must not be zero.
    pub idle_timeout: Duration,
    /// Most authorised WebSocket sessions at once; an upgrade beyond it is
    /// refused with 503. Default 128 (a lab page holds one; together with
    /// [`ServerConfig::max_unauthenticated`], keep it below the process's
    /// descriptor limit).
    pub max_connections: NonZeroUsize,
    /// Most connections at once that are not an authorised WebSocket (every
    /// HTTP connection, the page's files included, and a `/ws` request
    /// before its checks pass). They never take a session's place; at this
    /// budget the oldest of them is closed for each new one, so that a
    /// process that opens connections and never authenticates churns its
    /// own connections and keeps nobody out. Default 32 (a browser opens
    /// about 6 for a page).
    pub max_unauthenticated: NonZeroUsize,
    /// How long a connection may stay unauthenticated: this long after its
    /// accept it is closed after its current response (a browser opens
    /// another when it needs one). Default 5 s; must not be zero.
    pub unauthenticated_deadline: Duration,
}

impl ServerConfig {
    /// The configuration with the default limits.
    pub fn new(www: WwwRoot, token: Token) -> Self {
        Self {
            www,
            token,
            allow_origins: Vec::new(),
            header_timeout: DEFAULT_HEADER_TIMEOUT,
            idle_timeout: DEFAULT_IDLE_TIMEOUT,
            max_connections: DEFAULT_MAX_CONNECTIONS,
            max_unauthenticated: DEFAULT_MAX_UNAUTHENTICATED,
            unauthenticated_deadline: DEFAULT_UNAUTHENTICATED_DEADLINE,
        }
    }
}

/// Who a WebSocket client is, as the server saw it at the upgrade.
#[derive(Clone, Debug)]
pub struct ClientInfo {
    /// Numbered from 1 in order of upgrade, unique for the server's life.
    pub id: u32,
    /// The client's address.
    pub peer: SocketAddr,
    /// The `Origin` the upgrade came with (one of the allowed ones).
    pub origin: String,
    /// The server's idle timeout: the session must send a Ping more often
    /// than this (and keep reading), or the socket is closed.
    pub idle_timeout: Duration,
}

/// The session layer, as the server sees it: it receives each authorised
/// WebSocket and runs it. Implemented by the session hub; until that exists,
/// by the session hub.
pub trait SessionHandler: Send + Sync + 'static {
    /// Runs one WebSocket client to its end (the server holds no other state
    /// about it). The session counts against
    /// [`ServerConfig::max_connections`] until the returned future ends.
    fn connected(&self, ws: WebSocket, client: ClientInfo) -> BoxFuture<'static, ()>;
}

/// Writes one log line on stderr, `hw-bridge: ...`. Never fails, never
/// panics (a closed stderr loses the line).
pub fn log(args: fmt::Arguments<'_>) {
    let _ = writeln!(io::stderr().lock(), "hw-bridge: {args}");
}

/// The two lines `hw-bridge serve` prints: the page to open (with the
/// token) and the WebSocket address (without it).
pub fn lab_urls(local: SocketAddr, token: &Token) -> (String, String) {
    (
        format!("http://{local}/?token={}", token.as_str()),
        format!("ws://{local}/ws"),
    )
}

/// What every request handler shares.
struct Shared {
    www: WwwRoot,
    gate: Gate,
    handler: Arc<dyn SessionHandler>,
    next_id: AtomicU32,
    idle_timeout: Duration,
    /// The budget of connections not yet an authorised WebSocket.
    unauth: Arc<Unauthenticated>,
    /// The authorised sessions' places ([`ServerConfig::max_connections`]).
    sessions: Arc<Semaphore>,
    max_sessions: usize,
    sessions_full: std::sync::Mutex<CapEpisode>,
}

/// What a connection's requests know of it: its id in the
/// [`Unauthenticated`] budget, and its linger flag ([`net::Linger`]).
#[derive(Clone, Debug)]
struct ConnId(u64, Arc<std::sync::atomic::AtomicBool>);

/// Serves the lab on `listener` until `shutdown` resolves; see the module
/// doc for the checks, the limits and the shutdown order. Returns as soon
/// as the listener is closed, without waiting for connections.
///
/// Errors: an invalid configuration (a zero timeout) or an unreadable local
/// address; a failing accept is retried with backoff, never returned.
pub async fn serve(
    cfg: ServerConfig,
    listener: TcpListener,
    handler: Arc<dyn SessionHandler>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> io::Result<()> {
    if cfg.header_timeout.is_zero()
        || cfg.idle_timeout.is_zero()
        || cfg.unauthenticated_deadline.is_zero()
    {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "the header and idle timeouts and the unauthenticated deadline must not be zero",
        ));
    }
    let local = listener.local_addr()?;
    let shared = Arc::new(Shared {
        www: cfg.www,
        gate: Gate::new(local, cfg.token, &cfg.allow_origins),
        handler,
        next_id: AtomicU32::new(1),
        idle_timeout: cfg.idle_timeout,
        unauth: Unauthenticated::new(cfg.max_unauthenticated.get()),
        sessions: Arc::new(Semaphore::new(cfg.max_connections.get())),
        max_sessions: cfg.max_connections.get(),
        sessions_full: std::sync::Mutex::default(),
    });
    let unauth = Arc::clone(&shared.unauth);
    log(format_args!(
        "WebSocket upgrades accepted from origins {}",
        shared.gate.origins().join(", ")
    ));
    let app = router(shared);
    let mut http = http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(cfg.header_timeout)
        .max_buf_size(MAX_HEAD_BYTES)
        .keep_alive(true);
    let (stop_tx, stop_rx) = watch::channel(false);
    let mut backoff = AcceptBackoff::default();
    let mut shutdown = std::pin::pin!(shutdown);
    loop {
        let accepted = tokio::select! {
            biased;
            () = &mut shutdown => break,
            r = listener.accept() => r,
        };
        match accepted {
            Ok((stream, peer)) => {
                backoff.succeeded();
                // At the budget the oldest unauthenticated connection makes
                // room: a new one is always served.
                let (slot, evicted) = unauth.admit();
                tokio::spawn(connection(
                    stream,
                    peer,
                    Unauth {
                        slot,
                        evicted,
                        deadline: cfg.unauthenticated_deadline,
                    },
                    app.clone(),
                    http.clone(),
                    cfg.idle_timeout,
                    stop_rx.clone(),
                ));
            }
            Err(e) if net::per_connection(&e) => {}
            Err(e) => {
                // Typically EMFILE: the pending connection stays queued and
                // an immediate retry fails again, so pause (doubling).
                let pause = backoff.failed(&e);
                tokio::select! {
                    biased;
                    () = &mut shutdown => break,
                    () = tokio::time::sleep(pause) => {}
                }
            }
        }
    }
    drop(listener);
    let _ = stop_tx.send(true);
    Ok(())
}

/// How long a connection past its unauthenticated deadline may take to
/// finish the response it is in before it is cut.
const UNAUTHENTICATED_GRACE: Duration = Duration::from_secs(1);

/// A connection's standing in the unauthenticated budget.
struct Unauth {
    slot: UnauthSlot,
    evicted: net::Evicted,
    deadline: Duration,
}

/// Runs one HTTP/1.1 connection (and hands its upgrade, if any, to `/ws`).
/// Until it is an authorised WebSocket it is closed at once when evicted
/// from the unauthenticated budget, and after its current response once
/// its deadline has passed.
async fn connection(
    stream: TcpStream,
    peer: SocketAddr,
    unauth: Unauth,
    app: Router,
    http: http1::Builder,
    idle: Duration,
    mut stop: watch::Receiver<bool>,
) {
    // Telemetry goes out in small frames: no Nagle delay.
    let _ = stream.set_nodelay(true);
    let Unauth {
        slot,
        evicted,
        deadline,
    } = unauth;
    let linger = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let id = ConnId(slot.id, Arc::clone(&linger));
    let io = TokioIo::new(IdleTimeout::new(Linger::new(stream, linger), idle));
    let svc = hyper::service::service_fn(move |mut req: hyper::Request<hyper::body::Incoming>| {
        req.extensions_mut().insert(ConnectInfo(peer));
        req.extensions_mut().insert(id.clone());
        app.clone().oneshot(req)
    });
    let conn = http.serve_connection(io, svc).with_upgrades();
    let mut conn = std::pin::pin!(conn);
    let mut evicted = Some(evicted);
    let expiry = tokio::time::sleep(deadline);
    let mut expiry = std::pin::pin!(expiry);
    let mut expired = false;
    // Errors (a timeout, a malformed or oversized head, a reset) end the
    // connection silently: logging them would hand the log to any client.
    loop {
        tokio::select! {
            _ = conn.as_mut() => return,
            _ = stop.wait_for(|s| *s) => break,
            Some(r) = async {
                match evicted.as_mut() {
                    Some(e) => Some(e.await),
                    None => None,
                }
            }, if evicted.is_some() => {
                match r {
                    // Room for a newer connection: closed now.
                    Ok(()) => return,
                    // Authorised: neither evicted nor expired from now on.
                    Err(_) => evicted = None,
                }
            }
            () = &mut expiry, if evicted.is_some() => {
                if expired {
                    // The grace is over (a request still half sent): closed.
                    return;
                }
                expired = true;
                if !slot.owner_has(slot.id) {
                    continue;
                }
                conn.as_mut().graceful_shutdown();
                expiry
                    .as_mut()
                    .reset(tokio::time::Instant::now() + UNAUTHENTICATED_GRACE);
            }
        }
    }
    conn.as_mut().graceful_shutdown();
    let _ = conn.await;
}

/// The routes: `/ws`, and files for everything else; then, outermost
/// first, security headers, the Host check and the body limit.
fn router(shared: Arc<Shared>) -> Router {
    let files = any(files::handler).layer(CompressionLayer::new());
    Router::new()
        .route("/ws", get(ws_upgrade))
        .fallback(files)
        .with_state(shared.clone())
        .layer(RequestBodyLimitLayer::new(MAX_BODY_BYTES))
        .layer(middleware::from_fn_with_state(shared, check_host))
        .layer(middleware::map_response(security_headers))
}

/// 403 with a body that says nothing more.
fn forbidden() -> Response {
    (
        StatusCode::FORBIDDEN,
        [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
        "forbidden\n",
    )
        .into_response()
}

/// A header that must appear at most once: its value, `None` if absent, and
/// an empty value (which no check accepts) if repeated, so that a second
/// `Host` or `Origin` cannot hide behind the first.
fn single(headers: &HeaderMap, name: header::HeaderName) -> Option<&[u8]> {
    let mut all = headers.get_all(name).iter();
    let first = all.next()?;
    Some(if all.next().is_some() {
        b""
    } else {
        first.as_bytes()
    })
}

/// The Host check, on every request.
async fn check_host(
    State(shared): State<Arc<Shared>>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    req: Request,
    next: Next,
) -> Response {
    let host = single(req.headers(), header::HOST);
    let authority = req.uri().authority().map(|a| a.as_str());
    if let Err(why) = shared.gate.check_host(host, authority) {
        let what = if req.uri().path() == "/ws" {
            "WebSocket upgrade"
        } else {
            "request"
        };
        log(format_args!("refused {what} from {peer}: {why}"));
        return forbidden();
    }
    next.run(req).await
}

/// Headers on every response. `Referrer-Policy: no-referrer` matters: the
/// page's own URL carries the token, and a link followed from the lab
/// must not send it to another site.
async fn security_headers(mut resp: Response) -> Response {
    let h = resp.headers_mut();
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::X_FRAME_OPTIONS,
        HeaderValue::from_static("SAMEORIGIN"),
    );
    h.insert(
        "cross-origin-resource-policy",
        HeaderValue::from_static("same-origin"),
    );
    h.entry(header::CACHE_CONTROL)
        .or_insert(HeaderValue::from_static("no-cache"));
    resp
}

/// `/ws`: the Origin and token checks, then the upgrade, handed to the
/// session handler.
async fn ws_upgrade(
    State(shared): State<Arc<Shared>>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    Extension(ConnId(conn, linger)): Extension<ConnId>,
    headers: HeaderMap,
    uri: Uri,
    upgrade: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    let origin = single(&headers, header::ORIGIN);
    if let Err(why) = shared.gate.check_upgrade(origin, uri.query()) {
        log(format_args!("refused WebSocket upgrade from {peer}: {why}"));
        return forbidden();
    }
    // Authorised, but perhaps not a valid upgrade (axum says why).
    let upgrade = match upgrade {
        Ok(u) => u,
        Err(rejection) => return rejection.into_response(),
    };
    // A session's place, apart from the unauthenticated budget; none left:
    // 503, one log line per episode.
    let permit = match Arc::clone(&shared.sessions).try_acquire_owned() {
        Ok(p) => {
            lock_episode(&shared).admitted();
            p
        }
        Err(_) => {
            lock_episode(&shared).refused(shared.max_sessions);
            return (
                StatusCode::SERVICE_UNAVAILABLE,
                [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
                "too many lab sessions\n",
            )
                .into_response();
        }
    };
    shared.unauth.authorised(conn);
    let client = ClientInfo {
        id: shared.next_id.fetch_add(1, Ordering::Relaxed),
        peer,
        origin: String::from_utf8_lossy(origin.unwrap_or_default()).into_owned(),
        idle_timeout: shared.idle_timeout,
    };
    let handler = shared.handler.clone();
    upgrade
        .max_message_size(MAX_WS_MESSAGE)
        .max_frame_size(MAX_WS_MESSAGE)
        .on_failed_upgrade(move |e| log(format_args!("WebSocket upgrade from {peer} failed: {e}")))
        .on_upgrade(move |ws| async move {
            // The session's place stays taken while it runs.
            let _permit = permit;
            handler.connected(WebSocket::new(ws, linger), client).await;
        })
}

fn lock_episode(shared: &Shared) -> std::sync::MutexGuard<'_, CapEpisode> {
    shared
        .sessions_full
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}
