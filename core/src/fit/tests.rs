//! The fit against analytic BSDFs whose answers are known.

use super::*;
use crate::klems::{KlemsBasis, KlemsSettings, PatchIndex, generate_klems};
use crate::measure::{Colorimetry, IncidentScan, Repairs, ScanPoint};
use std::f64::consts::PI;

/// A goniophotometer-like path: 5 degree rings (and 89), about 5 degrees apart in azimuth,
/// plus a 0.25 degree square patch of +-3 degrees around `refine`.
fn scan(
    component: Component,
    theta_in: f64,
    phi_in: f64,
    f: &dyn Fn(&Direction, &Direction) -> f64,
    refine: Option<Direction>,
) -> IncidentScan {
    let inc = Direction::from_angles_deg(theta_in, phi_in).unwrap();
    let back = component.exit_side() == Side::Back;
    let mut points = Vec::new();
    let mut push = |t: f64, p: f64| {
        let theta = if back { 180.0 - t } else { t };
        let d = Direction::from_angles_deg(theta, p).unwrap();
        points.push(ScanPoint {
            theta_out_deg: theta,
            phi_out_deg: crate::geom::wrap_phi_deg(p),
            bsdf_per_sr: f(&inc, &d),
            xz_per_sr: None,
        });
    };
    let mut rings: Vec<f64> = (0..18).map(|k| k as f64 * 5.0).collect();
    rings.push(89.0);
    for t in rings {
        let n = if t == 0.0 {
            1
        } else {
            ((360.0 * t.to_radians().sin() / 5.0).round() as usize).max(4)
        };
        for k in 0..n {
            push(t, k as f64 * 360.0 / n as f64);
        }
    }
    if let Some(s) = refine {
        let (ts, ps) = s.to_angles_deg();
        let t0 = if back { 180.0 - ts } else { ts };
        for a in -12..=12 {
            for b in -12..=12 {
                let t = t0 + a as f64 * 0.25;
                let dp = b as f64 * 0.25 / t0.to_radians().sin().max(0.02);
                if (0.0..=90.0).contains(&t) {
                    push(t, ps + dp);
                }
            }
        }
    }
    IncidentScan {
        component,
        theta_in_deg: theta_in,
        phi_in_deg: phi_in,
        band: Default::default(),
        colorimetry: Colorimetry::CieY,
        points,
        metadata: vec![],
        repairs: Repairs::default(),
        partial: false,
    }
}

/// A fabric-like transmission: Lambertian, a forward lobe, and a beam-wide through peak.
const BEAM_SIGMA_DEG: f64 = 0.85;
fn tau_dd(theta_deg: f64) -> f64 {
    0.05 * theta_deg.to_radians().cos().powi(2)
}
fn fabric(inc: &Direction, out: &Direction) -> f64 {
    let s = inc.through();
    let alpha = s.angle_to_deg(out).to_radians();
    let sigma = BEAM_SIGMA_DEG.to_radians();
    let peak = tau_dd(inc.theta_deg()) / (2.0 * PI * sigma * sigma * s.abs_cos_theta())
        * (-0.5 * (alpha / sigma).powi(2)).exp();
    let w: f64 = 0.2;
    let lobe =
        0.03 * inc.abs_cos_theta() / (2.0 * PI * w * w) * ((s.dot(out) - 1.0) / (w * w)).exp();
    0.04 / PI + lobe + peak
}

fn set(scans: Vec<IncidentScan>) -> MeasurementSet {
    MeasurementSet {
        sample_name: Some("analytic".into()),
        scans,
    }
}

fn iso_plan(
    component: Component,
    f: &dyn Fn(&Direction, &Direction) -> f64,
    peak: bool,
) -> MeasurementSet {
    set([0.0, 15.0, 30.0, 45.0, 60.0, 75.0]
        .iter()
        .map(|&t| {
            let inc = Direction::from_angles_deg(t, 0.0).unwrap();
            let s = if component.is_transmission() {
                inc.through()
            } else {
                inc.mirror()
            };
            scan(component, t, 0.0, f, peak.then_some(s))
        })
        .collect())
}

/// The true Klems column total of the fabric at an incident patch, by fine quadrature.
fn true_total(b: &KlemsBasis, patch: usize) -> f64 {
    // The fabric's lobe total is 0.03 cos(theta) less what falls below the horizon, the
    // Lambertian 0.04; the peak tau_dd. Average over the patch in projected solid angle.
    let pts = crate::klems::patch_quadrature(b, PatchIndex(patch), 8, Side::Front);
    pts.iter()
        .map(|(e, w)| {
            let inc = Direction::from_xyz(-e.x(), -e.y(), e.z()).unwrap();
            let s = inc.through();
            // Lobe integral by quadrature on a fine ring grid around s, in a tangent frame.
            let v = s.vector();
            let e1 = Direction::from_xyz(v.y, -v.x, 0.0)
                .unwrap_or(Direction::from_xyz(1.0, 0.0, 0.0).unwrap())
                .vector();
            let e2 = v.cross(&e1);
            let mut lobe = 0.0;
            let wd: f64 = 0.2;
            let n = 200;
            for i in 0..n {
                let a = (i as f64 + 0.5) / n as f64 * 6.0 * wd;
                for j in 0..64 {
                    let psi = (j as f64 + 0.5) / 64.0 * std::f64::consts::TAU;
                    // direction at angle a from s
                    let (sa, ca) = a.sin_cos();
                    let (sp, cp) = psi.sin_cos();
                    let d = Direction::from_vector(ca * v + sa * (cp * e1 + sp * e2)).unwrap();
                    if d.z() < 0.0 {
                        let f = 0.03 * inc.abs_cos_theta() / (2.0 * PI * wd * wd)
                            * ((s.dot(&d) - 1.0) / (wd * wd)).exp();
                        lobe += f
                            * d.abs_cos_theta()
                            * sa
                            * (6.0 * wd / n as f64)
                            * (std::f64::consts::TAU / 64.0);
                    }
                }
            }
            w * (0.04 + lobe + tau_dd(inc.theta_deg()))
        })
        .sum()
}

