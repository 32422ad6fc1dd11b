//! gonio against Radiance's own BSDF library, checkBSDF and renderer: hemispherical totals of
//! every fixture, of files gonio writes, and of tensor trees and half/quarter Klems files made
//! here; the through component Radiance's aBSDF material extracts from gonio's trees.

use gonio_core::component::Component;
use gonio_core::klems::{KlemsBasis, KlemsMatrix};
use gonio_core::qa::{QaReport, QaSettings, check_document};
use gonio_core::ttree::{Node, Rank, TensorTree};
use gonio_core::xml::{
    BsdfData, BsdfDocument, DataBlock, Material, WavelengthData, read_bsdf_xml, write_bsdf_xml,
};
use gonio_tests::{Radiance, close, xml_fixtures};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gonio-interop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn write(doc: &BsdfDocument, path: &Path) {
    let mut f = std::fs::File::create(path).unwrap();
    write_bsdf_xml(doc, &mut f).unwrap();
}

/// Compares every Visible per-direction total of the report with Radiance's SDdirectHemi on
/// `file`; returns how many directions were compared.
fn totals_agree(radiance: &Radiance, file: &Path, rep: &QaReport) -> usize {
    let mut queries = Vec::new();
    let mut ours = Vec::new();
    for c in rep.components.iter().filter(|c| c.band == "Visible") {
        for t in &c.totals {
            queries.push((t.theta_deg, t.phi_deg, !c.component.is_transmission()));
            ours.push((c.component, *t));
        }
    }
    let theirs = radiance.totals(file, &queries);
    assert_eq!(theirs.len(), ours.len());
    for ((component, t), r) in ours.iter().zip(&theirs) {
        assert!(
            close(t.value, *r, 0.005, 1e-7),
            "{}: {component} at theta {:.2} phi {:.2}: gonio {} Radiance {}",
            file.display(),
            t.theta_deg,
            t.phi_deg,
            t.value,
            r
        );
    }
    ours.len()
}

/// gonio's largest total per component against checkBSDF's "Max. Tot. Dir" (printed to 0.1 %).
fn max_totals_agree(radiance: &Radiance, file: &Path, rep: &QaReport) {
    let cb = radiance.checkbsdf(file);
    assert_eq!(
        cb["status"],
        0,
        "checkBSDF refused {}: {}",
        file.display(),
        cb["stderr"]
    );
    for c in rep.components.iter().filter(|c| c.band == "Visible") {
        let theirs = cb["components"][c.component.checkbsdf_label()]["max_total_pct"]
            .as_f64()
            .expect("checkBSDF row");
        let ours = 100.0 * c.max_total.unwrap().value;
        assert!(
            close(ours, theirs, 0.005, 0.05),
            "{}: {}: gonio {ours:.3} % checkBSDF {theirs} %",
            file.display(),
            c.component
        );
    }
}

#[test]
fn every_fixture_agrees_with_radiance_on_its_totals() {
    let Some(radiance) = Radiance::find() else {
        return;
    };
    let mut compared = 0;
    for file in xml_fixtures() {
        let doc = read_bsdf_xml(&std::fs::read_to_string(&file).unwrap())
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let rep = check_document(&doc, &QaSettings::default());
        let cb = radiance.checkbsdf(&file);
        if cb["status"] != 0 {
            // Radiance refuses LBNL's truncated parser test files; gonio reads them and fails them.
            assert!(
                !rep.passed && rep.defects.iter().any(|d| d.contains("unusable")),
                "{}",
                file.display()
            );
            continue;
        }
        max_totals_agree(&radiance, &file, &rep);
        compared += totals_agree(&radiance, &file, &rep);
    }
    assert!(compared > 600, "only {compared} directions compared");
}

#[test]
fn files_gonio_writes_load_in_radiance_with_the_same_totals() {
    let Some(radiance) = Radiance::find() else {
        return;
    };
    for file in xml_fixtures() {
        let doc = read_bsdf_xml(&std::fs::read_to_string(&file).unwrap()).unwrap();
        let rep = check_document(&doc, &QaSettings::default());
        if rep.components.is_empty() {
            continue;
        }
        let out = scratch(&format!(
            "rewritten-{}",
            file.file_name().unwrap().to_string_lossy()
        ));
        write(&doc, &out);
        max_totals_agree(&radiance, &out, &rep);
        totals_agree(&radiance, &out, &rep);
    }
}

