//! Flux exactness: the model's mean totals over incident cells, and the correction that gives
//! every incident cell of the tree exactly that total.
//!
//! A tree's total for an incident cell is the sum over its exit column of value x pi w^2; the
//! model's is its directional-hemispherical total averaged over the cell (in tree coordinates,
//! the measure a tree's values are means in). The builder's leaves are quadrature means and its
//! merged nodes are held to `total_tolerance`, so the two agree closely but not to the last
//! digit: the residual factor is a 32 x 32 rule over the exit square, a leaf's mean a few
//! Gauss points. The correction scales the residual part of every value (the peak's flux is
//! exact and stays) by the ratio of the cell's residual target to its tree total, a value in a
//! node coarser than the cells by the mean ratio of the cells it spans, and repeats until the
//! ratios are 1 (iterative proportional fitting; two rounds suffice when merges are
//! consistent, which is what `total_tolerance` asks of them).

use super::build::{Builder, boxes_per_side, incident_ancestor, incident_children, is_dead};
use crate::fit::Interpolant;
use crate::klems::gauss_legendre;
use crate::ttree::{Node, Rank, incident_from_position};
use rayon::prelude::*;
use std::f64::consts::PI;

/// Model totals averaged over one incident cell: (residual, peak).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct CellMean {
    pub residual: f64,
    pub peak: f64,
}

impl CellMean {
    pub(super) fn total(&self) -> f64 {
        self.residual + self.peak
    }
}

/// Number of incident cells per side at `depth`, indexed a * n + b (rank 4) or a (rank 3,
/// the dead upper half included so that indices halve up the levels).
fn cells_at(rank: Rank, depth: u8) -> usize {
    let n = boxes_per_side(depth);
    match rank {
        Rank::Four => n * n,
        Rank::Three => n,
    }
}

/// Whether incident cell `cell` at `depth` is live (rank 3's upper half is dead).
fn is_live(rank: Rank, depth: u8, cell: usize) -> bool {
    let a = match rank {
        Rank::Four => cell / boxes_per_side(depth),
        Rank::Three => cell,
    };
    !is_dead(rank, depth, a)
}

/// The model's mean totals over every incident cell at `depth`, with `g` Gauss-Legendre
/// points per incident dimension (dead rank-3 cells: zero).
pub(super) fn model_cell_means(
    interp: &Interpolant,
    rank: Rank,
    depth: u8,
    g: usize,
) -> Vec<CellMean> {
    let gl = gauss_legendre(g);
    (0..cells_at(rank, depth))
        .into_par_iter()
        .map(|i| model_cell_mean(interp, rank, depth, i, &gl))
        .collect()
}

/// A cell coarser than this depth is integrated as the sub-boxes of this depth it holds: the
/// model's totals bend where the blends change between measured incidences, and one Gauss
/// rule across such a kink is off by a part in 10^3 on a cell of k = 4.
const QUADRATURE_DEPTH: u8 = 6;

/// The model's mean totals over incident cell `cell` at `depth` on the Gauss-Legendre rule
/// `gl` per incident dimension (per sub-box of `QUADRATURE_DEPTH` when the cell is coarser).
pub(super) fn model_cell_mean(
    interp: &Interpolant,
    rank: Rank,
    depth: u8,
    cell: usize,
    gl: &[(f64, f64)],
) -> CellMean {
    let n = boxes_per_side(depth);
    let side = interp.component.incident_side();
    if !is_live(rank, depth, cell) {
        return CellMean::default();
    }
    let (a, b) = match rank {
        Rank::Four => (cell / n, cell % n),
        Rank::Three => (cell, 0),
    };
    let sub = 1usize << QUADRATURE_DEPTH.saturating_sub(depth);
    let w = 1.0 / (n * sub) as f64;
    let share = 1.0 / sub as f64;
    let mut m = CellMean::default();
    let mut visit = |pos: [f64; 2], wt: f64| {
        let bl = interp.blend(&incident_from_position(rank, side, &pos));
        m.residual += wt * bl.residual_total;
        m.peak += wt * bl.peak_fraction;
    };
    for sa in 0..sub {
        for &(x, wx) in gl {
            let pa = ((a * sub + sa) as f64 + x) * w;
            match rank {
                Rank::Four => {
                    for sb in 0..sub {
                        for &(y, wy) in gl {
                            let pb = ((b * sub + sb) as f64 + y) * w;
                            visit([pa, pb], wx * wy * share * share);
                        }
                    }
                }
                Rank::Three => visit([pa, 0.0], wx * share),
            }
        }
    }
    m
}

/// Live incident cells at `depth`: their indices (a * n + b, or a).
pub(super) fn live_cells(rank: Rank, depth: u8) -> impl Iterator<Item = usize> {
    (0..cells_at(rank, depth)).filter(move |&i| is_live(rank, depth, i))
}

