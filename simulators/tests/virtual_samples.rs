//! The virtual samples (their truth, their scans) and the fit scored against that truth.

use gonio_core::component::Component;
use gonio_core::fit::symmetry::Symmetry;
use gonio_core::fit::{FitSettings, fit};
use gonio_core::geom::Direction;
use gonio_core::klems::{KlemsBasis, KlemsSettings, generate_klems};
use gonio_sim::virtual_sample::plan::{VirtualScan, scan_sample};
use gonio_sim::virtual_sample::truth::{score_klems, true_klems, true_total, true_totals};
use gonio_sim::virtual_sample::*;

const TF: Component = Component::InteriorToExterior;
const RF: Component = Component::InteriorReflection;

#[test]
fn truths_are_physical_and_exact_where_they_can_be_written_down() {
    let samples: Vec<Box<dyn AnalyticBsdf>> = vec![
        Box::new(RollerShadeFabric::default()),
        Box::new(GlossyReflector::default()),
        Box::new(ClearFilm::default()),
        Box::new(FrostedDiffuser::default()),
    ];
    for s in &samples {
        for theta in [0.0, 30.0, 60.0, 85.0] {
            let i = Direction::from_angles_deg(theta, 20.0).unwrap();
            let t = if s.components().contains(&TF) {
                true_total(s.as_ref(), TF, &i)
            } else {
                0.0
            };
            let r = true_total(s.as_ref(), RF, &i);
            assert!(
                t >= 0.0 && r >= 0.0 && t + r <= 1.0,
                "{}: theta {theta}: T {t} R {r}",
                s.name()
            );
        }
    }
    // Lambertian parts integrate to their albedo; the fabric's direct part is its openness law.
    let d = FrostedDiffuser::default();
    let i = Direction::from_angles_deg(40.0, 0.0).unwrap();
    assert!((true_total(&d, RF, &i) - 0.3).abs() < 1e-4);
    let f = RollerShadeFabric::with_star(StarSymmetry::None);
    assert!((f.specular_fraction(TF, &i) - 0.05 * 40f64.to_radians().cos().powi(2)).abs() < 1e-15);
    let lobe_and_diffuse =
        true_total(&f, TF, &Direction::from_angles_deg(0.0, 0.0).unwrap()) - 0.05;
    assert!(
        (lobe_and_diffuse - (0.08 + 0.04)).abs() < 1e-3,
        "{lobe_and_diffuse}"
    );
    // The simulated goniophotometer reads any of them through the same trait.
    let d = FrostedDiffuser::default();
    let totals = true_totals(&d, &i);
    assert!((totals.reflection - 0.3).abs() < 1e-4);
    let through = Direction::from_angles_deg(150.0, 0.0).unwrap();
    assert!(d.reading_per_sr(&i, &through, 1.0) > 0.1);
    assert_eq!(
        d.reading_per_sr(&i, &through, 1.0),
        d.measured_per_sr(TF, &i, &through)
    );
    let g = GlossyReflector::default();
    assert_eq!(g.reading_per_sr(&i, &through, 1.0), 0.0, "opaque");
    assert_eq!(true_totals(&g, &i).transmission, 0.0);
}

#[test]
fn scans_are_seeded_noisy_and_reach_below_zero() {
    let fabric = RollerShadeFabric::default();
    let plan = VirtualScan::isotropic6(vec![TF], fabric.beam_fwhm_deg);
    let a = scan_sample(&fabric, &plan);
    let b = scan_sample(&fabric, &plan);
    assert_eq!(a, b, "the same seed gives the same readings");
    let c = scan_sample(&fabric, &VirtualScan { seed: 7, ..plan });
    assert_ne!(a, c);
    assert_eq!(a.scans.len(), 6);
    // Hemisphere grid plus the refined patch around the through peak.
    assert!(
        a.scans[0].points.len() > 1300,
        "{}",
        a.scans[0].points.len()
    );
    // An opaque reflector's transmission scan reads the noise floor only, half of it below zero.
    let reflector = GlossyReflector::default();
    let dark = scan_sample(
        &reflector,
        &VirtualScan::isotropic6(vec![TF], reflector.beam_fwhm_deg),
    );
    for s in &dark.scans {
        let frac = s.negative_count() as f64 / s.points.len() as f64;
        assert!((frac - 0.5).abs() < 0.1, "{frac}");
    }
    // The film's peak stands 10^6 above its background and 10^7 above the noise floor.
    let film = ClearFilm::default();
    let film = scan_sample(
        &film,
        &VirtualScan::isotropic6(vec![TF], film.beam_fwhm_deg),
    );
    let max = film.scans[0]
        .points
        .iter()
        .map(|p| p.bsdf_per_sr)
        .fold(0.0, f64::max);
    assert!(
        max / 2e-4 > 1e7
            && max
                / ClearFilm::default().smooth_per_sr(
                    TF,
                    &Direction::FRONT_NORMAL,
                    &Direction::BACK_NORMAL
                )
                > 0.8e6
    );
}

