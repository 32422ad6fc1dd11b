//! The seam between the service and the instruments: a [`ScanSource`] measures one incident
//! direction of a BSDF plan and streams its points; a [`MeterSource`] takes one reading. The
//! implementations here wrap the drivers' scan engine (`gonio_drivers::gonio::Goniophotometer`)
//! and meter drivers on serial ports; `sim://` instruments (the `sim` feature, `super::sim`) get
//! gonio-sim's simulated lab on pseudo-terminals, reached through exactly the same drivers, and
//! `super::connect` picks one or the other.

use super::{InstrumentConfig, InstrumentKind};
use crate::calibration::{Calibration, CalibrationReadings, KnownDetector};
use crate::plan::{BsdfPlan, CalibrationPlan};
use gonio_drivers::exchange::ExchangeTiming;
use gonio_drivers::gonio::{BeamReference, ScanError, ScanEvent};
use gonio_drivers::instrument::{Detector, LuminanceMeter, MotionAxis, Photometer};
use gonio_drivers::ls100::Ls100;
use gonio_drivers::t10a::T10a;
use gonio_drivers::t10a::driver::T10aTiming;
use gonio_drivers::transport::SerialTransport;
use gonio_store::BsdfPoint;
use std::future::Future;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc::UnboundedSender;

/// Why an instrument could not go on; the text is what the scan's reason shows.
#[derive(Debug, thiserror::Error)]
pub enum SourceFault {
    #[error("{0}")]
    Device(#[from] gonio_drivers::DeviceFault),
    #[error("{0}")]
    Scan(#[from] ScanError),
    #[error("{0}")]
    Open(String),
}

/// A goniophotometer as the service drives it.
pub trait ScanSource: Send {
    /// Ready to measure with `calibration`'s dark current and solid angle: axes homed, the
    /// unobstructed-beam reference taken, which it gives back (the run's readings are divided
    /// by it). Run at the start of every run (a resumed run re-establishes its state; physical
    /// steps are not idempotent).
    fn prepare(
        &mut self,
        calibration: &Calibration,
    ) -> impl Future<Output = Result<BeamReference, SourceFault>> + Send;
    /// A calibration: the beam, the mean and spread of `plan.dark_readings` dark readings, the
    /// relative spread of `plan.beam_readings` readings of the beam and,
    /// with a standard mounted, its readings at normal incidence.
    fn calibrate(
        &mut self,
        plan: &CalibrationPlan,
    ) -> impl Future<Output = Result<CalibrationReadings, SourceFault>> + Send;
    /// What a simulated lab knows of its own detector; `None` for real hardware, which must be
    /// calibrated.
    fn simulated_calibration(&self) -> Option<KnownDetector>;
    /// Measures incident direction `index` of `plan`, every point sent to `out` as it is read
    /// (an adaptive plan's estimates too). `stored` are the points an interrupted run of this
    /// direction stored: taken again as they were, not measured again.
    fn scan_incident(
        &mut self,
        plan: &BsdfPlan,
        index: usize,
        stored: Vec<BsdfPoint>,
        out: UnboundedSender<Streamed>,
    ) -> impl Future<Output = Result<(), SourceFault>> + Send;
    /// The safe state: axes parked at home, the detector idle (no exchange in flight).
    fn safe_state(&mut self) -> impl Future<Output = Result<(), SourceFault>> + Send;
}

/// What a scan of one incident direction streams.
#[derive(Debug, Clone, PartialEq)]
pub enum Streamed {
    /// A point, with where the incident direction's scan stood after it.
    Point(BsdfPoint, Visits),
    /// An adaptive plan's estimate after a batch: the largest estimated error of the
    /// direction's hemispherical totals, and the points read so far.
    Estimate { estimated_error: f64, points: usize },
}

/// Exits an incident direction's scan has visited (read, or found unreachable) and plans to
/// visit: its first pass, then its peaks' patches and its steered batches as they are added.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Visits {
    pub visited: usize,
    pub planned: usize,
}

impl Visits {
    /// Exits still to visit.
    pub fn remaining(&self) -> usize {
        self.planned.saturating_sub(self.visited)
    }
}

/// What an adaptive scan steers by: the readings so far as the fit's model takes them, and
/// the instrument's noise: its relative part as the calibration measured it on the beam, or,
/// when it did not, as the first steering estimates it from the readings.
fn steering(
    (noise, stated_relative, travel_deg_per_reading): (
        &mut Option<gonio_core::fit::uncertainty::NoiseModel>,
        Option<f64>,
        f64,
    ),
    incident: nalgebra::UnitVector3<f64>,
    readings: &[(nalgebra::UnitVector3<f64>, f64)],
    batch: usize,
    tried: &[nalgebra::UnitVector3<f64>],
) -> gonio_drivers::gonio::scan::Steering {
    use gonio_core::fit::adaptive;
    use gonio_core::geom::Direction;
    let dir = |v: &nalgebra::UnitVector3<f64>| Direction::from_xyz(v.x, v.y, v.z);
    let readings: Vec<(Direction, f64)> = readings
        .iter()
        .filter_map(|(e, v)| Some((dir(e)?, *v)))
        .collect();
    let tried: Vec<Direction> = tried.iter().filter_map(dir).collect();
    let Some(incident) = dir(&incident) else {
        return gonio_drivers::gonio::scan::Steering {
            estimated_error: 0.0,
            exits: Vec::new(),
        };
    };
    let noise = *noise.get_or_insert_with(|| adaptive::noise_of(&readings, stated_relative));
    let s = adaptive::steer(
        &incident,
        &readings,
        &noise,
        batch,
        &tried,
        travel_deg_per_reading,
    );
    gonio_drivers::gonio::scan::Steering {
        estimated_error: s.estimated_error,
        exits: s
            .exits
            .iter()
            .map(|d| {
                nalgebra::UnitVector3::new_normalize(nalgebra::Vector3::new(d.x(), d.y(), d.z()))
            })
            .collect(),
    }
}

/// A photometer or luminance meter, read one value at a time.
pub trait MeterSource: Send {
    fn read(&mut self) -> impl Future<Output = Result<f64, SourceFault>> + Send;
}

/// Told of every point a scan takes. A sim:// goniophotometer keeps its simulated lab in one
/// (dropping it closes the ports) and injects a detector fault on cue.
pub trait PointHook: Send + std::fmt::Debug {
    fn point_taken(&mut self);
    /// An incident direction of a plan in `band` is about to be scanned: a simulated lab puts
    /// that band's detector head on. (Real heads are changed by the operator; the plan was
    /// checked against the head gonio.toml names.)
    fn detector_band(&mut self, band: gonio_core::band::SpectralBand);
    /// A calibration mounts a diffuse standard of this reflectance (`None`: takes it off again).
    /// A real one is mounted by the operator, who gave its reflectance in the plan.
    fn mount_standard(&mut self, reflectance: Option<f64>);
    /// A simulated lab's own detector.
    fn known_calibration(&self) -> Option<KnownDetector>;
}

/// The drivers' goniophotometer, whatever its axes and detector.
#[derive(Debug)]
pub struct EngineSource<A, D, P> {
    pub gonio: gonio_drivers::gonio::Goniophotometer<A, D, P>,
    pub hook: Option<Box<dyn PointHook>>,
    /// The instrument's move worth one reading, for the steering of adaptive scans.
    pub travel_deg_per_reading: f64,
    /// The relative noise the run's calibration measured on the beam, which the steering
    /// takes as the instrument's (set by `prepare`).
    pub noise_relative: Option<f64>,
}

impl<A, D, P> ScanSource for EngineSource<A, D, P>
where
    A: MotionAxis + Sync,
    D: Detector + Sync,
    P: Photometer + Sync,
{
    async fn prepare(&mut self, calibration: &Calibration) -> Result<BeamReference, SourceFault> {
        self.noise_relative = calibration.beam_noise_relative;
        self.gonio.options.detector_solid_angle_sr = calibration.detector_solid_angle_sr;
        self.gonio.options.dark_current_a = calibration.dark_current_a;
        self.gonio.home().await?;
        Ok(self.gonio.measure_reference().await?)
    }

    async fn calibrate(
        &mut self,
        plan: &CalibrationPlan,
    ) -> Result<CalibrationReadings, SourceFault> {
        if let Some(h) = self.hook.as_mut() {
            h.detector_band(plan.band);
        }
        self.gonio.home().await?;
        let beam = self.gonio.measure_reference().await?;
        let dark = self.gonio.measure_dark(plan.dark_readings as usize).await?;
        let beam_noise = self
            .gonio
            .measure_beam_noise(plan.beam_readings as usize, &dark)
            .await?;
        let standard = match &plan.standard {
            None => Vec::new(),
            Some(s) => {
                if let Some(h) = self.hook.as_mut() {
                    h.mount_standard(Some(s.reflectance));
                }
                let r = self
                    .gonio
                    .read_standard(
                        &gonio_drivers::gonio::calibration::STANDARD_EXITS_DEG,
                        dark.current_a,
                    )
                    .await;
                if let Some(h) = self.hook.as_mut() {
                    h.mount_standard(None);
                }
                r?
            }
        };
        Ok(CalibrationReadings {
            beam_current_a: beam.current_a,
            beam_relative_error: beam.relative_error,
            dark_current_a: dark.current_a,
            dark_noise_a: dark.noise_a,
            beam_noise_relative: beam_noise.map(|n| n.relative),
            standard,
        })
    }

    fn simulated_calibration(&self) -> Option<KnownDetector> {
        self.hook.as_ref().and_then(|h| h.known_calibration())
    }

    async fn scan_incident(
        &mut self,
        plan: &BsdfPlan,
        index: usize,
        stored: Vec<BsdfPoint>,
        out: UnboundedSender<Streamed>,
    ) -> Result<(), SourceFault> {
        let one = plan.scan_plan_of(index);
        if let Some(h) = self.hook.as_mut() {
            h.detector_band(plan.band);
        }
        let replay: Vec<(nalgebra::UnitVector3<f64>, f64)> = stored
            .iter()
            .map(|p| {
                (
                    gonio_drivers::gonio::kinematics::from_angles_deg(
                        p.theta_out_deg,
                        p.phi_out_deg,
                    ),
                    p.bsdf_per_sr,
                )
            })
            .collect();
        let mut noise = None;
        let (travel, stated) = (self.travel_deg_per_reading, self.noise_relative);
        let mut steer = |i, r: &[_], b, t: &[_]| steering((&mut noise, stated, travel), i, r, b, t);
        let steer: Option<&mut gonio_drivers::gonio::scan::Steer<'_>> =
            one.adaptive.is_some().then_some(&mut steer);
        let mut hook = self.hook.as_mut();
        let replayed = replay.len();
        let mut streamed = 0usize;
        // The engine reports where it stands right after each point: the two go out together.
        let mut pending: Option<BsdfPoint> = None;
        let mut visits = Visits {
            visited: 0,
            planned: plan.first_pass_len(),
        };
        let scanned = self
            .gonio
            .scan_steered(&one, steer, &replay, |e| match e {
                ScanEvent::Point(p) => {
                    if let Some(earlier) = pending.take() {
                        let _ = out.send(Streamed::Point(earlier, visits));
                    }
                    pending = Some(BsdfPoint {
                        incident_index: index as u32,
                        theta_in_deg: p.theta_in_deg,
                        phi_in_deg: p.phi_in_deg,
                        theta_out_deg: p.theta_out_deg,
                        phi_out_deg: p.phi_out_deg,
                        bsdf_per_sr: p.bsdf_per_sr,
                    });
                    streamed += 1;
                    // A replayed point took no reading.
                    if streamed > replayed
                        && let Some(h) = hook.as_mut()
                    {
                        h.point_taken();
                    }
                }
                ScanEvent::Progress { done, planned, .. } => {
                    visits = Visits {
                        visited: done,
                        planned,
                    };
                    if let Some(p) = pending.take() {
                        let _ = out.send(Streamed::Point(p, visits));
                    }
                }
                ScanEvent::Estimate {
                    estimated_error,
                    points,
                    ..
                } => {
                    let _ = out.send(Streamed::Estimate {
                        estimated_error,
                        points,
                    });
                }
                ScanEvent::Peaks { .. } => {}
            })
            .await;
        if let Some(p) = pending {
            let _ = out.send(Streamed::Point(p, visits));
        }
        scanned?;
        Ok(())
    }

    async fn safe_state(&mut self) -> Result<(), SourceFault> {
        // Homing parks every axis (the sample slide too); the detector is read on demand only,
        // and the next exchange flushes whatever a cancelled one left in its input.
        self.gonio.home().await?;
        Ok(())
    }
}

impl<T: gonio_drivers::transport::Transport> MeterSource for Ls100<T> {
    async fn read(&mut self) -> Result<f64, SourceFault> {
        Ok(self.luminance_cd_m2().await?)
    }
}

impl<T: gonio_drivers::transport::Transport> MeterSource for T10a<T> {
    async fn read(&mut self) -> Result<f64, SourceFault> {
        Ok(Photometer::illuminance_lx(self).await?)
    }
}

/// What an actor owns (one per instrument: the size of a variant does not matter).
#[allow(clippy::large_enum_variant)]
pub enum Device {
    Gonio(
        Box<
            EngineSource<
                gonio_drivers::zaber::ZaberAxis<SerialTransport>,
                gonio_drivers::p9710::P9710<SerialTransport>,
                T10a<SerialTransport>,
            >,
        >,
    ),
    Luminance(Ls100<SerialTransport>),
    Illuminance(T10a<SerialTransport>),
}

impl std::fmt::Debug for Device {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Device::Gonio(_) => "Device::Gonio",
            Device::Luminance(_) => "Device::Luminance",
            Device::Illuminance(_) => "Device::Illuminance",
        })
    }
}

