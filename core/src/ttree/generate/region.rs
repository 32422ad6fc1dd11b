//! Which incident cells a scene reaches: the builder keeps full resolution only there.

use super::build::{Builder, boxes_per_side};
use crate::geom::{Direction, Side};
use crate::ttree::{Rank, incident_from_position};
use rayon::prelude::*;

impl Builder<'_> {
    /// Marks, per level, the incident boxes the scene's region of this component reaches, and
    /// returns how many finest cells it reaches (`None` without a region).
    pub(super) fn mark_reached(&mut self) -> Option<usize> {
        let (settings, interp, k, rank) = (self.settings, self.interp, self.k, self.rank);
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
                    (0..self.incident_count(depth))
                        .into_par_iter()
                        .map(|i| {
                            let lo = match rank {
                                Rank::Four => [(i / m) as f64 * w, (i % m) as f64 * w],
                                Rank::Three => [i as f64 * w, 0.0],
                            };
                            let centre = self.incident_direction(depth, i);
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
            self.reached = Some((levels, region.coarse_log2_res.min(k)));
        }
        reached_cells
    }
}

/// Angular radius (rad) of an incident box around its centre direction.
fn box_radius(rank: Rank, side: Side, lo: [f64; 2], w: f64) -> f64 {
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
