//! Scans of a virtual sample as a goniophotometer takes them: for each incident direction a
//! hemispherical grid of exit directions, and a finer square patch around the specular peak
//! (the paper's Fig. 2), read with multiplicative noise over an additive noise floor (so some
//! readings come out negative), from a named seed.

use super::{AnalyticBsdf, specular};
use crate::noise::SplitMix64;
use gonio_core::component::Component;
use gonio_core::geom::{Direction, Side, wrap_phi_deg};
use gonio_core::measure::{Colorimetry, IncidentScan, MeasurementSet, Repairs, ScanPoint};
use gonio_core::pabopto::{ValueFormat, write_pabopto};
use std::io;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq)]
pub struct ScanPlan {
    /// Incident (theta, phi) in degrees, on the front side; back-side components mirror them.
    pub incident_deg: Vec<(f64, f64)>,
    pub components: Vec<Component>,
    /// Spacing of the hemispherical grid (degrees, in theta and along each ring).
    pub grid_step_deg: f64,
    /// Half width and step of the square patch about the specular direction; `None` leaves it
    /// at three beam widths and a fifth of a beam width.
    pub patch_half_width_deg: Option<f64>,
    pub patch_step_deg: Option<f64>,
    /// Relative (multiplicative) noise, and the additive floor in 1/sr.
    pub noise_relative: f64,
    pub noise_floor_per_sr: f64,
    pub seed: u64,
}

impl ScanPlan {
    fn with_incidents(incident_deg: Vec<(f64, f64)>, components: Vec<Component>) -> ScanPlan {
        ScanPlan {
            incident_deg,
            components,
            grid_step_deg: 5.0,
            patch_half_width_deg: None,
            patch_step_deg: None,
            noise_relative: 0.02,
            noise_floor_per_sr: 2e-4,
            seed: 2021,
        }
    }
    /// Six incidences in one plane: 0, 15, ..., 75 degrees.
    pub fn isotropic6(components: Vec<Component>) -> ScanPlan {
        Self::with_incidents((0..6).map(|k| (15.0 * k as f64, 0.0)).collect(), components)
    }
    /// Normal incidence and 15..75 degrees at azimuths 0, 30, 60, 90 (one quadrant).
    pub fn quadrilateral21(components: Vec<Component>) -> ScanPlan {
        let mut v = vec![(0.0, 0.0)];
        for t in 1..6 {
            for p in [0.0, 30.0, 60.0, 90.0] {
                v.push((15.0 * t as f64, p));
            }
        }
        Self::with_incidents(v, components)
    }
    /// Normal incidence and 15..75 degrees at eight azimuths.
    pub fn anisotropic41(components: Vec<Component>) -> ScanPlan {
        let mut v = vec![(0.0, 0.0)];
        for t in 1..6 {
            for p in 0..8 {
                v.push((15.0 * t as f64, 45.0 * p as f64));
            }
        }
        Self::with_incidents(v, components)
    }
}

/// The exit directions of one scan (theta from the exit side's normal, phi), hemisphere first.
pub fn exit_path(plan: &ScanPlan, spec: Option<&Direction>, beam_fwhm_deg: f64) -> Vec<(f64, f64)> {
    let step = plan.grid_step_deg;
    let mut out = Vec::new();
    let mut rings: Vec<f64> = (0..)
        .map(|k| k as f64 * step)
        .take_while(|t| *t < 90.0 - 1e-9)
        .collect();
    rings.push(89.0);
    for t in rings {
        let n = if t == 0.0 {
            1
        } else {
            ((360.0 * t.to_radians().sin() / step).round() as usize).max(4)
        };
        for k in 0..n {
            out.push((t, k as f64 * 360.0 / n as f64));
        }
    }
    if let Some(s) = spec {
        let half = plan
            .patch_half_width_deg
            .unwrap_or(3.0 * beam_fwhm_deg)
            .max(2.0 * step.min(1.0));
        let dstep = plan.patch_step_deg.unwrap_or(beam_fwhm_deg / 5.0);
        let t0 = s.abs_cos_theta().acos().to_degrees();
        let p0 = s.phi_deg();
        let n = (half / dstep).round() as i64;
        for a in -n..=n {
            for b in -n..=n {
                // A square patch on the sphere: theta steps, and phi steps scaled by 1/sin theta.
                let t = t0 + a as f64 * dstep;
                if !(0.0..=89.9).contains(&t) {
                    continue;
                }
                let p =
                    p0 + b as f64 * dstep / t.to_radians().sin().max((0.5 * dstep).to_radians());
                out.push((t, wrap_phi_deg(p)));
            }
        }
    }
    out
}

/// Scans `sample` along `plan`: one incident scan per incident direction and component.
pub fn scan_sample(sample: &dyn AnalyticBsdf, plan: &ScanPlan) -> MeasurementSet {
    let mut rng = SplitMix64::new(plan.seed);
    let mut scans = Vec::new();
    for &c in &plan.components {
        for &(t, p) in &plan.incident_deg {
            let theta_in = if c.incident_side() == Side::Back {
                180.0 - t
            } else {
                t
            };
            let inc = Direction::from_angles_deg(theta_in, p).expect("plan angles");
            let s = specular(c, &inc);
            let spec = (sample.specular_fraction(c, &inc) > 0.0).then_some(s);
            let mut points = Vec::new();
            for (te, pe) in exit_path(plan, spec.as_ref(), sample.beam_fwhm_deg()) {
                let theta_out = if c.exit_side() == Side::Back {
                    180.0 - te
                } else {
                    te
                };
                let exit = Direction::from_angles_deg(theta_out, pe).expect("path angles");
                let f = sample.measured_per_sr(c, &inc, &exit);
                let v = f * (1.0 + plan.noise_relative * rng.normal())
                    + plan.noise_floor_per_sr * rng.normal();
                points.push(ScanPoint {
                    theta_out_deg: theta_out,
                    phi_out_deg: pe,
                    bsdf_per_sr: v,
                    xz_per_sr: None,
                });
            }
            scans.push(IncidentScan {
                component: c,
                theta_in_deg: theta_in,
                phi_in_deg: if theta_in == 0.0 || theta_in == 180.0 {
                    0.0
                } else {
                    p
                },
                colorimetry: Colorimetry::CieY,
                points,
                metadata: vec![
                    ("beam_fwhm_deg".into(), sample.beam_fwhm_deg().to_string()),
                    ("sample_label".into(), sample.name()),
                ],
                repairs: Repairs::default(),
            });
        }
    }
    MeasurementSet {
        sample_name: Some(sample.name()),
        scans,
    }
}

/// Writes a measurement set as pab-opto files (one per scan) into `dir`; returns the paths.
pub fn write_pabopto_set(
    set: &MeasurementSet,
    dir: &Path,
    format: ValueFormat,
) -> io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut paths = Vec::new();
    for (k, s) in set.scans.iter().enumerate() {
        let p = dir.join(format!(
            "{}_{k:03}_t{}_p{}.txt",
            s.component.radiance_name(),
            s.theta_in_deg,
            s.phi_in_deg
        ));
        let mut f = io::BufWriter::new(std::fs::File::create(&p)?);
        write_pabopto(set.sample_name.as_deref(), s, format, &mut f)?;
        paths.push(p);
    }
    Ok(paths)
}
