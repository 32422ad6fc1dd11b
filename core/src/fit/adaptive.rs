//! Where an incident direction's scan should measure next: the current model of its readings,
//! its estimated error per Klems exit patch ([`super::uncertainty`]), and new exit directions in
//! the patches where one more reading lowers the totals' error most, each in the largest gap
//! between readings there (the centroid of the patch's largest Delaunay triangle on the
//! equal-area disk), until the estimated error of every hemispherical total the incidence
//! lights is within a target.

use super::grid::from_disk;
use super::peak::PeakSettings;
use super::scan::{Scale, build_scan_triangulated};
use super::uncertainty::{CellPatches, NoiseModel, estimate};
use crate::component::Component;
use crate::geom::{Direction, Side};
use crate::klems::KlemsBasis;

/// Cells per side of the raster the steering model is built on: coarser than a fit's (it is
/// rebuilt after every batch), fine enough for the patches' means.
const STEERING_GRID: usize = 64;

/// A new direction closer than this to a reading or an earlier proposal is not proposed again
/// (degrees): what the axes resolve.
const MIN_SEPARATION_DEG: f64 = 0.05;

/// The detector's move that costs as much instrument time as one reading (its settle and read),
/// degrees, when the instrument states none: 10, as on the virtual lab's time model (0.5 s a
/// reading, 20 degrees a second).
pub const DEFAULT_TRAVEL_DEG_PER_READING: f64 = 10.0;

/// What the model of the readings so far says.
#[derive(Debug, Clone, PartialEq)]
pub struct Steering {
    /// The largest estimated error of a hemispherical total the incidence lights (one per exit
    /// side read).
    pub estimated_error: f64,
    /// Where to measure next, in the order to read them (each the one of most gain per
    /// reading and move from the one before).
    pub exits: Vec<Direction>,
}

/// The instrument's noise as the readings of one incident direction show it: the floor from
/// the negative readings, the relative part as the instrument states it (`stated_relative`: a
/// calibration's beam noise) or, when nothing does, from the readings' cross-validation on
/// each exit side ([`NoiseModel::estimated`]), which the curvature a coarse first pass leaves
/// between its readings inflates. The beam reference's scale error is left out: no placement
/// of readings lowers it, and a target below it would never be met.
pub fn noise_of(readings: &[(Direction, f64)], stated_relative: Option<f64>) -> NoiseModel {
    let floor = super::noise_floor(readings.iter().map(|r| r.1));
    if let Some(relative) = stated_relative.filter(|r| r.is_finite() && *r >= 0.0) {
        return NoiseModel {
            relative,
            floor_per_sr: floor,
            scale_relative: 0.0,
            stated: true,
        };
    }
    let mut misses: Vec<(f64, f64)> = Vec::new();
    for side in [Side::Front, Side::Back] {
        let pts: Vec<(f64, f64, [f64; 1])> = readings
            .iter()
            .filter(|(d, _)| d.side() == Some(side))
            .map(|(d, v)| {
                let (u, w) = super::grid::to_disk(d);
                (u, w, [*v])
            })
            .collect();
        if pts.len() < 4 {
            continue;
        }
        let tri = super::grid::triangulate(&pts);
        use spade::Triangulation;
        let values: Vec<f64> = tri.vertices().map(|v| v.data().value[0]).collect();
        misses.extend(super::uncertainty::misses(&tri, 0).into_iter().zip(values));
    }
    NoiseModel::estimated(&misses, floor)
}

/// What a steered point is booked at, in first-pass points: its leg is about one reading's
/// worth of the detector's move (the steering takes a longer one only where its gain pays for
/// it), where a first-pass point moves a short step along its ring. The virtual lab's steered
/// readings cost 1.5 to 1.6 times its fixed plan's average (the adaptive scans test checks
/// the booking holds there).
pub const STEERED_POINT_COST: f64 = 2.0;

