//! BSDF files from fitted models, as the generate jobs make them: the canonical request, the
//! document, its QA report, its errors against the measured points, and the certification
//! gate (what must hold before a reviewer may sign the file).

use gonio_core::component::Component;
use gonio_core::fit::Model;
use gonio_core::fit::scan::specular;
use gonio_core::klems::{KlemsBasis, KlemsMatrix, KlemsSettings, PatchIndex, generate_klems};
use gonio_core::peak::{ComponentView, analyse_through};
use gonio_core::qa::{QaReport, QaSettings, check_document};
use gonio_core::xml::{
    BsdfData, BsdfDocument, DataBlock, Length, LengthUnit, Material, WavelengthData, write_bsdf_xml,
};
use serde::{Deserialize, Serialize};

/// Mean reciprocity deviation a certified file may show (percent). Measured fabrics reach a
/// few percent; the Klems averaging over large patches adds to it.
pub const RECIPROCITY_TOLERANCE_PCT: f64 = 15.0;
/// A table total may differ from the total integrated from the readings by this much
/// (absolute) plus [`TOTALS_TOLERANCE_REL`] of the reading total: a Klems patch averages over
/// incidences around the measured one.
pub const TOTALS_TOLERANCE_ABS: f64 = 0.02;
pub const TOTALS_TOLERANCE_REL: f64 = 0.05;
/// Trees: the brightest finest cell at a measured incidence must hold this much of the
/// measured peak's flux.
pub const PEAK_CELL_FRACTION: f64 = 0.25;
/// What aBSDF extracts from a tree may differ from the model's direct-direct fraction by this.
pub const THROUGH_TOLERANCE: f64 = 0.05;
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "kebab-case")]
pub enum Basis {
    KlemsFull,
    KlemsHalf,
    KlemsQuarter,
    Ttree,
}

impl Basis {
    pub fn parse(s: &str) -> Option<Basis> {
        Some(match s {
            "klems-full" => Basis::KlemsFull,
            "klems-half" => Basis::KlemsHalf,
            "klems-quarter" => Basis::KlemsQuarter,
            "ttree" => Basis::Ttree,
            _ => return None,
        })
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Basis::KlemsFull => "klems-full",
            Basis::KlemsHalf => "klems-half",
            Basis::KlemsQuarter => "klems-quarter",
            Basis::Ttree => "ttree",
        }
    }

    pub fn klems(self) -> Option<KlemsBasis> {
        match self {
            Basis::KlemsFull => Some(KlemsBasis::full()),
            Basis::KlemsHalf => Some(KlemsBasis::half()),
            Basis::KlemsQuarter => Some(KlemsBasis::quarter()),
            Basis::Ttree => None,
        }
    }
}

/// What file to make of a model. The canonical key names exactly the parameters the basis
/// uses, in a fixed order, so equal requests share one job and one file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct BsdfRequest {
    pub basis: Basis,
    /// Tensor trees: log2 of the resolution per axis.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k: Option<u32>,
    /// Tensor trees: culling percentile (as `rttree_reduce -t`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cull: Option<f64>,
    /// Tensor trees: a scene the tree is refined for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<String>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{parameter}: {detail}")]
pub struct RequestError {
    pub parameter: &'static str,
    pub detail: String,
}

