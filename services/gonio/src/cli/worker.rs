//! `gonio worker`: a standalone fit/generate worker on the lab's database.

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

pub fn run(a: WorkerArgs) -> anyhow::Result<ExitCode> {
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        let store = Store::connect(&a.database, &StoreOptions::default()).await?;
        let mut options = WorkerOptions::new(&a.name);
        options.lease = Duration::from_millis(a.lease_ms.max(100));
        options.poll = Duration::from_millis(a.poll_ms.max(1));
        let owner = options.owner.clone();
        println!("gonio worker {owner}: waiting for jobs");
        let _ = std::io::stdout().flush();
        let (stop, stopped) = tokio::sync::watch::channel(false);
        let max = a.max_jobs;
        let mut done = 0u64;
        let worker = Worker { store, options };
        let stop_at_max = stop.clone();
        let task = tokio::spawn(worker.run(stopped, move |e| {
            // A closed stdout must not stop the worker: its lines are for whoever watches.
            let mut out = std::io::stdout().lock();
            match e {
                WorkerEvent::Claimed(j) => writeln!(
                    out,
                    "claimed job {} ({} {}) fence {} attempt {}",
                    j.id, j.kind, j.request_key, j.fence, j.attempts
                )
                .unwrap_or(()),
                WorkerEvent::Finished {
                    job,
                    outcome,
                    elapsed,
                } => {
                    let what = match outcome {
                        Outcome::Done => "done".to_string(),
                        Outcome::Failed(r) => format!("failed: {r}"),
                        Outcome::Fenced => "fenced (lease lost; nothing written)".into(),
                    };
                    writeln!(
                        out,
                        "job {} fence {} {what} in {:.3} s",
                        job.id,
                        job.fence,
                        elapsed.as_secs_f64()
                    )
                    .unwrap_or(());
                    done += 1;
                    if max.is_some_and(|m| done >= m) {
                        let _ = stop_at_max.send(true);
                    }
                }
            }
            let _ = out.flush();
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
