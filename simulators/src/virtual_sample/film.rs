//! A near-specular clear film: nearly everything goes straight through or is mirrored, in a
//! peak of the beam's 0.5 degree width, over a scattered background a million times weaker
//! than the peak (the stiff case: 1:10^6 in one scan, 1:10^7 with the noise floor).

use super::{AnalyticBsdf, kappa_for_fwhm, vmf};
use gonio_core::band::SpectralBand;
use gonio_core::component::Component;
use gonio_core::geom::Direction;
use std::f64::consts::PI;

#[derive(Debug, Clone, PartialEq)]
pub struct ClearFilm {
    /// Reflectance at normal incidence (Schlick's approximation of Fresnel above it).
    pub r0: f64,
    /// Fraction absorbed, independent of angle.
    pub absorptance: f64,
    pub beam_fwhm_deg: f64,
    /// Background BSDF relative to the peak's BSDF at normal incidence.
    pub background_ratio: f64,
}

impl Default for ClearFilm {
    fn default() -> Self {
        ClearFilm {
            r0: 0.08,
            absorptance: 0.04,
            beam_fwhm_deg: 0.5,
            background_ratio: 1e-6,
        }
    }
}

impl ClearFilm {
    fn reflectance(&self, cos: f64) -> f64 {
        self.r0 + (1.0 - self.r0) * (1.0 - cos).powi(5)
    }
    fn background_per_sr(&self) -> f64 {
        vmf(1.0, kappa_for_fwhm(self.beam_fwhm_deg)) * self.background_ratio
    }
}

impl AnalyticBsdf for ClearFilm {
    /// Grey: every band reads the same.
    fn in_band(&self, _: SpectralBand) -> std::sync::Arc<dyn AnalyticBsdf> {
        std::sync::Arc::new(self.clone())
    }
    fn name(&self) -> String {
        "virtual clear film".into()
    }
    fn components(&self) -> Vec<Component> {
        Component::ALL.to_vec()
    }
    fn beam_fwhm_deg(&self) -> f64 {
        self.beam_fwhm_deg
    }
    fn smooth_per_sr(&self, _: Component, _: &Direction, _: &Direction) -> f64 {
        self.background_per_sr()
    }
    fn specular_fraction(&self, c: Component, incident: &Direction) -> f64 {
        let cos = incident.abs_cos_theta();
        let r = self.reflectance(cos);
        let background = self.background_per_sr() * PI;
        if c.is_transmission() {
            (1.0 - r - self.absorptance - 2.0 * background).max(0.0)
        } else {
            r
        }
    }
}
