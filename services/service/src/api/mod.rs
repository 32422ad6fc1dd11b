//! The HTTP API under `/v1`, with its OpenAPI document at `/openapi.json`. A router per resource,
//! merged here; handlers extract, check the scope, call the store or the lab, and map the result.

pub mod contract;
mod data;
mod extract;
mod instruments;
pub mod models;
mod plans;
pub mod problem;
mod samples;
mod scans;
pub mod scenes;
pub mod tokens;

use crate::auth::{self, Principal, Scope};
use crate::events::EventHub;
use crate::instruments::Lab;
use axum::Router;
use axum::extract::{FromRef, FromRequestParts};
use axum::http::request::Parts;
use axum::routing::get;
pub use extract::{Path, Query};
use gonio_store::Store;
pub use problem::{ApiError, ApiJson, Problem};

/// What every handler can reach.
#[derive(Debug, Clone)]
pub struct App {
    pub store: Store,
    pub hub: EventHub,
    pub lab: Lab,
    /// The lab's signing key for certificates; none: certification is refused (503).
    pub key: Option<std::sync::Arc<gonio_workers::certify::LabKey>>,
    /// The web console's sessions and caches.
    pub console: crate::console::ConsoleState,
}

/// The caller, authenticated from `Authorization: Bearer ...` (or, for the event stream, which
/// browsers' EventSource opens without headers, `?access_token=`), or a browser signed in to
/// the console: its session cookie, and for anything but a read the session's CSRF token in
/// `X-CSRF-Token`.
#[derive(Debug, Clone)]
pub struct Caller(pub Principal);

impl Caller {
    pub fn require(&self, scope: Scope) -> Result<&Principal, ApiError> {
        if self.0.allows(scope) {
            Ok(&self.0)
        } else {
            Err(ApiError::MissingScope(scope))
        }
    }
}

impl<S> FromRequestParts<S> for Caller
where
    App: FromRef<S>,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        let app = App::from_ref(state);
        let header = parts
            .headers
            .get(axum::http::header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .map(str::to_string);
        // A token in the URL is accepted only where it must be: the event stream.
        let query = || {
            if !parts.uri.path().ends_with("/events") {
                return None;
            }
            parts.uri.query().and_then(|q| {
                q.split('&')
                    .find_map(|kv| kv.strip_prefix("access_token="))
                    .map(str::to_string)
            })
        };
        let Some(secret) = header.or_else(query) else {
            let sessions = &app.console.sessions;
            let Some(s) = sessions.of_request(&app.store, &parts.headers).await? else {
                return Err(ApiError::Unauthenticated);
            };
            let reads = matches!(
                parts.method,
                axum::http::Method::GET | axum::http::Method::HEAD | axum::http::Method::OPTIONS
            );
            if !reads && !s.csrf_sent(&parts.headers) {
                return Err(ApiError::CsrfRejected);
            }
            return Ok(Caller(s.principal));
        };
        match auth::authenticate(&app.store, secret.trim()).await? {
            Some(p) => Ok(Caller(p)),
            None => Err(ApiError::Unauthenticated),
        }
    }
}

