//! One hemisphere of exit directions on an equal-area raster.
//!
//! A direction maps to the Lambert azimuthal equal-area disk: radius^2 = 1 - |cos theta|, the
//! azimuth kept (Radiance's pabopto2bsdf grid uses the same projection). A regular N x N grid
//! over [-1, 1]^2 then has cells of equal solid angle, 2 pi / (N^2 pi / 4) = 8 / N^2 sr, so
//! integrals are plain sums, and triangles of the disk rasterise with straight scan lines.
//! Cells outside the disk hold values carried out from the rim, so bilinear lookups near
//! grazing need no special case.

use crate::geom::{Direction, Side};
use nalgebra::{Vector2, Vector3};

/// Disk coordinates (u, v) of a direction on its own side.
pub fn to_disk(d: &Direction) -> (f64, f64) {
    to_disk_xyz(&d.vector())
}

/// The same for a unit vector given as components (the hot path of table generation):
/// (x, y) / sin(theta) * sqrt(1 - |z|), and for a unit vector that is (x, y) / sqrt(1 + |z|).
#[inline]
pub fn to_disk_xyz(v: &Vector3<f64>) -> (f64, f64) {
    let k = 1.0 / (1.0 + v.z.abs()).sqrt();
    (v.x * k, v.y * k)
}

/// The direction on `side` at disk point (u, v); points beyond the rim go to the rim.
pub fn from_disk(u: f64, v: f64, side: Side) -> Direction {
    let p = Vector2::new(u, v);
    let (p, rho2) = match p.norm_squared() {
        r2 if r2 > 1.0 => (p.normalize(), 1.0),
        r2 => (p, r2),
    };
    let f = (2.0 - rho2).max(0.0).sqrt();
    let z = side.z_sign() * (1.0 - rho2);
    Direction::from_xyz(p.x * f, p.y * f, z).unwrap_or(Direction::FRONT_NORMAL)
}

/// Values on the raster, row-major (row = v index).
#[derive(Debug, Clone, PartialEq)]
pub struct DiskGrid {
    pub n: usize,
    pub values: Vec<f32>,
}

impl DiskGrid {
    pub fn cell_width(&self) -> f64 {
        2.0 / self.n as f64
    }

    /// Centre of cell (i = column, j = row) in disk coordinates.
    pub fn centre(&self, i: usize, j: usize) -> (f64, f64) {
        let w = self.cell_width();
        (-1.0 + (i as f64 + 0.5) * w, -1.0 + (j as f64 + 0.5) * w)
    }

    pub fn inside(&self, i: usize, j: usize) -> bool {
        let (u, v) = self.centre(i, j);
        u * u + v * v <= 1.0
    }

    /// Solid angle of one cell in sr.
    pub fn cell_solid_angle_sr(&self) -> f64 {
        // The disk (area pi) carries the hemisphere (2 pi sr).
        2.0 * self.cell_width() * self.cell_width()
    }

    /// Bilinear value at disk point (u, v).
    pub fn sample(&self, u: f64, v: f64) -> f64 {
        let n = self.n;
        let x = ((u + 1.0) / self.cell_width() - 0.5).clamp(0.0, (n - 1) as f64);
        let y = ((v + 1.0) / self.cell_width() - 0.5).clamp(0.0, (n - 1) as f64);
        // Both are clamped to >= 0, where truncation is the floor (`f64::floor` is a library
        // call on baseline x86-64, and this is the innermost lookup of every table and tree).
        let (i0, j0) = (x as usize, y as usize);
        let (i1, j1) = ((i0 + 1).min(n - 1), (j0 + 1).min(n - 1));
        let (fx, fy) = (x - i0 as f64, y - j0 as f64);
        let at = |i: usize, j: usize| self.values[j * n + i] as f64;
        (at(i0, j0) * (1.0 - fx) + at(i1, j0) * fx) * (1.0 - fy)
            + (at(i0, j1) * (1.0 - fx) + at(i1, j1) * fx) * fy
    }
}

/// A reading on the disk, as a triangulation vertex: its position and `N` values (a scan's
/// residual in the interpolation scale, the residual, and the reading itself share one
/// triangulation: the positions are the same, and triangulating is most of a fit's time).
#[derive(Debug, Clone, Copy)]
pub(crate) struct DiskSample<const N: usize = 1> {
    pub p: spade::Point2<f64>,
    pub value: [f64; N],
}

