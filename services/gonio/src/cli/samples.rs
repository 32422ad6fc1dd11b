//! `gonio samples list|create`: the sample records the service keeps (what the files' Material
//! fields are made from).

use super::inputs::ServiceArgs;
use super::output::Output;
use super::scan::problem_text;
use clap::{Args, Subcommand};
use serde_json::{Value, json};
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct SamplesArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(subcommand)]
    command: SamplesCommand,
}

#[derive(Debug, Subcommand)]
// Parsed once per run: the size of a variant does not matter.
#[allow(clippy::large_enum_variant)]
enum SamplesCommand {
    /// Lists the samples: id, name, maker, product, thickness, openness, device type.
    List,
    /// Records a sample (operate scope).
    Create {
        #[arg(long)]
        name: String,
        #[arg(long)]
        manufacturer: String,
        #[arg(long)]
        product: String,
        #[arg(long)]
        thickness_mm: f64,
        /// Openness factor, 0 to 1.
        #[arg(long)]
        openness: f64,
        /// WINDOW's device type, e.g. "Woven shade".
        #[arg(long)]
        device_type: String,
        /// For WINDOW files: thermal conductivity in W/(m K).
        #[arg(long)]
        conductivity: Option<f64>,
        /// For WINDOW files: emissivity of WINDOW's front (exterior) side.
        #[arg(long)]
        emissivity_front: Option<f64>,
        /// For WINDOW files: emissivity of WINDOW's back (interior) side.
        #[arg(long)]
        emissivity_back: Option<f64>,
        /// For WINDOW files: infrared transmittance.
        #[arg(long)]
        tir: Option<f64>,
        /// For WINDOW files: the open fraction air passes (the openness otherwise).
        #[arg(long)]
        permeability: Option<f64>,
        /// The sample is the same on both sides: a WINDOW file may take the back reflection
        /// as the front's when only one side is measured (and says so).
        #[arg(long)]
        same_both_sides: bool,
        /// Sent as Idempotency-Key: a retried create never records twice.
        #[arg(long)]
        idempotency_key: Option<String>,
    },
}

pub fn run(a: SamplesArgs, out: Output) -> anyhow::Result<ExitCode> {
    let client = a.service.client()?;
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        match a.command {
            SamplesCommand::List => {
                let samples = client.get("/v1/samples").await?;
                if out.is_json() {
                    println!("{}", serde_json::to_string_pretty(&samples)?);
                    return Ok(ExitCode::SUCCESS);
                }
                println!(
                    "{:>4}  {:<28} {:<20} {:<16} {:>7} {:>8}  device type",
                    "id", "name", "manufacturer", "product", "mm", "openness"
                );
                for s in samples.as_array().into_iter().flatten() {
                    println!(
                        "{:>4}  {:<28} {:<20} {:<16} {:>7} {:>8}  {}",
                        s["id"],
                        s["name"].as_str().unwrap_or(""),
                        s["manufacturer"].as_str().unwrap_or(""),
                        s["product"].as_str().unwrap_or(""),
                        s["thickness_mm"],
                        s["openness"],
                        s["device_type"].as_str().unwrap_or("")
                    );
                }
                Ok(ExitCode::SUCCESS)
            }
            SamplesCommand::Create {
                name,
                manufacturer,
                product,
                thickness_mm,
                openness,
                device_type,
                conductivity,
                emissivity_front,
                emissivity_back,
                tir,
                permeability,
                same_both_sides,
                idempotency_key,
            } => {
                let body = json!({"name": name, "manufacturer": manufacturer, "product": product,
                    "thickness_mm": thickness_mm, "openness": openness, "device_type": device_type,
                    "conductivity_w_per_mk": conductivity, "emissivity_front": emissivity_front,
                    "emissivity_back": emissivity_back, "tir": tir,
                    "permeability_factor": permeability, "same_both_sides": same_both_sides});
                let headers: Vec<(&str, &str)> = idempotency_key
                    .as_deref()
                    .map(|k| vec![("Idempotency-Key", k)])
                    .unwrap_or_default();
                let (status, sample) = client
                    .call(reqwest::Method::POST, "/v1/samples", Some(&body), &headers)
                    .await?;
                if !status.is_success() {
                    eprintln!("gonio: refused ({status}): {}", problem_text(&sample));
                    return Ok(ExitCode::from(1));
                }
                print_created(&sample, "sample", out)?;
                Ok(ExitCode::SUCCESS)
            }
        }
    })
}

/// `<what> N created`, or the record as JSON.
pub(super) fn print_created(record: &Value, what: &str, out: Output) -> anyhow::Result<()> {
    if out.is_json() {
        println!("{}", serde_json::to_string_pretty(record)?);
    } else {
        println!("{what} {} created", record["id"]);
    }
    Ok(())
}
