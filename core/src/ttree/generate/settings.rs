//! What a tree build is asked for, and what it did.

use crate::component::Component;
use crate::fit::Interpolant;
use crate::fit::symmetry::Symmetry;
use crate::geom::Direction;
use crate::ttree::Rank;
use serde::Serialize;

/// TensorTree3 for an isotropic interpolant, TensorTree4 otherwise.
pub fn rank_for(interp: &Interpolant) -> Rank {
    if interp.symmetry == Symmetry::Isotropic {
        Rank::Three
    } else {
        Rank::Four
    }
}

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

impl IncidentRegion {
    /// The regions a scene makes for `components`: each component's incident directions in
    /// the scene, reached within its margin, `coarse_log2_res` elsewhere.
    pub fn of_scene(
        scene: &crate::scene::Scene,
        components: &[Component],
        coarse_log2_res: u8,
    ) -> Vec<(Component, IncidentRegion)> {
        components
            .iter()
            .map(|&c| {
                (
                    c,
                    IncidentRegion {
                        directions: scene.incident_directions(c),
                        margin_rad: scene.margin_deg.to_radians(),
                        coarse_log2_res,
                    },
                )
            })
            .collect()
    }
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
    /// node's mean by more than this fraction of the child's total per steradian of projected
    /// solid angle (total / pi): a column's merges then move its total by at most this
    /// fraction; the final correction (see `exact`) then has little to take out. None: 2 % for
    /// rank 3 ([`RANK3_TOTAL_TOLERANCE`]), off for rank 4, where over every cell it would
    /// multiply the values several times. Either way, the nodes over a cell the correction
    /// cannot make exact are held to a tighter tolerance in a rebuild.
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

/// The total tolerance rank-3 trees are built with unless told otherwise: without it, nodes
/// merged across incidences where a lobe moves give a cell totals that only its own values
/// could make up, and from k = 7 it has too few of them.
pub const RANK3_TOTAL_TOLERANCE: f64 = 0.02;

impl TreeSettings {
    /// The total tolerance a tree of `rank` is built with.
    pub fn total_tolerance_for(&self, rank: Rank) -> Option<f64> {
        match (self.total_tolerance, rank) {
            (Some(t), _) => Some(t),
            (None, Rank::Three) => Some(RANK3_TOTAL_TOLERANCE),
            (None, Rank::Four) => None,
        }
    }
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
    pub band: crate::band::SpectralBand,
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
    /// Largest relative difference between an incident cell's total (depth k) and the model's
    /// mean total over the cell, before the final correction and after it.
    pub cell_total_error_before: f64,
    pub cell_total_error: f64,
    /// Largest relative change the correction's last step made to the values private to one
    /// incident cell (how far it had to bend the distribution to make that cell exact).
    pub cell_private_scale: f64,
    /// Builds it took: more than one when cells missed their totals and the nodes over them
    /// were rebuilt with a tighter total tolerance.
    pub builds: usize,
    /// Depth-k incident cells whose nodes were held to a tighter total tolerance.
    pub strict_cells: usize,
    pub build_s: f64,
}
