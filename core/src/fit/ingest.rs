//! Checks at ingest: how much of its exit hemisphere a scan reads. A fit refuses a scan that
//! leaves too much of the hemisphere unread, unless the user says it is partial on purpose:
//! what the interpolant would put there is the rim of the readings carried out, not a
//! measurement, and its totals follow from it.

use crate::band::SpectralBand;
use crate::component::Component;
use crate::fit::scan::trapezoid_total;
use crate::geom::{Direction, Side, disk_to_square};
use crate::measure::MeasurementSet;
use crate::ttree::exit_from_square;
use rayon::prelude::*;
use serde::Serialize;

/// The smallest sampling radius: a direction within this angle of a reading counts as read.
/// The scan engine's first pass reads every 5 degrees.
pub const MIN_SAMPLING_RADIUS_DEG: f64 = 5.0;
/// A scan's sampling radius is this many times the spacing of its readings, so that a coarser
/// grid counts as covering what it was planned to cover. The spacing is the 90th percentile of
/// the nearest-neighbour angles among one reading per grid cell: a peak refinement's hundreds
/// of readings 0.4 degrees apart fill a few cells, and do not shrink it.
const RADIUS_PER_SPACING: f64 = 1.5;
/// The share of the exit hemisphere's projected solid angle a scan must read.
pub const REQUIRED_COVERAGE: f64 = 0.9;
/// Cells per side of the raster a scan's peak-aware total is taken on at ingest.
const CHECK_GRID: usize = 64;

/// Cells per side of the equal-projected-solid-angle grid (the concentric map of the
/// orthographic projection) the coverage is judged on.
const CELLS: usize = 32;

/// How far a total may exceed 1 before it is a fault and not noise: a scan's total sums
/// thousands of readings, whose noise (2 % each on the instruments modelled here) averages out,
/// so what is left is the calibration's own uncertainty, of the order of a per cent.
pub const BOUND_MARGIN: f64 = 0.02;

/// A physical bound the readings break: most often a calibration fault (a reference read at
/// the wrong gain, a scale factor applied twice). A model made from such readings is fitted,
/// and the fault is reported with it.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MeasurementFault {
    /// A scan's readings, or the model at its incidence, integrate to more than 1.
    TotalAboveOne {
        theta_in_deg: f64,
        phi_in_deg: f64,
        readings_total: f64,
        model_total: f64,
    },
    /// Transmission and reflection read at one incidence sum to more than 1.
    EnergyAboveOne {
        theta_in_deg: f64,
        phi_in_deg: f64,
        transmission: f64,
        reflection: f64,
    },
    /// A reading lies further below zero than the instrument's stated noise allows (a dark
    /// current taken off twice, an offset drifted): [`NEGATIVE_SIGMAS`] times its additive floor.
    BelowNoiseFloor {
        theta_in_deg: f64,
        phi_in_deg: f64,
        /// The reading furthest below zero in units of its floor, and that floor at its exit.
        lowest_per_sr: f64,
        floor_per_sr: f64,
    },
}

/// How many standard deviations of the stated noise floor a reading may lie below zero: at 6,
/// a true zero reads lower once in a billion readings (a scan set holds up to a few hundred
/// thousand).
pub const NEGATIVE_SIGMAS: f64 = 6.0;

/// What the scans state of the noise a reading of nothing carries, for judging readings below
/// zero: a floor in BSDF, the same at every exit (`noise_floor_per_sr` in their metadata), and
/// the detector's dark noise as BSDF at a normal exit (`dark_noise_per_sr`, from a calibration's
/// dark readings). A current's noise becomes BSDF divided by |cos theta_o|, so a grazing reading
/// carries more of the second. Only a stated floor judges: one estimated from the negative
/// readings themselves would grow with the very offset it should find.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatedFloor {
    pub floor_per_sr: f64,
    pub dark_noise_per_sr: f64,
}

/// The smallest |cos theta_o| a reading's dark noise is scaled by: the scan engine reads no
/// exit closer to grazing than this.
const GRAZING_COS: f64 = 1e-3;

