//! The specular peak of one scan: the through peak of a transmission scan (the light that
//! passes the openings unscattered) or the mirror peak of a reflection scan. It is carried as
//! its own component, a Gaussian in the angle from the specular direction, because it can be
//! narrower than a degree and 10^4 times brighter than what surrounds it: no scattered-data
//! interpolant on the scan grid keeps that.
//!
//! Measured, the peak is the sample's own peak convolved with the instrument beam; its flux
//! (the direct-direct fraction) is amplitude x 2 pi sigma^2 x |cos theta| for sigma << 1 rad.

use crate::geom::Direction;

/// A fitted peak.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Flux fraction in the peak: the direct-direct transmittance (or specular reflectance).
    pub fraction: f64,
    /// Gaussian width (sigma) of the peak as measured, in radians.
    pub sigma_rad: f64,
    /// Local background under the peak, 1/sr.
    pub background_per_sr: f64,
    /// Points that took part in the fit.
    pub points_used: usize,
}

impl Peak {
    /// Peak amplitude (1/sr) at the specular direction `s`.
    pub fn amplitude_per_sr(&self, s: &Direction) -> f64 {
        self.fraction
            / (2.0
                * std::f64::consts::PI
                * self.sigma_rad
                * self.sigma_rad
                * s.abs_cos_theta().max(1e-3))
    }

    /// The peak's BSDF at angle `alpha_rad` from the specular direction.
    pub fn value_per_sr(&self, s: &Direction, alpha_rad: f64) -> f64 {
        self.amplitude_per_sr(s) * (-0.5 * (alpha_rad / self.sigma_rad).powi(2)).exp()
    }
}

/// How peaks are looked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakSettings {
    /// Points farther than this from the specular direction are not part of a peak.
    pub search_radius_deg: f64,
    /// A peak must stand this many times above its surround.
    pub min_contrast: f64,
    /// Smaller flux fractions are not worth carrying.
    pub min_fraction: f64,
    /// Width assumed when a peak is seen by a single reading (sigma, degrees).
    pub unresolved_sigma_deg: f64,
}

impl Default for PeakSettings {
    fn default() -> Self {
        PeakSettings {
            search_radius_deg: 10.0,
            min_contrast: 20.0,
            min_fraction: 1e-4,
            unresolved_sigma_deg: 0.85,
        }
    }
}

/// Readings closer than this to the peak's direction are at the direction itself.
const SAME_DIRECTION_RAD: f64 = 1e-6;

