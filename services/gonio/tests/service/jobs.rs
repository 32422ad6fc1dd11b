//! Jobs with leases and fencing: real `gonio worker` processes on PostgreSQL, one killed mid-job;
//! an operator's retry of a failed job; generated files over HTTP (202, then 200 with a strong
//! ETag, Content-Digest, 304), the certification gate, and `gonio demo` end to end.

use crate::support::*;
use gonio_core::component::Component;
use gonio_core::fit::{FitSettings, fit};
use gonio_sim::virtual_sample::plan::{VirtualScan, scan_sample};
use gonio_sim::virtual_sample::{RollerShadeFabric, StarSymmetry};
use gonio_store::{NewBsdfFile, Store, StoreError, StoreOptions};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

/// A model of the virtual fabric fitted in this process, with the given metadata.
fn fabric_model(metadata: &[(&str, &str)]) -> gonio_store::FittedModel {
    fabric_model_read_at(metadata, 1.0)
}

/// The fabric's model from readings `gain` times what they should be (a calibration fault).
fn fabric_model_read_at(metadata: &[(&str, &str)], gain: f64) -> gonio_store::FittedModel {
    let fabric = RollerShadeFabric::with_star(StarSymmetry::Isotropic);
    let mut set = scan_sample(
        &fabric,
        &VirtualScan::isotropic6(
            vec![Component::InteriorToExterior, Component::InteriorReflection],
            fabric.beam_fwhm_deg,
        ),
    );
    for s in &mut set.scans {
        s.metadata
            .extend(metadata.iter().map(|(k, v)| (k.to_string(), v.to_string())));
        for p in &mut s.points {
            p.bsdf_per_sr *= gain;
        }
    }
    let (model, reports) = fit(&set, &FitSettings::default()).unwrap();
    gonio_workers::worker::fitted_model(&model, &reports, set.point_count() as i64, 0).unwrap()
}

const GOOD_METADATA: [(&str, &str); 4] = [
    ("manufacturer", "Example Fabrics"),
    ("product_name", "SC-5"),
    ("thickness_mm", "0.6"),
    ("device_type", "Woven shade"),
];

/// A `gonio worker` process; its stdout lines come through a channel.
struct WorkerProcess {
    child: Child,
    lines: std::sync::mpsc::Receiver<String>,
}

fn spawn_worker(url: &str, name: &str, pause_ms: Option<u64>) -> WorkerProcess {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_gonio"));
    cmd.args([
        "worker",
        "--database",
        url,
        "--name",
        name,
        "--lease-ms",
        "1500",
        "--poll-ms",
        "50",
    ])
    .stdout(Stdio::piped())
    .stderr(Stdio::null())
    .env_remove(gonio_workers::worker::PAUSE_AFTER_CLAIM_VAR);
    if let Some(p) = pause_ms {
        cmd.env(gonio_workers::worker::PAUSE_AFTER_CLAIM_VAR, p.to_string());
    }
    let mut child = cmd.spawn().expect("start gonio worker");
    let out = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    WorkerProcess { child, lines: rx }
}

impl WorkerProcess {
    /// The next line matching `f`, within the bound.
    fn line(&self, f: impl Fn(&str) -> bool) -> String {
        let start = std::time::Instant::now();
        loop {
            let left = BOUND.saturating_sub(start.elapsed());
            match self.lines.recv_timeout(left) {
                Ok(l) if f(&l) => return l,
                Ok(_) => {}
                Err(e) => panic!("no matching worker line: {e}"),
            }
        }
    }
}