impl StatedFloor {
    /// What `metadata` states; `None` when it states neither part, or both as zero.
    pub fn of(metadata: &[(String, String)]) -> Option<StatedFloor> {
        let get = |key: &str| crate::fit::uncertainty::stated_noise(metadata, key).unwrap_or(0.0);
        let floor = StatedFloor {
            floor_per_sr: get("noise_floor_per_sr"),
            dark_noise_per_sr: get("dark_noise_per_sr"),
        };
        (floor.floor_per_sr > 0.0 || floor.dark_noise_per_sr > 0.0).then_some(floor)
    }

    /// The noise, BSDF, of a reading of nothing at `exit`.
    pub fn at(&self, exit: &Direction) -> f64 {
        self.floor_per_sr
            .hypot(self.dark_noise_per_sr / exit.z().abs().max(GRAZING_COS))
    }
}

/// The fault of a scan's readings below the stated noise floor's negative side: the reading
/// furthest below zero in units of its own floor, if that is more than [`NEGATIVE_SIGMAS`].
pub fn negative_fault(
    (theta_in_deg, phi_in_deg): (f64, f64),
    readings: &[(Direction, f64)],
    floor: &StatedFloor,
) -> Option<MeasurementFault> {
    let (lowest, at) = readings
        .iter()
        .map(|(d, v)| (*v, floor.at(d)))
        .filter(|(v, f)| *f > 0.0 && v.is_finite())
        .min_by(|a, b| (a.0 / a.1).total_cmp(&(b.0 / b.1)))?;
    (lowest < -NEGATIVE_SIGMAS * at).then_some(MeasurementFault::BelowNoiseFloor {
        theta_in_deg,
        phi_in_deg,
        lowest_per_sr: lowest,
        floor_per_sr: at,
    })
}

impl std::fmt::Display for MeasurementFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MeasurementFault::TotalAboveOne {
                theta_in_deg,
                phi_in_deg,
                readings_total,
                model_total,
            } => write!(
                f,
                "the scan at {theta_in_deg:.1} deg, {phi_in_deg:.1} deg integrates to {readings_total:.4e} (the model: {model_total:.4e}), above 1: check the calibration"
            ),
            MeasurementFault::EnergyAboveOne {
                theta_in_deg,
                phi_in_deg,
                transmission,
                reflection,
            } => write!(
                f,
                "at {theta_in_deg:.1} deg, {phi_in_deg:.1} deg transmission {transmission:.4} and reflection {reflection:.4} sum to {:.4}, above 1: check the calibration",
                transmission + reflection
            ),
            MeasurementFault::BelowNoiseFloor {
                theta_in_deg,
                phi_in_deg,
                lowest_per_sr,
                floor_per_sr,
            } => write!(
                f,
                "the scan at {theta_in_deg:.1} deg, {phi_in_deg:.1} deg reads {lowest_per_sr:.3e} 1/sr, more than {NEGATIVE_SIGMAS} times the stated noise floor ({floor_per_sr:.2e} 1/sr) below zero: check the dark current"
            ),
        }
    }
}

/// The faults of one scan's totals. The bound is judged on the total with the peak taken as
/// fitted (`model_total`): the readings' own integral spreads a peak the scan did not refine
/// (one probe reading at the through direction, say) over its triangles, tens of degrees
/// wide, and can exceed 1 many times over with nothing wrong in the readings.
pub fn total_faults(
    (theta_in_deg, phi_in_deg): (f64, f64),
    readings_total: f64,
    model_total: f64,
) -> Option<MeasurementFault> {
    (model_total > 1.0 + BOUND_MARGIN).then_some(MeasurementFault::TotalAboveOne {
        theta_in_deg,
        phi_in_deg,
        readings_total,
        model_total,
    })
}

/// What one scan's readings say of themselves, before any fit: what a scan record keeps when
/// the scan is read in.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScanCheck {
    pub component: Component,
    pub band: SpectralBand,
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    pub readings: usize,
    /// The readings alone, and with their mirror images in the plane of incidence (what an
    /// isotropic sample's fit counts).
    pub coverage: Coverage,
    pub coverage_isotropic: Coverage,
    /// The scan is partial on purpose: its coverage is reported, not required.
    pub partial: bool,
    /// BSDF x |cos| integrated over the readings' triangles (nothing beyond their hull).
    pub readings_total: f64,
    /// The same with the peak fitted apart (what the bounds are judged on:
    /// [`total_faults`]), as the fit's model does.
    pub total: f64,
    pub negative_readings: usize,
    /// The bounds this scan breaks (alone, or with the other side's scan at its incidence).
    pub faults: Vec<MeasurementFault>,
}

