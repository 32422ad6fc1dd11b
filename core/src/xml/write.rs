//! The canonical writer.

use super::{
    BsdfData, BsdfDocument, Length, LengthUnit, Material, RawXml, ScatteringData, WavelengthData,
};
use crate::klems::KlemsBasis;
use crate::numbers::{format_number, push_number};
use quick_xml::escape::escape;
use std::io::{self, Write};

/// The XSD's ScatteringDataType values; anything else is written as BTDF.
const SCATTERING_TYPES: [&str; 3] = ["BTDF", "Fractional Diffuse", "Fractional Specular"];

/// Text goes to the writer in pieces of about this size, so a large tree is never held whole.
const SPILL_BYTES: usize = 1 << 20;

struct Out<'a> {
    s: String,
    sink: &'a mut dyn Write,
    error: Option<io::Error>,
}

/// Moves the text to the writer once it is large (the first error is kept).
fn spill(s: &mut String, sink: &mut dyn Write, error: &mut Option<io::Error>) {
    if s.len() >= SPILL_BYTES {
        if error.is_none()
            && let Err(e) = sink.write_all(s.as_bytes())
        {
            *error = Some(e);
        }
        s.clear();
    }
}

impl Out<'_> {
    fn line(&mut self, depth: usize, text: &str) {
        for _ in 0..depth {
            self.s.push('\t');
        }
        self.s.push_str(text);
        self.s.push('\n');
        spill(&mut self.s, self.sink, &mut self.error);
    }
    fn leaf(&mut self, depth: usize, tag: &str, text: &str) {
        self.line(depth, &format!("<{tag}>{}</{tag}>", escape(text)));
    }
    fn raw(&mut self, depth: usize, raw: &RawXml) {
        self.line(depth, raw.0.trim());
    }
}

