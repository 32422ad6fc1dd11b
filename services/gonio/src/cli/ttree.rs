//! `gonio ttree`: a Radiance tensor-tree BSDF file from a fitted model.

use super::inputs::{MaterialArgs, load_model};
use super::output::{Output, say};
use super::{EXIT_CHECKS_FAILED, EXIT_OK, print_qa};
use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use gonio_core::component::Component;
use gonio_core::qa::{QaSettings, check_document};
use gonio_core::scene::Scene;
use gonio_core::ttree::generate::{
    IncidenceError, MAX_LOG2_RES, MIN_LOG2_RES, compare_cell_totals, compare_with_interpolant,
    judging_incidences,
};
use gonio_core::ttree::generate::{IncidentRegion, compare_trees};
use gonio_core::ttree::{PeakPlacement, TensorTree, TreeSettings, tree_document};
use gonio_core::xml::BsdfDocument;
use gonio_core::xml::{ScatteringData, write_bsdf_xml};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PeakChoice {
    /// The Gaussian integrated over the finest cells.
    Exact,
    /// Flux kept in the cells Radiance's aBSDF counts as the through peak.
    Extractable,
}

/// Build a tensor tree (TensorTree3 for isotropic models, TensorTree4 otherwise) top-down from a
/// fitted model, and write it as WINDOW BSDF XML with its QA and error report.
#[derive(Debug, Args)]
pub struct TtreeArgs {
    /// The model (`gonio fit -o model.gmod`).
    model: PathBuf,
    #[arg(short, long)]
    output: PathBuf,
    /// 2^k cells per side of each hemisphere's square at the finest level (3 to 9).
    #[arg(short, long, default_value_t = 6)]
    k: u8,
    /// Split a node where its samples deviate from their mean by more than this fraction.
    #[arg(long, default_value_t = TreeSettings::default().relative_tolerance)]
    tolerance: f64,
    /// ...plus this much BSDF (1/sr).
    #[arg(long, default_value_t = TreeSettings::default().absolute_tolerance_per_sr)]
    absolute_tolerance: f64,
    /// ...and where merging would move an incident cell's total by more than this fraction.
    /// (default 0.02 for rank 3, off for rank 4; every cell's total is made the model's after
    /// the build either way, and where that falls short by more than 0.05 % the tree is built
    /// again with the nodes over those cells held to tighter totals).
    #[arg(long)]
    total_tolerance: Option<f64>,
    /// Then merge like Radiance's `rttree_reduce -t PCT` (e.g. 90).
    #[arg(long)]
    cull_pct: Option<f64>,
    #[arg(long, value_enum, default_value = "extractable")]
    peak: PeakChoice,
    /// Only these components (rf, rb, tf, tb; comma-separated). Default: every measured one.
    #[arg(long, value_delimiter = ',')]
    components: Vec<String>,
    #[command(flatten)]
    material: MaterialArgs,
    /// A scene profile (TOML): only its components are built, and only the incident cells its
    /// directions reach (with its margin) at full resolution.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Resolution of the incident cells the scene does not reach.
    #[arg(long, default_value_t = gonio_workers::bsdf::COARSE_SCENE_K)]
    coarse_k: u8,
    /// With --scene, leave out building the full tree for comparison.
    #[arg(long)]
    no_full_comparison: bool,
    /// Write the build statistics, errors and QA report as JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
}

