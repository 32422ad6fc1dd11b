//! Radiance tensor trees (variable-resolution BSDFs; G. Ward, "Computing and applying
//! variable-resolution data for bidirectional scattering distribution functions", 2011;
//! Radiance `src/common/bsdf_t.c`, `src/util/rttree_reduce.c`).
//!
//! A tree of rank 4 covers (incident x, incident y, exit x, exit y) over [0,1)^4, each pair the
//! Shirley-Chiu square of a hemisphere's orthographic projection; rank 3 covers (incident
//! sin theta, exit x, exit y) for isotropic samples. A branch has 2^rank children; child n holds
//! the upper half of dimension d exactly when bit d of n is set (dimension 0 is the least
//! significant bit). A leaf is a dense grid of 2^(rank L) values over its box, in C order: the
//! first dimension varies slowest, the last fastest. The two orders differ; both are pinned by
//! tests. Values are BSDF in 1/sr; a cell of width w (in each exit dimension) has projected
//! solid angle pi w^2.

mod coords;
pub mod cull;
pub mod generate;
mod text;
mod total;

pub use coords::{exit_from_square, incident_cell_centre, incident_from_position, tree_position};
pub use generate::{PeakPlacement, TreeSettings, TreeStats, generate_tree, tree_document};
pub use text::TreeParseError;

/// 3 for isotropic (TensorTree3), 4 for anisotropic (TensorTree4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Rank {
    Three,
    Four,
}

impl Rank {
    pub fn dims(self) -> usize {
        match self {
            Rank::Three => 3,
            Rank::Four => 4,
        }
    }
    /// Number of incident dimensions (1 or 2); the last two are always the exit square.
    pub fn incident_dims(self) -> usize {
        self.dims() - 2
    }
    pub fn children(self) -> usize {
        1 << self.dims()
    }
}

/// A node of the tree.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    /// 2^rank children in bit order (see the module doc).
    Branch(Vec<Node>),
    /// A dense grid of 2^(rank * log2_res) values, C order.
    Leaf { log2_res: u8, values: Values },
}

/// A leaf's values, in single precision as Radiance holds them (half the memory; a part in
/// 10^7 is far below any total a tree is held to). One value, what most leaves of a large
/// tree hold, is kept in the node itself rather than in an allocation of its own.
pub type Values = smallvec::SmallVec<[f32; 1]>;

/// What [`TensorTree::lookup_cell`] finds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellHit {
    pub value: f64,
    pub width: f64,
    pub id: u64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TensorTree {
    rank: Rank,
    root: Node,
}

/// A structural defect of a tree built in code.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TreeError {
    #[error("a branch at depth {depth} has {found} children, rank {rank} needs {want}")]
    Children {
        depth: usize,
        found: usize,
        want: usize,
        rank: usize,
    },
    #[error("a leaf at depth {depth} has {found} values, which is not 2^({rank} L) for any L")]
    LeafSize {
        depth: usize,
        found: usize,
        rank: usize,
    },
}

impl TensorTree {
    pub fn new(rank: Rank, root: Node) -> Result<Self, TreeError> {
        check_node(&root, rank, 0)?;
        Ok(TensorTree { rank, root })
    }

    /// A tree that is one constant.
    pub fn constant(rank: Rank, value_per_sr: f64) -> Self {
        TensorTree {
            rank,
            root: Node::Leaf {
                log2_res: 0,
                values: smallvec::smallvec![value_per_sr as f32],
            },
        }
    }

    pub fn rank(&self) -> Rank {
        self.rank
    }
    pub fn root(&self) -> &Node {
        &self.root
    }
    /// For changing values in place (the structure must stay what [`TensorTree::new`] checks).
    pub(crate) fn root_mut(&mut self) -> &mut Node {
        &mut self.root
    }

    /// The value at a position in [0,1)^rank (nearest leaf cell, as Radiance looks it up).
    pub fn lookup(&self, pos: &[f64]) -> f64 {
        self.lookup_cell(pos).value
    }

    /// The leaf cell holding a position: its value, its width (fraction of the unit interval)
    /// and an identity shared by all positions in that cell (what Radiance's tie-breaking
    /// jitter tells apart: two lookups with one identity are one cell).
    pub fn lookup_cell(&self, pos: &[f64]) -> CellHit {
        let d = self.rank.dims();
        let mut p = [0.0f64; 4];
        for i in 0..d {
            p[i] = pos[i].clamp(0.0, 1.0 - f64::EPSILON);
        }
        let mut node = &self.root;
        let mut width = 1.0;
        let mut id: u64 = 1;
        loop {
            match node {
                Node::Branch(children) => {
                    let mut n = 0;
                    for (i, x) in p.iter_mut().enumerate().take(d) {
                        *x *= 2.0;
                        if *x >= 1.0 {
                            n |= 1 << i;
                            *x -= 1.0;
                        }
                    }
                    width *= 0.5;
                    id = id.wrapping_mul(0x100000001b3).wrapping_add(n as u64 + 1);
                    node = &children[n];
                }
                Node::Leaf { log2_res, values } => {
                    let res = 1usize << log2_res;
                    let mut idx = 0;
                    for x in p.iter().take(d) {
                        idx = idx * res + ((x * res as f64) as usize).min(res - 1);
                    }
                    return CellHit {
                        value: f64::from(values[idx]),
                        width: width / res as f64,
                        id: id
                            .wrapping_mul(0x100000001b3)
                            .wrapping_add(1000 + idx as u64),
                    };
                }
            }
        }
    }

