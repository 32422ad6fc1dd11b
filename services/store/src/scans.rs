//! Scans: what is queued, running or done on which instrument, in which order, and the
//! requests (pause, stop, abort, resume, move) that change it. Runs, chunks and recovery are in
//! `runs`, the event log in `events`.

use super::events::push_event;
use super::idempotency::{IdempotencyRecord, IdempotencyWrite};
use super::record::{Numbered, Page, Record, Tx, commit_create, get, json_opt, parsed, select};
use super::{Store, StoreError, StoreResult, now_ms};
use serde::{Deserialize, Serialize};
use sqlx::Row;
use sqlx::any::AnyRow;

/// Where a scan is in its life. `Queued`, `Running` and `Paused` are live; the rest are final.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum ScanState {
    Queued,
    Running,
    Paused,
    /// Every planned point was measured.
    Completed,
    /// Ended early on request; the data taken is kept and complete up to its last checkpoint.
    Stopped,
    /// Ended on request as a failure; data kept.
    Aborted,
    /// Ended by an error that pausing could not absorb.
    Failed,
}

impl ScanState {
    pub const ALL: [ScanState; 7] = [
        ScanState::Queued,
        ScanState::Running,
        ScanState::Paused,
        ScanState::Completed,
        ScanState::Stopped,
        ScanState::Aborted,
        ScanState::Failed,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            ScanState::Queued => "queued",
            ScanState::Running => "running",
            ScanState::Paused => "paused",
            ScanState::Completed => "completed",
            ScanState::Stopped => "stopped",
            ScanState::Aborted => "aborted",
            ScanState::Failed => "failed",
        }
    }

    pub fn parse(s: &str) -> Option<ScanState> {
        ScanState::ALL.into_iter().find(|x| x.as_str() == s)
    }

    pub fn is_final(self) -> bool {
        matches!(
            self,
            ScanState::Completed | ScanState::Stopped | ScanState::Aborted | ScanState::Failed
        )
    }
}

impl std::fmt::Display for ScanState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A request to a running scan, honoured at its next checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum Control {
    Pause,
    Stop,
    Abort,
}

impl Control {
    pub fn as_str(self) -> &'static str {
        match self {
            Control::Pause => "pause",
            Control::Stop => "stop",
            Control::Abort => "abort",
        }
    }

    pub fn parse(s: &str) -> Option<Control> {
        [Control::Pause, Control::Stop, Control::Abort]
            .into_iter()
            .find(|c| c.as_str() == s)
    }
}

#[derive(Debug, Clone)]
pub struct NewScan {
    pub instrument_id: String,
    pub sample_id: Option<i64>,
    pub plan_id: Option<i64>,
    /// bsdf, calibration or meter_log.
    pub kind: String,
    pub plan: serde_json::Value,
    pub points_total: i64,
    /// A BSDF scan: the calibration scan the request named (else chosen when it starts).
    pub calibration_scan_id: Option<i64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ScanRecord {
    pub id: i64,
    pub instrument_id: String,
    pub sample_id: Option<i64>,
    pub plan_id: Option<i64>,
    pub kind: String,
    pub plan: serde_json::Value,
    pub state: ScanState,
    pub reason: Option<String>,
    pub queue_rank: i64,
    /// The points the scan will hold: its first passes (or readings) when queued; as a BSDF
    /// scan runs, its points done and the exits it still plans to visit (a peak's patch or a
    /// steered batch adds to them; an exit out of the detector's reach gives no point). A
    /// completed BSDF scan's is its `points_done`.
    pub points_total: i64,
    pub points_done: i64,
    /// Committed chunks: the checkpoint a resumed run starts from.
    pub chunks_done: i64,
    pub control: Option<Control>,
    pub current_run: Option<i64>,
    pub created_ms: i64,
    pub updated_ms: i64,
    pub started_ms: Option<i64>,
    pub finished_ms: Option<i64>,
    /// Where a resumed run starts (see migrations 0002).
    pub checkpoint: Option<serde_json::Value>,
    /// The calibration scan a BSDF scan's readings are normalised with (migrations 0006).
    pub calibration_scan_id: Option<i64>,
    /// What a calibration scan measured, or what a BSDF scan was normalised with: the beam and
    /// dark currents, the detector's solid angle and where each came from.
    pub calibration: Option<serde_json::Value>,
    /// A completed BSDF scan: what its readings say of themselves (migrations 0008): per
    /// incident direction and exit side the coverage, the readings' total, the faults.
    pub checks: Option<serde_json::Value>,
}

impl Record for ScanRecord {
    const WHAT: &'static str = "scan";
    const TABLE: &'static str = "scans";
    const COLUMNS: &'static str = "id, instrument_id, sample_id, plan_id, kind, plan_json, state, reason, \
         queue_rank, points_total, points_done, chunks_done, control, current_run, created_ms, \
         updated_ms, started_ms, finished_ms, checkpoint_json, calibration_scan_id, calibration_json, checks_json";

