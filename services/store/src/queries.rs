//! The store's statements. SQL lives here and nowhere else in the service.

use super::chunks::{self, ChunkPoints};
use super::records::*;
use super::{Dialect, Store, StoreError, StoreResult, get, now_ms};
use sqlx::Row;
use sqlx::any::AnyRow;

const SCAN_COLUMNS: &str = "id, instrument_id, sample_id, plan_id, kind, plan_json, state, reason, \
     queue_rank, points_total, points_done, chunks_done, control, current_run, created_ms, \
     updated_ms, started_ms, finished_ms, checkpoint_json";

fn scan_from_row(r: &AnyRow) -> StoreResult<ScanRecord> {
    let state: String = get(r, "state")?;
    let plan: String = get(r, "plan_json")?;
    let control: Option<String> = get(r, "control")?;
    Ok(ScanRecord {
        id: get(r, "id")?,
        instrument_id: get(r, "instrument_id")?,
        sample_id: get(r, "sample_id")?,
        plan_id: get(r, "plan_id")?,
        kind: get(r, "kind")?,
        plan: serde_json::from_str(&plan).map_err(|_| StoreError::Corrupt(plan.clone()))?,
        state: ScanState::parse(&state).ok_or(StoreError::Corrupt(state))?,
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
        checkpoint: match get::<Option<String>>(r, "checkpoint_json")? {
            None => None,
            Some(c) => Some(serde_json::from_str(&c).map_err(|_| StoreError::Corrupt(c))?),
        },
    })
}

