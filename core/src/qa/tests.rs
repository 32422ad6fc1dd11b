use super::*;
use crate::klems::{KlemsBasis, KlemsMatrix, PatchIndex};
use crate::ttree::{Node, Rank, TensorTree};
use crate::xml::{Band, DataBlock, Material, WavelengthData, read_bsdf_xml};
use std::f64::consts::PI;

fn doc(data: BsdfData) -> BsdfDocument {
    BsdfDocument {
        comments: vec![],
        window_element_type: "System".into(),
        material: Material {
            name: "test".into(),
            ..Material::default()
        },
        geometry: None,
        data,
        extra: vec![],
    }
}

fn klems_doc(blocks: Vec<(Component, KlemsMatrix)>) -> BsdfDocument {
    let basis = blocks[0].1.incident_basis().clone();
    let blocks = blocks
        .into_iter()
        .map(|(component, m)| DataBlock {
            component,
            scattering_type: "BTDF".into(),
            data: ScatteringData::Klems(m),
        })
        .collect();
    doc(BsdfData::Klems {
        bases: vec![basis],
        spectra: vec![WavelengthData {
            layer_number: None,
            band: Band::visible(),
            source_spectrum: None,
            detector_spectrum: None,
            blocks,
            other_blocks: vec![],
        }],
    })
}

fn tree_doc(rank: Rank, blocks: Vec<(Component, TensorTree)>) -> BsdfDocument {
    let blocks = blocks
        .into_iter()
        .map(|(component, t)| DataBlock {
            component,
            scattering_type: "BTDF".into(),
            data: ScatteringData::Tree(t),
        })
        .collect();
    doc(BsdfData::TensorTree {
        rank,
        spectra: vec![WavelengthData {
            layer_number: None,
            band: Band::visible(),
            source_spectrum: None,
            detector_spectrum: None,
            blocks,
            other_blocks: vec![],
        }],
    })
}

fn lambertian(b: &KlemsBasis, rho: f64) -> KlemsMatrix {
    KlemsMatrix::from_fn(b.clone(), b.clone(), |_, _| rho / PI)
}

#[test]
fn a_lambertian_pair_passes_with_exact_totals() {
    for b in [
        KlemsBasis::full(),
        KlemsBasis::half(),
        KlemsBasis::quarter(),
    ] {
        let d = klems_doc(vec![
            (Component::InteriorReflection, lambertian(&b, 0.3)),
            (Component::InteriorToExterior, lambertian(&b, 0.5)),
        ]);
        let r = check_document(&d, &QaSettings::default());
        assert!(r.passed, "{:?}", r.defects);
        for c in &r.components {
            assert_eq!(c.totals.len(), b.len());
            assert!(c.totals.iter().all(|t| {
                (t.value
                    - if c.component.is_transmission() {
                        0.5
                    } else {
                        0.3
                    })
                .abs()
                    < 1e-12
            }));
        }
        let front = r
            .energy
            .iter()
            .find(|e| e.incident_side == Side::Front)
            .unwrap();
        assert!((front.worst.unwrap().value - 0.8).abs() < 1e-12);
        assert_eq!(front.violations, 0);
        let rf = &r.components[0];
        assert_eq!(rf.reciprocity.as_ref().unwrap().max_pct, 0.0);
    }
}

#[test]
fn too_much_energy_fails_and_names_the_direction() {
    let b = KlemsBasis::full();
    // Reflection grows towards grazing so that only the last ring exceeds 1 together with T.
    let r = KlemsMatrix::from_fn(b.clone(), b.clone(), |_, i| {
        if b.ring_of(i).0 == 8 {
            0.7 / PI
        } else {
            0.3 / PI
        }
    });
    let d = klems_doc(vec![
        (Component::ExteriorReflection, r),
        (Component::ExteriorToInterior, lambertian(&b, 0.4)),
    ]);
    let rep = check_document(&d, &QaSettings::default());
    assert!(!rep.passed);
    let e = rep
        .energy
        .iter()
        .find(|e| e.incident_side == Side::Back)
        .unwrap();
    assert_eq!(e.violations, 12);
    assert!((e.max_excess - 0.1).abs() < 1e-12);
    let w = e.worst.unwrap();
    assert!(
        (w.theta_deg - 97.5).abs() < 1e-9,
        "the back side's grazing ring: {}",
        w.theta_deg
    );
    assert!(
        rep.defects[0].contains("T + R exceeds 1 at 12 directions"),
        "{:?}",
        rep.defects
    );
}

#[test]
fn reciprocity_uses_the_same_ring_phi_plus_180_mapping() {
    let b = KlemsBasis::full();
    // f(o, i) = a(o) a(P i) is reciprocal under f(o, i) = f(P i, P o) and far from symmetric.
    let a = |p: PatchIndex| 0.01 + (p.0 as f64 * 0.37).sin().abs();
    let m = KlemsMatrix::from_fn(b.clone(), b.clone(), |o, i| a(o) * a(b.opposite_patch(i)));
    let rep = check_document(
        &klems_doc(vec![(Component::InteriorReflection, m.clone())]),
        &QaSettings::default(),
    );
    let rec = rep.components[0].reciprocity.as_ref().unwrap();
    assert!(rec.max_pct < 1e-9, "{rec:?}");
    // The plain transpose would call the same matrix badly non-reciprocal.
    let mut worst = 0.0f64;
    for o in 0..b.len() {
        for i in 0..b.len() {
            let (f, g) = (
                m.get(PatchIndex(o), PatchIndex(i)),
                m.get(PatchIndex(i), PatchIndex(o)),
            );
            worst = worst.max((f - g).abs() / f.max(g));
        }
    }
    assert!(worst > 0.5);
}

