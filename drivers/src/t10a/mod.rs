//! Konica Minolta T-10A illuminance meter: codec (frames only) and async driver.

pub mod codec;
pub mod driver;

pub use driver::T10a;
