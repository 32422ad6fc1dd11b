//! A reflector: a glossy lobe about the mirror direction on a Lambertian base. Opaque.

use super::{AnalyticBsdf, kappa_for_fwhm, vmf};
use gonio_core::band::SpectralBand;
use gonio_core::component::Component;
use gonio_core::geom::Direction;
use std::f64::consts::PI;

#[derive(Debug, Clone, PartialEq)]
pub struct GlossyReflector {
    pub diffuse_reflectance: f64,
    pub gloss_reflectance: f64,
    pub gloss_fwhm_deg: f64,
    pub beam_fwhm_deg: f64,
}

impl Default for GlossyReflector {
    fn default() -> Self {
        GlossyReflector {
            diffuse_reflectance: 0.45,
            gloss_reflectance: 0.3,
            gloss_fwhm_deg: 15.0,
            beam_fwhm_deg: 2.0,
        }
    }
}

impl GlossyReflector {
    /// A white diffuse reflectance standard (a Spectralon target): Lambertian, no gloss.
    pub fn diffuse_standard(reflectance: f64) -> Self {
        GlossyReflector {
            diffuse_reflectance: reflectance,
            gloss_reflectance: 0.0,
            ..GlossyReflector::default()
        }
    }
}

impl AnalyticBsdf for GlossyReflector {
    /// Grey: every band reads the same.
    fn in_band(&self, _: SpectralBand) -> std::sync::Arc<dyn AnalyticBsdf> {
        std::sync::Arc::new(self.clone())
    }
    fn name(&self) -> String {
        "virtual glossy reflector".into()
    }
    fn components(&self) -> Vec<Component> {
        vec![Component::InteriorReflection, Component::ExteriorReflection]
    }
    fn beam_fwhm_deg(&self) -> f64 {
        self.beam_fwhm_deg
    }
    fn smooth_per_sr(&self, c: Component, incident: &Direction, exit: &Direction) -> f64 {
        if c.is_transmission() {
            return 0.0;
        }
        let m = incident.mirror();
        self.diffuse_reflectance / PI
            + self.gloss_reflectance * vmf(m.dot(exit), kappa_for_fwhm(self.gloss_fwhm_deg))
                / m.abs_cos_theta().max(1e-3)
    }
    fn specular_fraction(&self, _: Component, _: &Direction) -> f64 {
        0.0
    }
}
