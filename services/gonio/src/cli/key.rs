//! `gonio key generate`: the lab's Ed25519 key pair for certificates.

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

pub fn run(a: KeyArgs) -> anyhow::Result<ExitCode> {
    match a.command {
        KeyCommand::Generate { secret, public } => {
            let key = LabKey::generate()?;
            key.write(&secret, &public)?;
            println!(
                "key {}: secret {}, public {}",
                key_id(&key.verifying()),
                secret.display(),
                public.display()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
