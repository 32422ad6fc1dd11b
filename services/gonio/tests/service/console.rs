//! The web console in a real browser: Debian's Chromium, headless, driven over WebDriver by
//! chromedriver. A lab day on the simulated lab: sign in, make a sample and a plan (its dry run
//! first), submit a scan and watch it fill the hemisphere, fit it, request a tensor tree, look
//! at it in the viewer, certify it as a reviewer, download it and its certificate, verify them;
//! refused actions show the problem's detail, and what a session may not do is not offered.
//! Screenshots of each page go to target/console-screenshots/.
//!
//! Without Chromium and chromedriver the test is skipped with a note; with
//! GONIO_REQUIRE_ORACLE=1 (as `.ci/run` sets, after installing them) it fails.

use crate::support::webdriver::{self, Browser};
use crate::support::*;
use gonio_service::config::Settings;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn screenshots() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .expect("target/")
        .join("console-screenshots")
}

async fn sign_in(b: &Browser, base: &str, token: &str) {
    b.goto(&format!("{base}/")).await;
    let field = b.find("input#token").await;
    assert!(b.url().await.contains("/sign-in"), "{}", b.url().await);
    b.type_into(&field, token).await;
    b.click(&b.find("form button[type=submit]").await).await;
    b.wait_for("h1", |t| t == "Instruments and queue").await;
}

async fn sign_out(b: &Browser) {
    b.click(&b.find("form.who button").await).await;
    b.find("input#token").await;
}

/// Every control of the page has a label (its own, or `aria-label`), and none is out of the
/// keyboard's reach (no positive tabindex reordering, no click handler on a non-control).
async fn assert_labelled(b: &Browser) {
    let unlabelled = b
        .script(
            "return [...document.querySelectorAll('input:not([type=hidden]), select, textarea, canvas[tabindex]')]
               .filter(e => !(e.labels && e.labels.length) && !e.getAttribute('aria-label'))
               .map(e => e.outerHTML)
               .concat([...document.querySelectorAll('[tabindex]')]
                 .filter(e => Number(e.getAttribute('tabindex')) > 0).map(e => e.outerHTML))",
            json!([]),
        )
        .await;
    assert_eq!(unlabelled, json!([]), "on {}", b.url().await);
}

/// Waits until every image of the page has loaded; each one's width and address.
async fn figures_loaded(b: &Browser) -> serde_json::Value {
    b.script_async(
        "const done = arguments[arguments.length - 1];
         const imgs = [...document.querySelectorAll('img')];
         const check = () => imgs.every(i => i.complete && i.naturalWidth > 0)
           ? done(imgs.map(i => [i.naturalWidth, i.src])) : setTimeout(check, 100);
         check();",
        json!([]),
    )
    .await
}

