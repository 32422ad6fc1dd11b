use super::*;

const EXAMPLE: &str = "#sample_name \"demo screen\"
#format: theta phi DSF
#intheta 0
#inphi 0
#upphi 90
#colorimetry: CIE-Y
#sample_label\tMS6216 front
#front_integral 0.0179
180.0   0.0    9.8
178.5   0.0    7.1
178.5  90.0    7.0
170.0  45.0    0.060
150.0 200.0    0.021
120.0 310.0    0.012
 95.0  10.0    0.0011
";

fn read(text: &str) -> Result<PaboptoFile, PaboptoError> {
    read_pabopto(text, Path::new("scan.txt"))
}

fn kind(text: &str) -> (usize, PaboptoErrorKind) {
    let e = read(text).expect_err("a bad file was read");
    (e.line, e.kind)
}

#[test]
fn the_reference_example_is_front_incident_transmission() {
    let f = read(EXAMPLE).unwrap();
    assert_eq!(f.sample_name.as_deref(), Some("demo screen"));
    let s = &f.scan;
    assert_eq!(s.component, Component::InteriorToExterior);
    assert_eq!(s.points.len(), 7);
    // DSF / |cos theta_out|.
    let p = &s.points[4];
    assert!((p.bsdf_per_sr - 0.021 / 150f64.to_radians().cos().abs()).abs() < 1e-15);
    assert_eq!(
        s.metadata,
        vec![
            ("sample_label".to_string(), "MS6216 front".to_string()),
            ("front_integral".to_string(), "0.0179".to_string())
        ]
    );
}

#[test]
fn upphi_turns_every_azimuth_as_radiance_does() {
    let text = EXAMPLE
        .replace("#upphi 90", "#upphi 0")
        .replace("#intheta 0\n#inphi 0", "#intheta 30\n#inphi 10");
    let s = read(&text).unwrap().scan;
    assert_eq!(s.phi_in_deg, 100.0);
    assert_eq!(s.points[2].phi_out_deg, 180.0);
    assert_eq!(s.points[5].phi_out_deg, 40.0); // 310 + 90 wraps
    let missing = EXAMPLE.replace("#upphi 90\n", "");
    assert_eq!(
        read(&missing).unwrap().scan.points[2].phi_out_deg,
        180.0,
        "default upphi is 0"
    );
}

#[test]
fn reflection_and_back_incidence_follow_from_the_sides() {
    let text = "#format: theta phi BRDF\n#incident_angle 150 30\n170 0 0.2\n120 90 0.1\n";
    let s = read(text).unwrap().scan;
    assert_eq!(s.component, Component::ExteriorReflection);
    assert_eq!((s.theta_in_deg, s.phi_in_deg), (150.0, 120.0));
    let text = "#format: theta phi BSDF\n#incident_angle 150 30\n#upphi 90\n10 0 0.2\n";
    assert_eq!(
        read(text).unwrap().scan.component,
        Component::ExteriorToInterior
    );
}

#[test]
fn raw_detector_current_is_refused_with_what_to_do() {
    let (line, k) = kind("#format: theta phi [uA]\n#intheta 0\n#inphi 0\n10 0 1.5\n");
    assert_eq!(line, 1);
    assert!(matches!(&k, PaboptoErrorKind::DetectorCurrent { unit } if unit == "[uA]"));
    let msg = k.to_string();
    assert!(msg.contains("calibrate") && msg.contains("DSF"), "{msg}");
}

