//! The WINDOW profile: a Klems file that WINDOW's calculation engine (and the IGSDB and CGDB
//! that feed WINDOW) reads. Its needs, from `reference/window-consumers.md`:
//!
//! - the LBNL/Klems Full basis only;
//! - both bands, Visible and Solar, each with all four components, one `WavelengthDataBlock`
//!   per `WavelengthData` as WINDOW writes them (Visible first, then Solar; in each Transmission
//!   Front, Transmission Back, Reflection Front, Reflection Back, WINDOW's names);
//! - no other band: colour blocks are refused ("Unsupported wavelength range");
//! - the Material fields it reads: the thickness with its unit, and for thermal results the
//!   conductivity, both emissivities and the TIR; the permeability (or the openness it falls
//!   back on) for air flow.
//!
//! When a lab measures one side only, the other side's transmission follows from reciprocity
//! (the light paths reversed, [`KlemsMatrix::reciprocal`]); the other side's reflection does
//! not follow from anything, and is taken equal to the measured one only when the user states
//! the sample is the same on both sides (its mirror image through its mid-plane). Both are
//! recorded as [`Derived`] so the file, the model's report and the certificate can say so.

use crate::band::SpectralBand;
use crate::component::Component;
use crate::klems::KlemsMatrix;
use crate::xml::{BsdfData, BsdfDocument, DataBlock, Material, ScatteringData, WavelengthData};
use serde::{Deserialize, Serialize};

/// The one basis WINDOW reads.
pub const WINDOW_BASIS: &str = "LBNL/Klems Full";

/// A Klems table of one band and component.
pub type BandTable = (SpectralBand, Component, KlemsMatrix);

/// The bands and components of a WINDOW file, in WINDOW's order.
pub const WINDOW_BANDS: [SpectralBand; 2] = [SpectralBand::Visible, SpectralBand::Solar];
pub const WINDOW_COMPONENTS: [Component; 4] = [
    Component::ExteriorToInterior, // Transmission Front
    Component::InteriorToExterior, // Transmission Back
    Component::ExteriorReflection, // Reflection Front
    Component::InteriorReflection, // Reflection Back
];

/// How a component not measured was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Derivation {
    /// The other transmission with the light paths reversed.
    Reciprocity,
    /// The other side's reflection, the user having stated the sample is the same on both sides.
    SameBothSides,
}

/// A component a file holds that was not measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Derived {
    pub band: SpectralBand,
    pub component: Component,
    pub from: Component,
    pub how: Derivation,
}

impl Derived {
    /// One line for the file's comments, the reports and the certificate's provenance.
    pub fn describe(&self) -> String {
        let how = match self.how {
            Derivation::Reciprocity => "derived from {} by reciprocity",
            Derivation::SameBothSides => {
                "taken equal to {}, the sample stated to be the same on both sides"
            }
        }
        .replace(
            "{}",
            &format!(
                "{} ({})",
                self.from.window_name(),
                self.from.radiance_name()
            ),
        );
        format!(
            "{} {} ({}) not measured: {how}",
            self.band,
            self.component.window_name(),
            self.component.radiance_name()
        )
    }
}

/// What keeps a model's tables from making a WINDOW file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Incomplete {
    #[error(
        "no {band} measurement: WINDOW needs Visible (a photopic detector) and Solar (a radiometric \
         detector) scans; scan the sample in the {band} band (`#band: {band}` in pab-opto files, \
         \"band\": \"{band}\" in a scan plan)"
    )]
    Band { band: SpectralBand },
    #[error(
        "{band}: no {} ({}) and no {} to derive it from; measure that side",
        .component.window_name(), .component.radiance_name(), .component.reciprocal().window_name()
    )]
    Transmission {
        band: SpectralBand,
        component: Component,
    },
    #[error(
        "{band}: {} ({}) was not measured; measure the other side, or state that the sample is \
         the same on both sides (--same-both-sides, \"same_both_sides\": true) to take it equal \
         to {}",
        .component.window_name(), .component.radiance_name(), .component.opposite_side().window_name()
    )]
    Reflection {
        band: SpectralBand,
        component: Component,
    },
}

