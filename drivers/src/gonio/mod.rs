//! The goniophotometer as a composition: kinematics (sample and detector axes <-> incident and exit
//! directions), motion axes, a photocurrent detector, an optional lamp-monitor photometer, and the
//! unobstructed-beam reference that turns detector currents into BSDF values:
//!
//!   BSDF(i, o) = (I(i, o) - I_dark) / ((I_ref - I_dark) * Omega_det * |cos theta_o|) * (E_ref / E_now)
//!
//! with I_ref the current of the unobstructed beam (sample slid out, detector in the beam),
//! I_dark what the detector reads with no light from the lamp, Omega_det the detector's solid
//! angle seen from the sample, and E the lamp monitor's reading (lamp drift). Source: Ward et
//! al. 2021 section 2 and Fig. 2. [`calibration`] measures I_dark and Omega_det.

pub mod calibration;
pub mod kinematics;
pub mod scan;

use std::time::{Duration, Instant};

use kinematics::{
    DetectorPose, Kinematics, Limits, SamplePose, THROUGH_BEAM, Unreachable, to_angles_deg,
};
use nalgebra::UnitVector3;
use scan::{Measured, Refinement, Sample, ScanPlan};

use crate::fault::DeviceFault;
use crate::instrument::{Detector, MotionAxis, Photometer};
use crate::photocurrent::CurrentReading;
use crate::transport::Transport;
use crate::zaber::{Zaber, ZaberAxis};
use std::sync::Arc;
use tokio::sync::Mutex;

/// The goniophotometer's axes.
#[derive(Debug)]
pub struct Axes<A> {
    pub sample_tilt: A,
    pub sample_rotation: A,
    pub detector_azimuth: A,
    pub detector_elevation: A,
    /// Slides the sample out of the beam for the reference (millimetres); without it the operator
    /// removes the sample by hand and calls [`Goniophotometer::set_reference`].
    pub sample_slide: Option<SampleSlide<A>>,
}

#[derive(Debug)]
pub struct SampleSlide<A> {
    pub axis: A,
    pub in_beam_mm: f64,
    pub out_of_beam_mm: f64,
}

/// Device numbers of the goniophotometer's axes on its Zaber chain (the simulated lab's chain is
/// numbered the same).
pub mod chain {
    pub const TILT: u8 = 1;
    pub const ROTATION: u8 = 2;
    pub const AZIMUTH: u8 = 3;
    pub const ELEVATION: u8 = 4;
    pub const SLIDE: u8 = 5;
}

impl<T: Transport> Axes<ZaberAxis<T>> {
    /// The axes on one Zaber chain, numbered as [`chain`] says, each limited as `k` says. The
    /// sample slide, when there is one, runs from 0 (in the beam) to `slide_out_mm`.
    pub fn on_zaber_chain(
        bus: Arc<Mutex<Zaber<T>>>,
        k: &Kinematics,
        steps_per_deg: f64,
        slide: Option<(f64, f64)>,
    ) -> Self {
        let axis = |device, lim: Limits, steps_per_unit| ZaberAxis {
            bus: Arc::clone(&bus),
            device,
            axis: 1,
            steps_per_unit,
            min: lim.min,
            max: lim.max,
        };
        Axes {
            sample_tilt: axis(chain::TILT, k.tilt, steps_per_deg),
            sample_rotation: axis(chain::ROTATION, k.rotation, steps_per_deg),
            detector_azimuth: axis(chain::AZIMUTH, k.azimuth, steps_per_deg),
            detector_elevation: axis(chain::ELEVATION, k.elevation, steps_per_deg),
            sample_slide: slide.map(|(out_mm, steps_per_mm)| SampleSlide {
                axis: axis(
                    chain::SLIDE,
                    Limits {
                        min: 0.0,
                        max: out_mm,
                    },
                    steps_per_mm,
                ),
                in_beam_mm: 0.0,
                out_of_beam_mm: out_mm,
            }),
        }
    }
}

/// An exit this close to grazing (|cos theta_out| below it) is skipped: no BSDF follows from
/// its reading.
pub const GRAZING_COS: f64 = 1e-3;

