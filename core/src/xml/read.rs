//! The tolerant reader. Parsing never depends on line structure.

use super::dom::{self, Element};
use super::{
    Band, BsdfData, BsdfDocument, DataBlock, Length, LengthUnit, Material, RawXml, ScatteringData,
    Thermal, WavelengthData, XmlError,
};
use crate::component::Component;
use crate::klems::{KlemsBasis, KlemsMatrix, Ring};
use crate::numbers::parse_number_list;
use crate::ttree::{Rank, TensorTree};

struct Ctx<'a> {
    text: &'a str,
}

impl Ctx<'_> {
    fn err(&self, offset: usize, element: &str, message: impl Into<String>) -> XmlError {
        let (line, column) = dom::line_col(self.text, offset);
        XmlError {
            line,
            column,
            element: element.to_string(),
            message: message.into(),
        }
    }
    fn at<T>(&self, el: &Element, message: impl Into<String>) -> Result<T, XmlError> {
        Err(self.err(el.span.0, &el.name, message))
    }
    fn raw(&self, el: &Element) -> RawXml {
        RawXml(self.text[el.span.0..el.span.1].to_string())
    }
    fn required<'e>(&self, parent: &'e Element, name: &str) -> Result<&'e Element, XmlError> {
        parent
            .child(name)
            .ok_or_else(|| self.err(parent.span.0, &parent.name, format!("missing <{name}>")))
    }
}

/// Reads a WINDOW BSDF XML document (Klems or tensor tree).
pub fn read_bsdf_xml(text: &str) -> Result<BsdfDocument, XmlError> {
    let cx = Ctx { text };
    let (root, comments) = dom::parse(text).map_err(|e| cx.err(e.offset, "", e.message))?;
    if root.name != "WindowElement" {
        return cx.at(
            &root,
            format!(
                "the root element is <{}>, not <WindowElement>: not a WINDOW BSDF file",
                root.name
            ),
        );
    }
    if let Some(ft) = root.child_text("FileType")
        && !ft.eq_ignore_ascii_case("BSDF")
    {
        return cx.at(
            root.child("FileType").unwrap(),
            format!("FileType is {ft:?}; only BSDF files carry scattering data"),
        );
    }
    let window_element_type = root
        .child_text("WindowElementType")
        .unwrap_or("System")
        .to_string();
    let optical = cx.required(&root, "Optical")?;
    let layer = cx.required(optical, "Layer")?;
    let material = match layer.child("Material") {
        Some(m) => read_material(&cx, m)?,
        None => Material::default(),
    };
    let geometry = layer
        .child("Geometry")
        .filter(|g| !g.children.is_empty() || !g.text.trim().is_empty() || !g.attrs.is_empty())
        .map(|g| cx.raw(g));
    let def = cx.required(layer, "DataDefinition")?;
    let structure_el = cx.required(def, "IncidentDataStructure")?;
    let structure = structure_el.text.trim();
    let mut spectra = Vec::new();
    let data = match structure {
        "Columns" | "Rows" => {
            let bases = def
                .children_named("AngleBasis")
                .map(|b| read_basis(&cx, b))
                .collect::<Result<Vec<_>, _>>()?;
            for w in layer.children_named("WavelengthData") {
                spectra.push(read_wavelength_data(
                    &cx,
                    w,
                    &Tabulation::Klems {
                        bases: &bases,
                        rows: structure == "Rows",
                    },
                )?);
            }
            BsdfData::Klems { bases, spectra }
        }
        "TensorTree3" | "TensorTree4" => {
            let rank = if structure == "TensorTree3" {
                Rank::Three
            } else {
                Rank::Four
            };
            for w in layer.children_named("WavelengthData") {
                spectra.push(read_wavelength_data(&cx, w, &Tabulation::Tree(rank))?);
            }
            BsdfData::TensorTree { rank, spectra }
        }
        other => return cx.at(
            structure_el,
            format!(
                "IncidentDataStructure {other:?} is none of Columns, Rows, TensorTree3, TensorTree4"
            ),
        ),
    };
    let extra = root
        .children
        .iter()
        .filter(|c| {
            !matches!(
                c.name.as_str(),
                "WindowElementType" | "FileType" | "Optical"
            )
        })
        .map(|c| cx.raw(c))
        .collect();
    Ok(BsdfDocument {
        comments,
        window_element_type,
        material,
        geometry,
        data,
        extra,
    })
}

