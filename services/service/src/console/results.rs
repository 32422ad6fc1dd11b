//! What the measurements become: models (fit, and the fit report), files (request, the QA and
//! certification gate, certify, download with the certificate) and certificates (the lab's, and
//! verifying a file someone sent against them).

use super::layout::{self, api_button, may, num, page, state, when};
use super::{Console, html};
use crate::api::{ApiError, App, Path};
use crate::auth::Scope;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::response::{Json, Response};
use gonio_store::{BsdfFileRecord, ModelRecord, Page};
use maud::{Markup, html as markup};
use serde::Deserialize;
use serde_json::Value;

fn model_title(m: &ModelRecord) -> String {
    format!("Model {}", m.id)
}

/// What a file request asked for, in words: `klems-full, radiance profile`.
pub fn request_label(f: &BsdfFileRecord) -> String {
    let r = &f.request;
    let mut parts = vec![r["basis"].as_str().unwrap_or("klems-full").to_string()];
    if let Some(k) = r["k"].as_u64() {
        parts.push(format!("k = {k}"));
    }
    if let Some(p) = r["profile"].as_str() {
        parts.push(format!("{p} profile"));
    }
    if let Some(s) = r["scene"].as_i64() {
        parts.push(format!("scene {s}"));
    }
    parts.join(", ")
}

pub async fn models(State(app): State<App>, who: Console) -> Result<Response, ApiError> {
    let who = who.0;
    let models = app.store.list_models(Page::newest(None, 200)).await?;
    let completed: Vec<_> = if may(&who, Scope::Operate) {
        app.store
            .list_scans(
                Some(gonio_store::ScanState::Completed),
                Page::newest(None, 200),
            )
            .await?
            .into_iter()
            .filter(|s| s.kind == "bsdf")
            .collect()
    } else {
        vec![]
    };
    let body = markup! {
        @if may(&who, Scope::Operate) {
            section {
                h2 { "Fit a model" }
                form data-method="POST" data-url="/v1/models" data-then="/models/{model.id}" {
                    p.problem role="alert" hidden {}
                    @if completed.is_empty() {
                        (layout::empty("No completed BSDF scan to fit yet."))
                    } @else {
                        fieldset {
                            legend { "Completed BSDF scans of one sample" }
                            @for s in &completed {
                                div {
                                    input type="checkbox" id={"fit-scan-" (s.id)} name="scan_ids" value=(s.id) data-type="ids";
                                    " "
                                    label for={"fit-scan-" (s.id)} {
                                        "scan " (s.id) " (" (s.points_done) " points, sample "
                                        @if let Some(id) = s.sample_id { (id) } @else { "-" } ")"
                                    }
                                }
                            }
                        }
                        p {
                            label for="fit-symmetry" { "Symmetry" } " "
                            select id="fit-symmetry" name="symmetry" {
                                option value="" { "what the data show" }
                                @for s in crate::api::models::SYMMETRIES { option value=(s) { (s) } }
                            }
                            " "
                            button type="submit" { "Fit" }
                        }
                    }
                }
            }
        }
        section id="models" data-live="2000" {
            h2 { "Models" }
            @if models.is_empty() {
                (layout::empty("No model yet."))
            } @else {
                table {
                    thead { tr { th { "Model" } th { "Scans" } th { "Symmetry" } th { "State" } th.num { "Points" } th.num { "Fit s" } th { "Created" } } }
                    tbody {
                        @for m in &models {
                            tr {
                                td { a href={"/models/" (m.id)} { (model_title(m)) } }
                                td { (m.scan_ids.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(", ")) }
                                td { (m.symmetry.as_deref().unwrap_or("-")) }
                                td { (state(&m.state)) @if let Some(r) = &m.reason { " " span.note { (r) } } }
                                td.num { (m.points.map_or("-".into(), |p| p.to_string())) }
                                td.num { (num(m.fit_ms.map(|ms| ms as f64 / 1000.0), 2)) }
                                td { (when(m.created_ms)) }
                            }
                        }
                    }
                }
            }
        }
    };
    Ok(html(StatusCode::OK, page("Models", &who, "/models", body)))
}