/// Looks for a peak around `s` among (exit direction, BSDF) readings, and fits it.
/// `floor_per_sr` is the noise floor, which keeps the relative weights finite.
pub fn fit_peak(
    s: &Direction,
    points: &[(Direction, f64)],
    floor_per_sr: f64,
    settings: &PeakSettings,
) -> Option<Peak> {
    let radius = settings.search_radius_deg.to_radians();
    let near: Vec<(f64, f64)> = points
        .iter()
        .filter_map(|(d, v)| {
            let a = d.angle_to_deg(s).to_radians();
            (a < radius && v.is_finite()).then_some((a, *v))
        })
        .collect();
    if near.len() < 3 {
        return lone_peak(s, points, &near, floor_per_sr, settings);
    }
    // Surround: the median of the readings in the outer half of the window; when that half
    // holds none (a patch scanned only on the peak), the lowest tenth of all readings.
    let mut outer: Vec<f64> = near
        .iter()
        .filter(|(a, _)| *a > 0.5 * radius)
        .map(|p| p.1)
        .collect();
    if outer.is_empty() {
        let mut all: Vec<f64> = near.iter().map(|p| p.1).collect();
        all.sort_by(f64::total_cmp);
        outer = all[..all.len().div_ceil(10)].to_vec();
    }
    outer.sort_by(f64::total_cmp);
    let surround = if outer.is_empty() {
        0.0
    } else {
        outer[outer.len() / 2]
    };
    let (_, top) = near.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1))?;
    if top <= settings.min_contrast * surround.max(floor_per_sr).max(1e-300) {
        return None;
    }
    // First guess of the width: the largest angle that still reads above half the peak. A
    // peak is resolved only when a reading off its direction is above half: the direction
    // itself read twice (a first pass and a refinement both hold it) gives two readings
    // above half at angle 0, and a width guess of 0.
    let half = 0.5 * (top + surround);
    let hm = near
        .iter()
        .filter(|p| p.1 > half)
        .map(|p| p.0)
        .fold(0.0, f64::max);
    let unresolved = hm < SAME_DIRECTION_RAD;
    let guess = if unresolved {
        settings.unresolved_sigma_deg.to_radians()
    } else {
        (hm / 1.1774).max(1e-4)
    };
    let window = (6.0 * guess).clamp(guess, radius);
    let used: Vec<(f64, f64)> = near.iter().copied().filter(|(a, _)| *a <= window).collect();
    let weight = |v: f64| 1.0 / (v.abs() + floor_per_sr.max(1e-12 * top)).powi(2);
    // For a given sigma, amplitude and background follow by weighted linear least squares.
    let solve = |sigma: f64| -> (f64, f64, f64) {
        let (mut sgg, mut sg1, mut s11, mut sgv, mut s1v) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(a, v) in &used {
            let g = (-0.5 * (a / sigma).powi(2)).exp();
            let w = weight(v);
            sgg += w * g * g;
            sg1 += w * g;
            s11 += w;
            sgv += w * g * v;
            s1v += w * v;
        }
        let det = sgg * s11 - sg1 * sg1;
        let (mut amp, mut bg) = if det.abs() > 1e-300 * sgg * s11 {
            ((sgv * s11 - sg1 * s1v) / det, (sgg * s1v - sg1 * sgv) / det)
        } else {
            (sgv / sgg.max(1e-300), 0.0)
        };
        if bg < 0.0 {
            bg = 0.0;
            amp = sgv / sgg.max(1e-300);
        }
        amp = amp.max(0.0);
        let cost: f64 = used
            .iter()
            .map(|&(a, v)| weight(v) * (v - bg - amp * (-0.5 * (a / sigma).powi(2)).exp()).powi(2))
            .sum();
        (amp, bg, cost)
    };
    let sigma = if unresolved {
        guess
    } else {
        // Golden-section search of sigma on a log scale around the guess.
        let (mut lo, mut hi) = ((guess / 4.0).ln(), (guess * 4.0).min(radius).ln());
        let g = 0.618_033_988_749_895;
        let (mut x1, mut x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        let (mut f1, mut f2) = (solve(x1.exp()).2, solve(x2.exp()).2);
        for _ in 0..60 {
            if f1 < f2 {
                hi = x2;
                x2 = x1;
                f2 = f1;
                x1 = hi - g * (hi - lo);
                f1 = solve(x1.exp()).2;
            } else {
                lo = x1;
                x1 = x2;
                f1 = f2;
                x2 = lo + g * (hi - lo);
                f2 = solve(x2.exp()).2;
            }
            if hi - lo < 1e-6 {
                break;
            }
        }
        (0.5 * (lo + hi)).exp()
    };
    let (amp, bg, _) = solve(sigma);
    let fraction = amp * 2.0 * std::f64::consts::PI * sigma * sigma * s.abs_cos_theta().max(1e-3);
    (fraction >= settings.min_fraction).then_some(Peak {
        fraction,
        sigma_rad: sigma,
        background_per_sr: bg,
        points_used: used.len(),
    })
}

