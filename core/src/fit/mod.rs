//! The scattering interpolant: from measured scans to a BSDF defined for every pair of
//! directions, with the specular peak carried as its own component.
//!
//! Per incident direction, the peak is fitted (its flux is the direct-direct fraction) and
//! the rest is rasterised on an equal-area grid in an asinh scale ([`scan`]). Across incident
//! directions the interpolant blends the nearest scans (a line in theta for isotropic samples,
//! a Delaunay triangulation of the incident disk otherwise) in a frame that moves with the
//! specular direction, so a lobe travels with the peak instead of fading out in one place and
//! in at another. Totals and peak fractions interpolate linearly; the blended shape is scaled
//! to the interpolated total, so interpolation never makes energy. Beyond the last measured
//! incidence the nearest scans give the shape and the totals follow their trend in theta
//! (clamped at zero); such directions are flagged.

pub mod adaptive;
pub mod frame;
pub mod grid;
pub mod ingest;
mod model_file;
pub mod peak;
pub mod scan;
pub mod symmetry;
mod trend;
pub mod uncertainty;

pub use model_file::{ModelFileError, read_model, write_model};

use crate::band::SpectralBand;
use crate::component::Component;
use crate::geom::{Direction, Side};
use crate::measure::MeasurementSet;
use frame::{Map3, Transform};
use grid::{DiskGrid, to_disk};
use nalgebra::{Rotation3, Vector2};
use peak::PeakSettings;
use rayon::prelude::*;
use scan::{Scale, ScanModel, build_scan, build_scan_triangulated, specular};
use serde::Serialize;
use symmetry::{Symmetry, SymmetryReport};
use trend::Pchip;

/// Accuracy settings of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitSettings {
    /// Cells per side of each scan's exit raster.
    pub grid_n: usize,
    pub peak: PeakSettings,
    /// Use this symmetry instead of the detected one.
    pub symmetry: Option<Symmetry>,
    /// Instrument beam width, to take out of fitted peak widths. Read from the scans'
    /// `beam_fwhm_deg` metadata when not given.
    pub beam_fwhm_deg: Option<f64>,
    /// Every n-th reading of each scan is held out to measure the interpolation error (0: none).
    pub holdout_every: usize,
    /// Interpolate the residual (everything but the peak) in asinh(f / 2 f0), f0 the noise
    /// floor, instead of linearly. With the peak carried apart the residual's range is modest,
    /// and linear interpolation keeps the readings' own flux; asinh suits residuals that still
    /// span decades (e.g. a sample whose peak is not separable).
    pub asinh: bool,
    /// Fit scans that read less of their exit hemisphere than [`ingest::REQUIRED_COVERAGE`]
    /// (partial on purpose) instead of refusing them.
    pub partial: bool,
}

impl Default for FitSettings {
    fn default() -> Self {
        FitSettings {
            grid_n: 128,
            peak: PeakSettings::default(),
            symmetry: None,
            beam_fwhm_deg: None,
            holdout_every: 10,
            asinh: false,
            partial: false,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("the measurement set holds no scans")]
    Empty,
    #[error("scan {scan} ({theta_deg} deg, {phi_deg} deg): {message}")]
    BadScan {
        scan: usize,
        theta_deg: f64,
        phi_deg: f64,
        message: String,
    },
    #[error("scans of {component} lie on both incident sides")]
    MixedSides { component: Component },
    #[error(
        "scan {scan} ({component}, {theta_deg} deg, {phi_deg} deg): its readings cover {:.1} % of the exit hemisphere (the projected solid angle within {:.1} deg of a reading; {:.0} % is needed), and the largest gap reaches {:.0} deg from any reading, around theta {:.0} deg, phi {:.0} deg; if the scan is partial on purpose, fit it as partial",
        100.0 * coverage.share,
        coverage.sampling_radius_deg,
        100.0 * ingest::REQUIRED_COVERAGE,
        coverage.largest_gap_deg,
        coverage.gap_theta_deg,
        coverage.gap_phi_deg
    )]
    Incomplete {
        scan: usize,
        component: Component,
        theta_deg: f64,
        phi_deg: f64,
        coverage: ingest::Coverage,
    },
}

/// A node of the incident mesh: a scan seen through a symmetry transform.
#[derive(Debug, Clone)]
struct Node {
    scan: usize,
    transform: Transform,
    incident: Direction,
}

#[derive(Debug, Clone)]
enum Mesh {
    /// Isotropic: nodes by signed theta from the normal (mirror images at negative theta).
    Line(Vec<(f64, usize)>),
    /// Barycentric blending over the incident disk; vertex k is node k.
    Triangles(spade::DelaunayTriangulation<spade::Point2<f64>>),
}

