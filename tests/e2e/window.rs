//! gonio's WINDOW-profile files against WINDOW's own engine (pywincalc) and LBNL's schema
//! (xmllint): every file gonio writes for WINDOW validates, loads, and gives WINDOW the
//! normal-incidence totals gonio's own tables hold; the measured WINDOW file reads and rewrites
//! byte-stable with the same numbers in WINDOW.

use gonio_core::band::SpectralBand;
use gonio_core::component::Component;
use gonio_core::fit::{FitSettings, fit};
use gonio_core::klems::{KlemsBasis, KlemsSettings};
use gonio_core::measure::MeasurementSet;
use gonio_core::window::{Derivation, window_problems};
use gonio_core::xml::{BsdfDocument, Length, LengthUnit, Material, Thermal};
use gonio_core::xml::{read_bsdf_xml, write_bsdf_xml};
use gonio_sim::virtual_sample::plan::{VirtualScan, scan_sample};
use gonio_sim::virtual_sample::{
    AnalyticBsdf, ClearFilm, FrostedDiffuser, RollerShadeFabric, StarSymmetry,
};
use gonio_tests::{
    Radiance, Schema, Wincalc, WindowTotals, close, window_reference_file, window_totals_of,
};
use gonio_workers::bsdf::{Profile, klems_document, klems_tables};
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gonio-window-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn write(doc: &BsdfDocument, path: &Path) {
    let mut f = std::fs::File::create(path).unwrap();
    write_bsdf_xml(doc, &mut f).unwrap();
}

/// Every Material field WINDOW reads, as a lab would give them for a screen fabric.
fn window_material(name: &str) -> Material {
    Material {
        name: name.into(),
        manufacturer: Some("Virtual Weavers".into()),
        product_name: Some("VW 5 %".into()),
        thickness: Some(Length {
            value: 0.8,
            unit: LengthUnit::Millimeter,
        }),
        device_type: Some("Woven shade".into()),
        thermal: Thermal {
            conductivity_w_per_mk: Some(0.15),
            emissivity_front: Some(0.8),
            emissivity_back: Some(0.8),
            tir: Some(0.05),
            effective_openness: Some(0.05),
            permeability_factor: Some(0.05),
        },
        ..Material::default()
    }
}

fn assert_totals_agree(what: &str, ours: &WindowTotals, window: &WindowTotals, rel: f64) {
    for (band, o, w) in [
        ("PHOTOPIC", &ours.photopic, &window.photopic),
        ("SOLAR", &ours.solar, &window.solar),
    ] {
        for (k, side) in ["front", "back"].iter().enumerate() {
            for (q, a, b) in [("T", o[k].t, w[k].t), ("R", o[k].r, w[k].r)] {
                assert!(
                    close(a, b, rel, 1e-6),
                    "{what}: {band} {side} {q}: gonio {a:.5}, WINDOW {b:.5}"
                );
            }
        }
    }
}

/// Both bands of a sample, both sides lit, on the scan engine's pattern.
fn scans_in_both_bands(sample: &dyn AnalyticBsdf, step_deg: f64) -> MeasurementSet {
    let plan = VirtualScan::isotropic6(sample.components(), sample.beam_fwhm_deg())
        .with_step_deg(step_deg);
    let mut set = scan_sample(sample, &plan);
    let solar = scan_sample(sample, &plan.in_band(SpectralBand::Solar));
    set.scans.extend(solar.scans);
    set
}

