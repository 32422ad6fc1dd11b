//! Models, jobs, generated BSDF files and their certificates.
//!
//! `POST /v1/models` fits one or more completed scans (a fit job); `GET /v1/models/{id}/bsdf`
//! asks for a file: the first request queues a generate job and answers 202 with it, and once the
//! job is done every request gets the same immutable bytes (strong ETag = SHA-256,
//! Content-Digest, 304 on If-None-Match). The QA and error report of each file is at
//! `/v1/files/{id}`; a reviewer signs a file whose gate passed at `/v1/files/{id}/certificate`.

use super::{ApiError, ApiJson, App, Caller};
use super::{Path, Query};
use crate::auth::Scope;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use gonio_store::{BsdfFileRecord, CertificateRecord, JobRecord, ModelRecord, Page, ScanState};
use gonio_workers::bsdf::BsdfRequest;
use gonio_workers::certify::{CERTIFICATE_FORMAT, CertificateFile, SignatureBlock};
use serde::{Deserialize, Serialize};

pub fn routes() -> Router<App> {
    Router::new()
        .route("/models", get(list).post(create))
        .route("/models/{id}", get(get_one))
        .route("/models/{id}/model.gmod", get(gmod))
        .route("/models/{id}/bsdf", get(bsdf))
        .route("/jobs", get(jobs))
        .route("/jobs/{id}", get(job))
        .route("/jobs/{id}/retry", post(retry))
        .route("/files/{id}", get(file))
        .route("/files/{id}/xml", get(file_xml))
        .route("/files/{id}/certificate", post(certify).get(certificate))
        .route("/certificates", get(certificates))
}

#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelRequest {
    /// Completed BSDF scans of one sample.
    pub scan_ids: Vec<i64>,
    /// isotropic, quadrilateral, bilateral, bilateral-x or anisotropic; none: what the data show.
    #[serde(default)]
    pub symmetry: Option<String>,
}

#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ModelCreated {
    pub model: ModelRecord,
    pub job: JobRecord,
}

#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ModelView {
    pub model: ModelRecord,
    pub files: Vec<FileView>,
}

#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FileView {
    pub file: BsdfFileRecord,
    pub href: String,
    pub certified: bool,
}

#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct JobAccepted {
    pub job: JobRecord,
    pub href: String,
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct BsdfQuery {
    /// klems-full (default), klems-half, klems-quarter or ttree.
    pub basis: Option<String>,
    /// ttree: log2 of the resolution per axis (default 6).
    pub k: Option<u32>,
    /// ttree: culling tolerance.
    pub cull: Option<f64>,
    /// A stored scene's id (`POST /v1/scenes`): a tree refined only where the scene's light
    /// falls, and trees and Klems files (Radiance's profile) of the scene's components only.
    pub scene: Option<i64>,
    /// Klems: `radiance` (default) or `window` (WINDOW's engine and the shading databases:
    /// Visible and Solar, all four components, Klems Full, the Material fields it reads).
    pub profile: Option<String>,
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct JobsQuery {
    /// One of JOB_STATES.
    pub state: Option<String>,
}

/// The symmetries a fit may be told, by the names the document lists (the CLI's aliases, such
/// as `iso`, are the CLI's).
pub const SYMMETRIES: [&str; 5] = [
    "isotropic",
    "quadrilateral",
    "bilateral",
    "bilateral-x",
    "anisotropic",
];

/// The states a job is in.
pub const JOB_STATES: [&str; 4] = ["queued", "running", "done", "failed"];

fn not_found(what: &'static str, id: i64) -> ApiError {
    ApiError::NotFound {
        what,
        id: id.to_string(),
    }
}

#[utoipa::path(post, path = "/v1/models", operation_id = "createModel", tag = "models",
    security(("bearer" = ["operate"])), request_body = ModelRequest,
    responses((status = 202, body = ModelCreated), (status = 422, body = super::Problem)))]