/// The estimate and up to `batch` new exit directions for the readings (exit, BSDF) of one
/// incident direction. Directions in `tried` (proposed before and not read: out of reach or
/// range) are not proposed again. `travel_deg_per_reading` is the instrument's: the detector's
/// move that takes as long as one reading, which the path between the exits weighs.
pub fn steer(
    incident: &Direction,
    readings: &[(Direction, f64)],
    noise: &NoiseModel,
    batch: usize,
    tried: &[Direction],
    travel_deg_per_reading: f64,
) -> Steering {
    let Some(lit) = incident.side() else {
        return Steering {
            estimated_error: 0.0,
            exits: Vec::new(),
        };
    };
    let basis = KlemsBasis::full();
    let lambdas = basis.lambdas_sr();
    let scale = Scale {
        floor: noise.floor_per_sr.max(1e-12),
        asinh: false,
    };
    let mut estimated_error: f64 = 0.0;
    // (flux error, proposed exit) per patch of both sides.
    let mut candidates: Vec<(f64, Direction)> = Vec::new();
    for exit_side in [Side::Front, Side::Back] {
        let on_side: Vec<(Direction, f64)> = readings
            .iter()
            .filter(|(d, _)| d.side() == Some(exit_side))
            .copied()
            .collect();
        if on_side.len() < 3 {
            continue;
        }
        let component = Component::from_sides(lit, exit_side);
        let (model, tri) = build_scan_triangulated(
            component,
            *incident,
            &on_side,
            scale,
            STEERING_GRID,
            &PeakSettings::default(),
        );
        let u = estimate(
            &tri,
            &model,
            component,
            crate::band::SpectralBand::Visible,
            noise,
            (&basis, CellPatches::full(exit_side)),
        );
        estimated_error = estimated_error.max(u.total_error(&basis));
        // The largest triangle whose centroid lies in each patch.
        let mut widest: Vec<Option<(f64, (f64, f64))>> = vec![None; basis.len()];
        {
            use spade::Triangulation;
            for f in tri.inner_faces() {
                let [a, b, c] = f.vertices();
                let (pa, pb, pc) = (a.position(), b.position(), c.position());
                let area =
                    0.5 * ((pb.x - pa.x) * (pc.y - pa.y) - (pc.x - pa.x) * (pb.y - pa.y)).abs();
                let centroid = ((pa.x + pb.x + pc.x) / 3.0, (pa.y + pb.y + pc.y) / 3.0);
                let o = basis
                    .exit_patch(&from_disk(centroid.0, centroid.1, exit_side))
                    .0;
                if widest[o].is_none_or(|(best, _)| area > best) {
                    widest[o] = Some((area, centroid));
                }
            }
        }
        let mut read_in = vec![0usize; basis.len()];
        for (d, _) in &on_side {
            read_in[basis.exit_patch(d).0] += 1;
        }
        for (o, lambda) in lambdas.iter().enumerate() {
            // Ranked by what one more reading there takes off the total's squared error: a
            // patch's squared error falls as one over its readings, so the next one takes off
            // about that square over their number. The largest flux error first would crowd
            // the readings where the patches are widest (near the normal), not where they
            // lower the total most.
            let flux_error = u.patch_error_per_sr(o) * lambda;
            let error = flux_error * flux_error / read_in[o].max(1) as f64;
            let at = match widest[o] {
                Some((_, (x, y))) => from_disk(x, y, exit_side),
                // No triangle's centroid in the patch: the readings leave it open; its centre.
                None => basis.exit_centre(crate::klems::PatchIndex(o), exit_side),
            };
            candidates.push((error, at));
        }
    }
    // The readable candidates: not on a reading, nor proposed before.
    let mut open: Vec<(f64, Direction)> = Vec::with_capacity(candidates.len());
    for (gain, d) in candidates {
        let near = |e: &Direction| e.angle_to_deg(&d) < MIN_SEPARATION_DEG;
        if gain > 0.0
            && d.abs_cos_theta() >= 1e-3
            && !readings.iter().any(|(e, _)| near(e))
            && !tried.iter().any(near)
            && !open.iter().any(|(_, e)| near(e))
        {
            open.push((gain, d));
        }
    }
    // A path from the last reading, each next exit the one of most gain per cost (a reading
    // and the detector's move to it): a batch spread over both hemispheres costs the moves as
    // much as its readings, and the ring grid a fixed plan reads costs it a fraction.
    let mut ordered: Vec<Direction> = Vec::with_capacity(batch);
    let mut at = readings.last().map(|r| r.0);
    while ordered.len() < batch && !open.is_empty() {
        let per_cost = |(gain, d): &(f64, Direction)| {
            gain / (1.0 + at.map_or(0.0, |a| a.angle_to_deg(d)) / travel_deg_per_reading)
        };
        let k = (0..open.len())
            .max_by(|&i, &j| per_cost(&open[i]).total_cmp(&per_cost(&open[j])))
            .unwrap_or(0);
        let (_, d) = open.swap_remove(k);
        at = Some(d);
        ordered.push(d);
    }
    shorten_path(readings.last().map(|r| r.0), &mut ordered);
    Steering {
        estimated_error,
        exits: ordered,
    }
}

