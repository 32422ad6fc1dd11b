//! Calibration: what turns a serial goniophotometer's currents into BSDF besides the beam
//! reference. The dark current is read with the sample slid out and the detector turned away
//! from the beam (no light from the lamp reaches it; what it reads is its own offset and the
//! room's stray light, both to be subtracted). The detector's solid angle comes from a diffuse
//! reflectance standard of known reflectance rho: a Lambertian sample's BSDF is rho / pi, so
//! each reading of it at normal incidence gives
//!
//!   Omega_det = pi * (I - I_dark) / (rho * (I_ref - I_dark) * |cos theta_o|)
//!
//! and the median over several exit directions is the estimate, their spread its check (a
//! standard that is not Lambertian, or a detector that sees more than the sample, spreads).

use super::kinematics::{DetectorPose, THROUGH_BEAM, from_angles_deg};
use super::{Goniophotometer, ScanError};
use crate::fault::DeviceFault;
use crate::instrument::{Detector, MotionAxis, Photometer};

/// Where the detector looks for the dark reading: square to the beam, which the sample slide
/// has cleared.
pub const DARK_POSE: DetectorPose = DetectorPose {
    azimuth_deg: 0.0,
    elevation_deg: 0.0,
};

/// The exit directions (theta, phi degrees) a diffuse standard is read at, lit at normal
/// incidence: four rings clear of the lamp's shadow and of grazing, four azimuths each.
pub const STANDARD_EXITS_DEG: [(f64, f64); 16] = [
    (15.0, 0.0),
    (15.0, 90.0),
    (15.0, 180.0),
    (15.0, 270.0),
    (30.0, 45.0),
    (30.0, 135.0),
    (30.0, 225.0),
    (30.0, 315.0),
    (45.0, 0.0),
    (45.0, 90.0),
    (45.0, 180.0),
    (45.0, 270.0),
    (60.0, 45.0),
    (60.0, 135.0),
    (60.0, 225.0),
    (60.0, 315.0),
];

/// One reading of the standard: where, and its current relative to the beam's, both less the
/// dark current and divided by |cos theta_o| (BSDF times the detector's solid angle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandardReading {
    pub theta_out_deg: f64,
    pub phi_out_deg: f64,
    pub current_a: f64,
    pub relative_per_cos: f64,
}

/// The detector's solid angle a diffuse standard gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolidAngleEstimate {
    /// Median over the readings.
    pub detector_solid_angle_sr: f64,
    /// (largest - smallest) / median of the readings' estimates.
    pub spread: f64,
    pub readings: usize,
}

/// The dark readings: their mean is subtracted from every reading, their spread is the noise a
/// reading of nothing carries (the floor the readings' negative side is judged against).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DarkCurrent {
    pub current_a: f64,
    /// The readings' standard deviation, with the meter's resolution; `None` from a single
    /// reading.
    pub noise_a: Option<f64>,
}

/// Repeated readings of the unobstructed beam: the part of a reading's noise that scales with
/// the light it reads (the lamp's flicker, the detector's gain), which the readings of a
/// sample carry in proportion to their values, where the dark noise stays what it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamNoise {
    /// The readings' mean.
    pub current_a: f64,
    /// Their standard deviation over the beam less the dark current, the dark noise and the
    /// meter's rounding on the beam's range taken off in quadrature.
    pub relative: f64,
    pub readings: usize,
}

/// The relative noise of repeated beam readings `currents` against `dark`, `resolution_a` the
/// meter's step on their range; `None` from fewer than two readings or a beam not above the
/// dark current.
pub fn beam_noise(currents: &[f64], dark: &DarkCurrent, resolution_a: f64) -> Option<BeamNoise> {
    let (mean, variance) = mean_and_variance(currents);
    let variance = variance?;
    let beam = mean - dark.current_a;
    if !(beam > 0.0 && beam.is_finite()) {
        return None;
    }
    // What a reading of nothing carries, and the rounding to the beam range's step: neither
    // grows with the light.
    let additive = dark.noise_a.unwrap_or(0.0).powi(2) + resolution_a.powi(2) / 12.0;
    Some(BeamNoise {
        current_a: mean,
        relative: (variance - additive).max(0.0).sqrt() / beam,
        readings: currents.len(),
    })
}