impl Drop for WorkerProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_killed_mid_job_loses_its_lease_and_another_redoes_it_once() {
    let Some(url) = postgres_url("jobs-kill").await else {
        eprintln!("skipped: the worker-kill test needs PostgreSQL ({POSTGRES_VAR})");
        return;
    };
    let store = Store::connect(&url, &StoreOptions::default())
        .await
        .unwrap();
    let model = store
        .import_model(&fabric_model(&GOOD_METADATA))
        .await
        .unwrap();
    let request = serde_json::json!({"basis": "klems-quarter"});
    let job = store
        .enqueue_generate(model.id, "basis=klems-quarter", &request)
        .await
        .unwrap();
    // The first worker pauses after its claim (heartbeating), so it is killed mid-job.
    let mut first = spawn_worker(&url, "first", Some(600_000));
    let claimed = first.line(|l| l.starts_with(&format!("claimed job {} ", job.id)));
    let first_fence: i64 = claimed
        .split(" fence ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|f| f.parse().ok())
        .unwrap();
    let held = store.get_job(job.id).await.unwrap().unwrap();
    assert_eq!(
        (held.state.as_str(), held.fence),
        ("running", first_fence),
        "{held:?}"
    );
    let others = [
        spawn_worker(&url, "second", None),
        spawn_worker(&url, "third", None),
    ];
    for w in &others {
        w.line(|l| l.contains("waiting for jobs"));
    }
    first.child.kill().unwrap(); // SIGKILL: no cleanup, the lease just stops being renewed
    first.child.wait().unwrap();
    let done = eventually("the job redone by another worker", || async {
        let j = store.get_job(job.id).await.ok()??;
        (j.state == "done").then_some(j)
    })
    .await;
    assert!(done.fence > first_fence, "{done:?}");
    assert_eq!(done.attempts, 2, "one claim by the killed worker, one redo");
    // A worker prints its line after its write lands: wait for the line, then look for a second.
    let done_line = format!("job {} fence {} done", job.id, done.fence);
    let mut said = vec![Vec::<String>::new(); others.len()];
    let start = std::time::Instant::now();
    while said.iter().flatten().all(|l| !l.starts_with(&done_line)) {
        assert!(
            start.elapsed() < BOUND,
            "no worker said {done_line:?}: {said:?}"
        );
        for (w, lines) in others.iter().zip(&mut said) {
            lines.extend(w.lines.try_iter());
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(200));
    for (w, lines) in others.iter().zip(&mut said) {
        lines.extend(w.lines.try_iter());
    }
    let finisher = said
        .iter()
        .filter(|lines| lines.iter().any(|l| l.starts_with(&done_line)))
        .count();
    assert_eq!(finisher, 1, "exactly one worker finished it");
    // Exactly one file, written under the redoing worker's token.
    assert_eq!(store.count_bsdf_files(model.id).await.unwrap(), 1);
    let file = store
        .bsdf_file(model.id, "basis=klems-quarter")
        .await
        .unwrap()
        .unwrap();
    assert_eq!(file.fence, done.fence);
    let bytes = store.bsdf_file_bytes(file.id).await.unwrap().unwrap();
    assert_eq!(gonio_store::sha256_hex(&bytes), file.sha256);
    // The killed worker's token is fenced: neither its heartbeat nor its result is accepted.
    assert!(
        !store
            .heartbeat_job(job.id, first_fence, 1500)
            .await
            .unwrap()
    );
    let stale = NewBsdfFile {
        bytes: b"<stale/>".to_vec(),
        sha256: "0".repeat(64),
        qa: serde_json::json!({}),
        errors: serde_json::json!({}),
        qa_passed: false,
        run_ms: 0,
    };
    let mut as_held = done.clone();
    as_held.state = "running".into();
    match store.complete_generate(&as_held, first_fence, &stale).await {
        Err(StoreError::JobFenced { job: j, fence }) => {
            assert_eq!((j, fence), (job.id, first_fence))
        }
        other => panic!("a fenced write went through: {other:?}"),
    }
    assert_eq!(store.count_bsdf_files(model.id).await.unwrap(), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_workers_claim_different_jobs_and_every_job_is_done_once() {
    for (db, store) in stores("jobs-claims").await {
        let model = store
            .import_model(&fabric_model(&GOOD_METADATA))
            .await
            .unwrap();
        let keys = ["basis=klems-quarter", "basis=klems-half"];
        for k in keys {
            let basis = k.trim_start_matches("basis=");
            store
                .enqueue_generate(model.id, k, &serde_json::json!({ "basis": basis }))
                .await
                .unwrap();
        }
        // Asking again finds the same job.
        let again = store
            .enqueue_generate(
                model.id,
                keys[0],
                &serde_json::json!({"basis": "klems-quarter"}),
            )
            .await
            .unwrap();
        let a = store.claim_job("a", 60_000).await.unwrap().unwrap();
        let b = store.claim_job("b", 60_000).await.unwrap().unwrap();
        assert_ne!(a.id, b.id, "{db}");
        assert!(
            [a.id, b.id].contains(&again.id),
            "{db}: one job per request"
        );
        assert!(
            store.claim_job("c", 60_000).await.unwrap().is_none(),
            "{db}"
        );
        for (job, owner) in [(a, "a"), (b, "b")] {
            let w = gonio_workers::worker::Worker {
                store: store.clone(),
                options: gonio_workers::worker::WorkerOptions::new(owner),
            };
            assert_eq!(
                w.execute(&job).await.unwrap(),
                gonio_workers::worker::Outcome::Done,
                "{db}"
            );
        }
        assert_eq!(store.count_bsdf_files(model.id).await.unwrap(), 2, "{db}");
    }
}

/// A generate job fails (as when a worker's disk fills); an operator retries it over HTTP and
/// from the command line's view, a worker then makes the file under the same canonical request,
/// and the failed attempt's fencing token can write nothing.
async fn retry_on(db: &str) {
    use reqwest::Method;
    // No worker in the service: this test plays the failing one.
    let svc = start(db, "workers = 0\n").await;
    let store = svc.store.clone();
    let model = store
        .import_model(&fabric_model(&GOOD_METADATA))
        .await
        .unwrap();
    let op = svc.client("operate");
    let path = format!("/v1/models/{}/bsdf?basis=klems-quarter", model.id);
    let (code, accepted) = op.call(Method::GET, &path, None, &[]).await.unwrap();
    assert_eq!(code.as_u16(), 202, "{db}: {accepted}");
    let id = accepted["job"]["id"].as_i64().unwrap();
    let held = store.claim_job("failing", 60_000).await.unwrap().unwrap();
    assert_eq!(held.id, id);
    store
        .fail_job(&held, held.fence, "disk full")
        .await
        .unwrap();
    let failed = op.get(&format!("/v1/jobs/{id}")).await.unwrap();
    assert_eq!(
        (failed["state"].as_str(), failed["reason"].as_str()),
        (Some("failed"), Some("disk full")),
        "{db}"
    );
    // The command line says the job failed, why, and how to retry it.
    let got = std::process::Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args([
            "files",
            "get",
            &model.id.to_string(),
            "--basis",
            "klems-quarter",
            "-o",
        ])
        .arg(scratch(&format!("retry-{}", db.len())).join("f.xml"))
        .env("GONIO_SERVER", &svc.base)
        .env("GONIO_TOKEN", &svc.tokens["read"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&got.stderr).to_string();
    assert_eq!(got.status.code(), Some(1), "{said}");
    assert!(
        said.contains("disk full") && said.contains("gonio jobs retry"),
        "{said}"
    );

    // A reader may not retry; an operator may, once; an unknown job is 404.
    let retry = format!("/v1/jobs/{id}/retry");
    let (code, _) = svc
        .client("read")
        .call(Method::POST, &retry, None, &[])
        .await
        .unwrap();
    assert_eq!(code.as_u16(), 403);
    let (code, queued) = op.call(Method::POST, &retry, None, &[]).await.unwrap();
    assert_eq!(code.as_u16(), 202, "{db}: {queued}");
    assert_eq!(queued["state"], "queued");
    assert!(queued["reason"].is_null());
    assert_eq!(queued["attempts"], 1);
    assert_eq!(
        queued["max_attempts"].as_i64(),
        Some(1 + gonio_store::MAX_ATTEMPTS)
    );
    assert_eq!(
        queued["request_key"], "basis=klems-quarter",
        "the same canonical request"
    );
    let (code, problem) = op.call(Method::POST, &retry, None, &[]).await.unwrap();
    assert_eq!(code.as_u16(), 409, "{db}: {problem}");
    assert!(problem.to_string().contains("queued"), "{problem}");
    let (code, _) = op
        .call(Method::POST, "/v1/jobs/9999/retry", None, &[])
        .await
        .unwrap();
    assert_eq!(code.as_u16(), 404);

    // A worker does it now: the file comes under the same request, and only once.
    let w = gonio_workers::worker::Worker {
        store: store.clone(),
        options: gonio_workers::worker::WorkerOptions::new("retrier"),
    };
    assert!(
        w.once(&mut |_| {}).await.unwrap(),
        "{db}: the retried job is claimable"
    );
    let done = store.get_job(id).await.unwrap().unwrap();
    assert_eq!((done.state.as_str(), done.attempts), ("done", 2), "{db}");
    let (code, _) = op.call(Method::GET, &path, None, &[]).await.unwrap();
    assert_eq!(code.as_u16(), 200, "{db}: the file is served");
    assert_eq!(store.count_bsdf_files(model.id).await.unwrap(), 1, "{db}");
    let stale = NewBsdfFile {
        bytes: b"<stale/>".to_vec(),
        sha256: "0".repeat(64),
        qa: serde_json::json!({}),
        errors: serde_json::json!({}),
        qa_passed: false,
        run_ms: 0,
    };
    assert!(
        matches!(
            store.complete_generate(&held, held.fence, &stale).await,
            Err(StoreError::JobFenced { .. })
        ),
        "{db}: the failed attempt cannot write"
    );

    // The command line sees the same: listed as done after two attempts.
    let cli = std::process::Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(["jobs", "list", "--state", "done"])
        .env("GONIO_SERVER", &svc.base)
        .env("GONIO_TOKEN", &svc.tokens["read"])
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&cli.stdout).to_string();
    assert!(cli.status.success(), "{table}");
    assert!(
        table
            .lines()
            .any(|l| l.contains("basis=klems-quarter") && l.contains("done") && l.contains("2/")),
        "{table}"
    );
    let again = std::process::Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(["jobs", "retry", &id.to_string()])
        .env("GONIO_SERVER", &svc.base)
        .env("GONIO_TOKEN", &svc.tokens["operate"])
        .output()
        .unwrap();
    assert_eq!(
        again.status.code(),
        Some(4),
        "a done job is refused: {:?}",
        again
    );
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_operator_retries_a_failed_job_under_the_same_request() {
    retry_on(&sqlite_url("retry")).await;
    if let Some(url) = postgres_url("retry").await {
        retry_on(&url).await;
    }
}

fn certify_settings(dir: &std::path::Path) -> String {
    let key = gonio_workers::certify::LabKey::generate().unwrap();
    key.write(&dir.join("lab.key"), &dir.join("lab.pub"))
        .unwrap();
    format!(
        "signing_key = \"{}\"\njob_lease_ms = 5000\n{}",
        dir.join("lab.key").display(),
        gonio_instrument("gonio-1", "")
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn files_are_served_once_generated_and_only_a_passing_gate_is_certified() {
    let dir = scratch("jobs-http");
    let svc = start(
        &format!("sqlite://{}", dir.join("gonio.db").display()),
        &certify_settings(&dir),
    )
    .await;
    let good = svc
        .store
        .import_model(&fabric_model(&GOOD_METADATA))
        .await
        .unwrap();
    let placeholder = svc
        .store
        .import_model(&fabric_model(&[("manufacturer", "Unknown")]))
        .await
        .unwrap();
    // Read at three times the light: the readings break T + R <= 1, and the model says so.
    let miscalibrated = svc
        .store
        .import_model(&fabric_model_read_at(&GOOD_METADATA, 3.0))
        .await
        .unwrap();
    let http = reqwest::Client::new();
    let read = &svc.tokens["read"];
    let url = |id: i64, q: &str| format!("{}/v1/models/{id}/bsdf?{q}", svc.base);
    let bad = http
        .get(url(good.id, "basis=klems-full&k=6"))
        .bearer_auth(read)
        .send()
        .await
        .unwrap();
    // k with a Klems basis: each parameter valid, together a contradiction.
    assert_eq!(bad.status(), 409);
    assert_eq!(bad.headers()["content-type"], "application/problem+json");
    let first = http
        .get(url(good.id, "basis=klems-quarter"))
        .bearer_auth(read)
        .send()
        .await
        .unwrap();
    assert_eq!(first.status(), 202);
    assert!(
        first.headers()["location"]
            .to_str()
            .unwrap()
            .starts_with("/v1/jobs/")
    );
    assert!(first.headers().contains_key("retry-after"));
    let resp = eventually("the file", || async {
        let r = http
            .get(url(good.id, "basis=klems-quarter"))
            .bearer_auth(read)
            .send()
            .await
            .ok()?;
        (r.status() == 200).then_some(r)
    })
    .await;
    let etag = resp.headers()["etag"].to_str().unwrap().to_string();
    let digest = resp.headers()["content-digest"]
        .to_str()
        .unwrap()
        .to_string();
    let file_id: i64 = resp.headers()["gonio-file-id"]
        .to_str()
        .unwrap()
        .parse()
        .unwrap();
    let body = resp.bytes().await.unwrap();
    let sha = gonio_store::sha256_hex(&body);
    assert_eq!(etag, format!("\"{sha}\""));
    use sha2::Digest;
    let raw = sha2::Sha256::digest(&body);
    assert_eq!(
        digest,
        format!("sha-256=:{}:", gonio_service::api::models::base64(&raw))
    );
    let doc = gonio_core::xml::read_bsdf_xml(std::str::from_utf8(&body).unwrap()).unwrap();
    assert_eq!(
        doc.material.manufacturer.as_deref(),
        Some("Example Fabrics")
    );
    let cond = http
        .get(url(good.id, "basis=klems-quarter"))
        .bearer_auth(read)
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(cond.status(), 304);
    assert_eq!(cond.headers()["etag"].to_str().unwrap(), etag);
    // The reviewer signs it; an operator may not; a second certificate is refused.
    let path = format!("/v1/files/{file_id}/certificate");
    let (s, _) = svc
        .client("operate")
        .call(reqwest::Method::POST, &path, None, &[])
        .await
        .unwrap();
    assert_eq!(s, 403);
    let (s, cert) = svc
        .client("certify")
        .call(reqwest::Method::POST, &path, None, &[])
        .await
        .unwrap();
    assert_eq!(s, 201, "{cert}");
    let cert: gonio_workers::certify::CertificateFile = serde_json::from_value(cert).unwrap();
    let lab = gonio_workers::certify::read_public_key(&dir.join("lab.pub")).unwrap();
    let v = gonio_workers::certify::verify(&body, &cert, &lab);
    assert!(v.ok(), "{v:?}");
    assert_eq!(cert.certificate["file"]["sha256"], sha);
    assert_eq!(cert.certificate["provenance"]["software"]["name"], "gonio");
    let (s, _) = svc
        .client("certify")
        .call(reqwest::Method::POST, &path, None, &[])
        .await
        .unwrap();
    assert_eq!(s, 409);
    let listed = svc.client("read").get("/v1/certificates").await.unwrap();
    assert_eq!(listed.as_array().unwrap().len(), 1);
    // The model's view marks its certified file, and only that one.
    let view = svc
        .client("read")
        .get(&format!("/v1/models/{}", good.id))
        .await
        .unwrap();
    let marked: Vec<(i64, bool)> = view["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["file"]["id"].as_i64().unwrap(),
                f["certified"].as_bool().unwrap(),
            )
        })
        .collect();
    assert!(marked.contains(&(file_id, true)), "{view}");
    assert!(marked.iter().all(|&(id, c)| c == (id == file_id)), "{view}");
    // The quarter-basis file of a model once generated, and what the reviewer's certify call
    // answers for it.
    let certify_quarter = |model: i64| {
        let (http, url, svc) = (&http, &url, &svc);
        async move {
            let file = eventually("the file", || async {
                let r = http
                    .get(url(model, "basis=klems-quarter"))
                    .bearer_auth(read)
                    .send()
                    .await
                    .ok()?;
                (r.status() == 200)
                    .then(|| r.headers()["gonio-file-id"].to_str().unwrap().to_string())
            })
            .await;
            svc.client("certify")
                .call(
                    reqwest::Method::POST,
                    &format!("/v1/files/{file}/certificate"),
                    None,
                    &[],
                )
                .await
                .unwrap()
        }
    };
    // A file whose metadata is a placeholder is generated, and refused certification.
    let (s, refused) = certify_quarter(placeholder.id).await;
    assert_eq!(s, 409, "{refused}");
    assert!(
        refused["detail"].as_str().unwrap().contains("metadata"),
        "{refused}"
    );
    // A file made from readings that broke a physical bound is generated, and refused
    // certification by its measurement check, whatever the file itself holds.
    let (s, refused) = certify_quarter(miscalibrated.id).await;
    assert_eq!(s, 409, "{refused}");
    let detail = refused["detail"].as_str().unwrap();
    assert!(
        detail.contains("measurement") && detail.contains("check the calibration"),
        "{refused}"
    );
    // From the command line: a file of another basis requested, waited for, downloaded with its
    // ETag and Content-Digest checked, certified by the reviewer, verified offline.
    let cli = |token: &str, args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_gonio"))
            .args(args)
            .env("GONIO_SERVER", &svc.base)
            .env("GONIO_TOKEN", token)
            .output()
            .unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        (o.status.code(), text)
    };
    let half = dir.join("cli-half.xml");
    let (code, got) = cli(
        read,
        &[
            "files",
            "get",
            &good.id.to_string(),
            "--basis",
            "klems-half",
            "-o",
            half.to_str().unwrap(),
        ],
    );
    assert_eq!(code, Some(0), "{got}");
    assert!(
        got.contains("checked against its ETag and Content-Digest") && got.contains("QA passed"),
        "{got}"
    );
    let half_id = got.split_whitespace().nth(1).unwrap().to_string();
    let half_bytes = std::fs::read(&half).unwrap();
    assert!(got.contains(&gonio_store::sha256_hex(&half_bytes)), "{got}");
    let cert = dir.join("cli-half.cert.json");
    let (code, refused) = cli(
        &svc.tokens["operate"],
        &["files", "certify", &half_id, "-o", cert.to_str().unwrap()],
    );
    assert_eq!(code, Some(1), "an operator may not certify: {refused}");
    let (code, signed) = cli(
        &svc.tokens["certify"],
        &["files", "certify", &half_id, "-o", cert.to_str().unwrap()],
    );
    assert_eq!(code, Some(0), "{signed}");
    let verified = Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args([
            "--json",
            "verify",
            half.to_str().unwrap(),
            cert.to_str().unwrap(),
            "--public-key",
            dir.join("lab.pub").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(verified.status.success(), "{verified:?}");
    let verdict: serde_json::Value = serde_json::from_slice(&verified.stdout).unwrap();
    assert_eq!(verdict["ok"], true, "{verdict}");
    assert_eq!(
        verdict["file_sha256"],
        gonio_store::sha256_hex(&half_bytes),
        "{verdict}"
    );
    let (code, missing) = cli(
        read,
        &[
            "files",
            "get",
            "9999",
            "-o",
            dir.join("none.xml").to_str().unwrap(),
        ],
    );
    assert_eq!(code, Some(1), "{missing}");
    assert!(missing.contains("404"), "{missing}");
    // A WINDOW file of a model measured in one band: the generate job fails, and says what to
    // measure.
    let (code, window) = cli(
        read,
        &[
            "files",
            "get",
            &good.id.to_string(),
            "--profile",
            "window",
            "-o",
            dir.join("window.xml").to_str().unwrap(),
        ],
    );
    assert_eq!(code, Some(1), "{window}");
    assert!(
        window.contains("no Solar measurement") && window.contains("\"band\": \"Solar\""),
        "{window}"
    );
    svc.stop().await;
}

fn gonio(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(args)
        .output()
        .expect("run gonio")
}

#[test]
fn the_demo_runs_from_nothing_and_its_files_verify_offline_and_tampering_fails() {
    let dir = scratch("demo");
    let d = dir.to_str().unwrap();
    let out = gonio(&[
        "demo",
        "--dir",
        d,
        "--theta-in-deg",
        "0,30,60",
        "--step-deg",
        "10",
        "--klems",
        "klems-full",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("demo passed"), "{text}");
    // The file a lab would publish for WINDOW: schema-valid, and WINDOW's engine reads from it
    // the totals gonio's tables hold.
    let window_file = dir.join("klems-full-profile-window.xml");
    if let (Some(schema), Some(wincalc)) =
        (gonio_tests::Schema::find(), gonio_tests::Wincalc::find())
    {
        schema.validate(&window_file).unwrap();
        let window = wincalc.totals(&window_file).unwrap();
        let doc = gonio_core::xml::read_bsdf_xml(&std::fs::read_to_string(&window_file).unwrap())
            .unwrap();
        let ours = gonio_tests::window_totals_of(&doc);
        for (a, b) in [(ours.photopic, window.photopic), (ours.solar, window.solar)] {
            for k in 0..2 {
                assert!(
                    gonio_tests::close(a[k].t, b[k].t, 0.005, 1e-6)
                        && gonio_tests::close(a[k].r, b[k].r, 0.005, 1e-6),
                    "gonio {ours:?}, WINDOW {window:?}"
                );
            }
        }
        assert!(
            window.solar[0].t > 1.1 * window.photopic[0].t,
            "the fabric transmits more of the solar spectrum: {window:?}"
        );
    }
    let xml = dir.join("klems-full.xml");
    let cert = dir.join("klems-full.cert.json");
    let key = dir.join("lab.pub");
    let args = |x: &std::path::Path, c: &std::path::Path| {
        vec![
            "verify".to_string(),
            x.display().to_string(),
            c.display().to_string(),
            "--public-key".into(),
            key.display().to_string(),
        ]
    };
    let run = |a: Vec<String>| {
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        gonio(&a)
    };
    // The certificate names the calibration each scan was normalised with: the demo's
    // calibration scan of each detector head.
    let body: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cert).unwrap()).unwrap();
    let prov = &body["certificate"]["provenance"];
    let calibrations = prov["calibrations"].as_array().unwrap();
    assert_eq!(calibrations.len(), 2, "{prov}");
    for scan in prov["scans"].as_array().unwrap() {
        let c = &scan["calibration"];
        assert_eq!(c["source"], "calibration_scan", "{scan}");
        assert!(
            calibrations
                .iter()
                .any(|k| k["scan_id"] == c["calibration_scan_id"]),
            "{scan}"
        );
    }
    let model_meta = &prov["model"]["metadata"];
    assert!(
        model_meta["calibration"]
            .as_str()
            .is_some_and(|n| n.starts_with("calibration scan")),
        "{model_meta}"
    );
    // The calibration scans read the beam again and again: its relative noise (the lab's is
    // 1e-3) is in the model's metadata, where the fit's error estimate takes it from.
    let relative = model_meta["noise_relative"]
        .as_str()
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(f64::NAN);
    assert!(relative > 0.6e-3 && relative < 1.5e-3, "{model_meta}");
    // And so is the error of the beam reference each scan's readings were divided by.
    let reference = model_meta["reference_relative_error"]
        .as_str()
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(f64::NAN);
    assert!((1.5e-4..4e-4).contains(&reference), "{model_meta}");
    let ok = run(args(&xml, &cert));
    assert_eq!(
        ok.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&ok.stdout)
    );
    // A changed file.
    let mut bytes = std::fs::read(&xml).unwrap();
    let at = bytes.iter().rposition(|b| b.is_ascii_digit()).unwrap();
    bytes[at] = if bytes[at] == b'9' {
        b'8'
    } else {
        bytes[at] + 1
    };
    let bad_xml = dir.join("tampered.xml");
    std::fs::write(&bad_xml, &bytes).unwrap();
    let out = run(args(&bad_xml, &cert));
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("SHA-256"));
    // A changed certificate: its claims no longer match the signature.
    let mut c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cert).unwrap()).unwrap();
    c["certificate"]["certified_by"] = "someone else".into();
    let bad_cert = dir.join("tampered.cert.json");
    std::fs::write(&bad_cert, c.to_string()).unwrap();
    let out = run(args(&xml, &bad_cert));
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("signature"));
}

