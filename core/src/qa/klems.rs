//! QA of Klems matrices.

use super::{
    AtIncidence, ComponentQa, Deviations, EnergyQa, QaSettings, energy_check, extremes, value_stats,
};
use crate::component::Component;
use crate::geom::Side;
use crate::klems::{KlemsMatrix, PatchIndex};
use crate::xml::ScatteringData;

fn matrix(d: Option<&ScatteringData>) -> Option<&KlemsMatrix> {
    match d {
        Some(ScatteringData::Klems(m)) => Some(m),
        _ => None,
    }
}

fn totals(m: &KlemsMatrix, side: Side) -> Vec<AtIncidence> {
    let b = m.incident_basis();
    m.hemispherical_totals()
        .into_iter()
        .enumerate()
        .map(|(i, value)| {
            let d = b.incident_centre(PatchIndex(i), side);
            AtIncidence {
                theta_deg: d.theta_deg(),
                phi_deg: d.phi_deg(),
                patch: Some(i),
                value,
            }
        })
        .collect()
}

pub(super) fn check_band<'a>(
    band: &str,
    of: &dyn Fn(Component) -> Option<&'a ScatteringData>,
    settings: &QaSettings,
    components: &mut Vec<ComponentQa>,
    energy: &mut Vec<EnergyQa>,
) {
    for c in Component::ALL {
        let Some(m) = matrix(of(c)) else { continue };
        let side = c.incident_side();
        let totals = totals(m, side);
        let (max_total, min_total) = extremes(&totals);
        let (values, negative_values, non_finite_values, lo, hi) =
            value_stats(m.values_per_sr().iter().copied());
        let min_lambda = m
            .exit_basis()
            .lambdas_sr()
            .into_iter()
            .fold(f64::INFINITY, f64::min);
        let reciprocity = matrix(of(c.reciprocal())).and_then(|n| reciprocity(m, n, c, settings));
        components.push(ComponentQa {
            band: band.to_string(),
            component: c,
            radiance_name: c.radiance_name(),
            window_name: c.window_name(),
            totals,
            max_total,
            min_total,
            values,
            negative_values,
            non_finite_values,
            min_value_per_sr: lo,
            max_value_per_sr: hi,
            resolution_deg: (2.0 * (min_lambda / std::f64::consts::PI).sqrt()).to_degrees(),
            reciprocity,
        });
    }
    for side in [Side::Front, Side::Back] {
        let r = matrix(of(Component::from_sides(side, side)));
        let t_comp = Component::from_sides(side, side.opposite());
        let (t, by_reciprocity) = match matrix(of(t_comp)) {
            Some(t) => (Some(t.clone()), false),
            // Radiance answers a missing transmission direction from the other by reciprocity.
            None => (
                matrix(of(t_comp.reciprocal())).map(KlemsMatrix::reciprocal),
                true,
            ),
        };
        if let (Some(r), Some(t)) = (r, &t)
            && !r.incident_basis().same_rings(t.incident_basis())
        {
            continue; // no common incident directions to add up
        }
        let rt = r.map(|m| totals(m, side));
        let tt = t.as_ref().map(|m| totals(m, side));
        if let Some(e) = energy_check(
            band,
            side,
            rt.as_deref(),
            tt.as_deref(),
            by_reciprocity && t.is_some(),
            settings,
        ) {
            energy.push(e);
        }
    }
}

/// f(o, i) against the partner's f(P i, P o).
fn reciprocity(
    m: &KlemsMatrix,
    partner: &KlemsMatrix,
    c: Component,
    settings: &QaSettings,
) -> Option<super::ReciprocityQa> {
    let (bi, bo) = (m.incident_basis(), m.exit_basis());
    if !partner.incident_basis().same_rings(bo) || !partner.exit_basis().same_rings(bi) {
        return None;
    }
    let mut dev = Deviations::default();
    for o in 0..bo.len() {
        for i in 0..bi.len() {
            let f = m.get(PatchIndex(o), PatchIndex(i));
            if !f.is_finite() || f <= settings.reciprocity_floor_per_sr {
                continue;
            }
            let g = partner.get(
                bi.opposite_patch(PatchIndex(i)),
                bo.opposite_patch(PatchIndex(o)),
            );
            if !g.is_finite() {
                continue;
            }
            let d = bi.incident_centre(PatchIndex(i), c.incident_side());
            dev.add(f, g.max(0.0), (d.theta_deg(), d.phi_deg(), Some(i)));
        }
    }
    dev.finish(c.reciprocal())
}
