//! `gonio calibrate`: raw detector-current pab-opto files (`#format: theta phi [uA]`, what a
//! serial goniophotometer's export holds) turned into BSDF files with a calibration's numbers.

use super::EXIT_OK;
use super::output::{Output, say};
use anyhow::{Context, bail};
use clap::Args;
use gonio_core::pabopto::{Calibration, ValueFormat, read_pabopto_calibrated, write_pabopto};
use std::path::PathBuf;
use std::process::ExitCode;

/// Turn detector currents into BSDF: BSDF = (I - I_dark) / ((I_beam - I_dark) x Omega x
/// |cos theta_out|), with the unobstructed beam's current I_beam on the detector's axis (the
/// sample slid out), the dark current I_dark (the lamp shuttered) and the detector's solid
/// angle Omega seen from the sample. Each file written is DSF and names its calibration
/// (`#calibration`, `#beam_current_a`, `#dark_current_a`, `#detector_solid_angle_sr`), which a
/// fit carries into the model and its files' provenance.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Raw pab-opto files of detector currents ([A], [mA], [uA], [nA] or [pA]).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// The folder for the calibrated files (same names).
    #[arg(short, long)]
    output: PathBuf,
    /// A calibration scan's record, as `GET /v1/scans/{id}` returns it (or its `calibration`
    /// member alone): the beam, dark current and solid angle it measured, and its name.
    #[arg(long, value_name = "JSON", conflicts_with_all = ["beam_current_a", "detector_solid_angle_sr", "name"])]
    from_scan: Option<PathBuf>,
    /// The unobstructed beam's current on the detector's axis, in amperes.
    #[arg(long, required_unless_present = "from_scan")]
    beam_current_a: Option<f64>,
    /// The dark current (lamp shuttered), in amperes.
    #[arg(long, default_value_t = 0.0)]
    dark_current_a: f64,
    /// The dark readings' standard deviation, in amperes: readings further below zero than
    /// six times this (as BSDF at their exit) are reported as a measurement fault.
    #[arg(long)]
    dark_noise_a: Option<f64>,
    /// The readings' relative noise (a beam's repeated readings' standard deviation over
    /// their mean): the fit's error estimate takes it as the instrument's.
    #[arg(long)]
    noise_relative: Option<f64>,
    /// The beam current's relative standard error (a mean of n beam readings: their standard
    /// deviation over the mean, over root n): one scale error of every reading, which the
    /// fit's error estimate adds to each total and patch.
    #[arg(long)]
    reference_relative_error: Option<f64>,
    /// The detector's solid angle seen from the sample, in steradians.
    #[arg(long, required_unless_present = "from_scan")]
    detector_solid_angle_sr: Option<f64>,
    /// A name for this calibration (a date, a beam-scan id), kept in every file.
    #[arg(long, required_unless_present = "from_scan")]
    name: Option<String>,
}

/// The calibration a calibration scan's stored record holds.
fn from_scan_record(path: &std::path::Path) -> anyhow::Result<Calibration> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let c = if v.get("calibration").is_some_and(|c| c.is_object()) {
        &v["calibration"]
    } else {
        &v
    };
    let num = |k: &str| {
        c[k].as_f64().with_context(|| {
            format!(
                "{}: no {k}: not a completed calibration scan's record",
                path.display()
            )
        })
    };
    if c["calibration_scan_id"].as_i64().is_none() {
        bail!(
            "{}: not a calibration scan's own record (no calibration_scan_id)",
            path.display()
        );
    }
    let name = gonio_workers::worker::calibration_name(c);
    Ok(Calibration {
        name,
        beam_current_a: num("beam_current_a")?,
        dark_current_a: num("dark_current_a")?,
        detector_solid_angle_sr: num("detector_solid_angle_sr")?,
        dark_noise_a: c["dark_noise_a"].as_f64(),
        noise_relative: c["beam_noise_relative"].as_f64(),
        reference_relative_error: c["reference_relative_error"].as_f64(),
    })
}

pub fn run(args: CalibrateArgs, out: Output) -> anyhow::Result<ExitCode> {
    let cal = match &args.from_scan {
        Some(path) => from_scan_record(path)?,
        None => Calibration {
            name: args.name.clone().unwrap_or_default(),
            beam_current_a: args.beam_current_a.unwrap_or(f64::NAN),
            dark_current_a: args.dark_current_a,
            detector_solid_angle_sr: args.detector_solid_angle_sr.unwrap_or(f64::NAN),
            dark_noise_a: args.dark_noise_a,
            noise_relative: args.noise_relative,
            reference_relative_error: args.reference_relative_error,
        },
    };
    if let Err(why) = cal.check() {
        bail!("the calibration cannot be used: {why}");
    }
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("{}: cannot create", args.output.display()))?;
    let mut written = Vec::new();
    for input in &args.inputs {
        let text = std::fs::read_to_string(input)
            .with_context(|| format!("{}: cannot read", input.display()))?;
        let file = read_pabopto_calibrated(&text, input, &cal)?;
        if !file.scan.metadata.iter().any(|(k, _)| k == "calibration") {
            bail!(
                "{}: not detector currents (its #format is already a BSDF or DSF); nothing to calibrate",
                input.display()
            );
        }
        let name = input
            .file_name()
            .with_context(|| format!("{}: not a file", input.display()))?;
        let target = args.output.join(name);
        let mut w = std::io::BufWriter::new(
            std::fs::File::create(&target)
                .with_context(|| format!("{}: cannot create", target.display()))?,
        );
        write_pabopto(
            file.sample_name.as_deref(),
            &file.scan,
            ValueFormat::Dsf,
            &mut w,
        )
        .with_context(|| format!("{}: cannot write", target.display()))?;
        say!(
            out,
            "{} -> {}: {} readings, {} ({:.1}, {:.1}), calibration {:?}",
            input.display(),
            target.display(),
            file.scan.points.len(),
            file.scan.component.radiance_name(),
            file.scan.theta_in_deg,
            file.scan.phi_in_deg,
            cal.name
        );
        written.push(serde_json::json!({
            "input": input,
            "output": target,
            "readings": file.scan.points.len(),
            "component": file.scan.component,
            "incidence_deg": [file.scan.theta_in_deg, file.scan.phi_in_deg],
        }));
    }
    out.document(&serde_json::json!({"calibration": cal.name, "files": written}))?;
    Ok(ExitCode::from(EXIT_OK))
}