impl BsdfRequest {
    /// From the query parameters of `GET /v1/models/{id}/bsdf`.
    pub fn from_query(
        basis: Option<&str>,
        k: Option<u32>,
        cull: Option<f64>,
        scene: Option<String>,
    ) -> Result<BsdfRequest, RequestError> {
        let err = |parameter, detail: &str| RequestError {
            parameter,
            detail: detail.into(),
        };
        let basis = basis.unwrap_or("klems-full");
        let basis = Basis::parse(basis).ok_or_else(|| {
            err(
                "basis",
                "one of klems-full, klems-half, klems-quarter, ttree",
            )
        })?;
        if basis == Basis::Ttree {
            let k = k.unwrap_or(6);
            if !(2..=8).contains(&k) {
                return Err(err("k", "2 to 8 (log2 of the resolution per axis)"));
            }
            if let Some(c) = cull
                && !(c.is_finite() && (0.0..100.0).contains(&c))
            {
                return Err(err(
                    "cull",
                    "a percentile in 0..100 (blocks whose variation is below it merge)",
                ));
            }
            if scene.is_some() {
                return Err(err(
                    "scene",
                    "trees refined for a scene are not available yet; omit scene",
                ));
            }
            return Ok(BsdfRequest {
                basis,
                k: Some(k),
                cull,
                scene,
            });
        }
        if k.is_some() || cull.is_some() || scene.is_some() {
            return Err(err("basis", "k, cull and scene apply to basis=ttree only"));
        }
        Ok(BsdfRequest {
            basis,
            k: None,
            cull: None,
            scene: None,
        })
    }

    /// `basis=...` then the tree's parameters, in this order.
    pub fn key(&self) -> String {
        let mut s = format!("basis={}", self.basis.as_str());
        if let Some(k) = self.k {
            s.push_str(&format!("&k={k}"));
        }
        if let Some(c) = self.cull {
            s.push_str(&format!("&cull={c}"));
        }
        if let Some(sc) = &self.scene {
            s.push_str(&format!("&scene={sc}"));
        }
        s
    }
}

/// One check of the certification gate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct GateCheck {
    pub name: String,
    pub passed: bool,
    pub detail: String,
}

/// What must hold before a file may be certified.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Gate {
    pub passed: bool,
    pub checks: Vec<GateCheck>,
}

/// A measured incidence: the total integrated from its readings against the file's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct TotalError {
    pub component: String,
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    pub measured_total: f64,
    pub file_total: f64,
    pub difference: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error("the model holds no component")]
    EmptyModel,
    #[error("writing the XML: {0}")]
    Write(#[from] std::io::Error),
}

/// A generated file with its reports.
#[derive(Debug)]
pub struct Generated {
    pub bytes: Vec<u8>,
    pub sha256: String,
    pub qa: QaReport,
    pub gate: Gate,
    pub totals: Vec<TotalError>,
    pub stats: serde_json::Value,
}

/// The document for a set of Klems tables of one model (Visible band).
pub fn klems_document(
    model: &Model,
    tables: Vec<(Component, KlemsMatrix)>,
    basis: &KlemsBasis,
    material: Material,
) -> BsdfDocument {
    let blocks = tables
        .into_iter()
        .map(|(c, m)| DataBlock::klems(c, m))
        .collect();
    BsdfDocument {
        comments: vec![format!(
            "Produced by gonio {} from a fitted model of {}",
            env!("CARGO_PKG_VERSION"),
            model.sample_name.as_deref().unwrap_or("an unnamed sample")
        )],
        window_element_type: "System".into(),
        material,
        geometry: None,
        data: BsdfData::Klems {
            bases: vec![basis.clone()],
            spectra: vec![WavelengthData::visible(blocks)],
        },
        extra: vec![],
    }
}

/// The material of a model's files: what the scans' headers carried.
pub fn material_of(model: &Model) -> Material {
    model_material(model, None, None, None)
}

/// The Material of a file made from a model: the given values first, then what the scans'
/// headers carried.
pub fn model_material(
    model: &Model,
    manufacturer: Option<String>,
    device_type: Option<String>,
    thickness_mm: Option<f64>,
) -> Material {
    Material {
        name: model
            .sample_name
            .clone()
            .unwrap_or_else(|| "unnamed sample".into()),
        manufacturer: manufacturer.or_else(|| model.meta("manufacturer").map(str::to_string)),
        product_name: model.meta("product_name").map(str::to_string),
        device_type: Some(
            device_type
                .or_else(|| model.meta("device_type").map(str::to_string))
                .unwrap_or_else(|| "Other".into()),
        ),
        thickness: thickness_mm
            .or_else(|| model.meta("thickness_mm").and_then(|v| v.parse().ok()))
            .map(|v| Length {
                value: v,
                unit: LengthUnit::Millimeter,
            }),
        ..Material::default()
    }
}

