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
    /// WINDOW's device type, one of the LBNL schema's: "Woven shade", "Venetian blind
    /// horizontal", "Other", ...
    pub device_type: String,
    /// The fields a WINDOW file needs for WINDOW's thermal and air-flow results: the
    /// material's thermal conductivity in W/(m K), the hemispherical emissivities of WINDOW's
    /// front (exterior) and back (interior) sides, the infrared transmittance, and the open
    /// fraction air passes (the openness when absent).
    #[serde(default)]
    pub conductivity_w_per_mk: Option<f64>,
    #[serde(default)]
    pub emissivity_front: Option<f64>,
    #[serde(default)]
    pub emissivity_back: Option<f64>,
    #[serde(default)]
    pub tir: Option<f64>,
    #[serde(default)]
    pub permeability_factor: Option<f64>,
    /// The lab states the sample is the same on both sides (its mirror image through its
    /// mid-plane): a WINDOW file may then take a side's reflection that was not measured as
    /// equal to the other's, and says so.
    #[serde(default)]
    pub same_both_sides: bool,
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
    const COLUMNS: &'static str = "id, name, manufacturer, product, thickness_mm, openness, device_type, \
         conductivity_w_per_mk, emissivity_front, emissivity_back, tir, permeability_factor, \
         same_both_sides, created_ms";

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
                conductivity_w_per_mk: get(r, "conductivity_w_per_mk")?,
                emissivity_front: get(r, "emissivity_front")?,
                emissivity_back: get(r, "emissivity_back")?,
                tir: get(r, "tir")?,
                permeability_factor: get(r, "permeability_factor")?,
                same_both_sides: get::<i64>(r, "same_both_sides")? != 0,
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
            "INSERT INTO samples (name, manufacturer, product, thickness_mm, openness, device_type, \
             conductivity_w_per_mk, emissivity_front, emissivity_back, tir, permeability_factor, \
             same_both_sides, created_ms) \
             VALUES ($1, $2, $3, $4, $5, $6, CAST($7 AS DOUBLE PRECISION), \
             CAST($8 AS DOUBLE PRECISION), CAST($9 AS DOUBLE PRECISION), \
             CAST($10 AS DOUBLE PRECISION), CAST($11 AS DOUBLE PRECISION), $12, $13) RETURNING {}",
            Sample::COLUMNS
        );
        let row = sqlx::query(&sql)
            .bind(&s.name)
            .bind(&s.manufacturer)
            .bind(&s.product)
            .bind(s.thickness_mm)
            .bind(s.openness)
            .bind(&s.device_type)
            .bind(real_as_text(s.conductivity_w_per_mk))
            .bind(real_as_text(s.emissivity_front))
            .bind(real_as_text(s.emissivity_back))
            .bind(real_as_text(s.tir))
            .bind(real_as_text(s.permeability_factor))
            .bind(i64::from(s.same_both_sides))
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

/// An optional real bound as text, cast back by the query. sqlx's Any driver (0.8) sends a null
/// `f64` to PostgreSQL as a null `float4`; the statement it prepares for that call is cached per
/// connection with a `float4` parameter, and a later value (8 bytes) on the same connection is
/// refused ("incorrect binary data format"). Text is text whether null or not. `{:e}` is the
/// shortest form that reads back as the same number (subnormals included).
fn real_as_text(v: Option<f64>) -> Option<String> {
    v.map(|x| format!("{x:e}"))
}
