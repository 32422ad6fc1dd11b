//! Scans of a virtual sample as the goniophotometer takes them: the drivers' [`ScanPlan`] read
//! by the scan engine's own path (per incident direction the first-pass ring grid with the
//! through and mirror probes, peaks found by `find_peaks`, the refinement around each), with
//! multiplicative noise over an additive noise floor (so some readings come out negative), from
//! a named seed. Only the kinematics are left out: a virtual sample is read everywhere, the
//! lamp's shadow included.

use super::{AnalyticBsdf, RollerShadeFabric, StarSymmetry, component_between};
use crate::noise::SplitMix64;
use gonio_core::band::SpectralBand;
use gonio_core::component::Component;
use gonio_core::fit::adaptive::steer;
use gonio_core::fit::uncertainty::NoiseModel;
use gonio_core::geom::{Direction, Side};
use gonio_core::measure::{Colorimetry, IncidentScan, MeasurementSet, Repairs, ScanPoint};
use gonio_core::pabopto::{ValueFormat, write_pabopto};
use gonio_drivers::gonio::kinematics::from_angles_deg;
use gonio_drivers::gonio::scan::{
    Coverage, Refinement, Sample, ScanPlan, first_pass_samples, refinement_pass,
};
use nalgebra::UnitVector3;
use std::io;
use std::path::{Path, PathBuf};

/// A scan of a virtual sample: the goniophotometer's plan and what only a virtual scan has.
#[derive(Debug, Clone, PartialEq)]
pub struct VirtualScan {
    /// Incident directions on the side each component is lit from, coverage, first-pass step and
    /// refinement, as the scan engine takes them.
    pub plan: ScanPlan,
    /// The components kept: each reading goes to the component of its incident and exit sides,
    /// and is taken only when that component is kept.
    pub components: Vec<Component>,
    /// Relative (multiplicative) noise, and the additive floor in 1/sr.
    pub noise_relative: f64,
    pub noise_floor_per_sr: f64,
    pub seed: u64,
    /// The detector's band: the sample is read as [`AnalyticBsdf::in_band`] gives it.
    pub band: SpectralBand,
    /// CIE-XYZ: a colorimetric head reads X and Z beside Y (Visible only).
    pub colorimetry: Colorimetry,
}

impl VirtualScan {
    /// The presets' first-pass step, degrees.
    pub const DEFAULT_STEP_DEG: f64 = 5.0;

    /// A scan at `incident_deg` (front-side angles: components lit from the back are scanned at
    /// theta 180 - theta), over the exit hemispheres the components leave on, at the default
    /// step, peaks refined with [`Refinement::square_for_beam`] of the sample's beam.
    pub fn new(
        incident_deg: &[(f64, f64)],
        components: Vec<Component>,
        beam_fwhm_deg: f64,
    ) -> VirtualScan {
        let lit = |side: Side| components.iter().any(|c| c.incident_side() == side);
        let leave = |side: Side| components.iter().any(|c| c.exit_side() == side);
        let mut incident = Vec::new();
        if lit(Side::Front) {
            incident.extend(incident_deg.iter().copied());
        }
        if lit(Side::Back) {
            incident.extend(incident_deg.iter().map(|&(t, p)| (180.0 - t, p)));
        }
        let coverage = match (leave(Side::Front), leave(Side::Back)) {
            (true, false) => Coverage::Front,
            (false, true) => Coverage::Back,
            _ => Coverage::Sphere,
        };
        VirtualScan {
            plan: ScanPlan {
                adaptive: None,
                incident,
                coverage,
                step_deg: Self::DEFAULT_STEP_DEG,
                refinement: Some(Refinement::square_for_beam(beam_fwhm_deg)),
            },
            components,
            noise_relative: 0.02,
            noise_floor_per_sr: 2e-4,
            seed: 2021,
            band: SpectralBand::Visible,
            colorimetry: Colorimetry::CieY,
        }
    }

    /// Six incidences in one plane: 0, 15, ..., 75 degrees.
    pub fn isotropic6(components: Vec<Component>, beam_fwhm_deg: f64) -> VirtualScan {
        let incident: Vec<(f64, f64)> = (0..6).map(|k| (15.0 * k as f64, 0.0)).collect();
        Self::new(&incident, components, beam_fwhm_deg)
    }

    /// Normal incidence and 15..75 degrees at azimuths 0, 30, 60, 90 (one quadrant).
    pub fn quadrilateral21(components: Vec<Component>, beam_fwhm_deg: f64) -> VirtualScan {
        let mut v = vec![(0.0, 0.0)];
        for t in 1..6 {
            for p in [0.0, 30.0, 60.0, 90.0] {
                v.push((15.0 * t as f64, p));
            }
        }
        Self::new(&v, components, beam_fwhm_deg)
    }

