//! Which calibration a goniophotometer scan's currents are normalised with, and what a
//! calibration scan measured. A BSDF value needs, besides the beam reference each run takes,
//! the dark current and the detector's solid angle. They come, in this order, from the
//! calibration scan a BSDF scan names, from the instrument's newest completed calibration scan
//! in the plan's band, from gonio.toml (`settings.detector_solid_angle_sr`, no dark current),
//! or from a simulated lab, which knows its own. A goniophotometer on serial ports with none of
//! these refuses to scan and says what to do.
//!
//! The chosen calibration is written on the scan when its first run starts (a resumed run keeps
//! it), goes with the scan's readings into the model's metadata, and is named in every
//! certificate made from them.

use crate::instruments::InstrumentConfig;
use crate::plan::{BsdfPlan, CalibrationPlan, PlanSpec, ReflectanceStandard};
use gonio_core::band::SpectralBand;
use gonio_store::{ScanRecord, ScanState, Store};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Where a calibration's numbers come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationSource {
    /// Measured by a calibration scan (`calibration_scan_id`).
    CalibrationScan,
    /// The solid angle gonio.toml states; no dark current subtracted.
    GonioToml,
    /// A simulated lab's own detector.
    SimulatedLab,
}

/// A calibration: what a calibration scan measured, or what a BSDF scan's readings were
/// normalised with. Stored as the scan's `calibration` (the fit reads it from there into the
/// model's metadata, `gonio_workers`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Calibration {
    pub source: CalibrationSource,
    pub calibration_scan_id: Option<i64>,
    pub instrument_id: String,
    pub band: SpectralBand,
    /// The unobstructed beam's current when the calibration was measured (every run of a BSDF
    /// scan measures the beam again; this one is the calibration's own).
    pub beam_current_a: Option<f64>,
    /// Subtracted from every reading, the beam's included.
    pub dark_current_a: f64,
    /// The dark readings' standard deviation: the noise a reading of nothing carries, which
    /// the readings' negative side is judged against (`dark_noise_per_sr` in the scans'
    /// metadata). None from a single dark reading, or where no dark current was read.
    #[serde(default)]
    pub dark_noise_a: Option<f64>,
    /// The beam readings' relative standard deviation, the dark noise taken off: the part of
    /// a reading's noise that grows with its value, which the fit's error estimate and an
    /// adaptive scan's steering take as the instrument's (`noise_relative` in the scans'
    /// metadata). None from a single beam reading, or where the beam was not read.
    #[serde(default)]
    pub beam_noise_relative: Option<f64>,
    /// The relative standard error of the beam current the readings are divided by, the mean
    /// of several readings: one scale error shared by every reading, which the fit's error
    /// estimate adds to each total and patch (`reference_relative_error` in the scans'
    /// metadata). A calibration scan's is its own beam's; a BSDF scan's is the largest of its
    /// runs' references (each run measures the beam again). None where it was not measured.
    #[serde(default)]
    pub reference_relative_error: Option<f64>,
    pub detector_solid_angle_sr: f64,
    /// How the solid angle was found, in words.
    pub solid_angle_from: String,
    pub standard: Option<ReflectanceStandard>,
    /// Readings of the standard the solid angle is the median of.
    pub standard_readings: usize,
    /// (largest - smallest) / median of the readings' solid angles: a Lambertian standard and
    /// a clean detector field give a few per mille.
    pub standard_spread: Option<f64>,
    pub measured_ms: Option<i64>,
}

impl Calibration {
    /// One line naming it, for metadata and messages.
    pub fn name(&self) -> String {
        match self.source {
            CalibrationSource::CalibrationScan => format!(
                "calibration scan {} on {} ({})",
                self.calibration_scan_id.unwrap_or_default(),
                self.instrument_id,
                self.band
            ),
            CalibrationSource::GonioToml => format!(
                "{}: settings.detector_solid_angle_sr in gonio.toml",
                self.instrument_id
            ),
            CalibrationSource::SimulatedLab => {
                format!("{}: the simulated lab's own detector", self.instrument_id)
            }
        }
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or_default()
    }

    pub fn from_json(v: &serde_json::Value) -> Option<Calibration> {
        serde_json::from_value(v.clone()).ok()
    }
}

/// What a calibration scan read: the beam, the dark current and the standard.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationReadings {
    pub beam_current_a: f64,
    /// The beam current's relative standard error (the mean of several readings).
    pub beam_relative_error: Option<f64>,
    pub dark_current_a: f64,
    pub dark_noise_a: Option<f64>,
    pub beam_noise_relative: Option<f64>,
    pub standard: Vec<gonio_drivers::gonio::calibration::StandardReading>,
}

