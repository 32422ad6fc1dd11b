//! A whole simulated lab on pseudo-terminals: the goniophotometer's Zaber chain (sample tilt,
//! sample rotation, detector azimuth, detector elevation, sample slide), its photocurrent
//! detector (P-9710 or Keithley 6485) reading a virtual sample through the axes' live positions,
//! a T-10A lamp monitor, and an LS-100 looking at the lamp. Every device is reached through a
//! stable link path in one directory, as `/dev/serial/by-id/...` would be.
//!
//! The detector current is I = I_beam * lamp(t) * Omega_det * BSDF(i, o) * |cos theta_o|, with
//! BSDF what the sample ([`AnalyticBsdf`]) reads through the lab's beam and seeded noise
//! (relative and a floor); with the sample slid out it is the beam profile itself,
//! I_beam * lamp(t) * Omega_det * vmf(angle to the beam axis), which is I_beam * lamp(t) on axis.
//! The detector reads one band at a time ([`Scene::set_band`], as an operator swaps the photopic
//! head for the radiometric one), and the sample is read as it is in that band.

use std::io;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use gonio_core::band::SpectralBand;
use gonio_core::geom::Direction;
use gonio_drivers::exchange::ExchangeTiming;
use gonio_drivers::gonio::kinematics::{DetectorPose, Kinematics, SamplePose};
use gonio_drivers::gonio::{Axes, GonioOptions, Goniophotometer};
use gonio_drivers::instrument::{Detector, PhotocurrentMeter};
use gonio_drivers::keithley6485::Keithley6485;
use gonio_drivers::p9710::P9710;
use gonio_drivers::t10a::T10a;
use gonio_drivers::t10a::driver::T10aTiming;
use gonio_drivers::transport::SerialTransport;
use gonio_drivers::zaber::{Zaber, ZaberAxis};
use nalgebra::UnitVector3;

use crate::clock::SimClock;
use crate::keithley6485::Keithley6485Sim;
use crate::ls100::Ls100Sim;
use crate::noise::SplitMix64;
use crate::p9710::P9710Sim;
use crate::port::SimPort;
use crate::t10a::T10aSim;
use crate::virtual_sample::truth::true_totals;
use crate::virtual_sample::{AnalyticBsdf, beam_solid_angle_sr, kappa_for_fwhm, vmf};
use crate::zaber::{AxisState, ChainState, ZaberSim};

pub use gonio_drivers::gonio::chain::{AZIMUTH, ELEVATION, ROTATION, SLIDE, TILT};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DetectorKind {
    P9710,
    Keithley6485,
}

#[derive(Debug, Clone)]
pub struct LabConfig {
    /// Sim time runs this many times faster than the wall clock.
    pub speed: f64,
    pub kinematics: Kinematics,
    pub detector: DetectorKind,
    pub steps_per_deg: f64,
    pub steps_per_mm: f64,
    pub axis_speed_deg_per_s: f64,
    pub slide_out_mm: f64,
    /// Current of the unobstructed beam on the detector's axis.
    pub beam_current_a: f64,
    pub beam_fwhm_deg: f64,
    pub noise_relative: f64,
    pub noise_floor_a: f64,
    /// The detector's offset: what it reads without light (amplifier offset, stray light).
    /// Zero by default; a calibration measures and subtracts it.
    pub dark_current_a: f64,
    pub seed: u64,
    /// Relative amplitude of the lamp's slow drift (one hour period, sim time). Off by default: a
    /// drift ties the readings to wall-clock timing, and a scan should reproduce bit for bit.
    pub lamp_drift: f64,
    pub monitor_lx: f64,
    pub lamp_luminance_cd_m2: f64,
}

impl Default for LabConfig {
    fn default() -> Self {
        LabConfig {
            speed: 1.0,
            kinematics: Kinematics::default(),
            detector: DetectorKind::P9710,
            steps_per_deg: 1000.0,
            steps_per_mm: 2000.0,
            axis_speed_deg_per_s: 60.0,
            slide_out_mm: 100.0,
            beam_current_a: 1e-5,
            beam_fwhm_deg: 1.0,
            noise_relative: 1e-3,
            noise_floor_a: 2e-14,
            dark_current_a: 0.0,
            seed: 1,
            lamp_drift: 0.0,
            monitor_lx: 1200.0,
            lamp_luminance_cd_m2: 15_000.0,
        }
    }
}

