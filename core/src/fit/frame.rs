//! Linear maps of directions the interpolant needs: the symmetry transforms of a sample, the
//! rotation about the normal that aligns azimuths, and the smallest rotation that carries one
//! specular direction onto another (the frame that moves with the peak).

use crate::geom::Direction;

/// A 3 x 3 matrix acting on direction vectors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Map3(pub [[f64; 3]; 3]);

impl Map3 {
    pub const IDENTITY: Map3 = Map3([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);

    pub fn apply(&self, d: &Direction) -> Direction {
        let m = &self.0;
        let v = d.xyz();
        let x = m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2];
        let y = m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2];
        let z = m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2];
        Direction::from_xyz(x, y, z).unwrap_or(*d)
    }

    /// The map applied to raw components, without renormalising (rotations and mirrors keep
    /// unit vectors unit).
    #[inline]
    pub fn apply_xyz(&self, v: [f64; 3]) -> [f64; 3] {
        let m = &self.0;
        [
            m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
        ]
    }

    /// self after other: (self * other) d = self(other(d)).
    pub fn then_after(&self, other: &Map3) -> Map3 {
        let (a, b) = (&self.0, &other.0);
        let mut m = [[0.0; 3]; 3];
        for (i, row) in m.iter_mut().enumerate() {
            for (j, cell) in row.iter_mut().enumerate() {
                *cell = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        Map3(m)
    }

    /// Rotation about +Z by `angle_rad` (counter-clockwise seen from the front).
    pub fn about_normal(angle_rad: f64) -> Map3 {
        let (s, c) = angle_rad.sin_cos();
        Map3([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    }

    /// The smallest rotation taking `a` onto `b` (Rodrigues).
    pub fn rotation_between(a: &Direction, b: &Direction) -> Map3 {
        let (a, b) = (a.xyz(), b.xyz());
        let axis = [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ];
        let s = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
        let c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        if s < 1e-15 {
            return Map3::IDENTITY; // parallel (anti-parallel cannot occur: both lie on one side)
        }
        let k = [axis[0] / s, axis[1] / s, axis[2] / s];
        let t = 1.0 - c;
        Map3([
            [
                c + k[0] * k[0] * t,
                k[0] * k[1] * t - k[2] * s,
                k[0] * k[2] * t + k[1] * s,
            ],
            [
                k[1] * k[0] * t + k[2] * s,
                c + k[1] * k[1] * t,
                k[1] * k[2] * t - k[0] * s,
            ],
            [
                k[2] * k[0] * t - k[1] * s,
                k[2] * k[1] * t + k[0] * s,
                c + k[2] * k[2] * t,
            ],
        ])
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
        Map3([[sx, 0.0, 0.0], [0.0, sy, 0.0], [0.0, 0.0, 1.0]])
    }

    pub fn apply(self, d: &Direction) -> Direction {
        self.map().apply(d)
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
        let r = Map3::rotation_between(&a, &b);
        assert!(r.apply(&a).angle_to_deg(&b) < 1e-9);
        let c = Direction::from_angles_deg(160.0, 10.0).unwrap();
        assert!((r.apply(&c).angle_to_deg(&b) - c.angle_to_deg(&a)).abs() < 1e-9);
        let m =
            Map3::about_normal(std::f64::consts::FRAC_PI_2).then_after(&Transform::MirrorX.map());
        let d = m.apply(&Direction::from_angles_deg(30.0, 0.0).unwrap());
        assert!((d.phi_deg() - 270.0).abs() < 1e-9);
    }
}
