//! `gonio files get|certify|certificate|certificates`: a BSDF file of a model from the service (requested, waited for
//! while its generate job runs, a failed job reported with how to retry it, downloaded with its ETag and Content-Digest checked against the
//! bytes), and the reviewer's certificate of one.

use super::inputs::ServiceArgs;
use super::output::Output;
use super::scan::problem_text;
use super::{EXIT_CHECKS_FAILED, EXIT_OK};
use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use gonio_client::Client;
use serde_json::Value;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Debug, Args)]
pub struct FilesArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(subcommand)]
    command: FilesCommand,
}

#[derive(Debug, Subcommand)]
enum FilesCommand {
    /// Requests a model's BSDF file, waits for it to be generated, and downloads it.
    Get {
        /// The model's id.
        model: i64,
        /// klems-full, klems-half, klems-quarter or ttree.
        #[arg(long, default_value = "klems-full")]
        basis: String,
        /// Tree resolution (ttree only).
        #[arg(long)]
        k: Option<u8>,
        /// Percentile culling as rttree_reduce -t (ttree only).
        #[arg(long)]
        cull: Option<f64>,
        /// radiance (the default) or window: Visible and Solar, all four components, the
        /// Material fields WINDOW reads (klems-full only).
        #[arg(long)]
        profile: Option<String>,
        /// A stored scene's id (`gonio scenes create`): a tree refined where its light falls,
        /// and a file of its components only.
        #[arg(long)]
        scene: Option<i64>,
        #[arg(short, long)]
        output: PathBuf,
        /// Give up waiting after this many seconds.
        #[arg(long, default_value_t = 3600)]
        timeout_s: u64,
    },
    /// Signs a generated file's certificate (certify scope) and writes it.
    Certify {
        /// The file's id (`gonio files get` prints it).
        file: i64,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Downloads the certificate a file was given.
    Certificate {
        file: i64,
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Lists the certified files: file, SHA-256, key, who signed, when.
    Certificates,
}

/// The file's bytes are what its headers say: the ETag is the quoted SHA-256, the
/// Content-Digest the same hash in base64.
fn check_digests(headers: &reqwest::header::HeaderMap, bytes: &[u8]) -> anyhow::Result<String> {
    let sha = gonio_store::sha256_hex(bytes);
    let header = |name: &str| {
        headers
            .get(name)
            .and_then(|v| v.to_str().ok())
            .map(str::to_string)
            .with_context(|| format!("the answer has no {name} header"))
    };
    let etag = header("etag")?;
    if etag != format!("\"{sha}\"") {
        bail!("the ETag {etag} is not the SHA-256 of the bytes received ({sha})");
    }
    let digest = header("content-digest")?;
    let want = gonio_service::api::models::content_digest(&sha);
    if digest != want {
        bail!("the Content-Digest {digest} is not that of the bytes received ({want})");
    }
    Ok(sha)
}

async fn get_file(
    client: &Client,
    path: &str,
    timeout: Duration,
) -> anyhow::Result<Result<(reqwest::header::HeaderMap, Vec<u8>), String>> {
    let start = std::time::Instant::now();
    let bar = super::progress::spinner("requesting the file");
    loop {
        let (status, headers, bytes) = client.get_bytes(path).await?;
        match status.as_u16() {
            200 => {
                bar.finish_and_clear();
                return Ok(Ok((headers, bytes)));
            }
            202 => {
                let accepted: Value = serde_json::from_slice(&bytes).unwrap_or_default();
                let job = &accepted["job"];
                bar.set_message(format!(
                    "generate job {} {} (attempt {})",
                    job["id"],
                    job["state"].as_str().unwrap_or(""),
                    job["attempts"]
                ));
            }
            _ => {
                bar.finish_and_clear();
                let body: Value = serde_json::from_slice(&bytes)
                    .unwrap_or_else(|_| Value::String(String::from_utf8_lossy(&bytes).into()));
                // A failed generate job is a 422 problem of type job-failed naming the job.
                let hint = if body["type"]
                    .as_str()
                    .is_some_and(|t| t.ends_with("/job-failed"))
                {
                    " (once the cause is dealt with: gonio jobs list --state failed, gonio jobs retry ID)"
                } else {
                    ""
                };
                return Ok(Err(format!(
                    "refused ({status}): {}{hint}",
                    problem_text(&body)
                )));
            }
        }
        if start.elapsed() > timeout {
            bar.finish_and_clear();
            return Ok(Err(format!(
                "still not generated after {} s",
                timeout.as_secs()
            )));
        }
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
}

pub fn run(a: FilesArgs, out: Output) -> anyhow::Result<ExitCode> {
    let client = a.service.client()?;
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        match a.command {
            FilesCommand::Get {
                model,
                basis,
                k,
                cull,
                profile,
                scene,
                output,
                timeout_s,
            } => {
                let mut path = format!("/v1/models/{model}/bsdf?basis={basis}");
                if let Some(k) = k {
                    path.push_str(&format!("&k={k}"));
                }
                if let Some(c) = cull {
                    path.push_str(&format!("&cull={c}"));
                }
                if let Some(p) = &profile {
                    path.push_str(&format!("&profile={p}"));
                }
                if let Some(sc) = scene {
                    path.push_str(&format!("&scene={sc}"));
                }
                let (headers, bytes) =
                    match get_file(&client, &path, Duration::from_secs(timeout_s)).await? {
                        Ok(x) => x,
                        Err(why) => {
                            eprintln!("gonio: {why}");
                            return Ok(ExitCode::from(EXIT_CHECKS_FAILED));
                        }
                    };
                let sha = check_digests(&headers, &bytes)?;
                std::fs::write(&output, &bytes)
                    .with_context(|| format!("{}: cannot write", output.display()))?;
                let id = headers
                    .get("gonio-file-id")
                    .and_then(|v| v.to_str().ok())
                    .unwrap_or("?");
                let qa = headers
                    .get("gonio-qa")
                    .and_then(|v| v.to_str().ok())
                    .unwrap_or("?");
                if out.is_json() {
                    let out = serde_json::json!({"file_id": id.parse::<i64>().ok(),
                        "path": output, "bytes": bytes.len(), "sha256": sha, "qa": qa});
                    println!("{}", serde_json::to_string_pretty(&out)?);
                } else {
                    println!(
                        "file {id} -> {} ({} bytes, SHA-256 {sha}, checked against its ETag and Content-Digest); QA {qa}",
                        output.display(),
                        bytes.len()
                    );
                }
                Ok(ExitCode::from(if qa == "passed" {
                    EXIT_OK
                } else {
                    EXIT_CHECKS_FAILED
                }))
            }
            FilesCommand::Certify { file, output } => {
                let (status, cert) = client
                    .call(
                        reqwest::Method::POST,
                        &format!("/v1/files/{file}/certificate"),
                        None,
                        &[],
                    )
                    .await?;
                if !status.is_success() {
                    eprintln!("gonio: refused ({status}): {}", problem_text(&cert));
                    return Ok(ExitCode::from(EXIT_CHECKS_FAILED));
                }
                std::fs::write(&output, serde_json::to_string_pretty(&cert)?)
                    .with_context(|| format!("{}: cannot write", output.display()))?;
                if out.is_json() {
                    println!("{}", serde_json::to_string_pretty(&cert)?);
                } else {
                    println!(
                        "file {file} certified -> {} (check it offline: gonio verify FILE.xml {} --public-key LAB.pub)",
                        output.display(),
                        output.display()
                    );
                }
                Ok(ExitCode::SUCCESS)
            }
            FilesCommand::Certificate { file, output } => {
                let cert = client
                    .get(&format!("/v1/files/{file}/certificate"))
                    .await?;
                std::fs::write(&output, serde_json::to_string_pretty(&cert)?)
                    .with_context(|| format!("{}: cannot write", output.display()))?;
                if out.is_json() {
                    println!("{}", serde_json::to_string_pretty(&cert)?);
                } else {
                    println!("file {file}'s certificate -> {}", output.display());
                }
                Ok(ExitCode::SUCCESS)
            }
            FilesCommand::Certificates => {
                let list = client.get("/v1/certificates").await?;
                if out.is_json() {
                    println!("{}", serde_json::to_string_pretty(&list)?);
                    return Ok(ExitCode::SUCCESS);
                }
                let rows = list.as_array().cloned().unwrap_or_default();
                if rows.is_empty() {
                    println!("no certified files");
                }
                for c in rows {
                    println!(
                        "file {:>5}  {}  key {}  by {}  at {}",
                        c["file_id"],
                        c["file_sha256"].as_str().unwrap_or("?"),
                        c["key_id"].as_str().unwrap_or("?"),
                        c["certified_by"].as_str().unwrap_or("?"),
                        super::token::when(&c["created_ms"]),
                    );
                }
                Ok(ExitCode::SUCCESS)
            }
        }
    })
}
