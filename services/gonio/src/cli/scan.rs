//! `gonio scan submit|list|watch|pause|resume|stop|abort`: the service's client, with a live
//! progress bar fed by the scan's event stream.

use super::inputs::ServiceArgs;
use super::output::Output;
use clap::{Args, Subcommand};
use futures::StreamExt;
use gonio_client::Client;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct ScanArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(subcommand)]
    command: ScanCommand,
}

#[derive(Debug, Subcommand)]
enum ScanCommand {
    /// Queues a scan: a plan file (JSON: {"bsdf": {...}}, {"calibration": {...}} or
    /// {"meter_log": {...}}) or a stored plan.
    Submit {
        #[arg(long)]
        instrument: String,
        #[arg(long, conflicts_with = "plan_id")]
        plan: Option<PathBuf>,
        #[arg(long)]
        plan_id: Option<i64>,
        #[arg(long)]
        sample_id: Option<i64>,
        /// A BSDF scan: the calibration scan its readings are normalised with (default: the
        /// instrument's newest completed one of the plan's band).
        #[arg(long)]
        calibration_scan_id: Option<i64>,
        /// Sent as Idempotency-Key: a retried submit never queues twice.
        #[arg(long)]
        idempotency_key: Option<String>,
        /// Watch it after submitting.
        #[arg(long)]
        watch: bool,
    },
    /// Lists scans, newest first.
    List {
        #[arg(long)]
        state: Option<String>,
        #[arg(long, default_value_t = 20)]
        limit: i64,
    },
    /// Follows a scan's events until it ends or pauses. Exit 0 if it completed.
    Watch { id: i64 },
    /// One scan: its state, points, plan and the calibration it was normalised with.
    Show { id: i64 },
    /// Pauses a scan at its next checkpoint (operate scope); resume continues from there.
    Pause { id: i64 },
    /// Resumes a paused scan from its checkpoint (after a device fault: once it is cleared).
    Resume { id: i64 },
    /// Ends a scan at its next checkpoint as stopped; the points so far stay in the store.
    Stop { id: i64 },
    /// Ends a scan at its next checkpoint as aborted.
    Abort { id: i64 },
}

