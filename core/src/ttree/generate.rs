//! Tensor trees from an interpolant, built top-down.
//!
//! Radiance's bsdf2ttree tabulates all 2^(rank k) values and then `rttree_reduce` merges what
//! is flat. Here a node is split only where the interpolant varies inside it: its 2^rank
//! children are each sampled (the incident child's centre, 2 x 2 exit points), and the node
//! stays one value when the samples' mean absolute deviation is within
//! `relative_tolerance * mean + absolute_tolerance_per_sr`. Summed over the exit hemisphere,
//! that bounds the L1 error of every incidence's scattering by `relative * T + absolute * pi`.
//! The dense table is never allocated: memory follows the leaves.
//!
//! The peak (the through or mirror component) is not sampled. Its flux goes exactly into the
//! finest exit cells its Gaussian covers, at the blend of the incident cell's centre, and the
//! nodes that hold it are always split to the finest level, so the peak stands in cells of
//! the tree's smallest size, as Radiance's `aBSDF` through extraction requires
//! (`src/rt/m_bsdf.c`; see [`crate::peak`]). With [`PeakPlacement::Extractable`] the flux of
//! cells that extraction would class as surround (below 1/8 of the running peak mean, or
//! beyond its search reach) is moved into the cells it keeps, so the extracted through value
//! is the measured direct-direct fraction at any resolution.
//!
//! The residual is scaled per incident cell so that its exit integral is the blend's residual
//! total: the tree's directional-hemispherical totals are the interpolant's.

use super::{Node, Rank, TensorTree, exit_from_square, incident_from_position};
use crate::component::Component;
use crate::fit::{Blend, Interpolant};
use crate::geom::{Direction, disk_to_square};
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicU64, Ordering};

/// Radiance's Lambertian extraction range for trees (`bsdf_t.c`): [0.01/pi, 1.5/pi) 1/sr.
const LAMBERTIAN_LOW_PER_SR: f64 = 0.01 / std::f64::consts::PI;
const LAMBERTIAN_HIGH_PER_SR: f64 = 1.5 / std::f64::consts::PI;

const FWHM_PER_SIGMA: f64 = 2.354_820_045;
/// Peaks up to this FWHM count as a through component (a fabric's openness seen by a beam).
const DELTA_FWHM_RAD: f64 = 3.0 * std::f64::consts::PI / 180.0;

/// Finest resolution accepted (2^9 cells per side: 2^36 cells for rank 4 if it were dense).
pub const MAX_LOG2_RES: u8 = 9;
pub const MIN_LOG2_RES: u8 = 1;

/// How the peak's flux is laid into the finest cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum PeakPlacement {
    /// The Gaussian integrated over each exit cell, whatever extraction would make of it.
    Exact,
    /// A peak no wider than 3 degrees (or two finest cells) goes into the cell of its direction
    /// (two on a cell edge); a wider one is integrated, then the flux of cells `aBSDF` would not count as peak
    /// is moved into those it counts, when they already hold most of it; a broad lobe stays
    /// exact.
    Extractable,
}

/// Keep full resolution only where a scene's incident directions fall.
#[derive(Debug, Clone, PartialEq)]
pub struct IncidentRegion {
    /// Incident directions (towards the source, on the component's incident side).
    pub directions: Vec<Direction>,
    /// How far from a direction an incident cell still counts as reached (rad).
    pub margin_rad: f64,
    /// Resolution of the cells the scene does not reach.
    pub coarse_log2_res: u8,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TreeSettings {
    /// k: 2^k cells per side of each hemisphere's square at the finest level.
    pub log2_res: u8,
    /// Split a node when the mean absolute deviation of its samples exceeds this fraction of
    /// their mean...
    pub relative_tolerance: f64,
    /// ...plus this (1/sr), so that near-zero regions stay coarse.
    pub absolute_tolerance_per_sr: f64,
    /// And split it when the mean over its exit box of one incident child differs from the
    /// node's mean by more than this fraction: that difference is what merging adds to the
    /// totals of those incidences.
    pub total_tolerance: Option<f64>,
    /// Nodes above this depth are always split: coarse samples could miss a feature.
    pub min_depth: u8,
    /// After building, merge like `rttree_reduce -t pct`: the lowest blocks whose variation is
    /// below this percentile of all lowest blocks (and every node below the threshold) collapse.
    pub cull_pct: Option<f64>,
    pub peak: PeakPlacement,
    /// Per component, where the scene's incidences fall; components absent are built in full.
    pub regions: Vec<(Component, IncidentRegion)>,
}

impl Default for TreeSettings {
    fn default() -> Self {
        TreeSettings {
            log2_res: 6,
            relative_tolerance: 0.15,
            absolute_tolerance_per_sr: 1e-3,
            total_tolerance: None,
            min_depth: 3,
            cull_pct: None,
            peak: PeakPlacement::Extractable,
            regions: Vec::new(),
        }
    }
}

/// What building one component's tree did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TreeStats {
    pub component: Component,
    pub rank: usize,
    pub log2_res: u8,
    pub leaves: usize,
    pub values: usize,
    /// Values of the same resolution tabulated densely (what bsdf2ttree evaluates).
    pub dense_values: u64,
    /// Interpolant evaluations spent (residual samples; the peak is not sampled).
    pub evaluations: u64,
    /// Finest incident cells whose blend carries a peak.
    pub incident_cells_with_peak: usize,
    /// Incident cells (finest level) the scene reaches, when a region is given.
    pub incident_cells_reached: Option<usize>,
    /// Nodes merged by the percentile cull.
    pub culled_nodes: usize,
    pub build_s: f64,
}

