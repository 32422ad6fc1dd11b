//! Directions in the sample frame, the Radiance angle convention, the Shirley-Chiu concentric
//! square-to-disk map, and solid angles.
//!
//! Frame (Ward et al. 2021, Appendix A; Radiance `doc/notes/BSDFdirections.txt`): +Z is the
//! normal on the sample's front, which faces indoors; +X is to the right seen from the front;
//! +Y is "up", so phi = 90 deg points up. theta is measured from +Z: 0..90 is the front
//! hemisphere, 90..180 the back one. Every direction points away from the sample, the incident
//! one towards the source.

mod shirley_chiu;
mod solid_angle;

pub use shirley_chiu::{disk_to_square, square_to_disk};
pub use solid_angle::{
    cell_projected_solid_angle_sr, cell_solid_angle_sr, ring_patch_solid_angle_sr,
};

use nalgebra::{Unit, UnitVector3, Vector3};
use serde::{Deserialize, Serialize};

/// A wrong angle, with the value that was given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AngleError {
    #[error("theta = {0} deg is outside 0..=180")]
    ThetaOutOfRange(f64),
    #[error("{name} = {value} is not a finite number")]
    NotFinite { name: &'static str, value: f64 },
}

/// The side of the sample a direction lies on. `Front` is +Z, the side that faces indoors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Front,
    Back,
}

impl Side {
    /// The side of a polar angle; `None` exactly at 90 deg, which belongs to neither side.
    pub fn of_theta_deg(theta_deg: f64) -> Option<Side> {
        if theta_deg < 90.0 {
            Some(Side::Front)
        } else if theta_deg > 90.0 {
            Some(Side::Back)
        } else {
            None
        }
    }

    pub fn opposite(self) -> Side {
        match self {
            Side::Front => Side::Back,
            Side::Back => Side::Front,
        }
    }

    /// +1 for the front, -1 for the back: the sign of z on this side.
    pub fn z_sign(self) -> f64 {
        match self {
            Side::Front => 1.0,
            Side::Back => -1.0,
        }
    }
}

/// A unit vector in the sample frame (see the module doc). The vector is private so every
/// `Direction` is normalised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Direction(UnitVector3<f64>);

impl Direction {
    /// The normal on the front side, theta = 0.
    pub const FRONT_NORMAL: Direction = Direction(Unit::new_unchecked(Vector3::new(0.0, 0.0, 1.0)));
    /// The normal on the back side, theta = 180.
    pub const BACK_NORMAL: Direction = Direction(Unit::new_unchecked(Vector3::new(0.0, 0.0, -1.0)));

    /// From the Radiance angles: theta from +Z in 0..=180, phi from +X counter-clockwise seen
    /// from the front (any finite value; it wraps).
    pub fn from_angles_deg(theta_deg: f64, phi_deg: f64) -> Result<Self, AngleError> {
        if !theta_deg.is_finite() {
            return Err(AngleError::NotFinite {
                name: "theta",
                value: theta_deg,
            });
        }
        if !phi_deg.is_finite() {
            return Err(AngleError::NotFinite {
                name: "phi",
                value: phi_deg,
            });
        }
        if !(0.0..=180.0).contains(&theta_deg) {
            return Err(AngleError::ThetaOutOfRange(theta_deg));
        }
        let (st, ct) = theta_deg.to_radians().sin_cos();
        let (sp, cp) = phi_deg.to_radians().sin_cos();
        Ok(Direction::from_unit_xyz_unchecked(st * cp, st * sp, ct))
    }

    /// From any non-zero finite vector; `None` for a zero or non-finite one.
    pub fn from_xyz(x: f64, y: f64, z: f64) -> Option<Self> {
        Direction::from_vector(Vector3::new(x, y, z))
    }

    /// The same from a nalgebra vector.
    pub fn from_vector(v: Vector3<f64>) -> Option<Self> {
        let (unit, n) = Unit::try_new_and_get(v, 0.0)?;
        n.is_finite().then_some(Direction(unit))
    }