/// How many of the first-pass samples (probes included) of `plan` at incidence (`theta_in_deg`,
/// `phi_in_deg`) the scan reads: those the detector can reach and that are not grazing, the
/// ones it skips without a reading. A reading out of the meter's range is not foreseen. `None`
/// where the sample axes cannot set the incidence.
pub fn readable_first_pass(
    kinematics: &Kinematics,
    plan: &ScanPlan,
    theta_in_deg: f64,
    phi_in_deg: f64,
) -> Option<usize> {
    let pose = kinematics.sample_pose(theta_in_deg, phi_in_deg).ok()?;
    Some(
        scan::first_pass_samples(plan, Kinematics::incident(pose))
            .iter()
            .filter(|s| {
                kinematics.detector_pose(pose, s.exit).is_ok() && s.exit.z.abs() >= GRAZING_COS
            })
            .count(),
    )
}

/// The unobstructed-beam reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamReference {
    /// The mean of its readings.
    pub current_a: f64,
    pub monitor_lx: Option<f64>,
    pub readings: usize,
    /// The mean's standard error relative to the beam less the dark current, from the
    /// readings' spread (none from one reading): the scale error of every reading taken
    /// against it.
    pub relative_error: Option<f64>,
}

/// One measured point, streamed as it is read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanPoint {
    pub incident_index: usize,
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    pub theta_out_deg: f64,
    pub phi_out_deg: f64,
    pub exit: UnitVector3<f64>,
    pub current_a: f64,
    pub range_full_scale_a: Option<f64>,
    pub bsdf_per_sr: f64,
    pub solid_angle_sr: f64,
    /// `None`: first pass; `Some(k)`: refinement of peak k.
    pub peak: Option<usize>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ScanEvent {
    Point(ScanPoint),
    /// Peaks found in the first pass of one incident direction, as (theta_out, phi_out) degrees.
    Peaks {
        incident_index: usize,
        peaks_deg: Vec<(f64, f64)>,
    },
    Progress {
        incident_index: usize,
        done: usize,
        planned: usize,
    },
    /// An adaptive plan's estimate after a batch: the largest estimated error of the incident
    /// direction's hemispherical totals, with the points read so far.
    Estimate {
        incident_index: usize,
        estimated_error: f64,
        points: usize,
    },
}

/// What one incident direction gave.
#[derive(Debug, Clone, PartialEq)]
pub struct IncidentResult {
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    pub points: Vec<Measured>,
    pub peaks: Vec<UnitVector3<f64>>,
    /// Exit directions the detector could not reach (lamp shadow, limits).
    pub unreachable: usize,
    /// First-pass cells left without a value (unreachable, grazing or out of range).
    pub unmeasured: Vec<Sample>,
    /// Points dropped because the detector reported over or under range.
    pub out_of_range: usize,
    /// Points dropped at grazing exit, where |cos theta_out| < [`GRAZING_COS`] and no BSDF
    /// follows.
    pub grazing: usize,
}

