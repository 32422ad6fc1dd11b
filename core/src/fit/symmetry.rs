//! Which symmetry a sample has, from its data; and folding scans into the part of the incident
//! hemisphere a symmetry leaves to be measured.
//!
//! Coverage follows Radiance's rule (`pabopto2bsdf.c`): the incident azimuths of scans away
//! from the normal set quadrant bits; one plane means isotropic, one quadrant quadrilateral,
//! two adjacent quadrants bilateral, all four anisotropic. Where scans at one incident theta
//! meet under a rotation or a mirror, the data themselves are compared: one scan predicted from
//! the other through the transform, against the noise of predicting a scan's own held-out
//! points. A wrong symmetry shows as a deviation well above that noise.

use super::frame::{self, Map3, Transform};
use super::scan::{Scale, ScanModel, grid_total};
use crate::geom::{Direction, Side};
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum Symmetry {
    /// Depends only on the angle between the incident and exit planes.
    Isotropic,
    /// Mirror symmetric in x and in y: one quadrant of incident directions says everything.
    Quadrilateral,
    /// Mirror symmetric in y -> -y (incident azimuths 0..180 measured).
    BilateralY,
    /// Mirror symmetric in x -> -x (incident azimuths 90..270 measured).
    BilateralX,
    Anisotropic,
}

impl Symmetry {
    /// The transforms that map measured scans to the unmeasured rest (isotropy, a continuous
    /// group, is handled apart).
    pub fn group(self) -> &'static [Transform] {
        match self {
            Symmetry::Quadrilateral => &[
                Transform::Identity,
                Transform::MirrorX,
                Transform::MirrorY,
                Transform::Rot180,
            ],
            Symmetry::BilateralY => &[Transform::Identity, Transform::MirrorY],
            Symmetry::BilateralX => &[Transform::Identity, Transform::MirrorX],
            Symmetry::Isotropic | Symmetry::Anisotropic => &[Transform::Identity],
        }
    }

    /// Whether an incident direction lies in this symmetry's canonical domain.
    fn canonical(self, d: &Direction) -> bool {
        const E: f64 = 1e-9;
        match self {
            Symmetry::Quadrilateral => d.x() >= -E && d.y() >= -E,
            Symmetry::BilateralY => d.y() >= -E,
            Symmetry::BilateralX => d.x() >= -E,
            Symmetry::Isotropic | Symmetry::Anisotropic => true,
        }
    }

    pub fn code(self) -> u8 {
        match self {
            Symmetry::Isotropic => 0,
            Symmetry::Quadrilateral => 1,
            Symmetry::BilateralY => 2,
            Symmetry::BilateralX => 3,
            Symmetry::Anisotropic => 4,
        }
    }

    pub fn from_code(c: u8) -> Option<Symmetry> {
        [
            Symmetry::Isotropic,
            Symmetry::Quadrilateral,
            Symmetry::BilateralY,
            Symmetry::BilateralX,
            Symmetry::Anisotropic,
        ]
        .get(c as usize)
        .copied()
    }

    pub fn parse(s: &str) -> Option<Symmetry> {
        match s.to_ascii_lowercase().as_str() {
            "isotropic" | "iso" => Some(Symmetry::Isotropic),
            "quadrilateral" | "quad" => Some(Symmetry::Quadrilateral),
            "bilateral" | "bilateral-y" => Some(Symmetry::BilateralY),
            "bilateral-x" => Some(Symmetry::BilateralX),
            "anisotropic" | "aniso" => Some(Symmetry::Anisotropic),
            _ => None,
        }
    }
}

/// What the data say about symmetry. Deviations are mean symmetric relative differences in
/// percent; `None` where no pair of scans could test that transform.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SymmetryReport {
    /// Quadrant bits of incident azimuths (1: 0-90, 2: 90-180, 4: 180-270, 8: 270-360); 0 for
    /// scans in a single plane.
    pub coverage_bits: u8,
    pub single_plane: bool,
    pub rotation_deviation_pct: Option<f64>,
    pub mirror_x_deviation_pct: Option<f64>,
    pub mirror_y_deviation_pct: Option<f64>,
    /// Reference: a scan against its own held-out readings.
    pub noise_deviation_pct: f64,
    pub detected: Symmetry,
    pub used: Symmetry,
    pub forced: bool,
    /// Why `used` differs from what was asked or detected, if it does.
    pub note: Option<String>,
}

