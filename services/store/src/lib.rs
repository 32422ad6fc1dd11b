//! gonio-store: everything the scan service keeps, in SQLite (the default, one file, WAL) or
//! PostgreSQL (labs with several instruments and hosts), with one schema and the same SQL text:
//! samples, instruments, scan plans, scans with their runs, events and checksummed point chunks,
//! bearer tokens, idempotency keys, artifacts, models, fit and generate jobs with leases and
//! fencing tokens, generated BSDF files and their certificates. It knows nothing of HTTP: the
//! service maps its records and errors onto the API (with the `openapi` feature the records
//! carry their schemas).
//!
//! The queries use only the types both dialects share (BIGINT, DOUBLE, TEXT, BLOB/BYTEA) through
//! sqlx's `Any` driver, so one implementation serves both; where the dialects differ (the claim
//! statement, the write lock), [`Dialect`] says which is used. `$n` placeholders work in both.
//! The migrations are the workspace's `migrations/sqlite` and `migrations/postgres`.
//!
//! SQLite keeps a single writer: every write goes through a one-connection pool whose
//! transactions open with `BEGIN IMMEDIATE`, readers use their own pool, and WAL lets them read
//! while it writes. PostgreSQL uses one pool and claims queued scans with `FOR UPDATE SKIP LOCKED`.

mod artifacts;
pub mod chunks;
mod events;
mod files;
mod idempotency;
mod instruments;
mod jobs;
mod models;
mod plans;
mod record;
mod row;
mod runs;
mod samples;
mod scans;
mod scenes;
#[cfg(feature = "testing")]
pub mod testing;
mod tokens;

pub use artifacts::Artifact;
pub use chunks::{
    BsdfPoint, ChunkError, ChunkPoints, IncidentGroup, MeterReading, incident_groups, sha256_hex,
};
pub use events::EventRecord;
pub use files::{BsdfFileRecord, CertificateRecord, NewBsdfFile};
pub use idempotency::{IdempotencyRecord, IdempotencyWrite};
pub use instruments::InstrumentRecord;
pub use jobs::{JobRecord, MAX_ATTEMPTS};
pub use models::{FittedModel, ModelRecord};
pub use plans::PlanRecord;
pub use record::Page;
pub use runs::{Claim, RunRecord, StoredChunk};
pub use samples::{NewSample, Sample};
pub use scans::{Control, NewScan, ScanRecord, ScanState};
pub use scenes::SceneRecord;
pub use tokens::{LAST_USED_RESOLUTION_MS, TokenRecord};

use sqlx::any::AnyPoolOptions;
use sqlx::{AnyPool, Executor};
use std::sync::Once;
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database: {0}")]
    Database(#[from] sqlx::Error),
    #[error("migrations: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("unsupported database URL {0:?}: use sqlite://... or postgres://...")]
    UnsupportedUrl(String),
    #[error("{what} {id} does not exist")]
    NotFound { what: &'static str, id: String },
    #[error("scan {scan} is {state}: {action} is not possible")]
    Conflict {
        scan: i64,
        state: String,
        action: &'static str,
    },
    /// A run that no longer owns its scan tried to write (it was stopped, or recovered).
    #[error("run {run} no longer owns scan {scan}")]
    Fenced { scan: i64, run: i64 },
    /// A worker that no longer holds its job (lease lost, job claimed again) tried to write.
    #[error("job {job}: fencing token {fence} no longer holds it")]
    JobFenced { job: i64, fence: i64 },
    #[error("chunk {seq} of scan {scan}: {source}")]
    Chunk {
        scan: i64,
        seq: i64,
        #[source]
        source: ChunkError,
    },
    #[error("stored value {0:?} is not understood")]
    Corrupt(String),
}

pub type StoreResult<T> = Result<T, StoreError>;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    Sqlite,
    Postgres,
}

/// How to open the store.
#[derive(Debug, Clone)]
pub struct StoreOptions {
    pub max_readers: u32,
    pub busy_timeout: Duration,
}

impl Default for StoreOptions {
    fn default() -> Self {
        StoreOptions {
            max_readers: 8,
            busy_timeout: Duration::from_secs(15),
        }
    }
}

#[derive(Debug, Clone)]
pub struct Store {
    dialect: Dialect,
    reader: AnyPool,
    writer: AnyPool,
}

static MIGRATE_SQLITE: sqlx::migrate::Migrator = sqlx::migrate!("../../migrations/sqlite");
static MIGRATE_POSTGRES: sqlx::migrate::Migrator = sqlx::migrate!("../../migrations/postgres");

/// A time in ms since the epoch as UTC, `YYYY-MM-DD HH:MM:SS` (proleptic Gregorian; H. Hinnant's
/// days-to-civil algorithm).
pub fn utc_text(ms: i64) -> String {
    let secs = ms.div_euclid(1000);
    let (days, rest) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02}",
        rest / 3600,
        rest / 60 % 60,
        rest % 60
    )
}

pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

impl Store {
    /// Opens (creating an SQLite file if needed) and applies the migrations.
    #[tracing::instrument(skip_all)]
    pub async fn connect(url: &str, options: &StoreOptions) -> StoreResult<Store> {
        static DRIVERS: Once = Once::new();
        DRIVERS.call_once(sqlx::any::install_default_drivers);
        let store = if url.starts_with("sqlite:") {
            let url = if url.contains('?') {
                url.to_string()
            } else {
                format!("{url}?mode=rwc")
            };
            let busy_ms = options.busy_timeout.as_millis();
            let pragmas = format!(
                "PRAGMA busy_timeout = {busy_ms}; PRAGMA foreign_keys = ON; PRAGMA synchronous = NORMAL;"
            );
            let writer = {
                let pragmas = pragmas.clone();
                AnyPoolOptions::new()
                    .max_connections(1)
                    .after_connect(move |conn, _| {
                        let pragmas = pragmas.clone();
                        Box::pin(async move {
                            conn.execute("PRAGMA journal_mode = WAL;").await?;
                            conn.execute(pragmas.as_str()).await?;
                            Ok(())
                        })
                    })
                    .connect(&url)
                    .await?
            };
            let reader = AnyPoolOptions::new()
                .max_connections(options.max_readers.max(1))
                .after_connect(move |conn, _| {
                    let pragmas = pragmas.clone();
                    Box::pin(async move {
                        conn.execute(pragmas.as_str()).await?;
                        Ok(())
                    })
                })
                .connect(&url)
                .await?;
            MIGRATE_SQLITE.run(&writer).await?;
            Store {
                dialect: Dialect::Sqlite,
                reader,
                writer,
            }
        } else if url.starts_with("postgres:") || url.starts_with("postgresql:") {
            let pool = AnyPoolOptions::new()
                .max_connections(options.max_readers.max(2) + 2)
                .connect(url)
                .await?;
            MIGRATE_POSTGRES.run(&pool).await?;
            Store {
                dialect: Dialect::Postgres,
                reader: pool.clone(),
                writer: pool,
            }
        } else {
            return Err(StoreError::UnsupportedUrl(url.to_string()));
        };
        Ok(store)
    }

    pub fn dialect(&self) -> Dialect {
        self.dialect
    }

    pub async fn close(&self) {
        self.writer.close().await;
        self.reader.close().await;
    }

    /// A write transaction; on SQLite it takes the write lock up front.
    pub(crate) async fn write(&self) -> StoreResult<sqlx::Transaction<'static, sqlx::Any>> {
        Ok(match self.dialect {
            Dialect::Sqlite => self.writer.begin_with("BEGIN IMMEDIATE").await?,
            Dialect::Postgres => self.writer.begin().await?,
        })
    }
}