/// Shortens the path through `path` from `start` by 2-opt moves: a stretch is read in reverse
/// where that shortens the detector's moves. The exits are the same, so is what they estimate.
fn shorten_path(start: Option<Direction>, path: &mut [Direction]) {
    let Some(start) = start else {
        return;
    };
    let n = path.len();
    let d = |a: &Direction, b: &Direction| a.angle_to_deg(b);
    let mut improved = true;
    while improved {
        improved = false;
        for i in 0..n {
            let before = if i == 0 { start } else { path[i - 1] };
            for j in i + 1..n {
                let after = path.get(j + 1);
                let old = d(&before, &path[i]) + after.map_or(0.0, |a| d(&path[j], a));
                let new = d(&before, &path[j]) + after.map_or(0.0, |a| d(&path[i], a));
                if new < old - 1e-9 {
                    path[i..=j].reverse();
                    improved = true;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring_grid(step: f64, side: Side) -> Vec<Direction> {
        let mut out = Vec::new();
        let rings = (90.0 / step) as usize;
        for k in 0..rings {
            let t = (k as f64 + 0.5) * step;
            let n = ((360.0 * t.to_radians().sin() / step).round() as usize).max(1);
            for j in 0..n {
                let theta = if side == Side::Front { t } else { 180.0 - t };
                out.push(
                    Direction::from_angles_deg(theta, (j as f64 + 0.5) * 360.0 / n as f64).unwrap(),
                );
            }
        }
        out
    }

    #[test]
    fn a_lobe_draws_the_next_readings_and_more_readings_lower_the_estimate() {
        // Lambertian 0.1 and a Gaussian lobe of 6 degrees around theta 30 on the front side.
        let lobe = Direction::from_angles_deg(30.0, 0.0).unwrap();
        let f = |d: &Direction| {
            let a = d.angle_to_deg(&lobe).to_radians();
            0.1 / std::f64::consts::PI + 2.0 * (-a * a / (2.0 * 6f64.to_radians().powi(2))).exp()
        };
        let incident = Direction::from_angles_deg(30.0, 180.0).unwrap();
        let noise = NoiseModel {
            relative: 0.0,
            floor_per_sr: 1e-4,
            scale_relative: 0.0,
            stated: true,
        };
        let mut readings: Vec<(Direction, f64)> = ring_grid(15.0, Side::Front)
            .into_iter()
            .map(|d| (d, f(&d)))
            .collect();
        let first = steer(
            &incident,
            &readings,
            &noise,
            8,
            &[],
            DEFAULT_TRAVEL_DEG_PER_READING,
        );
        assert_eq!(first.exits.len(), 8);
        assert!(
            first
                .exits
                .iter()
                .take(4)
                .all(|d| d.angle_to_deg(&lobe) < 25.0),
            "the most uncertain patches are on the lobe: {:?}",
            first
                .exits
                .iter()
                .map(|d| d.to_angles_deg())
                .collect::<Vec<_>>()
        );
        let mut last = first.estimated_error;
        let mut proposals = first.exits;
        for _ in 0..6 {
            readings.extend(proposals.iter().map(|d| (*d, f(d))));
            let next = steer(
                &incident,
                &readings,
                &noise,
                16,
                &[],
                DEFAULT_TRAVEL_DEG_PER_READING,
            );
            proposals = next.exits;
            last = next.estimated_error;
        }
        assert!(
            last < 0.5 * first.estimated_error,
            "{} -> {last}",
            first.estimated_error
        );
        // Nothing is proposed twice, nor on a reading.
        for d in &proposals {
            assert!(
                readings
                    .iter()
                    .all(|(e, _)| e.angle_to_deg(d) >= MIN_SEPARATION_DEG)
            );
        }
        let again = steer(
            &incident,
            &readings,
            &noise,
            16,
            &proposals,
            DEFAULT_TRAVEL_DEG_PER_READING,
        );
        assert!(again.exits.iter().all(|d| {
            proposals
                .iter()
                .all(|p| p.angle_to_deg(d) >= MIN_SEPARATION_DEG)
        }));
    }

    #[test]
    fn a_dearer_move_shortens_the_detectors_path() {
        // A uniform sample read on a 15-degree grid on both sides: every patch's gain is its
        // noise, and the exits worth most lie all over both hemispheres.
        let f = |_: &Direction| 0.3 / std::f64::consts::PI;
        let incident = Direction::from_angles_deg(30.0, 180.0).unwrap();
        let noise = NoiseModel {
            relative: 0.02,
            floor_per_sr: 1e-4,
            scale_relative: 0.0,
            stated: true,
        };
        let readings: Vec<(Direction, f64)> = [Side::Front, Side::Back]
            .into_iter()
            .flat_map(|s| ring_grid(15.0, s))
            .map(|d| (d, f(&d)))
            .collect();
        let path = |travel_deg_per_reading: f64| {
            let s = steer(
                &incident,
                &readings,
                &noise,
                32,
                &[],
                travel_deg_per_reading,
            );
            assert_eq!(s.exits.len(), 32);
            let mut at = readings.last().unwrap().0;
            s.exits
                .iter()
                .map(|d| {
                    let a = at.angle_to_deg(d);
                    at = *d;
                    a
                })
                .sum::<f64>()
        };
        let (free, dear) = (path(1e9), path(1.0));
        eprintln!("path with free moves {free:.0} deg, with dear ones {dear:.0} deg");
        assert!(dear < 0.5 * free, "{dear} against {free}");
    }

    #[test]
    fn a_batch_is_read_in_a_shorter_order_and_nothing_else_changes() {
        // A ring of 24 exits at 40 degrees, taken every 7th around: a star, 24 legs of about
        // 60 degrees. The ring in its order is legs of 9.6 degrees.
        let ring = |k: usize| Direction::from_angles_deg(40.0, k as f64 * 15.0).unwrap();
        let start = Direction::FRONT_NORMAL;
        let mut path: Vec<Direction> = (0..24).map(|k| ring(k * 7 % 24)).collect();
        let length = |p: &[Direction]| {
            let mut at = start;
            p.iter()
                .map(|d| {
                    let a = at.angle_to_deg(d);
                    at = *d;
                    a
                })
                .sum::<f64>()
        };
        let before = length(&path);
        let mut set: Vec<Direction> = path.clone();
        shorten_path(Some(start), &mut path);
        let after = length(&path);
        eprintln!("{before:.0} deg, then {after:.0} deg");
        assert!(after < 0.3 * before, "{after} against {before}");
        // The same exits, the first leg still from the start.
        let key = |d: &Direction| (d.phi_deg() * 1e6).round() as i64;
        set.sort_by_key(key);
        let mut read = path.clone();
        read.sort_by_key(key);
        assert_eq!(set, read);
        // Around the ring once: 40 degrees out, 23 legs of 15 degrees' azimuth at 40 degrees.
        assert!(
            after < 40.0 + 23.0 * 15.0 * 40f64.to_radians().sin() + 1.0,
            "{after}"
        );
    }
}
