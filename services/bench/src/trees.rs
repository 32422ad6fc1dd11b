//! The tensor-tree part of `gonio bench`: `gonio ttree` beside Radiance's bsdf2ttree on the
//! same fit inputs, both scored against the virtual sample's truth: totals per incidence, the
//! through component as Radiance's aBSDF would extract it, file size, time and memory.

use crate::timing::timed;
use anyhow::{Context, bail};
use gonio_core::component::Component;
use gonio_core::geom::Direction;
use gonio_core::peak::{ComponentView, analyse_through};

use gonio_core::xml::{ScatteringData, read_bsdf_xml};
use gonio_sim::virtual_sample::AnalyticBsdf;
use gonio_sim::virtual_sample::truth::true_total;
use std::path::Path;
use std::process::Command;

/// One tree file scored.
#[derive(Debug, Clone)]
pub struct TreeRow {
    pub set: String,
    pub tool: &'static str,
    pub log2_res: u8,
    pub seconds: f64,
    pub rss_mib: Option<f64>,
    pub bytes: u64,
    pub values: usize,
    /// Per component: largest |total - truth| for theta <= 75 deg and beyond.
    pub totals: Vec<(Component, f64, f64)>,
    /// Incidences with a true through component >= 0.0005, how many aBSDF extracts, and the
    /// largest relative error of what it extracts against the truth at the incidence and at
    /// the incidence of the file's cell.
    pub through: (usize, usize, f64, f64),
}

/// Incidences on the incident side of `c`: theta 0 to 85 by 5 deg, azimuths by 30 deg.
fn incidences(c: Component) -> Vec<Direction> {
    let side = c.incident_side();
    let mut out = Vec::new();
    for t in (0..=17).map(|i| i as f64 * 5.0) {
        for p in (0..12).map(|i| i as f64 * 30.0) {
            if t == 0.0 && p > 0.0 {
                continue;
            }
            let d = Direction::from_angles_deg(t, p).expect("in range");
            out.push(if d.side() == Some(side) {
                d
            } else {
                d.flip_side()
            });
        }
    }
    out
}

/// Scores a tree file against the truth.
pub fn score(
    (set, tool, log2_res): (&str, &'static str, u8),
    xml: &Path,
    timing: (f64, Option<f64>),
    sample: &dyn AnalyticBsdf,
    components: [Component; 2],
    through_incidences: &[Direction],
) -> anyhow::Result<TreeRow> {
    let text = std::fs::read_to_string(xml).with_context(|| format!("{}", xml.display()))?;
    let doc = read_bsdf_xml(&text).with_context(|| format!("{}", xml.display()))?;
    let mut totals = Vec::new();
    let mut values = 0;
    for c in components {
        let Some(ScatteringData::Tree(t)) = doc.block("Visible", c).map(|b| &b.data) else {
            bail!("{}: no Visible {c} tree", xml.display());
        };
        values += t.leaf_and_value_counts().1;
        let (mut inr, mut beyond) = (0.0f64, 0.0f64);
        for inc in incidences(c) {
            let e = (t.hemispherical_total(&inc) - true_total(sample, c, &inc)).abs();
            if inc.abs_cos_theta() >= 75f64.to_radians().cos() - 1e-12 {
                inr = inr.max(e);
            } else {
                beyond = beyond.max(e);
            }
        }
        totals.push((c, inr, beyond));
    }
    let tf = components[0];
    let view = ComponentView::of(&doc, tf).with_context(|| format!("no {tf}"))?;
    let (mut expected, mut extracted, mut worst, mut worst_at_cell) = (0, 0, 0.0f64, 0.0f64);
    for inc in through_incidences {
        let want = sample.specular_fraction(tf, inc);
        if want < 0.0005 {
            continue;
        }
        expected += 1;
        if let Some(got) = analyse_through(&view, inc).through {
            extracted += 1;
            worst = worst.max((got / want - 1.0).abs());
            // The file holds the value of its cell's own incidence.
            let at_cell = sample.specular_fraction(tf, &view.sampled_incidence(inc));
            worst_at_cell = worst_at_cell.max((got / at_cell - 1.0).abs());
        }
    }
    Ok(TreeRow {
        set: set.into(),
        tool,
        log2_res,
        seconds: timing.0,
        rss_mib: timing.1,
        bytes: std::fs::metadata(xml)?.len(),
        values,
        totals,
        through: (expected, extracted, worst, worst_at_cell),
    })
}

/// `gonio ttree` on a model, timed.
pub fn run_gonio(
    gonio: &Path,
    model: &Path,
    k: u8,
    scene: Option<&Path>,
    out: &Path,
) -> anyhow::Result<(f64, Option<f64>)> {
    let mut cmd = Command::new(gonio);
    cmd.arg("ttree")
        .arg(model)
        .arg("-k")
        .arg(k.to_string())
        .arg("-o")
        .arg(out);
    if let Some(s) = scene {
        cmd.arg("--scene").arg(s).arg("--no-full-comparison");
    }
    timed(cmd, None)
}

/// Radiance's bsdf2ttree -g k on the SIR files, timed.
pub fn run_radiance(
    bin: &Path,
    path: &str,
    raypath: &str,
    sirs: &[std::path::PathBuf],
    k: u8,
    out: &Path,
) -> anyhow::Result<(f64, Option<f64>)> {
    let mut cmd = Command::new(bin.join("bsdf2ttree"));
    cmd.arg("-g")
        .arg(k.to_string())
        .args(sirs)
        .env("PATH", path)
        .env("RAYPATH", raypath);
    timed(cmd, Some(out))
}

/// The Markdown table of tree rows.
pub fn table(rows: &[TreeRow]) -> String {
    use std::fmt::Write as _;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| set | tool | k | seconds | peak MiB | file MB | values | max dT transmission, in range / beyond | max dT reflection, in range / beyond | through extracted | through max rel. error at the incidence / at its cell |"
    );
    let _ = writeln!(md, "|---|---|---:|---:|---:|---:|---:|---|---|---:|---:|");
    for r in rows {
        let t = |i: usize| {
            r.totals
                .get(i)
                .map_or("-".into(), |x: &(Component, f64, f64)| {
                    format!("{} {:.4} / {:.4}", x.0.radiance_name(), x.1, x.2)
                })
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.2} | {} | {:.2} | {} | {} | {} | {} of {} | {} |",
            r.set,
            r.tool,
            r.log2_res,
            r.seconds,
            r.rss_mib.map_or("-".into(), |m| format!("{m:.1}")),
            r.bytes as f64 / 1e6,
            r.values,
            t(0),
            t(1),
            r.through.1,
            r.through.0,
            if r.through.1 > 0 {
                format!(
                    "{:.1} % / {:.1} %",
                    100.0 * r.through.2,
                    100.0 * r.through.3
                )
            } else {
                "-".into()
            }
        );
    }
    md
}
