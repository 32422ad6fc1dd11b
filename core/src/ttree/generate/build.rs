//! The adaptive top-down construction: a node is split where the interpolant varies inside it
//! (see the module doc of [`super`]).

use super::exact::{model_cell_means, pyramid};
use super::settings::{
    MAX_LOG2_RES, MIN_LOG2_RES, PeakPlacement, TreeSettings, TreeStats, rank_for,
};
use super::{NORMALISE_POINTS, residual_factor_to};
use crate::fit::{Blend, Interpolant};
use crate::geom::Direction;
use crate::ttree::{Node, Rank, TensorTree, exit_from_square, incident_from_position};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// Radiance's Lambertian extraction range for trees (`bsdf_t.c`): [0.01/pi, 1.5/pi) 1/sr.
const LAMBERTIAN_LOW_PER_SR: f64 = 0.01 / std::f64::consts::PI;
const LAMBERTIAN_HIGH_PER_SR: f64 = 1.5 / std::f64::consts::PI;

/// Exit points per dimension at which a node's child is sampled (Gauss-Legendre: exact for
/// cubics in each dimension).
const EXIT_SAMPLES: usize = 2;
/// A finest cell whose samples still vary is integrated again on up to this many points per
/// dimension, doubling from `EXIT_SAMPLES` until its mean settles.
const MAX_EXIT_SAMPLES: usize = 8;
/// Incident Gauss points per dimension for the model's mean total over a cell.
const CELL_POINTS: usize = 6;

/// Peak flux of one finest incident cell: (exit cell index a * n + b, value in 1/sr, in the
/// tree's own precision). The `peak` module fills these in; a rank-4 build holds one per cell
/// of 2^-8, so they are boxed to their length.
pub(super) type PeakCells = Box<[(u32, f32)]>;

/// Exit-square bounding box [a_lo, b_lo, a_hi, b_hi] of peak cells; empty when lo > hi.
pub(super) type PeakBox = [f32; 4];
pub(super) const NO_PEAK: PeakBox = [2.0, 2.0, -1.0, -1.0];

/// One component's build: the interpolant, the settings, and what is prepared before the
/// top-down pass (blends per level, peak cells and their boxes, the scene's reach).
pub(super) struct Builder<'a> {
    pub(super) interp: &'a Interpolant,
    pub(super) rank: Rank,
    pub(super) k: u8,
    pub(super) settings: &'a TreeSettings,
    /// Per depth 0..=k: per incident box, the blend at its centre and its residual factor.
    /// Boxes finer than k (where the peak's cells are) take their depth-k cell's: the residual
    /// is normalised per cell of k anyway, and a level of 4^(k + 1) blends would be the
    /// largest thing a rank-4 build holds.
    blends: Vec<Vec<(Blend, f64)>>,
    /// Per depth, per incident box: union of the peak boxes of its finest cells.
    pub(super) peak_boxes: Vec<Vec<PeakBox>>,
    /// Per finest incident cell.
    pub(super) peaks: Vec<PeakCells>,
    /// Per depth, per incident box: does the scene reach it (None: everything counts).
    pub(super) reached: Option<(Vec<Vec<bool>>, u8)>,
    pub(super) evaluations: AtomicU64,
    /// Level of the peak's cells: k, or finer (k + 1, rank 3 k + 2) when they must be extractable. Cells one level
    /// finer than all others are the only ones of the smallest size, so `aBSDF` classes every
    /// other cell as surround and finds the peak whatever its contrast.
    pub(super) peak_depth: u8,
    /// The BSDF level (1/sr) Radiance will take out as Lambertian (estimated from the blends).
    pub(super) lambertian_per_sr: f64,
    pub(super) relocate_residual: bool,
    /// Per depth 0..=k, per incident box: the model's mean total over it (peak included) and
    /// the residual part of it (the means of the depth-k cells it holds).
    target_total: Vec<Vec<f64>>,
    target_residual: Vec<Vec<f64>>,
    /// Gauss-Legendre nodes and weights for the exit samples, per point count.
    exit_rules: Vec<(usize, Vec<(f64, f64)>)>,
    /// The settings' total tolerance for this rank.
    total_tolerance: Option<f64>,
    /// Per depth 0..=k, per incident box: how many builds found a depth-k cell inside it off
    /// its total (empty before the first); each such build halves the total tolerance of
    /// the nodes over it, starting from `strict_start`.
    strict: Vec<Vec<u8>>,
    /// The total tolerance of the nodes over a missed cell at its first rebuild.
    strict_start: f64,
}