fn sample_from_row(r: &AnyRow) -> StoreResult<Sample> {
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

fn instrument_from_row(r: &AnyRow) -> StoreResult<InstrumentRecord> {
    let settings: String = get(r, "settings_json")?;
    Ok(InstrumentRecord {
        id: get(r, "id")?,
        kind: get(r, "kind")?,
        port: get(r, "port")?,
        settings: serde_json::from_str(&settings).map_err(|_| StoreError::Corrupt(settings))?,
        state: get(r, "state")?,
        state_reason: get(r, "state_reason")?,
        updated_ms: get(r, "updated_ms")?,
    })
}

fn plan_from_row(r: &AnyRow) -> StoreResult<PlanRecord> {
    let body: String = get(r, "body_json")?;
    Ok(PlanRecord {
        id: get(r, "id")?,
        name: get(r, "name")?,
        body: serde_json::from_str(&body).map_err(|_| StoreError::Corrupt(body))?,
        point_count: get(r, "point_count")?,
        created_ms: get(r, "created_ms")?,
    })
}

fn event_from_row(r: &AnyRow) -> StoreResult<EventRecord> {
    let payload: String = get(r, "payload_json")?;
    Ok(EventRecord {
        scan_id: get(r, "scan_id")?,
        seq: get(r, "seq")?,
        kind: get(r, "kind")?,
        payload: serde_json::from_str(&payload).map_err(|_| StoreError::Corrupt(payload))?,
        at_ms: get(r, "at_ms")?,
    })
}

fn run_from_row(r: &AnyRow) -> StoreResult<RunRecord> {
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

type Tx = sqlx::Transaction<'static, sqlx::Any>;

/// Appends an event inside a write transaction; the scan row hands out the sequence number, so
/// concurrent writers of one scan are serialised by its row lock.
async fn push_event(
    tx: &mut Tx,
    scan: i64,
    kind: &str,
    payload: &serde_json::Value,
) -> StoreResult<i64> {
    let seq: i64 =
        sqlx::query("UPDATE scans SET event_seq = event_seq + 1 WHERE id = $1 RETURNING event_seq")
            .bind(scan)
            .fetch_one(&mut **tx)
            .await?
            .try_get("event_seq")?;
    sqlx::query(
        "INSERT INTO scan_events (scan_id, seq, kind, payload_json, at_ms) VALUES ($1, $2, $3, $4, $5)",
    )
    .bind(scan)
    .bind(seq)
    .bind(kind)
    .bind(payload.to_string())
    .bind(now_ms())
    .execute(&mut **tx)
    .await?;
    Ok(seq)
}

async fn scan_in(tx: &mut Tx, id: i64) -> StoreResult<ScanRecord> {
    let sql = format!("SELECT {SCAN_COLUMNS} FROM scans WHERE id = $1");
    let row = sqlx::query(&sql)
        .bind(id)
        .fetch_optional(&mut **tx)
        .await?
        .ok_or(StoreError::NotFound {
            what: "scan",
            id: id.to_string(),
        })?;
    scan_from_row(&row)
}

fn state_event(scan: &ScanRecord) -> serde_json::Value {
    serde_json::json!({
        "state": scan.state,
        "reason": scan.reason,
        "points_done": scan.points_done,
        "points_total": scan.points_total,
        "chunks_done": scan.chunks_done,
    })
}

impl Store {
    // ---- samples ----------------------------------------------------------------------------

    /// Creates a sample; with an Idempotency-Key already used, returns `Ok(Err(record))` with
    /// what it got the first time, and writes nothing.
    #[tracing::instrument(skip_all)]
    pub async fn create_sample(
        &self,
        s: &NewSample,
        idempotency: Option<&IdempotencyWrite>,
    ) -> StoreResult<Result<Sample, IdempotencyRecord>> {
        let mut tx = self.write().await?;
        if let Some(k) = idempotency
            && let Some(found) = idempotency_in(&mut tx, k.token_id, &k.key).await?
        {
            return Ok(Err(found));
        }
        let row = sqlx::query(
            "INSERT INTO samples (name, manufacturer, product, thickness_mm, openness, device_type, created_ms) \
             VALUES ($1, $2, $3, $4, $5, $6, $7) RETURNING *",
        )
        .bind(&s.name)
        .bind(&s.manufacturer)
        .bind(&s.product)
        .bind(s.thickness_mm)
        .bind(s.openness)
        .bind(&s.device_type)
        .bind(now_ms())
        .fetch_one(&mut *tx)
        .await?;
        let sample = sample_from_row(&row)?;
        if let Some(k) = idempotency {
            keep_key(&mut tx, k, &serde_json::json!({ "sample_id": sample.id })).await?;
        }
        tx.commit().await?;
        Ok(Ok(sample))
    }

    pub async fn get_sample(&self, id: i64) -> StoreResult<Option<Sample>> {
        sqlx::query("SELECT * FROM samples WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.reader)
            .await?
            .map(|r| sample_from_row(&r))
            .transpose()
    }

    pub async fn list_samples(&self) -> StoreResult<Vec<Sample>> {
        sqlx::query("SELECT * FROM samples ORDER BY id")
            .fetch_all(&self.reader)
            .await?
            .iter()
            .map(sample_from_row)
            .collect()
    }

    // ---- instruments ------------------------------------------------------------------------

    /// Records a configured instrument (its configuration may have changed since the last start).
    pub async fn upsert_instrument(
        &self,
        id: &str,
        kind: &str,
        port: &str,
        settings: &serde_json::Value,
    ) -> StoreResult<()> {
        let mut tx = self.write().await?;
        sqlx::query(
            "INSERT INTO instruments (id, kind, port, settings_json, state, state_reason, updated_ms) \
             VALUES ($1, $2, $3, $4, 'offline', NULL, $5) \
             ON CONFLICT (id) DO UPDATE SET kind = excluded.kind, port = excluded.port, \
             settings_json = excluded.settings_json, updated_ms = excluded.updated_ms",
        )
        .bind(id)
        .bind(kind)
        .bind(port)
        .bind(settings.to_string())
        .bind(now_ms())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }

    pub async fn set_instrument_state(
        &self,
        id: &str,
        state: &str,
        reason: Option<&str>,
    ) -> StoreResult<()> {
        let mut tx = self.write().await?;
        sqlx::query(
            "UPDATE instruments SET state = $2, state_reason = $3, updated_ms = $4 WHERE id = $1",
        )
        .bind(id)
        .bind(state)
        .bind(reason)
        .bind(now_ms())
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(())
    }

    pub async fn list_instruments(&self) -> StoreResult<Vec<InstrumentRecord>> {
        sqlx::query("SELECT * FROM instruments ORDER BY id")
            .fetch_all(&self.reader)
            .await?
            .iter()
            .map(instrument_from_row)
            .collect()
    }

    pub async fn get_instrument(&self, id: &str) -> StoreResult<Option<InstrumentRecord>> {
        sqlx::query("SELECT * FROM instruments WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.reader)
            .await?
            .map(|r| instrument_from_row(&r))
            .transpose()
    }

    // ---- plans ------------------------------------------------------------------------------

    /// Stores a plan; an Idempotency-Key works as for [`Store::create_sample`].
    pub async fn create_plan(
        &self,
        name: &str,
        body: &serde_json::Value,
        point_count: i64,
        idempotency: Option<&IdempotencyWrite>,
    ) -> StoreResult<Result<PlanRecord, IdempotencyRecord>> {
        let mut tx = self.write().await?;
        if let Some(k) = idempotency
            && let Some(found) = idempotency_in(&mut tx, k.token_id, &k.key).await?
        {
            return Ok(Err(found));
        }
        let row = sqlx::query(
            "INSERT INTO scan_plans (name, body_json, point_count, created_ms) VALUES ($1, $2, $3, $4) RETURNING *",
        )
        .bind(name)
        .bind(body.to_string())
        .bind(point_count)
        .bind(now_ms())
        .fetch_one(&mut *tx)
        .await?;
        let plan = plan_from_row(&row)?;
        if let Some(k) = idempotency {
            keep_key(&mut tx, k, &serde_json::json!({ "plan_id": plan.id })).await?;
        }
        tx.commit().await?;
        Ok(Ok(plan))
    }

    pub async fn get_plan(&self, id: i64) -> StoreResult<Option<PlanRecord>> {
        sqlx::query("SELECT * FROM scan_plans WHERE id = $1")
            .bind(id)
            .fetch_optional(&self.reader)
            .await?
            .map(|r| plan_from_row(&r))
            .transpose()
    }

    pub async fn list_plans(&self) -> StoreResult<Vec<PlanRecord>> {
        sqlx::query("SELECT * FROM scan_plans ORDER BY id")
            .fetch_all(&self.reader)
            .await?
            .iter()
            .map(plan_from_row)
            .collect()
    }

    // ---- scans ------------------------------------------------------------------------------

    /// Queues a scan at the back of the queue, with its first event and, when the request carried
    /// an Idempotency-Key, the key, all in one transaction. A key already used returns
    /// `Ok(Err(record))` with what it got the first time, and nothing is written.
    #[tracing::instrument(skip_all, fields(instrument = %s.instrument_id))]
    pub async fn create_scan(
        &self,
        s: &NewScan,
        idempotency: Option<&IdempotencyWrite>,
    ) -> StoreResult<Result<ScanRecord, IdempotencyRecord>> {
        let mut tx = self.write().await?;
        if let Some(k) = idempotency
            && let Some(found) = idempotency_in(&mut tx, k.token_id, &k.key).await?
        {
            return Ok(Err(found));
        }
        let now = now_ms();
        let rank: i64 = sqlx::query("SELECT COALESCE(MAX(queue_rank), 0) + 1 AS r FROM scans")
            .fetch_one(&mut *tx)
            .await?
            .try_get("r")?;
        let sql = format!(
            "INSERT INTO scans (instrument_id, sample_id, plan_id, kind, plan_json, state, queue_rank, \
             points_total, created_ms, updated_ms) VALUES ($1, $2, $3, $4, $5, 'queued', $6, $7, $8, $8) \
             RETURNING {SCAN_COLUMNS}"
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
            .fetch_one(&mut *tx)
            .await?;
        let scan = scan_from_row(&row)?;
        push_event(&mut tx, scan.id, "state", &state_event(&scan)).await?;
        if let Some(k) = idempotency {
            keep_key(&mut tx, k, &serde_json::json!({ "scan_id": scan.id })).await?;
        }
        tx.commit().await?;
        Ok(Ok(scan))
    }

    pub async fn idempotency(
        &self,
        token_id: i64,
        key: &str,
    ) -> StoreResult<Option<IdempotencyRecord>> {
        let row = sqlx::query(
            "SELECT fingerprint, status, response_json FROM idempotency_keys WHERE token_id = $1 AND idem_key = $2",
        )
        .bind(token_id)
        .bind(key)
        .fetch_optional(&self.reader)
        .await?;
        row.map(|r| idempotency_from_row(&r)).transpose()
    }

    pub async fn get_scan(&self, id: i64) -> StoreResult<Option<ScanRecord>> {
        let sql = format!("SELECT {SCAN_COLUMNS} FROM scans WHERE id = $1");
        sqlx::query(&sql)
            .bind(id)
            .fetch_optional(&self.reader)
            .await?
            .map(|r| scan_from_row(&r))
            .transpose()
    }

    /// Newest first; `before_id` is the cursor (the last id of the previous page).
    pub async fn list_scans(
        &self,
        state: Option<ScanState>,
        before_id: Option<i64>,
        limit: i64,
    ) -> StoreResult<Vec<ScanRecord>> {
        let sql = format!(
            "SELECT {SCAN_COLUMNS} FROM scans WHERE ($1 IS NULL OR state = $1) AND id < $2 \
             ORDER BY id DESC LIMIT $3"
        );
        sqlx::query(&sql)
            .bind(state.map(|s| s.as_str()))
            .bind(before_id.unwrap_or(i64::MAX))
            .bind(limit)
            .fetch_all(&self.reader)
            .await?
            .iter()
            .map(scan_from_row)
            .collect()
    }

    /// The queue: queued and paused scans in the order they will run (paused ones keep their
    /// place), with the running ones first.
    pub async fn queue(&self) -> StoreResult<Vec<ScanRecord>> {
        let sql = format!(
            "SELECT {SCAN_COLUMNS} FROM scans WHERE state IN ('running', 'queued', 'paused') \
             ORDER BY CASE WHEN state = 'running' THEN 0 ELSE 1 END, queue_rank, id"
        );
        sqlx::query(&sql)
            .fetch_all(&self.reader)
            .await?
            .iter()
            .map(scan_from_row)
            .collect()
    }

    /// Finished scans, most recently finished first; the cursor is the last id of the page.
    pub async fn history(
        &self,
        before_id: Option<i64>,
        limit: i64,
    ) -> StoreResult<Vec<ScanRecord>> {
        let sql = format!(
            "SELECT {SCAN_COLUMNS} FROM scans WHERE state IN ('completed', 'stopped', 'aborted', 'failed') \
             AND id < $1 ORDER BY id DESC LIMIT $2"
        );
        sqlx::query(&sql)
            .bind(before_id.unwrap_or(i64::MAX))
            .bind(limit)
            .fetch_all(&self.reader)
            .await?
            .iter()
            .map(scan_from_row)
            .collect()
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
    /// run that owns the scan, and only the next chunk in sequence, is written. Returns the scan
    /// after the write, whose `control` tells the actor what was requested meanwhile.
    #[tracing::instrument(skip(self, points, checkpoint), fields(points = points.len()))]
    pub async fn append_chunk(
        &self,
        scan: i64,
        run: i64,
        seq: i64,
        first_point: i64,
        points: &ChunkPoints,
        checkpoint: Option<&serde_json::Value>,
    ) -> StoreResult<ScanRecord> {
        let (blob, sha) = chunks::encode(points);
        let n = points.len() as i64;
        let mut tx = self.write().await?;
        let moved = sqlx::query(
            "UPDATE scans SET points_done = points_done + $4, chunks_done = chunks_done + 1, \
             updated_ms = $5, checkpoint_json = $6 \
             WHERE id = $1 AND current_run = $2 AND state = 'running' AND chunks_done = $3",
        )
        .bind(scan)
        .bind(run)
        .bind(seq)
        .bind(n)
        .bind(now_ms())
        .bind(checkpoint.map(|c| c.to_string()))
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
        let sql = format!("SELECT {SCAN_COLUMNS} FROM scans WHERE state = 'running' ORDER BY id");
        let running: Vec<ScanRecord> = sqlx::query(&sql)
            .fetch_all(&mut *tx)
            .await?
            .iter()
            .map(scan_from_row)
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
        sqlx::query("SELECT * FROM runs WHERE scan_id = $1 ORDER BY attempt")
            .bind(scan)
            .fetch_all(&self.reader)
            .await?
            .iter()
            .map(run_from_row)
            .collect()
    }

    /// Every chunk of a scan in order, each verified against its checksum.
    pub async fn chunks(&self, scan: i64) -> StoreResult<Vec<StoredChunk>> {
        let rows = sqlx::query(
            "SELECT chunk_seq, run_id, first_point, sha256, data FROM scan_chunks WHERE scan_id = $1 ORDER BY chunk_seq",
        )
        .bind(scan)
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

    // ---- events -----------------------------------------------------------------------------

    pub async fn append_event(
        &self,
        scan: i64,
        kind: &str,
        payload: &serde_json::Value,
    ) -> StoreResult<i64> {
        let mut tx = self.write().await?;
        let seq = push_event(&mut tx, scan, kind, payload).await?;
        tx.commit().await?;
        Ok(seq)
    }

    pub async fn events_after(
        &self,
        scan: i64,
        after_seq: i64,
        limit: i64,
    ) -> StoreResult<Vec<EventRecord>> {
        sqlx::query(
            "SELECT * FROM scan_events WHERE scan_id = $1 AND seq > $2 ORDER BY seq LIMIT $3",
        )
        .bind(scan)
        .bind(after_seq)
        .bind(limit)
        .fetch_all(&self.reader)
        .await?
        .iter()
        .map(event_from_row)
        .collect()
    }

    // ---- tokens -----------------------------------------------------------------------------

    pub async fn create_token(
        &self,
        name: &str,
        hash: &str,
        prefix: &str,
        scopes: &str,
    ) -> StoreResult<i64> {
        let mut tx = self.write().await?;
        let id: i64 = sqlx::query(
            "INSERT INTO tokens (name, hash, prefix, scopes, created_ms) VALUES ($1, $2, $3, $4, $5) RETURNING id",
        )
        .bind(name)
        .bind(hash)
        .bind(prefix)
        .bind(scopes)
        .bind(now_ms())
        .fetch_one(&mut *tx)
        .await?
        .try_get("id")?;
        tx.commit().await?;
        Ok(id)
    }

    pub async fn token_by_hash(&self, hash: &str) -> StoreResult<Option<TokenRecord>> {
        let row = sqlx::query("SELECT id, name, scopes, revoked_ms FROM tokens WHERE hash = $1")
            .bind(hash)
            .fetch_optional(&self.reader)
            .await?;
        row.map(|r| {
            let revoked: Option<i64> = get(&r, "revoked_ms")?;
            Ok(TokenRecord {
                id: get(&r, "id")?,
                name: get(&r, "name")?,
                scopes: get(&r, "scopes")?,
                revoked: revoked.is_some(),
            })
        })
        .transpose()
    }

    pub async fn revoke_token(&self, id: i64) -> StoreResult<bool> {
        let mut tx = self.write().await?;
        let n =
            sqlx::query("UPDATE tokens SET revoked_ms = $2 WHERE id = $1 AND revoked_ms IS NULL")
                .bind(id)
                .bind(now_ms())
                .execute(&mut *tx)
                .await?
                .rows_affected();
        tx.commit().await?;
        Ok(n == 1)
    }

    // ---- artifacts --------------------------------------------------------------------------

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

fn idempotency_from_row(r: &AnyRow) -> StoreResult<IdempotencyRecord> {
    let response: String = get(r, "response_json")?;
    let status: i64 = get(r, "status")?;
    Ok(IdempotencyRecord {
        fingerprint: get(r, "fingerprint")?,
        status: u16::try_from(status).map_err(|_| StoreError::Corrupt(status.to_string()))?,
        response: serde_json::from_str(&response).map_err(|_| StoreError::Corrupt(response))?,
    })
}

/// Keeps an Idempotency-Key with what the request created, in the creating transaction.
async fn keep_key(
    tx: &mut Tx,
    k: &IdempotencyWrite,
    response: &serde_json::Value,
) -> StoreResult<()> {
    sqlx::query(
        "INSERT INTO idempotency_keys (token_id, idem_key, fingerprint, status, response_json, created_ms) \
         VALUES ($1, $2, $3, $4, $5, $6)",
    )
    .bind(k.token_id)
    .bind(&k.key)
    .bind(&k.fingerprint)
    .bind(i64::from(k.status))
    .bind(response.to_string())
    .bind(now_ms())
    .execute(&mut **tx)
    .await?;
    Ok(())
}

async fn idempotency_in(
    tx: &mut Tx,
    token_id: i64,
    key: &str,
) -> StoreResult<Option<IdempotencyRecord>> {
    let row = sqlx::query(
        "SELECT fingerprint, status, response_json FROM idempotency_keys WHERE token_id = $1 AND idem_key = $2",
    )
    .bind(token_id)
    .bind(key)
    .fetch_optional(&mut **tx)
    .await?;
    row.map(|r| idempotency_from_row(&r)).transpose()
}