/// Peak flux of one finest incident cell: (exit cell index a * n + b, value in 1/sr).
type PeakCells = Vec<(u32, f64)>;

/// Exit-square bounding box [a_lo, b_lo, a_hi, b_hi] of peak cells; empty when lo > hi.
type PeakBox = [f32; 4];
const NO_PEAK: PeakBox = [2.0, 2.0, -1.0, -1.0];

/// Exit points per dimension at which a node's child is sampled.
const EXIT_SAMPLES: usize = 2;

/// Exit quadrature per dimension for each blend's residual normalisation (equal projected
/// solid angle cells: the concentric map preserves area).
const NORMALISE_POINTS: usize = 32;

struct Builder<'a> {
    interp: &'a Interpolant,
    rank: Rank,
    k: u8,
    settings: &'a TreeSettings,
    /// Per depth 0..=k: per incident box, the blend at its centre and its residual factor.
    blends: Vec<Vec<(Blend, f64)>>,
    /// Per depth, per incident box: union of the peak boxes of its finest cells.
    peak_boxes: Vec<Vec<PeakBox>>,
    /// Per finest incident cell.
    peaks: Vec<PeakCells>,
    /// Per depth, per incident box: does the scene reach it (None: everything counts).
    reached: Option<(Vec<Vec<bool>>, u8)>,
    evaluations: AtomicU64,
    /// Level of the peak's cells: k, or finer (k + 1, rank 3 k + 2) when they must be extractable. Cells one level
    /// finer than all others are the only ones of the smallest size, so `aBSDF` classes every
    /// other cell as surround and finds the peak whatever its contrast.
    peak_depth: u8,
    /// The BSDF level (1/sr) Radiance will take out as Lambertian (estimated from the blends).
    lambertian_per_sr: f64,
    relocate_residual: bool,
}

/// Number of incident boxes per side at `depth` (rank 3 counts the dead half too).
fn boxes_per_side(depth: u8) -> usize {
    1usize << depth
}

impl<'a> Builder<'a> {
    fn incident_count(&self, depth: u8) -> usize {
        match self.rank {
            Rank::Four => boxes_per_side(depth) * boxes_per_side(depth),
            // Only the live half [0, 1/2) of dimension 0.
            Rank::Three => boxes_per_side(depth).div_ceil(2),
        }
    }

    /// Incident position of a box centre; the box index is a * n + b (rank 4) or a (rank 3).
    fn incident_centre(&self, depth: u8, index: usize) -> [f64; 2] {
        let n = boxes_per_side(depth);
        let w = 1.0 / n as f64;
        match self.rank {
            Rank::Four => [
                ((index / n) as f64 + 0.5) * w,
                ((index % n) as f64 + 0.5) * w,
            ],
            Rank::Three => [(index as f64 + 0.5) * w, 0.0],
        }
    }

    fn incident_direction(&self, depth: u8, index: usize) -> Direction {
        let p = self.incident_centre(depth, index);
        incident_from_position(self.rank, self.interp.component.incident_side(), &p)
    }

    /// The blend at `d`, the factor that brings its residual's exit integral to the blend's
    /// residual total, and the smallest residual value seen (after the factor).
    fn blend_with_factor(&self, d: &Direction) -> (Blend, f64, f64) {
        residual_factor(self.interp, self.interp.blend(d))
    }

