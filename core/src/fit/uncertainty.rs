//! How far the model may be from the sample, per exit region of each scan, from the readings
//! themselves: what a lab reads to decide where to measure again, and what adaptive scans steer
//! by.
//!
//! The regions are the Klems full basis's 145 exit patches, what a Klems file holds. Per patch
//! two parts, both of the model's projected-solid-angle mean over the patch (1/sr):
//!
//! - **Interpolation** (signed): local cross-validation. Each reading is predicted from its
//!   Delaunay neighbours alone (the least-squares plane through them); the miss, d = prediction -
//!   reading, is what linear interpolation makes of the curvature at twice the spacing. For a
//!   quadratic with Hessian H on a mesh of spacing h the plane through a ring of neighbours misses
//!   by h^2 tr(H) / 4, and linear interpolation over the mesh's own triangles errs on average by
//!   h^2 tr(H) / 16, a quarter of it ([`INTERPOLATION_SHARE`]), with the same sign. The misses'
//!   noise averages out over a patch; their curvature does not. A reading far above what its
//!   neighbours predict stands on a feature narrower than the spacing (a fine weave's star
//!   arm), which the model spreads over the reading's triangles or misses between readings;
//!   its miss counts whole, as a random error, not a quarter of it with its sign.
//! - **Noise** (a standard deviation): the instrument's noise model (relative and additive,
//!   [`NoiseModel`]) carried through the interpolation: the patch mean is a weighted sum of the
//!   readings, and its variance the sum of the squared weights times each reading's variance.
//!   Every reading of a scan is divided by one beam reference, whose error (where the scans
//!   state it) scales the patch and the total alike: it adds in quadrature, after the pooling
//!   of folded scans, which share it.
//!
//! A fitted peak adds the difference between its flux and what it adds to the readings'
//! integral, in the patch its direction falls into. The hemispherical total's error adds the
//! patches' interpolation errors (one sign, mostly) and its own noise (each reading's weight in
//! the total times its noise, in quadrature).

use super::grid::{DiskTriangulation, from_disk};
use super::scan::{ScanModel, specular, triangulation_total};
use crate::band::SpectralBand;
use crate::component::Component;
use crate::geom::{Direction, Side};
use crate::klems::{KlemsBasis, PatchIndex};
use serde::Serialize;

/// The share of a reading's cross-validation miss that the interpolant between readings makes
/// on average (a quarter: see the module's text).
pub const INTERPOLATION_SHARE: f64 = 0.25;

/// A reading this share above what its neighbours predict is on an unresolved feature.
const UNRESOLVED_MISS: f64 = 0.5;

/// Cells per side of the raster the patch means are taken on.
const CELLS: usize = 128;

/// An instrument's noise: a reading of true value f scatters by sqrt((relative f)^2 + floor^2),
/// and every reading of a scan shares one scale error, its beam reference's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NoiseModel {
    pub relative: f64,
    pub floor_per_sr: f64,
    /// The beam reference's relative standard error (`reference_relative_error` in the scans'
    /// metadata; 0 where none is stated): every reading of a scan is divided by the reference,
    /// so this scales a total and a patch's mean alike and no number of readings averages it.
    pub scale_relative: f64,
    /// The relative part stated by the scans (`noise_relative` in their metadata: a virtual
    /// scan's, or a calibration's that read the beam several times), or estimated from the
    /// readings.
    pub stated: bool,
}

/// A noise figure the scans' metadata states under `key`: a finite number, 0 or more.
pub(crate) fn stated_noise(metadata: &[(String, String)], key: &str) -> Option<f64> {
    metadata
        .iter()
        .find(|(k, _)| k == key)
        .and_then(|(_, v)| v.parse().ok())
        .filter(|v: &f64| v.is_finite() && *v >= 0.0)
}

impl NoiseModel {
    pub fn sigma_per_sr(&self, f: f64) -> f64 {
        (self.relative * f).hypot(self.floor_per_sr)
    }

    /// What the scans' metadata states, if it states the relative part; the floor is the
    /// stated `noise_floor_per_sr` or, when none is, `readings_floor` (the readings' own: a
    /// calibration states its dark noise at a normal exit, which grows towards grazing, and
    /// the readings' negative side shows it as it is).
    pub fn stated(metadata: &[(String, String)], readings_floor: f64) -> Option<NoiseModel> {
        Some(NoiseModel {
            relative: stated_noise(metadata, "noise_relative")?,
            floor_per_sr: stated_noise(metadata, "noise_floor_per_sr").unwrap_or(readings_floor),
            scale_relative: NoiseModel::stated_scale(metadata),
            stated: true,
        })
    }