pub async fn create(
    State(app): State<App>,
    caller: Caller,
    body: ApiJson<ModelRequest>,
) -> Result<Response, ApiError> {
    caller.require(Scope::Operate)?;
    let req = body.value;
    if req.scan_ids.is_empty() || req.scan_ids.len() > 100 {
        return Err(ApiError::invalid("/scan_ids", "1 to 100 scan ids"));
    }
    if let Some(s) = &req.symmetry
        && !SYMMETRIES.contains(&s.as_str())
    {
        return Err(ApiError::invalid(
            "/symmetry",
            "one of isotropic, quadrilateral, bilateral, bilateral-x, anisotropic",
        ));
    }
    let mut sample = None;
    for (i, &id) in req.scan_ids.iter().enumerate() {
        let pointer = format!("/scan_ids/{i}");
        let Some(scan) = app.store.get_scan(id).await? else {
            return Err(ApiError::missing(
                pointer,
                format!("scan {id} does not exist"),
            ));
        };
        if scan.kind != "bsdf" || scan.state != ScanState::Completed {
            return Err(ApiError::unsatisfiable(
                pointer,
                format!(
                    "scan {id} is a {} scan, {}: only completed BSDF scans are fitted",
                    scan.kind, scan.state
                ),
            ));
        }
        if i > 0 && scan.sample_id != sample {
            return Err(ApiError::unsatisfiable(
                pointer,
                "the scans are of different samples",
            ));
        }
        sample = scan.sample_id;
    }
    let (model, job) = app
        .store
        .create_model(
            sample,
            &req.scan_ids,
            req.symmetry.as_deref(),
            &serde_json::to_value(&req).unwrap_or_default(),
        )
        .await?;
    let location = format!("/v1/models/{}", model.id);
    let mut r = (StatusCode::ACCEPTED, Json(ModelCreated { model, job })).into_response();
    if let Ok(v) = HeaderValue::from_str(&location) {
        r.headers_mut().insert(header::LOCATION, v);
    }
    Ok(r)
}

#[utoipa::path(get, path = "/v1/models", operation_id = "listModels", tag = "models",
    security(("bearer" = ["read"])), responses((status = 200, body = Vec<ModelRecord>)))]
pub async fn list(
    State(app): State<App>,
    caller: Caller,
) -> Result<Json<Vec<ModelRecord>>, ApiError> {
    caller.require(Scope::Read)?;
    Ok(Json(app.store.list_models(Page::ALL).await?))
}

#[utoipa::path(get, path = "/v1/models/{id}", operation_id = "getModel", tag = "models",
    security(("bearer" = ["read"])), responses((status = 200, body = ModelView)))]
pub async fn get_one(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Json<ModelView>, ApiError> {
    caller.require(Scope::Read)?;
    let model = app
        .store
        .get_model(id)
        .await?
        .ok_or(not_found("model", id))?;
    let certified = app.store.certified_files_of(id).await?;
    let files = app
        .store
        .bsdf_files_of(id)
        .await?
        .into_iter()
        .map(|f| FileView {
            href: format!("/v1/files/{}", f.id),
            certified: certified.contains(&f.id),
            file: f,
        })
        .collect();
    Ok(Json(ModelView { model, files }))
}

#[utoipa::path(get, path = "/v1/models/{id}/model.gmod", operation_id = "getModelGmod", tag = "models",
    security(("bearer" = ["read"])),
    responses((status = 200, content_type = "application/octet-stream", description = "the fitted model file")))]
pub async fn gmod(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Response, ApiError> {
    caller.require(Scope::Read)?;
    let bytes = app
        .store
        .model_gmod(id)
        .await?
        .ok_or(not_found("fitted model", id))?;
    let mut r = bytes.into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/octet-stream"),
    );
    Ok(r)
}

fn accepted(job: JobRecord) -> Response {
    let href = format!("/v1/jobs/{}", job.id);
    let mut r = (
        StatusCode::ACCEPTED,
        Json(JobAccepted {
            job,
            href: href.clone(),
        }),
    )
        .into_response();
    if let Ok(v) = HeaderValue::from_str(&href) {
        r.headers_mut().insert(header::LOCATION, v);
    }
    r.headers_mut()
        .insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
    r
}

/// `If-None-Match` matches this strong ETag (or `*`).
pub(crate) fn none_match(headers: &HeaderMap, etag: &str) -> bool {
    headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').map(str::trim).any(|t| t == etag || t == "*"))
}