/// The mean of repeated readings (at least one) and their sample variance (none from one). The
/// mean is taken about the first reading: readings that agree give it back to the last bit.
pub(super) fn mean_and_variance(each: &[f64]) -> (f64, Option<f64>) {
    let n = each.len() as f64;
    let mean = each[0] + each.iter().map(|c| c - each[0]).sum::<f64>() / n;
    let variance =
        (each.len() > 1).then(|| each.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / (n - 1.0));
    (mean, variance)
}

/// The median estimate from a standard of reflectance `reflectance`; `None` without readings.
pub fn solid_angle_from_standard(
    readings: &[StandardReading],
    reflectance: f64,
) -> Option<SolidAngleEstimate> {
    let mut each: Vec<f64> = readings
        .iter()
        .map(|r| std::f64::consts::PI * r.relative_per_cos / reflectance)
        .filter(|v| v.is_finite())
        .collect();
    if each.is_empty() || reflectance <= 0.0 {
        return None;
    }
    each.sort_by(f64::total_cmp);
    let n = each.len();
    let median = if n % 2 == 1 {
        each[n / 2]
    } else {
        0.5 * (each[n / 2 - 1] + each[n / 2])
    };
    Some(SolidAngleEstimate {
        detector_solid_angle_sr: median,
        spread: (each[n - 1] - each[0]) / median,
        readings: n,
    })
}

impl<A: MotionAxis, D: Detector, P: Photometer> Goniophotometer<A, D, P> {
    /// `readings` readings (at least one) with the sample slid out of the beam and the
    /// detector at `pose`, and the coarsest step they were read in; the sample goes back into
    /// the beam after.
    pub(super) async fn read_without_sample(
        &mut self,
        pose: DetectorPose,
        readings: usize,
    ) -> Result<(Vec<f64>, f64), ScanError> {
        if let Some(s) = &self.axes.sample_slide {
            s.axis.start_move(s.out_of_beam_mm).await?;
            s.axis.wait().await?;
        }
        self.move_detector(pose).await?;
        tokio::time::sleep(self.options.settle).await;
        let mut each = Vec::with_capacity(readings.max(1));
        let mut resolution: f64 = 0.0;
        for _ in 0..readings.max(1) {
            let r = self.detector.read_current().await?;
            each.push(r.current_a);
            resolution = resolution.max(r.resolution_a.unwrap_or(0.0));
        }
        if let Some(s) = &self.axes.sample_slide {
            s.axis.start_move(s.in_beam_mm).await?;
            s.axis.wait().await?;
        }
        Ok((each, resolution))
    }

    /// The dark current: `readings` readings with the sample out of the beam and the detector
    /// turned away from it, their mean and spread. The sample goes back into the beam after.
    pub async fn measure_dark(&mut self, readings: usize) -> Result<DarkCurrent, ScanError> {
        let (each, resolution) = self.read_without_sample(DARK_POSE, readings).await?;
        let (mean, variance) = mean_and_variance(&each);
        // A quiet detector's readings can all round to one step: the step's own uncertainty
        // (uniform, step / sqrt 12) is then what a reading of nothing carries.
        let noise = variance.map(|v| v.sqrt().hypot(resolution / 12f64.sqrt()));
        tracing::info!(dark_current_a = mean, dark_noise_a = ?noise, readings, "dark current");
        Ok(DarkCurrent {
            current_a: mean,
            noise_a: noise,
        })
    }

    /// The beam's relative noise: `readings` readings of it with the sample out and the
    /// detector on its axis, against the dark current `dark` (measured first). The sample goes
    /// back into the beam after.
    pub async fn measure_beam_noise(
        &mut self,
        readings: usize,
        dark: &DarkCurrent,
    ) -> Result<Option<BeamNoise>, ScanError> {
        if readings < 2 {
            return Ok(None);
        }
        let (each, resolution) = self.read_without_sample(THROUGH_BEAM, readings).await?;
        let noise = beam_noise(&each, dark, resolution);
        tracing::info!(beam_noise_relative = ?noise.map(|n| n.relative), readings, "beam noise");
        Ok(noise)
    }

