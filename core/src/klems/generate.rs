//! Klems matrices from an interpolant, by deterministic quadrature.
//!
//! A patch pair's value is the mean BSDF over both patches, weighted by projected solid angle
//! (WINDOW's definition; Radiance's bsdf2klems estimates the same mean by Monte Carlo). Each
//! patch is sampled on a Gauss-Legendre rule in cos^2 theta (uniform in projected solid angle)
//! times a midpoint rule in phi; the rule is doubled per dimension until no exit patch of the
//! incident patch's column changes its flux (value x Lambda) by more than the tolerance. The
//! peak is not sampled: its flux goes into the exit patches its Gaussian covers, so the table
//! holds the measured direct-direct fraction exactly, whatever the patch size.

use super::{KlemsBasis, KlemsMatrix, PatchIndex};
use crate::fit::Interpolant;
use crate::geom::{Direction, Side};
use rayon::prelude::*;
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KlemsSettings {
    /// Largest change of any exit patch's flux (BSDF x Lambda) between two refinement levels
    /// that counts as converged.
    pub flux_tolerance: f64,
    /// Quadrature points per dimension at the first level (doubled at each next one).
    pub start_points: usize,
    /// Levels at most (so at most start_points * 2^(levels-1) per dimension).
    pub max_levels: usize,
    /// Exit quadrature points per dimension at most: the residual is smooth over a patch.
    pub max_exit_points: usize,
}

impl Default for KlemsSettings {
    fn default() -> Self {
        KlemsSettings {
            flux_tolerance: 2e-4,
            start_points: 2,
            max_levels: 4,
            max_exit_points: 4,
        }
    }
}

/// How the quadrature went.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KlemsStats {
    /// Incident patches whose column did not converge within `max_levels`.
    pub unconverged_patches: Vec<usize>,
    /// Largest flux change at the last level, over all incident patches.
    pub max_flux_change: f64,
    /// Incident patches with a sample beyond the measured incidences.
    pub extrapolated_patches: Vec<usize>,
    /// Points per dimension used, per incident patch.
    pub points_per_patch: Vec<usize>,
}

/// Gauss-Legendre nodes and weights on [0, 1] (weights sum to 1).
pub(crate) fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        // Newton on P_n from the Chebyshev guess.
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let pn = if n == 0 {
                1.0
            } else if n == 1 {
                x
            } else {
                p1
            };
            let pn1 = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (x * pn - pn1) / (x * x - 1.0);
            let dx = pn / dp;
            x -= dx;
            if dx.abs() < 1e-15 {
                break;
            }
        }
        let w = 2.0 / ((1.0 - x * x) * dp * dp);
        out.push((0.5 * (1.0 - x), 0.5 * w));
    }
    out
}

/// Quadrature directions of a patch in the exit convention on `side`, with weights summing to
/// 1: Gauss-Legendre in cos^2 theta times midpoint in phi, `n` points per dimension (so the
/// mean over them is a projected-solid-angle mean). Incident directions of a patch are these
/// reflected through the normal, (-x, -y, z).
pub fn patch_quadrature(
    basis: &KlemsBasis,
    patch: PatchIndex,
    n: usize,
    side: Side,
) -> Vec<(Direction, f64)> {
    patch_points(basis, patch, n, side)
}

fn patch_points(
    basis: &KlemsBasis,
    patch: PatchIndex,
    n: usize,
    side: Side,
) -> Vec<(Direction, f64)> {
    let (r, j) = basis.ring_of(patch);
    let ring = basis.rings()[r];
    let (c_lo, c_hi) = (
        ring.theta_hi_deg.to_radians().cos().powi(2),
        ring.theta_lo_deg.to_radians().cos().powi(2),
    );
    let dphi = 360.0 / ring.n_phi as f64;
    let phi0 = j as f64 * dphi - 0.5 * dphi;
    let gl = gauss_legendre(n);
    let mut pts = Vec::with_capacity(n * n);
    for &(t, wt) in &gl {
        let cos2 = c_lo + t * (c_hi - c_lo);
        let cos = cos2.max(0.0).sqrt();
        let sin = (1.0 - cos2).max(0.0).sqrt();
        for b in 0..n {
            let phi = (phi0 + (b as f64 + 0.5) * dphi / n as f64).to_radians();
            let d = Direction::from_xyz(sin * phi.cos(), sin * phi.sin(), side.z_sign() * cos)
                .expect("unit");
            pts.push((d, wt / n as f64));
        }
    }
    pts
}

