//! `gonio check`: the QA report of BSDF XML files.

use super::output::Output;
use super::{EXIT_CHECKS_FAILED, EXIT_OK, EXIT_UNREADABLE};
use anyhow::Context;
use clap::Args;
use gonio_core::qa::{AtIncidence, QaReport, QaSettings, check_document};
use gonio_core::xml::read_bsdf_xml;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Check WINDOW BSDF XML files (Klems or tensor tree): hemispherical totals, energy,
/// reciprocity, negative and non-finite values.
///
/// Exit status: 0 all checks passed; 1 every file was read and a check failed; 3 a file could
/// not be read.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// BSDF XML files.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Allowed excess of T + R over 1.
    #[arg(long, default_value_t = 1e-9)]
    energy_tolerance: f64,
    /// Fail files whose mean reciprocity deviation exceeds this percentage.
    #[arg(long)]
    max_reciprocity_pct: Option<f64>,
}

#[derive(Serialize)]
struct FileResult<'a> {
    file: &'a Path,
    #[serde(skip_serializing_if = "Option::is_none")]
    report: Option<QaReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

/// Under `--json`, the full reports (with the total of every incident direction).
pub fn run(args: CheckArgs, out: Output) -> anyhow::Result<ExitCode> {
    let settings = QaSettings {
        energy_tolerance: args.energy_tolerance,
        max_reciprocity_avg_pct: args.max_reciprocity_pct,
        ..QaSettings::default()
    };
    let mut results = Vec::new();
    for f in &args.files {
        let outcome = std::fs::read_to_string(f)
            .with_context(|| format!("{}: cannot read", f.display()))
            .and_then(|text| read_bsdf_xml(&text).with_context(|| format!("{}", f.display())));
        results.push(match outcome {
            Ok(doc) => FileResult {
                file: f,
                report: Some(check_document(&doc, &settings)),
                error: None,
            },
            Err(e) => FileResult {
                file: f,
                report: None,
                error: Some(format!("{e:#}")),
            },
        });
    }
    if out.is_json() {
        out.document(&results)?;
    } else {
        let mut text = String::new();
        for r in &results {
            match (&r.report, &r.error) {
                (Some(rep), _) => render(&mut text, r.file, rep),
                (None, Some(e)) => {
                    let _ = writeln!(text, "{}: could not read: {e}\n", r.file.display());
                }
                _ => {}
            }
        }
        print!("{text}");
    }
    let code = if results.iter().any(|r| r.error.is_some()) {
        EXIT_UNREADABLE
    } else if results
        .iter()
        .any(|r| r.report.as_ref().is_some_and(|rep| !rep.passed))
    {
        EXIT_CHECKS_FAILED
    } else {
        EXIT_OK
    };
    Ok(ExitCode::from(code))
}

fn pct(v: f64) -> String {
    format!("{:.2} %", 100.0 * v)
}

fn at(a: &AtIncidence) -> String {
    match a.patch {
        Some(p) => format!("({:5.1}, {:5.1}) #{p}", a.theta_deg, a.phi_deg),
        None => format!("({:5.1}, {:5.1})", a.theta_deg, a.phi_deg),
    }
}

/// The human-readable table.
fn render(out: &mut String, file: &Path, rep: &QaReport) {
    let _ = writeln!(
        out,
        "{}: {} \"{}\"{}",
        file.display(),
        rep.kind,
        rep.name,
        rep.manufacturer
            .as_ref()
            .map(|m| format!(" by {m}"))
            .unwrap_or_default()
    );
    let _ = writeln!(
        out,
        "  {:<8} {:<21} {:>9} {:<22} {:>9} {:>7} {:>5} {:>7} {:>8}  reciprocity min/avg/max %",
        "band",
        "component",
        "max total",
        "at (theta, phi)",
        "min total",
        "values",
        "neg.",
        "non-fin",
        "resol."
    );
    for c in &rep.components {
        let recip = c.reciprocity.as_ref().map_or("-".to_string(), |r| {
            format!(
                "{:.1} / {:.1} / {:.1} ({} pairs)",
                r.min_pct, r.avg_pct, r.max_pct, r.pairs
            )
        });
        let _ = writeln!(
            out,
            "  {:<8} {:<21} {:>9} {:<22} {:>9} {:>7} {:>5} {:>7} {:>7.2}°  {recip}",
            c.band,
            c.component.to_string(),
            c.max_total.map_or("-".into(), |t| pct(t.value)),
            c.max_total.as_ref().map_or(String::new(), at),
            c.min_total.map_or("-".into(), |t| pct(t.value)),
            c.values,
            c.negative_values,
            c.non_finite_values,
            c.resolution_deg,
        );
    }
    for e in &rep.energy {
        let what = match (e.has_reflection, e.has_transmission) {
            (true, true) if e.transmission_by_reciprocity => "T + R (T by reciprocity)",
            (true, true) => "T + R",
            (true, false) => "R only",
            _ => "T only",
        };
        let verdict = if e.violations == 0 {
            "ok".to_string()
        } else {
            format!("EXCEEDS 1 at {} directions", e.violations)
        };
        let _ = writeln!(
            out,
            "  energy   {:<8} {:?}-side incidence: max {what} = {} at {}: {verdict}",
            e.band,
            e.incident_side,
            e.worst.map_or("-".into(), |w| pct(w.value)),
            e.worst.as_ref().map_or(String::new(), at),
        );
    }
    for d in &rep.defects {
        let _ = writeln!(out, "  defect   {d}");
    }
    let _ = writeln!(out, "  {}\n", if rep.passed { "PASSED" } else { "FAILED" });
}
