//! Subcommands.

mod check;
mod convert;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Every check passed.
pub const EXIT_OK: u8 = 0;
/// The files were read, and at least one check failed.
pub const EXIT_CHECKS_FAILED: u8 = 1;
/// A file could not be read (or written). Usage errors exit with 2, as clap does.
pub const EXIT_UNREADABLE: u8 = 3;

#[derive(Debug, Parser)]
#[command(
    name = "gonio",
    version,
    about = "From goniophotometer scans to certified BSDF files"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    Check(check::CheckArgs),
    Convert(convert::ConvertArgs),
}

pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Check(a) => check::run(a),
        Command::Convert(a) => convert::run(a),
    }
}
