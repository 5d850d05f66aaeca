//! `hw-bridge serve`, probed from outside as an attacker or a browser would:
//! the two stdout lines, the static files and their refusals, the token,
//! Origin and Host checks, the size and time limits, the connection cap,
//! the backoff when out of descriptors, and a clean stop on a signal.
//!
//! Every test starts the real binary on a free port (`--port 0`) with a
//! temporary www folder, speaks raw TCP for HTTP (so malformed and hostile
//! requests can be sent as bytes) and tokio-tungstenite for WebSockets. The
//! child is killed when its guard drops, so a failing test leaks no process.
#![allow(clippy::unwrap_used)]

use std::io::{Read, Write};
use std::net::{IpAddr, SocketAddr, TcpStream};
use std::process::Command;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use piezolab_core::protocol::lab::ServerMsg;
use tokio_tungstenite::tungstenite::{Error as WsError, Message};

mod common;

use common::lab::{hello, next_binary};
use common::serve::{Bridge, WASM_LEN, make_www};
use common::{BIN, refused, tmpdir};

/// A plain GET of the bridge under test.
trait Get {
    fn get(&self, target: &str) -> Resp;
}

impl Get for Bridge {
    /// A plain GET with the right Host; `Connection: close`.
    fn get(&self, target: &str) -> Resp {
        http(
            self.addr,
            &format!(
                "GET {target} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n",
                self.host()
            ),
        )
    }
}

/// An HTTP response read off a raw socket.
#[derive(Debug)]
struct Resp {
    status: u16,
    head: String,
    body: Vec<u8>,
}

impl Resp {
    /// A header's value (name case-insensitive).
    fn header(&self, name: &str) -> Option<&str> {
        self.head.lines().skip(1).find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.eq_ignore_ascii_case(name).then(|| v.trim())
        })
    }
}

/// Sends `raw`, reads to the end (the request says `Connection: close`).
fn http(addr: SocketAddr, raw: &str) -> Resp {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(raw.as_bytes()).unwrap();
    let mut bytes = Vec::new();
    s.read_to_end(&mut bytes).unwrap();
    parse(&bytes).unwrap_or_else(|| panic!("no response to {raw:?}: {bytes:?}"))
}

fn parse(bytes: &[u8]) -> Option<Resp> {
    let split = bytes.windows(4).position(|w| w == b"\r\n\r\n")?;
    let head = String::from_utf8(bytes[..split].to_vec()).ok()?;
    let status = head.split(' ').nth(1)?.parse().ok()?;
    Some(Resp {
        status,
        head,
        body: bytes[split + 4..].to_vec(),
    })
}

fn contains(hay: &[u8], needle: &str) -> bool {
    hay.windows(needle.len()).any(|w| w == needle.as_bytes())
}

/// How a connection the server cuts ends, as seen by the client: the
/// response bytes if any, and whether the socket was closed (EOF or reset)
/// rather than left open past `wait`.
fn read_until_closed(s: &mut TcpStream, wait: Duration) -> (Vec<u8>, bool) {
    s.set_read_timeout(Some(wait)).unwrap();
    let mut got = Vec::new();
    let mut buf = [0; 4096];
    loop {
        match s.read(&mut buf) {
            Ok(0) => return (got, true),
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return (got, false);
            }
            Err(_) => return (got, true),
        }
    }
}

/// The two stdout lines, Jupyter-style; a 256-bit hex token.
#[test]
fn prints_page_and_websocket_urls() {
    let b = Bridge::start(&[]);
    assert!(b.page.starts_with("http://127.0.0.1:"), "{}", b.page);
    assert_eq!(
        b.page,
        format!("http://127.0.0.1:{}/?token={}", b.port(), b.token)
    );
    assert_eq!(b.ws, format!("ws://127.0.0.1:{}/ws", b.port()));
    assert_eq!(b.token.len(), 64);
    assert!(
        b.token
            .bytes()
            .all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase())
    );
    let other = Bridge::start(&[]);
    assert_ne!(b.token, other.token, "a fresh token each start");
    assert!(
        !b.wait_log("serving").contains(&b.token),
        "token in the log"
    );
}