    /// The peak's flux in the finest exit cells for one incident cell.
    fn peak_cells(&self, blend: &Blend) -> PeakCells {
        if blend.peak_fraction <= 0.0 {
            return Vec::new();
        }
        let n = boxes_per_side(self.peak_depth);
        let side = self.interp.component.exit_side();
        let cell_of = |d: &Direction| -> u32 {
            let d = if d.side() == Some(side) {
                *d
            } else {
                d.flip_side()
            };
            let (a, b) = disk_to_square(d.x(), d.y());
            let ia = ((a * n as f64) as usize).min(n - 1);
            let ib = ((b * n as f64) as usize).min(n - 1);
            (ia * n + ib) as u32
        };
        let mut fractions: Vec<(u32, f64)> = Vec::new();
        let mut sigma = blend.peak_sigma_rad;
        // A through peak (no wider than 3 degrees, or two cells) is drawn as a delta when it
        // must be extractable: spread over a few cells, some of them fall outside the cells a
        // view ray looks up, and aBSDF renders it as a delta anyway.
        let cell_rad = (std::f64::consts::PI).sqrt() / n as f64;
        if self.settings.peak == PeakPlacement::Extractable
            && sigma * FWHM_PER_SIGMA <= (2.0 * cell_rad).max(DELTA_FWHM_RAD)
        {
            sigma = 0.0;
        }
        if sigma <= 0.0 {
            // A delta. On a cell edge (rank 3 puts it on b = 1/2, where a lookup falls on
            // either side by rounding) it is shared by the two cells.
            let c = cell_of(&blend.specular);
            let d = if blend.specular.side() == Some(side) {
                blend.specular
            } else {
                blend.specular.flip_side()
            };
            let (_, b) = disk_to_square(d.x(), d.y());
            let edge = (b * n as f64).round();
            if (b * n as f64 - edge).abs() < 1e-9 && edge >= 1.0 && edge < n as f64 {
                let a = c as usize / n;
                let (lo, hi) = (a * n + edge as usize - 1, a * n + edge as usize);
                fractions.push((lo as u32, 0.5));
                fractions.push((hi as u32, 0.5));
            } else {
                fractions.push((c, 1.0));
            }
        } else {
            gaussian_points(&blend.specular, sigma, |d, w| {
                let c = cell_of(&d);
                match fractions.iter_mut().find(|e| e.0 == c) {
                    Some(e) => e.1 += w,
                    None => fractions.push((c, w)),
                }
            });
        }
        fractions.sort_by(|a, b| b.1.total_cmp(&a.1));
        if self.settings.peak == PeakPlacement::Extractable {
            fractions = extractable(fractions, n);
        }
        let omega = super::super::geom::cell_projected_solid_angle_sr(1.0 / n as f64);
        fractions
            .into_iter()
            .map(|(c, f)| (c, f * blend.peak_fraction / omega))
            .collect()
    }

    fn residual(&self, blend: &(Blend, f64), a: f64, b: f64) -> f64 {
        if blend.1 == 0.0 {
            return 0.0;
        }
        let e = exit_from_square(a, b, self.interp.component.exit_side());
        self.interp.residual_raw(&blend.0, &e) * blend.1
    }

    fn has_peak(&self, depth: u8, inc: usize, exit: [usize; 2]) -> bool {
        let p = self.peak_boxes[depth as usize][inc];
        if p[0] > p[2] {
            return false;
        }
        let w = 1.0 / boxes_per_side(depth) as f32;
        let (a0, b0) = (exit[0] as f32 * w, exit[1] as f32 * w);
        p[0] < a0 + w && p[2] > a0 && p[1] < b0 + w && p[3] > b0
    }

    fn is_dead(&self, depth: u8, inc_a: usize) -> bool {
        self.rank == Rank::Three && depth > 0 && inc_a >= boxes_per_side(depth) / 2
    }

    /// Incident index at `depth` for rank-specific coordinates.
    fn inc_index(&self, depth: u8, a: usize, b: usize) -> usize {
        match self.rank {
            Rank::Four => a * boxes_per_side(depth) + b,
            Rank::Three => a,
        }
    }

    /// Adds the peak's flux to the finest cells of a block (child means, branch order). In
    /// each incident cell, the residual of the peak's cells above the Lambertian level that
    /// Radiance will extract moves to the block's other exit cells of that incidence: so the
    /// extracted through value is the peak's flux alone, and the totals stay.
    fn add_peak(&self, coords: &[(usize, usize, usize, usize)], means: &mut [f64]) {
        let n = boxes_per_side(self.peak_depth);
        let mut groups: Vec<(usize, Vec<usize>)> = Vec::new();
        for (c, &(cia, cib, _, _)) in coords.iter().enumerate() {
            if self.is_dead(self.peak_depth, cia) {
                continue;
            }
            let inc = self.inc_index(self.peak_depth, cia, cib);
            match groups.iter_mut().find(|g| g.0 == inc) {
                Some(g) => g.1.push(c),
                None => groups.push((inc, vec![c])),
            }
        }
        for (inc, members) in groups {
            let flux_at = |c: usize| -> f64 {
                let (_, _, cea, ceb) = coords[c];
                let cell = (cea * n + ceb) as u32;
                self.peaks[inc]
                    .iter()
                    .filter(|p| p.0 == cell)
                    .map(|p| p.1)
                    .sum()
            };
            let (with, without): (Vec<usize>, Vec<usize>) =
                members.iter().partition(|&&c| flux_at(c) > 0.0);
            if self.relocate_residual && !with.is_empty() && !without.is_empty() {
                let mut excess = 0.0;
                for &c in &with {
                    let e = (means[c] - self.lambertian_per_sr).max(0.0);
                    means[c] -= e;
                    excess += e;
                }
                for &c in &without {
                    means[c] += excess / without.len() as f64;
                }
            }
            for &c in &with {
                means[c] += flux_at(c);
            }
        }
    }