impl ScanCheck {
    /// Complete enough to fit: partial on purpose, or covering what at least an isotropic
    /// sample needs (an anisotropic fit needs [`Self::coverage`] complete).
    pub fn fits(&self) -> bool {
        self.partial || self.coverage_isotropic.is_complete()
    }
}

/// Every scan's check, in the set's order; scans whose angles are unusable are left out (the
/// fit refuses them with their place).
pub fn check_set(set: &MeasurementSet) -> Vec<ScanCheck> {
    let mut out: Vec<ScanCheck> = set
        .scans
        .iter()
        .filter_map(|s| {
            let incident = s.incident().ok()?;
            let readings = s.exit_readings();
            let exits: Vec<Direction> = readings.iter().map(|r| r.0).collect();
            let side = s.component.exit_side();
            let readings_total = trapezoid_total(&readings);
            let floor = crate::fit::noise_floor(readings.iter().map(|r| r.1));
            let total = crate::fit::scan::build_scan(
                s.component,
                incident,
                &readings,
                crate::fit::scan::Scale {
                    floor,
                    asinh: false,
                },
                CHECK_GRID,
                &crate::fit::peak::PeakSettings::default(),
            )
            .total();
            let angles = (s.theta_in_deg, s.phi_in_deg);
            let faults = if s.band.is_colour_channel() {
                Vec::new()
            } else {
                total_faults(angles, readings_total, total)
                    .into_iter()
                    .chain(
                        StatedFloor::of(&s.metadata)
                            .and_then(|f| negative_fault(angles, &readings, &f)),
                    )
                    .collect()
            };
            Some(ScanCheck {
                component: s.component,
                band: s.band,
                theta_in_deg: s.theta_in_deg,
                phi_in_deg: s.phi_in_deg,
                readings: readings.len(),
                coverage: coverage(&exits, side, None),
                coverage_isotropic: coverage(&exits, side, Some(incident.phi_deg())),
                partial: s.partial,
                readings_total,
                total,
                negative_readings: readings.iter().filter(|r| r.1 < 0.0).count(),
                faults,
            })
        })
        .collect();
    // Transmission and reflection of one incidence, side and band read above 1 together.
    let mut found: Vec<(usize, MeasurementFault)> = Vec::new();
    for (ti, t) in out.iter().enumerate() {
        if !t.component.is_transmission() || t.band.is_colour_channel() {
            continue;
        }
        let side = t.component.incident_side();
        let reflection = Component::from_sides(side, side);
        for (ri, r) in out
            .iter()
            .enumerate()
            .filter(|(_, r)| r.band == t.band && r.component == reflection)
        {
            if let Some(fault) = energy_fault(
                (t.theta_in_deg, t.phi_in_deg, t.total),
                (r.theta_in_deg, r.phi_in_deg, r.total),
            ) {
                found.push((ti, fault.clone()));
                found.push((ri, fault));
            }
        }
    }
    for (k, f) in found {
        out[k].faults.push(f);
    }
    out
}

/// The fault of a transmission and a reflection total (theta_in, phi_in, total) read at one
/// incidence (within half a degree) that sum above 1 beyond [`BOUND_MARGIN`]; `None` for two
/// incidences, or a sum within the bound.
pub fn energy_fault(
    (theta_t, phi_t, transmission): (f64, f64, f64),
    (theta_r, phi_r, reflection): (f64, f64, f64),
) -> Option<MeasurementFault> {
    let same = match (
        Direction::from_angles_deg(theta_t, phi_t),
        Direction::from_angles_deg(theta_r, phi_r),
    ) {
        (Ok(a), Ok(b)) => a.angle_to_deg(&b) < 0.5,
        _ => false,
    };
    (same && transmission + reflection > 1.0 + BOUND_MARGIN).then_some(
        MeasurementFault::EnergyAboveOne {
            theta_in_deg: theta_t,
            phi_in_deg: phi_t,
            transmission,
            reflection,
        },
    )
}

/// How much of its exit hemisphere a scan reads.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Coverage {
    /// The share of the hemisphere's projected solid angle within the sampling radius of a
    /// reading (or of a reading's image under the sample's symmetry).
    pub share: f64,
    pub sampling_radius_deg: f64,
    /// The largest angle from an exit direction to its nearest reading, and that direction
    /// (theta from the exit side's normal, phi).
    pub largest_gap_deg: f64,
    pub gap_theta_deg: f64,
    pub gap_phi_deg: f64,
}