/// The interpolant of one component.
#[derive(Debug, Clone)]
pub struct Interpolant {
    pub component: Component,
    /// The detector band its scans were read in.
    pub band: SpectralBand,
    pub symmetry: Symmetry,
    pub scale: Scale,
    /// Gaussian sigma of the instrument beam (rad), if known.
    pub beam_sigma_rad: Option<f64>,
    pub scans: Vec<ScanModel>,
    nodes: Vec<Node>,
    mesh: Mesh,
    /// Residual total and peak fraction against incident theta from the normal (averaged
    /// over azimuth, mirrored to negative theta so the curve is flat at the normal).
    trend: (Pchip, Pchip),
    max_theta_rad: f64,
    /// Each scan's residual back in BSDF units, for fast lookups; empty when the scale is
    /// linear, where the scans' own rasters are in those units (a second copy would be the
    /// largest thing a tree build holds after the tree).
    linear: Vec<DiskGrid>,
}

/// How one incident direction is made from the scans.
#[derive(Debug, Clone, PartialEq)]
pub struct Blend {
    /// (scan, weight, map from the query's exit directions to the scan's).
    pub parts: Vec<(usize, f64, Map3)>,
    /// Direct-direct (or specular) fraction at this incidence.
    pub peak_fraction: f64,
    /// Intrinsic peak width (sigma, rad) after the beam is taken out; 0 for a delta.
    pub peak_sigma_rad: f64,
    /// Peak width as measured (beam included), the weighted mean of the scans' widths.
    pub peak_measured_sigma_rad: f64,
    /// Total of everything but the peak.
    pub residual_total: f64,
    /// `residual_total` over the plain weighted sum of the scans' residual totals: the factor
    /// that brings `residual_raw` to this blend's total (1 where that sum is zero).
    pub residual_scale: f64,
    /// The specular direction of this incidence.
    pub specular: Direction,
    /// Outside the measured incident directions.
    pub extrapolated: bool,
}

fn theta_from_normal(d: &Direction) -> f64 {
    d.abs_cos_theta().min(1.0).acos()
}

impl Interpolant {
    /// Builds the interpolant from canonical (folded) scans.
    pub fn new(
        component: Component,
        band: SpectralBand,
        symmetry: Symmetry,
        scale: Scale,
        beam_sigma_rad: Option<f64>,
        scans: Vec<ScanModel>,
    ) -> Interpolant {
        let mut nodes = Vec::new();
        let mesh = if symmetry == Symmetry::Isotropic {
            let mut line = Vec::new();
            for (k, s) in scans.iter().enumerate() {
                let t = theta_from_normal(&s.incident);
                nodes.push(Node {
                    scan: k,
                    transform: Transform::Identity,
                    incident: s.incident,
                });
                line.push((t, nodes.len() - 1));
                if t > 1e-9 {
                    nodes.push(Node {
                        scan: k,
                        transform: Transform::Rot180,
                        incident: Transform::Rot180.apply(&s.incident),
                    });
                    line.push((-t, nodes.len() - 1));
                }
            }
            line.sort_by(|a, b| a.0.total_cmp(&b.0));
            Mesh::Line(line)
        } else {
            use spade::Triangulation;
            let mut tri = spade::DelaunayTriangulation::<spade::Point2<f64>>::new();
            for (k, s) in scans.iter().enumerate() {
                for &g in symmetry.group() {
                    let d = g.apply(&s.incident);
                    if nodes
                        .iter()
                        .any(|n: &Node| n.incident.angle_to_deg(&d) < 1e-3)
                    {
                        continue;
                    }
                    let (u, v) = to_disk(&d);
                    let before = tri.num_vertices();
                    if tri.insert(spade::Point2::new(u, v)).is_ok() && tri.num_vertices() > before {
                        nodes.push(Node {
                            scan: k,
                            transform: g,
                            incident: d,
                        });
                    }
                }
            }
            Mesh::Triangles(tri)
        };
        let mut points: Vec<(f64, f64, f64)> = Vec::new();
        for s in &scans {
            let t = theta_from_normal(&s.incident);
            let f = s.peak.map_or(0.0, |p| p.fraction);
            points.push((t, s.residual_total, f));
            if t > 1e-9 {
                points.push((-t, s.residual_total, f));
            }
        }
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Scans within half a degree of one theta count as one incidence.
        let mut merged: Vec<(f64, f64, f64, f64)> = Vec::new();
        for (t, r, f) in points {
            match merged.last_mut() {
                Some(m) if (t - m.0 / m.3).abs() < 0.5f64.to_radians() => {
                    m.0 += t;
                    m.1 += r;
                    m.2 += f;
                    m.3 += 1.0;
                }
                _ => merged.push((t, r, f, 1.0)),
            }
        }
        let residual_curve: Vec<(f64, f64)> =
            merged.iter().map(|m| (m.0 / m.3, m.1 / m.3)).collect();
        let fraction_curve: Vec<(f64, f64)> =
            merged.iter().map(|m| (m.0 / m.3, m.2 / m.3)).collect();
        let trend = (Pchip::new(&residual_curve), Pchip::new(&fraction_curve));
        let max_theta_rad = scans
            .iter()
            .map(|s| theta_from_normal(&s.incident))
            .fold(0.0, f64::max);
        let linear = scans
            .iter()
            .filter(|_| scale.asinh)
            .map(|s| DiskGrid {
                n: s.residual.n,
                values: s
                    .residual
                    .values
                    .iter()
                    .map(|&h| scale.back(h as f64) as f32)
                    .collect(),
            })
            .collect();
        Interpolant {
            component,
            band,
            symmetry,
            scale,
            beam_sigma_rad,
            scans,
            nodes,
            mesh,
            trend,
            max_theta_rad,
            linear,
        }
    }

