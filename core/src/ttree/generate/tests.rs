use super::build::c_order;
use super::peak::extractable;
use crate::ttree::{Node, Rank, TensorTree};

#[test]
fn branch_children_land_in_c_order() {
    // Child 1 is the upper half of dimension 0, the slowest in C order.
    assert_eq!(c_order(0b0001, 4), 8);
    assert_eq!(c_order(0b1000, 4), 1);
    assert_eq!(c_order(0b0011, 3), 6);
    let mut seen: Vec<usize> = (0..16).map(|c| c_order(c, 4)).collect();
    seen.sort();
    assert_eq!(seen, (0..16).collect::<Vec<_>>());
}

#[test]
fn extractable_placement_keeps_the_flux_in_cells_extraction_counts() {
    let n = 64;
    // A core of four cells and a faint ring: the ring goes, the flux stays.
    let mut cells: Vec<(u32, f64)> = Vec::new();
    let at = |a: usize, b: usize| (a * n + b) as u32;
    cells.extend([
        (at(10, 10), 0.3),
        (at(10, 11), 0.25),
        (at(11, 10), 0.2),
        (at(11, 11), 0.15),
    ]);
    cells.extend([
        (at(9, 9), 0.02),
        (at(12, 12), 0.02),
        (at(12, 9), 0.01),
        (at(30, 30), 0.05),
    ]);
    cells.sort_by(|a, b| b.1.total_cmp(&a.1));
    let kept = extractable(cells, n);
    assert_eq!(kept.len(), 4, "{kept:?}");
    assert!((kept.iter().map(|c| c.1).sum::<f64>() - 1.0).abs() < 1e-12);
    // A broad lobe is left as it is.
    let broad: Vec<(u32, f64)> = (0..100).map(|i| (i as u32, 0.01)).collect();
    assert_eq!(extractable(broad.clone(), n), broad);
}

#[test]
fn percentile_cull_merges_flat_blocks_and_keeps_a_peak() {
    use crate::ttree::cull::cull_percentile;
    // k = 2, rank 4: 16 lowest blocks; one holds a spike.
    let mut blocks: Vec<Node> = (0..16)
        .map(|i| Node::Leaf {
            log2_res: 1,
            values: (0..16).map(|j| 0.1 + 1e-4 * ((i + j) % 3) as f32).collect(),
        })
        .collect();
    if let Node::Leaf { values, .. } = &mut blocks[5] {
        values[3] = 50.0;
    }
    let mut t = TensorTree::new(Rank::Four, Node::Branch(blocks)).unwrap();
    let before = t.box_mean(&[0.0; 4], &[1.0; 4]);
    let merged = cull_percentile(&mut t, 2, 90.0);
    assert_eq!(merged, 15);
    // The merged means are single precision, as every value.
    assert!((t.box_mean(&[0.0; 4], &[1.0; 4]) - before).abs() < 1e-7);
    match t.root() {
        Node::Branch(c) => assert!(matches!(&c[5], Node::Leaf { log2_res: 1, .. })),
        other => panic!("{other:?}"),
    }
}