fn document(data: BsdfData) -> BsdfDocument {
    BsdfDocument {
        comments: vec!["made by the gonio interoperability test".into()],
        window_element_type: "System".into(),
        material: Material {
            name: "synthetic".into(),
            manufacturer: Some("gonio".into()),
            device_type: Some("Other".into()),
            ..Material::default()
        },
        geometry: None,
        data,
        extra: vec![],
    }
}

/// An anisotropic BSDF on tree coordinates: a Lambertian floor, a peak on the diagonal
/// (through or mirror direction) and an azimuthal modulation of the incident square.
fn analytic(pos: &[f64; 4], rho: f64, peak: f64) -> f64 {
    let d2 = (pos[2] - pos[0]).powi(2) + (pos[3] - pos[1]).powi(2);
    rho / PI * (1.0 + 0.5 * (2.0 * PI * pos[0]).cos() * (PI * pos[1]).sin())
        + peak * (-d2 / 0.004).exp()
}

/// A rank-4 tree of 8 cells per dimension: a root branch of 16 leaves of 4^4 values each.
fn rank4_tree(rho: f64, peak: f64) -> TensorTree {
    let children = (0..16)
        .map(|child| {
            let mut values = Vec::with_capacity(256);
            for idx in 0..256usize {
                let mut pos = [0.0; 4];
                for (d, p) in pos.iter_mut().enumerate() {
                    let upper = (child >> d) & 1;
                    let k = (idx >> (2 * (3 - d))) & 3; // C order: dimension 0 slowest
                    *p = 0.5 * upper as f64 + (k as f64 + 0.5) / 8.0;
                }
                values.push(analytic(&pos, rho, peak) as f32);
            }
            Node::Leaf {
                log2_res: 2,
                values: values.into(),
            }
        })
        .collect();
    TensorTree::new(Rank::Four, Node::Branch(children)).unwrap()
}

#[test]
fn an_anisotropic_tensor_tree_written_by_gonio_has_radiances_totals() {
    let Some(radiance) = Radiance::find() else {
        return;
    };
    let blocks = vec![
        DataBlock::tree(Component::ExteriorToInterior, rank4_tree(0.2, 3.0)),
        DataBlock::tree(Component::InteriorToExterior, rank4_tree(0.15, 2.0)),
        DataBlock::tree(Component::InteriorReflection, rank4_tree(0.3, 1.0)),
        DataBlock::tree(Component::ExteriorReflection, rank4_tree(0.4, 0.5)),
    ];
    let doc = document(BsdfData::TensorTree {
        rank: Rank::Four,
        spectra: vec![WavelengthData::visible(blocks)],
    });
    let file = scratch("anisotropic.xml");
    write(&doc, &file);
    let rep = check_document(
        &read_bsdf_xml(&std::fs::read_to_string(&file).unwrap()).unwrap(),
        &QaSettings::default(),
    );
    assert_eq!(radiance.checkbsdf(&file)["type"], "Anisotropic_Tensor_Tree");
    max_totals_agree(&radiance, &file, &rep);
    assert_eq!(totals_agree(&radiance, &file, &rep), 4 * 64);
}

