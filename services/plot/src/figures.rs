//! The figures people look at, composed once for every place that shows them (`gonio plot`
//! writes them as PNG files, the web console serves them):
//!
//! - [`hemisphere`]: the BSDF (or DSF) over the exit hemisphere for one incident direction,
//!   side by side for the measurement (each pixel showing its nearest reading), the model and a
//!   file (Klems or tensor tree), on one log colour scale (the paper's Figs. 14 and 30).
//! - [`totals`]: a file's per-incidence hemispherical totals against its model's and the
//!   measured scans', over incident theta.

use crate::canvas::Rgb;
use crate::{
    DISK_RADIUS_PX, HemisphereFigure, HemispherePanel, LineFigure, Mark, Series, disk_exit,
    pixel_to_disk,
};
use gonio_core::component::Component;
use gonio_core::fit::Interpolant;
use gonio_core::geom::{Direction, Side};
use gonio_core::qa::ComponentQa;
use gonio_core::ttree::tree_position;
use gonio_core::xml::ScatteringData;

/// Readings of one incident scan on the exit side, with what to call them.
#[derive(Debug, Clone)]
pub struct Measured {
    pub label: String,
    pub points: Vec<(Direction, f64)>,
}

/// What a hemisphere figure shows: any of the measurement, the model and a file.
#[derive(Debug)]
pub struct HemisphereInputs<'a> {
    pub component: Component,
    pub incident: Direction,
    pub measured: Option<Measured>,
    pub model: Option<&'a Interpolant>,
    /// A file's table of the component, with the label of its panel.
    pub file: Option<(String, &'a ScatteringData)>,
    pub sample: Option<String>,
    /// DSF = BSDF x |cos theta_out| instead of the BSDF.
    pub dsf: bool,
    /// Decades of the colour scale below the largest value.
    pub decades: f64,
    /// Readings farther than this from a pixel's direction leave it grey.
    pub reading_radius_deg: f64,
}

pub fn side_name(s: Side) -> &'static str {
    match s {
        Side::Front => "room",
        Side::Back => "exterior",
    }
}

/// The value of a file's table at a direction pair (Klems: the patches holding the two
/// directions; trees: the leaf, as Radiance looks them up).
pub fn document_value(data: &ScatteringData, incident: &Direction, exit: &Direction) -> f64 {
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

/// The hemisphere figure of `inputs`, a panel for each of the measurement, the model and the
/// file that it holds, in that order.
pub fn hemisphere(inputs: HemisphereInputs<'_>) -> HemisphereFigure {
    let c = inputs.component;
    let exit_side = c.exit_side();
    let incident = inputs.incident;
    let mut panels = Vec::new();
    if let Some(m) = inputs.measured {
        let points: Vec<(Direction, f64)> = m
            .points
            .into_iter()
            .filter(|(e, _)| e.side() == Some(exit_side))
            .collect();
        let n = points.len();
        let readings = Readings::new(points, 64);
        let radius = inputs.reading_radius_deg.to_radians();
        panels.push(panel(
            format!("{} ({n} readings)", m.label),
            exit_side,
            inputs.dsf,
            |e| readings.nearest(e, radius).unwrap_or(f64::NAN),
        ));
    }
    if let Some(it) = inputs.model {
        let b = it.blend(&incident);
        panels.push(panel("model".into(), exit_side, inputs.dsf, |e| {
            it.evaluate_blended(&b, e)
        }));
    }
    if let Some((label, data)) = inputs.file {
        panels.push(panel(label, exit_side, inputs.dsf, |e| {
            document_value(data, &incident, e)
        }));
    }
    let quantity = if inputs.dsf {
        "DSF [1/sr]"
    } else {
        "BSDF [1/sr]"
    };
    HemisphereFigure {
        title: format!(
            "{} ({}), incident theta {:.1} phi {:.1}",
            c.radiance_name(),
            c.window_name(),
            incident.theta_deg(),
            incident.phi_deg()
        ),
        subtitle: format!(
            "{}; log colour scale over {} decade{}",
            inputs.sample.as_deref().unwrap_or("unnamed sample"),
            inputs.decades,
            if inputs.decades == 1.0 { "" } else { "s" }
        ),
        quantity: quantity.into(),
        panels,
        decades: inputs.decades,
        footer: format!(
            "exit hemisphere on the {} side, seen from the room: x right, y up, azimuths in deg at the rim\nwhite rings: exit theta 30 and 60 deg; grey: no reading nearby",
            side_name(exit_side)
        ),
    }
}

const FILE_COLOUR: Rgb = [31, 119, 180];
const MODEL_COLOUR: Rgb = [255, 127, 14];
const SCAN_COLOUR: Rgb = [214, 39, 40];

/// Incident theta measured from the normal of the side it lights.
pub fn theta_from_normal_deg(theta_deg: f64) -> f64 {
    if theta_deg > 90.0 {
        180.0 - theta_deg
    } else {
        theta_deg
    }
}

/// What a totals figure shows: a file's QA totals of one component, and its model.
#[derive(Debug)]
pub struct TotalsInputs<'a> {
    pub component: Component,
    /// The file's label and the QA report of the component (its total at every incidence).
    pub file: (String, &'a ComponentQa),
    pub model: Option<&'a Interpolant>,
    /// Incident azimuth of the model's line.
    pub phi_deg: f64,
    pub sample: Option<String>,
}

/// The totals figure of `inputs`: the file's totals as dots, the model's along `phi_deg` as a
/// line, the measured scans' as squares.
pub fn totals(inputs: TotalsInputs<'_>) -> LineFigure {
    let c = inputs.component;
    let (label, cq) = inputs.file;
    let mut series = vec![Series {
        label,
        colour: FILE_COLOUR,
        mark: Mark::Dots,
        points: cq
            .totals
            .iter()
            .map(|t| (theta_from_normal_deg(t.theta_deg), t.value))
            .collect(),
    }];
    if let Some(it) = inputs.model {
        let side = c.incident_side();
        let line: Vec<(f64, f64)> = (0..=178)
            .filter_map(|k| {
                let tn = 0.5 * k as f64;
                let theta = if side == Side::Back { 180.0 - tn } else { tn };
                let d = Direction::from_angles_deg(theta, inputs.phi_deg).ok()?;
                let b = it.blend(&d);
                Some((tn, b.residual_total + b.peak_fraction))
            })
            .collect();
        series.push(Series {
            label: format!("model, phi {:.0}", inputs.phi_deg),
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
    LineFigure {
        title: format!(
            "{} ({}): hemispherical totals",
            c.radiance_name(),
            c.window_name()
        ),
        subtitle: format!(
            "{}; file totals at every incident direction (all azimuths)",
            inputs.sample.as_deref().unwrap_or("unnamed sample")
        ),
        x_label: format!(
            "incident theta from the {} normal [deg]",
            side_name(c.incident_side())
        ),
        y_label: "total".into(),
        x_range: (0.0, 90.0),
        x_tick: 15.0,
        series,
    }
}
