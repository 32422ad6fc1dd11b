//! The model of one incident direction's scan: its specular peak, and everything else (the
//! residual) on the equal-area raster in an asinh scale.
//!
//! asinh(f / 2 f0) is linear near zero, where the noise floor f0 makes readings scatter around
//! zero and even go negative, and logarithmic far above it, so interpolation keeps a 1:10^7
//! range. Interpolating in it never exceeds linear interpolation of positive values (sinh is
//! convex there), so it does not create energy.

use super::grid::{DiskGrid, DiskTriangulation, rasterise_channel, to_disk, triangulate};
use super::peak::{Peak, PeakSettings, fit_peak};
use crate::component::Component;
use crate::geom::Direction;

/// The scale of the asinh transform, 1/sr.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale {
    /// The noise floor of the readings, 1/sr.
    pub floor: f64,
    /// Interpolate in asinh(f / 2 floor) rather than in f itself.
    pub asinh: bool,
}

impl Scale {
    pub fn forward(&self, f: f64) -> f64 {
        if self.asinh {
            (f / (2.0 * self.floor)).asinh()
        } else {
            f
        }
    }
    pub fn back(&self, h: f64) -> f64 {
        if self.asinh {
            2.0 * self.floor * h.sinh()
        } else {
            h
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ScanModel {
    pub incident: Direction,
    pub peak: Option<Peak>,
    /// asinh-scaled residual BSDF on the scan's exit side.
    pub residual: DiskGrid,
    /// Integral of the residual x |cos theta| over the exit hemisphere.
    pub residual_total: f64,
    /// The scan's total integrated straight from its readings (trapezoids over their Delaunay
    /// triangles), for comparison with the model.
    pub measured_total: f64,
    pub points: usize,
}

/// The specular direction of an incident direction for a component.
pub fn specular(component: Component, incident: &Direction) -> Direction {
    if component.is_transmission() {
        incident.through()
    } else {
        incident.mirror()
    }
}

impl ScanModel {
    /// Residual BSDF at an exit direction (1/sr).
    pub fn residual_at(&self, scale: Scale, exit: &Direction) -> f64 {
        let (u, v) = to_disk(exit);
        scale.back(self.residual.sample(u, v))
    }

    /// Peak plus residual at an exit direction.
    pub fn value_at(&self, component: Component, scale: Scale, exit: &Direction) -> f64 {
        let peak = self.peak.map_or(0.0, |p| {
            let s = specular(component, &self.incident);
            p.value_per_sr(&s, s.angle_to_deg(exit).to_radians())
        });
        peak + self.residual_at(scale, exit)
    }

    pub fn total(&self) -> f64 {
        self.residual_total + self.peak.map_or(0.0, |p| p.fraction)
    }
}

/// Integral of (back-transformed grid) x |cos theta| over the hemisphere.
pub fn grid_total(grid: &DiskGrid, scale: Scale) -> f64 {
    let n = grid.n;
    let mut sum = 0.0;
    for j in 0..n {
        for i in 0..n {
            let (u, v) = grid.centre(i, j);
            let r2 = u * u + v * v;
            if r2 <= 1.0 {
                sum += scale.back(grid.values[j * n + i] as f64) * (1.0 - r2);
            }
        }
    }
    sum * grid.cell_solid_angle_sr()
}

/// Builds the model of one scan from its readings (exit direction, BSDF).
pub fn build_scan(
    component: Component,
    incident: Direction,
    readings: &[(Direction, f64)],
    scale: Scale,
    grid_n: usize,
    peak: &PeakSettings,
) -> ScanModel {
    build_scan_triangulated(component, incident, readings, scale, grid_n, peak).0
}

/// As [`build_scan`], with the readings' triangulation (per vertex: the residual in the
/// interpolation scale, the residual, the reading), which the uncertainty is estimated on.
pub(crate) fn build_scan_triangulated(
    component: Component,
    incident: Direction,
    readings: &[(Direction, f64)],
    scale: Scale,
    grid_n: usize,
    peak: &PeakSettings,
) -> (ScanModel, DiskTriangulation<3>) {
    let s = specular(component, &incident);
    let fitted = fit_peak(&s, readings, scale.floor, peak);
    let core_rad = fitted.map_or(0.0, |p| 3.0 * p.sigma_rad);
    // Per reading: the residual in the interpolation scale, the residual, the reading.
    let mut pts: Vec<(f64, f64, [f64; 3])> = Vec::with_capacity(readings.len());
    for (d, v) in readings {
        let (u, w) = to_disk(d);
        let residual = match fitted {
            // Inside the peak's core the difference is the noise of a huge value: the local
            // background stands in for it.
            Some(p) if d.angle_to_deg(&s).to_radians() < core_rad => p.background_per_sr,
            Some(p) => v - p.value_per_sr(&s, d.angle_to_deg(&s).to_radians()),
            None => *v,
        };
        pts.push((u, w, [scale.forward(residual), residual, *v]));
    }
    let tri = triangulate(&pts);
    let mut residual = rasterise_channel(&tri, 0, grid_n);
    let mut residual_total = grid_total(&residual, scale);
    // Interpolating in the asinh (near-log) scale keeps the range but bends smooth lobes
    // below their readings (a Gaussian's log is a parabola, and chords lie under it): the shape
    // comes from the raster, the flux from the readings' own piecewise-linear integral.
    let linear_total = triangulation_total(&tri, 1);
    if scale.asinh && residual_total > 0.0 && linear_total > 0.0 {
        let k = linear_total / residual_total;
        if (0.5..2.0).contains(&k) {
            for h in residual.values.iter_mut() {
                *h = scale.forward(k * scale.back(*h as f64)) as f32;
            }
            residual_total = grid_total(&residual, scale);
        }
    }
    let model = ScanModel {
        incident,
        peak: fitted,
        residual,
        residual_total,
        measured_total: triangulation_total(&tri, 2),
        points: readings.len(),
    };
    (model, tri)
}

/// Integral of BSDF x |cos theta| over the readings' Delaunay triangles in the equal-area disk:
/// the BSDF linear between readings, |cos theta| = 1 - u^2 - v^2 exact (a cubic on each
/// triangle, integrated exactly by Radon's 7-point degree-5 rule); nothing beyond their hull.
pub fn trapezoid_total(readings: &[(Direction, f64)]) -> f64 {
    let pts: Vec<(f64, f64, [f64; 1])> = readings
        .iter()
        .map(|(d, v)| {
            let (u, w) = to_disk(d);
            (u, w, [*v])
        })
        .collect();
    triangulation_total(&triangulate(&pts), 0)
}

/// As [`trapezoid_total`], for value `ch` of an existing triangulation.
pub(crate) fn triangulation_total<const N: usize>(tri: &DiskTriangulation<N>, ch: usize) -> f64 {
    use spade::Triangulation;
    let r15 = 15f64.sqrt();
    let (a1, b1, w1) = (
        (6.0 - r15) / 21.0,
        (9.0 + 2.0 * r15) / 21.0,
        (155.0 - r15) / 1200.0,
    );
    let (a2, b2, w2) = (
        (6.0 + r15) / 21.0,
        (9.0 - 2.0 * r15) / 21.0,
        (155.0 + r15) / 1200.0,
    );
    let rule: [(f64, f64, f64, f64); 7] = [
        (1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0, 9.0 / 40.0),
        (a1, a1, b1, w1),
        (a1, b1, a1, w1),
        (b1, a1, a1, w1),
        (a2, a2, b2, w2),
        (a2, b2, a2, w2),
        (b2, a2, a2, w2),
    ];
    tri.inner_faces()
        .map(|f| {
            let [a, b, c] = f.vertices();
            let (pa, pb, pc) = (a.position(), b.position(), c.position());
            let (fa, fb, fc) = (a.data().value[ch], b.data().value[ch], c.data().value[ch]);
            let area = 0.5 * ((pb.x - pa.x) * (pc.y - pa.y) - (pc.x - pa.x) * (pb.y - pa.y)).abs();
            let mean: f64 = rule
                .iter()
                .map(|&(l1, l2, l3, w)| {
                    let (u, v) = (
                        l1 * pa.x + l2 * pb.x + l3 * pc.x,
                        l1 * pa.y + l2 * pb.y + l3 * pc.y,
                    );
                    w * (l1 * fa + l2 * fb + l3 * fc) * (1.0 - u * u - v * v)
                })
                .sum();
            // dOmega = 2 dA on the equal-area disk.
            2.0 * area * mean
        })
        .sum()
}
