//! The spectral band a detector reads, and what each consumer calls it.
//!
//! A goniophotometer's detector is either photopic (filtered to the CIE 1931 Y observer: the
//! Visible band, with X and Z beside it for a colorimetric head) or radiometric (flat over the
//! solar spectrum: the Solar band). WINDOW needs both; Radiance reads Visible (and CIE-X/CIE-Z)
//! and skips Solar. Fabrics differ between the two: most light-coloured ones transmit more
//! of the solar spectrum than of the visible (the near infrared passes the yarn), so a Solar file
//! is never a Visible one relabelled.
//!
//! In pab-opto files the band is the header line `#band: Visible` or `#band: Solar`; a file
//! without it is Visible (every pab-opto file written before gonio's is photopic). gonio writes
//! the line only for Solar scans, so photopic files stay what Radiance's own tools write.

use serde::{Deserialize, Serialize};
use std::fmt;

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize,
)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum SpectralBand {
    /// A photopic detector (CIE 1931 Y); with a colorimetric head, X and Z as well.
    #[default]
    Visible,
    /// A radiometric detector, flat over the solar spectrum (300 to 2500 nm).
    Solar,
    /// The X and Z channels of a colorimetric photopic head (`#colorimetry: CIE-XYZ`, read in
    /// the same scan as Y): fitted over Y's geometry, written as Radiance writes colour.
    CieX,
    CieZ,
}

impl SpectralBand {
    pub const ALL: [SpectralBand; 4] = [
        SpectralBand::Visible,
        SpectralBand::Solar,
        SpectralBand::CieX,
        SpectralBand::CieZ,
    ];
    /// The bands a detector head reads as a scan (colour comes with Visible).
    pub const DETECTOR: [SpectralBand; 2] = [SpectralBand::Visible, SpectralBand::Solar];

    /// The `Wavelength` text of a WINDOW file, and the value of the pab-opto `#band:` line.
    pub fn name(self) -> &'static str {
        match self {
            SpectralBand::Visible => "Visible",
            SpectralBand::Solar => "Solar",
            SpectralBand::CieX => "CIE-X",
            SpectralBand::CieZ => "CIE-Z",
        }
    }

    /// A colour channel beside Visible (not a detector setting).
    pub fn is_colour_channel(self) -> bool {
        matches!(self, SpectralBand::CieX | SpectralBand::CieZ)
    }

    /// Case-insensitive; `photopic` and `radiometric` name the detectors.
    pub fn parse(s: &str) -> Option<SpectralBand> {
        match s.trim().to_ascii_lowercase().as_str() {
            "visible" | "photopic" | "cie-y" => Some(SpectralBand::Visible),
            "solar" | "radiometric" => Some(SpectralBand::Solar),
            "cie-x" => Some(SpectralBand::CieX),
            "cie-z" => Some(SpectralBand::CieZ),
            _ => None,
        }
    }

    /// The source and detector spectra a WINDOW file names for the band: WINDOW's defaults, as
    /// the LBNL schema documents them (D65 with the 1931 Y observer for Visible, the direct
    /// AM1.5 solar spectrum of ASTM E891 with no detector weighting for Solar).
    pub fn window_spectra(self) -> (&'static str, &'static str) {
        match self {
            SpectralBand::Visible => ("CIE Illuminant D65 1nm.ssp", "ASTM E308 1931 Y.dsp"),
            SpectralBand::Solar => ("ASTM E891 Table 1 Direct AM1_5.ssp", "None"),
            SpectralBand::CieX => ("CIE Illuminant D65 1nm.ssp", "ASTM E308 1931 X.dsp"),
            SpectralBand::CieZ => ("CIE Illuminant D65 1nm.ssp", "ASTM E308 1931 Z.dsp"),
        }
    }

    /// Does Radiance's BSDF library read this band? (`bsdf_m.c` skips everything but Visible and
    /// the CIE-X/CIE-Z colour blocks.)
    pub fn read_by_radiance(self) -> bool {
        self != SpectralBand::Solar
    }
}

impl fmt::Display for SpectralBand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_detectors_name_their_band() {
        for b in SpectralBand::ALL {
            assert_eq!(SpectralBand::parse(b.name()), Some(b));
            assert_eq!(b.is_colour_channel(), !SpectralBand::DETECTOR.contains(&b));
        }
        assert_eq!(
            SpectralBand::parse(" RADIOMETRIC"),
            Some(SpectralBand::Solar)
        );
        assert_eq!(SpectralBand::parse("photopic"), Some(SpectralBand::Visible));
        assert_eq!(SpectralBand::parse("NIR"), None);
        assert_eq!(SpectralBand::default(), SpectralBand::Visible);
    }
}
