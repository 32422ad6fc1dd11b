//! The truth of a virtual sample, and tables scored against it.

use super::{AnalyticBsdf, specular};
use gonio_core::component::Component;
use gonio_core::fit::grid::from_disk;
use gonio_core::geom::{Direction, Side};
use gonio_core::klems::{KlemsBasis, KlemsMatrix, PatchIndex, patch_quadrature};
use serde::Serialize;

/// Directional-hemispherical total of a component: the delta's flux plus the smooth part
/// integrated on a 400 x 400 equal-area raster (about 0.3 degree cells).
pub fn true_total(sample: &dyn AnalyticBsdf, c: Component, incident: &Direction) -> f64 {
    let mut sum = 0.0;
    let cell_sr = equal_area_raster(400, c.exit_side(), |exit, cos| {
        sum += sample.smooth_per_sr(c, incident, exit) * cos;
    });
    sum * cell_sr + sample.specular_fraction(c, incident)
}

/// Visits the cells of an `n` x `n` raster of the equal-area disk that fall in it, over the
/// hemisphere of `side`: each cell's centre and |cos theta| there (1 - r^2 on this disk).
/// Returns the cells' common solid angle, sr.
pub fn equal_area_raster(n: usize, side: Side, mut visit: impl FnMut(&Direction, f64)) -> f64 {
    let w = 2.0 / n as f64;
    for j in 0..n {
        let v = -1.0 + (j as f64 + 0.5) * w;
        for i in 0..n {
            let u = -1.0 + (i as f64 + 0.5) * w;
            let r2 = u * u + v * v;
            if r2 > 1.0 {
                continue;
            }
            visit(&from_disk(u, v, side), 1.0 - r2);
        }
    }
    2.0 * w * w
}

/// Hemispherical totals for one incident direction: the integral of BSDF x |cos theta_out| over
/// the transmission (opposite) and the reflection (same side) hemispheres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Totals {
    pub transmission: f64,
    pub reflection: f64,
}

/// Both totals of light from `incident` (0 for a component the sample does not scatter into).
pub fn true_totals(sample: &dyn AnalyticBsdf, incident: &Direction) -> Totals {
    let side = incident.side().unwrap_or(Side::Front);
    let total = |exit: Side| {
        let c = Component::from_sides(side, exit);
        if sample.components().contains(&c) {
            true_total(sample, c, incident)
        } else {
            0.0
        }
    };
    Totals {
        transmission: total(side.opposite()),
        reflection: total(side),
    }
}

/// The exact Klems table: smooth part averaged over both patches (4 x 4 incident and 6 x 6
/// exit quadrature points), the delta put into the exit patch its direction falls in for each
/// of 16 x 16 incident points.
pub fn true_klems(sample: &dyn AnalyticBsdf, c: Component, basis: &KlemsBasis) -> KlemsMatrix {
    let n = basis.len();
    let lambdas = basis.lambdas_sr();
    let exits: Vec<Vec<(Direction, f64)>> = (0..n)
        .map(|o| patch_quadrature(basis, PatchIndex(o), 6, c.exit_side()))
        .collect();
    let flip = |e: &Direction| Direction::from_xyz(-e.x(), -e.y(), e.z()).expect("unit");
    let mut values = vec![0.0; n * n];
    for i in 0..n {
        for (e, wi) in patch_quadrature(basis, PatchIndex(i), 4, c.incident_side()) {
            let inc = flip(&e);
            for (o, pts) in exits.iter().enumerate() {
                values[o * n + i] += wi
                    * pts
                        .iter()
                        .map(|(d, w)| w * sample.smooth_per_sr(c, &inc, d))
                        .sum::<f64>();
            }
        }
        for (e, wi) in patch_quadrature(basis, PatchIndex(i), 16, c.incident_side()) {
            let inc = flip(&e);
            let f = sample.specular_fraction(c, &inc);
            if f > 0.0 {
                let o = basis.exit_patch(&specular(c, &inc)).0;
                values[o * n + i] += wi * f / lambdas[o];
            }
        }
    }
    KlemsMatrix::new(basis.clone(), basis.clone(), values).expect("square")
}

