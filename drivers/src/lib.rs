//! gonio-drivers: byte transports (serial port, pseudo-terminal, recording, replay) and the
//! protocols of the lab's instruments, as pure codecs wrapped by async drivers.

pub mod exchange;
pub mod fault;
pub mod transport;

pub use fault::{DeviceFault, DeviceName, FrameError};
