//! `gonio plans list|create|dry-run`: scan plans as the service stores them, and the dry run
//! (point count, time estimate, what the instrument cannot reach, limits) before any scan.

use super::inputs::ServiceArgs;
use super::output::Output;
use super::samples::print_created;
use super::scan::problem_text;
use super::{EXIT_CHECKS_FAILED, EXIT_OK};
use anyhow::Context;
use clap::{Args, Subcommand};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct PlansArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(subcommand)]
    command: PlansCommand,
}

#[derive(Debug, Subcommand)]
enum PlansCommand {
    /// Lists the stored plans: id, name, points.
    List,
    /// Stores a plan (operate scope) after the same checks as the dry run.
    Create {
        #[arg(long)]
        name: String,
        /// The plan (JSON: {"bsdf": {...}} or {"meter_log": {...}}).
        #[arg(long)]
        plan: PathBuf,
        /// Check the limits and timing against this instrument.
        #[arg(long)]
        instrument: Option<String>,
    },
    /// What a plan would take on an instrument: points, time, unreachable points, violations.
    /// Exit 1 when the instrument cannot run it.
    DryRun {
        #[arg(long)]
        plan: PathBuf,
        #[arg(long)]
        instrument: Option<String>,
    },
}

fn read_plan(path: &Path) -> anyhow::Result<Value> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))
}

/// Seconds as h:mm:ss.
fn hms(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, (s % 3600) / 60, s % 60)
}

pub fn run(a: PlansArgs, out: Output) -> anyhow::Result<ExitCode> {
    let client = a.service.client()?;
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        match a.command {
            PlansCommand::List => {
                let plans = client.get("/v1/plans").await?;
                if out.is_json() {
                    println!("{}", serde_json::to_string_pretty(&plans)?);
                    return Ok(ExitCode::SUCCESS);
                }
                println!("{:>4}  {:<32} {:>9}  kind", "id", "name", "points");
                for p in plans.as_array().into_iter().flatten() {
                    let kind = p["body"]
                        .as_object()
                        .and_then(|o| o.keys().next().cloned())
                        .unwrap_or_default();
                    println!(
                        "{:>4}  {:<32} {:>9}  {kind}",
                        p["id"],
                        p["name"].as_str().unwrap_or(""),
                        p["point_count"]
                    );
                }
                Ok(ExitCode::SUCCESS)
            }
            PlansCommand::Create {
                name,
                plan,
                instrument,
            } => {
                let body = json!({"name": name, "plan": read_plan(&plan)?, "instrument": instrument});
                let (status, record) = client
                    .call(reqwest::Method::POST, "/v1/plans", Some(&body), &[])
                    .await?;
                if !status.is_success() {
                    eprintln!("gonio: refused ({status}): {}", problem_text(&record));
                    return Ok(ExitCode::from(EXIT_CHECKS_FAILED));
                }
                print_created(&record, "plan", out)?;
                Ok(ExitCode::SUCCESS)
            }
            PlansCommand::DryRun {
                plan,
                instrument,
            } => {
                let name = plan.display().to_string();
                let body = json!({"name": name, "plan": read_plan(&plan)?, "instrument": instrument});
                let (status, dry) = client
                    .call(reqwest::Method::POST, "/v1/plans/dry-run", Some(&body), &[])
                    .await?;
                if !status.is_success() {
                    eprintln!("gonio: refused ({status}): {}", problem_text(&dry));
                    return Ok(ExitCode::from(EXIT_CHECKS_FAILED));
                }
                let violations = dry["violations"].as_array().cloned().unwrap_or_default();
                if out.is_json() {
                    println!("{}", serde_json::to_string_pretty(&dry)?);
                } else {
                    println!(
                        "{}: {} points ({} out of reach or grazing, skipped), up to {} more refining peaks{}; about {} on {}, {} at most",
                        dry["kind"].as_str().unwrap_or(""),
                        dry["point_count"],
                        dry["unreachable_points"],
                        dry["refinement_points_max"],
                        match dry["adaptive_points_max"].as_u64() {
                            Some(n) if n > 0 => format!(" and {n} adaptive"),
                            _ => String::new(),
                        },
                        hms(dry["estimate_s"].as_f64().unwrap_or(0.0)),
                        body["instrument"].as_str().unwrap_or("the default timing"),
                        hms(dry["estimate_max_s"].as_f64().unwrap_or(0.0))
                    );
                    for v in &violations {
                        println!(
                            "  cannot run: {}: {}",
                            v["pointer"].as_str().unwrap_or(""),
                            v["detail"].as_str().unwrap_or("")
                        );
                    }
                }
                Ok(ExitCode::from(if violations.is_empty() {
                    EXIT_OK
                } else {
                    EXIT_CHECKS_FAILED
                }))
            }
        }
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn estimates_read_as_hours_minutes_seconds() {
        assert_eq!(super::hms(33_840.4), "9:24:00");
        assert_eq!(super::hms(59.6), "0:01:00");
    }
}
