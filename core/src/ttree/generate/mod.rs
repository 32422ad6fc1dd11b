//! Tensor trees from an interpolant, built top-down.
//!
//! Radiance's bsdf2ttree tabulates all 2^(rank k) values and then `rttree_reduce` merges what
//! is flat. Here a node is split only where the interpolant varies inside it: each of its
//! 2^rank children is integrated over its exit box (2 x 2 Gauss-Legendre points, at the
//! incident child's centre), and the node stays one value when, for every incident child, its
//! samples' mean absolute deviation from the node's mean is within
//! `relative_tolerance * mean + absolute_tolerance_per_sr`: that deviation is what merging adds
//! to the exit distribution's L1 error of that incidence there, so summed over the hemisphere
//! the L1 error of every incidence's scattering is bounded by `relative * T + absolute * pi`,
//! whatever k. A finest cell whose samples vary more than a mergeable node's is integrated
//! again on up to 8 x 8 points. The dense table is never allocated: memory follows the leaves.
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
//! Totals are exact per incident cell: each cell's residual is first normalised to the model's
//! mean residual total over the cell, and after the build (and any cull) `exact` scales the
//! residual until every cell at level k holds the model's mean total over it (peak included),
//! the part no shared node can give going into the values that belong to that cell alone
//! (away from the peak, and by at most half of them). Where that still leaves a cell off by
//! more than [`CELL_TOTAL_TARGET`] (its nodes merged across cells whose totals differ,
//! and too little of its flux its own), the tree is built again with the nodes over that cell
//! held to a tighter total tolerance, halved at each build: the tree grows where exactness
//! needs it and nowhere else.
//!
//! The modules: `settings` (what a build is asked for and what it did), `build` (the
//! top-down construction), `exact` (the model's cell means and the totals' correction),
//! `peak` (where the peak's flux goes), `region` (which incident cells a scene reaches),
//! `document` (the XML document of a model's trees) and `compare` (trees against the model
//! and against each other).

mod build;
mod compare;
mod document;
mod exact;
mod peak;
mod region;
mod settings;

pub use build::{generate_tree, generate_tree_of_rank};
pub use compare::{
    CellTotalError, IncidenceError, compare_cell_totals, compare_trees, compare_with_interpolant,
    judging_incidences,
};
pub use document::tree_document;
pub use exact::CELL_TOTAL_TARGET;
pub use settings::{
    IncidentRegion, MAX_LOG2_RES, MIN_LOG2_RES, PeakPlacement, RANK3_TOTAL_TOLERANCE, TreeSettings,
    TreeStats, rank_for,
};

use super::exit_from_square;
use crate::fit::{Blend, Interpolant};

/// Exit quadrature per dimension for each blend's residual normalisation (equal projected
/// solid angle cells: the concentric map preserves area).
const NORMALISE_POINTS: usize = 32;

/// A blend, the factor that brings its residual's exit integral (a midpoint rule over the exit
/// square) to the blend's residual total, and the smallest residual value seen (after the
/// factor).
fn residual_factor(interp: &Interpolant, b: Blend) -> (Blend, f64, f64) {
    let total = b.residual_total;
    residual_factor_to(interp, b, total)
}

/// As [`residual_factor`], to `total` instead of the blend's own residual total.
fn residual_factor_to(interp: &Interpolant, b: Blend, total: f64) -> (Blend, f64, f64) {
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
        total / raw_total
    } else {
        0.0
    };
    (b, factor, min * factor)
}

#[cfg(test)]
mod tests;
