//! The API's refusals: every endpoint checks its scope, and bad input gets a 4xx problem+json
//! naming the field, with nothing written. Also cursor pages, the queue and the OpenAPI document.

use crate::support::*;
use reqwest::Method;
use serde_json::{Value, json};

/// An instrument whose port does not exist: configured, but offline.
const OFFLINE: &str = "[[instrument]]\nid = \"gonio-1\"\nkind = \"goniophotometer\"\nport = \"sim://goniophotometer\"\nsettings = { sim_speed = 2000.0 }\n\
                       [[instrument]]\nid = \"ls-off\"\nkind = \"luminance_meter\"\nport = \"/nonexistent/tty-gonio-test\"\n";

async fn raw(
    svc: &Running,
    method: Method,
    path: &str,
    token: Option<&str>,
    body: Option<&str>,
    ctype: &str,
) -> (u16, String, Value) {
    let mut req = reqwest::Client::new().request(method, format!("{}{path}", svc.base));
    if let Some(t) = token {
        req = req.bearer_auth(t);
    }
    if let Some(b) = body {
        req = req.header("content-type", ctype).body(b.to_string());
    }
    let r = req.send().await.unwrap();
    let status = r.status().as_u16();
    let ct = r
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    let text = r.text().await.unwrap();
    (
        status,
        ct,
        serde_json::from_str(&text).unwrap_or(Value::Null),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_endpoint_checks_its_scope() {
    let svc = start(&sqlite_url("scopes"), OFFLINE).await;
    let op = svc.client("operate");
    let sample = op.post("/v1/samples", &json!({"name": "s", "manufacturer": "m", "product": "p", "thickness_mm": 1.0, "openness": 0.1, "device_type": "Other"})).await.unwrap();
    let scan = op
        .post(
            "/v1/scans",
            &json!({"instrument": "gonio-1", "plan": small_plan()}),
        )
        .await
        .unwrap();
    let (sid, scan_id) = (
        sample["id"].as_i64().unwrap(),
        scan["scan"]["id"].as_i64().unwrap(),
    );
    let plan_req = json!({"name": "p", "plan": small_plan()}).to_string();
    let scan_req = json!({"instrument": "gonio-1", "plan": small_plan()}).to_string();
    // (method, path, body, scope needed)
    let routes: Vec<(Method, String, Option<String>, &str)> = vec![
        (Method::GET, "/v1/samples".into(), None, "read"),
        (Method::GET, format!("/v1/samples/{sid}"), None, "read"),
        (Method::POST, "/v1/samples".into(), Some(r#"{"name":"s","manufacturer":"m","product":"p","thickness_mm":1,"openness":0.1,"device_type":"Other"}"#.into()), "operate"),
        (Method::GET, "/v1/instruments".into(), None, "read"),
        (Method::GET, "/v1/instruments/gonio-1".into(), None, "read"),
        (Method::POST, "/v1/instruments/ls-off/home".into(), None, "operate"),
        (Method::GET, "/v1/plans".into(), None, "read"),
        (Method::POST, "/v1/plans".into(), Some(plan_req.clone()), "operate"),
        (Method::POST, "/v1/plans/dry-run".into(), Some(plan_req), "read"),
        (Method::GET, "/v1/scans".into(), None, "read"),
        (Method::POST, "/v1/scans".into(), Some(scan_req), "operate"),
        (Method::GET, format!("/v1/scans/{scan_id}"), None, "read"),
        (Method::GET, format!("/v1/scans/{scan_id}/runs"), None, "read"),
        (Method::GET, format!("/v1/scans/{scan_id}/data"), None, "read"),
        (Method::GET, format!("/v1/scans/{scan_id}/data/pabopto"), None, "read"),
        (Method::POST, format!("/v1/scans/{scan_id}/pause"), None, "operate"),
        (Method::POST, format!("/v1/scans/{scan_id}/resume"), None, "operate"),
        (Method::POST, format!("/v1/scans/{scan_id}/stop"), None, "operate"),
        (Method::POST, format!("/v1/scans/{scan_id}/abort"), None, "operate"),
        (Method::GET, "/v1/queue".into(), None, "read"),
        (Method::POST, "/v1/queue/move".into(), Some(format!(r#"{{"scan_id":{scan_id},"position":0}}"#)), "operate"),
        (Method::GET, "/v1/history".into(), None, "read"),
        (Method::GET, format!("/v1/artifacts/{}", "0".repeat(64)), None, "read"),
        (Method::POST, "/v1/tokens".into(), Some(r#"{"name":"n","scopes":["read"]}"#.into()), "admin"),
    ];
    let allowed = |token: &str, needed: &str| match token {
        "admin" => true,
        "operate" => needed == "read" || needed == "operate",
        "certify" => needed == "read",
        _ => needed == "read",
    };
    for (method, path, body, needed) in &routes {
        let (status, ct, problem) = raw(
            &svc,
            method.clone(),
            path,
            None,
            body.as_deref(),
            "application/json",
        )
        .await;
        assert_eq!(
            (status, ct.as_str()),
            (401, "application/problem+json"),
            "{method} {path} without a token"
        );
        assert!(
            problem["type"]
                .as_str()
                .unwrap()
                .ends_with("unauthenticated")
        );
        let (status, _, _) = raw(
            &svc,
            method.clone(),
            path,
            Some("gsk_not-a-token"),
            body.as_deref(),
            "application/json",
        )
        .await;
        assert_eq!(status, 401, "{method} {path} with a bad token");
        for token in ["read", "certify", "operate", "admin"] {
            let (status, ct, problem) = raw(
                &svc,
                method.clone(),
                path,
                Some(&svc.tokens[token]),
                body.as_deref(),
                "application/json",
            )
            .await;
            if allowed(token, needed) {
                assert!(
                    status != 401 && status != 403,
                    "{method} {path} as {token}: {status} {problem}"
                );
            } else {
                assert_eq!(
                    (status, ct.as_str()),
                    (403, "application/problem+json"),
                    "{method} {path} as {token}"
                );
                assert!(
                    problem["detail"].as_str().unwrap().contains(needed),
                    "{problem}"
                );
            }
        }
    }
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_is_refused_naming_the_field_and_nothing_is_written() {
    let svc = start(&sqlite_url("bad-input"), OFFLINE).await;
    let t = svc.tokens["operate"].clone();
    let ok_plan = small_plan();
    let cases: Vec<(String, u16, &str)> = vec![
        (r#"{"instrument": "gonio-1", "plan": "#.into(), 400, ""),
        (r#"{"instrument": "gonio-1"} trailing"#.into(), 400, ""),
        (json!({"instrument": "gonio-1", "plan": ok_plan, "priority": 1}).to_string(), 422, "/priority"),
        (json!({"instrument": "gonio-1", "plan": {"bsdf": {"incident": [{"theta_deg": 0, "phi_deg": 0}], "coverage": "sphere", "step_deg": 30, "colour": "red"}}}).to_string(), 422, "/plan/bsdf/colour"),
        (json!({"instrument": "gonio-1", "plan": {"bsdf": {"incident": [{"theta_deg": 0, "phi_deg": 0}, {"theta_deg": 181, "phi_deg": 0}], "coverage": "sphere", "step_deg": 30}}}).to_string(), 422, "/plan/bsdf/incident/1/theta_deg"),
        (json!({"instrument": "gonio-1", "plan": {"bsdf": {"incident": [{"theta_deg": 10, "phi_deg": -5}], "coverage": "sphere", "step_deg": 30}}}).to_string(), 422, "/plan/bsdf/incident/0/phi_deg"),
        (json!({"instrument": "gonio-1", "plan": {"bsdf": {"incident": [{"theta_deg": "ten", "phi_deg": 0}], "coverage": "sphere", "step_deg": 30}}}).to_string(), 422, "/plan/bsdf/incident/0/theta_deg"),
        (json!({"instrument": "gonio-1", "plan": {"bsdf": {"incident": vec![json!({"theta_deg": 10, "phi_deg": 0}); 400], "coverage": "sphere", "step_deg": 0.5}}}).to_string(), 409, "/plan/bsdf/step_deg"),
        (json!({"instrument": "gonio-9", "plan": ok_plan}).to_string(), 404, "/instrument"),
        (json!({"instrument": "gonio-1", "sample_id": 77, "plan": ok_plan}).to_string(), 404, "/sample_id"),
        (json!({"instrument": "gonio-1", "plan_id": 5}).to_string(), 404, "/plan_id"),
        (json!({"instrument": "gonio-1"}).to_string(), 422, "/plan"),
        (json!({"instrument": "gonio-1", "plan": {"meter_log": {"interval_ms": 100, "duration_s": 1}}}).to_string(), 409, "/plan"),
        (json!({"instrument": "ls-off", "plan": {"meter_log": {"interval_ms": 1, "duration_s": -1}}}).to_string(), 422, "/plan/meter_log/interval_ms"),
    ];
    for (body, want, pointer) in &cases {
        let (status, ct, p) = raw(
            &svc,
            Method::POST,
            "/v1/scans",
            Some(&t),
            Some(body),
            "application/json",
        )
        .await;
        assert_eq!(
            (status, ct.as_str()),
            (*want, "application/problem+json"),
            "{body}: {p}"
        );
        assert_eq!(p["status"].as_u64(), Some(u64::from(*want)), "{p}");
        if !pointer.is_empty() {
            let pointers: Vec<&str> = p["errors"]
                .as_array()
                .unwrap()
                .iter()
                .map(|e| e["pointer"].as_str().unwrap())
                .collect();
            assert!(
                pointers.contains(pointer),
                "{body}: wanted {pointer} in {p}"
            );
        }
    }
    let (status, _, _) = raw(
        &svc,
        Method::POST,
        "/v1/scans",
        Some(&t),
        Some("instrument=gonio-1"),
        "text/plain",
    )
    .await;
    assert_eq!(status, 415);
    let (status, _, p) = raw(&svc, Method::POST, "/v1/samples", Some(&t), Some(r#"{"name":"s","manufacturer":"m","product":"p","thickness_mm":-1,"openness":2,"device_type":"Other"}"#), "application/json").await;
    assert_eq!(status, 422);
    assert_eq!(p["errors"].as_array().unwrap().len(), 2, "{p}");
    let (status, _, p) = raw(&svc, Method::POST, "/v1/plans/dry-run", Some(&t), Some(&json!({"name": "x", "plan": {"bsdf": {"incident": [{"theta_deg": 0, "phi_deg": 0}], "coverage": "sphere", "step_deg": 0.1}}}).to_string()), "application/json").await;
    assert_eq!(
        (status, p["errors"][0]["pointer"].as_str()),
        (422, Some("/plan/bsdf/step_deg"))
    );
    let (status, _, p) = raw(
        &svc,
        Method::GET,
        "/v1/scans?page_size=0",
        Some(&t),
        None,
        "",
    )
    .await;
    assert_eq!(
        (status, p["errors"][0]["pointer"].as_str()),
        (400, Some("page_size"))
    );
    let (status, _, p) = raw(
        &svc,
        Method::GET,
        "/v1/scans?page_token=zz",
        Some(&t),
        None,
        "",
    )
    .await;
    assert_eq!(
        (status, p["errors"][0]["pointer"].as_str()),
        (400, Some("page_token"))
    );
    let (status, _, _) = raw(&svc, Method::GET, "/v1/scans/9999", Some(&t), None, "").await;
    assert_eq!(status, 404);
    // Idempotency-Key reused with another body.
    let op = svc.client("operate");
    let (s1, _) = op
        .call(
            Method::POST,
            "/v1/scans",
            Some(&json!({"instrument": "gonio-1", "plan": small_plan()})),
            &[("Idempotency-Key", "k")],
        )
        .await
        .unwrap();
    let (s2, p) = op
        .call(
            Method::POST,
            "/v1/scans",
            Some(&json!({"instrument": "gonio-1", "plan": small_plan(), "sample_id": null})),
            &[("Idempotency-Key", "k")],
        )
        .await
        .unwrap();
    assert_eq!((s1.as_u16(), s2.as_u16()), (202, 409), "{p}");
    // Nothing was written by any refused request: one scan (the accepted one), no samples.
    let scans = op.get("/v1/scans").await.unwrap();
    assert_eq!(scans["scans"].as_array().unwrap().len(), 1);
    assert_eq!(
        op.get("/v1/samples")
            .await
            .unwrap()
            .as_array()
            .unwrap()
            .len(),
        0
    );
    assert_eq!(
        op.get("/v1/plans").await.unwrap().as_array().unwrap().len(),
        0
    );
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pages_queue_order_instruments_and_the_openapi_document() {
    let svc = start(&sqlite_url("pages"), OFFLINE).await;
    let op = svc.client("operate");
    let log = json!({"instrument": "ls-off", "plan": {"meter_log": {"interval_ms": 100, "duration_s": 1}}});
    let mut ids = vec![];
    for _ in 0..7 {
        ids.push(
            op.post("/v1/scans", &log).await.unwrap()["scan"]["id"]
                .as_i64()
                .unwrap(),
        );
    }
    let mut seen = vec![];
    let mut token = String::new();
    loop {
        let page = op
            .get(&format!("/v1/scans?page_size=3&page_token={token}"))
            .await
            .unwrap();
        seen.extend(
            page["scans"]
                .as_array()
                .unwrap()
                .iter()
                .map(|s| s["id"].as_i64().unwrap()),
        );
        token = page["next_page_token"].as_str().unwrap().to_string();
        if token.is_empty() {
            break;
        }
    }
    assert_eq!(seen, ids.iter().rev().copied().collect::<Vec<_>>());
    // The offline meter cannot run them: the first is paused with the reason, the rest wait.
    let first = eventually("the first scan paused", || async {
        let s = op.get(&format!("/v1/scans/{}", ids[0])).await.ok()?;
        (s["state"] == "paused").then_some(s)
    })
    .await;
    assert!(
        first["reason"].as_str().unwrap().contains("not reachable"),
        "{first}"
    );
    // The actor records the instrument's state beside pausing the scan: not necessarily first.
    eventually("the meter marked offline", || async {
        let inst = op.get("/v1/instruments/ls-off").await.ok()?;
        (inst["state"] == "offline").then_some(())
    })
    .await;
    let (status, p) = op
        .call(Method::POST, "/v1/instruments/ls-off/home", None, &[])
        .await
        .unwrap();
    assert_eq!(status.as_u16(), 409, "{p}");
    // Move the last to the front of the queue.
    eventually("every scan tried and paused", || async {
        let page = op.get("/v1/scans?state=paused").await.ok()?;
        (page["scans"].as_array()?.len() == 7).then_some(())
    })
    .await;
    let q = op
        .post("/v1/queue/move", &json!({"scan_id": ids[6], "position": 0}))
        .await
        .unwrap();
    let order: Vec<i64> = q
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_i64().unwrap())
        .collect();
    assert_eq!(order[0], ids[6], "{q}");
    let (status, p) = op
        .call(
            Method::POST,
            "/v1/queue/move",
            Some(&json!({"scan_id": 999, "position": 0})),
            &[],
        )
        .await
        .unwrap();
    assert_eq!(
        (status.as_u16(), p["errors"][0]["pointer"].as_str()),
        (404, Some("/scan_id"))
    );
    // The OpenAPI document names every path.
    let doc: Value = reqwest::get(format!("{}/openapi.json", svc.base))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    for p in [
        "/v1/scans",
        "/v1/scans/{id}/events",
        "/v1/plans/dry-run",
        "/v1/queue/move",
        "/v1/scans/{id}/data/pabopto/{name}",
        "/v1/tokens",
    ] {
        assert!(doc["paths"][p].is_object(), "{p} missing from openapi.json");
    }
    assert!(doc["components"]["schemas"]["Problem"].is_object());
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn idempotency_keys_on_every_create_and_the_event_stream_by_query_token() {
    let svc = start(&sqlite_url("idem-all"), OFFLINE).await;
    let op = svc.client("operate");
    let sample = json!({"name": "s", "manufacturer": "m", "product": "p", "thickness_mm": 1.0, "openness": 0.1, "device_type": "Other"});
    let plan = json!({"name": "p", "plan": small_plan()});
    for (path, body, id_field) in [("/v1/samples", &sample, "id"), ("/v1/plans", &plan, "id")] {
        // One key names one request: the same key on another path is a different request.
        let key = format!("same{}", path.len());
        let (s0, _) = op
            .call(
                Method::POST,
                if path == "/v1/plans" {
                    "/v1/samples"
                } else {
                    "/v1/plans"
                },
                Some(body),
                &[("Idempotency-Key", "first")],
            )
            .await
            .unwrap();
        let _ = s0;
        let (s1, a) = op
            .call(
                Method::POST,
                path,
                Some(body),
                &[("Idempotency-Key", key.as_str())],
            )
            .await
            .unwrap();
        let (s2, b) = op
            .call(
                Method::POST,
                path,
                Some(body),
                &[("Idempotency-Key", key.as_str())],
            )
            .await
            .unwrap();
        assert_eq!((s1.as_u16(), s2.as_u16()), (201, 201), "{path}: {a} {b}");
        assert_eq!(a[id_field], b[id_field], "{path}: one resource for one key");
        let (s3, p) = op
            .call(
                Method::POST,
                path,
                Some(&json!({"name": "other"})),
                &[("Idempotency-Key", key.as_str())],
            )
            .await
            .unwrap();
        assert_eq!(s3.as_u16(), 422, "{path}: {p}");
        // The same key from another token is another key.
        let (s4, c) = svc
            .client("admin")
            .call(
                Method::POST,
                path,
                Some(body),
                &[("Idempotency-Key", key.as_str())],
            )
            .await
            .unwrap();
        assert_eq!(s4.as_u16(), 201);
        assert_ne!(c[id_field], a[id_field], "{path}");
    }
    assert_eq!(
        op.get("/v1/samples")
            .await
            .unwrap()
            .as_array()
            .unwrap()
            .len(),
        2
    );
    assert_eq!(
        op.get("/v1/plans").await.unwrap().as_array().unwrap().len(),
        2
    );
    // A stored plan runs by id; its events stream to a client that can only put the token in the URL.
    let plan_id = op.get("/v1/plans").await.unwrap()[0]["id"]
        .as_i64()
        .unwrap();
    let scan = op
        .post(
            "/v1/scans",
            &json!({"instrument": "gonio-1", "plan_id": plan_id}),
        )
        .await
        .unwrap();
    let id = scan["scan"]["id"].as_i64().unwrap();
    let url = format!(
        "{}/v1/scans/{id}/events?access_token={}",
        svc.base, svc.tokens["read"]
    );
    let body = tokio::time::timeout(BOUND, async {
        reqwest::get(&url).await.unwrap().text().await.unwrap()
    })
    .await
    .unwrap();
    assert!(
        body.contains("event: state") && body.contains("\"completed\""),
        "{body}"
    );
    let (status, _, p) = raw(
        &svc,
        Method::GET,
        &format!("/v1/scans/{id}/events"),
        Some(&svc.tokens["read"]),
        None,
        "",
    )
    .await;
    assert_eq!(status, 200, "{p}");
    let r = reqwest::Client::new()
        .get(format!("{}/v1/scans/{id}/events", svc.base))
        .bearer_auth(&svc.tokens["read"])
        .header("Last-Event-ID", "seven")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 400);
    svc.stop().await;
}
