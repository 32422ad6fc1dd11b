//! Klems angle bases and the square matrices tabulated on them.

mod basis;
mod matrix;

pub use basis::{KlemsBasis, KlemsKind, PatchIndex, Ring};
pub use matrix::KlemsMatrix;
