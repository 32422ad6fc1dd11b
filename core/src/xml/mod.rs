//! LBNL WINDOW BSDF XML (schema BSDF-v1.7.7, `http://windows.lbl.gov`) with Radiance's
//! tensor-tree extension, read tolerantly and written canonically.
//!
//! The reader accepts what real files carry: Radiance's lowercase units, the v1.4 schema
//! location, a missing FileType, names with surrounding spaces, AngleBasisBlock children in
//! any order, Rows or Columns, numbers separated by any mix of whitespace and commas. The
//! writer emits one tag per line, DataDefinition before any Geometry block (other tools sniff
//! the first lines for it), `BTDF` as every ScatteringDataType (the XSD has no BRDF), lengths
//! in XSD units, and Klems values in Columns order: one line per exit patch, the incident
//! patch running fastest, each value followed by a comma (WINDOW's parser needs it).

mod dom;
mod read;
mod write;

pub use read::read_bsdf_xml;
pub use write::write_bsdf_xml;

use crate::component::Component;
use crate::klems::{KlemsBasis, KlemsMatrix};
use crate::ttree::{Rank, TensorTree};

/// A BSDF document: the Material metadata and the scattering data of one layer or system.
#[derive(Debug, Clone, PartialEq)]
pub struct BsdfDocument {
    /// Comments before the root element (Radiance writes its command lines there).
    pub comments: Vec<String>,
    /// `System`, `Layer` or `Material`.
    pub window_element_type: String,
    pub material: Material,
    /// The Geometry element, verbatim, when it has content.
    pub geometry: Option<RawXml>,
    pub data: BsdfData,
    /// Elements of WindowElement other than the optics (e.g. Thermal), verbatim.
    pub extra: Vec<RawXml>,
}

/// An element carried through unchanged.
#[derive(Debug, Clone, PartialEq)]
pub struct RawXml(pub String);

/// The Material fields gonio reads; anything else is kept verbatim in `extra`, in file order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Material {
    pub name: String,
    pub product_name: Option<String>,
    pub manufacturer: Option<String>,
    pub thickness: Option<Length>,
    pub width: Option<Length>,
    pub height: Option<Length>,
    pub device_type: Option<String>,
    pub thermal: Thermal,
    pub extra: Vec<RawXml>,
}

/// The Material fields WINDOW's thermal and air-flow calculations read (dimensionless but for
/// the conductivity, in W/(m K)). One TIR serves both sides.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Thermal {
    pub conductivity_w_per_mk: Option<f64>,
    pub emissivity_front: Option<f64>,
    pub emissivity_back: Option<f64>,
    pub tir: Option<f64>,
    pub effective_openness: Option<f64>,
    pub permeability_factor: Option<f64>,
}

impl Thermal {
    /// (element name, value) in the schema's order.
    pub fn fields(&self) -> [(&'static str, Option<f64>); 6] {
        [
            ("ThermalConductivity", self.conductivity_w_per_mk),
            ("EmissivityFront", self.emissivity_front),
            ("EmissivityBack", self.emissivity_back),
            ("TIR", self.tir),
            ("EffectiveOpennessFraction", self.effective_openness),
            ("PermeabilityFactor", self.permeability_factor),
        ]
    }

    pub(crate) fn set(&mut self, element: &str, v: f64) -> bool {
        let slot = match element {
            "ThermalConductivity" => &mut self.conductivity_w_per_mk,
            "EmissivityFront" => &mut self.emissivity_front,
            "EmissivityBack" => &mut self.emissivity_back,
            "TIR" => &mut self.tir,
            "EffectiveOpennessFraction" => &mut self.effective_openness,
            "PermeabilityFactor" => &mut self.permeability_factor,
            _ => return false,
        };
        *slot = Some(v);
        true
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Length {
    pub value: f64,
    pub unit: LengthUnit,
}

/// Units seen in the wild. Only Meter and Millimeter are in the XSD; the others are what
/// Radiance's wrapBSDF writes, and are converted to millimetres on writing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LengthUnit {
    Meter,
    Millimeter,
    Centimeter,
    Foot,
    Inch,
}

impl LengthUnit {
    /// Case-insensitive, as LBNL's parser reads units.
    pub fn parse(s: &str) -> Option<LengthUnit> {
        match s.trim().to_ascii_lowercase().as_str() {
            "meter" | "metre" | "m" => Some(LengthUnit::Meter),
            "millimeter" | "millimetre" | "mm" => Some(LengthUnit::Millimeter),
            "centimeter" | "centimetre" | "cm" => Some(LengthUnit::Centimeter),
            "foot" | "feet" | "ft" => Some(LengthUnit::Foot),
            "inch" | "in" => Some(LengthUnit::Inch),
            _ => None,
        }
    }

    pub fn millimetres(self) -> f64 {
        match self {
            LengthUnit::Meter => 1000.0,
            LengthUnit::Millimeter => 1.0,
            LengthUnit::Centimeter => 10.0,
            LengthUnit::Foot => 304.8,
            LengthUnit::Inch => 25.4,
        }
    }
}

impl Length {
    pub fn millimetres(&self) -> f64 {
        self.value * self.unit.millimetres()
    }
}

/// What the tables are tabulated on.
#[derive(Debug, Clone, PartialEq)]
pub enum BsdfData {
    Klems {
        bases: Vec<KlemsBasis>,
        spectra: Vec<WavelengthData>,
    },
    TensorTree {
        rank: Rank,
        spectra: Vec<WavelengthData>,
    },
}

impl BsdfData {
    pub fn spectra(&self) -> &[WavelengthData] {
        match self {
            BsdfData::Klems { spectra, .. } | BsdfData::TensorTree { spectra, .. } => spectra,
        }
    }
    pub fn spectra_mut(&mut self) -> &mut Vec<WavelengthData> {
        match self {
            BsdfData::Klems { spectra, .. } | BsdfData::TensorTree { spectra, .. } => spectra,
        }
    }
}

/// One `WavelengthData` element: a band and its blocks.
#[derive(Debug, Clone, PartialEq)]
pub struct WavelengthData {
    pub layer_number: Option<String>,
    pub band: Band,
    pub source_spectrum: Option<String>,
    pub detector_spectrum: Option<String>,
    pub blocks: Vec<DataBlock>,
    /// Blocks that are not one of the four BSDF components (e.g. "Absorbed Front"), verbatim.
    pub other_blocks: Vec<RawXml>,
}

/// The `Wavelength` element: `Visible`, `Solar`, `NIR`, `CIE-X`, `CIE-Z`, `CIE-u`, `CIE-v` or a
/// spectrum name, with its `unit` (`Integral` for bands) and optional `type` attribute.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    pub name: String,
    pub unit: String,
    pub kind: Option<String>,
}

impl Band {
    pub fn visible() -> Band {
        Band {
            name: "Visible".into(),
            unit: "Integral".into(),
            kind: None,
        }
    }
    pub fn solar() -> Band {
        Band {
            name: "Solar".into(),
            unit: "Integral".into(),
            kind: None,
        }
    }
}

/// One component's table.
#[derive(Debug, Clone, PartialEq)]
pub struct DataBlock {
    pub component: Component,
    /// As written: `BTDF` for all four components in practice.
    pub scattering_type: String,
    pub data: ScatteringData,
}

impl DataBlock {
    pub fn klems(component: Component, m: KlemsMatrix) -> DataBlock {
        DataBlock {
            component,
            scattering_type: "BTDF".into(),
            data: ScatteringData::Klems(m),
        }
    }
    pub fn tree(component: Component, t: TensorTree) -> DataBlock {
        DataBlock {
            component,
            scattering_type: "BTDF".into(),
            data: ScatteringData::Tree(t),
        }
    }
}

impl WavelengthData {
    /// Photopic blocks with WINDOW's default spectra (CIE D65 source, 1931 Y detector), the
    /// band every reader takes.
    pub fn visible(blocks: Vec<DataBlock>) -> WavelengthData {
        WavelengthData::of_band(crate::band::SpectralBand::Visible, blocks)
    }

