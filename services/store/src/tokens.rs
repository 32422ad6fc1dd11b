//! Bearer tokens, kept as hashes with their scopes; revoked ones stay, marked.

use super::record::get;
use super::{Store, StoreResult, now_ms};
use sqlx::Row;

#[derive(Debug, Clone, PartialEq)]
pub struct TokenRecord {
    pub id: i64,
    pub name: String,
    pub scopes: String,
    pub revoked: bool,
}

impl Store {
    pub async fn create_token(
        &self,
        name: &str,
        hash: &str,
        prefix: &str,
        scopes: &str,
    ) -> StoreResult<i64> {
        let mut tx = self.write().await?;
        let id: i64 = sqlx::query(
            "INSERT INTO tokens (name, hash, prefix, scopes, created_ms) VALUES ($1, $2, $3, $4, $5) RETURNING id",
        )
        .bind(name)
        .bind(hash)
        .bind(prefix)
        .bind(scopes)
        .bind(now_ms())
        .fetch_one(&mut *tx)
        .await?
        .try_get("id")?;
        tx.commit().await?;
        Ok(id)
    }

    pub async fn token_by_hash(&self, hash: &str) -> StoreResult<Option<TokenRecord>> {
        let row = sqlx::query("SELECT id, name, scopes, revoked_ms FROM tokens WHERE hash = $1")
            .bind(hash)
            .fetch_optional(&self.reader)
            .await?;
        row.map(|r| {
            let revoked: Option<i64> = get(&r, "revoked_ms")?;
            Ok(TokenRecord {
                id: get(&r, "id")?,
                name: get(&r, "name")?,
                scopes: get(&r, "scopes")?,
                revoked: revoked.is_some(),
            })
        })
        .transpose()
    }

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