#[test]
fn errors_name_the_file_the_line_and_the_field() {
    let e = read(&EXAMPLE.replace("150.0 200.0", "150.0 2oo.0")).unwrap_err();
    assert_eq!(
        e.to_string(),
        "scan.txt:13: phi_out: expected a number, found \"2oo.0\""
    );
    let (line, k) = kind(&EXAMPLE.replace("0.060", "NaN"));
    assert_eq!(line, 12);
    assert!(matches!(k, PaboptoErrorKind::NotFinite { field: "value", value } if value.is_nan()));
    assert!(matches!(
        kind(&EXAMPLE.replace("0.060", "inf")).1,
        PaboptoErrorKind::NotFinite { field: "value", .. }
    ));
    assert!(matches!(
        kind(&EXAMPLE.replace("0.060", "-inf")).1,
        PaboptoErrorKind::NotFinite { .. }
    ));
    assert_eq!(
        kind(&EXAMPLE.replace("120.0 310.0", "181.0 310.0")),
        (
            14,
            PaboptoErrorKind::ThetaOutOfRange {
                field: "theta_out",
                value: 181.0
            }
        )
    );
    assert_eq!(
        kind(&EXAMPLE.replace("#intheta 0", "#intheta -5")).1,
        PaboptoErrorKind::ThetaOutOfRange {
            field: "intheta",
            value: -5.0
        }
    );
    assert_eq!(
        kind(&EXAMPLE.replace("#intheta 0", "#intheta 90")).1,
        PaboptoErrorKind::GrazingIncidence
    );
    assert_eq!(
        kind(&EXAMPLE.replace("120.0 310.0", "60.0 310.0")),
        (
            14,
            PaboptoErrorKind::MixedSides {
                theta_deg: 60.0,
                side: Side::Front
            }
        )
    );
    assert_eq!(
        kind(&EXAMPLE.replace("#format: theta phi DSF\n", "")),
        (8, PaboptoErrorKind::MissingFormat)
    );
    assert_eq!(
        kind(&EXAMPLE.replace("#intheta 0\n#inphi 0\n", "")).1,
        PaboptoErrorKind::MissingIncidentAngle
    );
    assert_eq!(
        kind(&format!("{EXAMPLE}#late header\n")).1,
        PaboptoErrorKind::HeaderAfterData
    );
    assert!(matches!(
        kind(&EXAMPLE.replace("#format: theta phi DSF", "#format: theta phi lux")).1,
        PaboptoErrorKind::UnknownFormat(_)
    ));
    assert_eq!(
        kind(&EXAMPLE.replace("170.0  45.0    0.060", "170.0 45.0")),
        (
            12,
            PaboptoErrorKind::FieldCount {
                expected: 3,
                found: 2
            }
        )
    );
}

#[test]
fn truncated_and_empty_files_are_refused() {
    // Cut in the middle of the last line.
    let cut = &EXAMPLE[..EXAMPLE.len() - 8];
    assert_eq!(
        kind(cut),
        (
            15,
            PaboptoErrorKind::TruncatedLine {
                expected: 3,
                found: 2
            }
        )
    );
    // Cut at a line end, but the header declared more points.
    let declared = EXAMPLE.replace(
        "#colorimetry: CIE-Y",
        "#colorimetry: CIE-Y\n#datapoints_in_file 9",
    );
    assert_eq!(
        kind(&declared).1,
        PaboptoErrorKind::PointCountMismatch {
            declared: 9,
            found: 7
        }
    );
    assert_eq!(kind("").1, PaboptoErrorKind::MissingFormat);
    let header_only: String = EXAMPLE.lines().take(8).map(|l| format!("{l}\n")).collect();
    assert_eq!(kind(&header_only).1, PaboptoErrorKind::Empty);
    assert_eq!(
        kind("#format: theta phi BSDF\n#intheta 0\n#inphi 0\n90 0 0.1\n").1,
        PaboptoErrorKind::NoExitSide
    );
}

#[test]
fn duplicated_points_and_phi_wrap_around_merge() {
    let text = "#format: theta phi BSDF\n#intheta 20\n#inphi 0\n#upphi 90\n\
                150 -180 1.0\n150 180 3.0\n150 540 5.0\n140 360 2.0\n140 0 4.0\n180 0 7.0\n180 123 9.0\n";
    let s = read(text).unwrap().scan;
    assert_eq!(s.points.len(), 3);
    assert_eq!(s.repairs.duplicates_merged, 4);
    assert_eq!(
        (s.points[0].phi_out_deg, s.points[0].bsdf_per_sr),
        (180.0, 3.0)
    );
    assert_eq!(
        (s.points[1].phi_out_deg, s.points[1].bsdf_per_sr),
        (0.0, 3.0)
    );
    assert_eq!(
        s.points[2].bsdf_per_sr, 8.0,
        "every azimuth on the normal is one direction"
    );
}

