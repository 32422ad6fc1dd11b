use super::*;
use crate::klems::PatchIndex;

macro_rules! fixture {
    ($name:literal) => {
        include_str!(concat!("../../../tests/fixtures/xml/", $name))
    };
}

const FIXTURES: [(&str, &str); 6] = [
    ("testBSDF.xml", fixture!("testBSDF.xml")),
    ("klems_aniso_high.xml", fixture!("klems_aniso_high.xml")),
    ("ec60.xml", fixture!("ec60.xml")),
    (
        "2011-SA1-Small-CommaSeparated.XML",
        fixture!("2011-SA1-Small-CommaSeparated.XML"),
    ),
    (
        "2011-SA1-Small-TabSeparated.XML",
        fixture!("2011-SA1-Small-TabSeparated.XML"),
    ),
    (
        "2011-SA1-Small-CommaSeparated-SingleColumnScattering.XML",
        fixture!("2011-SA1-Small-CommaSeparated-SingleColumnScattering.XML"),
    ),
];

fn write(doc: &BsdfDocument) -> String {
    let mut v = Vec::new();
    write_bsdf_xml(doc, &mut v).unwrap();
    String::from_utf8(v).unwrap()
}

fn klems<'d>(doc: &'d BsdfDocument, band: &str, c: Component) -> &'d KlemsMatrix {
    match &doc.block(band, c).unwrap().data {
        ScatteringData::Klems(m) => m,
        other => panic!("not a Klems block: {other:?}"),
    }
}

fn fails(text: &str) -> XmlError {
    match read_bsdf_xml(text) {
        Ok(_) => panic!("a bad document was read"),
        Err(e) => e,
    }
}

