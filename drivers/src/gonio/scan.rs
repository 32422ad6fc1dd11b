//! Scan planning, peak finding and refinement, and hemispherical totals: the pure half of the scan
//! engine. For each incident direction the detector runs a first pass over a ring grid (the full
//! sphere or one hemisphere at a given step); peaks found in that pass are refined with a square
//! patch or a spiral at a finer step (Ward et al. 2021, Fig. 2: "automatic refinement of peak
//! regions").
//!
//! The first-pass grid partitions the sphere: ring k spans theta [k h, (k+1) h], its cells split
//! phi evenly, and each sample carries its cell's exact solid angle, so sum(f |cos| dOmega) is a
//! midpoint-rule hemispherical integral. Refinement samples live in the tangent plane at the peak
//! (gnomonic projection, dOmega = dx dy / (1 + x^2 + y^2)^(3/2)).

use nalgebra::{UnitVector3, Vector3};
use serde::{Deserialize, Serialize};

use super::kinematics::{angle_between, from_angles_deg};

/// Which part of the exit sphere the first pass covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum Coverage {
    Sphere,
    /// theta_out 0..=90 (the front side).
    Front,
    /// theta_out 90..=180 (the back side).
    Back,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum Pattern {
    Square,
    /// Vogel's (golden-angle) spiral, outwards from the peak: equal areas, no straight rows.
    Spiral,
}

/// How the peaks of a first pass are refined. Pattern, step and radius are required in JSON; the
/// thresholds default to [`Refinement::default`]'s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct Refinement {
    pub pattern: Pattern,
    pub step_deg: f64,
    /// Half-width (square) or radius (spiral) of the refined region.
    pub radius_deg: f64,
    /// A peak must reach this fraction of the pass's largest value...
    #[serde(default = "Refinement::default_min_fraction_of_max")]
    pub min_fraction_of_max: f64,
    /// ...and this multiple of the pass's median value.
    #[serde(default = "Refinement::default_min_over_median")]
    pub min_over_median: f64,
    #[serde(default = "Refinement::default_max_peaks")]
    pub max_peaks: usize,
}

impl Default for Refinement {
    fn default() -> Self {
        Refinement {
            pattern: Pattern::Square,
            step_deg: 1.0,
            radius_deg: 5.0,
            min_fraction_of_max: Self::default_min_fraction_of_max(),
            min_over_median: Self::default_min_over_median(),
            max_peaks: Self::default_max_peaks(),
        }
    }
}

impl Refinement {
    fn default_min_fraction_of_max() -> f64 {
        0.05
    }
    fn default_min_over_median() -> f64 {
        20.0
    }
    fn default_max_peaks() -> usize {
        3
    }

    /// A square that resolves a peak as wide as a beam of full width at half maximum
    /// `beam_fwhm_deg`: step FWHM / 5, half-width 3 FWHM (31 x 31 samples over the peak and its
    /// shoulders).
    pub fn square_for_beam(beam_fwhm_deg: f64) -> Refinement {
        Refinement {
            pattern: Pattern::Square,
            step_deg: beam_fwhm_deg / 5.0,
            radius_deg: 3.0 * beam_fwhm_deg,
            ..Refinement::default()
        }
    }
}

/// Sampling steered by the estimated error of the current model, after the first pass and the
/// peaks' refinement: batch after batch where that error is largest, until it is within
/// `target_error` or the incident direction has taken `max_points`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct Adaptive {
    /// The estimated error of each hemispherical total (transmission, reflection) of an
    /// incident direction to stop at (absolute, a fraction of the incident flux).
    pub target_error: f64,
    /// The most points one incident direction may take, first pass and refinement included.
    pub max_points: usize,
    /// Points measured between two estimates.
    #[serde(default = "Adaptive::default_batch")]
    pub batch: usize,
}

impl Adaptive {
    pub fn default_batch() -> usize {
        16
    }
}

/// What steering says after a batch: the estimated error of the model so far, and where to
/// measure next (empty: nothing more worth measuring).
#[derive(Debug, Clone, PartialEq)]
pub struct Steering {
    pub estimated_error: f64,
    pub exits: Vec<UnitVector3<f64>>,
}

