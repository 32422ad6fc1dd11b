//! A scan plan for a scene: the incident directions the lab must measure so that every scene
//! direction is interpolated, not extrapolated, within a stated error.
//!
//! The candidates are the lab's usual grid (rings of incident theta at one step, azimuths at
//! another on every ring, as in the simulators' 41-direction plan: 15 and 45 deg). A scene
//! direction is interpolated from the corners of the grid cell that holds it, so the plan is the
//! union of those corners, in the part of the hemisphere the sample's symmetry leaves to be
//! measured (isotropic samples: theta only).
//!
//! The error is that of linear interpolation across a cell, h^2 |f''| / 8 per dimension, with f
//! the hemispherical total against incident theta and phi. Given a model, f'' is the model's own
//! (finite differences of `Interpolant::blend` totals at each scene direction) and the coarsest
//! grid that keeps the estimate within `max_error` is chosen; given only a spacing, the plan
//! reports the angular distances and no total error.

use super::{DirectionSet, Scene};
use crate::fit::Interpolant;
use crate::fit::symmetry::Symmetry;
use crate::geom::{Direction, Side, wrap_phi_deg};
use serde::Serialize;

/// Theta steps tried when a model chooses the grid, coarsest first.
const THETA_STEPS_DEG: [f64; 6] = [30.0, 22.5, 15.0, 10.0, 7.5, 5.0];
/// Azimuth steps tried (divisors of 360).
const PHI_STEPS_DEG: [f64; 6] = [90.0, 60.0, 45.0, 30.0, 22.5, 15.0];
/// The azimuth step of the lab's standard anisotropic plan, used when none is given.
pub const DEFAULT_PHI_STEP_DEG: f64 = 45.0;
/// Finite-difference steps for the curvature of the totals.
const DTHETA_DEG: f64 = 2.5;
const DPHI_DEG: f64 = 5.0;

#[derive(Debug, Clone, PartialEq)]
pub struct PlanSettings {
    pub symmetry: Symmetry,
    /// Fixed grid steps; `None` lets the model choose (theta) or takes 45 deg (phi, no model).
    pub theta_step_deg: Option<f64>,
    pub phi_step_deg: Option<f64>,
    /// Largest incident theta from the normal the instrument measures; scene directions beyond
    /// it are extrapolated from the last ring, and counted.
    pub max_theta_deg: f64,
    /// Largest acceptable interpolation error of the hemispherical total (absolute).
    pub max_error: f64,
}