pub fn run(a: ScanArgs, out: Output) -> anyhow::Result<ExitCode> {
    let client = a.service.client()?;
    let json_out = out.is_json();
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        match a.command {
            ScanCommand::Submit {
                instrument,
                plan,
                plan_id,
                sample_id,
                calibration_scan_id,
                idempotency_key,
                watch,
            } => {
                let mut body = json!({ "instrument": instrument });
                if let Some(p) = plan {
                    let text = std::fs::read_to_string(&p)
                        .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
                    let plan: Value = serde_json::from_str(&text)
                        .map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
                    body["plan"] = plan;
                }
                if let Some(id) = plan_id {
                    body["plan_id"] = id.into();
                }
                if let Some(id) = sample_id {
                    body["sample_id"] = id.into();
                }
                if let Some(id) = calibration_scan_id {
                    body["calibration_scan_id"] = id.into();
                }
                let headers: Vec<(&str, &str)> = idempotency_key
                    .as_deref()
                    .map(|k| vec![("Idempotency-Key", k)])
                    .unwrap_or_default();
                let (status, op) = client
                    .call(reqwest::Method::POST, "/v1/scans", Some(&body), &headers)
                    .await?;
                if !status.is_success() {
                    eprintln!("gonio: refused ({status}): {}", problem_text(&op));
                    return Ok(ExitCode::from(1));
                }
                let id = op["scan"]["id"].as_i64().unwrap_or(-1);
                if watch {
                    if !json_out {
                        println!(
                            "scan {id} queued ({} points planned)",
                            op["scan"]["points_total"]
                        );
                    }
                    return watch_scan(&client, id, json_out).await;
                }
                if json_out {
                    println!("{}", serde_json::to_string_pretty(&op)?);
                } else {
                    println!(
                        "scan {id} queued ({} points planned)",
                        op["scan"]["points_total"]
                    );
                }
                Ok(ExitCode::SUCCESS)
            }
            ScanCommand::List { state, limit } => {
                let mut path = format!("/v1/scans?page_size={limit}");
                if let Some(s) = state {
                    path.push_str(&format!("&state={s}"));
                }
                let page = client.get(&path).await?;
                if json_out {
                    println!("{}", serde_json::to_string_pretty(&page)?);
                    return Ok(ExitCode::SUCCESS);
                }
                println!(
                    "{:>6}  {:<10} {:<12} {:>14}  reason",
                    "id", "state", "instrument", "points"
                );
                for s in page["scans"].as_array().into_iter().flatten() {
                    println!(
                        "{:>6}  {:<10} {:<12} {:>6}/{:<7}  {}",
                        s["id"],
                        s["state"].as_str().unwrap_or(""),
                        s["instrument_id"].as_str().unwrap_or(""),
                        s["points_done"],
                        s["points_total"],
                        s["reason"].as_str().unwrap_or("")
                    );
                }
                Ok(ExitCode::SUCCESS)
            }
            ScanCommand::Watch { id } => watch_scan(&client, id, json_out).await,
            ScanCommand::Show { id } => show(&client, id, json_out).await,
            ScanCommand::Pause { id } => control(&client, id, "pause", json_out).await,
            ScanCommand::Resume { id } => control(&client, id, "resume", json_out).await,
            ScanCommand::Stop { id } => control(&client, id, "stop", json_out).await,
            ScanCommand::Abort { id } => control(&client, id, "abort", json_out).await,
        }
    })
}

/// A problem+json body as text: its detail, then each refused field with its pointer.
pub(super) fn problem_text(v: &Value) -> String {
    let mut s = v["detail"].as_str().unwrap_or("").to_string();
    for e in v["errors"].as_array().into_iter().flatten() {
        s.push_str(&format!(
            "\n  {}: {}",
            e["pointer"].as_str().unwrap_or(""),
            e["detail"].as_str().unwrap_or("")
        ));
    }
    s
}

async fn show(client: &Client, id: i64, json_out: bool) -> anyhow::Result<ExitCode> {
    let (status, s) = client
        .call(reqwest::Method::GET, &format!("/v1/scans/{id}"), None, &[])
        .await?;
    if !status.is_success() {
        eprintln!("gonio: scan {id}: {status}: {}", problem_text(&s));
        return Ok(ExitCode::from(1));
    }
    if json_out {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "scan {id}: {} {} on {}, {}/{} points{}",
        s["kind"].as_str().unwrap_or(""),
        s["state"].as_str().unwrap_or(""),
        s["instrument_id"].as_str().unwrap_or(""),
        s["points_done"],
        s["points_total"],
        s["reason"]
            .as_str()
            .map(|r| format!(" ({r})"))
            .unwrap_or_default()
    );
    let c = &s["calibration"];
    if c.is_object() {
        println!(
            "calibration: {} sr ({}), dark current {} A{}",
            c["detector_solid_angle_sr"],
            c["solid_angle_from"].as_str().unwrap_or(""),
            c["dark_current_a"],
            c["calibration_scan_id"]
                .as_i64()
                .map(|n| format!(", calibration scan {n}"))
                .unwrap_or_default()
        );
    }
    print_checks(&s["checks"]);
    Ok(ExitCode::SUCCESS)
}