/// Completes the tables of every WINDOW band to all four components, in WINDOW's order:
/// a missing transmission from the other by reciprocity, a missing reflection from the other
/// side's only when `same_both_sides`. Tables of other bands are dropped.
pub fn complete_sides(
    tables: Vec<BandTable>,
    same_both_sides: bool,
) -> Result<(Vec<BandTable>, Vec<Derived>), Incomplete> {
    // A band not measured at all first: it is a scan to take, not a side to complete.
    if let Some(band) = WINDOW_BANDS
        .into_iter()
        .find(|b| !tables.iter().any(|t| t.0 == *b))
    {
        return Err(Incomplete::Band { band });
    }
    let mut out = Vec::new();
    let mut derived = Vec::new();
    for band in WINDOW_BANDS {
        let of = |c: Component| {
            tables
                .iter()
                .find(|(b, k, _)| *b == band && *k == c)
                .map(|t| &t.2)
        };
        for c in WINDOW_COMPONENTS {
            let table = match of(c) {
                Some(m) => m.clone(),
                None if c.is_transmission() => {
                    let from = c.reciprocal();
                    let m = of(from).ok_or(Incomplete::Transmission { band, component: c })?;
                    derived.push(Derived {
                        band,
                        component: c,
                        from,
                        how: Derivation::Reciprocity,
                    });
                    m.reciprocal()
                }
                None => {
                    let from = c.opposite_side();
                    let m = of(from)
                        .filter(|_| same_both_sides)
                        .ok_or(Incomplete::Reflection { band, component: c })?;
                    derived.push(Derived {
                        band,
                        component: c,
                        from,
                        how: Derivation::SameBothSides,
                    });
                    m.clone()
                }
            };
            out.push((band, c, table));
        }
    }
    Ok((out, derived))
}

/// WINDOW's layout of complete tables: one `WavelengthData` per block, with the band's
/// spectra.
pub fn window_spectra(tables: Vec<BandTable>) -> Vec<WavelengthData> {
    tables
        .into_iter()
        .map(|(band, c, m)| WavelengthData::of_band(band, vec![DataBlock::klems(c, m)]))
        .collect()
}

/// The device types of the LBNL schema's enumeration.
pub const DEVICE_TYPES: [&str; 10] = [
    "Venetian blind horizontal",
    "Venetian blind vertical",
    "Woven shade",
    "Diffusing glass",
    "Specular glass",
    "Fritted Glass",
    "Cellular Shade",
    "Pleated Shade",
    "Solid Layer",
    "Other",
];

/// A Material field a WINDOW file needs and how a user gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MaterialField {
    /// The element in the file.
    pub element: &'static str,
    /// The `gonio klems` flag and the sample record's field (API and pab-opto header key).
    pub flag: &'static str,
    pub field: &'static str,
    pub what: &'static str,
}

pub const WINDOW_FIELDS: [MaterialField; 9] = [
    MaterialField {
        element: "Name",
        flag: "--name",
        field: "name",
        what: "the product's name",
    },
    MaterialField {
        element: "Manufacturer",
        flag: "--manufacturer",
        field: "manufacturer",
        what: "its maker",
    },
    MaterialField {
        element: "Thickness",
        flag: "--thickness-mm",
        field: "thickness_mm",
        what: "the thickness in millimetres",
    },
    MaterialField {
        element: "DeviceType",
        flag: "--device-type",
        field: "device_type",
        what: "one of the schema's device types (a fabric is \"Woven shade\")",
    },
    MaterialField {
        element: "ThermalConductivity",
        flag: "--conductivity",
        field: "conductivity_w_per_mk",
        what: "the material's thermal conductivity in W/(m K)",
    },
    MaterialField {
        element: "EmissivityFront",
        flag: "--emissivity-front",
        field: "emissivity_front",
        what: "the hemispherical emissivity of WINDOW's front (exterior) side",
    },
    MaterialField {
        element: "EmissivityBack",
        flag: "--emissivity-back",
        field: "emissivity_back",
        what: "the hemispherical emissivity of WINDOW's back (interior) side",
    },
    MaterialField {
        element: "TIR",
        flag: "--tir",
        field: "tir",
        what: "the infrared transmittance",
    },
    MaterialField {
        element: "PermeabilityFactor",
        flag: "--permeability",
        field: "permeability_factor",
        what: "the open fraction air passes (or the openness, --openness / openness)",
    },
];

