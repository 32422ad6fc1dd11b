//! The bench suite behind `gonio bench`: error against run time on virtual samples whose BSDF is known, with
//! Radiance's pabopto2bsdf + bsdf2klems (from the pyradiance wheel) side by side in the same
//! run, on the same pab-opto files, scored against the same truth.
//!
//! Both tools run as processes under /usr/bin/time, so the wall time and the peak resident
//! memory include reading the files, as a user would see them.

use anyhow::{Context, bail};
use clap::Args;
use gonio_core::component::Component;
use gonio_core::fit::{FitSettings, fit};
use gonio_core::geom::Direction;
use gonio_core::klems::{KlemsBasis, KlemsMatrix, KlemsSettings, generate_klems};
use gonio_core::pabopto::ValueFormat;
use gonio_core::xml::{ScatteringData, read_bsdf_xml};
use gonio_sim::virtual_sample::plan::{
    SET_NAMES, VirtualScan, named_set, scan_sample, write_pabopto_set,
};
use gonio_sim::virtual_sample::truth::{
    KlemsScore, score_klems, true_klems, true_totals_at_incidences,
};
use gonio_sim::virtual_sample::{AnalyticBsdf, RollerShadeFabric};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Instant;

use crate::timing::timed;
use crate::trees as bench_trees;

/// Benchmark fit + Klems against the truth of virtual fabrics, optionally side by side with
/// Radiance, and sweep gonio's accuracy settings.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Sets to run: iso6 (isotropic fabric, 6 incidences), quad21 (quadrilateral star, 21),
    /// aniso41 (anisotropic star, 41), glossy6 (glossy reflection, no star, 6), narrow6 and
    /// narrow41 (star arms five times narrower, 6 and 41); NAME:STEP for a first pass of STEP
    /// degrees (default 5), e.g. glossy6:1.5.
    #[arg(long, value_delimiter = ',', default_value = "iso6,quad21,aniso41")]
    sets: Vec<String>,
    /// Run Radiance's pabopto2bsdf + bsdf2klems on the same files (needs the pyradiance wheel:
    /// scripts/install-oracles.sh).
    #[arg(long)]
    radiance: bool,
    /// Sweep gonio's accuracy settings (raster size, quadrature tolerance) on the first set.
    #[arg(long)]
    sweep: bool,
    /// Working folder for the scans and the tables (kept for inspection).
    #[arg(long, default_value = "target/bench")]
    dir: PathBuf,
    /// Also write the Markdown tables to this file.
    #[arg(long)]
    markdown: Option<PathBuf>,
    /// Also build tensor trees at these k with `gonio ttree` (e.g. 6,7).
    #[arg(long, value_delimiter = ',')]
    ttree: Vec<u8>,
    /// With --radiance, run bsdf2ttree -g k at these k (it takes minutes per set at k = 6).
    #[arg(long, value_delimiter = ',', default_value = "6")]
    radiance_ttree: Vec<u8>,
    /// Measure and build tb and rb (light from outside) instead of tf and rf.
    #[arg(long)]
    exterior: bool,
    /// Build the trees with this scene profile (`gonio ttree --scene`).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// With --radiance and --ttree, leave out Radiance's bsdf2klems (minutes per set).
    #[arg(long)]
    trees_only: bool,
    /// With --radiance, also run Radiance at other settings, one change at a time:
    /// `bsdf2klems -n 4096` (four times the default samples per patch pair), and
    /// `pabopto2bsdf -g A` (drops the readings nearer grazing than the most grazing
    /// incidence; on scans to 75 degrees that is the 75-90 degree exit ring, and its flux with
    /// it: docs/BENCHMARKS.md).
    #[arg(long)]
    radiance_careful: bool,
}

/// `bsdf2klems -n` of the careful run (Radiance's default is 1024).
const CAREFUL_KLEMS_SAMPLES: &str = "4096";

