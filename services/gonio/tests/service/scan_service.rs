//! The scan service end to end, over real HTTP on loopback and a real database (SQLite; and
//! PostgreSQL when GONIO_TEST_POSTGRES_URL is set): submit a scan to the simulated
//! goniophotometer, watch it complete over SSE, export its data; controls, faults, the queue.

use crate::support::*;
use futures::StreamExt;
use gonio_store::ScanState;
use serde_json::{Value, json};

async fn sample(c: &gonio_client::Client) -> i64 {
    c.post(
        "/v1/samples",
        &json!({"name": "Grey screen 5%", "manufacturer": "Example Fabrics", "product": "SC-5",
                "thickness_mm": 0.6, "openness": 0.05, "device_type": "Woven shade"}),
    )
    .await
    .unwrap()["id"]
        .as_i64()
        .unwrap()
}

/// Queues a calibration of gonio-serial naming a Spectralon standard of reflectance 0.99
/// (whatever is mounted).
async fn calibrate_with_spectralon(c: &gonio_client::Client) -> i64 {
    c.post(
        "/v1/scans",
        &json!({"instrument": "gonio-serial", "plan": {"calibration": {
            "standard": {"name": "Spectralon SRS-99 #4411", "reflectance": 0.99}}}}),
    )
    .await
    .unwrap()["scan"]["id"]
        .as_i64()
        .unwrap()
}

async fn wait_state(c: &gonio_client::Client, id: i64, want: ScanState) -> Value {
    eventually(&format!("scan {id} {want}"), || async {
        let s = c.get(&format!("/v1/scans/{id}")).await.ok()?;
        (s["state"] == want.as_str()).then_some(s)
    })
    .await
}