#[test]
fn the_fabric_fit_recovers_peaks_and_totals() {
    let data = iso_plan(Component::InteriorToExterior, &fabric, true);
    let (model, reports) = fit(
        &data,
        &FitSettings {
            beam_fwhm_deg: Some(BEAM_SIGMA_DEG * 2.3548),
            ..FitSettings::default()
        },
    )
    .unwrap();
    let rep = &reports[0];
    assert_eq!(rep.symmetry.used, Symmetry::Isotropic);
    for s in &rep.scans {
        let want = tau_dd(s.theta_in_deg);
        let got = s.peak_fraction.expect("a peak at every incidence");
        assert!(
            (got / want - 1.0).abs() < 0.02,
            "theta {}: {got} vs {want}",
            s.theta_in_deg
        );
        assert!((s.model_total - s.measured_total).abs() < 0.003, "{s:?}");
    }
    let h = rep.holdout.unwrap();
    assert!(h.median_pct < 5.0, "{h:?}");
    let it = model.interpolant(Component::InteriorToExterior).unwrap();
    let b = KlemsBasis::full();
    let (m, stats) = generate_klems(it, &b, &KlemsSettings::default());
    assert!(stats.unconverged_patches.is_empty(), "{stats:?}");
    assert_eq!(stats.extrapolated_patches, (133..145).collect::<Vec<_>>());
    for patch in [0usize, 5, 30, 60, 100, 120, 135, 140] {
        let got = m.hemispherical_total(PatchIndex(patch));
        let want = true_total(&b, patch);
        let tol = if patch >= 133 { 0.015 } else { 0.005 };
        assert!((got - want).abs() < tol, "patch {patch}: {got} vs {want}");
    }
    // The through peak lands on the diagonal with its full flux at normal incidence.
    let diag = m.get(PatchIndex(0), PatchIndex(0)) * b.lambda_sr(PatchIndex(0));
    assert!(diag > 0.05 && diag < 0.05 + 0.03, "{diag}");
}

#[test]
fn a_lambertian_reflector_has_its_albedo_everywhere_even_beyond_the_data() {
    let data = iso_plan(Component::InteriorReflection, &|_, _| 0.5 / PI, false);
    let (model, _) = fit(&data, &FitSettings::default()).unwrap();
    let it = &model.interpolants[0];
    for b in [KlemsBasis::full(), KlemsBasis::quarter()] {
        let (m, _) = generate_klems(it, &b, &KlemsSettings::default());
        for (i, t) in m.hemispherical_totals().iter().enumerate() {
            assert!((t - 0.5).abs() < 1e-3, "{} patch {i}: {t}", b.name());
        }
    }
    let d = Direction::from_angles_deg(33.0, 77.0).unwrap();
    assert!(
        (it.evaluate(&d, &Direction::from_angles_deg(40.0, 10.0).unwrap()) - 0.5 / PI).abs() < 1e-3
    );
}

#[test]
fn the_model_file_round_trips_exactly() {
    let mut data = iso_plan(Component::InteriorToExterior, &fabric, true);
    data.scans[1]
        .metadata
        .push(("manufacturer".into(), "Virtual Weavers".into()));
    let (model, _) = fit(&data, &FitSettings::default()).unwrap();
    assert_eq!(model.meta("manufacturer"), Some("Virtual Weavers"));
    let mut bytes = Vec::new();
    write_model(&model, &mut bytes).unwrap();
    let back = read_model(&mut bytes.as_slice()).unwrap();
    assert_eq!(back.metadata, model.metadata);
    assert_eq!(back.uncertainty, model.uncertainty);
    assert_eq!(model.uncertainty.len(), data.scans.len());
    assert_eq!(back.sample_name, model.sample_name);
    let (a, b) = (&model.interpolants[0], &back.interpolants[0]);
    assert_eq!(a.scans, b.scans);
    let q = KlemsBasis::quarter();
    let s = KlemsSettings::default();
    assert_eq!(generate_klems(a, &q, &s).0, generate_klems(b, &q, &s).0);
    assert!(matches!(
        read_model(&mut &bytes[..bytes.len() - 3]),
        Err(ModelFileError::Corrupt(_))
    ));
    assert!(matches!(
        read_model(&mut &b"XMOD"[..]),
        Err(ModelFileError::NotAModel)
    ));
}

#[test]
fn each_band_gets_its_own_interpolant_and_keeps_it_in_the_model_file() {
    let visible = iso_plan(Component::InteriorToExterior, &fabric, true);
    let mut solar = visible.clone();
    for s in &mut solar.scans {
        s.band = SpectralBand::Solar;
        for p in &mut s.points {
            p.bsdf_per_sr *= 1.25;
        }
    }
    let mut both = visible.clone();
    both.scans.extend(solar.scans);
    let (model, reports) = fit(&both, &FitSettings::default()).unwrap();
    assert_eq!(model.bands(), SpectralBand::DETECTOR.to_vec());
    assert_eq!(reports.len(), 2);
    let d = Direction::from_angles_deg(30.0, 0.0).unwrap();
    let tf = Component::InteriorToExterior;
    let total = |b| {
        model
            .interpolant_in(b, tf)
            .unwrap()
            .blend(&d)
            .residual_total
    };
    let ratio = total(SpectralBand::Solar) / total(SpectralBand::Visible);
    assert!((ratio - 1.25).abs() < 0.01, "solar / visible {ratio}");
    assert_eq!(
        model.interpolant(tf).unwrap().band,
        SpectralBand::Visible,
        "the plain lookup is Visible, what Radiance reads"
    );

    let mut bytes = Vec::new();
    write_model(&model, &mut bytes).unwrap();
    let back = read_model(&mut bytes.as_slice()).unwrap();
    let bands: Vec<_> = back.interpolants.iter().map(|i| i.band).collect();
    assert_eq!(bands, [SpectralBand::Visible, SpectralBand::Solar]);

    // A version-1 file (no band byte) reads as Visible.
    let (one, _) = fit(&visible, &FitSettings::default()).unwrap();
    let mut v2 = Vec::new();
    write_model(&one, &mut v2).unwrap();
    assert!(one.faults.is_empty());
    let name_len = u32::from_le_bytes(v2[6..10].try_into().unwrap()) as usize;
    let mut at = 10 + name_len;
    let n_meta = u32::from_le_bytes(v2[at..at + 4].try_into().unwrap());
    at += 4;
    for _ in 0..2 * n_meta {
        at += 4 + u32::from_le_bytes(v2[at..at + 4].try_into().unwrap()) as usize;
    }
    at += 4 + 1; // the interpolant count and the first component code
    let mut v1 = v2.clone();
    v1[4..6].copy_from_slice(&1u16.to_le_bytes());
    v1.remove(at);
    // A version-3 file keeps no total's noise: it reads as the patches' in quadrature.
    let record = |u: &uncertainty::ScanUncertainty| 2 + 24 + 4 + 8 * u.bias_per_sr.len();
    let mut v3 = v2.clone();
    v3[4..6].copy_from_slice(&3u16.to_le_bytes());
    let mut end = v3.len();
    for u in one.uncertainty.iter().rev() {
        v3.drain(end - 4..end);
        end -= 4 + record(u);
    }
    let three = read_model(&mut v3.as_slice()).unwrap();
    assert_eq!(three.uncertainty.len(), one.uncertainty.len());
    for (a, b) in three.uncertainty.iter().zip(&one.uncertainty) {
        assert_eq!(a.bias_per_sr, b.bias_per_sr);
        let quadrature = uncertainty::ScanUncertainty::patches_in_quadrature(
            &b.sigma_per_sr,
            &KlemsBasis::full(),
        );
        assert_eq!(a.total_sigma, quadrature);
        assert!(
            b.total_sigma >= quadrature,
            "shared readings add to the total's noise"
        );
    }
    // Nor the faults and uncertainties that versions 3 and 4 end with.
    let tail = 4 + 4 + one.uncertainty.iter().map(|u| record(u) + 4).sum::<usize>();
    assert_eq!(v1[v1.len() - tail..v1.len() - tail + 4], 0u32.to_le_bytes());
    v1.truncate(v1.len() - tail);
    let old = read_model(&mut v1.as_slice()).unwrap();
    assert_eq!(old.interpolants[0].band, SpectralBand::Visible);
    assert_eq!(old.interpolants[0].scans, one.interpolants[0].scans);
}

