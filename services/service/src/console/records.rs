//! The records a scan starts from: samples (with what a WINDOW file needs of them) and plans
//! (with the dry run and its estimate of instrument time).

use super::layout::{self, may, num, page, when};
use super::{Console, html};
use crate::api::{ApiError, App};
use crate::auth::Scope;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::Response;
use gonio_store::Page;
use maud::html as markup;

/// A labelled input of a create form.
fn field(id: &str, label: &str, name: &str, kind: &str, extra: Option<&str>) -> maud::Markup {
    markup! {
        label for=(id) { (label) }
        input id=(id) name=(name) type=(kind) step=[(kind == "number").then_some("any")]
            data-type=[(kind == "number").then_some("number")] placeholder=[extra];
    }
}

pub async fn samples(State(app): State<App>, who: Console) -> Result<Response, ApiError> {
    let who = who.0;
    let samples = app.store.list_samples(Page::newest(None, 200)).await?;
    let body = markup! {
        @if may(&who, Scope::Operate) {
            section {
                h2 { "New sample" }
                form.grid data-method="POST" data-url="/v1/samples" data-then="/samples" {
                    p.problem.wide role="alert" hidden {}
                    label for="sample-name" { "Name" }
                    input id="sample-name" name="name" required;
                    label for="sample-manufacturer" { "Manufacturer" }
                    input id="sample-manufacturer" name="manufacturer" required;
                    label for="sample-product" { "Product" }
                    input id="sample-product" name="product" required;
                    (field("sample-thickness", "Thickness (mm)", "thickness_mm", "number", None))
                    (field("sample-openness", "Openness (0 to 1)", "openness", "number", None))
                    label for="sample-device" { "Device type" }
                    select id="sample-device" name="device_type" {
                        @for d in gonio_core::window::DEVICE_TYPES {
                            option value=(d) selected[d == "Woven shade"] { (d) }
                        }
                    }
                    (field("sample-conductivity", "Conductivity (W/(m K)), for WINDOW", "conductivity_w_per_mk", "number", Some("optional")))
                    (field("sample-ef", "Emissivity, exterior side", "emissivity_front", "number", Some("optional")))
                    (field("sample-eb", "Emissivity, room side", "emissivity_back", "number", Some("optional")))
                    (field("sample-tir", "Infrared transmittance", "tir", "number", Some("optional")))
                    div.wide { button type="submit" { "Create the sample" } }
                }
            }
        }
        section {
            h2 { "Samples" }
            @if samples.is_empty() {
                (layout::empty("No sample yet."))
            } @else {
                table {
                    thead { tr { th { "Id" } th { "Name" } th { "Manufacturer" } th { "Product" } th.num { "Thickness mm" } th.num { "Openness" } th { "Device type" } th { "Created" } } }
                    tbody {
                        @for s in &samples {
                            tr {
                                td { (s.id) }
                                td { (s.sample.name) }
                                td { (s.sample.manufacturer) }
                                td { (s.sample.product) }
                                td.num { (num(Some(s.sample.thickness_mm), 2)) }
                                td.num { (num(Some(s.sample.openness), 3)) }
                                td { (s.sample.device_type) }
                                td { (when(s.created_ms)) }
                            }
                        }
                    }
                }
            }
        }
    };
    Ok(html(
        StatusCode::OK,
        page("Samples", &who, "/samples", body),
    ))
}

/// An example plan for the form: two incidences, a 5-degree first pass over the sphere, each
/// peak refined on a 0.25-degree square.
const EXAMPLE_PLAN: &str = r#"{"bsdf": {
  "incident": [{"theta_deg": 0, "phi_deg": 0}, {"theta_deg": 45, "phi_deg": 0}],
  "coverage": "sphere",
  "step_deg": 5,
  "refinement": {"pattern": "square", "step_deg": 0.25, "radius_deg": 1.5},
  "chunk_points": 256
}}"#;

pub async fn plans(State(app): State<App>, who: Console) -> Result<Response, ApiError> {
    let who = who.0;
    let plans = app.store.list_plans(Page::newest(None, 200)).await?;
    let instruments = app.store.list_instruments().await?;
    let body = markup! {
        section {
            h2 { @if may(&who, Scope::Operate) { "New plan" } @else { "Dry run of a plan" } }
            p.note { "A plan as the API takes it (see " a href="/openapi.json" { "the OpenAPI document" }
                     ", PlanSpec). The dry run checks it against the instrument and estimates its time without storing it." }
            form.grid data-method="POST" data-url="/v1/plans" data-then="/plans" {
                p.problem.wide role="alert" hidden {}
                label for="plan-name" { "Name" }
                input id="plan-name" name="name" required;
                label for="plan-instrument" { "Instrument" }
                select id="plan-instrument" name="instrument" {
                    @for i in &instruments { option value=(i.id) { (i.id) " (" (i.kind) ")" } }
                }
                label for="plan-body" { "Plan (JSON)" }
                textarea id="plan-body" name="plan" data-type="json" rows="8" required { (EXAMPLE_PLAN) }
                div.wide.actions {
                    button.secondary type="submit" data-url="/v1/plans/dry-run" data-show="dry-run" { "Dry run" }
                    @if may(&who, Scope::Operate) {
                        button type="submit" { "Store the plan" }
                    }
                }
                output.result.wide id="dry-run" aria-live="polite" hidden {}
            }
        }
        section {
            h2 { "Plans" }
            @if plans.is_empty() {
                (layout::empty("No stored plan yet."))
            } @else {
                table {
                    thead { tr { th { "Id" } th { "Name" } th.num { "Points" } th { "Created" } th { "Plan" } } }
                    tbody {
                        @for p in &plans {
                            tr {
                                td { (p.id) }
                                td { (p.name) }
                                td.num { (p.point_count) }
                                td { (when(p.created_ms)) }
                                td { details { summary { "JSON" } pre { (layout::pretty(&p.body)) } } }
                            }
                        }
                    }
                }
            }
        }
    };
    Ok(html(StatusCode::OK, page("Plans", &who, "/plans", body)))
}