fn placeholder(v: Option<&str>) -> bool {
    v.is_none_or(|v| PLACEHOLDERS.contains(&v.trim().to_ascii_lowercase().as_str()))
}

/// Generates the file a request asks for.
pub fn generate(model: &Model, request: &BsdfRequest) -> Result<Generated, GenerateError> {
    if model.interpolants.is_empty() {
        return Err(GenerateError::EmptyModel);
    }
    let Some(basis) = request.basis.klems() else {
        return generate_tree(model, request);
    };
    let settings = KlemsSettings::default();
    let mut tables = Vec::new();
    let mut stats = Vec::new();
    for it in &model.interpolants {
        let (m, s) = generate_klems(it, &basis, &settings);
        stats.push(serde_json::json!({"component": it.component, "stats": s}));
        tables.push((it.component, m));
    }
    let mut checks = Vec::new();
    // Totals against the readings, and the peak where the readings have one.
    let mut totals = Vec::new();
    let mut peaks_bad = Vec::new();
    let mut peaks_checked = 0usize;
    for (it, (_, m)) in model.interpolants.iter().zip(&tables) {
        for sc in &it.scans {
            let p = basis.incident_patch(&sc.incident);
            let file_total = m.hemispherical_total(p);
            totals.push(TotalError {
                component: it.component.radiance_name().into(),
                theta_in_deg: sc.incident.theta_deg(),
                phi_in_deg: sc.incident.phi_deg(),
                measured_total: sc.measured_total,
                file_total,
                difference: file_total - sc.measured_total,
            });
            if let Some(peak) = &sc.peak
                && peak.fraction > 0.01
            {
                peaks_checked += 1;
                let want = basis.exit_patch(&specular(it.component, &sc.incident));
                let best = (0..basis.len())
                    .map(PatchIndex)
                    .max_by(|a, b| m.get(*a, p).total_cmp(&m.get(*b, p)))
                    .unwrap_or(want);
                if best != want {
                    peaks_bad.push(format!(
                        "{} at ({:.1}, {:.1}): largest value in exit patch {} instead of the peak's {}",
                        it.component,
                        sc.incident.theta_deg(),
                        sc.incident.phi_deg(),
                        best.0,
                        want.0
                    ));
                }
            }
        }
    }
    checks.push(totals_check(&totals));
    checks.push(GateCheck {
        name: "peak".into(),
        passed: peaks_bad.is_empty(),
        detail: if peaks_bad.is_empty() {
            format!("{peaks_checked} measured peaks land in their own exit patch")
        } else {
            peaks_bad.join("; ")
        },
    });
    let material = material_of(model);
    checks.push(metadata_check(&material));
    let doc = klems_document(model, tables, &basis, material);
    finish(doc, checks, totals, serde_json::Value::Array(stats))
}