    /// From a nalgebra unit vector (it is taken to be of unit length, as `Unit` promises).
    pub fn from_unit(v: UnitVector3<f64>) -> Self {
        Direction(v)
    }

    /// From components already of unit length (within rounding); the caller vouches for it.
    pub(crate) fn from_unit_xyz_unchecked(x: f64, y: f64, z: f64) -> Self {
        Direction(Unit::new_unchecked(Vector3::new(x, y, z)))
    }

    /// The unit vector.
    pub fn as_unit(&self) -> &UnitVector3<f64> {
        &self.0
    }

    /// The vector (of unit length).
    pub fn vector(&self) -> Vector3<f64> {
        self.0.into_inner()
    }

    pub fn x(&self) -> f64 {
        self.0.x
    }
    pub fn y(&self) -> f64 {
        self.0.y
    }
    pub fn z(&self) -> f64 {
        self.0.z
    }
    pub fn xyz(&self) -> [f64; 3] {
        self.0.into_inner().into()
    }

    /// theta in 0..=180 deg.
    pub fn theta_deg(&self) -> f64 {
        self.z().clamp(-1.0, 1.0).acos().to_degrees()
    }

    /// phi in [0, 360) deg; 0 on the normal, where it is undefined.
    pub fn phi_deg(&self) -> f64 {
        if self.x() == 0.0 && self.y() == 0.0 {
            return 0.0;
        }
        wrap_phi_deg(self.y().atan2(self.x()).to_degrees())
    }

    pub fn to_angles_deg(&self) -> (f64, f64) {
        (self.theta_deg(), self.phi_deg())
    }

    /// The side this direction lies on; `None` in the plane of the sample.
    pub fn side(&self) -> Option<Side> {
        if self.z() > 0.0 {
            Some(Side::Front)
        } else if self.z() < 0.0 {
            Some(Side::Back)
        } else {
            None
        }
    }

    /// |cos theta|: the projection factor between BSDF and DSF.
    pub fn abs_cos_theta(&self) -> f64 {
        self.z().abs()
    }

    pub fn dot(&self, other: &Direction) -> f64 {
        self.0.dot(&other.0)
    }

    /// Angle between two directions in degrees, accurate for small angles too: the atan2 of
    /// the cross product's length and the dot product (nalgebra's `angle` takes the acos of
    /// the dot product, which loses digits near 0 and 180 deg).
    pub fn angle_to_deg(&self, other: &Direction) -> f64 {
        let sin = self.0.cross(&other.0).norm();
        sin.atan2(self.dot(other)).to_degrees()
    }

    /// The straight-through direction of an incident one: the beam continues on the other side.
    pub fn through(&self) -> Direction {
        Direction(-self.0)
    }

    /// The mirror direction of an incident one, on the same side.
    pub fn mirror(&self) -> Direction {
        Direction::from_unit_xyz_unchecked(-self.x(), -self.y(), self.z())
    }

    /// The same direction reflected through the sample plane (z negated).
    pub fn flip_side(&self) -> Direction {
        Direction::from_unit_xyz_unchecked(self.x(), self.y(), -self.z())
    }
}

impl From<UnitVector3<f64>> for Direction {
    fn from(v: UnitVector3<f64>) -> Self {
        Direction(v)
    }
}

impl From<Direction> for UnitVector3<f64> {
    fn from(d: Direction) -> Self {
        d.0
    }
}