fn quadrant_bits(scans: &[ScanModel]) -> (u8, bool) {
    let mut bits = 0u8;
    let mut phis: Vec<i64> = Vec::new();
    for s in scans {
        let theta = s.incident.abs_cos_theta().acos().to_degrees();
        if theta < 1.0 {
            continue;
        }
        let phi = s.incident.phi_deg();
        phis.push(phi.round() as i64 % 360);
        for (q, (lo, hi)) in [(1.0, 89.0), (91.0, 179.0), (181.0, 269.0), (271.0, 359.0)]
            .iter()
            .enumerate()
        {
            if phi > *lo && phi < *hi {
                bits |= 1 << q;
            }
        }
    }
    phis.sort();
    phis.dedup();
    (bits, phis.len() <= 1)
}

/// Mean symmetric relative difference (%) between scan b and scan a seen through `map`.
pub(crate) fn deviation(
    a: &ScanModel,
    map: &Map3,
    readings_b: &[(Direction, f64)],
    scale: Scale,
) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for (o, v) in readings_b {
        // The residual only: pairs are compared away from their peaks (see `detect`).
        let pred = a.residual_at(scale, &frame::apply(map, o));
        let meas = *v;
        sum += 2.0 * (pred - meas).abs() / (pred.abs() + meas.abs() + 4.0 * scale.floor);
        n += 1;
    }
    (n > 0).then(|| 100.0 * sum / n as f64)
}

/// Tests the symmetries the scans allow. `readings[k]` are scan k's readings with the peak
/// core removed; `noise_pct` is the held-out deviation of scans against themselves.
pub fn detect(
    scans: &[ScanModel],
    readings: &[Vec<(Direction, f64)>],
    scale: Scale,
    noise_pct: f64,
) -> SymmetryReport {
    let (coverage_bits, single_plane) = quadrant_bits(scans);
    let mut rot = Vec::new();
    let (mut mx, mut my) = (Vec::new(), Vec::new());
    for (a, sa) in scans.iter().enumerate() {
        for (b, sb) in scans.iter().enumerate() {
            if a == b {
                continue;
            }
            let (ta, tb) = (
                sa.incident.abs_cos_theta().acos(),
                sb.incident.abs_cos_theta().acos(),
            );
            if (ta - tb).abs() > 0.5f64.to_radians() || ta < 1f64.to_radians() {
                continue;
            }
            let turn =
                frame::about_normal((sa.incident.phi_deg() - sb.incident.phi_deg()).to_radians());
            if let Some(d) = deviation(sa, turn.matrix(), &readings[b], scale) {
                rot.push(d);
            }
            for (t, list) in [(Transform::MirrorX, &mut mx), (Transform::MirrorY, &mut my)] {
                if t.apply(&sa.incident).angle_to_deg(&sb.incident) < 0.5
                    && let Some(d) = deviation(sa, &t.map(), &readings[b], scale)
                {
                    list.push(d);
                }
            }
        }
    }
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let (rotation, mirror_x, mirror_y) = (mean(&rot), mean(&mx), mean(&my));
    let tol = (2.0 * noise_pct).max(3.0);
    let ok = |d: Option<f64>| d.is_some_and(|d| d <= tol);
    let from_coverage = if single_plane {
        Symmetry::Isotropic
    } else {
        match coverage_bits.count_ones() {
            1 => Symmetry::Quadrilateral,
            2 if coverage_bits == 0b0011 || coverage_bits == 0b1100 => Symmetry::BilateralY,
            2 if coverage_bits == 0b0110 || coverage_bits == 0b1001 => Symmetry::BilateralX,
            _ => Symmetry::Anisotropic,
        }
    };
    let detected = if ok(rotation) {
        Symmetry::Isotropic
    } else if rotation.is_some() || mirror_x.is_some() || mirror_y.is_some() {
        match (ok(mirror_x), ok(mirror_y)) {
            (true, true) => Symmetry::Quadrilateral,
            (false, true) => Symmetry::BilateralY,
            (true, false) => Symmetry::BilateralX,
            // Mirrors not testable with these scans: the coverage is all one can go by.
            _ if mirror_x.is_none() && mirror_y.is_none() => from_coverage,
            _ => Symmetry::Anisotropic,
        }
    } else {
        from_coverage
    };
    SymmetryReport {
        coverage_bits,
        single_plane,
        rotation_deviation_pct: rotation,
        mirror_x_deviation_pct: mirror_x,
        mirror_y_deviation_pct: mirror_y,
        noise_deviation_pct: noise_pct,
        detected,
        used: detected,
        forced: false,
        note: None,
    }
}

