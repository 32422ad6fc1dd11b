//! Browser sessions: a sign-in with a bearer token opens one, kept server-side and named by an
//! HttpOnly, SameSite=Strict cookie (Secure when the service serves TLS), so page scripts
//! never hold the token. Each request re-authenticates the token behind the session, so a
//! revoked or expired token ends its sessions at once. A session carries a CSRF token: forms
//! send it as a field, scripts as the `X-CSRF-Token` header, and whatever changes state
//! without it is refused.

use crate::auth::{self, Principal};
use gonio_store::{Store, StoreError, now_ms};
use std::collections::HashMap;
use std::io::Read;
use std::sync::{Arc, Mutex};

/// The session cookie's name.
pub const COOKIE: &str = "gonio_session";
/// The cookie that carries the sign-in form's CSRF token before there is a session.
pub const SIGN_IN_COOKIE: &str = "gonio_sign_in";
/// The header scripts send the CSRF token in.
pub const CSRF_HEADER: &str = "x-csrf-token";
/// A session unused for this long is closed.
pub const IDLE_MS: i64 = 12 * 3600 * 1000;
/// The most sessions kept; the least recently used goes first.
const MAX_SESSIONS: usize = 1024;

#[derive(Debug, Clone)]
struct Session {
    secret: String,
    csrf: String,
    used_ms: i64,
}

/// The open sessions of this process (a restart signs everyone out).
#[derive(Debug, Clone, Default)]
pub struct Sessions(Arc<Mutex<HashMap<String, Session>>>);

/// A signed-in browser: who it is and its CSRF token.
#[derive(Debug, Clone)]
pub struct SignedIn {
    pub principal: Principal,
    pub csrf: String,
}

/// 32 bytes of operating-system randomness as hex: a session id or a CSRF token.
pub fn random_token() -> String {
    let mut buf = [0u8; 32];
    if let Ok(mut f) = std::fs::File::open("/dev/urandom")
        && f.read_exact(&mut buf).is_ok()
    {
        return buf.iter().map(|b| format!("{b:02x}")).collect();
    }
    // Without /dev/urandom no session can be opened safely: an empty id never matches.
    String::new()
}

/// Equal in constant time, so a guess learns nothing from how long the comparison took.
pub fn same_secret(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && !a.is_empty()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

impl Sessions {
    /// Opens a session for a live token; its id (the cookie's value) and CSRF token.
    pub fn open(&self, secret: &str) -> Option<(String, String)> {
        let (id, csrf) = (random_token(), random_token());
        if id.is_empty() || csrf.is_empty() {
            return None;
        }
        let mut map = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let now = now_ms();
        map.retain(|_, s| now - s.used_ms < IDLE_MS);
        if map.len() >= MAX_SESSIONS
            && let Some(oldest) = map
                .iter()
                .min_by_key(|(_, s)| s.used_ms)
                .map(|(k, _)| k.clone())
        {
            map.remove(&oldest);
        }
        map.insert(
            id.clone(),
            Session {
                secret: secret.to_string(),
                csrf: csrf.clone(),
                used_ms: now,
            },
        );
        Some((id, csrf))
    }

    pub fn close(&self, id: &str) {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).remove(id);
    }

    /// The token and CSRF token of an open session, noting its use.
    fn touch(&self, id: &str) -> Option<(String, String)> {
        let mut map = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let now = now_ms();
        let s = map.get_mut(id)?;
        if now - s.used_ms >= IDLE_MS {
            map.remove(id);
            return None;
        }
        s.used_ms = now;
        Some((s.secret.clone(), s.csrf.clone()))
    }

    /// Who a session cookie's value signs in, if its session is open and its token live; a
    /// session whose token died is closed.
    pub async fn signed_in(&self, store: &Store, id: &str) -> Result<Option<SignedIn>, StoreError> {
        let Some((secret, csrf)) = self.touch(id) else {
            return Ok(None);
        };
        match auth::authenticate(store, &secret).await? {
            Some(principal) => Ok(Some(SignedIn { principal, csrf })),
            None => {
                self.close(id);
                Ok(None)
            }
        }
    }
}

impl SignedIn {
    /// Whether a request carries this session's CSRF token in `X-CSRF-Token`.
    pub fn csrf_sent(&self, headers: &axum::http::HeaderMap) -> bool {
        let sent = headers
            .get(CSRF_HEADER)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        same_secret(sent, &self.csrf)
    }
}

impl Sessions {
    /// Who the session cookie of a request signs in, if any.
    pub async fn of_request(
        &self,
        store: &Store,
        headers: &axum::http::HeaderMap,
    ) -> Result<Option<SignedIn>, StoreError> {
        match cookie(headers, COOKIE) {
            Some(id) => self.signed_in(store, &id).await,
            None => Ok(None),
        }
    }
}

/// The value of cookie `name` in a request's `Cookie` headers.
pub fn cookie(headers: &axum::http::HeaderMap, name: &str) -> Option<String> {
    headers
        .get_all(axum::http::header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.to_string())
}

/// A `Set-Cookie` value: HttpOnly, SameSite=Strict, for the whole site; Secure over TLS.
/// `max_age_s` 0 deletes it.
pub fn set_cookie(name: &str, value: &str, max_age_s: Option<i64>, secure: bool) -> String {
    let mut c = format!("{name}={value}; Path=/; HttpOnly; SameSite=Strict");
    if let Some(s) = max_age_s {
        c.push_str(&format!("; Max-Age={s}"));
    }
    if secure {
        c.push_str("; Secure");
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cookies_are_found_among_others() {
        let mut h = axum::http::HeaderMap::new();
        h.append("cookie", "a=1; gonio_session=abc".parse().unwrap());
        h.append("cookie", "b=2".parse().unwrap());
        assert_eq!(cookie(&h, COOKIE).as_deref(), Some("abc"));
        assert_eq!(cookie(&h, "b").as_deref(), Some("2"));
        assert_eq!(cookie(&h, "c"), None);
    }

    #[test]
    fn the_cookie_is_http_only_and_strict() {
        let c = set_cookie(COOKIE, "x", None, true);
        assert!(c.contains("HttpOnly") && c.contains("SameSite=Strict") && c.contains("Secure"));
        assert!(!set_cookie(COOKIE, "x", Some(0), false).contains("Secure"));
    }

    #[test]
    fn secrets_compare_whole() {
        assert!(same_secret("abcd", "abcd"));
        assert!(!same_secret("abcd", "abce"));
        assert!(!same_secret("abc", "abcd"));
        assert!(!same_secret("", ""));
    }

    #[test]
    fn sessions_open_and_close() {
        let s = Sessions::default();
        let (id, csrf) = s.open("gsk_x").unwrap();
        assert_eq!(id.len(), 64);
        assert_eq!(s.touch(&id), Some(("gsk_x".into(), csrf)));
        s.close(&id);
        assert_eq!(s.touch(&id), None);
    }
}
