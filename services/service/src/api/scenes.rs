//! Scenes: the scene profiles a file request can name (`scene=ID` on `GET /v1/models/{id}/bsdf`)
//! to get a tree refined only where the scene's light falls, and only the scene's components.
//! A profile is sent as the TOML `gonio scene` and `gonio ttree --scene` read
//! (`application/toml`), or as the same keys in JSON; either is checked by parsing it as the
//! CLI does, and kept as TOML.

use super::Path;
use super::{ApiError, App, Caller};
use crate::auth::Scope;
use crate::plan::FieldError;
use axum::extract::{Request, State};
use axum::http::{StatusCode, header};
use axum::routing::get;
use axum::{Json, Router};
use gonio_core::scene::{Scene, SceneErrorKind};
use gonio_store::{Page, SceneRecord};
use serde::{Deserialize, Serialize};

/// The largest profile accepted: an explicit list of a few thousand directions fits.
pub const MAX_PROFILE_BYTES: usize = 256 * 1024;

pub fn routes() -> Router<App> {
    Router::new()
        .route("/scenes", get(list).post(create))
        .route("/scenes/{id}", get(get_one))
}

/// A stored scene and what its profile says.
#[derive(Debug, Clone, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SceneView {
    pub id: i64,
    pub name: String,
    /// Radiance names of the components the scene uses (`tf`, `tb`, `rf`, `rb`).
    pub components: Vec<String>,
    pub bands: Vec<String>,
    pub margin_deg: f64,
    /// Distinct incident directions on the front and on the back side (after deduplication).
    pub front_directions: usize,
    pub back_directions: usize,
    /// Sun positions (or listed directions) before deduplication.
    pub samples: usize,
    pub sha256: String,
    pub created_ms: i64,
    /// The profile as stored (TOML).
    pub profile_toml: String,
}

/// The profile of a stored scene, parsed; a stored profile always parses (it was checked).
pub fn parse(record: &SceneRecord) -> Result<Scene, ApiError> {
    Scene::from_toml_str(&record.profile_toml)
        .map_err(|e| ApiError::Internal(format!("scene {}: {e}", record.id)))
}

fn view(record: SceneRecord) -> Result<SceneView, ApiError> {
    use gonio_core::geom::Side;
    let s = parse(&record)?;
    Ok(SceneView {
        id: record.id,
        name: record.name,
        components: s
            .components
            .iter()
            .map(|c| c.radiance_name().to_string())
            .collect(),
        bands: s.bands.clone(),
        margin_deg: s.margin_deg,
        front_directions: s.weighted_directions(Side::Front).len(),
        back_directions: s.weighted_directions(Side::Back).len(),
        samples: s.sample_count,
        sha256: record.sha256,
        created_ms: record.created_ms,
        profile_toml: record.profile_toml,
    })
}

/// The profile text of a request: TOML as sent, or JSON written as TOML.
fn profile_text(content_type: &str, raw: &[u8]) -> Result<String, ApiError> {
    let refused = |detail: String| ApiError::Invalid(vec![FieldError::new("", detail)]);
    if content_type.starts_with("application/toml") {
        return String::from_utf8(raw.to_vec())
            .map_err(|_| refused("the profile is not UTF-8 text".into()));
    }
    if content_type.starts_with("application/json") {
        let v: serde_json::Value = super::problem::parse_json(raw)?;
        if !v.is_object() {
            return Err(refused(
                "a scene profile: an object with name, and site, facade and hours, or direction"
                    .into(),
            ));
        }
        return toml::to_string(&v).map_err(|e| refused(format!("not a scene profile: {e}")));
    }
    Err(ApiError::UnsupportedMediaType)
}

#[utoipa::path(post, path = "/v1/scenes", operation_id = "createScene", tag = "scenes",
    request_body(description = "a scene profile: gonio's scene TOML, or the same keys as JSON",
                 content((String = "application/toml"), (Object = "application/json"))),
    responses((status = 201, body = SceneView), (status = 401, body = super::Problem),
              (status = 403, body = super::Problem), (status = 413, body = super::Problem),
              (status = 415, body = super::Problem), (status = 422, body = super::Problem)),
    security(("bearer" = ["operate"])))]
pub async fn create(
    State(app): State<App>,
    caller: Caller,
    req: Request,
) -> Result<(StatusCode, Json<SceneView>), ApiError> {
    let p = caller.require(Scope::Operate)?.clone();
    let headers = req.headers().clone();
    let content_type = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    let raw = axum::body::to_bytes(req.into_body(), MAX_PROFILE_BYTES)
        .await
        .map_err(|_| ApiError::TooLarge(MAX_PROFILE_BYTES))?;
    let text = profile_text(&content_type, &raw)?;
    let scene = Scene::from_toml_str(&text).map_err(|e| {
        let at = if e.line > 0 {
            format!("line {}: ", e.line)
        } else {
            String::new()
        };
        let reason = vec![FieldError::new("", format!("{at}{}", e.kind))];
        // Rules across keys, which the profile's schema cannot state.
        match e.kind {
            SceneErrorKind::HoursReversed { .. } | SceneErrorKind::NeverSunlit => {
                ApiError::Unsatisfiable(reason)
            }
            _ => ApiError::Invalid(reason),
        }
    })?;
    if !crate::plan::is_name(&scene.name) {
        return Err(ApiError::invalid(
            "/name",
            "1 to 200 characters, not only spaces, no control characters",
        ));
    }
    let key = super::idempotency_key(&headers)?;
    let write = super::idempotency_write(&p, key, "/v1/scenes", &raw, 201);
    let record = match app
        .store
        .create_scene(&scene.name, &text, write.as_ref())
        .await?
    {
        Ok(r) => r,
        Err(found) => {
            if let Some(w) = &write {
                super::same_request(w, &found)?;
            }
            let id = found.response["scene_id"].as_i64().unwrap_or(-1);
            app.store.get_scene(id).await?.ok_or(ApiError::NotFound {
                what: "scene",
                id: id.to_string(),
            })?
        }
    };
    tracing::info!(scene_id = record.id, name = %record.name, "scene stored");
    Ok((StatusCode::CREATED, Json(view(record)?)))
}

#[utoipa::path(get, path = "/v1/scenes", operation_id = "listScenes", tag = "scenes",
    responses((status = 200, body = Vec<SceneView>), (status = 401, body = super::Problem),
              (status = 403, body = super::Problem)),
    security(("bearer" = ["read"])))]
pub async fn list(
    State(app): State<App>,
    caller: Caller,
) -> Result<Json<Vec<SceneView>>, ApiError> {
    caller.require(Scope::Read)?;
    let scenes = app.store.list_scenes(Page::ALL).await?;
    Ok(Json(
        scenes.into_iter().map(view).collect::<Result<_, _>>()?,
    ))
}

#[utoipa::path(get, path = "/v1/scenes/{id}", operation_id = "getScene", tag = "scenes",
    params(("id" = i64, Path, description = "the scene's id")),
    responses((status = 200, body = SceneView), (status = 401, body = super::Problem),
              (status = 403, body = super::Problem), (status = 404, body = super::Problem)),
    security(("bearer" = ["read"])))]
pub async fn get_one(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Json<SceneView>, ApiError> {
    caller.require(Scope::Read)?;
    let record = app.store.get_scene(id).await?.ok_or(ApiError::NotFound {
        what: "scene",
        id: id.to_string(),
    })?;
    Ok(Json(view(record)?))
}