/// Means of `finest` (cells at `depth`) over the cells of every coarser level, live cells
/// only: index 0 is the root, the last `finest` itself.
pub(super) fn pyramid(rank: Rank, depth: u8, finest: Vec<f64>) -> Vec<Vec<f64>> {
    let mut levels = vec![finest];
    for d in (0..depth).rev() {
        let fine = levels.last().expect("one level");
        let level: Vec<f64> = (0..cells_at(rank, d))
            .map(|i| {
                let children = incident_children(rank, d, i);
                let live: Vec<f64> = children
                    .into_iter()
                    .filter(|&c| is_live(rank, d + 1, c))
                    .map(|c| fine[c])
                    .collect();
                if live.is_empty() {
                    0.0
                } else {
                    live.iter().sum::<f64>() / live.len() as f64
                }
            })
            .collect();
        levels.push(level);
    }
    levels.reverse();
    levels
}

/// One value of a tree with where it sits: depth of its cell, incident cell index at that
/// depth (a * n + b, or a), exit cell (a, b) at that depth.
struct Placed<'v> {
    depth: u8,
    inc: usize,
    exit: (usize, usize),
    value: &'v mut f32,
}

/// Visits every value of the tree under `node` (at `depth`, cell indices `lo` per dimension).
fn for_each_value<'v>(
    node: &'v mut Node,
    rank: Rank,
    depth: u8,
    lo: [usize; 4],
    f: &mut dyn FnMut(Placed<'v>),
) {
    let dims = rank.dims();
    let inc_dims = rank.incident_dims();
    let place = |idx: &[usize; 4], d: u8| -> (usize, (usize, usize)) {
        let inc = match rank {
            Rank::Four => idx[0] * boxes_per_side(d) + idx[1],
            Rank::Three => idx[0],
        };
        (inc, (idx[inc_dims], idx[inc_dims + 1]))
    };
    match node {
        Node::Branch(children) => {
            for (c, child) in children.iter_mut().enumerate() {
                let mut idx = [0; 4];
                for d in 0..dims {
                    idx[d] = 2 * lo[d] + ((c >> d) & 1);
                }
                for_each_value(child, rank, depth + 1, idx, f);
            }
        }
        Node::Leaf { log2_res, values } => {
            let r = *log2_res;
            let n = 1usize << r;
            let d = depth + r;
            for (j, value) in values.iter_mut().enumerate() {
                // C order: dimension 0 slowest.
                let mut idx = [0; 4];
                let mut rest = j;
                for dd in (0..dims).rev() {
                    idx[dd] = lo[dd] * n + rest % n;
                    rest /= n;
                }
                let (inc, exit) = place(&idx, d);
                f(Placed {
                    depth: d,
                    inc,
                    exit,
                    value,
                });
            }
        }
    }
}

/// What the correction did: the largest relative difference of a cell's total from its target
/// before and after.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Correction {
    pub before: f64,
    pub after: f64,
    /// Largest |factor - 1| the last step put on a cell's private values.
    pub largest_private_scale: f64,
    /// The depth-k cells still off their target by more than `CELL_TOTAL_TARGET` after it.
    pub missed: Vec<usize>,
}

/// A cell's total is exact when it is this close to the model's mean over the cell
/// (relative): half the 0.1 % a tree is held to, so that a finer quadrature of the model
/// (the comparisons' 8 x 8 against the builder's 6 x 6) still finds it within that.
pub const CELL_TOTAL_TARGET: f64 = 5e-4;

/// The last step changes a cell's own values by at most this fraction.
const MAX_BEND: f64 = 0.5;

/// Whether the last step may change a value: one of depth k (private to its cell) that holds
/// none of the peak.
fn is_bendable(p: &Placed, k: u8, peak: f64) -> bool {
    p.depth == k && peak == 0.0
}

/// Rounds of proportional fitting at most.
const ROUNDS: usize = 8;
/// Stop when every cell's total is this close to its target (relative).
const CONVERGED: f64 = 1e-7;

