//! `gonio demo`: the whole chain on the embedded defaults, in this process, on loopback and a
//! temporary SQLite database: the service with its simulated lab, scans of the virtual fabric
//! as a lab publishes it (the photopic and the radiometric detector, both sides lit), the fit,
//! the files (Radiance's Klems file and tree, and the WINDOW file), their certificates, and an
//! offline check of what was downloaded.

use super::output::{Output, say};
use anyhow::{Context, bail};
use clap::Args;
use gonio_client::Client;
use gonio_core::band::SpectralBand;
use gonio_core::geom::Direction;
use gonio_service::auth::{Scope, create_token};
use gonio_service::config::Settings;
use gonio_service::serve::Service;
use gonio_sim::virtual_sample::truth::true_totals;
use gonio_sim::virtual_sample::{AnalyticBsdf, RollerShadeFabric};
use gonio_workers::certify::{CertificateFile, LabKey, read_public_key, verify};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Where the database, keys and downloaded files go (default: a new temporary folder).
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Incident polar angles of the scan (degrees, phi = 0), on each side of the sample.
    #[arg(long, value_delimiter = ',', default_value = "0,15,30,45,60,75")]
    theta_in_deg: Vec<f64>,
    /// Scan the lit front side only (no back-side incidences, no WINDOW file).
    #[arg(long)]
    front_only: bool,
    /// Photopic scans only (no radiometric scan, no WINDOW file).
    #[arg(long)]
    visible_only: bool,
    /// First-pass step over the exit sphere (degrees).
    #[arg(long, default_value_t = 5.0)]
    step_deg: f64,
    /// Refinement around each peak the first pass finds: step and radius (degrees). The
    /// simulated beam is 1 degree wide (FWHM), so the step must resolve it.
    #[arg(long, default_value_t = 0.25)]
    refine_step_deg: f64,
    #[arg(long, default_value_t = 1.5)]
    refine_radius_deg: f64,
    /// How much faster than real time the simulated instruments run.
    #[arg(long, default_value_t = 20_000.0)]
    sim_speed: f64,
    /// The tensor tree's k (2^k cells per side); 0: no tree.
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u32).range(0..=8))]
    ttree_k: u32,
    /// Klems bases to make (klems-full, klems-half, klems-quarter).
    #[arg(long, value_delimiter = ',', default_value = "klems-full")]
    klems: Vec<String>,
    /// Keep the service running afterwards, to look at the results in the web console (its
    /// address and an admin token are printed); Ctrl-C stops it.
    #[arg(long)]
    serve: bool,
}