#[derive(Debug, utoipa::OpenApi)]
#[openapi(
    info(title = "gonio scan service", description = "Schedule, run and store goniophotometer scans."),
    paths(
        samples::list, samples::create, samples::get_one,
        instruments::list, instruments::get_one, instruments::home,
        plans::list, plans::create, plans::get_one, plans::dry_run,
        scans::create, scans::list, scans::get_one, scans::pause, scans::resume, scans::stop,
        scans::abort, scans::runs, scans::events, scans::queue, scans::move_in_queue, scans::history,
        data::json, data::pabopto_list, data::pabopto_file, data::csv, data::artifact,
        tokens::create, tokens::list, tokens::revoke,
        models::create, models::list, models::get_one, models::gmod, models::bsdf, models::jobs,
        models::job, models::retry, models::file, models::file_xml, models::certify, models::certificate,
        models::certificates,
        scenes::create, scenes::list, scenes::get_one,
    ),
    components(schemas(
        Problem, crate::plan::FieldError, crate::plan::ScanRequest, crate::plan::PlanRequest,
        crate::plan::PlanSpec, crate::plan::BsdfPlan, crate::plan::MeterLogPlan,
        crate::plan::CalibrationPlan, crate::plan::ReflectanceStandard,
        crate::calibration::Calibration, crate::calibration::CalibrationSource,
        crate::plan::IncidentAngles, gonio_drivers::gonio::scan::Refinement,
        gonio_drivers::gonio::scan::Adaptive,
        gonio_drivers::gonio::scan::Coverage, gonio_drivers::gonio::scan::Pattern,
        crate::plan::DryRun,
        gonio_store::NewSample, gonio_store::Sample, gonio_store::InstrumentRecord,
        gonio_store::PlanRecord, gonio_store::ScanRecord, gonio_store::ScanState,
        gonio_store::Control, gonio_store::RunRecord, gonio_store::EventRecord,
        gonio_store::BsdfPoint, gonio_store::MeterReading,
        scans::Operation, scans::ScanPage, scans::MoveRequest, tokens::TokenRequest,
        tokens::TokenCreated, tokens::TokenView, crate::auth::Scope, data::ScanData, data::PaboptoEntry,
        models::ModelRequest, models::ModelCreated, models::ModelView, models::FileView,
        models::JobAccepted, models::CertifiedEntry, gonio_store::JobRecord,
        gonio_store::ModelRecord, gonio_store::BsdfFileRecord,
        gonio_workers::certify::CertificateFile, gonio_workers::certify::SignatureBlock,
        scenes::SceneView,
    )),
    modifiers(&BearerAuth),
    security(("bearer" = [])),
)]
pub struct ApiDoc;

struct BearerAuth;

impl utoipa::Modify for BearerAuth {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityScheme};
        let components = openapi.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(HttpBuilder::new().scheme(HttpAuthScheme::Bearer).build()),
        );
    }
}

async fn openapi_json(
    axum::extract::State(app): axum::extract::State<App>,
) -> axum::Json<serde_json::Value> {
    axum::Json(contract::document(&app.lab.ids()))
}

async fn healthz() -> &'static str {
    "ok"
}

async fn fallback() -> ApiError {
    ApiError::NotFound {
        what: "route",
        id: "(this path)".into(),
    }
}

/// The largest request body (a scene profile's own limit is lower).
pub const MAX_BODY_BYTES: usize = 4 * 1024 * 1024;

/// The header a request id travels in, both ways.
pub const REQUEST_ID: &str = "x-request-id";

/// A request's id: the client's own `X-Request-Id` when it is 1 to 128 visible characters,
/// else one made here (unique in the process: its start time and a counter).
fn request_id(headers: &axum::http::HeaderMap) -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    static STARTED: std::sync::OnceLock<i64> = std::sync::OnceLock::new();
    if let Some(v) = headers.get(REQUEST_ID).and_then(|v| v.to_str().ok())
        && (1..=128).contains(&v.len())
        && v.bytes().all(|b| b.is_ascii_graphic())
    {
        return v.to_string();
    }
    let started = STARTED.get_or_init(gonio_store::now_ms);
    format!("{started:x}-{:x}", NEXT.fetch_add(1, Ordering::Relaxed))
}

/// A span per request, keyed by the route template (not the raw URI, which carries ids and
/// tokens) and the request id, which the response echoes; the outcome (status, latency) is one
/// event inside it.
async fn trace_request(
    matched: Option<axum::extract::MatchedPath>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use tracing::Instrument;
    let route = matched
        .as_ref()
        .map(|m| m.as_str().to_string())
        .unwrap_or_else(|| "(unrouted)".into());
    let method = req.method().clone();
    let id = request_id(req.headers());
    let span = tracing::info_span!("request", %method, route = %route, request_id = %id);
    let started = std::time::Instant::now();
    async move {
        let mut response = next.run(req).await;
        tracing::info!(
            status = response.status().as_u16(),
            latency_us = started.elapsed().as_micros() as u64,
            "answered"
        );
        if let Ok(v) = axum::http::HeaderValue::from_str(&id) {
            response.headers_mut().insert(REQUEST_ID, v);
        }
        response
    }
    .instrument(span)
    .await
}

/// Bounds a request's whole exchange (its body read included): a client that sends its body
/// too slowly gets 408 instead of holding a task. Event streams are long by design and exempt.
async fn bound_request(
    axum::extract::State(limit): axum::extract::State<std::time::Duration>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::response::IntoResponse;
    if req.uri().path().ends_with("/events") {
        return next.run(req).await;
    }
    match tokio::time::timeout(limit, next.run(req)).await {
        Ok(r) => r,
        Err(_) => ApiError::TimedOut(limit).into_response(),
    }
}

