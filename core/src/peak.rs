//! Through (peak) extraction as Radiance's `aBSDF` material does it (`src/rt/m_bsdf.c`,
//! `compute_through`), so a file can be judged before it is rendered.
//!
//! For a view ray, 29 exit directions around the exact through direction are looked up (the
//! through direction, offsets of its x and y by 0.6, 1.2, 1.8 and 2.4 search radii along the
//! axes and 0.6 to 1.8 on the diagonals; the radius is the square root of the component's
//! smallest projected solid angle). In descending order of value, a cell counts as peak while
//! it is of the finest size (projected solid angle within 1.5x the smallest) and at least 1/8
//! of the running mean of the peak values; the others are surround. No through component is
//! extracted when the brightest cell is surround, when the surround's solid angle is below a
//! fifth of the peak's, or when the peak's flux less the diffuse part is below 0.0005.
//! Source: Radiance 5.4, `src/rt/m_bsdf.c`, `compute_through` (the lookups, the two rules and
//! the three refusals above). How gonio's trees fare under it is measured in
//! `docs/BENCHMARKS.md` ("Tensor trees against the truth").

use crate::component::Component;
use crate::geom::{Direction, Side, cell_projected_solid_angle_sr};
use crate::klems::KlemsMatrix;
use crate::ttree::{Rank, TensorTree, tree_position};
use crate::xml::{BsdfDocument, ScatteringData};
use nalgebra::Vector3;
use serde::Serialize;

/// Offsets (in search radii) of the 29 exit samples around the through direction.
const AXIS_STEPS: [f64; 4] = [0.6, 1.2, 1.8, 2.4];
const DIAGONAL_STEPS: [f64; 3] = [0.6, 1.2, 1.8];
/// A cell is of the finest size when its projected solid angle is within this of the smallest.
const FINEST_FACTOR: f64 = 1.5;
/// A peak value must be at least 1/8 of the running peak mean.
const PEAK_CONTRAST: f64 = 8.0;
/// The surround must cover at least this share of the peak's solid angle.
const MIN_SURROUND_SHARE: f64 = 0.2;
/// Smallest through transmittance `aBSDF` keeps.
const MIN_THROUGH: f64 = 0.0005;
/// Radiance extracts the smallest value as a Lambertian part when it lies in this range (1/sr).
const LAMBERTIAN_RANGE: (f64, f64) = (0.01 / std::f64::consts::PI, 1.5 / std::f64::consts::PI);

/// One transmission component as the renderer sees it.
#[derive(Debug, Clone, Copy)]
pub enum ComponentView<'a> {
    Klems(&'a KlemsMatrix),
    Tree(&'a TensorTree),
}

/// A looked-up cell: its value (1/sr), projected solid angle (sr) and identity.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cell {
    value: f64,
    proj_sa: f64,
    id: u64,
}

