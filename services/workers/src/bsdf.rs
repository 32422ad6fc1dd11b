//! BSDF files from fitted models, as the generate jobs make them: the canonical request, the
//! document, and its certification gate (`gonio_core::gate`: the QA report, the errors against
//! the measured points, what must hold before a reviewer may sign the file).

use gonio_core::band::SpectralBand;
use gonio_core::component::Component;
use gonio_core::fit::Model;
use gonio_core::gate::{self, Gate, GateSettings, Reading, TotalError};
use gonio_core::klems::{KlemsBasis, KlemsMatrix, KlemsSettings, KlemsStats, generate_klems};
use gonio_core::qa::QaReport;
use gonio_core::scene::Scene;
use gonio_core::ttree::generate::IncidentRegion;
use gonio_core::ttree::{TreeSettings, tree_document};
use gonio_core::window::{self, Derived, Incomplete, MaterialField, WINDOW_BASIS};
use gonio_core::xml::{
    BsdfData, BsdfDocument, DataBlock, Length, LengthUnit, Material, Thermal, WavelengthData,
    write_bsdf_xml,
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

/// Who the file is for. Radiance reads the Visible band (and colour); WINDOW needs Visible
/// and Solar, all four components, on the Klems Full basis, with its Material fields
/// ([`gonio_core::window`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    #[default]
    Radiance,
    Window,
}