    /// The beam reference's error the scans' metadata states (`reference_relative_error`), 0
    /// where none is: a scale error whether the rest of the noise is stated or estimated.
    pub fn stated_scale(metadata: &[(String, String)]) -> f64 {
        stated_noise(metadata, "reference_relative_error").unwrap_or(0.0)
    }

    /// Estimated from cross-validation misses (d, reading) and the noise floor: the floor is the
    /// readings' own (the spread of the negative ones), the relative part the misses' median
    /// relative size where the readings stand well above the floor, less what the neighbours'
    /// noise adds to a miss. Curvature left in the misses makes it an overestimate.
    pub fn estimated(misses: &[(f64, f64)], floor_per_sr: f64) -> NoiseModel {
        let mut rel: Vec<f64> = misses
            .iter()
            .filter(|(_, f)| *f > 20.0 * floor_per_sr)
            .map(|(d, f)| (d / f).abs())
            .collect();
        rel.sort_by(f64::total_cmp);
        // |N(0, s)| has median 0.6745 s; a miss holds the reading's noise and about a sixth of
        // each of its ~6 neighbours' (the plane's weights), so s = sigma sqrt(1 + 1/6).
        let relative = rel
            .get(rel.len() / 2)
            .map_or(0.0, |m| m / 0.6745 / (1.0 + 1.0 / 6.0f64).sqrt());
        NoiseModel {
            relative,
            floor_per_sr,
            scale_relative: 0.0,
            stated: false,
        }
    }
}

/// The estimated error of one scan's model, per Klems full exit patch on its exit side.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanUncertainty {
    pub component: Component,
    pub band: SpectralBand,
    pub incident: Direction,
    /// Per patch: the interpolation error of the model's mean (signed: model - sample), 1/sr.
    pub bias_per_sr: Vec<f32>,
    /// Per patch: the standard deviation of the noise in the model's mean, 1/sr.
    pub sigma_per_sr: Vec<f32>,
    /// The standard deviation of the noise in the hemispherical total. Not the patches' in
    /// quadrature: a reading shares its noise among the patches its triangles reach, most of
    /// all on a sparse grid, and in the total those shares add before they are squared.
    pub total_sigma: f32,
}

impl ScanUncertainty {
    /// The estimated error of patch `o`'s mean: bias and noise in quadrature, 1/sr.
    pub fn patch_error_per_sr(&self, o: usize) -> f64 {
        (self.bias_per_sr[o] as f64).hypot(self.sigma_per_sr[o] as f64)
    }

    /// The estimated error of the hemispherical total: the patches' interpolation errors
    /// summed with their projected solid angles, and the total's noise.
    pub fn total_error(&self, basis: &KlemsBasis) -> f64 {
        let bias: f64 = self
            .bias_per_sr
            .iter()
            .zip(&basis.lambdas_sr())
            .map(|(b, l)| *b as f64 * l)
            .sum();
        bias.hypot(self.total_sigma as f64)
    }

    /// Adds one scale error `relative` shared by every reading (the beam reference's) to the
    /// noise of the hemispherical total `total` and of each patch's mean, `mean_per_sr(o)`, in
    /// quadrature with the readings' own.
    pub fn add_scale_error(
        &mut self,
        relative: f64,
        total: f64,
        mean_per_sr: impl Fn(usize) -> f64,
    ) {
        if relative.is_nan() || relative <= 0.0 {
            return;
        }
        self.total_sigma = (self.total_sigma as f64).hypot(relative * total) as f32;
        for (o, s) in self.sigma_per_sr.iter_mut().enumerate() {
            *s = (*s as f64).hypot(relative * mean_per_sr(o)) as f32;
        }
    }

    /// The patches' noise in quadrature: the total's noise as model files of version 3 kept
    /// it, which counted a reading shared by several patches as independent in each.
    pub fn patches_in_quadrature(sigma_per_sr: &[f32], basis: &KlemsBasis) -> f32 {
        sigma_per_sr
            .iter()
            .zip(&basis.lambdas_sr())
            .map(|(s, l)| (*s as f64 * l).powi(2))
            .sum::<f64>()
            .sqrt() as f32
    }
}

