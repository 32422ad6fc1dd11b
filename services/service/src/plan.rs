//! Scan plans as clients send them, their validation (every bad field named, by JSON pointer),
//! and the dry run: point count, time estimate and limit check, without touching an instrument.
//!
//! Three kinds of plan: a BSDF scan on a goniophotometer (incident directions, a first pass over
//! the exit sphere at `step_deg`, optional peak refinement); a calibration of a goniophotometer
//! (the unobstructed beam, the dark current, and the detector's solid angle from a diffuse
//! standard), which the BSDF scans after it reference; and a meter log (a photometer or
//! luminance meter read every `interval_ms` for `duration_s`).

use gonio_drivers::gonio::GonioOptions;
use gonio_drivers::gonio::kinematics::{Kinematics, from_angles_deg};
use gonio_drivers::gonio::scan::{self, Adaptive, Coverage, Refinement, ScanPlan};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The most points one plan may ask for: about a week of scanning at half a second a point.
pub const MAX_PLAN_POINTS: usize = 1_000_000;
/// The most incident directions in one plan.
pub const MAX_INCIDENT: usize = 500;
/// The finest first-pass step (finer is what refinement is for).
pub const MIN_STEP_DEG: f64 = 0.5;
/// The finest refinement step: a peak's patch stays countable (30 degrees' radius at this step
/// is 1.4 million points).
pub const MIN_REFINEMENT_STEP_DEG: f64 = 0.05;
/// The most readings one meter log may take.
pub const MAX_METER_READINGS: u64 = 1_000_000;
/// The beam reference's readings at the start of a goniophotometer's run (the drivers' default,
/// which the service's instruments take).
const REFERENCE_READINGS: usize = GonioOptions::REFERENCE_READINGS;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct IncidentAngles {
    /// 0..=180: 0-90 lights the front (interior) side, 90-180 the back.
    pub theta_deg: f64,
    /// 0..360 from +x; 90 points up.
    pub phi_deg: f64,
}

fn default_chunk_points() -> usize {
    64
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BsdfPlan {
    pub incident: Vec<IncidentAngles>,
    pub coverage: Coverage,
    /// First-pass step over the exit sphere.
    pub step_deg: f64,
    /// The scan engine's own refinement settings; pattern, step and radius are required.
    #[serde(default)]
    pub refinement: Option<Refinement>,
    /// Points per stored chunk: a checkpoint follows each chunk.
    #[serde(default = "default_chunk_points")]
    pub chunk_points: usize,
    /// The detector setting: `Visible` (a photopic head, CIE 1931 Y) or `Solar` (a
    /// radiometric head). A WINDOW file needs a scan in each.
    #[serde(default)]
    pub band: gonio_core::band::SpectralBand,
    /// The scan leaves part of the exit sphere unread on purpose (a region of interest, a
    /// check of one peak): its record reports the coverage, and the fit takes it instead of
    /// refusing it.
    #[serde(default)]
    pub partial: bool,
    /// After the first pass and the refinement, measure where the current model's estimated
    /// error is largest, batch after batch, until each incident direction's hemispherical
    /// totals are estimated within `target_error` or it has taken `max_points`.
    #[serde(default)]
    pub adaptive: Option<Adaptive>,
}

fn default_dark_readings() -> u32 {
    8
}

fn default_beam_readings() -> u32 {
    16
}

/// A diffuse reflectance standard mounted for a calibration (a white Spectralon target).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ReflectanceStandard {
    /// Its name and serial, kept with the calibration.
    #[schema(min_length = 1, max_length = 200)]
    pub name: String,
    /// Its certified hemispherical reflectance in the plan's band, (0, 1].
    #[schema(exclusive_minimum = 0.0, maximum = 1.0)]
    pub reflectance: f64,
}

/// A goniophotometer's calibration: the unobstructed beam's current (sample slid out), the dark
/// current (detector turned away from the beam), and, with a standard mounted, the detector's
/// solid angle from readings of it at normal incidence. Without a standard the solid angle is
/// the one gonio.toml states (`settings.detector_solid_angle_sr`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CalibrationPlan {
    #[serde(default)]
    pub standard: Option<ReflectanceStandard>,
    /// Dark readings averaged.
    #[serde(default = "default_dark_readings")]
    #[schema(minimum = 1, maximum = 1000)]
    pub dark_readings: u32,
    /// Readings of the unobstructed beam after the dark readings: their spread, the dark noise
    /// taken off, is the beam's relative noise, what the error estimates take as the
    /// instrument's.
    #[serde(default = "default_beam_readings")]
    #[schema(minimum = 2, maximum = 1000)]
    pub beam_readings: u32,
    /// The detector head calibrated; the BSDF scans of this band reference it.
    #[serde(default)]
    pub band: gonio_core::band::SpectralBand,
}

