//! Crash safety with a real process: `gonio serve` is killed with SIGKILL in the middle of a
//! scan and started again; the scan is found interrupted, resumes from its last checkpoint, and
//! completes with no point lost or duplicated (the same points as an uninterrupted run). Stopped
//! with SIGTERM instead, it lets the running chunk commit, exits 0, and the scan resumes the same
//! way.

use crate::support::*;
use serde_json::{Value, json};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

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

/// Four incidences, a 15-degree first pass: a few chunks in, the scan is in its first incidence.
fn fixed_plan() -> Value {
    json!({"bsdf": {
        "incident": [{"theta_deg": 0.0, "phi_deg": 0.0}, {"theta_deg": 20.0, "phi_deg": 90.0}, {"theta_deg": 45.0, "phi_deg": 0.0}, {"theta_deg": 70.0, "phi_deg": 90.0}],
        "coverage": "sphere", "step_deg": 15.0, "chunk_points": 8}})
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_mid_scan_then_restart_resumes_from_the_last_checkpoint() {
    interrupt_then_resume("crash", Stop::Kill, fixed_plan(), 24).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sigterm_mid_scan_ends_at_a_checkpoint_and_restart_resumes_from_it() {
    interrupt_then_resume("sigterm", Stop::Term, fixed_plan(), 24).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_mid_adaptive_scan_resumes_to_the_points_of_an_uninterrupted_one() {
    // A target it cannot meet: each incidence spends its 240 points, about 185 in the first pass
    // and the rest where steering sends it; the kill comes in the first incidence's steering.
    let plan = json!({"bsdf": {
        "incident": [{"theta_deg": 30.0, "phi_deg": 0.0}, {"theta_deg": 60.0, "phi_deg": 90.0}],
        "coverage": "sphere", "step_deg": 15.0, "chunk_points": 8,
        "adaptive": {"target_error": 1e-9, "max_points": 240, "batch": 8}}});
    interrupt_then_resume("crash-adaptive", Stop::Kill, plan, 200).await;
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stop {
    /// SIGKILL: no shutdown code runs.
    Kill,
    /// SIGTERM: the graceful shutdown.
    Term,
}

/// Runs `plan`, stops the service `how` once `kill_at` points are stored, starts it again, and
/// checks the resumed scan against the same plan run uninterrupted.
async fn interrupt_then_resume(name: &str, how: Stop, plan: Value, kill_at: i64) {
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
        (s["points_done"].as_i64()? >= kill_at).then_some(s["points_total"].as_i64()?)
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
    let adaptive = plan["bsdf"].get("adaptive").is_some();
    if adaptive {
        // Killed in the first incidence's steering, after its first pass.
        let cp = left.checkpoint.clone().unwrap_or_default();
        assert_eq!(cp["incident"], 0, "{cp}");
        assert!(cp["points_in_incident"].as_i64().unwrap() > 190, "{cp}");
    }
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
    let queued = c
        .post("/v1/scans", &json!({"instrument": "gonio-1", "plan": plan}))
        .await
        .unwrap();
    let again = queued["scan"]["id"].as_i64().unwrap();
    let finished = eventually("the reference scan completes", || async {
        let s = c.get(&format!("/v1/scans/{again}")).await.ok()?;
        (s["state"] == "completed").then_some(s)
    })
    .await;
    // A completed scan's total is what it holds, resumed or not: the total grows as steered
    // batches are added and loses the exits out of the detector's reach.
    for s in [&done, &finished] {
        assert_eq!(s["points_total"], s["points_done"], "{s}");
    }
    if !adaptive {
        // A plan without steering: the dry run foresaw the exits the detector skips (out of
        // its reach, or grazing), so the queued total was already what the scan holds.
        assert_eq!(queued["scan"]["points_total"], finished["points_total"]);
    }
    let reference = point_keys(&c.get(&format!("/v1/scans/{again}/data")).await.unwrap());
    assert_eq!(keys, reference, "no point lost");
    if adaptive {
        // The event stream carried each batch's estimate, for both incidences.
        let store = gonio_store::Store::connect(&db, &Default::default())
            .await
            .unwrap();
        let events = store.events_after(again, 0, 100_000).await.unwrap();
        let estimates: Vec<(i64, f64)> = events
            .iter()
            .filter(|e| e.kind == "estimate")
            .map(|e| {
                (
                    e.payload["incident"].as_i64().unwrap(),
                    e.payload["estimated_error"].as_f64().unwrap(),
                )
            })
            .collect();
        for incident in [0, 1] {
            let mine: Vec<f64> = estimates
                .iter()
                .filter(|e| e.0 == incident)
                .map(|e| e.1)
                .collect();
            assert!(mine.len() >= 3, "{incident}: {estimates:?}");
            assert!(
                mine.last().unwrap() < mine.first().unwrap(),
                "the estimate falls: {mine:?}"
            );
        }
        // Each incidence spends its budget of 240 samples (those out of the detector's reach
        // count, and give no point).
        assert!(
            (400..=480).contains(&keys.len()),
            "{} points of a budget of 480",
            keys.len()
        );
        // The first passes alone were the total when the scan was queued; the steered batches
        // then grew it, chunk by chunk, in the progress events.
        let first_passes = queued["scan"]["points_total"].as_i64().unwrap();
        assert!(first_passes < keys.len() as i64, "{first_passes}");
        let totals: Vec<i64> = events
            .iter()
            .filter(|e| e.kind == "progress")
            .map(|e| e.payload["points_total"].as_i64().unwrap())
            .collect();
        assert!(
            totals.iter().any(|&t| t > first_passes),
            "{first_passes}: {totals:?}"
        );
        store.close().await;
    }
    eprintln!(
        "{how:?} at {at_kill} of {} points (checkpoint {}); resumed and completed; points_total \
         {} when queued, {} when completed",
        keys.len(),
        left.chunks_done,
        queued["scan"]["points_total"],
        finished["points_total"]
    );
}
