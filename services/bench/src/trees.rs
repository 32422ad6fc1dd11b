//! The tensor-tree part of `gonio bench`: `gonio ttree` beside Radiance's bsdf2ttree on the
//! same fit inputs, both scored against the virtual sample's truth: totals per incidence, the
//! through component Radiance's aBSDF extracts (asked of Radiance's renderer when it is there,
//! with gonio's emulation checked against it; the emulation alone otherwise), file size, time
//! and memory.

use crate::timing::timed;
use anyhow::{Context, bail};
use gonio_core::component::Component;
use gonio_core::geom::Direction;
use gonio_core::peak::{ComponentView, analyse_through};

use gonio_core::xml::{ScatteringData, read_bsdf_xml};
use gonio_sim::virtual_sample::AnalyticBsdf;
use gonio_sim::virtual_sample::truth::score_totals;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// One tree file scored.
#[derive(Debug, Clone, serde::Serialize)]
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
    /// With the renderer: the largest |emulated - rendered| through value, and at how many
    /// incidences the two disagree on whether there is one.
    pub emulation_gap: Option<(f64, usize)>,
    /// gonio's trees against the model they were built from (`gonio ttree --report`), per
    /// component: the largest |tree total - model total| / model total over the incident cells
    /// (the model's mean over each), and the exit distribution's L1 flux error at the judging
    /// incidences, mean and max.
    pub against_model: Vec<(Component, f64, f64, f64)>,
}

/// What `gonio ttree --report` says of each tree against its model.
pub fn against_model(report: &Path) -> anyhow::Result<Vec<(Component, f64, f64, f64)>> {
    let text = std::fs::read_to_string(report).with_context(|| format!("{}", report.display()))?;
    let json: serde_json::Value = serde_json::from_str(&text)?;
    let mut out = Vec::new();
    for c in json["errors"].as_array().context("errors in the report")? {
        let component: Component = serde_json::from_value(c["component"].clone())?;
        let e = c["incidences"].as_array().context("incidences")?;
        let num = |x: &serde_json::Value, k: &str| x[k].as_f64().unwrap_or(f64::NAN);
        // The largest over the incident cells (the model's mean over each cell).
        let rel = json["cell_totals"]
            .as_array()
            .and_then(|cells| cells.iter().find(|x| x["component"] == c["component"]))
            .and_then(|x| x["max_relative_error"].as_f64())
            .context("cell_totals in the report")?;
        let l1: Vec<f64> = e.iter().map(|x| num(x, "l1_flux")).collect();
        let mean = l1.iter().sum::<f64>() / l1.len().max(1) as f64;
        out.push((component, rel, mean, l1.iter().copied().fold(0.0, f64::max)));
    }
    Ok(out)
}

/// Radiance's renderer, asked what an aBSDF material made from a file passes straight through:
/// rtrace with `-ab 0` and no light sources looks through the sample (z = 0, normal +z, up +y)
/// at a glow of radiance 1, so each view ray returns the through component aBSDF extracts, 0
/// where it extracts none.
#[derive(Debug, Clone)]
pub struct Renderer {
    pub bin: PathBuf,
    pub raypath: String,
}

impl Renderer {
    /// The through component for a view from each of `views` (front-side directions).
    pub fn through(&self, xml: &Path, views: &[Direction]) -> anyhow::Result<Vec<f64>> {
        let xml = std::fs::canonicalize(xml)?;
        let tmp = std::env::temp_dir().join(format!("gonio-through-{}", std::process::id()));
        std::fs::create_dir_all(&tmp)?;
        let scene = tmp.join("scene.rad");
        std::fs::write(
            &scene,
            format!(
                "void glow bright 0 0 4 1 1 1 0\n\
                 bright polygon backdrop 0 0 12 -1000 -1000 -50 1000 -1000 -50 1000 1000 -50 -1000 1000 -50\n\
                 void aBSDF fabric 5 {} 0 1 0 . 0 0\n\
                 fabric polygon sample 0 0 12 -100 -100 0 100 -100 0 100 100 0 -100 100 0\n",
                xml.display()
            ),
        )?;
        let octree = tmp.join("scene.oct");
        let oct = Command::new(self.bin.join("oconv"))
            .arg(&scene)
            .env("RAYPATH", &self.raypath)
            .current_dir(&tmp)
            .output()?;
        if !oct.status.success() {
            bail!("oconv: {}", String::from_utf8_lossy(&oct.stderr));
        }
        std::fs::write(&octree, oct.stdout)?;
        let mut child = Command::new(self.bin.join("rtrace"))
            .args(["-h", "-ab", "0", "-av", "0", "0", "0", "-as", "0", "-ov"])
            .arg(&octree)
            .env("RAYPATH", &self.raypath)
            .current_dir(&tmp)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()?;
        let rays: String = views
            .iter()
            .map(|d| {
                let (x, y, z) = (d.x(), d.y(), d.z().abs());
                // Twelve decimals: rtrace reads a number into a short buffer, and the digits of
                // a full-length f64 near zero would be split into two numbers.
                format!(
                    "{:.12} {:.12} {:.12} {:.12} {:.12} {:.12}\n",
                    5.0 * x,
                    5.0 * y,
                    5.0 * z,
                    -x,
                    -y,
                    -z
                )
            })
            .collect();
        child
            .stdin
            .take()
            .context("rtrace stdin")?
            .write_all(rays.as_bytes())?;
        let out = child.wait_with_output()?;
        let _ = std::fs::remove_dir_all(&tmp);
        if !out.status.success() {
            bail!("rtrace: {}", String::from_utf8_lossy(&out.stderr));
        }
        let values: Vec<f64> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| {
                l.split_whitespace()
                    .next()
                    .and_then(|v| v.parse().ok())
                    .context("an rtrace value")
            })
            .collect::<anyhow::Result<_>>()?;
        if values.len() != views.len() {
            bail!(
                "rtrace returned {} values for {} rays",
                values.len(),
                views.len()
            );
        }
        Ok(values)
    }
}