impl CalibrationPlan {
    /// Readings of the standard (every direction; some may be unreachable).
    pub fn standard_points(&self) -> usize {
        if self.standard.is_some() {
            gonio_drivers::gonio::calibration::STANDARD_EXITS_DEG.len()
        } else {
            0
        }
    }

    fn validate(&self, at: &str, errors: &mut Vec<FieldError>) {
        if self.band.is_colour_channel() {
            errors.push(FieldError::new(
                format!("{at}/band"),
                "a detector band: Visible (photopic) or Solar (radiometric)",
            ));
        }
        if !(1..=1000).contains(&self.dark_readings) {
            errors.push(FieldError::new(
                format!("{at}/dark_readings"),
                format!("{} is outside 1..=1000", self.dark_readings),
            ));
        }
        if !(2..=1000).contains(&self.beam_readings) {
            errors.push(FieldError::new(
                format!("{at}/beam_readings"),
                format!("{} is outside 2..=1000", self.beam_readings),
            ));
        }
        if let Some(s) = &self.standard {
            if !(s.reflectance.is_finite() && s.reflectance > 0.0 && s.reflectance <= 1.0) {
                errors.push(FieldError::new(
                    format!("{at}/standard/reflectance"),
                    format!("{} is outside (0, 1]", s.reflectance),
                ));
            }
            if !is_name(&s.name) {
                errors.push(FieldError::new(
                    format!("{at}/standard/name"),
                    "the standard's name and serial, 1 to 200 characters",
                ));
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MeterLogPlan {
    pub interval_ms: u64,
    pub duration_s: f64,
    /// Readings per stored chunk.
    #[serde(default = "default_chunk_points")]
    pub chunk_points: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PlanSpec {
    Bsdf(BsdfPlan),
    Calibration(CalibrationPlan),
    MeterLog(MeterLogPlan),
}

impl PlanSpec {
    /// The detector band a goniophotometer plan needs.
    pub fn band(&self) -> Option<gonio_core::band::SpectralBand> {
        match self {
            PlanSpec::Bsdf(p) => Some(p.band),
            PlanSpec::Calibration(p) => Some(p.band),
            PlanSpec::MeterLog(_) => None,
        }
    }

    pub fn kind(&self) -> &'static str {
        match self {
            PlanSpec::Bsdf(_) => "bsdf",
            PlanSpec::Calibration(_) => "calibration",
            PlanSpec::MeterLog(_) => "meter_log",
        }
    }

    /// Which instrument kinds can run it.
    pub fn runs_on(&self, instrument_kind: &str) -> bool {
        match self {
            PlanSpec::Bsdf(_) | PlanSpec::Calibration(_) => instrument_kind == "goniophotometer",
            PlanSpec::MeterLog(_) => {
                matches!(instrument_kind, "luminance_meter" | "illuminance_meter")
            }
        }
    }
}

/// POST /v1/scans.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ScanRequest {
    pub instrument: String,
    #[serde(default)]
    pub sample_id: Option<i64>,
    /// A stored plan; or give `plan` inline (exactly one of the two).
    #[serde(default)]
    pub plan_id: Option<i64>,
    #[serde(default)]
    pub plan: Option<PlanSpec>,
    /// A BSDF scan: the calibration scan (on the same instrument, in the same band) its readings
    /// are normalised with. Without it, the instrument's newest completed calibration in the
    /// plan's band when the scan starts, else gonio.toml's stated solid angle.
    #[serde(default)]
    pub calibration_scan_id: Option<i64>,
}

/// POST /v1/plans and /v1/plans/dry-run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    pub name: String,
    pub plan: PlanSpec,
    /// For the dry run: check limits and timing against this instrument.
    #[serde(default)]
    pub instrument: Option<String>,
}

/// A refused field: where (JSON pointer) and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FieldError {
    pub pointer: String,
    pub detail: String,
}

/// The longest name or label a request may give, in characters.
pub const MAX_NAME_CHARS: usize = 200;

/// A name: 1 to MAX_NAME_CHARS characters, none of them a control character (U+0000 to U+001F,
/// U+007F: PostgreSQL's text holds no NUL, and a name is one line), not only spaces. The
/// schema says the same (`NAME_PATTERN`), in ranges every regex dialect reads alike.
pub fn is_name(s: &str) -> bool {
    let control = |c: char| c <= '\u{1f}' || c == '\u{7f}';
    s.chars().count() <= MAX_NAME_CHARS && !s.chars().any(control) && s.chars().any(|c| c != ' ')
}

/// `is_name` as a JSON Schema pattern (with `maxLength` = MAX_NAME_CHARS).
pub const NAME_PATTERN: &str = "^[^\\x00-\\x1f\\x7f]*[^\\x00-\\x20\\x7f][^\\x00-\\x1f\\x7f]*$";

impl FieldError {
    pub fn new(pointer: impl Into<String>, detail: impl Into<String>) -> Self {
        FieldError {
            pointer: pointer.into(),
            detail: detail.into(),
        }
    }
}

/// What the dry run found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DryRun {
    pub kind: String,
    /// Points of the first pass (and probes) or meter readings: exact.
    pub point_count: usize,
    /// Refinement points at most (every incident direction with `max_peaks` peaks).
    pub refinement_points_max: usize,
    /// Points an adaptive plan may add at most (every incident direction to `max_points`).
    pub adaptive_points_max: usize,
    /// First-pass exit directions (probes included) the detector cannot reach (lamp shadow,
    /// axis limits) or would read at grazing: they are skipped and counted, not errors.
    pub unreachable_points: usize,
    /// The first pass's time.
    pub estimate_s: f64,
    /// With every refinement and adaptive point the plan allows: the time to book. A steered
    /// point is booked as two first-pass points (`gonio_core::fit::adaptive::STEERED_POINT_COST`:
    /// the detector's moves between them are longer).
    pub estimate_max_s: f64,
    /// Limit violations that refuse the plan (an incident direction the sample axes cannot set).
    pub violations: Vec<FieldError>,
}

