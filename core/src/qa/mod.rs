//! QA of any BSDF document: the numbers a reviewer needs before trusting a file.
//!
//! - directional-hemispherical totals per incident direction and component (Klems: the sum of
//!   BSDF x projected solid angle over exit patches; trees: the exact integral over the tree's
//!   cells, averaged over incident cells no finer than 1/32, as Radiance's loader does);
//! - energy: T + R <= 1 per incident direction and side, with the excess;
//! - reciprocity: f(o, i) against the value of the reversed path, f(P i, P o) with P = same
//!   ring at phi + 180 for Klems (not the plain transpose), by sampling for trees;
//! - counts of negative and non-finite values, and structural defects;
//! - the worst incident direction of each check.
//!
//! Radiance silently clamps negatives and never raises an energy excess (`bsdf_m.c`,
//! `bsdf_t.c`); a certifying tool must report both.

mod klems;
mod tree;

use crate::component::Component;
use crate::geom::Side;
use crate::xml::{BsdfData, BsdfDocument, ScatteringData};
use serde::Serialize;

/// Tolerances of the checks that can fail a file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QaSettings {
    /// Allowed T + R above 1 (absolute).
    pub energy_tolerance: f64,
    /// Largest acceptable mean reciprocity deviation in percent; `None` reports without judging
    /// (model files such as WINDOW's "direct + uniform diffuse" are not reciprocal by design).
    pub max_reciprocity_avg_pct: Option<f64>,
    /// Pairs whose forward value is at or below this (1/sr) are left out of reciprocity, as
    /// checkBSDF does.
    pub reciprocity_floor_per_sr: f64,
}

impl Default for QaSettings {
    fn default() -> Self {
        QaSettings {
            energy_tolerance: 1e-9,
            max_reciprocity_avg_pct: None,
            reciprocity_floor_per_sr: 1e-4,
        }
    }
}