impl LabConfig {
    /// The detector's effective solid angle, which the scan must normalise with.
    pub fn detector_solid_angle_sr(&self) -> f64 {
        beam_solid_angle_sr(self.beam_fwhm_deg)
    }
}

/// Optics: what the detector sees given the axes' positions at a sim time.
pub struct Scene {
    axes: ChainState,
    config: LabConfig,
    sample: Arc<dyn AnalyticBsdf>,
    /// The sample in each band ([`SpectralBand::ALL`]'s order), and the band the detector reads.
    in_band: Vec<Arc<dyn AnalyticBsdf>>,
    band: Mutex<SpectralBand>,
    /// A sample mounted in place of the lab's own for a while (a calibration's diffuse
    /// standard), read the same in every band.
    mounted: Mutex<Option<Arc<dyn AnalyticBsdf>>>,
    /// The pose of the last reading and how many readings in a row were taken there: a
    /// reading's noise is drawn from the seed, the pose and that count, so a lab started again
    /// (a service killed and restarted) reads the same at the same pose, and a resumed scan
    /// measures what an uninterrupted one would have.
    last_pose: Mutex<(u64, u64)>,
    /// Lamp output relative to its nominal, settable while the lab runs (an ageing lamp).
    lamp_output: Mutex<f64>,
    /// The detector's offset now: the config's until set (an amplifier zeroed again, stray
    /// light let in after a calibration).
    dark_current_a: Mutex<f64>,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene").finish_non_exhaustive()
    }
}

impl Scene {
    fn lamp(&self, now: Duration) -> f64 {
        let output = self.lamp_output.lock().map(|o| *o).unwrap_or(1.0);
        output
            * (1.0
                + self.config.lamp_drift
                    * (std::f64::consts::TAU * now.as_secs_f64() / 3600.0).sin())
    }

    /// Sets the lamp's output relative to nominal; the detector and the lamp monitor both see it.
    pub fn set_lamp_output(&self, relative: f64) {
        if let Ok(mut o) = self.lamp_output.lock() {
            *o = relative;
        }
    }

    /// Sets the detector's offset (what it reads without light), in A.
    pub fn set_dark_current_a(&self, current_a: f64) {
        if let Ok(mut d) = self.dark_current_a.lock() {
            *d = current_a;
        }
    }

    /// Puts the detector head of `band` on the goniophotometer.
    pub fn set_band(&self, band: SpectralBand) {
        if let Ok(mut b) = self.band.lock() {
            *b = band;
        }
    }

    pub fn band(&self) -> SpectralBand {
        self.band.lock().map(|b| *b).unwrap_or_default()
    }

    /// Mounts `sample` in place of the lab's own (`None` puts the lab's own back).
    pub fn mount(&self, sample: Option<Arc<dyn AnalyticBsdf>>) {
        if let Ok(mut m) = self.mounted.lock() {
            *m = sample;
        }
    }

    /// The sample as the current detector reads it.
    fn read_sample(&self) -> Arc<dyn AnalyticBsdf> {
        if let Some(m) = self.mounted.lock().ok().and_then(|m| m.clone()) {
            return m;
        }
        let band = self.band();
        SpectralBand::ALL
            .iter()
            .position(|b| *b == band)
            .and_then(|k| self.in_band.get(k))
            .map_or_else(|| Arc::clone(&self.sample), Arc::clone)
    }

    fn position(&self, device: u8, now: Duration) -> f64 {
        let axes = self.axes.lock().map(|a| {
            a.iter()
                .find(|x| x.device == device)
                .map(|x| x.position(now))
                .unwrap_or(0.0)
        });
        axes.unwrap_or(0.0)
    }

    /// The noiseless detector current, in amperes.
    pub fn ideal_current_a(&self, now: Duration) -> f64 {
        let deg = |d| self.position(d, now) / self.config.steps_per_deg;
        let pose = SamplePose {
            tilt_deg: deg(TILT),
            rotation_deg: deg(ROTATION),
        };
        let det = DetectorPose {
            azimuth_deg: deg(AZIMUTH),
            elevation_deg: deg(ELEVATION),
        };
        let scale =
            self.config.beam_current_a * self.lamp(now) * self.config.detector_solid_angle_sr();
        let slide_mm = self.position(SLIDE, now) / self.config.steps_per_mm;
        if slide_mm > 0.5 * self.config.slide_out_mm {
            let d = Kinematics::detector_lab(det);
            return scale * vmf(-d.z, kappa_for_fwhm(self.config.beam_fwhm_deg));
        }
        let (Some(i), Some(o)) = (
            direction(Kinematics::incident(pose)),
            direction(Kinematics::exit(pose, det)),
        ) else {
            return 0.0;
        };
        scale
            * self
                .read_sample()
                .reading_per_sr(&i, &o, self.config.beam_fwhm_deg)
            * o.abs_cos_theta()
    }

