//! Scan points as checksummed binary chunks: little-endian records behind a small header, with the
//! SHA-256 of the whole blob kept next to it. A chunk is verified every time it is read, so a
//! damaged row is reported, never decoded into wrong numbers.
//!
//! Layout: `GPC1`, codec byte, record count (u32 LE), then the records.
//! - codec 1, BSDF points (44 bytes): incident index u32, theta_in, phi_in, theta_out, phi_out,
//!   BSDF (f64 each, degrees and 1/sr).
//! - codec 2, meter readings (16 bytes): time since the run's start in ms, value (f64 each; the
//!   unit is the instrument's: cd/m2 for a luminance meter, lx for an illuminance meter).

use gonio_core::component::Component;
use gonio_core::geom::Side;
use gonio_core::measure::ScanPoint;
use sha2::{Digest, Sha256};

const MAGIC: &[u8; 4] = b"GPC1";
const HEADER_LEN: usize = 9;

/// One measured BSDF point, with the incident direction it was measured under.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct BsdfPoint {
    pub incident_index: u32,
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    pub theta_out_deg: f64,
    pub phi_out_deg: f64,
    pub bsdf_per_sr: f64,
}

/// One meter reading of a logging run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct MeterReading {
    pub t_ms: f64,
    pub value: f64,
}

/// The BSDF points of one incident direction and one component, as the fit and the pab-opto
/// export take them.
#[derive(Debug, Clone, PartialEq)]
pub struct IncidentGroup {
    pub incident_index: u32,
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    pub component: Component,
    pub points: Vec<ScanPoint>,
}

/// Stored points grouped per (incident direction, component), in measured order within a
/// group, groups sorted by incidence then component. Points at grazing exit (theta_out exactly
/// 90, on neither side) belong to no component and are left out.
pub fn incident_groups(points: &[BsdfPoint]) -> Vec<IncidentGroup> {
    let mut out: Vec<IncidentGroup> = vec![];
    for p in points {
        let (Some(si), Some(so)) = (
            Side::of_theta_deg(p.theta_in_deg),
            Side::of_theta_deg(p.theta_out_deg),
        ) else {
            continue;
        };
        let component = Component::from_sides(si, so);
        let point = ScanPoint {
            theta_out_deg: p.theta_out_deg,
            phi_out_deg: p.phi_out_deg,
            bsdf_per_sr: p.bsdf_per_sr,
            xz_per_sr: None,
        };
        match out
            .iter_mut()
            .find(|g| g.incident_index == p.incident_index && g.component == component)
        {
            Some(g) => g.points.push(point),
            None => out.push(IncidentGroup {
                incident_index: p.incident_index,
                theta_in_deg: p.theta_in_deg,
                phi_in_deg: p.phi_in_deg,
                component,
                points: vec![point],
            }),
        }
    }
    out.sort_by_key(|g| (g.incident_index, g.component));
    out
}

/// What a chunk holds.
#[derive(Debug, Clone, PartialEq)]
pub enum ChunkPoints {
    Bsdf(Vec<BsdfPoint>),
    Meter(Vec<MeterReading>),
}

