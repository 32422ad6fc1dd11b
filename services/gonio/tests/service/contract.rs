//! The published contract judged from outside: schemathesis (the property-based API tester,
//! installed by scripts/install-oracles.sh) runs every check, in every phase (examples,
//! coverage of boundaries, fuzzing, and the stateful phase that follows the document's links),
//! against `gonio serve`'s embedded lab on SQLite, and on PostgreSQL when
//! GONIO_TEST_POSTGRES_URL is set. The database holds a fitted model and a Klems file first,
//! so that reads meet real records and their schemas are checked.
//!
//! Without schemathesis the test is skipped with a note; with GONIO_REQUIRE_ORACLE=1 (as
//! `.ci/run` sets) it fails.

use crate::support::*;
use gonio_service::config::Settings;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// Test cases per operation and phase: enough for the fuzzer to reach every field's limits
/// (the coverage phase tries each boundary regardless), small enough for CI.
const MAX_EXAMPLES: &str = "25";

fn schemathesis() -> Option<PathBuf> {
    let found = std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|p| p.join("schemathesis"))
            .find(|p| p.is_file())
    });
    if found.is_none() {
        assert!(
            std::env::var("GONIO_REQUIRE_ORACLE").as_deref() != Ok("1"),
            "schemathesis is not installed (scripts/install-oracles.sh installs it)"
        );
        eprintln!("note: schemathesis is not installed; the contract test is skipped");
    }
    found
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn schemathesis_finds_nothing_on_sqlite() {
    let Some(st) = schemathesis() else { return };
    let dir = scratch("contract-sqlite");
    let db = format!("sqlite://{}", dir.join("gonio.db").display());
    judge(&st, &db, &dir, "sqlite").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn schemathesis_finds_nothing_on_postgres() {
    let Some(st) = schemathesis() else { return };
    let Some(db) = postgres_url("contract").await else {
        return;
    };
    let dir = scratch("contract-postgres");
    judge(&st, &db, &dir, "postgres").await;
}

/// The service's warnings and errors (a 500's cause) go to a log beside the reports; it holds
/// those of the tests that run beside this one in the binary too.
fn log_to(path: &Path) {
    use std::sync::Once;
    static ONCE: Once = Once::new();
    let file = std::fs::File::create(path).unwrap();
    ONCE.call_once(|| {
        let _ = tracing_subscriber::fmt()
            .with_writer(std::sync::Mutex::new(file))
            .with_env_filter("warn")
            .with_ansi(false)
            .try_init();
    });
}

async fn judge(st: &Path, database: &str, dir: &Path, label: &str) {
    log_to(&Path::new(env!("CARGO_TARGET_TMPDIR")).join("contract-service.log"));
    let key = gonio_workers::certify::LabKey::generate().unwrap();
    key.write(&dir.join("lab.key"), &dir.join("lab.pub"))
        .unwrap();
    let mut settings = Settings {
        listen: "127.0.0.1:0".into(),
        database: database.into(),
        signing_key: Some(dir.join("lab.key").display().to_string()),
        ..Settings::default()
    };
    for i in &mut settings.instruments {
        i.settings.sim_speed = 2000.0;
    }
    let running = start_with(&settings).await;
    let (base, admin) = (running.base.clone(), running.tokens["admin"].clone());
    seed(&gonio_client::Client::new(&base, &admin)).await;

    let report = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("schemathesis")
        .join(label);
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/schemathesis.toml");
    let out = tokio::process::Command::new(st)
        .arg("--config-file")
        .arg(&config)
        .args(["run", &format!("{base}/openapi.json")])
        .args(["--checks", "all"])
        .args(["--phases", "examples,coverage,fuzzing,stateful"])
        .args([
            "--max-examples",
            MAX_EXAMPLES,
            "--seed",
            "7",
            "--workers",
            "1",
        ])
        .args(["-H", &format!("Authorization: Bearer {admin}")])
        .args(["--report", "junit", "--report-dir"])
        .arg(&report)
        .env("NO_COLOR", "1")
        .output()
        .await
        .unwrap();
    running.stop().await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let summary = stdout
        .rfind("SUMMARY")
        .map(|i| &stdout[i..])
        .unwrap_or(&stdout);
    println!("schemathesis on {label}:\n{summary}");
    let log = std::fs::read_to_string(
        Path::new(env!("CARGO_TARGET_TMPDIR")).join("contract-service.log"),
    )
    .unwrap_or_default();
    let failures: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("request failed"))
        .collect();
    assert!(
        out.status.success(),
        "schemathesis on {label} found problems:\n{stdout}\n{}\nthe service's errors:\n{}",
        String::from_utf8_lossy(&out.stderr),
        failures.join("\n")
    );
}