    /// A reading: ideal current with seeded noise.
    pub fn current_a(&self, now: Duration) -> f64 {
        let ideal = self.ideal_current_a(now);
        // The pose in whole steps (and the band's head), mixed into one key.
        let mut key = self.band.lock().map_or(0, |b| *b as u64);
        for device in [TILT, ROTATION, AZIMUTH, ELEVATION, SLIDE] {
            let steps = self.position(device, now).round() as i64 as u64;
            key = SplitMix64::new(key ^ steps.rotate_left(17)).next_u64();
        }
        let repeat = match self.last_pose.lock() {
            Ok(mut last) => {
                *last = if last.0 == key {
                    (key, last.1 + 1)
                } else {
                    (key, 0)
                };
                last.1
            }
            Err(_) => 0,
        };
        let mut rng =
            SplitMix64::new(self.config.seed ^ key ^ repeat.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let dark = self
            .dark_current_a
            .lock()
            .map_or(self.config.dark_current_a, |d| *d);
        let noisy = ideal * (1.0 + self.config.noise_relative * rng.normal())
            + dark
            + self.config.noise_floor_a * rng.normal();
        noisy.max(0.0)
    }

    pub fn monitor_lx(&self, now: Duration) -> f64 {
        self.config.monitor_lx * self.lamp(now)
    }
}

/// The sample-frame direction of a unit vector, as the virtual samples take it.
fn direction(v: UnitVector3<f64>) -> Option<Direction> {
    Direction::from_xyz(v.x, v.y, v.z)
}

/// A running simulated lab.
#[derive(Debug)]
pub struct Lab {
    pub dir: PathBuf,
    pub config: LabConfig,
    pub clock: SimClock,
    pub scene: Arc<Scene>,
    pub zaber: SimPort,
    pub detector: SimPort,
    pub monitor: SimPort,
    pub luminance: SimPort,
}

impl Lab {
    /// Starts every device; links appear in `dir` as `zaber`, `detector`, `monitor`, `luminance`.
    pub async fn start(
        dir: &Path,
        config: LabConfig,
        sample: Arc<dyn AnalyticBsdf>,
    ) -> io::Result<Lab> {
        std::fs::create_dir_all(dir)?;
        let clock = SimClock::new(config.speed);
        let k = &config.kinematics;
        let steps = |lim: gonio_drivers::gonio::kinematics::Limits| {
            (
                (lim.min * config.steps_per_deg).floor() as i64,
                (lim.max * config.steps_per_deg).ceil() as i64,
            )
        };
        let v = config.axis_speed_deg_per_s * config.steps_per_deg;
        let mk = |device, (lo, hi): (i64, i64), speed| AxisState::new(device, lo, hi, speed);
        let axes: ChainState = Arc::new(Mutex::new(vec![
            mk(TILT, steps(k.tilt), v),
            mk(ROTATION, steps(k.rotation), v),
            mk(AZIMUTH, steps(k.azimuth), v),
            mk(ELEVATION, steps(k.elevation), v),
            mk(
                SLIDE,
                (0, (config.slide_out_mm * config.steps_per_mm).ceil() as i64),
                50.0 * config.steps_per_mm,
            ),
        ]));
        let scene = Arc::new(Scene {
            axes: Arc::clone(&axes),
            config: config.clone(),
            in_band: SpectralBand::ALL
                .iter()
                .map(|b| sample.in_band(*b))
                .collect(),
            band: Mutex::new(SpectralBand::Visible),
            mounted: Mutex::new(None),
            sample,
            last_pose: Mutex::new((0, 0)),
            lamp_output: Mutex::new(1.0),
            dark_current_a: Mutex::new(config.dark_current_a),
        });
        let zaber = SimPort::spawn(ZaberSim::new(axes), clock, dir.join("zaber")).await?;
        let s = Arc::clone(&scene);
        let detector = match config.detector {
            DetectorKind::P9710 => {
                SimPort::spawn(
                    P9710Sim::new(Box::new(move |t| s.current_a(t))),
                    clock,
                    dir.join("detector"),
                )
                .await?
            }
            DetectorKind::Keithley6485 => {
                SimPort::spawn(
                    Keithley6485Sim::new(Box::new(move |t| s.current_a(t))),
                    clock,
                    dir.join("detector"),
                )
                .await?
            }
        };
        let s = Arc::clone(&scene);
        let monitor = SimPort::spawn(
            T10aSim::new(&[0], Box::new(move |_, t| s.monitor_lx(t))),
            clock,
            dir.join("monitor"),
        )
        .await?;
        let s = Arc::clone(&scene);
        let l = config.lamp_luminance_cd_m2;
        let luminance = SimPort::spawn(
            Ls100Sim::new(Box::new(move |t| l * s.lamp(t))),
            clock,
            dir.join("luminance"),
        )
        .await?;
        Ok(Lab {
            dir: dir.to_owned(),
            config,
            clock,
            scene,
            zaber,
            detector,
            monitor,
            luminance,
        })
    }