/// Scores a tree file against the truth: `true_totals` are the set's components (the
/// transmission first) with their totals at the judging incidences, computed once per set.
pub fn score(
    (set, tool, log2_res): (&str, &'static str, u8),
    xml: &Path,
    timing: (f64, Option<f64>),
    sample: &dyn AnalyticBsdf,
    true_totals: &[(Component, Vec<(Direction, f64)>)],
    through_incidences: &[Direction],
    renderer: Option<&Renderer>,
) -> anyhow::Result<TreeRow> {
    let text = std::fs::read_to_string(xml).with_context(|| format!("{}", xml.display()))?;
    let doc = read_bsdf_xml(&text).with_context(|| format!("{}", xml.display()))?;
    let mut totals = Vec::new();
    let mut values = 0;
    for (c, truth) in true_totals {
        let Some(ScatteringData::Tree(t)) = doc.block("Visible", *c).map(|b| &b.data) else {
            bail!("{}: no Visible {c} tree", xml.display());
        };
        values += t.leaf_and_value_counts().1;
        let (in_range, beyond) = score_totals(truth, |inc| t.hemispherical_total(inc), 75.0);
        totals.push((*c, in_range, beyond));
    }
    let tf = true_totals.first().context("no component to score")?.0;
    let view = ComponentView::of(&doc, tf).with_context(|| format!("no {tf}"))?;
    let emulated: Vec<Option<f64>> = through_incidences
        .iter()
        .map(|inc| analyse_through(&view, inc).through)
        .collect();
    let (judged, emulation_gap) = match renderer {
        None => (emulated, None),
        Some(r) => {
            let rendered: Vec<Option<f64>> = r
                .through(xml, through_incidences)?
                .into_iter()
                .map(|v| (v > 0.0).then_some(v))
                .collect();
            let mut gap = (0.0f64, 0usize);
            for (e, r) in emulated.iter().zip(&rendered) {
                match (e, r) {
                    (Some(e), Some(r)) => gap.0 = gap.0.max((e - r).abs()),
                    (None, None) => {}
                    _ => gap.1 += 1,
                }
            }
            (rendered, Some(gap))
        }
    };
    let (mut expected, mut extracted, mut worst, mut worst_at_cell) = (0, 0, 0.0f64, 0.0f64);
    for (inc, got) in through_incidences.iter().zip(&judged) {
        let want = sample.specular_fraction(tf, inc);
        if want < 0.0005 {
            continue;
        }
        expected += 1;
        if let Some(got) = *got {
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
        emulation_gap,
        against_model: Vec::new(),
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
        .arg(out)
        .arg("--report")
        .arg(out.with_extension("json"));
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

/// The Markdown table of gonio's trees against their model, by set and k: error against time
/// and size.
pub fn model_table(rows: &[TreeRow]) -> String {
    use std::fmt::Write as _;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| set | k | seconds | file MB | values | component | largest incident-cell total error against the model (relative) | L1 flux error, mean / max |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---|---:|---|");
    for r in rows.iter().filter(|r| !r.against_model.is_empty()) {
        for (c, rel, mean, max) in &r.against_model {
            let _ = writeln!(
                md,
                "| {} | {} | {:.2} | {:.2} | {} | {} | {:.3} % | {:.4} / {:.4} |",
                r.set,
                r.log2_res,
                r.seconds,
                r.bytes as f64 / 1e6,
                r.values,
                c.radiance_name(),
                100.0 * rel,
                mean,
                max
            );
        }
    }
    md
}

/// The Markdown table of tree rows.
pub fn table(rows: &[TreeRow]) -> String {
    use std::fmt::Write as _;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| set | tool | k | seconds | peak MiB | file MB | values | max dT transmission, in range / beyond | max dT reflection, in range / beyond | through extracted | through max rel. error at the incidence / at its cell | emulation against renderer: max difference, disagreements |"
    );
    let _ = writeln!(
        md,
        "|---|---|---:|---:|---:|---:|---:|---|---|---:|---:|---:|"
    );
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
            "| {} | {} | {} | {:.2} | {} | {:.2} | {} | {} | {} | {} of {} | {} | {} |",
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
            },
            r.emulation_gap
                .map_or("-".into(), |(d, n)| format!("{d:.5}, {n}"))
        );
    }
    md
}
