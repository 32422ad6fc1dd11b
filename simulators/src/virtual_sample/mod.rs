//! Virtual samples with a known BSDF, the truth the fit and the generated tables are scored
//! against: a roller-shade fabric (with the four-armed star of woven screens), a glossy
//! reflector, a near-specular clear film and a frosted diffuser.
//!
//! Each is a smooth BSDF plus, where the sample has one, a delta: the flux that passes the
//! openings unscattered (or is mirrored), in the exact specular direction. Measured through an
//! instrument, the delta becomes a peak of the beam's width; the smooth parts are far wider
//! than any beam (10 degrees and up) and are read unconvolved. [`plan`] samples them the way a
//! goniophotometer scans; [`truth`] integrates them exactly enough to score against. The
//! simulated lab ([`crate::lab`]) reads them through its axes with [`AnalyticBsdf::reading_per_sr`].
//!
//! A detector reads a sample in one band ([`SpectralBand`]): [`AnalyticBsdf::in_band`] is the
//! sample as that detector sees it. The fabric is spectral (its yarn passes more of the solar
//! spectrum than of the visible, its openings pass both alike); the film, reflector and
//! diffuser are grey.

mod diffuser;
mod fabric;
mod film;
pub mod plan;
mod reflector;
pub mod truth;

pub use diffuser::FrostedDiffuser;
pub use fabric::{D65_X_OVER_Y, D65_Z_OVER_Y, RollerShadeFabric, StarSymmetry};
pub use film::ClearFilm;
pub use reflector::GlossyReflector;

use gonio_core::band::SpectralBand;
use gonio_core::component::Component;
use gonio_core::geom::Direction;
use std::f64::consts::TAU;
use std::sync::Arc;

/// A BSDF known exactly.
pub trait AnalyticBsdf: Send + Sync {
    fn name(&self) -> String;
    /// The components the sample scatters into.
    fn components(&self) -> Vec<Component>;
    /// Full width at half maximum of the instrument beam that measures it, degrees.
    fn beam_fwhm_deg(&self) -> f64;
    /// The smooth part of the BSDF, 1/sr (no delta), on the component's sides.
    fn smooth_per_sr(&self, c: Component, incident: &Direction, exit: &Direction) -> f64;
    /// The delta part: the flux fraction sent exactly into the specular direction (through
    /// for transmission, mirror for reflection). For transmission this is the direct-direct
    /// transmittance.
    fn specular_fraction(&self, c: Component, incident: &Direction) -> f64;
    /// The sample as a detector of `band` reads it.
    fn in_band(&self, band: SpectralBand) -> Arc<dyn AnalyticBsdf>;

    /// What a goniophotometer whose beam has a full width at half maximum of `beam_fwhm_deg`
    /// reads (as BSDF): the smooth part, plus the delta spread by the beam (a normalised von
    /// Mises-Fisher density over the sphere).
    fn measured_with_beam_per_sr(
        &self,
        c: Component,
        incident: &Direction,
        exit: &Direction,
        beam_fwhm_deg: f64,
    ) -> f64 {
        let spec = self.specular_fraction(c, incident);
        let peak = if spec > 0.0 {
            let s = specular(c, incident);
            spec * vmf(s.dot(exit), kappa_for_fwhm(beam_fwhm_deg)) / exit.abs_cos_theta().max(1e-6)
        } else {
            0.0
        };
        self.smooth_per_sr(c, incident, exit) + peak
    }

    /// What a goniophotometer reads through the beam the sample states ([`Self::beam_fwhm_deg`]).
    fn measured_per_sr(&self, c: Component, incident: &Direction, exit: &Direction) -> f64 {
        self.measured_with_beam_per_sr(c, incident, exit, self.beam_fwhm_deg())
    }

    /// What a goniophotometer reads for any pair of directions, as the simulated lab sees it: the
    /// component follows from the sides of the two; 0 in the plane of the sample and for a
    /// component the sample does not scatter into.
    fn reading_per_sr(&self, incident: &Direction, exit: &Direction, beam_fwhm_deg: f64) -> f64 {
        match component_between(incident, exit) {
            Some(c) if self.components().contains(&c) => {
                self.measured_with_beam_per_sr(c, incident, exit, beam_fwhm_deg)
            }
            _ => 0.0,
        }
    }
}

/// The component light from `incident` leaving towards `exit` belongs to; `None` when either
/// lies in the plane of the sample.
pub fn component_between(incident: &Direction, exit: &Direction) -> Option<Component> {
    Some(Component::from_sides(incident.side()?, exit.side()?))
}

pub fn specular(c: Component, incident: &Direction) -> Direction {
    if c.is_transmission() {
        incident.through()
    } else {
        incident.mirror()
    }
}

/// von Mises-Fisher concentration of a spot of full width at half maximum `fwhm_deg`.
pub fn kappa_for_fwhm(fwhm_deg: f64) -> f64 {
    std::f64::consts::LN_2 / (1.0 - (0.5 * fwhm_deg.to_radians()).cos())
}

/// vMF density on the sphere at cosine `c` from its axis; integrates to 1 over the sphere.
pub fn vmf(c: f64, kappa: f64) -> f64 {
    kappa / (TAU * (1.0 - (-2.0 * kappa).exp())) * (kappa * (c - 1.0)).exp()
}

/// The solid angle of a detector whose instrument function is a beam of this width: 1 / peak
/// density. With it the unobstructed beam reads the same current as a sample that transmits
/// everything straight through.
pub fn beam_solid_angle_sr(fwhm_deg: f64) -> f64 {
    1.0 / vmf(1.0, kappa_for_fwhm(fwhm_deg))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vmf_is_normalised_and_its_fwhm_is_right() {
        let k = kappa_for_fwhm(1.0);
        let half = 0.5f64.to_radians().cos();
        assert!((vmf(half, k) / vmf(1.0, k) - 0.5).abs() < 1e-12);
        // Midpoint rule over the angle from the axis, out to where the density is negligible.
        let n = 20_000;
        let a_max = 14.0 / k.sqrt();
        let da = a_max / n as f64;
        let total: f64 = (0..n)
            .map(|i| {
                let a = (i as f64 + 0.5) * da;
                vmf(a.cos(), k) * TAU * a.sin() * da
            })
            .sum();
        assert!((total - 1.0).abs() < 1e-6, "{total}");
    }

    #[test]
    fn the_detector_solid_angle_matches_the_beam() {
        let omega = beam_solid_angle_sr(1.0);
        // A Gaussian beam of FWHM w has an effective solid angle 2 pi sigma^2 with sigma = w / 2.3548.
        let sigma = 1f64.to_radians() / 2.354_82;
        assert!(
            (omega / (TAU * sigma * sigma) - 1.0).abs() < 1e-3,
            "{omega}"
        );
    }
}