/// A generated Klems table against the truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KlemsScore {
    /// Largest |total - true total| over incident patches whose centre lies inside the measured
    /// incidence range, and beyond it.
    pub max_total_error_in_range: f64,
    pub max_total_error_beyond: f64,
    pub mean_total_error: f64,
    /// Per incident patch, the flux-weighted L1 distance sum_o |f - f_true| Lambda_o: mean, max.
    pub mean_patch_l1: f64,
    pub max_patch_l1: f64,
    /// Per incident patch: |total - true total|.
    pub total_errors: Vec<f64>,
}

pub fn score_klems(
    generated: &KlemsMatrix,
    truth: &KlemsMatrix,
    max_measured_theta_deg: f64,
) -> KlemsScore {
    let b = truth.incident_basis();
    let (tg, tt) = (
        generated.hemispherical_totals(),
        truth.hemispherical_totals(),
    );
    let lambdas = b.lambdas_sr();
    let mut s = KlemsScore {
        max_total_error_in_range: 0.0,
        max_total_error_beyond: 0.0,
        mean_total_error: 0.0,
        mean_patch_l1: 0.0,
        max_patch_l1: 0.0,
        total_errors: Vec::new(),
    };
    for i in 0..b.len() {
        let err = (tg[i] - tt[i]).abs();
        let (theta, _) = b.centre_angles_deg(PatchIndex(i));
        if theta <= max_measured_theta_deg + 1e-9 {
            s.max_total_error_in_range = s.max_total_error_in_range.max(err);
        } else {
            s.max_total_error_beyond = s.max_total_error_beyond.max(err);
        }
        s.mean_total_error += err / b.len() as f64;
        let l1: f64 = (0..b.len())
            .map(|o| {
                (generated.get(PatchIndex(o), PatchIndex(i))
                    - truth.get(PatchIndex(o), PatchIndex(i)))
                .abs()
                    * lambdas[o]
            })
            .sum();
        s.mean_patch_l1 += l1 / b.len() as f64;
        s.max_patch_l1 = s.max_patch_l1.max(l1);
        s.total_errors.push(err);
    }
    s
}

/// The incidences a file's hemispherical totals are judged at, on the incident side of `c`:
/// theta 0 to 85 degrees by 5, azimuths by 30 (one at the normal).
pub fn total_incidences(c: Component) -> Vec<Direction> {
    let side = c.incident_side();
    let mut out = Vec::new();
    for t in (0..=17).map(|i| i as f64 * 5.0) {
        for p in (0..12).map(|i| i as f64 * 30.0) {
            if t == 0.0 && p > 0.0 {
                continue;
            }
            let d = Direction::from_angles_deg(t, p).expect("in range");
            out.push(if d.side() == Some(side) {
                d
            } else {
                d.flip_side()
            });
        }
    }
    out
}

/// A component's true totals at [`total_incidences`]: computed once per sample, to score every
/// file made of it.
pub fn true_totals_at_incidences(sample: &dyn AnalyticBsdf, c: Component) -> Vec<(Direction, f64)> {
    total_incidences(c)
        .into_iter()
        .map(|inc| (inc, true_total(sample, c, &inc)))
        .collect()
}

/// The largest |total - true total| of a file's component against `truth` (from
/// [`true_totals_at_incidences`]): within `max_measured_theta_deg` of the normal, and beyond
/// it. `total` is the file's total for an incidence (a tree's, say).
pub fn score_totals(
    truth: &[(Direction, f64)],
    total: impl Fn(&Direction) -> f64,
    max_measured_theta_deg: f64,
) -> (f64, f64) {
    let limit = max_measured_theta_deg.to_radians().cos() - 1e-12;
    let (mut in_range, mut beyond) = (0.0f64, 0.0f64);
    for (inc, want) in truth {
        let e = (total(inc) - want).abs();
        if inc.abs_cos_theta() >= limit {
            in_range = in_range.max(e);
        } else {
            beyond = beyond.max(e);
        }
    }
    (in_range, beyond)
}
