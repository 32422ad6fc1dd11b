//! The certification gate: what must hold before a reviewer may sign a BSDF file. Each check is
//! a function of the document and of what the measurement says at each measured incidence
//! ([`Reading`]: the readings' own hemispherical total and peak, taken from a measurement set or
//! from the summaries a fitted model keeps of it):
//!
//! - measurement: the readings themselves broke no physical bound (the fit's measurement
//!   faults: a scan integrating above 1, T + R read above 1 at one incidence), which no file
//!   made from them can mend;
//! - energy: T + R at most 1 at every incident direction (the QA report's energy check);
//! - qa: reciprocity (mean deviation within a tolerance) and no defects;
//! - totals: the file's total at each measured incidence against the readings' total;
//! - peak: a measured peak is still there: in a Klems table it lands in its own exit patch; in
//!   a tree, Radiance's aBSDF extracts a through peak within a tolerance of the model's
//!   direct-direct fraction, and a reflection peak's brightest cell keeps a good part of it;
//! - metadata: the Material names the sample, its maker, product, device type and thickness,
//!   with no placeholders;
//! - window (for a file of the WINDOW profile): WINDOW's engine reads it whole (both bands, all
//!   four components on Klems Full, one block per WavelengthData, its Material fields), and
//!   every component that was not measured is named with how it was derived.

use crate::band::SpectralBand;
use crate::component::Component;
use crate::fit::ingest::MeasurementFault;
use crate::fit::peak::fit_peak;
use crate::fit::scan::{specular, trapezoid_total};
use crate::fit::{FitSettings, Model, noise_floor};
use crate::geom::{Direction, Side};
use crate::klems::{KlemsMatrix, PatchIndex};
use crate::measure::MeasurementSet;
use crate::peak::{ComponentView, analyse_through};
use crate::qa::{QaReport, QaSettings, check_document};
use crate::ttree::{TensorTree, exit_from_square, tree_position};
use crate::window::{Derived, window_problems};
use crate::xml::{BsdfData, BsdfDocument, Material, ScatteringData};
use serde::{Deserialize, Serialize};

/// The gate's tolerances.
#[derive(Debug, Clone, PartialEq)]
pub struct GateSettings {
    /// Mean reciprocity deviation a certified file may show (percent). Measured fabrics reach a
    /// few percent; the Klems averaging over large patches adds to it.
    pub reciprocity_pct: f64,
    /// A file's total may differ from the readings' by this much (absolute) plus
    /// `totals_rel` of the readings' total: a Klems patch averages over incidences around the
    /// measured one.
    pub totals_abs: f64,
    pub totals_rel: f64,
    /// Peaks holding less than this flux fraction are not checked.
    pub min_peak_fraction: f64,
    /// What aBSDF extracts from a tree may differ from the model's direct-direct fraction by
    /// this (relative).
    pub through_tolerance: f64,
    /// Trees: the brightest cell at a measured incidence must hold this much of a measured
    /// reflection peak's flux.
    pub peak_cell_fraction: f64,
    /// Trees: the exit resolution (log2 of cells per side) that brightest cell is judged at,
    /// the k the tree was made with.
    pub tree_log2_res: u8,
    /// Who the file is for.
    pub profile: GateProfile,
}

/// The consumer a file is certified for.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum GateProfile {
    #[default]
    Radiance,
    /// WINDOW, with the components the file holds without having measured them.
    Window { derived: Vec<Derived> },
}

impl Default for GateSettings {
    fn default() -> Self {
        GateSettings {
            reciprocity_pct: 15.0,
            totals_abs: 0.02,
            totals_rel: 0.05,
            min_peak_fraction: 0.01,
            through_tolerance: 0.05,
            peak_cell_fraction: 0.25,
            tree_log2_res: 6,
            profile: GateProfile::Radiance,
        }
    }
}

/// Values that mark metadata as not filled in.
pub const PLACEHOLDERS: [&str; 7] = [
    "manufacturer",
    "unknown",
    "unnamed sample",
    "other",
    "n/a",
    "none",
    "",
];

/// One check of the gate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GateCheck {
    pub name: String,
    pub passed: bool,
    pub detail: String,
}

/// What must hold before a file may be certified.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gate {
    pub passed: bool,
    pub checks: Vec<GateCheck>,
}

/// A measured incidence: the total integrated from its readings against the file's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TotalError {
    pub component: String,
    #[serde(default)]
    pub band: SpectralBand,
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    pub measured_total: f64,
    pub file_total: f64,
    pub difference: f64,
}

/// What the measurement says at one measured incidence.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    pub band: SpectralBand,
    pub component: Component,
    pub incident: Direction,
    /// The readings' hemispherical total (BSDF x |cos| integrated over their triangles).
    pub total: f64,
    /// The flux fraction of the specular peak fitted to the readings, if they show one.
    pub peak_fraction: Option<f64>,
}