    /// Normal incidence and 15..75 degrees at eight azimuths.
    pub fn anisotropic41(components: Vec<Component>, beam_fwhm_deg: f64) -> VirtualScan {
        let mut v = vec![(0.0, 0.0)];
        for t in 1..6 {
            for p in 0..8 {
                v.push((15.0 * t as f64, 45.0 * p as f64));
            }
        }
        Self::new(&v, components, beam_fwhm_deg)
    }

    /// The same scan read by a detector of another band (its noise from another seed, as a
    /// second scan's would be).
    pub fn in_band(mut self, band: SpectralBand) -> VirtualScan {
        if band != self.band {
            self.seed ^= 0x5013_A2B4 * (band as u64 + 1);
        }
        self.band = band;
        self
    }

    /// The same scan read by a colorimetric head: X and Z beside Y.
    pub fn colorimetric(mut self) -> VirtualScan {
        self.colorimetry = Colorimetry::CieXyz;
        self
    }

    /// The same scan with another first-pass step.
    pub fn with_step_deg(mut self, step_deg: f64) -> VirtualScan {
        self.plan.step_deg = step_deg;
        self
    }
}

/// How long a virtual scan keeps the instrument: per reading the detector's move from the
/// last one (the angle between the two exit directions at [`DETECTOR_DEG_PER_S`]) and the
/// settle and read ([`SECONDS_PER_READING`]); the sample's move to each incidence
/// ([`SECONDS_PER_INCIDENCE`]). A plain model: the lab's own axes differ, both plans pay it alike.
pub const SECONDS_PER_READING: f64 = 0.5;
pub const DETECTOR_DEG_PER_S: f64 = 20.0;
pub const SECONDS_PER_INCIDENCE: f64 = 10.0;

/// The bench's named sets, each a virtual fabric and the preset it is scanned with: the
/// isotropic, quadrilateral and anisotropic stars, the glossy fabric, the narrow stars.
pub const SET_NAMES: [&str; 6] = [
    "iso6", "quad21", "aniso41", "glossy6", "narrow6", "narrow41",
];

/// The named set `name` (one of [`SET_NAMES`]): its fabric, and the scan of `components` at the
/// default step with refinement for the fabric's beam.
pub fn named_set(
    name: &str,
    components: Vec<Component>,
) -> Option<(RollerShadeFabric, VirtualScan)> {
    type Preset = fn(Vec<Component>, f64) -> VirtualScan;
    let (sample, preset): (RollerShadeFabric, Preset) = match name {
        "iso6" => (
            RollerShadeFabric::with_star(StarSymmetry::Isotropic),
            VirtualScan::isotropic6,
        ),
        "quad21" => (
            RollerShadeFabric::with_star(StarSymmetry::Quadrilateral),
            VirtualScan::quadrilateral21,
        ),
        "aniso41" => (
            RollerShadeFabric::with_star(StarSymmetry::Anisotropic),
            VirtualScan::anisotropic41,
        ),
        "glossy6" => (RollerShadeFabric::glossy(), VirtualScan::isotropic6),
        "narrow6" => (
            RollerShadeFabric::narrow_star(StarSymmetry::Isotropic),
            VirtualScan::isotropic6,
        ),
        "narrow41" => (
            RollerShadeFabric::narrow_star(StarSymmetry::Anisotropic),
            VirtualScan::anisotropic41,
        ),
        _ => return None,
    };
    let plan = preset(components, sample.beam_fwhm_deg);
    Some((sample, plan))
}

/// A virtual scan's readings and its instrument time.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanTime {
    pub readings: usize,
    pub seconds: f64,
}

/// Scans `sample` along `scan`: one incident scan per kept component and incident direction lit
/// from that component's side, component by component.
pub fn scan_sample(sample: &dyn AnalyticBsdf, scan: &VirtualScan) -> MeasurementSet {
    scan_sample_timed(sample, scan).0
}