/// Files: `/` is index.html, the types the lab needs, 404, and every
/// refusal of today's server: traversal (400), links out of the folder
/// (403), other methods (405), a request body (413).
#[test]
fn serves_files_and_refuses_what_leaves_the_folder() {
    let b = Bridge::start(&[]);
    let r = b.get("/");
    assert_eq!(r.status, 200, "{r:?}");
    assert!(r.header("content-type").unwrap().starts_with("text/html"));
    assert_eq!(r.body, b"<!doctype html><title>lab</title>");
    assert_eq!(r.header("referrer-policy"), Some("no-referrer"));
    assert_eq!(r.header("x-content-type-options"), Some("nosniff"));
    // The page URL itself, token and all.
    assert_eq!(b.get(&format!("/?token={}", b.token)).status, 200);

    let r = b.get("/pkg/core_bg.wasm");
    assert_eq!(r.status, 200);
    assert_eq!(r.header("content-type"), Some("application/wasm"));
    assert_eq!(
        r.body,
        std::fs::read(b.www.join("pkg/core_bg.wasm")).unwrap()
    );
    for js in ["/app.js", "/main.mjs?v=1"] {
        let r = b.get(js);
        assert_eq!(r.status, 200, "{js}");
        assert!(
            r.header("content-type")
                .unwrap()
                .starts_with("text/javascript"),
            "{js}"
        );
    }

    let head = http(
        b.addr,
        &format!(
            "HEAD / HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n",
            b.host()
        ),
    );
    assert_eq!(head.status, 200);
    assert_eq!(head.header("content-length"), Some("33"));
    assert!(head.body.is_empty());

    assert_eq!(b.get("/missing.js").status, 404);
    for bad in [
        "/../secret.txt",
        "/%2e%2e/secret.txt",
        "/a%5c..%5csecret.txt",
        "/%00",
        "/a\\b",
    ] {
        let r = b.get(bad);
        assert_eq!(r.status, 400, "{bad}: {r:?}");
    }
    // Links that land outside the folder: 403, and never the secret.
    for link in ["/leak.txt", "/out/secret.txt"] {
        let r = b.get(link);
        assert_eq!(r.status, 403, "{link}: {r:?}");
        assert!(!contains(&r.body, "the secret"));
    }

    for method in ["POST", "PUT", "DELETE", "OPTIONS"] {
        let r = http(
            b.addr,
            &format!(
                "{method} / HTTP/1.1\r\nHost: {}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
                b.host()
            ),
        );
        assert_eq!(r.status, 405, "{method}");
        assert_eq!(r.header("allow"), Some("GET, HEAD"));
    }
    // A body announced beyond the small limit is refused before it is read.
    let r = http(
        b.addr,
        &format!(
            "GET / HTTP/1.1\r\nHost: {}\r\nContent-Length: 1000000\r\nConnection: close\r\n\r\n",
            b.host()
        ),
    );
    assert_eq!(r.status, 413);
}

/// `.wasm` and `.js` go out brotli- or gzip-compressed when the browser
/// asks, with the right types.
#[test]
fn compresses_wasm_and_js() {
    let b = Bridge::start(&[]);
    let get_enc = |target: &str, enc: &str| {
        http(
            b.addr,
            &format!(
                "GET {target} HTTP/1.1\r\nHost: {}\r\nAccept-Encoding: {enc}\r\nConnection: close\r\n\r\n",
                b.host()
            ),
        )
    };
    let br = get_enc("/pkg/core_bg.wasm", "br");
    assert_eq!(br.status, 200);
    assert_eq!(br.header("content-encoding"), Some("br"));
    assert_eq!(br.header("content-type"), Some("application/wasm"));
    // Chunked framing around a brotli stream much smaller than the file.
    assert!(br.body.len() < WASM_LEN / 4, "{} bytes", br.body.len());
    let gz = get_enc("/pkg/core_bg.wasm", "gzip");
    assert_eq!(gz.header("content-encoding"), Some("gzip"));
    let js = get_enc("/app.js", "gzip, deflate, br");
    assert_eq!(js.header("content-encoding"), Some("br"));
    assert!(
        js.header("content-type")
            .unwrap()
            .starts_with("text/javascript")
    );
    // Not asked: not compressed.
    assert_eq!(b.get("/pkg/core_bg.wasm").header("content-encoding"), None);
}

