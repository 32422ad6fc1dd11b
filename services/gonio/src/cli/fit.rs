//! `gonio fit`: measured scans to a fitted model (`.gmod`).

use super::output::{Output, say};
use super::{EXIT_CHECKS_FAILED, EXIT_OK};
use anyhow::{Context, bail};
use clap::Args;
use gonio_core::fit::symmetry::Symmetry;
use gonio_core::fit::{FitError, FitSettings, fit, write_model};
use gonio_core::measure::MeasurementSet;
use gonio_core::pabopto::read_pabopto;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Fit pab-opto scans (one file per incident direction and component, or one measurement-set
/// JSON) into a scattering interpolant.
///
/// A scan that reads less than 90 % of its exit hemisphere is refused (unless --partial).
/// Exit status: 0; 1 when the readings break a physical bound (a total above 1, or
/// transmission and reflection above 1 at one incidence: a measurement fault, most often
/// calibration), the model written all the same.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// pab-opto files, or one measurement-set JSON file.
    #[arg(required = true)]
    scans: Vec<PathBuf>,
    /// The model file to write.
    #[arg(short, long)]
    output: PathBuf,
    /// Use this symmetry instead of the one the data show: isotropic, quadrilateral,
    /// bilateral (y -> -y), bilateral-x, anisotropic.
    #[arg(long, value_parser = parse_symmetry)]
    symmetry: Option<Symmetry>,
    /// Cells per side of each scan's exit raster.
    #[arg(long, default_value_t = 128)]
    grid: usize,
    /// Instrument beam width (FWHM, degrees) to take out of peak widths; read from the files'
    /// `#beam_fwhm_deg` when not given.
    #[arg(long)]
    beam_fwhm_deg: Option<f64>,
    /// Interpolate the residual in an asinh (near-log) scale instead of linearly.
    #[arg(long)]
    asinh: bool,
    /// Fit scans that read less than 90 % of their exit hemisphere (partial on purpose)
    /// instead of refusing them; their coverage is in the report.
    #[arg(long)]
    partial: bool,
    /// Write the fit report (symmetry, held-out error, per-scan totals and coverage) as JSON
    /// here.
    #[arg(long)]
    report: Option<PathBuf>,
}

/// A total, a peak's share or an error in the scan table: five decimals where it is a share
/// of the light, as it should be; in exponent form where the readings' scale is far off (a
/// calibration fault), which fixed decimals would print as thirty digits.
fn table_number(v: f64) -> String {
    if v.is_finite() && v.abs() < 1e4 {
        format!("{v:.5}")
    } else {
        format!("{v:.3e}")
    }
}

fn parse_symmetry(s: &str) -> Result<Symmetry, String> {
    Symmetry::parse(s).ok_or_else(|| {
        format!("{s:?} is none of isotropic, quadrilateral, bilateral, bilateral-x, anisotropic")
    })
}

/// Reads pab-opto files or one measurement-set JSON.
pub fn read_scans(paths: &[PathBuf]) -> anyhow::Result<MeasurementSet> {
    let is_json = |p: &Path| {
        p.extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"))
    };
    if paths.len() == 1 && is_json(&paths[0]) {
        let text = std::fs::read_to_string(&paths[0])
            .with_context(|| format!("{}: cannot read", paths[0].display()))?;
        return serde_json::from_str(&text)
            .with_context(|| format!("{}: not a measurement set", paths[0].display()));
    }
    if paths.iter().any(|p| is_json(p)) {
        bail!("give pab-opto files, or one measurement-set JSON file");
    }
    let mut set = MeasurementSet {
        sample_name: None,
        scans: Vec::new(),
    };
    for p in paths {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
        let f = read_pabopto(&text, p)?;
        set.sample_name = set.sample_name.or(f.sample_name);
        set.scans.push(f.scan);
    }
    Ok(set)
}