impl Builder<'_> {
    /// The peak's flux (1/sr) in exit cell `exit` of finest peak cell `inc`.
    fn peak_flux(&self, inc: usize, exit: (usize, usize)) -> f64 {
        let n = boxes_per_side(self.peak_depth);
        let cell = (exit.0 * n + exit.1) as u32;
        self.peaks[inc]
            .iter()
            .filter(|p| p.0 == cell)
            .map(|p| f64::from(p.1))
            .sum()
    }

    /// Scales the residual in `root` until every incident cell at depth k has the model's mean
    /// total over it (`targets`, per cell at depth k).
    pub(super) fn correct_totals(&self, root: &mut Node, targets: &[CellMean]) -> Correction {
        let rank = self.rank;
        let k = self.k;
        let inc_dims = rank.incident_dims() as u32;
        let mut correction = Correction {
            before: 0.0,
            after: 0.0,
            largest_private_scale: 0.0,
            missed: Vec::new(),
        };
        // Peak flux per depth-k cell (mean over its finest peak cells), fixed by the builder.
        let mut peak_sum = vec![0.0; cells_at(rank, k)];
        let residual_of = |p: &Placed| -> (f64, f64) {
            let peak = if p.depth == self.peak_depth && !self.peaks.is_empty() {
                self.peak_flux(p.inc, p.exit)
            } else {
                0.0
            };
            (f64::from(*p.value) - peak, peak)
        };
        for_each_value(root, rank, 0, [0; 4], &mut |p| {
            let (_, peak) = residual_of(&p);
            if peak > 0.0 && p.depth >= k {
                let share = 0.5f64.powi(((p.depth - k) as u32 * inc_dims) as i32);
                peak_sum[incident_ancestor(rank, p.inc, p.depth, k)] +=
                    peak * PI / 4f64.powi(p.depth as i32) * share;
            }
        });
        // Per depth-k cell: (residual the target leaves, the tree's residual, the part of it
        // in values private to the cell, its relative total error), and the worst of those
        // errors.
        let measure = |root: &mut Node| -> (Vec<(f64, f64, f64, f64)>, f64) {
            let mut sums: Vec<Vec<f64>> = (0..=k).map(|d| vec![0.0; cells_at(rank, d)]).collect();
            let mut own = vec![0.0; cells_at(rank, k)];
            for_each_value(root, rank, 0, [0; 4], &mut |p| {
                let (residual, peak) = residual_of(&p);
                let flux = residual * PI / 4f64.powi(p.depth as i32);
                if is_bendable(&p, k, peak) {
                    own[p.inc] += flux;
                }
                if p.depth <= k {
                    sums[p.depth as usize][p.inc] += flux;
                } else {
                    let share = 0.5f64.powi(((p.depth - k) as u32 * inc_dims) as i32);
                    sums[k as usize][incident_ancestor(rank, p.inc, p.depth, k)] += flux * share;
                }
            });
            let mut worst: f64 = 0.0;
            let cells = (0..cells_at(rank, k))
                .map(|c| {
                    if !is_live(rank, k, c) {
                        return (0.0, 0.0, 0.0, 0.0);
                    }
                    let residual: f64 = (0..=k)
                        .map(|d| sums[d as usize][incident_ancestor(rank, c, k, d)])
                        .sum();
                    let target = targets[c].total();
                    let error = if target > 0.0 {
                        (residual + peak_sum[c] - target).abs() / target
                    } else {
                        0.0
                    };
                    worst = worst.max(error);
                    ((target - peak_sum[c]).max(0.0), residual, own[c], error)
                })
                .collect();
            (cells, worst)
        };
        let scale = |root: &mut Node, levels: &[Vec<f64>]| {
            for_each_value(root, rank, 0, [0; 4], &mut |p| {
                let r = if p.depth <= k {
                    levels[p.depth as usize][p.inc]
                } else {
                    levels[k as usize][incident_ancestor(rank, p.inc, p.depth, k)]
                };
                let (residual, peak) = residual_of(&p);
                *p.value = (residual * r + peak) as f32;
            });
        };
        for round in 0..ROUNDS {
            let (cells, worst) = measure(root);
            if round == 0 {
                correction.before = worst;
            }
            if worst <= CONVERGED {
                break;
            }
            let ratios = cells
                .iter()
                .map(|&(want, have, _, _)| if have > 0.0 { want / have } else { 1.0 })
                .collect();
            scale(root, &pyramid(rank, k, ratios));
        }
        // What is left goes into the values private to each cell (its own column at depth k),
        // where there are any: the shared ones cannot serve every cell at once. The peak's
        // cells and their neighbourhood (the values finer than k) are left alone, so that what
        // aBSDF extracts stays the peak; and no value is bent by more than `MAX_BEND`: a cell
        // that would need more keeps part of its error (reported).
        let (cells, _) = measure(root);
        let mut private = vec![1.0; cells_at(rank, k)];
        for (c, &(want, have, own, _)) in cells.iter().enumerate() {
            if own > 0.0 && want != have {
                let f = (1.0 + (want - have) / own).clamp(1.0 - MAX_BEND, 1.0 + MAX_BEND);
                correction.largest_private_scale =
                    correction.largest_private_scale.max((f - 1.0).abs());
                private[c] = f;
            }
        }
        for_each_value(root, rank, 0, [0; 4], &mut |p| {
            let (residual, peak) = residual_of(&p);
            if is_bendable(&p, k, peak) {
                *p.value = (residual * private[p.inc] + peak) as f32;
            }
        });
        let (cells, after) = measure(root);
        correction.after = after;
        correction.missed = (cells.iter().enumerate())
            .filter(|(_, c)| c.3 > CELL_TOTAL_TARGET)
            .map(|(i, _)| i)
            .collect();
        correction
    }
}
