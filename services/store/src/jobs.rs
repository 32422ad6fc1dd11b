//! Fit and generate jobs with leases and fencing tokens.
//!
//! A claim sets the lease (owner, expiry) and increments `fence`; every later write of the
//! worker (heartbeat, completion with its model or file, failure) names the token it got and is
//! conditional on it, in the same transaction as the job's own update. A worker whose lease ran
//! out and whose job was claimed again therefore writes nothing.

use super::files::NewBsdfFile;
use super::record::{Page, Record, Tx, get, json, select};
use super::{Dialect, Store, StoreError, StoreResult, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::any::AnyRow;

/// A job: fit a model from scans, or generate one BSDF file from a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct JobRecord {
    pub id: i64,
    /// `fit` or `generate`.
    pub kind: String,
    pub model_id: i64,
    /// The canonical request (e.g. `basis=klems-full`); one job per model and request.
    pub request_key: String,
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub request: serde_json::Value,
    /// `queued`, `running`, `done` or `failed`.
    pub state: String,
    pub reason: Option<String>,
    pub attempts: i64,
    pub max_attempts: i64,
    /// Incremented at every claim; writes of older holders are refused.
    pub fence: i64,
    pub lease_owner: Option<String>,
    pub lease_expires_ms: Option<i64>,
    pub heartbeat_ms: Option<i64>,
    pub created_ms: i64,
    pub updated_ms: i64,
    pub finished_ms: Option<i64>,
}

impl Record for JobRecord {
    const WHAT: &'static str = "job";
    const TABLE: &'static str = "jobs";
    const COLUMNS: &'static str = "id, kind, model_id, request_key, request_json, state, reason, attempts, \
     max_attempts, fence, lease_owner, lease_expires_ms, heartbeat_ms, created_ms, updated_ms, finished_ms";

    fn from_row(r: &AnyRow) -> StoreResult<JobRecord> {
        Ok(JobRecord {
            id: get(r, "id")?,
            kind: get(r, "kind")?,
            model_id: get(r, "model_id")?,
            request_key: get(r, "request_key")?,
            request: json(r, "request_json")?,
            state: get(r, "state")?,
            reason: get(r, "reason")?,
            attempts: get(r, "attempts")?,
            max_attempts: get(r, "max_attempts")?,
            fence: get(r, "fence")?,
            lease_owner: get(r, "lease_owner")?,
            lease_expires_ms: get(r, "lease_expires_ms")?,
            heartbeat_ms: get(r, "heartbeat_ms")?,
            created_ms: get(r, "created_ms")?,
            updated_ms: get(r, "updated_ms")?,
            finished_ms: get(r, "finished_ms")?,
        })
    }
}

/// Attempts a job gets before a lease that keeps running out fails it.
pub const MAX_ATTEMPTS: i64 = 5;

/// Takes the job's row for the holder of `fence`: the job's completion and the writes that go
/// with it happen only if this succeeds, in the same transaction.
pub(crate) async fn finish_fenced(
    tx: &mut Tx,
    job: i64,
    fence: i64,
    state: &str,
    reason: Option<&str>,
) -> StoreResult<()> {
    let now = now_ms();
    let n = sqlx::query(
        "UPDATE jobs SET state = $3, reason = $4, updated_ms = $5, finished_ms = $5, \
         lease_owner = NULL, lease_expires_ms = NULL \
         WHERE id = $1 AND fence = $2 AND state = 'running'",
    )
    .bind(job)
    .bind(fence)
    .bind(state)
    .bind(reason)
    .bind(now)
    .execute(&mut **tx)
    .await?
    .rows_affected();
    if n == 1 {
        Ok(())
    } else {
        Err(StoreError::JobFenced { job, fence })
    }
}