/// Asked after each batch of an adaptive plan with the incident direction, every reading so
/// far (exit, BSDF), the batch size, and the directions proposed before that gave no reading.
pub type Steer<'a> = dyn FnMut(UnitVector3<f64>, &[(UnitVector3<f64>, f64)], usize, &[UnitVector3<f64>]) -> Steering
    + Send
    + 'a;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct ScanPlan {
    /// Incident directions, (theta_in_deg, phi_in_deg).
    pub incident: Vec<(f64, f64)>,
    pub coverage: Coverage,
    /// First-pass step over the exit sphere, degrees.
    pub step_deg: f64,
    #[serde(default)]
    pub refinement: Option<Refinement>,
    #[serde(default)]
    pub adaptive: Option<Adaptive>,
}

/// Where a sample was taken, and the solid angle it stands for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub exit: UnitVector3<f64>,
    pub solid_angle_sr: f64,
}

/// The first-pass samples, ring by ring, phi serpentine so the detector never flies back.
pub fn first_pass(coverage: Coverage, step_deg: f64) -> Vec<Sample> {
    let (lo, hi) = match coverage {
        Coverage::Sphere => (0.0, 180.0),
        Coverage::Front => (0.0, 90.0),
        Coverage::Back => (90.0, 180.0),
    };
    let rings = ((hi - lo) / step_deg).round().max(1.0) as usize;
    let h = (hi - lo) / rings as f64;
    let mut out = Vec::new();
    for k in 0..rings {
        let (t0, t1) = (lo + k as f64 * h, lo + (k + 1) as f64 * h);
        let tc = 0.5 * (t0 + t1);
        let n_phi = ((360.0 * tc.to_radians().sin() / h).round() as usize).max(1);
        let ring_sr = std::f64::consts::TAU * (t0.to_radians().cos() - t1.to_radians().cos());
        let cells: Vec<usize> = if k % 2 == 0 {
            (0..n_phi).collect()
        } else {
            (0..n_phi).rev().collect()
        };
        for j in cells {
            let phi = (j as f64 + 0.5) * 360.0 / n_phi as f64;
            out.push(Sample {
                exit: from_angles_deg(tc, phi),
                solid_angle_sr: ring_sr / n_phi as f64,
            });
        }
    }
    out
}

/// The through (-incident) and mirror directions, as zero-area probe samples: a peak narrower than
/// the first-pass step would fall between its samples, but it sits at one of these.
pub fn probes(incident: UnitVector3<f64>) -> Vec<Sample> {
    let through = -incident;
    let mirror = UnitVector3::new_unchecked(Vector3::new(-incident.x, -incident.y, incident.z));
    vec![
        Sample {
            exit: through,
            solid_angle_sr: 0.0,
        },
        Sample {
            exit: mirror,
            solid_angle_sr: 0.0,
        },
    ]
}

/// What the first pass of one incident direction reads, in order: the plan's ring grid, then the
/// through and mirror probes of `incident`.
pub fn first_pass_samples(plan: &ScanPlan, incident: UnitVector3<f64>) -> Vec<Sample> {
    let mut samples = first_pass(plan.coverage, plan.step_deg);
    samples.extend(probes(incident));
    samples
}

/// The refinement of one incident direction, planned from its first-pass readings.
#[derive(Debug, Clone, PartialEq)]
pub struct RefinementPass {
    /// The peaks found, strongest first.
    pub peaks: Vec<UnitVector3<f64>>,
    /// Per peak, the samples that refine it, in the order they are read.
    pub patches: Vec<Vec<Sample>>,
}

/// Given the first-pass readings (exit direction, BSDF) of one incident direction: its peaks and
/// the samples that refine them; `None` when the plan refines nothing.
pub fn refinement_pass(
    plan: &ScanPlan,
    readings: &[(UnitVector3<f64>, f64)],
) -> Option<RefinementPass> {
    let r = plan.refinement.as_ref()?;
    let peaks = find_peaks(readings, plan.step_deg, r);
    let patches = peaks.iter().map(|p| refinement(*p, r).0).collect();
    Some(RefinementPass { peaks, patches })
}