/// The first rebuild holds the nodes over missed cells to this many times the largest
/// relative error a cell had before the first build's correction: a tolerance of the order of
/// what the merges moved. A nearly Lambertian reflection whose cells differ by a part in 10^3
/// starts near 0.01; a transmission whose merges moved a cell by 5 % at the rank's loosest.
const STRICT_PER_ERROR: f64 = 10.0;

/// The peak's cells of a rank-4 tree are at least this deep (2^-8 wide, under a degree at 75
/// degrees), so that the through fraction a renderer reads at an incidence is within 5 % of
/// the model's there at any k.
const PEAK_INCIDENT_DEPTH: u8 = 8;

/// Builds of one tree at most: the first, and rebuilds with the nodes over the cells it
/// missed held to ever tighter totals.
const MAX_BUILDS: usize = 8;

/// The loosest total tolerance of the nodes over a missed cell at its first rebuild, per
/// rank. Rank 4 may start loose: its merges are not held to totals at all by default, and
/// ten times the values of a k = 7 tree are what 0.02 over every cell costs.
fn strict_total_tolerance(rank: Rank) -> f64 {
    match rank {
        Rank::Three => 0.005,
        Rank::Four => 0.5,
    }
}

/// Number of incident boxes per side at `depth` (rank 3 counts the dead half too).
pub(super) fn boxes_per_side(depth: u8) -> usize {
    1usize << depth
}

/// Whether incident coordinate `a` (dimension 0's box index) at `depth` is in rank 3's dead
/// upper half.
pub(super) fn is_dead(rank: Rank, depth: u8, a: usize) -> bool {
    rank == Rank::Three && depth > 0 && a >= boxes_per_side(depth) / 2
}

/// The incident boxes at `depth + 1` inside box `i` at `depth` (a * n + b, or a).
pub(super) fn incident_children(rank: Rank, depth: u8, i: usize) -> Vec<usize> {
    match rank {
        Rank::Four => {
            let (a, b) = (i / boxes_per_side(depth), i % boxes_per_side(depth));
            let fm = boxes_per_side(depth + 1);
            vec![
                2 * a * fm + 2 * b,
                2 * a * fm + 2 * b + 1,
                (2 * a + 1) * fm + 2 * b,
                (2 * a + 1) * fm + 2 * b + 1,
            ]
        }
        Rank::Three => vec![2 * i, 2 * i + 1],
    }
}

/// The index at depth `to` (<= `from`) of the incident box holding box `inc` at `from`.
pub(super) fn incident_ancestor(rank: Rank, inc: usize, from: u8, to: u8) -> usize {
    let shift = from - to;
    match rank {
        Rank::Four => {
            let n = boxes_per_side(from);
            ((inc / n) >> shift) * boxes_per_side(to) + ((inc % n) >> shift)
        }
        Rank::Three => inc >> shift,
    }
}

