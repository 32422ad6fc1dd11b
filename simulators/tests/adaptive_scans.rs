//! Adaptive scans of the virtual samples: the scan engine's steering (`fit::adaptive::steer`)
//! after a coarser first pass and a smaller peak refinement, against today's fixed plan
//! (5-degree first pass, 31 x 31 refinement): readings, instrument time (the virtual scan's
//! time model) and the Klems tables' errors against the truth.

use gonio_core::component::Component;
use gonio_core::fit::{FitSettings, fit};
use gonio_core::klems::{KlemsBasis, KlemsSettings, generate_klems};
use gonio_drivers::gonio::scan::{Adaptive, Refinement};
use gonio_sim::virtual_sample::plan::{ScanTime, VirtualScan, named_set, scan_sample_timed};
use gonio_sim::virtual_sample::truth::{score_klems, true_klems};
use gonio_sim::virtual_sample::*;

const COMPONENTS: [Component; 2] = [Component::InteriorToExterior, Component::InteriorReflection];

struct Outcome {
    time: ScanTime,
    /// Per component, the largest in-range total error of its Klems table.
    klems: Vec<f64>,
    /// The fit's largest estimated error of a hemispherical total.
    estimated: f64,
    /// Readings per incidence (both components).
    per_incidence: Vec<usize>,
}

fn run(sample: &RollerShadeFabric, plan: &VirtualScan) -> Outcome {
    let (set, time) = scan_sample_timed(sample, plan);
    let (model, reports) = fit(&set, &FitSettings::default()).unwrap();
    let basis = KlemsBasis::full();
    let klems = COMPONENTS
        .iter()
        .map(|&c| {
            let (k, _) = generate_klems(
                model.interpolant(c).unwrap(),
                &basis,
                &KlemsSettings::default(),
            );
            score_klems(&k, &true_klems(sample, c, &basis), 75.0).max_total_error_in_range
        })
        .collect();
    let estimated = reports
        .iter()
        .flat_map(|r| r.scans.iter().filter_map(|s| s.total_error_estimate))
        .fold(0.0, f64::max);
    let per_incidence = plan
        .plan
        .incident
        .iter()
        .map(|&(t, p)| {
            set.scans
                .iter()
                .filter(|s| {
                    (s.theta_in_deg - t).abs() < 1e-9 && (s.phi_in_deg - p).abs() < 1e-9
                        || (t == 0.0 && s.theta_in_deg == 0.0)
                })
                .map(|s| s.points.len())
                .sum()
        })
        .collect();
    Outcome {
        time,
        klems,
        estimated,
        per_incidence,
    }
}

/// The fixed plan made adaptive: a 10-degree first pass, a refinement of half the fixed one's
/// width at a quarter of the beam, then steering to `target_error` or `max_points`, `batch`
/// readings between estimates.
fn adaptive(
    mut plan: VirtualScan,
    beam_fwhm_deg: f64,
    target_error: f64,
    max_points: usize,
    batch: usize,
) -> VirtualScan {
    plan.plan.step_deg = 10.0;
    plan.plan.refinement = Some(Refinement {
        step_deg: beam_fwhm_deg / 4.0,
        radius_deg: 2.0 * beam_fwhm_deg,
        ..Refinement::default()
    });
    plan.plan.adaptive = Some(Adaptive {
        target_error,
        max_points,
        batch,
    });
    plan
}

#[test]
fn an_adaptive_scan_stops_at_its_target_or_its_budget() {
    let sample = RollerShadeFabric::with_star(StarSymmetry::Isotropic);
    let fixed = VirtualScan::isotropic6(COMPONENTS.to_vec(), sample.beam_fwhm_deg);
    // A target the coarse first pass misses and steering reaches: it stops short of the budget.
    let budget = 3000;
    let met = run(
        &sample,
        &adaptive(fixed.clone(), sample.beam_fwhm_deg, 1.5e-3, budget, 16),
    );
    assert!(
        met.per_incidence.iter().all(|&n| n < budget),
        "{:?}",
        met.per_incidence
    );
    assert!(
        met.estimated < 1.5 * 1.5e-3,
        "the fit's estimate {:.2e}",
        met.estimated
    );
    // One it cannot reach: every incidence spends its budget (the steering's proposals are
    // all readable on a virtual sample).
    let spent = run(
        &sample,
        &adaptive(fixed, sample.beam_fwhm_deg, 1e-6, 900, 16),
    );
    assert!(
        spent.per_incidence.iter().all(|&n| n == 900),
        "{:?}",
        spent.per_incidence
    );
    assert!(
        spent.estimated < met.estimated,
        "{} {}",
        spent.estimated,
        met.estimated
    );
}

#[test]
fn adaptive_and_fixed_plans_side_by_side() {
    eprintln!(
        "| set | plan | readings | instrument h | Klems max dT tf / rf in range | estimated (fit, largest) |"
    );
    eprintln!("|---|---|---:|---:|---|---:|");
    for name in ["iso6", "glossy6", "narrow6"] {
        let (sample, fixed) = named_set(name, COMPONENTS.to_vec()).unwrap();
        let f = run(&sample, &fixed);
        // Steered to the fixed plan's own estimate, with at most half its readings; and the
        // same half spent whatever the estimate (what half the readings buy), in batches of
        // 64: a scan that spends its budget need not stop to estimate often, and the larger
        // the batch, the shorter the detector's path per reading.
        let most = f.time.readings / (2 * f.per_incidence.len());
        let a = run(
            &sample,
            &adaptive(fixed.clone(), sample.beam_fwhm_deg, f.estimated, most, 16),
        );
        let half = run(
            &sample,
            &adaptive(fixed, sample.beam_fwhm_deg, 0.0, most, 64),
        );
        for (plan, o) in [
            ("fixed", &f),
            ("adaptive", &a),
            ("adaptive, half spent", &half),
        ] {
            eprintln!(
                "| {name} | {plan} | {} | {:.2} | {:.4} / {:.4} | {:.4} |",
                o.time.readings,
                o.time.seconds / 3600.0,
                o.klems[0],
                o.klems[1],
                o.estimated
            );
        }
        assert!(a.time.readings <= half.time.readings, "{name}");
        assert!(2 * half.time.readings <= f.time.readings, "{name}");
        // Each plan's fit says how wrong it is: the true error of its Klems totals stays
        // within twice the largest estimate (the estimates' own test holds them closer).
        for o in [&f, &a, &half] {
            assert!(
                o.klems
                    .iter()
                    .all(|&e| e < 2.0 * o.estimated.max(1e-4) + 1e-3),
                "{name}: {:?} against {}",
                o.klems,
                o.estimated
            );
        }
    }
}