/// Points of a 2-D Gaussian of width `sigma_rad` around `centre`, equal weights summing to 1:
/// `rings` radii at the quantiles of its Rayleigh distribution, `spokes` azimuths on each (every
/// other ring turned by half a spoke) in a tangent frame at `centre`.
pub fn gaussian_points(
    centre: &Direction,
    sigma_rad: f64,
    rings: usize,
    spokes: usize,
    mut visit: impl FnMut(Direction, f64),
) {
    let v = centre.vector();
    let a = if v.z.abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let e1 = a.cross(&v).normalize();
    let e2 = v.cross(&e1);
    let w = 1.0 / (rings * spokes) as f64;
    for k in 0..rings {
        let r = sigma_rad * (-2.0 * (1.0 - (k as f64 + 0.5) / rings as f64).ln()).sqrt();
        let (sr, cr) = r.sin_cos();
        for m in 0..spokes {
            let psi = (m as f64 + 0.5 * (k % 2) as f64) * std::f64::consts::TAU / spokes as f64;
            let (sp, cp) = psi.sin_cos();
            let d = Direction::from_vector(cr * v + sr * (cp * e1 + sp * e2)).unwrap_or(*centre);
            visit(d, w);
        }
    }
}

/// phi wrapped into [0, 360).
pub fn wrap_phi_deg(phi_deg: f64) -> f64 {
    let p = phi_deg.rem_euclid(360.0);
    // rem_euclid can return 360.0 for tiny negative inputs.
    if p >= 360.0 { 0.0 } else { p }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_convention_puts_up_at_phi_90_and_the_back_beyond_theta_90() {
        let up = Direction::from_angles_deg(90.0, 90.0).unwrap();
        assert!(up.y() > 0.999_999);
        let back = Direction::from_angles_deg(135.0, 0.0).unwrap();
        assert_eq!(back.side(), Some(Side::Back));
        assert!(back.x() > 0.0);
        assert_eq!(
            Direction::from_angles_deg(0.0, 123.0).unwrap().side(),
            Some(Side::Front)
        );
        assert_eq!(Side::of_theta_deg(90.0), None);
    }

    #[test]
    fn bad_angles_are_refused_with_their_value() {
        assert_eq!(
            Direction::from_angles_deg(180.5, 0.0),
            Err(AngleError::ThetaOutOfRange(180.5))
        );
        assert!(matches!(
            Direction::from_angles_deg(f64::NAN, 0.0),
            Err(AngleError::NotFinite { name: "theta", .. })
        ));
        assert!(matches!(
            Direction::from_angles_deg(10.0, f64::INFINITY),
            Err(AngleError::NotFinite { name: "phi", .. })
        ));
    }

    #[test]
    fn phi_wraps_around() {
        for (given, wrapped) in [
            (-180.0, 180.0),
            (180.0, 180.0),
            (360.0, 0.0),
            (-90.0, 270.0),
            (725.0, 5.0),
        ] {
            assert!((wrap_phi_deg(given) - wrapped).abs() < 1e-12, "{given}");
            let d = Direction::from_angles_deg(40.0, given).unwrap();
            assert!((d.phi_deg() - wrapped).abs() < 1e-9 || (d.phi_deg() - wrapped).abs() > 359.99);
        }
        assert_eq!(wrap_phi_deg(-1e-20), 0.0);
    }

    #[test]
    fn through_and_mirror() {
        let d = Direction::from_angles_deg(30.0, 10.0).unwrap();
        let t = d.through();
        assert!((t.theta_deg() - 150.0).abs() < 1e-9);
        assert!((t.phi_deg() - 190.0).abs() < 1e-9);
        let m = d.mirror();
        assert!((m.theta_deg() - 30.0).abs() < 1e-9);
        assert!((m.phi_deg() - 190.0).abs() < 1e-9);
        assert!((d.angle_to_deg(&t) - 180.0).abs() < 1e-9);
    }

    proptest! {
        #[test]
        fn angles_round_trip(theta in 0.0f64..=180.0, phi in 0.0f64..360.0) {
            let d = Direction::from_angles_deg(theta, phi).unwrap();
            let (t, p) = d.to_angles_deg();
            prop_assert!((t - theta).abs() < 1e-6);
            // phi is undefined on the two normals.
            if theta > 1e-3 && theta < 180.0 - 1e-3 {
                let dp = (p - phi).abs();
                prop_assert!(dp < 1e-6 || (360.0 - dp) < 1e-6, "phi {} -> {}", phi, p);
            }
        }
    }
}
