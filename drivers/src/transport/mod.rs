//! Byte transports: the link between a driver and one instrument. A transport moves bytes and knows
//! time only as a read timeout; framing belongs to the codecs, retries to the drivers.
//! Design: docs/ARCHITECTURE.md (drivers); the trait follows stphnt/zproto `src/backend.rs` in spirit.

pub mod pty;
pub mod recording;
pub mod replay;
pub mod serial;
pub mod transcript;
mod tty;

use std::future::Future;
use std::io;
use std::time::Duration;

pub use pty::{PtyPair, open_pty_pair};
pub use recording::Recording;
pub use replay::{Replay, ReplayError, ReplayFault, ReplayMode};
pub use serial::{FlowControl, Parity, PortSettings, SerialTransport};
pub use transcript::{Direction, Event, Header, Transcript, TranscriptError};
pub use tty::TtyIo;

/// A byte link to one instrument: serial port, pty end, [`Recording`] or [`Replay`].
pub trait Transport: Send {
    /// Sends every byte or fails; a lost port is `BrokenPipe` (or the OS error that says so).
    fn write_all(&mut self, bytes: &[u8]) -> impl Future<Output = io::Result<()>> + Send;
    /// Waits at most `timeout`: running out is `ErrorKind::TimedOut`; `Ok(0)` means the port closed.
    fn read_some(
        &mut self,
        buf: &mut [u8],
        timeout: Duration,
    ) -> impl Future<Output = io::Result<usize>> + Send;
    /// Drops whatever has arrived and not been read yet and returns it (for the log and the
    /// transcript). Bytes still in flight are the caller's concern: drivers also wait for a quiet
    /// period, see [`drain_until_quiet`].
    fn discard_input(&mut self) -> impl Future<Output = io::Result<Vec<u8>>> + Send;
    /// Opens the port again after a disconnect (same path, same settings). Transports that cannot
    /// say `Unsupported`.
    fn reopen(&mut self) -> impl Future<Output = io::Result<()>> + Send {
        async {
            Err(io::Error::new(
                io::ErrorKind::Unsupported,
                "this transport cannot reopen",
            ))
        }
    }
}

/// Discards buffered input, then keeps reading until nothing arrives for `quiet`; returns all the
/// bytes dropped. A stale reply still in flight when a command is due is dropped here rather than
/// taken for the answer (reference/instruments.md section 5, "Stale buffered data").
pub async fn drain_until_quiet<T: Transport + ?Sized>(
    t: &mut T,
    quiet: Duration,
) -> io::Result<Vec<u8>> {
    let mut dropped = t.discard_input().await?;
    let mut buf = [0u8; 256];
    // Bounded: a device that never stops talking cannot keep us here forever.
    for _ in 0..64 {
        match t.read_some(&mut buf, quiet).await {
            Ok(0) => {
                return Err(io::Error::new(
                    io::ErrorKind::BrokenPipe,
                    "port closed while draining",
                ));
            }
            Ok(n) => dropped.extend_from_slice(&buf[..n]),
            Err(e) if e.kind() == io::ErrorKind::TimedOut => return Ok(dropped),
            Err(e) => return Err(e),
        }
    }
    Ok(dropped)
}

/// Whether an I/O error means the link is gone (as opposed to a slow device).
pub fn is_disconnect(e: &io::Error) -> bool {
    use io::ErrorKind::*;
    matches!(e.kind(), BrokenPipe | UnexpectedEof | ConnectionReset | ConnectionAborted | NotConnected)
        || e.raw_os_error() == Some(5) // EIO: a pty whose other end closed, a USB adapter unplugged
        || e.raw_os_error() == Some(19) // ENODEV
        || e.raw_os_error() == Some(6) // ENXIO
}