/// Exit-patch fractions of a Gaussian peak of width `sigma` (rad) at `s` on `side`.
pub fn peak_fractions(
    basis: &KlemsBasis,
    s: &Direction,
    sigma: f64,
    side: Side,
    out: &mut Vec<(usize, f64)>,
) {
    out.clear();
    let onto_side = |d: Direction| {
        if d.side() == Some(side.opposite()) {
            d.flip_side()
        } else {
            d
        }
    };
    if sigma <= 0.0 {
        out.push((basis.exit_patch(&onto_side(*s)).0, 1.0));
        return;
    }
    // 6 rings of 8 points.
    crate::geom::gaussian_points(s, sigma, 6, 8, |d, w| {
        let p = basis.exit_patch(&onto_side(d)).0;
        match out.iter_mut().find(|e| e.0 == p) {
            Some(e) => e.1 += w,
            None => out.push((p, w)),
        }
    });
}

/// The residual part of one incident patch's column, `n` incident points per dimension.
fn residual_column(
    interp: &Interpolant,
    basis: &KlemsBasis,
    lambdas: &[f64],
    exit_points: &[Vec<(Direction, f64)>],
    patch: PatchIndex,
    n: usize,
) -> (Vec<f64>, bool) {
    let mut col = vec![0.0; basis.len()];
    let mut raw = vec![0.0; basis.len()];
    let mut extrapolated = false;
    for (inc, w_in) in incident_points(basis, patch, n, interp.component.incident_side()) {
        let blend = interp.blend(&inc);
        extrapolated |= blend.extrapolated;
        if blend.residual_total <= 0.0 {
            continue;
        }
        let mut total = 0.0;
        for (o, pts) in exit_points.iter().enumerate() {
            raw[o] = pts
                .iter()
                .map(|(d, w)| w * interp.residual_raw(&blend, d))
                .sum();
            total += raw[o] * lambdas[o];
        }
        if total > 0.0 {
            let k = blend.residual_total / total;
            for (c, r) in col.iter_mut().zip(&raw) {
                *c += w_in * k * r;
            }
        } else {
            // Nothing positive to shape it with: spread it as a Lambertian.
            for c in col.iter_mut() {
                *c += w_in * blend.residual_total / std::f64::consts::PI;
            }
        }
    }
    (col, extrapolated)
}

/// Incident directions of a patch (the exit patch reflected through the normal, as Radiance's
/// `fi_getvec` defines incident patches), with weights.
fn incident_points(
    basis: &KlemsBasis,
    patch: PatchIndex,
    n: usize,
    side: Side,
) -> impl Iterator<Item = (Direction, f64)> {
    patch_points(basis, patch, n, side)
        .into_iter()
        .map(|(e, w)| (Direction::from_xyz(-e.x(), -e.y(), e.z()).expect("unit"), w))
}

/// Incident points per dimension for the peak part: where the peak falls can change between
/// neighbouring samples, and this part is cheap, so it is sampled finely once.
const PEAK_POINTS: usize = 16;

/// The peak part of a column: each incident sample's peak flux, put where its Gaussian falls.
fn peak_column(
    interp: &Interpolant,
    basis: &KlemsBasis,
    lambdas: &[f64],
    patch: PatchIndex,
) -> Vec<f64> {
    let mut col = vec![0.0; basis.len()];
    let mut fractions = Vec::new();
    for (inc, w_in) in incident_points(basis, patch, PEAK_POINTS, interp.component.incident_side())
    {
        let blend = interp.blend(&inc);
        if blend.peak_fraction > 0.0 {
            peak_fractions(
                basis,
                &blend.specular,
                blend.peak_sigma_rad,
                interp.component.exit_side(),
                &mut fractions,
            );
            for &(o, f) in &fractions {
                col[o] += w_in * blend.peak_fraction * f / lambdas[o];
            }
        }
    }
    col
}