impl Reading {
    /// The readings of a fitted model: the summaries its fit kept of every scan.
    pub fn of_model(model: &Model) -> Vec<Reading> {
        model
            .interpolants
            .iter()
            .flat_map(|it| {
                it.scans.iter().map(|sc| Reading {
                    band: it.band,
                    component: it.component,
                    incident: sc.incident,
                    total: sc.measured_total,
                    peak_fraction: sc.peak.map(|p| p.fraction),
                })
            })
            .collect()
    }

    /// The readings of a measurement set, integrated and their peaks fitted as the fit does
    /// (its noise floor per component, its peak settings). Scans whose angles are unusable are
    /// left out; the fit refuses them with their place.
    pub fn of_set(set: &MeasurementSet, settings: &FitSettings) -> Vec<Reading> {
        let mut out = Vec::new();
        for (band, component) in set
            .bands()
            .into_iter()
            .flat_map(|b| set.components().into_iter().map(move |c| (b, c)))
        {
            let scans: Vec<(Direction, Vec<(Direction, f64)>)> = set
                .scans
                .iter()
                .filter(|s| s.band == band && s.component == component)
                .filter_map(|s| Some((s.incident().ok()?, s.exit_readings())))
                .collect();
            let floor = noise_floor(scans.iter().flat_map(|(_, p)| p.iter().map(|x| x.1)));
            for (incident, pts) in scans {
                let peak = fit_peak(&specular(component, &incident), &pts, floor, &settings.peak);
                out.push(Reading {
                    band,
                    component,
                    incident,
                    total: trapezoid_total(&pts),
                    peak_fraction: peak.map(|p| p.fraction),
                });
            }
        }
        out
    }
}

/// What a fitted model says a file must keep of a peak: the direct-direct (or specular)
/// fraction at an incidence.
pub trait PeakTruth {
    fn peak_fraction(&self, component: Component, incident: &Direction) -> Option<f64>;
}

impl PeakTruth for Model {
    fn peak_fraction(&self, component: Component, incident: &Direction) -> Option<f64> {
        self.interpolant(component)
            .map(|it| it.blend(incident).peak_fraction)
    }
}

/// The gate of a document, with the QA report it ran and the totals it compared.
#[derive(Debug, Clone)]
pub struct GateReport {
    pub gate: Gate,
    pub qa: QaReport,
    pub totals: Vec<TotalError>,
}

/// Every check of the gate, in order: measurement, energy, qa, totals, peak, metadata.
pub fn check(
    doc: &BsdfDocument,
    readings: &[Reading],
    faults: &[MeasurementFault],
    truth: &dyn PeakTruth,
    settings: &GateSettings,
) -> GateReport {
    let qa = check_document(
        doc,
        &QaSettings {
            max_reciprocity_avg_pct: Some(settings.reciprocity_pct),
            ..QaSettings::default()
        },
    );
    let (totals_check, totals) = totals(doc, readings, settings);
    let mut checks = vec![
        measurement(faults),
        energy(&qa),
        reciprocity(&qa, settings),
        totals_check,
        peaks(doc, readings, truth, settings),
        metadata(&doc.material),
    ];
    if let GateProfile::Window { derived } = &settings.profile {
        checks.push(window(doc, derived));
    }
    GateReport {
        gate: Gate {
            passed: checks.iter().all(|c| c.passed),
            checks,
        },
        qa,
        totals,
    }
}

/// The readings broke no physical bound: a fault is the measurement's (most often its
/// calibration's), and a file made from it would carry it.
pub fn measurement(faults: &[MeasurementFault]) -> GateCheck {
    GateCheck {
        name: "measurement".into(),
        passed: faults.is_empty(),
        detail: match faults {
            [] => "no measurement faults".into(),
            [one] => format!("measurement fault: {one}"),
            [first, rest @ ..] => {
                format!("{} measurement faults; the first: {first}", rest.len() + 1)
            }
        },
    }
}

/// T + R at most 1 at every incident direction.
pub fn energy(qa: &QaReport) -> GateCheck {
    let violations: usize = qa.energy.iter().map(|e| e.violations).sum();
    GateCheck {
        name: "energy".into(),
        passed: violations == 0,
        detail: format!(
            "T + R above 1 at {violations} incident directions; largest excess {:+.2e}",
            qa.energy
                .iter()
                .map(|e| e.max_excess)
                .fold(f64::NEG_INFINITY, f64::max)
        ),
    }
}

