//! The subcommands, one module each.

mod calibrate;
mod check;
mod convert;
#[cfg(feature = "sim")]
mod demo;
mod files;
mod fit;
mod inputs;
mod jobs;
mod key;
mod klems;
mod models;
mod output;
mod peaks;
mod plans;
mod plot;
mod progress;
mod samples;
mod scan;
mod scene;
mod scenes;
mod serve;
mod token;
mod ttree;
mod verify;
mod worker;

use clap::{Parser, Subcommand};
use output::{Output, say};
use std::process::ExitCode;

/// Every check passed.
pub const EXIT_OK: u8 = 0;
/// The inputs were read, and at least one check failed (QA, a gate, a verification).
pub const EXIT_CHECKS_FAILED: u8 = 1;
// 2 is a usage error, as clap reports it.
/// A file could not be read or written, or what it holds is not what the command takes.
pub const EXIT_UNREADABLE: u8 = 3;
/// The network, the service or its database: the service could not be reached or started, it
/// refused the request, or the database failed.
pub const EXIT_SERVICE: u8 = 4;

/// What `gonio --help` says about the exit status.
const EXIT_HELP: &str = "Exit status: 0 passed; 1 read fine but a check failed (or the service \
refused a scan request); 2 usage error; 3 could not read (or write) a file; 4 network, service \
or database error.";

/// The exit status of a command that failed with `e`: a network, service or database fault
/// anywhere in its causes is [`EXIT_SERVICE`]; anything else is a file that could not be read.
pub fn exit_code_of(e: &anyhow::Error) -> u8 {
    use gonio_service::serve::ServeError;
    use gonio_store::StoreError;
    let service = e.chain().any(|cause| {
        cause.is::<gonio_client::ClientError>()
            || cause.is::<reqwest::Error>()
            || matches!(
                cause.downcast_ref::<ServeError>(),
                Some(ServeError::Store(_) | ServeError::Listen { .. })
            )
            || matches!(
                cause.downcast_ref::<StoreError>(),
                Some(StoreError::Database(_) | StoreError::Migrate(_))
            )
    });
    if service {
        EXIT_SERVICE
    } else {
        EXIT_UNREADABLE
    }
}

#[derive(Debug, Parser)]
#[command(
    name = "gonio",
    version,
    about = "From goniophotometer scans to certified BSDF files",
    after_help = EXIT_HELP
)]
pub struct Cli {
    /// Answer with one JSON document on stdout instead of text (logs as JSON lines on stderr).
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    Check(check::CheckArgs),
    Convert(convert::ConvertArgs),
    Calibrate(calibrate::CalibrateArgs),
    Fit(fit::FitArgs),
    Klems(klems::KlemsArgs),
    Ttree(ttree::TtreeArgs),
    /// Through extraction as Radiance's aBSDF does it, per incidence.
    Peaks(peaks::PeaksArgs),
    #[cfg(feature = "sim")]
    Bench(gonio_bench::BenchArgs),
    Plot(plot::PlotArgs),
    Scene(scene::SceneArgs),
    /// Runs the scan service (HTTP API, web console, scheduler, instrument actors).
    Serve(serve::ServeArgs),
    /// Bearer tokens.
    Token(token::TokenArgs),
    /// Client of the scan service.
    Scan(scan::ScanArgs),
    /// A standalone fit/generate worker on the service's database.
    Worker(worker::WorkerArgs),
    /// The service's fit and generate jobs; retry a failed one.
    Jobs(jobs::JobsArgs),
    /// The service's sample records.
    Samples(samples::SamplesArgs),
    /// The service's scan plans, and the dry run.
    Plans(plans::PlansArgs),
    /// The service's scene profiles, which file requests name (`files get --scene`).
    Scenes(scenes::ScenesArgs),
    /// The service's fitted models: list, fit scans (and wait), show, download the .gmod.
    Models(models::ModelsArgs),
    /// BSDF files of the service's models: download (checked), certify.
    Files(files::FilesArgs),
    /// The lab's signing key.
    Key(key::KeyArgs),
    /// Checks a BSDF file against its certificate, offline.
    Verify(verify::VerifyArgs),
    /// Scan, fit, generate, certify and verify on the simulated lab, with no configuration.
    #[cfg(feature = "sim")]
    Demo(demo::DemoArgs),
}

/// The per-component totals and the defects of a QA report, as `klems` and `ttree` print them.
fn print_qa(out: Output, qa: &gonio_core::qa::QaReport) {
    for c in &qa.components {
        if let (Some(max), Some(min)) = (c.max_total, c.min_total) {
            say!(
                out,
                "  {}: totals {:.4} .. {:.4}",
                c.component,
                min.value,
                max.value
            );
        }
    }
    for d in &qa.defects {
        say!(out, "  defect: {d}");
    }
}

pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    let out = Output::new(cli.json);
    match cli.command {
        Command::Check(a) => check::run(a, out),
        Command::Convert(a) => convert::run(a, out),
        Command::Calibrate(a) => calibrate::run(a, out),
        Command::Fit(a) => fit::run(a, out),
        Command::Klems(a) => klems::run(a, out),
        Command::Ttree(a) => ttree::run(a, out),
        Command::Peaks(a) => peaks::run(a, out),
        #[cfg(feature = "sim")]
        Command::Bench(a) => gonio_bench::run(a, out.is_json()),
        Command::Plot(a) => plot::run(a, out),
        Command::Scene(a) => scene::run(a, out),
        Command::Serve(a) => serve::run(a, out),
        Command::Token(a) => token::run(a, out),
        Command::Scan(a) => scan::run(a, out),
        Command::Worker(a) => worker::run(a, out),
        Command::Jobs(a) => jobs::run(a, out),
        Command::Samples(a) => samples::run(a, out),
        Command::Plans(a) => plans::run(a, out),
        Command::Scenes(a) => scenes::run(a, out),
        Command::Models(a) => models::run(a, out),
        Command::Files(a) => files::run(a, out),
        Command::Key(a) => key::run(a, out),
        Command::Verify(a) => verify::run(a, out),
        #[cfg(feature = "sim")]
        Command::Demo(a) => demo::run(a, out),
    }
}