    /// Builds the node at `depth` over incident box (ia, ib) and exit box (ea, eb).
    fn build(&self, depth: u8, ia: usize, ib: usize, ea: usize, eb: usize) -> Node {
        if self.is_dead(depth, ia) {
            return leaf(0.0);
        }
        let inc = self.inc_index(depth, ia, ib);
        let peak_here = self.has_peak(depth, inc, [ea, eb]);
        let coarse_limit = match &self.reached {
            Some((r, coarse)) if !r[depth as usize][inc] => Some(*coarse),
            _ => None,
        };
        let child_depth = depth + 1;
        let children = self.rank.children();
        let inc_dims = self.rank.incident_dims();
        // Samples of each child: its mean, and the deviation of its points.
        let wc = 1.0 / boxes_per_side(child_depth) as f64;
        let mut means = vec![0.0; children];
        let mut points: Vec<f64> = Vec::with_capacity(children * EXIT_SAMPLES * EXIT_SAMPLES);
        let mut child_coords = Vec::with_capacity(children);
        for (c, mean) in means.iter_mut().enumerate() {
            let bit = |d: usize| (c >> d) & 1;
            let (cia, cib) = if inc_dims == 2 {
                (2 * ia + bit(0), 2 * ib + bit(1))
            } else {
                (2 * ia + bit(0), 0)
            };
            let (cea, ceb) = (2 * ea + bit(inc_dims), 2 * eb + bit(inc_dims + 1));
            child_coords.push((cia, cib, cea, ceb));
            if self.is_dead(child_depth, cia) {
                continue;
            }
            let blend = &self.blends[child_depth as usize][self.inc_index(child_depth, cia, cib)];
            let mut sum = 0.0;
            for i in 0..EXIT_SAMPLES {
                for j in 0..EXIT_SAMPLES {
                    let a = (cea as f64 + (i as f64 + 0.5) / EXIT_SAMPLES as f64) * wc;
                    let b = (ceb as f64 + (j as f64 + 0.5) / EXIT_SAMPLES as f64) * wc;
                    let v = self.residual(blend, a, b);
                    points.push(v);
                    sum += v;
                }
            }
            *mean = sum / (EXIT_SAMPLES * EXIT_SAMPLES) as f64;
        }
        self.evaluations
            .fetch_add(points.len() as u64, Ordering::Relaxed);
        let live = child_coords
            .iter()
            .filter(|c| !self.is_dead(child_depth, c.0))
            .count()
            .max(1);
        let mean = means.iter().sum::<f64>() / live as f64;
        if !peak_here {
            let stop_for_scene = coarse_limit.is_some_and(|k| depth >= k);
            let flat = {
                let mad = points.iter().map(|v| (v - mean).abs()).sum::<f64>()
                    / points.len().max(1) as f64;
                // Each incident child's mean over the exit box: a merged node gives all
                // incidences in it one value, which moves their totals by the difference.
                let inc_children = 1usize << inc_dims;
                let mut inc_dev: f64 = 0.0;
                for ic in 0..inc_children {
                    let (sum, count) = (0..children)
                        .filter(|c| c & (inc_children - 1) == ic)
                        .filter(|&c| !self.is_dead(child_depth, child_coords[c].0))
                        .fold((0.0, 0usize), |(s, n), c| (s + means[c], n + 1));
                    if count > 0 {
                        inc_dev = inc_dev.max((sum / count as f64 - mean).abs());
                    }
                }
                mad <= self.settings.relative_tolerance * mean
                    + self.settings.absolute_tolerance_per_sr
                    && self.settings.total_tolerance.is_none_or(|t| {
                        inc_dev <= t * mean + 0.1 * self.settings.absolute_tolerance_per_sr
                    })
            };
            if stop_for_scene || (depth >= self.settings.min_depth && flat) {
                return leaf(mean);
            }
        }
        // A child is a cell of its own when it is at the finest level, or at the tree's level
        // and free of the peak (peak cells go one level finer, see `peak_depth`).
        let child_peak: Vec<bool> = child_coords
            .iter()
            .map(|&(cia, cib, cea, ceb)| {
                !self.is_dead(child_depth, cia)
                    && self.has_peak(
                        child_depth,
                        self.inc_index(child_depth, cia, cib),
                        [cea, ceb],
                    )
            })
            .collect();
        let terminal =
            |c: usize| child_depth >= self.peak_depth || (child_depth >= self.k && !child_peak[c]);
        if (0..children).all(terminal) {
            if child_depth == self.peak_depth && peak_here {
                self.add_peak(&child_coords, &mut means);
            }
            let mut values = vec![0.0; children];
            for (c, v) in means.iter().enumerate() {
                values[c_order(c, self.rank.dims())] = *v;
            }
            return Node::Leaf {
                log2_res: 1,
                values,
            };
        }
        let build_child = |c: usize| {
            if terminal(c) {
                return leaf(means[c]);
            }
            let (cia, cib, cea, ceb) = child_coords[c];
            self.build(child_depth, cia, cib, cea, ceb)
        };
        let nodes: Vec<Node> = if depth < 3 {
            (0..children).into_par_iter().map(build_child).collect()
        } else {
            (0..children).map(build_child).collect()
        };
        Node::Branch(nodes)
    }
}

