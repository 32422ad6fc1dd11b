//! Between direction pairs and tree coordinates, as Radiance's `SDqueryTre` maps them.
//!
//! Rank 4: (disk2square(-in.x, -in.y), disk2square(out.x, out.y)). The incident projection is
//! reversed, so the through and mirror directions sit on the diagonal (exit square = incident
//! square). Rank 3: the exit vector is first turned about the normal so that the reversed
//! incident direction points along +x; dimension 0 is 1/2 - sin(theta_in)/2, so 0 is grazing
//! and only [0, 1/2) is used (the upper half is dead).

use super::Rank;
use crate::geom::{Direction, Side, disk_to_square, square_to_disk};
use nalgebra::{Rotation2, Vector2};

/// Radiance keeps rank-3 positions off the live half's upper edge by this much (`FTINY`).
const RANK3_EDGE: f64 = 1e-6;

/// Tree coordinates of a (incident, exit) pair. Only x and y of each vector matter; the caller
/// has put them on the component's sides.
pub fn tree_position(rank: Rank, incident: &Direction, exit: &Direction) -> [f64; 4] {
    match rank {
        Rank::Four => {
            let (a, b) = disk_to_square(-incident.x(), -incident.y());
            let (c, d) = disk_to_square(exit.x(), exit.y());
            [a, b, c, d]
        }
        Rank::Three => {
            let turn = Rotation2::new(-(-incident.y()).atan2(-incident.x()));
            let o = turn * Vector2::new(exit.x(), exit.y());
            let sin_in = incident.x().hypot(incident.y()).min(1.0);
            let (e0, e1) = disk_to_square(o.x, o.y);
            [(0.5 - RANK3_EDGE) - 0.5 * sin_in, e0, e1, 0.0]
        }
    }
}

/// The incident direction at tree position `pos` (its incident coordinates), on `side`.
pub fn incident_from_position(rank: Rank, side: Side, pos: &[f64]) -> Direction {
    let (x, y) = match rank {
        Rank::Four => {
            let (x, y) = square_to_disk(pos[0], pos[1]);
            (-x, -y)
        }
        Rank::Three => (-(1.0 - 2.0 * pos[0]).clamp(0.0, 1.0), 0.0),
    };
    lift(x, y, side)
}

/// The centre of the incident cell of width `width` that holds `incident` (same side): the
/// incidence whose values a tree sampled at cell centres holds for it.
pub fn incident_cell_centre(rank: Rank, incident: &Direction, width: f64) -> Direction {
    let side = incident.side().unwrap_or(Side::Front);
    let pos = tree_position(rank, incident, &incident.through());
    let snap = |x: f64| (((x / width).floor() + 0.5) * width).min(1.0 - 0.5 * width);
    incident_from_position(rank, side, &[snap(pos[0]), snap(pos[1])])
}

/// The exit direction at exit-square position (a, b), on `side` (rank 4, or rank 3 relative to
/// the turned frame).
pub fn exit_from_square(a: f64, b: f64, side: Side) -> Direction {
    let (x, y) = square_to_disk(a, b);
    lift(x, y, side)
}

/// The direction on `side` whose orthographic projection is (x, y) (x^2 + y^2 <= 1).
fn lift(x: f64, y: f64, side: Side) -> Direction {
    let z = side.z_sign() * (1.0 - x * x - y * y).max(0.0).sqrt();
    Direction::from_xyz(x, y, z).unwrap_or(Direction::FRONT_NORMAL)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rank4_through_direction_lies_on_the_diagonal() {
        for (t, p) in [(0.0, 0.0), (30.0, 10.0), (60.0, 200.0), (85.0, 300.0)] {
            let inc = Direction::from_angles_deg(t, p).unwrap();
            let pos = tree_position(Rank::Four, &inc, &inc.through());
            assert!((pos[0] - pos[2]).abs() < 1e-12 && (pos[1] - pos[3]).abs() < 1e-12);
            let back = incident_from_position(Rank::Four, Side::Front, &pos);
            assert!(back.angle_to_deg(&inc) < 1e-6);
        }
    }

    #[test]
    fn rank3_puts_the_through_peak_on_plus_x_at_sin_theta() {
        let inc = Direction::from_angles_deg(40.0, 123.0).unwrap();
        let pos = tree_position(Rank::Three, &inc, &inc.mirror());
        let (x, y) = square_to_disk(pos[1], pos[2]);
        assert!((x - 40f64.to_radians().sin()).abs() < 1e-9 && y.abs() < 1e-9);
        assert!((pos[0] - (0.5 - RANK3_EDGE - 0.5 * 40f64.to_radians().sin())).abs() < 1e-12);
        // Grazing incidence is dimension-0 coordinate ~0, the normal ~1/2.
        let graz = Direction::from_angles_deg(89.999, 0.0).unwrap();
        assert!(tree_position(Rank::Three, &graz, &graz.mirror())[0] < 1e-6);
        let d = incident_from_position(Rank::Three, Side::Back, &[0.25, 0.0]);
        assert!((d.theta_deg() - 150.0).abs() < 1e-9);
    }
}
