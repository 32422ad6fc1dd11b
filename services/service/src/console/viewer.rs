//! The BSDF viewer: any file gonio has (Klems, tensor tree of rank 3 or 4) or one uploaded, over
//! the exit hemisphere for the incidence picked on the incident hemisphere, beside the measured
//! points and the model when they exist, and its hemispherical totals against incidence. The
//! figures are `gonio plot`'s (`gonio_plot::figures`), served as PNG.

use super::layout;
use super::{Console, html};
use crate::api::{ApiError, App, Query};
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Json, Response};
use gonio_core::band::SpectralBand;
use gonio_core::component::Component;
use gonio_core::fit::Model;
use gonio_core::geom::{Direction, Side};
use gonio_core::qa::{QaSettings, check_document};
use gonio_core::xml::{BsdfDocument, read_bsdf_xml};
use gonio_plot::figures::{self, HemisphereInputs, Measured, TotalsInputs};
use gonio_store::ChunkPoints;
use maud::html as markup;
use serde::Deserialize;
use std::sync::{Arc, Mutex};

/// Parsed files and models (parsing a tree takes longer than drawing it), and uploads.
#[derive(Debug, Default)]
pub struct ViewerCache {
    documents: Mutex<Vec<(Source, Arc<Loaded>)>>,
    models: Mutex<Vec<(i64, Arc<Model>)>>,
    next_upload: Mutex<i64>,
}

/// How many parsed files, models and uploads are kept (the least recent goes first).
const KEPT: usize = 8;
/// The largest upload.
pub const MAX_UPLOAD_BYTES: usize = 4 * 1024 * 1024;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    File(i64),
    Upload(i64),
}

#[derive(Debug)]
struct Loaded {
    label: String,
    document: BsdfDocument,
    /// The model a gonio file was made from.
    model_id: Option<i64>,
}

fn keep<K: PartialEq + Copy, V>(list: &Mutex<Vec<(K, Arc<V>)>>, key: K, value: Arc<V>) {
    let mut l = list.lock().unwrap_or_else(|e| e.into_inner());
    l.retain(|(k, _)| *k != key);
    l.push((key, value));
    if l.len() > KEPT {
        l.remove(0);
    }
}

fn kept<K: PartialEq, V>(list: &Mutex<Vec<(K, Arc<V>)>>, key: &K) -> Option<Arc<V>> {
    let l = list.lock().unwrap_or_else(|e| e.into_inner());
    l.iter().find(|(k, _)| k == key).map(|(_, v)| v.clone())
}

#[derive(Debug, Deserialize)]
pub struct Which {
    file: Option<i64>,
    upload: Option<i64>,
    /// Radiance name; default: the file's first component.
    component: Option<String>,
    band: Option<String>,
    /// Incident theta from the normal of the lit side, degrees.
    theta_n: Option<f64>,
    phi: Option<f64>,
}

impl Which {
    fn source(&self) -> Option<Source> {
        match (self.file, self.upload) {
            (Some(f), _) => Some(Source::File(f)),
            (None, Some(u)) => Some(Source::Upload(u)),
            _ => None,
        }
    }

    fn query(&self, component: Component, band: &str) -> String {
        let base = match self.source() {
            Some(Source::File(f)) => format!("file={f}"),
            Some(Source::Upload(u)) => format!("upload={u}"),
            None => String::new(),
        };
        format!(
            "{base}&component={}&band={}",
            component.radiance_name(),
            layout::url_encode(band)
        )
    }
}

async fn load(app: &App, source: Source) -> Result<Arc<Loaded>, ApiError> {
    let cache = &app.console.viewer;
    if let Some(d) = kept(&cache.documents, &source) {
        return Ok(d);
    }
    let Source::File(id) = source else {
        return Err(ApiError::NotFound {
            what: "upload",
            id: format!("{source:?} (uploads are kept for a while only)"),
        });
    };
    let f = app
        .store
        .bsdf_file_by_id(id)
        .await?
        .ok_or(ApiError::NotFound {
            what: "file",
            id: id.to_string(),
        })?;
    let bytes = app
        .store
        .bsdf_file_bytes(id)
        .await?
        .ok_or(ApiError::NotFound {
            what: "file",
            id: id.to_string(),
        })?;
    let text = String::from_utf8_lossy(&bytes).into_owned();
    let document = blocking(move || read_bsdf_xml(&text))
        .await?
        .map_err(|e| ApiError::Internal(format!("file {id} does not parse: {e}")))?;
    let loaded = Arc::new(Loaded {
        label: format!("file {id}"),
        document,
        model_id: Some(f.model_id),
    });
    keep(&cache.documents, source, loaded.clone());
    Ok(loaded)
}