fn check_angle(
    errors: &mut Vec<FieldError>,
    pointer: String,
    v: f64,
    lo: f64,
    hi: f64,
    hi_open: bool,
) {
    let ok = v.is_finite() && v >= lo && if hi_open { v < hi } else { v <= hi };
    if !ok {
        let range = if hi_open {
            format!("{lo}..{hi}")
        } else {
            format!("{lo}..={hi}")
        };
        errors.push(FieldError::new(
            pointer,
            format!("{v} is outside {range} degrees"),
        ));
    }
}

impl BsdfPlan {
    /// What the scan engine runs for incident direction `index` of the plan.
    pub fn scan_plan_of(&self, index: usize) -> ScanPlan {
        let a = &self.incident[index];
        ScanPlan {
            adaptive: self.adaptive.clone(),
            incident: vec![(a.theta_deg, a.phi_deg)],
            coverage: self.coverage,
            step_deg: self.step_deg,
            refinement: self.refinement.clone(),
        }
    }

    /// Exit samples per incident direction in the first pass, with the two probes.
    pub fn first_pass_len(&self) -> usize {
        scan::first_pass(self.coverage, self.step_deg).len() + 2
    }

    /// Per incident direction, the first-pass samples the scan reads on `kinematics` (not out
    /// of the detector's reach, not grazing); 0 where the sample axes cannot set it.
    pub fn readable_first_passes(&self, kinematics: &Kinematics) -> Vec<usize> {
        (0..self.incident.len())
            .map(|i| {
                let a = &self.incident[i];
                gonio_drivers::gonio::readable_first_pass(
                    kinematics,
                    &self.scan_plan_of(i),
                    a.theta_deg,
                    a.phi_deg,
                )
                .unwrap_or(0)
            })
            .collect()
    }

