//! `gonio klems`: a Klems BSDF file from a fitted model.

use super::inputs::{MaterialArgs, load_model};
use super::{EXIT_CHECKS_FAILED, EXIT_OK, print_qa};
use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use gonio_core::klems::{KlemsBasis, KlemsSettings, generate_klems};
use gonio_core::qa::{QaSettings, check_document};
use gonio_core::xml::write_bsdf_xml;
use gonio_workers::bsdf::klems_document;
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
    #[command(flatten)]
    material: MaterialArgs,
    /// Write the Klems statistics and QA report as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
}

pub fn run(args: KlemsArgs) -> anyhow::Result<ExitCode> {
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
    let mut tables = Vec::new();
    let mut stats = Vec::new();
    for it in &model.interpolants {
        let t = Instant::now();
        let (m, s) = generate_klems(it, &basis, &settings);
        println!(
            "{}: {} in {:.3} s; largest flux change at the last level {:.1e}; {} unconverged, {} extrapolated incident patches",
            it.component,
            basis.name(),
            t.elapsed().as_secs_f64(),
            s.max_flux_change,
            s.unconverged_patches.len(),
            s.extrapolated_patches.len()
        );
        // The table against the readings: each measured incidence's directly integrated total
        // beside the total of the incident patch that holds it.
        for sc in &it.scans {
            let p = basis.incident_patch(&sc.incident);
            println!(
                "  incidence ({:5.1}, {:5.1}): readings {:.4}, table {:.4} (patch {})",
                sc.incident.theta_deg(),
                sc.incident.phi_deg(),
                sc.measured_total,
                m.hemispherical_total(p),
                p.0
            );
        }
        stats.push((it.component, s));
        tables.push((it.component, m));
    }
    let material = args.material.material(&model);
    let doc = klems_document(&model, tables, &basis, material);
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&args.output)
            .with_context(|| format!("{}: cannot create", args.output.display()))?,
    );
    write_bsdf_xml(&doc, &mut f)
        .with_context(|| format!("{}: cannot write", args.output.display()))?;
    let qa = check_document(&doc, &QaSettings::default());
    print_qa(&qa);
    println!(
        "wrote {} in {:.3} s: QA {}",
        args.output.display(),
        t0.elapsed().as_secs_f64(),
        if qa.passed { "passed" } else { "FAILED" }
    );
    if let Some(p) = &args.report {
        let json = serde_json::json!({ "klems": stats.iter().map(|(c, s)| serde_json::json!({"component": c, "stats": s})).collect::<Vec<_>>(), "qa": qa });
        std::fs::write(p, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    Ok(ExitCode::from(if qa.passed {
        EXIT_OK
    } else {
        EXIT_CHECKS_FAILED
    }))
}
