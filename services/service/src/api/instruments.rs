//! Instruments: what is configured, its state, and homing.

use super::Path;
use super::{ApiError, App, Caller};
use crate::auth::Scope;
use crate::instruments::LabError;
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::{get, post};
use axum::{Json, Router};
use gonio_store::InstrumentRecord;

pub fn routes() -> Router<App> {
    Router::new()
        .route("/instruments", get(list))
        .route("/instruments/{id}", get(get_one))
        .route("/instruments/{id}/home", post(home))
}

#[utoipa::path(get, path = "/v1/instruments", operation_id = "listInstruments", tag = "instruments",
    security(("bearer" = ["read"])), responses((status = 200, body = Vec<InstrumentRecord>)))]
pub async fn list(
    State(app): State<App>,
    caller: Caller,
) -> Result<Json<Vec<InstrumentRecord>>, ApiError> {
    caller.require(Scope::Read)?;
    Ok(Json(app.store.list_instruments().await?))
}

#[utoipa::path(get, path = "/v1/instruments/{id}", operation_id = "getInstrument", tag = "instruments",
    security(("bearer" = ["read"])), responses((status = 200, body = InstrumentRecord), (status = 404, body = super::Problem)))]
pub async fn get_one(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<Json<InstrumentRecord>, ApiError> {
    caller.require(Scope::Read)?;
    app.store
        .get_instrument(&id)
        .await?
        .map(Json)
        .ok_or(ApiError::NotFound {
            what: "instrument",
            id,
        })
}

/// Homes every axis of an idle instrument (a meter has none: it is a no-op there).
#[utoipa::path(post, path = "/v1/instruments/{id}/home", operation_id = "homeInstrument", tag = "instruments",
    security(("bearer" = ["operate"])),
    responses((status = 200, body = InstrumentRecord), (status = 409, body = super::Problem)))]
pub async fn home(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<String>,
) -> Result<(StatusCode, Json<InstrumentRecord>), ApiError> {
    caller.require(Scope::Operate)?;
    match app.lab.home(&id).await {
        Ok(()) => {}
        Err(LabError::Unknown(id)) => {
            return Err(ApiError::NotFound {
                what: "instrument",
                id,
            });
        }
        Err(e @ LabError::Busy(_)) => return Err(ApiError::Conflict(e.to_string())),
        Err(e) => return Err(ApiError::Conflict(e.to_string())),
    }
    let rec = app
        .store
        .get_instrument(&id)
        .await?
        .ok_or(ApiError::NotFound {
            what: "instrument",
            id,
        })?;
    Ok((StatusCode::OK, Json(rec)))
}
