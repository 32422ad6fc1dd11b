//! Pseudo-terminal pairs: the simulators hold the master end, drivers open the slave path exactly as
//! they would open `/dev/ttyUSB0` (serialport-rs `examples/pseudo_terminal.rs`, `TTYPort::pair()`).
//! Ptys do not enforce baud, parity or stop bits and have no modem lines; tests of those settings
//! read them back from termios instead (reference/instruments.md 4.5).

use std::io;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serialport::{SerialPort, TTYPort};

use super::{Transport, TtyIo};

/// The master end of a pty pair, as an async transport, plus the slave's path.
#[derive(Debug)]
pub struct PtyPair {
    master: TtyIo,
    // Held open so the master never sees EIO between two openings of the slave by a driver.
    _slave: TTYPort,
    slave_path: PathBuf,
}

/// Opens a fresh pty pair.
pub fn open_pty_pair() -> io::Result<PtyPair> {
    let (master, slave) = TTYPort::pair().map_err(io::Error::from)?;
    let slave_path = slave
        .name()
        .map(PathBuf::from)
        .ok_or_else(|| io::Error::other("pty slave has no name"))?;
    Ok(PtyPair {
        master: TtyIo::new(master)?,
        _slave: slave,
        slave_path,
    })
}

impl PtyPair {
    /// The path a driver opens.
    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }
}

impl Transport for PtyPair {
    async fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.master.write_all(bytes)
    }

    async fn read_some(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        self.master.read_some(buf, timeout).await
    }

    async fn discard_input(&mut self) -> io::Result<Vec<u8>> {
        self.master.discard_input()
    }
}