#[test]
fn missing_transmission_is_taken_by_reciprocity_for_energy() {
    let b = KlemsBasis::full();
    let d = klems_doc(vec![
        (Component::InteriorReflection, lambertian(&b, 0.3)),
        (Component::ExteriorToInterior, lambertian(&b, 0.5)),
    ]);
    let rep = check_document(&d, &QaSettings::default());
    let front = rep
        .energy
        .iter()
        .find(|e| e.incident_side == Side::Front)
        .unwrap();
    assert!(front.transmission_by_reciprocity);
    assert!((front.worst.unwrap().value - 0.8).abs() < 1e-12);
}

#[test]
fn negative_and_non_finite_values_are_counted_as_defects() {
    let b = KlemsBasis::quarter();
    let m = KlemsMatrix::from_fn(b.clone(), b.clone(), |o, i| match (o.0, i.0) {
        (0, 0) => -0.01,
        (1, 0) => f64::NAN,
        (2, 0) => f64::INFINITY,
        _ => 0.1,
    });
    let rep = check_document(
        &klems_doc(vec![(Component::InteriorReflection, m)]),
        &QaSettings::default(),
    );
    let c = &rep.components[0];
    assert_eq!((c.negative_values, c.non_finite_values), (1, 2));
    assert_eq!(rep.defects.len(), 2, "{:?}", rep.defects);
    assert!(!rep.passed);
}

#[test]
fn a_constant_tree_has_its_reflectance_as_total_at_every_cell() {
    for rank in [Rank::Three, Rank::Four] {
        let t = TensorTree::new(
            rank,
            Node::Branch(vec![
                Node::Leaf {
                    log2_res: 1,
                    values: vec![(0.2 / PI) as f32; 1 << rank.dims()].into()
                };
                rank.children()
            ]),
        )
        .unwrap();
        let rep = check_document(
            &tree_doc(rank, vec![(Component::ExteriorReflection, t)]),
            &QaSettings::default(),
        );
        assert!(rep.passed, "{:?}", rep.defects);
        let c = &rep.components[0];
        assert_eq!(c.totals.len(), if rank == Rank::Four { 16 } else { 2 });
        // The values are single precision.
        assert!(c.totals.iter().all(|t| (t.value - 0.2).abs() < 1e-7));
        assert!(c.reciprocity.as_ref().unwrap().max_pct < 1e-9);
        assert!((c.resolution_deg - (2.0 * (PI / 16.0 / PI).sqrt()).to_degrees()).abs() < 1e-9);
    }
}

#[test]
fn the_measured_fabric_peaks_in_the_grazing_ring() {
    let d = read_bsdf_xml(include_str!(
        "../../../tests/fixtures/xml/klems_aniso_high.xml"
    ))
    .unwrap();
    let rep = check_document(&d, &QaSettings::default());
    // SOURCES.md: max T + R over incidences 0.663, at grazing patch 137.
    let worst = rep
        .energy
        .iter()
        .map(|e| e.worst.unwrap())
        .max_by(|a, b| a.value.total_cmp(&b.value))
        .unwrap();
    assert!((worst.value - 0.663).abs() < 5e-4, "{worst:?}");
    assert_eq!(worst.patch, Some(137));
    // checkBSDF prints 41.6 % and 66.0 % as the largest reflection totals.
    let rf = rep
        .components
        .iter()
        .find(|c| c.component == Component::InteriorReflection)
        .unwrap();
    assert!((rf.max_total.unwrap().value - 0.416).abs() < 5e-4);
    assert!((rf.resolution_deg - 8.56).abs() < 0.01);
    assert!(rep.passed, "{:?}", rep.defects);
}

#[test]
fn the_radiance_test_tree_is_far_from_physical() {
    let d = read_bsdf_xml(include_str!("../../../tests/fixtures/xml/testBSDF.xml")).unwrap();
    let rep = check_document(&d, &QaSettings::default());
    let c = &rep.components[0];
    // checkBSDF: Max. Tot. Dir 8751.1 %, Min. Angle 14.32 deg.
    assert!(
        (c.max_total.unwrap().value - 87.511).abs() < 5e-4,
        "{:?}",
        c.max_total
    );
    assert!((c.resolution_deg - 14.32).abs() < 0.01);
    assert!(!rep.passed);
}

#[test]
fn incomplete_blocks_are_defects() {
    let d = read_bsdf_xml(include_str!(
        "../../../tests/fixtures/xml/2011-SA1-Small-TabSeparated.XML"
    ))
    .unwrap();
    let rep = check_document(&d, &QaSettings::default());
    assert!(!rep.passed);
    assert_eq!(rep.defects.len(), 2);
    assert!(rep.defects[0].contains("4 values"), "{:?}", rep.defects);
}
