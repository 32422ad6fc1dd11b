//! `gonio plot`: PNG figures a person looks at instead of numbers.
//!
//! - `hemisphere`: the BSDF (or DSF) over the exit hemisphere for one incident direction, side
//!   by side for the measurement (pab-opto readings, each pixel showing its nearest reading),
//!   the model (`.gmod`) and a generated file (Klems or tensor tree), on one log colour scale
//!   (the paper's Figs. 14 and 30).
//! - `totals`: a file's per-incidence hemispherical totals against its model's and the
//!   measured scans', over incident theta.

use super::inputs::{component_of, load_model};
use anyhow::{Context, anyhow, bail};
use clap::{Args, Subcommand};
use gonio_core::component::Component;
use gonio_core::geom::{Direction, Side};
use gonio_core::pabopto::read_pabopto;
use gonio_core::qa::{QaSettings, check_document};
use gonio_core::ttree::tree_position;
use gonio_core::xml::{BsdfDocument, ScatteringData, read_bsdf_xml};
use gonio_plot::canvas::Rgb;
use gonio_plot::{
    DISK_RADIUS_PX, HemisphereFigure, HemispherePanel, LineFigure, Mark, Series, disk_exit,
    pixel_to_disk, render_hemispheres, render_lines,
};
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

pub fn run(args: PlotArgs) -> anyhow::Result<ExitCode> {
    match args.kind {
        PlotKind::Hemisphere(a) => hemisphere(a),
        PlotKind::Totals(a) => totals(a),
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

fn side_name(s: Side) -> &'static str {
    match s {
        Side::Front => "room",
        Side::Back => "exterior",
    }
}

/// The value of a document's table at a direction pair (Klems: the patches holding the two
/// directions; trees: the leaf, as Radiance looks them up).
fn document_value(data: &ScatteringData, incident: &Direction, exit: &Direction) -> f64 {
    match data {
        ScatteringData::Klems(m) => m.get(
            m.exit_basis().exit_patch(exit),
            m.incident_basis().incident_patch(incident),
        ),
        ScatteringData::Tree(t) => t.lookup(&tree_position(t.rank(), incident, exit)),
        ScatteringData::Incomplete { .. } => f64::NAN,
    }
}

/// Every pixel of a panel: the exit direction and the value `f` gives there.
fn panel(
    title: String,
    exit_side: Side,
    dsf: bool,
    f: impl Fn(&Direction) -> f64 + Sync,
) -> HemispherePanel {
    use rayon::prelude::*;
    let side = 2 * DISK_RADIUS_PX;
    let values = (0..side * side)
        .into_par_iter()
        .map(|k| {
            let (u, v) = pixel_to_disk(k % side, k / side, DISK_RADIUS_PX);
            match disk_exit(u, v, exit_side) {
                Some(e) => f(&e) * if dsf { e.abs_cos_theta() } else { 1.0 },
                None => f64::NAN,
            }
        })
        .collect();
    HemispherePanel { title, values }
}

/// Readings bucketed on the disk so a pixel looks only at its neighbours.
struct Readings {
    cells: usize,
    buckets: Vec<Vec<(Direction, f64)>>,
}

impl Readings {
    fn new(points: Vec<(Direction, f64)>, cells: usize) -> Readings {
        let mut buckets = vec![Vec::new(); cells * cells];
        for (d, v) in points {
            let k = Readings::cell(d.x(), cells) * cells + Readings::cell(d.y(), cells);
            buckets[k].push((d, v));
        }
        Readings { cells, buckets }
    }
    fn cell(c: f64, cells: usize) -> usize {
        (((c + 1.0) / 2.0 * cells as f64).floor().max(0.0) as usize).min(cells - 1)
    }
    /// The nearest reading within `radius_rad` of `d`.
    fn nearest(&self, d: &Direction, radius_rad: f64) -> Option<f64> {
        let reach = ((radius_rad.sin() / 2.0 * self.cells as f64).ceil() as i64).max(1);
        let (ci, cj) = (
            Readings::cell(d.x(), self.cells) as i64,
            Readings::cell(d.y(), self.cells) as i64,
        );
        let mut best: Option<(f64, f64)> = None;
        for i in (ci - reach).max(0)..=(ci + reach).min(self.cells as i64 - 1) {
            for j in (cj - reach).max(0)..=(cj + reach).min(self.cells as i64 - 1) {
                for (r, v) in &self.buckets[i as usize * self.cells + j as usize] {
                    let a = r.angle_to_deg(d).to_radians();
                    if a <= radius_rad && best.is_none_or(|b| a < b.0) {
                        best = Some((a, *v));
                    }
                }
            }
        }
        best.map(|b| b.1)
    }
}

fn hemisphere(a: HemisphereArgs) -> anyhow::Result<ExitCode> {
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
    let exit_side = c.exit_side();
    let mut panels = Vec::new();
    let mut sample = None;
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
            println!(
                "measurement: the nearest scan, {}, is {dist:.1} deg from the requested incidence",
                path.display()
            );
        }
        let points: Vec<(Direction, f64)> = scan
            .points
            .iter()
            .filter_map(|p| p.exit().ok().map(|e| (e, p.bsdf_per_sr)))
            .filter(|(e, _)| e.side() == Some(exit_side))
            .collect();
        let n = points.len();
        let readings = Readings::new(points, 64);
        let radius = a.reading_radius_deg.to_radians();
        panels.push(panel(
            format!("measured ({n} readings)"),
            exit_side,
            a.dsf,
            |e| readings.nearest(e, radius).unwrap_or(f64::NAN),
        ));
    }
    if let Some(path) = &a.model {
        let model = load_model(path)?;
        let it = component_of(&model, path, c)?;
        sample = sample.or(model.sample_name.clone());
        let b = it.blend(&incident);
        panels.push(panel("model".into(), exit_side, a.dsf, |e| {
            it.evaluate_blended(&b, e)
        }));
    }
    if let Some(path) = &a.file {
        let doc = load_document(path)?;
        let block = doc.block(&a.band, c).ok_or_else(|| {
            anyhow!(
                "{}: no {} ({}) table in band {:?}",
                path.display(),
                c.radiance_name(),
                c.window_name(),
                a.band
            )
        })?;
        let label = format!("{} ({})", file_label(path), doc.kind_label());
        if !doc.material.name.is_empty() {
            sample = sample.or(Some(doc.material.name.clone()));
        }
        panels.push(panel(label, exit_side, a.dsf, |e| {
            document_value(&block.data, &incident, e)
        }));
    }
    let quantity = if a.dsf { "DSF [1/sr]" } else { "BSDF [1/sr]" };
    let fig = HemisphereFigure {
        title: format!(
            "{} ({}), incident theta {:.1} phi {:.1}",
            c.radiance_name(),
            c.window_name(),
            incident.theta_deg(),
            a.phi
        ),
        subtitle: format!(
            "{}; log colour scale over {} decade{}",
            sample.as_deref().unwrap_or("unnamed sample"),
            a.decades,
            if a.decades == 1.0 { "" } else { "s" }
        ),
        quantity: quantity.into(),
        panels,
        decades: a.decades,
        footer: format!(
            "exit hemisphere on the {} side, seen from the room: x right, y up, azimuths in deg at the rim\nwhite rings: exit theta 30 and 60 deg; grey: no reading nearby",
            side_name(exit_side)
        ),
    };
    let (canvas, places, scale) = render_hemispheres(&fig);
    write_png(&canvas, &a.output)?;
    for p in &places {
        println!(
            "panel {:?}: disk centre {:.1} {:.1} px, radius {:.0} px",
            p.title, p.centre_px.0, p.centre_px.1, p.radius_px
        );
    }
    println!(
        "{}: {} x {} px, colour scale 1e{:.2} .. 1e{:.2} {quantity}",
        a.output.display(),
        canvas.width,
        canvas.height,
        scale.lo,
        scale.hi
    );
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

