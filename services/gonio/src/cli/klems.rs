//! `gonio klems`: a Klems BSDF file from a fitted model.

use super::inputs::{MaterialArgs, load_model};
use super::output::{Output, say};
use super::{EXIT_CHECKS_FAILED, EXIT_OK, print_qa};
use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use gonio_core::klems::{KlemsBasis, KlemsSettings};
use gonio_core::qa::{QaSettings, check_document};
use gonio_core::xml::write_bsdf_xml;
use gonio_workers::bsdf::{GenerateError, Profile, klems_document, klems_tables, same_both_sides};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum BasisChoice {
    Full,
    Half,
    Quarter,
}

impl BasisChoice {
    pub fn basis(self) -> KlemsBasis {
        match self {
            BasisChoice::Full => KlemsBasis::full(),
            BasisChoice::Half => KlemsBasis::half(),
            BasisChoice::Quarter => KlemsBasis::quarter(),
        }
    }
}

/// Who the file is for.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ProfileChoice {
    /// Radiance: the Visible band, the components measured.
    Radiance,
    /// WINDOW (and the IGSDB/CGDB): Visible and Solar, all four components, Klems Full, the
    /// Material fields its thermal calculation reads.
    Window,
}

/// Tabulate a fitted model on a Klems basis and write WINDOW BSDF XML, with its QA report.
#[derive(Debug, Args)]
pub struct KlemsArgs {
    /// The model (`gonio fit -o model.gmod`).
    model: PathBuf,
    #[arg(short, long)]
    output: PathBuf,
    #[arg(long, value_enum, default_value = "full")]
    basis: BasisChoice,
    /// Largest flux change per exit patch between quadrature levels that counts as converged.
    #[arg(long, default_value_t = KlemsSettings::default().flux_tolerance)]
    tolerance: f64,
    #[arg(long, value_enum, default_value = "radiance")]
    profile: ProfileChoice,
    /// The sample is the same on both sides (its mirror image through its mid-plane): a side's
    /// reflection that was not measured is taken equal to the other's. Said in the file.
    #[arg(long)]
    same_both_sides: bool,
    #[command(flatten)]
    material: MaterialArgs,
    /// Write the Klems statistics and QA report as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
}

pub fn run(args: KlemsArgs, out: Output) -> anyhow::Result<ExitCode> {
    let t0 = Instant::now();
    let model = load_model(&args.model)?;
    if model.interpolants.is_empty() {
        bail!("{}: the model holds no component", args.model.display());
    }
    let basis = args.basis.basis();
    let settings = KlemsSettings {
        flux_tolerance: args.tolerance,
        ..KlemsSettings::default()
    };
    let profile = match args.profile {
        ProfileChoice::Radiance => Profile::Radiance,
        ProfileChoice::Window => Profile::Window,
    };
    let bar = super::progress::spinner(format!("Klems quadrature ({})", basis.name()));
    let tables = klems_tables(&model, &basis, &settings, profile);
    bar.finish_and_clear();
    if tables.is_empty() {
        bail!(
            "{}: the model holds no {} component",
            args.model.display(),
            profile
                .bands()
                .iter()
                .map(|b| b.name())
                .collect::<Vec<_>>()
                .join(" or ")
        );
    }
    for t in &tables {
        let s = &t.stats;
        say!(
            out,
            "{} {}: {} in {:.3} s; largest flux change at the last level {:.1e}; {} unconverged, {} extrapolated incident patches",
            t.band,
            t.component,
            basis.name(),
            t.seconds,
            s.max_flux_change,
            s.unconverged_patches.len(),
            s.extrapolated_patches.len()
        );
        // The table against the readings: each measured incidence's directly integrated total
        // beside the total of the incident patch that holds it.
        let it = model
            .interpolant_in(t.band, t.component)
            .expect("tabulated from it");
        for sc in &it.scans {
            let p = basis.incident_patch(&sc.incident);
            say!(
                out,
                "  incidence ({:5.1}, {:5.1}): readings {:.4}, table {:.4} (patch {})",
                sc.incident.theta_deg(),
                sc.incident.phi_deg(),
                sc.measured_total,
                t.matrix.hemispherical_total(p),
                p.0
            );
        }
    }
    let stats: Vec<_> = tables
        .iter()
        .map(|t| (t.band, t.component, t.stats.clone()))
        .collect();
    let material = args.material.material(&model);
    let (doc, derived) = match klems_document(
        &model,
        tables,
        &basis,
        material,
        profile,
        same_both_sides(&model, args.same_both_sides),
    ) {
        Ok(d) => d,
        Err(GenerateError::Material(missing)) => {
            let lines: Vec<String> = missing
                .iter()
                .map(|(f, why)| format!("  {} {why}: {}", f.element, f.how_to_set()))
                .collect();
            bail!(
                "a WINDOW file needs every Material field WINDOW reads:\n{}",
                lines.join("\n")
            );
        }
        Err(e) => return Err(e.into()),
    };
    for d in &derived {
        say!(out, "{}", d.describe());
    }
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&args.output)
            .with_context(|| format!("{}: cannot create", args.output.display()))?,
    );
    write_bsdf_xml(&doc, &mut f)
        .with_context(|| format!("{}: cannot write", args.output.display()))?;
    let qa = check_document(&doc, &QaSettings::default());
    print_qa(out, &qa);
    say!(
        out,
        "wrote {} in {:.3} s: QA {}",
        args.output.display(),
        t0.elapsed().as_secs_f64(),
        if qa.passed { "passed" } else { "FAILED" }
    );
    let report = serde_json::json!({
        "file": args.output,
        "profile": profile,
        "klems": stats.iter().map(|(b, c, s)| serde_json::json!({"band": b, "component": c, "stats": s})).collect::<Vec<_>>(),
        "derived": derived,
        "qa": qa,
    });
    if let Some(p) = &args.report {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    out.document(&report)?;
    Ok(ExitCode::from(if qa.passed {
        EXIT_OK
    } else {
        EXIT_CHECKS_FAILED
    }))
}
