//! `gonio models list|create|show|gmod`: the service's fitted models. `create` queues a fit of
//! completed scans (and with `--wait` follows it to the end); `gmod` downloads the model file
//! `gonio klems` and `gonio ttree` read.

use super::inputs::ServiceArgs;
use super::output::Output;
use super::scan::problem_text;
use anyhow::Context;
use clap::{Args, Subcommand};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Debug, Args)]
pub struct ModelsArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(subcommand)]
    command: ModelsCommand,
}

#[derive(Debug, Subcommand)]
enum ModelsCommand {
    /// Lists the models: id, state, sample, scans, symmetry, points, fit time.
    List,
    /// Queues a fit of completed BSDF scans of one sample (operate scope).
    Create {
        /// A completed BSDF scan (repeat for each).
        #[arg(long = "scan-id", required = true)]
        scan_ids: Vec<i64>,
        /// isotropic, quadrilateral, bilateral, bilateral-x or anisotropic; default: what the
        /// data show.
        #[arg(long)]
        symmetry: Option<String>,
        /// Follow the fit until the model is ready (exit 0) or failed (exit 1).
        #[arg(long)]
        wait: bool,
        /// Give up waiting after this many seconds.
        #[arg(long, default_value_t = 3600)]
        timeout_s: u64,
    },
    /// One model: its state, fit report and files.
    Show { id: i64 },
    /// Downloads the fitted model file (.gmod).
    Gmod {
        id: i64,
        #[arg(short, long)]
        output: PathBuf,
    },
}

fn line(m: &Value) -> String {
    let scans: Vec<String> = m["scan_ids"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|s| s.to_string())
        .collect();
    format!(
        "{:>4}  {:<8} {:>6}  {:<12} {:<13} {:>8} {:>8}  {}",
        m["id"],
        m["state"].as_str().unwrap_or(""),
        m["sample_id"],
        scans.join(","),
        m["symmetry"].as_str().unwrap_or("(from data)"),
        m["points"],
        m["fit_ms"],
        m["reason"].as_str().unwrap_or("")
    )
}

const HEADER: &str = "  id  state    sample  scans        symmetry        points   fit ms  reason";

pub fn run(a: ModelsArgs, out: Output) -> anyhow::Result<ExitCode> {
    let client = a.service.client()?;
    let json_out = out.is_json();
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        match a.command {
            ModelsCommand::List => {
                let models = client.get("/v1/models").await?;
                if json_out {
                    println!("{}", serde_json::to_string_pretty(&models)?);
                    return Ok(ExitCode::SUCCESS);
                }
                println!("{HEADER}");
                for m in models.as_array().into_iter().flatten() {
                    println!("{}", line(m));
                }
                Ok(ExitCode::SUCCESS)
            }
            ModelsCommand::Create {
                scan_ids,
                symmetry,
                wait,
                timeout_s,
            } => {
                let body = json!({"scan_ids": scan_ids, "symmetry": symmetry});
                let (status, created) = client
                    .call(reqwest::Method::POST, "/v1/models", Some(&body), &[])
                    .await?;
                if !status.is_success() {
                    eprintln!("gonio: refused ({status}): {}", problem_text(&created));
                    return Ok(ExitCode::from(1));
                }
                let id = created["model"]["id"].as_i64().unwrap_or(-1);
                if !wait {
                    if json_out {
                        println!("{}", serde_json::to_string_pretty(&created)?);
                    } else {
                        println!("model {id}: fit queued (job {})", created["job"]["id"]);
                    }
                    return Ok(ExitCode::SUCCESS);
                }
                let bar = super::progress::spinner(format!("fitting model {id}"));
                let started = Instant::now();
                let view = loop {
                    let v = client.get(&format!("/v1/models/{id}")).await?;
                    if v["model"]["state"] != "fitting" {
                        break v;
                    }
                    if started.elapsed() > Duration::from_secs(timeout_s) {
                        bar.finish_and_clear();
                        eprintln!("gonio: model {id} still fitting after {timeout_s} s");
                        return Ok(ExitCode::from(1));
                    }
                    tokio::time::sleep(Duration::from_millis(200)).await;
                };
                bar.finish_and_clear();
                let m = &view["model"];
                if json_out {
                    println!("{}", serde_json::to_string_pretty(&view)?);
                } else {
                    println!("{HEADER}\n{}", line(m));
                }
                Ok(if m["state"] == "ready" {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::from(1)
                })
            }
            ModelsCommand::Show { id } => {
                let (status, v) = client
                    .call(reqwest::Method::GET, &format!("/v1/models/{id}"), None, &[])
                    .await?;
                if !status.is_success() {
                    eprintln!("gonio: model {id}: {status}: {}", problem_text(&v));
                    return Ok(ExitCode::from(1));
                }
                if json_out {
                    println!("{}", serde_json::to_string_pretty(&v)?);
                    return Ok(ExitCode::SUCCESS);
                }
                println!("{HEADER}\n{}", line(&v["model"]));
                for f in v["files"].as_array().into_iter().flatten() {
                    println!(
                        "  file {:>4}  {:<40} {:>10} bytes  QA {}{}",
                        f["file"]["id"],
                        f["file"]["request_key"].as_str().unwrap_or(""),
                        f["file"]["size_bytes"],
                        if f["file"]["qa_passed"] == true {
                            "passed"
                        } else {
                            "failed"
                        },
                        if f["certified"] == true {
                            ", certified"
                        } else {
                            ""
                        }
                    );
                }
                Ok(ExitCode::SUCCESS)
            }
            ModelsCommand::Gmod { id, output } => {
                let (status, _, bytes) = client
                    .get_bytes(&format!("/v1/models/{id}/model.gmod"))
                    .await?;
                if !status.is_success() {
                    eprintln!(
                        "gonio: model {id}: {status}: {}",
                        String::from_utf8_lossy(&bytes)
                    );
                    return Ok(ExitCode::from(1));
                }
                std::fs::write(&output, &bytes)
                    .with_context(|| format!("{}: cannot write", output.display()))?;
                if !json_out {
                    println!("model {id} -> {} ({} bytes)", output.display(), bytes.len());
                }
                Ok(ExitCode::SUCCESS)
            }
        }
    })
}