/// DNS rebinding: every request's Host must be the loopback address or the
/// listen address, with the bound port; an absolute-form target too.
#[test]
fn host_is_checked_on_every_request() {
    let b = Bridge::start(&[]);
    let port = b.port();
    let req = |target: &str, host: Option<&str>| {
        let host = host.map(|h| format!("Host: {h}\r\n")).unwrap_or_default();
        http(
            b.addr,
            &format!("GET {target} HTTP/1.1\r\n{host}Connection: close\r\n\r\n"),
        )
    };
    for ok in [
        format!("127.0.0.1:{port}"),
        format!("localhost:{port}"),
        format!("LocalHost:{port}"),
        format!("[::1]:{port}"),
    ] {
        assert_eq!(req("/", Some(&ok)).status, 200, "{ok}");
    }
    let own = format!("127.0.0.1:{port}");
    for (target, host) in [
        ("/", Some("evil.example".to_string())),
        ("/", Some(format!("evil.example:{port}"))),
        ("/", Some("127.0.0.1".to_string())),
        ("/", Some(format!("127.0.0.1:{}", port.wrapping_add(1)))),
        ("/", None),
        ("http://evil.example/", Some(own.clone())),
        ("/pkg/core_bg.wasm", Some("evil.example".to_string())),
        ("/missing", Some("evil.example".to_string())),
        (
            &format!("/?token={}", b.token),
            Some("evil.example".to_string()),
        ),
    ] {
        let r = req(target, host.as_deref());
        assert_eq!(r.status, 403, "{target} {host:?}: {r:?}");
        assert!(!contains(&r.body, &b.token));
        assert!(!contains(&r.body, "lab"), "a file leaked through: {r:?}");
    }
    // A second Host cannot hide behind a good first one.
    let twice = http(
        b.addr,
        &format!(
            "GET / HTTP/1.1\r\nHost: {own}\r\nHost: evil.example\r\nConnection: close\r\n\r\n"
        ),
    );
    assert_eq!(twice.status, 403);
    b.wait_lines("refused request", 10);
    std::thread::sleep(Duration::from_millis(100));
    let err = b.stderr();
    let refusals: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("refused request"))
        .collect();
    assert_eq!(refusals.len(), 10, "one line a refusal: {err}");
    assert!(err.contains("missing Host"), "{err}");
    assert!(
        refusals.iter().all(|l| l.contains("from 127.0.0.1:")),
        "{err}"
    );
    assert!(err.contains("host not allowed: \"evil.example\""), "{err}");
    assert!(!err.contains(&b.token), "token in the log: {err}");
}

/// The status and body of a refused WebSocket handshake.
async fn refused_upgrade(
    req: tokio_tungstenite::tungstenite::handshake::client::Request,
) -> (u16, Vec<u8>) {
    match tokio_tungstenite::connect_async(req).await {
        Err(WsError::Http(resp)) => (
            resp.status().as_u16(),
            resp.body().clone().unwrap_or_default(),
        ),
        Err(e) => panic!("handshake failed otherwise: {e}"),
        Ok((_, resp)) => panic!("upgraded: {resp:?}"),
    }
}

/// Each way an upgrade can be refused gets 403, no token in the body, and
/// exactly one log line saying why, with the peer; none reveals the token.
#[tokio::test]
async fn websocket_refusals() {
    let b = Bridge::start(&[]);
    let own = b.origin();
    let tok = b.token_query();
    let wrong = format!("?token={}", "0".repeat(64));
    let evil_host = format!("evil.example:{}", b.port());
    let cases = [
        ("missing token", b.ws_request("", Some(&own), None)),
        ("missing token", b.ws_request("?tok=1", Some(&own), None)),
        ("wrong token", b.ws_request(&wrong, Some(&own), None)),
        (
            "wrong token",
            b.ws_request(&format!("{tok}0"), Some(&own), None),
        ),
        (
            "origin not allowed",
            b.ws_request(&tok, Some("https://evil.example"), None),
        ),
        (
            "origin not allowed",
            b.ws_request(&tok, Some(&format!("https://{}", b.addr)), None),
        ),
        ("missing Origin", b.ws_request(&tok, None, None)),
        (
            "host not allowed",
            b.ws_request(&tok, Some(&own), Some(&evil_host)),
        ),
    ];
    let n = cases.len();
    for (why, req) in cases {
        let (status, body) = refused_upgrade(req).await;
        assert_eq!(status, 403, "{why}");
        assert!(!contains(&body, &b.token), "{why}: token in the body");
    }
    b.wait_lines("refused WebSocket upgrade", n);
    std::thread::sleep(Duration::from_millis(100));
    let err = b.stderr();
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.contains("refused WebSocket upgrade"))
        .collect();
    assert_eq!(lines.len(), n, "{err}");
    for (line, why) in lines.iter().zip([
        "missing token",
        "missing token",
        "wrong token",
        "wrong token",
        "origin not allowed: \"https://evil.example\"",
        "origin not allowed",
        "missing Origin",
        "host not allowed: \"evil.example:",
    ]) {
        assert!(line.contains(why), "{line} vs {why}");
        assert!(line.contains("from 127.0.0.1:"), "{line}");
    }
    assert!(!err.contains(&b.token), "token in the log: {err}");
    assert!(
        !err.contains(&"0".repeat(64)),
        "a tried token in the log: {err}"
    );
    assert!(
        !err.contains("connected"),
        "a refused client got through: {err}"
    );
}

