use super::*;
use proptest::prelude::*;

fn leaf(v: f64) -> Node {
    Node::Leaf {
        log2_res: 0,
        values: vec![v as f32].into(),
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
            values: (0..8).map(|i| i as f32).collect(),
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
            values: (0..8).map(|i| i as f32).collect(),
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
        // Rank 4, root branch of 16 constants: every child has volume 1/16. A tree holds
        // single precision.
        let vals: Vec<f64> = vals.iter().map(|&v| f64::from(v as f32)).collect();
        let t = TensorTree::new(Rank::Four, Node::Branch(vals.iter().map(|&v| leaf(v)).collect())).unwrap();
        let mean = vals.iter().sum::<f64>() / 16.0;
        prop_assert!((t.box_mean(&[0.0; 4], &[1.0; 4]) - mean).abs() < 1e-9);
        prop_assert_eq!(TensorTree::parse(&t.to_text(), Rank::Four).unwrap(), t);
    }
}

#[test]
fn a_constant_tree_totals_its_value_times_pi_at_every_incidence() {
    use crate::geom::Direction;
    for rank in [Rank::Three, Rank::Four] {
        let t = TensorTree::constant(rank, 0.2);
        for (theta, phi) in [
            (0.0, 0.0),
            (30.0, 45.0),
            (60.0, 200.0),
            (85.0, 300.0),
            (150.0, 10.0),
        ] {
            let d = Direction::from_angles_deg(theta, phi).unwrap();
            let total = t.hemispherical_total(&d);
            assert!(
                (total - f64::from(0.2f32) * std::f64::consts::PI).abs() < 1e-12,
                "{rank:?} {theta} {phi}: {total}"
            );
        }
        let n = rank.incident_dims();
        let whole = t.hemispherical_total_over(&[0.0; 2][..n], &[1.0; 2][..n]);
        assert!((whole - f64::from(0.2f32) * std::f64::consts::PI).abs() < 1e-12);
    }
}

#[test]
fn a_tree_with_one_lit_region_totals_its_share_of_the_exit_square() {
    use crate::geom::Direction;
    use std::f64::consts::PI;
    // Rank 4, 16 children: only child 0b1100 (incident lower halves, exit upper halves) is lit,
    // so incidences in the lower incident quarter see a quarter of the exit square at 2 / sr.
    let t = TensorTree::new(
        Rank::Four,
        Node::Branch(
            (0..16)
                .map(|c| leaf(if c == 0b1100 { 2.0 } else { 0.0 }))
                .collect(),
        ),
    )
    .unwrap();
    // The incident square is the reversed projection: phi 45 lands in [0, 1/2)^2, phi 225 not.
    let lit = Direction::from_angles_deg(30.0, 45.0).unwrap();
    let dark = Direction::from_angles_deg(30.0, 225.0).unwrap();
    assert!((t.hemispherical_total(&lit) - 2.0 * PI / 4.0).abs() < 1e-12);
    assert_eq!(t.hemispherical_total(&dark), 0.0);
    assert!((t.hemispherical_total_at(&[0.1, 0.4]) - 2.0 * PI / 4.0).abs() < 1e-12);
    assert_eq!(t.hemispherical_total_at(&[0.6, 0.4]), 0.0);
    // Over incident boxes: the lit quarter, and the whole square (a quarter of it lit).
    assert!((t.hemispherical_total_over(&[0.0, 0.0], &[0.5, 0.5]) - 2.0 * PI / 4.0).abs() < 1e-12);
    assert!((t.hemispherical_total_over(&[0.0, 0.0], &[1.0, 1.0]) - 2.0 * PI / 16.0).abs() < 1e-12);
}

#[test]
fn the_total_is_the_sum_of_value_times_projected_solid_angle_over_the_exit_cells() {
    use crate::geom::cell_projected_solid_angle_sr;
    // Rank 3, one 4 x 4 x 4 grid: each incident row has 16 exit cells of width 1/4.
    let values: Vec<f64> = (0..64).map(|i| ((i * 37) % 11) as f64 * 0.1).collect();
    let t = TensorTree::new(
        Rank::Three,
        Node::Leaf {
            log2_res: 2,
            values: values.iter().map(|&v| v as f32).collect(),
        },
    )
    .unwrap();
    for row in 0..4 {
        let want: f64 = values[row * 16..(row + 1) * 16]
            .iter()
            .map(|&v| f64::from(v as f32))
            .sum::<f64>()
            * cell_projected_solid_angle_sr(0.25);
        let got = t.hemispherical_total_at(&[(row as f64 + 0.5) / 4.0]);
        assert!((got - want).abs() < 1e-12, "row {row}: {got} vs {want}");
    }
}