/// The QA report passed: reciprocity within its tolerance, no defects.
pub fn reciprocity(qa: &QaReport, settings: &GateSettings) -> GateCheck {
    // Name the band when there is more than one (a WINDOW file holds Visible and Solar).
    let several_bands = qa
        .components
        .iter()
        .any(|c| c.band != qa.components[0].band);
    let recip: Vec<String> = qa
        .components
        .iter()
        .filter_map(|c| {
            c.reciprocity.as_ref().map(|r| {
                if several_bands {
                    format!("{} {} {:.2} %", c.band, c.component, r.avg_pct)
                } else {
                    format!("{} {:.2} %", c.component, r.avg_pct)
                }
            })
        })
        .collect();
    GateCheck {
        name: "qa".into(),
        passed: qa.passed,
        detail: format!(
            "reciprocity (mean deviation, at most {} %): {}; defects: {}",
            settings.reciprocity_pct,
            if recip.is_empty() {
                "no reversed paths in the file".into()
            } else {
                recip.join(", ")
            },
            if qa.defects.is_empty() {
                "none".into()
            } else {
                qa.defects.join("; ")
            }
        ),
    }
}

/// The file's component in a band, as Klems or tree.
fn view(doc: &BsdfDocument, band: SpectralBand, c: Component) -> Option<ComponentView<'_>> {
    match &doc.block(band.name(), c)?.data {
        ScatteringData::Klems(m) => Some(ComponentView::Klems(m)),
        ScatteringData::Tree(t) => Some(ComponentView::Tree(t)),
        _ => None,
    }
}

/// The file's total at an incidence: its Klems patch's, or the tree's where Radiance looks
/// the direction up.
fn file_total(view: &ComponentView, incident: &Direction) -> f64 {
    match view {
        ComponentView::Klems(m) => {
            m.hemispherical_total(m.incident_basis().incident_patch(incident))
        }
        ComponentView::Tree(t) => t.hemispherical_total(incident),
    }
}

/// The file's totals at the measured incidences against the readings'.
pub fn totals(
    doc: &BsdfDocument,
    readings: &[Reading],
    settings: &GateSettings,
) -> (GateCheck, Vec<TotalError>) {
    let totals: Vec<TotalError> = readings
        .iter()
        .filter_map(|r| {
            let file_total = file_total(&view(doc, r.band, r.component)?, &r.incident);
            Some(TotalError {
                component: r.component.radiance_name().into(),
                band: r.band,
                theta_in_deg: r.incident.theta_deg(),
                phi_in_deg: r.incident.phi_deg(),
                measured_total: r.total,
                file_total,
                difference: file_total - r.total,
            })
        })
        .collect();
    let worst = totals
        .iter()
        .max_by(|a, b| a.difference.abs().total_cmp(&b.difference.abs()));
    let outside = totals
        .iter()
        .filter(|t| {
            t.difference.abs() > settings.totals_abs + settings.totals_rel * t.measured_total.abs()
        })
        .count();
    let check = GateCheck {
        name: "totals".into(),
        passed: !totals.is_empty() && outside == 0,
        detail: format!(
            "{} measured incidences, {outside} outside {} + {} % of the reading total; largest difference {}",
            totals.len(),
            settings.totals_abs,
            settings.totals_rel * 100.0,
            worst.map_or("-".into(), |w| format!(
                "{:+.4} ({} {} at {:.1}, {:.1})",
                w.difference, w.band, w.component, w.theta_in_deg, w.phi_in_deg
            ))
        ),
    };
    (check, totals)
}

/// Every measured peak is still in the file.
pub fn peaks(
    doc: &BsdfDocument,
    readings: &[Reading],
    truth: &dyn PeakTruth,
    settings: &GateSettings,
) -> GateCheck {
    let mut bad = Vec::new();
    let mut checked = 0usize;
    for r in readings {
        let Some(fraction) = r.peak_fraction.filter(|f| *f > settings.min_peak_fraction) else {
            continue;
        };
        let Some(v) = view(doc, r.band, r.component) else {
            continue;
        };
        checked += 1;
        let at = |what: String| {
            format!(
                "{} at ({:.1}, {:.1}): {what}",
                r.component,
                r.incident.theta_deg(),
                r.incident.phi_deg()
            )
        };
        let problem = match &v {
            ComponentView::Klems(m) => klems_peak(m, r),
            ComponentView::Tree(_) if r.component.is_transmission() => {
                tree_through_peak(&v, r, truth, settings)
            }
            ComponentView::Tree(t) => tree_reflection_peak(t, r, fraction, settings),
        };
        if let Some(p) = problem {
            bad.push(at(p));
        }
    }
    GateCheck {
        name: "peak".into(),
        passed: bad.is_empty(),
        detail: if !bad.is_empty() {
            bad.join("; ")
        } else if matches!(doc.data, BsdfData::TensorTree { .. }) {
            format!(
                "{checked} measured peaks: aBSDF extracts each through peak within {} %, and a reflection peak's brightest cell keeps at least {} %",
                settings.through_tolerance * 100.0,
                settings.peak_cell_fraction * 100.0
            )
        } else {
            format!("{checked} measured peaks land in their own exit patch")
        },
    }
}