impl<const N: usize> spade::HasPosition for DiskSample<N> {
    type Scalar = f64;
    fn position(&self) -> spade::Point2<f64> {
        self.p
    }
}

pub(crate) type DiskTriangulation<const N: usize> = spade::DelaunayTriangulation<DiskSample<N>>;

/// The Delaunay triangulation of disk points (u, v, values); coincident points are averaged
/// first and points with a non-finite value dropped. Bulk loading keeps a million readings in
/// seconds.
pub(crate) fn triangulate<const N: usize>(points: &[(f64, f64, [f64; N])]) -> DiskTriangulation<N> {
    use spade::Triangulation;
    let mut pts: Vec<(f64, f64, [f64; N])> = points
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.iter().all(|v| v.is_finite()))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut merged: Vec<DiskSample<N>> = Vec::with_capacity(pts.len());
    let mut k = 0;
    while k < pts.len() {
        let (u, v) = (pts[k].0, pts[k].1);
        let mut sum = [0.0; N];
        let mut n = 0;
        while k < pts.len() && pts[k].0 == u && pts[k].1 == v {
            for (s, x) in sum.iter_mut().zip(pts[k].2) {
                *s += x;
            }
            n += 1;
            k += 1;
        }
        merged.push(DiskSample {
            p: spade::Point2::new(u, v),
            value: sum.map(|s| s / n as f64),
        });
    }
    spade::DelaunayTriangulation::bulk_load(merged).unwrap_or_default()
}

/// Fills a grid from values at scattered disk points by linear interpolation over their
/// Delaunay triangulation; cells outside the points' hull take the value of the nearest
/// filled cell (a breadth-first dilation, so the result is deterministic).
pub fn rasterise(points: &[(f64, f64, f64)], n: usize) -> DiskGrid {
    let points: Vec<(f64, f64, [f64; 1])> = points.iter().map(|p| (p.0, p.1, [p.2])).collect();
    rasterise_channel(&triangulate(&points), 0, n)
}