/// A star of four arms along the sample's x and y axes around the through direction.
fn star(inc: &Direction, out: &Direction) -> f64 {
    let s = inc.through();
    let (u, v) = (out.x() - s.x(), out.y() - s.y());
    let arms = (-v * v / (2.0 * 0.03f64.powi(2))).exp() + (-u * u / (2.0 * 0.03f64.powi(2))).exp();
    0.05 / PI + 0.2 * arms * (-(u * u + v * v) / (2.0 * 0.3f64.powi(2))).exp()
}

#[test]
fn symmetry_is_told_from_the_data() {
    let plan = |f: &dyn Fn(&Direction, &Direction) -> f64| {
        set([0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0]
            .iter()
            .map(|&p| scan(Component::InteriorToExterior, 40.0, p, f, None))
            .chain([scan(Component::InteriorToExterior, 0.0, 0.0, f, None)])
            .collect())
    };
    let (_, iso) = fit(&plan(&|_, _| 0.1), &FitSettings::default()).unwrap();
    assert_eq!(
        iso[0].symmetry.detected,
        Symmetry::Isotropic,
        "{:?}",
        iso[0].symmetry
    );
    let (_, aniso) = fit(&plan(&star), &FitSettings::default()).unwrap();
    let s = &aniso[0].symmetry;
    assert_eq!(s.detected, Symmetry::Quadrilateral, "{s:?}");
    assert!(
        s.rotation_deviation_pct.unwrap() > 3.0 * s.noise_deviation_pct,
        "{s:?}"
    );
    // Forcing isotropy on it is allowed, and recorded.
    let (m, forced) = fit(
        &plan(&star),
        &FitSettings {
            symmetry: Some(Symmetry::Isotropic),
            ..FitSettings::default()
        },
    )
    .unwrap();
    assert!(forced[0].symmetry.forced && forced[0].symmetry.used == Symmetry::Isotropic);
    assert_eq!(
        m.interpolants[0].scans.len(),
        2,
        "the eight 40-degree scans fold into one"
    );
}

#[test]
fn quadrilateral_data_fill_the_whole_hemisphere() {
    let f = |i: &Direction, o: &Direction| star(i, o);
    let mut scans = vec![scan(Component::InteriorToExterior, 0.0, 0.0, &f, None)];
    for t in [20.0, 40.0, 60.0] {
        for p in [0.0, 45.0, 90.0] {
            scans.push(scan(Component::InteriorToExterior, t, p, &f, None));
        }
    }
    let (model, rep) = fit(&set(scans), &FitSettings::default()).unwrap();
    assert_eq!(rep[0].symmetry.used, Symmetry::Quadrilateral);
    let it = &model.interpolants[0];
    // A direction in the third quadrant is answered from its mirror image in the first.
    let i = Direction::from_angles_deg(40.0, 225.0).unwrap();
    let o = Direction::from_angles_deg(150.0, 60.0).unwrap();
    let got = it.evaluate(&i, &o);
    let image = it.evaluate(&Transform::Rot180.apply(&i), &Transform::Rot180.apply(&o));
    assert!(
        (got - image).abs() < 1e-9 * got,
        "{got} vs its image {image}"
    );
    // Off the narrow arms the 5-degree scan grid reproduces the truth closely.
    let o2 = Direction::from_angles_deg(125.0, 10.0).unwrap();
    let (got, want) = (it.evaluate(&i, &o2), star(&i, &o2));
    assert!((got / want - 1.0).abs() < 0.03, "{got} vs {want}");
}

// The numerical stability suite: extreme and degenerate inputs give finite results within
// their stated error, or a clear error; nothing panics.

fn all_finite(m: &crate::klems::KlemsMatrix) -> bool {
    m.values_per_sr()
        .iter()
        .all(|v| v.is_finite() && *v >= -1e-9)
}

#[test]
fn grazing_incidence_at_89_and_89_9_degrees() {
    let scans = [0.0, 45.0, 89.0, 89.9]
        .iter()
        .map(|&t| {
            scan(
                Component::InteriorToExterior,
                t,
                0.0,
                &fabric,
                Some(Direction::from_angles_deg(t, 0.0).unwrap().through()),
            )
        })
        .collect();
    let (model, reports) = fit(&set(scans), &FitSettings::default()).unwrap();
    for s in &reports[0].scans {
        assert!(
            s.model_total.is_finite() && s.model_total >= 0.0 && s.model_total < 1.0,
            "{s:?}"
        );
    }
    let (m, _) = generate_klems(
        &model.interpolants[0],
        &KlemsBasis::full(),
        &KlemsSettings::default(),
    );
    assert!(all_finite(&m));
    let t = m.hemispherical_totals();
    assert!(t.iter().all(|t| (0.0..1.0).contains(t)), "{t:?}");
}