    /// Reads the mounted standard at normal incidence at `exits_deg`, against the reference
    /// (which must have been measured) and `dark_current_a`. Directions the detector cannot
    /// reach, or reads out of range, are left out.
    pub async fn read_standard(
        &mut self,
        exits_deg: &[(f64, f64)],
        dark_current_a: f64,
    ) -> Result<Vec<StandardReading>, ScanError> {
        let reference = self.reference.ok_or(ScanError::NoReference)?;
        let beam = reference.current_a - dark_current_a;
        if beam <= 0.0 || !beam.is_finite() {
            return Err(ScanError::BadReference(beam));
        }
        let pose = self
            .kinematics
            .sample_pose(0.0, 0.0)
            .map_err(|source| ScanError::Incident {
                theta_in_deg: 0.0,
                phi_in_deg: 0.0,
                source,
            })?;
        self.move_sample(pose).await?;
        let drift = match (reference.monitor_lx, self.monitor_lx().await?) {
            (Some(r), Some(n)) if n > 0.0 => r / n,
            _ => 1.0,
        };
        let mut out = Vec::with_capacity(exits_deg.len());
        for &(theta_out_deg, phi_out_deg) in exits_deg {
            let exit = from_angles_deg(theta_out_deg, phi_out_deg);
            let Ok(det) = self.kinematics.detector_pose(pose, exit) else {
                continue;
            };
            self.move_detector(det).await?;
            if !self.options.settle.is_zero() {
                tokio::time::sleep(self.options.settle).await;
            }
            let current_a = match self.detector.read_current().await {
                Ok(r) => r.current_a,
                Err(DeviceFault::OverRange { .. } | DeviceFault::UnderRange { .. }) => continue,
                Err(e) => return Err(e.into()),
            };
            out.push(StandardReading {
                theta_out_deg,
                phi_out_deg,
                current_a,
                relative_per_cos: (current_a - dark_current_a) / beam * drift / exit.z.abs(),
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(relative_per_cos: f64) -> StandardReading {
        StandardReading {
            theta_out_deg: 30.0,
            phi_out_deg: 0.0,
            current_a: 0.0,
            relative_per_cos,
        }
    }

    #[test]
    fn the_beams_relative_noise_leaves_out_the_dark_noise_and_the_rounding() {
        let dark = DarkCurrent {
            current_a: 1e-9,
            noise_a: Some(3e-9),
        };
        // Readings at 1e-6 +- 5e-9 about a beam of 1e-6 - 1e-9: a spread of 5e-9 (n - 1 = 3),
        // 3e-9 of it the dark noise and 1e-9 / sqrt 12 the rounding.
        let s = 5e-9 * (3.0f64 / 4.0).sqrt();
        let currents = [1e-6 + s, 1e-6 - s, 1e-6 + s, 1e-6 - s];
        let n = beam_noise(&currents, &dark, 1e-9).unwrap();
        let expected = (25e-18 - 9e-18 - 1e-18 / 12.0f64).sqrt() / (1e-6 - 1e-9);
        assert!((n.relative / expected - 1.0).abs() < 1e-9, "{n:?}");
        assert_eq!(n.readings, 4);
        // All the spread is the dark's: nothing scales with the light.
        assert_eq!(
            beam_noise(
                &currents,
                &DarkCurrent {
                    noise_a: Some(1e-8),
                    ..dark
                },
                0.0
            )
            .unwrap()
            .relative,
            0.0
        );
        assert_eq!(beam_noise(&currents[..1], &dark, 0.0), None);
        assert_eq!(beam_noise(&[1e-9, 1e-9], &dark, 0.0), None);
    }

    #[test]
    fn a_lambertian_standard_gives_the_solid_angle_and_its_spread() {
        // rho = 0.99, Omega = 2.4e-4: each reading is rho / pi * Omega.
        let omega = 2.4e-4;
        let v = 0.99 / std::f64::consts::PI * omega;
        let readings = [reading(v * 0.99), reading(v), reading(v * 1.01)];
        let e = solid_angle_from_standard(&readings, 0.99).unwrap();
        assert!((e.detector_solid_angle_sr / omega - 1.0).abs() < 1e-12);
        assert!((e.spread - 0.02).abs() < 1e-12);
        assert_eq!(e.readings, 3);
        assert!(solid_angle_from_standard(&[], 0.99).is_none());
    }
}
