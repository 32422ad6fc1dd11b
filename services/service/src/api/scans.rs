//! Scans: create (202 with an operation), list with cursor pagination, get, the four controls,
//! the queue and its history, and progress as Server-Sent Events replayed from the event log.

use super::{ApiError, ApiJson, App, Caller, page, page_token};
use super::{Path, Query};
use crate::auth::Scope;
use crate::plan::{FieldError, PlanRequest, PlanSpec, ScanRequest};
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use futures::Stream;
use gonio_store::{Control, IdempotencyWrite, NewScan, Page, RunRecord, ScanRecord, ScanState};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::convert::Infallible;
use std::time::Duration;

pub fn routes() -> Router<App> {
    Router::new()
        .route("/scans", get(list).post(create))
        .route("/scans/{id}", get(get_one))
        .route("/scans/{id}/pause", post(pause))
        .route("/scans/{id}/resume", post(resume))
        .route("/scans/{id}/stop", post(stop))
        .route("/scans/{id}/abort", post(abort))
        .route("/scans/{id}/runs", get(runs))
        .route("/scans/{id}/events", get(events))
        .route("/queue", get(queue))
        .route("/queue/move", post(move_in_queue))
        .route("/history", get(history))
}

/// The long-running operation a create starts: the scan itself, with where to follow it.
#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Operation {
    /// `operations/scan-{id}`.
    pub name: String,
    pub done: bool,
    pub scan: ScanRecord,
    /// Where to poll.
    pub href: String,
    /// Where to stream events.
    pub events: String,
}

impl Operation {
    pub fn of(scan: ScanRecord) -> Operation {
        Operation {
            name: format!("operations/scan-{}", scan.id),
            done: scan.state.is_final(),
            href: format!("/v1/scans/{}", scan.id),
            events: format!("/v1/scans/{}/events", scan.id),
            scan,
        }
    }
}

fn accepted(op: Operation) -> Response {
    let location = HeaderValue::from_str(&op.href).ok();
    let mut r = (StatusCode::ACCEPTED, Json(op)).into_response();
    if let Some(l) = location {
        r.headers_mut().insert(header::LOCATION, l);
    }
    r
}

#[utoipa::path(post, path = "/v1/scans", operation_id = "createScan", tag = "scans",
    security(("bearer" = ["operate"])), request_body = ScanRequest,
    params(("Idempotency-Key" = Option<String>, Header, description = "replays the first answer for a retried create")),
    responses((status = 202, body = Operation), (status = 422, body = super::Problem)))]
