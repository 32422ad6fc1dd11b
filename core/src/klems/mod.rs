//! Klems angle bases, the square matrices tabulated on them, and their generation from a
//! fitted interpolant.

mod basis;
mod generate;
mod matrix;

pub use basis::{BasisError, KlemsBasis, KlemsKind, PatchIndex, Ring};
#[cfg(test)]
pub(crate) use generate::generate_test_points;
pub use generate::{KlemsSettings, KlemsStats, generate_klems};
pub use matrix::KlemsMatrix;