impl Profile {
    pub fn parse(s: &str) -> Option<Profile> {
        match s {
            "radiance" => Some(Profile::Radiance),
            "window" => Some(Profile::Window),
            _ => None,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            Profile::Radiance => "radiance",
            Profile::Window => "window",
        }
    }
    /// The bands a file of this profile holds.
    pub fn bands(self) -> &'static [SpectralBand] {
        match self {
            // Colour (CIE-X and CIE-Z beside Visible's Y) when the model has it.
            Profile::Radiance => &[
                SpectralBand::Visible,
                SpectralBand::CieX,
                SpectralBand::CieZ,
            ],
            Profile::Window => &window::WINDOW_BANDS,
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
    /// A stored scene (`POST /v1/scenes`): a tree refined where its light falls, and trees
    /// and Klems files of its components only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<i64>,
    /// Klems files: `window` for WINDOW (Klems Full only); Radiance's when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<Profile>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{parameter}: {detail}")]
pub struct RequestError {
    pub parameter: &'static str,
    pub detail: String,
    /// The parameter is valid alone but contradicts another one.
    pub across: bool,
}

impl BsdfRequest {
    /// From the query parameters of `GET /v1/models/{id}/bsdf`.
    pub fn from_query(
        basis: Option<&str>,
        k: Option<u32>,
        cull: Option<f64>,
        scene: Option<String>,
        profile: Option<&str>,
    ) -> Result<BsdfRequest, RequestError> {
        let err = |parameter, detail: &str| RequestError {
            parameter,
            detail: detail.into(),
            across: false,
        };
        let across = |parameter, detail: &str| RequestError {
            across: true,
            ..err(parameter, detail)
        };
        let basis = basis.unwrap_or("klems-full");
        let basis = Basis::parse(basis).ok_or_else(|| {
            err(
                "basis",
                "one of klems-full, klems-half, klems-quarter, ttree",
            )
        })?;
        let profile = profile
            .map(|p| Profile::parse(p).ok_or_else(|| err("profile", "one of radiance, window")))
            .transpose()?;
        let scene = scene
            .map(|s| {
                s.trim()
                    .parse::<i64>()
                    .ok()
                    .filter(|id| *id > 0)
                    .ok_or_else(|| err("scene", "the id of a stored scene (POST /v1/scenes)"))
            })
            .transpose()?;
        if scene.is_some() && profile == Some(Profile::Window) {
            return Err(across(
                "scene",
                "a WINDOW file holds every component on every incidence; omit scene",
            ));
        }
        if profile == Some(Profile::Window) && basis != Basis::KlemsFull {
            return Err(across(
                "profile",
                "WINDOW reads LBNL/Klems Full only: profile=window needs basis=klems-full",
            ));
        }
        // The default profile is not named, so equal files keep one key.
        let profile = profile.filter(|p| *p != Profile::Radiance);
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
            return Ok(BsdfRequest {
                basis,
                k: Some(k),
                cull,
                scene,
                profile,
            });
        }
        if k.is_some() || cull.is_some() {
            return Err(across("basis", "k and cull apply to basis=ttree only"));
        }
        Ok(BsdfRequest {
            basis,
            k: None,
            cull: None,
            scene,
            profile,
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
        if let Some(p) = self.profile {
            s.push_str(&format!("&profile={}", p.as_str()));
        }
        s
    }
}

#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    #[error("the model holds no component")]
    EmptyModel,
    #[error("a WINDOW file cannot be made: {0}")]
    Incomplete(#[from] Incomplete),
    #[error("a WINDOW file needs {WINDOW_BASIS}, not {0}")]
    WindowBasis(String),
    #[error("a WINDOW file needs these Material fields: {}", describe_missing(.0))]
    Material(Vec<(MaterialField, &'static str)>),
    #[error("the model holds none of scene {scene:?}'s components ({})", .wanted.join(", "))]
    SceneComponents {
        scene: String,
        wanted: Vec<&'static str>,
    },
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
    /// Components the file holds that were not measured, with how they were made.
    pub derived: Vec<Derived>,
}

fn describe_missing(m: &[(MaterialField, &'static str)]) -> String {
    m.iter()
        .map(|(f, why)| format!("{why}: {}", f.how_to_set()))
        .collect::<Vec<_>>()
        .join("; ")
}

/// One Klems table of a model: a band and component with how its quadrature went.
#[derive(Debug, Clone)]
pub struct KlemsTable {
    pub band: SpectralBand,
    pub component: Component,
    pub matrix: KlemsMatrix,
    pub stats: KlemsStats,
    /// Wall-clock time of the quadrature.
    pub seconds: f64,
}

/// The Klems tables of every component a model holds in the profile's bands, in the model's
/// order.
pub fn klems_tables(
    model: &Model,
    basis: &KlemsBasis,
    settings: &KlemsSettings,
    profile: Profile,
) -> Vec<KlemsTable> {
    model
        .interpolants
        .iter()
        .filter(|it| profile.bands().contains(&it.band))
        .map(|it| {
            let t0 = std::time::Instant::now();
            let (matrix, stats) = generate_klems(it, basis, settings);
            KlemsTable {
                band: it.band,
                component: it.component,
                matrix,
                stats,
                seconds: t0.elapsed().as_secs_f64(),
            }
        })
        .collect()
}

/// The sample is stated to be the same on both sides (the sample record's
/// `same_both_sides`, carried in the model's metadata), or the caller says so.
pub fn same_both_sides(model: &Model, stated: bool) -> bool {
    stated || model.meta("same_both_sides") == Some("true")
}

/// The document of a model's Klems tables for a profile, with the components it derived.
/// Radiance's: the Visible tables in one WavelengthData. WINDOW's: both bands, all four
/// components (completed as [`window::complete_sides`] allows), one block per WavelengthData,
/// and every Material field WINDOW reads, or an error naming what is missing.
pub fn klems_document(
    model: &Model,
    tables: Vec<KlemsTable>,
    basis: &KlemsBasis,
    material: Material,
    profile: Profile,
    same_both_sides: bool,
) -> Result<(BsdfDocument, Vec<Derived>), GenerateError> {
    let mut comments = vec![format!(
        "Produced by gonio {} from a fitted model of {}",
        env!("CARGO_PKG_VERSION"),
        model.sample_name.as_deref().unwrap_or("an unnamed sample")
    )];
    let (material, spectra, derived) = match profile {
        Profile::Radiance => {
            // One WavelengthData per band, Visible first, as Radiance writes colour.
            let bands = Profile::Radiance.bands();
            let mut spectra: Vec<WavelengthData> = bands
                .iter()
                .map(|b| WavelengthData::of_band(*b, Vec::new()))
                .collect();
            for t in tables {
                if let Some(k) = bands.iter().position(|b| *b == t.band) {
                    spectra[k]
                        .blocks
                        .push(DataBlock::klems(t.component, t.matrix));
                }
            }
            spectra.retain(|w| !w.blocks.is_empty() || w.band.name == SpectralBand::Visible.name());
            (device_type_or_other(material), spectra, Vec::new())
        }
        Profile::Window => {
            if basis.name() != WINDOW_BASIS {
                return Err(GenerateError::WindowBasis(basis.name().into()));
            }
            // What is not measured first: it costs instrument time, a field costs a flag.
            let (complete, derived) = window::complete_sides(
                tables
                    .into_iter()
                    .map(|t| (t.band, t.component, t.matrix))
                    .collect(),
                same_both_sides,
            )?;
            let missing = window::missing_material(&material);
            if !missing.is_empty() {
                return Err(GenerateError::Material(missing));
            }
            comments.push("WINDOW profile: Visible and Solar, all four components".into());
            comments.extend(derived.iter().map(Derived::describe));
            (material, window::window_spectra(complete), derived)
        }
    };
    Ok((
        BsdfDocument {
            comments,
            window_element_type: "System".into(),
            material,
            geometry: None,
            data: BsdfData::Klems {
                bases: vec![basis.clone()],
                spectra,
            },
            extra: vec![],
        },
        derived,
    ))
}

/// The material of a model's files: what the scans' headers carried.
pub fn material_of(model: &Model) -> Material {
    model_material(model, &MaterialOverrides::default())
}

/// The sample record as the header keys a fit carries into its model: what
/// [`model_material`] reads back (the WINDOW fields only where the lab gave them).
pub fn sample_metadata(s: &gonio_store::NewSample) -> Vec<(String, String)> {
    let mut meta: Vec<(String, String)> = [
        ("manufacturer", s.manufacturer.clone()),
        ("product_name", s.product.clone()),
        ("thickness_mm", s.thickness_mm.to_string()),
        ("device_type", s.device_type.clone()),
        ("openness", s.openness.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    for (key, v) in [
        ("conductivity_w_per_mk", s.conductivity_w_per_mk),
        ("emissivity_front", s.emissivity_front),
        ("emissivity_back", s.emissivity_back),
        ("tir", s.tir),
        ("permeability_factor", s.permeability_factor),
    ] {
        if let Some(v) = v {
            meta.push((key.to_string(), v.to_string()));
        }
    }
    if s.same_both_sides {
        meta.push(("same_both_sides".to_string(), "true".to_string()));
    }
    meta
}

/// The Material a sample record gives a file: what a fit of its scans carries.
pub fn sample_material(s: &gonio_store::NewSample) -> Material {
    material_from(
        Some(&s.name),
        &sample_metadata(s),
        &MaterialOverrides::default(),
    )
}

/// A Radiance file's Material names a device type: "Other" when none was given.
pub fn device_type_or_other(mut m: Material) -> Material {
    m.device_type.get_or_insert_with(|| "Other".into());
    m
}

/// Material fields given for a file, before what the scans' headers carried.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MaterialOverrides {
    pub name: Option<String>,
    pub manufacturer: Option<String>,
    pub device_type: Option<String>,
    pub thickness_mm: Option<f64>,
    pub thermal: Thermal,
}

/// The Material of a file made from a model: the given values first, then what the scans'
/// headers (or the sample record) carried under the keys of [`window::WINDOW_FIELDS`].
pub fn model_material(model: &Model, given: &MaterialOverrides) -> Material {
    material_from(model.sample_name.as_deref(), &model.metadata, given)
}

/// The Material of a sample's name and header keys, the given values first.
fn material_from(
    sample_name: Option<&str>,
    metadata: &[(String, String)],
    given: &MaterialOverrides,
) -> Material {
    let meta = |key: &str| {
        metadata
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    };
    let number = |key: &str| meta(key).and_then(|v| v.trim().parse::<f64>().ok());
    let t = &given.thermal;
    Material {
        name: given
            .name
            .clone()
            .or_else(|| sample_name.map(str::to_string))
            .unwrap_or_else(|| "unnamed sample".into()),
        manufacturer: given
            .manufacturer
            .clone()
            .or_else(|| meta("manufacturer").map(str::to_string)),
        product_name: meta("product_name").map(str::to_string),
        // None when not given: a WINDOW file needs it named; Radiance's take "Other".
        device_type: given
            .device_type
            .clone()
            .or_else(|| meta("device_type").map(str::to_string)),
        thickness: given
            .thickness_mm
            .or_else(|| number("thickness_mm"))
            .map(|v| Length {
                value: v,
                unit: LengthUnit::Millimeter,
            }),
        thermal: Thermal {
            conductivity_w_per_mk: t
                .conductivity_w_per_mk
                .or_else(|| number("conductivity_w_per_mk")),
            emissivity_front: t.emissivity_front.or_else(|| number("emissivity_front")),
            emissivity_back: t.emissivity_back.or_else(|| number("emissivity_back")),
            tir: t.tir.or_else(|| number("tir")),
            effective_openness: t.effective_openness.or_else(|| number("openness")),
            permeability_factor: t
                .permeability_factor
                .or_else(|| number("permeability_factor")),
        },
        ..Material::default()
    }
}

/// Generates the file a request asks for.
pub fn generate(
    model: &Model,
    request: &BsdfRequest,
    scene: Option<&Scene>,
) -> Result<Generated, GenerateError> {
    if model.interpolants.is_empty() {
        return Err(GenerateError::EmptyModel);
    }
    let components = scene_components(model, scene)?;
    let Some(basis) = request.basis.klems() else {
        return generate_tree(model, request, scene, &components);
    };
    let profile = request.profile.unwrap_or_default();
    let mut tables = klems_tables(model, &basis, &KlemsSettings::default(), profile);
    if scene.is_some() {
        tables.retain(|t| components.contains(&t.component));
    }
    let stats = tables
        .iter()
        .map(|t| serde_json::json!({"band": t.band, "component": t.component, "stats": t.stats}))
        .collect();
    let (doc, derived) = klems_document(
        model,
        tables,
        &basis,
        material_of(model),
        profile,
        same_both_sides(model, false),
    )?;
    let gate = GateSettings {
        profile: match profile {
            Profile::Radiance => gate::GateProfile::Radiance,
            Profile::Window => gate::GateProfile::Window {
                derived: derived.clone(),
            },
        },
        ..GateSettings::default()
    };
    let mut generated = finish(doc, model, &gate, serde_json::Value::Array(stats))?;
    generated.derived = derived;
    Ok(generated)
}

/// The components a scene uses that the model holds (every one without a scene); a scene
/// that uses none of the model's is refused.
fn scene_components(model: &Model, scene: Option<&Scene>) -> Result<Vec<Component>, GenerateError> {
    let held: Vec<Component> = model.interpolants.iter().map(|i| i.component).collect();
    let Some(sc) = scene else {
        return Ok(held);
    };
    let used: Vec<Component> = sc
        .components
        .iter()
        .copied()
        .filter(|c| held.contains(c))
        .collect();
    if used.is_empty() {
        return Err(GenerateError::SceneComponents {
            scene: sc.name.clone(),
            wanted: sc.components.iter().map(|c| c.radiance_name()).collect(),
        });
    }
    Ok(used)
}

/// Incident cells a scene's light reaches are built at 2^k; the rest at 2^COARSE_SCENE_K
/// (as `gonio ttree --scene` does by default).
pub const COARSE_SCENE_K: u8 = 3;

/// A tensor tree of every component (or a scene's), at resolution 2^k, culled if asked.
fn generate_tree(
    model: &Model,
    request: &BsdfRequest,
    scene: Option<&Scene>,
    components: &[Component],
) -> Result<Generated, GenerateError> {
    let settings = TreeSettings {
        log2_res: request.k.unwrap_or(6) as u8,
        cull_pct: request.cull,
        regions: scene
            .map(|sc| IncidentRegion::of_scene(sc, components, COARSE_SCENE_K))
            .unwrap_or_default(),
        ..TreeSettings::default()
    };
    let (doc, tree_stats) = tree_document(
        model,
        components,
        &settings,
        device_type_or_other(material_of(model)),
    );
    // tree_document builds every Radiance band's components asked for, band by band in the
    // model's order.
    let stats = Profile::Radiance
        .bands()
        .iter()
        .flat_map(|b| model.in_band(*b))
        .filter(|it| components.contains(&it.component))
        .zip(&tree_stats)
        .map(
            |(it, st)| serde_json::json!({"band": it.band, "component": it.component, "stats": st}),
        )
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
    let report = gate::check(
        &doc,
        &Reading::of_model(model),
        &model.faults,
        model,
        settings,
    );
    let sha256 = gonio_store::sha256_hex(&bytes);
    Ok(Generated {
        bytes,
        sha256,
        qa: report.qa,
        gate: report.gate,
        totals: report.totals,
        stats,
        derived: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_requests_have_one_key_and_trees_take_their_parameters_only() {
        let a = BsdfRequest::from_query(Some("ttree"), Some(6), Some(0.1), None, None).unwrap();
        assert_eq!(a.key(), "basis=ttree&k=6&cull=0.1");
        let b = BsdfRequest::from_query(Some("ttree"), None, Some(0.1), None, None).unwrap();
        assert_eq!(a.key(), b.key(), "k defaults to 6");
        assert_eq!(
            BsdfRequest::from_query(None, None, None, None, None)
                .unwrap()
                .key(),
            "basis=klems-full"
        );
        assert!(BsdfRequest::from_query(Some("klems-half"), Some(5), None, None, None).is_err());
        assert!(BsdfRequest::from_query(Some("klems"), None, None, None, None).is_err());
        assert!(BsdfRequest::from_query(Some("ttree"), Some(12), None, None, None).is_err());
        let window = BsdfRequest::from_query(None, None, None, None, Some("window")).unwrap();
        assert_eq!(window.key(), "basis=klems-full&profile=window");
        assert_eq!(
            BsdfRequest::from_query(None, None, None, None, Some("radiance"))
                .unwrap()
                .key(),
            "basis=klems-full",
            "the default profile keeps the key it always had"
        );
        let e = BsdfRequest::from_query(Some("klems-half"), None, None, None, Some("window"))
            .unwrap_err();
        assert_eq!(e.parameter, "profile");
        assert!(BsdfRequest::from_query(Some("ttree"), None, None, None, Some("window")).is_err());
        assert!(BsdfRequest::from_query(None, None, None, None, Some("wincalc")).is_err());
        // A scene is a stored scene's id, in the key after the tree's parameters; Klems files
        // take one too, WINDOW's do not.
        let scene = |basis, s: &str, profile| {
            BsdfRequest::from_query(Some(basis), None, None, Some(s.to_string()), profile)
        };
        assert_eq!(
            scene("ttree", "3", None).unwrap().key(),
            "basis=ttree&k=6&scene=3"
        );
        assert_eq!(
            scene("klems-half", "3", None).unwrap().key(),
            "basis=klems-half&scene=3"
        );
        for bad in ["atrium", "0", "-2"] {
            assert_eq!(scene("ttree", bad, None).unwrap_err().parameter, "scene");
        }
        assert_eq!(
            scene("klems-full", "3", Some("window"))
                .unwrap_err()
                .parameter,
            "scene"
        );
    }
}