/// The whole service; `request_timeout` bounds every request but event streams.
pub fn router(app: App, request_timeout: std::time::Duration) -> Router {
    let v1 = Router::new()
        .merge(samples::routes())
        .merge(instruments::routes())
        .merge(plans::routes())
        .merge(scans::routes())
        .merge(data::routes())
        .merge(tokens::routes())
        .merge(models::routes())
        .merge(scenes::routes());
    Router::new()
        .nest("/v1", v1)
        .merge(crate::console::routes())
        .route("/openapi.json", get(openapi_json))
        .route("/healthz", get(healthz))
        .fallback(fallback)
        .layer(axum::middleware::from_fn_with_state(
            request_timeout,
            bound_request,
        ))
        .route_layer(axum::middleware::from_fn(trace_request))
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BODY_BYTES))
        .with_state(app)
}

/// What an `Idempotency-Key` may be: 1 to 200 visible ASCII characters.
pub const IDEMPOTENCY_KEY_PATTERN: &str = "^[!-~]{1,200}$";

/// The `Idempotency-Key` of a create, if it carries one.
pub(crate) fn idempotency_key(headers: &axum::http::HeaderMap) -> Result<Option<String>, ApiError> {
    let Some(v) = headers.get("idempotency-key") else {
        return Ok(None);
    };
    let key = v.to_str().unwrap_or("");
    // The schema's pattern, IDEMPOTENCY_KEY_PATTERN.
    if !(1..=200).contains(&key.len()) || !key.bytes().all(|b| b.is_ascii_graphic()) {
        return Err(ApiError::BadParameter(crate::plan::FieldError::new(
            "Idempotency-Key",
            "1 to 200 visible characters",
        )));
    }
    Ok(Some(key.to_string()))
}

/// What to keep with a create: the key, scoped to the token, and the request's fingerprint
/// (method, path and body).
pub(crate) fn idempotency_write(
    caller: &Principal,
    key: Option<String>,
    path: &str,
    raw: &[u8],
    status: u16,
) -> Option<gonio_store::IdempotencyWrite> {
    key.map(|key| {
        let mut material = format!("POST {path}\n").into_bytes();
        material.extend_from_slice(raw);
        gonio_store::IdempotencyWrite {
            token_id: caller.token_id,
            key,
            fingerprint: gonio_store::sha256_hex(&material),
            status,
        }
    })
}

/// A create answered from an earlier request with the same key: the same body, or a 422.
pub(crate) fn same_request(
    write: &gonio_store::IdempotencyWrite,
    found: &gonio_store::IdempotencyRecord,
) -> Result<(), ApiError> {
    if found.fingerprint == write.fingerprint {
        Ok(())
    } else {
        Err(ApiError::IdempotencyKeyReused(write.key.clone()))
    }
}

/// What `page_token` may be (empty: the first page).
pub const PAGE_TOKEN_PATTERN: &str = "^(s[0-9a-f]{1,15})?$";

/// `page_size` and `page_token` of a list request: the token is opaque to clients.
pub(crate) fn page(
    page_size: Option<i64>,
    page_token: Option<&str>,
) -> Result<(i64, Option<i64>), ApiError> {
    let size = page_size.unwrap_or(50);
    if !(1..=500).contains(&size) {
        return Err(ApiError::BadParameter(crate::plan::FieldError::new(
            "page_size",
            format!("{size} is outside 1..=500"),
        )));
    }
    let cursor = match page_token {
        None | Some("") => None,
        // PAGE_TOKEN_PATTERN: `s` and 1 to 15 lower-case hex digits.
        Some(t) => Some(
            t.strip_prefix("s")
                .filter(|h| {
                    (1..=15).contains(&h.len())
                        && h.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f'))
                })
                .and_then(|h| i64::from_str_radix(h, 16).ok())
                .ok_or_else(|| {
                    ApiError::BadParameter(crate::plan::FieldError::new(
                        "page_token",
                        "not a token this service issued",
                    ))
                })?,
        ),
    };
    Ok((size, cursor))
}

pub(crate) fn page_token(last_id: i64) -> String {
    format!("s{last_id:x}")
}