#[test]
fn window_profile_files_of_every_virtual_sample_validate_load_and_agree_with_gonio() {
    let (Some(wincalc), Some(schema)) = (Wincalc::find(), Schema::find()) else {
        return;
    };
    let samples: Vec<(&str, Box<dyn AnalyticBsdf>, f64)> = vec![
        (
            "fabric",
            Box::new(RollerShadeFabric::with_star(StarSymmetry::Isotropic)),
            5.0,
        ),
        ("glossy", Box::new(RollerShadeFabric::glossy()), 5.0),
        (
            "narrow",
            Box::new(RollerShadeFabric::narrow_star(StarSymmetry::Isotropic)),
            1.5,
        ),
        ("diffuser", Box::new(FrostedDiffuser::default()), 5.0),
        ("film", Box::new(ClearFilm::default()), 5.0),
    ];
    let basis = KlemsBasis::full();
    for (name, sample, step) in &samples {
        let set = scans_in_both_bands(sample.as_ref(), *step);
        let (model, _) = fit(&set, &FitSettings::default()).unwrap();
        let tables = klems_tables(&model, &basis, &KlemsSettings::default(), Profile::Window);
        assert_eq!(tables.len(), 8, "{name}: both bands, four components");
        let (doc, derived) = klems_document(
            &model,
            tables,
            &basis,
            window_material(&sample.name()),
            Profile::Window,
            false,
        )
        .unwrap();
        assert!(derived.is_empty(), "{name}: every component was measured");
        assert!(
            window_problems(&doc).is_empty(),
            "{name}: {:?}",
            window_problems(&doc)
        );
        let path = scratch(&format!("{name}-window.xml"));
        write(&doc, &path);
        schema
            .validate(&path)
            .unwrap_or_else(|e| panic!("{name}: the schema refuses the file: {e}"));
        let window = wincalc
            .totals(&path)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let ours = window_totals_of(&doc);
        assert_totals_agree(name, &ours, &window, 0.005);
        eprintln!("{name}: gonio {ours:?}\n{name}: WINDOW {window:?}");
        // Radiance reads the same file: its Visible blocks (it skips Solar), lit from its front,
        // which is WINDOW's back.
        if let Some(radiance) = Radiance::find() {
            let r = radiance.totals(&path, &[(0.0, 0.0, false), (0.0, 0.0, true)]);
            let back = ours.photopic[1];
            assert!(
                close(r[0], back.t, 0.005, 1e-6) && close(r[1], back.r, 0.005, 1e-6),
                "{name}: Radiance T {} R {} against gonio's {back:?}",
                r[0],
                r[1]
            );
        }
    }
}

#[test]
fn one_measured_side_makes_a_window_file_by_reciprocity_and_a_stated_symmetry() {
    let (Some(wincalc), Some(schema)) = (Wincalc::find(), Schema::find()) else {
        return;
    };
    // The front side only (lit from Radiance's front: tf and rf), in both bands.
    let fabric = RollerShadeFabric::with_star(StarSymmetry::Isotropic);
    let plan = VirtualScan::isotropic6(
        vec![Component::InteriorToExterior, Component::InteriorReflection],
        fabric.beam_fwhm_deg,
    );
    let mut set = scan_sample(&fabric, &plan);
    set.scans
        .extend(scan_sample(&fabric, &plan.in_band(SpectralBand::Solar)).scans);
    let (model, _) = fit(&set, &FitSettings::default()).unwrap();
    let basis = KlemsBasis::full();
    let tables = || klems_tables(&model, &basis, &KlemsSettings::default(), Profile::Window);
    let refused = klems_document(
        &model,
        tables(),
        &basis,
        window_material("front only"),
        Profile::Window,
        false,
    )
    .unwrap_err();
    assert!(
        refused.to_string().contains("same_both_sides"),
        "without the statement the back reflection is not made up: {refused}"
    );
    let (doc, derived) = klems_document(
        &model,
        tables(),
        &basis,
        window_material("front only"),
        Profile::Window,
        true,
    )
    .unwrap();
    let how: Vec<_> = derived
        .iter()
        .map(|d| (d.band, d.component, d.how))
        .collect();
    assert_eq!(
        how,
        [
            (
                SpectralBand::Visible,
                Component::ExteriorToInterior,
                Derivation::Reciprocity
            ),
            (
                SpectralBand::Visible,
                Component::ExteriorReflection,
                Derivation::SameBothSides
            ),
            (
                SpectralBand::Solar,
                Component::ExteriorToInterior,
                Derivation::Reciprocity
            ),
            (
                SpectralBand::Solar,
                Component::ExteriorReflection,
                Derivation::SameBothSides
            ),
        ]
    );
    assert!(
        doc.comments.iter().any(|c| c.contains("by reciprocity")),
        "the file says what was derived: {:?}",
        doc.comments
    );
    let path = scratch("front-only-window.xml");
    write(&doc, &path);
    schema.validate(&path).unwrap();
    let window = wincalc.totals(&path).unwrap();
    assert_totals_agree("front only", &window_totals_of(&doc), &window, 0.005);
}

