//! The token lifecycle over HTTP, on SQLite and (with GONIO_TEST_POSTGRES_URL) PostgreSQL: a
//! token with an expiry is refused once it has passed; tokens are listed with their scopes,
//! creation, last use, expiry and state; a revoked token is refused at its next request, and an
//! event stream opened with it ends.

use crate::support::*;
use futures::StreamExt;
use reqwest::Method;
use serde_json::json;
use std::time::{Duration, Instant};

async fn status(svc: &Running, token: &str, path: &str) -> u16 {
    reqwest::Client::new()
        .get(format!("{}{path}", svc.base))
        .bearer_auth(token)
        .send()
        .await
        .unwrap()
        .status()
        .as_u16()
}

async fn lifecycle(database: &str) {
    let svc = start(database, &gonio_instrument("gonio-1", "")).await;
    let admin = svc.client("admin");
    // Created by the API with an expiry; refused once it has passed.
    let short = admin
        .post(
            "/v1/tokens",
            &json!({"name": "visitor", "scopes": ["read"], "expires_in_s": 1}),
        )
        .await
        .unwrap();
    let secret = short["token"].as_str().unwrap().to_string();
    assert!(short["expires_ms"].as_i64().is_some(), "{short}");
    assert_eq!(status(&svc, &secret, "/v1/scans").await, 200, "{database}");
    tokio::time::sleep(Duration::from_millis(1100)).await;
    assert_eq!(
        status(&svc, &secret, "/v1/scans").await,
        401,
        "{database}: expired"
    );

    // Out-of-range lives are refused by name.
    let (code, problem) = admin
        .call(
            Method::POST,
            "/v1/tokens",
            Some(&json!({"name": "x", "scopes": ["read"], "expires_in_s": 0})),
            &[],
        )
        .await
        .unwrap();
    assert_eq!(code.as_u16(), 422, "{problem}");
    assert!(problem.to_string().contains("/expires_in_s"), "{problem}");

    // Listed: never a secret; the one used shows its last use; the expired one says so.
    let listed = admin.get("/v1/tokens").await.unwrap();
    let rows = listed.as_array().unwrap();
    assert!(
        !listed.to_string().contains(&secret),
        "no secret in the list"
    );
    let by_name = |n: &str| rows.iter().find(|t| t["name"] == n).unwrap().clone();
    assert_eq!(by_name("visitor")["state"], "expired", "{listed}");
    assert!(
        by_name("visitor")["last_used_ms"].as_i64().is_some(),
        "{listed}"
    );
    assert_eq!(by_name("read")["scopes"], json!(["read"]), "{listed}");
    assert_eq!(by_name("admin")["state"], "active", "{listed}");
    // Listing and revoking need admin.
    assert_eq!(
        status(&svc, &svc.tokens["operate"], "/v1/tokens").await,
        403
    );

    // A stream opened with a token ends when the token is revoked, and the token is refused.
    let op = svc.client("operate");
    let scan = op
        .post(
            "/v1/scans",
            &json!({"instrument": "gonio-1", "plan": {"bsdf": {
                "incident": [{"theta_deg": 0.0, "phi_deg": 0.0}, {"theta_deg": 40.0, "phi_deg": 90.0}],
                "coverage": "sphere", "step_deg": 2.0, "chunk_points": 64}}}),
        )
        .await
        .unwrap();
    let id = scan["scan"]["id"].as_i64().unwrap();
    let watcher = admin
        .post(
            "/v1/tokens",
            &json!({"name": "watcher", "scopes": ["read"]}),
        )
        .await
        .unwrap();
    let (watcher_id, watcher_secret) = (
        watcher["id"].as_i64().unwrap(),
        watcher["token"].as_str().unwrap().to_string(),
    );
    let resp = reqwest::Client::new()
        .get(format!("{}/v1/scans/{id}/events", svc.base))
        .bearer_auth(&watcher_secret)
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status().as_u16(), 200);
    let mut body = resp.bytes_stream();
    // The stream is live: something arrives before the revocation.
    let first = tokio::time::timeout(BOUND, body.next()).await.unwrap();
    assert!(matches!(first, Some(Ok(_))), "{first:?}");
    let (code, _) = admin
        .call(
            Method::DELETE,
            &format!("/v1/tokens/{watcher_id}"),
            None,
            &[],
        )
        .await
        .unwrap();
    assert_eq!(code.as_u16(), 204);
    let revoked_at = Instant::now();
    // Drain what was in flight; the stream must then end, long before the scan does.
    let ended = tokio::time::timeout(Duration::from_secs(10), async {
        while let Some(chunk) = body.next().await {
            if chunk.is_err() {
                break;
            }
        }
    })
    .await;
    assert!(ended.is_ok(), "{database}: the stream outlived its token");
    assert!(revoked_at.elapsed() < Duration::from_secs(5));
    let state = svc.store.get_scan(id).await.unwrap().unwrap().state;
    assert!(
        !state.is_final(),
        "{database}: the scan ended first ({state:?})"
    );
    assert_eq!(status(&svc, &watcher_secret, "/v1/scans").await, 401);
    assert_eq!(by_state(&admin, "watcher").await, "revoked");
    let (code, _) = admin
        .call(Method::DELETE, "/v1/tokens/9999", None, &[])
        .await
        .unwrap();
    assert_eq!(code.as_u16(), 404);
    let _ = op.post(&format!("/v1/scans/{id}/abort"), &json!({})).await;
    svc.stop().await;
}

async fn by_state(admin: &gonio_client::Client, name: &str) -> String {
    let listed = admin.get("/v1/tokens").await.unwrap();
    listed
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == name)
        .unwrap()["state"]
        .as_str()
        .unwrap()
        .to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tokens_expire_are_listed_and_revoked_at_once() {
    lifecycle(&sqlite_url("tokens")).await;
    if let Some(url) = postgres_url("tokens").await {
        lifecycle(&url).await;
    }
}