#[test]
fn half_and_quarter_klems_files_written_by_gonio_have_radiances_totals() {
    let Some(radiance) = Radiance::find() else {
        return;
    };
    for basis in [
        KlemsBasis::half(),
        KlemsBasis::quarter(),
        KlemsBasis::full(),
    ] {
        let b = basis.clone();
        // A Lambertian part, a through peak on the diagonal and an azimuth-dependent lobe.
        let t = KlemsMatrix::from_fn(b.clone(), b.clone(), |o, i| {
            let (ri, ji) = b.ring_of(i);
            let diag = if o == i {
                0.3 / b.lambda_sr(o) * (1.0 - ri as f64 / 10.0)
            } else {
                0.0
            };
            0.1 / PI * (1.0 + 0.3 * (ji as f64).cos()) + diag
        });
        let r = KlemsMatrix::from_fn(b.clone(), b.clone(), |o, i| {
            0.25 / PI + 0.05 * ((o.0 + 2 * i.0) % 7) as f64 / 7.0
        });
        let blocks = vec![
            DataBlock::klems(Component::ExteriorToInterior, t.clone()),
            DataBlock::klems(Component::InteriorToExterior, t),
            DataBlock::klems(Component::ExteriorReflection, r),
        ];
        let doc = document(BsdfData::Klems {
            bases: vec![basis.clone()],
            spectra: vec![WavelengthData::visible(blocks)],
        });
        let file = scratch(&format!("{}.xml", basis.name().replace(['/', ' '], "_")));
        write(&doc, &file);
        let rep = check_document(&doc, &QaSettings::default());
        let cb = radiance.checkbsdf(&file);
        // Known divergence: checkBSDF labels the 77-patch half basis "Unknown_Matrix" (its type
        // test still expects the pre-2022 73-patch count) though its loader reads the file with
        // the 77-patch table, as the matching totals below show.
        let label = basis.name().replace("LBNL/Klems ", "Klems_");
        let known = if basis.kind() == gonio_core::klems::KlemsKind::Half {
            "Unknown_Matrix"
        } else {
            label.as_str()
        };
        assert!(
            cb["type"] == label.as_str() || cb["type"] == known,
            "{}: {}",
            basis.name(),
            cb["type"]
        );
        max_totals_agree(&radiance, &file, &rep);
        assert_eq!(totals_agree(&radiance, &file, &rep), 3 * basis.len());
    }
}

/// A virtual fabric scanned by the scan engine's pattern and fitted by gonio: six incidences in
/// one plane for the isotropic star, 21 over a quadrant otherwise.
fn fitted_fabric(star: gonio_sim::virtual_sample::StarSymmetry) -> gonio_core::fit::Model {
    use gonio_core::fit::{FitSettings, fit};
    use gonio_sim::virtual_sample::RollerShadeFabric;
    use gonio_sim::virtual_sample::plan::{VirtualScan, scan_sample};
    let comps = vec![Component::InteriorToExterior, Component::InteriorReflection];
    let fabric = RollerShadeFabric::with_star(star);
    let plan = match star {
        gonio_sim::virtual_sample::StarSymmetry::Isotropic => {
            VirtualScan::isotropic6(comps, fabric.beam_fwhm_deg)
        }
        _ => VirtualScan::quadrilateral21(comps, fabric.beam_fwhm_deg),
    };
    fit(&scan_sample(&fabric, &plan), &FitSettings::default())
        .unwrap()
        .0
}

/// gonio's tensor-tree document of a model at resolution k.
fn tree_of(model: &gonio_core::fit::Model, k: u8) -> BsdfDocument {
    use gonio_core::ttree::{TreeSettings, tree_document};
    let settings = TreeSettings {
        log2_res: k,
        ..TreeSettings::default()
    };
    let material = Material {
        name: "virtual fabric".into(),
        ..Material::default()
    };
    tree_document(model, &[], &settings, material).0
}

/// A virtual fabric scanned, fitted and built into a tensor tree by gonio.
fn generated_tree(star: gonio_sim::virtual_sample::StarSymmetry, k: u8) -> BsdfDocument {
    tree_of(&fitted_fabric(star), k)
}

#[test]
fn generated_tensor_trees_load_in_radiance_with_gonio_s_totals() {
    let Some(radiance) = Radiance::find() else {
        return;
    };
    use gonio_sim::virtual_sample::StarSymmetry;
    for (star, k, rank) in [
        (StarSymmetry::Isotropic, 6, Rank::Three),
        (StarSymmetry::Quadrilateral, 5, Rank::Four),
    ] {
        let doc = generated_tree(star, k);
        assert!(matches!(&doc.data, BsdfData::TensorTree { rank: r, .. } if *r == rank));
        let path = scratch(&format!("generated-k{k}-{rank:?}.xml"));
        write(&doc, &path);
        let rep = check_document(&doc, &QaSettings::default());
        assert!(rep.passed, "{:?}", rep.defects);
        let n = totals_agree(&radiance, &path, &rep);
        // 1/32 wide incident cells: 16 per component for rank 3, 1024 for rank 4.
        let want = if rank == Rank::Three { 20 } else { 1000 };
        assert!(n >= want, "{n} directions compared");
        max_totals_agree(&radiance, &path, &rep);
    }
}

