//! The fitted model on disk (`.gmod`): a small versioned little-endian binary format.
//!
//! ```text
//! "GMOD" u16 version  str sample_name  u32 n_metadata (str key, str value)...  u32 n_interpolants
//!   per interpolant: u8 component  u8 band (version 2; Visible in version 1)  u8 symmetry  f64 noise floor  u8 asinh scale
//!                    f64 beam_sigma_rad (NaN: none)
//!                    u32 n_scans, per scan: f64 x3 incident, u8 has_peak [f64 fraction, f64 sigma,
//!                    f64 background, u32 points_used], f64 residual_total, f64 measured_total,
//!                    u32 points, u32 grid_n, f32 x grid_n^2 values
//!   (version 3) u32 n_faults, per fault: u8 kind (0 a total above 1, 1 T + R above 1, 2 a
//!                    reading below the noise floor), f64 theta_in, f64 phi_in, f64 x2
//!                    (readings' and model's total, T and R, or the lowest reading and the floor)
//!               u32 n_uncertainties, per measured scan: u8 component, u8 band, f64 x3 incident,
//!                    u32 n_patches, f32 x n_patches bias, f32 x n_patches sigma,
//!                    (version 4) f32 the total's sigma
//! ```
//! The incident mesh is rebuilt on reading, so a file holds only what was fitted.

use super::grid::DiskGrid;
use super::ingest::MeasurementFault;
use super::peak::Peak;
use super::scan::{Scale, ScanModel};
use super::symmetry::Symmetry;
use super::uncertainty::ScanUncertainty;
use super::{Interpolant, Model};
use crate::band::SpectralBand;
use crate::component::Component;
use crate::geom::Direction;
use std::io::{self, Read, Write};

const MAGIC: &[u8; 4] = b"GMOD";
pub const VERSION: u16 = 4;
/// Version 1 had no band byte: every interpolant was Visible.
const FIRST_VERSION: u16 = 1;

