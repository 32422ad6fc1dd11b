//! BSDF files from fitted models, as the generate jobs make them: the canonical request, the
//! document, and its certification gate (`gonio_core::gate`: the QA report, the errors against
//! the measured points, what must hold before a reviewer may sign the file).

use gonio_core::component::Component;
use gonio_core::fit::Model;
use gonio_core::gate::{self, Gate, GateSettings, Reading, TotalError};
use gonio_core::klems::{KlemsBasis, KlemsMatrix, KlemsSettings, generate_klems};
use gonio_core::qa::QaReport;
use gonio_core::ttree::{TreeSettings, tree_document};
use gonio_core::xml::{
    BsdfData, BsdfDocument, DataBlock, Length, LengthUnit, Material, WavelengthData, write_bsdf_xml,
};
use serde::{Deserialize, Serialize};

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
    let doc = klems_document(model, tables, &basis, material_of(model));
    finish(
        doc,
        model,
        &GateSettings::default(),
        serde_json::Value::Array(stats),
    )
}

/// A tensor tree of every component, at resolution 2^k, culled if asked.
fn generate_tree(model: &Model, request: &BsdfRequest) -> Result<Generated, GenerateError> {
    let settings = TreeSettings {
        log2_res: request.k.unwrap_or(6) as u8,
        cull_pct: request.cull,
        ..TreeSettings::default()
    };
    let (doc, tree_stats) = tree_document(model, &[], &settings, material_of(model));
    // tree_document builds every component, in the model's order.
    let stats = model
        .interpolants
        .iter()
        .zip(&tree_stats)
        .map(|(it, st)| serde_json::json!({"component": it.component, "stats": st}))
        .collect();
    let gate = GateSettings {
        tree_log2_res: settings.log2_res,
        ..GateSettings::default()
    };
    finish(doc, model, &gate, serde_json::Value::Array(stats))
}

/// Writes the document and puts it through the certification gate.
fn finish(
    doc: BsdfDocument,
    model: &Model,
    settings: &GateSettings,
    stats: serde_json::Value,
) -> Result<Generated, GenerateError> {
    let mut bytes = Vec::new();
    write_bsdf_xml(&doc, &mut bytes)?;
    let report = gate::check(&doc, &Reading::of_model(model), model, settings);
    let sha256 = gonio_store::sha256_hex(&bytes);
    Ok(Generated {
        bytes,
        sha256,
        qa: report.qa,
        gate: report.gate,
        totals: report.totals,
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
}
