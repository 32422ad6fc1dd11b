//! Tokens, created by an admin. The secret is in the answer once and never again.

use super::{ApiError, ApiJson, App, Caller};
use crate::auth::{self, Scope};
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::post;
use axum::{Json, Router};
use serde::{Deserialize, Serialize};

pub fn routes() -> Router<App> {
    Router::new().route("/tokens", post(create))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TokenRequest {
    pub name: String,
    pub scopes: Vec<Scope>,
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct TokenCreated {
    pub id: i64,
    pub name: String,
    pub scopes: Vec<Scope>,
    pub token: String,
}

#[utoipa::path(post, path = "/v1/tokens", request_body = TokenRequest,
    responses((status = 201, body = TokenCreated), (status = 403, body = super::Problem)))]
pub async fn create(
    State(app): State<App>,
    caller: Caller,
    body: ApiJson<TokenRequest>,
) -> Result<(StatusCode, Json<TokenCreated>), ApiError> {
    caller.require(Scope::Admin)?;
    let TokenRequest { name, scopes } = body.value;
    if scopes.is_empty() {
        return Err(ApiError::invalid("/scopes", "at least one scope"));
    }
    let (id, token) = auth::create_token(&app.store, &name, &scopes)
        .await
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok((
        StatusCode::CREATED,
        Json(TokenCreated {
            id,
            name,
            scopes,
            token,
        }),
    ))
}