/// Waits until the page at `url`, reloaded, shows `text` in `css`.
async fn reload_until(b: &Browser, url: &str, css: &str, text: &str) {
    let started = Instant::now();
    loop {
        b.goto(url).await;
        for e in b.find_all(css).await {
            if b.text(&e).await.contains(text) {
                return;
            }
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "{url} never showed {text:?} in {css}"
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lab_day_in_the_browser() {
    let Some((driver, chromium)) = webdriver::browser() else {
        assert!(
            std::env::var("GONIO_REQUIRE_ORACLE").as_deref() != Ok("1"),
            "chromium and chromium-driver are not installed (scripts/install-oracles.sh installs them)"
        );
        eprintln!("note: chromium or chromedriver is missing; the browser test is skipped");
        return;
    };
    let dir = scratch("console");
    let shots = screenshots();
    std::fs::create_dir_all(&shots).unwrap();
    let key = gonio_workers::certify::LabKey::generate().unwrap();
    key.write(&dir.join("lab.key"), &dir.join("lab.pub"))
        .unwrap();
    let mut settings = Settings {
        listen: "127.0.0.1:0".into(),
        database: format!("sqlite://{}", dir.join("gonio.db").display()),
        signing_key: Some(dir.join("lab.key").display().to_string()),
        ..Settings::default()
    };
    for i in &mut settings.instruments {
        i.settings.sim_speed = 20_000.0;
    }
    let svc = start_with(&settings).await;
    let base = svc.base.clone();
    let b = Browser::start(&driver, &chromium).await;

    // Signing in: a wrong token is refused with the reason; the operator's opens the console.
    b.goto(&format!("{base}/scans")).await;
    let field = b.find("input#token").await;
    b.screenshot(&shots.join("sign-in.png")).await;
    b.type_into(&field, "gsk_not-a-token").await;
    b.click(&b.find("form button[type=submit]").await).await;
    b.wait_for("p.detail", |t| t.contains("not a live token"))
        .await;
    sign_in(&b, &base, &svc.tokens["operate"]).await;
    b.wait_for("#instruments td", |t| t == "gonio-1").await;
    assert_labelled(&b).await;
    b.screenshot(&shots.join("instruments.png")).await;

    // A sample.
    b.goto(&format!("{base}/samples")).await;
    assert_labelled(&b).await;
    for (id, v) in [
        ("sample-name", "Grey screen 5 %"),
        ("sample-manufacturer", "Example Fabrics"),
        ("sample-product", "SC-5"),
        ("sample-thickness", "0.6"),
        ("sample-openness", "0.05"),
    ] {
        b.type_into(&b.find(&format!("#{id}")).await, v).await;
    }
    b.click(
        &b.find("form[data-url='/v1/samples'] button[type=submit]")
            .await,
    )
    .await;
    b.wait_for("td", |t| t == "Grey screen 5 %").await;

    // A plan: a refused one names its field; the dry run estimates; then it is stored.
    b.goto(&format!("{base}/plans")).await;
    b.type_into(&b.find("#plan-name").await, "two incidences")
        .await;
    let plan = b.find("#plan-body").await;
    b.type_into(
        &plan,
        r#"{"bsdf": {"incident": [{"theta_deg": 200, "phi_deg": 0}], "coverage": "sphere", "step_deg": 30}}"#,
    )
    .await;
    b.click(&b.find("button[data-show='dry-run']").await).await;
    b.wait_for("form .problem", |t| {
        t.contains("/plan/bsdf/incident/0/theta_deg")
    })
    .await;
    b.screenshot(&shots.join("refused.png")).await;
    b.type_into(
        &plan,
        r#"{"bsdf": {"incident": [{"theta_deg": 0, "phi_deg": 0}, {"theta_deg": 45, "phi_deg": 0}],
            "coverage": "sphere", "step_deg": 5, "chunk_points": 256,
            "refinement": {"pattern": "square", "step_deg": 0.25, "radius_deg": 1.5}}}"#,
    )
    .await;
    b.click(&b.find("button[data-show='dry-run']").await).await;
    b.wait_for("#dry-run", |t| t.contains("points, about"))
        .await;
    b.screenshot(&shots.join("plans.png")).await;
    b.click(
        &b.find("form[data-url='/v1/plans'] button:not(.secondary)")
            .await,
    )
    .await;
    b.wait_for("td", |t| t == "two incidences").await;

    // The scan, submitted and watched until it completes; its hemispheres fill in.
    b.goto(&format!("{base}/scans")).await;
    let sample = b
        .wait_for("#scan-sample option", |t| t.ends_with("Grey screen 5 %"))
        .await;
    b.click(&sample).await;
    b.click(
        &b.find("form[data-url='/v1/scans'] button[type=submit]")
            .await,
    )
    .await;
    b.wait_for("h1", |t| t.starts_with("Scan ")).await;
    let scan_url = b.url().await;
    b.wait_for("[data-state]", |t| t == "completed").await;
    let drawn = b
        .script(
            "return Number(document.getElementById('hemisphere').dataset.points || 0)",
            json!([]),
        )
        .await;
    assert!(drawn.as_f64().unwrap_or(0.0) > 100.0, "{drawn}");
    b.wait_for("[data-incident]", |t| t.starts_with("theta "))
        .await;
    // How often the page asked for new points while it was open (for the record; the page
    // keeps a 500 ms timer beside the event stream).
    let refresh = b
        .script(
            "const r = performance.getEntriesByType('resource')
               .filter(e => e.name.includes('/points?'));
             return [r.length, (r[r.length - 1].startTime - r[0].startTime) / 1000];",
            json!([]),
        )
        .await;
    println!(
        "scan page: {} point requests over {:.1} s",
        refresh[0],
        refresh[1].as_f64().unwrap_or(0.0)
    );
    assert_labelled(&b).await;
    b.screenshot(&shots.join("scan.png")).await;
    let scan_id: i64 = scan_url.rsplit('/').next().unwrap().parse().unwrap();

    // The fit, with a symmetry chosen; its report.
    b.goto(&format!("{base}/models")).await;
    b.click(&b.find(&format!("#fit-scan-{scan_id}")).await)
        .await;
    let symmetry = b.find("#fit-symmetry option[value='isotropic']").await;
    b.click(&symmetry).await;
    b.click(
        &b.find("form[data-url='/v1/models'] button[type=submit]")
            .await,
    )
    .await;
    b.wait_for("h1", |t| t.starts_with("Model ")).await;
    let model_url = b.url().await;
    reload_until(&b, &model_url, "dd .state", "ready").await;
    b.find("section h3").await;
    assert_labelled(&b).await;
    b.screenshot(&shots.join("model.png")).await;

    // A tensor tree, requested and waited for; the operator may not certify it.
    let basis = b.find("#file-basis option[value='ttree']").await;
    b.click(&basis).await;
    b.type_into(&b.find("#file-k").await, "5").await;
    b.click(&b.find("form[data-request-file] button[type=submit]").await)
        .await;
    b.wait_for("h1", |t| t.starts_with("File ")).await;
    let file_url = b.url().await;
    let file_id: i64 = file_url.rsplit('/').next().unwrap().parse().unwrap();
    b.find("table.gate td").await;
    assert!(
        b.find_all("button[data-url$='/certificate']")
            .await
            .is_empty(),
        "an operator is not offered certification"
    );
    // The server refuses it anyway, with the session's own CSRF token.
    let refused = b
        .script_async(
            "const done = arguments[arguments.length - 1];
             fetch(arguments[0], {method: 'POST', headers: {'X-CSRF-Token':
               document.querySelector('meta[name=csrf-token]').content}})
               .then(r => r.json().then(j => done([r.status, j.type])));",
            json!([format!("/v1/files/{file_id}/certificate")]),
        )
        .await;
    assert_eq!(refused[0], 403, "{refused}");
    // And a state change without the CSRF token is refused whatever the scope.
    let forged = b
        .script_async(
            "const done = arguments[arguments.length - 1];
             fetch('/v1/scans/1/pause', {method: 'POST'})
               .then(r => r.json().then(j => done([r.status, j.type])));",
            json!([]),
        )
        .await;
    assert_eq!(forged[0], 403, "{forged}");
    assert!(
        forged[1].as_str().unwrap().ends_with("csrf-token-mismatch"),
        "{forged}"
    );
    b.screenshot(&shots.join("file.png")).await;

    // The viewer: pick an incidence on the incident hemisphere, the figures follow.
    b.goto(&format!("{base}/viewer?file={file_id}&component=tf"))
        .await;
    let picker = b.find("#incident-picker").await;
    b.click(&picker).await;
    let loaded = figures_loaded(&b).await;
    assert_eq!(loaded.as_array().unwrap().len(), 2, "{loaded}");
    assert!(
        loaded[0][1].as_str().unwrap().contains("theta_n="),
        "{loaded}"
    );
    assert_labelled(&b).await;
    b.screenshot(&shots.join("viewer.png")).await;
    // A file of someone else's, uploaded: a measured Klems file of WINDOW's.
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/xml/klems_aniso_high.xml");
    b.send_keys(
        &b.find("#upload-file").await,
        fixture.canonicalize().unwrap().to_str().unwrap(),
    )
    .await;
    b.click(&b.find("form#upload button").await).await;
    b.wait_for("section p", |t| t.starts_with("klems_aniso_high.xml: "))
        .await;
    assert!(
        b.url().await.contains("/viewer?upload="),
        "{}",
        b.url().await
    );
    let uploaded = figures_loaded(&b).await;
    assert_eq!(uploaded.as_array().unwrap().len(), 2, "{uploaded}");

    // A rank-4 tree too, from a scan at two incident azimuths fitted quadrilateral (through the
    // API), in the viewer.
    let api = svc.client("operate");
    let plan4 = json!({"bsdf": {
        "incident": [{"theta_deg": 0, "phi_deg": 0}, {"theta_deg": 45, "phi_deg": 0},
                     {"theta_deg": 45, "phi_deg": 90}],
        "coverage": "sphere", "step_deg": 10, "chunk_points": 256,
        "refinement": {"pattern": "square", "step_deg": 0.25, "radius_deg": 1.5}}});
    let sample_id = api.get("/v1/samples").await.unwrap()[0]["id"].clone();
    let op = api
        .post(
            "/v1/scans",
            &json!({"instrument": "gonio-1", "sample_id": sample_id, "plan": plan4}),
        )
        .await
        .unwrap();
    let scan4 = op["scan"]["id"].as_i64().unwrap();
    eventually("the second scan", || {
        let api = api.clone();
        async move {
            let s = api.get(&format!("/v1/scans/{scan4}")).await.ok()?;
            (s["state"] == "completed").then_some(())
        }
    })
    .await;
    let m4 = api
        .post(
            "/v1/models",
            &json!({"scan_ids": [scan4], "symmetry": "quadrilateral"}),
        )
        .await
        .unwrap();
    let m4 = m4["model"]["id"].as_i64().unwrap();
    let operate = svc.tokens["operate"].clone();
    let tree4 = eventually("the rank-4 tree", || {
        let (base, operate) = (base.clone(), operate.clone());
        async move {
            let r = reqwest::Client::new()
                .get(format!("{base}/v1/models/{m4}/bsdf?basis=ttree&k=4"))
                .bearer_auth(&operate)
                .send()
                .await
                .ok()?;
            (r.status() == 200).then(|| {
                r.headers()["gonio-file-id"]
                    .to_str()
                    .unwrap()
                    .parse::<i64>()
                    .unwrap()
            })
        }
    })
    .await;
    b.goto(&format!("{base}/viewer?file={tree4}&component=tf"))
        .await;
    b.wait_for("section p", |t| t.contains("Anisotropic_Tensor_Tree"))
        .await;
    let rank4 = figures_loaded(&b).await;
    assert_eq!(rank4.as_array().unwrap().len(), 2, "{rank4}");

    // The reviewer certifies; the file and its certificate download through the session.
    sign_out(&b).await;
    sign_in(&b, &base, &svc.tokens["certify"]).await;
    b.goto(&file_url).await;
    b.click(&b.find("button[data-url$='/certificate']").await)
        .await;
    b.wait_for("dd", |t| t.starts_with("signed by key")).await;
    let got = b
        .script_async(
            "const done = arguments[arguments.length - 1];
             const get = (u) => fetch(u).then(r => r.text().then(t => [r.status, r.headers.get('ETag'), t]));
             Promise.all([get(arguments[0]), get(arguments[1])]).then(done);",
            json!([
                format!("/v1/files/{file_id}/xml"),
                format!("/v1/files/{file_id}/certificate")
            ]),
        )
        .await;
    assert_eq!(got[0][0], 200, "{}", got[0]);
    let xml = got[0][2].as_str().unwrap().to_string();
    let etag = got[0][1].as_str().unwrap().to_string();
    assert_eq!(
        etag,
        format!("\"{}\"", gonio_store::sha256_hex(xml.as_bytes())),
        "the download is the file its ETag names"
    );
    let (xml_path, cert_path) = (dir.join("tree.xml"), dir.join("tree.cert.json"));
    std::fs::write(&xml_path, &xml).unwrap();
    std::fs::write(&cert_path, got[1][2].as_str().unwrap()).unwrap();

    // Verify: the file against its certificate; a changed file fails.
    b.goto(&format!("{base}/certificates")).await;
    assert_labelled(&b).await;
    b.send_keys(&b.find("#verify-file").await, xml_path.to_str().unwrap())
        .await;
    b.send_keys(&b.find("#verify-cert").await, cert_path.to_str().unwrap())
        .await;
    b.click(&b.find("form#verify button").await).await;
    b.wait_for("#verdict .verdict", |t| t.contains("is the certified file"))
        .await;
    b.screenshot(&shots.join("certificates.png")).await;
    let tampered = dir.join("tampered.xml");
    std::fs::write(&tampered, xml.replacen("<", "<!-- changed -->\n<", 1)).unwrap();
    b.goto(&format!("{base}/certificates")).await;
    b.send_keys(&b.find("#verify-file").await, tampered.to_str().unwrap())
        .await;
    b.send_keys(&b.find("#verify-cert").await, cert_path.to_str().unwrap())
        .await;
    b.click(&b.find("form#verify button").await).await;
    b.wait_for("#verdict .verdict", |t| t.contains("does not match"))
        .await;

    // A reader is offered nothing that changes state.
    sign_out(&b).await;
    sign_in(&b, &base, &svc.tokens["read"]).await;
    b.goto(&format!("{base}/scans")).await;
    b.find("h1").await;
    assert!(b.find_all("form[data-url='/v1/scans']").await.is_empty());
    b.goto(&format!("{base}/models")).await;
    b.find("h1").await;
    assert!(b.find_all("form[data-url='/v1/models']").await.is_empty());

    assert_labelled(&b).await;

    // How long the pages take, for the record (the bench is the place for limits).
    let timings = b
        .script_async(
            "const done = arguments[arguments.length - 1];
             const pages = arguments[0];
             (async () => {
               const out = [];
               for (const p of pages) {
                 const t = [];
                 for (let k = 0; k < 5; k++) {
                   const t0 = performance.now();
                   await (await fetch(p)).text();
                   t.push(performance.now() - t0);
                 }
                 t.sort((a, b) => a - b);
                 out.push([p, t[2]]);
               }
               return out;
             })().then(done);",
            json!([[
                "/",
                "/scans",
                scan_url.trim_start_matches(&base),
                "/samples",
                "/plans",
                "/models",
                model_url.trim_start_matches(&base),
                "/files",
                file_url.trim_start_matches(&base),
                format!("/viewer?file={file_id}"),
                "/certificates"
            ]]),
        )
        .await;
    println!("page times (median of 5, ms): {timings}");
    b.quit().await;
    svc.stop().await;
}