pub async fn create(
    State(app): State<App>,
    caller: Caller,
    headers: HeaderMap,
    body: ApiJson<ScanRequest>,
) -> Result<Response, ApiError> {
    let principal = caller.require(Scope::Operate)?.clone();
    let key = super::idempotency_key(&headers)?;
    let fingerprint = gonio_store::sha256_hex(&body.raw);
    // A retry with a key seen before gets the first answer, whatever happened since.
    if let Some(k) = &key
        && let Some(found) = app.store.idempotency(principal.token_id, k).await?
    {
        return replay(&app, k, &fingerprint, found).await;
    }
    let req = body.value;
    let plan: PlanSpec = match (&req.plan, req.plan_id) {
        (Some(p), None) => p.clone(),
        (None, Some(id)) => {
            let stored = app.store.get_plan(id).await?.ok_or_else(|| {
                ApiError::missing("/plan_id", format!("plan {id} does not exist"))
            })?;
            serde_json::from_value(stored.body).map_err(|e| ApiError::Internal(e.to_string()))?
        }
        _ => {
            return Err(ApiError::invalid(
                "/plan",
                "give exactly one of `plan` and `plan_id`",
            ));
        }
    };
    let check = PlanRequest {
        name: "scan".into(),
        plan: plan.clone(),
        instrument: Some(req.instrument.clone()),
    };
    let dry = super::plans::check(&app, &check).await?;
    if let Some(id) = req.sample_id
        && app.store.get_sample(id).await?.is_none()
    {
        return Err(ApiError::missing(
            "/sample_id",
            format!("sample {id} does not exist"),
        ));
    }
    if let Some(cfg) = app.lab.instrument(&req.instrument) {
        match &plan {
            PlanSpec::Bsdf(b) => {
                use crate::calibration::CalibrationRefusal as Refusal;
                let field = "/calibration_scan_id";
                if let Err(refusal) = crate::calibration::check_submission(
                    &app.store,
                    &cfg,
                    b,
                    req.calibration_scan_id,
                )
                .await?
                {
                    return Err(match refusal {
                        Refusal::Missing(detail) => ApiError::missing(field, detail),
                        Refusal::Unusable(detail) => ApiError::unsatisfiable(field, detail),
                        Refusal::Uncalibrated(detail) => ApiError::Conflict(detail),
                    });
                }
            }
            PlanSpec::Calibration(c)
                if c.standard.is_none()
                    && crate::calibration::stated(&cfg, c.band, None).is_none()
                    && !cfg.is_simulated() =>
            {
                return Err(ApiError::unsatisfiable(
                    "/plan/calibration/standard",
                    format!(
                        "{} states no detector solid angle (settings.detector_solid_angle_sr in \
                         gonio.toml), so the calibration must measure it: mount a diffuse \
                         reflectance standard and give its name and reflectance",
                        cfg.id
                    ),
                ));
            }
            _ if req.calibration_scan_id.is_some() => {
                return Err(ApiError::unsatisfiable(
                    "/calibration_scan_id",
                    format!("a {} scan is not calibrated by another", plan.kind()),
                ));
            }
            _ => {}
        }
    }
    let new = NewScan {
        instrument_id: req.instrument.clone(),
        sample_id: req.sample_id,
        plan_id: req.plan_id,
        kind: plan.kind().into(),
        plan: serde_json::to_value(&plan).map_err(|e| ApiError::Internal(e.to_string()))?,
        // What the scan will read of its plan as far as the dry run foresees: a BSDF scan's
        // first passes less the exits it skips; its run then adds refinement and steering.
        points_total: dry.point_count.saturating_sub(dry.unreachable_points) as i64,
        calibration_scan_id: req.calibration_scan_id,
    };
    let write = key.as_ref().map(|k| IdempotencyWrite {
        token_id: principal.token_id,
        key: k.clone(),
        fingerprint: fingerprint.clone(),
        status: 202,
    });
    let created = match app.store.create_scan(&new, write.as_ref()).await {
        Ok(c) => c,
        // Two requests with one key at once: the second finds the first's row.
        Err(gonio_store::StoreError::Database(_)) if key.is_some() => {
            let k = key.as_deref().unwrap_or_default();
            match app.store.idempotency(principal.token_id, k).await? {
                Some(found) => Err(found),
                None => return Err(ApiError::Conflict("request in progress".into())),
            }
        }
        Err(e) => return Err(e.into()),
    };
    match created {
        Ok(scan) => {
            tracing::info!(scan_id = scan.id, instrument = %scan.instrument_id, points = scan.points_total, "scan queued");
            app.hub.notify(scan.id);
            app.lab.wake();
            Ok(accepted(Operation::of(scan)))
        }
        Err(found) => {
            replay(
                &app,
                key.as_deref().unwrap_or_default(),
                &fingerprint,
                found,
            )
            .await
        }
    }
}

async fn replay(
    app: &App,
    key: &str,
    fingerprint: &str,
    found: gonio_store::IdempotencyRecord,
) -> Result<Response, ApiError> {
    if found.fingerprint != fingerprint {
        return Err(ApiError::IdempotencyKeyReused(key.to_string()));
    }
    let id = found.response["scan_id"].as_i64().unwrap_or(-1);
    let scan = app.store.get_scan(id).await?.ok_or(ApiError::NotFound {
        what: "scan",
        id: id.to_string(),
    })?;
    let mut r = accepted(Operation::of(scan));
    r.headers_mut()
        .insert("idempotent-replayed", HeaderValue::from_static("true"));
    Ok(r)
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct ListQuery {
    pub state: Option<String>,
    pub page_size: Option<i64>,
    pub page_token: Option<String>,
}

#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ScanPage {
    pub scans: Vec<ScanRecord>,
    /// Empty at the end.
    pub next_page_token: String,
}

#[utoipa::path(get, path = "/v1/scans", operation_id = "listScans", tag = "scans",
    security(("bearer" = ["read"])), params(ListQuery), responses((status = 200, body = ScanPage)))]
pub async fn list(
    State(app): State<App>,
    caller: Caller,
    Query(q): Query<ListQuery>,
) -> Result<Json<ScanPage>, ApiError> {
    caller.require(Scope::Read)?;
    let (size, cursor) = page(q.page_size, q.page_token.as_deref())?;
    let state = match q.state.as_deref() {
        None => None,
        Some(s) => Some(ScanState::parse(s).ok_or_else(|| {
            ApiError::BadParameter(FieldError::new("state", format!("unknown state {s:?}")))
        })?),
    };
    let scans = app
        .store
        .list_scans(state, Page::newest(cursor, size))
        .await?;
    Ok(Json(page_of(scans, size)))
}

fn page_of(scans: Vec<ScanRecord>, size: i64) -> ScanPage {
    let next_page_token = if scans.len() as i64 == size {
        scans.last().map(|s| page_token(s.id)).unwrap_or_default()
    } else {
        String::new()
    };
    ScanPage {
        scans,
        next_page_token,
    }
}