impl IncidentResult {
    /// Hemispherical transmittance or reflectance, by the first-pass cells and the refined regions.
    /// Cells without a value (the lamp's shadow, grazing exits) are filled with the value of the
    /// nearest measured first-pass point: a documented repair, counted in `unmeasured`.
    pub fn hemispherical_total(&self, front: bool, refinement: Option<&Refinement>) -> f64 {
        let measured = scan::hemispherical_total(&self.points, front, &self.peaks, refinement);
        let first: Vec<&Measured> = self
            .points
            .iter()
            .filter(|p| p.peak.is_none() && p.solid_angle_sr > 0.0)
            .collect();
        let fill: f64 = self
            .unmeasured
            .iter()
            .filter(|c| {
                if front {
                    c.exit.z > 0.0
                } else {
                    c.exit.z < 0.0
                }
            })
            .filter_map(|c| {
                let nearest = first.iter().min_by(|a, b| {
                    kinematics::angle_between(a.exit, c.exit)
                        .total_cmp(&kinematics::angle_between(b.exit, c.exit))
                })?;
                Some(nearest.bsdf_per_sr * c.exit.z.abs() * c.solid_angle_sr)
            })
            .sum();
        measured + fill
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ScanError {
    #[error("no unobstructed-beam reference: measure or set it before scanning")]
    NoReference,
    #[error("the reference current less the dark current, {0} A, is not positive")]
    BadReference(f64),
    #[error("incident direction {theta_in_deg}/{phi_in_deg} deg: {source}")]
    Incident {
        theta_in_deg: f64,
        phi_in_deg: f64,
        #[source]
        source: Unreachable,
    },
    #[error(transparent)]
    Device(#[from] DeviceFault),
}

/// How the readings become BSDF values.
#[derive(Debug, Clone, PartialEq)]
pub struct GonioOptions {
    /// How long to let the detector settle after a move (amplifier and mechanics).
    pub settle: Duration,
    /// The detector's solid angle seen from the sample.
    pub detector_solid_angle_sr: f64,
    /// What the detector reads without light from the lamp, subtracted from every reading
    /// (the reference included).
    pub dark_current_a: f64,
    /// How many readings of the unobstructed beam the reference is the mean of (at least one).
    pub reference_readings: usize,
}

impl GonioOptions {
    /// The reference's readings unless an instrument says otherwise: at a beam noise of 1e-3
    /// the mean of 16 is a scale error of 2.5e-4 on every reading.
    pub const REFERENCE_READINGS: usize = 16;
}

#[derive(Debug)]
pub struct Goniophotometer<A, D, P> {
    pub kinematics: Kinematics,
    pub axes: Axes<A>,
    pub detector: D,
    pub monitor: Option<P>,
    pub options: GonioOptions,
    reference: Option<BeamReference>,
}

impl<A: MotionAxis, D: Detector, P: Photometer> Goniophotometer<A, D, P> {
    pub fn new(
        kinematics: Kinematics,
        axes: Axes<A>,
        detector: D,
        monitor: Option<P>,
        options: GonioOptions,
    ) -> Self {
        Goniophotometer {
            kinematics,
            axes,
            detector,
            monitor,
            options,
            reference: None,
        }
    }

    pub fn reference(&self) -> Option<BeamReference> {
        self.reference
    }

    pub fn set_reference(&mut self, r: BeamReference) {
        self.reference = Some(r);
    }

    /// Homes every axis.
    pub async fn home(&mut self) -> Result<(), DeviceFault> {
        for a in [
            &self.axes.sample_tilt,
            &self.axes.sample_rotation,
            &self.axes.detector_azimuth,
            &self.axes.detector_elevation,
        ] {
            a.home().await?;
        }
        if let Some(s) = &self.axes.sample_slide {
            s.axis.home().await?;
        }
        Ok(())
    }

    async fn move_sample(&self, pose: SamplePose) -> Result<(), DeviceFault> {
        self.axes.sample_tilt.start_move(pose.tilt_deg).await?;
        self.axes
            .sample_rotation
            .start_move(pose.rotation_deg)
            .await?;
        self.axes.sample_tilt.wait().await?;
        self.axes.sample_rotation.wait().await
    }

    async fn move_detector(&self, det: DetectorPose) -> Result<(), DeviceFault> {
        self.axes
            .detector_azimuth
            .start_move(det.azimuth_deg)
            .await?;
        self.axes
            .detector_elevation
            .start_move(det.elevation_deg)
            .await?;
        self.axes.detector_azimuth.wait().await?;
        self.axes.detector_elevation.wait().await
    }

    async fn monitor_lx(&mut self) -> Result<Option<f64>, DeviceFault> {
        match &mut self.monitor {
            Some(m) => Ok(Some(m.illuminance_lx().await?)),
            None => Ok(None),
        }
    }

    /// Slides the sample out, puts the detector in the beam and reads the reference current:
    /// the mean of `options.reference_readings` readings. Every reading of the scan is divided
    /// by it, so its noise is one scale error over the whole scan, which no number of readings
    /// averages away; the mean of several takes it down by their square root.
    pub async fn measure_reference(&mut self) -> Result<BeamReference, ScanError> {
        let (each, _) = self
            .read_without_sample(THROUGH_BEAM, self.options.reference_readings)
            .await?;
        let monitor_lx = self.monitor_lx().await?;
        let (current_a, variance) = calibration::mean_and_variance(&each);
        if current_a <= 0.0 || !current_a.is_finite() {
            return Err(ScanError::BadReference(current_a));
        }
        let beam = current_a - self.options.dark_current_a;
        let relative_error = variance
            .filter(|_| beam > 0.0)
            .map(|v| (v / each.len() as f64).sqrt() / beam);
        let r = BeamReference {
            current_a,
            monitor_lx,
            readings: each.len(),
            relative_error,
        };
        tracing::info!(
            current_a = r.current_a,
            monitor_lx = ?r.monitor_lx,
            readings = r.readings,
            relative_error = ?r.relative_error,
            "unobstructed-beam reference"
        );
        self.reference = Some(r);
        Ok(r)
    }

    /// Runs a plan: per incident direction a first pass, then refinement of its peaks. Every point
    /// goes to `sink` as soon as it is read, with progress after each.
    #[tracing::instrument(skip_all, fields(incident = plan.incident.len(), step_deg = plan.step_deg))]
    pub async fn scan(
        &mut self,
        plan: &ScanPlan,
        sink: impl FnMut(ScanEvent) + Send,
    ) -> Result<Vec<IncidentResult>, ScanError> {
        self.scan_steered(plan, None, &[], sink).await
    }

    /// As [`Self::scan`]; an adaptive plan then measures, after each incident direction's
    /// refinement, batch after batch where `steer` says, until its estimate meets the plan's
    /// target, the direction has taken the plan's `max_points`, or it proposes nothing.
    ///
    /// `replay` holds the readings (exit, BSDF) an earlier run of the plan's first incident
    /// direction stored before it was interrupted: the samples they were read at are taken
    /// from them, in order, without moving the detector, so a resumed direction finds the same
    /// peaks and steers to the same places as an uninterrupted one; they are streamed as points
    /// again.
    pub async fn scan_steered(
        &mut self,
        plan: &ScanPlan,
        mut steer: Option<&mut scan::Steer<'_>>,
        replay: &[(UnitVector3<f64>, f64)],
        mut sink: impl FnMut(ScanEvent) + Send,
    ) -> Result<Vec<IncidentResult>, ScanError> {
        let reference = self.reference.ok_or(ScanError::NoReference)?;
        let mut results = Vec::new();
        for (index, &(theta_in, phi_in)) in plan.incident.iter().enumerate() {
            let started = Instant::now();
            let pose = self
                .kinematics
                .sample_pose(theta_in, phi_in)
                .map_err(|source| ScanError::Incident {
                    theta_in_deg: theta_in,
                    phi_in_deg: phi_in,
                    source,
                })?;
            self.move_sample(pose).await?;
            let monitor_now = self.monitor_lx().await?;
            let drift = match (reference.monitor_lx, monitor_now) {
                (Some(r), Some(n)) if n > 0.0 => r / n,
                _ => 1.0,
            };
            let samples = scan::first_pass_samples(plan, Kinematics::incident(pose));
            let mut result = IncidentResult {
                theta_in_deg: theta_in,
                phi_in_deg: phi_in,
                points: Vec::new(),
                peaks: Vec::new(),
                unreachable: 0,
                unmeasured: Vec::new(),
                out_of_range: 0,
                grazing: 0,
            };
            let planned = samples.len();
            let beam = reference.current_a - self.options.dark_current_a;
            if beam <= 0.0 || !beam.is_finite() {
                return Err(ScanError::BadReference(beam));
            }
            let norm = 1.0 / (beam * self.options.detector_solid_angle_sr) * drift;
            let mut ctx = PassContext {
                index,
                theta_in,
                phi_in,
                pose,
                norm,
                planned,
                done: 0,
                replay: if index == 0 {
                    replay.to_vec()
                } else {
                    Vec::new()
                },
                replayed: 0,
            };
            for s in &samples {
                self.measure_sample(&mut ctx, s, None, &mut result, &mut sink)
                    .await?;
            }
            let readings: Vec<(UnitVector3<f64>, f64)> = result
                .points
                .iter()
                .map(|p| (p.exit, p.bsdf_per_sr))
                .collect();
            if let Some(pass) = scan::refinement_pass(plan, &readings) {
                result.peaks = pass.peaks;
                sink(ScanEvent::Peaks {
                    incident_index: index,
                    peaks_deg: result.peaks.iter().map(|p| to_angles_deg(*p)).collect(),
                });
                ctx.planned += pass.patches.iter().map(Vec::len).sum::<usize>();
                for (k, patch) in pass.patches.iter().enumerate() {
                    for s in patch {
                        self.measure_sample(&mut ctx, s, Some(k), &mut result, &mut sink)
                            .await?;
                    }
                }
            }
            if let (Some(a), Some(steer)) = (&plan.adaptive, steer.as_mut()) {
                let incident = Kinematics::incident(pose);
                let mut tried: Vec<UnitVector3<f64>> = Vec::new();
                loop {
                    let readings: Vec<(UnitVector3<f64>, f64)> = result
                        .points
                        .iter()
                        .map(|p| (p.exit, p.bsdf_per_sr))
                        .collect();
                    let room = a.max_points.saturating_sub(ctx.done);
                    let s = steer(incident, &readings, a.batch.min(room), &tried);
                    sink(ScanEvent::Estimate {
                        incident_index: index,
                        estimated_error: s.estimated_error,
                        points: result.points.len(),
                    });
                    if s.estimated_error <= a.target_error || s.exits.is_empty() || room == 0 {
                        break;
                    }
                    ctx.planned += s.exits.len().min(room);
                    for exit in s.exits.into_iter().take(room) {
                        let before = result.points.len();
                        let probe = Sample {
                            exit,
                            solid_angle_sr: 0.0,
                        };
                        self.measure_sample(&mut ctx, &probe, None, &mut result, &mut sink)
                            .await?;
                        if result.points.len() == before {
                            tried.push(exit);
                        }
                    }
                }
            }
            tracing::info!(index, theta_in, phi_in, points = result.points.len(), peaks = result.peaks.len(), unreachable = result.unreachable, elapsed = ?started.elapsed(), "incident direction done");
            results.push(result);
        }
        Ok(results)
    }

    async fn measure_sample(
        &mut self,
        ctx: &mut PassContext,
        s: &Sample,
        peak: Option<usize>,
        result: &mut IncidentResult,
        sink: &mut (impl FnMut(ScanEvent) + Send),
    ) -> Result<(), ScanError> {
        ctx.done += 1;
        let det = match self.kinematics.detector_pose(ctx.pose, s.exit) {
            Ok(d) => d,
            Err(_) => {
                result.unreachable += 1;
                if peak.is_none() && s.solid_angle_sr > 0.0 {
                    result.unmeasured.push(*s);
                }
                return Ok(());
            }
        };
        let cos_out = s.exit.z.abs();
        if cos_out < GRAZING_COS {
            result.grazing += 1;
            if peak.is_none() && s.solid_angle_sr > 0.0 {
                result.unmeasured.push(*s);
            }
            return Ok(());
        }
        let (reading, bsdf) = match ctx.replayed_at(s.exit) {
            // What the earlier run read: its current is not kept, only the BSDF.
            Some(bsdf) => (
                CurrentReading {
                    current_a: bsdf * cos_out / ctx.norm + self.options.dark_current_a,
                    range_full_scale_a: None,
                    resolution_a: None,
                },
                bsdf,
            ),
            None => {
                self.move_detector(det).await?;
                if !self.options.settle.is_zero() {
                    tokio::time::sleep(self.options.settle).await;
                }
                let reading = match self.detector.read_current().await {
                    Ok(r) => r,
                    Err(DeviceFault::OverRange { .. } | DeviceFault::UnderRange { .. }) => {
                        result.out_of_range += 1;
                        if peak.is_none() && s.solid_angle_sr > 0.0 {
                            result.unmeasured.push(*s);
                        }
                        return Ok(());
                    }
                    Err(e) => return Err(e.into()),
                };
                let bsdf = (reading.current_a - self.options.dark_current_a) * ctx.norm / cos_out;
                (reading, bsdf)
            }
        };
        let (theta_out, phi_out) = to_angles_deg(s.exit);
        let point = ScanPoint {
            incident_index: ctx.index,
            theta_in_deg: ctx.theta_in,
            phi_in_deg: ctx.phi_in,
            theta_out_deg: theta_out,
            phi_out_deg: phi_out,
            exit: s.exit,
            current_a: reading.current_a,
            range_full_scale_a: reading.range_full_scale_a,
            bsdf_per_sr: bsdf,
            solid_angle_sr: s.solid_angle_sr,
            peak,
        };
        result.points.push(Measured {
            exit: s.exit,
            bsdf_per_sr: bsdf,
            solid_angle_sr: s.solid_angle_sr,
            peak,
        });
        sink(ScanEvent::Point(point));
        sink(ScanEvent::Progress {
            incident_index: ctx.index,
            done: ctx.done,
            planned: ctx.planned,
        });
        Ok(())
    }
}

struct PassContext {
    index: usize,
    theta_in: f64,
    phi_in: f64,
    pose: SamplePose,
    norm: f64,
    planned: usize,
    done: usize,
    /// Readings of an earlier run to take instead of measuring, and how many were taken.
    replay: Vec<(UnitVector3<f64>, f64)>,
    replayed: usize,
}

impl PassContext {
    /// The stored reading of an earlier run at `exit`, if it is the next one.
    fn replayed_at(&mut self, exit: UnitVector3<f64>) -> Option<f64> {
        let (e, v) = *self.replay.get(self.replayed)?;
        (kinematics::angle_between(e, exit) < 1e-9).then(|| {
            self.replayed += 1;
            v
        })
    }
}
