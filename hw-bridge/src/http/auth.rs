//! Who may talk to the bridge: the session token, the allowed Origins of a
//! WebSocket upgrade, and the allowed Host of every request.
//!
//! Three different attacks, three checks:
//! - any page the lab PC's browser visits can open `ws://127.0.0.1:PORT`
//!   (cross-site WebSocket hijacking): the upgrade needs an `Origin` that is
//!   the bridge's own or one listed by `--allow-origin`; a missing Origin is
//!   refused too;
//! - a page whose DNS name is re-pointed at 127.0.0.1 (DNS rebinding) is
//!   same-origin with itself, so its Origin passes nothing of ours but it
//!   could still read our files: every request's `Host` must name the
//!   loopback address or the listen address, with the right port;
//! - another local user or program that knows the port: the upgrade needs
//!   the random token printed on stdout, which only the user who started the
//!   bridge sees (Jupyter's scheme).

use std::fmt;
use std::net::SocketAddr;

use subtle::ConstantTimeEq;

/// Bytes of randomness in a token (256 bits; the issue asks for ≥ 128).
pub const TOKEN_BYTES: usize = 32;

/// The session token: [`TOKEN_BYTES`] random bytes, written as lowercase hex.
///
/// Its `Debug` hides the value, so a `{:?}` in a log line cannot leak it.
#[derive(Clone)]
pub struct Token {
    hex: String,
}

impl Token {
    /// A fresh token from the OS's random source (`getrandom`).
    pub fn generate() -> std::io::Result<Self> {
        let mut bytes = [0u8; TOKEN_BYTES];
        getrandom::fill(&mut bytes)
            .map_err(|e| std::io::Error::other(format!("random source: {e}")))?;
        Ok(Self::from_bytes(bytes))
    }

    /// The token made of these bytes (tests; a caller that keeps a token
    /// across restarts).
    pub fn from_bytes(bytes: [u8; TOKEN_BYTES]) -> Self {
        use fmt::Write;
        let mut hex = String::with_capacity(2 * TOKEN_BYTES);
        for b in bytes {
            let _ = write!(hex, "{b:02x}");
        }
        Self { hex }
    }

    /// The token as printed in the URL (64 hex digits).
    pub fn as_str(&self) -> &str {
        &self.hex
    }

    /// Whether `candidate` is this token. Constant time in the content of
    /// both (the length of a token is public: 64).
    pub fn matches(&self, candidate: &str) -> bool {
        self.hex.as_bytes().ct_eq(candidate.as_bytes()).into()
    }
}

impl fmt::Debug for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Token(<hidden>)")
    }
}

/// A web origin, `scheme://host[:port]`, normalised as browsers send it in
/// the `Origin` header: lowercase, no default port (80 for http, 443 for
/// https), no path. Built only by [`Origin::parse`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Origin(String);

impl Origin {
    /// Parses an `--allow-origin` value. Accepts `http` and `https`; a
    /// single trailing `/` is dropped; anything else after the authority
    /// (a path, a query, user info) is refused, and so is `null` (the
    /// origin of sandboxed frames and `file:` pages, which any page can
    /// obtain).
    pub fn parse(s: &str) -> Result<Self, String> {
        const FORM: &str = "expected scheme://host[:port], e.g. https://lab.example.org";
        let lower = s.trim().to_ascii_lowercase();
        if lower == "null" {
            return Err(
                "the \"null\" origin can be taken by any page; it cannot be allowed".into(),
            );
        }
        let (scheme, rest) = lower.split_once("://").ok_or(FORM)?;
        let default_port = match scheme {
            "http" => 80,
            "https" => 443,
            _ => return Err(format!("scheme {scheme:?}: only http and https ({FORM})")),
        };
        let rest = rest.strip_suffix('/').unwrap_or(rest);
        if rest.is_empty() || rest.contains(['/', '?', '#', '@', '\\']) {
            return Err(FORM.into());
        }
        // Split host and port; an IPv6 literal is bracketed.
        let (host, port) = if let Some(v6) = rest.strip_prefix('[') {
            let (addr, after) = v6.split_once(']').ok_or(FORM)?;
            if addr.parse::<std::net::Ipv6Addr>().is_err() {
                return Err(format!("[{addr}] is not an IPv6 address ({FORM})"));
            }
            (format!("[{addr}]"), after.strip_prefix(':'))
        } else {
            match rest.split_once(':') {
                Some((h, p)) => (h.to_string(), Some(p)),
                None => (rest.to_string(), None),
            }
        };
        if host.is_empty()
            || !host
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-._[]:".contains(c))
        {
            return Err(FORM.into());
        }
        let port = match port {
            None => None,
            Some(p) => match p.parse::<u16>() {
                Ok(0) | Err(_) => return Err(format!("port {p:?}: expected 1..65535 ({FORM})")),
                Ok(n) if n == default_port => None,
                Ok(n) => Some(n),
            },
        };
        Ok(Self(match port {
            Some(p) => format!("{scheme}://{host}:{p}"),
            None => format!("{scheme}://{host}"),
        }))
    }