#[test]
fn the_measured_window_file_validates_and_rewrites_byte_stable_with_the_same_numbers() {
    let (Some(wincalc), Some(schema)) = (Wincalc::find(), Schema::find()) else {
        return;
    };
    let original = window_reference_file(&scratch(""));
    schema.validate(&original).unwrap();
    let before = wincalc.totals(&original).unwrap();
    assert!(close(before.photopic[0].t, 0.0959, 0.0, 5e-5), "{before:?}");
    assert!(close(before.solar[0].t, 0.1179, 0.0, 5e-5), "{before:?}");

    let doc = read_bsdf_xml(&std::fs::read_to_string(&original).unwrap()).unwrap();
    assert!(
        window_problems(&doc).is_empty(),
        "the measured file is WINDOW-complete by gonio's check too: {:?}",
        window_problems(&doc)
    );
    let once = scratch("2011-SA1-rewritten.xml");
    write(&doc, &once);
    let again = read_bsdf_xml(&std::fs::read_to_string(&once).unwrap()).unwrap();
    assert_eq!(again, doc);
    let mut twice = Vec::new();
    write_bsdf_xml(&again, &mut twice).unwrap();
    assert_eq!(
        twice,
        std::fs::read(&once).unwrap(),
        "a rewrite of the rewrite is the same bytes"
    );
    schema.validate(&once).unwrap();
    let after = wincalc.totals(&once).unwrap();
    assert_totals_agree("2011-SA1 rewritten", &after, &before, 1e-9);
    // gonio's own totals of the file are WINDOW's.
    assert_totals_agree("2011-SA1", &window_totals_of(&doc), &before, 0.005);
}

/// The colorimetric fabric's scans (tf and rf, a warm beige yarn, neutral openings), and the
/// same scans with X and Z dropped.
fn colour_and_y_only() -> (MeasurementSet, MeasurementSet, RollerShadeFabric) {
    let fabric = RollerShadeFabric::with_star(StarSymmetry::Isotropic);
    let plan = VirtualScan::isotropic6(
        vec![Component::InteriorToExterior, Component::InteriorReflection],
        fabric.beam_fwhm_deg,
    )
    .colorimetric();
    let colour = scan_sample(&fabric, &plan);
    let mut y_only = colour.clone();
    for s in &mut y_only.scans {
        s.colorimetry = gonio_core::measure::Colorimetry::CieY;
        for p in &mut s.points {
            p.xz_per_sr = None;
        }
    }
    (colour, y_only, fabric)
}

