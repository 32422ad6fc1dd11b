//! The service as an operator runs it: a request id on every answer, clients too slow with their
//! headers or their body cut off, and a stop that lets a running scan commit its chunk.

use crate::support::*;
use serde_json::json;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// Tight bounds, so that a slow client shows within the test.
const LIMITS: &str = "header_read_timeout_ms = 300\nrequest_timeout_ms = 500\n";

fn addr(svc: &Running) -> String {
    svc.base.trim_start_matches("http://").to_string()
}

/// Everything the server sends until it closes the connection (or `bound` passes).
async fn read_to_close(stream: &mut tokio::net::TcpStream, bound: Duration) -> Option<String> {
    let mut got = Vec::new();
    let r = tokio::time::timeout(bound, stream.read_to_end(&mut got)).await;
    r.ok().map(|_| String::from_utf8_lossy(&got).into_owned())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_answer_carries_its_request_id() {
    let svc = start(&sqlite_url("request-id"), LIMITS).await;
    let http = reqwest::Client::new();
    let url = format!("{}/healthz", svc.base);
    let given = http
        .get(&url)
        .header("x-request-id", "lab-42.7")
        .send()
        .await
        .unwrap();
    assert_eq!(given.headers()["x-request-id"], "lab-42.7");
    // None given (or one that is not visible characters): the service makes one, unique.
    let a = http.get(&url).send().await.unwrap();
    let b = http
        .get(&url)
        .header("x-request-id", "")
        .send()
        .await
        .unwrap();
    let (a, b) = (
        a.headers()["x-request-id"].to_str().unwrap().to_string(),
        b.headers()["x-request-id"].to_str().unwrap().to_string(),
    );
    assert!(!a.is_empty() && !b.is_empty() && a != b, "{a} {b}");
    // Refusals carry it too.
    let refused = http
        .get(format!("{}/v1/samples", svc.base))
        .header("x-request-id", "no-token")
        .send()
        .await
        .unwrap();
    assert_eq!(refused.status(), 401);
    assert_eq!(refused.headers()["x-request-id"], "no-token");
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_too_slow_with_its_headers_is_dropped() {
    let svc = start(&sqlite_url("slow-headers"), LIMITS).await;
    let mut stream = tokio::net::TcpStream::connect(addr(&svc)).await.unwrap();
    // Half a request line's headers, then nothing.
    stream
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: gonio\r\n")
        .await
        .unwrap();
    let started = Instant::now();
    let answer = read_to_close(&mut stream, Duration::from_secs(20)).await;
    assert!(
        answer.is_some(),
        "the connection is closed by the server (header read timeout 300 ms)"
    );
    assert!(
        started.elapsed() >= Duration::from_millis(250),
        "not before the timeout: {:?}",
        started.elapsed()
    );
    // The service still answers others.
    let ok = reqwest::get(format!("{}/healthz", svc.base)).await.unwrap();
    assert_eq!(ok.status(), 200);
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_body_sent_too_slowly_gets_408() {
    let svc = start(&sqlite_url("slow-body"), LIMITS).await;
    let token = &svc.tokens["operate"];
    let mut stream = tokio::net::TcpStream::connect(addr(&svc)).await.unwrap();
    let head = format!(
        "POST /v1/samples HTTP/1.1\r\nHost: gonio\r\nAuthorization: Bearer {token}\r\n\
         Content-Type: application/json\r\nContent-Length: 200\r\nX-Request-Id: slow-body\r\n\r\n{{\"name\": "
    );
    stream.write_all(head.as_bytes()).await.unwrap();
    let mut buf = vec![0u8; 4096];
    let n = tokio::time::timeout(Duration::from_secs(20), stream.read(&mut buf))
        .await
        .expect("an answer within the bound")
        .unwrap();
    let answer = String::from_utf8_lossy(&buf[..n]).to_lowercase();
    assert!(answer.starts_with("http/1.1 408"), "{answer}");
    assert!(answer.contains("application/problem+json"), "{answer}");
    assert!(answer.contains("x-request-id: slow-body"), "{answer}");
    assert!(answer.contains("request-timeout"), "{answer}");
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stopping_the_service_ends_a_scan_at_a_checkpoint_and_its_event_stream() {
    // A slow simulated lab, so that the scan is mid-way when the service stops.
    let url = sqlite_url("graceful-stop");
    let instrument =
        gonio_instrument("gonio-1", "").replace("sim_speed = 2000.0", "sim_speed = 100.0");
    let svc = start(&url, &instrument).await;
    let op = svc.client("operate");
    let plan = json!({"bsdf": {
        "incident": [{"theta_deg": 0.0, "phi_deg": 0.0}, {"theta_deg": 45.0, "phi_deg": 0.0}],
        "coverage": "sphere", "step_deg": 15.0, "chunk_points": 8}});
    let id = op
        .post("/v1/scans", &json!({"instrument": "gonio-1", "plan": plan}))
        .await
        .unwrap()["scan"]["id"]
        .as_i64()
        .unwrap();
    eventually("two chunks committed", || async {
        let s = op.get(&format!("/v1/scans/{id}")).await.ok()?;
        (s["chunks_done"].as_i64()? >= 2).then_some(())
    })
    .await;
    // A watcher's stream is open while the service stops: it ends, it does not hold the stop.
    let mut events = svc.client("read").events(id, 0).await.unwrap();
    let watcher = tokio::spawn(async move {
        use futures::StreamExt;
        let mut n = 0;
        while let Some(e) = events.next().await {
            e.unwrap();
            n += 1;
        }
        n
    });
    let store = svc.store.clone();
    let started = Instant::now();
    svc.stop().await;
    let stop_took = started.elapsed();
    let seen = tokio::time::timeout(Duration::from_secs(10), watcher)
        .await
        .expect("the event stream ends with the service")
        .unwrap();
    assert!(seen > 0);
    // Nothing writes after the stop: the scan is left running at a committed checkpoint.
    let left = store.get_scan(id).await.unwrap().unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let later = store.get_scan(id).await.unwrap().unwrap();
    assert_eq!(left.state.as_str(), "running", "{left:?}");
    assert_eq!(
        (left.points_done, left.chunks_done),
        (later.points_done, later.chunks_done)
    );
    assert!(left.points_done < left.points_total, "{left:?}");
    let chunks = store.chunks(id).await.unwrap();
    let stored: i64 = chunks.iter().map(|c| c.points.len() as i64).sum();
    assert_eq!(
        stored, left.points_done,
        "the checkpoint is what the chunks hold"
    );
    assert!(
        stop_took < Duration::from_secs(10),
        "the stop waited for one chunk, not for the scan: {stop_took:?}"
    );
    // The next start resumes it and completes it.
    let again = start(&url, &instrument).await;
    let op = again.client("operate");
    let done = eventually("the resumed scan completes", || async {
        let s = op.get(&format!("/v1/scans/{id}")).await.ok()?;
        (s["state"] == "completed").then_some(s)
    })
    .await;
    let runs = op.get(&format!("/v1/scans/{id}/runs")).await.unwrap();
    assert_eq!(runs[0]["exit_status"], "interrupted", "{runs}");
    assert_eq!(runs[1]["from_chunk"], left.chunks_done, "{runs}");
    assert!(done["points_done"].as_i64().unwrap() > left.points_done);
    again.stop().await;
}