#[test]
fn grazing_dsf_readings_are_dropped_and_counted() {
    let text = "#format: theta phi DSF\n#intheta 20\n#inphi 0\n#upphi 90\n150 0 1.0\n90 10 0.5\n";
    let s = read(text).unwrap().scan;
    assert_eq!(s.points.len(), 1);
    assert_eq!(s.repairs.grazing_dsf_dropped, 1);
}

#[test]
fn colorimetric_files_keep_x_and_z() {
    let text = "#format: theta phi BSDF\n#colorimetry: CIE-XYZ\n#intheta 0\n#inphi 0\n#upphi 90\n10 0 0.3 0.4 0.5\n";
    let s = read(text).unwrap().scan;
    assert_eq!(s.colorimetry, Colorimetry::CieXyz);
    assert_eq!(
        (s.points[0].bsdf_per_sr, s.points[0].xz_per_sr),
        (0.4, Some([0.3, 0.5]))
    );
    let mut out = Vec::new();
    write_pabopto(None, &s, ValueFormat::Bsdf, &mut out).unwrap();
    assert_eq!(read(std::str::from_utf8(&out).unwrap()).unwrap().scan, s);
}

#[test]
fn write_then_read_is_exact() {
    let f = read(EXAMPLE).unwrap();
    for format in [ValueFormat::Bsdf, ValueFormat::Dsf] {
        let mut out = Vec::new();
        write_pabopto(f.sample_name.as_deref(), &f.scan, format, &mut out).unwrap();
        let again = read(std::str::from_utf8(&out).unwrap()).unwrap();
        assert_eq!(again.sample_name, f.sample_name);
        let want = f.scan.clone();
        if format == ValueFormat::Bsdf {
            assert_eq!(again.scan, want);
        } else {
            for (a, b) in again.scan.points.iter().zip(&want.points) {
                assert!((a.bsdf_per_sr / b.bsdf_per_sr - 1.0).abs() < 1e-14);
            }
        }
    }
}

