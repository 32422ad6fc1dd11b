//! Adaptive scans of the virtual samples: the scan engine's steering (`fit::adaptive::steer`)
//! after a coarser first pass and a smaller peak refinement, against today's fixed plan
//! (5-degree first pass, 31 x 31 refinement): readings, instrument time (the virtual scan's
//! time model) and the errors of the Klems tables and the k = 6 trees against the truth, with
//! the lab's noise and without it (the same exits, read exactly); error against instrument
//! time for both plans; a scene profile's incidences scanned adaptively; and the fewest
//! readings any placement needs to reach the fixed plan's noise, with what reading them costs.

use gonio_core::component::Component;
use gonio_core::fit::adaptive::STEERED_POINT_COST;
use gonio_core::fit::{FitSettings, Model, fit};
use gonio_core::geom::{Direction, Side};
use gonio_core::klems::{KlemsBasis, KlemsMatrix, KlemsSettings, generate_klems};
use gonio_core::measure::MeasurementSet;
use gonio_core::scene::{PlanSettings, Scene, propose_plan};
use gonio_core::ttree::{TensorTree, TreeSettings, generate_tree};
use gonio_drivers::gonio::kinematics::from_angles_deg;
use gonio_drivers::gonio::scan::{
    Adaptive, Refinement, first_pass_samples, in_region, refinement_pass,
};
use gonio_sim::virtual_sample::plan::{
    DETECTOR_DEG_PER_S, SECONDS_PER_INCIDENCE, SECONDS_PER_READING, SET_NAMES, ScanTime,
    VirtualScan, named_set, scan_sample_timed,
};
use gonio_sim::virtual_sample::truth::{
    equal_area_raster, score_klems, score_totals, true_klems, true_total, true_totals_at_incidences,
};
use gonio_sim::virtual_sample::*;

const COMPONENTS: [Component; 2] = [Component::InteriorToExterior, Component::InteriorReflection];
/// Incidences this far from the normal are the plans' own range; the files' errors are judged
/// within it.
const MEASURED_THETA_DEG: f64 = 75.0;

struct Outcome {
    time: ScanTime,
    /// Per component, the largest in-range total error of its Klems table...
    klems: Vec<f64>,
    /// ...of its k = 6 tree...
    tree: Vec<f64>,
    /// ...and of its Klems table fitted from the same exits read without noise: what the
    /// plan's placement of its readings leaves.
    klems_noiseless: Vec<f64>,
    /// The fit's largest estimated error of a hemispherical total.
    estimated: f64,
    /// Readings per incidence (both components).
    per_incidence: Vec<usize>,
    model: Model,
}

/// A sample's truth for its files of some components, computed once for every plan scored
/// against it: per component, the Klems table and the totals at the judging incidences.
struct Truth {
    components: Vec<Component>,
    klems: Vec<KlemsMatrix>,
    totals: Vec<Vec<(Direction, f64)>>,
}

impl Truth {
    fn of(sample: &RollerShadeFabric, components: &[Component]) -> Truth {
        let basis = KlemsBasis::full();
        Truth {
            components: components.to_vec(),
            klems: components
                .iter()
                .map(|&c| true_klems(sample, c, &basis))
                .collect(),
            totals: components
                .iter()
                .map(|&c| true_totals_at_incidences(sample, c))
                .collect(),
        }
    }

    /// Per component, the largest in-range total error of the model's Klems table.
    fn klems_errors(&self, model: &Model) -> Vec<f64> {
        let basis = KlemsBasis::full();
        self.components
            .iter()
            .zip(&self.klems)
            .map(|(&c, truth)| {
                let (k, _) = generate_klems(
                    model.interpolant(c).unwrap(),
                    &basis,
                    &KlemsSettings::default(),
                );
                score_klems(&k, truth, MEASURED_THETA_DEG).max_total_error_in_range
            })
            .collect()
    }