#[test]
fn radiance_s_renderer_passes_through_what_gonio_s_trees_hold() {
    // Radiance's aBSDF extracts a through component from a tree whose peak stands in cells of
    // the finest size; rtrace (-ab 0, a glow behind the sample) returns exactly that component.
    // Judged against it: gonio's emulation of the extraction (core::peak, which `gonio peaks`
    // and the certification gate use) and the model's direct-direct fraction at the incidence.
    let Some(radiance) = Radiance::find() else {
        return;
    };
    use gonio_core::geom::{Direction, Side};
    use gonio_core::peak::{analyse_through, transmission_for};
    use gonio_sim::virtual_sample::StarSymmetry;
    let thetas = [0.0, 15.0, 30.0, 45.0, 60.0, 70.0, 75.0];
    // Largest relative error of the rendered through component against the model's
    // direct-direct fraction at the exact incidence: 5 % from k = 6, 12 % at k = 5. The
    // renderer reads the peak of the incident cell an incidence falls in, so the peak's cells
    // are finer than the tree's (see `ttree::generate::build`): near grazing an incident cell
    // of k = 5 spans 3.5 degrees, over which the fraction falls by a fifth.
    let model_tolerance = |k: u8| if k >= 6 { 0.05 } else { 0.12 };
    for (star, rank, phis, ks) in [
        (
            StarSymmetry::Isotropic,
            Rank::Three,
            &[0.0][..],
            &[5u8, 6, 7][..],
        ),
        (
            StarSymmetry::Quadrilateral,
            Rank::Four,
            &[0.0, 30.0][..],
            &[5u8, 6, 7][..],
        ),
    ] {
        let model = fitted_fabric(star);
        let tf = model.interpolant(Component::InteriorToExterior).unwrap();
        for &k in ks {
            let doc = tree_of(&model, k);
            assert!(matches!(&doc.data, BsdfData::TensorTree { rank: r, .. } if *r == rank));
            let path = scratch(&format!("through-{rank:?}-k{k}.xml"));
            write(&doc, &path);
            let views: Vec<(f64, f64)> = thetas
                .iter()
                .flat_map(|&t| phis.iter().map(move |&p| (t, p)))
                .filter(|&(t, p)| t > 0.0 || p == 0.0)
                .collect();
            let rendered = radiance.through(&path, &views);
            assert_eq!(rendered.len(), views.len());
            let (_, view) = transmission_for(&doc, Side::Front).unwrap();
            for (&(t, p), &r) in views.iter().zip(&rendered) {
                let inc = Direction::from_angles_deg(t, p).unwrap();
                let emulated = analyse_through(&view, &inc).through.unwrap_or(0.0);
                let dd = tf.blend(&inc).peak_fraction;
                let at = format!("rank {rank:?} k {k} at ({t}, {p})");
                assert!(r > 0.0, "{at}: Radiance extracts nothing");
                // At 30 degrees the through direction's exit position (and, in rank 4, the
                // incident one) lies on a cell edge at every k (sin 30 = 1/2), and which of the
                // two cells a lookup lands in is down to rounding: the emulation reads the other
                // cell than the renderer there, by up to 4 % (rank 4), and agrees elsewhere.
                let on_edge = t == 30.0 && rank == Rank::Four;
                let agree = if on_edge { 0.05 } else { 0.002 };
                assert!(
                    close(emulated, r, agree, 1e-5),
                    "{at}: emulated {emulated} against rendered {r}"
                );
                assert!(
                    close(r, dd, model_tolerance(k), 0.0),
                    "{at}: rendered {r} against the model's {dd}"
                );
            }
        }
    }
}
