//! A roller-shade fabric (the paper's case, its MS6216 screen): light through the openness of
//! the weave (falling with incidence), a forward lobe about the through direction, Lambertian
//! transmission and reflection, and a four-armed star: light spread along the warp and weft,
//! which the paper's measurements show as arms along the sample's x and y axes. A coated or
//! satin fabric adds a glossy lobe about the mirror direction ([`RollerShadeFabric::glossy`]);
//! a fine weave draws its star in narrow arms ([`RollerShadeFabric::narrow_star`]).
//!
//! The parameters are the Visible band's. Read by a radiometric (Solar) detector, the light
//! that passes through the yarn (the diffuse, lobe and star transmission) is stronger by
//! `solar_transmission_factor` and the reflection weaker by `solar_reflection_factor`; the
//! openings pass both bands alike, so the direct-direct part does not change. With the
//! defaults the solar transmittance at normal incidence is about 23 % above the visible, as
//! for the measured 2011-SA1 screen.

use super::{AnalyticBsdf, kappa_for_fwhm, vmf};
use gonio_core::band::SpectralBand;
use gonio_core::component::Component;
use gonio_core::geom::Direction;
use std::f64::consts::PI;
use std::sync::Arc;

/// The symmetry of the star term.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StarSymmetry {
    /// Arms along the sample's x and y: mirror symmetric in x and y, not under rotation.
    Quadrilateral,
    /// The +y arm stronger than the -y arm: symmetric in x -> -x only.
    Bilateral,
    /// Arms along and across the plane of incidence: the sample is isotropic.
    Isotropic,
    /// Arms turned 20 degrees from the sample's axes: no mirror symmetry at all.
    Anisotropic,
    /// No star.
    None,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RollerShadeFabric {
    pub openness: f64,
    /// Direct-direct transmittance falls as |cos theta_in|^n.
    pub openness_exponent: f64,
    pub beam_fwhm_deg: f64,
    pub lobe_transmittance: f64,
    pub lobe_fwhm_deg: f64,
    pub diffuse_transmittance: f64,
    pub diffuse_reflectance: f64,
    /// A lobe about the mirror direction: its reflectance (0: none) and width.
    pub gloss_reflectance: f64,
    pub gloss_fwhm_deg: f64,
    pub star: StarSymmetry,
    /// Peak BSDF of an arm, 1/sr.
    pub star_per_sr: f64,
    /// Arm half-width and length, in the orthographic disk's units (sin theta).
    pub star_width: f64,
    pub star_length: f64,
    /// Solar over visible of the scattered transmission (through the yarn) and of reflection.
    pub solar_transmission_factor: f64,
    pub solar_reflection_factor: f64,
    /// Tristimulus X / Y and Z / Y of the yarn's colour (scattered transmission and
    /// reflection) under D65; the openings pass D65's own white, X / Y = 0.9505, Z / Y = 1.0888.
    pub yarn_x_over_y: f64,
    pub yarn_z_over_y: f64,
    /// The band this fabric is read in.
    pub band: SpectralBand,
}

/// D65's white point: X / Y and Z / Y of a neutral (grey) surface under it.
pub const D65_X_OVER_Y: f64 = 0.950_47;
pub const D65_Z_OVER_Y: f64 = 1.088_83;

impl Default for RollerShadeFabric {
    /// A light grey 5 % openness screen.
    fn default() -> Self {
        RollerShadeFabric {
            openness: 0.05,
            openness_exponent: 2.0,
            beam_fwhm_deg: 2.0,
            lobe_transmittance: 0.04,
            lobe_fwhm_deg: 20.0,
            diffuse_transmittance: 0.08,
            diffuse_reflectance: 0.55,
            gloss_reflectance: 0.0,
            gloss_fwhm_deg: 15.0,
            star: StarSymmetry::Quadrilateral,
            star_per_sr: 0.15,
            star_width: 0.05,
            star_length: 0.35,
            solar_transmission_factor: 1.30,
            solar_reflection_factor: 0.96,
            // A warm beige yarn: a little more red, clearly less blue than white.
            yarn_x_over_y: D65_X_OVER_Y * 1.04,
            yarn_z_over_y: D65_Z_OVER_Y * 0.82,
            band: SpectralBand::Visible,
        }
    }
}

impl RollerShadeFabric {
    /// The fabric the simulated lab holds by default: no star, read through the lab's 1 degree
    /// beam ([`crate::lab::LabConfig`]'s `beam_fwhm_deg`).
    pub fn lab_default() -> Self {
        RollerShadeFabric {
            beam_fwhm_deg: 1.0,
            ..Self::with_star(StarSymmetry::None)
        }
    }

    pub fn with_star(star: StarSymmetry) -> Self {
        RollerShadeFabric {
            star,
            ..Self::default()
        }
    }