    pub fn incident_side(&self) -> Side {
        self.component.incident_side()
    }

    /// Largest measured incident theta, from the normal of the incident side (rad).
    pub fn max_measured_theta_rad(&self) -> f64 {
        self.max_theta_rad
    }

    /// Linear trend in theta through the last two trend points, for extrapolation.
    fn trend_at(&self, theta: f64) -> (f64, f64) {
        (
            self.trend.0.eval(theta).max(0.0),
            self.trend.1.eval(theta).max(0.0),
        )
    }

    fn part(
        &self,
        node: usize,
        weight: f64,
        query: &Direction,
        pre: Rotation3<f64>,
    ) -> (usize, f64, Map3) {
        let n = &self.nodes[node];
        let q = frame::apply(pre.matrix(), query);
        let r = frame::rotation_between(
            &specular(self.component, &q),
            &specular(self.component, &n.incident),
        );
        (n.scan, weight, n.transform.map() * (r * pre))
    }

    /// The blend for an incident direction (towards the source, on the incident side).
    pub fn blend(&self, incident: &Direction) -> Blend {
        let theta = theta_from_normal(incident);
        let mut parts = Vec::new();
        let mut extrapolated = false;
        match &self.mesh {
            Mesh::Line(line) => {
                let pos = line.partition_point(|(t, _)| *t <= theta);
                let align = |node: usize| {
                    let s = &self.scans[self.nodes[node].scan];
                    frame::about_normal((s.incident.phi_deg() - incident.phi_deg()).to_radians())
                };
                if pos == 0 || pos >= line.len() {
                    let node = if pos == 0 {
                        line[0].1
                    } else {
                        line[line.len() - 1].1
                    };
                    extrapolated = theta > self.max_measured_theta_rad() + 1e-9;
                    parts.push(self.part(node, 1.0, incident, align(node)));
                } else {
                    let (ta, na) = line[pos - 1];
                    let (tb, nb) = line[pos];
                    let w = if tb > ta {
                        (theta - ta) / (tb - ta)
                    } else {
                        0.0
                    };
                    parts.push(self.part(na, 1.0 - w, incident, align(na)));
                    if w > 0.0 {
                        parts.push(self.part(nb, w, incident, align(nb)));
                    }
                }
            }
            Mesh::Triangles(tri) => {
                use spade::FloatTriangulation;
                let (u, v) = to_disk(incident);
                let p = spade::Point2::new(u, v);
                let mut weights = Vec::new();
                tri.barycentric().get_weights(p, &mut weights);
                if weights.is_empty() {
                    extrapolated = true;
                    weights = nearest_on_hull(tri, p);
                }
                for (h, w) in weights {
                    if w > 1e-12 {
                        parts.push(self.part(h.index(), w, incident, Rotation3::identity()));
                    }
                }
            }
        }
        let blended_residual_total: f64 = parts
            .iter()
            .map(|(k, w, _)| w * self.scans[*k].residual_total)
            .sum();
        let mut residual_total = blended_residual_total;
        let mut peak_fraction: f64 = parts
            .iter()
            .map(|(k, w, _)| w * self.scans[*k].peak.map_or(0.0, |p| p.fraction))
            .sum();
        let with_peak: Vec<(f64, f64)> = parts
            .iter()
            .filter_map(|(k, w, _)| self.scans[*k].peak.map(|p| (*w, p.sigma_rad)))
            .collect();
        let wsum: f64 = with_peak.iter().map(|p| p.0).sum();
        let sigma = if wsum > 0.0 {
            with_peak.iter().map(|(w, s)| w * s).sum::<f64>() / wsum
        } else {
            0.0
        };
        // The blend is linear between scans; the trend curve knows how totals bend with theta.
        // Correct by the ratio of the curve at this theta to the same blend of the curve at
        // the scans' thetas (beyond the data this continues the curve from the hull).
        let (mut r_blend, mut f_blend) = (0.0, 0.0);
        for (k, w, _) in &parts {
            let (r, f) = self.trend_at(theta_from_normal(&self.scans[*k].incident));
            r_blend += w * r;
            f_blend += w * f;
        }
        let (r_here, f_here) = self.trend_at(theta);
        if r_blend > 1e-12 {
            residual_total *= r_here / r_blend;
        }
        if f_blend > 1e-12 {
            peak_fraction *= f_here / f_blend;
        } else if extrapolated {
            peak_fraction = 0.0;
        }
        let intrinsic = match self.beam_sigma_rad {
            Some(b) => (sigma * sigma - b * b).max(0.0).sqrt(),
            None => sigma,
        };
        let residual_total = residual_total.max(0.0);
        Blend {
            parts,
            peak_fraction: peak_fraction.max(0.0),
            peak_sigma_rad: intrinsic,
            peak_measured_sigma_rad: sigma,
            residual_total,
            residual_scale: if blended_residual_total > 0.0 {
                residual_total / blended_residual_total
            } else {
                1.0
            },
            specular: specular(self.component, incident),
            extrapolated,
        }
    }