/// The fit report of one component: its symmetry scores, held-out error and per-scan totals.
fn fit_report(r: &Value) -> Markup {
    let s = &r["symmetry"];
    let pct = |v: &Value| num(v.as_f64(), 1) + " %";
    markup! {
        h3 { (r["component"].as_str().unwrap_or("?")) }
        dl.facts {
            dt { "Symmetry" }
            dd {
                (s["used"].as_str().unwrap_or("?"))
                @if s["forced"] == true { " (forced; the data show " (s["detected"].as_str().unwrap_or("?")) ")" }
                @else { " (detected)" }
            }
            dt { "Deviation under rotation" } dd { (pct(&s["rotation_deviation_pct"])) }
            dt { "under mirror x, mirror y" } dd { (pct(&s["mirror_x_deviation_pct"])) ", " (pct(&s["mirror_y_deviation_pct"])) }
            dt { "Noise" } dd { (pct(&s["noise_deviation_pct"])) }
            @if let Some(n) = s["note"].as_str() { dt { "Note" } dd { (n) } }
            @if r["holdout"].is_object() {
                dt { "Held-out readings" }
                dd {
                    (r["holdout"]["points"]) " points: median error " (pct(&r["holdout"]["median_pct"]))
                    ", 95th percentile " (pct(&r["holdout"]["p95_pct"]))
                }
            }
            dt { "Noise floor" } dd { (num(r["floor_per_sr"].as_f64(), 6)) " 1/sr" }
        }
        table {
            thead { tr { th.num { "theta" } th.num { "phi" } th.num { "points" } th.num { "direct" } th.num { "FWHM deg" } th.num { "model total" } th.num { "readings' total" } } }
            tbody {
                @for sc in r["scans"].as_array().into_iter().flatten() {
                    tr {
                        td.num { (num(sc["theta_in_deg"].as_f64(), 1)) }
                        td.num { (num(sc["phi_in_deg"].as_f64(), 1)) }
                        td.num { (sc["points"]) }
                        td.num { (num(sc["peak_fraction"].as_f64(), 5)) }
                        td.num { (num(sc["peak_fwhm_deg"].as_f64(), 2)) }
                        td.num { (num(sc["model_total"].as_f64(), 4)) }
                        td.num { (num(sc["measured_total"].as_f64(), 4)) }
                    }
                }
            }
        }
    }
}

/// A model: its fit report, its files, and the form that asks for another file.
pub async fn model(
    State(app): State<App>,
    who: Console,
    Path(id): Path<i64>,
) -> Result<Response, ApiError> {
    let who = who.0;
    let Some(m) = app.store.get_model(id).await? else {
        return Ok(html(
            StatusCode::NOT_FOUND,
            layout::problem_page(
                &who,
                "/models",
                "No such model",
                &format!("model {id} does not exist"),
            ),
        ));
    };
    let files = app.store.bsdf_files_of(id).await?;
    let scenes = app.store.list_scenes(Page::newest(None, 100)).await?;
    let body = markup! {
        section {
            dl.facts {
                dt { "State" } dd { (state(&m.state)) @if let Some(r) = &m.reason { " " (r) } }
                dt { "Scans" } dd {
                    @for (k, s) in m.scan_ids.iter().enumerate() {
                        @if k > 0 { ", " }
                        a href={"/scans/" (s)} { (s) }
                    }
                }
                dt { "Sample" } dd { (m.sample_id.map_or("-".into(), |s| s.to_string())) }
                dt { "Readings" } dd { (m.points.map_or("-".into(), |p| p.to_string())) }
                dt { "Fitted in" } dd { (num(m.fit_ms.map(|ms| ms as f64 / 1000.0), 2)) " s" }
            }
            @if m.state == "ready" {
                p { a href={"/v1/models/" (m.id) "/model.gmod"} download { "Download the model (.gmod)" } }
            }
        }
        @if m.state == "ready" {
            section {
                h2 { "Request a file" }
                form.grid data-request-file data-url={"/v1/models/" (m.id) "/bsdf"} {
                    p.problem.wide role="alert" hidden {}
                    label for="file-basis" { "Basis" }
                    select id="file-basis" name="basis" {
                        option value="klems-full" { "Klems full" }
                        option value="klems-half" { "Klems half" }
                        option value="klems-quarter" { "Klems quarter" }
                        option value="ttree" { "tensor tree" }
                    }
                    label for="file-k" { "Tree resolution k (trees)" }
                    input id="file-k" name="k" type="number" min="3" max="9" placeholder="6";
                    label for="file-profile" { "Profile (Klems)" }
                    select id="file-profile" name="profile" {
                        option value="" { "Radiance" }
                        option value="window" { "WINDOW and the shading databases" }
                    }
                    label for="file-scene" { "Scene" }
                    select id="file-scene" name="scene" {
                        option value="" { "the whole hemisphere" }
                        @for s in &scenes { option value=(s.id) { (s.id) ": " (s.name) } }
                    }
                    div.wide.actions { button type="submit" { "Request the file" } span data-status aria-live="polite" {} }
                }
            }
        }
        section {
            h2 { "Files" }
            @if files.is_empty() {
                (layout::empty("No file of this model yet."))
            } @else {
                (files_table(&files))
            }
        }
        @if let Some(reports) = m.fit_report.as_ref().and_then(|r| r.as_array()) {
            section {
                h2 { "Fit report" }
                div.columns { @for r in reports { div { (fit_report(r)) } } }
            }
        }
    };
    Ok(html(
        StatusCode::OK,
        page(&model_title(&m), &who, "/models", body),
    ))
}