impl Coverage {
    pub fn is_complete(&self) -> bool {
        self.share >= REQUIRED_COVERAGE
    }
}

/// The coverage of `exits` on `side`; `mirror_phi_deg` is the azimuth of a mirror plane
/// through the normal that the sample's symmetry maps the scan onto itself with (an isotropic
/// sample's plane of incidence), whose images of the readings count as read.
pub fn coverage(exits: &[Direction], side: Side, mirror_phi_deg: Option<f64>) -> Coverage {
    let own: Vec<[f64; 3]> = exits.iter().map(|d| d.xyz()).collect();
    let own_index = ByPolarAngle::new(&own);
    let radius_deg = sampling_radius_deg(&own);
    let cos_radius = radius_deg.to_radians().cos();
    // The readings and, under a mirror symmetry, their images across the plane through the
    // normal at azimuth phi (the scan's own index when there are none).
    let with_images = mirror_phi_deg.map(|phi| {
        let (s, c) = phi.to_radians().sin_cos();
        let mut points = own.clone();
        points.extend(own.iter().map(|&[x, y, z]| {
            let along = x * c + y * s;
            let across = -x * s + y * c;
            [along * c + across * s, along * s - across * c, z]
        }));
        ByPolarAngle::new(&points)
    });
    let readings = with_images.as_ref().unwrap_or(&own_index);
    // Per cell: the cosine of the angle to the nearest reading, and the cell's direction.
    let cells: Vec<(f64, Direction)> = (0..CELLS * CELLS)
        .into_par_iter()
        .map(|k| {
            let d = exit_from_square(
                ((k / CELLS) as f64 + 0.5) / CELLS as f64,
                ((k % CELLS) as f64 + 0.5) / CELLS as f64,
                side,
            );
            (readings.nearest_cos(d.xyz(), false), d)
        })
        .collect();
    let read = cells.iter().filter(|c| c.0 >= cos_radius).count();
    let (gap_cos, at) = cells
        .iter()
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .copied()
        .expect("a grid of cells");
    Coverage {
        share: read as f64 / cells.len() as f64,
        sampling_radius_deg: radius_deg,
        largest_gap_deg: gap_cos.clamp(-1.0, 1.0).acos().to_degrees(),
        gap_theta_deg: at.abs_cos_theta().min(1.0).acos().to_degrees(),
        gap_phi_deg: at.phi_deg(),
    }
}

/// [`MIN_SAMPLING_RADIUS_DEG`], or [`RADIUS_PER_SPACING`] times the readings' spacing when that
/// is larger. Readings at one direction (copies) have no spacing.
fn sampling_radius_deg(all: &[[f64; 3]]) -> f64 {
    // One reading per cell of the coverage grid (the first in scan order).
    let mut seen = vec![false; CELLS * CELLS];
    let representatives: Vec<[f64; 3]> = all
        .iter()
        .filter(|p| {
            let (a, b) = disk_to_square(p[0], p[1]);
            let cell = |x: f64| ((x * CELLS as f64) as usize).min(CELLS - 1);
            let k = cell(a) * CELLS + cell(b);
            !std::mem::replace(&mut seen[k], true)
        })
        .copied()
        .collect();
    let index = ByPolarAngle::new(&representatives);
    let mut nearest: Vec<f64> = representatives
        .par_iter()
        .map(|p| index.nearest_cos(*p, true))
        // A lone reading (or copies of one) has no neighbour.
        .filter(|c| *c > -1.0)
        .map(|c| c.clamp(-1.0, 1.0).acos().to_degrees())
        .collect();
    if nearest.is_empty() {
        return MIN_SAMPLING_RADIUS_DEG;
    }
    nearest.sort_by(f64::total_cmp);
    let p90 = nearest[(nearest.len() - 1) * 9 / 10];
    (RADIUS_PER_SPACING * p90).max(MIN_SAMPLING_RADIUS_DEG)
}

/// Directions sorted by their angle from +z, for nearest-neighbour searches: two directions
/// are at least as far apart as their polar angles, so a search walks out from the query's
/// polar angle and stops where that difference passes the best angle found (compared as
/// cosines: cos(a - b) = cos a cos b + sin a sin b).
struct ByPolarAngle {
    /// (polar angle in rad, its cosine and sine, unit vector), by polar angle.
    points: Vec<(f64, f64, f64, [f64; 3])>,
}