/// Standard base64 with padding (RFC 4648), for `Content-Digest`.
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            if i <= c.len() {
                out.push(A[(n >> shift) as usize & 63] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// The Content-Digest header (RFC 9530) of bytes whose SHA-256 is `sha256_hex`.
pub fn content_digest(sha256_hex: &str) -> String {
    format!("sha-256=:{}:", base64(&hex_bytes(sha256_hex)))
}

fn hex_bytes(hex: &str) -> Vec<u8> {
    (0..hex.len() / 2)
        .filter_map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).ok())
        .collect()
}

/// The bytes of a generated file with its validators.
async fn serve_file(
    app: &App,
    f: &BsdfFileRecord,
    headers: &HeaderMap,
) -> Result<Response, ApiError> {
    let etag = format!("\"{}\"", f.sha256);
    let mut r = if none_match(headers, &etag) {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        let bytes = app
            .store
            .bsdf_file_bytes(f.id)
            .await?
            .ok_or(not_found("file", f.id))?;
        let mut r = bytes.into_response();
        r.headers_mut().insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/xml"),
        );
        r
    };
    let h = r.headers_mut();
    for (name, value) in [
        (header::ETAG.as_str(), etag.clone()),
        ("content-digest", content_digest(&f.sha256)),
        (
            header::CACHE_CONTROL.as_str(),
            "private, max-age=31536000, immutable".into(),
        ),
        (
            header::LINK.as_str(),
            format!("</v1/files/{}>; rel=\"describedby\"", f.id),
        ),
        ("gonio-file-id", f.id.to_string()),
        (
            "gonio-qa",
            if f.qa_passed { "passed" } else { "failed" }.into(),
        ),
    ] {
        if let (Ok(n), Ok(v)) = (
            axum::http::HeaderName::from_bytes(name.as_bytes()),
            HeaderValue::from_str(&value),
        ) {
            h.insert(n, v);
        }
    }
    Ok(r)
}

#[utoipa::path(get, path = "/v1/models/{id}/bsdf", operation_id = "getModelBsdf", tag = "models",
    security(("bearer" = ["read"])), params(BsdfQuery),
    responses((status = 200, content_type = "application/xml", description = "the file; ETag = its SHA-256"),
              (status = 202, body = JobAccepted), (status = 304), (status = 409, body = super::Problem)))]
pub async fn bsdf(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
    Query(q): Query<BsdfQuery>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    caller.require(Scope::Read)?;
    let request = BsdfRequest::from_query(
        q.basis.as_deref(),
        q.k,
        q.cull,
        q.scene.map(|s| s.to_string()),
        q.profile.as_deref(),
    )
    .map_err(|e| {
        let reason = crate::plan::FieldError::new(e.parameter, e.detail);
        if e.across {
            ApiError::Unsatisfiable(vec![reason])
        } else {
            ApiError::BadParameter(reason)
        }
    })?;
    let model = app
        .store
        .get_model(id)
        .await?
        .ok_or(not_found("model", id))?;
    if let Some(sid) = request.scene
        && app.store.get_scene(sid).await?.is_none()
    {
        return Err(ApiError::missing(
            "scene",
            format!("scene {sid} does not exist (POST /v1/scenes stores one)"),
        ));
    }
    let key = request.key();
    if let Some(f) = app.store.bsdf_file(id, &key).await? {
        return serve_file(&app, &f, &headers).await;
    }
    if request.profile == Some(gonio_workers::bsdf::Profile::Window)
        && let Some(sid) = model.sample_id
        && let Some(sample) = app.store.get_sample(sid).await?
    {
        // WINDOW's Material fields come from the sample record: say now which are missing.
        let missing = gonio_core::window::missing_material(&gonio_workers::bsdf::sample_material(
            &sample.sample,
        ));
        if !missing.is_empty() {
            return Err(ApiError::Unsatisfiable(
                missing
                    .iter()
                    .map(|(f, why)| {
                        crate::plan::FieldError::new(
                            "/profile",
                            format!(
                                "sample {sid}: {} {why} ({}): a WINDOW file needs it; record the sample \
                                 with {} (POST /v1/samples) and fit its scans, or write the file with \
                                 gonio klems --profile window {}",
                                f.field, f.what, f.field, f.flag
                            ),
                        )
                    })
                    .collect(),
            ));
        }
    }
    match model.state.as_str() {
        "ready" => {}
        "failed" => {
            return Err(ApiError::Conflict(format!(
                "model {id} failed to fit: {}",
                model.reason.unwrap_or_default()
            )));
        }
        _ => {
            return Err(ApiError::Conflict(format!(
                "model {id} is still fitting; ask again when GET /v1/models/{id} shows it ready"
            )));
        }
    }
    let job = app
        .store
        .enqueue_generate(
            id,
            &key,
            &serde_json::to_value(&request).unwrap_or_default(),
        )
        .await?;
    match job.state.as_str() {
        "failed" => Err(ApiError::JobFailed {
            job: job.id,
            reason: job.reason.unwrap_or_default(),
        }),
        "done" => match app.store.bsdf_file(id, &key).await? {
            Some(f) => serve_file(&app, &f, &headers).await,
            None => Err(ApiError::Internal(format!(
                "job {} is done without its file",
                job.id
            ))),
        },
        _ => Ok(accepted(job)),
    }
}

