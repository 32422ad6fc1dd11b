//! Samples: the material under test, with the metadata a BSDF file needs about it.

use super::idempotency::{IdempotencyRecord, IdempotencyWrite};
use super::record::{Numbered, Page, Record, commit_create, get};
use super::{Store, StoreResult, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::any::AnyRow;

/// The metadata a BSDF XML file needs about its material.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct NewSample {
    pub name: String,
    pub manufacturer: String,
    pub product: String,
    pub thickness_mm: f64,
    /// Fraction of the area that is open (0..=1).
    pub openness: f64,
    /// WINDOW's device type, e.g. "Venetian blind", "Woven shade", "Other".
    pub device_type: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Sample {
    pub id: i64,
    #[serde(flatten)]
    pub sample: NewSample,
    pub created_ms: i64,
}

impl Record for Sample {
    const WHAT: &'static str = "sample";
    const TABLE: &'static str = "samples";
    const COLUMNS: &'static str =
        "id, name, manufacturer, product, thickness_mm, openness, device_type, created_ms";

    fn from_row(r: &AnyRow) -> StoreResult<Sample> {
        Ok(Sample {
            id: get(r, "id")?,
            sample: NewSample {
                name: get(r, "name")?,
                manufacturer: get(r, "manufacturer")?,
                product: get(r, "product")?,
                thickness_mm: get(r, "thickness_mm")?,
                openness: get(r, "openness")?,
                device_type: get(r, "device_type")?,
            },
            created_ms: get(r, "created_ms")?,
        })
    }
}

impl Numbered for Sample {
    fn id(&self) -> i64 {
        self.id
    }
}

impl Store {
    /// Creates a sample; with an Idempotency-Key already used, returns `Ok(Err(record))` with
    /// what it got the first time, and writes nothing.
    #[tracing::instrument(skip_all)]
    pub async fn create_sample(
        &self,
        s: &NewSample,
        idempotency: Option<&IdempotencyWrite>,
    ) -> StoreResult<Result<Sample, IdempotencyRecord>> {
        let mut tx = match self.begin_create(idempotency).await? {
            Ok(tx) => tx,
            Err(found) => return Ok(Err(found)),
        };
        let sql = format!(
            "INSERT INTO samples (name, manufacturer, product, thickness_mm, openness, device_type, created_ms) \
             VALUES ($1, $2, $3, $4, $5, $6, $7) RETURNING {}",
            Sample::COLUMNS
        );
        let row = sqlx::query(&sql)
            .bind(&s.name)
            .bind(&s.manufacturer)
            .bind(&s.product)
            .bind(s.thickness_mm)
            .bind(s.openness)
            .bind(&s.device_type)
            .bind(now_ms())
            .fetch_one(&mut *tx)
            .await?;
        let record = Sample::from_row(&row)?;
        commit_create(tx, idempotency, &record).await?;
        Ok(Ok(record))
    }

    pub async fn get_sample(&self, id: i64) -> StoreResult<Option<Sample>> {
        self.get_record(id).await
    }

    pub async fn list_samples(&self, page: Page) -> StoreResult<Vec<Sample>> {
        self.list_records(None, page).await
    }
}