impl<'a> Builder<'a> {
    pub(super) fn incident_count(&self, depth: u8) -> usize {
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

    /// The blend and residual factor of incident box `inc` at `depth` (its depth-k cell's when
    /// finer).
    fn blend_at(&self, depth: u8, inc: usize) -> &(Blend, f64) {
        if depth <= self.k {
            &self.blends[depth as usize][inc]
        } else {
            &self.blends[self.k as usize][incident_ancestor(self.rank, inc, depth, self.k)]
        }
    }

    pub(super) fn incident_direction(&self, depth: u8, index: usize) -> Direction {
        let p = self.incident_centre(depth, index);
        incident_from_position(self.rank, self.interp.component.incident_side(), &p)
    }

    /// The blend at `d`, the factor that brings its residual's exit integral to `total` (the
    /// model's mean residual total over the cell `d` is the centre of), and the smallest
    /// residual value seen (after the factor).
    fn blend_with_factor(&self, d: &Direction, total: f64) -> (Blend, f64, f64) {
        residual_factor_to(self.interp, self.interp.blend(d), total)
    }

    /// The model's mean total over incident box `inc` at `depth` (its depth-k ancestor's when
    /// finer).
    fn target_total_at(&self, depth: u8, inc: usize) -> f64 {
        if depth <= self.k {
            self.target_total[depth as usize][inc]
        } else {
            self.target_total[self.k as usize][incident_ancestor(self.rank, inc, depth, self.k)]
        }
    }

    /// The mean of the residual over exit box (cea, ceb) of width `wc` on `n` x `n`
    /// Gauss-Legendre points; the points' values are pushed onto `points` when given.
    fn exit_mean(
        &self,
        blend: &(Blend, f64),
        (cea, ceb): (usize, usize),
        wc: f64,
        n: usize,
        mut points: Option<&mut Vec<f64>>,
    ) -> f64 {
        let rule = &self
            .exit_rules
            .iter()
            .find(|r| r.0 == n)
            .expect("a rule per point count")
            .1;
        let mut sum = 0.0;
        for &(x, wx) in rule {
            for &(y, wy) in rule {
                let v = self.residual(blend, (cea as f64 + x) * wc, (ceb as f64 + y) * wc);
                if let Some(p) = points.as_deref_mut() {
                    p.push(v);
                }
                sum += wx * wy * v;
            }
        }
        self.evaluations
            .fetch_add((n * n) as u64, Ordering::Relaxed);
        sum
    }

    /// A finest cell's mean: its first samples' mean where they agree as a mergeable node's
    /// must, else integrated again on twice the points per dimension until the mean moves by
    /// less than a part in 10^4 (of itself, plus a hundredth of the absolute tolerance) or
    /// `MAX_EXIT_SAMPLES` is reached.
    fn settled_mean(
        &self,
        blend: &(Blend, f64),
        exit: (usize, usize),
        wc: f64,
        first: (f64, &[f64]),
    ) -> f64 {
        let (mut mean, samples) = first;
        let mad = samples.iter().map(|v| (v - mean).abs()).sum::<f64>() / samples.len() as f64;
        let abs = self.settings.absolute_tolerance_per_sr;
        // As flat as a node that may merge: the samples' mean is the cell's.
        if mad <= self.settings.relative_tolerance * mean.abs() + abs {
            return mean;
        }
        let mut n = EXIT_SAMPLES;
        while n < MAX_EXIT_SAMPLES {
            n *= 2;
            let next = self.exit_mean(blend, exit, wc, n, None);
            let settled = (next - mean).abs() <= 1e-4 * next.abs() + 0.01 * abs;
            mean = next;
            if settled {
                break;
            }
        }
        mean
    }

    fn residual(&self, blend: &(Blend, f64), a: f64, b: f64) -> f64 {
        if blend.1 == 0.0 {
            return 0.0;
        }
        let e = exit_from_square(a, b, self.interp.component.exit_side());
        self.interp.residual_raw(&blend.0, &e) * blend.1
    }

    /// The total tolerance of a node over incident box `inc` at `depth`: the rank's, or
    /// tighter where a build missed a cell inside it.
    fn node_total_tolerance(&self, depth: u8, inc: usize) -> Option<f64> {
        let level = self.strict.get(depth as usize).map_or(0, |l| l[inc]);
        if level == 0 {
            return self.total_tolerance;
        }
        let strict = self.strict_start * 0.5f64.powi(level as i32 - 1);
        Some(self.total_tolerance.map_or(strict, |t| t.min(strict)))
    }

    /// Marks the depth-k cells a build missed, and every box over them, for the next build;
    /// `before` is the largest cell error before the first build's correction.
    fn tighten(&mut self, missed: &[usize], before: f64) {
        if self.strict.is_empty() {
            self.strict_start =
                (STRICT_PER_ERROR * before).clamp(1e-4, strict_total_tolerance(self.rank));
            self.strict = (0..=self.k)
                .map(|d| vec![0; self.cells_per_level(d)])
                .collect();
        }
        let mut marked: Vec<Vec<bool>> = self.strict.iter().map(|l| vec![false; l.len()]).collect();
        for &c in missed {
            for d in 0..=self.k {
                marked[d as usize][incident_ancestor(self.rank, c, self.k, d)] = true;
            }
        }
        for (level, marks) in self.strict.iter_mut().zip(marked) {
            for (l, m) in level.iter_mut().zip(marks) {
                *l += u8::from(m);
            }
        }
    }

    /// Incident boxes at `depth` as indexed (rank 3's dead half included).
    fn cells_per_level(&self, depth: u8) -> usize {
        match self.rank {
            Rank::Four => boxes_per_side(depth) * boxes_per_side(depth),
            Rank::Three => boxes_per_side(depth),
        }
    }

    pub(super) fn is_dead(&self, depth: u8, inc_a: usize) -> bool {
        is_dead(self.rank, depth, inc_a)
    }

    /// Incident index at `depth` for rank-specific coordinates.
    pub(super) fn inc_index(&self, depth: u8, a: usize, b: usize) -> usize {
        match self.rank {
            Rank::Four => a * boxes_per_side(depth) + b,
            Rank::Three => a,
        }
    }

    /// Builds the node at `depth` over incident box (ia, ib) and exit box (ea, eb).
    fn build(&self, depth: u8, ia: usize, ib: usize, ea: usize, eb: usize) -> Node {
        if self.is_dead(depth, ia) {
            return leaf(0.0);
        }
        let inc = self.inc_index(depth, ia, ib);
        let peak_here = self.has_peak(depth, inc, [ea, eb]);
        // Levels below the tree's own (a peak's cells, one finer) are never coarsened.
        let coarse_limit = match &self.reached {
            Some((r, coarse)) if r.get(depth as usize).is_some_and(|l| !l[inc]) => Some(*coarse),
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
                // Kept in place so that child c's samples are points[c * per_child..].
                points.extend([0.0; EXIT_SAMPLES * EXIT_SAMPLES]);
                continue;
            }
            let blend = self.blend_at(child_depth, self.inc_index(child_depth, cia, cib));
            *mean = self.exit_mean(blend, (cea, ceb), wc, EXIT_SAMPLES, Some(&mut points));
        }
        let per_child = EXIT_SAMPLES * EXIT_SAMPLES;
        let live = child_coords
            .iter()
            .filter(|c| !self.is_dead(child_depth, c.0))
            .count()
            .max(1);
        let mean = means.iter().sum::<f64>() / live as f64;
        if !peak_here {
            let stop_for_scene = coarse_limit.is_some_and(|k| depth >= k);
            let total_tolerance = self.node_total_tolerance(depth, inc);
            // Merging gives every incidence in the node one value over its exit box. Per
            // incident child, that moves its exit distribution by the mean |sample - mean| over
            // the box (its L1 error there, per unit of projected solid angle) and its total by
            // |its mean - mean|: the first is held to the relative and absolute tolerances, the
            // second to `total_tolerance` of the child's whole total (the exit boxes of a
            // column sum to the hemisphere, so a column's merges move its total by at most
            // that fraction).
            let flat = {
                let inc_children = 1usize << inc_dims;
                let mut ok = true;
                for ic in 0..inc_children {
                    let members: Vec<usize> = (0..children)
                        .filter(|c| c & (inc_children - 1) == ic)
                        .filter(|&c| !self.is_dead(child_depth, child_coords[c].0))
                        .collect();
                    if members.is_empty() {
                        continue;
                    }
                    let (cia, cib, _, _) = child_coords[members[0]];
                    let t =
                        self.target_total_at(child_depth, self.inc_index(child_depth, cia, cib));
                    let child_mean =
                        members.iter().map(|&c| means[c]).sum::<f64>() / members.len() as f64;
                    let l1 = members
                        .iter()
                        .flat_map(|&c| &points[c * per_child..(c + 1) * per_child])
                        .map(|v| (v - mean).abs())
                        .sum::<f64>()
                        / (members.len() * per_child) as f64;
                    ok &= l1
                        <= self.settings.relative_tolerance * mean
                            + self.settings.absolute_tolerance_per_sr
                        && total_tolerance.is_none_or(|tol| {
                            (child_mean - mean).abs() <= tol * t / std::f64::consts::PI
                        });
                    if !ok {
                        break;
                    }
                }
                ok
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
        // Cells of the finest size hold their mean over the cell, not over a few samples.
        for (c, &(cia, cib, cea, ceb)) in child_coords.iter().enumerate() {
            if terminal(c) && !self.is_dead(child_depth, cia) {
                let blend = self.blend_at(child_depth, self.inc_index(child_depth, cia, cib));
                let first = (means[c], &points[c * per_child..(c + 1) * per_child]);
                means[c] = self.settled_mean(blend, (cea, ceb), wc, first);
            }
        }
        if (0..children).all(terminal) {
            if child_depth == self.peak_depth && peak_here {
                self.add_peak(&child_coords, &mut means);
            }
            let mut values = vec![0.0; children];
            for (c, v) in means.iter().enumerate() {
                values[c_order(c, self.rank.dims())] = *v as f32;
            }
            return Node::Leaf {
                log2_res: 1,
                values: values.into(),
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

/// Position in a leaf's C-order grid (dimension 0 slowest) of branch child `c` (bit d = upper
/// half of dimension d).
pub(super) fn c_order(c: usize, dims: usize) -> usize {
    (0..dims).fold(0, |idx, d| idx * 2 + ((c >> d) & 1))
}

fn leaf(v: f64) -> Node {
    Node::Leaf {
        log2_res: 0,
        values: smallvec::smallvec![v as f32],
    }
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
        // Only transmission has a through component for aBSDF, and it reads the peak of the
        // incident cell an incidence falls in: cells of k = 5 span 3.5 degrees at 75, where
        // a fabric's direct-direct fraction changes by a fifth over that. Rank 3 goes three
        // levels finer (cheap: one incident dimension); rank 4 one level finer, and to 2^8
        // cells per side at least.
        peak_depth: match (settings.peak, interp.component.is_transmission(), rank) {
            (PeakPlacement::Extractable, true, Rank::Three) => k + 3,
            (PeakPlacement::Extractable, true, Rank::Four) => {
                (k + 1).clamp(PEAK_INCIDENT_DEPTH, MAX_LOG2_RES)
            }
            _ => k,
        },
        lambertian_per_sr: 0.0,
        relocate_residual: settings.peak == PeakPlacement::Extractable,
        target_total: Vec::new(),
        target_residual: Vec::new(),
        exit_rules: std::iter::successors(Some(EXIT_SAMPLES), |n| {
            (*n < MAX_EXIT_SAMPLES).then_some(n * 2)
        })
        .map(|n| (n, crate::klems::gauss_legendre(n)))
        .collect(),
        total_tolerance: settings.total_tolerance_for(rank),
        strict: Vec::new(),
        strict_start: 0.0,
    };
    // The model's mean totals over the depth-k cells, and over every coarser box.
    let cell_means = model_cell_means(interp, rank, k, CELL_POINTS);
    b.target_total = pyramid(rank, k, cell_means.iter().map(|m| m.total()).collect());
    b.target_residual = pyramid(rank, k, cell_means.iter().map(|m| m.residual).collect());
    // Blends at every incident box centre of every level down to k.
    let mut blends: Vec<Vec<(Blend, f64)>> = Vec::with_capacity(k as usize + 1);
    let mut min_residual = f64::INFINITY;
    for depth in 0..=k {
        let level: Vec<(Blend, f64, f64)> = (0..b.incident_count(depth))
            .into_par_iter()
            .map(|i| {
                b.blend_with_factor(
                    &b.incident_direction(depth, i),
                    b.target_residual[depth as usize][i],
                )
            })
            .collect();
        if depth == k {
            min_residual = level.iter().map(|x| x.2).fold(f64::INFINITY, f64::min);
        }
        blends.push(level.into_iter().map(|(bl, f, _)| (bl, f)).collect());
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
        b.blends.iter().map(|l| l.len() as u64).sum::<u64>()
            * (NORMALISE_POINTS * NORMALISE_POINTS) as u64,
        Ordering::Relaxed,
    );
    b.place_peaks();
    let reached_cells = b.mark_reached();
    // Build, correct, and where a cell's total is still off (its nodes merged across cells
    // whose totals differ, and too little of its flux is its own), build again with the
    // nodes over it held to a tighter total tolerance: the tree grows only where exactness
    // needs it.
    let mut builds = 0;
    let mut first_before = None;
    let (tree, culled_nodes, correction) = loop {
        builds += 1;
        let mut tree = TensorTree::new(rank, b.build(0, 0, 0, 0, 0)).expect("built to the format");
        let culled_nodes = match settings.cull_pct {
            Some(pct) => crate::ttree::cull::cull_percentile(&mut tree, k, pct),
            None => 0,
        };
        let correction = b.correct_totals(tree.root_mut(), &cell_means);
        let before = *first_before.get_or_insert(correction.before);
        // A culled tree is one its user asked to merge past exactness, and a scene's tree one
        // asked to be small: a k = 8 scene tree held exact over the cells it reaches is seven
        // times the values (18.6 million against 2.7), so both keep what the correction gives.
        let missed = &correction.missed;
        if missed.is_empty()
            || builds == MAX_BUILDS
            || settings.cull_pct.is_some()
            || b.reached.is_some()
        {
            break (tree, culled_nodes, correction);
        }
        b.tighten(missed, before);
    };
    let strict_cells = b
        .strict
        .last()
        .map_or(0, |l| l.iter().filter(|&&x| x > 0).count());
    let (leaves, values) = tree.leaf_and_value_counts();
    let stats = TreeStats {
        band: interp.band,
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
        cell_total_error_before: correction.before,
        cell_total_error: correction.after,
        cell_private_scale: correction.largest_private_scale,
        builds,
        strict_cells,
        build_s: t0.elapsed().as_secs_f64(),
    };
    (tree, stats)
}
