//! Keithley 6485 picoammeter over RS-232 (SCPI): codec (frames only) and async driver.

pub mod codec;
pub mod driver;

pub use driver::Keithley6485;