    /// Per component, the largest in-range total error of the model's k = 6 tree.
    fn tree_errors(&self, model: &Model) -> Vec<f64> {
        self.components
            .iter()
            .zip(&self.totals)
            .map(|(&c, truth)| {
                let t = tree_of(model, c);
                score_totals(truth, |i| t.hemispherical_total(i), MEASURED_THETA_DEG).0
            })
            .collect()
    }
}

/// The model's k = 6 tree of component `c`.
fn tree_of(model: &Model, c: Component) -> TensorTree {
    let settings = TreeSettings {
        log2_res: 6,
        ..TreeSettings::default()
    };
    generate_tree(model.interpolant(c).unwrap(), &settings).0
}

/// The same readings, each the sample's value as the detector sees it without noise.
fn read_exactly(sample: &RollerShadeFabric, set: &MeasurementSet) -> MeasurementSet {
    let mut exact = set.clone();
    for s in &mut exact.scans {
        let inc = Direction::from_angles_deg(s.theta_in_deg, s.phi_in_deg).unwrap();
        for p in &mut s.points {
            let exit = Direction::from_angles_deg(p.theta_out_deg, p.phi_out_deg).unwrap();
            p.bsdf_per_sr = sample.measured_per_sr(s.component, &inc, &exit);
        }
    }
    exact
}

