//! Linear maps of directions the interpolant needs: the symmetry transforms of a sample, the
//! rotation about the normal that aligns azimuths, and the smallest rotation that carries one
//! specular direction onto another (the frame that moves with the peak).
//!
//! Rotations are nalgebra's `Rotation3`; the symmetry transforms include mirrors, which are not
//! rotations, so a composed map is a [`Map3`], an orthogonal `Matrix3`.

use crate::geom::Direction;
use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

/// A map of directions composed of rotations and the symmetry mirrors: orthogonal, but not
/// always a rotation.
pub type Map3 = Matrix3<f64>;

/// A direction through an orthogonal map (rotations and mirrors), renormalised; `d` itself if
/// the map sends it to zero.
pub fn apply(m: &Map3, d: &Direction) -> Direction {
    Direction::from_vector(m * d.vector()).unwrap_or(*d)
}

/// Rotation about +Z by `angle_rad` (counter-clockwise seen from the front).
pub fn about_normal(angle_rad: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), angle_rad)
}

/// The smallest rotation taking `a` onto `b`; the identity when they are parallel
/// (anti-parallel cannot occur: both lie on one side). The angle is the atan2 of the cross
/// product's length and the dot product, accurate for near directions too (nalgebra's
/// `rotation_between` takes it from the acos of the dot product).
pub fn rotation_between(a: &Direction, b: &Direction) -> Rotation3<f64> {
    let axis = a.vector().cross(&b.vector());
    match Unit::try_new_and_get(axis, 1e-15) {
        Some((axis, sin)) => Rotation3::from_axis_angle(&axis, sin.atan2(a.dot(b))),
        None => Rotation3::identity(),
    }
}

/// Symmetry transforms of a sample (all are their own inverse).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Transform {
    Identity,
    /// x -> -x: mirror in the plane through the normal and "up".
    MirrorX,
    /// y -> -y: mirror in the plane through the normal and +x.
    MirrorY,
    /// x, y -> -x, -y: half a turn about the normal.
    Rot180,
}

impl Transform {
    pub fn map(self) -> Map3 {
        let (sx, sy) = match self {
            Transform::Identity => (1.0, 1.0),
            Transform::MirrorX => (-1.0, 1.0),
            Transform::MirrorY => (1.0, -1.0),
            Transform::Rot180 => (-1.0, -1.0),
        };
        Map3::from_diagonal(&Vector3::new(sx, sy, 1.0))
    }

    pub fn apply(self, d: &Direction) -> Direction {
        apply(&self.map(), d)
    }

    pub fn code(self) -> u8 {
        match self {
            Transform::Identity => 0,
            Transform::MirrorX => 1,
            Transform::MirrorY => 2,
            Transform::Rot180 => 3,
        }
    }

    pub fn from_code(c: u8) -> Option<Transform> {
        [
            Transform::Identity,
            Transform::MirrorX,
            Transform::MirrorY,
            Transform::Rot180,
        ]
        .get(c as usize)
        .copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_between_carries_a_onto_b_and_keeps_angles() {
        let a = Direction::from_angles_deg(150.0, 180.0).unwrap();
        let b = Direction::from_angles_deg(120.0, 200.0).unwrap();
        let r = rotation_between(&a, &b).into_inner();
        assert!(apply(&r, &a).angle_to_deg(&b) < 1e-9);
        let c = Direction::from_angles_deg(160.0, 10.0).unwrap();
        assert!((apply(&r, &c).angle_to_deg(&b) - c.angle_to_deg(&a)).abs() < 1e-9);
        let m = about_normal(std::f64::consts::FRAC_PI_2) * Transform::MirrorX.map();
        let d = apply(&m, &Direction::from_angles_deg(30.0, 0.0).unwrap());
        assert!((d.phi_deg() - 270.0).abs() < 1e-9);
    }
}