#[test]
fn colour_is_fitted_over_y_s_geometry_and_radiance_reads_it_with_the_y_only_totals() {
    let Some(radiance) = Radiance::find() else {
        return;
    };
    let (colour, y_only, fabric) = colour_and_y_only();
    let (cm, _) = fit(&colour, &FitSettings::default()).unwrap();
    let (ym, _) = fit(&y_only, &FitSettings::default()).unwrap();
    assert_eq!(
        cm.bands(),
        [
            SpectralBand::Visible,
            SpectralBand::CieX,
            SpectralBand::CieZ
        ]
    );
    assert_eq!(ym.bands(), [SpectralBand::Visible]);
    for c in [Component::InteriorToExterior, Component::InteriorReflection] {
        let (y, x, z) = (
            cm.interpolant(c).unwrap(),
            cm.interpolant_in(SpectralBand::CieX, c).unwrap(),
            cm.interpolant_in(SpectralBand::CieZ, c).unwrap(),
        );
        assert_eq!(
            y.scans,
            ym.interpolant(c).unwrap().scans,
            "Y is fitted as without colour"
        );
        assert_eq!((x.symmetry, z.symmetry), (y.symmetry, y.symmetry));
        for (sy, sx) in y.scans.iter().zip(&x.scans) {
            // The same peak, in width; its flux in X / Y of the openings' neutral white.
            if let (Some(py), Some(px)) = (sy.peak, sx.peak) {
                assert_eq!(py.sigma_rad, px.sigma_rad);
                let r = px.fraction / py.fraction;
                assert!(
                    (r / gonio_sim::virtual_sample::D65_X_OVER_Y - 1.0).abs() < 0.03,
                    "{r}"
                );
            }
        }
    }
    let basis = KlemsBasis::full();
    let write_klems = |m: &gonio_core::fit::Model, name: &str| {
        let tables = klems_tables(m, &basis, &KlemsSettings::default(), Profile::Radiance);
        let (doc, _) = klems_document(
            m,
            tables,
            &basis,
            window_material(name),
            Profile::Radiance,
            false,
        )
        .unwrap();
        let path = scratch(&format!("{name}.xml"));
        write(&doc, &path);
        (doc, path)
    };
    let (cdoc, cpath) = write_klems(&cm, "colour-klems");
    let (_, ypath) = write_klems(&ym, "y-only-klems");
    let names: Vec<&str> = cdoc
        .data
        .spectra()
        .iter()
        .map(|w| w.band.name.as_str())
        .collect();
    assert_eq!(names, ["Visible", "CIE-X", "CIE-Z"]);
    let tree = |m: &gonio_core::fit::Model, name: &str| {
        let settings = gonio_core::ttree::TreeSettings {
            log2_res: 5,
            ..Default::default()
        };
        let (doc, _) = gonio_core::ttree::tree_document(m, &[], &settings, window_material(name));
        let path = scratch(&format!("{name}.xml"));
        write(&doc, &path);
        path
    };
    let (ctree, ytree) = (tree(&cm, "colour-tree"), tree(&ym, "y-only-tree"));
    let queries: Vec<(f64, f64, bool)> = [0.0, 20.0, 40.0, 60.0, 75.0]
        .iter()
        .flat_map(|t| [(*t, 0.0, false), (*t, 0.0, true)])
        .collect();
    for (with, without) in [(&cpath, &ypath), (&ctree, &ytree)] {
        let cb = radiance.checkbsdf(with);
        assert_eq!(cb["status"], 0, "{cb}");
        let a = radiance.totals(with, &queries);
        let b = radiance.totals(without, &queries);
        for ((q, x), y) in queries.iter().zip(&a).zip(&b) {
            assert!(
                close(*x, *y, 0.001, 1e-7),
                "{}: Y total at {q:?}: {x} with colour, {y} without",
                with.display()
            );
        }
    }
    // Radiance reads the colour: the diffuse reflection's X / Y and Z / Y are the yarn's.
    let cb = radiance.checkbsdf(&cpath);
    let xyz = &cb["components"]["Interior Refl"]["lambertian_xyz_pct"];
    let (x, y, z) = (
        xyz[0].as_f64().unwrap(),
        xyz[1].as_f64().unwrap(),
        xyz[2].as_f64().unwrap(),
    );
    assert!(
        (x / y / fabric.yarn_x_over_y - 1.0).abs() < 0.02
            && (z / y / fabric.yarn_z_over_y - 1.0).abs() < 0.02,
        "Radiance's Lambertian XYZ {x} {y} {z} %"
    );
    // And colour never goes into a WINDOW file: its engine refuses other bands.
    let mut with_solar = colour.clone();
    let solar_plan = VirtualScan::isotropic6(
        vec![Component::InteriorToExterior, Component::InteriorReflection],
        fabric.beam_fwhm_deg,
    )
    .in_band(SpectralBand::Solar);
    with_solar
        .scans
        .extend(scan_sample(&fabric, &solar_plan).scans);
    let (sm, _) = fit(&with_solar, &FitSettings::default()).unwrap();
    let tables = klems_tables(&sm, &basis, &KlemsSettings::default(), Profile::Window);
    assert!(tables.iter().all(|t| !t.band.is_colour_channel()));
    let (wdoc, _) = klems_document(
        &sm,
        tables,
        &basis,
        window_material("colour for WINDOW"),
        Profile::Window,
        true,
    )
    .unwrap();
    assert!(
        window_problems(&wdoc).is_empty(),
        "{:?}",
        window_problems(&wdoc)
    );
}
