//! `hw-bridge serve`: the browser lab, and the stage behind it over `/ws`.
//!
//! This file is the command line and the wiring: it checks the options,
//! binds the socket, prints the two URLs, and runs [`crate::http::serve`]
//! until SIGINT or SIGTERM. The HTTP server itself (files, checks, limits)
//! is [`crate::http`]; the session layer that drives the stage ([`Hub`]) gets
//! [`SessionConfig`] and implements [`SessionHandler`].
//!
//! stdout is exactly two lines, each flushed as written:
//! `http://127.0.0.1:PORT/?token=TOKEN` (the page to open; with `--listen`,
//! that address) and `ws://127.0.0.1:PORT/ws` (without the token). Every
//! log line goes to stderr.

use std::future::Future;
use std::io::Write;
use std::net::{IpAddr, SocketAddr};
use std::num::NonZeroUsize;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use crate::BridgeError;
use crate::backend::{BackendSpec, parse_backend};
use crate::http::{self, Origin, ServerConfig, SessionHandler, Token, WwwRoot, log};
use crate::session::{Hub, SessionConfig};

/// Parses `--listen`: an IP address, not a wildcard.
fn parse_listen(s: &str) -> Result<IpAddr, String> {
    let ip: IpAddr = s
        .parse()
        .map_err(|_| "expected an IP address, e.g. 127.0.0.1 or 192.168.1.20".to_string())?;
    if ip.is_unspecified() {
        return Err(
            "a wildcard address cannot be checked against the Host header: \
             give the address the lab will be opened at"
                .into(),
        );
    }
    Ok(ip)
}

/// Options of `hw-bridge serve`.
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// The stage: `sim` (simulated) or `serial:PATH` (a DAQ microcontroller).
    #[arg(long, value_name = "sim | serial:PATH", default_value = "sim", value_parser = parse_backend)]
    pub backend: BackendSpec,
    /// TCP port (0: any free port; the URL printed says which).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// The address to listen on. Anything but loopback exposes the lab to
    /// the network (unencrypted; the token still guards the stage): a
    /// warning is logged. A wildcard (0.0.0.0, ::) is refused.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1", value_parser = parse_listen)]
    pub listen: IpAddr,
    /// Record every run of the session here (`NAME.csv` + `NAME.json`).
    #[arg(long, value_name = "DIR")]
    pub record_dir: Option<PathBuf>,
    /// Also let pages of this origin (`scheme://host[:port]`) open the
    /// WebSocket. Repeatable; exact match.
    #[arg(long = "allow-origin", value_name = "ORIGIN", value_parser = Origin::parse)]
    pub allow_origin: Vec<Origin>,
    /// The folder to serve. Default: the repository's `www/` (the one next
    /// to this crate when it was built), else `./www`.
    #[arg(long, value_name = "DIR")]
    pub www: Option<PathBuf>,
    /// Trip the loop when the controlling client is silent this long while
    /// it drives the stage, in ms.
    #[arg(long, value_name = "MS", default_value_t = 500,
          value_parser = clap::value_parser!(u64).range(10..=60_000))]
    pub watchdog_ms: u64,
    /// Test knob: the header-read timeout, in ms.
    #[arg(long, hide = true, default_value_t = duration_ms(http::DEFAULT_HEADER_TIMEOUT),
          value_parser = clap::value_parser!(u64).range(100..=3_600_000))]
    pub header_timeout_ms: u64,
    /// Test knob: the idle timeout of every connection, in ms.
    #[arg(long, hide = true, default_value_t = duration_ms(http::DEFAULT_IDLE_TIMEOUT),
          value_parser = clap::value_parser!(u64).range(100..=3_600_000))]
    pub idle_timeout_ms: u64,
    /// Test knob: the most lab sessions (authorised WebSockets) at once.
    #[arg(long, hide = true, default_value_t = http::DEFAULT_MAX_CONNECTIONS)]
    pub max_connections: NonZeroUsize,
    /// Test knob: the most connections at once that are not an authorised
    /// WebSocket (the oldest is closed for each new one beyond it).
    #[arg(long, hide = true, default_value_t = http::DEFAULT_MAX_UNAUTHENTICATED)]
    pub max_unauthenticated: NonZeroUsize,
    /// Test knob: how long a connection may stay unauthenticated, in ms.
    #[arg(long, hide = true, default_value_t = duration_ms(http::DEFAULT_UNAUTHENTICATED_DEADLINE),
          value_parser = clap::value_parser!(u64).range(100..=3_600_000))]
    pub unauthenticated_deadline_ms: u64,
}

/// A default duration as whole ms, for clap's defaults.
const fn duration_ms(d: Duration) -> u64 {
    d.as_millis() as u64
}

/// The repository's www folder as seen at build time.
const BUILT_WWW: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../www");

