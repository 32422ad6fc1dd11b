//! pab-opto ("Mountain") goniophotometer files: one file per incident direction, a `#` header,
//! then `theta phi value` lines (Radiance `src/cv/pabopto2bsdf.c`; see
//! `reference/radiance-pipeline.md` section 2).
//!
//! Header lines read: `#sample_name "text"`, `#format: theta phi DSF|BSDF|BRDF|BTDF`,
//! `#intheta`, `#inphi`, `#incident_angle theta phi`, `#upphi`, `#colorimetry: CIE-Y|CIE-XYZ`,
//! and gonio's `#band: Visible|Solar` (the detector: photopic or radiometric, see
//! [`crate::band`]; Visible when absent, as every photopic file before it).
//! Any other `#key value` line (`#sample_label`, `#datapoints_in_file`, `#front_integral`, ...)
//! is kept as metadata; `#datapoints_in_file` is also checked against the data, which catches
//! truncated files. Every azimuth is turned by 90 - upphi, as Radiance does, so that "up" is at
//! phi = 90 in gonio's frame. Which component a file holds follows from the sides of the
//! incident and exit directions. DSF (= BSDF x |cos theta_out|) exists only here.

use crate::band::SpectralBand;
use crate::component::Component;
use crate::geom::{Side, wrap_phi_deg};
use crate::measure::{Colorimetry, IncidentScan, Repairs, ScanPoint};
use std::collections::HashMap;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
#[error("{}:{line}: {kind}", path.display())]
pub struct PaboptoError {
    pub path: PathBuf,
    /// 1-based; 0 for a problem of the whole file.
    pub line: usize,
    pub kind: PaboptoErrorKind,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PaboptoErrorKind {
    #[error("{field}: expected a number, found {found:?}")]
    NotANumber { field: &'static str, found: String },
    #[error("{field} = {value} is not finite")]
    NotFinite { field: &'static str, value: f64 },
    #[error("{field} = {value} deg is outside 0..=180")]
    ThetaOutOfRange { field: &'static str, value: f64 },
    #[error("incident theta = 90 deg lies in the sample plane, on neither side")]
    GrazingIncidence,
    #[error(
        "`#format: theta phi {unit}` is raw detector current, not a BSDF: turn it into BSDF with \
         `gonio calibrate` and the calibration's numbers (the unobstructed beam's current, the dark \
         current, the detector's solid angle), or calibrate the readings yourself and relabel the \
         file `#format: theta phi DSF` (or BSDF)"
    )]
    DetectorCurrent { unit: String },
    #[error("current unit {0:?}: expected [A], [mA], [uA], [nA] or [pA]")]
    UnknownCurrentUnit(String),
    #[error("unknown format {0:?}: expected `#format: theta phi DSF`, BSDF, BRDF or BTDF")]
    UnknownFormat(String),
    #[error("unknown colorimetry {0:?}: expected CIE-Y or CIE-XYZ")]
    UnknownColorimetry(String),
    #[error(
        "unknown band {0:?}: expected `#band: Visible` (photopic) or `#band: Solar` (radiometric)"
    )]
    UnknownBand(String),
    #[error(
        "`#colorimetry: CIE-XYZ` with `#band: Solar`: a radiometric detector reads no colour; \
         measure colour with a photopic head (`#band: Visible`)"
    )]
    ColourOutsideVisible,
    #[error("no `#format:` line before the data")]
    MissingFormat,
    #[error("no incident angle: give `#intheta` and `#inphi`, or `#incident_angle theta phi`")]
    MissingIncidentAngle,
    #[error("header line after the data began")]
    HeaderAfterData,
    #[error("{expected} fields expected, found {found}")]
    FieldCount { expected: usize, found: usize },
    #[error("the file ends in the middle of a data line ({found} of {expected} fields)")]
    TruncatedLine { expected: usize, found: usize },
    #[error("#datapoints_in_file says {declared}, the file holds {found}: truncated?")]
    PointCountMismatch { declared: usize, found: usize },
    #[error("no data points")]
    Empty,
    #[error(
        "exit theta = {theta_deg} deg is on the {side:?} side, earlier points were on the other: one file holds one component"
    )]
    MixedSides { theta_deg: f64, side: Side },
    #[error(
        "every exit direction lies at theta = 90 deg: the side (reflection or transmission) is unknown"
    )]
    NoExitSide,
}

