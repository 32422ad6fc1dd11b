//! Artifacts: immutable bytes addressed by their SHA-256 (exports of finished scans).

use super::chunks;
use super::record::get;
use super::{Store, StoreResult, now_ms};

#[derive(Debug, Clone, PartialEq)]
pub struct Artifact {
    pub sha256: String,
    pub media_type: String,
    pub source: String,
    pub bytes: Vec<u8>,
}

impl Store {
    /// Stores bytes under their SHA-256 (once: the same bytes are the same artifact).
    pub async fn put_artifact(
        &self,
        media_type: &str,
        source: &str,
        bytes: &[u8],
    ) -> StoreResult<String> {
        let sha = chunks::sha256_hex(bytes);
        let mut tx = self.write().await?;
        sqlx::query(
            "INSERT INTO artifacts (sha256, media_type, source, bytes, created_ms) VALUES ($1, $2, $3, $4, $5) \
             ON CONFLICT (sha256) DO NOTHING",
        )
        .bind(&sha)
        .bind(media_type)
        .bind(source)
        .bind(bytes.to_vec())
        .bind(now_ms())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(sha)
    }

    pub async fn get_artifact(&self, sha256: &str) -> StoreResult<Option<Artifact>> {
        let row = sqlx::query(
            "SELECT sha256, media_type, source, bytes FROM artifacts WHERE sha256 = $1",
        )
        .bind(sha256)
        .fetch_optional(&self.reader)
        .await?;
        row.map(|r| {
            Ok(Artifact {
                sha256: get(&r, "sha256")?,
                media_type: get(&r, "media_type")?,
                source: get(&r, "source")?,
                bytes: get(&r, "bytes")?,
            })
        })
        .transpose()
    }
}