/// Two unit vectors spanning the tangent plane at `c`.
fn tangent_basis(c: UnitVector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if c.z.abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let e1 = helper.cross(&c).normalize();
    let e2 = c.cross(&e1);
    (e1, e2)
}

/// Refinement samples around `centre`, and the solid angle of the region they cover.
pub fn refinement(centre: UnitVector3<f64>, r: &Refinement) -> (Vec<Sample>, f64) {
    let (e1, e2) = tangent_basis(centre);
    let h = r.step_deg.to_radians().tan();
    let at = |x: f64, y: f64| UnitVector3::new_normalize(centre.into_inner() + e1 * x + e2 * y);
    let jac = |x: f64, y: f64| (1.0 + x * x + y * y).powf(-1.5);
    match r.pattern {
        Pattern::Square => {
            let n = (r.radius_deg / r.step_deg).round().max(1.0) as i64;
            let mut out = Vec::new();
            let mut region = 0.0;
            for iy in -n..=n {
                let xs: Vec<i64> = if (iy + n) % 2 == 0 {
                    (-n..=n).collect()
                } else {
                    (-n..=n).rev().collect()
                };
                for ix in xs {
                    let (x, y) = (ix as f64 * h, iy as f64 * h);
                    let w = h * h * jac(x, y);
                    region += w;
                    out.push(Sample {
                        exit: at(x, y),
                        solid_angle_sr: w,
                    });
                }
            }
            (out, region)
        }
        Pattern::Spiral => {
            let radius = r.radius_deg.to_radians().tan();
            let disc = std::f64::consts::PI * radius * radius;
            let n = (disc / (h * h)).round().max(1.0) as usize;
            let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
            let mut out = Vec::with_capacity(n);
            let mut region = 0.0;
            for k in 0..n {
                let rho = radius * ((k as f64 + 0.5) / n as f64).sqrt();
                let a = k as f64 * golden;
                let (x, y) = (rho * a.cos(), rho * a.sin());
                let w = disc / n as f64 * jac(x, y);
                region += w;
                out.push(Sample {
                    exit: at(x, y),
                    solid_angle_sr: w,
                });
            }
            (out, region)
        }
    }
}

/// Whether `d` lies inside the refined region around `centre`.
pub fn in_region(centre: UnitVector3<f64>, d: UnitVector3<f64>, r: &Refinement) -> bool {
    let c = centre.dot(&d);
    if c <= 0.0 {
        return false;
    }
    let (e1, e2) = tangent_basis(centre);
    let (x, y) = (d.dot(&e1) / c, d.dot(&e2) / c);
    let lim = r.radius_deg.to_radians().tan();
    match r.pattern {
        Pattern::Square => {
            let half = (r.radius_deg / r.step_deg).round().max(1.0) * r.step_deg.to_radians().tan()
                + 0.5 * r.step_deg.to_radians().tan();
            x.abs() <= half && y.abs() <= half
        }
        Pattern::Spiral => x.hypot(y) <= lim,
    }
}

/// Peaks of a first pass: local maxima (over neighbours within 1.5 steps) that stand out from
/// the median and reach a fraction of the maximum, strongest first, at least two region radii apart.
pub fn find_peaks(
    points: &[(UnitVector3<f64>, f64)],
    step_deg: f64,
    r: &Refinement,
) -> Vec<UnitVector3<f64>> {
    let finite: Vec<f64> = points
        .iter()
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .collect();
    if finite.is_empty() {
        return Vec::new();
    }
    let max = finite.iter().copied().fold(f64::MIN, f64::max);
    let mut sorted = finite.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2].max(0.0);
    let near = (1.5 * step_deg).to_radians();
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].1.is_finite())
        .collect();
    order.sort_by(|&a, &b| points[b].1.total_cmp(&points[a].1));
    let mut peaks: Vec<UnitVector3<f64>> = Vec::new();
    for i in order {
        let (d, v) = points[i];
        if v < r.min_fraction_of_max * max || v <= r.min_over_median * median || v <= 0.0 {
            break;
        }
        let is_local_max = points
            .iter()
            .all(|(e, w)| angle_between(d, *e) > near || *w <= v);
        let apart = peaks
            .iter()
            .all(|p| angle_between(*p, d) > 2.0 * r.radius_deg.to_radians());
        if is_local_max && apart {
            peaks.push(d);
            if peaks.len() >= r.max_peaks {
                break;
            }
        }
    }
    peaks
}