    fn validate(&self, at: &str, errors: &mut Vec<FieldError>) {
        if self.band.is_colour_channel() {
            errors.push(FieldError::new(
                format!("{at}/band"),
                "a detector band: Visible (photopic) or Solar (radiometric); colour comes with Visible",
            ));
        }
        if self.incident.is_empty() {
            errors.push(FieldError::new(
                format!("{at}/incident"),
                "at least one incident direction",
            ));
        }
        if self.incident.len() > MAX_INCIDENT {
            errors.push(FieldError::new(
                format!("{at}/incident"),
                format!(
                    "{} incident directions; at most {MAX_INCIDENT}",
                    self.incident.len()
                ),
            ));
        }
        for (i, a) in self.incident.iter().enumerate() {
            check_angle(
                errors,
                format!("{at}/incident/{i}/theta_deg"),
                a.theta_deg,
                0.0,
                180.0,
                false,
            );
            check_angle(
                errors,
                format!("{at}/incident/{i}/phi_deg"),
                a.phi_deg,
                0.0,
                360.0,
                true,
            );
        }
        let step_ok = self.step_deg.is_finite() && (MIN_STEP_DEG..=45.0).contains(&self.step_deg);
        if !step_ok {
            errors.push(FieldError::new(
                format!("{at}/step_deg"),
                format!("{} is outside {MIN_STEP_DEG}..=45 degrees", self.step_deg),
            ));
        }
        if let Some(r) = &self.refinement {
            if !(r.step_deg.is_finite() && (MIN_REFINEMENT_STEP_DEG..=10.0).contains(&r.step_deg)) {
                errors.push(FieldError::new(
                    format!("{at}/refinement/step_deg"),
                    format!(
                        "{} is outside {MIN_REFINEMENT_STEP_DEG}..=10 degrees",
                        r.step_deg
                    ),
                ));
            }
            if !(r.radius_deg.is_finite() && r.radius_deg > 0.0 && r.radius_deg <= 30.0) {
                errors.push(FieldError::new(
                    format!("{at}/refinement/radius_deg"),
                    format!("{} is outside (0, 30] degrees", r.radius_deg),
                ));
            }
            if !(r.min_fraction_of_max.is_finite() && (0.0..=1.0).contains(&r.min_fraction_of_max))
            {
                errors.push(FieldError::new(
                    format!("{at}/refinement/min_fraction_of_max"),
                    format!("{} is outside 0..=1", r.min_fraction_of_max),
                ));
            }
            if !(r.min_over_median.is_finite() && (1.0..=1e9).contains(&r.min_over_median)) {
                errors.push(FieldError::new(
                    format!("{at}/refinement/min_over_median"),
                    format!("{} is outside 1..=1e9", r.min_over_median),
                ));
            }
            if r.max_peaks > 10 {
                errors.push(FieldError::new(
                    format!("{at}/refinement/max_peaks"),
                    format!("{}; at most 10", r.max_peaks),
                ));
            }
        }
        if !(1..=4096).contains(&self.chunk_points) {
            errors.push(FieldError::new(
                format!("{at}/chunk_points"),
                format!("{} is outside 1..=4096", self.chunk_points),
            ));
        }
        if let Some(a) = &self.adaptive {
            if !(a.target_error.is_finite() && a.target_error > 0.0 && a.target_error <= 1.0) {
                errors.push(FieldError::new(
                    format!("{at}/adaptive/target_error"),
                    format!("{} is outside (0, 1]", a.target_error),
                ));
            }
            if !(1..=MAX_PLAN_POINTS).contains(&a.max_points) {
                errors.push(FieldError::new(
                    format!("{at}/adaptive/max_points"),
                    format!("{} is outside 1..={MAX_PLAN_POINTS}", a.max_points),
                ));
            }
            if !(1..=1000).contains(&a.batch) {
                errors.push(FieldError::new(
                    format!("{at}/adaptive/batch"),
                    format!("{} is outside 1..=1000", a.batch),
                ));
            }
        }
    }

    /// The most points an adaptive plan may add to its first passes and refinements.
    pub fn adaptive_points_max(&self) -> usize {
        match &self.adaptive {
            None => 0,
            Some(a) => {
                let fixed = self.first_pass_len()
                    + self.refinement_points_max() / self.incident.len().max(1);
                a.max_points.saturating_sub(fixed) * self.incident.len()
            }
        }
    }

    /// The service's limit across fields (checked once every field is valid).
    fn limits(&self, at: &str, errors: &mut Vec<FieldError>) {
        let total = self.first_pass_len() * self.incident.len()
            + self.refinement_points_max()
            + self.adaptive_points_max();
        if total > MAX_PLAN_POINTS {
            errors.push(FieldError::new(
                format!("{at}/step_deg"),
                format!("the plan asks for {total} points; at most {MAX_PLAN_POINTS}: use a coarser step or fewer incident directions"),
            ));
        }
    }