#[test]
fn the_band_line_names_the_detector_and_survives_a_round_trip() {
    let photopic = "#format: theta phi BSDF\n#intheta 0\n#inphi 0\n10 0 0.3\n";
    assert_eq!(read(photopic).unwrap().scan.band, SpectralBand::Visible);
    let solar = "#format: theta phi BSDF\n#band: Solar\n#intheta 0\n#inphi 0\n10 0 0.3\n";
    let s = read(solar).unwrap().scan;
    assert_eq!(s.band, SpectralBand::Solar);
    assert!(
        s.metadata.is_empty(),
        "the band is read, not kept as metadata"
    );
    let mut out = Vec::new();
    write_pabopto(None, &s, ValueFormat::Bsdf, &mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(text.contains("#band: Solar\n"), "{text}");
    assert_eq!(read(&text).unwrap().scan, s);
    // A photopic scan is written as Radiance's tools write it: no band line.
    let mut out = Vec::new();
    write_pabopto(
        None,
        &read(photopic).unwrap().scan,
        ValueFormat::Bsdf,
        &mut out,
    )
    .unwrap();
    assert!(!String::from_utf8(out).unwrap().contains("#band"));

    let err = |t: &str| read(t).unwrap_err().kind;
    assert_eq!(
        err("#format: theta phi BSDF\n#band: NIR\n#intheta 0\n10 0 1\n"),
        PaboptoErrorKind::UnknownBand("NIR".into())
    );
    assert_eq!(
        err(
            "#format: theta phi BSDF\n#band: radiometric\n#colorimetry: CIE-XYZ\n#intheta 0\n10 0 1 1 1\n"
        ),
        PaboptoErrorKind::ColourOutsideVisible
    );
}

#[test]
fn raw_currents_calibrate_to_the_bsdf_they_were_read_from() {
    let cal = Calibration {
        name: "beam 2026-12-20".into(),
        beam_current_a: 12.5e-6,
        dark_current_a: 2e-9,
        detector_solid_angle_sr: 2.4e-4,
        dark_noise_a: None,
        noise_relative: None,
        reference_relative_error: None,
    };
    cal.check().unwrap();
    // I = I_dark + (I_beam - I_dark) x Omega x BSDF x |cos theta_out|, in microamperes.
    let bsdf = [(10.0, 0.0, 0.2), (40.0, 90.0, 0.05), (170.0, 30.0, 1.5)];
    let mut text = String::from("#format: theta phi [uA]\n#intheta 20\n#inphi 0\n#upphi 90\n");
    for (t, p, f) in bsdf {
        let i = cal.dark_current_a
            + (cal.beam_current_a - cal.dark_current_a)
                * cal.detector_solid_angle_sr
                * f
                * f64::to_radians(t).cos().abs();
        text.push_str(&format!("{t} {p} {}\n", i * 1e6));
    }
    // Mixed sides are refused as ever; take the reflection points only.
    let reflection: String = text
        .lines()
        .filter(|l| !l.starts_with("170"))
        .map(|l| format!("{l}\n"))
        .collect();
    let s = read_pabopto_calibrated(&reflection, Path::new("raw.txt"), &cal)
        .unwrap()
        .scan;
    for (p, (_, _, f)) in s.points.iter().zip(bsdf) {
        assert!(
            (p.bsdf_per_sr - f).abs() < 1e-12 * f.max(1.0),
            "{} vs {f}",
            p.bsdf_per_sr
        );
    }
    let meta: Vec<&str> = s.metadata.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(
        meta,
        [
            "calibration",
            "beam_current_a",
            "dark_current_a",
            "detector_solid_angle_sr"
        ]
    );
    // A measured dark noise goes along, as a current and as BSDF at a normal exit.
    let noisy = Calibration {
        dark_noise_a: Some(3e-13),
        ..cal.clone()
    };
    let meta = read_pabopto_calibrated(&reflection, Path::new("raw.txt"), &noisy)
        .unwrap()
        .scan
        .metadata;
    let floor = crate::fit::ingest::StatedFloor::of(&meta).unwrap();
    let per_sr = 3e-13 / ((12.5e-6 - 2e-9) * 2.4e-4);
    assert!(
        (floor.dark_noise_per_sr / per_sr - 1.0).abs() < 1e-6,
        "{meta:?}"
    );
    assert_eq!(floor.floor_per_sr, 0.0);
    // So do the beam's relative noise and the reference's error, which the fit's error
    // estimate takes as stated.
    let meta = read_pabopto_calibrated(
        &reflection,
        Path::new("raw.txt"),
        &Calibration {
            noise_relative: Some(1.2e-3),
            reference_relative_error: Some(3e-4),
            ..noisy.clone()
        },
    )
    .unwrap()
    .scan
    .metadata;
    let stated = crate::fit::uncertainty::NoiseModel::stated(&meta, 1e-4).unwrap();
    assert!((stated.relative - 1.2e-3).abs() < 1e-15 && stated.floor_per_sr == 1e-4);
    assert_eq!(stated.scale_relative, 3e-4);
    // Written out, it is a DSF file that names its calibration and reads back the same.
    let mut out = Vec::new();
    write_pabopto(None, &s, ValueFormat::Dsf, &mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(text.contains("#calibration beam 2026-12-20"), "{text}");
    let back = read(&text).unwrap().scan;
    for (a, b) in back.points.iter().zip(&s.points) {
        assert!((a.bsdf_per_sr - b.bsdf_per_sr).abs() < 1e-9 * b.bsdf_per_sr.abs().max(1e-9));
    }
    // Without a calibration the raw file is refused, as before; a strange unit is named.
    assert!(matches!(
        read(&reflection).unwrap_err().kind,
        PaboptoErrorKind::DetectorCurrent { .. }
    ));
    let e = read_pabopto_calibrated(
        &reflection.replace("[uA]", "[furlong]"),
        Path::new("raw.txt"),
        &cal,
    )
    .unwrap_err();
    assert_eq!(
        e.kind,
        PaboptoErrorKind::UnknownCurrentUnit("[furlong]".into())
    );
    assert!(
        Calibration {
            beam_current_a: 1e-9,
            ..cal.clone()
        }
        .check()
        .is_err()
    );
}