pub fn run(args: TtreeArgs, out: Output) -> anyhow::Result<ExitCode> {
    let t0 = Instant::now();
    if !(MIN_LOG2_RES..=MAX_LOG2_RES).contains(&args.k) {
        bail!(
            "-k {}: the resolution must be from {MIN_LOG2_RES} to {MAX_LOG2_RES}",
            args.k
        );
    }
    let model = load_model(&args.model)?;
    let mut components = Vec::new();
    for c in &args.components {
        components.push(
            Component::from_radiance_name(c)
                .with_context(|| format!("--components: {c:?} is not rf, rb, tf or tb"))?,
        );
    }
    if model
        .interpolants
        .iter()
        .all(|i| !components.is_empty() && !components.contains(&i.component))
    {
        bail!(
            "{}: the model holds none of the components asked for",
            args.model.display()
        );
    }
    let scene = match &args.scene {
        Some(p) => Some(Scene::load(p).with_context(|| format!("{}", p.display()))?),
        None => None,
    };
    if let Some(sc) = &scene {
        // The scene's components, as far as the model has them (and the user asked).
        let wanted: Vec<Component> = sc
            .components
            .iter()
            .copied()
            .filter(|c| components.is_empty() || components.contains(c))
            .collect();
        components = wanted;
        if !model
            .interpolants
            .iter()
            .any(|i| components.contains(&i.component))
        {
            bail!(
                "{}: the model holds none of the scene's components ({})",
                args.model.display(),
                sc.components
                    .iter()
                    .map(|c| c.radiance_name())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    let settings = TreeSettings {
        log2_res: args.k,
        relative_tolerance: args.tolerance,
        absolute_tolerance_per_sr: args.absolute_tolerance,
        total_tolerance: args.total_tolerance,
        cull_pct: args.cull_pct,
        peak: match args.peak {
            PeakChoice::Exact => PeakPlacement::Exact,
            PeakChoice::Extractable => PeakPlacement::Extractable,
        },
        regions: scene
            .as_ref()
            .map(|sc| IncidentRegion::of_scene(sc, &components, args.coarse_k))
            .unwrap_or_default(),
        ..TreeSettings::default()
    };
    let material = gonio_workers::bsdf::device_type_or_other(args.material.material(&model));
    let bar = (args.k >= 7)
        .then(|| super::progress::spinner(format!("building the k = {} tree", args.k)));
    let (doc, stats) = tree_document(&model, &components, &settings, material.clone());
    let built_s = t0.elapsed().as_secs_f64();
    let mut scene_report = None;
    if let (Some(sc), false) = (&scene, args.no_full_comparison) {
        let t_full = Instant::now();
        let full_settings = TreeSettings {
            regions: Vec::new(),
            ..settings.clone()
        };
        let all: Vec<Component> = model.interpolants.iter().map(|i| i.component).collect();
        if let Some(b) = &bar {
            b.set_message(format!("building the full k = {} tree to compare", args.k));
        }
        let (full, full_stats) = tree_document(&model, &all, &full_settings, material);
        if let Some(b) = &bar {
            b.finish_and_clear();
        }
        let full_s = t_full.elapsed().as_secs_f64();
        let full_values: usize = full_stats.iter().map(|s| s.values).sum();
        let values: usize = stats.iter().map(|s| s.values).sum();
        let mut per_component = Vec::new();
        for s in &stats {
            let (Some(a), Some(b)) = (tree_of(&doc, s.component), tree_of(&full, s.component))
            else {
                continue;
            };
            let dirs = sc.incident_directions(s.component);
            // At most 400 of the scene's directions, evenly through the list.
            let step = dirs.len().div_ceil(400).max(1);
            let sample: Vec<_> = dirs.iter().step_by(step).copied().collect();
            let d = compare_trees(a, b, &sample);
            let max_total = d.iter().map(|x| (x.0 - x.1).abs()).fold(0.0, f64::max);
            let max_l1 = d.iter().map(|x| x.2).fold(0.0, f64::max);
            say!(
                out,
                "  scene {:?}: {} at {} scene directions against the full tree: largest total difference {:.5}, largest L1 flux difference {:.5}; {} of the finest incident cells reached",
                sc.name,
                s.component,
                sample.len(),
                max_total,
                max_l1,
                s.incident_cells_reached.unwrap_or(0)
            );
            per_component.push(serde_json::json!({"component": s.component, "directions": sample.len(), "max_total_difference": max_total, "max_l1_flux_difference": max_l1}));
        }
        say!(
            out,
            "  scene {:?}: {} values against {} for every component in full ({:.1} % saved), built in {:.2} s against {:.2} s",
            sc.name,
            values,
            full_values,
            100.0 * (1.0 - values as f64 / full_values.max(1) as f64),
            built_s,
            full_s
        );
        scene_report = Some(
            serde_json::json!({"scene": sc.name, "values": values, "full_values": full_values, "build_s": built_s, "full_build_s": full_s, "components": per_component}),
        );
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let mut errors: Vec<(Component, Vec<IncidenceError>)> = Vec::new();
    let mut cell_errors: Vec<serde_json::Value> = Vec::new();
    // Judged on the Visible band (colour channels share its tree structure's inputs).
    for s in stats
        .iter()
        .filter(|s| s.band == gonio_core::band::SpectralBand::Visible)
    {
        let interp = model.interpolant(s.component).expect("built from it");
        let tree = tree_of(&doc, s.component).expect("built");
        let e = compare_with_interpolant(tree, interp, &judging_incidences(interp, tree.rank()));
        let cells = compare_cell_totals(tree, interp, s.log2_res);
        let worst_cell = cells
            .iter()
            .max_by(|a, b| a.relative().total_cmp(&b.relative()))
            .copied();
        let max_total = e
            .iter()
            .map(|x| (x.tree_total - x.model_total).abs())
            .fold(0.0, f64::max);
        let max_l1 = e.iter().map(|x| x.l1_flux).fold(0.0, f64::max);
        let mean_l1 = e.iter().map(|x| x.l1_flux).sum::<f64>() / e.len().max(1) as f64;
        say!(
            out,
            "{}: TensorTree{} k = {} in {:.2} s: {} leaves, {} values ({:.3} % of the dense {}), {} evaluations",
            s.component,
            s.rank,
            s.log2_res,
            s.build_s,
            s.leaves,
            s.values,
            100.0 * s.values as f64 / s.dense_values as f64,
            s.dense_values,
            s.evaluations,
        );
        say!(
            out,
            "  against the model at {} incidences: largest total error {:.5}, exit-distribution L1 flux error mean {:.4}, max {:.4}; {} incident cells carry a peak",
            e.len(),
            max_total,
            mean_l1,
            max_l1,
            s.incident_cells_with_peak
        );
        if let Some(w) = worst_cell {
            say!(
                out,
                "  incident cells (width 2^-{}): largest total error {:.3} % of the model's mean over the cell ({:.5} against {:.5} at theta {:.1}, phi {:.1}; {:.3} % before the final correction, which changed the values private to one cell by {:.1} % at most), over {} cells; built {} time(s), the nodes over {} cells held to tighter totals",
                s.log2_res,
                100.0 * w.relative(),
                w.tree_total,
                w.model_total,
                w.theta_deg,
                w.phi_deg,
                100.0 * s.cell_total_error_before,
                100.0 * s.cell_private_scale,
                cells.len(),
                s.builds,
                s.strict_cells
            );
            cell_errors.push(serde_json::json!({
                "component": s.component,
                "cells": cells.len(),
                "max_relative_error": w.relative(),
                "worst": w,
            }));
        }
        errors.push((s.component, e));
    }
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&args.output)
            .with_context(|| format!("{}: cannot create", args.output.display()))?,
    );
    write_bsdf_xml(&doc, &mut f)
        .with_context(|| format!("{}: cannot write", args.output.display()))?;
    drop(f);
    let bytes = std::fs::metadata(&args.output)?.len();
    let qa = check_document(&doc, &QaSettings::default());
    print_qa(out, &qa);
    say!(
        out,
        "wrote {} ({:.2} MB) in {:.2} s (built in {:.2} s): QA {}",
        args.output.display(),
        bytes as f64 / 1e6,
        t0.elapsed().as_secs_f64(),
        built_s,
        if qa.passed { "passed" } else { "FAILED" }
    );
    let report = serde_json::json!({
        "file": args.output,
        "file_bytes": bytes,
        "trees": stats,
        "errors": errors.iter().map(|(c, e)| serde_json::json!({"component": c, "incidences": e})).collect::<Vec<_>>(),
        "cell_totals": cell_errors,
        "qa": qa,
        "scene": scene_report,
    });
    if let Some(p) = &args.report {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    out.document(&report)?;
    Ok(ExitCode::from(if qa.passed {
        EXIT_OK
    } else {
        EXIT_CHECKS_FAILED
    }))
}

fn tree_of(doc: &BsdfDocument, c: Component) -> Option<&TensorTree> {
    match &doc.block("Visible", c)?.data {
        ScatteringData::Tree(t) => Some(t),
        _ => None,
    }
}