/// A blend, the factor that brings its residual's exit integral (a midpoint rule over the exit
/// square) to the blend's residual total, and the smallest residual value seen (after the
/// factor).
fn residual_factor(interp: &Interpolant, b: Blend) -> (Blend, f64, f64) {
    let side = interp.component.exit_side();
    let n = NORMALISE_POINTS;
    let mut raw = 0.0;
    let mut min = f64::INFINITY;
    for i in 0..n {
        for j in 0..n {
            let e = exit_from_square(
                (i as f64 + 0.5) / n as f64,
                (j as f64 + 0.5) / n as f64,
                side,
            );
            let v = interp.residual_raw(&b, &e);
            raw += v;
            min = min.min(v);
        }
    }
    // Mean over the square times pi: the directional-hemispherical total.
    let raw_total = raw / (n * n) as f64 * std::f64::consts::PI;
    let factor = if raw_total > 0.0 {
        b.residual_total / raw_total
    } else {
        0.0
    };
    (b, factor, min * factor)
}

/// Position in a leaf's C-order grid (dimension 0 slowest) of branch child `c` (bit d = upper
/// half of dimension d).
fn c_order(c: usize, dims: usize) -> usize {
    (0..dims).fold(0, |idx, d| idx * 2 + ((c >> d) & 1))
}

fn leaf(v: f64) -> Node {
    Node::Leaf {
        log2_res: 0,
        values: vec![v],
    }
}

/// Points of a 2-D Gaussian of width `sigma` (rad) around `s`, equal weights summing to 1.
fn gaussian_points(s: &Direction, sigma: f64, visit: impl FnMut(Direction, f64)) {
    crate::geom::gaussian_points(s, sigma, 12, 16, visit);
}

/// `aBSDF` looks up 29 directions within 2.4 search radii (one radius is about one finest
/// cell) of the through direction; wherever the direction falls in its cell, they hit all 8
/// neighbours of that cell, but not always the cells beyond.
const EXTRACTION_REACH_CELLS: usize = 1;
/// Below this share of the flux in the cells extraction keeps, the peak is a broad lobe.
const EXTRACTABLE_SHARE: f64 = 0.5;

/// Keeps the cells `aBSDF` would class as peak (in descending order, each at least 1/8 of the
/// running mean, within reach of the brightest) and gives them the whole flux.
fn extractable(sorted: Vec<(u32, f64)>, n: usize) -> Vec<(u32, f64)> {
    let Some(&(top, _)) = sorted.first() else {
        return sorted;
    };
    let (ta, tb) = ((top as usize / n) as i64, (top as usize % n) as i64);
    let total: f64 = sorted.iter().map(|c| c.1).sum();
    let mut kept: Vec<(u32, f64)> = Vec::new();
    let mut sum = 0.0;
    for &(c, f) in &sorted {
        let (a, b) = ((c as usize / n) as i64, (c as usize % n) as i64);
        let near = (a - ta).unsigned_abs() as usize <= EXTRACTION_REACH_CELLS
            && (b - tb).unsigned_abs() as usize <= EXTRACTION_REACH_CELLS;
        if !near || sum > 8.0 * f * kept.len() as f64 {
            continue;
        }
        kept.push((c, f));
        sum += f;
    }
    if sum < EXTRACTABLE_SHARE * total || sum <= 0.0 {
        return sorted;
    }
    kept.into_iter()
        .map(|(c, f)| (c, f * total / sum))
        .collect()
}

