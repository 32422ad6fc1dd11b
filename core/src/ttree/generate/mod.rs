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
//!
//! The modules: `settings` (what a build is asked for and what it did), `build` (the
//! top-down construction), `peak` (where the peak's flux goes), `region` (which incident cells
//! a scene reaches), `document` (the XML document of a model's trees) and `compare` (trees
//! against the model and against each other).

mod build;
mod compare;
mod document;
mod peak;
mod region;
mod settings;

pub use build::{generate_tree, generate_tree_of_rank};
pub use compare::{IncidenceError, compare_trees, compare_with_interpolant, judging_incidences};
pub use document::tree_document;
pub use settings::{
    IncidentRegion, MAX_LOG2_RES, MIN_LOG2_RES, PeakPlacement, TreeSettings, TreeStats, rank_for,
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

#[cfg(test)]
mod tests;