/// An incident direction (theta, phi in degrees) with a value found there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AtIncidence {
    pub theta_deg: f64,
    pub phi_deg: f64,
    /// The Klems patch, for Klems files.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub patch: Option<usize>,
    pub value: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReciprocityQa {
    /// The component the reversed paths were read from (itself for reflection).
    pub partner: Component,
    pub pairs: usize,
    pub min_pct: f64,
    pub avg_pct: f64,
    pub max_pct: f64,
    /// Incident direction of the worst pair, with its deviation in percent.
    pub worst: Option<AtIncidence>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ComponentQa {
    pub band: String,
    pub component: Component,
    pub radiance_name: &'static str,
    pub window_name: &'static str,
    /// Total per incident direction, in the file's incident order.
    pub totals: Vec<AtIncidence>,
    pub max_total: Option<AtIncidence>,
    pub min_total: Option<AtIncidence>,
    pub values: usize,
    pub negative_values: usize,
    pub non_finite_values: usize,
    pub min_value_per_sr: f64,
    pub max_value_per_sr: f64,
    /// Angular resolution as checkBSDF reports it: 2 sqrt(min projected solid angle / pi).
    pub resolution_deg: f64,
    pub reciprocity: Option<ReciprocityQa>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnergyQa {
    pub band: String,
    /// The side light arrives from.
    pub incident_side: Side,
    /// True when this side's transmission was taken from the other side by reciprocity.
    pub transmission_by_reciprocity: bool,
    pub has_reflection: bool,
    pub has_transmission: bool,
    /// Largest T + R over incident directions, where it occurs.
    pub worst: Option<AtIncidence>,
    /// Incident directions with T + R above 1 + tolerance.
    pub violations: usize,
    /// Largest T + R - 1 (negative when all is well).
    pub max_excess: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QaReport {
    pub kind: String,
    pub name: String,
    pub manufacturer: Option<String>,
    pub components: Vec<ComponentQa>,
    pub energy: Vec<EnergyQa>,
    /// Things that make the file unusable or untrustworthy, in words.
    pub defects: Vec<String>,
    pub passed: bool,
}

/// Checks a document.
pub fn check_document(doc: &BsdfDocument, settings: &QaSettings) -> QaReport {
    let mut components = Vec::new();
    let mut energy = Vec::new();
    let mut defects = Vec::new();
    for wd in doc.data.spectra() {
        for block in &wd.blocks {
            if let ScatteringData::Incomplete {
                values,
                expected,
                incident_basis,
                exit_basis,
            } = &block.data
            {
                defects.push(format!(
                    "{} {}: {} values where {exit_basis} x {incident_basis} needs {expected}; the block is unusable",
                    wd.band.name,
                    block.component,
                    values.len()
                ));
            }
        }
    }
    // One pass per band name: blocks of the same band may sit in several WavelengthData elements.
    let mut bands: Vec<&str> = doc
        .data
        .spectra()
        .iter()
        .map(|w| w.band.name.as_str())
        .collect();
    bands.sort();
    bands.dedup();
    for band in bands {
        let of = |c: Component| doc.block(band, c).map(|b| &b.data);
        match &doc.data {
            BsdfData::Klems { .. } => {
                klems::check_band(band, &of, settings, &mut components, &mut energy)
            }
            BsdfData::TensorTree { rank, .. } => {
                tree::check_band(*rank, band, &of, settings, &mut components, &mut energy)
            }
        }
    }
    for c in &components {
        if c.negative_values > 0 {
            defects.push(format!(
                "{} {}: {} negative values (Radiance clamps them to 0 without a word)",
                c.band, c.component, c.negative_values
            ));
        }
        if c.non_finite_values > 0 {
            defects.push(format!(
                "{} {}: {} values are NaN or infinite",
                c.band, c.component, c.non_finite_values
            ));
        }
        if let (Some(limit), Some(r)) = (settings.max_reciprocity_avg_pct, &c.reciprocity)
            && r.avg_pct > limit
        {
            defects.push(format!(
                "{} {}: mean reciprocity deviation {:.1} % exceeds {limit} %",
                c.band, c.component, r.avg_pct
            ));
        }
    }
    for e in &energy {
        if e.violations > 0 {
            let w = e.worst.expect("a violation has a worst direction");
            defects.push(format!(
                "{} {:?}-side incidence: T + R exceeds 1 at {} directions, by up to {:.4} (theta {:.1}, phi {:.1})",
                e.band, e.incident_side, e.violations, e.max_excess, w.theta_deg, w.phi_deg
            ));
        }
    }
    if components.is_empty() && defects.is_empty() {
        defects.push("no BSDF component in the file".into());
    }
    QaReport {
        kind: doc.kind_label(),
        name: doc.material.name.clone(),
        manufacturer: doc.material.manufacturer.clone(),
        passed: defects.is_empty(),
        components,
        energy,
        defects,
    }
}

/// Value statistics shared by both tabulations.
fn value_stats(values: impl Iterator<Item = f64>) -> (usize, usize, usize, f64, f64) {
    let (mut n, mut neg, mut bad, mut lo, mut hi) = (0, 0, 0, f64::INFINITY, f64::NEG_INFINITY);
    for v in values {
        n += 1;
        if !v.is_finite() {
            bad += 1;
            continue;
        }
        if v < 0.0 {
            neg += 1;
        }
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (n, neg, bad, lo, hi)
}

fn extremes(totals: &[AtIncidence]) -> (Option<AtIncidence>, Option<AtIncidence>) {
    let finite = || totals.iter().filter(|t| t.value.is_finite()).copied();
    (
        finite().max_by(|a, b| a.value.total_cmp(&b.value)),
        finite().min_by(|a, b| a.value.total_cmp(&b.value)),
    )
}

/// Relative deviations |a - b| / max(a, b), in percent, as checkBSDF computes them.
#[derive(Default)]
struct Deviations {
    n: usize,
    sum: f64,
    min: f64,
    max: f64,
    worst: Option<AtIncidence>,
}

impl Deviations {
    fn add(&mut self, forward: f64, reverse: f64, at: (f64, f64, Option<usize>)) {
        let d = 100.0 * (forward - reverse).abs() / forward.max(reverse);
        if self.n == 0 || d < self.min {
            self.min = d;
        }
        if self.n == 0 || d > self.max {
            self.max = d;
            self.worst = Some(AtIncidence {
                theta_deg: at.0,
                phi_deg: at.1,
                patch: at.2,
                value: d,
            });
        }
        self.n += 1;
        self.sum += d;
    }
    fn finish(self, partner: Component) -> Option<ReciprocityQa> {
        (self.n > 0).then(|| ReciprocityQa {
            partner,
            pairs: self.n,
            min_pct: self.min,
            avg_pct: self.sum / self.n as f64,
            max_pct: self.max,
            worst: self.worst,
        })
    }
}

/// Folds per-direction R and T totals (same incident directions) into the energy check.
fn energy_check(
    band: &str,
    side: Side,
    r: Option<&[AtIncidence]>,
    t: Option<&[AtIncidence]>,
    t_by_reciprocity: bool,
    settings: &QaSettings,
) -> Option<EnergyQa> {
    let n = r.map(<[_]>::len).or(t.map(<[_]>::len))?;
    let mut worst: Option<AtIncidence> = None;
    let mut violations = 0;
    for k in 0..n {
        let base = r.or(t).expect("one of them is present")[k];
        let sum = r.map_or(0.0, |r| r[k].value) + t.map_or(0.0, |t| t[k].value);
        if sum > 1.0 + settings.energy_tolerance {
            violations += 1;
        }
        if worst.is_none_or(|w| sum > w.value) {
            worst = Some(AtIncidence { value: sum, ..base });
        }
    }
    Some(EnergyQa {
        band: band.to_string(),
        incident_side: side,
        transmission_by_reciprocity: t_by_reciprocity,
        has_reflection: r.is_some(),
        has_transmission: t.is_some(),
        max_excess: worst.map_or(f64::NEG_INFINITY, |w| w.value - 1.0),
        worst,
        violations,
    })
}

#[cfg(test)]
mod tests;
