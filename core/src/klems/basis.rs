//! Klems angle bases: LBNL/Klems Full (145 patches), Half (77) and Quarter (41), as WINDOW and
//! Radiance define them since Radiance's 2022-07-14 correction (`src/common/bsdf_m.c`
//! `abase_list`; Windows-CalcEngine `BSDFDirections.cpp`), and bases read from a file.
//!
//! Patch order: rings from the normal to grazing; inside a ring, patch j is centred on
//! phi = j * 360 / n_phi and covers +-180 / n_phi. A patch is a region of either hemisphere,
//! measured from that side's normal. Incident directions are reflected through the normal
//! before the lookup (Radiance `fi_getvec`), so the straight-through and mirror directions of
//! incident patch i fall in exit patch i: the through peak sits on the matrix diagonal.

use crate::geom::{Direction, ring_patch_solid_angle_sr, wrap_phi_deg};
use std::f64::consts::PI;

/// One ring of a basis: theta bounds measured from the normal of the side, in degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ring {
    pub theta_lo_deg: f64,
    pub theta_hi_deg: f64,
    /// The theta the file writes as the ring's `Theta` (0 for the polar cap).
    pub theta_centre_deg: f64,
    pub n_phi: usize,
}

/// The standard bases, or one defined in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum KlemsKind {
    Full,
    Half,
    Quarter,
    Custom,
}

/// A patch number in a basis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PatchIndex(pub usize);

#[derive(Debug, Clone, PartialEq)]
pub struct KlemsBasis {
    kind: KlemsKind,
    name: String,
    rings: Vec<Ring>,
    /// First patch of each ring, plus the total at the end.
    ring_start: Vec<usize>,
}

const FULL: [(f64, f64, f64, usize); 9] = [
    (0.0, 5.0, 0.0, 1),
    (5.0, 15.0, 10.0, 8),
    (15.0, 25.0, 20.0, 16),
    (25.0, 35.0, 30.0, 20),
    (35.0, 45.0, 40.0, 24),
    (45.0, 55.0, 50.0, 24),
    (55.0, 65.0, 60.0, 24),
    (65.0, 75.0, 70.0, 16),
    (75.0, 90.0, 82.5, 12),
];
const HALF: [(f64, f64, f64, usize); 7] = [
    (0.0, 6.5, 0.0, 1),
    (6.5, 19.5, 13.0, 8),
    (19.5, 32.5, 26.0, 12),
    (32.5, 45.5, 39.0, 16),
    (45.5, 58.5, 52.0, 20),
    (58.5, 71.5, 65.0, 12),
    (71.5, 90.0, 80.75, 8),
];
const QUARTER: [(f64, f64, f64, usize); 5] = [
    (0.0, 9.0, 0.0, 1),
    (9.0, 27.0, 18.0, 8),
    (27.0, 45.0, 36.0, 12),
    (45.0, 63.0, 54.0, 12),
    (63.0, 90.0, 76.5, 8),
];

/// Why a set of rings is not a basis.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BasisError {
    #[error("a basis needs at least one ring")]
    Empty,
    #[error("ring {ring}: LowerTheta {lower} differs from the previous UpperTheta {previous}")]
    Gap {
        ring: usize,
        lower: f64,
        previous: f64,
    },
    #[error("ring {ring}: theta bounds {lo}..{hi} are not increasing within 0..=90")]
    Bounds { ring: usize, lo: f64, hi: f64 },
    #[error("ring {ring}: nPhis = {n_phi} (must be 1 for the polar cap only, and > 0)")]
    NPhi { ring: usize, n_phi: usize },
    #[error("the last ring ends at {0} deg, not at 90")]
    NotToGrazing(f64),
}

impl KlemsBasis {
    pub fn full() -> Self {
        Self::standard(KlemsKind::Full, "LBNL/Klems Full", &FULL)
    }
    pub fn half() -> Self {
        Self::standard(KlemsKind::Half, "LBNL/Klems Half", &HALF)
    }
    pub fn quarter() -> Self {
        Self::standard(KlemsKind::Quarter, "LBNL/Klems Quarter", &QUARTER)
    }

