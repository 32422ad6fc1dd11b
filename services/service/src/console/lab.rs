//! Signing in and out, and the pages of the lab at work: the instruments and the queue, the
//! scans, and a scan live (its exit hemispheres filling in as the points arrive).

use super::layout::{self, api_button, may, page, state, when};
use super::session::{self, COOKIE, SIGN_IN_COOKIE, same_secret, set_cookie};
use super::{Console, html};
use crate::api::{ApiError, App, Path, Query};
use crate::auth::{self, Scope};
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Json, Redirect, Response};
use gonio_store::{ChunkPoints, Page, ScanRecord};
use maud::{Markup, html as markup};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
pub struct Next {
    next: Option<String>,
}

/// Only a path of this site: never elsewhere after signing in.
fn local(next: Option<&str>) -> String {
    match next {
        Some(n) if n.starts_with('/') && !n.starts_with("//") && !n.contains('\\') => n.into(),
        _ => "/".into(),
    }
}

fn sign_in_page(csrf: &str, next: &str, refused: Option<&str>) -> Markup {
    markup! {
        (maud::DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                meta name="viewport" content="width=device-width, initial-scale=1";
                title { "Sign in · gonio" }
                link rel="stylesheet" href="/console/console.css";
            }
            body {
                main id="main" {
                    section.sign-in {
                        h1 { "Sign in to gonio" }
                        p.note { "With a token of this lab (" code { "gonio token create" } " makes one). \
                                  The token stays on the server; the browser keeps only a session cookie." }
                        @if let Some(why) = refused {
                            p.detail role="alert" { (why) }
                        }
                        form.grid method="post" action="/sign-in" {
                            label for="token" { "Token" }
                            input id="token" name="token" type="password" autocomplete="off" required autofocus;
                            input type="hidden" name="csrf" value=(csrf);
                            input type="hidden" name="next" value=(next);
                            div.wide { button type="submit" { "Sign in" } }
                        }
                    }
                }
            }
        }
    }
}

/// The sign-in page with a fresh CSRF token, in the form and in a cookie of its own (there is
/// no session yet).
fn sign_in_response(app: &App, status: StatusCode, next: &str, refused: Option<&str>) -> Response {
    let csrf = session::random_token();
    let mut r = html(status, sign_in_page(&csrf, next, refused));
    if let Ok(v) = HeaderValue::from_str(&set_cookie(
        SIGN_IN_COOKIE,
        &csrf,
        Some(600),
        app.console.secure_cookies,
    )) {
        r.headers_mut().insert(header::SET_COOKIE, v);
    }
    r
}

pub async fn sign_in_form(
    State(app): State<App>,
    axum::extract::Query(q): axum::extract::Query<Next>,
) -> Response {
    sign_in_response(&app, StatusCode::OK, &local(q.next.as_deref()), None)
}

#[derive(Debug, Deserialize)]
pub struct SignInForm {
    token: String,
    csrf: String,
    next: Option<String>,
}

/// Opens a session for a live token and sends the browser on to where it was going.
pub async fn sign_in(
    State(app): State<App>,
    headers: HeaderMap,
    axum::extract::Form(form): axum::extract::Form<SignInForm>,
) -> Result<Response, ApiError> {
    let next = local(form.next.as_deref());
    let expected = session::cookie(&headers, SIGN_IN_COOKIE).unwrap_or_default();
    let again = |status, why: &str| sign_in_response(&app, status, &next, Some(why));
    if !same_secret(&form.csrf, &expected) {
        return Ok(again(
            StatusCode::FORBIDDEN,
            "The form had expired; sign in again.",
        ));
    }
    let secret = form.token.trim();
    if auth::authenticate(&app.store, secret).await?.is_none() {
        return Ok(again(
            StatusCode::UNAUTHORIZED,
            "That is not a live token of this lab (unknown, revoked or expired).",
        ));
    }
    let Some((id, _csrf)) = app.console.sessions.open(secret) else {
        return Err(ApiError::Internal("no randomness for a session id".into()));
    };
    let mut r = Redirect::to(&next).into_response();
    let h = r.headers_mut();
    for c in [
        set_cookie(COOKIE, &id, None, app.console.secure_cookies),
        set_cookie(SIGN_IN_COOKIE, "", Some(0), app.console.secure_cookies),
    ] {
        if let Ok(v) = HeaderValue::from_str(&c) {
            h.append(header::SET_COOKIE, v);
        }
    }
    Ok(r)
}