/// Angular radius (rad) of an incident box around its centre direction.
fn box_radius(rank: Rank, side: crate::geom::Side, lo: [f64; 2], w: f64) -> f64 {
    let centre = incident_from_position(rank, side, &[lo[0] + 0.5 * w, lo[1] + 0.5 * w]);
    let mut r: f64 = 0.0;
    let steps = [0.0, 0.5, 1.0];
    for &s in &steps {
        for &t in &steps {
            let p = match rank {
                Rank::Four => [lo[0] + s * w, lo[1] + t * w],
                Rank::Three => [lo[0] + s * w, 0.0],
            };
            let d = incident_from_position(rank, side, &p);
            r = r.max(d.angle_to_deg(&centre).to_radians());
        }
    }
    r
}

/// Builds the tree of one component at 2^k cells per side.
///
/// Rank 3 when the interpolant is isotropic, rank 4 otherwise. Panics if k is outside
/// [`MIN_LOG2_RES`]..=[`MAX_LOG2_RES`] (callers check user input first).
pub fn generate_tree(interp: &Interpolant, settings: &TreeSettings) -> (TensorTree, TreeStats) {
    generate_tree_of_rank(interp, rank_for(interp), settings)
}

/// As [`generate_tree`], at a given rank (an isotropic component in a rank-4 file).
pub fn generate_tree_of_rank(
    interp: &Interpolant,
    rank: Rank,
    settings: &TreeSettings,
) -> (TensorTree, TreeStats) {
    let t0 = std::time::Instant::now();
    let k = settings.log2_res;
    assert!(
        (MIN_LOG2_RES..=MAX_LOG2_RES).contains(&k),
        "log2 resolution {k} outside {MIN_LOG2_RES}..={MAX_LOG2_RES}"
    );
    let mut b = Builder {
        interp,
        rank,
        k,
        settings,
        blends: Vec::new(),
        peak_boxes: Vec::new(),
        peaks: Vec::new(),
        reached: None,
        evaluations: AtomicU64::new(0),
        // Only transmission has a through component for aBSDF. Rank 3 shares the peak between
        // the two cells on either side of its axis, so it goes two levels finer (cheap: one
        // incident dimension); rank 4 one level, up to k = 9.
        peak_depth: match (settings.peak, interp.component.is_transmission(), rank) {
            (PeakPlacement::Extractable, true, Rank::Three) => k + 2,
            (PeakPlacement::Extractable, true, Rank::Four) if k < MAX_LOG2_RES => k + 1,
            _ => k,
        },
        lambertian_per_sr: 0.0,
        relocate_residual: settings.peak == PeakPlacement::Extractable,
    };
    // Blends at every incident box centre of every level. Below k the residual factor of
    // the level-k ancestor is kept: the exit integral does not change within a cell.
    let mut blends: Vec<Vec<(Blend, f64)>> = Vec::with_capacity(b.peak_depth as usize + 1);
    let mut min_residual = f64::INFINITY;
    for depth in 0..=b.peak_depth {
        let level: Vec<(Blend, f64)> = if depth <= k {
            let level: Vec<(Blend, f64, f64)> = (0..b.incident_count(depth))
                .into_par_iter()
                .map(|i| b.blend_with_factor(&b.incident_direction(depth, i)))
                .collect();
            if depth == k {
                min_residual = level.iter().map(|x| x.2).fold(f64::INFINITY, f64::min);
            }
            level.into_iter().map(|(bl, f, _)| (bl, f)).collect()
        } else {
            let shift = depth - k;
            let coarse = &blends[k as usize];
            (0..b.incident_count(depth))
                .into_par_iter()
                .map(|i| {
                    let parent = match rank {
                        Rank::Four => {
                            let m = boxes_per_side(depth);
                            let pm = boxes_per_side(k);
                            ((i / m) >> shift) * pm + ((i % m) >> shift)
                        }
                        Rank::Three => i >> shift,
                    };
                    (
                        interp.blend(&b.incident_direction(depth, i)),
                        coarse[parent].1,
                    )
                })
                .collect()
        };
        blends.push(level);
    }
    b.blends = blends;
    // What Radiance will extract as Lambertian: the smallest value, when in its range.
    b.lambertian_per_sr = if (LAMBERTIAN_LOW_PER_SR..LAMBERTIAN_HIGH_PER_SR).contains(&min_residual)
    {
        min_residual
    } else {
        0.0
    };
    b.evaluations.fetch_add(
        // Only the levels down to k are normalised; finer ones inherit the factor.
        b.blends
            .iter()
            .take(k as usize + 1)
            .map(|l| l.len() as u64)
            .sum::<u64>()
            * (NORMALISE_POINTS * NORMALISE_POINTS) as u64,
        Ordering::Relaxed,
    );
    // Peak cells of the finest incident cells, and their bounding boxes up the levels.
    b.peaks = b.blends[b.peak_depth as usize]
        .par_iter()
        .map(|blend| b.peak_cells(&blend.0))
        .collect();
    let n = boxes_per_side(b.peak_depth);
    let finest_boxes: Vec<PeakBox> = b
        .peaks
        .iter()
        .map(|cells| {
            let mut bx = NO_PEAK;
            let w = 1.0 / n as f32;
            for &(c, _) in cells {
                let (a, bb) = ((c as usize / n) as f32 * w, (c as usize % n) as f32 * w);
                bx = [
                    bx[0].min(a),
                    bx[1].min(bb),
                    bx[2].max(a + w),
                    bx[3].max(bb + w),
                ];
            }
            bx
        })
        .collect();
    let mut peak_boxes = vec![finest_boxes];
    for depth in (0..b.peak_depth).rev() {
        let finer = peak_boxes.last().expect("one level");
        let level: Vec<PeakBox> = (0..b.incident_count(depth))
            .map(|i| {
                let mut bx = NO_PEAK;
                let children: Vec<usize> = match rank {
                    Rank::Four => {
                        let m = boxes_per_side(depth);
                        let (a, c) = (i / m, i % m);
                        let fm = boxes_per_side(depth + 1);
                        vec![
                            2 * a * fm + 2 * c,
                            2 * a * fm + 2 * c + 1,
                            (2 * a + 1) * fm + 2 * c,
                            (2 * a + 1) * fm + 2 * c + 1,
                        ]
                    }
                    Rank::Three => vec![2 * i, 2 * i + 1],
                };
                for ch in children {
                    if let Some(p) = finer.get(ch) {
                        bx = [
                            bx[0].min(p[0]),
                            bx[1].min(p[1]),
                            bx[2].max(p[2]),
                            bx[3].max(p[3]),
                        ];
                    }
                }
                bx
            })
            .collect();
        peak_boxes.push(level);
    }
    peak_boxes.reverse();
    b.peak_boxes = peak_boxes;
    // Which incident boxes a scene reaches.
    let mut reached_cells = None;
    if let Some((_, region)) = settings
        .regions
        .iter()
        .find(|(c, _)| *c == interp.component)
    {
        let side = interp.component.incident_side();
        let levels: Vec<Vec<bool>> = (0..=k)
            .map(|depth| {
                let m = boxes_per_side(depth);
                let w = 1.0 / m as f64;
                (0..b.incident_count(depth))
                    .into_par_iter()
                    .map(|i| {
                        let lo = match rank {
                            Rank::Four => [(i / m) as f64 * w, (i % m) as f64 * w],
                            Rank::Three => [i as f64 * w, 0.0],
                        };
                        let centre = b.incident_direction(depth, i);
                        let reach = (box_radius(rank, side, lo, w) + region.margin_rad).cos();
                        region
                            .directions
                            .iter()
                            .any(|d| scene_dot(rank, d, &centre) >= reach)
                    })
                    .collect()
            })
            .collect();
        reached_cells = Some(levels[k as usize].iter().filter(|r| **r).count());
        b.reached = Some((levels, region.coarse_log2_res.min(k)));
    }
    let root = b.build(0, 0, 0, 0, 0);
    let mut tree = TensorTree::new(rank, root).expect("built to the format");
    let culled_nodes = match settings.cull_pct {
        Some(pct) => super::cull::cull_percentile(&mut tree, k, pct),
        None => 0,
    };
    let (leaves, values) = tree.leaf_and_value_counts();
    let stats = TreeStats {
        component: interp.component,
        rank: rank.dims(),
        log2_res: k,
        leaves,
        values,
        dense_values: match rank {
            Rank::Four => 1u64 << (4 * k as u32),
            Rank::Three => 1u64 << (3 * k as u32 - 1),
        },
        evaluations: b.evaluations.load(Ordering::Relaxed),
        incident_cells_with_peak: b.peaks.iter().filter(|p| !p.is_empty()).count(),
        incident_cells_reached: reached_cells,
        culled_nodes,
        build_s: t0.elapsed().as_secs_f64(),
    };
    (tree, stats)
}