impl Default for PlanSettings {
    fn default() -> Self {
        PlanSettings {
            symmetry: Symmetry::Anisotropic,
            theta_step_deg: None,
            phi_step_deg: None,
            max_theta_deg: 75.0,
            max_error: 0.005,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProposeError {
    #[error("the scene has no incident directions on the {0:?} side")]
    NoDirections(Side),
    #[error("give a grid spacing or a model to choose one")]
    NoSpacing,
    #[error("{name} = {value} deg: expected a step in 1..=90 ({hint})")]
    BadStep {
        name: &'static str,
        value: f64,
        hint: &'static str,
    },
    #[error("max_theta_deg = {0}: expected 1..=89")]
    BadMaxTheta(f64),
    #[error("max_error = {0}: expected a positive number")]
    BadMaxError(f64),
}

/// The proposed plan and what it achieves.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanProposal {
    pub side: Side,
    pub symmetry: Symmetry,
    pub theta_step_deg: f64,
    pub phi_step_deg: f64,
    /// Incident directions to measure, sample frame (theta 0..=180, phi).
    pub incident_deg: Vec<(f64, f64)>,
    /// The same grid over all of the (folded) hemisphere up to `max_theta_deg`: the full plan.
    pub full_incident_deg: Vec<(f64, f64)>,
    /// Scene directions considered (deduplicated).
    pub scene_directions: usize,
    /// Of those, beyond `max_theta_deg`: extrapolated from the last ring, as in the full plan.
    pub beyond_max_theta: usize,
    /// Largest angle from a scene direction within `max_theta_deg` (folded) to its nearest
    /// measured incidence.
    pub max_distance_deg: f64,
    /// Largest estimated interpolation error of the hemispherical total over the scene's
    /// directions and the model's components; `None` without a model.
    pub estimated_error: Option<f64>,
    /// Where that largest error sits (sample frame).
    pub worst_direction_deg: Option<(f64, f64)>,
    /// Whether the estimate is within `max_error` (`None` without a model).
    pub error_met: Option<bool>,
}

/// A direction folded into the measured part of the hemisphere: theta from the side's normal
/// and phi, in degrees.
fn fold(symmetry: Symmetry, d: &Direction) -> (f64, f64) {
    let theta_n = d.abs_cos_theta().min(1.0).acos().to_degrees();
    let phi = d.phi_deg();
    let phi = match symmetry {
        Symmetry::Isotropic => 0.0,
        Symmetry::Anisotropic => phi,
        Symmetry::BilateralY => {
            if phi > 180.0 {
                360.0 - phi
            } else {
                phi
            }
        }
        Symmetry::BilateralX => {
            if phi < 90.0 {
                180.0 - phi
            } else if phi > 270.0 {
                540.0 - phi
            } else {
                phi
            }
        }
        Symmetry::Quadrilateral => {
            let p = if phi > 180.0 { 360.0 - phi } else { phi };
            if p > 90.0 { 180.0 - p } else { p }
        }
    };
    (theta_n, phi)
}

/// The folded domain of azimuths, for the full plan.
fn phi_domain(symmetry: Symmetry) -> (f64, f64) {
    match symmetry {
        Symmetry::Isotropic => (0.0, 0.0),
        Symmetry::Anisotropic => (0.0, 360.0),
        Symmetry::BilateralY => (0.0, 180.0),
        Symmetry::BilateralX => (90.0, 270.0),
        Symmetry::Quadrilateral => (0.0, 90.0),
    }
}

#[derive(Debug, Clone)]
struct Grid {
    rings_deg: Vec<f64>,
    phi_step_deg: f64,
    isotropic: bool,
}

impl Grid {
    fn new(theta_step: f64, phi_step: f64, max_theta: f64, isotropic: bool) -> Grid {
        let mut rings_deg: Vec<f64> = (0..)
            .map(|k| k as f64 * theta_step)
            .take_while(|t| *t <= max_theta + 1e-9)
            .collect();
        if rings_deg.last().is_some_and(|t| *t < max_theta - 1e-9) {
            rings_deg.push(max_theta);
        }
        // An azimuth step that divides the circle evenly.
        let per_circle = (360.0 / phi_step - 1e-9).ceil().max(1.0);
        Grid {
            rings_deg,
            phi_step_deg: 360.0 / per_circle,
            isotropic,
        }
    }

    fn rings(&self) -> &[f64] {
        &self.rings_deg
    }

    /// The corners of the cell holding a folded direction, as (ring, azimuth index).
    fn corners(&self, theta_n: f64, phi: f64, out: &mut Vec<(usize, i64)>) {
        let rings = self.rings();
        let i = rings.partition_point(|r| *r <= theta_n + 1e-9).max(1) - 1;
        let ring_ids: &[usize] = if i + 1 >= rings.len() || (theta_n - rings[i]).abs() < 1e-9 {
            &[i][..]
        } else {
            &[i, i + 1][..]
        };
        for &r in ring_ids {
            if rings[r] == 0.0 || self.isotropic {
                out.push((r, 0));
                continue;
            }
            let x = phi / self.phi_step_deg;
            let j = (x + 1e-9).floor();
            out.push((r, j as i64));
            if x - j > 1e-9 {
                out.push((r, j as i64 + 1));
            }
        }
    }

    fn angles(&self, (r, j): (usize, i64)) -> (f64, f64) {
        let t = self.rings()[r];
        if t == 0.0 || self.isotropic {
            (t, 0.0)
        } else {
            (t, wrap_phi_deg(j as f64 * self.phi_step_deg))
        }
    }
}

fn to_sample_frame(side: Side, (theta_n, phi): (f64, f64)) -> (f64, f64) {
    match side {
        Side::Front => (theta_n, phi),
        Side::Back => (180.0 - theta_n, phi),
    }
}

fn direction(side: Side, folded: (f64, f64)) -> Direction {
    let (t, p) = to_sample_frame(side, folded);
    Direction::from_angles_deg(t.clamp(0.0, 180.0), p).expect("grid angles")
}

/// Selected grid nodes, sorted and unique.
fn select(grid: &Grid, folded: &[(f64, f64)]) -> Vec<(usize, i64)> {
    let mut nodes = Vec::new();
    for &(t, p) in folded {
        grid.corners(t, p, &mut nodes);
    }
    let n_phi = (360.0 / grid.phi_step_deg).round() as i64;
    for n in &mut nodes {
        n.1 = n.1.rem_euclid(n_phi.max(1));
        if grid.rings()[n.0] == 0.0 {
            n.1 = 0;
        }
    }
    nodes.sort();
    nodes.dedup();
    nodes
}

/// A dense cover of the folded domain, for the full plan.
fn domain_cover(symmetry: Symmetry, max_theta: f64) -> Vec<(f64, f64)> {
    let (lo, hi) = phi_domain(symmetry);
    let mut v = Vec::new();
    let n_t = (max_theta / 0.5).ceil() as usize;
    for i in 0..=n_t {
        let t = (i as f64 * 0.5).min(max_theta);
        let n_p = ((hi - lo) / 0.5).ceil() as usize;
        for k in 0..=n_p {
            let p = (lo + k as f64 * 0.5).min(hi);
            v.push((t, if p >= 360.0 { 0.0 } else { p }));
        }
    }
    v
}

/// Second derivatives of the hemispherical total at a folded direction: per deg^2 of theta and
/// of phi.
fn curvature(it: &Interpolant, side: Side, (t, p): (f64, f64), isotropic: bool) -> (f64, f64) {
    let total = |theta_n: f64, phi: f64| {
        let (tn, ph) = if theta_n < 0.0 {
            (-theta_n, phi + 180.0)
        } else {
            (theta_n.min(89.9), phi)
        };
        let b = it.blend(&direction(side, (tn, ph)));
        b.residual_total + b.peak_fraction
    };
    let f0 = total(t, p);
    let ftt = (total(t + DTHETA_DEG, p) - 2.0 * f0 + total(t - DTHETA_DEG, p)) / DTHETA_DEG.powi(2);
    let fpp = if isotropic || t < DTHETA_DEG {
        0.0
    } else {
        (total(t, p + DPHI_DEG) - 2.0 * f0 + total(t, p - DPHI_DEG)) / DPHI_DEG.powi(2)
    };
    (ftt.abs(), fpp.abs())
}

/// A grid tried: (incidences, estimated error, theta step, phi step, chosen nodes).
type Candidate = (usize, f64, f64, f64, Vec<(usize, i64)>);

fn check_step(name: &'static str, v: Option<f64>) -> Result<(), ProposeError> {
    match v {
        Some(x) if !(x.is_finite() && (1.0..=90.0).contains(&x)) => Err(ProposeError::BadStep {
            name,
            value: x,
            hint: "degrees",
        }),
        _ => Ok(()),
    }
}

/// Proposes the incident directions to measure on `side` for `scene`. `interpolants` (the
/// model's components lit from `side`) give the error estimate and, without fixed steps,
/// choose the grid.
pub fn propose_plan(
    scene: &Scene,
    side: Side,
    settings: &PlanSettings,
    interpolants: &[&Interpolant],
) -> Result<PlanProposal, ProposeError> {
    check_step("theta_step_deg", settings.theta_step_deg)?;
    check_step("phi_step_deg", settings.phi_step_deg)?;
    if !(settings.max_theta_deg.is_finite() && (1.0..=89.0).contains(&settings.max_theta_deg)) {
        return Err(ProposeError::BadMaxTheta(settings.max_theta_deg));
    }
    if !(settings.max_error.is_finite() && settings.max_error > 0.0) {
        return Err(ProposeError::BadMaxError(settings.max_error));
    }
    let set: &DirectionSet = scene.set(side);
    if set.dirs.is_empty() {
        return Err(ProposeError::NoDirections(side));
    }
    let isotropic = settings.symmetry == Symmetry::Isotropic;
    let folded: Vec<(f64, f64)> = set
        .dirs
        .iter()
        .map(|d| fold(settings.symmetry, d))
        .collect();
    let max_theta = settings.max_theta_deg;
    let beyond = folded.iter().filter(|(t, _)| *t > max_theta + 1e-9).count();

    // Curvatures at the scene directions the grid interpolates (the others are extrapolated).
    let curv: Vec<((f64, f64), f64, f64)> = folded
        .iter()
        .filter(|(t, _)| *t <= max_theta + 1e-9)
        .flat_map(|&f| {
            interpolants.iter().map(move |it| {
                let (a, b) = curvature(it, side, f, isotropic);
                (f, a, b)
            })
        })
        .collect();
    let error_of = |ht: f64, hp: f64| -> Option<(f64, (f64, f64))> {
        if interpolants.is_empty() {
            return None;
        }
        let mut worst = (0.0, (0.0, 0.0));
        for &(f, a, b) in &curv {
            let e = (ht * ht * a + if isotropic { 0.0 } else { hp * hp * b }) / 8.0;
            if e > worst.0 {
                worst = (e, f);
            }
        }
        Some(worst)
    };

    let theta_steps: Vec<f64> = match (settings.theta_step_deg, interpolants.is_empty()) {
        (Some(h), _) => vec![h],
        (None, false) => THETA_STEPS_DEG.to_vec(),
        (None, true) => return Err(ProposeError::NoSpacing),
    };
    let phi_steps: Vec<f64> = match (settings.phi_step_deg, interpolants.is_empty() || isotropic) {
        (Some(h), _) => vec![h],
        (None, false) => PHI_STEPS_DEG.to_vec(),
        (None, true) => vec![DEFAULT_PHI_STEP_DEG],
    };
    let mut best: Option<Candidate> = None;
    let mut finest: Option<Candidate> = None;
    for &ht in &theta_steps {
        for &hp in &phi_steps {
            let grid = Grid::new(ht, hp, max_theta, isotropic);
            let nodes = select(&grid, &folded);
            let err = error_of(ht, grid.phi_step_deg).map_or(0.0, |e| e.0);
            let cand = (nodes.len(), err, ht, hp, nodes);
            let meets = interpolants.is_empty() || err <= settings.max_error;
            if meets && best.as_ref().is_none_or(|b| (cand.0, cand.1) < (b.0, b.1)) {
                best = Some(cand.clone());
            }
            if finest
                .as_ref()
                .is_none_or(|f| cand.1 < f.1 || (cand.1 == f.1 && cand.0 < f.0))
            {
                finest = Some(cand);
            }
        }
    }
    let (_, _, ht, hp, nodes) = best.or(finest).expect("at least one grid");
    let grid = Grid::new(ht, hp, max_theta, isotropic);
    let chosen: Vec<(f64, f64)> = nodes.iter().map(|&n| grid.angles(n)).collect();
    let full: Vec<(f64, f64)> = select(&grid, &domain_cover(settings.symmetry, max_theta))
        .into_iter()
        .map(|n| grid.angles(n))
        .collect();

    let chosen_dirs: Vec<Direction> = chosen.iter().map(|&f| direction(side, f)).collect();
    let max_distance_deg = folded
        .iter()
        .filter(|(t, _)| *t <= max_theta + 1e-9)
        .map(|&(t, p)| {
            if isotropic {
                chosen
                    .iter()
                    .map(|(ct, _)| (ct - t).abs())
                    .fold(f64::INFINITY, f64::min)
            } else {
                let d = direction(side, (t, p));
                chosen_dirs
                    .iter()
                    .map(|c| c.angle_to_deg(&d))
                    .fold(f64::INFINITY, f64::min)
            }
        })
        .fold(0.0, f64::max);
    let err = error_of(ht, grid.phi_step_deg);
    Ok(PlanProposal {
        side,
        symmetry: settings.symmetry,
        theta_step_deg: ht,
        phi_step_deg: if isotropic { 0.0 } else { grid.phi_step_deg },
        incident_deg: chosen.iter().map(|&f| to_sample_frame(side, f)).collect(),
        full_incident_deg: full.iter().map(|&f| to_sample_frame(side, f)).collect(),
        scene_directions: folded.len(),
        beyond_max_theta: beyond,
        max_distance_deg,
        estimated_error: err.map(|e| e.0),
        worst_direction_deg: err.map(|e| to_sample_frame(side, e.1)),
        error_met: err.map(|e| e.0 <= settings.max_error),
    })
}