#[derive(Debug, Deserialize)]
pub struct SignOutForm {
    csrf: String,
}

pub async fn sign_out(
    State(app): State<App>,
    who: Console,
    headers: HeaderMap,
    axum::extract::Form(form): axum::extract::Form<SignOutForm>,
) -> Result<Response, ApiError> {
    if !same_secret(&form.csrf, &who.0.csrf) {
        return Err(ApiError::CsrfRejected);
    }
    if let Some(id) = session::cookie(&headers, COOKIE) {
        app.console.sessions.close(&id);
    }
    let mut r = Redirect::to("/sign-in").into_response();
    if let Ok(v) =
        HeaderValue::from_str(&set_cookie(COOKIE, "", Some(0), app.console.secure_cookies))
    {
        r.headers_mut().insert(header::SET_COOKIE, v);
    }
    Ok(r)
}

fn scan_title(s: &ScanRecord) -> String {
    format!("Scan {} ({})", s.id, s.kind)
}

/// The controls a scan in `state` offers a session that may operate.
fn scan_controls(s: &ScanRecord) -> Markup {
    let verbs: &[&str] = match s.state.as_str() {
        "queued" => &["pause", "abort"],
        "running" => &["pause", "stop", "abort"],
        "paused" => &["resume", "stop", "abort"],
        _ => &[],
    };
    markup! {
        span.actions {
            @for v in verbs {
                (api_button(&capitalised(v), "POST", &format!("/v1/scans/{}/{v}", s.id), None))
            }
        }
    }
}

fn capitalised(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
        .unwrap_or_default()
}

/// The instruments (live) and the queue: what is running, what waits, in order.
pub async fn overview(State(app): State<App>, who: Console) -> Result<Response, ApiError> {
    let who = who.0;
    let instruments = app.store.list_instruments().await?;
    let queue = app.store.queue().await?;
    let operate = may(&who, Scope::Operate);
    let waiting: Vec<&ScanRecord> = queue
        .iter()
        .filter(|s| s.state.as_str() != "running")
        .collect();
    let body = markup! {
        section id="instruments" data-live="1000" aria-live="polite" {
            h2 { "Instruments" }
            table {
                thead { tr { th { "Instrument" } th { "Kind" } th { "Port" } th { "State" } th { "Since" } @if operate { th { "Actions" } } } }
                tbody {
                    @for i in &instruments {
                        tr data-instrument=(i.id) {
                            td { (i.id) }
                            td { (i.kind) }
                            td { code { (i.port) } }
                            td {
                                (state(&i.state))
                                @if let Some(r) = &i.state_reason { " " span.note { (r) } }
                            }
                            td { (when(i.updated_ms)) }
                            @if operate {
                                td { @if i.kind == "goniophotometer" {
                                    (api_button("Home axes", "POST", &format!("/v1/instruments/{}/home", i.id), None))
                                } }
                            }
                        }
                    }
                }
            }
        }
        section id="queue" data-live="1000" {
            h2 { "Queue" }
            p.problem role="alert" hidden {}
            @if queue.is_empty() {
                (layout::empty("Nothing is queued or running."))
            } @else {
                table {
                    thead { tr { th { "Scan" } th { "Instrument" } th { "State" } th { "Points" } th.num { "Rank" } @if operate { th { "Order" } th { "Controls" } } } }
                    tbody {
                        @for s in &queue {
                            tr data-scan=(s.id) {
                                td { a href={"/scans/" (s.id)} { (scan_title(s)) } }
                                td { (s.instrument_id) }
                                td { (state(s.state.as_str())) }
                                td { (layout::progress(s.points_done, s.points_total)) " " (s.points_done) " / " (s.points_total) }
                                td.num { (s.queue_rank) }
                                @if operate {
                                    td {
                                        @if let Some(pos) = waiting.iter().position(|w| w.id == s.id) {
                                            span.actions {
                                                @if pos > 0 {
                                                    (api_button("Up", "POST", "/v1/queue/move",
                                                        Some(&format!("{{\"scan_id\":{},\"position\":{}}}", s.id, pos - 1))))
                                                }
                                                @if pos + 1 < waiting.len() {
                                                    (api_button("Down", "POST", "/v1/queue/move",
                                                        Some(&format!("{{\"scan_id\":{},\"position\":{}}}", s.id, pos + 1))))
                                                }
                                            }
                                        }
                                    }
                                    td { (scan_controls(s)) }
                                }
                            }
                        }
                    }
                }
            }
        }
    };
    Ok(html(
        StatusCode::OK,
        page("Instruments and queue", &who, "/", body),
    ))
}

