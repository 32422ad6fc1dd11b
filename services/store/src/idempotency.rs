//! Idempotency-Keys: a create that carries one keeps the key, scoped to the token, with the
//! request's fingerprint and the answer, in the creating transaction; a retry with the same key
//! gets the same answer and writes nothing.

use super::row::{Tx, get, json};
use super::{Store, StoreError, StoreResult};
use sqlx::any::AnyRow;

/// A stored answer to a create request carrying an Idempotency-Key.
#[derive(Debug, Clone, PartialEq)]
pub struct IdempotencyRecord {
    pub fingerprint: String,
    pub status: u16,
    pub response: serde_json::Value,
}

/// What to keep with a create so a retry with the same key replays it.
#[derive(Debug, Clone)]
pub struct IdempotencyWrite {
    pub token_id: i64,
    pub key: String,
    pub fingerprint: String,
    pub status: u16,
}

const SELECT: &str = "SELECT fingerprint, status, response_json FROM idempotency_keys WHERE token_id = $1 AND idem_key = $2";

fn from_row(r: &AnyRow) -> StoreResult<IdempotencyRecord> {
    let status: i64 = get(r, "status")?;
    Ok(IdempotencyRecord {
        fingerprint: get(r, "fingerprint")?,
        status: u16::try_from(status).map_err(|_| StoreError::Corrupt(status.to_string()))?,
        response: json(r, "response_json")?,
    })
}

/// The key's stored answer, read through `exec` (the reader pool, or a write transaction).
async fn find<'e, E>(exec: E, token_id: i64, key: &str) -> StoreResult<Option<IdempotencyRecord>>
where
    E: sqlx::Executor<'e, Database = sqlx::Any>,
{
    let row = sqlx::query(SELECT)
        .bind(token_id)
        .bind(key)
        .fetch_optional(exec)
        .await?;
    row.map(|r| from_row(&r)).transpose()
}

/// The key's stored answer, read inside a write transaction.
pub(crate) async fn idempotency_in(
    tx: &mut Tx,
    token_id: i64,
    key: &str,
) -> StoreResult<Option<IdempotencyRecord>> {
    find(&mut **tx, token_id, key).await
}

/// Keeps an Idempotency-Key with what the request created, in the creating transaction.
pub(crate) async fn keep_key(
    tx: &mut Tx,
    k: &IdempotencyWrite,
    response: &serde_json::Value,
) -> StoreResult<()> {
    sqlx::query(
        "INSERT INTO idempotency_keys (token_id, idem_key, fingerprint, status, response_json, created_ms) \
         VALUES ($1, $2, $3, $4, $5, $6)",
    )
    .bind(k.token_id)
    .bind(&k.key)
    .bind(&k.fingerprint)
    .bind(i64::from(k.status))
    .bind(response.to_string())
    .bind(super::now_ms())
    .execute(&mut **tx)
    .await?;
    Ok(())
}

impl Store {
    /// The stored answer of an Idempotency-Key, if it was used.
    pub async fn idempotency(
        &self,
        token_id: i64,
        key: &str,
    ) -> StoreResult<Option<IdempotencyRecord>> {
        find(&self.reader, token_id, key).await
    }
}