/// As [`scan_sample`], with the instrument time the scan took.
pub fn scan_sample_timed(
    sample: &dyn AnalyticBsdf,
    scan: &VirtualScan,
) -> (MeasurementSet, ScanTime) {
    let mut time = ScanTime {
        readings: 0,
        seconds: 0.0,
    };
    // One sample, whatever the band: its name is the sample's, the readings the band's.
    let name = sample.name();
    let in_band = sample.in_band(scan.band);
    let colour = (scan.colorimetry == Colorimetry::CieXyz)
        .then(|| [SpectralBand::CieX, SpectralBand::CieZ].map(|b| sample.in_band(b)));
    let sample: &dyn AnalyticBsdf = in_band.as_ref();
    let mut rng = SplitMix64::new(scan.seed);
    let mut per_component: Vec<Vec<IncidentScan>> = vec![Vec::new(); scan.components.len()];
    for &(theta_in, phi_in) in &scan.plan.incident {
        let (Ok(inc), Some(side)) = (
            Direction::from_angles_deg(theta_in, phi_in),
            Side::of_theta_deg(theta_in),
        ) else {
            continue;
        };
        // (where, component, reading)
        let mut read = |s: &Sample, points: &mut Vec<(UnitVector3<f64>, Component, ScanPoint)>| {
            let Some(exit) = Direction::from_xyz(s.exit.x, s.exit.y, s.exit.z) else {
                return;
            };
            // The engine takes no reading where |cos theta_out| < 1e-3.
            let Some(c) = component_between(&inc, &exit)
                .filter(|c| scan.components.contains(c) && exit.abs_cos_theta() >= 1e-3)
            else {
                return;
            };
            let f = sample.measured_per_sr(c, &inc, &exit);
            let gain = 1.0 + scan.noise_relative * rng.normal();
            let v = f * gain + scan.noise_floor_per_sr * rng.normal();
            // The three channels of one head share its gain noise; each has its own floor.
            let xz_per_sr = colour.as_ref().map(|[x, z]| {
                [x, z].map(|s| {
                    s.measured_per_sr(c, &inc, &exit) * gain
                        + scan.noise_floor_per_sr * rng.normal()
                })
            });
            let (theta_out_deg, phi_out_deg) = exit.to_angles_deg();
            let point = ScanPoint {
                theta_out_deg,
                phi_out_deg,
                bsdf_per_sr: v,
                xz_per_sr,
            };
            points.push((s.exit, c, point));
        };
        let mut points = Vec::new();
        for s in first_pass_samples(&scan.plan, from_angles_deg(theta_in, phi_in)) {
            read(&s, &mut points);
        }
        let first: Vec<(UnitVector3<f64>, f64)> =
            points.iter().map(|p| (p.0, p.2.bsdf_per_sr)).collect();
        if let Some(pass) = refinement_pass(&scan.plan, &first) {
            for s in pass.patches.iter().flatten() {
                read(s, &mut points);
            }
        }
        // An adaptive plan: batch after batch where the model of the readings so far is least
        // certain, as the scan engine steers (the noise model the one the scan states).
        if let Some(a) = &scan.plan.adaptive {
            let noise = NoiseModel {
                relative: scan.noise_relative,
                floor_per_sr: scan.noise_floor_per_sr,
                scale_relative: 0.0,
                stated: true,
            };
            let mut tried: Vec<Direction> = Vec::new();
            loop {
                let readings: Vec<(Direction, f64)> = points
                    .iter()
                    .filter_map(|p| {
                        Some((Direction::from_xyz(p.0.x, p.0.y, p.0.z)?, p.2.bsdf_per_sr))
                    })
                    .collect();
                let room = a.max_points.saturating_sub(readings.len() + tried.len());
                let s = steer(
                    &inc,
                    &readings,
                    &noise,
                    a.batch.min(room),
                    &tried,
                    SECONDS_PER_READING * DETECTOR_DEG_PER_S,
                );
                if s.estimated_error <= a.target_error || s.exits.is_empty() || room == 0 {
                    break;
                }
                for d in s.exits {
                    let before = points.len();
                    let v = d.vector();
                    let sample = Sample {
                        exit: UnitVector3::new_normalize(v),
                        solid_angle_sr: 0.0,
                    };
                    read(&sample, &mut points);
                    if points.len() == before {
                        tried.push(d);
                    }
                }
            }
        }
        time.seconds += SECONDS_PER_INCIDENCE;
        for pair in points.windows(2) {
            let a = pair[0]
                .0
                .dot(&pair[1].0)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees();
            time.seconds += a / DETECTOR_DEG_PER_S;
        }
        time.readings += points.len();
        time.seconds += points.len() as f64 * SECONDS_PER_READING;
        for (k, &c) in scan.components.iter().enumerate() {
            if c.incident_side() != side {
                continue;
            }
            per_component[k].push(IncidentScan {
                component: c,
                theta_in_deg: theta_in,
                phi_in_deg: if theta_in == 0.0 || theta_in == 180.0 {
                    0.0
                } else {
                    phi_in
                },
                band: scan.band,
                colorimetry: scan.colorimetry,
                points: points.iter().filter(|p| p.1 == c).map(|p| p.2).collect(),
                metadata: vec![
                    ("beam_fwhm_deg".into(), sample.beam_fwhm_deg().to_string()),
                    ("sample_label".into(), name.clone()),
                    // The detector's noise model, as an instrument states it.
                    ("noise_relative".into(), scan.noise_relative.to_string()),
                    (
                        "noise_floor_per_sr".into(),
                        scan.noise_floor_per_sr.to_string(),
                    ),
                ],
                repairs: Repairs::default(),
                partial: false,
            });
        }
    }
    (
        MeasurementSet {
            sample_name: Some(name),
            scans: per_component.into_iter().flatten().collect(),
        },
        time,
    )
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
        let band = match s.band {
            SpectralBand::Visible => String::new(),
            b => format!("_{}", b.name().to_ascii_lowercase()),
        };
        let p = dir.join(format!(
            "{}{band}_{k:03}_t{}_p{}.txt",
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