/// What a simulated lab knows exactly of its own detector, in place of a calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnownDetector {
    pub solid_angle_sr: f64,
    pub dark_current_a: f64,
    /// The detector's noise without light (its standard deviation).
    pub dark_noise_a: f64,
    /// The noise that grows with the light, relative to the reading.
    pub noise_relative: f64,
    /// The unobstructed beam's current.
    pub beam_current_a: f64,
}

/// What an instrument states without a calibration scan, if anything: gonio.toml's solid angle,
/// or a simulated lab's own numbers (`simulated`).
pub fn stated(
    cfg: &InstrumentConfig,
    band: SpectralBand,
    simulated: Option<KnownDetector>,
) -> Option<Calibration> {
    let base = |source, sr, from: &str| Calibration {
        source,
        calibration_scan_id: None,
        instrument_id: cfg.id.clone(),
        band,
        beam_current_a: None,
        dark_current_a: 0.0,
        dark_noise_a: None,
        beam_noise_relative: None,
        reference_relative_error: None,
        detector_solid_angle_sr: sr,
        solid_angle_from: from.into(),
        standard: None,
        standard_readings: 0,
        standard_spread: None,
        measured_ms: None,
    };
    if let Some(sr) = cfg.settings.detector_solid_angle_sr
        && sr.is_finite()
        && sr > 0.0
    {
        return Some(base(
            CalibrationSource::GonioToml,
            sr,
            "stated in gonio.toml (settings.detector_solid_angle_sr)",
        ));
    }
    simulated.map(|k| Calibration {
        beam_current_a: Some(k.beam_current_a),
        dark_current_a: k.dark_current_a,
        dark_noise_a: Some(k.dark_noise_a),
        beam_noise_relative: Some(k.noise_relative),
        ..base(
            CalibrationSource::SimulatedLab,
            k.solid_angle_sr,
            "the simulated lab's detector (known exactly)",
        )
    })
}

/// A calibration scan's result from what it read: the solid angle from the standard, else as
/// stated; `Err` says what is missing.
pub fn from_readings(
    cfg: &InstrumentConfig,
    scan_id: i64,
    plan: &CalibrationPlan,
    r: &CalibrationReadings,
    simulated: Option<KnownDetector>,
) -> Result<Calibration, String> {
    let (sr, from, spread, n) = match &plan.standard {
        Some(s) => {
            let e = gonio_drivers::gonio::calibration::solid_angle_from_standard(
                &r.standard,
                s.reflectance,
            )
            .ok_or_else(|| {
                format!(
                    "no reading of the standard {:?} could be taken (every direction unreachable \
                     or out of range)",
                    s.name
                )
            })?;
            (
                e.detector_solid_angle_sr,
                format!(
                    "diffuse standard {:?} (reflectance {}), median of {} readings at normal incidence",
                    s.name, s.reflectance, e.readings
                ),
                Some(e.spread),
                e.readings,
            )
        }
        None => {
            let s = stated(cfg, plan.band, simulated).ok_or_else(|| no_solid_angle(cfg))?;
            (s.detector_solid_angle_sr, s.solid_angle_from, None, 0)
        }
    };
    if r.beam_current_a <= r.dark_current_a {
        return Err(format!(
            "the beam current {:e} A is not above the dark current {:e} A: is the lamp on and the \
             sample slid out?",
            r.beam_current_a, r.dark_current_a
        ));
    }
    Ok(Calibration {
        source: CalibrationSource::CalibrationScan,
        calibration_scan_id: Some(scan_id),
        instrument_id: cfg.id.clone(),
        band: plan.band,
        beam_current_a: Some(r.beam_current_a),
        dark_current_a: r.dark_current_a,
        dark_noise_a: r.dark_noise_a,
        beam_noise_relative: r.beam_noise_relative,
        reference_relative_error: r.beam_relative_error,
        detector_solid_angle_sr: sr,
        solid_angle_from: from,
        standard: plan.standard.clone(),
        standard_readings: n,
        standard_spread: spread,
        measured_ms: Some(gonio_store::now_ms()),
    })
}

fn no_solid_angle(cfg: &InstrumentConfig) -> String {
    format!(
        "{} has no detector solid angle: mount a diffuse reflectance standard and give it in the \
         calibration plan ({{\"calibration\": {{\"standard\": {{\"name\": ..., \"reflectance\": ...}}}}}}), \
         or state settings.detector_solid_angle_sr in gonio.toml",
        cfg.id
    )
}

