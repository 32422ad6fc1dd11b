//! The instruments the service was configured with, and the state their actors report.

use super::record::{Page, Record, get, json};
use super::{Store, StoreResult, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::any::AnyRow;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct InstrumentRecord {
    pub id: String,
    /// goniophotometer, luminance_meter or illuminance_meter.
    pub kind: String,
    /// A serial port path, or `sim://...` for a simulated device.
    pub port: String,
    pub settings: serde_json::Value,
    /// idle, busy, fault or offline.
    pub state: String,
    pub state_reason: Option<String>,
    pub updated_ms: i64,
}

impl Record for InstrumentRecord {
    const WHAT: &'static str = "instrument";
    const TABLE: &'static str = "instruments";
    const COLUMNS: &'static str = "id, kind, port, settings_json, state, state_reason, updated_ms";

    fn from_row(r: &AnyRow) -> StoreResult<InstrumentRecord> {
        Ok(InstrumentRecord {
            id: get(r, "id")?,
            kind: get(r, "kind")?,
            port: get(r, "port")?,
            settings: json(r, "settings_json")?,
            state: get(r, "state")?,
            state_reason: get(r, "state_reason")?,
            updated_ms: get(r, "updated_ms")?,
        })
    }
}

impl Store {
    /// Records a configured instrument (its configuration may have changed since the last start).
    pub async fn upsert_instrument(
        &self,
        id: &str,
        kind: &str,
        port: &str,
        settings: &serde_json::Value,
    ) -> StoreResult<()> {
        let mut tx = self.write().await?;
        sqlx::query(
            "INSERT INTO instruments (id, kind, port, settings_json, state, state_reason, updated_ms) \
             VALUES ($1, $2, $3, $4, 'offline', NULL, $5) \
             ON CONFLICT (id) DO UPDATE SET kind = excluded.kind, port = excluded.port, \
             settings_json = excluded.settings_json, updated_ms = excluded.updated_ms",
        )
        .bind(id)
        .bind(kind)
        .bind(port)
        .bind(settings.to_string())
        .bind(now_ms())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }

    pub async fn set_instrument_state(
        &self,
        id: &str,
        state: &str,
        reason: Option<&str>,
    ) -> StoreResult<()> {
        let mut tx = self.write().await?;
        sqlx::query(
            "UPDATE instruments SET state = $2, state_reason = $3, updated_ms = $4 WHERE id = $1",
        )
        .bind(id)
        .bind(state)
        .bind(reason)
        .bind(now_ms())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Every instrument, by id.
    pub async fn list_instruments(&self) -> StoreResult<Vec<InstrumentRecord>> {
        self.list_records(None, Page::ALL).await
    }

    pub async fn get_instrument(&self, id: &str) -> StoreResult<Option<InstrumentRecord>> {
        self.get_record(id).await
    }
}