/// Per component: largest total error inside and beyond the measured incidences, the
/// (fitted, true) direct fractions at each measured incidence, and the mean per-patch L1 error.
type Scores = Vec<(Component, f64, f64, Vec<(f64, f64)>, f64)>;

/// Fits `sample` from `plan`, tabulates it on the full Klems basis, and scores each component.
fn fit_and_score(sample: &dyn AnalyticBsdf, plan: &VirtualScan, settings: &FitSettings) -> Scores {
    let set = scan_sample(sample, plan);
    let (model, reports) = fit(&set, settings).unwrap();
    let b = KlemsBasis::full();
    model
        .interpolants
        .iter()
        .zip(&reports)
        .map(|(it, rep)| {
            let (m, _) = generate_klems(it, &b, &KlemsSettings::default());
            let s = score_klems(&m, &true_klems(sample, it.component, &b), 75.0);
            let direct: Vec<(f64, f64)> = rep
                .scans
                .iter()
                .map(|r| {
                    let inc = Direction::from_angles_deg(r.theta_in_deg, r.phi_in_deg).unwrap();
                    (
                        r.peak_fraction.unwrap_or(0.0),
                        sample.specular_fraction(it.component, &inc),
                    )
                })
                .collect();
            (
                it.component,
                s.max_total_error_in_range,
                s.max_total_error_beyond,
                direct,
                s.mean_patch_l1,
            )
        })
        .collect()
}

#[test]
fn the_fabric_meets_its_targets_on_six_incidences() {
    let sample = RollerShadeFabric::with_star(StarSymmetry::Isotropic);
    for (c, in_range, beyond, direct, _) in fit_and_score(
        &sample,
        &VirtualScan::isotropic6(vec![TF, RF], sample.beam_fwhm_deg),
        &FitSettings::default(),
    ) {
        assert!(in_range <= 0.005, "{c}: {in_range}");
        assert!(beyond <= 0.015, "{c}: {beyond}");
        for (got, want) in direct {
            assert!(
                (got - want).abs() <= 0.05 * want + 1e-12,
                "{c}: direct {got} vs {want}"
            );
        }
    }
}

#[test]
fn the_film_reflector_and_diffuser_meet_their_targets() {
    // Known limits, with their tolerances stated here: the film's mirror reflection follows
    // Fresnel, which climbs from 0.29 at 75 degrees to 1 at grazing (and its transmission
    // falls in step), which six incidences 15 degrees apart, the last at 75, cannot pin; the
    // reflector's glossy total rises beyond 75 degrees, where nothing is measured.
    // The reflector has no peak narrower than the first pass resolves, and is scanned without a
    // refinement, as an operator would: its 15 degree gloss lobe stands 20 times above the
    // median, so the engine's find_peaks would put a beam-wide square (0.4 degree step) on it,
    // and the fit of that patch inside the 5 degree grid is worse in range (0.0128 against 0.0033).
    let cases: Vec<(Box<dyn AnalyticBsdf>, Vec<Component>, bool)> = vec![
        (Box::new(ClearFilm::default()), vec![TF, RF], true),
        (Box::new(GlossyReflector::default()), vec![RF], false),
        (Box::new(FrostedDiffuser::default()), vec![TF], true),
    ];
    for (sample, comps, refine) in cases {
        let mut plan = VirtualScan::isotropic6(comps, sample.beam_fwhm_deg());
        if !refine {
            plan.plan.refinement = None;
        }
        for (c, in_range, beyond, direct, _) in
            fit_and_score(sample.as_ref(), &plan, &FitSettings::default())
        {
            let (tol_in, tol_beyond) = match sample.name() {
                n if n.contains("film") => (0.012, 0.1),
                n if n.contains("reflector") => (0.005, 0.025),
                _ => (0.005, 0.015),
            };
            assert!(in_range <= tol_in, "{} {c}: {in_range}", sample.name());
            assert!(beyond <= tol_beyond, "{} {c}: {beyond}", sample.name());
            for (got, want) in direct {
                assert!(
                    (got - want).abs() <= 0.05 * want + 1e-12,
                    "{} {c}: direct {got} vs {want}",
                    sample.name()
                );
            }
        }
    }
}