/// What to do when a BSDF scan has no calibration.
pub fn what_to_do(cfg: &InstrumentConfig, band: SpectralBand) -> String {
    format!(
        "{id} has no calibration in the {band} band: a goniophotometer on serial ports turns \
         currents into BSDF with the dark current and its detector's solid angle. Queue a \
         calibration scan first (POST /v1/scans with {{\"instrument\": \"{id}\", \"plan\": \
         {{\"calibration\": {{\"band\": \"{band}\", \"standard\": {{\"name\": ..., \"reflectance\": ...}}}}}}}}, \
         a diffuse standard mounted), or state settings.detector_solid_angle_sr in gonio.toml \
         (the aperture's area over the squared distance to the sample, in sr)",
        id = cfg.id
    )
}

/// A calibration scan that may calibrate a BSDF scan of `band` on `instrument`: why not, if not.
pub fn usable(scan: &ScanRecord, instrument: &str, band: SpectralBand) -> Result<(), String> {
    if scan.kind != "calibration" {
        return Err(format!(
            "scan {} is a {} scan, not a calibration",
            scan.id, scan.kind
        ));
    }
    if scan.instrument_id != instrument {
        return Err(format!(
            "calibration scan {} was measured on {}, not {instrument}",
            scan.id, scan.instrument_id
        ));
    }
    let cal_band = match serde_json::from_value::<PlanSpec>(scan.plan.clone()) {
        Ok(PlanSpec::Calibration(p)) => p.band,
        _ => return Err(format!("calibration scan {}'s plan is unreadable", scan.id)),
    };
    if cal_band != band {
        return Err(format!(
            "calibration scan {} calibrated the {cal_band} head, not {band}",
            scan.id
        ));
    }
    if matches!(
        scan.state,
        ScanState::Stopped | ScanState::Aborted | ScanState::Failed
    ) {
        return Err(format!(
            "calibration scan {} is {} and calibrates nothing",
            scan.id, scan.state
        ));
    }
    Ok(())
}

/// Why a BSDF scan's submission is refused for its calibration.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CalibrationRefusal {
    /// The calibration scan the request names does not exist.
    Missing(String),
    /// The calibration scan the request names cannot calibrate this plan.
    Unusable(String),
    /// Nothing calibrates the plan: no usable calibration scan, and no stated numbers.
    Uncalibrated(String),
}

/// At submission: a BSDF scan names a usable calibration scan, or one is (or will be) there, or
/// the instrument states its numbers.
pub async fn check_submission(
    store: &Store,
    cfg: &InstrumentConfig,
    plan: &BsdfPlan,
    named: Option<i64>,
) -> Result<Result<(), CalibrationRefusal>, gonio_store::StoreError> {
    if let Some(id) = named {
        return Ok(match store.get_scan(id).await? {
            None => Err(CalibrationRefusal::Missing(format!(
                "scan {id} does not exist"
            ))),
            Some(s) => usable(&s, &cfg.id, plan.band).map_err(CalibrationRefusal::Unusable),
        });
    }
    if cfg.is_simulated() || stated(cfg, plan.band, None).is_some() {
        return Ok(Ok(()));
    }
    let any = store
        .calibration_scans(&cfg.id)
        .await?
        .iter()
        .any(|s| usable(s, &cfg.id, plan.band).is_ok());
    Ok(if any {
        Ok(())
    } else {
        Err(CalibrationRefusal::Uncalibrated(what_to_do(cfg, plan.band)))
    })
}