fn non_empty(s: Option<&str>) -> Option<String> {
    s.filter(|s| !s.is_empty()).map(str::to_string)
}

fn read_material(cx: &Ctx<'_>, m: &Element) -> Result<Material, XmlError> {
    let length = |name: &str| -> Result<Option<Length>, XmlError> {
        let Some(el) = m.child(name) else {
            return Ok(None);
        };
        let t = el.text.trim();
        if t.is_empty() {
            return Ok(None);
        }
        let value: f64 = t
            .parse()
            .map_err(|_| cx.err(el.span.0, name, format!("expected a length, found {t:?}")))?;
        if !value.is_finite() || value < 0.0 {
            return cx.at(el, format!("{name} = {value} is not a finite length >= 0"));
        }
        let unit = match el.attr("unit") {
            None => LengthUnit::Millimeter,
            Some(u) => LengthUnit::parse(u).ok_or_else(|| {
                cx.err(el.span.0, name, format!("unit {u:?} is not a length unit"))
            })?,
        };
        Ok(Some(Length { value, unit }))
    };
    const TYPED: [&str; 7] = [
        "Name",
        "ProductName",
        "Manufacturer",
        "Thickness",
        "Width",
        "Height",
        "DeviceType",
    ];
    // The thermal fields as numbers; one that is not a number stays verbatim in `extra`.
    let mut thermal = Thermal::default();
    let mut typed_thermal: Vec<&str> = Vec::new();
    for c in &m.children {
        if let Ok(v) = c.text.trim().parse::<f64>()
            && v.is_finite()
            && c.attrs.is_empty()
            && c.children.is_empty()
            && thermal.set(&c.name, v)
        {
            typed_thermal.push(c.name.as_str());
        }
    }
    Ok(Material {
        name: m.child_text("Name").unwrap_or("").to_string(),
        product_name: non_empty(m.child_text("ProductName")),
        manufacturer: non_empty(m.child_text("Manufacturer")),
        thickness: length("Thickness")?,
        width: length("Width")?,
        height: length("Height")?,
        device_type: non_empty(m.child_text("DeviceType")),
        thermal,
        extra: m
            .children
            .iter()
            .filter(|c| {
                !TYPED.contains(&c.name.as_str()) && !typed_thermal.contains(&c.name.as_str())
            })
            .map(|c| cx.raw(c))
            .collect(),
    })
}

fn number(cx: &Ctx<'_>, parent: &Element, name: &str) -> Result<f64, XmlError> {
    let el = cx.required(parent, name)?;
    el.text.trim().parse().map_err(|_| {
        cx.err(
            el.span.0,
            name,
            format!("expected a number, found {:?}", el.text.trim()),
        )
    })
}

fn read_basis(cx: &Ctx<'_>, b: &Element) -> Result<KlemsBasis, XmlError> {
    let name = cx.required(b, "AngleBasisName")?.text.trim().to_string();
    let mut rings = Vec::new();
    for blk in b.children_named("AngleBasisBlock") {
        let theta = number(cx, blk, "Theta")?;
        let n_phi = match (blk.child("nPhis"), blk.child("Phi")) {
            (Some(_), _) => number(cx, blk, "nPhis")?,
            (None, Some(_)) => number(cx, blk, "Phi")?,
            _ => return cx.at(blk, "missing <nPhis>"),
        };
        if n_phi < 1.0 || n_phi.fract() != 0.0 {
            return cx.at(
                blk,
                format!("nPhis = {n_phi} is not a positive whole number"),
            );
        }
        let bounds = cx.required(blk, "ThetaBounds")?;
        rings.push(Ring {
            theta_lo_deg: number(cx, bounds, "LowerTheta")?,
            theta_hi_deg: number(cx, bounds, "UpperTheta")?,
            theta_centre_deg: theta,
            n_phi: n_phi as usize,
        });
    }
    // A standard name whose rings match (or that lists none) is the standard basis; a file
    // that defines other rings under a standard name (the pre-2022 73-patch half basis, say)
    // is read with its own rings.
    match KlemsBasis::by_name(&name) {
        Some(std) if rings.is_empty() => Ok(std),
        Some(std) => {
            let own = KlemsBasis::custom(&name, rings)
                .map_err(|e| cx.err(b.span.0, "AngleBasis", format!("{name}: {e}")))?;
            Ok(if std.same_rings(&own) { std } else { own })
        }
        None => KlemsBasis::custom(&name, rings)
            .map_err(|e| cx.err(b.span.0, "AngleBasis", format!("{name}: {e}"))),
    }
}