/// Writes the document. Tensor trees and Klems matrices both go through here.
pub fn write_bsdf_xml(doc: &BsdfDocument, w: &mut impl Write) -> io::Result<()> {
    let mut o = Out {
        s: String::with_capacity(SPILL_BYTES + (1 << 16)),
        sink: w,
        error: None,
    };
    o.line(0, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    for c in &doc.comments {
        o.line(0, &format!("<!-- {} -->", c.replace("--", "- -")));
    }
    let schema = match doc.data {
        // Tensor trees are outside every published schema; Radiance's files name v1.4.
        BsdfData::TensorTree { .. } => "BSDF-v1.4.xsd",
        BsdfData::Klems { .. } => "BSDF-v1.7.7.xsd",
    };
    o.line(
        0,
        &format!(
            r#"<WindowElement xmlns="http://windows.lbl.gov" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:schemaLocation="http://windows.lbl.gov {schema}">"#
        ),
    );
    o.leaf(1, "WindowElementType", &doc.window_element_type);
    o.leaf(1, "FileType", "BSDF");
    o.line(1, "<Optical>");
    o.line(2, "<Layer>");
    write_material(&mut o, &doc.material);
    write_data_definition(&mut o, &doc.data);
    if let Some(g) = &doc.geometry {
        o.raw(3, g);
    }
    for wd in doc.data.spectra() {
        write_wavelength_data(&mut o, wd);
    }
    o.line(2, "</Layer>");
    o.line(1, "</Optical>");
    for e in &doc.extra {
        o.raw(1, e);
    }
    o.line(0, "</WindowElement>");
    if let Some(e) = o.error {
        return Err(e);
    }
    o.sink.write_all(o.s.as_bytes())
}

fn length_text(l: &Length) -> (&'static str, String) {
    match l.unit {
        LengthUnit::Meter => ("Meter", format_number(l.value)),
        LengthUnit::Millimeter => ("Millimeter", format_number(l.value)),
        _ => {
            // Round away the conversion's last-bit noise: 2.54 cm is 25.4 mm, not 25.400000000000002.
            let mm: f64 = format!("{:.12e}", l.millimetres())
                .parse()
                .unwrap_or(l.millimetres());
            ("Millimeter", format_number(mm))
        }
    }
}

fn write_material(o: &mut Out, m: &Material) {
    o.line(3, "<Material>");
    o.leaf(4, "Name", &m.name);
    if let Some(p) = &m.product_name {
        o.leaf(4, "ProductName", p);
    }
    if let Some(p) = &m.manufacturer {
        o.leaf(4, "Manufacturer", p);
    }
    for (tag, l) in [
        ("Thickness", &m.thickness),
        ("Width", &m.width),
        ("Height", &m.height),
    ] {
        if let Some(l) = l {
            let (unit, value) = length_text(l);
            o.line(4, &format!(r#"<{tag} unit="{unit}">{value}</{tag}>"#));
        }
    }
    if let Some(d) = &m.device_type {
        o.leaf(4, "DeviceType", d);
    }
    for (tag, v) in m.thermal.fields() {
        if let Some(v) = v {
            o.leaf(4, tag, &format_number(v));
        }
    }
    for e in &m.extra {
        o.raw(4, e);
    }
    o.line(3, "</Material>");
}

fn used_bases(data: &BsdfData) -> Vec<KlemsBasis> {
    let BsdfData::Klems { bases, spectra } = data else {
        return Vec::new();
    };
    let mut out: Vec<KlemsBasis> = bases.clone();
    for b in spectra.iter().flat_map(|w| &w.blocks) {
        if let ScatteringData::Klems(m) = &b.data {
            for basis in [m.incident_basis(), m.exit_basis()] {
                if !out.iter().any(|x| x.name() == basis.name()) {
                    out.push(basis.clone());
                }
            }
        }
    }
    out
}

fn write_data_definition(o: &mut Out, data: &BsdfData) {
    o.line(3, "<DataDefinition>");
    match data {
        BsdfData::TensorTree { rank, .. } => {
            o.leaf(
                4,
                "IncidentDataStructure",
                if rank.dims() == 3 {
                    "TensorTree3"
                } else {
                    "TensorTree4"
                },
            );
        }
        BsdfData::Klems { .. } => {
            o.leaf(4, "IncidentDataStructure", "Columns");
            for b in used_bases(data) {
                o.line(4, "<AngleBasis>");
                o.leaf(5, "AngleBasisName", b.name());
                for r in b.rings() {
                    o.line(5, "<AngleBasisBlock>");
                    o.leaf(6, "Theta", &format_number(r.theta_centre_deg));
                    o.leaf(6, "nPhis", &r.n_phi.to_string());
                    o.line(6, "<ThetaBounds>");
                    o.leaf(7, "LowerTheta", &format_number(r.theta_lo_deg));
                    o.leaf(7, "UpperTheta", &format_number(r.theta_hi_deg));
                    o.line(6, "</ThetaBounds>");
                    o.line(5, "</AngleBasisBlock>");
                }
                o.line(4, "</AngleBasis>");
            }
        }
    }
    o.line(3, "</DataDefinition>");
}

fn write_wavelength_data(o: &mut Out, wd: &WavelengthData) {
    o.line(3, "<WavelengthData>");
    if let Some(l) = &wd.layer_number {
        o.leaf(4, "LayerNumber", l);
    }
    let kind = wd
        .band
        .kind
        .as_ref()
        .map(|k| format!(r#" type="{}""#, escape(k)))
        .unwrap_or_default();
    o.line(
        4,
        &format!(
            r#"<Wavelength unit="{}"{kind}>{}</Wavelength>"#,
            escape(&wd.band.unit),
            escape(&wd.band.name)
        ),
    );
    if let Some(s) = &wd.source_spectrum {
        o.leaf(4, "SourceSpectrum", s);
    }
    if let Some(s) = &wd.detector_spectrum {
        o.leaf(4, "DetectorSpectrum", s);
    }
    for b in &wd.blocks {
        o.line(4, "<WavelengthDataBlock>");
        o.leaf(5, "WavelengthDataDirection", b.component.window_name());
        match &b.data {
            ScatteringData::Klems(m) => {
                o.leaf(5, "ColumnAngleBasis", m.incident_basis().name());
                o.leaf(5, "RowAngleBasis", m.exit_basis().name());
            }
            ScatteringData::Incomplete {
                incident_basis,
                exit_basis,
                ..
            } => {
                o.leaf(5, "ColumnAngleBasis", incident_basis);
                o.leaf(5, "RowAngleBasis", exit_basis);
            }
            ScatteringData::Tree(_) => o.leaf(5, "AngleBasis", "LBNL/Shirley-Chiu"),
        }
        let st = if SCATTERING_TYPES.contains(&b.scattering_type.as_str()) {
            b.scattering_type.as_str()
        } else {
            "BTDF"
        };
        o.leaf(5, "ScatteringDataType", st);
        o.line(5, "<ScatteringData>");
        match &b.data {
            ScatteringData::Klems(m) => {
                let n_in = m.incident_basis().len();
                for row in m.values_per_sr().chunks(n_in) {
                    push_row(&mut o.s, row);
                    spill(&mut o.s, o.sink, &mut o.error);
                }
            }
            ScatteringData::Incomplete { values, .. } => push_row(&mut o.s, values),
            ScatteringData::Tree(t) => {
                let (sink, error) = (&mut *o.sink, &mut o.error);
                t.write_text_with(&mut o.s, &mut |s| spill(s, sink, error));
            }
        }
        o.line(5, "</ScatteringData>");
        o.line(4, "</WavelengthDataBlock>");
    }
    for raw in &wd.other_blocks {
        o.raw(4, raw);
    }
    o.line(3, "</WavelengthData>");
}

/// One row of a Klems table, every value followed by a comma: WINDOW's parser splits on commas
/// only (a space-separated row is one unparseable number to it, a row without its trailing
/// comma runs into the next), and Radiance's skips them.
fn push_row(s: &mut String, row: &[f64]) {
    for (k, v) in row.iter().enumerate() {
        if k > 0 {
            s.push(' ');
        }
        push_number(s, *v);
        s.push(',');
    }
    s.push('\n');
}