/// Scans and fits `plan`; with `truth` (of the plan's components), scores its files.
fn run(sample: &RollerShadeFabric, plan: &VirtualScan, truth: Option<&Truth>) -> Outcome {
    let (set, time) = scan_sample_timed(sample, plan);
    let (model, reports) = fit(&set, &FitSettings::default()).unwrap();
    let (klems, tree, klems_noiseless) = match truth {
        Some(truth) => {
            assert_eq!(truth.components, plan.components);
            let exact = fit(&read_exactly(sample, &set), &FitSettings::default()).unwrap();
            (
                truth.klems_errors(&model),
                truth.tree_errors(&model),
                truth.klems_errors(&exact.0),
            )
        }
        None => Default::default(),
    };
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
        tree,
        klems_noiseless,
        estimated,
        per_incidence,
        model,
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
        None,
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
        None,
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
        "| set | plan | readings | instrument h | Klems max dT tf / rf | k = 6 tree max dT tf / rf | Klems without noise tf / rf | estimated (fit, largest) |"
    );
    eprintln!("|---|---|---:|---:|---|---|---|---:|");
    for name in SET_NAMES {
        let (sample, fixed) = named_set(name, COMPONENTS.to_vec()).unwrap();
        let truth = Truth::of(&sample, &COMPONENTS);
        let f = run(&sample, &fixed, Some(&truth));
        // Steered to the fixed plan's own estimate, with at most half its readings; and the
        // same half spent whatever the estimate (what half the readings buy), in batches of
        // 64: a scan that spends its budget need not stop to estimate often, and the larger
        // the batch, the shorter the detector's path per reading.
        let most = f.time.readings / (2 * f.per_incidence.len());
        let a = run(
            &sample,
            &adaptive(fixed.clone(), sample.beam_fwhm_deg, f.estimated, most, 16),
            Some(&truth),
        );
        let half = run(
            &sample,
            &adaptive(fixed, sample.beam_fwhm_deg, 0.0, most, 64),
            Some(&truth),
        );
        let pair = |v: &[f64]| format!("{:.4} / {:.4}", v[0], v[1]);
        for (plan, o) in [
            ("fixed", &f),
            ("adaptive", &a),
            ("adaptive, half spent", &half),
        ] {
            eprintln!(
                "| {name} | {plan} | {} | {:.2} | {} | {} | {} | {:.4} |",
                o.time.readings,
                o.time.seconds / 3600.0,
                pair(&o.klems),
                pair(&o.tree),
                pair(&o.klems_noiseless),
                o.estimated
            );
        }
        assert!(a.time.readings <= half.time.readings, "{name}");
        assert!(2 * half.time.readings <= f.time.readings, "{name}");
        // The transmission trees' errors are where the incidences are interpolated, for every
        // plan alike: half the readings keep them.
        assert!(
            half.tree[0] <= 1.25 * f.tree[0] + 2e-4,
            "{name}: tree {:?} against {:?}",
            half.tree,
            f.tree
        );
        // Where the fixed plan's placement leaves the error (the fine weave's star arms, 0.6
        // degrees wide between 5-degree rings), half the readings, placed, leave less.
        if name.starts_with("narrow") {
            assert!(
                half.klems_noiseless[0] < f.klems_noiseless[0],
                "{name}: {:?} against {:?}",
                half.klems_noiseless,
                f.klems_noiseless
            );
        }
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

/// The incidences a scene needs (the south office's: 23 of the 41-direction plan's), each
/// scanned adaptively: the two savings multiply. Judged where the scene's sun is, by the k = 6
/// trees' totals of light from outside.
#[test]
fn a_scene_profile_and_adaptive_steering_multiply_their_savings() {
    let outside = vec![Component::ExteriorToInterior, Component::ExteriorReflection];
    let sample = RollerShadeFabric::with_star(StarSymmetry::Anisotropic);
    let full = VirtualScan::anisotropic41(outside.clone(), sample.beam_fwhm_deg);
    let scene = Scene::from_toml_str(include_str!("../../docs/scenes/south-office.toml")).unwrap();
    let proposal = propose_plan(
        &scene,
        Side::Back,
        &PlanSettings {
            theta_step_deg: Some(15.0),
            ..PlanSettings::default()
        },
        &[],
    )
    .unwrap();
    let mut for_scene = full.clone();
    for_scene.plan.incident = proposal.incident_deg.clone();
    // Every 8th of the scene's sun directions the plans measure within (the rest are
    // extrapolated by every plan alike).
    let limit = MEASURED_THETA_DEG.to_radians().cos() - 1e-9;
    let suns: Vec<Direction> = scene
        .incident_directions(outside[0])
        .into_iter()
        .filter(|d| d.abs_cos_theta() >= limit)
        .step_by(8)
        .collect();
    let truth: Vec<Vec<(Direction, f64)>> = outside
        .iter()
        .map(|&c| {
            suns.iter()
                .map(|d| (*d, true_total(&sample, c, d)))
                .collect()
        })
        .collect();
    let at_the_suns = |plan: &VirtualScan| {
        let o = run(&sample, plan, None);
        let errors: Vec<f64> = outside
            .iter()
            .zip(&truth)
            .map(|(&c, truth)| {
                let t = tree_of(&o.model, c);
                score_totals(truth, |d| t.hemispherical_total(d), MEASURED_THETA_DEG).0
            })
            .collect();
        (o, errors)
    };
    let (f, f_err) = at_the_suns(&full);
    let most = f.time.readings / (2 * f.per_incidence.len());
    let (s, s_err) = at_the_suns(&for_scene);
    let (a, a_err) = at_the_suns(&adaptive(for_scene, sample.beam_fwhm_deg, 0.0, most, 64));
    eprintln!(
        "{} sun directions within {MEASURED_THETA_DEG} deg judged",
        suns.len()
    );
    eprintln!(
        "| plan | incidences | readings | instrument h | k = 6 tree max dT tb / rb at the suns |"
    );
    eprintln!("|---|---:|---:|---:|---|");
    for (plan, o, e) in [
        ("fixed, 41 incidences", &f, &f_err),
        ("fixed, the scene's", &s, &s_err),
        ("adaptive (half spent), the scene's", &a, &a_err),
    ] {
        eprintln!(
            "| {plan} | {} | {} | {:.2} | {:.4} / {:.4} |",
            o.per_incidence.len(),
            o.time.readings,
            o.time.seconds / 3600.0,
            e[0],
            e[1]
        );
    }
    assert!(s.per_incidence.len() < f.per_incidence.len());
    assert!(a.time.seconds < s.time.seconds && s.time.seconds < f.time.seconds);
    // Where the sun is, the scene's plans hold the full plan's errors.
    for e in [&s_err, &a_err] {
        for (got, full) in e.iter().zip(&f_err) {
            assert!(*got <= 1.25 * full + 1e-4, "{e:?} against {f_err:?}");
        }
    }
}

/// Error against instrument time, both plans: today's fixed plan with coarser first passes
/// (its own way to spend less time), and adaptive plans spending smaller budgets.
#[test]
fn error_against_instrument_time_for_both_plans() {
    eprintln!(
        "| set | plan | readings | instrument h | Klems max dT tf / rf | k = 6 tree max dT tf / rf |"
    );
    eprintln!("|---|---|---:|---:|---|---|");
    let mut costs = Vec::new();
    for name in ["iso6", "glossy6", "narrow6"] {
        let (sample, fixed) = named_set(name, COMPONENTS.to_vec()).unwrap();
        let truth = Truth::of(&sample, &COMPONENTS);
        let f = run(&sample, &fixed, Some(&truth));
        let per_incidence = f.time.readings / f.per_incidence.len();
        let mut rows = vec![("fixed, 5-degree first pass".to_string(), f)];
        for step in [7.5, 10.0] {
            let o = run(&sample, &fixed.clone().with_step_deg(step), Some(&truth));
            rows.push((format!("fixed, {step}-degree first pass"), o));
        }
        // 35 % of the readings take about half the time (the steered ones cost their moves).
        for pct in [35, 50] {
            let plan = adaptive(
                fixed.clone(),
                sample.beam_fwhm_deg,
                0.0,
                per_incidence * pct / 100,
                64,
            );
            rows.push((
                format!("adaptive, {pct} % of the readings"),
                run(&sample, &plan, Some(&truth)),
            ));
        }
        let pair = |v: &[f64]| format!("{:.4} / {:.4}", v[0], v[1]);
        for (plan, o) in &rows {
            eprintln!(
                "| {name} | {plan} | {} | {:.2} | {} | {} |",
                o.time.readings,
                o.time.seconds / 3600.0,
                pair(&o.klems),
                pair(&o.tree)
            );
        }
        // In no more time than today's plan at a 10-degree first pass, the adaptive one's
        // worse Klems total is the better.
        let worst = |o: &Outcome| o.klems.iter().copied().fold(0.0, f64::max);
        let (coarse, steered) = (&rows[2].1, &rows[3].1);
        assert!(steered.time.seconds <= coarse.time.seconds, "{name}");
        assert!(
            worst(steered) < worst(coarse),
            "{name}: {:?} against {:?}",
            steered.klems,
            coarse.klems
        );
        // The dry run books a steered point as STEERED_POINT_COST of the instrument's average
        // point: the readings the 50 % budget adds to the 35 % one (steered, after the same
        // first pass) cost no more than that against the fixed plan's average.
        let (low, high, today) = (&rows[3].1, &rows[4].1, &rows[0].1);
        let steered_s = (high.time.seconds - low.time.seconds)
            / (high.time.readings - low.time.readings) as f64;
        let average_s = today.time.seconds / today.time.readings as f64;
        costs.push(format!(
            "{name}: a steered reading takes {steered_s:.2} s, the fixed plan's average {average_s:.2} s"
        ));
        assert!(
            steered_s <= STEERED_POINT_COST * average_s,
            "{name}: {steered_s} s against {average_s} s"
        );
    }
    for c in costs {
        eprintln!("{c}");
    }
}

/// Per side, what the noise alone asks of any placement: `integral` of |cos theta| times the
/// reading's noise (`sqrt(v)`, v = (relative f)^2 + floor^2) over the exit hemisphere, and
/// `root` of the square root of that integrand, on a 600 x 600 equal-area raster of what the
/// detector reads (the beam's spot resolved: 0.27-degree cells); `inside` the part of
/// `integral` over the exits `within` says.
struct NoiseIntegrals {
    integral: f64,
    root: f64,
    inside: f64,
}

fn noise_integrals(
    sample: &RollerShadeFabric,
    c: Component,
    inc: &Direction,
    noise: impl Fn(f64) -> f64,
    within: impl Fn(&Direction) -> bool,
) -> NoiseIntegrals {
    let (mut integral, mut root, mut inside) = (0.0, 0.0, 0.0);
    let cell_sr = equal_area_raster(600, c.exit_side(), |exit, cos| {
        let g = cos * noise(sample.measured_per_sr(c, inc, exit)).sqrt();
        integral += g;
        root += g.sqrt();
        if within(exit) {
            inside += g;
        }
    });
    NoiseIntegrals {
        integral: integral * cell_sr,
        root: root * cell_sr,
        inside: inside * cell_sr,
    }
}

/// Beardwood-Halton-Hammersley: the shortest path through n random points of density rho is
/// about this times the integral of sqrt(rho) (a square lattice's path: 1.0 times).
const RANDOM_PATH_CONSTANT: f64 = 0.7124;

/// The fewest readings any placement needs to reach the fixed plan's noise in each total, and
/// what reading them costs. A total estimated linearly from readings (as the fit's interpolant
/// and quadrature estimate it) weighs reading i by w_i, about |cos theta| over the readings'
/// density there; whatever the placement, sum w_i sqrt(v_i) is then the integral of
/// |cos theta| sqrt(v), so by Cauchy-Schwarz n readings leave a variance sum w_i^2 v_i of at
/// least that integral squared over n, reached with readings as dense as |cos theta| sqrt(v).
/// Reaching the fixed plan's variance V (its own quadrature's: the first pass outside the
/// refined square and the square's samples, as `hemispherical_total` weighs them) takes at
/// least integral^2 / V readings. Read at 0.5 s each, with the detector's shortest path
/// through points of that density estimated as 0.7124 sqrt(n) times the integral of
/// sqrt(density / n) (Beardwood-Halton-Hammersley, random points; a lattice's path is about
/// 1 / 0.7124 longer), against half the fixed plan's readings and time; and how many of the
/// fewest lie in the fixed plan's refined squares, against the squares' readings.
#[test]
fn the_fewest_readings_any_placement_needs_for_the_fixed_plans_noise() {
    eprintln!(
        "| set | incidence | fixed readings tf / rf | fixed sd of the total tf / rf | fewest readings tf / rf | in the refined squares: fixed, fewest | fewest / half the fixed readings | fewest: read, + path (estimate) / half the fixed time |"
    );
    eprintln!("|---|---|---|---|---|---|---:|---|");
    let mut summary = Vec::new();
    for name in SET_NAMES {
        let (sample, fixed) = named_set(name, COMPONENTS.to_vec()).unwrap();
        let (rel, floor) = (fixed.noise_relative, fixed.noise_floor_per_sr);
        let noise = |f: f64| (rel * f).powi(2) + floor * floor;
        let refinement = fixed.plan.refinement.clone().unwrap();
        // Sums over the set's incidences: fewest readings, half the fixed ones; reading time,
        // path time (estimate), half the fixed time.
        let (mut fewest, mut half, mut read_s, mut path_s, mut half_s) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(t, p) in &fixed.plan.incident {
            let inc = Direction::from_angles_deg(t, p).unwrap();
            let exact = |e: &nalgebra::UnitVector3<f64>| {
                let d = Direction::from_xyz(e.x, e.y, e.z)?;
                let c = component_between(&inc, &d)?;
                let k = COMPONENTS.iter().position(|x| *x == c)?;
                (d.abs_cos_theta() >= 1e-3).then(|| (k, sample.measured_per_sr(c, &inc, &d)))
            };
            let samples = first_pass_samples(&fixed.plan, from_angles_deg(t, p));
            let first: Vec<_> = samples
                .iter()
                .filter_map(|s| exact(&s.exit).map(|(_, f)| (s.exit, f)))
                .collect();
            let pass = refinement_pass(&fixed.plan, &first).unwrap();
            let in_a_square = |d: nalgebra::UnitVector3<f64>| {
                pass.peaks.iter().any(|c| in_region(*c, d, &refinement))
            };
            let (mut n, mut in_squares, mut variance) = ([0usize; 2], [0usize; 2], [0.0f64; 2]);
            let refined = pass.patches.iter().flatten().map(|s| (s, true));
            for (s, in_square) in samples.iter().map(|s| (s, false)).chain(refined) {
                let Some((k, f)) = exact(&s.exit) else {
                    continue;
                };
                n[k] += 1;
                in_squares[k] += usize::from(in_square);
                // A first-pass cell inside a square is replaced by the square's samples.
                if in_square || !in_a_square(s.exit) {
                    variance[k] += (s.exit.z.abs() * s.solid_angle_sr).powi(2) * noise(f);
                }
            }
            let (mut need, mut need_in_squares) = ([0.0; 2], [0.0; 2]);
            let mut path_deg = 0.0;
            for (k, &c) in COMPONENTS.iter().enumerate() {
                let m = noise_integrals(&sample, c, &inc, noise, |d| {
                    in_a_square(nalgebra::UnitVector3::new_normalize(d.vector()))
                });
                need[k] = m.integral * m.integral / variance[k];
                need_in_squares[k] = need[k] * m.inside / m.integral;
                // The fixed plan is one placement: it cannot need fewer than the bound.
                assert!(
                    need[k] <= n[k] as f64,
                    "{name} {t} {p} {c:?}: {} > {}",
                    need[k],
                    n[k]
                );
                // Density n g / integral over the side, g = |cos| sqrt(v).
                path_deg += RANDOM_PATH_CONSTANT * (need[k] / m.integral).sqrt() * m.root;
            }
            let mut one = fixed.clone();
            one.plan.incident = vec![(t, p)];
            let fixed_s = scan_sample_timed(&sample, &one).1.seconds;
            let reading = SECONDS_PER_INCIDENCE + SECONDS_PER_READING * (need[0] + need[1]);
            let path = path_deg.to_degrees() / DETECTOR_DEG_PER_S;
            fewest += need[0] + need[1];
            half += (n[0] + n[1]) as f64 / 2.0;
            read_s += reading;
            path_s += path;
            half_s += fixed_s / 2.0;
            if fixed.plan.incident.len() <= 6 {
                eprintln!(
                    "| {name} | {t:.0}, {p:.0} | {} / {} | {:.5} / {:.5} | {:.0} / {:.0} | {} / {}, {:.0} / {:.0} | {:.2} | {:.0} s, {:.0} s / {:.0} s |",
                    n[0],
                    n[1],
                    variance[0].sqrt(),
                    variance[1].sqrt(),
                    need[0],
                    need[1],
                    in_squares[0],
                    in_squares[1],
                    need_in_squares[0],
                    need_in_squares[1],
                    (need[0] + need[1]) / ((n[0] + n[1]) as f64 / 2.0),
                    reading,
                    reading + path,
                    fixed_s / 2.0
                );
            }
        }
        summary.push(format!(
            "| {name} | {:.2} | {:.2} | {:.2} | {:.2} |",
            fewest / half,
            read_s / half_s,
            (read_s + path_s) / half_s,
            (read_s + path_s / RANDOM_PATH_CONSTANT) / half_s
        ));
    }
    eprintln!(
        "| set | fewest / half the fixed readings | reading them / half the fixed time | with the path through random points | through a lattice |"
    );
    eprintln!("|---|---:|---:|---:|---:|");
    for s in summary {
        eprintln!("{s}");
    }
}
