//! Who may act, checked before any handler runs (one middleware, in this order):
//!
//! 1. The request's head is within `--max-uri-bytes`, `--max-header-bytes` and
//!    `--max-headers` (414 or 431, as problem documents), with one `Host` at most (400).
//! 2. Its `Host` is one the server answers for (`--allowed-hosts`; the loopback names when
//!    bound to loopback): a page on another site that rebinds its DNS name to 127.0.0.1
//!    gets 421, not the API.
//! 3. A write (any method but GET, HEAD, OPTIONS) from a browser on another site is refused
//!    (403): `Sec-Fetch-Site` is neither `same-origin` nor `none`, or `Origin` names another
//!    host than `Host`. Non-browser clients send neither header.
//! 4. With tokens (`--token-file`), a write needs `Authorization: Bearer <token>`; so does a
//!    read of `/v1/...` and `/dashboard/runs/...` under `--auth-reads` (there the
//!    dashboard's session cookie is accepted too, for `EventSource`, which cannot set
//!    headers; a write never accepts the cookie, so a cross-site form cannot use it).
//!
//! The session cookie (`POST /dashboard/session` with the token) is set by the server:
//! `HttpOnly` (no script reads it), `SameSite=Strict`, and it holds a random session id, not
//! the token. Browsers send a host's cookies to every port of it and let a script of any
//! port read those not `HttpOnly`, so a page of another local server could read a cookie
//! the dashboard set itself; the id it might be sent is good for reads only, for 12 h.

use std::collections::HashMap;
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use axum::extract::{Request, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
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

    /// The index of the token presented, if it is one of the server's.
    fn token_index(&self, presented: Option<&str>) -> Option<usize> {
        let p = presented?;
        self.tokens
            .iter()
            .position(|t| same(t.as_bytes(), p.as_bytes()))
    }
}

/// The dashboard's session cookie.
const SESSION_COOKIE: &str = "reasonable_session";
/// How long a session lasts.
const SESSION_TTL: Duration = Duration::from_secs(12 * 3600);
/// Sessions held at once (the oldest goes beyond it).
const MAX_SESSIONS: usize = 4096;

/// The dashboard's sessions: a random id (what the cookie holds) and the token it was
/// given for.
#[derive(Debug, Default)]
pub(super) struct Sessions {
    by_id: Mutex<HashMap<String, (usize, Instant)>>,
}

impl Sessions {
    fn lock(&self) -> MutexGuard<'_, HashMap<String, (usize, Instant)>> {
        self.by_id
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// A new session for token `token`: its id, 32 random bytes in hex.
    fn open(&self, token: usize) -> Result<String, ApiError> {
        let mut bytes = [0u8; 32];
        getrandom::fill(&mut bytes)
            .map_err(|e| ApiError::internal(format!("no entropy for a session id: {e}")))?;
        let id: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        let now = Instant::now();
        let mut sessions = self.lock();
        sessions.retain(|_, (_, expires)| *expires > now);
        if sessions.len() >= MAX_SESSIONS
            && let Some(oldest) = sessions
                .iter()
                .min_by_key(|(_, (_, expires))| *expires)
                .map(|(id, _)| id.clone())
        {
            sessions.remove(&oldest);
        }
        sessions.insert(id.clone(), (token, now + SESSION_TTL));
        Ok(id)
    }

    /// The token a live session was given for.
    fn token(&self, id: &str) -> Option<usize> {
        let sessions = self.lock();
        let (token, expires) = sessions.get(id)?;
        (*expires > Instant::now()).then_some(*token)
    }

    fn close(&self, id: &str) {
        self.lock().remove(id);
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

/// The dashboard's session id, from its cookie.
fn session_id(headers: &HeaderMap) -> Option<&str> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|c| c.trim().strip_prefix("reasonable_session="))
}

impl AppState {
    /// The index of the server's token a request presents: its bearer token, or (`reads`)
    /// the token its session was given for.
    fn presented_token(&self, headers: &HeaderMap, reads: bool) -> Option<usize> {
        let s = &self.settings().access;
        if let Some(i) = s.token_index(bearer(headers)) {
            return Some(i);
        }
        if reads {
            return session_id(headers).and_then(|id| self.sessions().token(id));
        }
        None
    }

