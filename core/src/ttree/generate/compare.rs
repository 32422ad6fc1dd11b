//! Trees against the interpolant they were built from, and against each other.

use super::exact::{live_cells, model_cell_mean};
use super::peak::gaussian_points;
use super::residual_factor;
use crate::fit::Interpolant;
use crate::geom::{Direction, disk_to_square};
use crate::klems::gauss_legendre;
use crate::ttree::{Rank, TensorTree, exit_from_square, incident_from_position, tree_position};
use rayon::prelude::*;
use serde::Serialize;

/// A tree against its interpolant at one incidence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IncidenceError {
    pub theta_deg: f64,
    pub phi_deg: f64,
    /// Directional-hemispherical total of the interpolant (peak included).
    pub model_total: f64,
    pub tree_total: f64,
    /// Sum over a 16 x 16 grid of exit boxes of |tree - model| flux: how far the tree moves
    /// light at that scale (0 to 2 x total).
    pub l1_flux: f64,
}

/// A tree's total over one incident cell against the model's mean total over the cell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CellTotalError {
    /// The cell's centre.
    pub theta_deg: f64,
    pub phi_deg: f64,
    /// The model's directional-hemispherical total (peak included), averaged over the cell.
    pub model_total: f64,
    /// The tree's total, averaged over the cell.
    pub tree_total: f64,
}

impl CellTotalError {
    /// |tree - model| / model (0 where both are 0).
    pub fn relative(&self) -> f64 {
        let d = (self.tree_total - self.model_total).abs();
        if d == 0.0 {
            0.0
        } else {
            d / self.model_total.abs().max(1e-300)
        }
    }
}

/// Gauss points per incident dimension for the model's cell means in [`compare_cell_totals`]:
/// finer than the builder's, so that the check does not share its quadrature.
const CELL_CHECK_POINTS: usize = 8;
/// Cells checked at most (evenly through the list beyond).
const CELL_CHECK_MAX: usize = 16_384;

/// Every incident cell of width 2^-k (at most `CELL_CHECK_MAX` of them, evenly spread): the
/// tree's total over it against the model's mean total over it.
pub fn compare_cell_totals(tree: &TensorTree, interp: &Interpolant, k: u8) -> Vec<CellTotalError> {
    let rank = tree.rank();
    let cells: Vec<usize> = live_cells(rank, k).collect();
    let step = cells.len().div_ceil(CELL_CHECK_MAX).max(1);
    let gl = gauss_legendre(CELL_CHECK_POINTS);
    let n = 1usize << k;
    let w = 1.0 / n as f64;
    let side = interp.component.incident_side();
    cells
        .par_iter()
        .step_by(step)
        .map(|&c| {
            let m = model_cell_mean(interp, rank, k, c, &gl);
            let (lo, centre) = match rank {
                Rank::Four => {
                    let lo = [(c / n) as f64 * w, (c % n) as f64 * w];
                    (lo, [lo[0] + 0.5 * w, lo[1] + 0.5 * w])
                }
                Rank::Three => ([c as f64 * w, 0.0], [(c as f64 + 0.5) * w, 0.0]),
            };
            let dims = rank.incident_dims();
            let hi = [lo[0] + w, lo[1] + w];
            let d = incident_from_position(rank, side, &centre);
            CellTotalError {
                theta_deg: d.theta_deg(),
                phi_deg: d.phi_deg(),
                model_total: m.total(),
                tree_total: tree.hemispherical_total_over(&lo[..dims], &hi[..dims]),
            }
        })
        .collect()
}

/// Exit boxes per side for the distribution error.
const COMPARE_BOXES: usize = 16;
/// Residual points per box side.
const COMPARE_POINTS: usize = 4;