impl ByPolarAngle {
    fn new(points: &[[f64; 3]]) -> Self {
        let mut points: Vec<(f64, f64, f64, [f64; 3])> = points
            .iter()
            .map(|p| {
                let polar = p[2].clamp(-1.0, 1.0).acos();
                (polar, polar.cos(), polar.sin(), *p)
            })
            .collect();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        ByPolarAngle { points }
    }

    /// The cosine of the angle from `e` to the nearest direction (-1 when there is none);
    /// with `apart`, directions within 1e-6 rad of `e` (itself, and copies) do not count.
    fn nearest_cos(&self, e: [f64; 3], apart: bool) -> f64 {
        let polar = e[2].clamp(-1.0, 1.0).acos();
        let (cq, sq) = (polar.cos(), polar.sin());
        let start = self.points.partition_point(|p| p.0 < polar);
        let mut best = -1.0f64;
        // Within reach: the polar angles' difference is at most the best angle so far.
        let reach = |p: &(f64, f64, f64, [f64; 3]), best: f64| cq * p.1 + sq * p.2 >= best;
        let (mut up, mut down) = (start, start);
        loop {
            let up_open = up < self.points.len() && reach(&self.points[up], best);
            let down_open = down > 0 && reach(&self.points[down - 1], best);
            if !up_open && !down_open {
                break;
            }
            let mut visit = |p: &[f64; 3]| {
                let c = p[0] * e[0] + p[1] * e[1] + p[2] * e[2];
                if c > best && !(apart && c > 1.0 - 1e-12) {
                    best = c;
                }
            };
            if up_open {
                visit(&self.points[up].3);
                up += 1;
            }
            if down_open {
                down -= 1;
                visit(&self.points[down].3);
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rings every `step` degrees to 89, about `step` apart in azimuth, within `phi_range`.
    fn ring_grid(step: f64, phi_range: (f64, f64)) -> Vec<Direction> {
        let mut out = vec![Direction::FRONT_NORMAL];
        let mut t = step;
        while t < 90.0 {
            let n = ((360.0 * t.to_radians().sin() / step).round() as usize).max(4);
            for k in 0..n {
                let p = k as f64 * 360.0 / n as f64;
                if (phi_range.0..=phi_range.1).contains(&p) {
                    out.push(Direction::from_angles_deg(t, p).unwrap());
                }
            }
            t += step;
        }
        out
    }

    #[test]
    fn a_detectors_dark_noise_judges_grazing_readings_by_their_own_floor() {
        let meta = |k: &str, v: &str| vec![(k.to_string(), v.to_string())];
        let dark = StatedFloor::of(&meta("dark_noise_per_sr", "1e-5")).unwrap();
        assert_eq!(StatedFloor::of(&meta("dark_noise_per_sr", "0")), None);
        assert_eq!(StatedFloor::of(&meta("noise_relative", "0.02")), None);
        let normal = Direction::FRONT_NORMAL;
        let grazing = Direction::from_angles_deg(84.0, 0.0).unwrap();
        assert!((dark.at(&normal) - 1e-5).abs() < 1e-18);
        // cos 84 degrees is 0.105: the same current's noise is 9.6 times the BSDF there.
        assert!((dark.at(&grazing) / 1e-5 - 1.0 / 84f64.to_radians().cos()).abs() < 1e-9);
        // -3e-4 / sr is 30 floors below zero at the normal, 3.1 at 84 degrees: noise there.
        let angles = (0.0, 0.0);
        assert_eq!(negative_fault(angles, &[(grazing, -3e-4)], &dark), None);
        let Some(MeasurementFault::BelowNoiseFloor {
            lowest_per_sr,
            floor_per_sr,
            ..
        }) = negative_fault(angles, &[(grazing, -3e-4), (normal, -3e-4)], &dark)
        else {
            panic!("-3e-4 / sr at the normal is a fault")
        };
        assert_eq!((lowest_per_sr, floor_per_sr), (-3e-4, dark.at(&normal)));
        // A floor the same everywhere (a virtual sample's) judges both alike.
        let flat = StatedFloor::of(&meta("noise_floor_per_sr", "1e-5")).unwrap();
        assert!(negative_fault(angles, &[(grazing, -3e-4)], &flat).is_some());
    }

    #[test]
    fn the_polar_angle_search_finds_the_nearest_of_every_reading() {
        // Pseudo-random directions on the front hemisphere, and queries among them.
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let points: Vec<[f64; 3]> = (0..500)
            .map(|_| exit_from_square(next(), next(), Side::Front).xyz())
            .collect();
        let index = ByPolarAngle::new(&points);
        for _ in 0..200 {
            let e = exit_from_square(next(), next(), Side::Front).xyz();
            let brute = points
                .iter()
                .map(|p| p[0] * e[0] + p[1] * e[1] + p[2] * e[2])
                .fold(-1.0, f64::max);
            assert_eq!(index.nearest_cos(e, false), brute);
        }
        for p in &points {
            let brute = points
                .iter()
                .map(|q| p[0] * q[0] + p[1] * q[1] + p[2] * q[2])
                .filter(|c| *c <= 1.0 - 1e-12)
                .fold(-1.0, f64::max);
            assert_eq!(index.nearest_cos(*p, true), brute);
        }
    }

    #[test]
    fn a_scan_on_the_engine_s_grid_reads_its_whole_hemisphere() {
        for step in [5.0, 10.0] {
            let c = coverage(&ring_grid(step, (0.0, 360.0)), Side::Front, None);
            assert!(c.is_complete() && c.share > 0.99, "{step}: {c:?}");
            assert!(c.largest_gap_deg < step, "{step}: {c:?}");
        }
    }

    #[test]
    fn a_dense_peak_refinement_does_not_shrink_a_coarse_grid_s_radius() {
        // A 15-degree first pass and a 0.4-degree square of +-6 degrees around 30 degrees:
        // far more refinement readings than grid readings.
        let mut scan = ring_grid(15.0, (0.0, 360.0));
        let grid = scan.len();
        for a in -15..=15 {
            for b in -15..=15 {
                let (t, p) = (
                    30.0 + 0.4 * a as f64,
                    0.4 * b as f64 / 30f64.to_radians().sin(),
                );
                scan.push(Direction::from_angles_deg(t, p).unwrap());
            }
        }
        assert!(scan.len() > 5 * grid);
        let c = coverage(&scan, Side::Front, None);
        assert!(c.is_complete(), "{c:?}");
        assert!(c.sampling_radius_deg > 15.0, "{c:?}");
    }

    #[test]
    fn readings_packed_near_one_direction_leave_the_hemisphere_unread() {
        // 91 readings within 3 degrees of the normal (the through direction at 0 degrees).
        let mut near = Vec::new();
        for a in 0..7 {
            for b in 0..13 {
                near.push(Direction::from_angles_deg(0.5 * a as f64, 30.0 * b as f64).unwrap());
            }
        }
        let c = coverage(&near, Side::Front, None);
        assert!(!c.is_complete(), "{c:?}");
        assert!(c.share < 0.02, "{c:?}");
        // The gap reaches the rim (the outermost cells' centres are at 75.6 degrees).
        assert!(c.largest_gap_deg > 70.0 && c.gap_theta_deg > 75.0, "{c:?}");
        assert_eq!(c.sampling_radius_deg, MIN_SAMPLING_RADIUS_DEG);
    }

    #[test]
    fn copies_of_one_reading_are_one_reading() {
        let d = Direction::from_angles_deg(40.0, 120.0).unwrap();
        let c = coverage(&vec![d; 100], Side::Front, None);
        assert_eq!(c.sampling_radius_deg, MIN_SAMPLING_RADIUS_DEG);
        assert!(c.share < 0.01, "{c:?}");
    }

    #[test]
    fn a_mirror_symmetric_sample_needs_half_the_hemisphere() {
        let half = ring_grid(5.0, (0.0, 180.0));
        let alone = coverage(&half, Side::Front, None);
        // Half, and the sampling radius (1.5 times the 5-degree spacing) past its edges.
        assert!(!alone.is_complete() && alone.share < 0.6, "{alone:?}");
        // Mirrored in the plane through phi = 0 (an isotropic sample's plane of incidence).
        let mirrored = coverage(&half, Side::Front, Some(0.0));
        assert!(mirrored.share > 0.99, "{mirrored:?}");
    }
}