    /// The origin as a browser spells it.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Why a request or upgrade was refused (the log line says this, never the
/// token or the request target).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// No `token` query parameter on the upgrade.
    MissingToken,
    /// A `token` that is not the session's.
    WrongToken,
    /// No `Origin` header on the upgrade.
    MissingOrigin,
    /// An `Origin` that is neither the bridge's own nor `--allow-origin`.
    OriginNotAllowed(String),
    /// No `Host` header.
    MissingHost,
    /// A `Host` (or absolute request target) naming another host or port.
    HostNotAllowed(String),
}

/// At most this many characters of a refused header go to the log, escaped.
const LOGGED_HEADER_CHARS: usize = 80;

/// A header value fit for a log line: escaped, truncated.
fn shown(v: &[u8]) -> String {
    let s = String::from_utf8_lossy(v);
    let mut out: String = s.chars().take(LOGGED_HEADER_CHARS).collect();
    if s.chars().count() > LOGGED_HEADER_CHARS {
        out.push('…');
    }
    format!("{out:?}")
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::MissingToken => f.write_str("missing token"),
            Self::WrongToken => f.write_str("wrong token"),
            Self::MissingOrigin => f.write_str("missing Origin"),
            Self::OriginNotAllowed(o) => write!(f, "origin not allowed: {o}"),
            Self::MissingHost => f.write_str("missing Host"),
            Self::HostNotAllowed(h) => write!(f, "host not allowed: {h}"),
        }
    }
}

/// The checks, built once from the bound address and the configuration.
#[derive(Debug)]
pub struct Gate {
    token: Token,
    /// Allowed `Host` values (lowercase), e.g. `127.0.0.1:8080`.
    hosts: Vec<String>,
    /// Allowed `Origin` values, exactly as browsers send them.
    origins: Vec<String>,
}

impl Gate {
    /// The gate of a server bound at `local`: Hosts `127.0.0.1:PORT`,
    /// `localhost:PORT`, `[::1]:PORT` and `local` itself (and the same
    /// without `:80` when the port is 80); Origins `http://` + each of
    /// those, plus `extra`.
    pub fn new(local: SocketAddr, token: Token, extra: &[Origin]) -> Self {
        let port = local.port();
        let mut names = vec![
            "127.0.0.1".to_string(),
            "localhost".to_string(),
            "[::1]".to_string(),
        ];
        let own = match local {
            SocketAddr::V4(a) => a.ip().to_string(),
            SocketAddr::V6(a) => format!("[{}]", a.ip()),
        };
        if !names.contains(&own) {
            names.push(own);
        }
        let mut hosts = Vec::new();
        let mut origins = Vec::new();
        for n in &names {
            hosts.push(format!("{n}:{port}"));
            origins.push(format!("http://{n}:{port}"));
            if port == 80 {
                hosts.push(n.clone());
                origins.push(format!("http://{n}"));
            }
        }
        for o in extra {
            if !origins.iter().any(|x| x == o.as_str()) {
                origins.push(o.as_str().to_string());
            }
        }
        Self {
            token,
            hosts,
            origins,
        }
    }

    /// The origins an upgrade may come from, in order (the bridge's own first).
    pub fn origins(&self) -> &[String] {
        &self.origins
    }

    /// Checks a request's `Host` header (`None`: absent) and, for an
    /// absolute-form target (`GET http://host/ HTTP/1.1`), its authority,
    /// which HTTP/1.1 says takes precedence over `Host`.
    pub fn check_host(&self, host: Option<&[u8]>, authority: Option<&str>) -> Result<(), Refusal> {
        let host = host.ok_or(Refusal::MissingHost)?;
        let ok = |h: &[u8]| {
            self.hosts
                .iter()
                .any(|a| a.as_bytes().eq_ignore_ascii_case(h))
        };
        if !ok(host) {
            return Err(Refusal::HostNotAllowed(shown(host)));
        }
        if let Some(a) = authority
            && !ok(a.as_bytes())
        {
            return Err(Refusal::HostNotAllowed(shown(a.as_bytes())));
        }
        Ok(())
    }