/// A sample, a completed scan of it, the model fitted from it and its Klems file, through the
/// API as a client makes them.
async fn seed(c: &gonio_client::Client) {
    let sample = c
        .post(
            "/v1/samples",
            &json!({"name": "Grey screen 5%", "manufacturer": "Example Fabrics",
                    "product": "SC-5", "thickness_mm": 0.6, "openness": 0.05,
                    "device_type": "Woven shade"}),
        )
        .await
        .unwrap();
    let plan = json!({"bsdf": {"incident": [{"theta_deg": 0.0, "phi_deg": 0.0},
                                            {"theta_deg": 45.0, "phi_deg": 0.0}],
                               "coverage": "sphere", "step_deg": 15.0}});
    c.post(
        "/v1/plans",
        &json!({"name": "coarse", "plan": plan, "instrument": "gonio-1"}),
    )
    .await
    .unwrap();
    let op = c
        .post(
            "/v1/scans",
            &json!({"instrument": "gonio-1", "sample_id": sample["id"], "plan": plan}),
        )
        .await
        .unwrap();
    let scan = op["scan"]["id"].as_i64().unwrap();
    eventually("the seed scan to complete", || async {
        let s = c.get(&format!("/v1/scans/{scan}")).await.ok()?;
        (s["state"] == "completed").then_some(())
    })
    .await;
    let model: Value = c
        .post("/v1/models", &json!({"scan_ids": [scan]}))
        .await
        .unwrap();
    let job = model["job"]["id"].as_i64().unwrap();
    eventually("the seed fit", || async {
        let j = c.get(&format!("/v1/jobs/{job}")).await.ok()?;
        (j["state"] == "done").then_some(())
    })
    .await;
    let model = model["model"]["id"].as_i64().unwrap();
    eventually("the seed Klems file", || async {
        let (status, _, _) = c
            .get_bytes(&format!("/v1/models/{model}/bsdf?basis=klems-full"))
            .await
            .ok()?;
        (status == 200).then_some(())
    })
    .await;
}

/// The scope each operation declares is the one it enforces: a token with only the scope below
/// it is refused with 403 before anything else is read, and a token with exactly it is not.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn each_operation_enforces_the_scope_it_declares() {
    let svc = start(
        &sqlite_url("contract-scopes-db"),
        &gonio_instrument("gonio-1", ""),
    )
    .await;
    let doc: Value = reqwest::get(format!("{}/openapi.json", svc.base))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let below = |scope: &str| match scope {
        "operate" | "certify" => Some("read"),
        "admin" => Some("operate"),
        _ => None,
    };
    let http = reqwest::Client::new();
    let mut checked = 0;
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            let id = op["operationId"].as_str().unwrap();
            let scopes = op["security"][0]["bearer"].as_array();
            let scope = scopes
                .and_then(|s| s.first())
                .and_then(Value::as_str)
                .unwrap_or_else(|| panic!("{id} declares no scope"));
            // Ids no resource has: the checks change nothing.
            let concrete = path
                .replace("{id}", "999999")
                .replace("{name}", "x")
                .replace("{sha256}", &"0".repeat(64));
            // A body the schema allows, where the operation reads one: the scope is checked
            // once the request is read.
            let body = valid_body(id);
            let send = |token: String| {
                let mut req = http.request(
                    method.to_uppercase().parse().unwrap(),
                    format!("{}{concrete}", svc.base),
                );
                if let Some(b) = &body {
                    req = req.json(b);
                }
                async move {
                    let r = req
                        .bearer_auth(token)
                        .timeout(std::time::Duration::from_secs(5))
                        .send()
                        .await;
                    // An event stream answers 200 and stays open: its status is enough.
                    r.map(|r| r.status().as_u16()).unwrap_or(0)
                }
            };
            if let Some(lower) = below(scope) {
                let s = send(svc.tokens[lower].clone()).await;
                assert_eq!(s, 403, "{method} {path} ({id}) with a {lower} token");
            }
            let s = send(svc.tokens[scope].clone()).await;
            assert!(
                s != 401 && s != 403,
                "{method} {path} ({id}) refused a {scope} token: {s}"
            );
            checked += 1;
        }
    }
    assert!(checked >= 46, "{checked} operations");
    svc.stop().await;
}

/// A body each creating operation's schema allows (what it names need not exist).
fn valid_body(operation: &str) -> Option<Value> {
    let plan = json!({"bsdf": {"incident": [{"theta_deg": 0.0, "phi_deg": 0.0}],
                               "coverage": "sphere", "step_deg": 30.0}});
    Some(match operation {
        "createSample" => json!({"name": "s", "manufacturer": "m", "product": "p",
                                 "thickness_mm": 1.0, "openness": 0.1, "device_type": "Other"}),
        "createPlan" | "dryRunPlan" => json!({"name": "p", "plan": plan}),
        "createScan" => json!({"instrument": "gonio-1", "plan": plan}),
        "createModel" => json!({"scan_ids": [999999]}),
        "moveInQueue" => json!({"scan_id": 999999, "position": 0}),
        "createToken" => json!({"name": "t", "scopes": ["read"]}),
        "createScene" => json!({"name": "s", "direction": [{"theta_deg": 30.0, "phi_deg": 0.0}]}),
        _ => return None,
    })
}
