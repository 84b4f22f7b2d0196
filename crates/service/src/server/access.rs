//! Who may act, checked before any handler runs (one middleware, in this order):
//!
//! 1. The request's head is within `--max-uri-bytes`, `--max-header-bytes` and
//!    `--max-headers` (414 or 431, as problem documents).
//! 2. Its `Host` is one the server answers for (`--allowed-hosts`; the loopback names when
//!    bound to loopback): a page on another site that rebinds its DNS name to 127.0.0.1
//!    gets 421, not the API.
//! 3. A write (any method but GET, HEAD, OPTIONS) from a browser on another site is refused
//!    (403): `Sec-Fetch-Site` is neither `same-origin` nor `none`, or `Origin` names another
//!    host than `Host`. Non-browser clients send neither header.
//! 4. With tokens (`--token-file`), a write needs `Authorization: Bearer <token>`; so does a
//!    read of `/v1/...` and `/dashboard/runs/...` under `--auth-reads` (there the
//!    dashboard's cookie `reasonable_token` is accepted too, for `EventSource`, which cannot
//!    set headers; a write never accepts the cookie, so a cross-site form cannot use it).

use axum::extract::{Request, State};
use axum::http::{HeaderMap, Method, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use super::AppState;
use super::error::{
    ApiError, CROSS_SITE, HEADERS_TOO_LARGE, HOST_NOT_ALLOWED, UNAUTHORIZED, URI_TOO_LONG,
};
use crate::limits::LimitExceeded;

/// Who may act, and the bounds of a request's head.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AccessSettings {
    /// Bearer tokens; empty: no authentication.
    pub tokens: Vec<String>,
    /// Reads of run data need a token too (when there are tokens).
    pub auth_reads: bool,
    /// Host names (without port) the server answers for; `None`: any. An entry starting
    /// with `.` matches that domain's subdomains; the default is the loopback names.
    pub allowed_hosts: Option<Vec<String>>,
    /// Bytes of the path and query. Default 8 KiB.
    pub max_uri_bytes: usize,
    /// Bytes of all header names and values. Default 16 KiB.
    pub max_header_bytes: usize,
    /// Number of headers. Default 64.
    pub max_headers: usize,
}

/// The names a loopback server answers for.
pub const LOOPBACK_HOSTS: [&str; 4] = ["localhost", ".localhost", "127.0.0.1", "[::1]"];

impl Default for AccessSettings {
    fn default() -> Self {
        Self {
            tokens: Vec::new(),
            auth_reads: false,
            allowed_hosts: Some(LOOPBACK_HOSTS.iter().map(|h| (*h).to_owned()).collect()),
            max_uri_bytes: 8 << 10,
            max_header_bytes: 16 << 10,
            max_headers: 64,
        }
    }
}

impl AccessSettings {
    /// The tokens of a token file: one per line; blank lines and `#` comments skipped.
    pub fn parse_tokens(text: &str) -> Vec<String> {
        text.lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .map(str::to_owned)
            .collect()
    }

    /// `host` (a `Host` header: name and optional port) is allowed.
    fn host_allowed(&self, host: &str) -> bool {
        let Some(allowed) = &self.allowed_hosts else {
            return true;
        };
        let name = host_name(host).to_ascii_lowercase();
        allowed.iter().any(|a| {
            let a = a.to_ascii_lowercase();
            a == "*" || a == name || (a.starts_with('.') && name.ends_with(&a))
        })
    }

    fn token_ok(&self, presented: Option<&str>) -> bool {
        presented.is_some_and(|p| self.tokens.iter().any(|t| same(t.as_bytes(), p.as_bytes())))
    }
}

/// The host part of a `Host` value: `[::1]:8080` → `[::1]`, `localhost:8080` → `localhost`.
fn host_name(host: &str) -> &str {
    if host.starts_with('[') {
        return host.split_inclusive(']').next().unwrap_or(host);
    }
    host.rsplit_once(':')
        .filter(|(_, port)| port.chars().all(|c| c.is_ascii_digit()))
        .map_or(host, |(name, _)| name)
}

