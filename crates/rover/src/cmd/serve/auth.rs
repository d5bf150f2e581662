//! The token every route is behind, and the `Origin` check of the
//! WebSocket upgrades.
//!
//! A request is let through when it carries the token in one of three
//! places, compared in constant time:
//!
//! - `Authorization: Bearer TOKEN` (programs, `rover --server`);
//! - the cookie [`COOKIE`], which the page gets from the first request
//!   that carried the token as the `token` query parameter
//!   (`SameSite=Strict`, `HttpOnly`, so other sites and scripts cannot
//!   use or read it);
//! - the `token` query parameter itself (the URL `rover serve` prints).
//!
//! Anything else is answered 401 before any handler runs, so nothing
//! reaches the board.

use axum::extract::{Request, State};
use axum::http::header::{AUTHORIZATION, CONTENT_TYPE, COOKIE as COOKIE_HEADER, SET_COOKIE};
use axum::http::{HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use subtle::ConstantTimeEq;

/// The cookie that carries the token for the page.
pub const COOKIE: &str = "rover_token";

/// The page shown (and the text answered) without the token.
pub const UNAUTHORIZED_HTML: &str = include_str!("../../../web/401.html");

/// The token of a server.
#[derive(Clone)]
pub struct Token(String);

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(..)")
    }
}

impl Token {
    /// A token of the given text.
    ///
    /// # Errors
    /// When `text` is empty or holds characters that do not fit in a URL
    /// query or a cookie unescaped (only `A-Z a-z 0-9 - _ . ~` are allowed).
    pub fn new(text: &str) -> Result<Token, String> {
        if text.is_empty() {
            return Err(String::from("the token is empty"));
        }
        if !text
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | '~'))
        {
            return Err(String::from(
                "the token may hold only letters, digits and - _ . ~",
            ));
        }
        Ok(Token(text.to_owned()))
    }

    /// A fresh random token: 128 bits from the system's generator, in hex.
    ///
    /// # Errors
    /// When the system's random source fails.
    pub fn random() -> Result<Token, String> {
        let mut bytes = [0u8; 16];
        getrandom::fill(&mut bytes).map_err(|e| format!("no random token: {e}"))?;
        Ok(Token(bytes.iter().map(|b| format!("{b:02x}")).collect()))
    }

    /// The token's text.
    #[must_use]
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Whether `candidate` is the token, in time that does not depend on
    /// where they differ.
    #[must_use]
    pub fn matches(&self, candidate: &str) -> bool {
        bool::from(self.0.as_bytes().ct_eq(candidate.as_bytes()))
    }
}

/// Where the request carried the token, if it did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Carried {
    /// In the `Authorization` header or the cookie.
    Header,
    /// In the `token` query parameter: the answer sets the cookie.
    Query,
}

/// Looks for the token in `headers` and `query`.
#[must_use]
pub fn carried(token: &Token, headers: &HeaderMap, query: Option<&str>) -> Option<Carried> {
    let bearer = headers
        .get_all(AUTHORIZATION)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .filter_map(|v| v.strip_prefix("Bearer "))
        .any(|t| token.matches(t.trim()));
    let cookie = headers
        .get_all(COOKIE_HEADER)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .any(|(k, v)| k == COOKIE && token.matches(v));
    if bearer || cookie {
        return Some(Carried::Header);
    }
    let query = query
        .unwrap_or("")
        .split('&')
        .filter_map(|kv| kv.split_once('='))
        .any(|(k, v)| k == "token" && token.matches(v));
    query.then_some(Carried::Query)
}

/// The middleware: 401 without the token; with it in the query, the
/// answer also sets the cookie.
pub async fn require_token(State(token): State<Token>, request: Request, next: Next) -> Response {
    let found = carried(&token, request.headers(), request.uri().query());
    let Some(found) = found else {
        return unauthorized(request.uri().path());
    };
    let mut response = next.run(request).await;
    if found == Carried::Query {
        let cookie = format!(
            "{COOKIE}={}; Path=/; HttpOnly; SameSite=Strict",
            token.as_str()
        );
        if let Ok(v) = HeaderValue::from_str(&cookie) {
            response.headers_mut().append(SET_COOKIE, v);
        }
    }
    response
}

/// 401: the page for a browser, one line of text for the API.
fn unauthorized(path: &str) -> Response {
    if path.starts_with("/api/") {
        (
            StatusCode::UNAUTHORIZED,
            [(CONTENT_TYPE, "application/json")],
            "{\"error\":\"401 unauthorized: this server needs its token (Authorization: Bearer \
             TOKEN, or ?token=TOKEN as in the URL rover serve printed)\"}",
        )
            .into_response()
    } else {
        (
            StatusCode::UNAUTHORIZED,
            [(CONTENT_TYPE, "text/html; charset=utf-8")],
            UNAUTHORIZED_HTML,
        )
            .into_response()
    }
}

/// Whether a WebSocket upgrade's `Origin` is this server: absent (a
/// program, not a browser) or `http(s)://HOST` with the request's `Host`.
/// A page of another site cannot open the socket even with the cookie
/// (cross-site WebSocket hijacking).
#[must_use]
pub fn origin_allowed(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(axum::http::header::ORIGIN) else {
        return true;
    };
    let (Ok(origin), Some(Ok(host))) = (
        origin.to_str(),
        headers.get(axum::http::header::HOST).map(|h| h.to_str()),
    ) else {
        return false;
    };
    origin == format!("http://{host}") || origin == format!("https://{host}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn token_rules() {
        assert!(Token::new("").is_err());
        assert!(Token::new("a b").is_err());
        assert!(Token::new("a;b").is_err());
        let t = Token::new("s3cret-_.~").unwrap();
        assert!(t.matches("s3cret-_.~"));
        assert!(!t.matches("s3cret-_."));
        assert!(!t.matches("S3cret-_.~"));
        let r = Token::random().unwrap();
        assert_eq!(r.as_str().len(), 32);
        assert_ne!(r.as_str(), Token::random().unwrap().as_str());
    }

    #[test]
    fn where_the_token_is() {
        let t = Token::new("abc").unwrap();
        let mut h = HeaderMap::new();
        assert_eq!(carried(&t, &h, None), None);
        assert_eq!(carried(&t, &h, Some("x=1&token=abc")), Some(Carried::Query));
        assert_eq!(carried(&t, &h, Some("token=abd")), None);
        h.insert(
            COOKIE_HEADER,
            HeaderValue::from_static("a=1; rover_token=abc"),
        );
        assert_eq!(carried(&t, &h, None), Some(Carried::Header));
        let mut h = HeaderMap::new();
        h.insert(AUTHORIZATION, HeaderValue::from_static("Bearer abc"));
        assert_eq!(carried(&t, &h, None), Some(Carried::Header));
        h.insert(AUTHORIZATION, HeaderValue::from_static("Bearer abcd"));
        assert_eq!(carried(&t, &h, None), None);
    }

    #[test]
    fn origins() {
        let mut h = HeaderMap::new();
        assert!(origin_allowed(&h));
        h.insert("host", HeaderValue::from_static("127.0.0.1:8080"));
        h.insert("origin", HeaderValue::from_static("http://127.0.0.1:8080"));
        assert!(origin_allowed(&h));
        h.insert("origin", HeaderValue::from_static("http://evil.example"));
        assert!(!origin_allowed(&h));
    }
}