async fn submit_watch_export(db: &str, url: &str) {
    let svc = start(url, &gonio_instrument("gonio-1", "")).await;
    let op = svc.client("operate");
    let sample_id = sample(&op).await;
    let dry = op
        .post(
            "/v1/plans/dry-run",
            &json!({"name": "small", "plan": small_plan(), "instrument": "gonio-1"}),
        )
        .await
        .unwrap();
    let (status, created) = op
        .call(
            reqwest::Method::POST,
            "/v1/scans",
            Some(&json!({"instrument": "gonio-1", "sample_id": sample_id, "plan": small_plan()})),
            &[("Idempotency-Key", "e2e-1")],
        )
        .await
        .unwrap();
    assert_eq!(status, 202, "{db}: {created}");
    let id = created["scan"]["id"].as_i64().unwrap();
    // What it will read of its first passes: the dry run's points less those it skips.
    assert_eq!(
        created["scan"]["points_total"].as_i64(),
        Some(dry["point_count"].as_i64().unwrap() - dry["unreachable_points"].as_i64().unwrap()),
        "{db}: {dry}"
    );
    // Watch over SSE until the stream ends (it ends when the scan is final).
    let mut events = svc.client("read").events(id, 0).await.unwrap();
    let mut seen = vec![];
    let bounded = tokio::time::timeout(BOUND, async {
        while let Some(e) = events.next().await {
            seen.push(e.unwrap());
        }
    })
    .await;
    assert!(
        bounded.is_ok(),
        "{db}: the event stream ended within its bound"
    );
    let last = seen.last().unwrap();
    assert_eq!(
        (last.event.as_str(), last.data["state"].as_str()),
        ("state", Some("completed")),
        "{db}: {seen:?}"
    );
    let ids: Vec<i64> = seen.iter().filter_map(|e| e.id).collect();
    assert_eq!(
        ids,
        (1..=ids.len() as i64).collect::<Vec<_>>(),
        "{db}: every event, in order"
    );
    assert!(seen.iter().any(|e| e.event == "progress"), "{db}");
    // Last-Event-ID replays exactly what came after it.
    let replay: Vec<_> = svc
        .client("read")
        .events(id, 3)
        .await
        .unwrap()
        .collect()
        .await;
    assert_eq!(replay.len(), seen.len() - 3, "{db}");
    assert_eq!(replay[0].as_ref().unwrap().id, Some(4), "{db}");
    // The data: JSON, and one pab-opto file per incident direction and component.
    let data = op.get(&format!("/v1/scans/{id}/data")).await.unwrap();
    let scan = &data["scan"];
    assert_eq!(scan["state"], "completed", "{db}");
    let n = data["bsdf_points"].as_array().unwrap().len() as i64;
    assert_eq!(n, scan["points_done"].as_i64().unwrap(), "{db}");
    assert!(n > 20, "{db}: {n} points");
    // A completed scan's total is what it holds.
    assert_eq!(scan["points_total"], scan["points_done"], "{db}");
    let files = op
        .get(&format!("/v1/scans/{id}/data/pabopto"))
        .await
        .unwrap();
    let files = files.as_array().unwrap();
    assert!(files.len() >= 2, "{db}: {files:?}");
    let text = op
        .get_text(files[0]["href"].as_str().unwrap())
        .await
        .unwrap();
    let parsed =
        gonio_core::pabopto::read_pabopto(&text, std::path::Path::new("export.dat")).unwrap();
    assert_eq!(
        parsed.sample_name.as_deref(),
        Some("Grey screen 5%"),
        "{db}"
    );
    assert_eq!(
        parsed.scan.points.len() as u64,
        files[0]["points"].as_u64().unwrap(),
        "{db}"
    );
    // An export of a final scan is an immutable artifact with a strong ETag.
    let http = reqwest::Client::new();
    let url = format!("{}{}", svc.base, files[0]["href"].as_str().unwrap());
    let r = http
        .get(&url)
        .bearer_auth(&svc.tokens["read"])
        .send()
        .await
        .unwrap();
    let etag = r.headers()["etag"].to_str().unwrap().to_string();
    let location = r.headers()["content-location"]
        .to_str()
        .unwrap()
        .to_string();
    assert_eq!(
        etag,
        format!("\"{}\"", location.rsplit('/').next().unwrap()),
        "{db}"
    );
    let r = http
        .get(&url)
        .bearer_auth(&svc.tokens["read"])
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 304, "{db}");
    let artifact = op.get_text(&location).await.unwrap();
    assert_eq!(artifact, text, "{db}");
    // A retried create with the same key gets the same scan, not a second one.
    let (status, again) = op
        .call(
            reqwest::Method::POST,
            "/v1/scans",
            Some(&json!({"instrument": "gonio-1", "sample_id": sample_id, "plan": small_plan()})),
            &[("Idempotency-Key", "e2e-1")],
        )
        .await
        .unwrap();
    assert_eq!(
        (status.as_u16(), again["scan"]["id"].as_i64()),
        (202, Some(id)),
        "{db}"
    );
    let runs = op.get(&format!("/v1/scans/{id}/runs")).await.unwrap();
    assert_eq!(runs.as_array().unwrap().len(), 1, "{db}");
    eprintln!(
        "{db}: scan {id}: {n} points, {} events, {} pab-opto files",
        seen.len(),
        files.len()
    );
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scan_of_the_simulated_goniophotometer_completes_and_exports() {
    submit_watch_export("sqlite", &sqlite_url("e2e")).await;
    if let Some(url) = postgres_url("e2e").await {
        submit_watch_export("postgres", &url).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pause_resume_and_abort_at_checkpoints_and_a_device_fault_pauses_with_its_reason() {
    let svc = start(
        &sqlite_url("controls"),
        &(gonio_instrument("gonio-1", "")
            + &gonio_instrument("gonio-2", ", sim_fault_after_points = 10")),
    )
    .await;
    let op = svc.client("operate");
    let plan = json!({"bsdf": {"incident": [{"theta_deg": 0.0, "phi_deg": 0.0}, {"theta_deg": 30.0, "phi_deg": 0.0}, {"theta_deg": 60.0, "phi_deg": 0.0}],
        "coverage": "sphere", "step_deg": 30.0, "chunk_points": 4}});
    let a = op
        .post("/v1/scans", &json!({"instrument": "gonio-1", "plan": plan}))
        .await
        .unwrap()["scan"]["id"]
        .as_i64()
        .unwrap();
    let f = op
        .post("/v1/scans", &json!({"instrument": "gonio-2", "plan": plan}))
        .await
        .unwrap()["scan"]["id"]
        .as_i64()
        .unwrap();
    // Two instruments run at once; the faulty one pauses with the fault as its reason.
    let paused = wait_state(&op, f, ScanState::Paused).await;
    let reason = paused["reason"].as_str().unwrap();
    assert!(reason.starts_with("device fault"), "{reason}");
    assert!(paused["points_done"].as_i64().unwrap() >= 8, "{paused}");
    // Pause the other at its next checkpoint, then resume it to completion.
    eventually("scan a running", || async {
        let s = op.get(&format!("/v1/scans/{a}")).await.ok()?;
        (s["state"] == "running" || s["state"] == "completed").then_some(())
    })
    .await;
    let r = op.post(&format!("/v1/scans/{a}/pause"), &json!({})).await;
    if r.is_ok() {
        let p = eventually("scan a paused or completed", || async {
            let s = op.get(&format!("/v1/scans/{a}")).await.ok()?;
            (s["state"] == "paused" || s["state"] == "completed").then_some(s)
        })
        .await;
        if p["state"] == "paused" {
            op.post(&format!("/v1/scans/{a}/resume"), &json!({}))
                .await
                .unwrap();
        }
    }
    let done = wait_state(&op, a, ScanState::Completed).await;
    // The fault was one-shot: resuming the faulty scan completes it, with nothing lost or doubled.
    op.post(&format!("/v1/scans/{f}/resume"), &json!({}))
        .await
        .unwrap();
    let fdone = wait_state(&op, f, ScanState::Completed).await;
    assert_eq!(
        fdone["points_done"], done["points_done"],
        "the same plan gives the same points"
    );
    let data = op.get(&format!("/v1/scans/{f}/data")).await.unwrap();
    let pts = data["bsdf_points"].as_array().unwrap();
    let mut keys: Vec<(i64, String, String)> = pts
        .iter()
        .map(|p| {
            (
                p["incident_index"].as_i64().unwrap(),
                p["theta_out_deg"].to_string(),
                p["phi_out_deg"].to_string(),
            )
        })
        .collect();
    let total = keys.len();
    keys.sort();
    keys.dedup();
    assert_eq!(keys.len(), total, "no point duplicated across the fault");
    let runs = op.get(&format!("/v1/scans/{f}/runs")).await.unwrap();
    assert_eq!(runs[0]["exit_status"], "paused");
    // Stop a running scan at its next checkpoint: it ends `stopped`, its data kept.
    let big = json!({"bsdf": {"incident": [{"theta_deg": 0.0, "phi_deg": 0.0}, {"theta_deg": 20.0, "phi_deg": 90.0},
        {"theta_deg": 45.0, "phi_deg": 0.0}, {"theta_deg": 70.0, "phi_deg": 90.0}], "coverage": "sphere", "step_deg": 15.0, "chunk_points": 4}});
    let b = op
        .post("/v1/scans", &json!({"instrument": "gonio-1", "plan": big}))
        .await
        .unwrap()["scan"]["id"]
        .as_i64()
        .unwrap();
    eventually("scan b past its first checkpoint", || async {
        let s = op.get(&format!("/v1/scans/{b}")).await.ok()?;
        (s["chunks_done"].as_i64()? >= 1).then_some(())
    })
    .await;
    let stopping = op.post(&format!("/v1/scans/{b}/stop"), &json!({})).await;
    let ended = eventually("scan b ended", || async {
        let s = op.get(&format!("/v1/scans/{b}")).await.ok()?;
        (s["state"] == "stopped" || s["state"] == "completed").then_some(s)
    })
    .await;
    eprintln!(
        "scan b: {} at {} of {} points",
        ended["state"], ended["points_done"], ended["points_total"]
    );
    if stopping.is_ok() && ended["state"] == "stopped" {
        assert!(
            ended["points_done"].as_i64() < ended["points_total"].as_i64(),
            "{ended}"
        );
        let data = op.get(&format!("/v1/scans/{b}/data")).await.unwrap();
        assert_eq!(
            data["bsdf_points"].as_array().unwrap().len() as i64,
            ended["points_done"].as_i64().unwrap()
        );
    }
    // Abort a queued scan; no run is left running anywhere.
    let q = op
        .post("/v1/scans", &json!({"instrument": "gonio-1", "plan": plan}))
        .await
        .unwrap()["scan"]["id"]
        .as_i64()
        .unwrap();
    op.post(&format!("/v1/scans/{q}/abort"), &json!({}))
        .await
        .unwrap();
    wait_state(&op, q, ScanState::Aborted).await;
    let running = op.get("/v1/scans?state=running").await.unwrap();
    assert_eq!(running["scans"].as_array().unwrap().len(), 0);
    let history = op.get("/v1/history").await.unwrap();
    assert_eq!(history["scans"].as_array().unwrap().len(), 4);
    let instruments = op.get("/v1/instruments").await.unwrap();
    assert!(
        instruments
            .as_array()
            .unwrap()
            .iter()
            .all(|i| i["state"] == "idle"),
        "{instruments}"
    );
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_meter_log_is_stored_and_exported_as_csv() {
    let meters = "[[instrument]]\nid = \"ls100-1\"\nkind = \"luminance_meter\"\nport = \"sim://ls100\"\nsettings = { sim_speed = 50.0 }\n\
                  [[instrument]]\nid = \"t10a-1\"\nkind = \"illuminance_meter\"\nport = \"sim://t10a\"\nsettings = { sim_speed = 50.0 }\n";
    let svc = start(&sqlite_url("meter"), meters).await;
    let op = svc.client("operate");
    let plan = json!({"meter_log": {"interval_ms": 20, "duration_s": 0.2, "chunk_points": 4}});
    let mut ids = vec![];
    for inst in ["ls100-1", "t10a-1"] {
        let op_ = op
            .post("/v1/scans", &json!({"instrument": inst, "plan": plan}))
            .await
            .unwrap();
        assert_eq!(op_["scan"]["points_total"], 11);
        ids.push(op_["scan"]["id"].as_i64().unwrap());
    }
    for (id, unit) in ids.iter().zip(["luminance_cd_m2", "illuminance_lx"]) {
        wait_state(&op, *id, ScanState::Completed).await;
        let csv = op
            .get_text(&format!("/v1/scans/{id}/data/csv"))
            .await
            .unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], format!("t_ms,{unit}"));
        assert_eq!(lines.len(), 12, "{csv}");
        let t: Vec<f64> = lines[1..]
            .iter()
            .map(|l| l.split(',').next().unwrap().parse().unwrap())
            .collect();
        assert!(t.windows(2).all(|w| w[1] >= w[0]), "{csv}");
    }
    // A BSDF plan on a meter is refused, naming the plan.
    let (status, p) = op
        .call(
            reqwest::Method::POST,
            "/v1/scans",
            Some(&json!({"instrument": "ls100-1", "plan": small_plan()})),
            &[],
        )
        .await
        .unwrap();
    assert_eq!(
        (status.as_u16(), p["errors"][0]["pointer"].as_str()),
        (409, Some("/plan"))
    );
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_serial_goniophotometer_is_calibrated_by_a_calibration_scan_and_refuses_without_one() {
    // Hardware as the service sees it (the simulated lab's ptys), with a detector offset the
    // BSDF must not keep: 4e-10 A is more than a Lambertian 0.3's reading at 1e-5 A of beam.
    let dir = scratch("calibrated-lab");
    let config = gonio_sim::lab::LabConfig {
        speed: 2000.0,
        dark_current_a: 4e-10,
        ..Default::default()
    };
    let fabric = std::sync::Arc::new(gonio_sim::virtual_sample::RollerShadeFabric::lab_default());
    let lab = gonio_sim::lab::Lab::start(&dir.join("lab"), config, fabric.clone())
        .await
        .unwrap();
    // No solid angle stated: the instrument connects, but will not scan uncalibrated.
    let instrument = format!(
        "[[instrument]]\nid = \"gonio-serial\"\nkind = \"goniophotometer\"\nport = \"{}\"\nsettings = {{ detector_port = \"{}\" }}\n",
        lab.zaber.path().display(),
        lab.detector.path().display(),
    );
    let svc = start(&sqlite_url("serial-calibration"), &instrument).await;
    let op = svc.client("operate");
    let inst = eventually("the instrument connected", || async {
        let i = op.get("/v1/instruments/gonio-serial").await.ok()?;
        (i["state"] != "offline").then_some(i)
    })
    .await;
    assert_eq!(inst["state"], "idle", "{inst}");
    let bsdf = json!({"instrument": "gonio-serial", "plan": small_plan()});
    let (status, p) = op
        .call(reqwest::Method::POST, "/v1/scans", Some(&bsdf), &[])
        .await
        .unwrap();
    let detail = p["detail"].as_str().unwrap_or_default();
    assert_eq!(status, 409, "{p}");
    assert!(
        detail.contains("calibration scan") && detail.contains("detector_solid_angle_sr"),
        "{detail}"
    );
    // Without a standard and without a stated solid angle the calibration itself is refused.
    let (status, p) = op
        .call(
            reqwest::Method::POST,
            "/v1/scans",
            Some(&json!({"instrument": "gonio-serial", "plan": {"calibration": {}}})),
            &[],
        )
        .await
        .unwrap();
    assert_eq!(
        (status.as_u16(), p["errors"][0]["pointer"].as_str()),
        (409, Some("/plan/calibration/standard")),
        "{p}"
    );
    // The operator mounts a white standard and calibrates.
    lab.scene.mount(Some(std::sync::Arc::new(
        gonio_sim::virtual_sample::GlossyReflector::diffuse_standard(0.99),
    )));
    let cal_id = calibrate_with_spectralon(&op).await;
    let done = wait_state(&op, cal_id, ScanState::Completed).await;
    lab.scene.mount(None);
    let cal = &done["calibration"];
    let truth_sr = lab.config.detector_solid_angle_sr();
    let sr = cal["detector_solid_angle_sr"].as_f64().unwrap();
    let dark = cal["dark_current_a"].as_f64().unwrap();
    assert_eq!(cal["source"], "calibration_scan", "{cal}");
    assert!(
        (sr / truth_sr - 1.0).abs() < 0.003,
        "{sr} sr against {truth_sr}: {cal}"
    );
    assert!((dark / 4e-10 - 1.0).abs() < 0.01, "dark {dark}: {cal}");
    assert!(cal["standard_spread"].as_f64().unwrap() < 0.02, "{cal}");
    assert_eq!(cal["standard_readings"], 16, "{cal}");
    // Sixteen readings of the beam state its relative noise: the lab's is 1e-3 (sixteen
    // readings know a standard deviation to about 18 %).
    let beam_noise = cal["beam_noise_relative"].as_f64().unwrap();
    assert!(beam_noise > 0.6e-3 && beam_noise < 1.5e-3, "{cal}");
    // The standard's readings are the scan's points: reflectance / pi.
    let data = op.get(&format!("/v1/scans/{cal_id}/data")).await.unwrap();
    for p in data["bsdf_points"].as_array().unwrap() {
        let v = p["bsdf_per_sr"].as_f64().unwrap();
        assert!((v * std::f64::consts::PI / 0.99 - 1.0).abs() < 0.01, "{p}");
    }
    // A calibration of another scan kind's or band's head is refused by name.
    let (status, p) = op
        .call(
            reqwest::Method::POST,
            "/v1/scans",
            Some(&json!({"instrument": "gonio-serial", "plan": small_plan(),
                         "calibration_scan_id": cal_id + 1000})),
            &[],
        )
        .await
        .unwrap();
    assert_eq!(
        (status.as_u16(), p["errors"][0]["pointer"].as_str()),
        (404, Some("/calibration_scan_id")),
        "{p}"
    );
    // Now a BSDF scan is accepted, takes the newest calibration, and its values are the
    // virtual fabric's own: the dark current is gone. The same for a sample the calibration
    // was not built around: the glossy fabric, with lobes on reflection and transmission.
    let glossy = std::sync::Arc::new(gonio_sim::virtual_sample::RollerShadeFabric::glossy());
    for (name, sample) in [
        (
            "fabric",
            fabric.clone() as std::sync::Arc<dyn gonio_sim::virtual_sample::AnalyticBsdf>,
        ),
        ("glossy fabric", glossy.clone()),
    ] {
        lab.scene
            .mount((name != "fabric").then(|| std::sync::Arc::clone(&sample)));
        let id = op.post("/v1/scans", &bsdf).await.unwrap()["scan"]["id"]
            .as_i64()
            .unwrap();
        let scan = wait_state(&op, id, ScanState::Completed).await;
        assert_eq!(scan["calibration_scan_id"], cal_id, "{scan}");
        // Its record says what the readings say of themselves: every side covered, no fault.
        let checks = &scan["checks"];
        assert_eq!(
            (checks["fits"].as_bool(), checks["faults"].as_u64()),
            (Some(true), Some(0)),
            "{name}: {checks}"
        );
        let sides = checks["scans"].as_array().unwrap();
        assert_eq!(
            sides.len(),
            4,
            "two incidences, reflected and transmitted: {checks}"
        );
        for c in sides {
            assert!(c["coverage"]["share"].as_f64().unwrap() >= 0.9, "{c}");
            // The peak fitted apart: the 30-degree plan does not refine it, and the readings'
            // own integral spreads its probe reading over tens of degrees.
            assert!(c["total"].as_f64().unwrap() < 1.0, "{c}");
        }
        assert_eq!(scan["calibration"]["calibration_scan_id"], cal_id, "{scan}");
        // Its readings are divided by its own run's beam reference, the mean of sixteen
        // readings: a quarter of the lab's 1e-3 (sixteen know it to about 18 %).
        let reference = scan["calibration"]["reference_relative_error"]
            .as_f64()
            .unwrap_or(f64::NAN);
        assert!(
            (1.5e-4..4e-4).contains(&reference),
            "{}",
            scan["calibration"]
        );
        let data = op.get(&format!("/v1/scans/{id}/data")).await.unwrap();
        let mut errors: Vec<f64> = Vec::new();
        for p in data["bsdf_points"].as_array().unwrap() {
            let at = |k: &str| p[k].as_f64().unwrap();
            let i =
                gonio_core::geom::Direction::from_angles_deg(at("theta_in_deg"), at("phi_in_deg"))
                    .unwrap();
            let o = gonio_core::geom::Direction::from_angles_deg(
                at("theta_out_deg"),
                at("phi_out_deg"),
            )
            .unwrap();
            let truth = sample.reading_per_sr(&i, &o, lab.config.beam_fwhm_deg);
            if truth > 1e-3 {
                errors.push((at("bsdf_per_sr") / truth - 1.0).abs());
            }
        }
        errors.sort_by(f64::total_cmp);
        assert!(
            errors.len() > 20,
            "{name}: {} points compared",
            errors.len()
        );
        let median = errors[errors.len() / 2];
        let worst = errors[errors.len() - 1];
        eprintln!(
            "calibration scan: {cal}\nBSDF scan of the virtual {name}: median relative error \
             {median:.2e}, worst {worst:.2e} over {} points",
            errors.len()
        );
        assert!(
            median < 0.003 && worst < 0.02,
            "{name}: median {median}, worst {worst}"
        );
    }
    // A grey card mounted where the Spectralon it names should be: the solid angle comes out
    // 0.3 / 0.99 of the truth, every BSDF after it 3.3 times too large, and the BSDF scan's
    // record says so at ingest.
    lab.scene.mount(Some(std::sync::Arc::new(
        gonio_sim::virtual_sample::GlossyReflector::diffuse_standard(0.3),
    )));
    let wrong = calibrate_with_spectralon(&op).await;
    wait_state(&op, wrong, ScanState::Completed).await;
    lab.scene.mount(None);
    let id = op.post("/v1/scans", &bsdf).await.unwrap()["scan"]["id"]
        .as_i64()
        .unwrap();
    let scan = wait_state(&op, id, ScanState::Completed).await;
    assert_eq!(scan["calibration_scan_id"], wrong, "{scan}");
    let checks = &scan["checks"];
    assert!(checks["faults"].as_u64().unwrap() > 0, "{checks}");
    let faults: Vec<&Value> = checks["scans"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|c| c["faults"].as_array().unwrap())
        .collect();
    assert!(
        faults
            .iter()
            .any(|f| f["kind"] == "energy_above_one" || f["kind"] == "total_above_one"),
        "{checks}"
    );
    eprintln!("the miscalibrated scan's checks: {checks}");
    // The calibration read the detector's dark noise too: its dark readings' spread, with the
    // meter's resolution (4e-10 A reads on the 2 nA range, in steps of 1e-13 A, coarser than
    // the lab's 2e-14 A of noise).
    let noise = cal["dark_noise_a"].as_f64().unwrap();
    assert!(noise > 2.8e-14 && noise < 1e-13, "{cal}");
    // The detector zeroed again after the good calibration: the calibration takes off an
    // offset that is no longer there, every reading is 4e-10 A low, and the record says so.
    lab.scene.set_dark_current_a(0.0);
    let id = op
        .post(
            "/v1/scans",
            &json!({"instrument": "gonio-serial", "plan": small_plan(),
                    "calibration_scan_id": cal_id}),
        )
        .await
        .unwrap()["scan"]["id"]
        .as_i64()
        .unwrap();
    let scan = wait_state(&op, id, ScanState::Completed).await;
    let checks = &scan["checks"];
    let below: Vec<&Value> = checks["scans"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|c| c["faults"].as_array().unwrap())
        .filter(|f| f["kind"] == "below_noise_floor")
        .collect();
    assert_eq!(below.len(), 4, "every side of both incidences: {checks}");
    // The floor is the dark noise as BSDF at the reading's exit: noise / (beam x solid angle)
    // at a normal exit, more towards grazing.
    let at_normal = noise / (1e-5 * lab.config.detector_solid_angle_sr());
    for f in &below {
        let (lowest, floor) = (
            f["lowest_per_sr"].as_f64().unwrap(),
            f["floor_per_sr"].as_f64().unwrap(),
        );
        assert!(floor >= 0.99 * at_normal && lowest < -1e3 * floor, "{f}");
    }
    eprintln!("the scan after the detector was zeroed again: {}", below[0]);
    svc.stop().await;
    drop(lab);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_goniophotometer_configured_by_its_serial_ports_scans() {
    // The simulated lab's devices stand in for the hardware: the service opens their pty paths
    // as it would open /dev/serial/by-id/... for a real goniophotometer.
    let dir = scratch("serial-lab");
    let config = gonio_sim::lab::LabConfig {
        speed: 2000.0,
        ..Default::default()
    };
    let lab = gonio_sim::lab::Lab::start(
        &dir.join("lab"),
        config,
        std::sync::Arc::new(gonio_sim::virtual_sample::RollerShadeFabric::lab_default()),
    )
    .await
    .unwrap();
    // Real hardware states its detector's solid angle (there is no default): here the lab's.
    let instrument = format!(
        "[[instrument]]\nid = \"gonio-serial\"\nkind = \"goniophotometer\"\nport = \"{}\"\nsettings = {{ detector_port = \"{}\", detector_solid_angle_sr = {:e} }}\n",
        lab.zaber.path().display(),
        lab.detector.path().display(),
        lab.config.detector_solid_angle_sr()
    );
    let svc = start(&sqlite_url("serial"), &instrument).await;
    let op = svc.client("operate");
    let inst = eventually("the instrument connected", || async {
        let i = op.get("/v1/instruments/gonio-serial").await.ok()?;
        (i["state"] != "offline").then_some(i)
    })
    .await;
    assert_eq!(inst["state"], "idle", "{inst}");
    let id = op
        .post(
            "/v1/scans",
            &json!({"instrument": "gonio-serial", "plan": small_plan()}),
        )
        .await
        .unwrap()["scan"]["id"]
        .as_i64()
        .unwrap();
    let done = wait_state(&op, id, ScanState::Completed).await;
    assert!(done["points_done"].as_i64().unwrap() > 20, "{done}");
    svc.stop().await;
    drop(lab);
}