    /// Blocks of a band, with the band's spectra as WINDOW names them.
    pub fn of_band(band: crate::band::SpectralBand, blocks: Vec<DataBlock>) -> WavelengthData {
        let (source, detector) = band.window_spectra();
        WavelengthData {
            layer_number: Some("System".into()),
            band: Band {
                name: band.name().into(),
                unit: "Integral".into(),
                kind: None,
            },
            source_spectrum: Some(source.into()),
            detector_spectrum: Some(detector.into()),
            blocks,
            other_blocks: vec![],
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum ScatteringData {
    Klems(KlemsMatrix),
    Tree(TensorTree),
    /// Numbers that do not fill the matrix the bases call for (LBNL's truncated parser test
    /// files are like this). Readable, but not a usable BSDF: QA reports it as a defect.
    Incomplete {
        incident_basis: String,
        exit_basis: String,
        expected: usize,
        values: Vec<f64>,
    },
}

/// Why a document could not be read: the line and column, the element path, what was wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}, column {column}{}: {message}", if element.is_empty() { String::new() } else { format!(" in <{element}>") })]
pub struct XmlError {
    pub line: usize,
    pub column: usize,
    pub element: String,
    pub message: String,
}

impl BsdfDocument {
    /// All component blocks with their band, in file order.
    pub fn blocks(&self) -> impl Iterator<Item = (&Band, &DataBlock)> {
        self.data
            .spectra()
            .iter()
            .flat_map(|w| w.blocks.iter().map(move |b| (&w.band, b)))
    }

    /// The table of a component in a band (by band name), if present.
    pub fn block(&self, band: &str, component: Component) -> Option<&DataBlock> {
        self.blocks()
            .find(|(b, blk)| b.name.eq_ignore_ascii_case(band) && blk.component == component)
            .map(|(_, blk)| blk)
    }

    /// A short name of the tabulation, as checkBSDF prints it.
    pub fn kind_label(&self) -> String {
        match &self.data {
            BsdfData::Klems { spectra, bases } => {
                let name = spectra
                    .iter()
                    .flat_map(|w| &w.blocks)
                    .find_map(|b| match &b.data {
                        ScatteringData::Klems(m) => Some(m.incident_basis().name().to_string()),
                        ScatteringData::Incomplete { incident_basis, .. } => {
                            Some(incident_basis.clone())
                        }
                        ScatteringData::Tree(_) => None,
                    })
                    .or_else(|| bases.first().map(|b| b.name().to_string()))
                    .unwrap_or_default();
                name.replace("LBNL/Klems ", "Klems_")
            }
            BsdfData::TensorTree {
                rank: Rank::Three, ..
            } => "Isotropic_Tensor_Tree".into(),
            BsdfData::TensorTree {
                rank: Rank::Four, ..
            } => "Anisotropic_Tensor_Tree".into(),
        }
    }
}

#[cfg(test)]
mod tests;
