//! `gonio-jobs-bench`: throughput of generate jobs with 1, 2, 4... `gonio worker` processes on
//! one database (PostgreSQL for several workers). For each worker count it starts the worker
//! processes, waits until each is polling, enqueues `--jobs` generate jobs (one model each, so
//! every job makes its own file), and times until the last is done.

use clap::Parser;
use gonio_core::component::Component;
use gonio_core::fit::{FitSettings, fit};
use gonio_sim::virtual_sample::plan::{VirtualScan, scan_sample};
use gonio_sim::virtual_sample::{RollerShadeFabric, StarSymmetry};
use gonio_store::{Store, StoreOptions};
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[derive(Debug, Parser)]
#[command(
    name = "gonio-jobs-bench",
    about = "Throughput of gonio generate jobs against worker processes"
)]
struct Args {
    /// The database the workers share (postgres://...).
    #[arg(long, env = "GONIO_DATABASE")]
    database: String,
    /// Generate jobs per run.
    #[arg(long, default_value_t = 24)]
    jobs: usize,
    /// Worker process counts to run, one after the other.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4")]
    workers: Vec<usize>,
    /// The basis each job makes.
    #[arg(long, default_value = "klems-half")]
    basis: String,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let gonio = std::env::current_exe()?
        .parent()
        .map(|d| d.join("gonio"))
        .filter(|p| p.exists())
        .ok_or_else(|| anyhow::anyhow!("the gonio binary is not beside gonio-jobs-bench"))?;
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        let store = Store::connect(&a.database, &StoreOptions::default()).await?;
        let fabric = RollerShadeFabric::with_star(StarSymmetry::Isotropic);
        let set = scan_sample(
            &fabric,
            &VirtualScan::isotropic6(
                vec![Component::InteriorToExterior, Component::InteriorReflection],
                fabric.beam_fwhm_deg,
            ),
        );
        let (model, reports) = fit(&set, &FitSettings::default())?;
        let fitted =
            gonio_workers::worker::fitted_model(&model, &reports, set.point_count() as i64, 0)?;
        let key = format!("basis={}", a.basis);
        println!(
            "{} generate jobs ({}) per run; cores: {}",
            a.jobs,
            key,
            std::thread::available_parallelism().map_or(0, |n| n.get())
        );
        println!("| workers | jobs | seconds | jobs/s | s per job per worker |");
        println!("|---:|---:|---:|---:|---:|");
        for &w in &a.workers {
            let mut models = Vec::new();
            for _ in 0..a.jobs {
                models.push(store.import_model(&fitted).await?.id);
            }
            let mut children = Vec::new();
            for i in 0..w {
                let mut child = Command::new(&gonio)
                    .args([
                        "worker",
                        "--database",
                        &a.database,
                        "--name",
                        &format!("bench-{i}"),
                        "--poll-ms",
                        "20",
                    ])
                    .env_remove(gonio_workers::worker::PAUSE_AFTER_CLAIM_VAR)
                    .stdout(Stdio::piped())
                    .stderr(Stdio::null())
                    .spawn()?;
                // The first line says it is polling; the rest is drained, never left to block
                // (or break) the worker's writes.
                let mut out = BufReader::new(child.stdout.take().expect("stdout"));
                let mut line = String::new();
                out.read_line(&mut line)?;
                std::thread::spawn(move || {
                    let mut sink = String::new();
                    while out.read_line(&mut sink).is_ok_and(|n| n > 0) {
                        sink.clear();
                    }
                });
                children.push(child);
            }
            let t0 = Instant::now();
            let mut jobs = Vec::new();
            for &m in &models {
                jobs.push(
                    store
                        .enqueue_generate(m, &key, &serde_json::json!({"basis": a.basis}))
                        .await?
                        .id,
                );
            }
            loop {
                let mut done = 0;
                for &j in &jobs {
                    let job = store.get_job(j).await?.expect("job");
                    match job.state.as_str() {
                        "done" => done += 1,
                        "failed" => anyhow::bail!("job {j} failed: {:?}", job.reason),
                        _ => {}
                    }
                }
                if done == jobs.len() {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            let s = t0.elapsed().as_secs_f64();
            for mut c in children {
                let _ = c.kill();
                let _ = c.wait();
            }
            println!(
                "| {w} | {} | {s:.2} | {:.2} | {:.3} |",
                a.jobs,
                a.jobs as f64 / s,
                s * w as f64 / a.jobs as f64
            );
        }
        Ok::<_, anyhow::Error>(())
    })
}