/// Tabulates an interpolant on a Klems basis (incident and exit alike).
pub fn generate_klems(
    interp: &Interpolant,
    basis: &KlemsBasis,
    settings: &KlemsSettings,
) -> (KlemsMatrix, KlemsStats) {
    let lambdas = basis.lambdas_sr();
    let out_side = interp.component.exit_side();
    let levels: Vec<usize> = (0..settings.max_levels.max(1))
        .map(|l| settings.start_points.max(1) << l)
        .collect();
    // The residual is smooth over an exit patch; more than 8 x 8 points buy nothing there.
    let exit_points: Vec<Vec<Vec<(Direction, f64)>>> = levels
        .iter()
        .map(|&n| {
            (0..basis.len())
                .map(|o| {
                    patch_points(
                        basis,
                        PatchIndex(o),
                        n.min(settings.max_exit_points.max(1)),
                        out_side,
                    )
                })
                .collect()
        })
        .collect();
    let columns: Vec<(Vec<f64>, f64, bool, bool, usize)> = (0..basis.len())
        .into_par_iter()
        .map(|i| {
            let mut prev: Option<Vec<f64>> = None;
            let mut change = f64::INFINITY;
            let mut extrapolated = false;
            let peak = peak_column(interp, basis, &lambdas, PatchIndex(i));
            let with_peak = |mut col: Vec<f64>| {
                for (c, p) in col.iter_mut().zip(&peak) {
                    *c += p;
                }
                col
            };
            for (l, &n) in levels.iter().enumerate() {
                let (col, ex) =
                    residual_column(interp, basis, &lambdas, &exit_points[l], PatchIndex(i), n);
                extrapolated |= ex;
                if let Some(p) = &prev {
                    change = col
                        .iter()
                        .zip(p)
                        .zip(&lambdas)
                        .map(|((a, b), l)| ((a - b) * l).abs())
                        .fold(0.0, f64::max);
                    if change <= settings.flux_tolerance {
                        return (with_peak(col), change, true, extrapolated, n);
                    }
                }
                prev = Some(col);
            }
            (
                with_peak(prev.unwrap_or_default()),
                change,
                false,
                extrapolated,
                *levels.last().unwrap(),
            )
        })
        .collect();
    let n_in = basis.len();
    let mut values = vec![0.0; n_in * n_in];
    let mut stats = KlemsStats {
        unconverged_patches: Vec::new(),
        max_flux_change: 0.0,
        extrapolated_patches: Vec::new(),
        points_per_patch: Vec::new(),
    };
    for (i, (col, change, converged, extrapolated, n)) in columns.into_iter().enumerate() {
        for (o, v) in col.into_iter().enumerate() {
            values[o * n_in + i] = v;
        }
        if !converged {
            stats.unconverged_patches.push(i);
        }
        if change.is_finite() {
            stats.max_flux_change = stats.max_flux_change.max(change);
        }
        if extrapolated {
            stats.extrapolated_patches.push(i);
        }
        stats.points_per_patch.push(n);
    }
    (
        KlemsMatrix::new(basis.clone(), basis.clone(), values).expect("square"),
        stats,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        for n in [1usize, 2, 4, 8, 16] {
            let gl = gauss_legendre(n);
            assert!((gl.iter().map(|p| p.1).sum::<f64>() - 1.0).abs() < 1e-13);
            let deg = 2 * n - 1;
            let integral: f64 = gl.iter().map(|(x, w)| w * x.powi(deg as i32)).sum();
            assert!((integral - 1.0 / (deg + 1) as f64).abs() < 1e-12, "n = {n}");
        }
    }

    #[test]
    fn patch_points_stay_in_their_patch() {
        let b = KlemsBasis::full();
        for p in 0..b.len() {
            for (d, _) in patch_points(&b, PatchIndex(p), 4, Side::Back) {
                assert_eq!(b.exit_patch(&d), PatchIndex(p));
            }
        }
    }

    #[test]
    fn peak_fractions_sum_to_one() {
        let b = KlemsBasis::full();
        let mut out = Vec::new();
        for (t, sigma) in [(180.0, 0.0), (150.0, 0.02), (95.0, 0.05), (91.0, 0.03)] {
            peak_fractions(
                &b,
                &Direction::from_angles_deg(t, 30.0).unwrap(),
                sigma,
                Side::Back,
                &mut out,
            );
            assert!((out.iter().map(|e| e.1).sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }
}