/// Pools the uncertainties of scans a symmetry averages into one model (`symmetry::fold`): at
/// each member's incidence the model is the members' mean, so its noise is theirs in quadrature
/// over their number (per patch, each member's over the root of the number: the patches of
/// rotated members are not each other's). The interpolation errors, alike in the images of one
/// sample, stay each member's own.
pub fn pool(uncertainties: &mut [ScanUncertainty], members: &[usize]) {
    let k = members.len();
    if k < 2 || members.iter().any(|&i| i >= uncertainties.len()) {
        return;
    }
    let total_sigma = (members
        .iter()
        .map(|&i| (uncertainties[i].total_sigma as f64).powi(2))
        .sum::<f64>()
        .sqrt()
        / k as f64) as f32;
    let per_patch = 1.0 / (k as f32).sqrt();
    for &i in members {
        let u = &mut uncertainties[i];
        u.total_sigma = total_sigma;
        for s in &mut u.sigma_per_sr {
            *s *= per_patch;
        }
    }
}

/// Where a model is least certain: a patch of one scan, and its error in flux (the estimated
/// error of the patch's mean times its projected solid angle).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Uncertain {
    pub component: Component,
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    pub exit_theta_deg: f64,
    pub exit_phi_deg: f64,
    pub flux_error: f64,
    /// The estimated error relative to the model's mean there.
    pub relative_error: f64,
}

/// The least-squares plane through `neighbours` (x, y, value) evaluated at the origin; `None`
/// when they do not span a plane.
fn plane_at_origin(neighbours: &[(f64, f64, f64)]) -> Option<f64> {
    if neighbours.len() < 3 {
        return None;
    }
    // Normal equations of value = a + b x + c y, centred on the neighbours' mean for stability.
    let n = neighbours.len() as f64;
    let (mx, my, mv) = neighbours.iter().fold((0.0, 0.0, 0.0), |s, p| {
        (s.0 + p.0 / n, s.1 + p.1 / n, s.2 + p.2 / n)
    });
    let (mut sxx, mut sxy, mut syy, mut sxv, mut syv) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y, v) in neighbours {
        let (x, y, v) = (x - mx, y - my, v - mv);
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
        sxv += x * v;
        syv += y * v;
    }
    let det = sxx * syy - sxy * sxy;
    if det.abs() <= 1e-12 * (sxx * syy).max(1e-300) {
        return None;
    }
    let b = (sxv * syy - syv * sxy) / det;
    let c = (syv * sxx - sxv * sxy) / det;
    Some(mv - b * mx - c * my)
}

/// Per triangulation vertex (in spade's vertex order): the cross-validation miss of channel
/// `ch` (prediction from the neighbours - the value), or 0 where the neighbours span no plane.
pub(crate) fn misses<const N: usize>(tri: &DiskTriangulation<N>, ch: usize) -> Vec<f64> {
    use spade::Triangulation;
    tri.vertices()
        .map(|v| {
            let p = v.position();
            let ring: Vec<(f64, f64, f64)> = v
                .out_edges()
                .map(|e| {
                    let q = e.to();
                    (
                        q.position().x - p.x,
                        q.position().y - p.y,
                        q.data().value[ch],
                    )
                })
                .collect();
            plane_at_origin(&ring).map_or(0.0, |pred| pred - v.data().value[ch])
        })
        .collect()
}

/// Each cell's Klems exit patch on one side, the raster's cells in order (`None` beyond the
/// disk): the same for every scan of that side, so found once per fit, not once per scan.
pub(crate) struct CellPatches(Vec<Option<usize>>);

impl CellPatches {
    /// The full Klems basis's cells of `side`, found once per process: every fit and every
    /// steering call of an adaptive scan reads the same.
    pub(crate) fn full(side: Side) -> &'static CellPatches {
        static FULL: std::sync::OnceLock<[CellPatches; 2]> = std::sync::OnceLock::new();
        let [front, back] = FULL.get_or_init(|| {
            let basis = KlemsBasis::full();
            [
                CellPatches::new(&basis, Side::Front),
                CellPatches::new(&basis, Side::Back),
            ]
        });
        match side {
            Side::Front => front,
            Side::Back => back,
        }
    }

    fn new(basis: &KlemsBasis, side: Side) -> CellPatches {
        let w = 2.0 / CELLS as f64;
        let centre = |k: usize| -1.0 + (k as f64 + 0.5) * w;
        let mut patches = Vec::with_capacity(CELLS * CELLS);
        for j in 0..CELLS {
            let v = centre(j);
            for i in 0..CELLS {
                let u = centre(i);
                patches.push(
                    (u * u + v * v <= 1.0).then(|| basis.exit_patch(&from_disk(u, v, side)).0),
                );
            }
        }
        CellPatches(patches)
    }
}

