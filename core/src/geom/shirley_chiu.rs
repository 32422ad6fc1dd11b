//! The Shirley-Chiu concentric map between the unit square and the unit disk
//! (P. Shirley, K. Chiu, "A low distortion map between disk and square", JGT 2(3), 1997), in the
//! four-wedge form of Radiance `src/common/disk2square.c`. It preserves area: a cell of the
//! square covers the same fraction of the disk. Tensor trees use it on the orthographic
//! projection (x, y) of a hemisphere, so equal cells have equal projected solid angle.

use nalgebra::Vector2;
use std::f64::consts::FRAC_PI_4;

/// Radiance shrinks the disk by this factor before mapping so a point on the rim lands strictly
/// inside [0, 1) and never on the upper edge of the last cell.
const RIM_SHRINK: f64 = 0.999_999_999_999_9;

/// Square (a, b) in [0,1]^2 to disk (x, y) with x^2 + y^2 <= 1.
pub fn square_to_disk(a: f64, b: f64) -> (f64, f64) {
    let a = 2.0 * a - 1.0;
    let b = 2.0 * b - 1.0;
    let (r, phi) = if a > -b {
        if a > b {
            (a, FRAC_PI_4 * (b / a))
        } else {
            (b, FRAC_PI_4 * (2.0 - a / b))
        }
    } else if a < b {
        (-a, FRAC_PI_4 * (4.0 + b / a))
    } else if b != 0.0 {
        (-b, FRAC_PI_4 * (6.0 - a / b))
    } else {
        (0.0, 0.0)
    };
    let (s, c) = phi.sin_cos();
    (r * c, r * s)
}

/// Disk (x, y) to square (a, b) in [0,1)^2. Points outside the disk are mapped as if on its rim.
pub fn disk_to_square(x: f64, y: f64) -> (f64, f64) {
    let r = Vector2::new(x, y).norm().min(1.0) * RIM_SHRINK;
    let mut phi = y.atan2(x);
    if phi < -FRAC_PI_4 {
        phi += 2.0 * std::f64::consts::PI;
    }
    let (a, b) = if phi < FRAC_PI_4 {
        (r, phi * r / FRAC_PI_4)
    } else if phi < 3.0 * FRAC_PI_4 {
        (-(phi - 2.0 * FRAC_PI_4) * r / FRAC_PI_4, r)
    } else if phi < 5.0 * FRAC_PI_4 {
        (-r, (phi - 4.0 * FRAC_PI_4) * -r / FRAC_PI_4)
    } else {
        ((phi - 6.0 * FRAC_PI_4) * r / FRAC_PI_4, -r)
    };
    ((a + 1.0) * 0.5, (b + 1.0) * 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn corners_centre_and_axes() {
        let (x, y) = square_to_disk(0.5, 0.5);
        assert!(x.abs() < 1e-15 && y.abs() < 1e-15);
        // Middle of the right edge is (1, 0); middle of the top edge is (0, 1).
        let (x, y) = square_to_disk(1.0, 0.5);
        assert!((x - 1.0).abs() < 1e-15 && y.abs() < 1e-15);
        let (x, y) = square_to_disk(0.5, 1.0);
        assert!(x.abs() < 1e-15 && (y - 1.0).abs() < 1e-15);
        // A corner goes to the diagonal of the rim.
        let (x, y) = square_to_disk(1.0, 1.0);
        assert!((x - y).abs() < 1e-15 && (x * x + y * y - 1.0).abs() < 1e-12);
        let (a, b) = disk_to_square(0.0, -1.0);
        assert!((a - 0.5).abs() < 1e-12 && b.abs() < 1e-12);
    }

    #[test]
    fn the_rim_stays_inside_the_unit_square() {
        for k in 0..360 {
            let phi = (k as f64).to_radians();
            let (a, b) = disk_to_square(phi.cos(), phi.sin());
            assert!(
                (0.0..1.0).contains(&a) && (0.0..1.0).contains(&b),
                "{k}: {a} {b}"
            );
        }
    }

    #[test]
    fn the_map_preserves_area() {
        // A 16x16 grid of cells: the fraction of a fine disk lattice in each must be 1/256.
        let n = 16usize;
        let mut counts = vec![0usize; n * n];
        let m = 800;
        let mut total = 0usize;
        for i in 0..m {
            for j in 0..m {
                let x = (i as f64 + 0.5) / m as f64 * 2.0 - 1.0;
                let y = (j as f64 + 0.5) / m as f64 * 2.0 - 1.0;
                if x * x + y * y >= 1.0 {
                    continue;
                }
                let (a, b) = disk_to_square(x, y);
                counts[(a * n as f64) as usize * n + (b * n as f64) as usize] += 1;
                total += 1;
            }
        }
        let expected = total as f64 / (n * n) as f64;
        for c in counts {
            assert!(
                (c as f64 - expected).abs() / expected < 0.05,
                "{c} vs {expected}"
            );
        }
    }

    proptest! {
        #[test]
        fn square_disk_square_is_the_identity(a in 0.0f64..1.0, b in 0.0f64..1.0) {
            let (x, y) = square_to_disk(a, b);
            prop_assert!(x * x + y * y <= 1.0 + 1e-12);
            let (a2, b2) = disk_to_square(x, y);
            prop_assert!((a - a2).abs() < 1e-9 && (b - b2).abs() < 1e-9, "{} {} -> {} {}", a, b, a2, b2);
        }

        #[test]
        fn disk_square_disk_is_the_identity(r in 0.0f64..0.999, phi in -3.2f64..3.2) {
            let (x, y) = (r * phi.cos(), r * phi.sin());
            let (a, b) = disk_to_square(x, y);
            let (x2, y2) = square_to_disk(a, b);
            prop_assert!((x - x2).abs() < 1e-9 && (y - y2).abs() < 1e-9);
        }
    }
}
