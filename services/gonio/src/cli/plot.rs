//! `gonio plot`: PNG figures a person looks at instead of numbers (composed in
//! `gonio_plot::figures`, which the web console draws from too).
//!
//! - `hemisphere`: the BSDF (or DSF) over the exit hemisphere for one incident direction, side
//!   by side for the measurement (pab-opto readings, each pixel showing its nearest reading),
//!   the model (`.gmod`) and a generated file (Klems or tensor tree), on one log colour scale
//!   (the paper's Figs. 14 and 30).
//! - `totals`: a file's per-incidence hemispherical totals against its model's and the
//!   measured scans', over incident theta.

use super::inputs::{component_of, load_model};
use super::output::{Output, say};
use anyhow::{Context, anyhow, bail};
use clap::{Args, Subcommand};
use gonio_core::component::Component;
use gonio_core::geom::{Direction, Side};
use gonio_core::pabopto::read_pabopto;
use gonio_core::qa::{QaSettings, check_document};
use gonio_core::xml::{BsdfDocument, read_bsdf_xml};
use gonio_plot::figures::{self, side_name};
use gonio_plot::{render_hemispheres, render_lines};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// PNG plots of measurements, models and BSDF files.
#[derive(Debug, Args)]
pub struct PlotArgs {
    #[command(subcommand)]
    kind: PlotKind,
}

#[derive(Debug, Subcommand)]
enum PlotKind {
    /// The BSDF over the exit hemisphere for one incident direction, panels side by side.
    Hemisphere(HemisphereArgs),
    /// A file's hemispherical totals per incidence against its model.
    Totals(TotalsArgs),
}

#[derive(Debug, Args)]
struct HemisphereArgs {
    /// Incident theta in the sample frame (0..180; above 90 lights the back, exterior side).
    #[arg(long, allow_negative_numbers = true)]
    theta: f64,
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.0)]
    phi: f64,
    /// Radiance name: tb, tf, rb or rf.
    #[arg(long)]
    component: String,
    /// Measured scans (pab-opto files); the one nearest the incident direction is shown.
    #[arg(long, num_args = 1..)]
    scans: Vec<PathBuf>,
    /// A fitted model (`gonio fit -o model.gmod`).
    #[arg(long)]
    model: Option<PathBuf>,
    /// A BSDF file (Klems or tensor tree).
    #[arg(long)]
    file: Option<PathBuf>,
    #[arg(long, default_value = "visible")]
    band: String,
    /// Show DSF = BSDF x |cos theta_out| instead of the BSDF.
    #[arg(long)]
    dsf: bool,
    /// Decades of the colour scale below the largest value.
    #[arg(long, default_value_t = 5.0)]
    decades: f64,
    /// Readings farther than this from a pixel's direction leave it grey.
    #[arg(long, default_value_t = 4.0)]
    reading_radius_deg: f64,
    #[arg(short, long)]
    output: PathBuf,
}

#[derive(Debug, Args)]
struct TotalsArgs {
    /// A BSDF file (Klems or tensor tree).
    #[arg(long)]
    file: PathBuf,
    /// Its model: the model's totals as a line, its scans' measured totals as squares.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Radiance name; default: the file's first component.
    #[arg(long)]
    component: Option<String>,
    #[arg(long, default_value = "visible")]
    band: String,
    /// Incident azimuth of the model's line.
    #[arg(long, default_value_t = 0.0)]
    phi: f64,
    #[arg(short, long)]
    output: PathBuf,
}

pub fn run(args: PlotArgs, out: Output) -> anyhow::Result<ExitCode> {
    match args.kind {
        PlotKind::Hemisphere(a) => hemisphere(a, out),
        PlotKind::Totals(a) => totals(a, out),
    }
}

fn component(name: &str) -> anyhow::Result<Component> {
    Component::from_radiance_name(name.trim())
        .ok_or_else(|| anyhow!("--component {name:?}: expected tb, tf, rb or rf"))
}

fn load_document(path: &Path) -> anyhow::Result<BsdfDocument> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    read_bsdf_xml(&text).with_context(|| format!("{}", path.display()))
}

