//! Klems angle bases, the square matrices tabulated on them, and their generation from a
//! fitted interpolant.

mod basis;
mod generate;
mod matrix;

pub use basis::{BasisError, KlemsBasis, KlemsKind, PatchIndex, Ring};
pub(crate) use generate::gauss_legendre;
pub use generate::{KlemsSettings, KlemsStats, generate_klems, patch_quadrature, peak_fractions};
pub use matrix::KlemsMatrix;