/// Runs pabopto2bsdf (with `extra` options) on each component's files into
/// `dir/PREFIXtf.sir` etc.: the SIR files, the seconds spent and the largest peak MiB.
fn run_pabopto(
    bin: &Path,
    (path, raypath): (&str, &str),
    files: &[(Component, Vec<PathBuf>)],
    dir: &Path,
    (prefix, extra): (&str, &[&str]),
) -> anyhow::Result<(Vec<PathBuf>, f64, f64)> {
    let mut sirs = Vec::new();
    let (mut t_p, mut m_p) = (0.0, 0.0f64);
    for (c, f) in files {
        let sir = dir.join(format!("{prefix}{}.sir", c.radiance_name()));
        let mut cmd = Command::new(bin.join("pabopto2bsdf"));
        cmd.arg("-n")
            .arg("2")
            .args(extra)
            .args(f)
            .env("PATH", path)
            .env("RAYPATH", raypath);
        let (t, m) = timed(cmd, Some(&sir))?;
        t_p += t;
        m_p = m_p.max(m.unwrap_or(0.0));
        sirs.push(sir);
    }
    Ok((sirs, t_p, m_p))
}

const COMPONENTS: [Component; 2] = [Component::InteriorToExterior, Component::InteriorReflection];
/// With --exterior: light from outside, as the sun of a scene profile.
const EXTERIOR_COMPONENTS: [Component; 2] =
    [Component::ExteriorToInterior, Component::ExteriorReflection];

/// A named set: a virtual sample and how it is scanned. `NAME:STEP` scans it with a first pass
/// of STEP degrees instead of the default 5 (e.g. `glossy6:1.5`, a dense grid).
fn set_of(
    name: &str,
    components: [Component; 2],
) -> anyhow::Result<(RollerShadeFabric, VirtualScan)> {
    let comps = components.to_vec();
    let (base, step) = match name.split_once(':') {
        None => (name, None),
        Some((b, s)) => (
            b,
            Some(
                s.parse::<f64>()
                    .ok()
                    .filter(|s| (0.5..=15.0).contains(s))
                    .with_context(|| {
                        format!("set {name:?}: the step after ':' is 0.5 to 15 degrees")
                    })?,
            ),
        ),
    };
    let (sample, mut plan) = named_set(base, comps).with_context(|| {
        format!(
            "unknown set {base:?}: {} (with :STEP for another first-pass step)",
            SET_NAMES.join(", ")
        )
    })?;
    if let Some(step) = step {
        plan = plan.with_step_deg(step);
    }
    Ok((sample, plan))
}

fn radiance_dirs() -> anyhow::Result<(PathBuf, PathBuf)> {
    let python = std::env::var("GONIO_PYTHON").unwrap_or_else(|_| "python3".into());
    let out = Command::new(python)
        .args([
            "-c",
            "import pyradiance, os; print(os.path.dirname(pyradiance.__file__))",
        ])
        .output()?;
    if !out.status.success() {
        bail!("the pyradiance wheel is not installed: run scripts/install-oracles.sh");
    }
    let root = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    Ok((root.join("bin"), root.join("lib")))
}

fn klems_of(xml: &Path, c: Component) -> anyhow::Result<KlemsMatrix> {
    let doc = read_bsdf_xml(&std::fs::read_to_string(xml)?)
        .with_context(|| format!("{}", xml.display()))?;
    match doc.block("Visible", c).map(|b| &b.data) {
        Some(ScatteringData::Klems(m)) => Ok(m.clone()),
        _ => bail!("{}: no Visible {c} Klems block", xml.display()),
    }
}

#[derive(Serialize)]
struct Row {
    set: String,
    tool: &'static str,
    seconds: f64,
    stages: String,
    rss_mib: Option<f64>,
    scores: Vec<(Component, KlemsScore, Option<f64>)>,
}