    /// A satin-finish screen: a 15-degree glossy lobe of 0.04 over Lambertian 0.30 in reflection;
    /// in transmission the 20-degree forward lobe and a through peak read by a 1-degree beam.
    /// No star. Reflection is no longer flat, which a Lambertian fabric would hide.
    pub fn glossy() -> Self {
        RollerShadeFabric {
            beam_fwhm_deg: 1.0,
            diffuse_reflectance: 0.30,
            gloss_reflectance: 0.04,
            gloss_fwhm_deg: 15.0,
            star: StarSymmetry::None,
            ..Self::default()
        }
    }

    /// A fine weave: the star's arms five times narrower (0.01 in sin theta, about 0.6 degrees
    /// half-width near the through direction) and five times brighter, the same flux.
    pub fn narrow_star(star: StarSymmetry) -> Self {
        let d = Self::default();
        RollerShadeFabric {
            star,
            star_width: d.star_width / 5.0,
            star_per_sr: d.star_per_sr * 5.0,
            ..d
        }
    }

    /// The factors on the openings' direct transmission, on scattered transmission and on
    /// reflection in the band read, against Visible.
    fn band_factors(&self) -> (f64, f64, f64) {
        match self.band {
            SpectralBand::Visible => (1.0, 1.0, 1.0),
            SpectralBand::Solar => (
                1.0,
                self.solar_transmission_factor,
                self.solar_reflection_factor,
            ),
            SpectralBand::CieX => (D65_X_OVER_Y, self.yarn_x_over_y, self.yarn_x_over_y),
            SpectralBand::CieZ => (D65_Z_OVER_Y, self.yarn_z_over_y, self.yarn_z_over_y),
        }
    }

    fn star_term(&self, incident: &Direction, exit: &Direction) -> f64 {
        let t = incident.through();
        let (mut u, mut v) = (exit.x() - t.x(), exit.y() - t.y());
        match self.star {
            StarSymmetry::None => return 0.0,
            StarSymmetry::Isotropic => {
                // Arms in the incidence frame: turn by the incident azimuth.
                let phi = incident.y().atan2(incident.x());
                let (s, c) = phi.sin_cos();
                (u, v) = (c * u + s * v, -s * u + c * v);
            }
            StarSymmetry::Anisotropic => {
                let (s, c) = 20f64.to_radians().sin_cos();
                (u, v) = (c * u + s * v, -s * u + c * v);
            }
            StarSymmetry::Quadrilateral | StarSymmetry::Bilateral => {}
        }
        let w2 = 2.0 * self.star_width * self.star_width;
        let envelope = (-(u * u + v * v) / (2.0 * self.star_length * self.star_length)).exp();
        let mut arms = (-v * v / w2).exp() + (-u * u / w2).exp();
        if self.star == StarSymmetry::Bilateral {
            // Along the y arm the +y side carries three times the -y side.
            arms = (-v * v / w2).exp()
                + (-u * u / w2).exp() * (1.0 + 0.5 * (v / self.star_width).tanh());
        }
        self.star_per_sr * arms * envelope * incident.abs_cos_theta()
    }
}

impl AnalyticBsdf for RollerShadeFabric {
    fn name(&self) -> String {
        let mut name = format!("virtual roller-shade fabric ({:?} star", self.star);
        if self.star != StarSymmetry::None && self.star_width < Self::default().star_width {
            name.push_str(", narrow arms");
        }
        if self.gloss_reflectance > 0.0 {
            name.push_str(", glossy");
        }
        if self.band != SpectralBand::Visible {
            name.push_str(&format!(", {}", self.band));
        }
        name + ")"
    }
    fn in_band(&self, band: SpectralBand) -> Arc<dyn AnalyticBsdf> {
        Arc::new(RollerShadeFabric {
            band,
            ..self.clone()
        })
    }
    fn components(&self) -> Vec<Component> {
        Component::ALL.to_vec()
    }
    fn beam_fwhm_deg(&self) -> f64 {
        self.beam_fwhm_deg
    }
    fn smooth_per_sr(&self, c: Component, incident: &Direction, exit: &Direction) -> f64 {
        let (_, t_factor, r_factor) = self.band_factors();
        if !c.is_transmission() {
            let gloss = if self.gloss_reflectance > 0.0 {
                let m = incident.mirror();
                self.gloss_reflectance * vmf(m.dot(exit), kappa_for_fwhm(self.gloss_fwhm_deg))
                    / m.abs_cos_theta().max(1e-3)
            } else {
                0.0
            };
            return r_factor * (self.diffuse_reflectance / PI + gloss);
        }
        let t = incident.through();
        let cos_in = incident.abs_cos_theta();
        let lobe =
            self.lobe_transmittance * cos_in * vmf(t.dot(exit), kappa_for_fwhm(self.lobe_fwhm_deg))
                / t.abs_cos_theta().max(1e-3);
        t_factor * (self.diffuse_transmittance / PI + lobe + self.star_term(incident, exit))
    }
    fn specular_fraction(&self, c: Component, incident: &Direction) -> f64 {
        if c.is_transmission() {
            self.band_factors().0
                * self.openness
                * incident.abs_cos_theta().powf(self.openness_exponent)
        } else {
            0.0
        }
    }
}