/// One measured value with where it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    pub exit: UnitVector3<f64>,
    pub bsdf_per_sr: f64,
    pub solid_angle_sr: f64,
    /// `None` for the first pass, else the index of the refined peak.
    pub peak: Option<usize>,
}

/// Hemispherical total over one side (z > 0 front, z < 0 back): integral of f |cos theta| dOmega.
/// First-pass cells whose centre falls in a refined region are replaced by the region's samples;
/// the difference between the area they covered and the region's area is filled with the level
/// at the region's rim (the median of its outermost samples).
pub fn hemispherical_total(
    points: &[Measured],
    front: bool,
    peaks: &[UnitVector3<f64>],
    r: Option<&Refinement>,
) -> f64 {
    let side = |d: UnitVector3<f64>| if front { d.z > 0.0 } else { d.z < 0.0 };
    let mut total = 0.0;
    for p in points.iter().filter(|p| p.peak.is_none() && side(p.exit)) {
        let inside = r.is_some_and(|r| peaks.iter().any(|c| in_region(*c, p.exit, r)));
        if !inside {
            total += p.bsdf_per_sr * p.exit.z.abs() * p.solid_angle_sr;
        }
    }
    let Some(r) = r else { return total };
    for (k, c) in peaks.iter().enumerate() {
        if !side(*c) {
            continue;
        }
        let replaced: f64 = points
            .iter()
            .filter(|p| p.peak.is_none() && in_region(*c, p.exit, r))
            .map(|p| p.solid_angle_sr)
            .sum();
        let mine: Vec<&Measured> = points
            .iter()
            .filter(|p| p.peak == Some(k) && side(p.exit))
            .collect();
        let region: f64 = mine.iter().map(|p| p.solid_angle_sr).sum();
        total += mine
            .iter()
            .map(|p| p.bsdf_per_sr * p.exit.z.abs() * p.solid_angle_sr)
            .sum::<f64>();
        let far = mine
            .iter()
            .map(|p| angle_between(*c, p.exit))
            .fold(0.0, f64::max);
        let mut rim: Vec<f64> = mine
            .iter()
            .filter(|p| angle_between(*c, p.exit) >= 0.8 * far)
            .map(|p| p.bsdf_per_sr * p.exit.z.abs())
            .collect();
        rim.sort_by(f64::total_cmp);
        if let Some(level) = rim.get(rim.len() / 2) {
            total += level * (replaced - region);
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn the_first_pass_partitions_the_sphere() {
        for step in [5.0, 10.0, 15.0] {
            let s = first_pass(Coverage::Sphere, step);
            let sr: f64 = s.iter().map(|x| x.solid_angle_sr).sum();
            assert!((sr - 4.0 * PI).abs() < 1e-9, "{step}: {sr}");
            let front: f64 = first_pass(Coverage::Front, step)
                .iter()
                .map(|x| x.solid_angle_sr)
                .sum();
            assert!((front - 2.0 * PI).abs() < 1e-9);
        }
    }

    #[test]
    fn plans_read_from_json_with_the_refinement_thresholds_left_out() {
        let plan: ScanPlan = serde_json::from_str(
            r#"{"incident": [[0, 0], [45, 90]], "coverage": "back", "step_deg": 5,
                "refinement": {"pattern": "spiral", "step_deg": 0.25, "radius_deg": 1.5}}"#,
        )
        .unwrap();
        assert_eq!(
            plan,
            ScanPlan {
                incident: vec![(0.0, 0.0), (45.0, 90.0)],
                coverage: Coverage::Back,
                step_deg: 5.0,
                refinement: Some(Refinement {
                    pattern: Pattern::Spiral,
                    step_deg: 0.25,
                    radius_deg: 1.5,
                    ..Refinement::default()
                }),
                adaptive: None,
            }
        );
        let back: ScanPlan = serde_json::from_str(&serde_json::to_string(&plan).unwrap()).unwrap();
        assert_eq!(back, plan);
        let no_refinement: ScanPlan =
            serde_json::from_str(r#"{"incident": [], "coverage": "sphere", "step_deg": 10}"#)
                .unwrap();
        assert_eq!(no_refinement.refinement, None);
        assert!(
            serde_json::from_str::<ScanPlan>(
                r#"{"incident": [], "coverage": "sphere", "step_deg": 10, "steps": 3}"#
            )
            .is_err()
        );
    }

    #[test]
    fn a_lambertian_sample_integrates_to_its_reflectance() {
        let rho = 0.6;
        let pts: Vec<Measured> = first_pass(Coverage::Front, 5.0)
            .iter()
            .map(|s| Measured {
                exit: s.exit,
                bsdf_per_sr: rho / PI,
                solid_angle_sr: s.solid_angle_sr,
                peak: None,
            })
            .collect();
        let t = hemispherical_total(&pts, true, &[], None);
        assert!((t - rho).abs() < 2e-3 * rho, "{t}");
    }

    #[test]
    fn refinement_regions_have_the_area_they_claim() {
        let c = UnitVector3::new_normalize(Vector3::new(0.3, -0.2, -0.9));
        for pattern in [Pattern::Square, Pattern::Spiral] {
            let r = Refinement {
                pattern,
                step_deg: 0.5,
                radius_deg: 4.0,
                ..Refinement::default()
            };
            let (s, area) = refinement(c, &r);
            let expect = match pattern {
                Pattern::Square => (8.5f64.to_radians()).powi(2),
                Pattern::Spiral => 2.0 * PI * (1.0 - 4f64.to_radians().cos()),
            };
            assert!(
                (area - expect).abs() < 0.02 * expect,
                "{pattern:?}: {area} vs {expect}"
            );
            assert!(
                s.iter()
                    .all(|x| angle_between(c, x.exit) <= 4.0f64.to_radians() * 1.5 + 1e-9)
            );
        }
    }

    #[test]
    fn a_narrow_peak_is_found_and_its_energy_recovered_by_refinement() {
        // Lambertian 0.1 plus a Gaussian peak holding 0.05 of the flux, sigma 0.6 deg, at theta 150.
        let c = from_angles_deg(150.0, 270.0);
        let sigma = 0.6f64.to_radians();
        let f = |d: UnitVector3<f64>| {
            let a = angle_between(c, d);
            0.1 / PI
                + 0.05 * (-a * a / (2.0 * sigma * sigma)).exp()
                    / (2.0 * PI * sigma * sigma)
                    / d.z.abs()
        };
        let r = Refinement {
            step_deg: 0.25,
            radius_deg: 3.0,
            ..Refinement::default()
        };
        let incident = -c;
        let mut coarse: Vec<Sample> = first_pass(Coverage::Sphere, 5.0);
        coarse.extend(probes(incident));
        let values: Vec<(UnitVector3<f64>, f64)> =
            coarse.iter().map(|s| (s.exit, f(s.exit))).collect();
        let mut pts: Vec<Measured> = coarse
            .iter()
            .map(|s| Measured {
                exit: s.exit,
                bsdf_per_sr: f(s.exit),
                solid_angle_sr: s.solid_angle_sr,
                peak: None,
            })
            .collect();
        let peaks = find_peaks(&values, 5.0, &r);
        assert_eq!(peaks.len(), 1, "one peak, the mirror probe is not one");
        assert!(
            angle_between(peaks[0], c) < 1e-9,
            "found at the through probe"
        );
        for (k, p) in peaks.iter().enumerate() {
            for s in refinement(*p, &r).0 {
                pts.push(Measured {
                    exit: s.exit,
                    bsdf_per_sr: f(s.exit),
                    solid_angle_sr: s.solid_angle_sr,
                    peak: Some(k),
                });
            }
        }
        let t = hemispherical_total(&pts, false, &peaks, Some(&r));
        assert!((t - 0.15).abs() < 0.003, "{t}");
    }
}
