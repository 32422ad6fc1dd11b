//! `gonio token create`: a bearer token, written straight to the store (the first admin token
//! cannot come from the API). The secret is printed once.

use clap::{Args, Subcommand};
use gonio_service::auth;
use gonio_store::{Store, StoreOptions};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct TokenArgs {
    #[command(subcommand)]
    command: TokenCommand,
}

#[derive(Debug, Subcommand)]
enum TokenCommand {
    /// Creates a token and prints its secret.
    Create {
        #[arg(long)]
        name: String,
        /// read, operate, certify or admin; repeat or separate with commas.
        #[arg(long = "scope", required = true)]
        scopes: Vec<String>,
        #[arg(long, env = "GONIO_CONFIG")]
        config: Option<PathBuf>,
        #[arg(long, env = "GONIO_DATABASE")]
        database: Option<String>,
    },
}

pub fn run(a: TokenArgs) -> anyhow::Result<ExitCode> {
    match a.command {
        TokenCommand::Create {
            name,
            scopes,
            config,
            database,
        } => {
            let scopes = auth::parse_scopes(&scopes)?;
            let settings = super::serve::settings(config.as_ref(), None, database)?;
            let rt = tokio::runtime::Runtime::new()?;
            let secret = rt.block_on(async {
                let store = Store::connect(&settings.database, &StoreOptions::default()).await?;
                let (_, secret) = auth::create_token(&store, &name, &scopes).await?;
                store.close().await;
                Ok::<_, anyhow::Error>(secret)
            })?;
            println!("{secret}");
            Ok(ExitCode::SUCCESS)
        }
    }
}
