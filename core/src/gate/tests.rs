//! The gate on files made from a fitted synthetic fabric: a good one passes, and each defect a
//! reviewer must not sign is caught by its check.

use super::*;
use crate::fit::{FitSettings, fit};
use crate::klems::{KlemsBasis, KlemsSettings, generate_klems};
use crate::measure::{Colorimetry, IncidentScan, Repairs, ScanPoint};
use crate::ttree::{TreeSettings, tree_document};
use crate::xml::{BsdfData, DataBlock, Length, LengthUnit, WavelengthData};
use std::f64::consts::PI;

const SIGMA_DEG: f64 = 0.8;

/// Lambertian 0.08, plus a through peak of 0.05 cos^2 theta_in, a beam wide.
fn fabric(inc: &Direction, out: &Direction) -> f64 {
    let s = inc.through();
    let a = s.angle_to_deg(out).to_radians();
    let sigma = SIGMA_DEG.to_radians();
    let dd = 0.05 * inc.abs_cos_theta().powi(2);
    0.08 / PI
        + dd / (2.0 * PI * sigma * sigma * s.abs_cos_theta()) * (-0.5 * (a / sigma).powi(2)).exp()
}

/// Transmission scans at 0..60 degrees: 5 degree rings, and a 0.25 degree square about the
/// through direction.
fn scans() -> MeasurementSet {
    let mut out = Vec::new();
    for theta in [0.0, 20.0, 40.0, 60.0] {
        let inc = Direction::from_angles_deg(theta, 0.0).unwrap();
        let mut points = Vec::new();
        let mut push = |d: Direction| {
            points.push(ScanPoint {
                theta_out_deg: d.theta_deg(),
                phi_out_deg: d.phi_deg(),
                bsdf_per_sr: fabric(&inc, &d),
                xz_per_sr: None,
            })
        };
        for k in 0..18 {
            let t = 90.0 + 2.5 + 5.0 * k as f64;
            let n = ((360.0 * (180.0 - t).to_radians().sin() / 5.0).round() as usize).max(4);
            for j in 0..n {
                push(Direction::from_angles_deg(t, (j as f64 + 0.5) * 360.0 / n as f64).unwrap());
            }
        }
        let s = inc.through();
        let (e1, e2) = {
            let v = s.vector();
            let e1 = v
                .cross(&nalgebra::Vector3::z())
                .try_normalize(1e-12)
                .unwrap_or_else(nalgebra::Vector3::x);
            (e1, v.cross(&e1))
        };
        for a in -12..=12 {
            for b in -12..=12 {
                let (x, y) = (
                    a as f64 * 0.25f64.to_radians(),
                    b as f64 * 0.25f64.to_radians(),
                );
                if let Some(d) = Direction::from_vector(s.vector() + x * e1 + y * e2) {
                    push(d);
                }
            }
        }
        out.push(IncidentScan {
            component: Component::InteriorToExterior,
            theta_in_deg: theta,
            phi_in_deg: 0.0,
            band: Default::default(),
            colorimetry: Colorimetry::CieY,
            points,
            metadata: vec![],
            repairs: Repairs::default(),
            partial: false,
        });
    }
    MeasurementSet {
        sample_name: Some("gate fabric".into()),
        scans: out,
    }
}

fn material() -> Material {
    Material {
        name: "Screen 5 %".into(),
        manufacturer: Some("Example Fabrics".into()),
        product_name: Some("SC-5".into()),
        device_type: Some("Woven shade".into()),
        thickness: Some(Length {
            value: 0.6,
            unit: LengthUnit::Millimeter,
        }),
        ..Material::default()
    }
}

fn klems_doc(model: &Model) -> BsdfDocument {
    let basis = KlemsBasis::full();
    let it = &model.interpolants[0];
    let (m, _) = generate_klems(it, &basis, &KlemsSettings::default());
    BsdfDocument {
        comments: vec![],
        window_element_type: "System".into(),
        material: material(),
        geometry: None,
        data: BsdfData::Klems {
            bases: vec![basis],
            spectra: vec![WavelengthData::visible(vec![DataBlock::klems(
                it.component,
                m,
            )])],
        },
        extra: vec![],
    }
}

/// Replaces the document's one Klems table by what `f` makes of it.
fn edit(doc: &mut BsdfDocument, f: impl Fn(&KlemsMatrix) -> KlemsMatrix) {
    if let BsdfData::Klems { spectra, .. } = &mut doc.data
        && let ScatteringData::Klems(m) = &mut spectra[0].blocks[0].data
    {
        *m = f(m);
    }
}

fn fitted() -> (MeasurementSet, Model) {
    let set = scans();
    let (model, _) = fit(&set, &FitSettings::default()).unwrap();
    (set, model)
}

