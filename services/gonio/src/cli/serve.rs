//! `gonio serve`: the scan service.

use super::output::Output;
use clap::Args;
use gonio_service::config::Settings;
use gonio_service::serve::Service;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// gonio.toml; without it, the embedded defaults (SQLite, a simulated lab).
    #[arg(long, env = "GONIO_CONFIG")]
    pub config: Option<PathBuf>,
    /// Overrides `listen` (use 127.0.0.1:0 for any free port; the address is printed).
    #[arg(long, env = "GONIO_LISTEN")]
    pub listen: Option<String>,
    /// Overrides `database` (sqlite://... or postgres://...).
    #[arg(long, env = "GONIO_DATABASE")]
    pub database: Option<String>,
}

/// Embedded defaults < gonio.toml < GONIO_* variables and flags.
pub fn settings(
    config: Option<&PathBuf>,
    listen: Option<String>,
    database: Option<String>,
) -> anyhow::Result<Settings> {
    let mut s = match config {
        None => Settings::default(),
        Some(p) => {
            let text =
                std::fs::read_to_string(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
            Settings::from_toml(&text, &p.display().to_string())?
        }
    };
    if let Some(l) = listen {
        s.listen = l;
    }
    if let Some(d) = database {
        s.database = d;
    }
    Ok(s)
}

pub fn run(a: ServeArgs, out: Output) -> anyhow::Result<ExitCode> {
    let settings = settings(a.config.as_ref(), a.listen, a.database)?;
    let rt = tokio::runtime::Runtime::new()?;
    rt.block_on(async move {
        let service = Service::start(&settings).await?;
        let addr = service.local_addr()?;
        let url = service.base_url()?;
        if out.is_json() {
            out.event(&serde_json::json!({"event": "listening", "url": url}));
        } else {
            println!("gonio: listening on {url}");
            use std::io::Write as _;
            let _ = std::io::stdout().flush();
        }
        tracing::info!(%addr, settings = ?settings, "serving");
        // Ctrl-C or SIGTERM (systemd's stop): running scans commit their chunk first.
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
        service
            .run(async move {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
                tracing::info!("stopping");
            })
            .await?;
        Ok::<_, anyhow::Error>(())
    })?;
    Ok(ExitCode::SUCCESS)
}