/// The right token from the bridge's own origin gets through (101) and the
/// session welcomes it; so does an `--allow-origin` origin, exactly.
#[tokio::test]
async fn authorised_client_gets_through() {
    let b = Bridge::start(&["--allow-origin", "https://Lab.Example.org/"]);
    let tok = b.token_query();
    for origin in [
        b.origin(),
        format!("http://localhost:{}", b.port()),
        "https://lab.example.org".to_string(),
    ] {
        let (mut ws, resp) =
            tokio_tungstenite::connect_async(b.ws_request(&tok, Some(&origin), None))
                .await
                .unwrap();
        assert_eq!(resp.status().as_u16(), 101);
        // The session answers a Hello with its Welcome.
        ws.send(Message::binary(hello(7))).await.unwrap();
        let reply = next_binary(&mut ws).await;
        assert!(
            matches!(ServerMsg::decode(&reply), Ok(ServerMsg::Welcome { .. })),
            "{origin}: {reply:?}"
        );
        ws.send(Message::Close(None)).await.unwrap();
        // The server answers the Close and the stream ends.
        while let Some(m) = ws.next().await {
            if m.is_err() {
                break;
            }
        }
    }
    for near_miss in [
        "https://lab.example.org:8443",
        "http://lab.example.org",
        "https://sub.lab.example.org",
    ] {
        let (status, _) = refused_upgrade(b.ws_request(&tok, Some(near_miss), None)).await;
        assert_eq!(status, 403, "{near_miss}");
    }
    let err = b.wait_log("client 3 disconnected");
    assert!(err.contains("client 1 connected from 127.0.0.1:"), "{err}");
}

/// A WebSocket message over the cap is refused as PROTOCOL.md states: not
/// read (not buffered), an `Error(TooLarge)` with seq 0, then a Close with
/// code 1009, and no reset (the client's send completes and the Error and
/// the Close arrive). One under the cap is read (and answered as the bad
/// frame it is), the socket staying up. (The oversized message reset the
/// TCP connection: no Error, no close code; issue 20, defect 8.)
#[tokio::test]
async fn websocket_message_size_is_capped() {
    use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
    const MAX: usize = 8 << 20;
    let b = Bridge::start(&[]);
    let req = b.ws_request(&b.token_query(), Some(&b.origin()), None);
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await.unwrap();
    // 1 MiB of garbage is a malformed frame: an Error reply, the socket stays up.
    let ok = vec![7u8; 1 << 20];
    ws.send(Message::binary(ok)).await.unwrap();
    let reply = next_binary(&mut ws).await;
    assert!(
        matches!(ServerMsg::decode(&reply), Ok(ServerMsg::Error { .. })),
        "{reply:?}"
    );
    ws.send(Message::binary(vec![0u8; MAX + 1])).await.unwrap();
    let mut refused = None;
    let close = loop {
        match ws.next().await {
            Some(Ok(Message::Binary(b))) => refused = Some(ServerMsg::decode(&b).unwrap()),
            Some(Ok(Message::Close(c))) => break c,
            Some(Ok(_)) => {}
            other => panic!("no Close frame: {other:?} (after {refused:?})"),
        }
    };
    match refused {
        Some(ServerMsg::Error {
            seq: 0,
            code,
            message,
            ..
        }) => {
            assert_eq!(code, piezolab_core::protocol::lab::ErrorCode::TooLarge);
            assert!(message.contains(&format!("{}", MAX + 1)), "{message}");
        }
        other => panic!("not an Error(TooLarge): {other:?}"),
    }
    let close = close.expect("a close code");
    assert_eq!(close.code, CloseCode::Size, "{close:?}");
    // The close handshake ends the stream cleanly, without a reset.
    loop {
        match ws.next().await {
            None | Some(Err(WsError::ConnectionClosed)) => break,
            Some(Ok(_)) => {}
            Some(Err(e)) => panic!("{e}"),
        }
    }
}

