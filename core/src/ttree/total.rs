//! A tree's directional-hemispherical totals: for one incidence, the sum over the exit cells of
//! value x projected solid angle, which is pi times the tree's mean over the exit square (the
//! concentric map gives every exit cell of width w the projected solid angle pi w^2).

use super::{TensorTree, tree_position};
use crate::geom::Direction;
use std::f64::consts::PI;

/// Incident width of a lookup at a point: far below any cell.
const POINT_WIDTH: f64 = 1e-9;

impl TensorTree {
    /// The total for light arriving along `incident` (towards the source, on the component's
    /// incident side; only its x and y matter), looked up where Radiance looks the direction up:
    /// at the incident coordinates of [`tree_position`] of the direction and its through
    /// direction, read as [`hemispherical_total_at`](Self::hemispherical_total_at) reads them.
    /// This is what Radiance's `SDdirectHemi` gives for that direction.
    pub fn hemispherical_total(&self, incident: &Direction) -> f64 {
        self.hemispherical_total_at(&tree_position(self.rank(), incident, &incident.through()))
    }

    /// The total at an incident tree position (the first `rank.incident_dims()` coordinates of
    /// `pos`; any others are ignored, so a whole tree position will do): the exact exit integral
    /// of the incident cell holding the point, taken over an incident box 1e-9 wide from it. A point within 1e-9 below a cell's
    /// upper edge would mix in the next cell; callers that report per cell put their points
    /// inside a finest cell, never on an edge, where which side a lookup falls on is rounding.
    pub fn hemispherical_total_at(&self, pos: &[f64]) -> f64 {
        PI * self.exit_mean_at(pos, [0.0; 2], [1.0; 2])
    }

    /// The mean total over the incident box [lo, hi) (incident coordinates only): what
    /// Radiance's maxHemi takes the largest of over incident cells.
    pub fn hemispherical_total_over(&self, lo: &[f64], hi: &[f64]) -> f64 {
        PI * self.mean_over(lo, hi, [0.0; 2], [1.0; 2])
    }

    /// The mean over the exit box [exit_lo, exit_hi) at incident position `pos`, looked up as
    /// [`hemispherical_total_at`](Self::hemispherical_total_at) does.
    pub(crate) fn exit_mean_at(&self, pos: &[f64], exit_lo: [f64; 2], exit_hi: [f64; 2]) -> f64 {
        let n = self.rank().incident_dims();
        let mut hi = [0.0; 2];
        for (h, p) in hi.iter_mut().zip(&pos[..n]) {
            *h = (p + POINT_WIDTH).min(1.0);
        }
        self.mean_over(&pos[..n], &hi[..n], exit_lo, exit_hi)
    }

    /// The mean over incident box [lo, hi) x exit box [exit_lo, exit_hi).
    fn mean_over(&self, lo: &[f64], hi: &[f64], exit_lo: [f64; 2], exit_hi: [f64; 2]) -> f64 {
        let (n, d) = (self.rank().incident_dims(), self.rank().dims());
        let mut box_lo = [0.0; 4];
        let mut box_hi = [0.0; 4];
        box_lo[..n].copy_from_slice(&lo[..n]);
        box_hi[..n].copy_from_slice(&hi[..n]);
        box_lo[n..d].copy_from_slice(&exit_lo);
        box_hi[n..d].copy_from_slice(&exit_hi);
        self.box_mean(&box_lo[..d], &box_hi[..d])
    }
}