    /// The token a request presents, to count its connection against that client's share
    /// (`net`).
    pub(super) fn client_token(&self, headers: &HeaderMap) -> Option<usize> {
        if self.settings().access.tokens.is_empty() {
            return None;
        }
        self.presented_token(headers, true)
    }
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

fn check_token(app: &AppState, req: &Request) -> Result<(), ApiError> {
    let s = &app.settings().access;
    if s.tokens.is_empty() {
        return Ok(());
    }
    let write = is_write(req.method());
    if !write && (!s.auth_reads || is_public(req.uri().path())) {
        return Ok(());
    }
    let headers = req.headers();
    if app.presented_token(headers, !write).is_some() {
        return Ok(());
    }
    let what = if write {
        "a write"
    } else {
        "a read of run data (`--auth-reads`)"
    };
    let why = if bearer(headers).is_some() {
        "the token is not one of the server's"
    } else if !write && session_id(headers).is_some() {
        "the session has expired (or the server restarted): send the token again"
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
    if req.headers().get_all(header::HOST).iter().count() > 1 {
        return ApiError::malformed("the request has more than one `Host` header").into_response();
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
    if let Err(e) = check_token(&app, &req) {
        return e.into_response();
    }
    next.run(req).await
}

/// Open a dashboard session
///
/// With the server's token (`Authorization: Bearer`), the server sets the
/// `reasonable_session` cookie (a random id, `HttpOnly`, `SameSite=Strict`, 12 h),
/// which then stands for the token on reads of run data (`--auth-reads`), never on writes.
/// Without a token file there is nothing to hold: 204 and no cookie.
#[utoipa::path(
    post,
    path = "/dashboard/session",
    tag = "service",
    responses(
        (status = 204, description = "The session is open (`Set-Cookie: reasonable_session=...; HttpOnly; SameSite=Strict`), or the server has no tokens (no cookie)",
            headers(("Set-Cookie" = String, description = "The session cookie, when the server has tokens"))),
    )
)]
pub(super) async fn open_session(State(app): State<AppState>, headers: HeaderMap) -> Response {
    // The guard let the request through: with tokens it presented one.
    let Some(token) = app.settings().access.token_index(bearer(&headers)) else {
        return StatusCode::NO_CONTENT.into_response();
    };
    let id = match app.sessions().open(token) {
        Ok(id) => id,
        Err(e) => return e.into_response(),
    };
    let cookie = format!(
        "{SESSION_COOKIE}={id}; Path=/; Max-Age={}; HttpOnly; SameSite=Strict",
        SESSION_TTL.as_secs()
    );
    set_cookie(cookie)
}

/// End the dashboard session
///
/// Ends the session of the `reasonable_session` cookie sent (if any); the answer clears the
/// cookie.
#[utoipa::path(
    delete,
    path = "/dashboard/session",
    tag = "service",
    responses(
        (status = 204, description = "The session is ended and the cookie cleared",
            headers(("Set-Cookie" = String, description = "`reasonable_session=; Max-Age=0`"))),
    )
)]
pub(super) async fn close_session(State(app): State<AppState>, headers: HeaderMap) -> Response {
    if let Some(id) = session_id(&headers) {
        app.sessions().close(id);
    }
    set_cookie(format!(
        "{SESSION_COOKIE}=; Path=/; Max-Age=0; HttpOnly; SameSite=Strict"
    ))
}

fn set_cookie(cookie: String) -> Response {
    let mut response = StatusCode::NO_CONTENT.into_response();
    if let Ok(value) = HeaderValue::from_str(&cookie) {
        response.headers_mut().insert(header::SET_COOKIE, value);
    }
    response
        .headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    response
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
        assert_eq!(s.token_index(Some("xyz")), Some(1));
        assert_eq!(s.token_index(Some("xy")), None);
        assert_eq!(s.token_index(None), None);
    }

    #[test]
    fn sessions_are_random_ids_for_a_token_and_expire() {
        let sessions = Sessions::default();
        let a = sessions.open(0).expect("a session");
        let b = sessions.open(1).expect("a session");
        assert_eq!(a.len(), 64);
        assert_ne!(a, b);
        assert_eq!(sessions.token(&a), Some(0));
        assert_eq!(sessions.token(&b), Some(1));
        assert_eq!(sessions.token("0123"), None);
        sessions.close(&a);
        assert_eq!(sessions.token(&a), None);
        sessions.lock().insert("old".into(), (0, Instant::now()));
        assert_eq!(sessions.token("old"), None, "expired");
        let mut headers = HeaderMap::new();
        headers.insert(
            header::COOKIE,
            HeaderValue::from_str(&format!("a=1; reasonable_session={b}")).expect("a session"),
        );
        assert_eq!(session_id(&headers), Some(b.as_str()));
    }
}