/// A 1 MB request line and 16 MB of headers are refused (431) or cut,
/// never served; the server answers normally afterwards.
#[test]
fn oversized_request_heads_are_refused() {
    let b = Bridge::start(&[]);
    let host = b.host();
    let long_line = format!(
        "GET /{} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n",
        "a".repeat(1 << 20)
    );
    let mut many = format!("GET / HTTP/1.1\r\nHost: {host}\r\n");
    while many.len() < 16 << 20 {
        many.push_str(&format!("X-Pad-{}: {}\r\n", many.len(), "b".repeat(1000)));
    }
    many.push_str("Connection: close\r\n\r\n");
    for (what, raw) in [("1 MB request line", long_line), ("16 MB of headers", many)] {
        let mut s = TcpStream::connect(b.addr).unwrap();
        let mut w = s.try_clone().unwrap();
        // The server stops reading early: write from another thread and
        // ignore the broken pipe.
        let writer = std::thread::spawn(move || {
            let _ = w.write_all(raw.as_bytes());
        });
        let (got, closed) = read_until_closed(&mut s, Duration::from_secs(10));
        writer.join().unwrap();
        assert!(closed, "{what}: connection left open");
        let status = parse(&got).map(|r| r.status);
        assert!(matches!(status, None | Some(431)), "{what}: {status:?}");
    }
    assert_eq!(b.get("/").status, 200);
}

/// Slowloris: a client that trickles its headers is cut at the header
/// timeout (here 1 s), long before it finishes.
#[test]
fn slow_headers_are_cut() {
    let b = Bridge::start(&["--header-timeout-ms", "1000"]);
    let mut s = TcpStream::connect(b.addr).unwrap();
    let t0 = Instant::now();
    s.write_all(format!("GET / HTTP/1.1\r\nHost: {}\r\n", b.host()).as_bytes())
        .unwrap();
    s.set_read_timeout(Some(Duration::from_millis(250)))
        .unwrap();
    let mut buf = [0; 1024];
    let cut = loop {
        // A header byte every 250 ms, for up to 8 s.
        if s.write_all(b"x").is_err() {
            break t0.elapsed();
        }
        match s.read(&mut buf) {
            Ok(_) => break t0.elapsed(),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => break t0.elapsed(),
        }
        assert!(
            t0.elapsed() < Duration::from_secs(8),
            "a trickling client held the connection"
        );
    };
    assert!(
        cut >= Duration::from_millis(900),
        "cut before the timeout: {cut:?}"
    );
    // Cut well before its 32 bytes of trickle would have finished a header.
    assert!(cut < Duration::from_secs(6), "{cut:?}");
    assert_eq!(b.get("/").status, 200);
}

