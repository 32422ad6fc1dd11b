//! Scan plans: stored, validated, and dry-run (point count, time estimate, limit check).

use super::Path;
use super::{ApiError, ApiJson, App, Caller};
use crate::auth::Scope;
use crate::plan::{DryRun, PlanRequest};
use axum::extract::State;
use axum::http::StatusCode;
use axum::routing::{get, post};
use axum::{Json, Router};
use gonio_store::{Page, PlanRecord};

pub fn routes() -> Router<App> {
    Router::new()
        .route("/plans", get(list).post(create))
        .route("/plans/dry-run", post(dry_run))
        .route("/plans/{id}", get(get_one))
}

/// Validates a plan and runs it dry. What the schema states is refused with 422, what it cannot
/// (limits across fields, the instrument's kind, band and reach) with 409; both name the fields.
pub(crate) async fn check(app: &App, req: &PlanRequest) -> Result<DryRun, ApiError> {
    let mut errors = req.plan.validate("/plan");
    if !crate::plan::is_name(&req.name) {
        errors.push(crate::plan::FieldError::new(
            "/name",
            "a plan needs a name: 1 to 200 characters, not only spaces, no control characters",
        ));
    }
    if !errors.is_empty() {
        return Err(ApiError::Invalid(errors));
    }
    let mut conflicts = req.plan.limits("/plan");
    let (kinematics, spp) = match &req.instrument {
        None => (
            Default::default(),
            crate::instruments::DEFAULT_SECONDS_PER_POINT,
        ),
        Some(id) => {
            let Some(cfg) = app.lab.instrument(id) else {
                return Err(ApiError::missing(
                    "/instrument",
                    format!("unknown instrument {id:?}"),
                ));
            };
            if !req.plan.runs_on(cfg.kind.as_str()) {
                conflicts.push(crate::plan::FieldError::new(
                    "/plan",
                    format!(
                        "a {} plan cannot run on {id} ({})",
                        req.plan.kind(),
                        cfg.kind.as_str()
                    ),
                ));
            }
            if let Some(band) = req.plan.band()
                && cfg.kind.as_str() == "goniophotometer"
                && !cfg.reads_band(band)
            {
                conflicts.push(crate::plan::FieldError::new(
                    format!("/plan/{}/band", req.plan.kind()),
                    format!(
                        "{id}'s detector reads {} (detector_band in gonio.toml): fit the {} head \
                         and set detector_band = \"{}\", or plan a {} scan",
                        cfg.settings.detector_band,
                        if band == gonio_core::band::SpectralBand::Solar {
                            "radiometric"
                        } else {
                            "photopic"
                        },
                        band,
                        cfg.settings.detector_band
                    ),
                ));
            }
            (cfg.kinematics(), cfg.seconds_per_point())
        }
    };
    if !conflicts.is_empty() {
        return Err(ApiError::Unsatisfiable(conflicts));
    }
    let dry = req.plan.dry_run("/plan", &kinematics, spp);
    if !dry.violations.is_empty() {
        return Err(ApiError::Unsatisfiable(dry.violations));
    }
    Ok(dry)
}

#[utoipa::path(post, path = "/v1/plans/dry-run", operation_id = "dryRunPlan", tag = "plans",
    security(("bearer" = ["read"])), request_body = PlanRequest,
    responses((status = 200, body = DryRun), (status = 422, body = super::Problem)))]
pub async fn dry_run(
    State(app): State<App>,
    caller: Caller,
    body: ApiJson<PlanRequest>,
) -> Result<Json<DryRun>, ApiError> {
    caller.require(Scope::Read)?;
    Ok(Json(check(&app, &body.value).await?))
}

#[utoipa::path(post, path = "/v1/plans", operation_id = "createPlan", tag = "plans",
    security(("bearer" = ["operate"])), request_body = PlanRequest,
    responses((status = 201, body = PlanRecord), (status = 422, body = super::Problem)))]
pub async fn create(
    State(app): State<App>,
    caller: Caller,
    headers: axum::http::HeaderMap,
    body: ApiJson<PlanRequest>,
) -> Result<(StatusCode, Json<PlanRecord>), ApiError> {
    let p = caller.require(Scope::Operate)?;
    let dry = check(&app, &body.value).await?;
    let plan =
        serde_json::to_value(&body.value.plan).map_err(|e| ApiError::Internal(e.to_string()))?;
    let key = super::idempotency_key(&headers)?;
    let write = super::idempotency_write(p, key, "/v1/plans", &body.raw, 201);
    let created = app
        .store
        .create_plan(
            &body.value.name,
            &plan,
            dry.point_count as i64,
            write.as_ref(),
        )
        .await?;
    match created {
        Ok(rec) => Ok((StatusCode::CREATED, Json(rec))),
        Err(found) => {
            if let Some(w) = &write {
                super::same_request(w, &found)?;
            }
            let id = found.response["plan_id"].as_i64().unwrap_or(-1);
            let rec = app.store.get_plan(id).await?.ok_or(ApiError::NotFound {
                what: "plan",
                id: id.to_string(),
            })?;
            Ok((StatusCode::CREATED, Json(rec)))
        }
    }
}

#[utoipa::path(get, path = "/v1/plans", operation_id = "listPlans", tag = "plans",
    security(("bearer" = ["read"])), responses((status = 200, body = Vec<PlanRecord>)))]
pub async fn list(
    State(app): State<App>,
    caller: Caller,
) -> Result<Json<Vec<PlanRecord>>, ApiError> {
    caller.require(Scope::Read)?;
    Ok(Json(app.store.list_plans(Page::ALL).await?))
}

#[utoipa::path(get, path = "/v1/plans/{id}", operation_id = "getPlan", tag = "plans",
    security(("bearer" = ["read"])), responses((status = 200, body = PlanRecord), (status = 404, body = super::Problem)))]
pub async fn get_one(
    State(app): State<App>,
    caller: Caller,
    Path(id): Path<i64>,
) -> Result<Json<PlanRecord>, ApiError> {
    caller.require(Scope::Read)?;
    app.store
        .get_plan(id)
        .await?
        .map(Json)
        .ok_or(ApiError::NotFound {
            what: "plan",
            id: id.to_string(),
        })
}
