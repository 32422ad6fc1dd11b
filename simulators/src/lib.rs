//! gonio-sim: simulated instruments that speak the same bytes as the real ones, on the far end of
//! pseudo-terminals, and virtual samples whose BSDF is known exactly.

// `DeviceFault` (gonio-drivers) carries device, command and raw reply; it is returned at most once
// per serial exchange, so its size costs nothing.
#![allow(clippy::result_large_err)]

pub mod clock;
pub mod fault;
pub mod keithley6485;
pub mod lab;
pub mod ls100;
pub mod noise;
pub mod p9710;
pub mod port;
pub mod t10a;
pub mod virtual_sample;
pub mod zaber;

pub use clock::SimClock;
pub use fault::Fault;
pub use port::{Response, SimDevice, SimPort};
