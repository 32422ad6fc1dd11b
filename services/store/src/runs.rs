//! Runs of a scan: the claim that starts one (fenced: one run owns a scan at a time), the
//! checksummed chunks it commits with their checkpoint, how it ends, and the recovery of runs a
//! stopped service left behind.

use super::chunks::{self, ChunkPoints};
use super::events::push_event;
use super::record::{Record, get, select};
use super::scans::{ScanRecord, ScanState, scan_in, state_event};
use super::{Dialect, Store, StoreError, StoreResult, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::Row;
use sqlx::any::AnyRow;

/// A claimed scan and the run that now owns it.
#[derive(Debug, Clone)]
pub struct Claim {
    pub scan: ScanRecord,
    pub run_id: i64,
    pub attempt: i64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RunRecord {
    pub id: i64,
    pub scan_id: i64,
    pub attempt: i64,
    pub from_chunk: i64,
    /// completed, stopped, aborted, failed, paused or interrupted; none while running.
    pub exit_status: Option<String>,
    pub reason: Option<String>,
    pub started_ms: i64,
    pub ended_ms: Option<i64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct StoredChunk {
    pub seq: i64,
    pub run_id: i64,
    pub first_point: i64,
    pub points: ChunkPoints,
}

impl Record for RunRecord {
    const WHAT: &'static str = "run";
    const TABLE: &'static str = "runs";
    const COLUMNS: &'static str =
        "id, scan_id, attempt, from_chunk, exit_status, reason, started_ms, ended_ms";

    fn from_row(r: &AnyRow) -> StoreResult<RunRecord> {
        Ok(RunRecord {
            id: get(r, "id")?,
            scan_id: get(r, "scan_id")?,
            attempt: get(r, "attempt")?,
            from_chunk: get(r, "from_chunk")?,
            exit_status: get(r, "exit_status")?,
            reason: get(r, "reason")?,
            started_ms: get(r, "started_ms")?,
            ended_ms: get(r, "ended_ms")?,
        })
    }
}

impl Store {
    /// Claims the next queued scan of `instrument` for a new run, if the instrument runs nothing.
    #[tracing::instrument(skip(self))]
    pub async fn claim_next(&self, instrument: &str) -> StoreResult<Option<Claim>> {
        // The scheduler asks often; a read answers "nothing queued" without taking the write lock.
        let queued = sqlx::query(
            "SELECT id FROM scans WHERE instrument_id = $1 AND state = 'queued' LIMIT 1",
        )
        .bind(instrument)
        .fetch_optional(&self.reader)
        .await?;
        if queued.is_none() {
            return Ok(None);
        }
        let mut tx = self.write().await?;
        let busy = sqlx::query(
            "SELECT id FROM scans WHERE instrument_id = $1 AND state = 'running' LIMIT 1",
        )
        .bind(instrument)
        .fetch_optional(&mut *tx)
        .await?;
        if busy.is_some() {
            return Ok(None);
        }
        let pick = match self.dialect {
            Dialect::Sqlite => {
                "SELECT id FROM scans WHERE instrument_id = $1 AND state = 'queued' \
                 ORDER BY queue_rank, id LIMIT 1"
            }
            Dialect::Postgres => {
                "SELECT id FROM scans WHERE instrument_id = $1 AND state = 'queued' \
                 ORDER BY queue_rank, id LIMIT 1 FOR UPDATE SKIP LOCKED"
            }
        };
        let Some(row) = sqlx::query(pick)
            .bind(instrument)
            .fetch_optional(&mut *tx)
            .await?
        else {
            return Ok(None);
        };
        let id: i64 = row.try_get("id")?;
        let attempt: i64 = sqlx::query("SELECT COUNT(*) + 1 AS n FROM runs WHERE scan_id = $1")
            .bind(id)
            .fetch_one(&mut *tx)
            .await?
            .try_get("n")?;
        let scan = scan_in(&mut tx, id).await?;
        let now = now_ms();
        let run_id: i64 = sqlx::query(
            "INSERT INTO runs (scan_id, attempt, from_chunk, started_ms) VALUES ($1, $2, $3, $4) RETURNING id",
        )
        .bind(id)
        .bind(attempt)
        .bind(scan.chunks_done)
        .bind(now)
        .fetch_one(&mut *tx)
        .await?
        .try_get("id")?;
        sqlx::query(
            "UPDATE scans SET state = 'running', reason = NULL, current_run = $2, updated_ms = $3, \
             started_ms = COALESCE(started_ms, $3) WHERE id = $1 AND state = 'queued'",
        )
        .bind(id)
        .bind(run_id)
        .bind(now)
        .execute(&mut *tx)
        .await?;
        let scan = scan_in(&mut tx, id).await?;
        let mut payload = state_event(&scan);
        payload["run_id"] = run_id.into();
        payload["attempt"] = attempt.into();
        push_event(&mut tx, id, "state", &payload).await?;
        tx.commit().await?;
        Ok(Some(Claim {
            scan,
            run_id,
            attempt,
        }))
    }

    /// Commits one chunk and moves the checkpoint past it, in one transaction, fenced: only the
    /// run that owns the scan, and only the next chunk in sequence, is written. `remaining`, the
    /// points still to come where the run knows better than the plan did (a BSDF scan adds its
    /// peaks' patches and steered batches, and reads nothing where the detector cannot reach),
    /// makes the scan's total its points done and those. Returns the scan after the write,
    /// whose `control` tells the actor what was requested meanwhile.
    #[tracing::instrument(skip(self, points, checkpoint), fields(points = points.len()))]
    #[allow(clippy::too_many_arguments)]
    pub async fn append_chunk(
        &self,
        scan: i64,
        run: i64,
        seq: i64,
        first_point: i64,
        points: &ChunkPoints,
        checkpoint: Option<&serde_json::Value>,
        remaining: Option<i64>,
    ) -> StoreResult<ScanRecord> {
        let (blob, sha) = chunks::encode(points);
        let n = points.len() as i64;
        let mut tx = self.write().await?;
        let moved = sqlx::query(
            "UPDATE scans SET points_done = points_done + $4, chunks_done = chunks_done + 1, \
             updated_ms = $5, checkpoint_json = $6, \
             points_total = COALESCE(points_done + $4 + $7, points_total) \
             WHERE id = $1 AND current_run = $2 AND state = 'running' AND chunks_done = $3",
        )
        .bind(scan)
        .bind(run)
        .bind(seq)
        .bind(n)
        .bind(now_ms())
        .bind(checkpoint.map(|c| c.to_string()))
        .bind(remaining)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if moved != 1 {
            return Err(StoreError::Fenced { scan, run });
        }
        sqlx::query(
            "INSERT INTO scan_chunks (scan_id, chunk_seq, run_id, first_point, point_count, codec, sha256, data) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8)",
        )
        .bind(scan)
        .bind(seq)
        .bind(run)
        .bind(first_point)
        .bind(n)
        .bind(points.codec())
        .bind(&sha)
        .bind(blob)
        .execute(&mut *tx)
        .await?;
        let record = scan_in(&mut tx, scan).await?;
        push_event(
            &mut tx,
            scan,
            "progress",
            &serde_json::json!({
                "chunk": seq,
                "points_done": record.points_done,
                "points_total": record.points_total,
                "sha256": sha,
            }),
        )
        .await?;
        tx.commit().await?;
        Ok(record)
    }

    /// Ends the run that owns a scan: the scan goes to `state` (paused, or a final state) with
    /// its reason. Fenced like `append_chunk`.
    #[tracing::instrument(skip(self))]
    pub async fn finish_run(
        &self,
        scan: i64,
        run: i64,
        state: ScanState,
        reason: Option<&str>,
    ) -> StoreResult<ScanRecord> {
        let mut tx = self.write().await?;
        let now = now_ms();
        let finished = state.is_final().then_some(now);
        let moved = sqlx::query(
            "UPDATE scans SET state = $3, reason = $4, control = NULL, current_run = NULL, \
             updated_ms = $5, finished_ms = $6 WHERE id = $1 AND current_run = $2 AND state = 'running'",
        )
        .bind(scan)
        .bind(run)
        .bind(state.as_str())
        .bind(reason)
        .bind(now)
        .bind(finished)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        if moved != 1 {
            return Err(StoreError::Fenced { scan, run });
        }
        sqlx::query("UPDATE runs SET exit_status = $2, reason = $3, ended_ms = $4 WHERE id = $1")
            .bind(run)
            .bind(state.as_str())
            .bind(reason)
            .bind(now)
            .execute(&mut *tx)
            .await?;
        let record = scan_in(&mut tx, scan).await?;
        push_event(&mut tx, scan, "state", &state_event(&record)).await?;
        tx.commit().await?;
        Ok(record)
    }

    /// At start: every scan found running on one of `instruments` (this host's) lost its
    /// process. Its run ends as `interrupted`, and the scan goes back to the front of its
    /// instrument's queue, to resume from its last committed checkpoint. Scans of instruments
    /// other hosts run (PostgreSQL shared by several hosts) are left alone. Returns the scans
    /// recovered.
    #[tracing::instrument(skip(self))]
    pub async fn recover_interrupted(
        &self,
        instruments: &[String],
    ) -> StoreResult<Vec<ScanRecord>> {
        let mut tx = self.write().await?;
        let sql = format!(
            "{} WHERE state = 'running' ORDER BY id",
            select::<ScanRecord>()
        );
        let running: Vec<ScanRecord> = sqlx::query(&sql)
            .fetch_all(&mut *tx)
            .await?
            .iter()
            .map(ScanRecord::from_row)
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .filter(|s: &ScanRecord| instruments.contains(&s.instrument_id))
            .collect();
        let front: i64 = sqlx::query("SELECT COALESCE(MIN(queue_rank), 1) - 1 AS r FROM scans")
            .fetch_one(&mut *tx)
            .await?
            .try_get("r")?;
        let now = now_ms();
        let mut out = Vec::new();
        for s in running {
            let reason = format!(
                "interrupted: the service stopped during the run; resuming from checkpoint {} ({} points)",
                s.chunks_done, s.points_done
            );
            sqlx::query(
                "UPDATE runs SET exit_status = 'interrupted', reason = $2, ended_ms = $3 \
                 WHERE scan_id = $1 AND ended_ms IS NULL",
            )
            .bind(s.id)
            .bind(&reason)
            .bind(now)
            .execute(&mut *tx)
            .await?;
            sqlx::query(
                "UPDATE scans SET state = 'queued', reason = $2, current_run = NULL, queue_rank = $3, \
                 updated_ms = $4 WHERE id = $1",
            )
            .bind(s.id)
            .bind(&reason)
            .bind(front)
            .bind(now)
            .execute(&mut *tx)
            .await?;
            let rec = scan_in(&mut tx, s.id).await?;
            let mut payload = state_event(&rec);
            payload["interrupted"] = true.into();
            push_event(&mut tx, s.id, "state", &payload).await?;
            out.push(rec);
        }
        tx.commit().await?;
        Ok(out)
    }

    pub async fn runs(&self, scan: i64) -> StoreResult<Vec<RunRecord>> {
        self.find_all("scan_id = $1 ORDER BY attempt", &[scan.into()])
            .await
    }

    /// Every chunk of a scan in order, each verified against its checksum.
    pub async fn chunks(&self, scan: i64) -> StoreResult<Vec<StoredChunk>> {
        self.chunks_from(scan, 0).await
    }

    /// The chunks of a scan from sequence number `first` on (what a live view has not seen).
    pub async fn chunks_from(&self, scan: i64, first: i64) -> StoreResult<Vec<StoredChunk>> {
        let rows = sqlx::query(
            "SELECT chunk_seq, run_id, first_point, sha256, data FROM scan_chunks \
             WHERE scan_id = $1 AND chunk_seq >= $2 ORDER BY chunk_seq",
        )
        .bind(scan)
        .bind(first)
        .fetch_all(&self.reader)
        .await?;
        rows.iter()
            .map(|r| {
                let seq: i64 = get(r, "chunk_seq")?;
                let sha: String = get(r, "sha256")?;
                let data: Vec<u8> = get(r, "data")?;
                let points = chunks::decode(&data, &sha).map_err(|source| StoreError::Chunk {
                    scan,
                    seq,
                    source,
                })?;
                Ok(StoredChunk {
                    seq,
                    run_id: get(r, "run_id")?,
                    first_point: get(r, "first_point")?,
                    points,
                })
            })
            .collect()
    }
}