/// A Klems table keeps a peak in its own exit patch: the largest value at the measured
/// incidence's patch is the specular direction's.
fn klems_peak(m: &KlemsMatrix, r: &Reading) -> Option<String> {
    let p = m.incident_basis().incident_patch(&r.incident);
    let want = m
        .exit_basis()
        .exit_patch(&specular(r.component, &r.incident));
    let best = (0..m.exit_basis().len())
        .map(PatchIndex)
        .max_by(|a, b| m.get(*a, p).total_cmp(&m.get(*b, p)))
        .unwrap_or(want);
    (best != want).then(|| {
        format!(
            "largest value in exit patch {} instead of the peak's {}",
            best.0, want.0
        )
    })
}

/// Radiance's aBSDF extracts a tree's through peak, with the model's direct-direct fraction
/// at the incidence of the cell it reads.
fn tree_through_peak(
    v: &ComponentView,
    r: &Reading,
    truth: &dyn PeakTruth,
    settings: &GateSettings,
) -> Option<String> {
    let inc = if r.incident.side() == Some(r.component.incident_side()) {
        r.incident
    } else {
        r.incident.flip_side()
    };
    let want = truth.peak_fraction(r.component, &v.sampled_incidence(&inc))?;
    let got = analyse_through(v, &inc);
    match got.through {
        Some(t) if (t / want - 1.0).abs() <= settings.through_tolerance => None,
        _ => Some(format!(
            "aBSDF would extract {} where the model's direct-direct fraction is {want:.4}",
            got.through.map_or_else(
                || format!("nothing ({:?})", got.missed),
                |t| format!("{t:.4}")
            )
        )),
    }
}

/// A tree's brightest cell at a measured incidence still holds a good part of a reflection
/// peak's flux (a smeared peak spreads it thin).
fn tree_reflection_peak(
    t: &TensorTree,
    r: &Reading,
    fraction: f64,
    settings: &GateSettings,
) -> Option<String> {
    let side: Side = r.component.exit_side();
    let n = 1usize << settings.tree_log2_res;
    let largest = (0..n * n)
        .map(|i| {
            let (a, b) = (
                ((i % n) as f64 + 0.5) / n as f64,
                ((i / n) as f64 + 0.5) / n as f64,
            );
            t.lookup(&tree_position(
                t.rank(),
                &r.incident,
                &exit_from_square(a, b, side),
            ))
        })
        .fold(0.0f64, f64::max);
    let cell_flux = largest * std::f64::consts::PI / (n * n) as f64;
    (cell_flux < settings.peak_cell_fraction * fraction).then(|| {
        format!("the brightest cell holds {cell_flux:.4} of the measured peak's {fraction:.4}")
    })
}

/// WINDOW's engine reads the file whole; what was not measured is said.
pub fn window(doc: &BsdfDocument, derived: &[Derived]) -> GateCheck {
    let problems = window_problems(doc);
    let assumed = if derived.is_empty() {
        "every component measured".to_string()
    } else {
        format!(
            "assumed: {}",
            derived
                .iter()
                .map(Derived::describe)
                .collect::<Vec<_>>()
                .join("; ")
        )
    };
    GateCheck {
        name: "window".into(),
        passed: problems.is_empty(),
        detail: if problems.is_empty() {
            format!(
                "Visible and Solar, four components each, on Klems Full; Material complete; {assumed}"
            )
        } else {
            format!("{}; {assumed}", problems.join("; "))
        },
    }
}

fn placeholder(v: Option<&str>) -> bool {
    v.is_none_or(|v| PLACEHOLDERS.contains(&v.trim().to_ascii_lowercase().as_str()))
}

/// The Material names the sample, its maker, product, device type and a positive thickness.
pub fn metadata(material: &Material) -> GateCheck {
    let mut missing = Vec::new();
    if placeholder(Some(&material.name)) {
        missing.push("name");
    }
    if placeholder(material.manufacturer.as_deref()) {
        missing.push("manufacturer");
    }
    if placeholder(material.product_name.as_deref()) {
        missing.push("product name");
    }
    if placeholder(material.device_type.as_deref()) {
        missing.push("device type");
    }
    if material
        .thickness
        .is_none_or(|t| t.value.is_nan() || t.value <= 0.0)
    {
        missing.push("thickness");
    }
    GateCheck {
        name: "metadata".into(),
        passed: missing.is_empty(),
        detail: if missing.is_empty() {
            format!(
                "{} / {} by {}",
                material.name,
                material.product_name.as_deref().unwrap_or(""),
                material.manufacturer.as_deref().unwrap_or("")
            )
        } else {
            format!("missing or placeholder: {}", missing.join(", "))
        },
    }
}

#[cfg(test)]
mod tests;
