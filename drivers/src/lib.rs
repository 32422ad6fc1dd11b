//! gonio-drivers: byte transports (serial port, pseudo-terminal, recording, replay) and the
//! protocols of the lab's instruments, as pure codecs wrapped by async drivers.

// `DeviceFault` carries the device, the command and the raw reply so a fault explains itself; it
// is returned at most once per serial exchange (milliseconds), so its size costs nothing.
#![allow(clippy::result_large_err)]

pub mod exchange;
pub mod fault;
pub mod gonio;
pub mod instrument;
pub mod keithley6485;
pub mod ls100;
pub mod p9710;
pub mod photocurrent;
pub mod t10a;
pub mod transport;
pub mod zaber;

pub use fault::{DeviceFault, DeviceName, FrameError};
