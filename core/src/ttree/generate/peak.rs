//! Where the peak's flux goes: into the finest exit cells its Gaussian covers (or the cell of
//! its direction for a narrow through peak), made extractable for `aBSDF` on request, with the
//! bounding boxes of those cells up the levels so the builder knows which nodes to split.

use super::build::{Builder, NO_PEAK, PeakBox, PeakCells, boxes_per_side, incident_children};
use super::settings::PeakPlacement;
use crate::fit::Blend;
use crate::geom::{Direction, disk_to_square};
use rayon::prelude::*;

const FWHM_PER_SIGMA: f64 = 2.354_820_045;
/// Peaks up to this FWHM count as a through component (a fabric's openness seen by a beam).
const DELTA_FWHM_RAD: f64 = 3.0 * std::f64::consts::PI / 180.0;

impl Builder<'_> {
    /// The peak cells of every finest incident cell, and their bounding boxes up the levels.
    pub(super) fn place_peaks(&mut self) {
        // The peak follows the incidence at the peak's own (finest) level; each blend is
        // dropped once its cells are placed.
        self.peaks = (0..self.incident_count(self.peak_depth))
            .into_par_iter()
            .map(|i| {
                self.peak_cells(
                    &self
                        .interp
                        .blend(&self.incident_direction(self.peak_depth, i)),
                )
            })
            .collect();
        let n = boxes_per_side(self.peak_depth);
        let finest_boxes: Vec<PeakBox> = self
            .peaks
            .iter()
            .map(|cells| {
                let mut bx = NO_PEAK;
                let w = 1.0 / n as f32;
                for &(c, _) in cells {
                    let (a, bb) = ((c as usize / n) as f32 * w, (c as usize % n) as f32 * w);
                    bx = [
                        bx[0].min(a),
                        bx[1].min(bb),
                        bx[2].max(a + w),
                        bx[3].max(bb + w),
                    ];
                }
                bx
            })
            .collect();
        let mut peak_boxes = vec![finest_boxes];
        for depth in (0..self.peak_depth).rev() {
            let finer = peak_boxes.last().expect("one level");
            let level: Vec<PeakBox> = (0..self.incident_count(depth))
                .map(|i| {
                    let mut bx = NO_PEAK;
                    for ch in incident_children(self.rank, depth, i) {
                        if let Some(p) = finer.get(ch) {
                            bx = [
                                bx[0].min(p[0]),
                                bx[1].min(p[1]),
                                bx[2].max(p[2]),
                                bx[3].max(p[3]),
                            ];
                        }
                    }
                    bx
                })
                .collect();
            peak_boxes.push(level);
        }
        peak_boxes.reverse();
        self.peak_boxes = peak_boxes;
    }

    /// The peak's flux in the finest exit cells for one incident cell.
    fn peak_cells(&self, blend: &Blend) -> PeakCells {
        if blend.peak_fraction <= 0.0 {
            return Box::default();
        }
        let n = boxes_per_side(self.peak_depth);
        let side = self.interp.component.exit_side();
        let cell_of = |d: &Direction| -> u32 {
            let d = if d.side() == Some(side) {
                *d
            } else {
                d.flip_side()
            };
            let (a, b) = disk_to_square(d.x(), d.y());
            let ia = ((a * n as f64) as usize).min(n - 1);
            let ib = ((b * n as f64) as usize).min(n - 1);
            (ia * n + ib) as u32
        };
        let mut fractions: Vec<(u32, f64)> = Vec::new();
        let mut sigma = blend.peak_sigma_rad;
        // A through peak (no wider than 3 degrees, or two cells) is drawn as a delta when it
        // must be extractable: spread over a few cells, some of them fall outside the cells a
        // view ray looks up, and aBSDF renders it as a delta anyway.
        let cell_rad = (std::f64::consts::PI).sqrt() / n as f64;
        if self.settings.peak == PeakPlacement::Extractable
            && sigma * FWHM_PER_SIGMA <= (2.0 * cell_rad).max(DELTA_FWHM_RAD)
        {
            sigma = 0.0;
        }
        if sigma <= 0.0 {
            // A delta. On a cell edge (rank 3 puts it on b = 1/2, where a lookup falls on
            // either side by rounding) it is shared by the two cells.
            let c = cell_of(&blend.specular);
            let d = if blend.specular.side() == Some(side) {
                blend.specular
            } else {
                blend.specular.flip_side()
            };
            let (_, b) = disk_to_square(d.x(), d.y());
            let edge = (b * n as f64).round();
            if (b * n as f64 - edge).abs() < 1e-9 && edge >= 1.0 && edge < n as f64 {
                let a = c as usize / n;
                let (lo, hi) = (a * n + edge as usize - 1, a * n + edge as usize);
                fractions.push((lo as u32, 0.5));
                fractions.push((hi as u32, 0.5));
            } else {
                fractions.push((c, 1.0));
            }
        } else {
            gaussian_points(&blend.specular, sigma, |d, w| {
                let c = cell_of(&d);
                match fractions.iter_mut().find(|e| e.0 == c) {
                    Some(e) => e.1 += w,
                    None => fractions.push((c, w)),
                }
            });
        }
        fractions.sort_by(|a, b| b.1.total_cmp(&a.1));
        if self.settings.peak == PeakPlacement::Extractable {
            fractions = extractable(fractions, n);
        }
        let omega = crate::geom::cell_projected_solid_angle_sr(1.0 / n as f64);
        fractions
            .into_iter()
            .map(|(c, f)| (c, (f * blend.peak_fraction / omega) as f32))
            .collect()
    }

    /// Whether the peak cells of incident box `inc` at `depth` reach into exit box `exit`.
    pub(super) fn has_peak(&self, depth: u8, inc: usize, exit: [usize; 2]) -> bool {
        let p = self.peak_boxes[depth as usize][inc];
        if p[0] > p[2] {
            return false;
        }
        let w = 1.0 / boxes_per_side(depth) as f32;
        let (a0, b0) = (exit[0] as f32 * w, exit[1] as f32 * w);
        p[0] < a0 + w && p[2] > a0 && p[1] < b0 + w && p[3] > b0
    }

    /// Adds the peak's flux to the finest cells of a block (child means, branch order). In
    /// each incident cell, the residual of the peak's cells above the Lambertian level that
    /// Radiance will extract moves to the block's other exit cells of that incidence: so the
    /// extracted through value is the peak's flux alone, and the totals stay.
    pub(super) fn add_peak(&self, coords: &[(usize, usize, usize, usize)], means: &mut [f64]) {
        let n = boxes_per_side(self.peak_depth);
        let mut groups: Vec<(usize, Vec<usize>)> = Vec::new();
        for (c, &(cia, cib, _, _)) in coords.iter().enumerate() {
            if self.is_dead(self.peak_depth, cia) {
                continue;
            }
            let inc = self.inc_index(self.peak_depth, cia, cib);
            match groups.iter_mut().find(|g| g.0 == inc) {
                Some(g) => g.1.push(c),
                None => groups.push((inc, vec![c])),
            }
        }
        for (inc, members) in groups {
            let flux_at = |c: usize| -> f64 {
                let (_, _, cea, ceb) = coords[c];
                let cell = (cea * n + ceb) as u32;
                self.peaks[inc]
                    .iter()
                    .filter(|p| p.0 == cell)
                    .map(|p| f64::from(p.1))
                    .sum()
            };
            let (with, without): (Vec<usize>, Vec<usize>) =
                members.iter().partition(|&&c| flux_at(c) > 0.0);
            if self.relocate_residual && !with.is_empty() && !without.is_empty() {
                let mut excess = 0.0;
                for &c in &with {
                    let e = (means[c] - self.lambertian_per_sr).max(0.0);
                    means[c] -= e;
                    excess += e;
                }
                for &c in &without {
                    means[c] += excess / without.len() as f64;
                }
            }
            for &c in &with {
                means[c] += flux_at(c);
            }
        }
    }
}

