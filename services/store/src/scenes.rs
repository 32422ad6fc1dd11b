//! Scene profiles as resources: the TOML a lab wrote (or its JSON, kept as TOML), under a
//! name, with its SHA-256. A file request names a scene by id; the worker reads the profile
//! from here, and the certificate quotes it.

use super::idempotency::{IdempotencyRecord, IdempotencyWrite};
use super::record::{Numbered, Page, Record, commit_create, get};
use super::{Store, StoreResult, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::any::AnyRow;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SceneRecord {
    pub id: i64,
    pub name: String,
    /// The profile as gonio's scene TOML (`gonio_core::scene`).
    pub profile_toml: String,
    pub sha256: String,
    pub created_ms: i64,
}

impl Record for SceneRecord {
    const WHAT: &'static str = "scene";
    const TABLE: &'static str = "scenes";
    const COLUMNS: &'static str = "id, name, profile_toml, sha256, created_ms";

    fn from_row(r: &AnyRow) -> StoreResult<SceneRecord> {
        Ok(SceneRecord {
            id: get(r, "id")?,
            name: get(r, "name")?,
            profile_toml: get(r, "profile_toml")?,
            sha256: get(r, "sha256")?,
            created_ms: get(r, "created_ms")?,
        })
    }
}

impl Numbered for SceneRecord {
    fn id(&self) -> i64 {
        self.id
    }
}

impl Store {
    /// Stores a scene profile (already parsed and checked by the caller); an Idempotency-Key
    /// works as for [`Store::create_sample`].
    pub async fn create_scene(
        &self,
        name: &str,
        profile_toml: &str,
        idempotency: Option<&IdempotencyWrite>,
    ) -> StoreResult<Result<SceneRecord, IdempotencyRecord>> {
        let mut tx = match self.begin_create(idempotency).await? {
            Ok(tx) => tx,
            Err(found) => return Ok(Err(found)),
        };
        let sql = format!(
            "INSERT INTO scenes (name, profile_toml, sha256, created_ms) VALUES ($1, $2, $3, $4) \
             RETURNING {}",
            SceneRecord::COLUMNS
        );
        let row = sqlx::query(&sql)
            .bind(name)
            .bind(profile_toml)
            .bind(super::sha256_hex(profile_toml.as_bytes()))
            .bind(now_ms())
            .fetch_one(&mut *tx)
            .await?;
        let record = SceneRecord::from_row(&row)?;
        commit_create(tx, idempotency, &record).await?;
        Ok(Ok(record))
    }

    pub async fn get_scene(&self, id: i64) -> StoreResult<Option<SceneRecord>> {
        self.get_record(id).await
    }

    pub async fn list_scenes(&self, page: Page) -> StoreResult<Vec<SceneRecord>> {
        self.list_records(None, page).await
    }
}
