//! `gonio key generate`: the lab's Ed25519 key pair for certificates.

use super::output::{Output, say};
use clap::{Args, Subcommand};
use gonio_workers::certify::{LabKey, key_id};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Args)]
pub struct KeyArgs {
    #[command(subcommand)]
    command: KeyCommand,
}

#[derive(Debug, Subcommand)]
enum KeyCommand {
    /// Writes a new key pair: the secret (mode 0600, never overwritten) for the service's
    /// `signing_key`, the public key for `gonio verify`.
    Generate {
        #[arg(long, default_value = "gonio-lab.key")]
        secret: PathBuf,
        #[arg(long, default_value = "gonio-lab.pub")]
        public: PathBuf,
    },
}

pub fn run(a: KeyArgs, out: Output) -> anyhow::Result<ExitCode> {
    match a.command {
        KeyCommand::Generate { secret, public } => {
            let key = LabKey::generate()?;
            key.write(&secret, &public)?;
            let id = key_id(&key.verifying());
            say!(
                out,
                "key {id}: secret {}, public {}",
                secret.display(),
                public.display()
            );
            out.document(&serde_json::json!({"key_id": id, "secret": secret, "public": public}))?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