fn files_table(files: &[BsdfFileRecord]) -> Markup {
    markup! {
        table {
            thead { tr { th { "File" } th { "Model" } th { "Request" } th { "QA" } th.num { "Size kB" } th.num { "Run s" } th { "Created" } } }
            tbody {
                @for f in files {
                    tr {
                        td { a href={"/files/" (f.id)} { "File " (f.id) } }
                        td { a href={"/models/" (f.model_id)} { (f.model_id) } }
                        td { (request_label(f)) }
                        td { (state(if f.qa_passed { "passed" } else { "failed" })) }
                        td.num { (num(Some(f.size_bytes as f64 / 1000.0), 1)) }
                        td.num { (num(Some(f.run_ms as f64 / 1000.0), 2)) }
                        td { (when(f.created_ms)) }
                    }
                }
            }
        }
    }
}

/// Every file of every model, newest models first.
pub async fn files(State(app): State<App>, who: Console) -> Result<Response, ApiError> {
    let who = who.0;
    let mut all = Vec::new();
    for m in app.store.list_models(Page::newest(None, 200)).await? {
        all.extend(app.store.bsdf_files_of(m.id).await?);
    }
    all.sort_by_key(|f| std::cmp::Reverse(f.id));
    let body = markup! {
        section {
            @if all.is_empty() {
                (layout::empty("No file yet: request one on a model's page."))
            } @else {
                (files_table(&all))
            }
        }
    };
    Ok(html(StatusCode::OK, page("Files", &who, "/files", body)))
}

/// The QA and certification gate of a file, check by check.
fn gate(qa: &Value) -> Markup {
    let gate = &qa["gate"];
    markup! {
        p {
            "Gate: " (state(if gate["passed"] == true { "passed" } else { "failed" }))
        }
        table.gate {
            thead { tr { th { "Check" } th { "Result" } th { "Detail" } } }
            tbody {
                @for c in gate["checks"].as_array().into_iter().flatten() {
                    tr {
                        td { (c["name"].as_str().unwrap_or("")) }
                        @if c["passed"] == true { td.pass { "pass" } } @else { td.fail { "FAIL" } }
                        td { (c["detail"].as_str().unwrap_or("")) }
                    }
                }
            }
        }
    }
}

/// A file: its gate, its errors, certification, downloads, and the viewer on it.
pub async fn file(
    State(app): State<App>,
    who: Console,
    Path(id): Path<i64>,
) -> Result<Response, ApiError> {
    let who = who.0;
    let Some(f) = app.store.bsdf_file_by_id(id).await? else {
        return Ok(html(
            StatusCode::NOT_FOUND,
            layout::problem_page(
                &who,
                "/files",
                "No such file",
                &format!("file {id} does not exist"),
            ),
        ));
    };
    let cert = app.store.certificate_of(id).await?;
    let totals = f.errors["totals"].as_array().cloned().unwrap_or_default();
    let body = markup! {
        section {
            p.problem role="alert" hidden {}
            dl.facts {
                dt { "Model" } dd { a href={"/models/" (f.model_id)} { "Model " (f.model_id) } }
                dt { "Request" } dd { (request_label(&f)) }
                dt { "SHA-256" } dd { code { (f.sha256) } }
                dt { "Size" } dd { (f.size_bytes) " bytes" }
                dt { "Generated in" } dd { (num(Some(f.run_ms as f64 / 1000.0), 2)) " s" }
                dt { "Certificate" } dd {
                    @if let Some(c) = &cert {
                        "signed by key " code { (c.key_id) } " for " (c.certified_by) " at " (when(c.created_ms))
                    } @else { "none yet" }
                }
            }
            p.actions {
                a href={"/v1/files/" (f.id) "/xml"} download={"gonio-file-" (f.id) ".xml"} { "Download the file" }
                @if cert.is_some() {
                    " · " a href={"/v1/files/" (f.id) "/certificate"} download={"gonio-file-" (f.id) ".cert.json"} { "Download its certificate" }
                }
                " · " a href={"/viewer?file=" (f.id)} { "Look at it in the viewer" }
            }
            @if cert.is_none() && may(&who, Scope::Certify) {
                p { (api_button("Certify", "POST", &format!("/v1/files/{}/certificate", f.id), None)) }
            }
        }
        section {
            h2 { "QA and certification gate" }
            (gate(&f.qa))
        }
        @if !totals.is_empty() {
            section {
                h2 { "Totals against the measurement" }
                table {
                    thead { tr { th { "Band" } th { "Component" } th.num { "theta" } th.num { "phi" } th.num { "readings" } th.num { "file" } } }
                    tbody {
                        @for e in &totals {
                            tr {
                                td { (e["band"].as_str().unwrap_or("")) }
                                td { (e["component"].as_str().unwrap_or("")) }
                                td.num { (num(e["theta_in_deg"].as_f64(), 1)) }
                                td.num { (num(e["phi_in_deg"].as_f64(), 1)) }
                                td.num { (num(e["measured_total"].as_f64(), 4)) }
                                td.num { (num(e["file_total"].as_f64(), 4)) }
                            }
                        }
                    }
                }
            }
        }
    };
    Ok(html(
        StatusCode::OK,
        page(&format!("File {id}"), &who, "/files", body),
    ))
}