    fn from_row(r: &AnyRow) -> StoreResult<ScanRecord> {
        let control: Option<String> = get(r, "control")?;
        Ok(ScanRecord {
            id: get(r, "id")?,
            instrument_id: get(r, "instrument_id")?,
            sample_id: get(r, "sample_id")?,
            plan_id: get(r, "plan_id")?,
            kind: get(r, "kind")?,
            plan: super::record::json(r, "plan_json")?,
            state: parsed(r, "state", ScanState::parse)?,
            reason: get(r, "reason")?,
            queue_rank: get(r, "queue_rank")?,
            points_total: get(r, "points_total")?,
            points_done: get(r, "points_done")?,
            chunks_done: get(r, "chunks_done")?,
            control: match control {
                None => None,
                Some(c) => Some(Control::parse(&c).ok_or(StoreError::Corrupt(c))?),
            },
            current_run: get(r, "current_run")?,
            created_ms: get(r, "created_ms")?,
            updated_ms: get(r, "updated_ms")?,
            started_ms: get(r, "started_ms")?,
            finished_ms: get(r, "finished_ms")?,
            checkpoint: json_opt(r, "checkpoint_json")?,
            calibration_scan_id: get(r, "calibration_scan_id")?,
            calibration: json_opt(r, "calibration_json")?,
            checks: json_opt(r, "checks_json")?,
        })
    }
}

impl Numbered for ScanRecord {
    fn id(&self) -> i64 {
        self.id
    }
}

/// The scan, read inside a write transaction.
pub(crate) async fn scan_in(tx: &mut Tx, id: i64) -> StoreResult<ScanRecord> {
    let sql = format!("{} WHERE id = $1", select::<ScanRecord>());
    let row = sqlx::query(&sql)
        .bind(id)
        .fetch_optional(&mut **tx)
        .await?
        .ok_or(StoreError::NotFound {
            what: "scan",
            id: id.to_string(),
        })?;
    ScanRecord::from_row(&row)
}

/// The payload of a state event: where the scan is and how far it got.
pub(crate) fn state_event(scan: &ScanRecord) -> serde_json::Value {
    serde_json::json!({
        "state": scan.state,
        "reason": scan.reason,
        "points_done": scan.points_done,
        "points_total": scan.points_total,
        "chunks_done": scan.chunks_done,
    })
}

impl Store {
    /// Queues a scan at the back of the queue, with its first event and, when the request carried
    /// an Idempotency-Key, the key, all in one transaction. A key already used returns
    /// `Ok(Err(record))` with what it got the first time, and nothing is written.
    #[tracing::instrument(skip_all, fields(instrument = %s.instrument_id))]
    pub async fn create_scan(
        &self,
        s: &NewScan,
        idempotency: Option<&IdempotencyWrite>,
    ) -> StoreResult<Result<ScanRecord, IdempotencyRecord>> {
        let mut tx = match self.begin_create(idempotency).await? {
            Ok(tx) => tx,
            Err(found) => return Ok(Err(found)),
        };
        let now = now_ms();
        let rank: i64 = sqlx::query("SELECT COALESCE(MAX(queue_rank), 0) + 1 AS r FROM scans")
            .fetch_one(&mut *tx)
            .await?
            .try_get("r")?;
        let sql = format!(
            "INSERT INTO scans (instrument_id, sample_id, plan_id, kind, plan_json, state, queue_rank, \
             points_total, created_ms, updated_ms, calibration_scan_id) \
             VALUES ($1, $2, $3, $4, $5, 'queued', $6, $7, $8, $8, $9) RETURNING {}",
            ScanRecord::COLUMNS
        );
        let row = sqlx::query(&sql)
            .bind(&s.instrument_id)
            .bind(s.sample_id)
            .bind(s.plan_id)
            .bind(&s.kind)
            .bind(s.plan.to_string())
            .bind(rank)
            .bind(s.points_total)
            .bind(now)
            .bind(s.calibration_scan_id)
            .fetch_one(&mut *tx)
            .await?;
        let scan = ScanRecord::from_row(&row)?;
        push_event(&mut tx, scan.id, "state", &state_event(&scan)).await?;
        commit_create(tx, idempotency, &scan).await?;
        Ok(Ok(scan))
    }

    pub async fn get_scan(&self, id: i64) -> StoreResult<Option<ScanRecord>> {
        self.get_record(id).await
    }

