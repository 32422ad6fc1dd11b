//! Konica Minolta LS-100 / LS-110 luminance meter: codec (frames only) and async driver.

pub mod codec;
pub mod driver;

pub use driver::Ls100;