/// The tree's total and exit distribution against the interpolant's at each incidence.
pub fn compare_with_interpolant(
    tree: &TensorTree,
    interp: &Interpolant,
    incidences: &[Direction],
) -> Vec<IncidenceError> {
    let side = interp.component.exit_side();
    let pi = std::f64::consts::PI;
    incidences
        .par_iter()
        .map(|inc| {
            let blend = interp.blend(inc);
            // The residual normalised as the builder does, on the tree's own frame.
            let pos = tree_position(tree.rank(), inc, &inc.through());
            let frame_inc =
                incident_from_position(tree.rank(), interp.component.incident_side(), &pos);
            let fb = {
                let (b, f, _) = residual_factor(interp, interp.blend(&frame_inc));
                (b, f)
            };
            let m = COMPARE_BOXES;
            let w = 1.0 / m as f64;
            let mut model = vec![0.0; m * m];
            for (bi, v) in model.iter_mut().enumerate() {
                let (a0, b0) = ((bi / m) as f64 * w, (bi % m) as f64 * w);
                let mut s = 0.0;
                for i in 0..COMPARE_POINTS {
                    for j in 0..COMPARE_POINTS {
                        let e = exit_from_square(
                            a0 + (i as f64 + 0.5) / COMPARE_POINTS as f64 * w,
                            b0 + (j as f64 + 0.5) / COMPARE_POINTS as f64 * w,
                            side,
                        );
                        s += interp.residual_raw(&fb.0, &e);
                    }
                }
                // Flux of the box: mean BSDF x pi w^2.
                *v = s / (COMPARE_POINTS * COMPARE_POINTS) as f64 * fb.1 * pi * w * w;
            }
            if fb.0.peak_fraction > 0.0 {
                let mut add = |d: Direction, f: f64| {
                    let d = if d.side() == Some(side) {
                        d
                    } else {
                        d.flip_side()
                    };
                    let (a, b) = disk_to_square(d.x(), d.y());
                    let (ia, ib) = (
                        ((a * m as f64) as usize).min(m - 1),
                        ((b * m as f64) as usize).min(m - 1),
                    );
                    model[ia * m + ib] += f * fb.0.peak_fraction;
                };
                if fb.0.peak_sigma_rad > 0.0 {
                    gaussian_points(&fb.0.specular, fb.0.peak_sigma_rad, &mut add);
                } else {
                    add(fb.0.specular, 1.0);
                }
            }
            let l1 = exit_box_fluxes(tree, &pos)
                .iter()
                .zip(&model)
                .map(|(tv, mv)| (tv - mv).abs())
                .sum();
            IncidenceError {
                theta_deg: inc.theta_deg(),
                phi_deg: inc.phi_deg(),
                model_total: blend.residual_total + blend.peak_fraction,
                tree_total: tree.hemispherical_total_at(&pos),
                l1_flux: l1,
            }
        })
        .collect()
}

/// Incidences to judge a tree by: every measured one and a sweep (theta 0 to 85 by 5 deg;
/// azimuths by 45 deg for rank 4).
pub fn judging_incidences(interp: &Interpolant, rank: Rank) -> Vec<Direction> {
    let side = interp.component.incident_side();
    let onto = |d: Direction| {
        if d.side() == Some(side) {
            d
        } else {
            d.flip_side()
        }
    };
    let mut out: Vec<Direction> = interp.scans.iter().map(|s| onto(s.incident)).collect();
    let phis: &[f64] = match rank {
        Rank::Three => &[0.0],
        Rank::Four => &[0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0],
    };
    for t in (0..=17).map(|i| i as f64 * 5.0) {
        for &p in phis {
            if t == 0.0 && p > 0.0 {
                continue;
            }
            if let Ok(d) = Direction::from_angles_deg(t, p) {
                out.push(onto(d));
            }
        }
    }
    out
}

/// Two trees of one component at the same incidences: totals and how far apart their exit
/// distributions are (sum over a 16 x 16 grid of exit boxes of |a - b| flux).
pub fn compare_trees(
    a: &TensorTree,
    b: &TensorTree,
    incidences: &[Direction],
) -> Vec<(f64, f64, f64)> {
    incidences
        .par_iter()
        .map(|inc| {
            let fluxes =
                |t: &TensorTree| exit_box_fluxes(t, &tree_position(t.rank(), inc, &inc.through()));
            let l1 = fluxes(a)
                .iter()
                .zip(&fluxes(b))
                .map(|(fa, fb)| (fa - fb).abs())
                .sum();
            (a.hemispherical_total(inc), b.hemispherical_total(inc), l1)
        })
        .collect()
}

/// The flux (mean BSDF x pi w^2) of each exit box of the `COMPARE_BOXES` x `COMPARE_BOXES`
/// grid, index a * m + b, at incident tree position `pos`, looked up as
/// [`TensorTree::hemispherical_total_at`] does.
fn exit_box_fluxes(t: &TensorTree, pos: &[f64]) -> Vec<f64> {
    let m = COMPARE_BOXES;
    let w = 1.0 / m as f64;
    (0..m * m)
        .map(|bi| {
            let lo = [(bi / m) as f64 * w, (bi % m) as f64 * w];
            t.exit_mean_at(pos, lo, lo.map(|x| x + w)) * std::f64::consts::PI * w * w
        })
        .collect()
}