/// As [`rasterise`], from value `ch` of an existing triangulation.
pub(crate) fn rasterise_channel<const N: usize>(
    tri: &DiskTriangulation<N>,
    ch: usize,
    n: usize,
) -> DiskGrid {
    use spade::Triangulation;
    let mut grid = DiskGrid {
        n,
        values: vec![0.0; n * n],
    };
    let mut filled = vec![false; n * n];
    let w = grid.cell_width();
    for face in tri.inner_faces() {
        let [a, b, c] = face.vertices();
        let (pa, pb, pc) = (a.position(), b.position(), c.position());
        let (va, vb, vc) = (a.data().value[ch], b.data().value[ch], c.data().value[ch]);
        let det = (pb.x - pa.x) * (pc.y - pa.y) - (pc.x - pa.x) * (pb.y - pa.y);
        if det.abs() < 1e-300 {
            continue;
        }
        let lo_x = pa.x.min(pb.x).min(pc.x);
        let hi_x = pa.x.max(pb.x).max(pc.x);
        let lo_y = pa.y.min(pb.y).min(pc.y);
        let hi_y = pa.y.max(pb.y).max(pc.y);
        let i0 = (((lo_x + 1.0) / w - 0.5).ceil().max(0.0)) as usize;
        let i1 = (((hi_x + 1.0) / w - 0.5).floor().min((n - 1) as f64)) as isize;
        let j0 = (((lo_y + 1.0) / w - 0.5).ceil().max(0.0)) as usize;
        let j1 = (((hi_y + 1.0) / w - 0.5).floor().min((n - 1) as f64)) as isize;
        if i1 < 0 || j1 < 0 {
            continue;
        }
        for j in j0..=j1 as usize {
            for i in i0..=i1 as usize {
                let (x, y) = grid.centre(i, j);
                let l1 = ((pb.x - x) * (pc.y - y) - (pc.x - x) * (pb.y - y)) / det;
                let l2 = ((pc.x - x) * (pa.y - y) - (pa.x - x) * (pc.y - y)) / det;
                let l3 = 1.0 - l1 - l2;
                const EDGE: f64 = -1e-12;
                if l1 >= EDGE && l2 >= EDGE && l3 >= EDGE {
                    grid.values[j * n + i] = (l1 * va + l2 * vb + l3 * vc) as f32;
                    filled[j * n + i] = true;
                }
            }
        }
    }
    // Cells no triangle covers: nearest reading everywhere when nothing at all is covered
    // (one or two readings, or all collinear), else dilation from the covered cells.
    if !filled.iter().any(|&f| f) {
        for j in 0..n {
            for i in 0..n {
                let (x, y) = grid.centre(i, j);
                if let Some(v) = tri.nearest_neighbor(spade::Point2::new(x, y)) {
                    grid.values[j * n + i] = v.data().value[ch] as f32;
                }
            }
        }
        return grid;
    }
    let mut frontier: std::collections::VecDeque<usize> =
        (0..n * n).filter(|&k| filled[k]).collect();
    while let Some(k) = frontier.pop_front() {
        let (i, j) = (k % n, k / n);
        let neighbours = [
            (i.wrapping_sub(1), j),
            (i + 1, j),
            (i, j.wrapping_sub(1)),
            (i, j + 1),
        ];
        for (a, b) in neighbours {
            if a < n && b < n && !filled[b * n + a] {
                filled[b * n + a] = true;
                grid.values[b * n + a] = grid.values[k];
                frontier.push_back(b * n + a);
            }
        }
    }
    grid
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disk_projection_round_trips_and_keeps_the_side() {
        for (t, p) in [
            (0.0, 0.0),
            (10.0, 30.0),
            (45.0, 200.0),
            (89.9, 300.0),
            (120.0, 45.0),
            (179.0, 10.0),
        ] {
            let d = Direction::from_angles_deg(t, p).unwrap();
            let (u, v) = to_disk(&d);
            let back = from_disk(u, v, d.side().unwrap_or(Side::Front));
            assert!(back.angle_to_deg(&d) < 1e-7, "{t} {p}");
        }
        let (u, v) = to_disk(&Direction::from_angles_deg(90.0, 0.0).unwrap());
        assert!((u - 1.0).abs() < 1e-12 && v.abs() < 1e-12);
    }

    #[test]
    fn cells_have_equal_solid_angle() {
        let g = DiskGrid {
            n: 64,
            values: vec![0.0; 64 * 64],
        };
        let inside = (0..64 * 64).filter(|k| g.inside(k % 64, k / 64)).count();
        let total = inside as f64 * g.cell_solid_angle_sr();
        assert!(
            (total / (2.0 * std::f64::consts::PI) - 1.0).abs() < 0.01,
            "{total}"
        );
    }

    #[test]
    fn a_linear_function_rasterises_exactly_inside_the_hull() {
        let mut pts = Vec::new();
        for a in 0..24 {
            for r in 1..=6 {
                let (s, c) = (a as f64 * 15f64.to_radians()).sin_cos();
                let rr = r as f64 / 6.0;
                pts.push((rr * c, rr * s, 1.0 + 2.0 * rr * c - rr * s));
            }
        }
        pts.push((0.0, 0.0, 1.0));
        let g = rasterise(&pts, 32);
        for j in 0..32 {
            for i in 0..32 {
                let (u, v) = g.centre(i, j);
                if u * u + v * v < 0.8 {
                    let want = 1.0 + 2.0 * u - v;
                    assert!((g.values[j * 32 + i] as f64 - want).abs() < 1e-5, "{u} {v}");
                }
            }
        }
        assert!((g.sample(0.1, 0.2) - (1.0 + 0.2 - 0.2)).abs() < 1e-5);
    }

    #[test]
    fn degenerate_point_sets_still_fill_the_grid() {
        let g = rasterise(&[(0.1, 0.1, 3.0)], 8);
        assert!(g.values.iter().all(|&v| v == 3.0));
        let line: Vec<_> = (0..5).map(|k| (k as f64 * 0.1, 0.0, k as f64)).collect();
        let g = rasterise(&line, 8);
        assert!(g.values.iter().all(|v| v.is_finite()));
        let g = rasterise(
            &[
                (0.2, 0.2, 1.0),
                (0.2, 0.2, 3.0),
                (-0.5, 0.1, 5.0),
                (0.0, -0.6, 7.0),
            ],
            8,
        );
        assert!(g.values.iter().all(|v| v.is_finite()));
    }
}
