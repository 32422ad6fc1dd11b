//! Measured scans: for each incident direction, the BSDF read at a set of exit directions.
//! This is the boundary between instruments (or their files) and the fit. Angles are kept as
//! measured, in the gonio frame (Radiance convention, "up" at phi = 90), values are BSDF in 1/sr.

use crate::band::SpectralBand;
use crate::component::Component;
use crate::geom::{AngleError, Direction};
use serde::{Deserialize, Serialize};

/// One reading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScanPoint {
    pub theta_out_deg: f64,
    pub phi_out_deg: f64,
    /// CIE Y (photometric) BSDF. May be slightly negative: noise around a zero reading.
    pub bsdf_per_sr: f64,
    /// CIE X and Z BSDF, for colorimetric scans.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub xz_per_sr: Option<[f64; 2]>,
}

impl ScanPoint {
    pub fn exit(&self) -> Result<Direction, AngleError> {
        Direction::from_angles_deg(self.theta_out_deg, self.phi_out_deg)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Colorimetry {
    #[serde(rename = "CIE-Y")]
    CieY,
    #[serde(rename = "CIE-XYZ")]
    CieXyz,
}

/// What a reader changed in the data, counted so it shows in reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Repairs {
    /// Readings at the same exit direction, averaged into one.
    pub duplicates_merged: usize,
    /// DSF readings exactly at a grazing exit (theta_out = 90), where no BSDF follows.
    pub grazing_dsf_dropped: usize,
}

/// One incident direction's scan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IncidentScan {
    pub component: Component,
    pub theta_in_deg: f64,
    pub phi_in_deg: f64,
    /// The detector's band (Visible when a file does not say).
    #[serde(default)]
    pub band: SpectralBand,
    pub colorimetry: Colorimetry,
    pub points: Vec<ScanPoint>,
    /// Header lines the file carried beyond those gonio interprets (key, value), in order.
    #[serde(default)]
    pub metadata: Vec<(String, String)>,
    #[serde(default)]
    pub repairs: Repairs,
    /// The scan leaves part of its exit hemisphere unread on purpose (its plan says so): the
    /// fit takes it whatever its coverage, and reports the coverage.
    #[serde(default)]
    pub partial: bool,
}

impl IncidentScan {
    pub fn incident(&self) -> Result<Direction, AngleError> {
        Direction::from_angles_deg(self.theta_in_deg, self.phi_in_deg)
    }

    /// The usable readings as (exit direction, BSDF): finite values at valid angles. What the
    /// fit and the certification gate integrate.
    pub fn exit_readings(&self) -> Vec<(Direction, f64)> {
        self.points
            .iter()
            .filter(|p| p.bsdf_per_sr.is_finite())
            .filter_map(|p| p.exit().ok().map(|d| (d, p.bsdf_per_sr)))
            .collect()
    }

    /// The readings of colour channel `ch` (0: CIE-X, 1: CIE-Z) at the same points, in the same
    /// order, as [`Self::exit_readings`]; `None` when a point has no X and Z.
    pub fn channel_readings(&self, ch: usize) -> Option<Vec<(Direction, f64)>> {
        self.points
            .iter()
            .filter(|p| p.bsdf_per_sr.is_finite())
            .filter_map(|p| p.exit().ok().map(|d| (d, p.xz_per_sr.map(|xz| xz[ch]))))
            .map(|(d, v)| v.map(|v| (d, v)))
            .collect()
    }

    /// Readings below zero (kept: they are the noise around zero, and clamping them would bias
    /// the totals upwards).
    pub fn negative_count(&self) -> usize {
        self.points.iter().filter(|p| p.bsdf_per_sr < 0.0).count()
    }
}

/// Everything measured on one sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasurementSet {
    pub sample_name: Option<String>,
    pub scans: Vec<IncidentScan>,
}

impl MeasurementSet {
    pub fn point_count(&self) -> usize {
        self.scans.iter().map(|s| s.points.len()).sum()
    }

    /// The bands present, in order.
    pub fn bands(&self) -> Vec<SpectralBand> {
        let mut b: Vec<SpectralBand> = self.scans.iter().map(|s| s.band).collect();
        b.sort();
        b.dedup();
        b
    }

    /// The components present, in order.
    pub fn components(&self) -> Vec<Component> {
        let mut c: Vec<Component> = self.scans.iter().map(|s| s.component).collect();
        c.sort();
        c.dedup();
        c
    }
}