async fn scan_or_404(app: &App, id: i64) -> Result<ScanRecord, ApiError> {
    app.store.get_scan(id).await?.ok_or(ApiError::NotFound {
        what: "scan",
        id: id.to_string(),
    })
}

#[utoipa::path(get, path = "/v1/scans/{id}", operation_id = "getScan", tag = "scans",
    security(("bearer" = ["read"])), responses((status = 200, body = ScanRecord), (status = 404, body = super::Problem)))]
pub async fn get_one(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Json<ScanRecord>, ApiError> {
    caller.require(Scope::Read)?;
    Ok(Json(scan_or_404(&app, id).await?))
}

async fn control(app: App, caller: Caller, id: i64, c: Control) -> Result<Response, ApiError> {
    caller.require(Scope::Operate)?;
    let scan = app.store.request_control(id, c).await?;
    app.hub.notify(id);
    app.lab.control(&scan.instrument_id);
    Ok(accepted(Operation::of(scan)))
}

/// Pauses at the next checkpoint (a waiting scan at once); the axes are parked.
#[utoipa::path(post, path = "/v1/scans/{id}/pause", operation_id = "pauseScan", tag = "scans",
    security(("bearer" = ["operate"])), responses((status = 202, body = Operation), (status = 409, body = super::Problem)))]
pub async fn pause(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Response, ApiError> {
    control(app, caller, id, Control::Pause).await
}

/// Ends the scan at the next checkpoint as `stopped`; its data is kept.
#[utoipa::path(post, path = "/v1/scans/{id}/stop", operation_id = "stopScan", tag = "scans",
    security(("bearer" = ["operate"])), responses((status = 202, body = Operation), (status = 409, body = super::Problem)))]
pub async fn stop(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Response, ApiError> {
    control(app, caller, id, Control::Stop).await
}

/// Ends the scan at the next checkpoint as `aborted`; its data is kept.
#[utoipa::path(post, path = "/v1/scans/{id}/abort", operation_id = "abortScan", tag = "scans",
    security(("bearer" = ["operate"])), responses((status = 202, body = Operation), (status = 409, body = super::Problem)))]
pub async fn abort(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Response, ApiError> {
    control(app, caller, id, Control::Abort).await
}

/// A paused scan goes back to its place in the queue and continues from its last checkpoint.
#[utoipa::path(post, path = "/v1/scans/{id}/resume", operation_id = "resumeScan", tag = "scans",
    security(("bearer" = ["operate"])), responses((status = 202, body = Operation), (status = 409, body = super::Problem)))]
pub async fn resume(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Response, ApiError> {
    caller.require(Scope::Operate)?;
    let scan = app.store.resume(id).await?;
    app.hub.notify(id);
    app.lab.wake();
    Ok(accepted(Operation::of(scan)))
}

#[utoipa::path(get, path = "/v1/scans/{id}/runs", operation_id = "listScanRuns", tag = "scans",
    security(("bearer" = ["read"])), responses((status = 200, body = Vec<RunRecord>)))]
pub async fn runs(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Json<Vec<RunRecord>>, ApiError> {
    caller.require(Scope::Read)?;
    scan_or_404(&app, id).await?;
    Ok(Json(app.store.runs(id).await?))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct EventsQuery {
    /// Replay from after this event (the same as the Last-Event-ID header).
    pub after: Option<i64>,
    /// For EventSource clients, which cannot send headers (read by the `Caller` extractor).
    #[allow(dead_code)]
    pub access_token: Option<String>,
}

/// The scan's event log as SSE: every event after Last-Event-ID (or `after`), then live events
/// until the scan is final. Each event's `id` is its sequence number.
#[utoipa::path(get, path = "/v1/scans/{id}/events", operation_id = "streamScanEvents", tag = "scans",
    security(("bearer" = ["read"])), params(EventsQuery),
    responses((status = 200, content_type = "text/event-stream", description = "state, control and progress events")))]
pub async fn events(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
    headers: HeaderMap,
    Query(q): Query<EventsQuery>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let token_id = caller.require(Scope::Read)?.token_id;
    scan_or_404(&app, id).await?;
    let last = match headers.get("last-event-id") {
        Some(v) => v
            .to_str()
            .ok()
            .and_then(|s| s.trim().parse::<i64>().ok())
            .ok_or_else(|| {
                ApiError::BadParameter(FieldError::new("Last-Event-ID", "an event id (a number)"))
            })?,
        None => q.after.unwrap_or(0),
    };
    Ok(Sse::new(event_stream(app, id, last, token_id)).keep_alive(KeepAlive::default()))
}