/// Points of a 2-D Gaussian of width `sigma` (rad) around `s`, equal weights summing to 1.
pub(super) fn gaussian_points(s: &Direction, sigma: f64, visit: impl FnMut(Direction, f64)) {
    crate::geom::gaussian_points(s, sigma, 12, 16, visit);
}

/// `aBSDF` looks up 29 directions within 2.4 search radii (one radius is about one finest
/// cell) of the through direction; wherever the direction falls in its cell, they hit all 8
/// neighbours of that cell, but not always the cells beyond.
const EXTRACTION_REACH_CELLS: usize = 1;
/// Below this share of the flux in the cells extraction keeps, the peak is a broad lobe.
const EXTRACTABLE_SHARE: f64 = 0.5;

/// Keeps the cells `aBSDF` would class as peak (in descending order, each at least 1/8 of the
/// running mean, within reach of the brightest) and gives them the whole flux.
pub(super) fn extractable(sorted: Vec<(u32, f64)>, n: usize) -> Vec<(u32, f64)> {
    let Some(&(top, _)) = sorted.first() else {
        return sorted;
    };
    let (ta, tb) = ((top as usize / n) as i64, (top as usize % n) as i64);
    let total: f64 = sorted.iter().map(|c| c.1).sum();
    let mut kept: Vec<(u32, f64)> = Vec::new();
    let mut sum = 0.0;
    for &(c, f) in &sorted {
        let (a, b) = ((c as usize / n) as i64, (c as usize % n) as i64);
        let near = (a - ta).unsigned_abs() as usize <= EXTRACTION_REACH_CELLS
            && (b - tb).unsigned_abs() as usize <= EXTRACTION_REACH_CELLS;
        if !near || sum > 8.0 * f * kept.len() as f64 {
            continue;
        }
        kept.push((c, f));
        sum += f;
    }
    if sum < EXTRACTABLE_SHARE * total || sum <= 0.0 {
        return sorted;
    }
    kept.into_iter()
        .map(|(c, f)| (c, f * total / sum))
        .collect()
}