pub fn run(args: FitArgs, out: Output) -> anyhow::Result<ExitCode> {
    let t0 = Instant::now();
    let set = read_scans(&args.scans)?;
    let read_s = t0.elapsed().as_secs_f64();
    let settings = FitSettings {
        grid_n: args.grid,
        symmetry: args.symmetry,
        beam_fwhm_deg: args.beam_fwhm_deg,
        asinh: args.asinh,
        partial: args.partial,
        ..FitSettings::default()
    };
    let t1 = Instant::now();
    let bar = super::progress::spinner(format!(
        "fitting {} scans ({} readings)",
        set.scans.len(),
        set.point_count()
    ));
    let fitted = fit(&set, &settings);
    bar.finish_and_clear();
    let (model, reports) = fitted.map_err(|e| match e {
        FitError::Incomplete { .. } => anyhow::anyhow!("{e} (--partial)"),
        e => e.into(),
    })?;
    let fit_s = t1.elapsed().as_secs_f64();
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&args.output)
            .with_context(|| format!("{}: cannot create", args.output.display()))?,
    );
    write_model(&model, &mut f)
        .with_context(|| format!("{}: cannot write", args.output.display()))?;
    say!(
        out,
        "{} scans, {} readings; read {:.3} s, fit {:.3} s -> {}",
        set.scans.len(),
        set.point_count(),
        read_s,
        fit_s,
        args.output.display()
    );
    for r in &reports {
        let s = &r.symmetry;
        say!(
            out,
            "{}: symmetry {:?}{} (detected {:?}; deviation under rotation {}, mirror x {}, mirror y {}, noise {:.1} %){}",
            r.component,
            s.used,
            if s.forced { " (forced)" } else { "" },
            s.detected,
            s.rotation_deviation_pct
                .map_or("-".into(), |d| format!("{d:.1} %")),
            s.mirror_x_deviation_pct
                .map_or("-".into(), |d| format!("{d:.1} %")),
            s.mirror_y_deviation_pct
                .map_or("-".into(), |d| format!("{d:.1} %")),
            s.noise_deviation_pct,
            s.note
                .as_ref()
                .map(|n| format!("; {n}"))
                .unwrap_or_default()
        );
        if let Some(h) = r.holdout {
            say!(
                out,
                "  held-out readings: {} points, median error {:.2} %, 95th percentile {:.2} %",
                h.points,
                h.median_pct,
                h.p95_pct
            );
        }
        say!(
            out,
            "  noise floor {:.3e} 1/sr; {} negative readings kept",
            r.floor_per_sr,
            r.negative_readings
        );
        if let Some(n) = r.noise {
            say!(
                out,
                "  noise model: {:.2} % + {:.2e} 1/sr ({})",
                100.0 * n.relative,
                n.floor_per_sr,
                if n.stated {
                    "stated by the scans"
                } else {
                    "estimated from the readings"
                }
            );
            if n.scale_relative > 0.0 {
                say!(
                    out,
                    "  beam reference: +/- {:.3} % of every reading (stated by the scans)",
                    100.0 * n.scale_relative
                );
            }
        }
        say!(
            out,
            "  {:>7} {:>7} {:>7} {:>10} {:>9} {:>10} {:>9} {:>10} {:>9} {:>8}",
            "theta",
            "phi",
            "points",
            "direct",
            "FWHM deg",
            "model T/R",
            "+/- est",
            "readings",
            "coverage",
            "gap deg"
        );
        for sc in &r.scans {
            say!(
                out,
                "  {:7.2} {:7.2} {:7} {:>10} {:>9} {:>10} {:>9} {:>10} {:>8.1}% {:8.1}",
                sc.theta_in_deg,
                sc.phi_in_deg,
                sc.points,
                sc.peak_fraction.map_or("-".into(), table_number),
                sc.peak_fwhm_deg.map_or("-".into(), |f| format!("{f:.2}")),
                table_number(sc.model_total),
                sc.total_error_estimate.map_or("-".into(), table_number),
                table_number(sc.measured_total),
                100.0 * sc.coverage.share,
                sc.coverage.largest_gap_deg
            );
        }
        if !r.least_certain.is_empty() {
            say!(
                out,
                "  least certain (estimated error of a Klems exit patch's flux, largest first):"
            );
            for u in &r.least_certain {
                say!(
                    out,
                    "    incidence {:.1} deg, {:.1} deg; exit patch at theta {:.1}, phi {:.1}: +/- {:.2e} ({:.1} % of the patch's mean)",
                    u.theta_in_deg,
                    u.phi_in_deg,
                    u.exit_theta_deg,
                    u.exit_phi_deg,
                    u.flux_error,
                    100.0 * u.relative_error
                );
            }
        }
        for f in &r.faults {
            say!(out, "  measurement fault: {f}");
        }
    }
    if let Some(p) = &args.report {
        std::fs::write(p, serde_json::to_string_pretty(&reports)?)
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    out.document(&serde_json::json!({
        "model": args.output,
        "scans": set.scans.len(),
        "readings": set.point_count(),
        "read_s": read_s,
        "fit_s": fit_s,
        "components": reports,
    }))?;
    // The model is written either way; a fault in the readings is the exit status's to tell.
    let faults = reports.iter().any(|r| !r.faults.is_empty());
    Ok(ExitCode::from(if faults {
        EXIT_CHECKS_FAILED
    } else {
        EXIT_OK
    }))
}