impl Store {
    /// The generate job of (model, request), created queued if there is none yet.
    pub async fn enqueue_generate(
        &self,
        model_id: i64,
        request_key: &str,
        request: &serde_json::Value,
    ) -> StoreResult<JobRecord> {
        let mut tx = self.write().await?;
        let now = now_ms();
        sqlx::query(
            "INSERT INTO jobs (kind, model_id, request_key, request_json, state, max_attempts, created_ms, updated_ms) \
             VALUES ('generate', $1, $2, $3, 'queued', $4, $5, $5) \
             ON CONFLICT (kind, model_id, request_key) DO NOTHING",
        )
        .bind(model_id)
        .bind(request_key)
        .bind(request.to_string())
        .bind(MAX_ATTEMPTS)
        .bind(now)
        .execute(&mut *tx)
        .await?;
        let sql = format!(
            "{} WHERE kind = 'generate' AND model_id = $1 AND request_key = $2",
            select::<JobRecord>()
        );
        let job = JobRecord::from_row(
            &sqlx::query(&sql)
                .bind(model_id)
                .bind(request_key)
                .fetch_one(&mut *tx)
                .await?,
        )?;
        tx.commit().await?;
        Ok(job)
    }

    pub async fn get_job(&self, id: i64) -> StoreResult<Option<JobRecord>> {
        self.get_record(id).await
    }

    /// Jobs, newest first, in pages; `state` filters.
    pub async fn list_jobs(&self, state: Option<&str>, page: Page) -> StoreResult<Vec<JobRecord>> {
        self.list_records(state.map(|s| ("state", s)), page).await
    }

    /// Claims the oldest job that is queued or whose lease ran out, for `owner`, with a new
    /// fencing token. PostgreSQL skips rows other workers hold (`FOR UPDATE SKIP LOCKED`);
    /// SQLite (one writer) re-checks the condition in the update itself.
    pub async fn claim_job(&self, owner: &str, lease_ms: i64) -> StoreResult<Option<JobRecord>> {
        let now = now_ms();
        let ready = sqlx::query(
            "SELECT id FROM jobs WHERE state = 'queued' OR (state = 'running' AND lease_expires_ms < $1) LIMIT 1",
        )
        .bind(now)
        .fetch_optional(&self.reader)
        .await?;
        if ready.is_none() {
            return Ok(None);
        }
        let mut tx = self.write().await?;
        // Jobs whose every attempt lost its lease fail, with their model.
        let given_up = sqlx::query(
            "UPDATE jobs SET state = 'failed', reason = 'every attempt lost its lease (worker died or stalled)', \
             updated_ms = $1, finished_ms = $1, lease_owner = NULL, lease_expires_ms = NULL \
             WHERE state = 'running' AND lease_expires_ms < $1 AND attempts >= max_attempts",
        )
        .bind(now)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if given_up > 0 {
            sqlx::query(
                "UPDATE models SET state = 'failed', reason = 'its fit job failed', updated_ms = $1 \
                 WHERE state = 'fitting' AND id IN (SELECT model_id FROM jobs WHERE kind = 'fit' AND state = 'failed')",
            )
            .bind(now)
            .execute(&mut *tx)
            .await?;
        }
        let claimable = "(state = 'queued' OR (state = 'running' AND lease_expires_ms < $3))";
        let pick = match self.dialect {
            Dialect::Postgres => format!(
                "SELECT id FROM jobs WHERE {claimable} ORDER BY id LIMIT 1 FOR UPDATE SKIP LOCKED"
            ),
            Dialect::Sqlite => format!("SELECT id FROM jobs WHERE {claimable} ORDER BY id LIMIT 1"),
        };
        let sql = format!(
            "UPDATE jobs SET state = 'running', reason = NULL, attempts = attempts + 1, fence = fence + 1, \
             lease_owner = $1, lease_expires_ms = $3 + $2, heartbeat_ms = $3, updated_ms = $3 \
             WHERE id = ({pick}) AND {claimable} RETURNING {}",
            JobRecord::COLUMNS
        );
        let row = sqlx::query(&sql)
            .bind(owner)
            .bind(lease_ms)
            .bind(now)
            .fetch_optional(&mut *tx)
            .await?;
        tx.commit().await?;
        row.map(|r| JobRecord::from_row(&r)).transpose()
    }