impl ComponentView<'_> {
    /// The view of a document's block for a component (Visible band).
    pub fn of(doc: &BsdfDocument, c: Component) -> Option<ComponentView<'_>> {
        match &doc.block("Visible", c)?.data {
            ScatteringData::Klems(m) => Some(ComponentView::Klems(m)),
            ScatteringData::Tree(t) => Some(ComponentView::Tree(t)),
            ScatteringData::Incomplete { .. } => None,
        }
    }

    fn lookup(&self, incident: &Direction, exit: &Direction) -> Cell {
        match self {
            ComponentView::Klems(m) => {
                let i = m.incident_basis().incident_patch(incident);
                let o = m.exit_basis().exit_patch(exit);
                Cell {
                    value: m.get(o, i),
                    proj_sa: m.exit_basis().lambda_sr(o),
                    id: (i.0 as u64) << 32 | o.0 as u64,
                }
            }
            ComponentView::Tree(t) => {
                let hit = t.lookup_cell(&tree_position(t.rank(), incident, exit));
                Cell {
                    value: hit.value,
                    proj_sa: cell_projected_solid_angle_sr(hit.width),
                    id: hit.id,
                }
            }
        }
    }

    /// The incidence whose values the file holds for light arriving along `incident`: the
    /// centre of its finest incident cell (tree) or of its incident patch (Klems). A generator
    /// that samples cell centres puts that incidence's through value there.
    pub fn sampled_incidence(&self, incident: &Direction) -> Direction {
        let side = incident.side().unwrap_or(Side::Front);
        match self {
            ComponentView::Klems(m) => m
                .incident_basis()
                .incident_centre(m.incident_basis().incident_patch(incident), side),
            ComponentView::Tree(t) => {
                crate::ttree::incident_cell_centre(t.rank(), incident, t.finest_width())
            }
        }
    }

    /// The smallest projected solid angle of any cell (sr).
    pub fn min_proj_sa(&self) -> f64 {
        match self {
            ComponentView::Klems(m) => m
                .exit_basis()
                .lambdas_sr()
                .into_iter()
                .fold(f64::INFINITY, f64::min),
            ComponentView::Tree(t) => cell_projected_solid_angle_sr(t.finest_width()),
        }
    }

    /// The Lambertian part Radiance extracts on load (a transmittance or reflectance).
    pub fn lambertian(&self) -> f64 {
        let min = match self {
            ComponentView::Klems(m) => m
                .values_per_sr()
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min),
            ComponentView::Tree(t) => live_min(t),
        };
        let in_range = match self {
            ComponentView::Klems(_) => min > LAMBERTIAN_RANGE.0,
            ComponentView::Tree(_) => min >= LAMBERTIAN_RANGE.0 && min < LAMBERTIAN_RANGE.1,
        };
        if in_range {
            min * std::f64::consts::PI
        } else {
            0.0
        }
    }
}

/// The smallest value of a tree (rank 3: in the live half of dimension 0 only).
fn live_min(t: &TensorTree) -> f64 {
    use crate::ttree::Node;
    fn go(n: &Node, rank: Rank, lo0: f64, w: f64) -> f64 {
        if rank == Rank::Three && lo0 >= 0.5 {
            return f64::INFINITY;
        }
        match n {
            Node::Branch(c) => c
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    go(
                        c,
                        rank,
                        lo0 + if k & 1 != 0 { 0.5 * w } else { 0.0 },
                        0.5 * w,
                    )
                })
                .fold(f64::INFINITY, f64::min),
            Node::Leaf { log2_res, values } => {
                let res = 1usize << log2_res;
                let per_row = values.len() / res;
                values
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| {
                        rank == Rank::Four || lo0 + ((i / per_row) as f64) * w / (res as f64) < 0.5
                    })
                    .map(|(_, v)| f64::from(*v))
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }
    go(t.root(), t.rank(), 0.0, 1.0)
}

/// Why no through component is extracted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NoThrough {
    /// The brightest cell around the through direction is not of the finest size, or all 29
    /// looked-up values are zero.
    BrightestIsSurround,
    /// The surround covers less than a fifth of the peak's solid angle.
    TooLittleSurround,
    /// The peak's flux, less the diffuse part, is below 0.0005.
    BelowThreshold,
}

/// What `aBSDF` makes of one incidence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Through {
    pub incident_theta_deg: f64,
    pub incident_phi_deg: f64,
    /// The extracted through transmittance, if any.
    pub through: Option<f64>,
    /// The peak's flux less the diffuse part, extracted or not.
    pub peak_flux: f64,
    /// BTDF of the surround less the diffuse part (1/sr).
    pub surround_per_sr: f64,
    pub peak_cells: usize,
    pub peak_proj_sa_sr: f64,
    pub surround_proj_sa_sr: f64,
    pub missed: Option<NoThrough>,
}

/// The 29 exit directions `aBSDF` looks up for a view ray whose through direction is `t`.
pub fn search_directions(t: &Direction, radius: f64) -> Vec<Direction> {
    let mut offsets = vec![(0.0, 0.0)];
    for s in AXIS_STEPS {
        offsets.extend([(s, 0.0), (-s, 0.0), (0.0, s), (0.0, -s)]);
    }
    for s in DIAGONAL_STEPS {
        offsets.extend([(s, s), (-s, s), (s, -s), (-s, -s)]);
    }
    offsets
        .into_iter()
        .filter_map(|(dx, dy)| {
            Direction::from_vector(t.vector() + Vector3::new(dx, dy, 0.0) * radius)
                .filter(|d| d.side() == t.side())
        })
        .collect()
}

