//! Scan data out of the store: JSON (every point, in order), pab-opto files (one per incident
//! direction and component, as gonio-core writes them), and CSV for meter logs. Exports of a
//! final scan are immutable and carry a strong ETag, the SHA-256 of the body.

use super::Path;
use super::{ApiError, App, Caller};
use crate::auth::Scope;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use gonio_core::component::Component;
use gonio_core::measure::{Colorimetry, IncidentScan, Repairs};
use gonio_core::pabopto::{ValueFormat, write_pabopto};
use gonio_store::{BsdfPoint, ChunkPoints, MeterReading, ScanRecord, incident_groups};
use serde::{Deserialize, Serialize};

pub fn routes() -> Router<App> {
    Router::new()
        .route("/scans/{id}/data", get(json))
        .route("/scans/{id}/data/pabopto", get(pabopto_list))
        .route("/scans/{id}/data/pabopto/{name}", get(pabopto_file))
        .route("/scans/{id}/data/csv", get(csv))
        .route("/artifacts/{sha256}", get(artifact))
}

#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ScanData {
    pub scan: ScanRecord,
    pub chunks: i64,
    pub bsdf_points: Vec<BsdfPoint>,
    pub meter_readings: Vec<MeterReading>,
}

#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct PaboptoEntry {
    pub name: String,
    pub incident_index: u32,
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    /// Radiance's name of the component: rf, rb, tf or tb.
    pub component: String,
    pub points: usize,
    pub href: String,
}

async fn load(
    app: &App,
    id: i64,
) -> Result<(ScanRecord, Vec<BsdfPoint>, Vec<MeterReading>, i64), ApiError> {
    let scan = app.store.get_scan(id).await?.ok_or(ApiError::NotFound {
        what: "scan",
        id: id.to_string(),
    })?;
    let chunks = app.store.chunks(id).await?;
    let (mut bsdf, mut meter) = (vec![], vec![]);
    for c in &chunks {
        match &c.points {
            ChunkPoints::Bsdf(p) => bsdf.extend_from_slice(p),
            ChunkPoints::Meter(p) => meter.extend_from_slice(p),
        }
    }
    Ok((scan, bsdf, meter, chunks.len() as i64))
}

/// An export. Of a final scan it is immutable: kept as a content-addressed artifact, sent with
/// its strong ETag (the SHA-256) and its artifact address, and `If-None-Match` gets a 304.
async fn export(
    app: &App,
    scan: &ScanRecord,
    media: &'static str,
    body: Vec<u8>,
    headers: &HeaderMap,
) -> Result<Response, ApiError> {
    let final_scan = scan.state.is_final();
    let sha = gonio_store::sha256_hex(&body);
    let etag = format!("\"{sha}\"");
    if final_scan {
        app.store
            .put_artifact(media, &format!("scan {} export", scan.id), &body)
            .await?;
        if headers
            .get(header::IF_NONE_MATCH)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v == etag)
        {
            return Ok(StatusCode::NOT_MODIFIED.into_response());
        }
    }
    let mut r = body.into_response();
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(media));
    if final_scan {
        if let Ok(v) = HeaderValue::from_str(&etag) {
            r.headers_mut().insert(header::ETAG, v);
        }
        if let Ok(v) = HeaderValue::from_str(&format!("/v1/artifacts/{sha}")) {
            r.headers_mut().insert(header::CONTENT_LOCATION, v);
        }
    }
    Ok(r)
}

/// An immutable artifact by its SHA-256.
#[utoipa::path(get, path = "/v1/artifacts/{sha256}", operation_id = "getArtifact", tag = "data",
    security(("bearer" = ["read"])),
    responses((status = 200, description = "the bytes, with ETag = the SHA-256"), (status = 304), (status = 404, body = super::Problem)))]
pub async fn artifact(
    State(app): State<App>,
    caller: Caller,
    Path(sha256): Path<String>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    caller.require(Scope::Read)?;
    let a = app
        .store
        .get_artifact(&sha256)
        .await?
        .ok_or(ApiError::NotFound {
            what: "artifact",
            id: sha256.clone(),
        })?;
    let etag = format!("\"{}\"", a.sha256);
    if headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v == etag)
    {
        return Ok(StatusCode::NOT_MODIFIED.into_response());
    }
    let mut r = a.bytes.into_response();
    let h = r.headers_mut();
    if let Ok(v) = HeaderValue::from_str(&a.media_type) {
        h.insert(header::CONTENT_TYPE, v);
    }
    if let Ok(v) = HeaderValue::from_str(&etag) {
        h.insert(header::ETAG, v);
    }
    h.insert(
        header::CACHE_CONTROL,
        HeaderValue::from_static("public, max-age=31536000, immutable"),
    );
    Ok(r)
}

