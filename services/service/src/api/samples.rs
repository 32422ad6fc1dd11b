//! Samples: the material metadata a BSDF XML file carries.

use super::Path;
use super::{ApiError, ApiJson, App, Caller};
use crate::auth::Scope;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::get;
use axum::{Json, Router};
use gonio_store::{NewSample, Page, Sample};

pub fn routes() -> Router<App> {
    Router::new()
        .route("/samples", get(list).post(create))
        .route("/samples/{id}", get(get_one))
}

fn validate(s: &NewSample) -> Result<(), ApiError> {
    let mut errors = vec![];
    for (field, v) in [
        ("name", &s.name),
        ("manufacturer", &s.manufacturer),
        ("product", &s.product),
        ("device_type", &s.device_type),
    ] {
        if !crate::plan::is_name(v) {
            errors.push(crate::plan::FieldError::new(
                format!("/{field}"),
                "1 to 200 characters, not only spaces, no control characters",
            ));
        }
    }
    if !(s.thickness_mm.is_finite() && s.thickness_mm > 0.0 && s.thickness_mm < 1000.0) {
        errors.push(crate::plan::FieldError::new(
            "/thickness_mm",
            format!("{} is outside (0, 1000) mm", s.thickness_mm),
        ));
    }
    if !(s.openness.is_finite() && (0.0..=1.0).contains(&s.openness)) {
        errors.push(crate::plan::FieldError::new(
            "/openness",
            format!("{} is outside 0..=1", s.openness),
        ));
    }
    if !gonio_core::window::DEVICE_TYPES.contains(&s.device_type.as_str()) {
        errors.push(crate::plan::FieldError::new(
            "/device_type",
            format!(
                "{:?} is not one of the LBNL schema's device types: {}",
                s.device_type,
                gonio_core::window::DEVICE_TYPES.join(", ")
            ),
        ));
    }
    if let Some(k) = s.conductivity_w_per_mk
        && !(k.is_finite() && k > 0.0 && k < 1000.0)
    {
        errors.push(crate::plan::FieldError::new(
            "/conductivity_w_per_mk",
            format!("{k} is outside (0, 1000) W/(m K)"),
        ));
    }
    for (field, v) in [
        ("emissivity_front", s.emissivity_front),
        ("emissivity_back", s.emissivity_back),
        ("tir", s.tir),
        ("permeability_factor", s.permeability_factor),
    ] {
        if let Some(v) = v
            && !(v.is_finite() && (0.0..=1.0).contains(&v))
        {
            errors.push(crate::plan::FieldError::new(
                format!("/{field}"),
                format!("{v} is outside 0..=1"),
            ));
        }
    }
    if errors.is_empty() {
        Ok(())
    } else {
        Err(ApiError::Invalid(errors))
    }
}

#[utoipa::path(get, path = "/v1/samples", operation_id = "listSamples", tag = "samples",
    security(("bearer" = ["read"])), responses((status = 200, body = Vec<Sample>)))]
pub async fn list(State(app): State<App>, caller: Caller) -> Result<Json<Vec<Sample>>, ApiError> {
    caller.require(Scope::Read)?;
    Ok(Json(app.store.list_samples(Page::ALL).await?))
}

#[utoipa::path(post, path = "/v1/samples", operation_id = "createSample", tag = "samples",
    security(("bearer" = ["operate"])), request_body = NewSample,
    responses((status = 201, body = Sample), (status = 422, body = super::Problem)))]
pub async fn create(
    State(app): State<App>,
    caller: Caller,
    headers: axum::http::HeaderMap,
    body: ApiJson<NewSample>,
) -> Result<(StatusCode, Json<Sample>), ApiError> {
    let p = caller.require(Scope::Operate)?;
    validate(&body.value)?;
    let key = super::idempotency_key(&headers)?;
    let write = super::idempotency_write(p, key, "/v1/samples", &body.raw, 201);
    match app.store.create_sample(&body.value, write.as_ref()).await? {
        Ok(s) => Ok((StatusCode::CREATED, Json(s))),
        Err(found) => {
            if let Some(w) = &write {
                super::same_request(w, &found)?;
            }
            let id = found.response["sample_id"].as_i64().unwrap_or(-1);
            let s = app.store.get_sample(id).await?.ok_or(ApiError::NotFound {
                what: "sample",
                id: id.to_string(),
            })?;
            Ok((StatusCode::CREATED, Json(s)))
        }
    }
}

#[utoipa::path(get, path = "/v1/samples/{id}", operation_id = "getSample", tag = "samples",
    security(("bearer" = ["read"])), responses((status = 200, body = Sample), (status = 404, body = super::Problem)))]
pub async fn get_one(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Json<Sample>, ApiError> {
    caller.require(Scope::Read)?;
    app.store
        .get_sample(id)
        .await?
        .map(Json)
        .ok_or(ApiError::NotFound {
            what: "sample",
            id: id.to_string(),
        })
}