/// Emulates `compute_through` for light arriving along `incident` (towards the source, on the
/// component's incident side).
pub fn analyse_through(view: &ComponentView, incident: &Direction) -> Through {
    let min_psa = view.min_proj_sa();
    let radius = min_psa.sqrt();
    let lamb = view.lambertian();
    let through_dir = incident.through();
    let mut cells: Vec<Cell> = search_directions(&through_dir, radius)
        .iter()
        .map(|o| view.lookup(incident, o))
        .collect();
    // Radiance's lookups carry a tiny position-dependent factor, so equal values of two cells
    // still sort apart and each cell's samples sit together; sorting by the cell's identity
    // among equal values does the same.
    cells.sort_by(|a, b| b.value.total_cmp(&a.value).then(a.id.cmp(&b.id)));
    let (mut vpeak, mut opeak, mut npeak, mut sum_peak) = (0.0, 0.0, 0usize, 0.0);
    let (mut vsurr, mut osurr) = (0.0, 0.0);
    let mut previous: Option<u64> = None;
    let mut missed = None;
    for (k, c) in cells.iter().enumerate() {
        if previous == Some(c.id) {
            continue;
        }
        previous = Some(c.id);
        let surround = c.proj_sa > FINEST_FACTOR * min_psa
            || (npeak > 0 && sum_peak > PEAK_CONTRAST * c.value * npeak as f64)
            || c.value <= 0.0;
        if surround {
            if k == 0 {
                missed = Some(NoThrough::BrightestIsSurround);
                break;
            }
            vsurr += c.value * c.proj_sa;
            osurr += c.proj_sa;
        } else {
            vpeak += c.value * c.proj_sa;
            opeak += c.proj_sa;
            npeak += 1;
            sum_peak += c.value;
        }
    }
    let pi = std::f64::consts::PI;
    let peak_flux = (vpeak - opeak * lamb / pi).max(0.0);
    let surround_per_sr = if osurr > 0.0 {
        (vsurr / osurr - lamb / pi).max(0.0)
    } else {
        0.0
    };
    if missed.is_none() && osurr < MIN_SURROUND_SHARE * opeak {
        missed = Some(NoThrough::TooLittleSurround);
    }
    if missed.is_none() && peak_flux < MIN_THROUGH {
        missed = Some(NoThrough::BelowThreshold);
    }
    Through {
        incident_theta_deg: incident.theta_deg(),
        incident_phi_deg: incident.phi_deg(),
        through: if missed.is_none() {
            Some(peak_flux)
        } else {
            None
        },
        peak_flux,
        surround_per_sr,
        peak_cells: npeak,
        peak_proj_sa_sr: opeak,
        surround_proj_sa_sr: osurr,
        missed,
    }
}

/// The transmission component `aBSDF` uses for light arriving on `side` (falling back to the
/// other direction's, as Radiance does).
pub fn transmission_for(doc: &BsdfDocument, side: Side) -> Option<(Component, ComponentView<'_>)> {
    let want = Component::from_sides(side, side.opposite());
    ComponentView::of(doc, want)
        .map(|v| (want, v))
        .or_else(|| ComponentView::of(doc, want.reciprocal()).map(|v| (want.reciprocal(), v)))
}

/// Resolution advice for a sample: which k, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Recommendation {
    pub purpose: Purpose,
    /// Klems when `None`; otherwise the tensor tree's k.
    pub log2_res: Option<u8>,
    pub reason: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Purpose {
    /// Glare with the through component extracted (sun discs seen through the fabric).
    GlareWithPeak,
    /// Glare without extraction: the peak must be resolved by the cells themselves.
    GlareWithoutPeak,
    /// Annual daylight illuminance: totals and the broad distribution matter.
    AnnualIlluminance,
}

/// Angular width (rad) of a finest cell of a 2^k tree at normal incidence: sqrt(pi / 4^k).
pub fn cell_angle_rad(log2_res: u8) -> f64 {
    cell_projected_solid_angle_sr(1.0 / (1u64 << log2_res) as f64).sqrt()
}

const FWHM_PER_SIGMA: f64 = 2.354_820_045;

