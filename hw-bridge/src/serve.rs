//! `hw-bridge serve [--port 8080] [--www DIR]`: the browser lab's static
//! files on 127.0.0.1.
//!
//! A deliberately small HTTP/1.1 server on `std::net`: `GET` and `HEAD` of
//! files under the www folder, one thread a connection, `Connection: close`.
//! Paths are percent-decoded and resolved component by component; anything
//! that could leave the folder (`..`, a backslash, a NUL, an absolute part)
//! is refused with 400, and the resolved file must still lie inside the
//! folder after following links (403 otherwise). The next issue adds the
//! WebSocket and the stages behind it.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Ipv4Addr, TcpListener, TcpStream};
use std::path::{Component, Path, PathBuf};
use std::time::Duration;

use crate::BridgeError;

/// Options of `hw-bridge serve`.
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// TCP port on 127.0.0.1 (0: any free port; the URL printed says which).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// The folder to serve. Default: the repository's `www/` (the one next
    /// to this crate when it was built), else `./www`.
    #[arg(long, value_name = "DIR")]
    pub www: Option<PathBuf>,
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

/// Runs `hw-bridge serve` until the process is stopped.
pub fn main(args: ServeArgs) -> Result<(), BridgeError> {
    let dir = www_dir(args.www);
    let root = dir.canonicalize().map_err(|source| BridgeError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    if !root.is_dir() {
        return Err(BridgeError::Io {
            path: dir.display().to_string(),
            source: std::io::Error::other("not a folder"),
        });
    }
    let listener = TcpListener::bind((Ipv4Addr::LOCALHOST, args.port)).map_err(|e| {
        BridgeError::Other(format!("cannot listen on 127.0.0.1:{}: {e}", args.port))
    })?;
    let port = listener
        .local_addr()
        .map_err(|e| BridgeError::Other(format!("local address: {e}")))?
        .port();
    // The first line of stdout is the URL (tests and scripts read it).
    println!("http://127.0.0.1:{port}/");
    eprintln!("serving {} (Ctrl-C to stop)", root.display());
    for conn in listener.incoming() {
        match conn {
            Ok(stream) => {
                let root = root.clone();
                std::thread::spawn(move || {
                    let _ = handle(stream, &root);
                });
            }
            Err(e) => eprintln!("hw-bridge: accept: {e}"),
        }
    }
    Ok(())
}

/// The MIME type of a file, by extension (the browser refuses an ES module
/// or a `WebAssembly.instantiateStreaming` source with a wrong one).
pub fn mime(path: &Path) -> &'static str {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "html" | "htm" => "text/html; charset=utf-8",
        "js" | "mjs" => "text/javascript; charset=utf-8",
        "css" => "text/css; charset=utf-8",
        "json" | "map" => "application/json",
        "wasm" => "application/wasm",
        "svg" => "image/svg+xml",
        "png" => "image/png",
        "jpg" | "jpeg" => "image/jpeg",
        "gif" => "image/gif",
        "ico" => "image/x-icon",
        "webp" => "image/webp",
        "woff" => "font/woff",
        "woff2" => "font/woff2",
        "ttf" => "font/ttf",
        "txt" | "md" => "text/plain; charset=utf-8",
        "toml" => "application/toml",
        "csv" => "text/csv; charset=utf-8",
        _ => "application/octet-stream",
    }
}

