//! The fit's error estimates against the true error, on every virtual sample of the bench (the
//! isotropic, quadrilateral and anisotropic stars, the glossy fabric, the narrow stars on 6 and
//! 41 incidences), each with lobes on reflection and transmission.
//!
//! At every measured incidence the model's mean over each Klems full exit patch is set against
//! the sample's own (its smooth part by quadrature, its delta in the patch it falls in), and the
//! model's hemispherical total against the true total. An estimate is a standard deviation of
//! the error, so it is judged as one: over a sample's patches (as flux, the mean times the
//! patch's projected solid angle) and over its incidences, the root mean square of the
//! estimates against the root mean square of the true errors, over several draws of the noise.

use gonio_core::component::Component;
use gonio_core::fit::uncertainty::ScanUncertainty;
use gonio_core::fit::{FitSettings, Interpolant, fit};
use gonio_core::geom::Direction;
use gonio_core::klems::{KlemsBasis, PatchIndex, patch_quadrature};
use gonio_sim::virtual_sample::plan::{SET_NAMES, VirtualScan, named_set, scan_sample};
use gonio_sim::virtual_sample::truth::true_total;
use gonio_sim::virtual_sample::*;

/// How far the estimates' root mean square may be from the true errors', either way.
const FACTOR: f64 = 1.5;

/// Quadrature points per dimension of a patch.
const QUADRATURE: usize = 8;

/// The model's and the sample's means over exit patch `o` at a measured incidence: the smooth
/// parts by quadrature, each peak (the model's fitted one, the sample's delta) in its patch.
fn patch_means(
    it: &Interpolant,
    sample: &dyn AnalyticBsdf,
    incident: &Direction,
    basis: &KlemsBasis,
    o: usize,
) -> (f64, f64) {
    let c = it.component;
    let b = it.blend(incident);
    let pts = patch_quadrature(basis, PatchIndex(o), QUADRATURE, c.exit_side());
    let mut model: f64 = pts
        .iter()
        .map(|(d, w)| w * it.residual_raw(&b, d) * b.residual_scale)
        .sum();
    let mut truth: f64 = pts
        .iter()
        .map(|(d, w)| w * sample.smooth_per_sr(c, incident, d))
        .sum();
    let lambda = basis.lambda_sr(PatchIndex(o));
    if basis.exit_patch(&b.specular).0 == o {
        model += b.peak_fraction / lambda;
    }
    let delta = sample.specular_fraction(c, incident);
    let s = if c.is_transmission() {
        incident.through()
    } else {
        incident.mirror()
    };
    if delta > 0.0 && basis.exit_patch(&s).0 == o {
        truth += delta / lambda;
    }
    (model, truth)
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

struct Judged {
    name: &'static str,
    patches: (f64, f64),
    totals: (f64, f64),
}

/// The lab's noise drawn from these seeds: a sample of six incidences has twelve totals, whose
/// root mean square alone is known to about 20 %; four draws know it to about 10 %.
const SEEDS: [u64; 4] = [2021, 1, 2, 3];

fn judge(name: &'static str, sample: &RollerShadeFabric, plan: &VirtualScan) -> Judged {
    let basis = KlemsBasis::full();
    let lambdas = basis.lambdas_sr();
    let (mut est_patch, mut true_patch, mut est_total, mut true_total_err) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for seed in SEEDS {
        let set = scan_sample(
            sample,
            &VirtualScan {
                seed,
                ..plan.clone()
            },
        );
        let (model, _) = fit(&set, &FitSettings::default()).unwrap();
        assert_eq!(model.uncertainty.len(), set.scans.len(), "{name}");
        for u in &model.uncertainty {
            let u: &ScanUncertainty = u;
            let it = model.interpolant_in(u.band, u.component).unwrap();
            let b = it.blend(&u.incident);
            for (o, lambda) in lambdas.iter().enumerate() {
                let (m, t) = patch_means(it, sample, &u.incident, &basis, o);
                true_patch.push((m - t) * lambda);
                est_patch.push(u.patch_error_per_sr(o) * lambda);
            }
            let model_total = b.residual_total + b.peak_fraction;
            true_total_err.push(model_total - true_total(sample, u.component, &u.incident));
            est_total.push(u.total_error(&basis));
        }
    }
    Judged {
        name,
        patches: (rms(&est_patch), rms(&true_patch)),
        totals: (rms(&est_total), rms(&true_total_err)),
    }
}

const COMPONENTS: [Component; 2] = [Component::InteriorToExterior, Component::InteriorReflection];

#[test]
fn estimated_errors_agree_with_the_true_errors_on_every_virtual_sample() {
    let mut rows = Vec::new();
    for name in SET_NAMES {
        let (sample, plan) = named_set(name, COMPONENTS.to_vec()).unwrap();
        rows.push(judge(name, &sample, &plan));
    }
    eprintln!(
        "| sample | patch flux error, estimated | true | ratio | total error, estimated | true | ratio |"
    );
    eprintln!("|---|---:|---:|---:|---:|---:|---:|");
    for r in &rows {
        eprintln!(
            "| {} | {:.2e} | {:.2e} | {:.2} | {:.2e} | {:.2e} | {:.2} |",
            r.name,
            r.patches.0,
            r.patches.1,
            r.patches.0 / r.patches.1,
            r.totals.0,
            r.totals.1,
            r.totals.0 / r.totals.1
        );
    }
    for r in &rows {
        for (what, (est, truth)) in [("patches", r.patches), ("totals", r.totals)] {
            let ratio = est / truth;
            assert!(
                (1.0 / FACTOR..=FACTOR).contains(&ratio),
                "{}: {what}: estimated {est:.3e} against true {truth:.3e} (x {ratio:.2})",
                r.name
            );
        }
    }
}

/// A calibration that read the beam several times states the relative noise alone
/// (`noise_relative`, no additive floor in 1/sr): the fit takes it, with the readings' own
/// floor. Without it, the relative part estimated from the cross-validation misses holds the
/// curvature between readings too, and reads high.
#[test]
fn a_stated_relative_noise_is_taken_as_it_is_and_an_estimated_one_reads_high() {
    let (sample, plan) = named_set("iso6", COMPONENTS.to_vec()).unwrap();
    let set = scan_sample(&sample, &plan);
    let strip = |keep_relative: bool| {
        let mut set = set.clone();
        for s in &mut set.scans {
            s.metadata.retain(|(k, _)| {
                k != "noise_floor_per_sr" && (keep_relative || k != "noise_relative")
            });
        }
        let (_, reports) = fit(&set, &FitSettings::default()).unwrap();
        reports
    };
    for (stated, estimated) in strip(true).iter().zip(&strip(false)) {
        let (s, e) = (stated.noise.unwrap(), estimated.noise.unwrap());
        assert!(s.stated && s.relative == plan.noise_relative, "{s:?}");
        assert_eq!(s.floor_per_sr, stated.floor_per_sr);
        assert!(!e.stated && e.relative > plan.noise_relative, "{e:?}");
        eprintln!(
            "{:?}: stated {:.4}, estimated from the readings {:.4}",
            stated.component, s.relative, e.relative
        );
    }
}
