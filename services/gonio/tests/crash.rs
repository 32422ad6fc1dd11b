//! Crash safety with a real process: `gonio serve` is killed with SIGKILL in the middle of a
//! scan and started again; the scan is found interrupted, resumes from its last checkpoint, and
//! completes with no point lost or duplicated (the same points as an uninterrupted run). Stopped
//! with SIGTERM instead, it lets the running chunk commit, exits 0, and the scan resumes the same
//! way.

mod support;

use serde_json::{Value, json};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use support::*;

/// Kills the server when the test ends, however it ends.
struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn gonio() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gonio"));
    c.env("GONIO_LOG", "warn");
    c
}

/// Starts `gonio serve` and reads the address it prints.
fn serve(config: &std::path::Path) -> (Server, String) {
    let mut child = gonio()
        .args(["serve", "--config", config.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start gonio serve");
    let stdout = child.stdout.take().unwrap();
    let server = Server(child);
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line).unwrap();
    let base = line
        .trim()
        .strip_prefix("gonio: listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_string();
    (server, base)
}

fn point_keys(data: &Value) -> Vec<String> {
    data["bsdf_points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            format!(
                "{}/{}/{}",
                p["incident_index"], p["theta_out_deg"], p["phi_out_deg"]
            )
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_mid_scan_then_restart_resumes_from_the_last_checkpoint() {
    interrupt_then_resume("crash", Stop::Kill).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_mid_scan_ends_at_a_checkpoint_and_restart_resumes_from_it() {
    interrupt_then_resume("sigterm", Stop::Term).await;
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stop {
    /// SIGKILL: no shutdown code runs.
    Kill,
    /// SIGTERM: the graceful shutdown.
    Term,
}

async fn interrupt_then_resume(name: &str, how: Stop) {
    let dir = scratch(name);
    let config = dir.join("gonio.toml");
    let db = format!("sqlite://{}", dir.join("gonio.db").display());
    std::fs::write(
        &config,
        format!(
            "listen = \"127.0.0.1:0\"\ndatabase = \"{db}\"\n{}",
            gonio_instrument("gonio-1", "").replace("sim_speed = 2000.0", "sim_speed = 100.0")
        ),
    )
    .unwrap();
    let out = gonio()
        .args([
            "token",
            "create",
            "--config",
            config.to_str().unwrap(),
            "--name",
            "crash",
            "--scope",
            "operate",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let token = String::from_utf8(out.stdout).unwrap().trim().to_string();
    let plan = json!({"bsdf": {
        "incident": [{"theta_deg": 0.0, "phi_deg": 0.0}, {"theta_deg": 20.0, "phi_deg": 90.0}, {"theta_deg": 45.0, "phi_deg": 0.0}, {"theta_deg": 70.0, "phi_deg": 90.0}],
        "coverage": "sphere", "step_deg": 15.0, "chunk_points": 8}});

    let (mut first, base) = serve(&config);
    let c = gonio_client::Client::new(&base, &token);
    let id = c
        .post("/v1/scans", &json!({"instrument": "gonio-1", "plan": plan}))
        .await
        .unwrap()["scan"]["id"]
        .as_i64()
        .unwrap();
    let total = eventually("a few chunks committed", || async {
        let s = c.get(&format!("/v1/scans/{id}")).await.ok()?;
        (s["chunks_done"].as_i64()? >= 3).then_some(s["points_total"].as_i64()?)
    })
    .await;
    match how {
        Stop::Kill => {
            first.0.kill().unwrap();
            first.0.wait().unwrap();
        }
        Stop::Term => {
            let pid = first.0.id().to_string();
            let sent = Command::new("kill").args(["-TERM", &pid]).status().unwrap();
            assert!(sent.success());
            // The running chunk commits, the axes park, and the process ends by itself.
            let status = eventually("gonio serve exits after SIGTERM", || {
                let s = first.0.try_wait().unwrap();
                async move { s }
            })
            .await;
            assert!(status.success(), "exit status after SIGTERM: {status}");
        }
    }
    drop(first);

    // What the dead process left: a scan still marked running, part of its points committed.
    let store = gonio_store::Store::connect(&db, &Default::default())
        .await
        .unwrap();
    let left = store.get_scan(id).await.unwrap().unwrap();
    assert_eq!(left.state.as_str(), "running", "{how:?} mid-scan");
    assert!(
        left.points_done < total,
        "stopped before the end: {} of {total}",
        left.points_done
    );
    let at_kill = left.points_done;
    store.close().await;

    let (_second, base) = serve(&config);
    let c = gonio_client::Client::new(&base, &token);
    let done = eventually("the resumed scan completes", || async {
        let s = c.get(&format!("/v1/scans/{id}")).await.ok()?;
        (s["state"] == "completed").then_some(s)
    })
    .await;
    let runs = c.get(&format!("/v1/scans/{id}/runs")).await.unwrap();
    let runs = runs.as_array().unwrap();
    assert_eq!(runs.len(), 2, "{runs:?}");
    assert_eq!(runs[0]["exit_status"], "interrupted");
    assert!(
        runs[0]["reason"].as_str().unwrap().contains("interrupted"),
        "{runs:?}"
    );
    assert_eq!(
        runs[1]["from_chunk"].as_i64(),
        Some(left.chunks_done),
        "resumed from the last checkpoint"
    );
    assert_eq!(runs[1]["exit_status"], "completed");

    let data = c.get(&format!("/v1/scans/{id}/data")).await.unwrap();
    let keys = point_keys(&data);
    let mut unique = keys.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), keys.len(), "no point duplicated");
    assert_eq!(keys.len() as i64, done["points_done"].as_i64().unwrap());

    // The same plan, uninterrupted, measures exactly the same exit directions in the same order.
    let again = c
        .post("/v1/scans", &json!({"instrument": "gonio-1", "plan": plan}))
        .await
        .unwrap()["scan"]["id"]
        .as_i64()
        .unwrap();
    eventually("the reference scan completes", || async {
        let s = c.get(&format!("/v1/scans/{again}")).await.ok()?;
        (s["state"] == "completed").then_some(())
    })
    .await;
    let reference = point_keys(&c.get(&format!("/v1/scans/{again}/data")).await.unwrap());
    assert_eq!(keys, reference, "no point lost");
    eprintln!(
        "{how:?} at {at_kill} of {} points (checkpoint {}); resumed and completed",
        keys.len(),
        left.chunks_done
    );
}
