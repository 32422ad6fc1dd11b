//! A frosted, near-Lambertian diffuser: Lambertian transmission with a broad forward bias.

use super::{AnalyticBsdf, kappa_for_fwhm, vmf};
use gonio_core::band::SpectralBand;
use gonio_core::component::Component;
use gonio_core::geom::Direction;
use std::f64::consts::PI;

#[derive(Debug, Clone, PartialEq)]
pub struct FrostedDiffuser {
    pub diffuse_transmittance: f64,
    pub forward_transmittance: f64,
    pub forward_fwhm_deg: f64,
    pub diffuse_reflectance: f64,
    pub beam_fwhm_deg: f64,
}

impl Default for FrostedDiffuser {
    fn default() -> Self {
        FrostedDiffuser {
            diffuse_transmittance: 0.35,
            forward_transmittance: 0.2,
            forward_fwhm_deg: 70.0,
            diffuse_reflectance: 0.3,
            beam_fwhm_deg: 2.0,
        }
    }
}

impl AnalyticBsdf for FrostedDiffuser {
    /// Grey: every band reads the same.
    fn in_band(&self, _: SpectralBand) -> std::sync::Arc<dyn AnalyticBsdf> {
        std::sync::Arc::new(self.clone())
    }
    fn name(&self) -> String {
        "virtual frosted diffuser".into()
    }
    fn components(&self) -> Vec<Component> {
        Component::ALL.to_vec()
    }
    fn beam_fwhm_deg(&self) -> f64 {
        self.beam_fwhm_deg
    }
    fn smooth_per_sr(&self, c: Component, incident: &Direction, exit: &Direction) -> f64 {
        if !c.is_transmission() {
            return self.diffuse_reflectance / PI;
        }
        let t = incident.through();
        // The broad lobe is normalised on the sphere; its cut at the horizon loses a little.
        self.diffuse_transmittance / PI
            + self.forward_transmittance
                * incident.abs_cos_theta()
                * vmf(t.dot(exit), kappa_for_fwhm(self.forward_fwhm_deg))
                / t.abs_cos_theta().max(0.05)
    }
    fn specular_fraction(&self, _: Component, _: &Direction) -> f64 {
        0.0
    }
}
