//! Generated BSDF files (unique per model and canonical request, immutable) and the
//! certificates signed for them.

use super::record::{Page, Record, get, json};
use super::{Store, StoreResult, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::any::AnyRow;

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

impl Record for BsdfFileRecord {
    const WHAT: &'static str = "file";
    const TABLE: &'static str = "bsdf_files";
    const COLUMNS: &'static str = "id, model_id, request_key, request_json, job_id, fence, sha256, \
     CAST(LENGTH(bytes) AS BIGINT) AS size_bytes, qa_json, errors_json, qa_passed, run_ms, created_ms";

    fn from_row(r: &AnyRow) -> StoreResult<BsdfFileRecord> {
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
}

impl Record for CertificateRecord {
    const WHAT: &'static str = "certificate";
    const TABLE: &'static str = "certificates";
    const COLUMNS: &'static str =
        "id, file_id, file_sha256, body_json, signature_hex, key_id, certified_by, created_ms";

    fn from_row(r: &AnyRow) -> StoreResult<CertificateRecord> {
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
}

impl Store {
    pub async fn bsdf_file(
        &self,
        model_id: i64,
        request_key: &str,
    ) -> StoreResult<Option<BsdfFileRecord>> {
        self.find_one(
            "model_id = $1 AND request_key = $2",
            &[model_id.into(), request_key.into()],
        )
        .await
    }

    pub async fn bsdf_file_by_id(&self, id: i64) -> StoreResult<Option<BsdfFileRecord>> {
        self.get_record(id).await
    }

    /// Every file generated for a model (several, one per request, once).
    pub async fn bsdf_files_of(&self, model_id: i64) -> StoreResult<Vec<BsdfFileRecord>> {
        self.find_all("model_id = $1 ORDER BY id", &[model_id.into()])
            .await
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
             VALUES ($1, $2, $3, $4, $5, $6, $7) ON CONFLICT (file_id) DO NOTHING RETURNING {}",
            CertificateRecord::COLUMNS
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
        row.map(|r| CertificateRecord::from_row(&r)).transpose()
    }

    /// The ids of a model's files that carry a certificate: one query for a model's view.
    pub async fn certified_files_of(&self, model_id: i64) -> StoreResult<Vec<i64>> {
        let rows = sqlx::query(
            "SELECT c.file_id AS file_id FROM certificates c \
             JOIN bsdf_files f ON f.id = c.file_id WHERE f.model_id = $1 ORDER BY c.file_id",
        )
        .bind(model_id)
        .fetch_all(&self.reader)
        .await?;
        rows.iter().map(|r| get(r, "file_id")).collect()
    }

    pub async fn certificate_of(&self, file_id: i64) -> StoreResult<Option<CertificateRecord>> {
        self.find_one("file_id = $1", &[file_id.into()]).await
    }

    pub async fn list_certificates(&self, page: Page) -> StoreResult<Vec<CertificateRecord>> {
        self.list_records(None, page).await
    }
}