enum Tabulation<'a> {
    Klems { bases: &'a [KlemsBasis], rows: bool },
    Tree(Rank),
}

fn read_wavelength_data(
    cx: &Ctx<'_>,
    w: &Element,
    tab: &Tabulation<'_>,
) -> Result<WavelengthData, XmlError> {
    let wl = cx.required(w, "Wavelength")?;
    let band = Band {
        name: wl.text.trim().to_string(),
        unit: wl.attr("unit").unwrap_or("Integral").to_string(),
        kind: wl.attr("type").map(str::to_string),
    };
    let mut blocks = Vec::new();
    let mut other_blocks = Vec::new();
    for blk in w.children_named("WavelengthDataBlock") {
        let dir_el = cx.required(blk, "WavelengthDataDirection")?;
        let Some(component) = Component::from_window_name(&dir_el.text) else {
            other_blocks.push(cx.raw(blk));
            continue;
        };
        let scattering_type = blk
            .child_text("ScatteringDataType")
            .unwrap_or("BTDF")
            .to_string();
        let sd = cx.required(blk, "ScatteringData")?;
        let data = match tab {
            Tabulation::Klems { bases, rows } => read_klems_block(cx, blk, sd, bases, *rows)?,
            Tabulation::Tree(rank) => {
                let basis = blk.child_text("AngleBasis").unwrap_or("");
                if basis != "LBNL/Shirley-Chiu" {
                    return cx.at(blk, format!("a tensor-tree block needs <AngleBasis>LBNL/Shirley-Chiu</AngleBasis>, found {basis:?}"));
                }
                let tree = TensorTree::parse(&sd.text, *rank)
                    .map_err(|e| cx.err(sd.text_offset + e.offset, "ScatteringData", e.message))?;
                ScatteringData::Tree(tree)
            }
        };
        blocks.push(DataBlock {
            component,
            scattering_type,
            data,
        });
    }
    Ok(WavelengthData {
        layer_number: non_empty(w.child_text("LayerNumber")),
        band,
        source_spectrum: non_empty(w.child_text("SourceSpectrum")),
        detector_spectrum: non_empty(w.child_text("DetectorSpectrum")),
        blocks,
        other_blocks,
    })
}

fn read_klems_block(
    cx: &Ctx<'_>,
    blk: &Element,
    sd: &Element,
    bases: &[KlemsBasis],
    rows: bool,
) -> Result<ScatteringData, XmlError> {
    let basis_named = |tag: &str| -> Result<KlemsBasis, XmlError> {
        let el = cx.required(blk, tag)?;
        let name = el.text.trim();
        bases
            .iter()
            .find(|b| b.name() == name)
            .cloned()
            .or_else(|| KlemsBasis::by_name(name))
            .ok_or_else(|| {
                cx.err(
                    el.span.0,
                    tag,
                    format!("angle basis {name:?} is not defined in DataDefinition"),
                )
            })
    };
    let incident = basis_named("ColumnAngleBasis")?;
    let exit = basis_named("RowAngleBasis")?;
    let values = parse_number_list(&sd.text)
        .map_err(|e| cx.err(sd.text_offset + e.offset, "ScatteringData", e.to_string()))?;
    let expected = incident.len() * exit.len();
    if values.len() != expected {
        return Ok(ScatteringData::Incomplete {
            incident_basis: incident.name().to_string(),
            exit_basis: exit.name().to_string(),
            expected,
            values,
        });
    }
    let values = if rows {
        // Rows: each text row is one incident patch, the exit patch running fastest.
        let (n_in, n_out) = (incident.len(), exit.len());
        let mut v = vec![0.0; expected];
        for i in 0..n_in {
            for o in 0..n_out {
                v[o * n_in + i] = values[i * n_out + o];
            }
        }
        v
    } else {
        values
    };
    Ok(ScatteringData::Klems(
        KlemsMatrix::new(incident, exit, values).expect("length checked above"),
    ))
}
