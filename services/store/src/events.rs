//! The event log of each scan: states, progress and control requests in order, numbered by the
//! scan row so concurrent writers of one scan are serialised; the service's event streams replay
//! it.

use super::record::{Record, Tx, get, json};
use super::{Store, StoreResult, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::Row;
use sqlx::any::AnyRow;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct EventRecord {
    pub scan_id: i64,
    pub seq: i64,
    pub kind: String,
    pub payload: serde_json::Value,
    pub at_ms: i64,
}

impl Record for EventRecord {
    const WHAT: &'static str = "event";
    const TABLE: &'static str = "scan_events";
    const COLUMNS: &'static str = "scan_id, seq, kind, payload_json, at_ms";

    fn from_row(r: &AnyRow) -> StoreResult<EventRecord> {
        Ok(EventRecord {
            scan_id: get(r, "scan_id")?,
            seq: get(r, "seq")?,
            kind: get(r, "kind")?,
            payload: json(r, "payload_json")?,
            at_ms: get(r, "at_ms")?,
        })
    }
}

/// Appends an event inside a write transaction; the scan row hands out the sequence number, so
/// concurrent writers of one scan are serialised by its row lock.
pub(crate) async fn push_event(
    tx: &mut Tx,
    scan: i64,
    kind: &str,
    payload: &serde_json::Value,
) -> StoreResult<i64> {
    let seq: i64 =
        sqlx::query("UPDATE scans SET event_seq = event_seq + 1 WHERE id = $1 RETURNING event_seq")
            .bind(scan)
            .fetch_one(&mut **tx)
            .await?
            .try_get("event_seq")?;
    sqlx::query(
        "INSERT INTO scan_events (scan_id, seq, kind, payload_json, at_ms) VALUES ($1, $2, $3, $4, $5)",
    )
    .bind(scan)
    .bind(seq)
    .bind(kind)
    .bind(payload.to_string())
    .bind(now_ms())
    .execute(&mut **tx)
    .await?;
    Ok(seq)
}

impl Store {
    pub async fn append_event(
        &self,
        scan: i64,
        kind: &str,
        payload: &serde_json::Value,
    ) -> StoreResult<i64> {
        let mut tx = self.write().await?;
        let seq = push_event(&mut tx, scan, kind, payload).await?;
        tx.commit().await?;
        Ok(seq)
    }

    pub async fn events_after(
        &self,
        scan: i64,
        after_seq: i64,
        limit: i64,
    ) -> StoreResult<Vec<EventRecord>> {
        self.find_all(
            "scan_id = $1 AND seq > $2 ORDER BY seq LIMIT $3",
            &[scan.into(), after_seq.into(), limit.into()],
        )
        .await
    }
}