async fn model(app: &App, id: i64) -> Result<Option<Arc<Model>>, ApiError> {
    let cache = &app.console.viewer;
    if let Some(m) = kept(&cache.models, &id) {
        return Ok(Some(m));
    }
    let Some(gmod) = app.store.model_gmod(id).await? else {
        return Ok(None);
    };
    let m = gonio_core::fit::read_model(&mut gmod.as_slice())
        .map_err(|e| ApiError::Internal(format!("model {id} does not read: {e}")))?;
    let m = Arc::new(m);
    keep(&cache.models, id, m.clone());
    Ok(Some(m))
}

/// The components of a document in `band`, in its order.
fn components(doc: &BsdfDocument, band: &str) -> Vec<Component> {
    doc.blocks()
        .filter(|(b, _)| b.name.eq_ignore_ascii_case(band))
        .map(|(_, blk)| blk.component)
        .collect()
}

fn bands(doc: &BsdfDocument) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for (b, _) in doc.blocks() {
        if !out.iter().any(|o| o.eq_ignore_ascii_case(&b.name)) {
            out.push(b.name.clone());
        }
    }
    out
}

pub async fn page(
    State(app): State<App>,
    who: Console,
    Query(which): Query<Which>,
) -> Result<Response, ApiError> {
    let who = who.0;
    let upload_form = markup! {
        section {
            h2 { "Look at a file of your own" }
            form.grid id="upload" {
                p.problem.wide role="alert" hidden {}
                label for="upload-file" { "BSDF XML (Klems or tensor tree)" }
                input id="upload-file" type="file" accept=".xml,application/xml" required;
                div.wide { button type="submit" { "Show it" } }
            }
            p.note { "Or open a file of this lab from the " a href="/files" { "files page" } "." }
        }
    };
    let Some(source) = which.source() else {
        return Ok(html(StatusCode::OK, page_of("Viewer", &who, upload_form)));
    };
    let loaded = match load(&app, source).await {
        Ok(l) => l,
        Err(e) => {
            let body = markup! { p.detail role="alert" { (e.to_string()) } (upload_form) };
            return Ok(html(StatusCode::NOT_FOUND, page_of("Viewer", &who, body)));
        }
    };
    let doc = &loaded.document;
    let all_bands = bands(doc);
    let band = which
        .band
        .clone()
        .or_else(|| all_bands.first().cloned())
        .unwrap_or_else(|| "Visible".into());
    let comps = components(doc, &band);
    let Some(&component) = which
        .component
        .as_deref()
        .and_then(Component::from_radiance_name)
        .filter(|c| comps.contains(c))
        .as_ref()
        .or(comps.first())
    else {
        let body = markup! { p.detail role="alert" { (loaded.label) " holds no table in band " (band) "." } (upload_form) };
        return Ok(html(StatusCode::OK, page_of("Viewer", &who, body)));
    };
    // The measured incidences, for the picker, when the file is one of this lab's.
    let measured: Vec<(f64, f64)> = match loaded.model_id {
        Some(m) => model(&app, m)
            .await?
            .and_then(|m| {
                let b = SpectralBand::parse(&band)?;
                m.interpolant_in(b, component).map(|it| {
                    it.scans
                        .iter()
                        .map(|s| {
                            (
                                figures::theta_from_normal_deg(s.incident.theta_deg()),
                                s.incident.phi_deg(),
                            )
                        })
                        .collect()
                })
            })
            .unwrap_or_default(),
        None => vec![],
    };
    let (theta_n, phi) = (
        which
            .theta_n
            .or(measured.first().map(|m| m.0))
            .unwrap_or(0.0),
        which.phi.or(measured.first().map(|m| m.1)).unwrap_or(0.0),
    );
    let q = which.query(component, &band);
    let here = match source {
        Source::File(f) => format!("file={f}"),
        Source::Upload(u) => format!("upload={u}"),
    };
    let body = markup! {
        section {
            p {
                (loaded.label) ": " (doc.kind_label())
                @if !doc.material.name.is_empty() { ", " (doc.material.name) }
                @if let Source::File(f) = source { " · " a href={"/files/" (f)} { "its page" } }
            }
            form.actions method="get" action="/viewer" {
                @match source {
                    Source::File(f) => input type="hidden" name="file" value=(f);,
                    Source::Upload(u) => input type="hidden" name="upload" value=(u);,
                }
                label for="viewer-component" { "Component" }
                select id="viewer-component" name="component" {
                    @for c in &comps {
                        option value=(c.radiance_name()) selected[*c == component] {
                            (c.radiance_name()) " (" (c.window_name()) ")"
                        }
                    }
                }
                label for="viewer-band" { "Band" }
                select id="viewer-band" name="band" {
                    @for b in &all_bands { option value=(b) selected[b.eq_ignore_ascii_case(&band)] { (b) } }
                }
                button.secondary type="submit" { "Show" }
            }
        }
        section {
            h2 { "Exit hemisphere" }
            div.figures {
                div {
                    canvas id="incident-picker" width="220" height="220" tabindex="0"
                        data-measured=(serde_json::to_string(&measured).unwrap_or_default())
                        aria-label="incident hemisphere: click (or use the arrow keys) to pick the incidence; red squares are the measured incidences" {}
                    form id="incidence" {
                        p {
                            label for="viewer-theta" { "Incident theta from the lit side's normal" } br;
                            input id="viewer-theta" name="theta_n" type="number" min="0" max="89.9" step="0.1" value=(format!("{theta_n:.1}"));
                        }
                        p {
                            label for="viewer-phi" { "Incident phi" } br;
                            input id="viewer-phi" name="phi" type="number" min="0" max="360" step="0.1" value=(format!("{phi:.1}"));
                        }
                        button.secondary type="submit" { "Show this incidence" }
                    }
                }
                img data-figure={"/console/figures/hemisphere.png?" (q)}
                    src={"/console/figures/hemisphere.png?" (q) "&theta_n=" (format!("{theta_n:.1}")) "&phi=" (format!("{phi:.1}"))}
                    alt="the BSDF over the exit hemisphere: measured, model and file side by side on one log colour scale"
                    width="900";
            }
        }
        section {
            h2 { "Hemispherical totals against incidence" }
            div.figures {
                img src={"/console/figures/totals.png?" (q)} alt="the file's hemispherical totals at every incidence, with the model's and the measured scans'" width="760";
            }
            p.note { "The same figures as " code { "gonio plot hemisphere" } " and " code { "gonio plot totals" } "." }
            p { a href={"/viewer?" (here)} { "Permalink" } }
        }
        (upload_form)
    };
    Ok(html(StatusCode::OK, page_of("Viewer", &who, body)))
}

