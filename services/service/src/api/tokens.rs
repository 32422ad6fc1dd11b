//! Tokens, created, listed and revoked by an admin. The secret is in the creation's answer once
//! and never again; a revoked or expired token is refused at its next request, and an event
//! stream opened with it ends.

use super::Path;
use super::{ApiError, ApiJson, App, Caller};
use crate::auth::{self, Scope};
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::{delete, post};
use axum::{Json, Router};
use gonio_store::{Page, TokenRecord, now_ms};
use serde::{Deserialize, Serialize};

/// The longest life a token may be given: ten years.
pub const MAX_EXPIRES_IN_S: u64 = 10 * 365 * 24 * 3600;

pub fn routes() -> Router<App> {
    Router::new()
        .route("/tokens", post(create).get(list))
        .route("/tokens/{id}", delete(revoke))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TokenRequest {
    pub name: String,
    pub scopes: Vec<Scope>,
    /// Seconds until the token expires (1 to ten years); without it the token lives until it
    /// is revoked.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 315360000)]
    pub expires_in_s: Option<u64>,
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct TokenCreated {
    pub id: i64,
    pub name: String,
    pub scopes: Vec<Scope>,
    pub expires_ms: Option<i64>,
    pub token: String,
}

/// A token as listed: never its secret, only the secret's first characters.
#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct TokenView {
    pub id: i64,
    pub name: String,
    pub prefix: String,
    pub scopes: Vec<Scope>,
    pub created_ms: i64,
    pub expires_ms: Option<i64>,
    /// To the minute.
    pub last_used_ms: Option<i64>,
    pub revoked_ms: Option<i64>,
    /// active, expired or revoked.
    pub state: String,
}

impl TokenView {
    fn of(t: TokenRecord, now: i64) -> TokenView {
        let state = if t.revoked_ms.is_some() {
            "revoked"
        } else if t.live_at(now) {
            "active"
        } else {
            "expired"
        };
        TokenView {
            scopes: auth::scopes_of(&t),
            id: t.id,
            name: t.name,
            prefix: t.prefix,
            created_ms: t.created_ms,
            expires_ms: t.expires_ms,
            last_used_ms: t.last_used_ms,
            revoked_ms: t.revoked_ms,
            state: state.into(),
        }
    }
}

#[utoipa::path(post, path = "/v1/tokens", operation_id = "createToken", tag = "tokens",
    security(("bearer" = ["admin"])), request_body = TokenRequest,
    responses((status = 201, body = TokenCreated), (status = 403, body = super::Problem),
        (status = 422, body = super::Problem)))]
pub async fn create(
    State(app): State<App>,
    caller: Caller,
    body: ApiJson<TokenRequest>,
) -> Result<(StatusCode, Json<TokenCreated>), ApiError> {
    caller.require(Scope::Admin)?;
    let TokenRequest {
        name,
        scopes,
        expires_in_s,
    } = body.value;
    if !crate::plan::is_name(&name) {
        return Err(ApiError::invalid(
            "/name",
            "1 to 200 characters, not only spaces, no control characters",
        ));
    }
    if scopes.is_empty() {
        return Err(ApiError::invalid("/scopes", "at least one scope"));
    }
    let expires_ms = match expires_in_s {
        None => None,
        Some(s) if (1..=MAX_EXPIRES_IN_S).contains(&s) => Some(now_ms() + 1000 * s as i64),
        Some(s) => {
            return Err(ApiError::invalid(
                "/expires_in_s",
                format!("{s} is outside 1..={MAX_EXPIRES_IN_S} seconds"),
            ));
        }
    };
    let (id, token) = auth::create_token(&app.store, &name, &scopes, expires_ms)
        .await
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok((
        StatusCode::CREATED,
        Json(TokenCreated {
            id,
            name,
            scopes,
            expires_ms,
            token,
        }),
    ))
}

#[utoipa::path(get, path = "/v1/tokens", operation_id = "listTokens", tag = "tokens",
    security(("bearer" = ["admin"])),
    responses((status = 200, body = Vec<TokenView>), (status = 403, body = super::Problem)))]
pub async fn list(
    State(app): State<App>,
    caller: Caller,
) -> Result<Json<Vec<TokenView>>, ApiError> {
    caller.require(Scope::Admin)?;
    let now = now_ms();
    Ok(Json(
        app.store
            .list_tokens(Page::ALL)
            .await?
            .into_iter()
            .map(|t| TokenView::of(t, now))
            .collect(),
    ))
}

/// Revokes a token at once: its next request is refused, and event streams opened with it end.
/// Revoking a revoked token changes nothing.
#[utoipa::path(delete, path = "/v1/tokens/{id}", operation_id = "revokeToken", tag = "tokens",
    security(("bearer" = ["admin"])), params(("id" = i64, Path, description = "the token's id")),
    responses((status = 204, description = "revoked"), (status = 403, body = super::Problem),
        (status = 404, body = super::Problem)))]
pub async fn revoke(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<StatusCode, ApiError> {
    let me = caller.require(Scope::Admin)?;
    if me.token_id == id {
        // The console and scripts would lock themselves out mid-task; another admin token
        // (or `gonio token revoke` with one) can.
        return Err(ApiError::Conflict(format!(
            "token {id} is the one this request is made with; revoke it with another admin token"
        )));
    }
    if app.store.get_token(id).await?.is_none() {
        return Err(ApiError::NotFound {
            what: "token",
            id: id.to_string(),
        });
    }
    app.store.revoke_token(id).await?;
    // Open event streams check their token when woken.
    app.hub.notify_all();
    Ok(StatusCode::NO_CONTENT)
}
