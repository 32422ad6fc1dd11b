//! The adaptive top-down construction: a node is split where the interpolant varies inside it
//! (see the module doc of [`super`]).

use super::settings::{
    MAX_LOG2_RES, MIN_LOG2_RES, PeakPlacement, TreeSettings, TreeStats, rank_for,
};
use super::{NORMALISE_POINTS, residual_factor};
use crate::fit::{Blend, Interpolant};
use crate::geom::Direction;
use crate::ttree::{Node, Rank, TensorTree, exit_from_square, incident_from_position};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// Radiance's Lambertian extraction range for trees (`bsdf_t.c`): [0.01/pi, 1.5/pi) 1/sr.
const LAMBERTIAN_LOW_PER_SR: f64 = 0.01 / std::f64::consts::PI;
const LAMBERTIAN_HIGH_PER_SR: f64 = 1.5 / std::f64::consts::PI;

/// Exit points per dimension at which a node's child is sampled.
const EXIT_SAMPLES: usize = 2;

/// Peak flux of one finest incident cell: (exit cell index a * n + b, value in 1/sr). The
/// `peak` module fills these in.
pub(super) type PeakCells = Vec<(u32, f64)>;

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
    pub(super) blends: Vec<Vec<(Blend, f64)>>,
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
}

/// Number of incident boxes per side at `depth` (rank 3 counts the dead half too).
pub(super) fn boxes_per_side(depth: u8) -> usize {
    1usize << depth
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

    pub(super) fn incident_direction(&self, depth: u8, index: usize) -> Direction {
        let p = self.incident_centre(depth, index);
        incident_from_position(self.rank, self.interp.component.incident_side(), &p)
    }

    /// The blend at `d`, the factor that brings its residual's exit integral to the blend's
    /// residual total, and the smallest residual value seen (after the factor).
    fn blend_with_factor(&self, d: &Direction) -> (Blend, f64, f64) {
        residual_factor(self.interp, self.interp.blend(d))
    }

    fn residual(&self, blend: &(Blend, f64), a: f64, b: f64) -> f64 {
        if blend.1 == 0.0 {
            return 0.0;
        }
        let e = exit_from_square(a, b, self.interp.component.exit_side());
        self.interp.residual_raw(&blend.0, &e) * blend.1
    }

    pub(super) fn is_dead(&self, depth: u8, inc_a: usize) -> bool {
        self.rank == Rank::Three && depth > 0 && inc_a >= boxes_per_side(depth) / 2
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

/// Position in a leaf's C-order grid (dimension 0 slowest) of branch child `c` (bit d = upper
/// half of dimension d).
pub(super) fn c_order(c: usize, dims: usize) -> usize {
    (0..dims).fold(0, |idx, d| idx * 2 + ((c >> d) & 1))
}

fn leaf(v: f64) -> Node {
    Node::Leaf {
        log2_res: 0,
        values: vec![v],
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
    b.place_peaks();
    let reached_cells = b.mark_reached();
    let root = b.build(0, 0, 0, 0, 0);
    let mut tree = TensorTree::new(rank, root).expect("built to the format");
    let culled_nodes = match settings.cull_pct {
        Some(pct) => crate::ttree::cull::cull_percentile(&mut tree, k, pct),
        None => 0,
    };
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
        build_s: t0.elapsed().as_secs_f64(),
    };
    (tree, stats)
}