fn page_of(title: &str, who: &super::SignedIn, body: maud::Markup) -> maud::Markup {
    layout::page(title, who, "/viewer", body)
}

#[derive(Debug, Deserialize)]
pub struct Upload {
    name: String,
    xml: String,
}

/// Keeps an uploaded file for the viewer (in memory, for a while); its id.
pub async fn upload(
    State(app): State<App>,
    who: Console,
    headers: HeaderMap,
    body: crate::api::ApiJson<Upload>,
) -> Result<Json<serde_json::Value>, ApiError> {
    who.check_csrf(&headers)?;
    let up = body.value;
    if up.xml.len() > MAX_UPLOAD_BYTES {
        return Err(ApiError::TooLarge(MAX_UPLOAD_BYTES));
    }
    let xml = up.xml;
    let document = blocking(move || read_bsdf_xml(&xml)).await?.map_err(|e| {
        ApiError::Invalid(vec![crate::plan::FieldError::new(
            "/xml",
            format!("{}: not a BSDF file gonio reads: {e}", up.name),
        )])
    })?;
    let cache = &app.console.viewer;
    let id = {
        let mut n = cache.next_upload.lock().unwrap_or_else(|e| e.into_inner());
        *n += 1;
        *n
    };
    let name: String = up
        .name
        .chars()
        .filter(|c| !c.is_control())
        .take(200)
        .collect();
    keep(
        &cache.documents,
        Source::Upload(id),
        Arc::new(Loaded {
            label: name,
            document,
            model_id: None,
        }),
    );
    Ok(Json(serde_json::json!({ "id": id })))
}