/// Polls `f` every 50 ms until it answers, for at most `bound`.
async fn until<T, F, Fut>(what: &str, bound: Duration, mut f: F) -> anyhow::Result<T>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<Option<T>>>,
{
    let start = Instant::now();
    // A spinner while the service works (on a terminal only); cleared before anything prints.
    let bar = super::progress::spinner(format!("waiting for {what}"));
    let outcome = async {
        loop {
            if let Some(v) = f().await? {
                return Ok(v);
            }
            if start.elapsed() > bound {
                bail!("gave up waiting for {what} after {bound:?}");
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }
    .await;
    bar.finish_and_clear();
    outcome
}

struct Stage {
    name: String,
    seconds: f64,
}

pub fn run(a: DemoArgs, out: Output) -> anyhow::Result<ExitCode> {
    let dir = match &a.dir {
        Some(d) => d.clone(),
        None => std::env::temp_dir().join(format!("gonio-demo-{}", std::process::id())),
    };
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    let rt = tokio::runtime::Runtime::new()?;
    let ok = rt.block_on(demo(&a, &dir, out))?;
    Ok(ExitCode::from(if ok {
        super::EXIT_OK
    } else {
        super::EXIT_CHECKS_FAILED
    }))
}

async fn demo(a: &DemoArgs, dir: &Path, out: Output) -> anyhow::Result<bool> {
    let mut scans_done = Vec::new();
    let mut files_done = Vec::new();
    let t_all = Instant::now();
    let mut stages: Vec<Stage> = vec![];
    let mut stage = |name: &str, t: Instant| {
        stages.push(Stage {
            name: name.into(),
            seconds: t.elapsed().as_secs_f64(),
        })
    };
    // The service: embedded defaults, a temporary database, a fresh lab key.
    let t = Instant::now();
    let key = LabKey::generate()?;
    let (secret, public) = (dir.join("lab.key"), dir.join("lab.pub"));
    key.write(&secret, &public)?;
    let mut settings = Settings {
        listen: "127.0.0.1:0".into(),
        database: format!("sqlite://{}", dir.join("gonio.db").display()),
        signing_key: Some(secret.display().to_string()),
        ..Settings::default()
    };
    for i in &mut settings.instruments {
        i.settings.sim_speed = a.sim_speed;
    }
    let service = Service::start(&settings).await?;
    let base = service.base_url()?;
    let store = service.app.store.clone();
    let (_, operator) = create_token(&store, "demo operator", &[Scope::Operate], None).await?;
    let (_, reviewer) = create_token(&store, "demo reviewer", &[Scope::Certify], None).await?;
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(service.run(async {
        let _ = rx.await;
    }));
    let op = Client::new(&base, &operator);
    let rev = Client::new(&base, &reviewer);
    say!(
        out,
        "gonio demo: service and web console on {base}, database {}",
        settings.database
    );
    stage("start service", t);

    // The scans: one per detector band, each lighting both sides (theta and 180 - theta).
    let t = Instant::now();
    let sample = op
        .post(
            "/v1/samples",
            &json!({"name": "Virtual roller-shade fabric 5 %", "manufacturer": "gonio simulated lab",
                    "product": "RS-5 virtual", "thickness_mm": 0.6, "openness": 0.05,
                    "device_type": "Woven shade", "conductivity_w_per_mk": 0.15,
                    "emissivity_front": 0.85, "emissivity_back": 0.85, "tir": 0.05,
                    "permeability_factor": 0.05}),
        )
        .await?;
    let mut incident: Vec<Value> = a
        .theta_in_deg
        .iter()
        .map(|t| json!({"theta_deg": t, "phi_deg": 0.0}))
        .collect();
    if !a.front_only {
        incident.extend(
            a.theta_in_deg
                .iter()
                .map(|t| json!({"theta_deg": 180.0 - t, "phi_deg": 0.0})),
        );
    }
    let bands: &[SpectralBand] = if a.visible_only {
        &[SpectralBand::Visible]
    } else {
        &SpectralBand::DETECTOR
    };
    let mut scan_ids = Vec::new();
    let mut instrument_hours = 0.0;
    for band in bands {
        let plan = json!({"bsdf": {"incident": incident, "coverage": "sphere", "step_deg": a.step_deg,
                                   "refinement": {"pattern": "square", "step_deg": a.refine_step_deg,
                                                  "radius_deg": a.refine_radius_deg},
                                   "chunk_points": 256, "band": band}});
        // What the plan costs on the instrument, as a lab plans it (the dry run's estimate).
        let dry = op
            .post(
                "/v1/plans/dry-run",
                &json!({"name": format!("demo {band}"), "plan": plan, "instrument": "gonio-1"}),
            )
            .await?;
        instrument_hours += dry["estimate_s"].as_f64().unwrap_or(0.0) / 3600.0;
        // First the head's calibration, as a lab does it: the beam, the dark current and a
        // white diffuse standard (the simulated lab mounts one by itself); the BSDF scan
        // after it is normalised with what it measures.
        let calibration = op
            .post(
                "/v1/scans",
                &json!({"instrument": "gonio-1", "plan": {"calibration": {"band": band,
                        "standard": {"name": "virtual Spectralon 99 %", "reflectance": 0.99}}}}),
            )
            .await?;
        let calibration_id = calibration["scan"]["id"]
            .as_i64()
            .context("calibration scan id")?;
        let created = op
            .post(
                "/v1/scans",
                &json!({"instrument": "gonio-1", "sample_id": sample["id"], "plan": plan,
                        "calibration_scan_id": calibration_id}),
            )
            .await?;
        scan_ids.push((*band, created["scan"]["id"].as_i64().context("scan id")?));
    }
    for &(band, scan_id) in &scan_ids {
        let scan = until(
            &format!("scan {scan_id} ({band})"),
            Duration::from_secs(1200),
            || async {
                let s = op.get(&format!("/v1/scans/{scan_id}")).await?;
                match s["state"].as_str() {
                    Some("completed") => Ok(Some(s)),
                    Some("queued" | "running") => Ok(None),
                    other => bail!("scan {scan_id} ended {other:?}: {}", s["reason"]),
                }
            },
        )
        .await?;
        let points = scan["points_done"].as_i64().unwrap_or(0);
        let cal = &scan["calibration"];
        say!(
            out,
            "scan {scan_id} ({band}): {points} points at {} incidences on the simulated goniophotometer, \
             calibrated by scan {} (detector {:.4e} sr from the standard, spread {:.2} %; dark {:.2e} A; \
             beam noise {:.3} %; its beam reference +/- {:.3} %)",
            incident.len(),
            scan["calibration_scan_id"],
            cal["detector_solid_angle_sr"].as_f64().unwrap_or(f64::NAN),
            100.0 * cal["standard_spread"].as_f64().unwrap_or(f64::NAN),
            cal["dark_current_a"].as_f64().unwrap_or(f64::NAN),
            100.0 * cal["beam_noise_relative"].as_f64().unwrap_or(f64::NAN),
            100.0 * cal["reference_relative_error"].as_f64().unwrap_or(f64::NAN),
        );
        scans_done.push(scan);
    }
    say!(
        out,
        "instrument time for {} scan(s), as the dry run estimates it: {instrument_hours:.1} h \
         (the simulated lab ran them in {:.0} s)",
        scan_ids.len(),
        t.elapsed().as_secs_f64()
    );
    stage("scan", t);

    // The fit.
    let t = Instant::now();
    let m = op
        .post(
            "/v1/models",
            &json!({"scan_ids": scan_ids.iter().map(|s| s.1).collect::<Vec<_>>(), "symmetry": "isotropic"}),
        )
        .await?;
    let model_id = m["model"]["id"].as_i64().context("model id")?;
    let model = until("the fit", Duration::from_secs(600), || async {
        let v = op.get(&format!("/v1/models/{model_id}")).await?;
        match v["model"]["state"].as_str() {
            Some("ready") => Ok(Some(v)),
            Some("fitting") => Ok(None),
            other => bail!("model {model_id} {other:?}: {}", v["model"]["reason"]),
        }
    })
    .await?;
    say!(
        out,
        "model {model_id}: fitted in {} ms",
        model["model"]["fit_ms"].as_i64().unwrap_or(0)
    );
    stage("fit", t);

    // The files: asked for, generated by the worker, then served from the stored artifact.
    let mut requests: Vec<String> = a.klems.iter().map(|b| format!("basis={b}")).collect();
    if !a.front_only && !a.visible_only {
        // What WINDOW and the shading databases read.
        requests.push("basis=klems-full&profile=window".into());
    }
    if a.ttree_k > 0 {
        let k = a.ttree_k;
        requests.push(format!("basis=ttree&k={k}"));
    }
    let http = reqwest::Client::new();
    let truth = RollerShadeFabric::lab_default();
    let mut all_ok = true;
    for query in &requests {
        let t = Instant::now();
        let url = format!("{base}/v1/models/{model_id}/bsdf?{query}");
        let first = http.get(&url).bearer_auth(&operator).send().await?;
        let first_status = first.status().as_u16();
        let resp = until(
            &format!("the file {query}"),
            Duration::from_secs(600),
            || async {
                let r = http.get(&url).bearer_auth(&operator).send().await?;
                match r.status().as_u16() {
                    200 => Ok(Some(r)),
                    202 => Ok(None),
                    s => bail!("{query}: HTTP {s}: {}", r.text().await.unwrap_or_default()),
                }
            },
        )
        .await?;
        let etag = resp
            .headers()
            .get("etag")
            .and_then(|v| v.to_str().ok())
            .unwrap_or_default()
            .to_string();
        let digest = resp
            .headers()
            .get("content-digest")
            .and_then(|v| v.to_str().ok())
            .unwrap_or_default()
            .to_string();
        let file_id: i64 = resp
            .headers()
            .get("gonio-file-id")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse().ok())
            .context("gonio-file-id")?;
        let bytes = resp.bytes().await?.to_vec();
        let sha = gonio_store::sha256_hex(&bytes);
        let again = http
            .get(&url)
            .bearer_auth(&operator)
            .header("if-none-match", &etag)
            .send()
            .await?
            .status()
            .as_u16();
        stage(&format!("generate {query}"), t);
        let t = Instant::now();
        let report = op.get(&format!("/v1/files/{file_id}")).await?;
        let (status, cert) = rev
            .call(
                reqwest::Method::POST,
                &format!("/v1/files/{file_id}/certificate"),
                None,
                &[],
            )
            .await?;
        let name = query.replace("basis=", "").replace(['&', '='], "-");
        let xml_path = dir.join(format!("{name}.xml"));
        let cert_path = dir.join(format!("{name}.cert.json"));
        std::fs::write(&xml_path, &bytes)?;
        say!(
            out,
            "{query}: first request HTTP {first_status}, then 200 ({} bytes, ETag {}, {} the body's SHA-256; \
             Content-Digest {digest}); If-None-Match: HTTP {again}",
            bytes.len(),
            &etag,
            if etag == format!("\"{sha}\"") {
                "="
            } else {
                "!="
            },
        );
        for c in report["file"]["qa"]["gate"]["checks"]
            .as_array()
            .cloned()
            .unwrap_or_default()
        {
            say!(
                out,
                "  gate {:8} {}  {}",
                c["name"].as_str().unwrap_or(""),
                if c["passed"] == true { "pass" } else { "FAIL" },
                c["detail"].as_str().unwrap_or("")
            );
        }
        // Errors against the truth of the virtual fabric, at each measured incidence.
        say!(
            out,
            "  {:>7} {:>4} {:>6} {:>10} {:>10} {:>10} {:>10}",
            "",
            "",
            "theta",
            "truth",
            "readings",
            "file",
            "file-truth"
        );
        let mut worst = 0.0f64;
        for e in report["file"]["errors"]["totals"]
            .as_array()
            .cloned()
            .unwrap_or_default()
        {
            let th = e["theta_in_deg"].as_f64().unwrap_or(0.0);
            let ph = e["phi_in_deg"].as_f64().unwrap_or(0.0);
            let comp = e["component"].as_str().unwrap_or("");
            let band: SpectralBand = serde_json::from_value(e["band"].clone()).unwrap_or_default();
            let tot = true_totals(
                truth.in_band(band).as_ref(),
                &Direction::from_angles_deg(th, ph)?,
            );
            let true_total = if comp.starts_with('t') {
                tot.transmission
            } else {
                tot.reflection
            };
            let file_total = e["file_total"].as_f64().unwrap_or(f64::NAN);
            worst = worst.max((file_total - true_total).abs());
            say!(
                out,
                "  {:>7} {:>4} {:6.1} {:10.4} {:10.4} {:10.4} {:+10.4}",
                band.name(),
                comp,
                th,
                true_total,
                e["measured_total"].as_f64().unwrap_or(f64::NAN),
                file_total,
                file_total - true_total
            );
        }
        say!(
            out,
            "  largest |file - truth| of a hemispherical total: {worst:.4}"
        );
        if status.as_u16() != 201 {
            say!(
                out,
                "  certification refused: HTTP {status}: {}",
                cert["detail"].as_str().unwrap_or("")
            );
            all_ok = false;
            stage(&format!("certify {query}"), t);
            files_done.push(json!({
                "request": query, "file_id": file_id, "bytes": bytes.len(), "etag": etag,
                "xml": xml_path, "gate": report["file"]["qa"]["gate"],
                "largest_total_error": worst, "certified": false, "refusal": cert,
            }));
            continue;
        }
        std::fs::write(&cert_path, serde_json::to_string_pretty(&cert)?)?;
        stage(&format!("certify {query}"), t);
        // Offline: only the two files and the public key.
        let t = Instant::now();
        let file = std::fs::read(&xml_path)?;
        let cert: CertificateFile = serde_json::from_str(&std::fs::read_to_string(&cert_path)?)?;
        let lab = read_public_key(&public)?;
        let v = verify(&file, &cert, &lab);
        let mut tampered = file.clone();
        if let Some(b) = tampered.iter_mut().rev().find(|b| b.is_ascii_digit()) {
            *b = if *b == b'9' { b'8' } else { *b + 1 };
        }
        let vt = verify(&tampered, &cert, &lab);
        say!(
            out,
            "  certified and verified offline: {} ({}); a one-digit change fails: {}",
            if v.ok() { "OK" } else { "FAILED" },
            xml_path.display(),
            if vt.ok() { "NO" } else { "yes" }
        );
        all_ok &= v.ok() && !vt.ok() && etag == format!("\"{sha}\"") && again == 304;
        files_done.push(json!({
            "request": query, "file_id": file_id, "bytes": bytes.len(), "etag": etag,
            "etag_is_sha256": etag == format!("\"{sha}\""), "if_none_match_status": again,
            "xml": xml_path, "certificate": cert_path, "gate": report["file"]["qa"]["gate"],
            "largest_total_error": worst, "certified": true, "verified": v.ok(),
            "tampering_detected": !vt.ok(),
        }));
        stage(&format!("verify {query}"), t);
    }
    say!(out, "\nstage                          seconds");
    for s in &stages {
        say!(out, "{:30} {:8.3}", s.name, s.seconds);
    }
    say!(out, "{:30} {:8.3}", "total", t_all.elapsed().as_secs_f64());
    say!(
        out,
        "\nfiles in {} (verify again: gonio verify FILE.xml FILE.cert.json --public-key {})",
        dir.display(),
        public.display()
    );
    say!(out, "demo {}", if all_ok { "passed" } else { "FAILED" });
    out.document(&json!({
        "service": base,
        "database": settings.database,
        "scans": scans_done,
        "model": model["model"],
        "files": files_done,
        "stages": stages.iter().map(|s| json!({"stage": s.name, "seconds": s.seconds})).collect::<Vec<_>>(),
        "total_s": t_all.elapsed().as_secs_f64(),
        "directory": dir,
        "public_key": public,
        "passed": all_ok,
    }))?;
    if a.serve {
        let (_, admin) = create_token(&store, "demo console", &[Scope::Admin], None).await?;
        if out.is_json() {
            out.event(&json!({"event": "serving", "console": format!("{base}/"), "token": admin}));
        } else {
            println!("\nthe web console: {base}/ (sign in with {admin}); Ctrl-C stops the service");
        }
        tokio::signal::ctrl_c().await?;
    }
    let _ = tx.send(());
    let _ = tokio::time::timeout(Duration::from_secs(10), server).await;
    store.close().await;
    Ok(all_ok)
}