    pub fn refinement_points_max(&self) -> usize {
        match &self.refinement {
            None => 0,
            Some(r) => {
                let per_peak = scan::refinement(from_angles_deg(0.0, 0.0), r).0.len();
                per_peak * r.max_peaks * self.incident.len()
            }
        }
    }
}

impl MeterLogPlan {
    pub fn readings(&self) -> u64 {
        if self.interval_ms == 0 {
            return 0;
        }
        // Saturating: a duration of centuries is refused by the limit, not wrapped past it.
        (((self.duration_s * 1000.0) / self.interval_ms as f64).floor() as u64).saturating_add(1)
    }

    fn validate(&self, at: &str, errors: &mut Vec<FieldError>) {
        if !(10..=3_600_000).contains(&self.interval_ms) {
            errors.push(FieldError::new(
                format!("{at}/interval_ms"),
                format!("{} is outside 10..=3600000", self.interval_ms),
            ));
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            errors.push(FieldError::new(
                format!("{at}/duration_s"),
                format!("{} must be a positive number of seconds", self.duration_s),
            ));
        }
        if !(1..=4096).contains(&self.chunk_points) {
            errors.push(FieldError::new(
                format!("{at}/chunk_points"),
                format!("{} is outside 1..=4096", self.chunk_points),
            ));
        }
    }
}

impl MeterLogPlan {
    fn limits(&self, at: &str, errors: &mut Vec<FieldError>) {
        if self.readings() > MAX_METER_READINGS {
            errors.push(FieldError::new(
                format!("{at}/duration_s"),
                format!("{} readings; at most {MAX_METER_READINGS}", self.readings()),
            ));
        }
    }
}

impl PlanSpec {
    /// The service's limits across fields of a plan whose every field is valid (`validate`
    /// found nothing): what a schema cannot say.
    pub fn limits(&self, at: &str) -> Vec<FieldError> {
        let mut errors = Vec::new();
        match self {
            PlanSpec::Bsdf(p) => p.limits(&format!("{at}/bsdf"), &mut errors),
            PlanSpec::Calibration(_) => {}
            PlanSpec::MeterLog(p) => p.limits(&format!("{at}/meter_log"), &mut errors),
        }
        errors
    }

    /// Every refused field, by pointer below `at` (e.g. "/plan").
    pub fn validate(&self, at: &str) -> Vec<FieldError> {
        let mut errors = Vec::new();
        match self {
            PlanSpec::Bsdf(p) => p.validate(&format!("{at}/bsdf"), &mut errors),
            PlanSpec::Calibration(p) => p.validate(&format!("{at}/calibration"), &mut errors),
            PlanSpec::MeterLog(p) => p.validate(&format!("{at}/meter_log"), &mut errors),
        }
        errors
    }

    /// Points the store will hold when the plan completes (refinement counted at its maximum
    /// is not included: it depends on the peaks found).
    pub fn point_count(&self) -> usize {
        match self {
            PlanSpec::Bsdf(p) => p.first_pass_len() * p.incident.len(),
            PlanSpec::Calibration(p) => p.standard_points(),
            PlanSpec::MeterLog(p) => p.readings() as usize,
        }
    }

