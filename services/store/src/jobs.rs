//! Models, fit and generate jobs with leases and fencing tokens, generated BSDF files and their
//! certificates.
//!
//! A claim sets the lease (owner, expiry) and increments `fence`; every later write of the
//! worker (heartbeat, completion with its model or file, failure) names the token it got and is
//! conditional on it, in the same transaction as the job's own update. A worker whose lease ran
//! out and whose job was claimed again therefore writes nothing.

use super::{Dialect, Store, StoreError, StoreResult, get, now_ms};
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
    #[cfg_attr(feature = "openapi", schema(value_type = Option<Object>))]
    pub fit_report: Option<serde_json::Value>,
    #[cfg_attr(feature = "openapi", schema(value_type = Option<Object>))]
    pub metadata: Option<serde_json::Value>,
    pub points: Option<i64>,
    pub fit_ms: Option<i64>,
    pub created_ms: i64,
    pub updated_ms: i64,
}

/// A generated file without its bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct BsdfFileRecord {
    pub id: i64,
    pub model_id: i64,
    pub request_key: String,
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub request: serde_json::Value,
    pub job_id: i64,
    /// The fencing token of the claim that wrote it.
    pub fence: i64,
    pub sha256: String,
    pub size_bytes: i64,
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub qa: serde_json::Value,
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub errors: serde_json::Value,
    pub qa_passed: bool,
    pub run_ms: i64,
    pub created_ms: i64,
}

