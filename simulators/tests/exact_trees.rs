//! Tensor trees from fits of the virtual samples, judged against the model they were built
//! from: every incident cell's total (the model's mean over the cell) and the exit
//! distribution's L1 error as k grows.

use gonio_core::component::Component;
use gonio_core::fit::symmetry::Symmetry;
use gonio_core::fit::{FitSettings, Model, fit};
use gonio_core::peak::{ComponentView, analyse_through};
use gonio_core::ttree::generate::{
    compare_cell_totals, compare_with_interpolant, judging_incidences,
};
use gonio_core::ttree::{TreeSettings, generate_tree};
use gonio_sim::virtual_sample::plan::{VirtualScan, scan_sample};
use gonio_sim::virtual_sample::*;

const TF: Component = Component::InteriorToExterior;
const RF: Component = Component::InteriorReflection;

/// Per-cell totals within this of the model's (relative), every component, at every k.
const CELL_TOTAL_TOLERANCE: f64 = 1e-3;
/// L1 at k + 1 may exceed L1 at k by this much (flux): what the judging incidences' own
/// rounding moves (a through peak drawn in one cell sits on one side of a comparison box's
/// edge at every k).
const L1_SLACK: f64 = 2e-4;

fn model_of(sample: &RollerShadeFabric, plan: &VirtualScan, symmetry: Option<Symmetry>) -> Model {
    let set = scan_sample(sample, plan);
    fit(
        &set,
        &FitSettings {
            symmetry,
            ..FitSettings::default()
        },
    )
    .unwrap()
    .0
}

/// Builds every component's tree at each k and checks totals and L1 against the model, then
/// hands each tree to `also`; prints the table (component, k, largest cell error, mean L1,
/// values, builds).
fn check(
    name: &str,
    model: &Model,
    ks: std::ops::RangeInclusive<u8>,
    mut also: impl FnMut(&gonio_core::fit::Interpolant, u8, &gonio_core::ttree::TensorTree),
) {
    let mut table = Vec::new();
    for interp in &model.interpolants {
        let judged = |t| judging_incidences(interp, t);
        let mut last_l1: Option<(u8, f64)> = None;
        for k in ks.clone() {
            let settings = TreeSettings {
                log2_res: k,
                ..TreeSettings::default()
            };
            let (tree, stats) = generate_tree(interp, &settings);
            let cells = compare_cell_totals(&tree, interp, k);
            let worst = cells
                .iter()
                .max_by(|a, b| a.relative().total_cmp(&b.relative()))
                .expect("cells");
            let errors = compare_with_interpolant(&tree, interp, &judged(tree.rank()));
            let l1 = errors.iter().map(|e| e.l1_flux).sum::<f64>() / errors.len() as f64;
            table.push(format!(
                "{} k={k}: cell total {:.2e} (before correction {:.2e}), L1 {l1:.4}, {} values, {} builds",
                interp.component,
                worst.relative(),
                stats.cell_total_error_before,
                stats.values,
                stats.builds
            ));
            assert!(
                worst.relative() <= CELL_TOTAL_TOLERANCE,
                "{name} {} k = {k}: cell total {worst:?}\n{}",
                interp.component,
                table.join("\n")
            );
            if let Some((pk, pl1)) = last_l1 {
                assert!(
                    l1 <= pl1 + L1_SLACK,
                    "{name} {}: L1 {l1} at k = {k} above {pl1} at k = {pk}\n{}",
                    interp.component,
                    table.join("\n")
                );
            }
            last_l1 = Some((k, l1));
            also(interp, k, &tree);
        }
    }
    eprintln!("{name}\n{}", table.join("\n"));
}

#[test]
fn isotropic_trees_hold_every_cell_total_and_refine_with_k() {
    // The fabric with its isotropic star, the glossy fabric (lobes on reflection and
    // transmission) and the narrow star, each on the scan engine's pattern with a dense and a
    // sparse first pass.
    let samples = [
        (
            "fabric",
            RollerShadeFabric::with_star(StarSymmetry::Isotropic),
        ),
        ("glossy", RollerShadeFabric::glossy()),
        (
            "narrow",
            RollerShadeFabric::narrow_star(StarSymmetry::Isotropic),
        ),
    ];
    for (name, sample) in &samples {
        for step in [1.5, 5.0] {
            let plan =
                VirtualScan::isotropic6(vec![TF, RF], sample.beam_fwhm_deg).with_step_deg(step);
            let model = model_of(sample, &plan, None);
            check(
                &format!("{name} on {step} degrees"),
                &model,
                3..=9,
                |_, _, _| {},
            );
        }
    }
}

#[test]
fn anisotropic_trees_hold_every_cell_total_and_refine_with_k() {
    // Rank 4: 41 incidences of the anisotropic star, to k = 7 (a full rank-4 tree at k = 8 is
    // tens of millions of values; scenes build those, on the cells they reach).
    let sample = RollerShadeFabric::with_star(StarSymmetry::Anisotropic);
    let plan = VirtualScan::anisotropic41(vec![TF, RF], sample.beam_fwhm_deg);
    let model = model_of(&sample, &plan, Some(Symmetry::Anisotropic));
    // The correction leaves the peak alone: at k = 6 and 7 (where a cell's own values are
    // fewest), what aBSDF extracts at each measured incidence is the model's direct-direct
    // fraction at the incidence of the cell it reads, within 5 %.
    check("anisotropic star", &model, 3..=7, |interp, k, tree| {
        if interp.component != TF || k < 6 {
            return;
        }
        let view = ComponentView::Tree(tree);
        // The measured incidences come first among the judging ones.
        let measured = judging_incidences(interp, tree.rank());
        for inc in measured.into_iter().take(interp.scans.len()) {
            let cell = view.sampled_incidence(&inc);
            let want = interp.blend(&cell).peak_fraction;
            let got = analyse_through(&view, &inc).through.unwrap_or(0.0);
            assert!(
                (got - want).abs() <= 0.05 * want,
                "k = {k}, incidence {:.1}/{:.1}: through {got} against {want}",
                inc.theta_deg(),
                inc.phi_deg()
            );
        }
    });
}