#[test]
fn the_readings_of_a_set_are_the_ones_its_fit_keeps() {
    let (set, model) = fitted();
    let from_set = Reading::of_set(&set, &FitSettings::default());
    let from_model = Reading::of_model(&model);
    assert_eq!(from_set.len(), 4);
    for (a, b) in from_set.iter().zip(&from_model) {
        assert!(a.incident.angle_to_deg(&b.incident) < 1e-9);
        assert!((a.total - b.total).abs() < 1e-9, "{a:?} {b:?}");
        let (fa, fb) = (a.peak_fraction.unwrap(), b.peak_fraction.unwrap());
        assert!((fa - fb).abs() < 1e-9, "{fa} {fb}");
        // The readings' own total: Lambertian 0.08 plus the direct part.
        let want = 0.08 + 0.05 * a.incident.abs_cos_theta().powi(2);
        assert!(
            (a.total - want).abs() < 0.01 * want,
            "{} vs {want}",
            a.total
        );
    }
}

#[test]
fn a_good_klems_file_passes_every_check() {
    let (set, model) = fitted();
    let doc = klems_doc(&model);
    let r = check(
        &doc,
        &Reading::of_set(&set, &FitSettings::default()),
        &model.faults,
        &model,
        &GateSettings::default(),
    );
    let names: Vec<&str> = r.gate.checks.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        names,
        ["measurement", "energy", "qa", "totals", "peak", "metadata"]
    );
    assert!(r.gate.passed, "{:#?}", r.gate);
    assert_eq!(r.totals.len(), 4);

    // The same file from readings that broke a bound is not certified, whatever the file.
    let fault = crate::fit::ingest::MeasurementFault::TotalAboveOne {
        theta_in_deg: 0.0,
        phi_in_deg: 0.0,
        readings_total: 1.3,
        model_total: 1.29,
    };
    let r = check(
        &doc,
        &Reading::of_set(&set, &FitSettings::default()),
        std::slice::from_ref(&fault),
        &model,
        &GateSettings::default(),
    );
    assert!(!r.gate.passed);
    let m = &r.gate.checks[0];
    assert!(
        !m.passed && m.detail.contains("integrates to 1.3") && m.detail.contains("calibration"),
        "{m:?}"
    );
    assert!(r.gate.checks[1..].iter().all(|c| c.passed));
}

#[test]
fn a_moved_peak_a_wrong_total_excess_energy_and_placeholders_are_caught() {
    let (set, model) = fitted();
    let readings = Reading::of_set(&set, &FitSettings::default());
    let settings = GateSettings::default();
    let mut doc = klems_doc(&model);
    // The peak's patch at normal incidence swapped with another exit patch.
    edit(&mut doc, |m| {
        let basis = m.incident_basis().clone();
        let inc = basis.incident_patch(&Direction::FRONT_NORMAL);
        let peak = basis.exit_patch(&Direction::BACK_NORMAL);
        let other = PatchIndex(100);
        KlemsMatrix::from_fn(basis.clone(), m.exit_basis().clone(), |o, i| {
            let o = if i != inc {
                o
            } else if o == peak {
                other
            } else if o == other {
                peak
            } else {
                o
            };
            m.get(o, i)
        })
    });
    let p = peaks(&doc, &readings, &model, &settings);
    assert!(!p.passed && p.detail.contains("exit patch"), "{p:?}");

    let mut doc = klems_doc(&model);
    edit(&mut doc, |m| {
        KlemsMatrix::from_fn(
            m.incident_basis().clone(),
            m.exit_basis().clone(),
            |o, i| 20.0 * m.get(o, i),
        )
    });
    let (t, _) = totals(&doc, &readings, &settings);
    assert!(!t.passed, "{t:?}");
    let qa = crate::qa::check_document(&doc, &crate::qa::QaSettings::default());
    assert!(!energy(&qa).passed, "twenty times the flux exceeds 1");

    let mut m = material();
    m.manufacturer = Some("Manufacturer".into());
    m.thickness = None;
    let c = metadata(&m);
    assert!(!c.passed && c.detail.contains("manufacturer") && c.detail.contains("thickness"));
    assert!(placeholder(Some(" Unknown ")) && placeholder(None));
    assert!(!placeholder(Some("Example Fabrics")));
}

#[test]
fn a_tree_keeps_its_through_peak_for_radiance() {
    let (set, model) = fitted();
    let settings = TreeSettings {
        log2_res: 5,
        ..TreeSettings::default()
    };
    let (doc, _) = tree_document(&model, &[], &settings, material());
    let r = check(
        &doc,
        &Reading::of_set(&set, &FitSettings::default()),
        &model.faults,
        &model,
        &GateSettings {
            tree_log2_res: 5,
            ..GateSettings::default()
        },
    );
    let peak = r.gate.checks.iter().find(|c| c.name == "peak").unwrap();
    assert!(peak.passed && peak.detail.contains("aBSDF"), "{peak:?}");
    let totals = r.gate.checks.iter().find(|c| c.name == "totals").unwrap();
    assert!(totals.passed, "{totals:?}");
}