/// What part of the incident hemisphere the scans reach with `symmetry`; a symmetry that
/// needs scans where there are none falls back to what the coverage supports.
pub fn usable(symmetry: Symmetry, report: &SymmetryReport) -> (Symmetry, Option<String>) {
    let bits = report.coverage_bits;
    let need_all = matches!(symmetry, Symmetry::Anisotropic);
    if report.single_plane && symmetry != Symmetry::Isotropic {
        return (
            Symmetry::Isotropic,
            Some(format!(
                "{symmetry:?} needs scans at more than one incident azimuth; isotropic used"
            )),
        );
    }
    if need_all && bits.count_ones() < 4 && !report.single_plane {
        let fallback = if bits.count_ones() == 1 {
            Symmetry::Quadrilateral
        } else if bits & 0b0011 == bits || bits & 0b1100 == bits {
            Symmetry::BilateralY
        } else {
            Symmetry::BilateralX
        };
        return (
            fallback,
            Some(format!(
                "anisotropic needs all four incident quadrants (bits {bits:04b}); {fallback:?} used"
            )),
        );
    }
    (symmetry, None)
}

/// The scans a symmetry maps onto one canonical incident direction: per canonical incident,
/// its members as (scan index, map from canonical exit to member exit).
pub type Groups = Vec<(Direction, Vec<(usize, Map3)>)>;

/// Groups scans by the canonical incident direction `symmetry` maps them to (within half a
/// degree), in the order of their first members.
pub fn groups(scans: &[ScanModel], symmetry: Symmetry) -> Groups {
    let mut groups: Groups = Vec::new();
    for (k, s) in scans.iter().enumerate() {
        let (canon, map) = match symmetry {
            Symmetry::Isotropic => {
                let d = s.incident;
                let theta = d.abs_cos_theta().acos();
                let z = d.z();
                let c = Direction::from_xyz(theta.sin(), 0.0, z).unwrap_or(d);
                (
                    c,
                    frame::about_normal(d.phi_deg().to_radians()).into_inner(),
                )
            }
            _ => {
                let g = symmetry
                    .group()
                    .iter()
                    .copied()
                    .find(|g| symmetry.canonical(&g.apply(&s.incident)))
                    .unwrap_or(Transform::Identity);
                (g.apply(&s.incident), g.map())
            }
        };
        match groups
            .iter_mut()
            .find(|(c, _)| c.angle_to_deg(&canon) < 0.5)
        {
            Some((_, members)) => members.push((k, map)),
            None => groups.push((canon, vec![(k, map)])),
        }
    }
    groups
}

/// Averages scans that a symmetry maps onto the same canonical incident direction, and
/// returns the canonical scans. Resampling goes through the linear (not asinh) values.
pub fn fold(
    scans: Vec<ScanModel>,
    symmetry: Symmetry,
    scale: Scale,
    exit_side: Side,
) -> Vec<ScanModel> {
    let groups = groups(&scans, symmetry);
    let mut out = Vec::with_capacity(groups.len());
    for (canon, members) in groups {
        if members.len() == 1 && members[0].1 == Map3::identity() {
            out.push(scans[members[0].0].clone());
            continue;
        }
        let first = &scans[members[0].0];
        let mut grid = first.residual.clone();
        let n = grid.n;
        for j in 0..n {
            for i in 0..n {
                let (u, v) = grid.centre(i, j);
                let o = super::grid::from_disk(u, v, exit_side);
                let mean = members
                    .iter()
                    .map(|(k, m)| scans[*k].residual_at(scale, &frame::apply(m, &o)))
                    .sum::<f64>()
                    / members.len() as f64;
                grid.values[j * n + i] = scale.forward(mean) as f32;
            }
        }
        let m = members.len() as f64;
        let peaks: Vec<_> = members.iter().filter_map(|(k, _)| scans[*k].peak).collect();
        let peak = (!peaks.is_empty()).then(|| {
            let mut p = peaks[0];
            p.fraction = peaks.iter().map(|p| p.fraction).sum::<f64>() / m;
            p.sigma_rad = peaks.iter().map(|p| p.sigma_rad).sum::<f64>() / peaks.len() as f64;
            p.background_per_sr =
                peaks.iter().map(|p| p.background_per_sr).sum::<f64>() / peaks.len() as f64;
            p.points_used = peaks.iter().map(|p| p.points_used).sum();
            p
        });
        let residual_total = grid_total(&grid, scale);
        out.push(ScanModel {
            incident: canon,
            peak,
            residual: grid,
            residual_total,
            measured_total: members
                .iter()
                .map(|(k, _)| scans[*k].measured_total)
                .sum::<f64>()
                / m,
            points: members.iter().map(|(k, _)| scans[*k].points).sum(),
        });
    }
    out
}
