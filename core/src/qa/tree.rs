//! QA of tensor trees.

use super::{
    AtIncidence, ComponentQa, Deviations, EnergyQa, QaSettings, energy_check, extremes, value_stats,
};
use crate::component::Component;
use crate::geom::{Side, cell_projected_solid_angle_sr};
use crate::ttree::{Rank, TensorTree, exit_from_square, incident_from_position, tree_position};
use crate::xml::ScatteringData;
use std::f64::consts::PI;

/// Incident cells are never taken finer than this for totals: Radiance's loader averages over
/// boxes of max(smallest leaf, 1/32) when it finds a tree's largest total.
const COARSEST_TOTAL_CELL: f64 = 1.0 / 32.0;

fn tree(d: Option<&ScatteringData>) -> Option<&TensorTree> {
    match d {
        Some(ScatteringData::Tree(t)) => Some(t),
        _ => None,
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Over {
    Point,
    Cell,
}

/// Width of the incident cells totals are reported on.
fn total_cell_width(trees: &[&TensorTree]) -> f64 {
    trees
        .iter()
        .map(|t| t.finest_width())
        .fold(f64::INFINITY, f64::min)
        .clamp(COARSEST_TOTAL_CELL, 1.0)
}

/// Lower corners of the incident cells of width `w`: a grid over the square for rank 4 (the
/// second index fastest), the live half [0, 1/2) of dimension 0 for rank 3.
fn incident_cells(rank: Rank, w: f64) -> Vec<[f64; 2]> {
    let n = (1.0 / w).round() as usize;
    match rank {
        Rank::Four => (0..n * n)
            .map(|k| [(k / n) as f64 * w, (k % n) as f64 * w])
            .collect(),
        Rank::Three => (0..n / 2).map(|k| [k as f64 * w, 0.0]).collect(),
    }
}

/// Totals per incident cell of width `w`: pi times the mean over the whole exit square, an
/// exact integral over the tree's cells, at the cell's centre (`Point`, what Radiance's
/// SDdirectHemi gives for that direction) or over the whole cell (`Cell`, what its maxHemi
/// takes the largest of). Rank 3 covers only the live half [0, 1/2).
pub(super) fn totals(t: &TensorTree, side: Side, w: f64, over: Over) -> Vec<AtIncidence> {
    // Points sit at the centre of a finest cell inside each reporting cell, never on a cell
    // edge, where which side a lookup falls on is rounding.
    let f = t.finest_width();
    let at = if w > 1.5 * f {
        0.5 * w + 0.5 * f
    } else {
        0.5 * w
    };
    let dims = t.rank().incident_dims();
    incident_cells(t.rank(), w)
        .into_iter()
        .map(|lo| {
            let d = incident_from_position(t.rank(), side, &lo.map(|x| x + at));
            let value = match over {
                // A point is looked up where Radiance puts that direction.
                Over::Point => t.hemispherical_total(&d),
                Over::Cell => t.hemispherical_total_over(&lo[..dims], &lo.map(|x| x + w)[..dims]),
            };
            AtIncidence {
                theta_deg: d.theta_deg(),
                phi_deg: d.phi_deg(),
                patch: None,
                value,
            }
        })
        .collect()
}

pub(super) fn check_band<'a>(
    rank: Rank,
    band: &str,
    of: &dyn Fn(Component) -> Option<&'a ScatteringData>,
    settings: &QaSettings,
    components: &mut Vec<ComponentQa>,
    energy: &mut Vec<EnergyQa>,
) {
    for c in Component::ALL {
        let Some(t) = tree(of(c)) else { continue };
        let w = total_cell_width(&[t]);
        let totals = totals(t, c.incident_side(), w, Over::Point);
        let (_, min_total) = extremes(&totals);
        let (max_total, _) = extremes(&self::totals(t, c.incident_side(), w, Over::Cell));
        let (n, negative_values, non_finite_values, lo, hi) = value_stats(t.values());
        let reciprocity =
            tree(of(c.reciprocal())).and_then(|p| reciprocity(rank, t, p, c, settings));
        components.push(ComponentQa {
            band: band.to_string(),
            component: c,
            radiance_name: c.radiance_name(),
            window_name: c.window_name(),
            totals,
            max_total,
            min_total,
            values: n,
            negative_values,
            non_finite_values,
            min_value_per_sr: lo,
            max_value_per_sr: hi,
            resolution_deg: (2.0 * (cell_projected_solid_angle_sr(t.finest_width()) / PI).sqrt())
                .to_degrees(),
            reciprocity,
        });
    }
    for side in [Side::Front, Side::Back] {
        let r = tree(of(Component::from_sides(side, side)));
        let t = tree(of(Component::from_sides(side, side.opposite())));
        let present: Vec<&TensorTree> = r.into_iter().chain(t).collect();
        if present.is_empty() {
            continue;
        }
        let w = total_cell_width(&present);
        let rt = r.map(|x| totals(x, side, w, Over::Point));
        let tt = t.map(|x| totals(x, side, w, Over::Point));
        if let Some(e) = energy_check(band, side, rt.as_deref(), tt.as_deref(), false, settings) {
            energy.push(e);
        }
    }
}

/// Sample grid of reciprocity checks: the finest leaves, but at most 16 per dimension (16^4
/// pairs for rank 4).
fn sample_count(t: &TensorTree) -> usize {
    ((1.0 / t.finest_width()).round() as usize).clamp(4, 16)
}

fn reciprocity(
    rank: Rank,
    t: &TensorTree,
    partner: &TensorTree,
    c: Component,
    settings: &QaSettings,
) -> Option<super::ReciprocityQa> {
    let n = sample_count(t);
    let step = 1.0 / n as f64;
    let mut dev = Deviations::default();
    for lo in incident_cells(rank, step) {
        let i = incident_from_position(rank, c.incident_side(), &lo.map(|x| x + 0.5 * step));
        for a in 0..n {
            for b in 0..n {
                let o = exit_from_square(
                    (a as f64 + 0.5) * step,
                    (b as f64 + 0.5) * step,
                    c.exit_side(),
                );
                let f = t.lookup(&tree_position(rank, &i, &o));
                if !f.is_finite() || f <= settings.reciprocity_floor_per_sr {
                    continue;
                }
                // The reversed path: light arrives along o and leaves along i.
                let g = partner.lookup(&tree_position(rank, &o, &i));
                if g.is_finite() {
                    dev.add(f, g.max(0.0), (i.theta_deg(), i.phi_deg(), None));
                }
            }
        }
    }
    dev.finish(c.reciprocal())
}