    /// Extends the lease of the holder of `fence`; false when it no longer holds the job.
    pub async fn heartbeat_job(&self, job: i64, fence: i64, lease_ms: i64) -> StoreResult<bool> {
        let now = now_ms();
        let mut tx = self.write().await?;
        let n = sqlx::query(
            "UPDATE jobs SET heartbeat_ms = $3, lease_expires_ms = $3 + $4, updated_ms = $3 \
             WHERE id = $1 AND fence = $2 AND state = 'running'",
        )
        .bind(job)
        .bind(fence)
        .bind(now)
        .bind(lease_ms)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        tx.commit().await?;
        Ok(n == 1)
    }

    /// Completes a generate job with its file, if `fence` still holds it. The file's key
    /// (model, request) is unique, so a job done twice keeps the first file.
    pub async fn complete_generate(
        &self,
        job: &JobRecord,
        fence: i64,
        f: &NewBsdfFile,
    ) -> StoreResult<()> {
        let mut tx = self.write().await?;
        finish_fenced(&mut tx, job.id, fence, "done", None).await?;
        sqlx::query(
            "INSERT INTO bsdf_files (model_id, request_key, request_json, job_id, fence, sha256, bytes, qa_json, \
             errors_json, qa_passed, run_ms, created_ms) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12) \
             ON CONFLICT (model_id, request_key) DO NOTHING",
        )
        .bind(job.model_id)
        .bind(&job.request_key)
        .bind(job.request.to_string())
        .bind(job.id)
        .bind(fence)
        .bind(&f.sha256)
        .bind(f.bytes.clone())
        .bind(f.qa.to_string())
        .bind(f.errors.to_string())
        .bind(i64::from(f.qa_passed))
        .bind(f.run_ms)
        .bind(now_ms())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }

    /// Queues a failed job again, as an operator asks once the cause is dealt with: the same job
    /// (so its model and canonical request, and with them the file's unique key, stay), its
    /// attempts counted on with as many again allowed, the reason cleared; a fit's model is
    /// fitting again. The fencing token rises at the next claim as always, so nothing of an
    /// earlier attempt can be written. None when there is no failed job of that id.
    pub async fn retry_job(&self, id: i64) -> StoreResult<Option<JobRecord>> {
        let mut tx = self.write().await?;
        let now = now_ms();
        let sql = format!(
            "UPDATE jobs SET state = 'queued', reason = NULL, max_attempts = attempts + $2, \
             lease_owner = NULL, lease_expires_ms = NULL, finished_ms = NULL, updated_ms = $3 \
             WHERE id = $1 AND state = 'failed' RETURNING {}",
            JobRecord::COLUMNS
        );
        let row = sqlx::query(&sql)
            .bind(id)
            .bind(MAX_ATTEMPTS)
            .bind(now)
            .fetch_optional(&mut *tx)
            .await?;
        let job = row.map(|r| JobRecord::from_row(&r)).transpose()?;
        if let Some(j) = job.as_ref().filter(|j| j.kind == "fit") {
            sqlx::query(
                "UPDATE models SET state = 'fitting', reason = NULL, updated_ms = $2 WHERE id = $1",
            )
            .bind(j.model_id)
            .bind(now)
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(job)
    }

    /// Fails a job (an error that a retry would repeat), if `fence` still holds it; a failed
    /// fit fails its model.
    pub async fn fail_job(&self, job: &JobRecord, fence: i64, reason: &str) -> StoreResult<()> {
        let mut tx = self.write().await?;
        finish_fenced(&mut tx, job.id, fence, "failed", Some(reason)).await?;
        if job.kind == "fit" {
            sqlx::query(
                "UPDATE models SET state = 'failed', reason = $2, updated_ms = $3 WHERE id = $1",
            )
            .bind(job.model_id)
            .bind(reason)
            .bind(now_ms())
            .execute(&mut *tx)
            .await?;
        }
        tx.commit().await?;
        Ok(())
    }
}