#[test]
fn exit_readings_exactly_at_0_and_90_degrees() {
    let f = |_: &Direction, _: &Direction| 0.2 / PI;
    let mut s = scan(Component::InteriorReflection, 30.0, 0.0, &f, None);
    for p in [0.0, 90.0, 180.0, 270.0] {
        s.points.push(ScanPoint {
            theta_out_deg: 90.0,
            phi_out_deg: p,
            bsdf_per_sr: 0.2 / PI,
            xz_per_sr: None,
        });
    }
    s.points.push(ScanPoint {
        theta_out_deg: 0.0,
        phi_out_deg: 0.0,
        bsdf_per_sr: 0.2 / PI,
        xz_per_sr: None,
    });
    let (model, reports) = fit(&set(vec![s]), &FitSettings::default()).unwrap();
    assert!((reports[0].scans[0].model_total - 0.2).abs() < 2e-3);
    let (m, _) = generate_klems(
        &model.interpolants[0],
        &KlemsBasis::quarter(),
        &KlemsSettings::default(),
    );
    assert!(
        m.hemispherical_totals()
            .iter()
            .all(|t| (t - 0.2).abs() < 2e-3)
    );
}

/// A clear film: a 0.5 degree through peak over a background 10^6 times weaker, read down to a
/// noise floor 10^7 below the peak.
fn film(inc: &Direction, out: &Direction) -> f64 {
    let s = inc.through();
    let sigma = (0.5f64 / 2.3548).to_radians();
    let amp = 0.85 / (2.0 * PI * sigma * sigma * s.abs_cos_theta());
    let alpha = s.angle_to_deg(out).to_radians();
    amp * (-0.5 * (alpha / sigma).powi(2)).exp() + 0.85 / (2.0 * PI * sigma * sigma) * 1e-6
}

/// The film scanned at 0, 30 and 60 degrees, with a finer patch around the peak: 0.05 degree
/// steps over +-1 degree.
fn film_scans() -> Vec<IncidentScan> {
    [0.0, 30.0, 60.0]
        .iter()
        .map(|&t| {
            let mut s = scan(Component::InteriorToExterior, t, 0.0, &film, None);
            // The film needs a finer patch: 0.05 degree steps over +-1 degree.
            let inc = Direction::from_angles_deg(t, 0.0).unwrap();
            let (ts, ps) = inc.through().to_angles_deg();
            for a in -20..=20 {
                for b in -20..=20 {
                    let th = (ts + a as f64 * 0.05).min(180.0);
                    let ph = ps + b as f64 * 0.05 / (180.0 - th).to_radians().sin().max(1e-3);
                    let d = Direction::from_angles_deg(th, ph).unwrap();
                    s.points.push(ScanPoint {
                        theta_out_deg: th,
                        phi_out_deg: crate::geom::wrap_phi_deg(ph),
                        bsdf_per_sr: film(&inc, &d),
                        xz_per_sr: None,
                    });
                }
            }
            s
        })
        .collect()
}

#[test]
fn a_peak_narrower_than_any_patch_over_a_1e7_range_keeps_its_flux() {
    let scans = film_scans();
    let (model, reports) = fit(&set(scans), &FitSettings::default()).unwrap();
    for s in &reports[0].scans {
        let got = s.peak_fraction.unwrap();
        assert!(
            (got / 0.85 - 1.0).abs() < 0.01,
            "theta {}: {got}",
            s.theta_in_deg
        );
    }
    let (m, _) = generate_klems(
        &model.interpolants[0],
        &KlemsBasis::full(),
        &KlemsSettings::default(),
    );
    assert!(all_finite(&m));
    // The through peak of normal incidence stays in the normal patch, but for the part of the
    // 0.5 degree peak that crosses the patch's 5 degree rim from incidences near it; the
    // column total is the peak plus a background of 0.85 pi 10^-6 / (2 pi sigma^2) = 0.031.
    let b = KlemsBasis::full();
    let direct = m.get(PatchIndex(0), PatchIndex(0)) * b.lambda_sr(PatchIndex(0));
    let spill: f64 = (1..9)
        .map(|o| m.get(PatchIndex(o), PatchIndex(0)) * b.lambda_sr(PatchIndex(o)))
        .sum();
    assert!(
        direct > 0.8 && (direct + spill - 0.85).abs() < 0.005,
        "{direct} + {spill}"
    );
    assert!((m.hemispherical_total(PatchIndex(0)) - 0.881).abs() < 0.003);
}

#[test]
fn an_all_zero_component_gives_a_zero_table() {
    let (model, reports) = fit(
        &iso_plan(Component::InteriorReflection, &|_, _| 0.0, false),
        &FitSettings::default(),
    )
    .unwrap();
    assert!(reports[0].scans.iter().all(|s| s.model_total == 0.0));
    let (m, _) = generate_klems(
        &model.interpolants[0],
        &KlemsBasis::half(),
        &KlemsSettings::default(),
    );
    assert!(m.values_per_sr().iter().all(|v| *v == 0.0));
}

#[test]
fn readings_on_one_half_of_the_hemisphere_only() {
    let f = |_: &Direction, _: &Direction| 0.3 / PI;
    let mut s = scan(Component::InteriorReflection, 20.0, 0.0, &f, None);
    s.points.retain(|p| p.phi_out_deg <= 180.0);
    let (model, reports) = fit(&set(vec![s]), &FitSettings::default()).unwrap();
    assert!(
        (reports[0].scans[0].model_total - 0.3).abs() < 3e-3,
        "{:?}",
        reports[0].scans[0]
    );
    let (m, _) = generate_klems(
        &model.interpolants[0],
        &KlemsBasis::quarter(),
        &KlemsSettings::default(),
    );
    assert!(
        m.hemispherical_totals()
            .iter()
            .all(|t| (t - 0.3).abs() < 3e-3)
    );
}

#[test]
fn a_single_incident_direction_answers_every_incidence() {
    let (model, _) = fit(
        &set(vec![scan(
            Component::InteriorToExterior,
            30.0,
            0.0,
            &fabric,
            Some(Direction::from_angles_deg(30.0, 0.0).unwrap().through()),
        )]),
        &FitSettings::default(),
    )
    .unwrap();
    let (m, stats) = generate_klems(
        &model.interpolants[0],
        &KlemsBasis::full(),
        &KlemsSettings::default(),
    );
    assert!(all_finite(&m));
    assert!(!stats.extrapolated_patches.is_empty());
}