/// How the values of a file are stated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueFormat {
    /// BSDF x |cos theta_out|.
    Dsf,
    /// BSDF in 1/sr (files also say BRDF or BTDF).
    Bsdf,
}

/// The numbers that turn a goniophotometer's detector currents into BSDF: the unobstructed
/// beam's current on the detector's axis, the dark current (read with the lamp shuttered), and
/// the detector's solid angle seen from the sample. A reading I at an exit direction is
/// BSDF = (I - I_dark) / ((I_beam - I_dark) x Omega x |cos theta_out|): the unobstructed beam
/// reads what a sample sending everything into the detector's solid angle would.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Names the calibration in every file made with it (and so in the model and certificate).
    pub name: String,
    pub beam_current_a: f64,
    pub dark_current_a: f64,
    pub detector_solid_angle_sr: f64,
    /// The dark readings' standard deviation, if the calibration measured it: the noise a
    /// reading of nothing carries, which the readings' negative side is judged against.
    pub dark_noise_a: Option<f64>,
    /// The beam readings' relative noise, if the calibration measured it: the part of every
    /// reading's noise that scales with its value (`noise_relative`, what the fit's error
    /// estimate takes as the instrument's, `fit::uncertainty::NoiseModel::stated`).
    pub noise_relative: Option<f64>,
    /// The relative standard error of the beam current the readings were divided by, if it
    /// was measured (the mean of several readings): one scale error of every reading
    /// (`reference_relative_error`, which the fit's error estimate adds to each total and patch).
    pub reference_relative_error: Option<f64>,
}

impl Calibration {
    /// Why these numbers cannot calibrate anything, if they cannot.
    pub fn check(&self) -> Result<(), String> {
        if !(self.detector_solid_angle_sr.is_finite() && self.detector_solid_angle_sr > 0.0) {
            return Err(format!(
                "the detector's solid angle {} sr is not positive",
                self.detector_solid_angle_sr
            ));
        }
        if !(self.dark_current_a.is_finite() && self.beam_current_a.is_finite())
            || self.beam_current_a <= self.dark_current_a
        {
            return Err(format!(
                "the beam current {} A is not above the dark current {} A",
                self.beam_current_a, self.dark_current_a
            ));
        }
        Ok(())
    }

    /// A current as DSF (BSDF x |cos theta_out|).
    pub fn dsf(&self, current_a: f64) -> f64 {
        (current_a - self.dark_current_a)
            / ((self.beam_current_a - self.dark_current_a) * self.detector_solid_angle_sr)
    }

    /// The header lines a calibrated file carries (kept as metadata through the fit). The dark
    /// noise goes as a current and as BSDF at a normal exit (`dark_noise_per_sr`, what
    /// `fit::ingest::StatedFloor` reads), the beam's relative noise as it is.
    pub fn metadata(&self) -> Vec<(String, String)> {
        let mut out = vec![
            ("calibration".into(), self.name.clone()),
            (
                "beam_current_a".into(),
                format!("{:e}", self.beam_current_a),
            ),
            (
                "dark_current_a".into(),
                format!("{:e}", self.dark_current_a),
            ),
            (
                "detector_solid_angle_sr".into(),
                format!("{:e}", self.detector_solid_angle_sr),
            ),
        ];
        if let Some(noise) = self.dark_noise_a.filter(|n| n.is_finite() && *n > 0.0) {
            out.push(("dark_noise_a".into(), format!("{noise:e}")));
            out.push((
                "dark_noise_per_sr".into(),
                format!("{:e}", self.dsf(self.dark_current_a + noise)),
            ));
        }
        if let Some(relative) = self.noise_relative.filter(|n| n.is_finite() && *n >= 0.0) {
            out.push(("noise_relative".into(), format!("{relative:e}")));
        }
        if let Some(e) = self
            .reference_relative_error
            .filter(|e| e.is_finite() && *e >= 0.0)
        {
            out.push(("reference_relative_error".into(), format!("{e:e}")));
        }
        out
    }
}