/// CPU work (parsing a file, drawing a figure) off the async threads.
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::Internal(format!("a figure task failed: {e}")))
}

fn png(canvas: &gonio_plot::canvas::Canvas) -> Result<Response, ApiError> {
    let mut bytes = Vec::new();
    canvas
        .write_png(&mut bytes)
        .map_err(|e| ApiError::Internal(format!("PNG: {e}")))?;
    let mut r = bytes.into_response();
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static("image/png"));
    r.headers_mut().insert(
        header::CACHE_CONTROL,
        HeaderValue::from_static("private, max-age=60"),
    );
    Ok(r)
}

fn bad(pointer: &str, detail: String) -> ApiError {
    ApiError::BadParameter(crate::plan::FieldError::new(pointer, detail))
}

/// The component and band a figure asks for, checked against the document.
fn chosen(which: &Which, doc: &BsdfDocument) -> Result<(Component, String), ApiError> {
    let band = which.band.clone().unwrap_or_else(|| "Visible".into());
    let comps = components(doc, &band);
    let c = match which.component.as_deref() {
        Some(n) => Component::from_radiance_name(n)
            .ok_or_else(|| bad("component", format!("{n:?}: expected tb, tf, rb or rf")))?,
        None => *comps
            .first()
            .ok_or_else(|| bad("band", format!("no table in band {band:?}")))?,
    };
    if !comps.contains(&c) {
        return Err(bad(
            "component",
            format!(
                "the file has no {} table in band {band:?}",
                c.radiance_name()
            ),
        ));
    }
    Ok((c, band))
}

/// The file a figure is asked of, and its component and band, checked.
async fn figure_of(app: &App, which: &Which) -> Result<(Arc<Loaded>, Component, String), ApiError> {
    let source = which
        .source()
        .ok_or_else(|| bad("file", "give file=ID or upload=ID".into()))?;
    let loaded = load(app, source).await?;
    let (c, band) = chosen(which, &loaded.document)?;
    Ok((loaded, c, band))
}

/// The measured readings of the model's scans at the incidence nearest `incident`.
async fn measured(
    app: &App,
    model: &gonio_store::ModelRecord,
    band: SpectralBand,
    component: Component,
    incident: &Direction,
) -> Result<Option<Measured>, ApiError> {
    // The nearest incidence so far: its angle from the asked one, scan, index and readings.
    struct Nearest {
        angle_deg: f64,
        scan: i64,
        index: u32,
        points: Vec<(Direction, f64)>,
    }
    let mut best: Option<Nearest> = None;
    for &scan_id in &model.scan_ids {
        let Some(scan) = app.store.get_scan(scan_id).await? else {
            continue;
        };
        let scan_band = serde_json::from_value::<crate::plan::PlanSpec>(scan.plan.clone())
            .ok()
            .and_then(|p| p.band());
        if scan_band.is_some_and(|b| b != band) {
            continue;
        }
        let mut groups: std::collections::BTreeMap<u32, (Direction, Vec<(Direction, f64)>)> =
            Default::default();
        for c in app.store.chunks(scan_id).await? {
            let ChunkPoints::Bsdf(points) = &c.points else {
                continue;
            };
            for p in points {
                let (Ok(i), Ok(e)) = (
                    Direction::from_angles_deg(p.theta_in_deg, p.phi_in_deg),
                    Direction::from_angles_deg(p.theta_out_deg, p.phi_out_deg),
                ) else {
                    continue;
                };
                let (Some(si), Some(se)) = (i.side(), e.side()) else {
                    continue;
                };
                if Component::from_sides(si, se) != component {
                    continue;
                }
                groups
                    .entry(p.incident_index)
                    .or_insert_with(|| (i, Vec::new()))
                    .1
                    .push((e, p.bsdf_per_sr));
            }
        }
        for (k, (i, points)) in groups {
            let d = i.angle_to_deg(incident);
            if best.as_ref().is_none_or(|b| d < b.angle_deg) {
                best = Some(Nearest {
                    angle_deg: d,
                    scan: scan_id,
                    index: k,
                    points,
                });
            }
        }
    }
    // Readings of another incidence than the one shown would mislead: only within 2 degrees.
    Ok(best.filter(|b| b.angle_deg <= 2.0).map(|b| Measured {
        label: format!("scan {}, incidence {}", b.scan, b.index),
        points: b.points,
    }))
}

