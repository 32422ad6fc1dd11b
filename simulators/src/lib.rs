//! gonio-sim: simulated instruments that speak the same bytes as the real ones, on the far end of
//! pseudo-terminals, and virtual samples whose BSDF is known exactly.

pub mod clock;
pub mod fault;
pub mod keithley6485;
pub mod ls100;
pub mod noise;
pub mod p9710;
pub mod port;
pub mod t10a;
pub mod zaber;

pub use clock::SimClock;
pub use fault::Fault;
pub use port::{Response, SimDevice, SimPort};
