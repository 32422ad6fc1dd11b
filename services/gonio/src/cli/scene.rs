//! `gonio scene`: a scene profile's incident directions, and the scan plan the scene needs.

use super::inputs::load_model;
use super::output::{Output, say};
use anyhow::{Context, bail};
use clap::Args;
use gonio_core::component::Component;
use gonio_core::fit::Interpolant;
use gonio_core::fit::symmetry::Symmetry;
use gonio_core::geom::Side;
use gonio_core::scene::{PlanProposal, PlanSettings, Scene, SceneSource, propose_plan};
use gonio_drivers::gonio::kinematics::Kinematics;
use gonio_drivers::gonio::scan::{Coverage, Pattern, Refinement};
use gonio_service::instruments::DEFAULT_SECONDS_PER_POINT;
use gonio_service::plan::{BsdfPlan, IncidentAngles, PlanRequest, PlanSpec};
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;

/// Summarise a scene profile's sun (or given) directions; optionally propose the scan plan.
#[derive(Debug, Args)]
pub struct SceneArgs {
    /// The scene profile (TOML).
    scene: PathBuf,
    /// Propose the incident directions to measure for this scene.
    #[arg(long)]
    propose_plan: bool,
    /// A fitted model of the sample: its totals' curvature sets the grid and the error.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Grid step in incident theta (without a model, required for a proposal).
    #[arg(long)]
    spacing_deg: Option<f64>,
    /// Grid step in incident azimuth (default: chosen with a model, else 45 deg).
    #[arg(long)]
    phi_step_deg: Option<f64>,
    /// Sample symmetry: isotropic, quadrilateral, bilateral-y, bilateral-x, anisotropic
    /// (default: the model's, else anisotropic).
    #[arg(long)]
    symmetry: Option<String>,
    /// Largest acceptable interpolation error of the hemispherical total (with a model).
    #[arg(long, default_value_t = PlanSettings::default().max_error)]
    max_error: f64,
    /// Largest incident theta from the normal the instrument measures.
    #[arg(long, default_value_t = PlanSettings::default().max_theta_deg)]
    max_theta_deg: f64,
    /// First-pass step over the exit sphere of the proposed plan.
    #[arg(long, default_value_t = 5.0)]
    exit_step_deg: f64,
    /// Move, settle and read time of one point, for the time estimate.
    #[arg(long, default_value_t = DEFAULT_SECONDS_PER_POINT)]
    seconds_per_point: f64,
    /// Write the proposed plan here as a plan request (`POST /v1/plans`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write the proposal (directions, errors, times) here as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
}

#[derive(Debug, Serialize)]
struct ProposalReport<'a> {
    scene: &'a str,
    proposal: &'a PlanProposal,
    incidences: usize,
    full_incidences: usize,
    estimate_s: f64,
    full_estimate_s: f64,
    saved_pct: f64,
}

fn bsdf_plan(incident: &[(f64, f64)], exit_step_deg: f64) -> BsdfPlan {
    BsdfPlan {
        incident: incident
            .iter()
            .map(|&(theta_deg, phi_deg)| IncidentAngles { theta_deg, phi_deg })
            .collect(),
        // Reflection and transmission of the lit side in one pass.
        coverage: Coverage::Sphere,
        step_deg: exit_step_deg,
        refinement: Some(Refinement {
            pattern: Pattern::Square,
            step_deg: 0.5,
            radius_deg: 3.0,
            max_peaks: 3,
            ..Refinement::default()
        }),
        chunk_points: 64,
        band: Default::default(),
        partial: false,
        adaptive: None,
    }
}