/// What a generate job writes.
#[derive(Debug, Clone)]
pub struct NewBsdfFile {
    pub bytes: Vec<u8>,
    pub sha256: String,
    pub qa: serde_json::Value,
    pub errors: serde_json::Value,
    pub qa_passed: bool,
    pub run_ms: i64,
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct CertificateRecord {
    pub id: i64,
    pub file_id: i64,
    pub file_sha256: String,
    #[cfg_attr(feature = "openapi", schema(value_type = Object))]
    pub body: serde_json::Value,
    pub signature_hex: String,
    pub key_id: String,
    pub certified_by: String,
    pub created_ms: i64,
}

const JOB_COLUMNS: &str = "id, kind, model_id, request_key, request_json, state, reason, attempts, \
     max_attempts, fence, lease_owner, lease_expires_ms, heartbeat_ms, created_ms, updated_ms, finished_ms";
const MODEL_COLUMNS: &str = "id, sample_id, scan_ids_json, symmetry, state, reason, gmod_sha256, \
     fit_report_json, metadata_json, points, fit_ms, created_ms, updated_ms";
const FILE_COLUMNS: &str = "id, model_id, request_key, request_json, job_id, fence, sha256, \
     CAST(LENGTH(bytes) AS BIGINT) AS size_bytes, qa_json, errors_json, qa_passed, run_ms, created_ms";
const CERT_COLUMNS: &str =
    "id, file_id, file_sha256, body_json, signature_hex, key_id, certified_by, created_ms";

fn json(r: &AnyRow, col: &str) -> StoreResult<serde_json::Value> {
    let text: String = get(r, col)?;
    serde_json::from_str(&text).map_err(|_| StoreError::Corrupt(text))
}

fn json_opt(r: &AnyRow, col: &str) -> StoreResult<Option<serde_json::Value>> {
    match get::<Option<String>>(r, col)? {
        None => Ok(None),
        Some(t) => Ok(Some(
            serde_json::from_str(&t).map_err(|_| StoreError::Corrupt(t))?,
        )),
    }
}

fn job_from_row(r: &AnyRow) -> StoreResult<JobRecord> {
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

fn model_from_row(r: &AnyRow) -> StoreResult<ModelRecord> {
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

fn file_from_row(r: &AnyRow) -> StoreResult<BsdfFileRecord> {
    Ok(BsdfFileRecord {
        id: get(r, "id")?,
        model_id: get(r, "model_id")?,
        request_key: get(r, "request_key")?,
        request: json(r, "request_json")?,
        job_id: get(r, "job_id")?,
        fence: get(r, "fence")?,
        sha256: get(r, "sha256")?,
        size_bytes: get(r, "size_bytes")?,
        qa: json(r, "qa_json")?,
        errors: json(r, "errors_json")?,
        qa_passed: get::<i64>(r, "qa_passed")? != 0,
        run_ms: get(r, "run_ms")?,
        created_ms: get(r, "created_ms")?,
    })
}

fn cert_from_row(r: &AnyRow) -> StoreResult<CertificateRecord> {
    Ok(CertificateRecord {
        id: get(r, "id")?,
        file_id: get(r, "file_id")?,
        file_sha256: get(r, "file_sha256")?,
        body: json(r, "body_json")?,
        signature_hex: get(r, "signature_hex")?,
        key_id: get(r, "key_id")?,
        certified_by: get(r, "certified_by")?,
        created_ms: get(r, "created_ms")?,
    })
}

/// Attempts a job gets before a lease that keeps running out fails it.
pub const MAX_ATTEMPTS: i64 = 5;

type Tx = sqlx::Transaction<'static, sqlx::Any>;

/// Takes the job's row for the holder of `fence`: the job's completion and the writes that go
/// with it happen only if this succeeds, in the same transaction.
async fn finish_fenced(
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
    // ---- models -----------------------------------------------------------------------------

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
             VALUES ($1, $2, $3, 'fitting', $4, $4) RETURNING {MODEL_COLUMNS}"
        );
        let model = model_from_row(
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
             VALUES ('fit', $1, 'fit', $2, 'queued', $3, $4, $4) RETURNING {JOB_COLUMNS}"
        );
        let job = job_from_row(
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
             RETURNING {MODEL_COLUMNS}"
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
        model_from_row(&row)
    }

    pub async fn get_model(&self, id: i64) -> StoreResult<Option<ModelRecord>> {
        let sql = format!("SELECT {MODEL_COLUMNS} FROM models WHERE id = $1");
        sqlx::query(&sql)
            .bind(id)
            .fetch_optional(&self.reader)
            .await?
            .map(|r| model_from_row(&r))
            .transpose()
    }

    pub async fn list_models(&self) -> StoreResult<Vec<ModelRecord>> {
        let sql = format!("SELECT {MODEL_COLUMNS} FROM models ORDER BY id");
        sqlx::query(&sql)
            .fetch_all(&self.reader)
            .await?
            .iter()
            .map(model_from_row)
            .collect()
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

    // ---- jobs -------------------------------------------------------------------------------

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
            "SELECT {JOB_COLUMNS} FROM jobs WHERE kind = 'generate' AND model_id = $1 AND request_key = $2"
        );
        let job = job_from_row(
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
        let sql = format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = $1");
        sqlx::query(&sql)
            .bind(id)
            .fetch_optional(&self.reader)
            .await?
            .map(|r| job_from_row(&r))
            .transpose()
    }

    /// Jobs, newest first; `state` filters.
    pub async fn list_jobs(&self, state: Option<&str>, limit: i64) -> StoreResult<Vec<JobRecord>> {
        let rows = match state {
            Some(st) => {
                let sql = format!(
                    "SELECT {JOB_COLUMNS} FROM jobs WHERE state = $1 ORDER BY id DESC LIMIT $2"
                );
                sqlx::query(&sql)
                    .bind(st)
                    .bind(limit)
                    .fetch_all(&self.reader)
                    .await?
            }
            None => {
                let sql = format!("SELECT {JOB_COLUMNS} FROM jobs ORDER BY id DESC LIMIT $1");
                sqlx::query(&sql)
                    .bind(limit)
                    .fetch_all(&self.reader)
                    .await?
            }
        };
        rows.iter().map(job_from_row).collect()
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
             WHERE id = ({pick}) AND {claimable} RETURNING {JOB_COLUMNS}"
        );
        let row = sqlx::query(&sql)
            .bind(owner)
            .bind(lease_ms)
            .bind(now)
            .fetch_optional(&mut *tx)
            .await?;
        tx.commit().await?;
        row.map(|r| job_from_row(&r)).transpose()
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

    // ---- generated files --------------------------------------------------------------------

    pub async fn bsdf_file(
        &self,
        model_id: i64,
        request_key: &str,
    ) -> StoreResult<Option<BsdfFileRecord>> {
        let sql = format!(
            "SELECT {FILE_COLUMNS} FROM bsdf_files WHERE model_id = $1 AND request_key = $2"
        );
        sqlx::query(&sql)
            .bind(model_id)
            .bind(request_key)
            .fetch_optional(&self.reader)
            .await?
            .map(|r| file_from_row(&r))
            .transpose()
    }

    pub async fn bsdf_file_by_id(&self, id: i64) -> StoreResult<Option<BsdfFileRecord>> {
        let sql = format!("SELECT {FILE_COLUMNS} FROM bsdf_files WHERE id = $1");
        sqlx::query(&sql)
            .bind(id)
            .fetch_optional(&self.reader)
            .await?
            .map(|r| file_from_row(&r))
            .transpose()
    }

    /// Every file generated for a model (several, one per request, once).
    pub async fn bsdf_files_of(&self, model_id: i64) -> StoreResult<Vec<BsdfFileRecord>> {
        let sql = format!("SELECT {FILE_COLUMNS} FROM bsdf_files WHERE model_id = $1 ORDER BY id");
        sqlx::query(&sql)
            .bind(model_id)
            .fetch_all(&self.reader)
            .await?
            .iter()
            .map(file_from_row)
            .collect()
    }

    /// How many files exist for (model, request): 0 or 1, by the unique key.
    pub async fn count_bsdf_files(&self, model_id: i64) -> StoreResult<i64> {
        let row = sqlx::query("SELECT COUNT(*) AS n FROM bsdf_files WHERE model_id = $1")
            .bind(model_id)
            .fetch_one(&self.reader)
            .await?;
        get(&row, "n")
    }

    pub async fn bsdf_file_bytes(&self, id: i64) -> StoreResult<Option<Vec<u8>>> {
        let row = sqlx::query("SELECT bytes FROM bsdf_files WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.reader)
            .await?;
        row.map(|r| get::<Vec<u8>>(&r, "bytes")).transpose()
    }

    // ---- certificates -----------------------------------------------------------------------

    /// Keeps a certificate; a file is certified once (a second certificate is refused).
    pub async fn put_certificate(
        &self,
        file_id: i64,
        file_sha256: &str,
        body: &serde_json::Value,
        signature_hex: &str,
        key_id: &str,
        certified_by: &str,
    ) -> StoreResult<Option<CertificateRecord>> {
        let mut tx = self.write().await?;
        let sql = format!(
            "INSERT INTO certificates (file_id, file_sha256, body_json, signature_hex, key_id, certified_by, created_ms) \
             VALUES ($1, $2, $3, $4, $5, $6, $7) ON CONFLICT (file_id) DO NOTHING RETURNING {CERT_COLUMNS}"
        );
        let row = sqlx::query(&sql)
            .bind(file_id)
            .bind(file_sha256)
            .bind(body.to_string())
            .bind(signature_hex)
            .bind(key_id)
            .bind(certified_by)
            .bind(now_ms())
            .fetch_optional(&mut *tx)
            .await?;
        tx.commit().await?;
        row.map(|r| cert_from_row(&r)).transpose()
    }

    pub async fn certificate_of(&self, file_id: i64) -> StoreResult<Option<CertificateRecord>> {
        let sql = format!("SELECT {CERT_COLUMNS} FROM certificates WHERE file_id = $1");
        sqlx::query(&sql)
            .bind(file_id)
            .fetch_optional(&self.reader)
            .await?
            .map(|r| cert_from_row(&r))
            .transpose()
    }

    pub async fn list_certificates(&self) -> StoreResult<Vec<CertificateRecord>> {
        let sql = format!("SELECT {CERT_COLUMNS} FROM certificates ORDER BY id");
        sqlx::query(&sql)
            .fetch_all(&self.reader)
            .await?
            .iter()
            .map(cert_from_row)
            .collect()
    }
}