/// Amperes per unit of a `[uA]`-style current unit.
fn current_unit(unit: &str) -> Option<f64> {
    Some(match unit.trim_start_matches('[').trim_end_matches(']') {
        "A" => 1.0,
        "mA" => 1e-3,
        "uA" | "µA" => 1e-6,
        "nA" => 1e-9,
        "pA" => 1e-12,
        _ => return None,
    })
}

/// A file read, as a scan in gonio's frame, with the sample name it declared.
#[derive(Debug, Clone, PartialEq)]
pub struct PaboptoFile {
    pub sample_name: Option<String>,
    pub scan: IncidentScan,
}

struct Header<'c> {
    sample_name: Option<String>,
    format: Option<ValueFormat>,
    /// Calibrating: raw currents are read, in amperes per file unit.
    calibration: Option<&'c Calibration>,
    amperes_per_unit: Option<f64>,
    colorimetry: Colorimetry,
    band: SpectralBand,
    theta_in: Option<f64>,
    phi_in: Option<f64>,
    up_phi: f64,
    declared_points: Option<usize>,
    metadata: Vec<(String, String)>,
    /// Repairs an earlier reader made, carried in `#duplicates_merged` / `#grazing_dsf_dropped`.
    earlier_repairs: Repairs,
}

fn number(field: &'static str, token: &str) -> Result<f64, PaboptoErrorKind> {
    let v: f64 = token.parse().map_err(|_| PaboptoErrorKind::NotANumber {
        field,
        found: token.chars().take(40).collect(),
    })?;
    if !v.is_finite() {
        return Err(PaboptoErrorKind::NotFinite { field, value: v });
    }
    Ok(v)
}

fn theta(field: &'static str, token: &str) -> Result<f64, PaboptoErrorKind> {
    let v = number(field, token)?;
    if !(0.0..=180.0).contains(&v) {
        return Err(PaboptoErrorKind::ThetaOutOfRange { field, value: v });
    }
    Ok(v)
}

impl Header<'_> {
    fn line(&mut self, body: &str) -> Result<(), PaboptoErrorKind> {
        let body = body.trim();
        let (key, rest) = body
            .split_once(|c: char| c.is_whitespace())
            .unwrap_or((body, ""));
        let rest = rest.trim();
        match key {
            "format:" => {
                let words: Vec<&str> = rest.split_whitespace().collect();
                let unit = words.get(2).copied().unwrap_or("");
                self.format = Some(match unit.to_ascii_uppercase().as_str() {
                    "DSF" => ValueFormat::Dsf,
                    "BSDF" | "BRDF" | "BTDF" => ValueFormat::Bsdf,
                    _ if unit.starts_with('[') && self.calibration.is_some() => {
                        self.amperes_per_unit =
                            Some(current_unit(unit).ok_or_else(|| {
                                PaboptoErrorKind::UnknownCurrentUnit(unit.into())
                            })?);
                        // Currents calibrate to DSF.
                        ValueFormat::Dsf
                    }
                    _ if unit.starts_with('[') => {
                        return Err(PaboptoErrorKind::DetectorCurrent {
                            unit: unit.to_string(),
                        });
                    }
                    _ => return Err(PaboptoErrorKind::UnknownFormat(rest.to_string())),
                });
            }
            "colorimetry:" => {
                self.colorimetry = match rest {
                    "CIE-Y" => Colorimetry::CieY,
                    "CIE-XYZ" => Colorimetry::CieXyz,
                    other => return Err(PaboptoErrorKind::UnknownColorimetry(other.to_string())),
                }
            }
            "band:" => {
                // Colour comes as `#colorimetry: CIE-XYZ` with the Visible band, not as a band.
                self.band = SpectralBand::parse(rest)
                    .filter(|b| !b.is_colour_channel())
                    .ok_or_else(|| PaboptoErrorKind::UnknownBand(rest.to_string()))?
            }
            "intheta" => self.theta_in = Some(theta("intheta", rest)?),
            "inphi" => self.phi_in = Some(number("inphi", rest)?),
            "upphi" => self.up_phi = number("upphi", rest)?,
            "incident_angle" => {
                let mut it = rest.split_whitespace();
                self.theta_in = Some(theta("incident_angle theta", it.next().unwrap_or(""))?);
                self.phi_in = Some(number("incident_angle phi", it.next().unwrap_or(""))?);
            }
            "sample_name" => self.sample_name = Some(rest.trim_matches('"').to_string()),
            _ => {
                let key = key.trim_end_matches(':').to_string();
                if key == "datapoints_in_file" {
                    // Derived from the data, so checked and not kept.
                    self.declared_points = Some(number("datapoints_in_file", rest)? as usize);
                } else if key == "duplicates_merged" {
                    self.earlier_repairs.duplicates_merged +=
                        number("duplicates_merged", rest)? as usize;
                } else if key == "grazing_dsf_dropped" {
                    self.earlier_repairs.grazing_dsf_dropped +=
                        number("grazing_dsf_dropped", rest)? as usize;
                } else {
                    self.metadata.push((key, rest.to_string()));
                }
            }
        }
        Ok(())
    }
}