#[test]
fn every_fixture_reads_and_round_trips_exactly() {
    for (name, text) in FIXTURES {
        let doc = read_bsdf_xml(text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let written = write(&doc);
        let again = read_bsdf_xml(&written).unwrap_or_else(|e| panic!("{name} rewritten: {e}"));
        // Lengths are converted to XSD units on writing; everything else is identical.
        let mut a = doc.material.clone();
        let mut b = again.material.clone();
        for l in [
            &mut a.thickness,
            &mut a.width,
            &mut a.height,
            &mut b.thickness,
            &mut b.width,
            &mut b.height,
        ] {
            if let Some(l) = l.as_mut() {
                *l = Length {
                    value: (l.millimetres() * 1e9).round() / 1e9,
                    unit: LengthUnit::Millimeter,
                };
            }
        }
        assert_eq!(a, b, "{name}");
        assert_eq!(doc.data, again.data, "{name}");
        assert_eq!(doc.comments, again.comments, "{name}");
        assert_eq!(
            write(&again),
            written,
            "{name}: the canonical form is a fixed point"
        );
    }
}

#[test]
fn the_radiance_test_tree_is_an_isotropic_interior_reflection() {
    let doc = read_bsdf_xml(fixture!("testBSDF.xml")).unwrap();
    let BsdfData::TensorTree { rank, spectra } = &doc.data else {
        panic!()
    };
    assert_eq!(*rank, Rank::Three);
    assert_eq!(spectra.len(), 1);
    let block = &spectra[0].blocks[0];
    // WINDOW's "Reflection Back" is Radiance's rf.
    assert_eq!(block.component, Component::InteriorReflection);
    let ScatteringData::Tree(t) = &block.data else {
        panic!()
    };
    assert_eq!(t.leaf_and_value_counts().1, 57);
    assert_eq!(t.finest_width(), 1.0 / 8.0);
    assert_eq!(doc.material.name, "Bogus");
    assert_eq!(doc.material.manufacturer.as_deref(), Some("Test Guys"));
    assert_eq!(
        doc.material.thickness,
        Some(Length {
            value: 2.54,
            unit: LengthUnit::Centimeter
        })
    );
    assert!(write(&doc).contains(r#"<Thickness unit="Millimeter">25.4</Thickness>"#));
}

#[test]
fn the_measured_fabric_has_the_computed_reference_totals() {
    let doc = read_bsdf_xml(fixture!("klems_aniso_high.xml")).unwrap();
    assert_eq!(doc.kind_label(), "Klems_Full");
    // SOURCES.md: normal incidence Tf 0.0179 (direct 0.0128), Tb 0.0107, Rf 0.4006, Rb 0.2178,
    // in WINDOW's names.
    let cases = [
        ("Transmission Front", 0.0179),
        ("Transmission Back", 0.0107),
        ("Reflection Front", 0.4006),
        ("Reflection Back", 0.2178),
    ];
    for (window, want) in cases {
        let m = klems(
            &doc,
            "Visible",
            Component::from_window_name(window).unwrap(),
        );
        let got = m.hemispherical_total(PatchIndex(0));
        assert!((got - want).abs() < 6e-5, "{window}: {got}");
    }
    let tf = klems(&doc, "Visible", Component::ExteriorToInterior);
    let direct = tf.get(PatchIndex(0), PatchIndex(0)) * tf.exit_basis().lambda_sr(PatchIndex(0));
    assert!((direct - 0.0128).abs() < 6e-5, "{direct}");
    assert_eq!(doc.material.manufacturer, None);
    // WINDOW6's template values, read as the thermal fields they are.
    assert_eq!(doc.material.thermal.conductivity_w_per_mk, Some(1.0));
    assert_eq!(doc.material.thermal.emissivity_front, Some(0.9));
    assert_eq!(doc.material.thermal.emissivity_back, Some(0.9));
    assert_eq!(doc.material.thermal.tir, Some(0.1));
    assert_eq!(doc.material.thermal.effective_openness, Some(0.05));
    assert!(doc.material.extra.is_empty(), "{:?}", doc.material.extra);
}

#[test]
fn the_electrochromic_file_is_diagonal() {
    let doc = read_bsdf_xml(fixture!("ec60.xml")).unwrap();
    let m = klems(&doc, "Visible", Component::ExteriorToInterior);
    let b = m.exit_basis();
    assert!((m.hemispherical_total(PatchIndex(0)) - 0.1766).abs() < 1e-4);
    assert!((m.hemispherical_total(PatchIndex(140)) - 0.685).abs() < 1e-3);
    assert_eq!(m.get(PatchIndex(3), PatchIndex(4)), 0.0);
    assert_eq!(b.len(), 145);
    assert_eq!(doc.blocks().count(), 4);
    assert!(doc.block("Solar", Component::InteriorReflection).is_some());
}

#[test]
fn truncated_parser_test_files_read_as_incomplete_blocks() {
    for (name, text) in &FIXTURES[3..] {
        let doc = read_bsdf_xml(text).unwrap();
        assert_eq!(doc.material.name, "Satine 5500 5%, White Pearl", "{name}");
        assert_eq!(doc.material.thickness.unwrap().millimetres(), 1.0, "{name}");
        assert_eq!(doc.blocks().count(), 2);
        for (_, b) in doc.blocks() {
            match &b.data {
                ScatteringData::Incomplete {
                    values, expected, ..
                } => {
                    assert_eq!(
                        values,
                        &vec![2.063833, 0.014938, 0.014954, 2.027935],
                        "{name}"
                    );
                    assert_eq!(*expected, 21025);
                }
                other => panic!("{name}: {other:?}"),
            }
        }
    }
}

#[test]
fn rows_order_is_transposed_into_columns() {
    let doc = read_bsdf_xml(fixture!("klems_aniso_high.xml")).unwrap();
    let m = klems(&doc, "Visible", Component::ExteriorReflection);
    let n = m.incident_basis().len();
    let mut rows = String::new();
    for i in 0..n {
        for o in 0..n {
            rows.push_str(&crate::numbers::format_number(
                m.get(PatchIndex(o), PatchIndex(i)),
            ));
            rows.push(',');
        }
        rows.push('\n');
    }
    let text = write(&doc).replace(
        "<IncidentDataStructure>Columns<",
        "<IncidentDataStructure>Rows<",
    );
    // Replace the first block's data with its Rows form.
    let start = text.find("<ScatteringData>").unwrap() + "<ScatteringData>".len();
    let end = text.find("</ScatteringData>").unwrap();
    let first_component = doc.blocks().next().unwrap().1.component;
    assert_eq!(first_component, Component::ExteriorToInterior);
    let m0 = klems(&doc, "Visible", first_component);
    let mut rows0 = String::new();
    for i in 0..n {
        for o in 0..n {
            rows0.push_str(&crate::numbers::format_number(
                m0.get(PatchIndex(o), PatchIndex(i)),
            ));
            rows0.push(' ');
        }
    }
    let text = format!("{}\n{}\n{}", &text[..start], rows0, &text[end..]);
    let again = read_bsdf_xml(&text).unwrap();
    assert_eq!(klems(&again, "Visible", first_component), m0);
    assert!(!rows.is_empty());
}

#[test]
fn errors_name_the_line_and_element() {
    let text = fixture!("klems_aniso_high.xml");
    // Cut the file in the middle of the first matrix.
    let e = fails(&text[..text.len() / 3]);
    assert!(e.message.contains("ends inside"), "{e}");
    let bad = text.replacen("5.351e-01\t", "5.351e-01 zebra\t", 1);
    let e = fails(&bad);
    assert_eq!(e.element, "ScatteringData");
    assert!(e.message.contains("zebra"), "{e}");
    let line_of_zebra = bad[..bad.find("zebra").unwrap()].matches('\n').count() + 1;
    assert_eq!(e.line, line_of_zebra);
    let e = fails(&text.replace("<FileType>BSDF</FileType>", "<FileType>NonBSDF</FileType>"));
    assert!(e.message.contains("NonBSDF"), "{e}");
    let e = fails("<html><body>404</body></html>");
    assert!(e.message.contains("not a WINDOW BSDF file"), "{e}");
    let e = fails(&text.replace("Columns", "Diagonal"));
    assert!(e.message.contains("Diagonal"), "{e}");
    let e = fails(&fixture!("testBSDF.xml").replace("{ 2.200000e+01 }", "{ 2.2 2.3 }"));
    assert!(e.message.contains("2 values"), "{e}");
}

#[test]
fn the_writer_puts_data_definition_first_and_one_tag_per_line() {
    let doc = read_bsdf_xml(fixture!("klems_aniso_high.xml")).unwrap();
    let text = write(&doc);
    let dd = text.find("<DataDefinition>").unwrap();
    assert!(dd < text.find("<WavelengthData>").unwrap());
    assert!(text[..dd].lines().count() < 30);
    for line in text.lines().filter(|l| l.trim_start().starts_with('<')) {
        assert!(line.matches('<').count() <= 2, "{line}");
    }
    // Columns order: the first data line is exit patch 0 for all 145 incident patches.
    let first_row = text
        .lines()
        .skip_while(|l| !l.contains("<ScatteringData>"))
        .nth(1)
        .unwrap();
    assert_eq!(first_row.split(' ').count(), 145);
    // Every value followed by a comma, as WINDOW's parser needs.
    assert_eq!(first_row.matches(',').count(), 145);
    assert!(first_row.ends_with(','), "{first_row}");
    assert!(text.contains("<ScatteringDataType>BTDF</ScatteringDataType>"));
}