#[test]
fn collinear_and_duplicated_readings() {
    let f = |_: &Direction, _: &Direction| 0.25 / PI;
    let mut s = scan(Component::InteriorReflection, 10.0, 0.0, &f, None);
    // Only the plane of incidence (phi 0 and 180): collinear on the disk.
    s.points
        .retain(|p| p.phi_out_deg == 0.0 || p.phi_out_deg == 180.0);
    let dup = s.points.clone();
    s.points.extend(dup);
    // A line of readings is not a scan of the hemisphere: refused, unless partial on purpose.
    let e = fit(&set(vec![s.clone()]), &FitSettings::default()).unwrap_err();
    assert!(matches!(e, FitError::Incomplete { .. }), "{e}");
    let partial = FitSettings {
        partial: true,
        ..FitSettings::default()
    };
    let (model, reports) = fit(&set(vec![s.clone()]), &partial).unwrap();
    assert!(!reports[0].scans[0].coverage.is_complete());
    // A scan its plan calls partial is taken without the setting, and fits the same.
    s.partial = true;
    let (_, marked) = fit(&set(vec![s]), &FitSettings::default()).unwrap();
    assert_eq!(marked[0].scans, reports[0].scans);
    assert!(
        (reports[0].scans[0].model_total - 0.25).abs() < 3e-3,
        "{:?}",
        reports[0].scans[0]
    );
    assert!(all_finite(
        &generate_klems(
            &model.interpolants[0],
            &KlemsBasis::quarter(),
            &KlemsSettings::default()
        )
        .0
    ));
}

/// The through direction of a 0-degree transmission scan, read 91 times within 3 degrees
/// (values scaled by 1e30), and one reading copied a hundred times: neither is a scan of the
/// hemisphere, and the fit says which scan, how much it covers and where the gap is.
#[test]
fn scans_that_leave_the_hemisphere_unread_are_refused_by_name() {
    let through = |pts: Vec<(f64, f64, f64)>| IncidentScan {
        component: Component::InteriorToExterior,
        theta_in_deg: 0.0,
        phi_in_deg: 0.0,
        band: Default::default(),
        colorimetry: Colorimetry::CieY,
        points: pts
            .into_iter()
            .map(|(t, p, v)| ScanPoint {
                theta_out_deg: t,
                phi_out_deg: p,
                bsdf_per_sr: v,
                xz_per_sr: None,
            })
            .collect(),
        metadata: Vec::new(),
        repairs: Repairs::default(),
        partial: false,
    };
    let inc = Direction::FRONT_NORMAL;
    let mut near = Vec::new();
    for a in 0..7 {
        for b in 0..13 {
            let (t, p) = (180.0 - 0.5 * a as f64, 30.0 * b as f64);
            let d = Direction::from_angles_deg(t, p).unwrap();
            near.push((t, p, 1e30 * fabric(&inc, &d)));
        }
    }
    let copies = vec![(150.0, 0.0, 0.04); 100];
    for (pts, what) in [(near, "near the through direction"), (copies, "copies")] {
        let e = fit(&set(vec![through(pts.clone())]), &FitSettings::default()).unwrap_err();
        let FitError::Incomplete { scan, coverage, .. } = &e else {
            panic!("{what}: {e}");
        };
        assert_eq!(*scan, 0);
        assert!(coverage.share < 0.02, "{what}: {coverage:?}");
        assert!(coverage.largest_gap_deg > 60.0, "{what}: {coverage:?}");
        let text = e.to_string();
        assert!(
            text.starts_with("scan 0 (")
                && text.contains("(tf), 0 deg, 0 deg): its readings cover")
                && text.contains("the largest gap reaches")
                && text.contains("partial on purpose"),
            "{what}: {text}"
        );
        // Partial on purpose: fitted, and the report says how little it covers.
        let partial = FitSettings {
            partial: true,
            ..FitSettings::default()
        };
        let (_, reports) = fit(&set(vec![through(pts)]), &partial).unwrap();
        assert!(reports[0].scans[0].coverage.share < 0.02, "{what}");
    }
}

/// Reflection and transmission that sum above 1 at an incidence, and a reflection above 1 on
/// its own: the fit goes on, and reports them as measurement faults.
#[test]
fn readings_below_the_stated_noise_floor_are_a_measurement_fault() {
    let lambertian = |_: &Direction, _: &Direction| 0.1 / PI;
    let stated = |mut s: IncidentScan| {
        s.metadata.push(("noise_relative".into(), "0.02".into()));
        s.metadata
            .push(("noise_floor_per_sr".into(), "1e-3".into()));
        s
    };
    let good = stated(scan(
        Component::InteriorReflection,
        30.0,
        0.0,
        &lambertian,
        None,
    ));
    let (model, _) = fit(&set(vec![good.clone()]), &FitSettings::default()).unwrap();
    assert!(model.faults.is_empty(), "{:?}", model.faults);
    // A dark current taken off twice: every reading 0.04 / sr low, all of them below -6e-3.
    let mut offset = good.clone();
    for p in &mut offset.points {
        p.bsdf_per_sr -= 0.04;
    }
    let (model, _) = fit(&set(vec![offset.clone()]), &FitSettings::default()).unwrap();
    let below: Vec<_> = model
        .faults
        .iter()
        .filter(|f| matches!(f, ingest::MeasurementFault::BelowNoiseFloor { .. }))
        .collect();
    assert_eq!(below.len(), 1, "{:?}", model.faults);
    assert!(
        below[0].to_string().contains("check the dark current"),
        "{}",
        below[0]
    );
    let mut bytes = Vec::new();
    write_model(&model, &mut bytes).unwrap();
    assert_eq!(
        read_model(&mut bytes.as_slice()).unwrap().faults,
        model.faults
    );
    // At ingest the same; without a stated noise model nothing judges it.
    let checks = ingest::check_set(&set(vec![offset.clone()]));
    assert!(
        checks[0]
            .faults
            .iter()
            .any(|f| matches!(f, ingest::MeasurementFault::BelowNoiseFloor { .. }))
    );
    offset.metadata.clear();
    let (model, _) = fit(&set(vec![offset]), &FitSettings::default()).unwrap();
    assert!(model.faults.is_empty(), "{:?}", model.faults);
}