/// Reads one file. `path` only names the file in errors.
pub fn read_pabopto(text: &str, path: &Path) -> Result<PaboptoFile, PaboptoError> {
    read(text, path, None)
}

/// Reads a file of raw detector currents (`#format: theta phi [uA]`) as BSDF, with a
/// calibration's numbers; the calibration is named in the scan's metadata. A file that is
/// already BSDF or DSF reads as [`read_pabopto`] reads it (and is not touched).
pub fn read_pabopto_calibrated(
    text: &str,
    path: &Path,
    calibration: &Calibration,
) -> Result<PaboptoFile, PaboptoError> {
    read(text, path, Some(calibration))
}

fn read(
    text: &str,
    path: &Path,
    calibration: Option<&Calibration>,
) -> Result<PaboptoFile, PaboptoError> {
    let fail = |line: usize, kind: PaboptoErrorKind| PaboptoError {
        path: path.to_path_buf(),
        line,
        kind,
    };
    let mut h = Header {
        sample_name: None,
        format: None,
        calibration,
        amperes_per_unit: None,
        colorimetry: Colorimetry::CieY,
        band: SpectralBand::Visible,
        theta_in: None,
        phi_in: None,
        up_phi: 0.0,
        declared_points: None,
        metadata: Vec::new(),
        earlier_repairs: Repairs::default(),
    };
    // (line, [theta, phi, Y, X, Z]); X and Z stay NaN for CIE-Y files.
    let mut raw: Vec<(usize, [f64; 5])> = Vec::new();
    let ends_with_newline = text.ends_with('\n');
    let n_lines = text.lines().count();
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        let trimmed = line.trim();
        if trimmed.is_empty() {
            continue;
        }
        if let Some(body) = trimmed.strip_prefix('#') {
            if !raw.is_empty() {
                return Err(fail(lineno, PaboptoErrorKind::HeaderAfterData));
            }
            h.line(body).map_err(|k| fail(lineno, k))?;
            continue;
        }
        if h.format.is_none() {
            return Err(fail(lineno, PaboptoErrorKind::MissingFormat));
        }
        let expected = if h.colorimetry == Colorimetry::CieXyz {
            5
        } else {
            3
        };
        let fields: Vec<&str> = trimmed.split_whitespace().collect();
        if fields.len() != expected {
            let last = lineno == n_lines && !ends_with_newline;
            let kind = if last && fields.len() < expected {
                PaboptoErrorKind::TruncatedLine {
                    expected,
                    found: fields.len(),
                }
            } else {
                PaboptoErrorKind::FieldCount {
                    expected,
                    found: fields.len(),
                }
            };
            return Err(fail(lineno, kind));
        }
        let t = theta("theta_out", fields[0]).map_err(|k| fail(lineno, k))?;
        let p = number("phi_out", fields[1]).map_err(|k| fail(lineno, k))?;
        let v = if expected == 3 {
            [
                t,
                p,
                number("value", fields[2]).map_err(|k| fail(lineno, k))?,
                f64::NAN,
                f64::NAN,
            ]
        } else {
            // X Y Z: Y is the photometric value that drives everything.
            let x = number("value X", fields[2]).map_err(|k| fail(lineno, k))?;
            let y = number("value Y", fields[3]).map_err(|k| fail(lineno, k))?;
            let z = number("value Z", fields[4]).map_err(|k| fail(lineno, k))?;
            [t, p, y, x, z]
        };
        raw.push((lineno, v));
    }
    let format = h
        .format
        .ok_or_else(|| fail(0, PaboptoErrorKind::MissingFormat))?;
    let (theta_in, phi_in) = match (h.theta_in, h.phi_in) {
        (Some(t), Some(p)) => (t, p),
        (Some(t), None) if t < 1e-9 => (t, 0.0),
        _ => return Err(fail(0, PaboptoErrorKind::MissingIncidentAngle)),
    };
    if h.band != SpectralBand::Visible && h.colorimetry == Colorimetry::CieXyz {
        return Err(fail(0, PaboptoErrorKind::ColourOutsideVisible));
    }
    let incident_side =
        Side::of_theta_deg(theta_in).ok_or_else(|| fail(0, PaboptoErrorKind::GrazingIncidence))?;
    if raw.is_empty() {
        return Err(fail(0, PaboptoErrorKind::Empty));
    }
    if let Some(declared) = h.declared_points
        && declared != raw.len()
    {
        return Err(fail(
            0,
            PaboptoErrorKind::PointCountMismatch {
                declared,
                found: raw.len(),
            },
        ));
    }
    // The exit side: the first point off the sample plane decides; every later one must agree.
    let mut exit_side = None;
    for (lineno, v) in &raw {
        if let Some(s) = Side::of_theta_deg(v[0]) {
            match exit_side {
                None => exit_side = Some(s),
                Some(e) if e != s => {
                    return Err(fail(
                        *lineno,
                        PaboptoErrorKind::MixedSides {
                            theta_deg: v[0],
                            side: s,
                        },
                    ));
                }
                _ => {}
            }
        }
    }
    let exit_side = exit_side.ok_or_else(|| fail(0, PaboptoErrorKind::NoExitSide))?;
    let turn = 90.0 - h.up_phi;
    let mut repairs = h.earlier_repairs;
    let mut points: Vec<ScanPoint> = Vec::with_capacity(raw.len());
    let mut seen: HashMap<(u64, u64), (usize, usize)> = HashMap::new(); // key -> (index, count)
    for (_, v) in &raw {
        let xz = (h.colorimetry == Colorimetry::CieXyz).then_some([v[3], v[4]]);
        let (t, mut p) = (v[0], wrap_phi_deg(v[1] + turn));
        let cos = t.to_radians().cos().abs();
        let to_bsdf = |x: f64| {
            // A current is calibrated to DSF first.
            let x = match (h.calibration, h.amperes_per_unit) {
                (Some(c), Some(a)) => c.dsf(x * a),
                _ => x,
            };
            if format == ValueFormat::Dsf {
                x / cos
            } else {
                x
            }
        };
        if format == ValueFormat::Dsf && t == 90.0 {
            repairs.grazing_dsf_dropped += 1;
            continue;
        }
        if t == 0.0 || t == 180.0 {
            p = 0.0; // azimuth means nothing on the normal
        }
        let point = ScanPoint {
            theta_out_deg: t,
            phi_out_deg: p,
            bsdf_per_sr: to_bsdf(v[2]),
            xz_per_sr: xz.map(|[x, z]| [to_bsdf(x), to_bsdf(z)]),
        };
        let key = (t.to_bits(), p.to_bits());
        match seen.get_mut(&key) {
            Some((idx, count)) => {
                // Running mean of the duplicates.
                let q = &mut points[*idx];
                *count += 1;
                let n = *count as f64;
                q.bsdf_per_sr += (point.bsdf_per_sr - q.bsdf_per_sr) / n;
                if let (Some(a), Some(b)) = (q.xz_per_sr.as_mut(), point.xz_per_sr) {
                    a[0] += (b[0] - a[0]) / n;
                    a[1] += (b[1] - a[1]) / n;
                }
                repairs.duplicates_merged += 1;
            }
            None => {
                seen.insert(key, (points.len(), 1));
                points.push(point);
            }
        }
    }
    if points.is_empty() {
        return Err(fail(0, PaboptoErrorKind::Empty));
    }
    let phi_in = if theta_in == 0.0 || theta_in == 180.0 {
        0.0
    } else {
        wrap_phi_deg(phi_in + turn)
    };
    let mut metadata = h.metadata;
    if let (Some(c), Some(_)) = (h.calibration, h.amperes_per_unit) {
        metadata.extend(c.metadata());
    }
    Ok(PaboptoFile {
        sample_name: h.sample_name,
        scan: IncidentScan {
            component: Component::from_sides(incident_side, exit_side),
            theta_in_deg: theta_in,
            phi_in_deg: phi_in,
            band: h.band,
            colorimetry: h.colorimetry,
            points,
            metadata,
            repairs,
            partial: false,
        },
    })
}