/// The uncertainty of one scan's model from its triangulation (channel 1: the residual, channel
/// 2: the reading, as [`super::scan::build_scan`] makes them); `cells` of its exit side.
pub(crate) fn estimate(
    tri: &DiskTriangulation<3>,
    model: &ScanModel,
    component: Component,
    band: SpectralBand,
    noise: &NoiseModel,
    (basis, cells): (&KlemsBasis, &CellPatches),
) -> ScanUncertainty {
    use spade::Triangulation;
    let miss = misses(tri, 1);
    // A reading more than twice what its neighbours predict stands on a feature narrower than
    // the spacing (a Gaussian of sigma under 0.85 spacings): between the readings the model
    // spreads it over their triangles or misses it, by up to the miss itself, and which one
    // the readings cannot tell. Such a miss counts as a random error of its own size; only the
    // resolved ones carry a curvature, and a sign.
    let unresolved: Vec<bool> = tri
        .vertices()
        .zip(&miss)
        .map(|(v, d)| -d > UNRESOLVED_MISS * v.data().value[1].abs())
        .collect();
    let bias_at: Vec<f64> = miss
        .iter()
        .zip(&unresolved)
        .map(|(d, u)| if *u { 0.0 } else { INTERPOLATION_SHARE * d })
        .collect();
    let var_at: Vec<f64> = tri
        .vertices()
        .zip(miss.iter().zip(&unresolved))
        .map(|(v, (d, u))| {
            noise.sigma_per_sr(v.data().value[2].abs()).powi(2) + if *u { d * d } else { 0.0 }
        })
        .collect();
    let patches = basis.len();
    let mut weight = vec![0.0; patches];
    let mut bias = vec![0.0; patches];
    // Per patch, each vertex's weight in the patch's mean (summed over the patch's cells). A
    // patch holds a few dozen vertices, and the raster's next cell mostly the last ones: a
    // search from the end finds them sooner than a hash does.
    let mut share: Vec<Vec<(usize, f64)>> = vec![Vec::new(); patches];
    let w = 2.0 / CELLS as f64;
    let centre = |k: usize| -1.0 + (k as f64 + 0.5) * w;
    let mut add = |o: usize, u: f64, v: f64, terms: &[(usize, f64)]| {
        let cell = 1.0 - (u * u + v * v); // |cos theta| on equal-solid-angle cells
        weight[o] += cell;
        for &(k, l) in terms {
            bias[o] += cell * l * bias_at[k];
            match share[o].iter_mut().rev().find(|e| e.0 == k) {
                Some(e) => e.1 += cell * l,
                None => share[o].push((k, cell * l)),
            }
        }
    };
    for j in 0..CELLS {
        let v = centre(j);
        for i in 0..CELLS {
            let u = centre(i);
            let Some(o) = cells.0[j * CELLS + i] else {
                continue;
            };
            let p = spade::Point2::new(u, v);
            match tri.locate(p) {
                spade::PositionInTriangulation::OnFace(f) => {
                    let face = tri.face(f);
                    let [a, b, c] = face.vertices();
                    let (pa, pb, pc) = (a.position(), b.position(), c.position());
                    let det = (pb.x - pa.x) * (pc.y - pa.y) - (pc.x - pa.x) * (pb.y - pa.y);
                    if det.abs() < 1e-300 {
                        continue;
                    }
                    let l1 = ((pb.x - u) * (pc.y - v) - (pc.x - u) * (pb.y - v)) / det;
                    let l2 = ((pc.x - u) * (pa.y - v) - (pa.x - u) * (pc.y - v)) / det;
                    add(
                        o,
                        u,
                        v,
                        &[
                            (a.fix().index(), l1),
                            (b.fix().index(), l2),
                            (c.fix().index(), 1.0 - l1 - l2),
                        ],
                    );
                }
                // On an edge or a vertex, or beyond the readings' hull (where the model carries
                // the rim's value out): the nearest reading stands for the cell.
                _ => {
                    if let Some(n) = tri.nearest_neighbor(p) {
                        add(o, u, v, &[(n.fix().index(), 1.0)]);
                    }
                }
            }
        }
    }
    let mut bias_per_sr = vec![0f32; patches];
    let mut sigma_per_sr = vec![0f32; patches];
    // Per vertex, its weight in the hemispherical total (the patches' means times their
    // projected solid angles).
    let mut in_total = vec![0.0; var_at.len()];
    for o in 0..patches {
        if weight[o] <= 0.0 {
            continue;
        }
        bias_per_sr[o] = (bias[o] / weight[o]) as f32;
        let lambda = basis.lambda_sr(PatchIndex(o));
        let var: f64 = share[o]
            .iter()
            .map(|(k, s)| {
                in_total[*k] += lambda * s / weight[o];
                (s / weight[o]).powi(2) * var_at[*k]
            })
            .sum();
        sigma_per_sr[o] = var.sqrt() as f32;
    }
    let total_sigma = in_total
        .iter()
        .zip(&var_at)
        .map(|(t, v)| t * t * v)
        .sum::<f64>()
        .sqrt() as f32;
    // The peak: its flux against what it adds to the readings' integral (the readings less the
    // residual), in its own patch. Both integrals are over the readings' hull: beyond it the
    // model carries the rim's value out, which is no error of the peak's.
    if let Some(peak) = model.peak {
        let o = basis.exit_patch(&specular(component, &model.incident)).0;
        let lambda = basis.lambda_sr(PatchIndex(o));
        // The readings' integral is the model's measured total (channel 2 of this
        // triangulation); the residual's, channel 1.
        let in_readings = model.measured_total - triangulation_total(tri, 1);
        bias_per_sr[o] += ((peak.fraction - in_readings) / lambda) as f32;
    }
    ScanUncertainty {
        component,
        band,
        incident: model.incident,
        bias_per_sr,
        sigma_per_sr,
        total_sigma,
    }
}

