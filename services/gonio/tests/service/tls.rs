//! The service serves TLS itself from gonio.toml's `[tls]` (rustls), and its clients speak
//! https: tested with a self-signed certificate made here for 127.0.0.1 and localhost.

use crate::support::*;
use std::process::Command;

/// A self-signed certificate and its key, as PEM files in `dir`.
fn self_signed(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let names = vec!["localhost".to_string(), "127.0.0.1".to_string()];
    let rcgen::CertifiedKey { cert, key_pair } = rcgen::generate_simple_self_signed(names).unwrap();
    let (c, k) = (dir.join("cert.pem"), dir.join("key.pem"));
    std::fs::write(&c, cert.pem()).unwrap();
    std::fs::write(&k, key_pair.serialize_pem()).unwrap();
    (c, k)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_service_serves_https_and_its_clients_speak_it() {
    let dir = scratch("tls");
    let (cert, key) = self_signed(&dir);
    let tls = format!(
        "[tls]\ncertificate = \"{}\"\nkey = \"{}\"\n\n{}",
        cert.display(),
        key.display(),
        gonio_instrument("gonio-1", "")
    );
    let svc = start(
        &format!("sqlite://{}", dir.join("gonio.db").display()),
        &tls,
    )
    .await;
    assert!(svc.base.starts_with("https://127.0.0.1:"), "{}", svc.base);
    let pem = std::fs::read(&cert).unwrap();

    // A client that trusts the certificate gets answers, over TLS.
    let read = gonio_client::Client::with_ca(&svc.base, &svc.tokens["read"], &pem).unwrap();
    let instruments = read.get("/v1/instruments").await.unwrap();
    assert_eq!(instruments[0]["id"], "gonio-1", "{instruments}");
    let ca = reqwest::Certificate::from_pem(&pem).unwrap();
    let http = reqwest::Client::builder()
        .add_root_certificate(ca)
        .build()
        .unwrap();
    let health = http
        .get(format!("{}/healthz", svc.base))
        .send()
        .await
        .unwrap();
    assert_eq!(health.status(), 200);
    assert!(health.headers().contains_key("x-request-id"));
    // The event stream too: a scan's events arrive over the same TLS connection kind.
    let op = gonio_client::Client::with_ca(&svc.base, &svc.tokens["operate"], &pem).unwrap();
    let scan = op
        .post(
            "/v1/scans",
            &serde_json::json!({"instrument": "gonio-1", "plan": small_plan()}),
        )
        .await
        .unwrap();
    let id = scan["scan"]["id"].as_i64().unwrap();
    let mut events = op.events(id, 0).await.unwrap();
    use futures::StreamExt;
    let first = tokio::time::timeout(BOUND, events.next())
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    assert!(!first.event.is_empty(), "{first:?}");
    drop(events);

    // One that does not trust it is refused by its own TLS check, before any request.
    let untrusting = reqwest::Client::new()
        .get(format!("{}/healthz", svc.base))
        .send()
        .await;
    let e = untrusting.unwrap_err();
    assert!(e.is_connect(), "{e:?}");
    // Plain http on the TLS port gets no answer.
    let plain = reqwest::Client::new()
        .get(svc.base.replace("https://", "http://") + "/healthz")
        .send()
        .await;
    assert!(plain.is_err() || plain.unwrap().status() != 200);

    // The CLI, given the certificate to trust.
    let base = svc.base.clone();
    let token = svc.tokens["read"].clone();
    let out = tokio::task::spawn_blocking(move || {
        Command::new(env!("CARGO_BIN_EXE_gonio"))
            .args(["scan", "list", "--json", "--server", &base, "--ca-cert"])
            .arg(&cert)
            .env("GONIO_TOKEN", &token)
            .env("GONIO_LOG", "warn")
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let listed: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(listed["scans"][0]["id"], id, "{listed}");
    svc.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_missing_or_mismatched_key_stops_the_start_with_the_file_named() {
    let dir = scratch("tls-bad");
    let (cert, _) = self_signed(&dir);
    let other = scratch("tls-bad-other");
    let (_, wrong_key) = self_signed(&other);
    for (key, wanted) in [
        (dir.join("absent.pem"), "absent.pem"),
        (wrong_key, "do not make a TLS configuration"),
    ] {
        let toml = format!(
            "listen = \"127.0.0.1:0\"\ndatabase = \"sqlite://{}\"\n[tls]\ncertificate = \"{}\"\nkey = \"{}\"\n",
            dir.join("gonio.db").display(),
            cert.display(),
            key.display()
        );
        let settings = gonio_service::config::Settings::from_toml(&toml, "test.toml").unwrap();
        let e = gonio_service::serve::Service::start(&settings)
            .await
            .unwrap_err()
            .to_string();
        assert!(e.contains(wanted), "{e}");
    }
}