    /// The calibration scans of an instrument, newest first, whatever their state.
    pub async fn calibration_scans(&self, instrument_id: &str) -> StoreResult<Vec<ScanRecord>> {
        self.find_all(
            "kind = 'calibration' AND instrument_id = $1 ORDER BY id DESC",
            &[instrument_id.into()],
        )
        .await
    }

    /// What a scan's current run writes on it: `update` (its `$1` the scan, `$2` the run, its
    /// `WHERE` holding `current_run = $2 AND state = 'running'`) in one transaction with
    /// event `kind`; a run that lost the scan is fenced.
    async fn fenced_update<'q>(
        &self,
        scan: i64,
        run: i64,
        update: sqlx::query::Query<'q, sqlx::Any, sqlx::any::AnyArguments<'q>>,
        (kind, payload): (&str, &serde_json::Value),
    ) -> StoreResult<ScanRecord> {
        let mut tx = self.write().await?;
        if update.execute(&mut *tx).await?.rows_affected() != 1 {
            return Err(StoreError::Fenced { scan, run });
        }
        let record = scan_in(&mut tx, scan).await?;
        push_event(&mut tx, scan, kind, payload).await?;
        tx.commit().await?;
        Ok(record)
    }

    /// Writes the calibration a running scan measured or is normalised with, and the calibration
    /// scan it references; fenced like a chunk (only the run that owns the scan writes).
    pub async fn set_calibration(
        &self,
        scan: i64,
        run: i64,
        calibration_scan_id: Option<i64>,
        calibration: &serde_json::Value,
    ) -> StoreResult<ScanRecord> {
        let update = sqlx::query(
            "UPDATE scans SET calibration_scan_id = $3, calibration_json = $4, updated_ms = $5 \
             WHERE id = $1 AND current_run = $2 AND state = 'running'",
        )
        .bind(scan)
        .bind(run)
        .bind(calibration_scan_id)
        .bind(calibration.to_string())
        .bind(now_ms());
        self.fenced_update(scan, run, update, ("calibration", calibration))
            .await
    }

    /// Keeps what a BSDF scan's readings say of themselves, by the run that read them.
    pub async fn set_checks(
        &self,
        scan: i64,
        run: i64,
        checks: &serde_json::Value,
    ) -> StoreResult<ScanRecord> {
        let update = sqlx::query(
            "UPDATE scans SET checks_json = $3, updated_ms = $4 \
             WHERE id = $1 AND current_run = $2 AND state = 'running'",
        )
        .bind(scan)
        .bind(run)
        .bind(checks.to_string())
        .bind(now_ms());
        self.fenced_update(scan, run, update, ("checks", checks))
            .await
    }

    /// An adaptive scan's estimate after a batch, kept as an `estimate` event, by the run
    /// that made it.
    pub async fn record_estimate(
        &self,
        scan: i64,
        run: i64,
        estimate: &serde_json::Value,
    ) -> StoreResult<()> {
        let update = sqlx::query(
            "UPDATE scans SET updated_ms = $3 WHERE id = $1 AND current_run = $2 AND state = 'running'",
        )
        .bind(scan)
        .bind(run)
        .bind(now_ms());
        self.fenced_update(scan, run, update, ("estimate", estimate))
            .await
            .map(|_| ())
    }

    /// Newest first, in pages (the cursor is the last id of the previous page); `state` filters.
    pub async fn list_scans(
        &self,
        state: Option<ScanState>,
        page: Page,
    ) -> StoreResult<Vec<ScanRecord>> {
        self.list_records(state.map(|s| ("state", s.as_str())), page)
            .await
    }

    /// The queue: queued and paused scans in the order they will run (paused ones keep their
    /// place), with the running ones first.
    pub async fn queue(&self) -> StoreResult<Vec<ScanRecord>> {
        self.find_all(
            "state IN ('running', 'queued', 'paused') \
             ORDER BY CASE WHEN state = 'running' THEN 0 ELSE 1 END, queue_rank, id",
            &[],
        )
        .await
    }

    /// Finished scans, most recently finished first; the cursor is the last id of the page.
    pub async fn history(
        &self,
        before_id: Option<i64>,
        limit: i64,
    ) -> StoreResult<Vec<ScanRecord>> {
        self.find_all(
            "state IN ('completed', 'stopped', 'aborted', 'failed') AND id < $1 \
             ORDER BY id DESC LIMIT $2",
            &[before_id.unwrap_or(i64::MAX).into(), limit.into()],
        )
        .await
    }

