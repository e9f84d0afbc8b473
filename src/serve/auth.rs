//! Viewer logins: HTTP Basic authentication (RFC 7617) on the viewer side.
//!
//! A camera asks its viewers for a password; a proxy in front of it that
//! serves anyone would undo that. With at least one `[[viewer]]` in the
//! config, every request but `/healthz` and `/readyz` (the probes of
//! orchestrators and Docker's HEALTHCHECK) must carry a known username and
//! its password; anything else gets 401 with a `Basic` challenge, which
//! browsers and camera clients answer. With no `[[viewer]]`, nothing is
//! asked (the default listen address is loopback).
//!
//! Only a SHA-256 of each password is kept in memory, and the check takes
//! the same time whichever byte differs. Basic sends the password in the
//! clear: across an untrusted network, serve HTTPS ([`super::tls`]).

use super::AppState;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use base64::Engine as _;
use sha2::{Digest as _, Sha256};
use std::sync::Arc;

/// Paths served without a login: liveness and readiness probes.
pub const OPEN_PATHS: [&str; 2] = ["/healthz", "/readyz"];
/// Longest `Authorization` header looked at, bytes.
pub const MAX_AUTHORIZATION_BYTES: usize = 1024;
/// Realm of the `WWW-Authenticate` challenge.
pub const REALM: &str = "respectful";

/// One viewer login. Debug never shows the password hash.
#[derive(Clone, PartialEq, Eq)]
pub struct ViewerLogin {
    username: String,
    password_sha256: [u8; 32],
}

impl std::fmt::Debug for ViewerLogin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ViewerLogin").field("username", &self.username).finish_non_exhaustive()
    }
}

impl ViewerLogin {
    pub fn new(username: &str, password: &str) -> Self {
        Self { username: username.to_string(), password_sha256: Sha256::digest(password.as_bytes()).into() }
    }

    pub fn username(&self) -> &str {
        &self.username
    }
}

/// The configured logins; empty means no login is asked.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ViewerLogins(Vec<ViewerLogin>);

impl ViewerLogins {
    pub fn new(logins: Vec<ViewerLogin>) -> Self {
        Self(logins)
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// True when `authorization` is `Basic` with a known username and its password.
    pub fn accepts(&self, authorization: Option<&HeaderValue>) -> bool {
        let Some((username, password)) = authorization.and_then(basic_credentials) else {
            return false;
        };
        let hash: [u8; 32] = Sha256::digest(password.as_bytes()).into();
        // Every login is compared in full, so the time does not tell which
        // username exists or where a password differs.
        self.0.iter().fold(false, |found, l| found | (l.username == username) & same_hash(&l.password_sha256, &hash))
    }
}

/// `(username, password)` of a `Basic` header (RFC 7617: the scheme is
/// case-insensitive, the user-id ends at the first colon).
fn basic_credentials(value: &HeaderValue) -> Option<(String, String)> {
    let bytes = value.as_bytes();
    if bytes.len() > MAX_AUTHORIZATION_BYTES {
        return None;
    }
    let text = std::str::from_utf8(bytes).ok()?.trim();
    let (scheme, token) = text.split_once(' ')?;
    if !scheme.eq_ignore_ascii_case("basic") {
        return None;
    }
    let decoded = base64::engine::general_purpose::STANDARD.decode(token.trim()).ok()?;
    let decoded = String::from_utf8(decoded).ok()?;
    let (username, password) = decoded.split_once(':')?;
    Some((username.to_string(), password.to_string()))
}

/// Equality of two hashes in time independent of where they differ.
fn same_hash(a: &[u8; 32], b: &[u8; 32]) -> bool {
    a.iter().zip(b).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
}

/// The middleware: passes a request with a valid login (or to an open
/// path, or when no login is configured), answers 401 otherwise.
pub async fn require_login(State(state): State<Arc<AppState>>, request: Request, next: Next) -> Response {
    let logins = &state.logins;
    if logins.is_empty() || OPEN_PATHS.contains(&request.uri().path()) {
        return next.run(request).await;
    }
    if logins.accepts(request.headers().get(header::AUTHORIZATION)) {
        return next.run(request).await;
    }
    if request.headers().contains_key(header::AUTHORIZATION) {
        state.metrics.viewer_login_failed();
    }
    let challenge = format!("Basic realm=\"{REALM}\", charset=\"UTF-8\"");
    (StatusCode::UNAUTHORIZED, [(header::WWW_AUTHENTICATE, challenge)], "login required\n").into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn basic(user_pass: &str) -> HeaderValue {
        let token = base64::engine::general_purpose::STANDARD.encode(user_pass);
        HeaderValue::from_str(&format!("Basic {token}")).unwrap()
    }

    #[test]
    fn known_logins_pass_and_everything_else_fails() {
        let logins = ViewerLogins::new(vec![ViewerLogin::new("guard", "night:shift"), ViewerLogin::new("ops", "x")]);
        assert!(logins.accepts(Some(&basic("guard:night:shift"))), "a password may hold colons");
        assert!(logins.accepts(Some(&basic("ops:x"))));
        let token = base64::engine::general_purpose::STANDARD.encode("ops:x");
        assert!(logins.accepts(Some(&HeaderValue::from_str(&format!("basic  {token} ")).unwrap())));
        for bad in [
            basic("guard:night"),
            basic("Guard:night:shift"),
            basic("ops:"),
            basic("ops"),
            basic(":x"),
            HeaderValue::from_static("Basic !!!not-base64"),
            HeaderValue::from_static("Bearer b3BzOng="),
            HeaderValue::from_static("Basic"),
            HeaderValue::from_str(&format!("Basic {}", "A".repeat(MAX_AUTHORIZATION_BYTES))).unwrap(),
        ] {
            assert!(!logins.accepts(Some(&bad)), "{bad:?}");
        }
        assert!(!logins.accepts(None));
        assert!(!ViewerLogins::default().accepts(Some(&basic("ops:x"))), "no logins accept nobody");
    }

    #[test]
    fn debug_shows_no_secret() {
        let l = ViewerLogin::new("guard", "hunter2");
        let text = format!("{:?}", ViewerLogins::new(vec![l]));
        assert!(text.contains("guard") && !text.contains("hunter2") && !text.contains("password"), "{text}");
    }
}