/// The patches where the model is least certain, largest flux error first, `n` at most;
/// `model_mean_per_sr(k, o)` is scan k's model mean over patch o.
pub fn least_certain(
    uncertainties: &[ScanUncertainty],
    model_mean_per_sr: impl Fn(usize, usize) -> f64,
    basis: &KlemsBasis,
    n: usize,
) -> Vec<Uncertain> {
    let lambdas = basis.lambdas_sr();
    let mut all: Vec<(usize, usize, f64)> = Vec::new();
    for (k, u) in uncertainties.iter().enumerate() {
        for (o, lambda) in lambdas.iter().enumerate() {
            all.push((k, o, u.patch_error_per_sr(o) * lambda));
        }
    }
    all.sort_by(|a, b| b.2.total_cmp(&a.2));
    all.truncate(n);
    all.into_iter()
        .map(|(k, o, flux_error)| {
            let u = &uncertainties[k];
            let e = u.patch_error_per_sr(o);
            let (t, p) = basis.centre_angles_deg(PatchIndex(o));
            let mean = model_mean_per_sr(k, o);
            Uncertain {
                component: u.component,
                theta_in_deg: u.incident.theta_deg(),
                phi_in_deg: u.incident.phi_deg(),
                exit_theta_deg: match u.component.exit_side() {
                    Side::Front => t,
                    Side::Back => 180.0 - t,
                },
                exit_phi_deg: p,
                flux_error,
                relative_error: if mean.abs() > 0.0 {
                    e / mean.abs()
                } else {
                    f64::INFINITY
                },
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plane_is_predicted_exactly_and_a_bowl_by_its_curvature() {
        let ring: Vec<(f64, f64)> = (0..6)
            .map(|k| {
                let a = k as f64 * std::f64::consts::PI / 3.0;
                (0.1 * a.cos(), 0.1 * a.sin())
            })
            .collect();
        let plane: Vec<_> = ring
            .iter()
            .map(|&(x, y)| (x, y, 2.0 + x - 3.0 * y))
            .collect();
        assert!((plane_at_origin(&plane).unwrap() - 2.0).abs() < 1e-12);
        // f = x^2 + y^2 (tr H = 4): the plane through the ring misses by h^2 tr(H) / 4 = h^2.
        let bowl: Vec<_> = ring.iter().map(|&(x, y)| (x, y, x * x + y * y)).collect();
        assert!((plane_at_origin(&bowl).unwrap() - 0.01).abs() < 1e-12);
        assert_eq!(plane_at_origin(&plane[..2]), None);
        let line: Vec<_> = (0..4).map(|k| (k as f64, 0.0, 1.0)).collect();
        assert_eq!(plane_at_origin(&line), None);
    }

    #[test]
    fn the_noise_model_reads_from_metadata_and_adds_its_parts_in_quadrature() {
        let meta = vec![
            ("noise_relative".to_string(), "0.02".to_string()),
            ("noise_floor_per_sr".to_string(), "2e-4".to_string()),
        ];
        let n = NoiseModel::stated(&meta, 1.0).unwrap();
        assert!(n.stated);
        assert!((n.sigma_per_sr(0.0) - 2e-4).abs() < 1e-15);
        assert!((n.sigma_per_sr(1.0) - (0.02f64.powi(2) + 4e-8).sqrt()).abs() < 1e-15);
        // The relative part alone: the floor is the readings'.
        assert_eq!(
            NoiseModel::stated(&meta[..1], 3e-5).unwrap().floor_per_sr,
            3e-5
        );
        assert_eq!(NoiseModel::stated(&meta[1..], 3e-5), None);
    }
}
