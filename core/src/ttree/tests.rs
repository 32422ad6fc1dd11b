use super::*;
use proptest::prelude::*;

fn leaf(v: f64) -> Node {
    Node::Leaf {
        log2_res: 0,
        values: vec![v],
    }
}

#[test]
fn child_n_holds_the_upper_half_of_dimension_d_when_bit_d_is_set() {
    let t = TensorTree::new(
        Rank::Three,
        Node::Branch((0..8).map(|n| leaf(n as f64)).collect()),
    )
    .unwrap();
    assert_eq!(t.lookup(&[0.75, 0.25, 0.25]), 1.0); // dim 0 upper -> bit 0
    assert_eq!(t.lookup(&[0.25, 0.75, 0.25]), 2.0);
    assert_eq!(t.lookup(&[0.25, 0.25, 0.75]), 4.0);
    assert_eq!(t.lookup(&[0.75, 0.75, 0.75]), 7.0);
}

#[test]
fn leaf_grids_run_the_last_dimension_fastest() {
    let t = TensorTree::new(
        Rank::Three,
        Node::Leaf {
            log2_res: 1,
            values: (0..8).map(f64::from).collect(),
        },
    )
    .unwrap();
    assert_eq!(t.lookup(&[0.75, 0.25, 0.25]), 4.0); // dim 0 slowest
    assert_eq!(t.lookup(&[0.25, 0.25, 0.75]), 1.0); // last dim fastest
    assert_eq!(t.lookup(&[0.25, 0.75, 0.25]), 2.0);
}

#[test]
fn the_text_grammar_reads_commas_and_writes_back() {
    let text = "{ {1} {2}, {3} {4} {5} {6} {7} {0 1 2 3 4 5 6 7,} }";
    let t = TensorTree::parse(text, Rank::Three).unwrap();
    assert_eq!(t.leaf_and_value_counts(), (8, 15));
    assert_eq!(t.lookup(&[0.99, 0.99, 0.99]), 7.0);
    assert_eq!(TensorTree::parse(&t.to_text(), Rank::Three).unwrap(), t);
    assert_eq!(t.finest_width(), 0.25);
}

#[test]
fn malformed_trees_say_where() {
    let e = TensorTree::parse("{ {1} {2} }", Rank::Three).unwrap_err();
    assert!(e.message.contains("2 children"), "{e}");
    let e = TensorTree::parse("{ 1 2 3 }", Rank::Three).unwrap_err();
    assert!(e.message.contains("3 values"), "{e}");
    let e = TensorTree::parse("{ 1 } x", Rank::Three).unwrap_err();
    assert_eq!(e.offset, 6);
    let e = TensorTree::parse("{ 1 abc }", Rank::Four).unwrap_err();
    assert!(e.message.contains("abc"), "{e}");
    assert!(TensorTree::parse("{ {1} {2}", Rank::Three).is_err());
    assert!(TensorTree::parse("", Rank::Three).is_err());
}

#[test]
fn box_mean_integrates_partial_cells_exactly() {
    // Rank 3 grid 2x2x2 of values 0..8: mean over the lower half of dim 0 is mean(0..4).
    let t = TensorTree::new(
        Rank::Three,
        Node::Leaf {
            log2_res: 1,
            values: (0..8).map(f64::from).collect(),
        },
    )
    .unwrap();
    assert!((t.box_mean(&[0.0, 0.0, 0.0], &[0.5, 1.0, 1.0]) - 1.5).abs() < 1e-12);
    assert!((t.box_mean(&[0.0; 3], &[1.0; 3]) - 3.5).abs() < 1e-12);
    // A box over a quarter of cell 0 and a quarter of cell 4 (dim 0 straddles the middle).
    assert!((t.box_mean(&[0.25, 0.0, 0.0], &[0.75, 0.5, 0.5]) - 2.0).abs() < 1e-12);
}

proptest! {
    #[test]
    fn box_mean_of_the_whole_cube_is_the_volume_weighted_mean(vals in proptest::collection::vec(0.0f64..10.0, 16)) {
        // Rank 4, root branch of 16 constants: every child has volume 1/16.
        let t = TensorTree::new(Rank::Four, Node::Branch(vals.iter().map(|&v| leaf(v)).collect())).unwrap();
        let mean = vals.iter().sum::<f64>() / 16.0;
        prop_assert!((t.box_mean(&[0.0; 4], &[1.0; 4]) - mean).abs() < 1e-9);
        prop_assert_eq!(TensorTree::parse(&t.to_text(), Rank::Four).unwrap(), t);
    }
}