    /// Checks a WebSocket upgrade: its `Origin` header (`None`: absent) and
    /// the `token` parameter of its query string. The Origin is checked
    /// first, so a hijacking page is logged by its origin.
    pub fn check_upgrade(&self, origin: Option<&[u8]>, query: Option<&str>) -> Result<(), Refusal> {
        let origin = origin.ok_or(Refusal::MissingOrigin)?;
        if !self.origins.iter().any(|o| o.as_bytes() == origin) {
            return Err(Refusal::OriginNotAllowed(shown(origin)));
        }
        let token = query
            .unwrap_or("")
            .split('&')
            .find_map(|kv| kv.strip_prefix("token="))
            .ok_or(Refusal::MissingToken)?;
        if self.token.matches(token) {
            Ok(())
        } else {
            Err(Refusal::WrongToken)
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn gate() -> Gate {
        let extra = [Origin::parse("https://lab.example.org").unwrap()];
        Gate::new(
            "127.0.0.1:8080".parse().unwrap(),
            Token::from_bytes([7; 32]),
            &extra,
        )
    }

    /// A token is 64 hex digits, matches itself only, and never shows in Debug.
    #[test]
    fn token_hex_match_and_hidden() {
        let t = Token::from_bytes([0xab; 32]);
        assert_eq!(t.as_str(), "ab".repeat(32));
        assert!(t.matches(&"ab".repeat(32)));
        assert!(!t.matches(&"ab".repeat(31)));
        assert!(!t.matches(&format!("{}ac", "ab".repeat(31))));
        assert!(!t.matches(""));
        assert!(!format!("{t:?}").contains("abab"));
        let a = Token::generate().unwrap();
        let b = Token::generate().unwrap();
        assert_eq!(a.as_str().len(), 64);
        assert_ne!(a.as_str(), b.as_str());
    }

    /// Origins normalise to the browser's spelling; malformed ones are refused.
    #[test]
    fn origin_parse() {
        let ok = |s: &str| Origin::parse(s).unwrap().as_str().to_string();
        assert_eq!(ok("https://Lab.Example.org/"), "https://lab.example.org");
        assert_eq!(ok("https://lab.example.org:443"), "https://lab.example.org");
        assert_eq!(ok("http://lab:8000"), "http://lab:8000");
        assert_eq!(ok("http://[::1]:9000"), "http://[::1]:9000");
        for bad in [
            "lab.example.org",
            "ftp://x",
            "https://",
            "https://x/path",
            "https://x?q",
            "https://u@x",
            "https://x:0",
            "https://x:99999",
            "https://[nope]:1",
            "null",
            "https://x y",
        ] {
            assert!(Origin::parse(bad).is_err(), "{bad}");
        }
    }

    /// Host: loopback names and the right port only, case-insensitive; an
    /// absolute target's authority is checked too.
    #[test]
    fn host_check() {
        let g = gate();
        for h in [
            "127.0.0.1:8080",
            "localhost:8080",
            "LOCALHOST:8080",
            "[::1]:8080",
        ] {
            assert_eq!(g.check_host(Some(h.as_bytes()), None), Ok(()), "{h}");
        }
        for h in [
            "evil.example",
            "evil.example:8080",
            "127.0.0.1",
            "127.0.0.1:8081",
            "localhost",
        ] {
            assert!(
                matches!(
                    g.check_host(Some(h.as_bytes()), None),
                    Err(Refusal::HostNotAllowed(_))
                ),
                "{h}"
            );
        }
        assert_eq!(g.check_host(None, None), Err(Refusal::MissingHost));
        assert!(
            g.check_host(Some(b"127.0.0.1:8080"), Some("evil.example"))
                .is_err()
        );
    }

    /// Upgrade: own or listed Origin, then the token; each refusal says why.
    #[test]
    fn upgrade_check() {
        let g = gate();
        let tok = format!("token={}", "07".repeat(32));
        let own = Some(&b"http://127.0.0.1:8080"[..]);
        assert_eq!(g.check_upgrade(own, Some(&tok)), Ok(()));
        assert_eq!(
            g.check_upgrade(Some(b"http://localhost:8080"), Some(&tok)),
            Ok(())
        );
        assert_eq!(
            g.check_upgrade(Some(b"https://lab.example.org"), Some(&tok)),
            Ok(())
        );
        assert_eq!(g.check_upgrade(own, Some(&format!("a=1&{tok}"))), Ok(()));
        assert_eq!(g.check_upgrade(own, None), Err(Refusal::MissingToken));
        assert_eq!(
            g.check_upgrade(own, Some("token=00")),
            Err(Refusal::WrongToken)
        );
        assert_eq!(
            g.check_upgrade(None, Some(&tok)),
            Err(Refusal::MissingOrigin)
        );
        let foreign = g.check_upgrade(Some(b"https://evil.example"), Some(&tok));
        assert_eq!(
            foreign,
            Err(Refusal::OriginNotAllowed("\"https://evil.example\"".into()))
        );
        // Same host, other port or scheme: another origin.
        assert!(
            g.check_upgrade(Some(b"http://127.0.0.1:8081"), Some(&tok))
                .is_err()
        );
        assert!(
            g.check_upgrade(Some(b"https://127.0.0.1:8080"), Some(&tok))
                .is_err()
        );
    }

    /// A refused header is logged escaped and truncated.
    #[test]
    fn refused_header_shown_safely() {
        let long = "a".repeat(500);
        let s = shown(long.as_bytes());
        assert!(s.chars().count() < 100, "{s}");
        assert_eq!(shown(b"x\x1b[31m"), "\"x\\u{1b}[31m\"");
    }
}
