//! `gonio scenes list|create|show`: the scene profiles the service keeps, which a file request
//! names (`gonio files get MODEL --basis ttree --scene ID`) for a tree refined where the
//! scene's light falls. `gonio scene FILE` reads a profile locally instead.

use super::inputs::ServiceArgs;
use super::output::Output;
use super::samples::print_created;
use super::scan::problem_text;
use anyhow::Context;
use clap::{Args, Subcommand};
use serde_json::Value;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct ScenesArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(subcommand)]
    command: ScenesCommand,
}

#[derive(Debug, Subcommand)]
enum ScenesCommand {
    /// Lists the stored scenes: id, name, components, incident directions per side.
    List,
    /// Stores a scene profile (the TOML `gonio scene` reads; operate scope).
    Create {
        profile: PathBuf,
        /// Sent as Idempotency-Key: a retried create never stores twice.
        #[arg(long)]
        idempotency_key: Option<String>,
    },
    /// One stored scene, with its profile.
    Show { id: i64 },
}

fn print_scene(s: &Value) {
    let names: Vec<&str> = s["components"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(Value::as_str)
        .collect();
    println!(
        "{:>4}  {:<36} {:<12} {:>6} {:>6} {:>7}",
        s["id"],
        s["name"].as_str().unwrap_or(""),
        names.join(","),
        s["front_directions"],
        s["back_directions"],
        s["margin_deg"]
    );
}

const HEADER: &str =
    "  id  name                                 components    front   back  margin";

pub fn run(a: ScenesArgs, out: Output) -> anyhow::Result<ExitCode> {
    let client = a.service.client()?;
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        match a.command {
            ScenesCommand::List => {
                let scenes = client.get("/v1/scenes").await?;
                if out.is_json() {
                    println!("{}", serde_json::to_string_pretty(&scenes)?);
                    return Ok(ExitCode::SUCCESS);
                }
                println!("{HEADER}");
                for s in scenes.as_array().into_iter().flatten() {
                    print_scene(s);
                }
                Ok(ExitCode::SUCCESS)
            }
            ScenesCommand::Create {
                profile,
                idempotency_key,
            } => {
                let text = std::fs::read_to_string(&profile)
                    .with_context(|| format!("{}: cannot read", profile.display()))?;
                let headers: Vec<(&str, &str)> = idempotency_key
                    .as_deref()
                    .map(|k| vec![("Idempotency-Key", k)])
                    .unwrap_or_default();
                let (status, scene) = client
                    .post_text("/v1/scenes", "application/toml", text, &headers)
                    .await?;
                if !status.is_success() {
                    eprintln!(
                        "gonio: {}: refused ({status}): {}",
                        profile.display(),
                        problem_text(&scene)
                    );
                    return Ok(ExitCode::from(1));
                }
                print_created(&scene, "scene", out)?;
                Ok(ExitCode::SUCCESS)
            }
            ScenesCommand::Show { id } => {
                let s = client.get(&format!("/v1/scenes/{id}")).await?;
                if out.is_json() {
                    println!("{}", serde_json::to_string_pretty(&s)?);
                    return Ok(ExitCode::SUCCESS);
                }
                println!("{HEADER}");
                print_scene(&s);
                println!(
                    "sha256 {}\n{}",
                    s["sha256"].as_str().unwrap_or(""),
                    s["profile_toml"].as_str().unwrap_or("")
                );
                Ok(ExitCode::SUCCESS)
            }
        }
    })
}