#[test]
fn totals_above_one_are_reported_as_measurement_faults() {
    let through = Some(Direction::from_angles_deg(30.0, 0.0).unwrap().through());
    let pair = |albedo: f64| {
        set(vec![
            scan(Component::InteriorToExterior, 30.0, 0.0, &fabric, through),
            scan(
                Component::InteriorReflection,
                30.0,
                0.0,
                &move |_, _| albedo / PI,
                None,
            ),
        ])
    };
    let faults = |albedo: f64| -> Vec<ingest::MeasurementFault> {
        let (_, reports) = fit(&pair(albedo), &FitSettings::default()).unwrap();
        reports.into_iter().flat_map(|r| r.faults).collect()
    };
    assert!(faults(0.3).is_empty());
    // The fabric transmits 0.10 at 30 degrees: with 0.95 reflected, 1.05 in all.
    let both = faults(0.95);
    assert_eq!(both.len(), 2, "{both:?}");
    assert!(
        both.iter().all(|f| matches!(
            f,
            ingest::MeasurementFault::EnergyAboveOne { transmission, reflection, .. }
                if (*transmission - 0.10).abs() < 0.01 && (*reflection - 0.95).abs() < 0.01
        )),
        "{both:?}"
    );
    assert!(both[0].to_string().contains("check the calibration"));
    let alone = faults(1.3);
    assert!(
        alone.iter().any(|f| matches!(
            f,
            ingest::MeasurementFault::TotalAboveOne { readings_total, .. }
                if (*readings_total - 1.3).abs() < 0.02
        )),
        "{alone:?}"
    );
    // The model keeps them, once each, and so does its file: the certification gate reads them
    // there.
    let (model, _) = fit(&pair(0.95), &FitSettings::default()).unwrap();
    assert_eq!(model.faults.len(), 1, "{:?}", model.faults);
    assert_eq!(model.faults[0], both[0]);
    let mut bytes = Vec::new();
    write_model(&model, &mut bytes).unwrap();
    assert_eq!(
        read_model(&mut bytes.as_slice()).unwrap().faults,
        model.faults
    );
}

#[test]
fn empty_sets_and_unusable_scans_are_clear_errors() {
    assert!(matches!(
        fit(&set(vec![]), &FitSettings::default()),
        Err(FitError::Empty)
    ));
    let mut s = scan(Component::InteriorReflection, 10.0, 0.0, &|_, _| 0.1, None);
    for p in &mut s.points {
        p.bsdf_per_sr = f64::NAN;
    }
    let e = fit(&set(vec![s]), &FitSettings::default()).unwrap_err();
    assert!(e.to_string().contains("no usable readings"), "{e}");
}

#[test]
fn a_million_readings_in_one_file() {
    let f = |_: &Direction, o: &Direction| 0.1 / PI * (1.0 + 0.5 * o.x());
    let inc = Direction::from_angles_deg(0.0, 0.0).unwrap();
    let mut points = Vec::with_capacity(1_100_000);
    let n = 1130;
    for i in 0..n {
        for j in 0..n {
            // A 1130 x 1130 lattice over the equal-area disk, inside points only.
            let (u, v) = (
                -1.0 + (i as f64 + 0.5) * 2.0 / n as f64,
                -1.0 + (j as f64 + 0.5) * 2.0 / n as f64,
            );
            if u * u + v * v >= 1.0 {
                continue;
            }
            let d = grid::from_disk(u, v, Side::Front);
            let (t, p) = d.to_angles_deg();
            points.push(ScanPoint {
                theta_out_deg: t,
                phi_out_deg: p,
                bsdf_per_sr: f(&inc, &d),
                xz_per_sr: None,
            });
        }
    }
    assert!(points.len() >= 1_000_000, "{}", points.len());
    let scan = IncidentScan {
        component: Component::InteriorReflection,
        theta_in_deg: 0.0,
        phi_in_deg: 0.0,
        band: Default::default(),
        colorimetry: Colorimetry::CieY,
        points,
        metadata: vec![],
        repairs: Repairs::default(),
        partial: false,
    };
    // Through the file format: written as pab-opto text, read back.
    let mut text = Vec::new();
    crate::pabopto::write_pabopto(None, &scan, crate::pabopto::ValueFormat::Dsf, &mut text)
        .unwrap();
    let read = crate::pabopto::read_pabopto(
        std::str::from_utf8(&text).unwrap(),
        std::path::Path::new("million.txt"),
    )
    .unwrap();
    assert_eq!(read.scan.points.len(), scan.points.len());
    let s = read.scan;
    let (_, reports) = fit(
        &set(vec![s]),
        &FitSettings {
            holdout_every: 0,
            ..FitSettings::default()
        },
    )
    .unwrap();
    assert!(
        (reports[0].scans[0].model_total - 0.1).abs() < 1e-3,
        "{:?}",
        reports[0].scans[0]
    );
}

// Tensor trees from the same analytic samples: the fit's stability cases, applied to trees.

mod trees {
    use super::*;
    use crate::peak::{ComponentView, analyse_through};
    use crate::ttree::generate::{
        compare_cell_totals, compare_with_interpolant, judging_incidences,
    };
    use crate::ttree::{Rank, TensorTree, TreeSettings, generate_tree};

    /// Totals held to 0.5 % per merged node (the default merges on the spread alone).
    fn accurate(k: u8) -> TreeSettings {
        TreeSettings {
            log2_res: k,
            relative_tolerance: 0.05,
            total_tolerance: Some(0.005),
            ..TreeSettings::default()
        }
    }

    fn tree(model: &Model, k: u8) -> TensorTree {
        let settings = accurate(k);
        generate_tree(&model.interpolants[0], &settings).0
    }

    fn sane(t: &TensorTree) -> bool {
        t.values().all(|v| v.is_finite() && v >= 0.0)
    }

