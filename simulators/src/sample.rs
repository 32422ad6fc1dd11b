//! Virtual samples whose BSDF is known exactly, for the simulated goniophotometer to read.
//! Plain `f64` unit vectors in the sample frame (Radiance convention: +z the inward normal, the
//! front faces indoors; directions point away from the sample, the incident one at the lamp), so
//! the analytic sample can later be replaced by a fitted one.
//!
//! The roller-shade fabric is the case the paper is about (Ward et al. 2021, section 3): light
//! passes straight through the openness of the weave (a direct-direct part whose transmittance
//! falls with incidence), a forward-scattered lobe around the through direction, and a diffuse
//! (Lambertian) part on both sides. The direct part, seen through an instrument whose beam has a
//! finite width, is a narrow peak: a von Mises-Fisher distribution of the beam's FWHM, normalised
//! on the sphere. The lobe is convolved with the same beam (their spreads add).

use std::f64::consts::{PI, TAU};

pub type Vec3 = [f64; 3];

fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Hemispherical totals for one incident direction: integral of BSDF x |cos theta_out| over the
/// transmission (opposite) and reflection (same side) hemispheres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Totals {
    pub transmission: f64,
    pub reflection: f64,
}

pub trait VirtualSample: Send + Sync {
    /// BSDF in 1/sr for light arriving from `incident` and leaving towards `exit`.
    fn bsdf_per_sr(&self, incident: Vec3, exit: Vec3) -> f64;
    /// The exact totals (deterministic quadrature), to compare a scan with.
    fn totals(&self, incident: Vec3) -> Totals;
}

/// von Mises-Fisher concentration for a beam of full width at half maximum `fwhm_deg`.
pub fn kappa_for_fwhm(fwhm_deg: f64) -> f64 {
    // exp(kappa (cos a - 1)) = 1/2 at a = FWHM / 2.
    let half = 0.5 * fwhm_deg.to_radians();
    std::f64::consts::LN_2 / (1.0 - half.cos())
}

/// The vMF density on the sphere at cosine `c` from its axis (integrates to 1 over the sphere).
pub fn vmf(c: f64, kappa: f64) -> f64 {
    kappa / (TAU * (1.0 - (-2.0 * kappa).exp())) * (kappa * (c - 1.0)).exp()
}

/// The solid angle of a detector whose instrument function is this beam: 1 / peak density. With it
/// the unobstructed beam reads the same current as a sample that transmits everything straight.
pub fn beam_solid_angle_sr(fwhm_deg: f64) -> f64 {
    1.0 / vmf(1.0, kappa_for_fwhm(fwhm_deg))
}

#[derive(Debug, Clone, PartialEq)]
pub struct RollerShade {
    /// Direct-direct transmittance at normal incidence (the openness factor).
    pub openness: f64,
    /// It falls as |cos theta_in|^n (the yarns close the gaps at oblique incidence).
    pub openness_exponent: f64,
    pub beam_fwhm_deg: f64,
    /// Transmittance of the forward lobe at normal incidence; it falls as |cos theta_in|.
    pub lobe_transmittance: f64,
    pub lobe_fwhm_deg: f64,
    pub diffuse_transmittance: f64,
    pub diffuse_reflectance: f64,
}

impl Default for RollerShade {
    /// A light grey 5 % openness screen fabric.
    fn default() -> Self {
        RollerShade {
            openness: 0.05,
            openness_exponent: 2.0,
            beam_fwhm_deg: 1.0,
            lobe_transmittance: 0.04,
            lobe_fwhm_deg: 20.0,
            diffuse_transmittance: 0.08,
            diffuse_reflectance: 0.55,
        }
    }
}

impl RollerShade {
    fn direct(&self, cos_in: f64) -> f64 {
        self.openness * cos_in.abs().powf(self.openness_exponent)
    }

    fn lobe(&self, cos_in: f64) -> f64 {
        self.lobe_transmittance * cos_in.abs()
    }

    fn kappa_beam(&self) -> f64 {
        kappa_for_fwhm(self.beam_fwhm_deg)
    }

    /// Lobe convolved with the beam: variances add, 1/kappa = 1/kappa_lobe + 1/kappa_beam.
    fn kappa_lobe(&self) -> f64 {
        1.0 / (1.0 / kappa_for_fwhm(self.lobe_fwhm_deg) + 1.0 / self.kappa_beam())
    }

    /// Integral over the transmission hemisphere of vmf(o; t) |cos theta_o| / |cos theta_t|, by
    /// the midpoint rule in polar coordinates about t, out to where the density is negligible.
    fn transmitted_fraction(t: Vec3, kappa: f64) -> f64 {
        let a_max = (14.0 / kappa.sqrt()).min(PI);
        let (na, nb) = (600usize, 720usize);
        let helper = if t[2].abs() < 0.9 {
            [0.0, 0.0, 1.0]
        } else {
            [1.0, 0.0, 0.0]
        };
        let e1 = normalize(cross(helper, t));
        let e2 = cross(t, e1);
        let (da, db) = (a_max / na as f64, TAU / nb as f64);
        let mut sum = 0.0;
        for ia in 0..na {
            let a = (ia as f64 + 0.5) * da;
            let (sa, ca) = a.sin_cos();
            let w = vmf(ca, kappa) * sa * da * db;
            for ib in 0..nb {
                let (sb, cb) = ((ib as f64 + 0.5) * db).sin_cos();
                let oz = ca * t[2] + sa * (cb * e1[2] + sb * e2[2]);
                if oz * t[2] > 0.0 {
                    sum += w * oz.abs();
                }
            }
        }
        sum / t[2].abs()
    }
}

fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalize(a: Vec3) -> Vec3 {
    let n = dot(a, a).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

impl VirtualSample for RollerShade {
    fn bsdf_per_sr(&self, incident: Vec3, exit: Vec3) -> f64 {
        let same_side = incident[2] * exit[2] > 0.0;
        if same_side {
            return self.diffuse_reflectance / PI;
        }
        let cos_in = incident[2];
        if cos_in.abs() < 1e-9 || exit[2].abs() < 1e-12 {
            return self.diffuse_transmittance / PI;
        }
        let through = [-incident[0], -incident[1], -incident[2]];
        let c = dot(through, exit);
        let cos_t = cos_in.abs();
        self.direct(cos_in) * vmf(c, self.kappa_beam()) / cos_t
            + self.lobe(cos_in) * vmf(c, self.kappa_lobe()) / cos_t
            + self.diffuse_transmittance / PI
    }

    fn totals(&self, incident: Vec3) -> Totals {
        if incident[2].abs() < 1e-9 {
            return Totals {
                transmission: self.diffuse_transmittance,
                reflection: self.diffuse_reflectance,
            };
        }
        let through = [-incident[0], -incident[1], -incident[2]];
        let transmission = self.direct(incident[2])
            * Self::transmitted_fraction(through, self.kappa_beam())
            + self.lobe(incident[2]) * Self::transmitted_fraction(through, self.kappa_lobe())
            + self.diffuse_transmittance;
        Totals {
            transmission,
            reflection: self.diffuse_reflectance,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(theta_deg: f64, phi_deg: f64) -> Vec3 {
        let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
        [t.sin() * p.cos(), t.sin() * p.sin(), t.cos()]
    }

    /// Brute-force integral of f |cos| over one hemisphere on a fine ring grid.
    fn integrate(s: &RollerShade, i: Vec3, back: bool, step_deg: f64) -> f64 {
        let n = (90.0 / step_deg) as usize;
        let mut sum = 0.0;
        for k in 0..n {
            let (t0, t1) = (
                (k as f64 * step_deg).to_radians(),
                ((k + 1) as f64 * step_deg).to_radians(),
            );
            let tc = 0.5 * (t0 + t1);
            let m = ((TAU * tc.sin() / step_deg.to_radians()).round() as usize).max(1);
            let dw = TAU * (t0.cos() - t1.cos()) / m as f64;
            for j in 0..m {
                let p = (j as f64 + 0.5) * TAU / m as f64;
                let theta = if back { PI - tc } else { tc };
                let o = [theta.sin() * p.cos(), theta.sin() * p.sin(), theta.cos()];
                sum += s.bsdf_per_sr(i, o) * o[2].abs() * dw;
            }
        }
        sum
    }

    #[test]
    fn vmf_is_normalised_and_its_fwhm_is_right() {
        let k = kappa_for_fwhm(1.0);
        let half = 0.5f64.to_radians().cos();
        assert!((vmf(half, k) / vmf(1.0, k) - 0.5).abs() < 1e-12);
        let s = RollerShade::default();
        // Normal incidence: the whole peak lies in the back hemisphere and cos is ~1 over it.
        let f = RollerShade::transmitted_fraction([0.0, 0.0, -1.0], s.kappa_beam());
        assert!((f - 1.0).abs() < 1e-4, "{f}");
    }

    #[test]
    fn totals_match_brute_force_integration() {
        let s = RollerShade {
            beam_fwhm_deg: 6.0,
            ..RollerShade::default()
        };
        for theta in [0.0, 30.0, 60.0] {
            let i = dir(theta, 90.0);
            let t = s.totals(i);
            let brute = integrate(&s, i, true, 0.1);
            assert!(
                (t.transmission - brute).abs() < 2e-3 * t.transmission,
                "{theta}: {} vs {brute}",
                t.transmission
            );
            assert!((t.reflection - integrate(&s, i, false, 1.0)).abs() < 1e-3);
        }
    }

    #[test]
    fn direct_transmittance_falls_with_incidence_and_energy_is_conserved() {
        let s = RollerShade::default();
        let t0 = s.totals(dir(0.0, 0.0));
        let t60 = s.totals(dir(60.0, 0.0));
        assert!(t60.transmission < t0.transmission);
        assert!(
            (t0.transmission - (0.05 + 0.04 + 0.08)).abs() < 1e-3,
            "{t0:?}"
        );
        assert!(t0.transmission + t0.reflection < 1.0);
        // Back-side incidence is the mirror image.
        let back = s.totals(dir(180.0, 0.0));
        assert!((back.transmission - t0.transmission).abs() < 1e-9);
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