/// The transmission tree of a tree file.
fn tf_tree(body: &[u8]) -> gonio_core::ttree::TensorTree {
    use gonio_core::xml::{BsdfData, ScatteringData};
    let doc = gonio_core::xml::read_bsdf_xml(std::str::from_utf8(body).unwrap()).unwrap();
    let BsdfData::TensorTree { spectra, .. } = doc.data else {
        panic!("not a tree file");
    };
    let block = spectra[0]
        .blocks
        .iter()
        .find(|b| b.component == Component::InteriorToExterior)
        .unwrap();
    match &block.data {
        ScatteringData::Tree(t) => t.clone(),
        _ => panic!("not a tree block"),
    }
}

/// The components of a file's blocks, in its order.
fn file_components(body: &[u8]) -> Vec<Component> {
    use gonio_core::xml::BsdfData;
    let doc = gonio_core::xml::read_bsdf_xml(std::str::from_utf8(body).unwrap()).unwrap();
    let spectra = match &doc.data {
        BsdfData::Klems { spectra, .. } | BsdfData::TensorTree { spectra, .. } => spectra,
    };
    spectra[0].blocks.iter().map(|b| b.component).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scenes_are_resources_and_a_file_request_names_one() {
    let dir = scratch("scenes-http");
    let svc = start(
        &format!("sqlite://{}", dir.join("gonio.db").display()),
        &certify_settings(&dir),
    )
    .await;
    let model = svc
        .store
        .import_model(&fabric_model(&GOOD_METADATA))
        .await
        .unwrap();
    let op = svc.client("operate");
    // A profile as `gonio scene` reads it: two front-side incidences, transmission only.
    let profile = "name = \"Atrium screen\"\ncomponents = [\"tf\"]\nmargin_deg = 5.0\n\n\
                   [[direction]]\ntheta_deg = 30\nphi_deg = 90\n\n\
                   [[direction]]\ntheta_deg = 45\nphi_deg = 90\n";
    let (status, toml_scene) = op
        .post_text("/v1/scenes", "application/toml", profile.into(), &[])
        .await
        .unwrap();
    assert_eq!(status, 201, "{toml_scene}");
    assert_eq!(toml_scene["components"], serde_json::json!(["tf"]));
    assert_eq!(toml_scene["front_directions"], 2, "{toml_scene}");
    assert_eq!(toml_scene["back_directions"], 0, "{toml_scene}");
    assert_eq!(toml_scene["profile_toml"], profile);
    let scene_id = toml_scene["id"].as_i64().unwrap();
    // The same keys as JSON, kept as TOML; reflection and transmission this time.
    let (status, json_scene) = op
        .call(
            reqwest::Method::POST,
            "/v1/scenes",
            Some(
                &serde_json::json!({"name": "Atrium, both", "components": ["tf", "rf"],
                "direction": [{"theta_deg": 30, "phi_deg": 90}]}),
            ),
            &[],
        )
        .await
        .unwrap();
    assert_eq!(status, 201, "{json_scene}");
    assert!(
        json_scene["profile_toml"]
            .as_str()
            .unwrap()
            .contains("name = \"Atrium, both\""),
        "{json_scene}"
    );
    // A bad profile is refused with where; a body of another type with 415.
    let (status, p) = op
        .post_text(
            "/v1/scenes",
            "application/toml",
            "name = \"x\"\nmargin_deg = \"wide\"\n".into(),
            &[],
        )
        .await
        .unwrap();
    assert_eq!(status, 422, "{p}");
    assert!(
        p["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("line 2"),
        "{p}"
    );
    let (status, _) = op
        .post_text("/v1/scenes", "text/plain", profile.into(), &[])
        .await
        .unwrap();
    assert_eq!(status, 415);
    let read = svc.client("read");
    let (status, _) = read
        .post_text("/v1/scenes", "application/toml", profile.into(), &[])
        .await
        .unwrap();
    assert_eq!(status, 403, "a reader may not store scenes");
    let listed = read.get("/v1/scenes").await.unwrap();
    assert_eq!(listed.as_array().unwrap().len(), 2, "{listed}");
    let (status, _) = read
        .call(reqwest::Method::GET, "/v1/scenes/999", None, &[])
        .await
        .unwrap();
    assert_eq!(status, 404);

    let http = reqwest::Client::new();
    let token = &svc.tokens["read"];
    let fetch = |q: String| {
        let http = http.clone();
        let url = format!("{}/v1/models/{}/bsdf?{q}", svc.base, model.id);
        async move {
            eventually(&q, || async {
                let r = http.get(&url).bearer_auth(token).send().await.ok()?;
                match r.status().as_u16() {
                    200 => Some(Ok((
                        r.headers()["gonio-file-id"]
                            .to_str()
                            .unwrap()
                            .parse::<i64>()
                            .unwrap(),
                        r.bytes().await.unwrap().to_vec(),
                    ))),
                    202 => None,
                    s => Some(Err((s, r.text().await.unwrap_or_default()))),
                }
            })
            .await
        }
    };
    // An unknown or malformed scene is refused before any job.
    for (q, want) in [
        ("basis=ttree&k=5&scene=999", 404),
        ("basis=ttree&k=5&scene=atrium", 400),
    ] {
        let (s, text) = fetch(q.into()).await.unwrap_err();
        assert!(s == want && text.contains("scene"), "{q}: {s} {text}");
    }
    let (_, full_tree) = fetch("basis=ttree&k=5".into()).await.unwrap();
    let (tree_id, scene_tree) = fetch(format!("basis=ttree&k=5&scene={scene_id}"))
        .await
        .unwrap();
    assert_eq!(file_components(&full_tree).len(), 2);
    assert_eq!(
        file_components(&scene_tree),
        [Component::InteriorToExterior]
    );
    // The scene's transmission tree is coarse where its light never falls, and the same as
    // the full tree's at the scene's incidences.
    let (full_tf, scene_tf) = (tf_tree(&full_tree), tf_tree(&scene_tree));
    let (full_n, scene_n) = (full_tf.values().count(), scene_tf.values().count());
    // (Rank 3 at k = 5: the through peak's cells stay fine at every incidence, so the saving
    // is the diffuse part's: about a third here.)
    assert!(
        scene_n * 5 < full_n * 4,
        "{scene_n} values in the scene's tree against {full_n}"
    );
    for theta in [30.0f64, 45.0] {
        let i = gonio_core::geom::Direction::from_angles_deg(theta, 90.0).unwrap();
        for (t, p) in [(150.0f64, 270.0f64), (170.0, 0.0), (120.0, 200.0)] {
            let o = gonio_core::geom::Direction::from_angles_deg(t, p).unwrap();
            let pos = gonio_core::ttree::tree_position(full_tf.rank(), &i, &o);
            let (a, b) = (full_tf.lookup(&pos), scene_tf.lookup(&pos));
            assert!(
                gonio_tests::close(a, b, 1e-9, 1e-12),
                "{theta} -> {t}/{p}: {a} vs {b}"
            );
        }
    }
    // A Klems file of the scene's components only.
    let both = json_scene["id"].as_i64().unwrap();
    let (_, klems) = fetch(format!("basis=klems-half&scene={both}"))
        .await
        .unwrap();
    assert_eq!(
        file_components(&klems),
        [Component::InteriorReflection, Component::InteriorToExterior]
    );
    let (_, klems_t) = fetch(format!("basis=klems-half&scene={scene_id}"))
        .await
        .unwrap();
    assert_eq!(file_components(&klems_t), [Component::InteriorToExterior]);
    // The certificate names the scene, as stored.
    let (s, cert) = svc
        .client("certify")
        .call(
            reqwest::Method::POST,
            &format!("/v1/files/{tree_id}/certificate"),
            None,
            &[],
        )
        .await
        .unwrap();
    assert_eq!(s, 201, "{cert}");
    let scene = &cert["certificate"]["provenance"]["scene"];
    assert_eq!(scene["id"], scene_id, "{scene}");
    assert_eq!(scene["sha256"], toml_scene["sha256"], "{scene}");
    assert_eq!(scene["profile_toml"], profile, "{scene}");
    // A scene whose components the model lacks fails its job, saying which.
    let (status, back) = op
        .post_text(
            "/v1/scenes",
            "application/toml",
            std::fs::read_to_string(
                std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../../docs/scenes/south-office.toml"),
            )
            .unwrap(),
            &[],
        )
        .await
        .unwrap();
    assert_eq!(status, 201, "{back}");
    let (s, text) = fetch(format!("basis=ttree&k=4&scene={}", back["id"]))
        .await
        .unwrap_err();
    assert!(s == 409 && text.contains("tb, rb"), "{s} {text}");
    svc.stop().await;
}