/// The idle timeout (here 800 ms, with a long header timeout): a silent
/// TCP connection and a half-sent request are closed; a WebSocket that
/// talks stays up for several timeouts, and so does a quiet one, which the
/// session pings more often than the timeout.
#[tokio::test]
async fn idle_connections_are_closed() {
    let b = Bridge::start(&["--idle-timeout-ms", "800", "--header-timeout-ms", "60000"]);
    let addr = b.addr;
    let host = b.host();
    let raw = tokio::task::spawn_blocking(move || {
        let mut silent = TcpStream::connect(addr).unwrap();
        let mut partial = TcpStream::connect(addr).unwrap();
        partial
            .write_all(format!("GET / HTTP/1.1\r\nHost: {host}\r\n").as_bytes())
            .unwrap();
        let a = read_until_closed(&mut silent, Duration::from_secs(8)).1;
        let b = read_until_closed(&mut partial, Duration::from_secs(8)).1;
        (a, b)
    });

    let req = || b.ws_request(&b.token_query(), Some(&b.origin()), None);
    let (mut talker, _) = tokio_tungstenite::connect_async(req()).await.unwrap();
    let (mut quiet, _) = tokio_tungstenite::connect_async(req()).await.unwrap();
    let t0 = Instant::now();
    // 20 requests 100 ms apart: 2 s, two and a half idle timeouts.
    for i in 0..20u32 {
        talker.send(Message::binary(hello(i))).await.unwrap();
        let reply = next_binary(&mut talker).await;
        assert!(ServerMsg::decode(&reply).is_ok(), "{reply:?}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(t0.elapsed() > Duration::from_millis(1900));
    // The quiet WebSocket is kept up by the session's pings (a third of the
    // idle timeout): it still answers after 2 s of saying nothing.
    quiet.send(Message::binary(hello(1))).await.unwrap();
    let reply = tokio::time::timeout(Duration::from_secs(8), next_binary(&mut quiet))
        .await
        .expect("the quiet WebSocket was cut although the session pings it");
    assert!(
        matches!(ServerMsg::decode(&reply), Ok(ServerMsg::Welcome { .. })),
        "{reply:?}"
    );
    let (silent_closed, partial_closed) = raw.await.unwrap();
    assert!(silent_closed, "a silent connection was kept");
    assert!(partial_closed, "a half-sent request was kept");
}

impl Bridge {
    /// A GET's status, or None if the connection was closed without one.
    fn get_may_fail(&self, target: &str) -> Option<u16> {
        let mut s = TcpStream::connect(self.addr).ok()?;
        s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
        let req = format!(
            "GET {target} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n",
            self.host()
        );
        s.write_all(req.as_bytes()).ok()?;
        let mut bytes = Vec::new();
        s.read_to_end(&mut bytes).ok()?;
        parse(&bytes).map(|r| r.status)
    }
}

/// CPU seconds (user + system) the process has used, from /proc.
fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // Fields after the command name; utime and stime are fields 14 and 15,
    // in clock ticks (USER_HZ, 100 on Linux).
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<u64> = rest
        .split_whitespace()
        .skip(11)
        .take(2)
        .map(|x| x.parse().unwrap())
        .collect();
    (f[0] + f[1]) as f64 / 100.0
}

/// Out of descriptors (`ulimit -n 40`, 80 clients): the accept loop backs
/// off instead of spinning — a few log lines and little CPU over 2 s — and
/// serves again once the clients leave. (Today's server wrote 2.8 million
/// lines in 5 s at 100 % CPU and stopped answering.)
#[cfg(target_os = "linux")]
#[test]
fn out_of_descriptors_backs_off() {
    let www = make_www();
    let mut c = Command::new("sh");
    c.arg("-c")
        .arg("ulimit -n 40 && exec \"$0\" \"$@\"")
        .arg(BIN)
        .args([
            "serve",
            "--port",
            "0",
            "--header-timeout-ms",
            "60000",
            "--idle-timeout-ms",
            "60000",
            "--www",
        ])
        .arg(&www);
    let b = Bridge::spawn(c, www);
    let pid = b.child.id();
    let clients: Vec<TcpStream> = (0..80)
        .map(|_| TcpStream::connect(b.addr).unwrap())
        .collect();
    b.wait_log("accept: ");
    let lines0 = b.stderr().lines().count();
    let cpu0 = cpu_seconds(pid);
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs(2));
    let cpu = cpu_seconds(pid) - cpu0;
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).map_or(0, |d| d.count());
    let wall = t0.elapsed().as_secs_f64();
    let logged = b.stderr().lines().count() - lines0;
    let accept_lines = b.log_lines("accept: ").len();
    eprintln!(
        "out of descriptors: {fds} descriptors open, {accept_lines} accept log line(s) so far, \
         {logged} line(s) in {wall:.2} s, CPU {cpu:.2} s ({:.1} % of one core)",
        100.0 * cpu / wall
    );
    assert!(logged <= 2, "{}", b.stderr());
    assert!(accept_lines <= 2, "{}", b.stderr());
    assert!(cpu < 0.3 * wall, "CPU {cpu} s in {wall} s");
    drop(clients);
    let t0 = Instant::now();
    while b.get_may_fail("/") != Some(200) {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "never served again: {}",
            b.stderr()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // The episode ends with one line; closing the clients may open a second
    // short one while their descriptors are freed: a few lines, not millions.
    let err = b.wait_log("accept: working again");
    let accept_lines = b.log_lines("accept: ");
    assert!(accept_lines.len() <= 6, "{err}");
    eprintln!(
        "out of descriptors: {} accept log line(s) in all, the episodes included",
        accept_lines.len()
    );
}

