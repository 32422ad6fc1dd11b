//! `gonio convert`: between a set of pab-opto files and the JSON dump of a measurement set.

use super::EXIT_OK;
use super::output::Output;
use anyhow::{Context, bail};
use clap::Args;
use gonio_core::measure::MeasurementSet;
use gonio_core::pabopto::{ValueFormat, read_pabopto, write_pabopto};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Convert pab-opto files (one per incident direction) to one JSON measurement set, or a JSON
/// measurement set back to pab-opto files.
///
/// The direction follows from the inputs: `.json` input is written as pab-opto files into the
/// OUTPUT folder; anything else is read as pab-opto and written to OUTPUT as JSON.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// pab-opto files, or one measurement-set JSON file.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// The JSON file, or the folder for the pab-opto files.
    #[arg(short, long)]
    output: PathBuf,
    /// Write pab-opto values as DSF (BSDF x |cos theta_out|) instead of BSDF.
    #[arg(long)]
    dsf: bool,
}

pub fn run(args: ConvertArgs, out: Output) -> anyhow::Result<ExitCode> {
    let is_json = |p: &Path| {
        p.extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"))
    };
    if args.inputs.iter().all(|p| is_json(p)) {
        if args.inputs.len() != 1 {
            bail!("give one measurement-set JSON file to turn into pab-opto files");
        }
        let text = std::fs::read_to_string(&args.inputs[0])
            .with_context(|| format!("{}: cannot read", args.inputs[0].display()))?;
        let set: MeasurementSet = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a measurement set", args.inputs[0].display()))?;
        std::fs::create_dir_all(&args.output)
            .with_context(|| format!("{}: cannot create", args.output.display()))?;
        let mut written = Vec::new();
        let format = if args.dsf {
            ValueFormat::Dsf
        } else {
            ValueFormat::Bsdf
        };
        for (k, scan) in set.scans.iter().enumerate() {
            let name = format!(
                "{:03}_{}_t{}_p{}.txt",
                k,
                scan.component.radiance_name(),
                scan.theta_in_deg,
                scan.phi_in_deg
            );
            let path = args.output.join(name);
            let mut f = std::io::BufWriter::new(
                std::fs::File::create(&path)
                    .with_context(|| format!("{}: cannot create", path.display()))?,
            );
            write_pabopto(set.sample_name.as_deref(), scan, format, &mut f)
                .with_context(|| format!("{}: cannot write", path.display()))?;
            written.push(path);
        }
        eprintln!(
            "wrote {} pab-opto files ({} points) to {}",
            set.scans.len(),
            set.point_count(),
            args.output.display()
        );
        out.document(&serde_json::json!({"scans": set.scans.len(), "points": set.point_count(), "written": written}))?;
        return Ok(ExitCode::from(EXIT_OK));
    }
    if args.inputs.iter().any(|p| is_json(p)) {
        bail!("mixing JSON and pab-opto inputs: convert one way at a time");
    }
    let mut set = MeasurementSet {
        sample_name: None,
        scans: Vec::new(),
    };
    for p in &args.inputs {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
        let file = read_pabopto(&text, p)?;
        if set.sample_name.is_none() {
            set.sample_name = file.sample_name;
        }
        set.scans.push(file.scan);
    }
    let json = serde_json::to_string_pretty(&set)?;
    std::fs::write(&args.output, json)
        .with_context(|| format!("{}: cannot write", args.output.display()))?;
    eprintln!(
        "wrote {} scans ({} points) to {}",
        set.scans.len(),
        set.point_count(),
        args.output.display()
    );
    out.document(&serde_json::json!({"scans": set.scans.len(), "points": set.point_count(), "written": [args.output]}))?;
    Ok(ExitCode::from(EXIT_OK))
}