#[test]
fn a_wrong_symmetry_shows_in_the_report_and_in_the_error() {
    // The star is aligned with the sample's axes: not isotropic.
    let sample = RollerShadeFabric::with_star(StarSymmetry::Quadrilateral);
    let plan = VirtualScan::quadrilateral21(vec![TF], sample.beam_fwhm_deg);
    let set = scan_sample(&sample, &plan);
    let (_, detected) = fit(&set, &FitSettings::default()).unwrap();
    let sym = &detected[0].symmetry;
    assert_eq!(sym.used, Symmetry::Quadrilateral, "{sym:?}");
    assert!(
        sym.rotation_deviation_pct.unwrap() > 2.0 * sym.noise_deviation_pct,
        "{sym:?}"
    );
    let right = fit_and_score(&sample, &plan, &FitSettings::default());
    let wrong = fit_and_score(
        &sample,
        &plan,
        &FitSettings {
            symmetry: Some(Symmetry::Isotropic),
            ..FitSettings::default()
        },
    );
    // Totals do not see the star's orientation; the distribution does.
    assert!(
        wrong[0].4 > 1.3 * right[0].4,
        "forcing isotropy must cost accuracy: {} vs {}",
        wrong[0].4,
        right[0].4
    );
}

#[test]
fn the_glossy_and_the_narrow_star_fabrics_on_dense_and_sparse_grids() {
    // Samples that do not flatter: reflection with a glossy lobe (not flat), and a star whose
    // arms (0.6 degrees) are narrower than the sparse grid's step, each scanned with the scan
    // engine's own pattern on a 1.5 and a 5 degree first pass. Tolerances per case, on both
    // components: total error in range and beyond, mean patch L1, direct-direct (relative).
    // Known limits, measured when this was written: on the 5 degree grid the narrow arms fall
    // between the rings, and the tf total in range is off by 0.008 (0.003 on 1.5 degrees); arms
    // that cross the refined square around the through peak are partly taken for it, so the
    // direct-direct fraction is 5.5 % high on either grid.
    let glossy = RollerShadeFabric::glossy();
    let narrow = RollerShadeFabric::narrow_star(StarSymmetry::Isotropic);
    let cases = [
        (&glossy, 1.5, [0.001, 0.004, 0.006, 0.02]),
        (&glossy, 5.0, [0.001, 0.002, 0.008, 0.02]),
        (&narrow, 1.5, [0.004, 0.002, 0.006, 0.08]),
        (&narrow, 5.0, [0.012, 0.001, 0.016, 0.08]),
    ];
    for (sample, step, [tol_in, tol_beyond, tol_l1, tol_direct]) in cases {
        let plan = VirtualScan::isotropic6(vec![TF, RF], sample.beam_fwhm_deg).with_step_deg(step);
        for (c, in_range, beyond, direct, l1) in
            fit_and_score(sample, &plan, &FitSettings::default())
        {
            let what = format!("{} on {step} degrees, {c}", sample.name());
            assert!(in_range <= tol_in, "{what}: in range {in_range}");
            assert!(beyond <= tol_beyond, "{what}: beyond {beyond}");
            assert!(l1 <= tol_l1, "{what}: mean patch L1 {l1}");
            for (got, want) in direct {
                assert!(
                    (got - want).abs() <= tol_direct * want + 1e-12,
                    "{what}: direct {got} vs {want}"
                );
            }
        }
    }
}