#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    #[error("not a gonio model file (no GMOD signature)")]
    NotAModel,
    #[error("model file version {0}; this gonio reads versions {FIRST_VERSION} to {VERSION}")]
    Version(u16),
    #[error("corrupt model file: {0}")]
    Corrupt(&'static str),
    #[error(transparent)]
    Io(#[from] io::Error),
}

const COMPONENT_CODES: [Component; 4] = Component::ALL;

fn component_code(c: Component) -> u8 {
    COMPONENT_CODES.iter().position(|x| *x == c).unwrap_or(0) as u8
}

fn band_code(band: SpectralBand) -> u8 {
    SpectralBand::ALL
        .iter()
        .position(|x| *x == band)
        .unwrap_or(0) as u8
}

pub fn write_model(model: &Model, w: &mut impl Write) -> io::Result<()> {
    let mut b: Vec<u8> = Vec::new();
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&VERSION.to_le_bytes());
    let name = model.sample_name.as_deref().unwrap_or("");
    b.extend_from_slice(&(name.len() as u32).to_le_bytes());
    b.extend_from_slice(name.as_bytes());
    b.extend_from_slice(&(model.metadata.len() as u32).to_le_bytes());
    for (k, v) in &model.metadata {
        for s in [k, v] {
            b.extend_from_slice(&(s.len() as u32).to_le_bytes());
            b.extend_from_slice(s.as_bytes());
        }
    }
    b.extend_from_slice(&(model.interpolants.len() as u32).to_le_bytes());
    for it in &model.interpolants {
        b.push(component_code(it.component));
        b.push(band_code(it.band));
        b.push(it.symmetry.code());
        b.extend_from_slice(&it.scale.floor.to_le_bytes());
        b.push(it.scale.asinh as u8);
        b.extend_from_slice(&it.beam_sigma_rad.unwrap_or(f64::NAN).to_le_bytes());
        b.extend_from_slice(&(it.scans.len() as u32).to_le_bytes());
        for s in &it.scans {
            for c in s.incident.xyz() {
                b.extend_from_slice(&c.to_le_bytes());
            }
            match s.peak {
                Some(p) => {
                    b.push(1);
                    for v in [p.fraction, p.sigma_rad, p.background_per_sr] {
                        b.extend_from_slice(&v.to_le_bytes());
                    }
                    b.extend_from_slice(&(p.points_used as u32).to_le_bytes());
                }
                None => b.push(0),
            }
            b.extend_from_slice(&s.residual_total.to_le_bytes());
            b.extend_from_slice(&s.measured_total.to_le_bytes());
            b.extend_from_slice(&(s.points as u32).to_le_bytes());
            b.extend_from_slice(&(s.residual.n as u32).to_le_bytes());
            for v in &s.residual.values {
                b.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    b.extend_from_slice(&(model.faults.len() as u32).to_le_bytes());
    for f in &model.faults {
        let (kind, values) = match *f {
            MeasurementFault::TotalAboveOne {
                theta_in_deg,
                phi_in_deg,
                readings_total,
                model_total,
            } => (0u8, [theta_in_deg, phi_in_deg, readings_total, model_total]),
            MeasurementFault::EnergyAboveOne {
                theta_in_deg,
                phi_in_deg,
                transmission,
                reflection,
            } => (1u8, [theta_in_deg, phi_in_deg, transmission, reflection]),
            MeasurementFault::BelowNoiseFloor {
                theta_in_deg,
                phi_in_deg,
                lowest_per_sr,
                floor_per_sr,
            } => (2u8, [theta_in_deg, phi_in_deg, lowest_per_sr, floor_per_sr]),
        };
        b.push(kind);
        for v in values {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    b.extend_from_slice(&(model.uncertainty.len() as u32).to_le_bytes());
    for u in &model.uncertainty {
        b.push(component_code(u.component));
        b.push(band_code(u.band));
        for c in u.incident.xyz() {
            b.extend_from_slice(&c.to_le_bytes());
        }
        b.extend_from_slice(&(u.bias_per_sr.len() as u32).to_le_bytes());
        for v in u
            .bias_per_sr
            .iter()
            .chain(&u.sigma_per_sr)
            .chain([&u.total_sigma])
        {
            b.extend_from_slice(&v.to_le_bytes());
        }
    }
    w.write_all(&b)
}

struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
}

impl Cursor<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], ModelFileError> {
        let s = self
            .b
            .get(self.pos..self.pos + n)
            .ok_or(ModelFileError::Corrupt("truncated"))?;
        self.pos += n;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, ModelFileError> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, ModelFileError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    fn f32(&mut self) -> Result<f32, ModelFileError> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().unwrap()))
    }
    fn f64(&mut self) -> Result<f64, ModelFileError> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
}

