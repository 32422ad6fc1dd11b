//! A transport wrapper that writes every chunk that crosses it to a transcript (JSON Lines, see
//! [`super::transcript`]) and passes it on unchanged. Bytes dropped by an input flush are recorded
//! as received too: they did arrive, and a replay must offer them to be flushed again.

use std::io::{self, Write};
use std::time::{Duration, Instant};

use super::Transport;
use super::transcript::{Direction, Event, Header};

/// Wraps any transport; every chunk is a line in `sink`, flushed as it is written.
pub struct Recording<T> {
    inner: T,
    sink: Box<dyn Write + Send>,
    start: Instant,
}

impl<T> std::fmt::Debug for Recording<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording").finish_non_exhaustive()
    }
}

impl<T: Transport> Recording<T> {
    /// Writes the header line at once, so even an aborted session leaves a readable file.
    pub fn new(inner: T, header: &Header, mut sink: Box<dyn Write + Send>) -> io::Result<Self> {
        let line = serde_json::to_string(header).map_err(io::Error::other)?;
        writeln!(sink, "{line}")?;
        sink.flush()?;
        Ok(Recording {
            inner,
            sink,
            start: Instant::now(),
        })
    }

    pub fn into_inner(self) -> T {
        self.inner
    }

    pub fn inner_mut(&mut self) -> &mut T {
        &mut self.inner
    }

    fn record(&mut self, dir: Direction, bytes: &[u8]) -> io::Result<()> {
        let t_ms = u64::try_from(self.start.elapsed().as_millis()).unwrap_or(u64::MAX);
        let line = Event {
            t_ms,
            dir,
            bytes: bytes.to_vec(),
        }
        .to_line();
        writeln!(self.sink, "{line}")?;
        self.sink.flush()
    }
}

impl<T: Transport> Transport for Recording<T> {
    async fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.inner.write_all(bytes).await?;
        self.record(Direction::Tx, bytes)
    }

    async fn read_some(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        let n = self.inner.read_some(buf, timeout).await?;
        if n > 0 {
            self.record(Direction::Rx, &buf[..n])?;
        }
        Ok(n)
    }

    async fn discard_input(&mut self) -> io::Result<Vec<u8>> {
        let dropped = self.inner.discard_input().await?;
        if !dropped.is_empty() {
            self.record(Direction::Rx, &dropped)?;
        }
        Ok(dropped)
    }

    async fn reopen(&mut self) -> io::Result<()> {
        self.inner.reopen().await
    }
}

/// An in-memory sink whose bytes stay readable after the recording is dropped (tests, fixtures).
#[derive(Debug, Clone, Default)]
pub struct SharedSink(pub std::sync::Arc<std::sync::Mutex<Vec<u8>>>);

impl SharedSink {
    pub fn text(&self) -> String {
        let bytes = self.0.lock().map(|b| b.clone()).unwrap_or_default();
        String::from_utf8_lossy(&bytes).into_owned()
    }
}

impl Write for SharedSink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0
            .lock()
            .map_err(|_| io::Error::other("sink poisoned"))?
            .extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}
