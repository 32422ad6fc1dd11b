//! Virtual samples with a known BSDF, the truth the fit and the generated tables are scored
//! against: a roller-shade fabric (with the four-armed star of woven screens), a glossy
//! reflector, a near-specular clear film and a frosted diffuser.
//!
//! Each is a smooth BSDF plus, where the sample has one, a delta: the flux that passes the
//! openings unscattered (or is mirrored), in the exact specular direction. Measured through an
//! instrument, the delta becomes a peak of the beam's width; the smooth parts are far wider
//! than any beam (10 degrees and up) and are read unconvolved. [`plan`] samples them the way a
//! goniophotometer scans; [`truth`] integrates them exactly enough to score against.

mod diffuser;
mod fabric;
mod film;
pub mod plan;
mod reflector;
pub mod truth;

pub use diffuser::FrostedDiffuser;
pub use fabric::{RollerShadeFabric, StarSymmetry};
pub use film::ClearFilm;
pub use reflector::GlossyReflector;

use gonio_core::component::Component;
use gonio_core::geom::Direction;
use std::f64::consts::TAU;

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

    /// What a goniophotometer reads (as BSDF): the smooth part, plus the delta spread by the
    /// beam (a normalised von Mises-Fisher density over the sphere).
    fn measured_per_sr(&self, c: Component, incident: &Direction, exit: &Direction) -> f64 {
        let s = specular(c, incident);
        let k = kappa_for_fwhm(self.beam_fwhm_deg());
        let spec = self.specular_fraction(c, incident);
        let peak = if spec > 0.0 {
            spec * vmf(s.dot(exit), k) / exit.abs_cos_theta().max(1e-6)
        } else {
            0.0
        };
        self.smooth_per_sr(c, incident, exit) + peak
    }
}

/// Any analytic sample, as the simulated goniophotometer reads it: the component follows from
/// the sides of the two directions, the totals are the exact ones.
#[derive(Debug, Clone)]
pub struct OnTheBench<S>(pub S);

impl<S: AnalyticBsdf> crate::sample::VirtualSample for OnTheBench<S> {
    fn bsdf_per_sr(&self, incident: crate::sample::Vec3, exit: crate::sample::Vec3) -> f64 {
        let (Some(i), Some(e)) = (
            Direction::from_xyz(incident[0], incident[1], incident[2]),
            Direction::from_xyz(exit[0], exit[1], exit[2]),
        ) else {
            return 0.0;
        };
        let (Some(si), Some(se)) = (i.side(), e.side()) else {
            return 0.0;
        };
        let c = Component::from_sides(si, se);
        if !self.0.components().contains(&c) {
            return 0.0;
        }
        self.0.measured_per_sr(c, &i, &e)
    }

    fn totals(&self, incident: crate::sample::Vec3) -> crate::sample::Totals {
        let Some(i) = Direction::from_xyz(incident[0], incident[1], incident[2]) else {
            return crate::sample::Totals {
                transmission: 0.0,
                reflection: 0.0,
            };
        };
        let side = i.side().unwrap_or(gonio_core::geom::Side::Front);
        let total = |c: Component| {
            if self.0.components().contains(&c) {
                truth::true_total(&self.0, c, &i)
            } else {
                0.0
            }
        };
        crate::sample::Totals {
            transmission: total(Component::from_sides(side, side.opposite())),
            reflection: total(Component::from_sides(side, side)),
        }
    }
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