/// Cosine between a scene direction and an incident cell's direction; for rank 3 (isotropic)
/// only the angle from the normal matters, so the azimuth is compared away.
fn scene_dot(rank: Rank, scene: &Direction, cell: &Direction) -> f64 {
    match rank {
        Rank::Four => scene.dot(cell),
        Rank::Three => {
            let (a, b) = (
                scene.theta_deg().to_radians(),
                cell.theta_deg().to_radians(),
            );
            (a - b).cos()
        }
    }
}

/// TensorTree3 for an isotropic interpolant, TensorTree4 otherwise.
pub fn rank_for(interp: &Interpolant) -> Rank {
    if interp.symmetry == crate::fit::symmetry::Symmetry::Isotropic {
        Rank::Three
    } else {
        Rank::Four
    }
}

/// A tree document of every component of a model that `settings` keeps (Visible band).
pub fn tree_document(
    model: &crate::fit::Model,
    components: &[Component],
    settings: &TreeSettings,
    material: crate::xml::Material,
) -> (crate::xml::BsdfDocument, Vec<TreeStats>) {
    use crate::xml::{BsdfData, BsdfDocument, DataBlock, WavelengthData};
    let mut blocks = Vec::new();
    let mut stats = Vec::new();
    let mut rank = Rank::Three;
    for it in model
        .interpolants
        .iter()
        .filter(|i| components.is_empty() || components.contains(&i.component))
    {
        if rank_for(it) == Rank::Four {
            rank = Rank::Four;
        }
    }
    for it in model
        .interpolants
        .iter()
        .filter(|i| components.is_empty() || components.contains(&i.component))
    {
        // One file has one rank: an isotropic component of an anisotropic set is built as
        // rank 4.
        let (t, s) = generate_tree_of_rank(it, rank, settings);
        blocks.push(DataBlock::tree(it.component, t));
        stats.push(s);
    }
    let doc = BsdfDocument {
        comments: vec![format!(
            "Produced by gonio {} from a fitted model of {}: tensor tree, 2^{} cells per side",
            env!("CARGO_PKG_VERSION"),
            model.sample_name.as_deref().unwrap_or("an unnamed sample"),
            settings.log2_res
        )],
        window_element_type: "System".into(),
        material,
        geometry: None,
        data: BsdfData::TensorTree {
            rank,
            spectra: vec![WavelengthData::visible(blocks)],
        },
        extra: vec![],
    };
    (doc, stats)
}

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
            let pos = super::tree_position(tree.rank(), inc, &inc.through());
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
            let fluxes = |t: &TensorTree| {
                exit_box_fluxes(t, &super::tree_position(t.rank(), inc, &inc.through()))
            };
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn branch_children_land_in_c_order() {
        // Child 1 is the upper half of dimension 0, the slowest in C order.
        assert_eq!(c_order(0b0001, 4), 8);
        assert_eq!(c_order(0b1000, 4), 1);
        assert_eq!(c_order(0b0011, 3), 6);
        let mut seen: Vec<usize> = (0..16).map(|c| c_order(c, 4)).collect();
        seen.sort();
        assert_eq!(seen, (0..16).collect::<Vec<_>>());
    }

    #[test]
    fn extractable_placement_keeps_the_flux_in_cells_extraction_counts() {
        let n = 64;
        // A core of four cells and a faint ring: the ring goes, the flux stays.
        let mut cells: Vec<(u32, f64)> = Vec::new();
        let at = |a: usize, b: usize| (a * n + b) as u32;
        cells.extend([
            (at(10, 10), 0.3),
            (at(10, 11), 0.25),
            (at(11, 10), 0.2),
            (at(11, 11), 0.15),
        ]);
        cells.extend([
            (at(9, 9), 0.02),
            (at(12, 12), 0.02),
            (at(12, 9), 0.01),
            (at(30, 30), 0.05),
        ]);
        cells.sort_by(|a, b| b.1.total_cmp(&a.1));
        let kept = extractable(cells, n);
        assert_eq!(kept.len(), 4, "{kept:?}");
        assert!((kept.iter().map(|c| c.1).sum::<f64>() - 1.0).abs() < 1e-12);
        // A broad lobe is left as it is.
        let broad: Vec<(u32, f64)> = (0..100).map(|i| (i as u32, 0.01)).collect();
        assert_eq!(extractable(broad.clone(), n), broad);
    }

    #[test]
    fn percentile_cull_merges_flat_blocks_and_keeps_a_peak() {
        use crate::ttree::cull::cull_percentile;
        // k = 2, rank 4: 16 lowest blocks; one holds a spike.
        let mut blocks: Vec<Node> = (0..16)
            .map(|i| Node::Leaf {
                log2_res: 1,
                values: (0..16).map(|j| 0.1 + 1e-4 * ((i + j) % 3) as f64).collect(),
            })
            .collect();
        if let Node::Leaf { values, .. } = &mut blocks[5] {
            values[3] = 50.0;
        }
        let mut t = TensorTree::new(Rank::Four, Node::Branch(blocks)).unwrap();
        let before = t.box_mean(&[0.0; 4], &[1.0; 4]);
        let merged = cull_percentile(&mut t, 2, 90.0);
        assert_eq!(merged, 15);
        assert!((t.box_mean(&[0.0; 4], &[1.0; 4]) - before).abs() < 1e-12);
        match t.root() {
            Node::Branch(c) => assert!(matches!(&c[5], Node::Leaf { log2_res: 1, .. })),
            other => panic!("{other:?}"),
        }
    }
}
