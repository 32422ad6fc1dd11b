//! `gonio peaks`: what Radiance's aBSDF material would extract as the through component of a
//! BSDF file, per incidence, beside the model's direct-direct fraction.

use super::inputs::load_model;
use super::output::{Output, say};
use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use gonio_core::component::Component;
use gonio_core::geom::{Direction, Side};
use gonio_core::peak::{Purpose, analyse_through, recommend, transmission_for};
use gonio_core::xml::read_bsdf_xml;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Clone, Copy, ValueEnum)]
enum PurposeChoice {
    GlareWithPeak,
    GlareWithoutPeak,
    AnnualIlluminance,
}

/// Analyse a Klems or tensor-tree file as Radiance's aBSDF material does: per incidence, whether
/// a through component is extracted and with what value.
#[derive(Debug, Args)]
pub struct PeaksArgs {
    file: PathBuf,
    /// The model the file came from: its measured incidences are analysed, and its
    /// direct-direct fraction printed beside the extracted value.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Light arriving on this side: front (tf, the default) or back (tb).
    #[arg(long, default_value = "front")]
    side: String,
    /// Also recommend a resolution for this purpose (needs --model).
    #[arg(long, value_enum)]
    purpose: Option<PurposeChoice>,
    /// Write the analysis as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
}

pub fn run(args: PeaksArgs, out: Output) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.file)
        .with_context(|| format!("{}: cannot read", args.file.display()))?;
    let doc = read_bsdf_xml(&text).with_context(|| format!("{}", args.file.display()))?;
    let side = match args.side.as_str() {
        "front" => Side::Front,
        "back" => Side::Back,
        other => bail!("--side {other:?}: front or back"),
    };
    let (component, view) = transmission_for(&doc, side)
        .with_context(|| format!("{}: no Visible transmission block", args.file.display()))?;
    let model = args.model.as_deref().map(load_model).transpose()?;
    let want = Component::from_sides(side, side.opposite());
    let interp = model.as_ref().and_then(|m| m.interpolant(want));
    let onto = |d: Direction| {
        if d.side() == Some(side) {
            d
        } else {
            d.flip_side()
        }
    };
    let incidences: Vec<Direction> = match interp {
        Some(i) => i.scans.iter().map(|s| onto(s.incident)).collect(),
        None => (0..=8)
            .flat_map(|t| [0.0, 90.0].map(move |p| (t as f64 * 10.0, p)))
            .filter(|(t, p)| *t > 0.0 || *p == 0.0)
            .filter_map(|(t, p)| Direction::from_angles_deg(t, p).ok().map(onto))
            .collect(),
    };
    say!(
        out,
        "{}: {} ({}), smallest projected solid angle {:.3e} sr, Lambertian part {:.4}",
        args.file.display(),
        component,
        doc.kind_label(),
        view.min_proj_sa(),
        view.lambertian()
    );
    say!(
        out,
        " theta    phi   extracted   peak flux  cells  surround/sr   model d-d  at the cell   note"
    );
    let mut rows = Vec::new();
    let (mut expected, mut got) = (0, 0);
    for inc in &incidences {
        let r = analyse_through(&view, inc);
        let model_dd = interp.map(|i| i.blend(inc).peak_fraction);
        // What the model says at the incidence the file's cell stands for.
        let cell_dd = interp.map(|i| i.blend(&view.sampled_incidence(inc)).peak_fraction);
        if model_dd.is_some_and(|f| f >= 0.0005) {
            expected += 1;
            got += usize::from(r.through.is_some());
        }
        say!(
            out,
            "{:6.1} {:6.1}  {:>10}  {:10.5}  {:5}  {:11.4}  {:>10}  {:>11}   {}",
            inc.theta_deg(),
            inc.phi_deg(),
            r.through.map_or("-".into(), |t| format!("{t:.5}")),
            r.peak_flux,
            r.peak_cells,
            r.surround_per_sr,
            model_dd.map_or("-".into(), |f| format!("{f:.5}")),
            cell_dd.map_or("-".into(), |f| format!("{f:.5}")),
            r.missed.map_or(String::new(), |m| format!("{m:?}")),
        );
        rows.push(serde_json::json!({"analysis": r, "model_direct_direct": model_dd, "model_direct_direct_at_cell": cell_dd}));
    }
    if interp.is_some() {
        say!(
            out,
            "extracted at {got} of the {expected} incidences where the model has a through component >= 0.0005"
        );
    }
    let mut advice = None;
    if let Some(p) = args.purpose {
        let Some(i) = interp else {
            bail!("--purpose needs --model with a {want} component");
        };
        let (mut fraction, mut sigma) = (0.0f64, 0.0f64);
        for inc in &incidences {
            let b = i.blend(inc);
            if b.peak_fraction > fraction {
                fraction = b.peak_fraction;
                sigma = b.peak_sigma_rad;
            }
        }
        let purpose = match p {
            PurposeChoice::GlareWithPeak => Purpose::GlareWithPeak,
            PurposeChoice::GlareWithoutPeak => Purpose::GlareWithoutPeak,
            PurposeChoice::AnnualIlluminance => Purpose::AnnualIlluminance,
        };
        let r = recommend(purpose, fraction, sigma);
        say!(
            out,
            "recommended: {}: {}",
            r.log2_res
                .map_or("Klems Full".into(), |k| format!("tensor tree k = {k}")),
            r.reason
        );
        advice = Some(r);
    }
    let report = serde_json::json!({"file": args.file, "component": component, "incidences": rows, "recommendation": advice});
    if let Some(p) = &args.report {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    out.document(&report)?;
    Ok(ExitCode::SUCCESS)
}