pub async fn hemisphere_png(
    State(app): State<App>,
    _who: Console,
    Query(which): Query<Which>,
) -> Result<Response, ApiError> {
    let (loaded, c, band) = figure_of(&app, &which).await?;
    let theta_n = which.theta_n.unwrap_or(0.0);
    let phi = which.phi.unwrap_or(0.0);
    if !(0.0..90.0).contains(&theta_n) || !phi.is_finite() {
        return Err(bad(
            "theta_n",
            format!("incident theta {theta_n} from the normal: 0 to below 90"),
        ));
    }
    let theta = if c.incident_side() == Side::Back {
        180.0 - theta_n
    } else {
        theta_n
    };
    let incident =
        Direction::from_angles_deg(theta, phi).map_err(|e| bad("theta_n", e.to_string()))?;
    let (mut model_view, mut readings) = (None, None);
    if let Some(mid) = loaded.model_id
        && let Some(record) = app.store.get_model(mid).await?
        && let Some(m) = model(&app, mid).await?
        && let Some(b) = SpectralBand::parse(&band)
    {
        readings = measured(&app, &record, b, c, &incident).await?;
        model_view = Some((m, b));
    }
    let doc = &loaded.document;
    let label = format!("{} ({})", loaded.label, doc.kind_label());
    let sample = Some(doc.material.name.clone()).filter(|s| !s.is_empty());
    let canvas = blocking(move || {
        let it = model_view
            .as_ref()
            .and_then(|(m, b)| m.interpolant_in(*b, c));
        let block = loaded.document.block(&band, c);
        let fig = figures::hemisphere(HemisphereInputs {
            component: c,
            incident,
            measured: readings,
            model: it,
            file: block.map(|b| (label, &b.data)),
            sample,
            dsf: false,
            decades: 5.0,
            reading_radius_deg: 4.0,
        });
        gonio_plot::render_hemispheres(&fig).0
    })
    .await?;
    png(&canvas)
}

pub async fn totals_png(
    State(app): State<App>,
    _who: Console,
    Query(which): Query<Which>,
) -> Result<Response, ApiError> {
    let (loaded, c, band) = figure_of(&app, &which).await?;
    let m = match loaded.model_id {
        Some(mid) => model(&app, mid).await?,
        None => None,
    };
    let phi = which.phi.unwrap_or(0.0);
    let canvas = blocking(move || {
        let doc = &loaded.document;
        let qa = check_document(doc, &QaSettings::default());
        let cq = qa
            .components
            .iter()
            .find(|q| q.component == c && q.band.eq_ignore_ascii_case(&band))?;
        let it = match (&m, SpectralBand::parse(&band)) {
            (Some(m), Some(b)) => m.interpolant_in(b, c),
            _ => None,
        };
        let fig = figures::totals(TotalsInputs {
            component: c,
            file: (format!("{} ({})", loaded.label, doc.kind_label()), cq),
            model: it,
            phi_deg: phi,
            sample: Some(doc.material.name.clone()).filter(|s| !s.is_empty()),
        });
        Some(gonio_plot::render_lines(&fig))
    })
    .await?
    .ok_or_else(|| bad("component", "no totals for this table".into()))?;
    png(&canvas)
}