/// A completed BSDF scan's checks at ingest: one line per incident direction and exit side
/// that falls short or breaks a bound, after a summary.
fn print_checks(checks: &serde_json::Value) {
    let Some(scans) = checks["scans"].as_array() else {
        return;
    };
    println!(
        "checks: {} sides read, {} short of 90 % coverage, {} measurement faults",
        scans.len(),
        checks["incomplete"],
        checks["faults"]
    );
    for c in scans {
        let cov = &c["coverage_isotropic"];
        let short = !c["partial"].as_bool().unwrap_or(false)
            && cov["share"].as_f64().is_some_and(|s| s < 0.9);
        let at = format!(
            "  {} at {} deg, {} deg",
            c["component"].as_str().unwrap_or(""),
            c["theta_in_deg"],
            c["phi_in_deg"]
        );
        if short {
            println!(
                "{at}: covers {:.1} % (largest gap {:.0} deg around theta {:.0}, phi {:.0})",
                100.0 * cov["share"].as_f64().unwrap_or(0.0),
                cov["largest_gap_deg"].as_f64().unwrap_or(0.0),
                cov["gap_theta_deg"].as_f64().unwrap_or(0.0),
                cov["gap_phi_deg"].as_f64().unwrap_or(0.0)
            );
        }
        for f in c["faults"].as_array().into_iter().flatten() {
            println!("{at}: measurement fault {f}");
        }
    }
}

async fn control(client: &Client, id: i64, verb: &str, json_out: bool) -> anyhow::Result<ExitCode> {
    let (status, op) = client
        .call(
            reqwest::Method::POST,
            &format!("/v1/scans/{id}/{verb}"),
            None,
            &[],
        )
        .await?;
    if !status.is_success() {
        eprintln!("gonio: {verb} refused ({status}): {}", problem_text(&op));
        return Ok(ExitCode::from(1));
    }
    if json_out {
        println!("{}", serde_json::to_string_pretty(&op)?);
        return Ok(ExitCode::SUCCESS);
    }
    let s = &op["scan"];
    let pending = if s["control"].is_null() {
        ""
    } else {
        " (at the next checkpoint)"
    };
    println!("scan {id}: {}{pending}", s["state"].as_str().unwrap_or(""));
    Ok(ExitCode::SUCCESS)
}

async fn watch_scan(client: &Client, id: i64, json_out: bool) -> anyhow::Result<ExitCode> {
    let scan = client.get(&format!("/v1/scans/{id}")).await?;
    let bar = ProgressBar::new(scan["points_total"].as_u64().unwrap_or(0));
    bar.set_style(
        ProgressStyle::with_template("{spinner} scan {prefix} [{bar:40}] {pos}/{len} points {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(id.to_string());
    let mut last = 0;
    let mut state = scan["state"].as_str().unwrap_or("").to_string();
    let mut reason = String::new();
    // The stream ends when the scan is final; on a broken connection, reconnect from the last id.
    for _ in 0..100 {
        let mut events = client.events(id, last).await?;
        while let Some(e) = events.next().await {
            let Ok(e) = e else { break };
            if let Some(i) = e.id {
                last = i;
            }
            if let Some(done) = e.data["points_done"].as_u64() {
                bar.set_position(done);
            }
            if let Some(total) = e.data["points_total"].as_u64() {
                bar.set_length(total.max(bar.position()));
            }
            if e.event == "state" {
                state = e.data["state"].as_str().unwrap_or("").to_string();
                reason = e.data["reason"].as_str().unwrap_or("").to_string();
                bar.set_message(state.clone());
                if state == "paused" {
                    break;
                }
            }
        }
        if matches!(
            state.as_str(),
            "completed" | "stopped" | "aborted" | "failed" | "paused"
        ) {
            break;
        }
    }
    bar.finish_and_clear();
    let scan = client.get(&format!("/v1/scans/{id}")).await?;
    if json_out {
        println!("{}", serde_json::to_string_pretty(&scan)?);
    } else {
        println!(
            "scan {id}: {} ({}/{} points){}",
            state,
            scan["points_done"],
            scan["points_total"],
            if reason.is_empty() {
                String::new()
            } else {
                format!(": {reason}")
            }
        );
    }
    Ok(if state == "completed" {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