/// Advice from a sample's peak: `fraction` is its largest direct-direct fraction and
/// `sigma_rad` the peak's intrinsic width (0 for a delta, like the openness of a fabric).
pub fn recommend(purpose: Purpose, fraction: f64, sigma_rad: f64) -> Recommendation {
    let fwhm_deg = sigma_rad * FWHM_PER_SIGMA * 180.0 / std::f64::consts::PI;
    let deg = |k: u8| cell_angle_rad(k).to_degrees();
    if fraction < MIN_THROUGH {
        return Recommendation {
            purpose,
            log2_res: if purpose == Purpose::AnnualIlluminance {
                None
            } else {
                Some(5)
            },
            reason: format!(
                "no through component (largest direct-direct fraction {fraction:.5} is below \
                 Radiance's 0.0005): {}",
                if purpose == Purpose::AnnualIlluminance {
                    "Klems Full resolves the scattered light".to_string()
                } else {
                    format!(
                        "k = 5 ({:.1} deg cells) resolves the scattered light",
                        deg(5)
                    )
                }
            ),
        };
    }
    match purpose {
        Purpose::AnnualIlluminance => Recommendation {
            purpose,
            log2_res: None,
            reason: format!(
                "annual illuminance integrates over Klems patches (0.017-0.024 sr); gonio puts \
                 the direct-direct fraction ({fraction:.4}) into the patches the peak covers, so \
                 Klems Full keeps every total; use a k = 6 tree only for the direct-sun \
                 coefficient of a five-phase run"
            ),
        },
        Purpose::GlareWithPeak => {
            // The smallest k from 5 whose cells still hold the peak's core: extraction needs
            // the peak in finest cells, not resolved by them.
            let k = (5..=7).find(|&k| deg(k) >= fwhm_deg).unwrap_or(7);
            Recommendation {
                purpose,
                log2_res: Some(k),
                reason: format!(
                    "through component {fraction:.4} with FWHM {fwhm_deg:.2} deg: at k = {k} a \
                     cell is {:.2} deg, the peak sits in finest cells that stand out from their \
                     surround, so aBSDF extracts it (gonio places its flux where extraction \
                     counts it); finer trees only grow the file",
                    deg(k)
                ),
            }
        }
        Purpose::GlareWithoutPeak => {
            // Without extraction the cells themselves must draw the peak: two cells per FWHM.
            let k = (3..=9).find(|&k| deg(k) <= 0.5 * fwhm_deg);
            match k {
                Some(k) => Recommendation {
                    purpose,
                    log2_res: Some(k),
                    reason: format!(
                        "through component {fraction:.4} with FWHM {fwhm_deg:.2} deg: k = {k} \
                         gives {:.2} deg cells, two per FWHM, so the peak is drawn by the tree",
                        deg(k)
                    ),
                },
                None => Recommendation {
                    purpose,
                    log2_res: Some(9),
                    reason: format!(
                        "through component {fraction:.4} too narrow ({fwhm_deg:.2} deg FWHM) \
                         for two cells per FWHM even at k = 9 ({:.2} deg cells); no tree draws \
                         it: render with peak extraction (aBSDF) instead, or accept a peak \
                         drawn by one or two cells",
                        deg(9)
                    ),
                },
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::disk_to_square;
    use crate::ttree::Node;

    /// A dense rank-4 tree of 2^k cells per side from a function of the four cell indices.
    fn dense_tree(k: u8, f: impl Fn([usize; 4]) -> f64) -> TensorTree {
        let n = 1usize << k;
        let mut values = Vec::with_capacity(n.pow(4));
        for a in 0..n {
            for b in 0..n {
                for c in 0..n {
                    for d in 0..n {
                        values.push(f([a, b, c, d]) as f32);
                    }
                }
            }
        }
        TensorTree::new(
            Rank::Four,
            Node::Leaf {
                log2_res: k,
                values: values.into(),
            },
        )
        .unwrap()
    }

    /// A diffuse transmission of 0.1 plus a through peak of `through` in the diagonal cell.
    fn fabric_tree(k: u8, through: f64) -> TensorTree {
        diffuse_and_peak(k, 0.1, through)
    }

    fn diffuse_and_peak(k: u8, diffuse: f64, through: f64) -> TensorTree {
        let omega = cell_projected_solid_angle_sr(1.0 / (1 << k) as f64);
        let peak = |on: bool| if on { through / omega } else { 0.0 };
        dense_tree(k, |[a, b, c, d]| {
            diffuse / std::f64::consts::PI + peak((a, b) == (c, d))
        })
    }

    #[test]
    fn a_peak_in_one_finest_cell_is_extracted_with_its_flux() {
        let t = fabric_tree(5, 0.05);
        let view = ComponentView::Tree(&t);
        // Values are single precision: a part in 10^7.
        assert!((view.lambertian() - 0.1).abs() < 1e-7);
        for (theta, phi) in [(0.0, 0.0), (20.0, 30.0), (45.0, 200.0), (60.0, 300.0)] {
            let inc = Direction::from_angles_deg(theta, phi).unwrap();
            let r = analyse_through(&view, &inc);
            let through = r.through.unwrap_or_else(|| panic!("{theta} {phi}: {r:?}"));
            assert!((through - 0.05).abs() < 1e-7, "{through}");
            assert_eq!(r.peak_cells, 1);
            assert!(r.surround_per_sr < 1e-9, "{}", r.surround_per_sr);
        }
    }

    #[test]
    fn a_faint_or_absent_peak_is_not_extracted() {
        let inc = Direction::from_angles_deg(10.0, 0.0).unwrap();
        // Stands out 16x from a dim surround, but carries less than 0.05 %.
        let t = diffuse_and_peak(5, 0.02, 0.0003);
        assert_eq!(
            analyse_through(&ComponentView::Tree(&t), &inc).missed,
            Some(NoThrough::BelowThreshold)
        );
        // Within 8x of its neighbours, they count as peak too: no surround is left.
        let t = fabric_tree(5, 0.0003);
        assert_eq!(
            analyse_through(&ComponentView::Tree(&t), &inc).missed,
            Some(NoThrough::TooLittleSurround)
        );
        let flat = fabric_tree(5, 0.0);
        assert!(
            analyse_through(&ComponentView::Tree(&flat), &inc)
                .through
                .is_none()
        );
    }

    #[test]
    fn a_peak_in_a_coarse_cell_is_surround() {
        // Finest cells exist somewhere (one corner branch), but the peak sits in a coarse leaf.
        let fine = fabric_tree(1, 0.0);
        let mut children: Vec<Node> = (0..16)
            .map(|_| Node::Leaf {
                log2_res: 0,
                values: vec![5.0].into(),
            })
            .collect();
        children[15] = fine.root().clone();
        let t = TensorTree::new(Rank::Four, Node::Branch(children)).unwrap();
        let inc = Direction::from_angles_deg(5.0, 0.0).unwrap();
        let r = analyse_through(&ComponentView::Tree(&t), &inc);
        assert_eq!(r.missed, Some(NoThrough::BrightestIsSurround));
    }

    #[test]
    fn the_search_pattern_has_29_directions_around_the_through_direction() {
        let t = Direction::from_angles_deg(150.0, 20.0).unwrap();
        let d = search_directions(&t, 0.01);
        assert_eq!(d.len(), 29);
        assert_eq!(d[0], t);
        assert!(
            d.iter()
                .all(|x| x.angle_to_deg(&t) < 2.0 && x.side() == t.side())
        );
        let (a, b) = disk_to_square(t.x(), t.y());
        assert!((0.0..1.0).contains(&a) && (0.0..1.0).contains(&b));
    }

    #[test]
    fn recommendations_follow_the_peak_width() {
        let glare = recommend(Purpose::GlareWithPeak, 0.05, 0.0);
        assert_eq!(glare.log2_res, Some(5));
        let sharp = recommend(Purpose::GlareWithoutPeak, 0.05, 0.5f64.to_radians());
        // FWHM 1.18 deg: two cells per FWHM need cells of 0.59 deg or less, k = 8 (0.40 deg).
        assert_eq!(sharp.log2_res, Some(8), "{}", sharp.reason);
        assert_eq!(
            recommend(Purpose::GlareWithoutPeak, 0.05, 0.0).log2_res,
            Some(9)
        );
        assert_eq!(
            recommend(Purpose::AnnualIlluminance, 0.05, 0.0).log2_res,
            None
        );
        assert!(
            recommend(Purpose::GlareWithPeak, 0.0001, 0.0)
                .reason
                .contains("no through")
        );
    }
}
