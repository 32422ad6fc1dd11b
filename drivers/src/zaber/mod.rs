//! Zaber ASCII protocol motion axes: codec (frames only) and async driver.

pub mod codec;
pub mod driver;

pub use driver::{Zaber, ZaberAxis};