/// When a BSDF scan starts: the calibration it is normalised with. Named or newest completed
/// calibration scan first, then what the instrument states.
pub async fn resolve(
    store: &Store,
    cfg: &InstrumentConfig,
    scan: &ScanRecord,
    band: SpectralBand,
    simulated: Option<KnownDetector>,
) -> Result<Calibration, String> {
    if let Some(c) = scan.calibration.as_ref().and_then(Calibration::from_json) {
        return Ok(c);
    }
    let from_scan = |s: &ScanRecord| -> Result<Calibration, String> {
        usable(s, &cfg.id, band)?;
        if s.state != ScanState::Completed {
            return Err(format!(
                "calibration scan {} is {}: it must complete first",
                s.id, s.state
            ));
        }
        s.calibration
            .as_ref()
            .and_then(Calibration::from_json)
            .ok_or_else(|| format!("calibration scan {} holds no calibration", s.id))
    };
    let store_err = |e: gonio_store::StoreError| e.to_string();
    if let Some(id) = scan.calibration_scan_id {
        let s = store
            .get_scan(id)
            .await
            .map_err(store_err)?
            .ok_or_else(|| format!("calibration scan {id} does not exist"))?;
        return from_scan(&s);
    }
    for s in store.calibration_scans(&cfg.id).await.map_err(store_err)? {
        if s.state == ScanState::Completed
            && let Ok(c) = from_scan(&s)
        {
            return Ok(c);
        }
    }
    stated(cfg, band, simulated).ok_or_else(|| what_to_do(cfg, band))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instruments::{InstrumentKind, InstrumentSettings};

    fn serial(sr: Option<f64>) -> InstrumentConfig {
        InstrumentConfig {
            id: "gonio-lab".into(),
            kind: InstrumentKind::Goniophotometer,
            port: "/dev/serial/by-id/zaber".into(),
            settings: InstrumentSettings {
                detector_solid_angle_sr: sr,
                ..InstrumentSettings::default()
            },
        }
    }

    #[test]
    fn real_hardware_states_nothing_unless_gonio_toml_does_and_is_told_what_to_do() {
        // No silent default for real hardware, with or without the simulators built in.
        assert!(stated(&serial(None), SpectralBand::Visible, None).is_none());
        assert!(stated(&serial(Some(-1.0)), SpectralBand::Visible, None).is_none());
        let toml = stated(&serial(Some(2.4e-4)), SpectralBand::Visible, None).unwrap();
        assert_eq!(
            (
                toml.source,
                toml.detector_solid_angle_sr,
                toml.dark_current_a
            ),
            (CalibrationSource::GonioToml, 2.4e-4, 0.0)
        );
        let known = KnownDetector {
            solid_angle_sr: 2.3e-4,
            dark_current_a: 1e-12,
            dark_noise_a: 2e-14,
            noise_relative: 1e-3,
            beam_current_a: 1e-5,
        };
        let sim = stated(&serial(None), SpectralBand::Solar, Some(known)).unwrap();
        assert_eq!(sim.source, CalibrationSource::SimulatedLab);
        assert_eq!(
            (
                sim.dark_current_a,
                sim.dark_noise_a,
                sim.beam_current_a,
                sim.beam_noise_relative
            ),
            (1e-12, Some(2e-14), Some(1e-5), Some(1e-3))
        );
        let e = what_to_do(&serial(None), SpectralBand::Solar);
        assert!(
            e.contains("gonio-lab")
                && e.contains("Solar")
                && e.contains("calibration scan")
                && e.contains("detector_solid_angle_sr"),
            "{e}"
        );
    }

    #[test]
    fn a_calibration_scans_readings_give_its_solid_angle_and_its_name() {
        use gonio_drivers::gonio::calibration::StandardReading;
        let plan = CalibrationPlan {
            standard: Some(ReflectanceStandard {
                name: "SRS-99".into(),
                reflectance: 0.99,
            }),
            dark_readings: 8,
            beam_readings: 16,
            band: SpectralBand::Visible,
        };
        let omega = 2.4e-4;
        let r = CalibrationReadings {
            beam_current_a: 1e-5,
            beam_relative_error: Some(2.6e-4),
            dark_current_a: 1e-10,
            dark_noise_a: Some(2e-14),
            beam_noise_relative: Some(1.1e-3),
            standard: vec![StandardReading {
                theta_out_deg: 30.0,
                phi_out_deg: 45.0,
                current_a: 0.0,
                relative_per_cos: 0.99 / std::f64::consts::PI * omega,
            }],
        };
        let c = from_readings(&serial(None), 12, &plan, &r, None).unwrap();
        assert!((c.detector_solid_angle_sr / omega - 1.0).abs() < 1e-12);
        assert_eq!(c.calibration_scan_id, Some(12));
        assert!(c.name().contains("calibration scan 12"), "{}", c.name());
        assert_eq!(Calibration::from_json(&c.to_json()), Some(c.clone()));
        assert_eq!(c.dark_noise_a, Some(2e-14));
        assert_eq!(c.beam_noise_relative, Some(1.1e-3));
        assert_eq!(c.reference_relative_error, Some(2.6e-4));
        // A record written before the dark noise and the beam's noise were kept still reads,
        // without them.
        let mut older = c.to_json();
        older.as_object_mut().unwrap().remove("dark_noise_a");
        older.as_object_mut().unwrap().remove("beam_noise_relative");
        older
            .as_object_mut()
            .unwrap()
            .remove("reference_relative_error");
        let older = Calibration::from_json(&older).unwrap();
        assert_eq!(
            (
                older.dark_noise_a,
                older.beam_noise_relative,
                older.reference_relative_error
            ),
            (None, None, None)
        );
        // No standard and nothing stated: it says what is missing.
        let bare = CalibrationPlan {
            standard: None,
            ..plan
        };
        let e = from_readings(&serial(None), 12, &bare, &r, None).unwrap_err();
        assert!(
            e.contains("standard") && e.contains("detector_solid_angle_sr"),
            "{e}"
        );
    }
}
