//! Solid angles (sr) and projected solid angles (sr, the integral of |cos theta| dOmega) of the
//! cells the two tabulations use: rings of Klems patches, and square cells of a tensor tree.

use std::f64::consts::PI;

/// Solid angle of one of `n_phi` equal patches of the ring theta_lo..theta_hi (deg, 0..=90).
pub fn ring_patch_solid_angle_sr(theta_lo_deg: f64, theta_hi_deg: f64, n_phi: usize) -> f64 {
    2.0 * PI * (theta_lo_deg.to_radians().cos() - theta_hi_deg.to_radians().cos()) / n_phi as f64
}

/// Projected solid angle of a tensor-tree cell of width `w` (a fraction of the unit square):
/// the map is area preserving and the disk (area pi) is the orthographic projection.
pub fn cell_projected_solid_angle_sr(width: f64) -> f64 {
    PI * width * width
}

/// Solid angle of the square cell [a0, a0+w) x [b0, b0+w) of one hemisphere, exactly.
///
/// In each of the four wedges of the concentric map the disk radius r is one square coordinate
/// s (in [-1, 1] units) and phi is linear in the other, t / s; the solid angle element becomes
/// (pi/4) ds dt / sqrt(1 - s^2). Over a rectangle clipped to the wedge |t| <= s the cross-section
/// length L(s) is piecewise linear, and the integral of (alpha + beta s) / sqrt(1 - s^2) is
/// alpha asin(s) - beta sqrt(1 - s^2), so no quadrature (and no trouble with the rim) is needed.
pub fn cell_solid_angle_sr(a0: f64, b0: f64, w: f64) -> f64 {
    let (a_lo, a_hi) = (2.0 * a0 - 1.0, 2.0 * (a0 + w) - 1.0);
    let (b_lo, b_hi) = (2.0 * b0 - 1.0, 2.0 * (b0 + w) - 1.0);
    // (s range, t range) of the rectangle seen from each wedge: right, top, left, bottom.
    let wedges = [
        ((a_lo, a_hi), (b_lo, b_hi)),
        ((b_lo, b_hi), (a_lo, a_hi)),
        ((-a_hi, -a_lo), (b_lo, b_hi)),
        ((-b_hi, -b_lo), (a_lo, a_hi)),
    ];
    wedges
        .iter()
        .map(|&(s, t)| wedge_integral(s, t))
        .sum::<f64>()
        * PI
        / 4.0
}

/// Integral over s in `s_range`, t in `t_range`, |t| <= s, of 1 / sqrt(1 - s^2).
fn wedge_integral((s0, s1): (f64, f64), (t0, t1): (f64, f64)) -> f64 {
    let lo = s0.max(0.0);
    let hi = s1.min(1.0);
    if hi <= lo {
        return 0.0;
    }
    let length = |s: f64| (t1.min(s) - t0.max(-s)).max(0.0);
    let mut cuts = vec![lo, hi];
    cuts.extend([t1, -t0, t0, -t1].into_iter().filter(|&c| c > lo && c < hi));
    cuts.sort_by(f64::total_cmp);
    let antiderivative =
        |alpha: f64, beta: f64, s: f64| alpha * s.asin() - beta * (1.0 - s * s).max(0.0).sqrt();
    cuts.windows(2)
        .filter(|p| p[1] > p[0])
        .map(|p| {
            let (sa, sb) = (p[0], p[1]);
            let (la, lb) = (length(sa), length(sb));
            let beta = (lb - la) / (sb - sa);
            let alpha = la - beta * sa;
            antiderivative(alpha, beta, sb) - antiderivative(alpha, beta, sa)
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::square_to_disk;

    #[test]
    fn the_cells_of_a_grid_add_up_to_the_hemisphere() {
        for n in [1usize, 2, 7, 8, 64] {
            let w = 1.0 / n as f64;
            let mut omega = 0.0;
            let mut proj = 0.0;
            for i in 0..n {
                for j in 0..n {
                    omega += cell_solid_angle_sr(i as f64 * w, j as f64 * w, w);
                    proj += cell_projected_solid_angle_sr(w);
                }
            }
            assert!((proj - PI).abs() < 1e-12);
            assert!((omega - 2.0 * PI).abs() < 1e-9, "n = {n}: {omega}");
        }
    }

    #[test]
    fn a_cell_matches_brute_force_integration() {
        // Midpoint rule on the sphere for an interior cell that straddles a wedge diagonal.
        let (a0, b0, w) = (0.75, 0.75, 0.125);
        let m = 600;
        let mut sum = 0.0;
        for i in 0..m {
            for j in 0..m {
                let (x, y) = square_to_disk(
                    a0 + (i as f64 + 0.5) * w / m as f64,
                    b0 + (j as f64 + 0.5) * w / m as f64,
                );
                sum += 1.0 / (1.0 - x * x - y * y).sqrt();
            }
        }
        let brute = PI * sum * (w / m as f64).powi(2);
        let exact = cell_solid_angle_sr(a0, b0, w);
        assert!((brute / exact - 1.0).abs() < 1e-4, "{brute} vs {exact}");
    }

    #[test]
    fn a_centre_cell_is_nearly_its_projection() {
        let w = 1.0 / 64.0;
        let omega = cell_solid_angle_sr(0.5 - w / 2.0, 0.5 - w / 2.0, w);
        assert!((omega / cell_projected_solid_angle_sr(w) - 1.0).abs() < 1e-3);
    }

    #[test]
    fn ring_patches_add_up_to_the_hemisphere() {
        assert!((ring_patch_solid_angle_sr(0.0, 90.0, 1) - 2.0 * PI).abs() < 1e-12);
    }
}