    fn standard(kind: KlemsKind, name: &str, table: &[(f64, f64, f64, usize)]) -> Self {
        let rings = table
            .iter()
            .map(|&(lo, hi, c, n)| Ring {
                theta_lo_deg: lo,
                theta_hi_deg: hi,
                theta_centre_deg: c,
                n_phi: n,
            })
            .collect();
        Self::from_parts(kind, name.to_string(), rings)
    }

    fn from_parts(kind: KlemsKind, name: String, rings: Vec<Ring>) -> Self {
        let mut ring_start = Vec::with_capacity(rings.len() + 1);
        let mut n = 0;
        for r in &rings {
            ring_start.push(n);
            n += r.n_phi;
        }
        ring_start.push(n);
        KlemsBasis {
            kind,
            name,
            rings,
            ring_start,
        }
    }

    /// The standard basis of this name (as WINDOW and Radiance spell them), if it is one.
    pub fn by_name(name: &str) -> Option<Self> {
        match name.trim() {
            "LBNL/Klems Full" => Some(Self::full()),
            "LBNL/Klems Half" => Some(Self::half()),
            "LBNL/Klems Quarter" => Some(Self::quarter()),
            _ => None,
        }
    }

    /// A basis from rings read from a file, checked as Radiance checks them.
    pub fn custom(name: &str, rings: Vec<Ring>) -> Result<Self, BasisError> {
        if rings.is_empty() {
            return Err(BasisError::Empty);
        }
        let mut previous = 0.0;
        for (i, r) in rings.iter().enumerate() {
            if r.theta_lo_deg != previous {
                return Err(BasisError::Gap {
                    ring: i,
                    lower: r.theta_lo_deg,
                    previous,
                });
            }
            if !(r.theta_hi_deg > r.theta_lo_deg && r.theta_hi_deg <= 90.0) {
                return Err(BasisError::Bounds {
                    ring: i,
                    lo: r.theta_lo_deg,
                    hi: r.theta_hi_deg,
                });
            }
            if r.n_phi == 0 || (r.n_phi == 1 && i > 0) {
                return Err(BasisError::NPhi {
                    ring: i,
                    n_phi: r.n_phi,
                });
            }
            previous = r.theta_hi_deg;
        }
        if previous != 90.0 {
            return Err(BasisError::NotToGrazing(previous));
        }
        Ok(Self::from_parts(
            KlemsKind::Custom,
            name.trim().to_string(),
            rings,
        ))
    }