/// Simulators an actor keeps alive for its sim:// instrument (dropping them closes the ptys);
/// empty for instruments on real ports.
#[derive(Debug, Default)]
pub struct Simulators {
    #[cfg(feature = "sim")]
    pub port: Option<Arc<gonio_sim::SimPort>>,
}

/// A goniophotometer on serial ports: Zaber axes, a P-9710 detector, an optional T-10A monitor.
pub type SerialGonio = gonio_drivers::gonio::Goniophotometer<
    gonio_drivers::zaber::ZaberAxis<SerialTransport>,
    gonio_drivers::p9710::P9710<SerialTransport>,
    T10a<SerialTransport>,
>;

pub(super) fn timing(cfg: &InstrumentConfig) -> ExchangeTiming {
    ExchangeTiming {
        reply_timeout: Duration::from_millis(cfg.settings.reply_timeout_ms),
        quiet: Duration::ZERO,
        retries: cfg.settings.retries,
        reopen_attempts: 5,
        reopen_backoff: Duration::from_millis(10),
    }
}

pub(super) fn open(
    path: &std::path::Path,
    settings: gonio_drivers::transport::PortSettings,
) -> Result<SerialTransport, SourceFault> {
    SerialTransport::open(path, settings)
        .map_err(|e| SourceFault::Open(format!("{}: {e}", path.display())))
}