/// Writes a scan as a pab-opto file, in gonio's frame (`#upphi 90`, so no azimuth turns).
pub fn write_pabopto(
    sample_name: Option<&str>,
    scan: &IncidentScan,
    format: ValueFormat,
    w: &mut impl Write,
) -> io::Result<()> {
    let mut s = String::with_capacity(scan.points.len() * 32 + 256);
    use std::fmt::Write as _;
    if let Some(n) = sample_name {
        let _ = writeln!(s, "#sample_name \"{}\"", n.replace('"', "'"));
    }
    let unit = match format {
        ValueFormat::Dsf => "DSF",
        ValueFormat::Bsdf => "BSDF",
    };
    let _ = writeln!(s, "#format: theta phi {unit}");
    let _ = writeln!(s, "#intheta {}", scan.theta_in_deg);
    let _ = writeln!(s, "#inphi {}", scan.phi_in_deg);
    let _ = writeln!(s, "#upphi 90");
    let _ = writeln!(
        s,
        "#colorimetry: {}",
        match scan.colorimetry {
            Colorimetry::CieY => "CIE-Y",
            Colorimetry::CieXyz => "CIE-XYZ",
        }
    );
    if scan.band != SpectralBand::Visible {
        let _ = writeln!(s, "#band: {}", scan.band.name());
    }
    for (k, v) in &scan.metadata {
        let _ = writeln!(s, "#{k} {v}");
    }
    // What a reader repaired stays on record through a round trip.
    if scan.repairs.duplicates_merged > 0 {
        let _ = writeln!(s, "#duplicates_merged {}", scan.repairs.duplicates_merged);
    }
    if scan.repairs.grazing_dsf_dropped > 0 {
        let _ = writeln!(
            s,
            "#grazing_dsf_dropped {}",
            scan.repairs.grazing_dsf_dropped
        );
    }
    let _ = writeln!(s, "#datapoints_in_file {}", scan.points.len());
    for p in &scan.points {
        let factor = match format {
            ValueFormat::Dsf => p.theta_out_deg.to_radians().cos().abs(),
            ValueFormat::Bsdf => 1.0,
        };
        match (scan.colorimetry, p.xz_per_sr) {
            (Colorimetry::CieXyz, Some([x, z])) => {
                let _ = writeln!(
                    s,
                    "{} {} {:e} {:e} {:e}",
                    p.theta_out_deg,
                    p.phi_out_deg,
                    x * factor,
                    p.bsdf_per_sr * factor,
                    z * factor
                );
            }
            _ => {
                let _ = writeln!(
                    s,
                    "{} {} {:e}",
                    p.theta_out_deg,
                    p.phi_out_deg,
                    p.bsdf_per_sr * factor
                );
            }
        }
    }
    w.write_all(s.as_bytes())
}

#[cfg(test)]
mod tests;