/// A peak read by one reading at its direction and none other within the search radius (a
/// coarse plan's probe, its peak not refined): unresolved, of the width a lone reading is
/// given, standing on the median of the readings within three search radii. Without it the
/// probe's value would be interpolated over triangles tens of degrees wide.
fn lone_peak(
    s: &Direction,
    points: &[(Direction, f64)],
    near: &[(f64, f64)],
    floor_per_sr: f64,
    settings: &PeakSettings,
) -> Option<Peak> {
    let top = near
        .iter()
        .filter(|(a, _)| *a < SAME_DIRECTION_RAD)
        .map(|p| p.1)
        .fold(f64::NEG_INFINITY, f64::max);
    if !top.is_finite() {
        return None;
    }
    let wide = 3.0 * settings.search_radius_deg;
    let mut around: Vec<f64> = points
        .iter()
        .filter(|(d, v)| {
            let a = d.angle_to_deg(s);
            a * std::f64::consts::PI / 180.0 >= SAME_DIRECTION_RAD && a < wide && v.is_finite()
        })
        .map(|p| p.1)
        .collect();
    if around.len() < 3 {
        return None;
    }
    around.sort_by(f64::total_cmp);
    let surround = around[around.len() / 2].max(0.0);
    if top <= settings.min_contrast * surround.max(floor_per_sr).max(1e-300) {
        return None;
    }
    let sigma = settings.unresolved_sigma_deg.to_radians();
    let fraction =
        (top - surround) * 2.0 * std::f64::consts::PI * sigma * sigma * s.abs_cos_theta().max(1e-3);
    (fraction >= settings.min_fraction).then_some(Peak {
        fraction,
        sigma_rad: sigma,
        background_per_sr: surround,
        points_used: 1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lone_probe_reading_is_an_unresolved_peak_on_its_surround() {
        let s = Direction::from_angles_deg(180.0, 0.0).unwrap();
        let mut pts = vec![(s, 500.0)];
        for t in [150.0, 120.0] {
            for p in [0.0, 90.0, 180.0, 270.0] {
                pts.push((Direction::from_angles_deg(t, p).unwrap(), 0.05));
            }
        }
        let settings = PeakSettings::default();
        let p = fit_peak(&s, &pts, 1e-4, &settings).unwrap();
        let sigma = settings.unresolved_sigma_deg.to_radians();
        let want = (500.0 - 0.05) * 2.0 * std::f64::consts::PI * sigma * sigma;
        assert!((p.fraction - want).abs() < 1e-12 * want, "{p:?}");
        assert_eq!((p.background_per_sr, p.points_used), (0.05, 1));
        // A reading that does not stand out is no peak; nor one with nothing around it.
        pts[0].1 = 0.5;
        assert_eq!(fit_peak(&s, &pts, 1e-4, &settings), None);
        assert_eq!(fit_peak(&s, &[(s, 500.0)], 1e-4, &settings), None);
    }

    fn patch(
        s: &Direction,
        peak: &Peak,
        bg: f64,
        step_deg: f64,
        half_width_deg: f64,
    ) -> Vec<(Direction, f64)> {
        let (t0, p0) = s.to_angles_deg();
        let mut pts = Vec::new();
        let n = (half_width_deg / step_deg) as i32;
        for a in -n..=n {
            for b in -n..=n {
                let t = t0 + a as f64 * step_deg;
                let p = p0 + b as f64 * step_deg / t0.to_radians().sin().max(0.05);
                if let Ok(d) = Direction::from_angles_deg(t.clamp(0.0, 180.0), p) {
                    let alpha = d.angle_to_deg(s).to_radians();
                    pts.push((d, bg + peak.value_per_sr(s, alpha)));
                }
            }
        }
        pts
    }

    #[test]
    fn a_beam_wide_through_peak_is_recovered() {
        let s = Direction::from_angles_deg(150.0, 180.0).unwrap();
        let truth = Peak {
            fraction: 0.04,
            sigma_rad: 0.85f64.to_radians(),
            background_per_sr: 0.01,
            points_used: 0,
        };
        let pts = patch(&s, &truth, 0.01, 0.25, 6.0);
        let p = fit_peak(&s, &pts, 1e-5, &PeakSettings::default()).unwrap();
        assert!((p.fraction / 0.04 - 1.0).abs() < 0.01, "{p:?}");
        assert!((p.sigma_rad / truth.sigma_rad - 1.0).abs() < 0.01);
        assert!((p.background_per_sr / 0.01 - 1.0).abs() < 0.05);
    }

    #[test]
    fn a_sub_degree_peak_over_a_million_times_weaker_background_is_recovered() {
        let s = Direction::from_angles_deg(180.0, 0.0).unwrap();
        let truth = Peak {
            fraction: 0.85,
            sigma_rad: (0.5f64 / 2.3548).to_radians(),
            background_per_sr: 0.0,
            points_used: 0,
        };
        let amp = truth.amplitude_per_sr(&s);
        let pts = patch(&s, &truth, amp * 1e-6, 0.05, 1.5);
        let p = fit_peak(&s, &pts, amp * 1e-8, &PeakSettings::default()).unwrap();
        assert!((p.fraction / 0.85 - 1.0).abs() < 0.01, "{p:?}");
    }

    #[test]
    fn a_peak_read_twice_at_its_direction_keeps_its_width() {
        // A 5-degree ring grid around the mirror direction, which is read twice (by the first
        // pass and again by the refinement): only the direction itself is above half the
        // peak, so the width is the unresolved beam's, not zero.
        let s = Direction::from_angles_deg(30.0, 0.0).unwrap();
        let truth = Peak {
            fraction: 0.05,
            sigma_rad: 0.85f64.to_radians(),
            background_per_sr: 0.02,
            points_used: 0,
        };
        let mut pts = patch(&s, &truth, 0.02, 5.0, 15.0);
        pts.push((s, 0.02 + truth.value_per_sr(&s, 0.0)));
        assert_eq!(
            pts.iter()
                .filter(|(d, _)| d.angle_to_deg(&s) < 1e-9)
                .count(),
            2
        );
        let p = fit_peak(&s, &pts, 1e-4, &PeakSettings::default()).expect("a peak");
        assert!((p.sigma_rad / truth.sigma_rad - 1.0).abs() < 1e-9, "{p:?}");
        assert!((p.fraction / truth.fraction - 1.0).abs() < 0.01, "{p:?}");
    }

    #[test]
    fn no_peak_where_nothing_stands_out() {
        let s = Direction::from_angles_deg(160.0, 0.0).unwrap();
        let flat: Vec<(Direction, f64)> = (0..50)
            .map(|k| {
                (
                    Direction::from_angles_deg(150.0 + k as f64 * 0.5, 0.0).unwrap(),
                    0.1,
                )
            })
            .collect();
        assert!(fit_peak(&s, &flat, 1e-4, &PeakSettings::default()).is_none());
        assert!(fit_peak(&s, &[], 1e-4, &PeakSettings::default()).is_none());
    }
}