struct Tail {
    app: App,
    scan: i64,
    /// The token the stream was opened with: when it is revoked or expires, the stream ends.
    token_id: i64,
    last: i64,
    buffer: VecDeque<gonio_store::EventRecord>,
    wake: tokio::sync::broadcast::Receiver<i64>,
    done: bool,
}

/// Replay and live tail are one loop: read the log after the last event sent; when it is empty,
/// end if the scan is final or the stream's token is no longer live, else wait for a wake-up
/// (or a second, for writers elsewhere).
fn event_stream(
    app: App,
    scan: i64,
    last: i64,
    token_id: i64,
) -> impl Stream<Item = Result<Event, Infallible>> {
    let wake = app.hub.subscribe();
    let tail = Tail {
        app,
        scan,
        token_id,
        last,
        buffer: VecDeque::new(),
        wake,
        done: false,
    };
    futures::stream::unfold(tail, |mut t| async move {
        loop {
            if let Some(e) = t.buffer.pop_front() {
                t.last = e.seq;
                let ev = Event::default()
                    .id(e.seq.to_string())
                    .event(e.kind.clone())
                    .data(e.payload.to_string());
                return Some((Ok(ev), t));
            }
            if t.done || !crate::auth::still_live(&t.app.store, t.token_id).await {
                return None;
            }
            match t.app.store.events_after(t.scan, t.last, 256).await {
                Ok(events) if !events.is_empty() => {
                    t.buffer.extend(events);
                    continue;
                }
                Ok(_) => {}
                Err(e) => {
                    tracing::warn!(error = %e, "event stream read failed");
                    return None;
                }
            }
            let closing = t.app.hub.is_closing();
            match t.app.store.get_scan(t.scan).await {
                // Final, or the service stopping: what the log holds, then the end.
                Ok(Some(s)) if s.state.is_final() || closing => {
                    // One more read: the final event may have landed after the last one.
                    t.done = true;
                    if let Ok(events) = t.app.store.events_after(t.scan, t.last, 256).await {
                        t.buffer.extend(events);
                    }
                    continue;
                }
                Ok(Some(_)) => {}
                _ => return None,
            }
            let wait = async {
                loop {
                    match t.wake.recv().await {
                        Ok(id) if id == t.scan || id == crate::events::EventHub::ALL => return,
                        Ok(_) => continue,
                        Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => return,
                        Err(_) => {
                            std::future::pending::<()>().await;
                        }
                    }
                }
            };
            let _ = tokio::time::timeout(Duration::from_secs(1), wait).await;
        }
    })
}

#[utoipa::path(get, path = "/v1/queue", operation_id = "getQueue", tag = "scans",
    security(("bearer" = ["read"])), responses((status = 200, body = Vec<ScanRecord>)))]
pub async fn queue(
    State(app): State<App>,
    caller: Caller,
) -> Result<Json<Vec<ScanRecord>>, ApiError> {
    caller.require(Scope::Read)?;
    Ok(Json(app.store.queue().await?))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MoveRequest {
    pub scan_id: i64,
    /// 0 = next among the waiting scans.
    pub position: u32,
}

#[utoipa::path(post, path = "/v1/queue/move", operation_id = "moveInQueue", tag = "scans",
    security(("bearer" = ["operate"])), request_body = MoveRequest,
    responses((status = 200, body = Vec<ScanRecord>), (status = 409, body = super::Problem)))]
pub async fn move_in_queue(
    State(app): State<App>,
    caller: Caller,
    body: ApiJson<MoveRequest>,
) -> Result<Json<Vec<ScanRecord>>, ApiError> {
    caller.require(Scope::Operate)?;
    let q = app
        .store
        .move_in_queue(body.value.scan_id, body.value.position as usize)
        .await
        .map_err(|e| match e {
            gonio_store::StoreError::NotFound { .. } => ApiError::missing(
                "/scan_id",
                format!("scan {} does not exist", body.value.scan_id),
            ),
            other => other.into(),
        })?;
    app.lab.wake();
    Ok(Json(q))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct HistoryQuery {
    pub page_size: Option<i64>,
    pub page_token: Option<String>,
}

#[utoipa::path(get, path = "/v1/history", operation_id = "getHistory", tag = "scans",
    security(("bearer" = ["read"])), params(HistoryQuery), responses((status = 200, body = ScanPage)))]
pub async fn history(
    State(app): State<App>,
    caller: Caller,
    Query(q): Query<HistoryQuery>,
) -> Result<Json<ScanPage>, ApiError> {
    caller.require(Scope::Read)?;
    let (size, cursor) = page(q.page_size, q.page_token.as_deref())?;
    Ok(Json(page_of(app.store.history(cursor, size).await?, size)))
}