    /// Mean value over the box [lo, hi) (coordinates in [0,1]), weighting each cell by its
    /// overlap with the box: the exact integral of the piecewise-constant tree over the box,
    /// divided by the box volume. Zero for an empty box.
    pub fn box_mean(&self, lo: &[f64], hi: &[f64]) -> f64 {
        let d = self.rank.dims();
        let vol: f64 = (0..d)
            .map(|i| (hi[i].min(1.0) - lo[i].max(0.0)).max(0.0))
            .product();
        if vol <= 0.0 {
            return 0.0;
        }
        let mut cell_lo = [0.0; 4];
        let mut cell_hi = [1.0; 4];
        box_integral(&self.root, d, &mut cell_lo, &mut cell_hi, lo, hi) / vol
    }

    /// Width of the smallest cell, as a fraction of the unit interval.
    pub fn finest_width(&self) -> f64 {
        fn go(n: &Node, w: f64) -> f64 {
            match n {
                Node::Branch(c) => c
                    .iter()
                    .map(|c| go(c, w * 0.5))
                    .fold(f64::INFINITY, f64::min),
                Node::Leaf { log2_res, .. } => w / (1u64 << log2_res) as f64,
            }
        }
        go(&self.root, 1.0)
    }

    /// Every stored value, in text order (walked, not collected: a large tree's values in
    /// f64 would be twice the tree).
    pub fn values(&self) -> impl Iterator<Item = f64> + '_ {
        let mut stack = vec![&self.root];
        std::iter::from_fn(move || {
            while let Some(n) = stack.pop() {
                match n {
                    Node::Branch(c) => stack.extend(c.iter().rev()),
                    Node::Leaf { values, .. } => return Some(values),
                }
            }
            None
        })
        .flat_map(|v| v.iter().map(|&x| f64::from(x)))
    }

    /// Number of leaves (constant hypercubes or grids) and of stored values.
    pub fn leaf_and_value_counts(&self) -> (usize, usize) {
        fn go(n: &Node) -> (usize, usize) {
            match n {
                Node::Branch(c) => c.iter().map(go).fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1)),
                Node::Leaf { values, .. } => (1, values.len()),
            }
        }
        go(&self.root)
    }
}

fn check_node(n: &Node, rank: Rank, depth: usize) -> Result<(), TreeError> {
    match n {
        Node::Branch(c) => {
            if c.len() != rank.children() {
                return Err(TreeError::Children {
                    depth,
                    found: c.len(),
                    want: rank.children(),
                    rank: rank.dims(),
                });
            }
            c.iter().try_for_each(|c| check_node(c, rank, depth + 1))
        }
        Node::Leaf { log2_res, values } => {
            let want = 1usize
                .checked_shl(rank.dims() as u32 * *log2_res as u32)
                .unwrap_or(0);
            if values.len() != want {
                return Err(TreeError::LeafSize {
                    depth,
                    found: values.len(),
                    rank: rank.dims(),
                });
            }
            Ok(())
        }
    }
}

/// Integral of the tree over the intersection of the node's cell and the box.
fn box_integral(
    n: &Node,
    d: usize,
    cell_lo: &mut [f64; 4],
    cell_hi: &mut [f64; 4],
    lo: &[f64],
    hi: &[f64],
) -> f64 {
    for i in 0..d {
        if cell_hi[i] <= lo[i] || cell_lo[i] >= hi[i] {
            return 0.0;
        }
    }
    match n {
        Node::Branch(children) => {
            let (saved_lo, saved_hi) = (*cell_lo, *cell_hi);
            let mut sum = 0.0;
            for (c, child) in children.iter().enumerate() {
                for i in 0..d {
                    let mid = 0.5 * (saved_lo[i] + saved_hi[i]);
                    if c & (1 << i) != 0 {
                        cell_lo[i] = mid;
                        cell_hi[i] = saved_hi[i];
                    } else {
                        cell_lo[i] = saved_lo[i];
                        cell_hi[i] = mid;
                    }
                }
                sum += box_integral(child, d, cell_lo, cell_hi, lo, hi);
            }
            *cell_lo = saved_lo;
            *cell_hi = saved_hi;
            sum
        }
        Node::Leaf { log2_res, values } => {
            let res = 1usize << log2_res;
            // Per dimension: the overlap length of each grid index with the box.
            let mut ranges: [(usize, Vec<f64>); 4] = Default::default();
            for i in 0..d {
                let w = (cell_hi[i] - cell_lo[i]) / res as f64;
                let a = lo[i].max(cell_lo[i]);
                let b = hi[i].min(cell_hi[i]);
                let first = (((a - cell_lo[i]) / w).floor() as usize).min(res - 1);
                let last = ((((b - cell_lo[i]) / w).ceil() as usize).max(first + 1)).min(res);
                let weights = (first..last)
                    .map(|k| {
                        let c0 = cell_lo[i] + k as f64 * w;
                        ((c0 + w).min(b) - c0.max(a)).max(0.0)
                    })
                    .collect();
                ranges[i] = (first, weights);
            }
            let mut sum = 0.0;
            let mut idx = [0usize; 4];
            loop {
                let mut flat = 0;
                let mut weight = 1.0;
                for i in 0..d {
                    flat = flat * res + ranges[i].0 + idx[i];
                    weight *= ranges[i].1[idx[i]];
                }
                sum += weight * f64::from(values[flat]);
                // Odometer over the overlapping indices.
                let mut i = d;
                loop {
                    if i == 0 {
                        return sum;
                    }
                    i -= 1;
                    idx[i] += 1;
                    if idx[i] < ranges[i].1.len() {
                        break;
                    }
                    idx[i] = 0;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests;