    /// Every port: (role, model, path).
    pub fn ports(&self) -> Vec<(&'static str, &'static str, &Path)> {
        vec![
            ("motion", self.zaber.model(), self.zaber.path()),
            ("detector", self.detector.model(), self.detector.path()),
            ("lamp monitor", self.monitor.model(), self.monitor.path()),
            ("luminance", self.luminance.model(), self.luminance.path()),
        ]
    }
}

/// The drivers' goniophotometer for a simulated lab with detector driver `D`: real drivers on the
/// pty paths, timing scaled to the lab's clock.
pub type SimGonioWith<D> = Goniophotometer<ZaberAxis<SerialTransport>, D, T10a<SerialTransport>>;

/// The simulated goniophotometer with its P-9710 detector (the lab's default).
pub type SimGonio = SimGonioWith<P9710<SerialTransport>>;

/// Connects to a lab whose detector is the P-9710 (`LabConfig::detector`, the default).
pub async fn connect_goniophotometer(
    lab: &Lab,
    timing: ExchangeTiming,
) -> Result<SimGonio, gonio_drivers::DeviceFault> {
    let open = |p: &Path| {
        SerialTransport::open(p, gonio_drivers::p9710::codec::PORT).map_err(|source| {
            gonio_drivers::DeviceFault::Disconnected {
                device: gonio_drivers::DeviceName(p.display().to_string()),
                source,
            }
        })
    };
    if lab.config.detector != DetectorKind::P9710 {
        return Err(gonio_drivers::DeviceFault::Device {
            device: gonio_drivers::DeviceName(lab.detector.path().display().to_string()),
            command: "connect".into(),
            code: gonio_drivers::fault::DeviceCode {
                code: "not a P-9710".into(),
                meaning: "this lab's detector is a Keithley 6485: use connect_goniophotometer_any",
            },
        });
    }
    let mut d = P9710::new(open(lab.detector.path())?, "gonio", timing.clone());
    d.configure(true, 10.0).await?;
    connect_with(lab, timing, d).await
}

/// Connects to a lab with either detector.
pub async fn connect_goniophotometer_any(
    lab: &Lab,
    timing: ExchangeTiming,
) -> Result<SimGonioWith<PhotocurrentMeter<SerialTransport>>, gonio_drivers::DeviceFault> {
    let open = |p: &Path, s| {
        SerialTransport::open(p, s).map_err(|source| gonio_drivers::DeviceFault::Disconnected {
            device: gonio_drivers::DeviceName(p.display().to_string()),
            source,
        })
    };
    let detector = match lab.config.detector {
        DetectorKind::P9710 => {
            let mut d = P9710::new(
                open(lab.detector.path(), gonio_drivers::p9710::codec::PORT)?,
                "gonio",
                timing.clone(),
            );
            d.configure(true, 10.0).await?;
            PhotocurrentMeter::P9710(d)
        }
        DetectorKind::Keithley6485 => {
            let mut d = Keithley6485::new(
                open(
                    lab.detector.path(),
                    gonio_drivers::keithley6485::codec::PORT,
                )?,
                "gonio",
                timing.clone(),
            );
            d.zero_correct_and_configure(0.1).await?;
            PhotocurrentMeter::Keithley6485(d)
        }
    };
    connect_with(lab, timing, detector).await
}

async fn connect_with<D: Detector>(
    lab: &Lab,
    timing: ExchangeTiming,
    detector: D,
) -> Result<SimGonioWith<D>, gonio_drivers::DeviceFault> {
    let open = |p: &Path, s| {
        SerialTransport::open(p, s).map_err(|source| gonio_drivers::DeviceFault::Disconnected {
            device: gonio_drivers::DeviceName(p.display().to_string()),
            source,
        })
    };
    let mut bus = Zaber::new(
        open(lab.zaber.path(), gonio_drivers::zaber::codec::PORT)?,
        "gonio",
        timing.clone(),
    );
    bus.poll_interval = lab
        .clock
        .to_wall(Duration::from_millis(20))
        .max(Duration::from_micros(500));
    let bus = Arc::new(tokio::sync::Mutex::new(bus));
    let c = &lab.config;
    let axes = Axes::on_zaber_chain(
        bus,
        &c.kinematics,
        c.steps_per_deg,
        Some((c.slide_out_mm, c.steps_per_mm)),
    );
    let mut monitor = T10a::new(
        open(lab.monitor.path(), gonio_drivers::t10a::codec::PORT)?,
        "monitor",
        T10aTiming {
            exchange: timing,
            ..T10aTiming::SPEC.scaled(lab.clock.speed())
        },
    );
    monitor.enter_pc_mode().await?;
    let options = GonioOptions {
        settle: Duration::ZERO,
        detector_solid_angle_sr: c.detector_solid_angle_sr(),
        dark_current_a: c.dark_current_a,
        reference_readings: GonioOptions::REFERENCE_READINGS,
    };
    let mut g = Goniophotometer::new(c.kinematics.clone(), axes, detector, Some(monitor), options);
    g.home().await?;
    Ok(g)
}

/// Measured against true hemispherical totals for one incident direction.
#[derive(Debug, Clone, PartialEq)]
pub struct IncidentReport {
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    pub points: usize,
    pub peaks_deg: Vec<(f64, f64)>,
    pub unreachable: usize,
    pub transmission_measured: f64,
    pub transmission_true: f64,
    pub reflection_measured: f64,
    pub reflection_true: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ScanReport {
    pub points: usize,
    pub elapsed: Duration,
    pub incident: Vec<IncidentReport>,
}

/// Measures the reference, scans `plan` through the real drivers and compares the hemispherical
/// totals with the virtual sample's truth.
pub async fn scan_and_compare<D: Detector>(
    gonio: &mut SimGonioWith<D>,
    plan: &gonio_drivers::gonio::scan::ScanPlan,
    sample: &dyn AnalyticBsdf,
    mut on_event: impl FnMut(&gonio_drivers::gonio::ScanEvent) + Send,
) -> Result<ScanReport, gonio_drivers::gonio::ScanError> {
    let started = std::time::Instant::now();
    gonio.measure_reference().await?;
    let mut points = 0usize;
    let results = gonio
        .scan(plan, |e| {
            if matches!(e, gonio_drivers::gonio::ScanEvent::Point(_)) {
                points += 1;
            }
            on_event(&e);
        })
        .await?;
    let elapsed = started.elapsed();
    let incident = results
        .iter()
        .map(|r| {
            let i = Direction::from_angles_deg(r.theta_in_deg, r.phi_in_deg)
                .expect("angles the sample axes reached");
            let truth = true_totals(sample, &i);
            let front = i.z() > 0.0;
            IncidentReport {
                theta_in_deg: r.theta_in_deg,
                phi_in_deg: r.phi_in_deg,
                points: r.points.len(),
                peaks_deg: r
                    .peaks
                    .iter()
                    .map(|p| gonio_drivers::gonio::kinematics::to_angles_deg(*p))
                    .collect(),
                unreachable: r.unreachable,
                transmission_measured: r.hemispherical_total(!front, plan.refinement.as_ref()),
                transmission_true: truth.transmission,
                reflection_measured: r.hemispherical_total(front, plan.refinement.as_ref()),
                reflection_true: truth.reflection,
            }
        })
        .collect();
    Ok(ScanReport {
        points,
        elapsed,
        incident,
    })
}