/// With `json`, the tables' rows go to stdout as one JSON document (the tables as Markdown in it)
/// instead of the tables.
pub fn run(args: BenchArgs, json: bool) -> anyhow::Result<ExitCode> {
    let gonio = std::env::current_exe()?;
    let basis = KlemsBasis::full();
    let mut rows: Vec<Row> = Vec::new();
    let mut tree_rows: Vec<bench_trees::TreeRow> = Vec::new();
    let components = if args.exterior {
        EXTERIOR_COMPONENTS
    } else {
        COMPONENTS
    };
    let radiance = if args.radiance {
        Some(radiance_dirs()?)
    } else {
        None
    };
    // The through component of every tree is asked of Radiance's own renderer when it is here.
    let renderer = radiance.as_ref().map(|(bin, lib)| bench_trees::Renderer {
        bin: bin.clone(),
        raypath: format!(".:{}", lib.display()),
    });
    // One step per set, the stage running in its message; on stderr, drawn only on a terminal.
    let bar = indicatif::ProgressBar::new(args.sets.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:24} {pos}/{len} sets {elapsed} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    for (i, name) in args.sets.iter().enumerate() {
        bar.set_position(i as u64);
        bar.set_message(format!("{name}: scanning"));
        let (sample, plan) = set_of(name, components)?;
        let dir = args.dir.join(name.replace(':', "-step"));
        let _ = std::fs::remove_dir_all(&dir);
        let set = scan_sample(&sample, &plan);
        let mut files: Vec<(Component, Vec<PathBuf>)> = Vec::new();
        for c in components {
            let sub = gonio_core::measure::MeasurementSet {
                sample_name: set.sample_name.clone(),
                scans: set
                    .scans
                    .iter()
                    .filter(|s| s.component == c)
                    .cloned()
                    .collect(),
            };
            files.push((
                c,
                write_pabopto_set(&sub, &dir.join(c.radiance_name()), ValueFormat::Bsdf)?,
            ));
        }
        let truths: Vec<(Component, KlemsMatrix)> = components
            .iter()
            .map(|&c| (c, true_klems(&sample, c, &basis)))
            .collect();
        // The trees' totals are judged at the same incidences for every tree of the set.
        let tree_truths: Vec<(Component, Vec<(Direction, f64)>)> = if args.ttree.is_empty() {
            Vec::new()
        } else {
            components
                .iter()
                .map(|&c| (c, true_totals_at_incidences(&sample, c)))
                .collect()
        };
        bar.suspend(|| {
            eprintln!(
                "{name}: {} scans, {} readings",
                set.scans.len(),
                set.point_count()
            )
        });
        bar.set_message(format!("{name}: gonio fit and Klems"));

        // gonio: fit, then Klems, as two processes.
        let model = dir.join("model.gmod");
        let report = dir.join("fit.json");
        let xml = dir.join("gonio.xml");
        let mut fit_cmd = Command::new(&gonio);
        fit_cmd
            .arg("fit")
            .args(files.iter().flat_map(|(_, f)| f.iter()))
            .arg("-o")
            .arg(&model)
            .arg("--report")
            .arg(&report);
        let (t_fit, m_fit) = timed(fit_cmd, None)?;
        let mut k_cmd = Command::new(&gonio);
        k_cmd.arg("klems").arg(&model).arg("-o").arg(&xml);
        let (t_k, m_k) = timed(k_cmd, None)?;
        let fit_reports: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&report)?)?;
        let mut scores = Vec::new();
        for (c, truth) in &truths {
            let s = score_klems(&klems_of(&xml, *c)?, truth, 75.0);
            // Direct-direct fraction at each measured incidence, against the truth.
            let direct = fit_reports
                .as_array()
                .and_then(|a| {
                    a.iter()
                        .find(|r| r["component"] == serde_json::to_value(c).unwrap())
                })
                .map(|r| {
                    r["scans"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .filter_map(|s| {
                            let inc = Direction::from_angles_deg(
                                s["theta_in_deg"].as_f64()?,
                                s["phi_in_deg"].as_f64()?,
                            )
                            .ok()?;
                            let want = sample.specular_fraction(*c, &inc);
                            (want > 0.0).then(|| {
                                (s["peak_fraction"].as_f64().unwrap_or(0.0) / want - 1.0).abs()
                            })
                        })
                        .fold(0.0, f64::max)
                });
            scores.push((*c, s, direct.filter(|_| c.is_transmission())));
        }
        let through_incidences: Vec<Direction> = set
            .scans
            .iter()
            .filter(|s| s.component == components[0])
            .filter_map(|s| s.incident().ok())
            .collect();
        for &k in &args.ttree {
            bar.set_message(format!("{name}: gonio tree k = {k}"));
            let out = dir.join(format!("gonio-k{k}.xml"));
            let timing = bench_trees::run_gonio(&gonio, &model, k, args.scene.as_deref(), &out)?;
            let mut row = bench_trees::score(
                (name, "gonio", k),
                &out,
                timing,
                &sample,
                &tree_truths,
                &through_incidences,
                renderer.as_ref(),
            )?;
            row.against_model = bench_trees::against_model(&out.with_extension("json"))?;
            tree_rows.push(row);
        }
        rows.push(Row {
            set: name.clone(),
            tool: "gonio",
            seconds: t_fit + t_k,
            stages: format!("fit {t_fit:.2} + klems {t_k:.2}"),
            rss_mib: m_fit.zip(m_k).map(|(a, b)| a.max(b)),
            scores,
        });

        if let Some((bin, lib)) = &radiance {
            let path = format!(
                "{}:{}",
                bin.display(),
                std::env::var("PATH").unwrap_or_default()
            );
            let raypath = format!(".:{}", lib.display());
            bar.set_message(format!("{name}: Radiance"));
            let (sirs, t_p, m_p) = run_pabopto(bin, (&path, &raypath), &files, &dir, ("", &[]))?;
            if !args.ttree.is_empty() {
                for &k in &args.radiance_ttree {
                    let out = dir.join(format!("radiance-k{k}.xml"));
                    let (t, m) = bench_trees::run_radiance(bin, &path, &raypath, &sirs, k, &out)?;
                    tree_rows.push(bench_trees::score(
                        (name, "Radiance", k),
                        &out,
                        // pabopto2bsdf is part of Radiance's path to a tree as to a Klems table.
                        (t_p + t, Some(m_p.max(m.unwrap_or(0.0)))),
                        &sample,
                        &tree_truths,
                        &through_incidences,
                        renderer.as_ref(),
                    )?);
                }
            }
            if args.trees_only && !args.ttree.is_empty() {
                bar.suspend(|| eprintln!("{name}: done"));
                continue;
            }
            // bsdf2klems (with `extra` options) on SIR files, scored as a row of `tool`.
            let klems_row = |tool: &'static str,
                             (sirs, t_p, m_p): (&[PathBuf], f64, f64),
                             extra: &[&str],
                             out: &str|
             -> anyhow::Result<Row> {
                let rxml = dir.join(out);
                let mut cmd = Command::new(bin.join("bsdf2klems"));
                cmd.args(extra)
                    .args(sirs)
                    .env("PATH", &path)
                    .env("RAYPATH", &raypath);
                let (t_b, m_b) = timed(cmd, Some(&rxml))?;
                let scores = truths
                    .iter()
                    .map(|(c, t)| Ok((*c, score_klems(&klems_of(&rxml, *c)?, t, 75.0), None)))
                    .collect::<anyhow::Result<Vec<_>>>()?;
                Ok(Row {
                    set: name.clone(),
                    tool,
                    seconds: t_p + t_b,
                    stages: format!("pabopto2bsdf {t_p:.2} + bsdf2klems {t_b:.2}"),
                    rss_mib: Some(m_p.max(m_b.unwrap_or(0.0))),
                    scores,
                })
            };
            rows.push(klems_row(
                "Radiance",
                (&sirs, t_p, m_p),
                &[],
                "radiance.xml",
            )?);
            if args.radiance_careful {
                bar.set_message(format!(
                    "{name}: Radiance, bsdf2klems -n {CAREFUL_KLEMS_SAMPLES}"
                ));
                rows.push(klems_row(
                    "Radiance -n 4096",
                    (&sirs, t_p, m_p),
                    &["-n", CAREFUL_KLEMS_SAMPLES],
                    "radiance-n4096.xml",
                )?);
                bar.set_message(format!("{name}: Radiance, pabopto2bsdf -g A"));
                let (sirs, t_p, m_p) = run_pabopto(
                    bin,
                    (&path, &raypath),
                    &files,
                    &dir,
                    ("grazing-", &["-g", "A"]),
                )?;
                rows.push(klems_row(
                    "Radiance -g A",
                    (&sirs, t_p, m_p),
                    &[],
                    "radiance-gA.xml",
                )?);
            }
        }
        bar.suspend(|| eprintln!("{name}: done"));
    }
    bar.finish_and_clear();

    let mut md = String::new();
    let _ = writeln!(
        md,
        "| set | tool | seconds | stages (s) | peak MiB | component | max dT in range | max dT beyond | mean dT | mean patch L1 | direct-direct max rel. error |"
    );
    let _ = writeln!(md, "|---|---|---:|---|---:|---|---:|---:|---:|---:|---:|");
    for r in &rows {
        for (c, s, direct) in &r.scores {
            let _ = writeln!(
                md,
                "| {} | {} | {:.2} | {} | {} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {} |",
                r.set,
                r.tool,
                r.seconds,
                r.stages,
                r.rss_mib.map_or("-".into(), |m| format!("{m:.1}")),
                c.radiance_name(),
                s.max_total_error_in_range,
                s.max_total_error_beyond,
                s.mean_total_error,
                s.mean_patch_l1,
                direct.map_or("-".into(), |d| format!("{:.2} %", 100.0 * d))
            );
        }
    }
    if rows.iter().any(|r| r.tool == "Radiance") {
        let _ = writeln!(
            md,
            "\n| set | speed-up (Radiance s / gonio s) | in-range dT ratio tf (gonio / Radiance) | in-range dT ratio rf |"
        );
        let _ = writeln!(md, "|---|---:|---:|---:|");
        for g in rows.iter().filter(|r| r.tool == "gonio") {
            if let Some(rad) = rows.iter().find(|r| r.tool == "Radiance" && r.set == g.set) {
                let ratio = |k: usize| {
                    g.scores[k].1.max_total_error_in_range
                        / rad.scores[k].1.max_total_error_in_range.max(1e-12)
                };
                let _ = writeln!(
                    md,
                    "| {} | {:.0}x | {:.2} | {:.2} |",
                    g.set,
                    rad.seconds / g.seconds,
                    ratio(0),
                    ratio(1)
                );
            }
        }
    }
    if !tree_rows.is_empty() {
        let _ = writeln!(md, "\n{}", bench_trees::table(&tree_rows));
        let _ = writeln!(md, "\n{}", bench_trees::model_table(&tree_rows));
    }
    if args.sweep {
        let _ = writeln!(
            md,
            "\n{}",
            sweep(args.sets.first().map(String::as_str).unwrap_or("iso6"))?
        );
    }
    if json {
        let doc = serde_json::json!({"klems": rows, "trees": tree_rows, "markdown": md});
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        print!("{md}");
    }
    if let Some(p) = &args.markdown {
        std::fs::write(p, &md).with_context(|| format!("{}: cannot write", p.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}

/// gonio's error against run time over its accuracy settings, in process.
fn sweep(name: &str) -> anyhow::Result<String> {
    let (sample, plan) = set_of(name, COMPONENTS)?;
    let set = scan_sample(&sample, &plan);
    let basis = KlemsBasis::full();
    let c = Component::InteriorToExterior;
    let truth = true_klems(&sample, c, &basis);
    let mut md = String::new();
    let _ = writeln!(md, "Sweep on {name}, component tf:\n");
    let _ = writeln!(
        md,
        "| raster | flux tolerance | fit s | Klems s | max dT in range | mean dT | mean patch L1 |"
    );
    let _ = writeln!(md, "|---:|---:|---:|---:|---:|---:|---:|");
    for grid_n in [64usize, 128, 256] {
        let t0 = Instant::now();
        let (model, _) = fit(
            &set,
            &FitSettings {
                grid_n,
                holdout_every: 0,
                ..FitSettings::default()
            },
        )?;
        let t_fit = t0.elapsed().as_secs_f64();
        let it = model.interpolant(c).context("tf interpolant")?;
        for tol in [1e-3, 2e-4, 5e-5] {
            let t1 = Instant::now();
            let (m, _) = generate_klems(
                it,
                &basis,
                &KlemsSettings {
                    flux_tolerance: tol,
                    ..KlemsSettings::default()
                },
            );
            let t_k = t1.elapsed().as_secs_f64();
            let s = score_klems(&m, &truth, 75.0);
            let _ = writeln!(
                md,
                "| {grid_n} | {tol:.0e} | {t_fit:.3} | {t_k:.3} | {:.4} | {:.4} | {:.4} |",
                s.max_total_error_in_range, s.mean_total_error, s.mean_patch_l1
            );
        }
    }
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_set_is_a_sample_and_the_scan_engine_s_plan_at_its_step() {
        let (glossy, dense) = set_of("glossy6:1.5", COMPONENTS).unwrap();
        assert_eq!(glossy, RollerShadeFabric::glossy());
        assert_eq!(dense.plan.step_deg, 1.5);
        assert_eq!(dense.plan.incident.len(), 6);
        // The refinement resolves the sample's own beam (1 degree for the glossy fabric).
        let r = dense.plan.refinement.as_ref().unwrap();
        assert!((r.step_deg - 0.2).abs() < 1e-12, "{r:?}");
        let (_, sparse) = set_of("glossy6", COMPONENTS).unwrap();
        assert_eq!(sparse.plan.step_deg, VirtualScan::DEFAULT_STEP_DEG);
        assert_eq!(
            set_of("aniso41", COMPONENTS).unwrap().1.plan.incident.len(),
            41
        );
        for bad in ["glossy6:0.1", "glossy6:x", "mirror3"] {
            assert!(set_of(bad, COMPONENTS).is_err(), "{bad}");
        }
    }
}
