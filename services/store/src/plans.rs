//! Stored scan plans: a name, the plan as the client sent it, and its point count.

use super::idempotency::{IdempotencyRecord, IdempotencyWrite};
use super::record::{Numbered, Page, Record, commit_create, get, json};
use super::{Store, StoreResult, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::any::AnyRow;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct PlanRecord {
    pub id: i64,
    pub name: String,
    pub body: serde_json::Value,
    pub point_count: i64,
    pub created_ms: i64,
}

impl Record for PlanRecord {
    const WHAT: &'static str = "plan";
    const TABLE: &'static str = "scan_plans";
    const COLUMNS: &'static str = "id, name, body_json, point_count, created_ms";

    fn from_row(r: &AnyRow) -> StoreResult<PlanRecord> {
        Ok(PlanRecord {
            id: get(r, "id")?,
            name: get(r, "name")?,
            body: json(r, "body_json")?,
            point_count: get(r, "point_count")?,
            created_ms: get(r, "created_ms")?,
        })
    }
}

impl Numbered for PlanRecord {
    fn id(&self) -> i64 {
        self.id
    }
}

impl Store {
    /// Stores a plan; an Idempotency-Key works as for [`Store::create_sample`].
    pub async fn create_plan(
        &self,
        name: &str,
        body: &serde_json::Value,
        point_count: i64,
        idempotency: Option<&IdempotencyWrite>,
    ) -> StoreResult<Result<PlanRecord, IdempotencyRecord>> {
        let mut tx = match self.begin_create(idempotency).await? {
            Ok(tx) => tx,
            Err(found) => return Ok(Err(found)),
        };
        let sql = format!(
            "INSERT INTO scan_plans (name, body_json, point_count, created_ms) VALUES ($1, $2, $3, $4) \
             RETURNING {}",
            PlanRecord::COLUMNS
        );
        let row = sqlx::query(&sql)
            .bind(name)
            .bind(body.to_string())
            .bind(point_count)
            .bind(now_ms())
            .fetch_one(&mut *tx)
            .await?;
        let record = PlanRecord::from_row(&row)?;
        commit_create(tx, idempotency, &record).await?;
        Ok(Ok(record))
    }

    pub async fn get_plan(&self, id: i64) -> StoreResult<Option<PlanRecord>> {
        self.get_record(id).await
    }

    pub async fn list_plans(&self, page: Page) -> StoreResult<Vec<PlanRecord>> {
        self.list_records(None, page).await
    }
}