const FILE_COLOUR: Rgb = [31, 119, 180];
const MODEL_COLOUR: Rgb = [255, 127, 14];
const SCAN_COLOUR: Rgb = [214, 39, 40];

fn theta_from_normal_deg(theta_deg: f64) -> f64 {
    if theta_deg > 90.0 {
        180.0 - theta_deg
    } else {
        theta_deg
    }
}

fn totals(a: TotalsArgs) -> anyhow::Result<ExitCode> {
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
    let mut series = vec![Series {
        label: format!("{} ({})", file_label(&a.file), doc.kind_label()),
        colour: FILE_COLOUR,
        mark: Mark::Dots,
        points: cq
            .totals
            .iter()
            .map(|t| (theta_from_normal_deg(t.theta_deg), t.value))
            .collect(),
    }];
    let mut sample = Some(doc.material.name.clone()).filter(|s| !s.is_empty());
    if let Some(path) = &a.model {
        let model = load_model(path)?;
        let it = component_of(&model, path, c)?;
        sample = sample.or(model.sample_name.clone());
        let side = c.incident_side();
        let line: Vec<(f64, f64)> = (0..=178)
            .map(|k| {
                let tn = 0.5 * k as f64;
                let theta = if side == Side::Back { 180.0 - tn } else { tn };
                let d = Direction::from_angles_deg(theta, a.phi).expect("angles in range");
                let b = it.blend(&d);
                (tn, b.residual_total + b.peak_fraction)
            })
            .collect();
        series.push(Series {
            label: format!("model, phi {:.0}", a.phi),
            colour: MODEL_COLOUR,
            mark: Mark::Line,
            points: line,
        });
        series.push(Series {
            label: "measured scans".into(),
            colour: SCAN_COLOUR,
            mark: Mark::Squares,
            points: it
                .scans
                .iter()
                .map(|s| {
                    (
                        theta_from_normal_deg(s.incident.theta_deg()),
                        s.measured_total,
                    )
                })
                .collect(),
        });
    }
    let fig = LineFigure {
        title: format!(
            "{} ({}): hemispherical totals",
            c.radiance_name(),
            c.window_name()
        ),
        subtitle: format!(
            "{}; file totals at every incident direction (all azimuths)",
            sample.as_deref().unwrap_or("unnamed sample")
        ),
        x_label: format!(
            "incident theta from the {} normal [deg]",
            side_name(c.incident_side())
        ),
        y_label: "total".into(),
        x_range: (0.0, 90.0),
        x_tick: 15.0,
        series,
    };
    let canvas = render_lines(&fig);
    write_png(&canvas, &a.output)?;
    let (l, t, w, h) = gonio_plot::PLOT_AREA;
    println!(
        "{}: {} x {} px, plot area {l} {t} {w} {h} px",
        a.output.display(),
        canvas.width,
        canvas.height
    );
    Ok(ExitCode::SUCCESS)
}