    #[test]
    fn fabric_trees_extract_the_through_peak_at_k_5_6_and_7_alike() {
        let (model, _) = fit(
            &iso_plan(Component::InteriorToExterior, &fabric, true),
            &FitSettings::default(),
        )
        .unwrap();
        let interp = &model.interpolants[0];
        for k in [5, 6, 7] {
            let (t, stats) = generate_tree(interp, &accurate(k));
            assert_eq!(t.rank(), Rank::Three);
            assert!(sane(&t));
            // Never dense: the leaves are a part of the 2^(3k - 1) cells that shrinks with k.
            let share = stats.values as f64 / stats.dense_values as f64;
            assert!(
                share < [0.5, 0.35, 0.25][k as usize - 5],
                "k = {k}: {stats:?}"
            );
            let view = ComponentView::Tree(&t);
            for theta in [0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 80.0, 85.0] {
                let inc = Direction::from_angles_deg(theta, 0.0).unwrap();
                let r = analyse_through(&view, &inc);
                // The file holds the through value of its cell's incidence: the truth within the
                // measured incidences (to 75 degrees), the model's trend beyond.
                let cell = view.sampled_incidence(&inc);
                let want = if theta <= 75.0 {
                    tau_dd(cell.theta_deg())
                } else {
                    interp.blend(&cell).peak_fraction
                };
                if want < 0.0005 {
                    // Below what aBSDF keeps.
                    assert!(
                        r.through.is_none_or(|t| t < 0.001),
                        "k = {k}, theta {theta}: {r:?}"
                    );
                    continue;
                }
                let got = r
                    .through
                    .unwrap_or_else(|| panic!("k = {k}, theta {theta}: {r:?}"));
                assert!(
                    (got / want - 1.0).abs() < 0.05,
                    "k = {k}, theta {theta}: {got} against {want}: {r:?}"
                );
            }
            // Every incident cell's total is the model's mean total over the cell, peak
            // included (the model changes over a cell: near grazing one spans several degrees).
            for e in compare_cell_totals(&t, interp, k) {
                assert!(e.relative() < 1e-3, "k = {k}: {e:?}");
            }
        }
    }

    #[test]
    fn grazing_incidence_trees_stay_finite() {
        let scans = [0.0, 45.0, 89.0, 89.9]
            .iter()
            .map(|&t| {
                scan(
                    Component::InteriorToExterior,
                    t,
                    0.0,
                    &fabric,
                    Some(Direction::from_angles_deg(t, 0.0).unwrap().through()),
                )
            })
            .collect();
        let (model, _) = fit(&set(scans), &FitSettings::default()).unwrap();
        let t = tree(&model, 5);
        assert!(sane(&t));
        let interp = &model.interpolants[0];
        for e in compare_with_interpolant(&t, interp, &judging_incidences(interp, t.rank())) {
            assert!((0.0..1.0).contains(&e.tree_total), "{e:?}");
        }
    }

    #[test]
    fn an_all_zero_component_gives_a_zero_tree_of_one_leaf_per_node() {
        let (model, _) = fit(
            &iso_plan(Component::InteriorReflection, &|_, _| 0.0, false),
            &FitSettings::default(),
        )
        .unwrap();
        let t = tree(&model, 6);
        assert!(t.values().all(|v| v == 0.0));
        // Nothing varies: the tree stops at the depth below which it always splits.
        assert!(t.leaf_and_value_counts().1 <= 8usize.pow(3));
    }

    #[test]
    fn a_peak_narrower_than_the_finest_cell_over_a_1e7_range_keeps_its_flux() {
        let scans = film_scans();
        let (model, _) = fit(&set(scans), &FitSettings::default()).unwrap();
        // k = 5 cells are 3.1 degrees wide, six times the 0.5 degree peak.
        let t = tree(&model, 5);
        assert!(sane(&t));
        let view = ComponentView::Tree(&t);
        for theta in [0.0, 30.0, 60.0] {
            let inc = Direction::from_angles_deg(theta, 0.0).unwrap();
            let got = analyse_through(&view, &inc).through.expect("extracted");
            assert!((got / 0.85 - 1.0).abs() < 0.02, "theta {theta}: {got}");
        }
        // The background, 10^-6 of the peak's amplitude, is kept beside it.
        let background = 0.85 / (2.0 * PI * (0.5f64 / 2.3548).to_radians().powi(2)) * 1e-6;
        let min = view.lambertian() / PI;
        assert!(
            (min / background - 1.0).abs() < 0.1,
            "{min} against {background}"
        );
    }

    #[test]
    fn an_anisotropic_star_gives_a_rank_4_tree_with_the_model_totals() {
        let scans: Vec<IncidentScan> = [
            (0.0, 0.0),
            (30.0, 0.0),
            (30.0, 45.0),
            (30.0, 90.0),
            (60.0, 0.0),
            (60.0, 45.0),
            (60.0, 90.0),
        ]
        .iter()
        .map(|&(t, p)| scan(Component::InteriorReflection, t, p, &star, None))
        .collect();
        let settings = FitSettings {
            symmetry: Some(crate::fit::symmetry::Symmetry::Quadrilateral),
            ..FitSettings::default()
        };
        let (model, _) = fit(&set(scans), &settings).unwrap();
        let t = tree(&model, 4);
        assert_eq!(t.rank(), Rank::Four);
        assert!(sane(&t));
        let interp = &model.interpolants[0];
        for e in compare_cell_totals(&t, interp, 4) {
            assert!(e.relative() < 1e-3, "{e:?}");
        }
    }
}