    pub fn kind(&self) -> KlemsKind {
        self.kind
    }
    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn rings(&self) -> &[Ring] {
        &self.rings
    }
    pub fn len(&self) -> usize {
        *self.ring_start.last().unwrap_or(&0)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Ring number and position inside the ring of a patch.
    pub fn ring_of(&self, patch: PatchIndex) -> (usize, usize) {
        let r = self.ring_start.partition_point(|&s| s <= patch.0) - 1;
        (r, patch.0 - self.ring_start[r])
    }

    /// Projected solid angle, pi (cos^2 lo - cos^2 hi) / n_phi, in sr; it sums to pi.
    pub fn lambda_sr(&self, patch: PatchIndex) -> f64 {
        let r = &self.rings[self.ring_of(patch).0];
        let (clo, chi) = (
            r.theta_lo_deg.to_radians().cos(),
            r.theta_hi_deg.to_radians().cos(),
        );
        PI * (clo * clo - chi * chi) / r.n_phi as f64
    }

    /// Every patch's projected solid angle, in patch order.
    pub fn lambdas_sr(&self) -> Vec<f64> {
        (0..self.len())
            .map(|i| self.lambda_sr(PatchIndex(i)))
            .collect()
    }

    pub fn solid_angle_sr(&self, patch: PatchIndex) -> f64 {
        let r = &self.rings[self.ring_of(patch).0];
        ring_patch_solid_angle_sr(r.theta_lo_deg, r.theta_hi_deg, r.n_phi)
    }

    /// The patch holding (theta from the side's normal, phi), both in degrees.
    pub fn patch_of_angles(&self, theta_from_normal_deg: f64, phi_deg: f64) -> PatchIndex {
        let r = self
            .rings
            .iter()
            .position(|r| theta_from_normal_deg < r.theta_hi_deg)
            .unwrap_or(self.rings.len() - 1);
        let n = self.rings[r].n_phi;
        let j = ((wrap_phi_deg(phi_deg) * n as f64 / 360.0) + 0.5).floor() as usize % n;
        PatchIndex(self.ring_start[r] + j)
    }

    /// The exit patch a direction on either side falls into.
    pub fn exit_patch(&self, d: &Direction) -> PatchIndex {
        let theta = d.abs_cos_theta().min(1.0).acos().to_degrees();
        self.patch_of_angles(theta, d.y().atan2(d.x()).to_degrees())
    }

    /// The incident patch of a direction pointing towards the source (reflected through the
    /// normal first, so through and mirror land on the diagonal).
    pub fn incident_patch(&self, d: &Direction) -> PatchIndex {
        let theta = d.abs_cos_theta().min(1.0).acos().to_degrees();
        self.patch_of_angles(theta, (-d.y()).atan2(-d.x()).to_degrees())
    }

    /// Centre (theta from the side's normal, phi) of a patch, in degrees: the ring's written
    /// `Theta` and j * 360 / n_phi.
    pub fn centre_angles_deg(&self, patch: PatchIndex) -> (f64, f64) {
        let (r, j) = self.ring_of(patch);
        let ring = &self.rings[r];
        (ring.theta_centre_deg, j as f64 * 360.0 / ring.n_phi as f64)
    }

    /// The exit direction at a patch centre on `side`.
    pub fn exit_centre(&self, patch: PatchIndex, side: crate::geom::Side) -> Direction {
        let (t, p) = self.centre_angles_deg(patch);
        let d = Direction::from_angles_deg(t, p).expect("basis centres are valid angles");
        if side == crate::geom::Side::Back {
            d.flip_side()
        } else {
            d
        }
    }

    /// The incident direction (towards the source) at a patch centre on `side`.
    pub fn incident_centre(&self, patch: PatchIndex, side: crate::geom::Side) -> Direction {
        let e = self.exit_centre(patch, side);
        Direction::from_unit_xyz_unchecked(-e.x(), -e.y(), e.z())
    }

    /// The patch at phi + 180 in the same ring: maps an exit patch to the incident patch of the
    /// reversed path. Reciprocity compares f(o, i) with f(P i, P o), not with the transpose.
    pub fn opposite_patch(&self, patch: PatchIndex) -> PatchIndex {
        let (r, j) = self.ring_of(patch);
        let n = self.rings[r].n_phi;
        // Half a turn is n/2 patches; rings with an odd count (none in the standard bases) round.
        PatchIndex(self.ring_start[r] + (j + (n / 2)) % n)
    }

    /// True when two bases have the same rings (names aside).
    pub fn same_rings(&self, other: &KlemsBasis) -> bool {
        self.rings.len() == other.rings.len()
            && self.rings.iter().zip(&other.rings).all(|(a, b)| {
                a.n_phi == b.n_phi
                    && a.theta_lo_deg == b.theta_lo_deg
                    && a.theta_hi_deg == b.theta_hi_deg
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Side;
    use proptest::prelude::*;

    #[test]
    fn full_basis_matches_the_window_table() {
        let b = KlemsBasis::full();
        assert_eq!(b.len(), 145);
        let expect = [
            0.023864, 0.023323, 0.021916, 0.023622, 0.022385, 0.022385, 0.019685, 0.021916,
            0.017537,
        ];
        for (r, want) in expect.iter().enumerate() {
            let first = b.ring_start[r];
            assert!(
                (b.lambda_sr(PatchIndex(first)) - want).abs() < 5e-7,
                "ring {r}"
            );
        }
        assert_eq!(b.ring_of(PatchIndex(133)), (8, 0));
        assert_eq!(b.ring_of(PatchIndex(144)), (8, 11));
        assert_eq!(b.ring_of(PatchIndex(0)), (0, 0));
    }

    #[test]
    fn half_and_quarter_have_the_2022_patch_counts() {
        assert_eq!(KlemsBasis::half().len(), 77);
        assert_eq!(KlemsBasis::quarter().len(), 41);
    }

    #[test]
    fn lambda_sums_to_pi_and_solid_angle_to_two_pi() {
        for b in [
            KlemsBasis::full(),
            KlemsBasis::half(),
            KlemsBasis::quarter(),
        ] {
            let s: f64 = b.lambdas_sr().iter().sum();
            assert!((s - PI).abs() < 1e-12, "{}", b.name());
            let o: f64 = (0..b.len()).map(|i| b.solid_angle_sr(PatchIndex(i))).sum();
            assert!((o - 2.0 * PI).abs() < 1e-12);
        }
    }

    #[test]
    fn through_and_mirror_of_an_incident_patch_are_on_the_diagonal() {
        let b = KlemsBasis::full();
        for i in 0..b.len() {
            let inc = b.incident_centre(PatchIndex(i), Side::Front);
            assert_eq!(b.incident_patch(&inc), PatchIndex(i));
            assert_eq!(b.exit_patch(&inc.through()), PatchIndex(i));
            assert_eq!(b.exit_patch(&inc.mirror()), PatchIndex(i));
        }
    }

    #[test]
    fn opposite_patch_is_an_involution_within_the_ring() {
        for b in [
            KlemsBasis::full(),
            KlemsBasis::half(),
            KlemsBasis::quarter(),
        ] {
            for i in 0..b.len() {
                let p = b.opposite_patch(PatchIndex(i));
                assert_eq!(b.opposite_patch(p), PatchIndex(i));
                assert_eq!(b.ring_of(p).0, b.ring_of(PatchIndex(i)).0);
            }
        }
        // In ring 1 of the full basis (8 patches), patch 1 (phi 0) faces patch 5 (phi 180).
        assert_eq!(
            KlemsBasis::full().opposite_patch(PatchIndex(1)),
            PatchIndex(5)
        );
    }

    #[test]
    fn custom_rings_are_checked_like_radiance_does() {
        let ring = |lo, hi, n| Ring {
            theta_lo_deg: lo,
            theta_hi_deg: hi,
            theta_centre_deg: 0.0,
            n_phi: n,
        };
        assert!(KlemsBasis::custom("x", vec![ring(0.0, 45.0, 1), ring(45.0, 90.0, 4)]).is_ok());
        assert!(matches!(
            KlemsBasis::custom("x", vec![ring(0.0, 45.0, 1), ring(46.0, 90.0, 4)]),
            Err(BasisError::Gap { ring: 1, .. })
        ));
        assert!(matches!(
            KlemsBasis::custom("x", vec![ring(0.0, 45.0, 1), ring(45.0, 90.0, 1)]),
            Err(BasisError::NPhi { ring: 1, .. })
        ));
        assert!(matches!(
            KlemsBasis::custom("x", vec![ring(0.0, 45.0, 1)]),
            Err(BasisError::NotToGrazing(_))
        ));
    }

    proptest! {
        #[test]
        fn centre_maps_back_to_its_patch(i in 0usize..145) {
            let b = KlemsBasis::full();
            let c = b.exit_centre(PatchIndex(i), Side::Back);
            prop_assert_eq!(b.exit_patch(&c), PatchIndex(i));
        }
    }
}
