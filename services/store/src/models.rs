//! Models: fits of stored scans (or imported `.gmod` files), with the fit's report, kept as the
//! model file's bytes and what the generators need to know about it.

use super::jobs::{JobRecord, MAX_ATTEMPTS, finish_fenced};
use super::record::{Page, Record, get, json_opt};
use super::{Store, StoreError, StoreResult, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::any::AnyRow;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ModelRecord {
    pub id: i64,
    pub sample_id: Option<i64>,
    pub scan_ids: Vec<i64>,
    /// The symmetry asked for; none: the one the data show.
    pub symmetry: Option<String>,
    /// `fitting`, `ready` or `failed`.
    pub state: String,
    pub reason: Option<String>,
    pub gmod_sha256: Option<String>,
    /// One report per fitted component and band (`gonio fit --report`).
    #[cfg_attr(feature = "openapi", schema(value_type = Option<Vec<Object>>))]
    pub fit_report: Option<serde_json::Value>,
    #[cfg_attr(feature = "openapi", schema(value_type = Option<Object>))]
    pub metadata: Option<serde_json::Value>,
    pub points: Option<i64>,
    pub fit_ms: Option<i64>,
    pub created_ms: i64,
    pub updated_ms: i64,
}

/// What a fit job writes.
#[derive(Debug, Clone)]
pub struct FittedModel {
    pub gmod: Vec<u8>,
    pub gmod_sha256: String,
    pub fit_report: serde_json::Value,
    pub metadata: serde_json::Value,
    pub points: i64,
    pub fit_ms: i64,
}

impl Record for ModelRecord {
    const WHAT: &'static str = "model";
    const TABLE: &'static str = "models";
    const COLUMNS: &'static str = "id, sample_id, scan_ids_json, symmetry, state, reason, gmod_sha256, \
     fit_report_json, metadata_json, points, fit_ms, created_ms, updated_ms";

    fn from_row(r: &AnyRow) -> StoreResult<ModelRecord> {
        let scans: String = get(r, "scan_ids_json")?;
        Ok(ModelRecord {
            id: get(r, "id")?,
            sample_id: get(r, "sample_id")?,
            scan_ids: serde_json::from_str(&scans).map_err(|_| StoreError::Corrupt(scans))?,
            symmetry: get(r, "symmetry")?,
            state: get(r, "state")?,
            reason: get(r, "reason")?,
            gmod_sha256: get(r, "gmod_sha256")?,
            fit_report: json_opt(r, "fit_report_json")?,
            metadata: json_opt(r, "metadata_json")?,
            points: get(r, "points")?,
            fit_ms: get(r, "fit_ms")?,
            created_ms: get(r, "created_ms")?,
            updated_ms: get(r, "updated_ms")?,
        })
    }
}

impl Store {
    /// Completes a fit job with its model, if `fence` still holds it.
    pub async fn complete_fit(
        &self,
        job: &JobRecord,
        fence: i64,
        m: &FittedModel,
    ) -> StoreResult<()> {
        let mut tx = self.write().await?;
        finish_fenced(&mut tx, job.id, fence, "done", None).await?;
        sqlx::query(
            "UPDATE models SET state = 'ready', reason = NULL, gmod = $2, gmod_sha256 = $3, fit_report_json = $4, \
             metadata_json = $5, points = $6, fit_ms = $7, updated_ms = $8 WHERE id = $1",
        )
        .bind(job.model_id)
        .bind(m.gmod.clone())
        .bind(&m.gmod_sha256)
        .bind(m.fit_report.to_string())
        .bind(m.metadata.to_string())
        .bind(m.points)
        .bind(m.fit_ms)
        .bind(now_ms())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }

    /// A model to fit from `scan_ids`, and its fit job, in one transaction.
    pub async fn create_model(
        &self,
        sample_id: Option<i64>,
        scan_ids: &[i64],
        symmetry: Option<&str>,
        request: &serde_json::Value,
    ) -> StoreResult<(ModelRecord, JobRecord)> {
        let mut tx = self.write().await?;
        let now = now_ms();
        let sql = format!(
            "INSERT INTO models (sample_id, scan_ids_json, symmetry, state, created_ms, updated_ms) \
             VALUES ($1, $2, $3, 'fitting', $4, $4) RETURNING {}",
            ModelRecord::COLUMNS
        );
        let model = ModelRecord::from_row(
            &sqlx::query(&sql)
                .bind(sample_id)
                .bind(serde_json::to_string(scan_ids).unwrap_or_default())
                .bind(symmetry)
                .bind(now)
                .fetch_one(&mut *tx)
                .await?,
        )?;
        let sql = format!(
            "INSERT INTO jobs (kind, model_id, request_key, request_json, state, max_attempts, created_ms, updated_ms) \
             VALUES ('fit', $1, 'fit', $2, 'queued', $3, $4, $4) RETURNING {}",
            JobRecord::COLUMNS
        );
        let job = JobRecord::from_row(
            &sqlx::query(&sql)
                .bind(model.id)
                .bind(request.to_string())
                .bind(MAX_ATTEMPTS)
                .bind(now)
                .fetch_one(&mut *tx)
                .await?,
        )?;
        tx.commit().await?;
        Ok((model, job))
    }

    /// A model fitted elsewhere (`gonio fit`), kept ready to generate from.
    pub async fn import_model(&self, m: &FittedModel) -> StoreResult<ModelRecord> {
        let mut tx = self.write().await?;
        let now = now_ms();
        let sql = format!(
            "INSERT INTO models (scan_ids_json, state, gmod, gmod_sha256, fit_report_json, metadata_json, \
             points, fit_ms, created_ms, updated_ms) VALUES ('[]', 'ready', $1, $2, $3, $4, $5, $6, $7, $7) \
             RETURNING {}",
            ModelRecord::COLUMNS
        );
        let row = sqlx::query(&sql)
            .bind(m.gmod.clone())
            .bind(&m.gmod_sha256)
            .bind(m.fit_report.to_string())
            .bind(m.metadata.to_string())
            .bind(m.points)
            .bind(m.fit_ms)
            .bind(now)
            .fetch_one(&mut *tx)
            .await?;
        tx.commit().await?;
        ModelRecord::from_row(&row)
    }

    pub async fn get_model(&self, id: i64) -> StoreResult<Option<ModelRecord>> {
        self.get_record(id).await
    }

    pub async fn list_models(&self, page: Page) -> StoreResult<Vec<ModelRecord>> {
        self.list_records(None, page).await
    }

    /// The model file (`.gmod`) of a fitted model.
    pub async fn model_gmod(&self, id: i64) -> StoreResult<Option<Vec<u8>>> {
        let row = sqlx::query("SELECT gmod FROM models WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.reader)
            .await?;
        Ok(match row {
            Some(r) => get::<Option<Vec<u8>>>(&r, "gmod")?,
            None => None,
        })
    }
}