/// A goniophotometer from its serial ports and settings, composed as the drivers define it.
async fn connect_serial_gonio(
    cfg: &InstrumentConfig,
    t: ExchangeTiming,
) -> Result<SerialGonio, SourceFault> {
    use gonio_drivers::gonio::{Axes, GonioOptions, Goniophotometer};
    use gonio_drivers::zaber::Zaber;
    let s = &cfg.settings;
    let detector_port = s.detector_port.as_deref().ok_or_else(|| {
        SourceFault::Open(format!(
            "{}: settings.detector_port is required for a goniophotometer on serial ports",
            cfg.id
        ))
    })?;
    let bus = Arc::new(tokio::sync::Mutex::new(Zaber::new(
        open(
            std::path::Path::new(&cfg.port),
            gonio_drivers::zaber::codec::PORT,
        )?,
        &cfg.id,
        t.clone(),
    )));
    let k = cfg.kinematics();
    let axes = Axes::on_zaber_chain(
        bus,
        &k,
        s.steps_per_deg,
        s.slide_out_mm.map(|out| (out, s.steps_per_mm)),
    );
    let mut detector = gonio_drivers::p9710::P9710::new(
        open(
            std::path::Path::new(detector_port),
            gonio_drivers::p9710::codec::PORT,
        )?,
        &cfg.id,
        t.clone(),
    );
    detector.configure(true, 10.0).await?;
    let monitor = match &s.monitor_port {
        None => None,
        Some(p) => {
            let mut m = T10a::new(
                open(std::path::Path::new(p), gonio_drivers::t10a::codec::PORT)?,
                &format!("{} monitor", cfg.id),
                T10aTiming {
                    exchange: t,
                    ..T10aTiming::SPEC
                },
            );
            m.enter_pc_mode().await?;
            Some(m)
        }
    };
    // The solid angle and the dark current are set per scan from its calibration
    // (`crate::calibration`); a scan without one is refused before it reaches the axes.
    let options = GonioOptions {
        settle: Duration::ZERO,
        detector_solid_angle_sr: f64::NAN,
        dark_current_a: 0.0,
        reference_readings: GonioOptions::REFERENCE_READINGS,
    };
    let mut g = Goniophotometer::new(k, axes, detector, monitor, options);
    g.home().await?;
    Ok(g)
}