fn file_label(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

fn hemisphere(a: HemisphereArgs, out: Output) -> anyhow::Result<ExitCode> {
    let c = component(&a.component)?;
    let incident = Direction::from_angles_deg(a.theta, a.phi).context("--theta/--phi")?;
    if incident.side() != Some(c.incident_side()) {
        bail!(
            "--theta {}: {} is lit from the {} side (theta {}), pick an incident direction there",
            a.theta,
            c.radiance_name(),
            side_name(c.incident_side()),
            if c.incident_side() == Side::Front {
                "below 90"
            } else {
                "above 90"
            }
        );
    }
    if a.scans.is_empty() && a.model.is_none() && a.file.is_none() {
        bail!("nothing to plot: give --scans, --model or --file");
    }
    if !(a.decades.is_finite() && a.decades > 0.0) {
        bail!("--decades {}: expected a positive number", a.decades);
    }
    let mut sample = None;
    let mut measured = None;
    if !a.scans.is_empty() {
        let mut best: Option<(f64, gonio_core::measure::IncidentScan, PathBuf)> = None;
        for p in &a.scans {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read", p.display()))?;
            let f = read_pabopto(&text, p)?;
            if f.scan.component != c {
                continue;
            }
            let d = f.scan.incident()?.angle_to_deg(&incident);
            sample = sample.or(f.sample_name.clone());
            if best.as_ref().is_none_or(|b| d < b.0) {
                best = Some((d, f.scan, p.clone()));
            }
        }
        let (dist, scan, path) = best.ok_or_else(|| {
            anyhow!(
                "none of the --scans files holds {} ({})",
                c.radiance_name(),
                c.window_name()
            )
        })?;
        if dist > 0.5 {
            say!(
                out,
                "measurement: the nearest scan, {}, is {dist:.1} deg from the requested incidence",
                path.display()
            );
        }
        measured = Some(figures::Measured {
            label: "measured".into(),
            points: scan
                .points
                .iter()
                .filter_map(|p| p.exit().ok().map(|e| (e, p.bsdf_per_sr)))
                .collect(),
        });
    }
    let model = a.model.as_deref().map(load_model).transpose()?;
    let it = match (&model, &a.model) {
        (Some(m), Some(path)) => Some(component_of(m, path, c)?),
        _ => None,
    };
    sample = sample.or(model.as_ref().and_then(|m| m.sample_name.clone()));
    let doc = a.file.as_deref().map(load_document).transpose()?;
    let file = match (&doc, &a.file) {
        (Some(doc), Some(path)) => {
            let block = doc.block(&a.band, c).ok_or_else(|| {
                anyhow!(
                    "{}: no {} ({}) table in band {:?}",
                    path.display(),
                    c.radiance_name(),
                    c.window_name(),
                    a.band
                )
            })?;
            if !doc.material.name.is_empty() {
                sample = sample.or(Some(doc.material.name.clone()));
            }
            Some((
                format!("{} ({})", file_label(path), doc.kind_label()),
                &block.data,
            ))
        }
        _ => None,
    };
    let fig = figures::hemisphere(figures::HemisphereInputs {
        component: c,
        incident,
        measured,
        model: it,
        file,
        sample,
        dsf: a.dsf,
        decades: a.decades,
        reading_radius_deg: a.reading_radius_deg,
    });
    let quantity = fig.quantity.clone();
    let (canvas, places, scale) = render_hemispheres(&fig);
    write_png(&canvas, &a.output)?;
    for p in &places {
        say!(
            out,
            "panel {:?}: disk centre {:.1} {:.1} px, radius {:.0} px",
            p.title,
            p.centre_px.0,
            p.centre_px.1,
            p.radius_px
        );
    }
    say!(
        out,
        "{}: {} x {} px, colour scale 1e{:.2} .. 1e{:.2} {quantity}",
        a.output.display(),
        canvas.width,
        canvas.height,
        scale.lo,
        scale.hi
    );
    out.document(&serde_json::json!({
        "png": a.output,
        "width_px": canvas.width,
        "height_px": canvas.height,
        "colour_scale_log10": [scale.lo, scale.hi],
        "quantity": quantity,
        "panels": places.iter().map(|p| serde_json::json!({
            "title": p.title, "centre_px": [p.centre_px.0, p.centre_px.1], "radius_px": p.radius_px,
        })).collect::<Vec<_>>(),
    }))?;
    Ok(ExitCode::SUCCESS)
}

fn write_png(canvas: &gonio_plot::canvas::Canvas, path: &Path) -> anyhow::Result<()> {
    let f = std::fs::File::create(path)
        .with_context(|| format!("{}: cannot create", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    canvas
        .write_png(&mut w)
        .with_context(|| format!("{}: cannot write", path.display()))?;
    use std::io::Write;
    w.flush()
        .with_context(|| format!("{}: cannot write", path.display()))
}

fn totals(a: TotalsArgs, out: Output) -> anyhow::Result<ExitCode> {
    if !a.phi.is_finite() {
        bail!("--phi {}: expected a finite azimuth in degrees", a.phi);
    }
    let doc = load_document(&a.file)?;
    let c = match &a.component {
        Some(n) => component(n)?,
        None => doc
            .blocks()
            .find(|(b, _)| b.name.eq_ignore_ascii_case(&a.band))
            .map(|(_, blk)| blk.component)
            .ok_or_else(|| anyhow!("{}: no table in band {:?}", a.file.display(), a.band))?,
    };
    let qa = check_document(&doc, &QaSettings::default());
    let cq = qa
        .components
        .iter()
        .find(|q| q.component == c && q.band.eq_ignore_ascii_case(&a.band))
        .ok_or_else(|| {
            anyhow!(
                "{}: no {} ({}) table in band {:?}",
                a.file.display(),
                c.radiance_name(),
                c.window_name(),
                a.band
            )
        })?;
    let mut sample = Some(doc.material.name.clone()).filter(|s| !s.is_empty());
    let model = a.model.as_deref().map(load_model).transpose()?;
    let it = match (&model, &a.model) {
        (Some(m), Some(path)) => Some(component_of(m, path, c)?),
        _ => None,
    };
    sample = sample.or(model.as_ref().and_then(|m| m.sample_name.clone()));
    let fig = figures::totals(figures::TotalsInputs {
        component: c,
        file: (
            format!("{} ({})", file_label(&a.file), doc.kind_label()),
            cq,
        ),
        model: it,
        phi_deg: a.phi,
        sample,
    });
    let canvas = render_lines(&fig);
    write_png(&canvas, &a.output)?;
    let (l, t, w, h) = gonio_plot::PLOT_AREA;
    say!(
        out,
        "{}: {} x {} px, plot area {l} {t} {w} {h} px",
        a.output.display(),
        canvas.width,
        canvas.height
    );
    out.document(&serde_json::json!({
        "png": a.output,
        "width_px": canvas.width,
        "height_px": canvas.height,
        "plot_area_px": [l, t, w, h],
    }))?;
    Ok(ExitCode::SUCCESS)
}