/// SIGTERM and SIGINT stop the server: exit status 0, one line saying so,
/// the port closed.
#[test]
fn signals_stop_cleanly() {
    use nix::sys::signal::{Signal, kill};
    use nix::unistd::Pid;
    for (sig, name) in [(Signal::SIGTERM, "SIGTERM"), (Signal::SIGINT, "SIGINT")] {
        let mut b = Bridge::start(&[]);
        assert_eq!(b.get("/").status, 200);
        kill(Pid::from_raw(b.child.id() as i32), sig).unwrap();
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = b.child.try_wait().unwrap() {
                break s;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "{name}: still running"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        assert_eq!(status.code(), Some(0), "{name}: {}", b.stderr());
        b.wait_log(&format!("{name}: stopping"));
        assert!(
            TcpStream::connect(b.addr).is_err(),
            "{name}: still listening"
        );
    }
}

/// A local address that is not loopback (the route's source), if any.
fn non_loopback_ip() -> Option<IpAddr> {
    let s = std::net::UdpSocket::bind("0.0.0.0:0").ok()?;
    s.connect("192.0.2.1:9").ok()?;
    let ip = s.local_addr().ok()?.ip();
    (!ip.is_loopback() && !ip.is_unspecified()).then_some(ip)
}

/// `--listen ADDR`: bound there, URLs name it, one warning line when it is
/// not loopback; its Host and Origin are the bridge's own, others are not.
#[tokio::test]
async fn listen_address() {
    let Some(ip) = non_loopback_ip() else {
        eprintln!("skipped: no non-loopback address");
        return;
    };
    let b = Bridge::start(&["--listen", &ip.to_string()]);
    assert_eq!(b.addr.ip(), ip);
    assert!(
        b.page.starts_with(&format!("http://{}/?token=", b.addr)),
        "{}",
        b.page
    );
    assert_eq!(b.ws, format!("ws://{}/ws", b.addr));
    let err = b.wait_log("warning: listening on");
    assert_eq!(b.log_lines("warning").len(), 1, "{err}");
    assert_eq!(b.get("/").status, 200);
    let evil = http(
        b.addr,
        "GET / HTTP/1.1\r\nHost: evil.example\r\nConnection: close\r\n\r\n",
    );
    assert_eq!(evil.status, 403);
    let req = b.ws_request(&b.token_query(), Some(&b.origin()), None);
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await.unwrap();
    ws.send(Message::binary(hello(9))).await.unwrap();
    let reply = next_binary(&mut ws).await;
    assert!(
        matches!(ServerMsg::decode(&reply), Ok(ServerMsg::Welcome { .. })),
        "{reply:?}"
    );
    // Loopback stays quiet.
    let lo = Bridge::start(&["--listen", "127.0.0.1"]);
    lo.wait_log("serving");
    assert!(lo.log_lines("warning").is_empty());
}

/// The options reach the session configuration (logged), and a bad
/// command line is one line, status 2: an unknown backend, a serial
/// backend without a path, a wildcard listen address, a malformed or
/// `null` origin, a watchdog out of range, a missing folder.
#[test]
fn command_line() {
    let rec = tmpdir("rec");
    let b = Bridge::start(&[
        "--backend",
        "serial:/dev/ttyACM0",
        "--watchdog-ms",
        "250",
        "--record-dir",
        rec.to_str().unwrap(),
    ]);
    let err = b.wait_log("serving");
    assert!(
        err.contains("backend serial:/dev/ttyACM0, watchdog 250 ms"),
        "{err}"
    );
    assert!(
        err.contains(&format!("recording to {}", rec.display())),
        "{err}"
    );

    let cases: [(&[&str], &str); 9] = [
        (&["--port", "http"], "--port"),
        (&["--backend", "usb"], "expected sim or serial:PATH"),
        (&["--backend", "serial:"], "serial:PATH"),
        (&["--listen", "0.0.0.0"], "wildcard"),
        (&["--listen", "localhost"], "--listen"),
        (&["--allow-origin", "lab.example.org"], "--allow-origin"),
        (&["--allow-origin", "null"], "null"),
        (&["--watchdog-ms", "0"], "--watchdog-ms"),
        (&["--www", "/nonexistent/www"], "/nonexistent/www"),
    ];
    for (args, want) in cases {
        let mut all = vec!["serve"];
        all.extend_from_slice(args);
        let line = refused(&all);
        assert!(line.contains(want), "{args:?}: {line}");
    }
}