impl MaterialField {
    /// "Thickness (the thickness in millimetres): give --thickness-mm, or thickness_mm in the
    /// sample record".
    pub fn how_to_set(&self) -> String {
        format!(
            "{} ({}): give {}, or {} in the sample record",
            self.element, self.what, self.flag, self.field
        )
    }
}

/// The WINDOW fields a Material lacks (or holds out of range), each with how to set it.
pub fn missing_material(m: &Material) -> Vec<(MaterialField, &'static str)> {
    let field = |e: &str| {
        *WINDOW_FIELDS
            .iter()
            .find(|f| f.element == e)
            .expect("known")
    };
    let unit_range = |v: Option<f64>| v.is_some_and(|v| (0.0..=1.0).contains(&v));
    let mut out = Vec::new();
    if m.name.trim().is_empty() {
        out.push((field("Name"), "missing"));
    }
    if m.manufacturer
        .as_deref()
        .is_none_or(|s| s.trim().is_empty())
    {
        out.push((field("Manufacturer"), "missing"));
    }
    match m.thickness {
        None => out.push((field("Thickness"), "missing")),
        Some(t) if !(t.value.is_finite() && t.value > 0.0) => {
            out.push((field("Thickness"), "not a positive length"))
        }
        _ => {}
    }
    match m.device_type.as_deref() {
        None => out.push((field("DeviceType"), "missing")),
        Some(d) if !DEVICE_TYPES.contains(&d) => {
            out.push((field("DeviceType"), "not in the schema's enumeration"))
        }
        _ => {}
    }
    let t = &m.thermal;
    match t.conductivity_w_per_mk {
        None => out.push((field("ThermalConductivity"), "missing")),
        Some(k) if k <= 0.0 => out.push((field("ThermalConductivity"), "not positive")),
        _ => {}
    }
    for (e, v) in [
        ("EmissivityFront", t.emissivity_front),
        ("EmissivityBack", t.emissivity_back),
        ("TIR", t.tir),
    ] {
        if v.is_none() {
            out.push((field(e), "missing"));
        } else if !unit_range(v) {
            out.push((field(e), "outside 0..1"));
        }
    }
    if t.permeability_factor.is_none() && t.effective_openness.is_none() {
        out.push((field("PermeabilityFactor"), "missing"));
    } else if !unit_range(t.permeability_factor.or(t.effective_openness)) {
        out.push((field("PermeabilityFactor"), "outside 0..1"));
    }
    out
}

