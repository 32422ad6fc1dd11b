//! Bearer tokens, kept as hashes with their scopes, their expiry and when they were last used;
//! revoked ones stay, marked.

use super::record::{Numbered, Page, Record, get};
use super::{Store, StoreResult, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::Row;
use sqlx::any::AnyRow;

/// How stale a token's stored last use may be before a request writes it again.
pub const LAST_USED_RESOLUTION_MS: i64 = 60_000;

/// A token as the store keeps it: never its secret.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct TokenRecord {
    pub id: i64,
    pub name: String,
    /// The secret's first ten characters, to tell tokens apart by.
    pub prefix: String,
    /// Space-separated scopes.
    pub scopes: String,
    pub created_ms: i64,
    pub expires_ms: Option<i64>,
    /// To the minute ([`LAST_USED_RESOLUTION_MS`]).
    pub last_used_ms: Option<i64>,
    pub revoked_ms: Option<i64>,
}

impl TokenRecord {
    /// Neither revoked nor expired at `now_ms`.
    pub fn live_at(&self, now_ms: i64) -> bool {
        self.revoked_ms.is_none() && self.expires_ms.is_none_or(|e| now_ms < e)
    }
}

impl Record for TokenRecord {
    const WHAT: &'static str = "token";
    const TABLE: &'static str = "tokens";
    const COLUMNS: &'static str =
        "id, name, prefix, scopes, created_ms, expires_ms, last_used_ms, revoked_ms";

    fn from_row(r: &AnyRow) -> StoreResult<TokenRecord> {
        Ok(TokenRecord {
            id: get(r, "id")?,
            name: get(r, "name")?,
            prefix: get(r, "prefix")?,
            scopes: get(r, "scopes")?,
            created_ms: get(r, "created_ms")?,
            expires_ms: get(r, "expires_ms")?,
            last_used_ms: get(r, "last_used_ms")?,
            revoked_ms: get(r, "revoked_ms")?,
        })
    }
}

impl Numbered for TokenRecord {
    fn id(&self) -> i64 {
        self.id
    }
}

impl Store {
    /// Keeps a token's hash, prefix and scopes, expiring at `expires_ms` when given.
    pub async fn create_token(
        &self,
        name: &str,
        hash: &str,
        prefix: &str,
        scopes: &str,
        expires_ms: Option<i64>,
    ) -> StoreResult<i64> {
        let mut tx = self.write().await?;
        let id: i64 = sqlx::query(
            "INSERT INTO tokens (name, hash, prefix, scopes, created_ms, expires_ms) \
             VALUES ($1, $2, $3, $4, $5, $6) RETURNING id",
        )
        .bind(name)
        .bind(hash)
        .bind(prefix)
        .bind(scopes)
        .bind(now_ms())
        .bind(expires_ms)
        .fetch_one(&mut *tx)
        .await?
        .try_get("id")?;
        tx.commit().await?;
        Ok(id)
    }

    pub async fn token_by_hash(&self, hash: &str) -> StoreResult<Option<TokenRecord>> {
        self.find_one("hash = $1", &[hash.into()]).await
    }

    pub async fn get_token(&self, id: i64) -> StoreResult<Option<TokenRecord>> {
        self.get_record(id).await
    }

    pub async fn list_tokens(&self, page: Page) -> StoreResult<Vec<TokenRecord>> {
        self.list_records(None, page).await
    }

    /// Notes that a token was used at `at_ms`, unless the stored time is less than a minute
    /// older (so that reading requests do not each write).
    pub async fn touch_token(&self, id: i64, at_ms: i64) -> StoreResult<()> {
        let mut tx = self.write().await?;
        sqlx::query(
            "UPDATE tokens SET last_used_ms = $2 WHERE id = $1 \
             AND (last_used_ms IS NULL OR last_used_ms <= $3)",
        )
        .bind(id)
        .bind(at_ms)
        .bind(at_ms - LAST_USED_RESOLUTION_MS)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Revokes a live token; false when it was already revoked or does not exist.
    pub async fn revoke_token(&self, id: i64) -> StoreResult<bool> {
        let mut tx = self.write().await?;
        let n =
            sqlx::query("UPDATE tokens SET revoked_ms = $2 WHERE id = $1 AND revoked_ms IS NULL")
                .bind(id)
                .bind(now_ms())
                .execute(&mut *tx)
                .await?
                .rows_affected();
        tx.commit().await?;
        Ok(n == 1)
    }
}