    /// The dry run of a valid plan. `seconds_per_point` is the instrument's (move, settle, read).
    pub fn dry_run(&self, at: &str, kinematics: &Kinematics, seconds_per_point: f64) -> DryRun {
        match self {
            PlanSpec::Bsdf(p) => {
                let mut violations = Vec::new();
                for (i, a) in p.incident.iter().enumerate() {
                    if let Err(e) = kinematics.sample_pose(a.theta_deg, a.phi_deg) {
                        violations.push(FieldError::new(
                            format!("{at}/bsdf/incident/{i}"),
                            e.to_string(),
                        ));
                    }
                }
                let points = self.point_count();
                let readable: usize = p.readable_first_passes(kinematics).iter().sum();
                let unreachable = points.saturating_sub(readable);
                let refinement = p.refinement_points_max();
                let adaptive = p.adaptive_points_max();
                // The beam reference's readings, then the first pass's readable exits.
                let first = (REFERENCE_READINGS + points - unreachable.min(points)) as f64
                    * seconds_per_point;
                DryRun {
                    kind: "bsdf".into(),
                    point_count: points,
                    refinement_points_max: refinement,
                    adaptive_points_max: adaptive,
                    unreachable_points: unreachable,
                    estimate_s: first,
                    estimate_max_s: first
                        + (refinement as f64
                            + adaptive as f64 * gonio_core::fit::adaptive::STEERED_POINT_COST)
                            * seconds_per_point,
                    violations,
                }
            }
            PlanSpec::Calibration(p) => {
                // The reference, the dark readings and the beam's again, then the standard's
                // points.
                let t = (REFERENCE_READINGS
                    + p.dark_readings as usize
                    + p.beam_readings as usize
                    + p.standard_points()) as f64
                    * seconds_per_point;
                DryRun {
                    kind: "calibration".into(),
                    point_count: p.standard_points(),
                    refinement_points_max: 0,
                    adaptive_points_max: 0,
                    unreachable_points: 0,
                    estimate_s: t,
                    estimate_max_s: t,
                    violations: vec![],
                }
            }
            PlanSpec::MeterLog(p) => DryRun {
                kind: "meter_log".into(),
                point_count: p.readings() as usize,
                refinement_points_max: 0,
                adaptive_points_max: 0,
                unreachable_points: 0,
                estimate_s: p.duration_s,
                estimate_max_s: p.duration_s,
                violations: vec![],
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(step: f64) -> PlanSpec {
        PlanSpec::Bsdf(BsdfPlan {
            incident: vec![IncidentAngles {
                theta_deg: 0.0,
                phi_deg: 0.0,
            }],
            coverage: Coverage::Sphere,
            step_deg: step,
            refinement: None,
            chunk_points: 64,
            band: Default::default(),
            partial: false,
            adaptive: None,
        })
    }

    #[test]
    fn out_of_range_angles_are_named_by_pointer() {
        let mut p = plan(10.0);
        if let PlanSpec::Bsdf(b) = &mut p {
            b.incident.push(IncidentAngles {
                theta_deg: 190.0,
                phi_deg: 360.0,
            });
        }
        let errors = p.validate("/plan");
        let pointers: Vec<&str> = errors.iter().map(|e| e.pointer.as_str()).collect();
        assert_eq!(
            pointers,
            [
                "/plan/bsdf/incident/1/theta_deg",
                "/plan/bsdf/incident/1/phi_deg"
            ]
        );
    }

    #[test]
    fn a_plan_too_large_is_refused_at_its_step() {
        let mut p = plan(0.5);
        if let PlanSpec::Bsdf(b) = &mut p {
            b.incident = vec![
                IncidentAngles {
                    theta_deg: 10.0,
                    phi_deg: 0.0
                };
                400
            ];
        }
        // Each field is valid: the size is a limit across fields, not the schema's.
        assert!(p.validate("/plan").is_empty());
        let errors = p.limits("/plan");
        assert_eq!(errors.len(), 1, "{errors:?}");
        assert_eq!(errors[0].pointer, "/plan/bsdf/step_deg");
    }

    #[test]
    fn dry_run_counts_the_first_pass_and_its_probes() {
        let p = plan(10.0);
        let d = p.dry_run("/plan", &Kinematics::default(), 0.5);
        assert_eq!(
            d.point_count,
            scan::first_pass(Coverage::Sphere, 10.0).len() + 2
        );
        assert!(d.violations.is_empty());
        // The beam reference's readings and the readable exits, each the instrument's time.
        let readable = d.point_count - d.unreachable_points;
        assert_eq!(d.estimate_s, (REFERENCE_READINGS + readable) as f64 * 0.5);
    }

    #[test]
    fn dry_run_books_steered_points_dearer_than_the_first_pass() {
        let mut p = plan(10.0);
        if let PlanSpec::Bsdf(b) = &mut p {
            b.adaptive = Some(Adaptive {
                target_error: 0.001,
                max_points: 2000,
                batch: 64,
            });
        }
        let d = p.dry_run("/plan", &Kinematics::default(), 0.5);
        assert!(d.adaptive_points_max > 0, "{d:?}");
        let expected = d.estimate_s
            + 0.5 * d.refinement_points_max as f64
            + 2.0 * 0.5 * d.adaptive_points_max as f64;
        assert!((d.estimate_max_s - expected).abs() < 1e-9, "{d:?}");
    }
}