    /// Moves a waiting scan to `position` (0 = next) among the waiting scans.
    pub async fn move_in_queue(&self, id: i64, position: usize) -> StoreResult<Vec<ScanRecord>> {
        let mut tx = self.write().await?;
        let scan = scan_in(&mut tx, id).await?;
        if !matches!(scan.state, ScanState::Queued | ScanState::Paused) {
            return Err(StoreError::Conflict {
                scan: id,
                state: scan.state.to_string(),
                action: "moving in the queue",
            });
        }
        let ids: Vec<i64> = sqlx::query(
            "SELECT id FROM scans WHERE state IN ('queued', 'paused') ORDER BY queue_rank, id",
        )
        .fetch_all(&mut *tx)
        .await?
        .iter()
        .map(|r| r.try_get::<i64, _>("id"))
        .collect::<Result<_, _>>()?;
        let mut order: Vec<i64> = ids.into_iter().filter(|x| *x != id).collect();
        order.insert(position.min(order.len()), id);
        let base: i64 = sqlx::query("SELECT COALESCE(MIN(queue_rank), 1) AS r FROM scans WHERE state IN ('queued', 'paused')")
            .fetch_one(&mut *tx)
            .await?
            .try_get("r")?;
        for (i, sid) in order.iter().enumerate() {
            sqlx::query("UPDATE scans SET queue_rank = $2 WHERE id = $1")
                .bind(sid)
                .bind(base + i as i64)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        self.queue().await
    }

    /// A pause, stop or abort request. A waiting scan changes state at once; a running one gets
    /// the request recorded, and its actor honours it at the next checkpoint.
    #[tracing::instrument(skip(self))]
    pub async fn request_control(&self, id: i64, control: Control) -> StoreResult<ScanRecord> {
        let mut tx = self.write().await?;
        let scan = scan_in(&mut tx, id).await?;
        let now = now_ms();
        let immediate = match (scan.state, control) {
            (ScanState::Running, _) => None,
            (ScanState::Queued, Control::Pause) => Some(ScanState::Paused),
            (ScanState::Paused, Control::Pause) => Some(ScanState::Paused),
            (ScanState::Queued | ScanState::Paused, Control::Stop) => Some(ScanState::Stopped),
            (ScanState::Queued | ScanState::Paused, Control::Abort) => Some(ScanState::Aborted),
            (state, _) => {
                return Err(StoreError::Conflict {
                    scan: id,
                    state: state.to_string(),
                    action: control.as_str(),
                });
            }
        };
        match immediate {
            None => {
                sqlx::query("UPDATE scans SET control = $2, updated_ms = $3 WHERE id = $1")
                    .bind(id)
                    .bind(control.as_str())
                    .bind(now)
                    .execute(&mut *tx)
                    .await?;
            }
            Some(next) => {
                let finished = next.is_final().then_some(now);
                sqlx::query(
                    "UPDATE scans SET state = $2, reason = $3, control = NULL, updated_ms = $4, \
                     finished_ms = $5 WHERE id = $1",
                )
                .bind(id)
                .bind(next.as_str())
                .bind(format!("{} requested", control.as_str()))
                .bind(now)
                .bind(finished)
                .execute(&mut *tx)
                .await?;
            }
        }
        let scan = scan_in(&mut tx, id).await?;
        let payload = if immediate.is_some() {
            state_event(&scan)
        } else {
            serde_json::json!({ "requested": control })
        };
        let kind = if immediate.is_some() {
            "state"
        } else {
            "control"
        };
        push_event(&mut tx, id, kind, &payload).await?;
        tx.commit().await?;
        Ok(scan)
    }

    /// Puts a paused scan back in the queue, in its old place; it continues from its checkpoint.
    pub async fn resume(&self, id: i64) -> StoreResult<ScanRecord> {
        let mut tx = self.write().await?;
        let scan = scan_in(&mut tx, id).await?;
        match (scan.state, scan.control) {
            (ScanState::Paused, _) => {
                sqlx::query(
                    "UPDATE scans SET state = 'queued', reason = 'resume requested', updated_ms = $2 WHERE id = $1",
                )
                .bind(id)
                .bind(now_ms())
                .execute(&mut *tx)
                .await?;
            }
            // A pause not yet honoured is simply withdrawn.
            (ScanState::Running, Some(Control::Pause)) => {
                sqlx::query("UPDATE scans SET control = NULL WHERE id = $1")
                    .bind(id)
                    .execute(&mut *tx)
                    .await?;
            }
            (state, _) => {
                return Err(StoreError::Conflict {
                    scan: id,
                    state: state.to_string(),
                    action: "resume",
                });
            }
        }
        let scan = scan_in(&mut tx, id).await?;
        push_event(&mut tx, id, "state", &state_event(&scan)).await?;
        tx.commit().await?;
        Ok(scan)
    }
}