#[utoipa::path(get, path = "/v1/jobs", operation_id = "listJobs", tag = "jobs",
    security(("bearer" = ["read"])), params(JobsQuery), responses((status = 200, body = Vec<JobRecord>)))]
pub async fn jobs(
    State(app): State<App>,
    caller: Caller,
    Query(q): Query<JobsQuery>,
) -> Result<Json<Vec<JobRecord>>, ApiError> {
    caller.require(Scope::Read)?;
    if let Some(s) = &q.state
        && !JOB_STATES.contains(&s.as_str())
    {
        return Err(ApiError::BadParameter(crate::plan::FieldError::new(
            "state",
            format!("{s:?} is not one of {}", JOB_STATES.join(", ")),
        )));
    }
    Ok(Json(
        app.store
            .list_jobs(q.state.as_deref(), Page::newest(None, 500))
            .await?,
    ))
}

#[utoipa::path(get, path = "/v1/jobs/{id}", operation_id = "getJob", tag = "jobs",
    security(("bearer" = ["read"])), responses((status = 200, body = JobRecord)))]
pub async fn job(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Json<JobRecord>, ApiError> {
    caller.require(Scope::Read)?;
    Ok(Json(
        app.store.get_job(id).await?.ok_or(not_found("job", id))?,
    ))
}

/// Queues a failed fit or generate job again (operate scope): the same job, so the model and the
/// canonical request (and the file's unique key) stay; its attempts go on. 409 when the job has
/// not failed.
#[utoipa::path(post, path = "/v1/jobs/{id}/retry", operation_id = "retryJob", tag = "jobs",
    security(("bearer" = ["operate"])), params(("id" = i64, Path, description = "the job's id")),
    responses((status = 202, body = JobRecord), (status = 403, body = super::Problem),
        (status = 404, body = super::Problem), (status = 409, body = super::Problem)))]
pub async fn retry(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<(StatusCode, Json<JobRecord>), ApiError> {
    caller.require(Scope::Operate)?;
    let job = app.store.get_job(id).await?.ok_or(not_found("job", id))?;
    match app.store.retry_job(id).await? {
        Some(j) => {
            tracing::info!(job = id, attempts = j.attempts, "job queued again");
            Ok((StatusCode::ACCEPTED, Json(j)))
        }
        None => Err(ApiError::Conflict(format!(
            "job {id} is {}; only a failed job can be retried",
            job.state
        ))),
    }
}

#[utoipa::path(get, path = "/v1/files/{id}", operation_id = "getFile", tag = "files",
    security(("bearer" = ["read"])), responses((status = 200, body = FileView)))]
pub async fn file(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Json<FileView>, ApiError> {
    caller.require(Scope::Read)?;
    let f = app
        .store
        .bsdf_file_by_id(id)
        .await?
        .ok_or(not_found("file", id))?;
    let certified = app.store.certificate_of(id).await?.is_some();
    Ok(Json(FileView {
        href: format!("/v1/files/{id}/xml"),
        file: f,
        certified,
    }))
}

#[utoipa::path(get, path = "/v1/files/{id}/xml", operation_id = "getFileXml", tag = "files",
    security(("bearer" = ["read"])),
    responses((status = 200, content_type = "application/xml", description = "the file; ETag = its SHA-256"), (status = 304)))]