    /// The blended residual (no peak, before scaling to the blend's total) at an exit direction.
    pub fn residual_raw(&self, blend: &Blend, exit: &Direction) -> f64 {
        let e = exit.vector();
        blend
            .parts
            .iter()
            .map(|(k, w, m)| {
                let (u, v) = grid::to_disk_xyz(&(m * e));
                w * self.linear_residual(*k).sample(u, v)
            })
            .sum()
    }

    /// Scan `k`'s residual raster in BSDF units.
    fn linear_residual(&self, k: usize) -> &DiskGrid {
        self.linear.get(k).unwrap_or(&self.scans[k].residual)
    }

    /// The BSDF (1/sr) for a pair of directions, peak included (as measured, beam and all).
    pub fn evaluate(&self, incident: &Direction, exit: &Direction) -> f64 {
        self.evaluate_blended(&self.blend(incident), exit)
    }

    /// `evaluate` with the incident direction's blend made once, for many exit directions.
    pub fn evaluate_blended(&self, b: &Blend, exit: &Direction) -> f64 {
        let residual = self.residual_raw(b, exit) * b.residual_scale;
        let peak = if b.peak_fraction > 0.0 && b.peak_measured_sigma_rad > 0.0 {
            let p = peak::Peak {
                fraction: b.peak_fraction,
                sigma_rad: b.peak_measured_sigma_rad,
                background_per_sr: 0.0,
                points_used: 0,
            };
            p.value_per_sr(&b.specular, b.specular.angle_to_deg(exit).to_radians())
        } else {
            0.0
        };
        residual + peak
    }
}