/// Compares in time independent of where the bytes differ.
fn same(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

fn is_write(method: &Method) -> bool {
    !matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS)
}

/// Paths that hold no run data: the dashboard's own files, the docs, the health check.
fn is_public(path: &str) -> bool {
    path == "/"
        || path == "/healthz"
        || path == "/docs"
        || path == "/openapi.json"
        || path.starts_with("/docs/")
        || (path.starts_with("/dashboard/") && !path.starts_with("/dashboard/runs/"))
}

fn header_str<'a>(headers: &'a HeaderMap, name: &str) -> Option<&'a str> {
    headers.get(name).and_then(|v| v.to_str().ok())
}

fn bearer(headers: &HeaderMap) -> Option<&str> {
    let value = header_str(headers, "authorization")?.trim();
    let (scheme, token) = value.split_once(' ')?;
    scheme.eq_ignore_ascii_case("bearer").then(|| token.trim())
}

/// The dashboard's cookie, percent-decoded (the dashboard encodes it: a token may hold
/// characters a cookie cannot, such as `;` or a space).
fn cookie_token(headers: &HeaderMap) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|c| c.trim().strip_prefix("reasonable_token="))
        .and_then(percent_decoded)
}

/// `%XX` sequences decoded; `None` when they do not make UTF-8 (no token matches then).
fn percent_decoded(text: &str) -> Option<String> {
    let bytes = text.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = bytes
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok());
        match (bytes[i], hex.and_then(|h| u8::from_str_radix(h, 16).ok())) {
            (b'%', Some(b)) => {
                out.push(b);
                i += 3;
            }
            (b, _) => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}

/// The request's head within bounds.
fn check_head(req: &Request, s: &AccessSettings) -> Result<(), ApiError> {
    let uri_len = req.uri().path_and_query().map_or(0, |pq| pq.as_str().len());
    if uri_len > s.max_uri_bytes {
        return Err(ApiError::limit(
            URI_TOO_LONG,
            LimitExceeded::new(
                "max_uri_bytes",
                s.max_uri_bytes as u64,
                uri_len as u64,
                "bytes of the URI",
            ),
        ));
    }
    let headers = req.headers();
    if headers.len() > s.max_headers {
        return Err(ApiError::limit(
            HEADERS_TOO_LARGE,
            LimitExceeded::new(
                "max_headers",
                s.max_headers as u64,
                headers.len() as u64,
                "headers",
            ),
        ));
    }
    let bytes: usize = headers
        .iter()
        .map(|(k, v)| k.as_str().len() + v.len() + 4)
        .sum();
    if bytes > s.max_header_bytes {
        return Err(ApiError::limit(
            HEADERS_TOO_LARGE,
            LimitExceeded::new(
                "max_header_bytes",
                s.max_header_bytes as u64,
                bytes as u64,
                "bytes of headers",
            ),
        ));
    }
    Ok(())
}

/// The request's `Host`: the header, or the URI's authority.
fn request_host(req: &Request) -> Option<String> {
    header_str(req.headers(), "host")
        .map(str::to_owned)
        .or_else(|| req.uri().authority().map(|a| a.as_str().to_owned()))
}

fn check_site(req: &Request, host: Option<&str>) -> Result<(), ApiError> {
    let headers = req.headers();
    if let Some(site) = header_str(headers, "sec-fetch-site")
        && !matches!(site, "same-origin" | "none")
    {
        return Err(ApiError::new(
            CROSS_SITE,
            format!(
                "a {} from a page of another site (`Sec-Fetch-Site: {site}`) is refused",
                req.method()
            ),
        ));
    }
    if let Some(origin) = header_str(headers, "origin") {
        let origin_host = origin
            .split_once("://")
            .map(|(_, rest)| rest.trim_end_matches('/'));
        let same_host = match (origin_host, host) {
            (Some(o), Some(h)) => o.eq_ignore_ascii_case(h),
            _ => false,
        };
        if !same_host {
            return Err(ApiError::new(
                CROSS_SITE,
                format!(
                    "a {} from `Origin: {origin}` is refused: the server is `{}`",
                    req.method(),
                    host.unwrap_or("unknown")
                ),
            ));
        }
    }
    Ok(())
}

