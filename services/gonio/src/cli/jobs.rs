//! `gonio jobs list|retry`: the service's fit and generate jobs, and an operator's retry of a
//! failed one (the same job under the same canonical request, its attempts counted on).

use super::inputs::ServiceArgs;
use super::output::Output;
use clap::{Args, Subcommand};
use serde_json::Value;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct JobsArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(subcommand)]
    command: JobsCommand,
}

#[derive(Debug, Subcommand)]
enum JobsCommand {
    /// Lists jobs, newest first: kind, model, request, state and reason, attempts.
    List {
        /// queued, running, done or failed.
        #[arg(long)]
        state: Option<String>,
    },
    /// Queues a failed job again.
    Retry { id: i64 },
}

pub fn run(a: JobsArgs, out: Output) -> anyhow::Result<ExitCode> {
    let client = a.service.client()?;
    let rt = tokio::runtime::Runtime::new()?;
    match a.command {
        JobsCommand::List { state } => {
            let path = match state {
                Some(s) => format!("/v1/jobs?state={s}"),
                None => "/v1/jobs".into(),
            };
            let jobs = rt.block_on(client.get(&path))?;
            if out.is_json() {
                println!("{}", serde_json::to_string_pretty(&jobs)?);
                return Ok(ExitCode::SUCCESS);
            }
            println!(
                "{:>5}  {:<9} {:>6}  {:<28} {:<8} {:>8}  reason",
                "id", "kind", "model", "request", "state", "attempts"
            );
            for j in jobs.as_array().into_iter().flatten() {
                println!(
                    "{:>5}  {:<9} {:>6}  {:<28} {:<8} {:>4}/{:<3}  {}",
                    j["id"],
                    j["kind"].as_str().unwrap_or(""),
                    j["model_id"],
                    j["request_key"].as_str().unwrap_or(""),
                    j["state"].as_str().unwrap_or(""),
                    j["attempts"],
                    j["max_attempts"],
                    j["reason"].as_str().unwrap_or("")
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        JobsCommand::Retry { id } => {
            let job: Value = rt.block_on(client.ok(
                reqwest::Method::POST,
                &format!("/v1/jobs/{id}/retry"),
                None,
            ))?;
            if out.is_json() {
                println!("{}", serde_json::to_string_pretty(&job)?);
            } else {
                println!(
                    "job {id} ({} {}) queued again after {} attempts",
                    job["kind"].as_str().unwrap_or(""),
                    job["request_key"].as_str().unwrap_or(""),
                    job["attempts"]
                );
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
