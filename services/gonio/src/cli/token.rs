//! `gonio token create|list|revoke`. `create` writes straight to the store (the first admin
//! token cannot come from the API) and prints the secret once; `list` and `revoke` ask the
//! service, with an admin token.

use super::inputs::ServiceArgs;
use super::output::{Output, say};
use clap::{Args, Subcommand};
use gonio_service::auth;
use gonio_store::{Store, StoreOptions, now_ms};
use serde_json::Value;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct TokenArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(subcommand)]
    command: TokenCommand,
}

#[derive(Debug, Subcommand)]
enum TokenCommand {
    /// Creates a token in the store and prints its secret.
    Create {
        #[arg(long)]
        name: String,
        /// read, operate, certify or admin; repeat or separate with commas.
        #[arg(long = "scope", required = true)]
        scopes: Vec<String>,
        /// How long the token lives: seconds, or a number with s, m, h or d (e.g. 30d).
        /// Without it, until it is revoked.
        #[arg(long, value_parser = parse_duration_s)]
        expires_in: Option<u64>,
        #[arg(long, env = "GONIO_CONFIG")]
        config: Option<PathBuf>,
        #[arg(long, env = "GONIO_DATABASE")]
        database: Option<String>,
    },
    /// Lists the service's tokens: name, scopes, created, last used, expiry, state.
    List,
    /// Revokes a token at once; event streams opened with it end.
    Revoke { id: i64 },
}

/// Seconds from `90`, `90s`, `15m`, `12h` or `30d`.
fn parse_duration_s(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let (number, unit) = match t.find(|c: char| !c.is_ascii_digit()) {
        Some(i) => t.split_at(i),
        None => (t, "s"),
    };
    let n: u64 = number
        .parse()
        .map_err(|_| format!("{text:?}: a number of seconds, or with s, m, h or d"))?;
    let per = match unit {
        "s" => 1,
        "m" => 60,
        "h" => 3600,
        "d" => 86_400,
        _ => return Err(format!("{text:?}: the unit is s, m, h or d")),
    };
    match n.checked_mul(per) {
        Some(s) if (1..=gonio_service::api::tokens::MAX_EXPIRES_IN_S).contains(&s) => Ok(s),
        _ => Err(format!("{text:?}: from one second to ten years")),
    }
}

/// A time in ms since the epoch as UTC, or "-".
pub(crate) fn when(v: &Value) -> String {
    match v.as_i64() {
        None => "-".into(),
        // To the minute: the last use is noted to the minute.
        Some(ms) => gonio_store::utc_text(ms)[..16].to_string(),
    }
}

pub fn run(a: TokenArgs, out: Output) -> anyhow::Result<ExitCode> {
    let rt = tokio::runtime::Runtime::new()?;
    match a.command {
        TokenCommand::Create {
            name,
            scopes,
            expires_in,
            config,
            database,
        } => {
            let scopes = auth::parse_scopes(&scopes)?;
            let settings = super::serve::settings(config.as_ref(), None, database)?;
            let expires_ms = expires_in.map(|s| now_ms() + 1000 * s as i64);
            let (id, secret) = rt.block_on(async {
                let store = Store::connect(&settings.database, &StoreOptions::default()).await?;
                let created = auth::create_token(&store, &name, &scopes, expires_ms).await?;
                store.close().await;
                Ok::<_, anyhow::Error>(created)
            })?;
            if out.is_json() {
                out.document(&serde_json::json!({
                    "id": id, "name": name, "scopes": scopes, "expires_ms": expires_ms,
                    "secret": secret,
                }))?;
            } else {
                println!("{secret}");
            }
            Ok(ExitCode::SUCCESS)
        }
        TokenCommand::List => {
            let client = a.service.client()?;
            let tokens = rt.block_on(client.get("/v1/tokens"))?;
            if out.is_json() {
                out.document(&tokens)?;
                return Ok(ExitCode::SUCCESS);
            }
            println!(
                "{:>4}  {:<20} {:<12} {:<22} {:<16}  {:<16}  {:<16}  state",
                "id", "name", "prefix", "scopes", "created", "last used", "expires"
            );
            for t in tokens.as_array().into_iter().flatten() {
                let scopes: Vec<&str> = t["scopes"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(Value::as_str)
                    .collect();
                println!(
                    "{:>4}  {:<20} {:<12} {:<22} {:<16}  {:<16}  {:<16}  {}",
                    t["id"],
                    t["name"].as_str().unwrap_or(""),
                    t["prefix"].as_str().unwrap_or(""),
                    scopes.join(","),
                    when(&t["created_ms"]),
                    when(&t["last_used_ms"]),
                    when(&t["expires_ms"]),
                    t["state"].as_str().unwrap_or("")
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        TokenCommand::Revoke { id } => {
            let client = a.service.client()?;
            rt.block_on(client.ok(reqwest::Method::DELETE, &format!("/v1/tokens/{id}"), None))?;
            say!(out, "token {id} revoked");
            out.document(&serde_json::json!({"id": id, "state": "revoked"}))?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_take_a_unit() {
        assert_eq!(parse_duration_s("90"), Ok(90));
        assert_eq!(parse_duration_s("15m"), Ok(900));
        assert_eq!(parse_duration_s("30d"), Ok(30 * 86_400));
        assert!(parse_duration_s("0s").is_err());
        assert!(parse_duration_s("3w").is_err());
        assert!(parse_duration_s("20000d").is_err());
    }

    #[test]
    fn times_print_as_utc_dates() {
        assert_eq!(when(&Value::from(0)), "1970-01-01 00:00");
        // 2026-12-16 21:45 UTC.
        assert_eq!(when(&Value::from(1_797_457_500_000i64)), "2026-12-16 21:45");
        assert_eq!(when(&Value::Null), "-");
    }
}