fn check_token(req: &Request, s: &AccessSettings) -> Result<(), ApiError> {
    if s.tokens.is_empty() {
        return Ok(());
    }
    let write = is_write(req.method());
    if !write && (!s.auth_reads || is_public(req.uri().path())) {
        return Ok(());
    }
    let headers = req.headers();
    let cookie = if write { None } else { cookie_token(headers) };
    let presented = bearer(headers).or(cookie.as_deref());
    if s.token_ok(presented) {
        return Ok(());
    }
    let what = if write {
        "a write"
    } else {
        "a read of run data (`--auth-reads`)"
    };
    let why = if presented.is_some() {
        "the token is not one of the server's"
    } else {
        "no token was sent"
    };
    Err(ApiError::new(
        UNAUTHORIZED,
        format!("{what} needs `Authorization: Bearer <token>`: {why}"),
    ))
}

/// The middleware: every check above, in order.
pub(super) async fn guard(State(app): State<AppState>, req: Request, next: Next) -> Response {
    let s = &app.settings().access;
    if let Err(e) = check_head(&req, s) {
        return e.into_response();
    }
    let host = request_host(&req);
    if let Some(h) = &host
        && !s.host_allowed(h)
    {
        let shown: String = h.chars().take(100).collect();
        return ApiError::new(
            HOST_NOT_ALLOWED,
            format!("this server does not answer for `Host: {shown}` (`--allowed-hosts`)"),
        )
        .into_response();
    }
    if is_write(req.method())
        && let Err(e) = check_site(&req, host.as_deref())
    {
        return e.into_response();
    }
    if let Err(e) = check_token(&req, s) {
        return e.into_response();
    }
    next.run(req).await
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    #[test]
    fn hosts_match_by_name_without_the_port() {
        let s = AccessSettings::default();
        for ok in [
            "localhost:8080",
            "127.0.0.1:1",
            "[::1]:80",
            "LOCALHOST",
            "app.localhost:3",
        ] {
            assert!(s.host_allowed(ok), "{ok}");
        }
        for bad in [
            "evil.example:8080",
            "127.0.0.2",
            "localhost.evil.example",
            "[::2]:80",
        ] {
            assert!(!s.host_allowed(bad), "{bad}");
        }
        let any = AccessSettings {
            allowed_hosts: None,
            ..AccessSettings::default()
        };
        assert!(any.host_allowed("evil.example"));
    }

    #[test]
    fn tokens_are_read_and_compared() {
        let tokens = AccessSettings::parse_tokens("# ops\n  abc \n\nxyz\n");
        assert_eq!(tokens, ["abc", "xyz"]);
        let s = AccessSettings {
            tokens,
            ..AccessSettings::default()
        };
        assert!(s.token_ok(Some("xyz")));
        assert!(!s.token_ok(Some("xy")));
        assert!(!s.token_ok(None));
    }

    #[test]
    fn the_cookie_is_percent_decoded_as_the_dashboard_encodes_it() {
        let mut headers = HeaderMap::new();
        headers.insert(
            header::COOKIE,
            HeaderValue::from_static("a=1; reasonable_token=ab%3Bc%20d%2B%2F%zz%4"),
        );
        assert_eq!(cookie_token(&headers).as_deref(), Some("ab;c d+/%zz%4"));
        assert_eq!(percent_decoded("%ff"), None);
    }
}