/// Fits of a Lambertian (0.1 / sr) read on a sparse grid (six 15-degree rings) at a stated 2 %
/// noise, `runs` draws from one stream; the readings of each draw also share one scale error
/// of standard deviation `reference_error` (a beam reference that far off), which the scans
/// state where it is not 0. Per draw: the model's total, the estimated noise of the total, the
/// patches' noise in quadrature, and each patch's noise over its mean.
type Draw = (f64, f64, f64, Vec<f64>);
fn lambertian_draws(runs: usize, reference_error: f64) -> Vec<Draw> {
    // Normal deviates from a SplitMix64 stream (Box-Muller).
    let mut state = 7u64;
    let mut uniform = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut normal = move || {
        let (a, b) = (uniform().max(1e-300), uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos()
    };
    let basis = KlemsBasis::full();
    let mut draws = Vec::new();
    for _ in 0..runs {
        let reference = 1.0 + reference_error * normal();
        let mut points = Vec::new();
        for k in 0..6 {
            let t = 7.5 + 15.0 * k as f64;
            let n = (360.0 * t.to_radians().sin() / 15.0).round() as usize;
            for j in 0..n {
                points.push(ScanPoint {
                    theta_out_deg: 180.0 - t,
                    phi_out_deg: (j as f64 + 0.5) * 360.0 / n as f64,
                    bsdf_per_sr: 0.1 * (1.0 + 0.02 * normal()) * reference,
                    xz_per_sr: None,
                });
            }
        }
        let mut metadata = vec![
            ("noise_relative".to_string(), "0.02".to_string()),
            ("noise_floor_per_sr".to_string(), "0".to_string()),
        ];
        if reference_error > 0.0 {
            metadata.push((
                "reference_relative_error".into(),
                format!("{reference_error:e}"),
            ));
        }
        let scan = IncidentScan {
            component: Component::InteriorToExterior,
            theta_in_deg: 0.0,
            phi_in_deg: 0.0,
            band: Default::default(),
            colorimetry: Colorimetry::CieY,
            points,
            metadata,
            repairs: Repairs::default(),
            partial: false,
        };
        let (model, _) = fit(&set(vec![scan]), &FitSettings::default()).unwrap();
        let u = &model.uncertainty[0];
        let b = model
            .interpolant(Component::InteriorToExterior)
            .unwrap()
            .blend(&Direction::FRONT_NORMAL);
        // The patches' relative noise, against the model's 0.1 / sr everywhere.
        let relative = u.sigma_per_sr.iter().map(|s| *s as f64 / 0.1).collect();
        draws.push((
            b.residual_total + b.peak_fraction,
            u.total_sigma as f64,
            uncertainty::ScanUncertainty::patches_in_quadrature(&u.sigma_per_sr, &basis) as f64,
            relative,
        ));
    }
    draws
}

/// The draws' totals' standard deviation and the means of the estimates.
fn scatter_and_estimates(draws: &[Draw]) -> (f64, f64, f64) {
    let n = draws.len() as f64;
    let mean = draws.iter().map(|d| d.0).sum::<f64>() / n;
    let scatter = (draws.iter().map(|d| (d.0 - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let estimated = draws.iter().map(|d| d.1).sum::<f64>() / n;
    let in_quadrature = draws.iter().map(|d| d.2).sum::<f64>() / n;
    (scatter, estimated, in_quadrature)
}

/// A Lambertian read on a sparse grid, from seed to seed: how far its model's total scatters
/// against the noise the fit estimates for it.
#[test]
fn the_totals_noise_counts_each_reading_once_over_the_patches_it_reaches() {
    let (scatter, estimated, in_quadrature) = scatter_and_estimates(&lambertian_draws(40, 0.0));
    eprintln!(
        "total's noise: scatter {scatter:.3e}, estimated {estimated:.3e}, patches in quadrature {in_quadrature:.3e}"
    );
    // 40 runs know a standard deviation to about 11 %.
    assert!(
        (estimated / scatter - 1.0).abs() < 0.3,
        "estimated {estimated:.2e}, scatter {scatter:.2e}"
    );
    assert!(
        in_quadrature < 0.8 * scatter,
        "in quadrature {in_quadrature:.2e}, scatter {scatter:.2e}"
    );
}

/// The same Lambertian with every draw's readings divided by a beam reference off by 1 % (one
/// standard deviation): its totals scatter by that 1 % on top of the readings' own noise, four
/// times as much, and the estimate, told the reference's error, says so, in the totals and in
/// each patch.
#[test]
fn a_stated_reference_error_scales_the_totals_and_the_patches_noise() {
    let (with, without) = (lambertian_draws(40, 0.01), lambertian_draws(40, 0.0));
    let (scatter, estimated, _) = scatter_and_estimates(&with);
    let (scatter_without, ..) = scatter_and_estimates(&without);
    eprintln!(
        "total's noise with a 1 % reference: scatter {scatter:.3e}, estimated {estimated:.3e} \
         (without it: scatter {scatter_without:.3e})"
    );
    assert!(
        scatter > 3.0 * scatter_without,
        "{scatter:.2e} against {scatter_without:.2e}"
    );
    assert!(
        (estimated / scatter - 1.0).abs() < 0.3,
        "estimated {estimated:.2e}, scatter {scatter:.2e}"
    );
    // Per patch, the mean variance over the draws grows by the reference's 1 % squared.
    let mean_variance = |draws: &[Draw], o: usize| {
        draws.iter().map(|d| d.3[o].powi(2)).sum::<f64>() / draws.len() as f64
    };
    for o in 0..with[0].3.len() {
        let added = (mean_variance(&with, o) - mean_variance(&without, o)).sqrt();
        assert!((added / 0.01 - 1.0).abs() < 0.1, "patch {o}: {added:.2e}");
    }
}

/// The reference's error at a sub-degree peak (sigma 0.85 degrees, through the weave at 0 and
/// 30 degrees): the peak's patch gains 1 % of its mean, the peak's flux there counted whole;
/// a few quadrature points over the patch would miss the peak or land on its centre.
#[test]
fn a_reference_error_scales_a_peaks_patch_by_the_flux_it_holds() {
    let basis = KlemsBasis::full();
    for theta in [0.0, 30.0] {
        let inc = Direction::from_angles_deg(theta, 0.0).unwrap();
        let plain = scan(
            Component::InteriorToExterior,
            theta,
            0.0,
            &fabric,
            Some(inc.through()),
        );
        let mut stated = plain.clone();
        stated
            .metadata
            .push(("reference_relative_error".into(), "0.01".into()));
        let (with, _) = fit(&set(vec![stated]), &FitSettings::default()).unwrap();
        let (without, _) = fit(&set(vec![plain]), &FitSettings::default()).unwrap();
        let o = basis.exit_patch(&inc.through()).0;
        let sigma = |m: &Model| m.uncertainty[0].sigma_per_sr[o] as f64;
        let added = (sigma(&with).powi(2) - sigma(&without).powi(2)).sqrt();
        // The sample's own mean over the patch, on a quadrature fine beside the peak.
        let truth: f64 =
            crate::klems::patch_quadrature(&basis, crate::klems::PatchIndex(o), 40, Side::Back)
                .iter()
                .map(|(d, w)| w * fabric(&inc, d))
                .sum();
        eprintln!(
            "theta {theta}: patch {o}, added {added:.4e} /sr, 1 % of the mean {:.4e}",
            0.01 * truth
        );
        assert!(
            (added / (0.01 * truth) - 1.0).abs() < 0.1,
            "theta {theta}: added {added:.3e} against {:.3e}",
            0.01 * truth
        );
    }
}