/// The folder to serve: `--www`, else the repository's `www/` (located from
/// this crate's manifest folder at build time), else `./www`.
fn www_dir(arg: Option<PathBuf>) -> PathBuf {
    arg.unwrap_or_else(|| {
        let built = PathBuf::from(BUILT_WWW);
        if built.is_dir() {
            built
        } else {
            PathBuf::from("www")
        }
    })
}

/// Runs `hw-bridge serve` until SIGINT or SIGTERM.
pub fn main(args: ServeArgs) -> Result<(), BridgeError> {
    let dir = www_dir(args.www);
    let www = WwwRoot::open(&dir).map_err(|source| BridgeError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let token = Token::generate().map_err(|e| BridgeError::Other(e.to_string()))?;
    let mut cfg = ServerConfig::new(www, token);
    cfg.allow_origins = args.allow_origin;
    cfg.header_timeout = Duration::from_millis(args.header_timeout_ms);
    cfg.idle_timeout = Duration::from_millis(args.idle_timeout_ms);
    cfg.max_connections = args.max_connections;
    cfg.max_unauthenticated = args.max_unauthenticated;
    cfg.unauthenticated_deadline = Duration::from_millis(args.unauthenticated_deadline_ms);
    let session = SessionConfig {
        backend: args.backend,
        record_dir: args.record_dir,
        watchdog: Duration::from_millis(args.watchdog_ms),
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| BridgeError::Other(format!("async runtime: {e}")))?;
    let result = rt.block_on(run(cfg, session, SocketAddr::new(args.listen, args.port)));
    // Connections still open are cut here; the session has parked by now.
    rt.shutdown_timeout(Duration::from_millis(500));
    result
}

/// Binds, prints the URLs, serves until a signal.
async fn run(
    cfg: ServerConfig,
    session: SessionConfig,
    addr: SocketAddr,
) -> Result<(), BridgeError> {
    // Signal handlers before the URL goes out: a SIGTERM sent as soon as
    // the URL is read is a clean stop, not a kill.
    let shutdown = signals().map_err(|e| BridgeError::Other(format!("signal handlers: {e}")))?;
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| BridgeError::Other(format!("cannot listen on {addr}: {e}")))?;
    let local = listener
        .local_addr()
        .map_err(|e| BridgeError::Other(format!("local address: {e}")))?;
    if !addr.ip().is_loopback() {
        log(format_args!(
            "warning: listening on {local}, not loopback: the lab is reachable from the \
             network, unencrypted (the token still guards the WebSocket)"
        ));
    }
    let (page, ws) = http::lab_urls(local, &cfg.token);
    let mut out = std::io::stdout().lock();
    for line in [page, ws] {
        writeln!(out, "{line}")
            .and_then(|()| out.flush())
            .map_err(|source| BridgeError::Write {
                path: "stdout".into(),
                source,
            })?;
    }
    drop(out);
    log(format_args!(
        "serving {} on {local}; backend {}, watchdog {} ms, {} (Ctrl-C to stop)",
        cfg.www.path().display(),
        session.backend,
        session.watchdog.as_millis(),
        match &session.record_dir {
            Some(d) => format!("recording to {}", d.display()),
            None => "not recording".into(),
        }
    ));
    let facts = crate::backend::facts(&session.backend)?;
    let hub = Hub::new(session, facts);
    hub.start();
    let handler: Arc<dyn SessionHandler> = Arc::new(Arc::clone(&hub));
    let served = http::serve(cfg, listener, handler, shutdown).await;
    // The server has stopped accepting: park the stage (ramp at the slew
    // limit), close the record, then let the runtime cut the clients.
    hub.shutdown().await;
    served.map_err(|e| BridgeError::Other(format!("server: {e}")))
}

/// Resolves on the first SIGINT or SIGTERM (handlers installed now).
fn signals() -> std::io::Result<impl Future<Output = ()> + Send + 'static> {
    use tokio::signal::unix::{SignalKind, signal};
    let mut int = signal(SignalKind::interrupt())?;
    let mut term = signal(SignalKind::terminate())?;
    // A file-size limit (RLIMIT_FSIZE) must fail a record's write (EFBIG,
    // reported), not kill the bridge with the stage driven: SIGXFSZ's
    // default action is to terminate; a handler (never polled) replaces it.
    let xfsz = signal(SignalKind::from_raw(signal_hook::consts::SIGXFSZ))?;
    Ok(async move {
        let _xfsz = xfsz;
        let name = tokio::select! {
            _ = int.recv() => "SIGINT",
            _ = term.recv() => "SIGTERM",
        };
        log(format_args!("{name}: stopping"));
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// `--listen` takes an address, not a wildcard.
    #[test]
    fn listen_syntax() {
        assert!(parse_listen("127.0.0.1").is_ok());
        assert!(parse_listen("::1").is_ok());
        assert!(parse_listen("0.0.0.0").is_err());
        assert!(parse_listen("::").is_err());
        assert!(parse_listen("localhost").is_err());
    }
}
