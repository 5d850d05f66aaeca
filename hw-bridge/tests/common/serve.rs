//! A running `hw-bridge serve` for the tests that talk to it (the server's
//! checks, the session); the lab protocol's client side is [`super::lab`].
#![allow(dead_code, clippy::unwrap_used)]

use std::io::{BufRead, BufReader, Read};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;

use super::{BIN, tmpdir};

/// A WASM-like file of this many bytes, compressible (the lab's is 906 KB).
pub const WASM_LEN: usize = 64 * 1024;

/// A running `hw-bridge serve`; killed on drop.
pub struct Bridge {
    pub child: Child,
    /// The bound address, from the first stdout line.
    pub addr: SocketAddr,
    pub token: String,
    /// stdout line 1 and line 2.
    pub page: String,
    /// stdout line 2.
    pub ws: String,
    /// Everything the child wrote on stderr so far.
    pub err: Arc<Mutex<String>>,
    /// The served folder.
    pub www: PathBuf,
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A www folder with the files the lab needs, a secret beside it and two
/// links out of it (a file link and a folder link).
pub fn make_www() -> PathBuf {
    let root = tmpdir("www");
    let www = root.join("www");
    std::fs::create_dir_all(www.join("pkg")).unwrap();
    std::fs::write(www.join("index.html"), "<!doctype html><title>lab</title>").unwrap();
    let mut wasm = b"\0asm\x01\0\0\0".to_vec();
    wasm.extend((0..WASM_LEN - 8).map(|i| (i % 7) as u8));
    std::fs::write(www.join("pkg/core_bg.wasm"), wasm).unwrap();
    std::fs::write(www.join("app.js"), "console.log('lab');\n".repeat(20)).unwrap();
    std::fs::write(www.join("main.mjs"), "export {};").unwrap();
    std::fs::write(root.join("secret.txt"), "the secret").unwrap();
    std::os::unix::fs::symlink(root.join("secret.txt"), www.join("leak.txt")).unwrap();
    std::os::unix::fs::symlink(&root, www.join("out")).unwrap();
    www
}

impl Bridge {
    /// `hw-bridge serve --port 0 --www <fresh www> ARGS...`.
    pub fn start(args: &[&str]) -> Self {
        let www = make_www();
        let mut c = Command::new(BIN);
        c.args(["serve", "--port", "0", "--www"])
            .arg(&www)
            .args(args);
        Self::spawn(c, www)
    }

    /// Spawns `c`, reads the two stdout lines, collects stderr in the
    /// background.
    pub fn spawn(mut c: Command, www: PathBuf) -> Self {
        let mut child = c
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let err = Arc::new(Mutex::new(String::new()));
        let mut stderr = BufReader::new(child.stderr.take().unwrap());
        let sink = err.clone();
        std::thread::spawn(move || {
            let mut line = String::new();
            while stderr.read_line(&mut line).is_ok_and(|n| n > 0) {
                sink.lock().unwrap().push_str(&line);
                line.clear();
            }
        });
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let (mut page, mut ws) = (String::new(), String::new());
        out.read_line(&mut page).unwrap();
        out.read_line(&mut ws).unwrap();
        let (page, ws) = (page.trim().to_string(), ws.trim().to_string());
        let (base, token) = page
            .split_once("/?token=")
            .unwrap_or_else(|| panic!("first line {page:?}, stderr {:?}", err.lock().unwrap()));
        let addr: SocketAddr = base.strip_prefix("http://").unwrap().parse().unwrap();
        let token = token.to_string();
        // Nothing else ever comes on stdout: drain it and check, in the background.
        std::thread::spawn(move || {
            let mut rest = String::new();
            let _ = out.read_to_string(&mut rest);
            assert!(rest.is_empty(), "more on stdout: {rest:?}");
        });
        Self {
            child,
            addr,
            token,
            page,
            ws,
            err,
            www,
        }
    }

    pub fn port(&self) -> u16 {
        self.addr.port()
    }

    /// The Host a browser on this machine sends.
    pub fn host(&self) -> String {
        self.addr.to_string()
    }

    /// The bridge's own origin.
    pub fn origin(&self) -> String {
        format!("http://{}", self.addr)
    }

    pub fn stderr(&self) -> String {
        self.err.lock().unwrap().clone()
    }

    /// Waits (up to 10 s) until stderr has a line containing `what`.
    pub fn wait_log(&self, what: &str) -> String {
        let t0 = Instant::now();
        loop {
            let e = self.stderr();
            if e.contains(what) {
                return e;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "no {what:?} in stderr: {e}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits (up to 10 s) until `n` lines of stderr contain `what`; returns
    /// them.
    pub fn wait_lines(&self, what: &str, n: usize) -> Vec<String> {
        let t0 = Instant::now();
        loop {
            let lines = self.log_lines(what);
            if lines.len() >= n {
                return lines;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "not {n} {what:?} lines: {}",
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The lines of stderr containing `what`.
    pub fn log_lines(&self, what: &str) -> Vec<String> {
        self.stderr()
            .lines()
            .filter(|l| l.contains(what))
            .map(String::from)
            .collect()
    }

    /// A WebSocket handshake request to `/ws?QUERY` with these headers.
    pub fn ws_request(
        &self,
        query: &str,
        origin: Option<&str>,
        host: Option<&str>,
    ) -> tokio_tungstenite::tungstenite::handshake::client::Request {
        let mut req = format!("{}{query}", self.ws).into_client_request().unwrap();
        if let Some(o) = origin {
            req.headers_mut()
                .insert("Origin", HeaderValue::from_str(o).unwrap());
        }
        if let Some(h) = host {
            req.headers_mut()
                .insert("Host", HeaderValue::from_str(h).unwrap());
        }
        req
    }

    /// `?token=TOKEN`.
    pub fn token_query(&self) -> String {
        format!("?token={}", self.token)
    }
}