pub async fn file_xml(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    caller.require(Scope::Read)?;
    let f = app
        .store
        .bsdf_file_by_id(id)
        .await?
        .ok_or(not_found("file", id))?;
    serve_file(&app, &f, &headers).await
}

fn certificate_file(c: &CertificateRecord) -> CertificateFile {
    CertificateFile {
        certificate: c.body.clone(),
        signature: SignatureBlock {
            algorithm: "Ed25519".into(),
            key_id: c.key_id.clone(),
            public_key_hex: c.body["signer"]["public_key_hex"]
                .as_str()
                .unwrap_or_default()
                .into(),
            value_hex: c.signature_hex.clone(),
        },
    }
}

/// What a certificate says about where a file came from.
async fn provenance(app: &App, f: &BsdfFileRecord) -> Result<serde_json::Value, ApiError> {
    let model = app
        .store
        .get_model(f.model_id)
        .await?
        .ok_or(not_found("model", f.model_id))?;
    let sample = match model.sample_id {
        Some(s) => app.store.get_sample(s).await?,
        None => None,
    };
    let mut scans = Vec::new();
    let mut instruments = std::collections::BTreeMap::new();
    let mut calibrations = std::collections::BTreeMap::new();
    for &sid in &model.scan_ids {
        let Some(s) = app.store.get_scan(sid).await? else {
            continue;
        };
        let plan = serde_json::to_string(&s.plan).unwrap_or_default();
        scans.push(serde_json::json!({
            "id": s.id, "instrument_id": s.instrument_id, "points": s.points_done,
            "plan_sha256": gonio_store::sha256_hex(plan.as_bytes()), "plan": s.plan,
            "started_ms": s.started_ms, "finished_ms": s.finished_ms,
            // What its currents were normalised with, and where that came from.
            "calibration": s.calibration,
        }));
        if let Some(cid) = s.calibration_scan_id
            && !calibrations.contains_key(&cid)
            && let Some(c) = app.store.get_scan(cid).await?
        {
            calibrations.insert(
                cid,
                serde_json::json!({
                    "scan_id": c.id, "instrument_id": c.instrument_id, "plan": c.plan,
                    "state": c.state, "finished_ms": c.finished_ms, "calibration": c.calibration,
                }),
            );
        }
        if let Some(i) = app.store.get_instrument(&s.instrument_id).await? {
            instruments.insert(
                i.id.clone(),
                serde_json::json!({
                    "id": i.id, "kind": i.kind, "port": i.port, "settings": i.settings,
                }),
            );
        }
    }
    let scene = match f.request.get("scene").and_then(|s| s.as_i64()) {
        None => serde_json::Value::Null,
        Some(sid) => match app.store.get_scene(sid).await? {
            Some(s) => serde_json::json!({"id": s.id, "name": s.name, "sha256": s.sha256,
                                          "profile_toml": s.profile_toml}),
            None => serde_json::json!({"id": sid}),
        },
    };
    Ok(serde_json::json!({
        "sample": sample,
        "scans": scans,
        "instruments": instruments.into_values().collect::<Vec<_>>(),
        // The calibration scans the scans reference, each with what it measured.
        "calibrations": calibrations.into_values().collect::<Vec<_>>(),
        "model": {
            "id": model.id, "gmod_sha256": model.gmod_sha256, "symmetry_requested": model.symmetry,
            "points": model.points, "fit_report": model.fit_report, "metadata": model.metadata,
        },
        "settings": {"fit": {"symmetry": model.symmetry, "defaults": "gonio_core::fit::FitSettings::default"},
                     "generate": f.request},
        // The scene the file was limited to, as stored.
        "scene": scene,
        // Components the file holds that were not measured (a WINDOW file from one measured
        // side), each with how it was derived.
        "derived": f.errors.get("derived").cloned().unwrap_or_else(|| serde_json::json!([])),
        "software": {"name": "gonio", "version": env!("CARGO_PKG_VERSION")},
    }))
}