/// The lab's certificates, and the form that verifies a file against its certificate.
pub async fn certificates(State(app): State<App>, who: Console) -> Result<Response, ApiError> {
    let who = who.0;
    let certs = app.store.list_certificates(Page::newest(None, 200)).await?;
    let key = app
        .key
        .as_ref()
        .map(|k| gonio_workers::certify::key_id(&k.verifying()));
    let body = markup! {
        section {
            h2 { "Verify a file" }
            p.note {
                "A BSDF file and its certificate, checked against this lab's public key"
                @if let Some(k) = &key { " (key " code { (k) } ")" }
                ": the file's SHA-256, the signature and the key. Nothing is stored."
            }
            form.grid id="verify" {
                p.problem.wide role="alert" hidden {}
                label for="verify-file" { "BSDF file (XML)" }
                input id="verify-file" type="file" accept=".xml,application/xml" required;
                label for="verify-cert" { "Certificate (JSON)" }
                input id="verify-cert" type="file" accept=".json,application/json" required;
                div.wide { button type="submit" { "Verify" } }
            }
            div id="verdict" aria-live="polite" hidden {}
        }
        section {
            h2 { "Certificates" }
            @if certs.is_empty() {
                (layout::empty("No file is certified yet."))
            } @else {
                table {
                    thead { tr { th { "Certificate" } th { "File" } th { "Key" } th { "Certified by" } th { "At" } } }
                    tbody {
                        @for c in &certs {
                            tr {
                                td { (c.id) }
                                td { a href={"/files/" (c.file_id)} { "File " (c.file_id) } }
                                td { code { (c.key_id) } }
                                td { (c.certified_by) }
                                td { (when(c.created_ms)) }
                            }
                        }
                    }
                }
            }
        }
    };
    Ok(html(
        StatusCode::OK,
        page("Certificates", &who, "/certificates", body),
    ))
}

#[derive(Debug, Deserialize)]
pub struct VerifyRequest {
    /// The file's bytes, base64.
    file: String,
    /// The certificate file's text, as `gonio verify` reads it.
    certificate: String,
}

/// Verifies an uploaded file against its certificate and the lab's public key.
pub async fn verify(
    State(app): State<App>,
    who: Console,
    headers: HeaderMap,
    body: crate::api::ApiJson<VerifyRequest>,
) -> Result<Json<Value>, ApiError> {
    who.check_csrf(&headers)?;
    let key = app.key.as_ref().ok_or_else(|| {
        ApiError::NotConfigured("this service has no signing key to verify against".into())
    })?;
    let bytes = decode_base64(&body.value.file).ok_or_else(|| {
        ApiError::Invalid(vec![crate::plan::FieldError::new("/file", "not base64")])
    })?;
    let cert: gonio_workers::certify::CertificateFile =
        serde_json::from_str(&body.value.certificate).map_err(|e| {
            ApiError::Invalid(vec![crate::plan::FieldError::new(
                "/certificate",
                format!("not a certificate: {e}"),
            )])
        })?;
    let v = gonio_workers::certify::verify(&bytes, &cert, &key.verifying());
    Ok(Json(serde_json::json!({
        "ok": v.ok(),
        "file_sha256": v.file_sha256,
        "key_id": cert.signature.key_id,
        "problems": v.problems,
    })))
}

/// Standard base64, as the page's script sends a file.
fn decode_base64(text: &str) -> Option<Vec<u8>> {
    use base64::Engine as _;
    base64::engine::general_purpose::STANDARD.decode(text).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_decodes_what_the_api_encodes() {
        let bytes: Vec<u8> = (0..=255u8).collect();
        let text = crate::api::models::base64(&bytes);
        assert_eq!(decode_base64(&text), Some(bytes));
        assert_eq!(decode_base64("aGk="), Some(b"hi".to_vec()));
        assert_eq!(decode_base64("a*"), None);
    }
}