fn metadata_check(material: &Material) -> GateCheck {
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

fn totals_check(totals: &[TotalError]) -> GateCheck {
    let worst = totals
        .iter()
        .max_by(|a, b| a.difference.abs().total_cmp(&b.difference.abs()));
    let outside = totals
        .iter()
        .filter(|t| {
            t.difference.abs()
                > TOTALS_TOLERANCE_ABS + TOTALS_TOLERANCE_REL * t.measured_total.abs()
        })
        .count();
    GateCheck {
        name: "totals".into(),
        passed: !totals.is_empty() && outside == 0,
        detail: format!(
            "{} measured incidences, {outside} outside {} + {} % of the reading total; largest difference {}",
            totals.len(),
            TOTALS_TOLERANCE_ABS,
            TOTALS_TOLERANCE_REL * 100.0,
            worst.map_or("-".into(), |w| format!(
                "{:+.4} ({} at {:.1}, {:.1})",
                w.difference, w.component, w.theta_in_deg, w.phi_in_deg
            ))
        ),
    }
}

/// A tensor tree of every component, at resolution 2^k, culled if asked.
fn generate_tree(model: &Model, request: &BsdfRequest) -> Result<Generated, GenerateError> {
    use gonio_core::geom::Side;
    use gonio_core::ttree::generate::compare_with_interpolant;
    use gonio_core::ttree::{
        TensorTree, TreeSettings, exit_from_square, tree_document, tree_position,
    };
    use gonio_core::xml::ScatteringData;
    let settings = TreeSettings {
        log2_res: request.k.unwrap_or(6) as u8,
        cull_pct: request.cull,
        ..TreeSettings::default()
    };
    let (doc, tree_stats) = tree_document(model, &[], &settings, material_of(model));
    let rank = match &doc.data {
        BsdfData::TensorTree { rank, .. } => *rank,
        BsdfData::Klems { .. } => unreachable!("tree_document writes trees"),
    };
    let trees: Vec<&TensorTree> = doc
        .data
        .spectra()
        .iter()
        .flat_map(|w| w.blocks.iter())
        .filter_map(|b| match &b.data {
            ScatteringData::Tree(t) => Some(t),
            _ => None,
        })
        .collect();
    let mut stats = Vec::new();
    let mut totals = Vec::new();
    let mut peaks_bad = Vec::new();
    let mut peaks_checked = 0usize;
    // tree_document builds every component, in the model's order.
    for ((it, st), tree) in model.interpolants.iter().zip(&tree_stats).zip(trees) {
        let incidences: Vec<_> = it.scans.iter().map(|sc| sc.incident).collect();
        let compared = compare_with_interpolant(tree, it, &incidences);
        for (sc, c) in it.scans.iter().zip(&compared) {
            totals.push(TotalError {
                component: it.component.radiance_name().into(),
                theta_in_deg: sc.incident.theta_deg(),
                phi_in_deg: sc.incident.phi_deg(),
                measured_total: sc.measured_total,
                file_total: c.tree_total,
                difference: c.tree_total - sc.measured_total,
            });
            if let Some(peak) = &sc.peak
                && peak.fraction > 0.01
                && it.component.is_transmission()
            {
                // Transmission: Radiance's aBSDF must extract the through component, with the
                // model's direct-direct fraction at the incidence of the cell it reads.
                peaks_checked += 1;
                let view = ComponentView::Tree(tree);
                let inc = if sc.incident.side() == Some(it.component.incident_side()) {
                    sc.incident
                } else {
                    sc.incident.flip_side()
                };
                let want = it.blend(&view.sampled_incidence(&inc)).peak_fraction;
                let got = analyse_through(&view, &inc);
                match got.through {
                    Some(t) if (t / want - 1.0).abs() <= THROUGH_TOLERANCE => {}
                    _ => peaks_bad.push(format!(
                        "{} at ({:.1}, {:.1}): aBSDF would extract {} where the model's direct-direct fraction is {:.4}",
                        it.component,
                        sc.incident.theta_deg(),
                        sc.incident.phi_deg(),
                        got.through
                            .map_or_else(|| format!("nothing ({:?})", got.missed), |t| format!("{t:.4}")),
                        want
                    )),
                }
            } else if let Some(peak) = &sc.peak
                && peak.fraction > 0.01
            {
                // Reflection: the brightest cell at this incidence still holds a good part of
                // the measured peak flux (a smeared peak spreads it thin).
                peaks_checked += 1;
                let side: Side = it.component.exit_side();
                let n = 1usize << settings.log2_res;
                let largest = (0..n * n)
                    .map(|i| {
                        let (a, b) = (
                            ((i % n) as f64 + 0.5) / n as f64,
                            ((i / n) as f64 + 0.5) / n as f64,
                        );
                        tree.lookup(&tree_position(
                            rank,
                            &sc.incident,
                            &exit_from_square(a, b, side),
                        ))
                    })
                    .fold(0.0f64, f64::max);
                let cell_flux = largest * std::f64::consts::PI / (n * n) as f64;
                if cell_flux < PEAK_CELL_FRACTION * peak.fraction {
                    peaks_bad.push(format!(
                        "{} at ({:.1}, {:.1}): the brightest cell holds {:.4} of the measured peak's {:.4}",
                        it.component,
                        sc.incident.theta_deg(),
                        sc.incident.phi_deg(),
                        cell_flux,
                        peak.fraction
                    ));
                }
            }
        }
        stats.push(serde_json::json!({"component": it.component, "stats": st}));
    }
    let mut checks = vec![totals_check(&totals)];
    checks.push(GateCheck {
        name: "peak".into(),
        passed: peaks_bad.is_empty(),
        detail: if peaks_bad.is_empty() {
            format!(
                "{peaks_checked} measured peaks: aBSDF extracts each through peak within {} %, and a reflection peak's brightest cell keeps at least {} %",
                THROUGH_TOLERANCE * 100.0,
                PEAK_CELL_FRACTION * 100.0
            )
        } else {
            peaks_bad.join("; ")
        },
    });
    checks.push(metadata_check(&doc.material));
    finish(doc, checks, totals, serde_json::Value::Array(stats))
}

/// Writes the document, runs the QA, and puts the gate together.
fn finish(
    doc: BsdfDocument,
    mut checks: Vec<GateCheck>,
    totals: Vec<TotalError>,
    stats: serde_json::Value,
) -> Result<Generated, GenerateError> {
    let mut bytes = Vec::new();
    write_bsdf_xml(&doc, &mut bytes)?;
    let qa = check_document(
        &doc,
        &QaSettings {
            max_reciprocity_avg_pct: Some(RECIPROCITY_TOLERANCE_PCT),
            ..QaSettings::default()
        },
    );
    let violations: usize = qa.energy.iter().map(|e| e.violations).sum();
    checks.insert(
        0,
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
        },
    );
    let recip: Vec<String> = qa
        .components
        .iter()
        .filter_map(|c| {
            c.reciprocity
                .as_ref()
                .map(|r| format!("{} {:.2} %", c.component, r.avg_pct))
        })
        .collect();
    checks.insert(
        1,
        GateCheck {
            name: "qa".into(),
            passed: qa.passed,
            detail: format!(
                "reciprocity (mean deviation, at most {RECIPROCITY_TOLERANCE_PCT} %): {}; defects: {}",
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
        },
    );
    let sha256 = gonio_store::sha256_hex(&bytes);
    Ok(Generated {
        bytes,
        sha256,
        qa,
        gate: Gate {
            passed: checks.iter().all(|c| c.passed),
            checks,
        },
        totals,
        stats,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_requests_have_one_key_and_trees_take_their_parameters_only() {
        let a = BsdfRequest::from_query(Some("ttree"), Some(6), Some(0.1), None).unwrap();
        assert_eq!(a.key(), "basis=ttree&k=6&cull=0.1");
        let b = BsdfRequest::from_query(Some("ttree"), None, Some(0.1), None).unwrap();
        assert_eq!(a.key(), b.key(), "k defaults to 6");
        assert_eq!(
            BsdfRequest::from_query(None, None, None, None)
                .unwrap()
                .key(),
            "basis=klems-full"
        );
        assert!(BsdfRequest::from_query(Some("klems-half"), Some(5), None, None).is_err());
        assert!(BsdfRequest::from_query(Some("klems"), None, None, None).is_err());
        assert!(BsdfRequest::from_query(Some("ttree"), Some(12), None, None).is_err());
    }

    #[test]
    fn placeholders_are_refused_and_real_values_kept() {
        assert!(placeholder(Some("Manufacturer")));
        assert!(placeholder(Some(" Unknown ")));
        assert!(placeholder(None));
        assert!(!placeholder(Some("Example Fabrics")));
    }
}