/// Decodes `%XX` escapes; None for a malformed escape or non-UTF-8 result.
fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = std::str::from_utf8(b.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// Why a request path cannot be served.
#[derive(Debug, PartialEq)]
enum Refusal {
    /// Malformed, or trying to leave the folder: 400.
    Bad,
    /// Outside the folder after links: 403.
    Forbidden,
    /// No such file: 404.
    NotFound,
}

/// Maps a request target (`/a/b.js?x=1`) to a file inside `root`
/// (canonical). A folder gives its `index.html`.
fn resolve(root: &Path, target: &str) -> Result<PathBuf, Refusal> {
    let path = target.split(['?', '#']).next().unwrap_or("");
    if !path.starts_with('/') {
        return Err(Refusal::Bad);
    }
    let decoded = percent_decode(path).ok_or(Refusal::Bad)?;
    if decoded.contains('\\') || decoded.contains('\0') {
        return Err(Refusal::Bad);
    }
    let mut rel = PathBuf::new();
    for part in Path::new(decoded.trim_start_matches('/')).components() {
        match part {
            Component::Normal(p) => rel.push(p),
            Component::CurDir => {}
            // `..`, a root or a prefix: never leave the folder.
            _ => return Err(Refusal::Bad),
        }
    }
    let mut full = root.join(rel);
    if full.is_dir() {
        full.push("index.html");
    }
    let real = full.canonicalize().map_err(|_| Refusal::NotFound)?;
    if !real.starts_with(root) {
        return Err(Refusal::Forbidden);
    }
    if !real.is_file() {
        return Err(Refusal::NotFound);
    }
    Ok(real)
}

/// Serves one request on one connection, then closes it.
fn handle(stream: TcpStream, root: &Path) -> std::io::Result<()> {
    stream.set_read_timeout(Some(Duration::from_secs(10)))?;
    let mut reader = BufReader::new(stream.try_clone()?);
    let mut request_line = String::new();
    // Bounded reads: a request line or header over 8 KiB is refused.
    if (&mut reader).take(8192).read_line(&mut request_line)? == 0 {
        return Ok(());
    }
    loop {
        let mut h = String::new();
        let n = (&mut reader).take(8192).read_line(&mut h)?;
        if n == 0 || h == "\r\n" || h == "\n" {
            break;
        }
    }
    let mut out = stream;
    let mut parts = request_line.split_whitespace();
    let (method, target) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    if method != "GET" && method != "HEAD" {
        return respond(&mut out, 405, "text/plain", b"method not allowed\n", true);
    }
    let head_only = method == "HEAD";
    match resolve(root, target) {
        Ok(file) => match std::fs::read(&file) {
            Ok(body) => {
                let m = mime(&file);
                respond(&mut out, 200, m, &body, !head_only)
            }
            Err(_) => respond(&mut out, 404, "text/plain", b"not found\n", !head_only),
        },
        Err(Refusal::Bad) => respond(&mut out, 400, "text/plain", b"bad request\n", !head_only),
        Err(Refusal::Forbidden) => respond(&mut out, 403, "text/plain", b"forbidden\n", !head_only),
        Err(Refusal::NotFound) => respond(&mut out, 404, "text/plain", b"not found\n", !head_only),
    }
}

fn respond(
    out: &mut TcpStream,
    status: u16,
    mime: &str,
    body: &[u8],
    with_body: bool,
) -> std::io::Result<()> {
    let reason = match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        _ => "Method Not Allowed",
    };
    let head = format!(
        "HTTP/1.1 {status} {reason}\r\nContent-Type: {mime}\r\nContent-Length: {}\r\n\
         Cache-Control: no-cache\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
        body.len()
    );
    out.write_all(head.as_bytes())?;
    if with_body {
        out.write_all(body)?;
    }
    out.flush()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The types the lab needs: wasm for streaming instantiation, JS modules.
    #[test]
    fn mime_types() {
        assert_eq!(mime(Path::new("a/core_bg.wasm")), "application/wasm");
        assert!(mime(Path::new("main.js")).starts_with("text/javascript"));
        assert!(mime(Path::new("worker.MJS")).starts_with("text/javascript"));
        assert!(mime(Path::new("index.html")).starts_with("text/html"));
    }

    /// `..`, encoded or not, and backslashes never leave the folder.
    #[test]
    fn traversal_refused() {
        let root = std::env::temp_dir().canonicalize().unwrap();
        for t in [
            "/../etc/passwd",
            "/a/../../etc/passwd",
            "/%2e%2e/etc/passwd",
            "/..%2fetc%2fpasswd",
            "/a\\..\\b",
            "/%00",
            "relative",
            "/%zz",
        ] {
            assert_eq!(resolve(&root, t), Err(Refusal::Bad), "{t}");
        }
    }

    /// Escapes decode; malformed ones are refused.
    #[test]
    fn decode() {
        assert_eq!(percent_decode("/a%20b").as_deref(), Some("/a b"));
        assert_eq!(percent_decode("/a%2"), None);
    }
}