/// Scans, newest first, and (for operators) the form that submits one.
pub async fn scans(State(app): State<App>, who: Console) -> Result<Response, ApiError> {
    let who = who.0;
    let scans = app.store.list_scans(None, Page::newest(None, 100)).await?;
    let operate = may(&who, Scope::Operate);
    let (instruments, samples, plans) = if operate {
        (
            app.store.list_instruments().await?,
            app.store.list_samples(Page::newest(None, 200)).await?,
            app.store.list_plans(Page::newest(None, 200)).await?,
        )
    } else {
        (vec![], vec![], vec![])
    };
    let body = markup! {
        @if operate {
            section {
                h2 { "Submit a scan" }
                p.note { "A stored plan on an instrument, of a sample. Plans are made on the "
                         a href="/plans" { "plans page" } ", samples on the " a href="/samples" { "samples page" } "." }
                form.grid data-method="POST" data-url="/v1/scans" data-then="/scans/{scan.id}" {
                    p.problem.wide role="alert" hidden {}
                    label for="scan-instrument" { "Instrument" }
                    select id="scan-instrument" name="instrument" required {
                        @for i in &instruments { option value=(i.id) { (i.id) " (" (i.kind) ")" } }
                    }
                    label for="scan-plan" { "Plan" }
                    select id="scan-plan" name="plan_id" data-type="int" required {
                        @for p in &plans { option value=(p.id) { (p.id) ": " (p.name) " (" (p.point_count) " points)" } }
                    }
                    label for="scan-sample" { "Sample" }
                    select id="scan-sample" name="sample_id" data-type="int" {
                        option value="" { "none (a calibration or meter log)" }
                        @for s in &samples { option value=(s.id) { (s.id) ": " (s.sample.name) } }
                    }
                    div.wide { button type="submit" { "Submit the scan" } }
                }
            }
        }
        section {
            h2 { "Scans" }
            @if scans.is_empty() {
                (layout::empty("No scan yet."))
            } @else {
                table {
                    thead { tr { th { "Scan" } th { "Instrument" } th { "Sample" } th { "State" } th.num { "Points" } th { "Created" } } }
                    tbody {
                        @for s in &scans {
                            tr {
                                td { a href={"/scans/" (s.id)} { (scan_title(s)) } }
                                td { (s.instrument_id) }
                                td { @if let Some(id) = s.sample_id { (id) } @else { "-" } }
                                td { (state(s.state.as_str())) @if let Some(r) = &s.reason { " " span.note { (r) } } }
                                td.num { (s.points_done) " / " (s.points_total) }
                                td { (when(s.created_ms)) }
                            }
                        }
                    }
                }
            }
        }
    };
    Ok(html(StatusCode::OK, page("Scans", &who, "/scans", body)))
}