pub fn run(a: SceneArgs, out: Output) -> anyhow::Result<ExitCode> {
    let scene = Scene::load(&a.scene)?;
    say!(out, "scene: {}", scene.name);
    let mut sides = Vec::new();
    match &scene.source {
        SceneSource::Site {
            site,
            facade,
            hours,
        } => {
            say!(
                out,
                "site latitude {:.3}, longitude {:.3} (east positive), UTC{:+} h; facade azimuth {} deg, tilt {} deg; {}-{} h, {} days a week, every {} min, year {}",
                site.latitude_deg,
                site.longitude_deg,
                site.utc_offset_h,
                facade.azimuth_deg,
                facade.tilt_deg,
                hours.first_hour,
                hours.last_hour,
                hours.days.len(),
                hours.step_minutes,
                hours.year
            );
            say!(
                out,
                "sun on the facade: {} positions ({:.0} h of use)",
                scene.sample_count,
                scene.sunlit_hours().unwrap_or(0.0)
            );
        }
        SceneSource::Directions => {
            say!(out, "{} given incident directions", scene.sample_count)
        }
    }
    say!(
        out,
        "components: {}; bands: {}; margin {} deg",
        scene
            .components
            .iter()
            .map(|c| c.radiance_name())
            .collect::<Vec<_>>()
            .join(", "),
        scene.bands.join(", "),
        scene.margin_deg
    );
    for side in [Side::Back, Side::Front] {
        let dirs = scene.weighted_directions(side);
        if dirs.is_empty() {
            continue;
        }
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        let mut bins = [0usize; 9];
        for (d, w) in &dirs {
            let tn = d.abs_cos_theta().min(1.0).acos().to_degrees();
            lo = lo.min(tn);
            hi = hi.max(tn);
            bins[((tn / 10.0) as usize).min(8)] += w;
        }
        let total: usize = bins.iter().sum();
        say!(
            out,
            "{} side: {} directions (deduplicated to {} deg), {:.1} to {:.1} deg from the normal",
            if side == Side::Back {
                "exterior (back)"
            } else {
                "room (front)"
            },
            dirs.len(),
            gonio_core::scene::DEDUPLICATION_DEG,
            lo,
            hi
        );
        let hist: Vec<String> = bins
            .iter()
            .enumerate()
            .map(|(k, n)| {
                format!(
                    "{}-{}: {:.0}%",
                    10 * k,
                    10 * k + 10,
                    100.0 * *n as f64 / total.max(1) as f64
                )
            })
            .collect();
        say!(
            out,
            "  share of samples by theta from the normal: {}",
            hist.join(", ")
        );
        sides.push(serde_json::json!({
            "side": side,
            "directions": dirs.len(),
            "theta_from_normal_deg": [lo, hi],
            "share_by_10_deg": bins.map(|n| n as f64 / total.max(1) as f64),
        }));
    }
    let summary = serde_json::json!({
        "scene": scene.name,
        "sample_count": scene.sample_count,
        "sunlit_hours": scene.sunlit_hours(),
        "components": scene.components,
        "bands": scene.bands,
        "margin_deg": scene.margin_deg,
        "sides": sides,
    });
    if !a.propose_plan {
        if a.out.is_some() || a.model.is_some() || a.spacing_deg.is_some() {
            bail!("--out, --model and --spacing-deg go with --propose-plan");
        }
        out.document(&summary)?;
        return Ok(ExitCode::SUCCESS);
    }

    let model = a.model.as_deref().map(load_model).transpose()?;
    if model.is_none() && a.spacing_deg.is_none() {
        bail!("--propose-plan needs --model M.gmod or --spacing-deg");
    }
    let mut proposals = Vec::new();
    for side in [Side::Back, Side::Front] {
        let used: Vec<Component> = scene
            .components
            .iter()
            .copied()
            .filter(|c| c.incident_side() == side)
            .collect();
        if used.is_empty() || scene.weighted_directions(side).is_empty() {
            continue;
        }
        let interpolants: Vec<&Interpolant> = match &model {
            Some(m) => {
                let v: Vec<&Interpolant> = used.iter().filter_map(|c| m.interpolant(*c)).collect();
                if v.is_empty() {
                    bail!(
                        "the model holds none of the scene's components lit from the {} side ({})",
                        if side == Side::Back {
                            "exterior"
                        } else {
                            "room"
                        },
                        used.iter()
                            .map(|c| c.radiance_name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                }
                v
            }
            None => vec![],
        };
        let symmetry = match (&a.symmetry, interpolants.first()) {
            (Some(s), _) => Symmetry::parse(s).with_context(|| {
                format!("--symmetry {s:?}: expected isotropic, quadrilateral, bilateral-y, bilateral-x or anisotropic")
            })?,
            (None, Some(it)) => it.symmetry,
            (None, None) => Symmetry::Anisotropic,
        };
        let settings = PlanSettings {
            symmetry,
            theta_step_deg: a.spacing_deg,
            phi_step_deg: a.phi_step_deg,
            max_theta_deg: a.max_theta_deg,
            max_error: a.max_error,
        };
        proposals.push(propose_plan(&scene, side, &settings, &interpolants)?);
    }
    if proposals.is_empty() {
        bail!("the scene lights no side that its components are lit from");
    }
    let incident: Vec<(f64, f64)> = proposals
        .iter()
        .flat_map(|p| p.incident_deg.clone())
        .collect();
    let full: Vec<(f64, f64)> = proposals
        .iter()
        .flat_map(|p| p.full_incident_deg.clone())
        .collect();
    let plan = PlanSpec::Bsdf(bsdf_plan(&incident, a.exit_step_deg));
    let full_plan = PlanSpec::Bsdf(bsdf_plan(&full, a.exit_step_deg));
    let kin = Kinematics::default();
    let dry = plan.dry_run("/plan", &kin, a.seconds_per_point);
    let full_dry = full_plan.dry_run("/plan", &kin, a.seconds_per_point);
    for p in &proposals {
        say!(
            out,
            "proposal, {} side, {:?} sample: grid {} deg in theta{}, up to {} deg",
            if p.side == Side::Back {
                "exterior"
            } else {
                "room"
            },
            p.symmetry,
            p.theta_step_deg,
            if p.phi_step_deg > 0.0 {
                format!(" x {} deg in phi", p.phi_step_deg)
            } else {
                String::new()
            },
            a.max_theta_deg
        );
        say!(
            out,
            "  {} of {} incident directions of the full plan; every scene direction within {:.1} deg of one",
            p.incident_deg.len(),
            p.full_incident_deg.len(),
            p.max_distance_deg
        );
        if p.beyond_max_theta > 0 {
            say!(
                out,
                "  {} of {} scene directions lie beyond {} deg: extrapolated from the last ring, as with the full plan",
                p.beyond_max_theta,
                p.scene_directions,
                a.max_theta_deg
            );
        }
        if let (Some(e), Some(w), Some(met)) =
            (p.estimated_error, p.worst_direction_deg, p.error_met)
        {
            say!(
                out,
                "  estimated interpolation error of the total: {e:.5} (at theta {:.1} phi {:.1}); target {} {}",
                w.0,
                w.1,
                a.max_error,
                if met {
                    "met"
                } else {
                    "NOT met at the finest grid"
                }
            );
        }
        let list: Vec<String> = p
            .incident_deg
            .iter()
            .map(|(t, ph)| format!("({t:.1}, {ph:.1})"))
            .collect();
        say!(out, "  incident (theta, phi): {}", list.join(" "));
    }
    let saved_pct = if full_dry.estimate_s > 0.0 {
        100.0 * (1.0 - dry.estimate_s / full_dry.estimate_s)
    } else {
        0.0
    };
    say!(
        out,
        "instrument time: {:.1} h for {} incidences against {:.1} h for the full plan's {} ({saved_pct:.0}% saved; {} points, {} s a point)",
        dry.estimate_s / 3600.0,
        incident.len(),
        full_dry.estimate_s / 3600.0,
        full.len(),
        dry.point_count,
        a.seconds_per_point
    );
    if !dry.violations.is_empty() {
        for v in &dry.violations {
            say!(
                out,
                "  the instrument cannot set {}: {}",
                v.pointer,
                v.detail
            );
        }
    }
    if let Some(request_path) = &a.out {
        let req = PlanRequest {
            name: format!("scene: {}", scene.name),
            plan,
            instrument: None,
        };
        std::fs::write(request_path, serde_json::to_string_pretty(&req)? + "\n")
            .with_context(|| format!("{}: cannot write", request_path.display()))?;
        say!(out, "plan request written to {}", request_path.display());
    }
    let reports: Vec<ProposalReport> = proposals
        .iter()
        .map(|p| ProposalReport {
            scene: &scene.name,
            proposal: p,
            incidences: incident.len(),
            full_incidences: full.len(),
            estimate_s: dry.estimate_s,
            full_estimate_s: full_dry.estimate_s,
            saved_pct,
        })
        .collect();
    if let Some(path) = &a.report {
        std::fs::write(path, serde_json::to_string_pretty(&reports)? + "\n")
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    let mut document = summary;
    document["proposals"] = serde_json::to_value(&reports)?;
    document["plan_request"] = serde_json::to_value(&a.out)?;
    out.document(&document)?;
    Ok(ExitCode::SUCCESS)
}