/// Why WINDOW's engine would not read a document, or would read it wrongly; empty when it is a
/// complete WINDOW file. The certification gate's window profile check.
pub fn window_problems(doc: &BsdfDocument) -> Vec<String> {
    let mut out = Vec::new();
    let BsdfData::Klems { spectra, .. } = &doc.data else {
        return vec!["a tensor tree: WINDOW reads Klems files only".into()];
    };
    for wd in spectra {
        if !WINDOW_BANDS.iter().any(|b| b.name() == wd.band.name) {
            out.push(format!(
                "band {:?}: WINDOW refuses every band but Solar and Visible",
                wd.band.name
            ));
        }
        if wd.blocks.len() + wd.other_blocks.len() != 1 {
            out.push(format!(
                "a {} WavelengthData holds {} blocks; WINDOW writes one per WavelengthData",
                wd.band.name,
                wd.blocks.len() + wd.other_blocks.len()
            ));
        }
        for b in &wd.blocks {
            match &b.data {
                ScatteringData::Klems(m)
                    if m.incident_basis().name() == WINDOW_BASIS
                        && m.exit_basis().name() == WINDOW_BASIS => {}
                ScatteringData::Klems(m) => out.push(format!(
                    "{} {}: basis {}; WINDOW reads {WINDOW_BASIS} only",
                    wd.band.name,
                    b.component.window_name(),
                    m.incident_basis().name()
                )),
                _ => out.push(format!(
                    "{} {}: not a complete Klems table",
                    wd.band.name,
                    b.component.window_name()
                )),
            }
        }
    }
    for band in WINDOW_BANDS {
        for c in WINDOW_COMPONENTS {
            if doc.block(band.name(), c).is_none() {
                out.push(format!("no {band} {} block", c.window_name()));
            }
        }
    }
    for (f, why) in missing_material(&doc.material) {
        out.push(format!("Material {}: {why}", f.element));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::klems::KlemsBasis;
    use std::f64::consts::PI;

    fn table(v: f64) -> KlemsMatrix {
        let b = KlemsBasis::full();
        KlemsMatrix::from_fn(b.clone(), b, |o, i| {
            v * (1.0 + 0.01 * o.0 as f64 + 0.002 * i.0 as f64)
        })
    }

    #[test]
    fn one_side_measured_completes_by_reciprocity_and_by_a_stated_symmetry_only() {
        let tf = Component::InteriorToExterior;
        let rf = Component::InteriorReflection;
        let measured = |b| vec![(b, tf, table(0.05)), (b, rf, table(0.5 / PI))];
        let both: Vec<_> = WINDOW_BANDS.into_iter().flat_map(measured).collect();
        let err = complete_sides(both.clone(), false).unwrap_err();
        assert_eq!(
            err,
            Incomplete::Reflection {
                band: SpectralBand::Visible,
                component: Component::ExteriorReflection
            }
        );
        assert!(err.to_string().contains("--same-both-sides"), "{err}");
        let (tables, derived) = complete_sides(both, true).unwrap();
        assert_eq!(tables.len(), 8);
        let order: Vec<_> = tables.iter().map(|t| (t.0, t.1)).collect();
        let want: Vec<_> = WINDOW_BANDS
            .into_iter()
            .flat_map(|b| WINDOW_COMPONENTS.map(|c| (b, c)))
            .collect();
        assert_eq!(order, want);
        assert_eq!(derived.len(), 4);
        let tb = &tables[0].2;
        assert_eq!(*tb, table(0.05).reciprocal());
        assert!(derived[0].describe().contains("by reciprocity"));
        assert!(derived[1].describe().contains("same on both sides"));

        let visible_only = measured(SpectralBand::Visible);
        assert_eq!(
            complete_sides(visible_only, true).unwrap_err(),
            Incomplete::Band {
                band: SpectralBand::Solar
            }
        );
    }

    #[test]
    fn every_missing_field_names_its_flag_and_record_field() {
        let m = Material {
            name: "Satine".into(),
            ..Material::default()
        };
        let missing = missing_material(&m);
        let names: Vec<_> = missing.iter().map(|(f, _)| f.element).collect();
        assert_eq!(
            names,
            [
                "Manufacturer",
                "Thickness",
                "DeviceType",
                "ThermalConductivity",
                "EmissivityFront",
                "EmissivityBack",
                "TIR",
                "PermeabilityFactor"
            ]
        );
        let how = missing[1].0.how_to_set();
        assert!(
            how.contains("--thickness-mm") && how.contains("thickness_mm"),
            "{how}"
        );
        let mut ok = m.clone();
        ok.manufacturer = Some("Nysan".into());
        ok.thickness = Some(crate::xml::Length {
            value: 1.0,
            unit: crate::xml::LengthUnit::Millimeter,
        });
        ok.device_type = Some("Woven shade".into());
        ok.thermal = crate::xml::Thermal {
            conductivity_w_per_mk: Some(0.15),
            emissivity_front: Some(0.8),
            emissivity_back: Some(0.8),
            tir: Some(0.1),
            effective_openness: Some(0.05),
            permeability_factor: None,
        };
        assert!(missing_material(&ok).is_empty());
        ok.device_type = Some("Roller blind".into());
        ok.thermal.tir = Some(1.5);
        let bad: Vec<_> = missing_material(&ok)
            .iter()
            .map(|(f, w)| (f.element, *w))
            .collect();
        assert_eq!(
            bad,
            [
                ("DeviceType", "not in the schema's enumeration"),
                ("TIR", "outside 0..1")
            ]
        );
    }
}