#[utoipa::path(post, path = "/v1/files/{id}/certificate", operation_id = "certifyFile", tag = "files",
    security(("bearer" = ["certify"])),
    responses((status = 201, body = CertificateFile), (status = 409, body = super::Problem),
              (status = 503, body = super::Problem)))]
pub async fn certify(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Response, ApiError> {
    let who = caller.require(Scope::Certify)?.name.clone();
    let Some(key) = app.key.clone() else {
        return Err(ApiError::NotConfigured(
            "this service has no signing key (set signing_key in gonio.toml)".into(),
        ));
    };
    let f = app
        .store
        .bsdf_file_by_id(id)
        .await?
        .ok_or(not_found("file", id))?;
    if app.store.certificate_of(id).await?.is_some() {
        return Err(ApiError::Conflict(format!(
            "file {id} is already certified (GET /v1/files/{id}/certificate)"
        )));
    }
    if !f.qa_passed {
        let failed: Vec<String> = f.qa["gate"]["checks"]
            .as_array()
            .map(|checks| {
                checks
                    .iter()
                    .filter(|c| c["passed"] != true)
                    .map(|c| {
                        format!(
                            "{}: {}",
                            c["name"].as_str().unwrap_or("?"),
                            c["detail"].as_str().unwrap_or("")
                        )
                    })
                    .collect()
            })
            .unwrap_or_default();
        return Err(ApiError::CertificationRefused(failed));
    }
    let body = serde_json::json!({
        "format": CERTIFICATE_FORMAT,
        "file": {"id": f.id, "sha256": f.sha256, "size_bytes": f.size_bytes, "media_type": "application/xml",
                 "request": f.request_key, "generated_ms": f.created_ms, "run_ms": f.run_ms},
        "provenance": provenance(&app, &f).await?,
        "qa": f.qa,
        "errors": f.errors,
        "certified_by": who,
        "signer": {"key_id": gonio_workers::certify::key_id(&key.verifying()),
                   "public_key_hex": gonio_workers::certify::public_key_hex(&key.verifying())},
        "certified_ms": gonio_store::now_ms(),
    });
    let signed = key.sign(&body);
    let stored = app
        .store
        .put_certificate(
            id,
            &f.sha256,
            &signed.certificate,
            &signed.signature.value_hex,
            &signed.signature.key_id,
            &who,
        )
        .await?;
    if stored.is_none() {
        return Err(ApiError::Conflict(format!(
            "file {id} is already certified"
        )));
    }
    Ok((StatusCode::CREATED, Json(signed)).into_response())
}

#[utoipa::path(get, path = "/v1/files/{id}/certificate", operation_id = "getFileCertificate", tag = "files",
    security(("bearer" = ["read"])), responses((status = 200, body = CertificateFile)))]
pub async fn certificate(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Json<CertificateFile>, ApiError> {
    caller.require(Scope::Read)?;
    let c = app
        .store
        .certificate_of(id)
        .await?
        .ok_or(not_found("certificate of file", id))?;
    Ok(Json(certificate_file(&c)))
}

#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct CertifiedEntry {
    pub file_id: i64,
    pub file_sha256: String,
    pub key_id: String,
    pub certified_by: String,
    pub created_ms: i64,
    pub file_href: String,
    pub certificate_href: String,
}

#[utoipa::path(get, path = "/v1/certificates", operation_id = "listCertificates", tag = "files",
    security(("bearer" = ["read"])), responses((status = 200, body = Vec<CertifiedEntry>)))]
pub async fn certificates(
    State(app): State<App>,
    caller: Caller,
) -> Result<Json<Vec<CertifiedEntry>>, ApiError> {
    caller.require(Scope::Read)?;
    Ok(Json(
        app.store
            .list_certificates(Page::ALL)
            .await?
            .into_iter()
            .map(|c| CertifiedEntry {
                file_href: format!("/v1/files/{}/xml", c.file_id),
                certificate_href: format!("/v1/files/{}/certificate", c.file_id),
                file_id: c.file_id,
                file_sha256: c.file_sha256,
                key_id: c.key_id,
                certified_by: c.certified_by,
                created_ms: c.created_ms,
            })
            .collect(),
    ))
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (input, want) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(super::base64(input.as_bytes()), want);
        }
    }
}