/// Opens an instrument on its serial ports and brings it to remote mode.
pub(super) async fn connect_serial(
    cfg: &InstrumentConfig,
    t: ExchangeTiming,
) -> Result<(Device, Simulators), SourceFault> {
    let path = PathBuf::from(&cfg.port);
    match cfg.kind {
        InstrumentKind::Goniophotometer => {
            let gonio = connect_serial_gonio(cfg, t).await?;
            Ok((
                Device::Gonio(Box::new(EngineSource {
                    gonio,
                    hook: None,
                    travel_deg_per_reading: cfg.travel_deg_per_reading(),
                    noise_relative: None,
                })),
                Simulators::default(),
            ))
        }
        InstrumentKind::LuminanceMeter => Ok((
            Device::Luminance(luminance_meter(&path, cfg, t).await?),
            Simulators::default(),
        )),
        InstrumentKind::IlluminanceMeter => Ok((
            Device::Illuminance(illuminance_meter(&path, cfg, t, 1.0).await?),
            Simulators::default(),
        )),
    }
}

/// An LS-100/110 on `path`, in absolute mode.
pub(super) async fn luminance_meter(
    path: &std::path::Path,
    cfg: &InstrumentConfig,
    t: ExchangeTiming,
) -> Result<Ls100<SerialTransport>, SourceFault> {
    let mut m = Ls100::new(open(path, gonio_drivers::ls100::codec::PORT)?, &cfg.id, t);
    m.set_mode(gonio_drivers::ls100::codec::Mode::Absolute)
        .await?;
    Ok(m)
}

/// A T-10A on `path`, in PC mode; `time_scale` speeds its timing up for a simulated clock.
pub(super) async fn illuminance_meter(
    path: &std::path::Path,
    cfg: &InstrumentConfig,
    t: ExchangeTiming,
    time_scale: f64,
) -> Result<T10a<SerialTransport>, SourceFault> {
    let mut m = T10a::new(
        open(path, gonio_drivers::t10a::codec::PORT)?,
        &cfg.id,
        T10aTiming {
            exchange: t,
            ..T10aTiming::SPEC.scaled(time_scale)
        },
    );
    m.enter_pc_mode().await?;
    Ok(m)
}
