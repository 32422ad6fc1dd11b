//! `gonio worker`: a standalone fit/generate worker on the lab's database.

use super::output::Output;
use clap::Args;
use gonio_store::{Store, StoreOptions};
use gonio_workers::worker::{Outcome, Worker, WorkerEvent, WorkerOptions};
use std::io::Write as _;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Debug, Args)]
pub struct WorkerArgs {
    /// The service's database (postgres://... for workers on several hosts).
    #[arg(long, env = "GONIO_DATABASE")]
    database: String,
    /// A name for this worker; the lease owner is host:pid:name.
    #[arg(long, default_value = "worker")]
    name: String,
    /// How long a claim lasts without a heartbeat (a killed worker's job is redone after it).
    #[arg(long, default_value_t = 30_000)]
    lease_ms: u64,
    /// Wait between claims when there is nothing to do.
    #[arg(long, default_value_t = 200)]
    poll_ms: u64,
    /// Stop after this many jobs (default: run until interrupted).
    #[arg(long)]
    max_jobs: Option<u64>,
}

pub fn run(a: WorkerArgs, json: Output) -> anyhow::Result<ExitCode> {
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        let store = Store::connect(&a.database, &StoreOptions::default()).await?;
        let mut options = WorkerOptions::new(&a.name);
        options.lease = Duration::from_millis(a.lease_ms.max(100));
        options.poll = Duration::from_millis(a.poll_ms.max(1));
        let owner = options.owner.clone();
        if json.is_json() {
            json.event(&serde_json::json!({"event": "waiting", "owner": owner}));
        } else {
            println!("gonio worker {owner}: waiting for jobs");
            let _ = std::io::stdout().flush();
        }
        let (stop, stopped) = tokio::sync::watch::channel(false);
        let max = a.max_jobs;
        let mut done = 0u64;
        let worker = Worker { store, options };
        let stop_at_max = stop.clone();
        let task = tokio::spawn(worker.run(stopped, move |e| {
            let (text, event) = match e {
                WorkerEvent::Claimed(j) => (
                    format!(
                        "claimed job {} ({} {}) fence {} attempt {}",
                        j.id, j.kind, j.request_key, j.fence, j.attempts
                    ),
                    serde_json::json!({
                        "event": "claimed", "job": j.id, "kind": j.kind,
                        "request_key": j.request_key, "fence": j.fence, "attempt": j.attempts,
                    }),
                ),
                WorkerEvent::Finished {
                    job,
                    outcome,
                    elapsed,
                } => {
                    done += 1;
                    if max.is_some_and(|m| done >= m) {
                        let _ = stop_at_max.send(true);
                    }
                    let (state, reason, what) = match outcome {
                        Outcome::Done => ("done", None, "done".to_string()),
                        Outcome::Failed(r) => ("failed", Some(r.clone()), format!("failed: {r}")),
                        Outcome::Fenced => (
                            "fenced",
                            None,
                            "fenced (lease lost; nothing written)".into(),
                        ),
                    };
                    (
                        format!(
                            "job {} fence {} {what} in {:.3} s",
                            job.id,
                            job.fence,
                            elapsed.as_secs_f64()
                        ),
                        serde_json::json!({
                            "event": "finished", "job": job.id, "fence": job.fence,
                            "outcome": state, "reason": reason, "seconds": elapsed.as_secs_f64(),
                        }),
                    )
                }
            };
            if json.is_json() {
                json.event(&event);
            } else {
                // A closed stdout must not stop the worker: its lines are for whoever watches.
                let mut out = std::io::stdout().lock();
                let _ = writeln!(out, "{text}");
                let _ = out.flush();
            }
        }));
        tokio::select! {
            _ = tokio::signal::ctrl_c() => { let _ = stop.send(true); }
            _ = stop.closed() => {}
            r = task => { r?; }
        }
        Ok::<_, anyhow::Error>(())
    })?;
    Ok(ExitCode::SUCCESS)
}