#[utoipa::path(get, path = "/v1/scans/{id}/data", operation_id = "getScanData", tag = "data",
    security(("bearer" = ["read"])), responses((status = 200, body = ScanData)))]
pub async fn json(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Json<ScanData>, ApiError> {
    caller.require(Scope::Read)?;
    let (scan, bsdf_points, meter_readings, chunks) = load(&app, id).await?;
    Ok(Json(ScanData {
        scan,
        chunks,
        bsdf_points,
        meter_readings,
    }))
}

/// The measured points grouped per (incident direction, component), in measured order.
fn file_name(incident: u32, c: Component) -> String {
    format!("incident{incident:03}-{}.dat", c.radiance_name())
}

#[utoipa::path(get, path = "/v1/scans/{id}/data/pabopto", operation_id = "listScanPaboptoFiles", tag = "data",
    security(("bearer" = ["read"])), responses((status = 200, body = Vec<PaboptoEntry>)))]
pub async fn pabopto_list(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Json<Vec<PaboptoEntry>>, ApiError> {
    caller.require(Scope::Read)?;
    let (_, points, _, _) = load(&app, id).await?;
    Ok(Json(
        incident_groups(&points)
            .into_iter()
            .map(|g| PaboptoEntry {
                name: file_name(g.incident_index, g.component),
                incident_index: g.incident_index,
                theta_in_deg: g.theta_in_deg,
                phi_in_deg: g.phi_in_deg,
                component: g.component.radiance_name().into(),
                points: g.points.len(),
                href: format!(
                    "/v1/scans/{id}/data/pabopto/{}",
                    file_name(g.incident_index, g.component)
                ),
            })
            .collect(),
    ))
}

#[utoipa::path(get, path = "/v1/scans/{id}/data/pabopto/{name}", operation_id = "getScanPaboptoFile", tag = "data",
    security(("bearer" = ["read"])),
    responses((status = 200, content_type = "text/plain", description = "a pab-opto file (BSDF values)")))]
pub async fn pabopto_file(
    State(app): State<App>,
    caller: Caller,
    Path((id, name)): Path<(i64, String)>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    caller.require(Scope::Read)?;
    let (scan, points, _, _) = load(&app, id).await?;
    let sample_name = match scan.sample_id {
        Some(s) => app.store.get_sample(s).await?.map(|s| s.sample.name),
        None => None,
    };
    let Some(group) = incident_groups(&points)
        .into_iter()
        .find(|g| file_name(g.incident_index, g.component) == name)
    else {
        return Err(ApiError::NotFound {
            what: "pab-opto file",
            id: name,
        });
    };
    let incident = IncidentScan {
        component: group.component,
        theta_in_deg: group.theta_in_deg,
        phi_in_deg: group.phi_in_deg,
        band: Default::default(),
        colorimetry: Colorimetry::CieY,
        points: group.points,
        metadata: vec![
            ("gonio_scan".into(), scan.id.to_string()),
            ("instrument".into(), scan.instrument_id.clone()),
        ],
        repairs: Repairs::default(),
        partial: false,
    };
    let mut body = Vec::new();
    write_pabopto(
        sample_name.as_deref(),
        &incident,
        ValueFormat::Bsdf,
        &mut body,
    )
    .map_err(|e| ApiError::Internal(e.to_string()))?;
    export(&app, &scan, "text/plain; charset=utf-8", body, &headers).await
}

#[utoipa::path(get, path = "/v1/scans/{id}/data/csv", operation_id = "getScanCsv", tag = "data",
    security(("bearer" = ["read"])),
    responses((status = 200, content_type = "text/csv", description = "meter readings: t_ms,value")))]
pub async fn csv(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    caller.require(Scope::Read)?;
    let (scan, _, meter, _) = load(&app, id).await?;
    let unit = match scan.kind.as_str() {
        "meter_log" => match app.lab.instrument(&scan.instrument_id).map(|c| c.kind) {
            Some(crate::instruments::InstrumentKind::IlluminanceMeter) => "illuminance_lx",
            _ => "luminance_cd_m2",
        },
        _ => {
            return Err(ApiError::Conflict(format!(
                "scan {id} is a {} scan; CSV is for meter logs (use /data or /data/pabopto)",
                scan.kind
            )));
        }
    };
    let mut body = format!("t_ms,{unit}\n");
    for r in &meter {
        body.push_str(&format!("{},{:e}\n", r.t_ms, r.value));
    }
    export(
        &app,
        &scan,
        "text/csv; charset=utf-8",
        body.into_bytes(),
        &headers,
    )
    .await
}
