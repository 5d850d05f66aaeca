//! The lab's static files: `GET` and `HEAD` of files under the www folder,
//! never anything outside it.
//!
//! A request path is percent-decoded and resolved component by component;
//! anything that could leave the folder (`..`, a backslash, a NUL, an
//! absolute part) is refused with 400. The resolved path is then
//! canonicalised (links followed) and must still lie inside the folder
//! (403 otherwise): tower-http's `ServeDir` would follow a link out of the
//! folder, so the file handed to tower-http is this canonical, checked path
//! (`ServeFile`), never the request's path again. tower-http does the rest
//! (conditional and range requests, `HEAD`); compression is a layer above.

use std::io;
use std::path::{Component, Path, PathBuf};
use std::sync::Arc;

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::response::{IntoResponse, Response};
use tower::ServiceExt;
use tower_http::services::ServeFile;

use super::Shared;

/// The folder the lab is served from: canonical, and a folder. Built only
/// by [`WwwRoot::open`].
#[derive(Clone, Debug)]
pub struct WwwRoot(PathBuf);

impl WwwRoot {
    /// Canonicalises `dir` and checks that it is a folder.
    pub fn open(dir: &Path) -> io::Result<Self> {
        let root = dir.canonicalize()?;
        if !root.is_dir() {
            return Err(io::Error::new(io::ErrorKind::NotADirectory, "not a folder"));
        }
        Ok(Self(root))
    }

    /// The canonical path.
    pub fn path(&self) -> &Path {
        &self.0
    }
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

/// Maps a request path (`/a/b.js`, no query) to a file inside `root`
/// (canonical). A folder gives its `index.html`.
fn resolve(root: &Path, path: &str) -> Result<PathBuf, Refusal> {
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

/// A short plain-text response.
fn plain(status: StatusCode, text: &'static str) -> Response {
    (
        status,
        [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
        text,
    )
        .into_response()
}

/// Serves one file request (every path but `/ws`).
pub(super) async fn handler(State(shared): State<Arc<Shared>>, req: Request) -> Response {
    if req.method() != Method::GET && req.method() != Method::HEAD {
        let mut r = plain(StatusCode::METHOD_NOT_ALLOWED, "method not allowed\n");
        r.headers_mut()
            .insert(header::ALLOW, HeaderValue::from_static("GET, HEAD"));
        return r;
    }
    let root = shared.www.path().to_path_buf();
    let path = req.uri().path().to_string();
    // Canonicalising touches the disk: off the async workers.
    let resolved = tokio::task::spawn_blocking(move || resolve(&root, &path)).await;
    let file = match resolved {
        Ok(Ok(file)) => file,
        Ok(Err(Refusal::Bad)) => return plain(StatusCode::BAD_REQUEST, "bad request\n"),
        Ok(Err(Refusal::Forbidden)) => return plain(StatusCode::FORBIDDEN, "forbidden\n"),
        Ok(Err(Refusal::NotFound)) => return plain(StatusCode::NOT_FOUND, "not found\n"),
        Err(_) => return plain(StatusCode::INTERNAL_SERVER_ERROR, "internal error\n"),
    };
    let ctype = mime(&file);
    let mut resp = match ServeFile::new(&file).oneshot(req).await {
        Ok(r) => r.map(Body::new),
        Err(never) => match never {},
    };
    if resp.status().is_success() {
        // Our table, not mime_guess's: the lab depends on these exact types.
        resp.headers_mut()
            .insert(header::CONTENT_TYPE, HeaderValue::from_static(ctype));
    }
    resp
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
            "//etc/passwd/..",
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