/// Barycentric weights of the point of the hull boundary nearest to `p`.
fn nearest_on_hull(
    tri: &spade::DelaunayTriangulation<spade::Point2<f64>>,
    p: spade::Point2<f64>,
) -> Vec<(spade::handles::FixedVertexHandle, f64)> {
    use spade::Triangulation;
    let mut best: Option<(f64, Vec<(spade::handles::FixedVertexHandle, f64)>)> = None;
    let at = |q: spade::Point2<f64>| Vector2::new(q.x, q.y);
    let p = at(p);
    for e in tri.convex_hull() {
        let [a, b] = e.vertices();
        let pa = at(a.position());
        let ab = at(b.position()) - pa;
        let len2 = ab.norm_squared();
        let t = if len2 > 0.0 {
            ((p - pa).dot(&ab) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d2 = (p - (pa + t * ab)).norm_squared();
        if best.as_ref().is_none_or(|(b, _)| d2 < *b) {
            best = Some((d2, vec![(a.fix(), 1.0 - t), (b.fix(), t)]));
        }
    }
    match best {
        Some((_, w)) => w,
        // A single vertex (or none): it is the nearest.
        None => tri
            .vertices()
            .next()
            .map(|v| vec![(v.fix(), 1.0)])
            .unwrap_or_default(),
    }
}

/// Held-out interpolation error of a component's scans.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HoldoutError {
    pub points: usize,
    /// Median and 95th percentile of |model - reading| / (|reading| + 2 f0), in percent.
    pub median_pct: f64,
    pub p95_pct: f64,
}

/// One scan in the fit report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScanReport {
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    pub points: usize,
    pub peak_fraction: Option<f64>,
    pub peak_fwhm_deg: Option<f64>,
    /// The model's total at this incidence against the readings integrated directly.
    pub model_total: f64,
    pub measured_total: f64,
    /// How much of the exit hemisphere the scan reads.
    pub coverage: ingest::Coverage,
    /// The estimated error of the model's total at this incidence (from the readings: their
    /// cross-validation and the noise model), when estimated.
    pub total_error_estimate: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitReport {
    pub component: Component,
    pub band: SpectralBand,
    pub symmetry: SymmetryReport,
    pub floor_per_sr: f64,
    pub holdout: Option<HoldoutError>,
    pub scans: Vec<ScanReport>,
    pub negative_readings: usize,
    /// Physical bounds the readings break (a total above 1, transmission and reflection at
    /// one incidence above 1).
    pub faults: Vec<ingest::MeasurementFault>,
    /// The noise model the uncertainty was estimated with.
    pub noise: Option<uncertainty::NoiseModel>,
    /// Where the model is least certain: the Klems exit patches of measured incidences with
    /// the largest estimated flux error, largest first.
    pub least_certain: Vec<uncertainty::Uncertain>,
}

/// A fitted sample: one interpolant per measured component.
#[derive(Debug, Clone)]
pub struct Model {
    pub sample_name: Option<String>,
    /// The scans' header metadata (first value of each key), carried into the files made
    /// from the model (e.g. `manufacturer`, `product_name`, `thickness_mm`, `device_type`).
    pub metadata: Vec<(String, String)>,
    pub interpolants: Vec<Interpolant>,
    /// The physical bounds its readings broke (the fit reports' faults, every component's):
    /// a file made from the model is not certified while any is here.
    pub faults: Vec<ingest::MeasurementFault>,
    /// Per measured scan (of the detector bands), the estimated error of its model per Klems
    /// exit patch.
    pub uncertainty: Vec<uncertainty::ScanUncertainty>,
}

impl Model {
    /// The first metadata value under `key`.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

impl Model {
    /// The Visible band's interpolant of a component: what Radiance's files hold.
    pub fn interpolant(&self, c: Component) -> Option<&Interpolant> {
        self.interpolant_in(SpectralBand::Visible, c)
    }

    pub fn interpolant_in(&self, band: SpectralBand, c: Component) -> Option<&Interpolant> {
        self.interpolants
            .iter()
            .find(|i| i.band == band && i.component == c)
    }

    /// The interpolants of one band, in the model's order.
    pub fn in_band(&self, band: SpectralBand) -> impl Iterator<Item = &Interpolant> {
        self.interpolants.iter().filter(move |i| i.band == band)
    }

    /// The bands the model holds, in order.
    pub fn bands(&self) -> Vec<SpectralBand> {
        let mut b: Vec<SpectralBand> = self.interpolants.iter().map(|i| i.band).collect();
        b.sort();
        b.dedup();
        b
    }
}

/// The noise floor of a component's readings: the spread of its negative readings, or a tiny
/// fraction of its largest reading when none are negative.
pub(crate) fn noise_floor(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let max = values.clone().fold(0.0f64, |a, v| a.max(v.abs()));
    let neg: Vec<f64> = values.filter(|v| *v < 0.0).collect();
    let rms = if neg.len() >= 5 {
        (neg.iter().map(|v| v * v).sum::<f64>() / neg.len() as f64).sqrt()
    } else {
        0.0
    };
    rms.max(1e-9 * max).max(1e-12)
}

/// Adds to each transmission and reflection report of one band and incident side the
/// incidences where the two sum above 1 (beyond [`ingest::BOUND_MARGIN`]), each with its peak
/// taken as fitted ([`ingest::total_faults`] says why).
fn energy_faults(reports: &mut [FitReport]) {
    let mut found: Vec<(usize, ingest::MeasurementFault)> = Vec::new();
    for (ti, t) in reports.iter().enumerate() {
        if !t.component.is_transmission() || t.band.is_colour_channel() {
            continue;
        }
        let side = t.component.incident_side();
        let Some((ri, r)) = reports
            .iter()
            .enumerate()
            .find(|(_, r)| r.band == t.band && r.component == Component::from_sides(side, side))
        else {
            continue;
        };
        for ts in &t.scans {
            let fault = r.scans.iter().find_map(|rs| {
                ingest::energy_fault(
                    (ts.theta_in_deg, ts.phi_in_deg, ts.model_total),
                    (rs.theta_in_deg, rs.phi_in_deg, rs.model_total),
                )
            });
            if let Some(fault) = fault {
                found.push((ti, fault.clone()));
                found.push((ri, fault));
            }
        }
    }
    for (k, f) in found {
        reports[k].faults.push(f);
    }
}

/// Fits every component of a measurement set.
pub fn fit(
    set: &MeasurementSet,
    settings: &FitSettings,
) -> Result<(Model, Vec<FitReport>), FitError> {
    if set.scans.is_empty() {
        return Err(FitError::Empty);
    }
    let mut interpolants = Vec::new();
    let mut uncertainties: Vec<uncertainty::ScanUncertainty> = Vec::new();
    let mut reports = Vec::new();
    // One interpolant per band and component: a Solar scan never shapes a Visible table.
    let groups: Vec<(SpectralBand, Component)> = set
        .bands()
        .into_iter()
        .flat_map(|b| {
            set.components()
                .into_iter()
                .filter(move |c| set.scans.iter().any(|s| s.band == b && s.component == *c))
                .map(move |c| (b, c))
        })
        .collect();
    for (band, component) in groups {
        let mut readings: Vec<(Direction, Vec<(Direction, f64)>)> = Vec::new();
        // The index in the set of each scan read.
        let mut scan_index: Vec<usize> = Vec::new();
        for (k, s) in set
            .scans
            .iter()
            .enumerate()
            .filter(|(_, s)| s.band == band && s.component == component)
        {
            let bad = |m: String| FitError::BadScan {
                scan: k,
                theta_deg: s.theta_in_deg,
                phi_deg: s.phi_in_deg,
                message: m,
            };
            let inc = s.incident().map_err(|e| bad(e.to_string()))?;
            if inc.side() != Some(component.incident_side()) {
                return Err(FitError::MixedSides { component });
            }
            let pts = s.exit_readings();
            if pts.is_empty() {
                return Err(bad("no usable readings".into()));
            }
            readings.push((inc, pts));
            scan_index.push(k);
        }
        let floor = noise_floor(readings.iter().flat_map(|(_, p)| p.iter().map(|x| x.1)));
        let scale = Scale {
            floor,
            asinh: settings.asinh,
        };
        // The beam, the noise and its floor, as the component's first scan states them.
        let first_scan = set
            .scans
            .iter()
            .find(|s| s.band == band && s.component == component);
        let beam_fwhm = settings.beam_fwhm_deg.or_else(|| {
            first_scan
                .and_then(|s| s.metadata.iter().find(|(k, _)| k == "beam_fwhm_deg"))
                .and_then(|(_, v)| v.parse().ok())
        });
        let beam_sigma_rad = beam_fwhm.map(|f: f64| (f / 2.354_820_045).to_radians());
        let (built, triangulations): (Vec<ScanModel>, Vec<_>) = readings
            .par_iter()
            .map(|(inc, pts)| {
                build_scan_triangulated(
                    component,
                    *inc,
                    pts,
                    scale,
                    settings.grid_n,
                    &settings.peak,
                )
            })
            .unzip();
        // The uncertainty of each scan's model, with the noise model the scans state or, when
        // they do not, one estimated from the readings' own cross-validation.
        let (noise, scan_uncertainty) = if band.is_colour_channel() {
            (None, Vec::new())
        } else {
            let stated =
                first_scan.and_then(|s| uncertainty::NoiseModel::stated(&s.metadata, floor));
            let noise = stated.unwrap_or_else(|| {
                let misses: Vec<(f64, f64)> = triangulations
                    .par_iter()
                    .flat_map_iter(|tri| {
                        use spade::Triangulation;
                        let values: Vec<f64> = tri.vertices().map(|v| v.data().value[2]).collect();
                        uncertainty::misses(tri, 2).into_iter().zip(values)
                    })
                    .collect();
                uncertainty::NoiseModel {
                    scale_relative: first_scan
                        .map_or(0.0, |s| uncertainty::NoiseModel::stated_scale(&s.metadata)),
                    ..uncertainty::NoiseModel::estimated(&misses, floor)
                }
            });
            let basis = crate::klems::KlemsBasis::full();
            let cells = uncertainty::CellPatches::full(component.exit_side());
            let u: Vec<uncertainty::ScanUncertainty> = triangulations
                .par_iter()
                .zip(&built)
                .map(|(tri, m)| {
                    uncertainty::estimate(tri, m, component, band, &noise, (&basis, cells))
                })
                .collect();
            (Some(noise), u)
        };
        drop(triangulations);
        let holdout = (settings.holdout_every >= 2)
            .then(|| holdout_error(component, &readings, scale, settings))
            .flatten();
        // Readings outside the peak cores, for the symmetry tests.
        let off_peak: Vec<Vec<(Direction, f64)>> = readings
            .iter()
            .zip(&built)
            .map(|((inc, pts), m)| {
                let in_core = peak_core(component, inc, m);
                pts.iter().filter(|(d, _)| !in_core(d)).copied().collect()
            })
            .collect();
        let mut sym = symmetry::detect(
            &built,
            &off_peak,
            scale,
            holdout.map_or(2.0, |h| h.median_pct),
        );
        let wanted = settings.symmetry.unwrap_or(sym.detected);
        let (used, note) = symmetry::usable(wanted, &sym);
        sym.used = used;
        sym.forced = settings.symmetry.is_some();
        sym.note = note;
        let mut scan_uncertainty = scan_uncertainty;
        for (_, members) in symmetry::groups(&built, used) {
            let members: Vec<usize> = members.iter().map(|m| m.0).collect();
            uncertainty::pool(&mut scan_uncertainty, &members);
        }
        // Each scan's coverage of its exit hemisphere; an isotropic sample mirrors a scan in
        // its plane of incidence, so the readings' images count as read.
        let coverages: Vec<ingest::Coverage> = readings
            .iter()
            .map(|(inc, pts)| {
                let exits: Vec<Direction> = pts.iter().map(|p| p.0).collect();
                let mirror = (used == Symmetry::Isotropic).then(|| inc.phi_deg());
                ingest::coverage(&exits, component.exit_side(), mirror)
            })
            .collect();
        if !settings.partial
            && let Some((k, c)) = coverages
                .iter()
                .enumerate()
                .find(|(k, c)| !c.is_complete() && !set.scans[scan_index[*k]].partial)
        {
            let s = &set.scans[scan_index[k]];
            return Err(FitError::Incomplete {
                scan: scan_index[k],
                component,
                theta_deg: s.theta_in_deg,
                phi_deg: s.phi_in_deg,
                coverage: *c,
            });
        }
        let klems_full = crate::klems::KlemsBasis::full();
        // A patch's model mean: the residual by quadrature over the patch, a peak by the share
        // of its Gaussian in the patch, as the Klems table takes it (a quadrature's few points
        // miss a sub-degree peak, or land on its centre).
        let quadrature: Vec<Vec<(Direction, f64)>> = (0..klems_full.len())
            .map(|o| {
                let patch = crate::klems::PatchIndex(o);
                crate::klems::patch_quadrature(&klems_full, patch, 3, component.exit_side())
            })
            .collect();
        let peak_shares: Vec<Vec<(usize, f64)>> = built
            .iter()
            .map(|m| {
                let mut shares = Vec::new();
                if let Some(p) = m.peak {
                    let s = specular(component, &m.incident);
                    let side = component.exit_side();
                    crate::klems::peak_fractions(&klems_full, &s, p.sigma_rad, side, &mut shares);
                    for (_, f) in &mut shares {
                        *f *= p.fraction;
                    }
                }
                shares
            })
            .collect();
        let lambdas = klems_full.lambdas_sr();
        let patch_mean = |k: usize, o: usize| -> f64 {
            let residual: f64 = quadrature[o]
                .iter()
                .map(|(d, w)| w * built[k].residual_at(scale, d))
                .sum();
            let peak = peak_shares[k]
                .iter()
                .find(|(p, _)| *p == o)
                .map_or(0.0, |(_, flux)| flux / lambdas[o]);
            residual + peak
        };
        // The beam reference's error scales every reading of a scan alike: added after the
        // pooling, which averages the readings' own noise and not a scale they share.
        let reference_error = noise.map_or(0.0, |n| n.scale_relative);
        if reference_error > 0.0 {
            for (k, u) in scan_uncertainty.iter_mut().enumerate() {
                u.add_scale_error(reference_error, built[k].total(), |o| patch_mean(k, o));
            }
        }
        let scan_reports: Vec<ScanReport> = built
            .iter()
            .zip(&coverages)
            .enumerate()
            .map(|(k, (m, c))| ScanReport {
                theta_in_deg: m.incident.theta_deg(),
                phi_in_deg: m.incident.phi_deg(),
                points: m.points,
                peak_fraction: m.peak.map(|p| p.fraction),
                peak_fwhm_deg: m.peak.map(|p| p.sigma_rad.to_degrees() * 2.354_820_045),
                model_total: m.total(),
                measured_total: m.measured_total,
                coverage: *c,
                total_error_estimate: scan_uncertainty.get(k).map(|u| u.total_error(&klems_full)),
            })
            .collect();
        let least_certain =
            uncertainty::least_certain(&scan_uncertainty, patch_mean, &klems_full, 5);
        uncertainties.extend(scan_uncertainty);
        let negative_readings = readings
            .iter()
            .flat_map(|(_, p)| p)
            .filter(|p| p.1 < 0.0)
            .count();
        // Colour: X and Z over Y's geometry, when every scan of the group read them.
        let colour: Vec<(SpectralBand, Vec<ScanModel>)> = if band == SpectralBand::Visible {
            colour_channels(set, component, &readings, &built, scale)
        } else {
            Vec::new()
        };
        let canonical = symmetry::fold(built, used, scale, component.exit_side());
        interpolants.push(Interpolant::new(
            component,
            band,
            used,
            scale,
            beam_sigma_rad,
            canonical,
        ));
        let report = FitReport {
            component,
            band,
            symmetry: sym,
            floor_per_sr: floor,
            holdout,
            faults: if band.is_colour_channel() {
                Vec::new()
            } else {
                let totals = scan_reports.iter().filter_map(|r: &ScanReport| {
                    ingest::total_faults(
                        (r.theta_in_deg, r.phi_in_deg),
                        r.measured_total,
                        r.model_total,
                    )
                });
                let stated_floor = first_scan.and_then(|s| ingest::StatedFloor::of(&s.metadata));
                let below = stated_floor.iter().flat_map(|f| {
                    readings
                        .iter()
                        .zip(&scan_reports)
                        .filter_map(|((_, pts), r)| {
                            ingest::negative_fault((r.theta_in_deg, r.phi_in_deg), pts, f)
                        })
                });
                totals.chain(below).collect()
            },
            scans: scan_reports,
            negative_readings,
            noise,
            least_certain,
        };
        reports.push(report.clone());
        for (channel, models) in colour {
            let mut r = report.clone();
            r.band = channel;
            // The bounds are Y's (a colour channel's total is not a fraction of the light).
            r.faults.clear();
            for (sr, m) in r.scans.iter_mut().zip(&models) {
                sr.peak_fraction = m.peak.map(|p| p.fraction);
                sr.model_total = m.total();
                sr.measured_total = m.measured_total;
            }
            let canonical = symmetry::fold(models, used, scale, component.exit_side());
            interpolants.push(Interpolant::new(
                component,
                channel,
                used,
                scale,
                beam_sigma_rad,
                canonical,
            ));
            reports.push(r);
        }
    }
    energy_faults(&mut reports);
    let mut faults: Vec<ingest::MeasurementFault> = Vec::new();
    for f in reports.iter().flat_map(|r| &r.faults) {
        if !faults.contains(f) {
            faults.push(f.clone());
        }
    }
    Ok((
        Model {
            sample_name: set.sample_name.clone(),
            metadata: {
                let mut m: Vec<(String, String)> = Vec::new();
                for (k, v) in set.scans.iter().flat_map(|s| &s.metadata) {
                    if !m.iter().any(|(mk, _)| mk == k) {
                        m.push((k.clone(), v.clone()));
                    }
                }
                m
            },
            interpolants,
            faults,
            uncertainty: uncertainties,
        },
        reports,
    ))
}

/// Is an exit direction inside a scan's peak core (5 sigma of its fitted peak, at least 2
/// degrees; only the specular direction itself without a peak)? The symmetry tests and the
/// colour channels leave it out.
fn peak_core(
    component: Component,
    incident: &Direction,
    m: &ScanModel,
) -> impl Fn(&Direction) -> bool {
    let s = specular(component, incident);
    let core = m
        .peak
        .map_or(0.0, |p| (5.0 * p.sigma_rad.to_degrees()).max(2.0));
    move |d| d.angle_to_deg(&s) <= core
}

/// The X and Z channels of a colorimetric group of scans, as scan models on Y's geometry: each
/// scan's Y model with its peak scaled by the X / Y (or Z / Y) of the readings in the peak's core
/// and its residual by that of the readings outside it. So the channels share the peak's
/// position and width and the symmetry with Y, and each scan keeps its own chromaticity (a
/// neutral opening beside a coloured yarn). Empty unless every scan read X and Z.
fn colour_channels(
    set: &MeasurementSet,
    component: Component,
    readings: &[(Direction, Vec<(Direction, f64)>)],
    built: &[ScanModel],
    scale: Scale,
) -> Vec<(SpectralBand, Vec<ScanModel>)> {
    let scans: Vec<&crate::measure::IncidentScan> = set
        .scans
        .iter()
        .filter(|s| s.band == SpectralBand::Visible && s.component == component)
        .collect();
    if scans.len() != readings.len()
        || scans
            .iter()
            .any(|s| s.colorimetry != crate::measure::Colorimetry::CieXyz)
    {
        return Vec::new();
    }
    let channels = [(SpectralBand::CieX, 0), (SpectralBand::CieZ, 1)];
    let mut out: Vec<(SpectralBand, Vec<ScanModel>)> =
        channels.iter().map(|(b, _)| (*b, Vec::new())).collect();
    for (k, s) in scans.iter().enumerate() {
        let (incident, y) = (&readings[k].0, &readings[k].1);
        let in_core = peak_core(component, incident, &built[k]);
        let core_of = |v: &[(Direction, f64)]| -> (f64, Vec<(Direction, f64)>) {
            let core = v.iter().filter(|(d, _)| in_core(d)).map(|(_, x)| x).sum();
            (
                core,
                v.iter().filter(|(d, _)| !in_core(d)).copied().collect(),
            )
        };
        let (core_y, off_y) = core_of(y);
        for (&(_, ch), (_, models)) in channels.iter().zip(out.iter_mut()) {
            let Some(values) = s.channel_readings(ch).filter(|v| v.len() == y.len()) else {
                return Vec::new();
            };
            let (core_c, off_c) = core_of(&values);
            let ratio = |c: f64, y: f64| (y > 0.0 && c.is_finite()).then(|| c / y);
            let whole =
                ratio(scan::trapezoid_total(&values), scan::trapezoid_total(y)).unwrap_or(1.0);
            let residual = ratio(scan::trapezoid_total(&off_c), scan::trapezoid_total(&off_y))
                .unwrap_or(whole);
            let peak = ratio(core_c, core_y).unwrap_or(residual);
            let mut m = built[k].clone();
            if let Some(p) = m.peak.as_mut() {
                p.fraction *= peak;
                p.background_per_sr *= residual;
            }
            for v in m.residual.values.iter_mut() {
                *v = scale.forward(scale.back(f64::from(*v)) * residual) as f32;
            }
            m.residual_total *= residual;
            m.measured_total = scan::trapezoid_total(&values);
            models.push(m);
        }
    }
    out
}

/// Fits each scan without every n-th reading and predicts those.
fn holdout_error(
    component: Component,
    readings: &[(Direction, Vec<(Direction, f64)>)],
    scale: Scale,
    settings: &FitSettings,
) -> Option<HoldoutError> {
    let n = settings.holdout_every;
    let mut errors: Vec<f64> = readings
        .par_iter()
        .flat_map_iter(|(inc, pts)| {
            let kept: Vec<(Direction, f64)> = pts
                .iter()
                .enumerate()
                .filter(|(k, _)| k % n != n / 2)
                .map(|(_, p)| *p)
                .collect();
            let model = build_scan(
                component,
                *inc,
                &kept,
                scale,
                settings.grid_n,
                &settings.peak,
            );
            pts.iter()
                .enumerate()
                .filter(|(k, _)| k % n == n / 2)
                .map(|(_, (d, v))| {
                    100.0 * (model.value_at(component, scale, d) - v).abs()
                        / (v.abs() + 2.0 * scale.floor)
                })
                .collect::<Vec<_>>()
        })
        .collect();
    if errors.is_empty() {
        return None;
    }
    errors.sort_by(f64::total_cmp);
    let q = |f: f64| errors[((errors.len() - 1) as f64 * f).round() as usize];
    Some(HoldoutError {
        points: errors.len(),
        median_pct: q(0.5),
        p95_pct: q(0.95),
    })
}

#[cfg(test)]
mod tests;
