//! An async face on a blocking tty file descriptor (serial port or pseudo-terminal end).
//!
//! A reader thread polls the descriptor with a short timeout and forwards chunks over a channel,
//! so the async side never blocks and needs no `unsafe` (workspace lint). Writes go straight to
//! the descriptor: a tty accepts a command line at once, and the port's own write timeout bounds
//! the rare wait.

use std::io::{self, Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use serialport::{SerialPort, TTYPort};
use tokio::sync::mpsc;

/// How long the reader thread waits in one poll; also how late it notices that it should stop.
const POLL: Duration = Duration::from_millis(10);

enum Chunk {
    Bytes(Vec<u8>),
    Closed(io::Error),
}

/// One open tty, readable with a timeout from async code.
#[derive(Debug)]
pub struct TtyIo {
    writer: TTYPort,
    rx: mpsc::UnboundedReceiver<ChunkMsg>,
    pending: Vec<u8>,
    closed: Option<io::ErrorKind>,
    stop: Arc<AtomicBool>,
}

// Wrapper so the channel type can derive Debug cheaply.
struct ChunkMsg(Chunk);
impl std::fmt::Debug for ChunkMsg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.0 {
            Chunk::Bytes(b) => write!(f, "Bytes({})", b.len()),
            Chunk::Closed(e) => write!(f, "Closed({e})"),
        }
    }
}

impl TtyIo {
    /// Takes over an open port; spawns its reader thread.
    pub fn new(mut port: TTYPort) -> io::Result<Self> {
        port.set_timeout(POLL).map_err(io::Error::from)?;
        let mut reader = port.try_clone_native().map_err(io::Error::from)?;
        reader.set_timeout(POLL).map_err(io::Error::from)?;
        port.set_timeout(Duration::from_secs(2))
            .map_err(io::Error::from)?;
        let (tx, rx) = mpsc::unbounded_channel();
        let stop = Arc::new(AtomicBool::new(false));
        let stop_reader = Arc::clone(&stop);
        std::thread::Builder::new()
            .name("tty-reader".into())
            .spawn(move || {
                let mut buf = [0u8; 512];
                while !stop_reader.load(Ordering::Relaxed) {
                    match reader.read(&mut buf) {
                        Ok(0) => {
                            let _ = tx
                                .send(ChunkMsg(Chunk::Closed(io::ErrorKind::UnexpectedEof.into())));
                            break;
                        }
                        Ok(n) => {
                            if tx.send(ChunkMsg(Chunk::Bytes(buf[..n].to_vec()))).is_err() {
                                break;
                            }
                        }
                        Err(e)
                            if matches!(
                                e.kind(),
                                io::ErrorKind::TimedOut
                                    | io::ErrorKind::Interrupted
                                    | io::ErrorKind::WouldBlock
                            ) => {}
                        Err(e) => {
                            let _ = tx.send(ChunkMsg(Chunk::Closed(e)));
                            break;
                        }
                    }
                }
            })?;
        Ok(TtyIo {
            writer: port,
            rx,
            pending: Vec::new(),
            closed: None,
            stop,
        })
    }

    /// The underlying port, e.g. to set modem lines.
    pub fn port_mut(&mut self) -> &mut TTYPort {
        &mut self.writer
    }

    pub fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        if let Some(kind) = self.closed {
            return Err(io::Error::new(kind, "port closed"));
        }
        self.writer.write_all(bytes)?;
        Ok(())
    }

    pub async fn read_some(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        if self.pending.is_empty() {
            if let Some(kind) = self.closed {
                return closed_result(kind);
            }
            // Try first without a timer: tokio's timers tick in milliseconds, so even a zero
            // timeout would cost up to a tick.
            let next = match self.rx.try_recv() {
                Ok(msg) => Some(msg),
                Err(mpsc::error::TryRecvError::Disconnected) => None,
                Err(mpsc::error::TryRecvError::Empty) if timeout.is_zero() => {
                    return Err(io::ErrorKind::TimedOut.into());
                }
                Err(mpsc::error::TryRecvError::Empty) => {
                    match tokio::time::timeout(timeout, self.rx.recv()).await {
                        Err(_) => return Err(io::ErrorKind::TimedOut.into()),
                        Ok(m) => m,
                    }
                }
            };
            match next {
                None => {
                    self.closed = Some(io::ErrorKind::BrokenPipe);
                    return Ok(0);
                }
                Some(ChunkMsg(Chunk::Closed(e))) => {
                    self.closed = Some(normalise(&e));
                    return Ok(0);
                }
                Some(ChunkMsg(Chunk::Bytes(b))) => self.pending = b,
            }
        }
        let n = buf.len().min(self.pending.len());
        buf[..n].copy_from_slice(&self.pending[..n]);
        self.pending.drain(..n);
        Ok(n)
    }

    pub fn discard_input(&mut self) -> io::Result<Vec<u8>> {
        let mut dropped = std::mem::take(&mut self.pending);
        loop {
            match self.rx.try_recv() {
                Ok(ChunkMsg(Chunk::Bytes(b))) => dropped.extend_from_slice(&b),
                Ok(ChunkMsg(Chunk::Closed(e))) => {
                    self.closed = Some(normalise(&e));
                    break;
                }
                Err(_) => break,
            }
        }
        Ok(dropped)
    }
}

fn closed_result(_kind: io::ErrorKind) -> io::Result<usize> {
    Ok(0)
}

fn normalise(e: &io::Error) -> io::ErrorKind {
    if super::is_disconnect(e) {
        io::ErrorKind::BrokenPipe
    } else {
        e.kind()
    }
}

impl Drop for TtyIo {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}