impl ChunkPoints {
    pub fn len(&self) -> usize {
        match self {
            ChunkPoints::Bsdf(p) => p.len(),
            ChunkPoints::Meter(p) => p.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn codec(&self) -> &'static str {
        match self {
            ChunkPoints::Bsdf(_) => "bsdf-f64le-v1",
            ChunkPoints::Meter(_) => "meter-f64le-v1",
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ChunkError {
    #[error("chunk checksum mismatch: stored {stored}, computed {computed}")]
    Checksum { stored: String, computed: String },
    #[error("chunk header: {0}")]
    Header(&'static str),
    #[error("chunk holds {found} bytes of records, expected {expected} for {count} records")]
    Length {
        count: usize,
        expected: usize,
        found: usize,
    },
}

/// Hex SHA-256.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    let mut s = String::with_capacity(64);
    for b in digest {
        use std::fmt::Write as _;
        let _ = write!(s, "{b:02x}");
    }
    s
}

/// Encodes points; returns the blob and its SHA-256.
pub fn encode(points: &ChunkPoints) -> (Vec<u8>, String) {
    let (codec, record_len) = match points {
        ChunkPoints::Bsdf(_) => (1u8, 44),
        ChunkPoints::Meter(_) => (2u8, 16),
    };
    let mut out = Vec::with_capacity(HEADER_LEN + points.len() * record_len);
    out.extend_from_slice(MAGIC);
    out.push(codec);
    out.extend_from_slice(&(points.len() as u32).to_le_bytes());
    match points {
        ChunkPoints::Bsdf(ps) => {
            for p in ps {
                out.extend_from_slice(&p.incident_index.to_le_bytes());
                for v in [
                    p.theta_in_deg,
                    p.phi_in_deg,
                    p.theta_out_deg,
                    p.phi_out_deg,
                    p.bsdf_per_sr,
                ] {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        ChunkPoints::Meter(ps) => {
            for p in ps {
                out.extend_from_slice(&p.t_ms.to_le_bytes());
                out.extend_from_slice(&p.value.to_le_bytes());
            }
        }
    }
    let sha = sha256_hex(&out);
    (out, sha)
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    f64::from_le_bytes(a)
}

/// Verifies the checksum, then decodes.
pub fn decode(blob: &[u8], stored_sha256: &str) -> Result<ChunkPoints, ChunkError> {
    let computed = sha256_hex(blob);
    if computed != stored_sha256 {
        return Err(ChunkError::Checksum {
            stored: stored_sha256.to_string(),
            computed,
        });
    }
    if blob.len() < HEADER_LEN || &blob[..4] != MAGIC {
        return Err(ChunkError::Header("no GPC1 magic"));
    }
    let count = u32::from_le_bytes([blob[5], blob[6], blob[7], blob[8]]) as usize;
    let body = &blob[HEADER_LEN..];
    let record_len = match blob[4] {
        1 => 44,
        2 => 16,
        _ => return Err(ChunkError::Header("unknown codec")),
    };
    if body.len() != count * record_len {
        return Err(ChunkError::Length {
            count,
            expected: count * record_len,
            found: body.len(),
        });
    }
    Ok(match blob[4] {
        1 => ChunkPoints::Bsdf(
            body.chunks_exact(44)
                .map(|r| BsdfPoint {
                    incident_index: u32::from_le_bytes([r[0], r[1], r[2], r[3]]),
                    theta_in_deg: f64_at(r, 4),
                    phi_in_deg: f64_at(r, 12),
                    theta_out_deg: f64_at(r, 20),
                    phi_out_deg: f64_at(r, 28),
                    bsdf_per_sr: f64_at(r, 36),
                })
                .collect(),
        ),
        _ => ChunkPoints::Meter(
            body.chunks_exact(16)
                .map(|r| MeterReading {
                    t_ms: f64_at(r, 0),
                    value: f64_at(r, 8),
                })
                .collect(),
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bsdf_points_round_trip_bit_for_bit() {
        let pts = ChunkPoints::Bsdf(vec![
            BsdfPoint {
                incident_index: 3,
                theta_in_deg: 45.0,
                phi_in_deg: 90.0,
                theta_out_deg: 12.5,
                phi_out_deg: 270.0,
                bsdf_per_sr: -1.0e-7,
            };
            5
        ]);
        let (blob, sha) = encode(&pts);
        assert_eq!(blob.len(), HEADER_LEN + 5 * 44);
        assert_eq!(decode(&blob, &sha).unwrap(), pts);
    }

    #[test]
    fn a_flipped_byte_fails_the_checksum() {
        let pts = ChunkPoints::Meter(vec![MeterReading {
            t_ms: 100.0,
            value: 3.5,
        }]);
        let (mut blob, sha) = encode(&pts);
        blob[12] ^= 1;
        assert!(matches!(
            decode(&blob, &sha),
            Err(ChunkError::Checksum { .. })
        ));
    }

    #[test]
    fn sha256_of_abc_matches_fips_180() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
