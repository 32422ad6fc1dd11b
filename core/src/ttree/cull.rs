//! Merging flat regions the way `rttree_reduce -t pct` does (Radiance `src/util/rttree_reduce.c`).
//!
//! The variation of a node is sqrt((max - min) / (sqrt(mean) + 0.03)). A 300-bin histogram
//! (0 to 4) of it over the lowest blocks (2^rank finest values) gives the threshold at the
//! `pct`-th percentile; then, from the root down, a node whose variation is within the
//! threshold becomes its mean. On an adaptive tree, a region already merged stands for all
//! the lowest blocks it covers, each of variation zero.

use super::{Node, TensorTree};

const BINS: usize = 300;
const HISTOGRAM_MAX: f64 = 4.0;

fn measure(min: f64, max: f64, mean: f64) -> f64 {
    ((max - min) / (mean.max(0.0).sqrt() + 0.03))
        .max(0.0)
        .sqrt()
}

/// (min, max, mean) of a node's values (the mean of the children's means, i.e. the box mean).
fn stats(n: &Node) -> (f64, f64, f64) {
    match n {
        Node::Leaf { values, .. } => {
            let values = values.iter().map(|&v| f64::from(v));
            let min = values.clone().fold(f64::INFINITY, f64::min);
            let max = values.clone().fold(f64::NEG_INFINITY, f64::max);
            let n = values.len().max(1) as f64;
            (min, max, values.sum::<f64>() / n)
        }
        Node::Branch(children) => {
            let s: Vec<_> = children.iter().map(stats).collect();
            (
                s.iter().map(|x| x.0).fold(f64::INFINITY, f64::min),
                s.iter().map(|x| x.1).fold(f64::NEG_INFINITY, f64::max),
                s.iter().map(|x| x.2).sum::<f64>() / s.len().max(1) as f64,
            )
        }
    }
}

/// Adds the lowest blocks under `n` (at `depth`, finest level `k`) to the histogram.
fn histogram(n: &Node, depth: u32, k: u32, dims: u32, hist: &mut [f64; BINS]) {
    let bin = |m: f64| ((m / HISTOGRAM_MAX * BINS as f64) as usize).min(BINS - 1);
    match n {
        Node::Branch(children) => {
            for c in children {
                histogram(c, depth + 1, k, dims, hist);
            }
        }
        Node::Leaf { log2_res, values } => {
            let l = *log2_res as u32;
            if l == 0 || depth + l < k {
                // Flat over blocks: every lowest block below it varies by zero.
                let blocks = 2f64.powi((dims * k.saturating_sub(1).saturating_sub(depth)) as i32);
                let s = stats(n);
                hist[bin(measure(s.0, s.1, s.2))] += blocks.max(1.0);
            } else if l == 1 {
                let s = stats(n);
                hist[bin(measure(s.0, s.1, s.2))] += 1.0;
            } else {
                // A bigger grid: count it as one block of its own spread.
                let _ = values;
                let s = stats(n);
                hist[bin(measure(s.0, s.1, s.2))] += 1.0;
            }
        }
    }
}

fn trim(n: &mut Node, threshold: f64, merged: &mut usize) {
    let (min, max, mean) = stats(n);
    if measure(min, max, mean) <= threshold {
        if !matches!(n, Node::Leaf { log2_res: 0, .. }) {
            *merged += 1;
            *n = Node::Leaf {
                log2_res: 0,
                values: smallvec::smallvec![mean as f32],
            };
        }
        return;
    }
    if let Node::Branch(children) = n {
        for c in children {
            trim(c, threshold, merged);
        }
    }
}

/// The threshold `rttree_reduce` would pick for `pct` on this tree of finest level `k`.
pub fn percentile_threshold(tree: &TensorTree, k: u8, pct: f64) -> f64 {
    let mut hist = [0.0; BINS];
    histogram(
        tree.root(),
        0,
        k as u32,
        tree.rank().dims() as u32,
        &mut hist,
    );
    let total: f64 = hist.iter().sum();
    let want = total * pct.clamp(0.0, 100.0) / 100.0;
    let mut cum = 0.0;
    for (i, h) in hist.iter().enumerate() {
        cum += h;
        if cum >= want {
            // The bin's upper edge: pct % of the blocks lie at or below it.
            return (i + 1) as f64 * HISTOGRAM_MAX / BINS as f64;
        }
    }
    HISTOGRAM_MAX
}

/// Merges every node whose variation is within the `pct`-th percentile threshold; returns how
/// many nodes were merged.
pub fn cull_percentile(tree: &mut TensorTree, k: u8, pct: f64) -> usize {
    let threshold = percentile_threshold(tree, k, pct);
    let mut merged = 0;
    trim(&mut tree.root, threshold, &mut merged);
    merged
}
