//! `gonio`: the command-line entry to gonio.

use gonio::cli;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    let json = args.json;
    let filter =
        tracing_subscriber::EnvFilter::try_from_env("GONIO_LOG").unwrap_or_else(|_| "warn".into());
    let logs = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    // Under --json the logs are JSON lines too, for whatever collects them.
    if json {
        logs.json().init();
    } else {
        logs.init();
    }
    match cli::run(args) {
        Ok(code) => code,
        Err(e) => {
            let code = cli::exit_code_of(&e);
            if json {
                let error = serde_json::json!({"error": format!("{e:#}"), "exit_status": code});
                eprintln!("{error}");
            } else {
                eprintln!("gonio: {e:#}");
            }
            ExitCode::from(code)
        }
    }
}