pub fn read_model(r: &mut impl Read) -> Result<Model, ModelFileError> {
    let mut bytes = Vec::new();
    r.read_to_end(&mut bytes)?;
    if bytes.len() < 6 || &bytes[..4] != MAGIC {
        return Err(ModelFileError::NotAModel);
    }
    let version = u16::from_le_bytes([bytes[4], bytes[5]]);
    if !(FIRST_VERSION..=VERSION).contains(&version) {
        return Err(ModelFileError::Version(version));
    }
    let mut c = Cursor { b: &bytes, pos: 6 };
    let len = c.u32()? as usize;
    let name = String::from_utf8(c.take(len)?.to_vec())
        .map_err(|_| ModelFileError::Corrupt("sample name is not UTF-8"))?;
    let n_meta = c.u32()?;
    let mut metadata = Vec::new();
    for _ in 0..n_meta {
        let mut pair = [String::new(), String::new()];
        for s in pair.iter_mut() {
            let len = c.u32()? as usize;
            *s = String::from_utf8(c.take(len)?.to_vec())
                .map_err(|_| ModelFileError::Corrupt("metadata is not UTF-8"))?;
        }
        let [k, v] = pair;
        metadata.push((k, v));
    }
    let n_it = c.u32()?;
    let mut interpolants = Vec::new();
    for _ in 0..n_it {
        let component = *COMPONENT_CODES
            .get(c.u8()? as usize)
            .ok_or(ModelFileError::Corrupt("component code"))?;
        let band = if version >= 2 {
            *SpectralBand::ALL
                .get(c.u8()? as usize)
                .ok_or(ModelFileError::Corrupt("band code"))?
        } else {
            SpectralBand::Visible
        };
        let symmetry =
            Symmetry::from_code(c.u8()?).ok_or(ModelFileError::Corrupt("symmetry code"))?;
        let floor = c.f64()?;
        let scale = Scale {
            floor,
            asinh: c.u8()? != 0,
        };
        let beam = c.f64()?;
        let n_scans = c.u32()?;
        let mut scans = Vec::new();
        for _ in 0..n_scans {
            let (x, y, z) = (c.f64()?, c.f64()?, c.f64()?);
            let incident = Direction::from_xyz(x, y, z)
                .ok_or(ModelFileError::Corrupt("incident direction"))?;
            let peak = match c.u8()? {
                0 => None,
                1 => Some(Peak {
                    fraction: c.f64()?,
                    sigma_rad: c.f64()?,
                    background_per_sr: c.f64()?,
                    points_used: c.u32()? as usize,
                }),
                _ => return Err(ModelFileError::Corrupt("peak flag")),
            };
            let residual_total = c.f64()?;
            let measured_total = c.f64()?;
            let points = c.u32()? as usize;
            let n = c.u32()? as usize;
            if n == 0 || n > 4096 {
                return Err(ModelFileError::Corrupt("grid size"));
            }
            let raw = c.take(n * n * 4)?;
            let values = raw
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
                .collect();
            scans.push(ScanModel {
                incident,
                peak,
                residual: DiskGrid { n, values },
                residual_total,
                measured_total,
                points,
            });
        }
        interpolants.push(Interpolant::new(
            component,
            band,
            symmetry,
            scale,
            (!beam.is_nan()).then_some(beam),
            scans,
        ));
    }
    // Versions 1 and 2 kept no faults: their fits did not look for any.
    let mut faults = Vec::new();
    if version >= 3 {
        for _ in 0..c.u32()? {
            let kind = c.u8()?;
            let [theta_in_deg, phi_in_deg, a, b] = [c.f64()?, c.f64()?, c.f64()?, c.f64()?];
            faults.push(match kind {
                0 => MeasurementFault::TotalAboveOne {
                    theta_in_deg,
                    phi_in_deg,
                    readings_total: a,
                    model_total: b,
                },
                1 => MeasurementFault::EnergyAboveOne {
                    theta_in_deg,
                    phi_in_deg,
                    transmission: a,
                    reflection: b,
                },
                2 => MeasurementFault::BelowNoiseFloor {
                    theta_in_deg,
                    phi_in_deg,
                    lowest_per_sr: a,
                    floor_per_sr: b,
                },
                _ => return Err(ModelFileError::Corrupt("fault kind")),
            });
        }
    }
    let mut uncertainty = Vec::new();
    if version >= 3 {
        for _ in 0..c.u32()? {
            let component = *COMPONENT_CODES
                .get(c.u8()? as usize)
                .ok_or(ModelFileError::Corrupt("component code"))?;
            let band = *SpectralBand::ALL
                .get(c.u8()? as usize)
                .ok_or(ModelFileError::Corrupt("band code"))?;
            let (x, y, z) = (c.f64()?, c.f64()?, c.f64()?);
            let incident = Direction::from_xyz(x, y, z)
                .ok_or(ModelFileError::Corrupt("incident direction"))?;
            let n = c.u32()? as usize;
            if n > 4096 {
                return Err(ModelFileError::Corrupt("patch count"));
            }
            let raw = c.take(2 * n * 4)?;
            let mut values: Vec<f32> = raw
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
                .collect();
            let sigma_per_sr = values.split_off(n);
            let total_sigma = if version >= 4 {
                c.f32()?
            } else if n == crate::klems::KlemsBasis::full().len() {
                ScanUncertainty::patches_in_quadrature(
                    &sigma_per_sr,
                    &crate::klems::KlemsBasis::full(),
                )
            } else {
                return Err(ModelFileError::Corrupt("patch count"));
            };
            uncertainty.push(ScanUncertainty {
                component,
                band,
                incident,
                bias_per_sr: values,
                sigma_per_sr,
                total_sigma,
            });
        }
    }
    if c.pos != bytes.len() {
        return Err(ModelFileError::Corrupt("bytes after the uncertainties"));
    }
    Ok(Model {
        sample_name: (!name.is_empty()).then_some(name),
        metadata,
        interpolants,
        faults,
        uncertainty,
    })
}