/// One scan, live: its state and points, the current incident direction, and its exit
/// hemispheres filling in as points arrive (from the event stream, at least twice a second).
pub async fn scan(
    State(app): State<App>,
    who: Console,
    Path(id): Path<i64>,
) -> Result<Response, ApiError> {
    let who = who.0;
    let Some(s) = app.store.get_scan(id).await? else {
        return Ok(html(
            StatusCode::NOT_FOUND,
            layout::problem_page(
                &who,
                "/scans",
                "No such scan",
                &format!("scan {id} does not exist"),
            ),
        ));
    };
    let operate = may(&who, Scope::Operate);
    let body = markup! {
        section {
            p.problem role="alert" hidden {}
            dl.facts {
                dt { "State" } dd data-state { (s.state.as_str()) }
                dt { "Points" } dd data-done { (s.points_done) " of " (s.points_total) " points" }
                dt { "Current incidence" } dd data-incident { "-" }
                dt { "Instrument" } dd { (s.instrument_id) }
                dt { "Sample" } dd { @if let Some(id) = s.sample_id { (id) } @else { "-" } }
                dt { "Created" } dd { (when(s.created_ms)) }
                @if let Some(r) = &s.reason { dt { "Reason" } dd { (r) } }
            }
            (layout::progress(s.points_done, s.points_total))
            @if operate { div id="scan-controls" data-live="1000" { (scan_controls(&s)) } }
            p.actions {
                a href={"/v1/scans/" (s.id) "/data"} { "Points as JSON" }
                " · " a href={"/v1/scans/" (s.id) "/data/csv"} { "as CSV" }
                @if s.state.as_str() == "completed" && s.kind == "bsdf" && may(&who, Scope::Operate) {
                    " · " a href="/models" { "Fit a model from it" }
                }
            }
        }
        @if s.kind == "bsdf" {
            section {
                h2 { "Exit hemispheres" }
                div.live-figures {
                    canvas id="hemisphere" data-scan=(s.id) width="760" height="380"
                        aria-label="measured BSDF over the two exit hemispheres, log colour scale" {}
                    div {
                        p { "Each square is a reading, coloured by its BSDF on a log scale over five decades: " span data-scale { "" } "." }
                        p.note { "The hemispheres are drawn as seen from the room: x right, y up; the disk's radius is sin(theta)." }
                    }
                }
            }
        }
        section {
            h2 { "Plan" }
            pre { (layout::pretty(&s.plan)) }
        }
    };
    Ok(html(
        StatusCode::OK,
        page(&scan_title(&s), &who, "/scans", body),
    ))
}

#[derive(Debug, Deserialize)]
pub struct After {
    /// Chunks the page already has.
    after: Option<i64>,
}

/// A scan's points from chunk `after` on, compact: `[incident_index, theta_in, phi_in,
/// theta_out, phi_out, bsdf]` each, with the scan's counters.
pub async fn scan_points(
    State(app): State<App>,
    _who: Console,
    Path(id): Path<i64>,
    Query(q): Query<After>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let s = app.store.get_scan(id).await?.ok_or(ApiError::NotFound {
        what: "scan",
        id: id.to_string(),
    })?;
    let after = q.after.unwrap_or(0).max(0);
    let mut points = Vec::new();
    // Counted from the chunks read, not the record: one may have landed in between.
    let mut chunks_done = after;
    for c in app.store.chunks_from(id, after).await? {
        chunks_done = chunks_done.max(c.seq + 1);
        if let ChunkPoints::Bsdf(p) = &c.points {
            points.extend(p.iter().map(|p| {
                serde_json::json!([
                    p.incident_index,
                    p.theta_in_deg,
                    p.phi_in_deg,
                    p.theta_out_deg,
                    p.phi_out_deg,
                    p.bsdf_per_sr
                ])
            }));
        }
    }
    Ok(Json(serde_json::json!({
        "state": s.state.as_str(),
        "points_done": s.points_done,
        "points_total": s.points_total,
        "chunks_done": chunks_done,
        "points": points,
    })))
}
