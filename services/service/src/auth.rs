//! Bearer tokens and their scopes. A token is `gsk_` and 64 hex digits of operating-system
//! randomness (a secret, not a result, so the determinism rule does not apply); the store keeps
//! only its SHA-256, which is how it is looked up. A fast hash is right for a high-entropy secret.
//!
//! A token may carry an expiry; a revoked or expired one is refused at the next request, and an
//! event stream opened with it ends (see [`still_live`]). Each use is noted, to the minute.
//!
//! Scopes: `read` (everything that only looks), `operate` (schedule and control scans, home
//! instruments, create samples and plans), `certify` (sign BSDF certificates), `admin` (tokens,
//! and everything else). `admin` implies every scope; `operate` and `certify` imply `read`.

use gonio_store::{LAST_USED_RESOLUTION_MS, Store, StoreError, TokenRecord, now_ms, sha256_hex};
use serde::{Deserialize, Serialize};
use std::io::Read;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Scope {
    Read,
    Operate,
    Certify,
    Admin,
}

impl Scope {
    pub const ALL: [Scope; 4] = [Scope::Read, Scope::Operate, Scope::Certify, Scope::Admin];

    pub fn as_str(self) -> &'static str {
        match self {
            Scope::Read => "read",
            Scope::Operate => "operate",
            Scope::Certify => "certify",
            Scope::Admin => "admin",
        }
    }

    pub fn parse(s: &str) -> Option<Scope> {
        Scope::ALL.into_iter().find(|x| x.as_str() == s)
    }
}

impl std::fmt::Display for Scope {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Who is calling: the token's id and what it may do.
#[derive(Debug, Clone, PartialEq)]
pub struct Principal {
    pub token_id: i64,
    pub name: String,
    pub scopes: Vec<Scope>,
}

impl Principal {
    pub fn allows(&self, needed: Scope) -> bool {
        self.scopes.iter().any(|&s| {
            s == needed
                || s == Scope::Admin
                || (needed == Scope::Read && matches!(s, Scope::Operate | Scope::Certify))
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    #[error("unknown scope {0:?}: expected read, operate, certify or admin")]
    UnknownScope(String),
    #[error("no operating-system randomness: {0}")]
    Random(#[from] std::io::Error),
    #[error(transparent)]
    Store(#[from] StoreError),
}

pub fn parse_scopes(list: &[String]) -> Result<Vec<Scope>, TokenError> {
    list.iter()
        .flat_map(|s| s.split([',', ' ']))
        .filter(|s| !s.is_empty())
        .map(|s| Scope::parse(s).ok_or_else(|| TokenError::UnknownScope(s.to_string())))
        .collect()
}

fn random_hex(bytes: usize) -> std::io::Result<String> {
    let mut buf = vec![0u8; bytes];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut buf)?;
    Ok(buf.iter().map(|b| format!("{b:02x}")).collect())
}

/// The stored form of a secret.
pub fn token_hash(secret: &str) -> String {
    sha256_hex(secret.as_bytes())
}

/// Creates a token, expiring at `expires_ms` when given; the secret is returned once and never
/// stored.
pub async fn create_token(
    store: &Store,
    name: &str,
    scopes: &[Scope],
    expires_ms: Option<i64>,
) -> Result<(i64, String), TokenError> {
    let secret = format!("gsk_{}", random_hex(32)?);
    let id = store
        .create_token(
            name,
            &token_hash(&secret),
            &secret[..10],
            &scopes_text(scopes),
            expires_ms,
        )
        .await?;
    Ok((id, secret))
}

/// Scopes as the store keeps them: space-separated.
pub fn scopes_text(scopes: &[Scope]) -> String {
    scopes
        .iter()
        .map(|s| s.as_str())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The scopes of a stored token.
pub fn scopes_of(t: &TokenRecord) -> Vec<Scope> {
    t.scopes.split(' ').filter_map(Scope::parse).collect()
}

/// The principal behind a presented secret, if it is a live token (not revoked, not expired);
/// the use is noted.
pub async fn authenticate(store: &Store, secret: &str) -> Result<Option<Principal>, StoreError> {
    let Some(t) = store.token_by_hash(&token_hash(secret)).await? else {
        return Ok(None);
    };
    let now = now_ms();
    if !t.live_at(now) {
        return Ok(None);
    }
    if t.last_used_ms
        .is_none_or(|u| u <= now - LAST_USED_RESOLUTION_MS)
    {
        store.touch_token(t.id, now).await?;
    }
    Ok(Some(Principal {
        token_id: t.id,
        scopes: scopes_of(&t),
        name: t.name,
    }))
}

/// Whether the token behind a principal may still be used: what an open event stream asks
/// before it waits for more.
pub async fn still_live(store: &Store, token_id: i64) -> bool {
    matches!(store.get_token(token_id).await, Ok(Some(t)) if t.live_at(now_ms()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn admin_implies_all_and_operate_implies_read() {
        let p = |scopes: Vec<Scope>| Principal {
            token_id: 1,
            name: "t".into(),
            scopes,
        };
        assert!(p(vec![Scope::Admin]).allows(Scope::Certify));
        assert!(p(vec![Scope::Operate]).allows(Scope::Read));
        assert!(!p(vec![Scope::Operate]).allows(Scope::Admin));
        assert!(!p(vec![Scope::Read]).allows(Scope::Operate));
        assert!(!p(vec![Scope::Certify]).allows(Scope::Operate));
    }

    #[test]
    fn scopes_parse_from_commas_and_spaces() {
        assert_eq!(
            parse_scopes(&["read,operate".into(), "admin".into()]).unwrap(),
            vec![Scope::Read, Scope::Operate, Scope::Admin]
        );
        assert!(parse_scopes(&["root".into()]).is_err());
    }
}
