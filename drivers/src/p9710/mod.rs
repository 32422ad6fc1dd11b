//! Gigahertz-Optik P-9710 optometer: codec (frames only) and async driver.

pub mod codec;
pub mod driver;

pub use driver::P9710;
