//! One request/reply exchange with an instrument, the policy every driver shares: flush stale input
//! (discard, then wait for a quiet period), send, read frames under one overall deadline (never a
//! per-byte timeout, which trickling bytes keep alive), skip unsolicited frames, retry only
//! idempotent queries, reopen the port after a disconnect.
//! Source: reference/instruments.md section 5 (fault table and retry policy).

use std::time::Duration;

use tokio::time::Instant;

use crate::fault::{DeviceCode, DeviceFault, DeviceName, FrameError, printable};
use crate::transport::{Transport, drain_until_quiet, is_disconnect};

/// Time limits of one device's exchanges.
#[derive(Debug, Clone, PartialEq)]
pub struct ExchangeTiming {
    /// Longest wait for a whole reply after the request is written.
    pub reply_timeout: Duration,
    /// Input must stay silent this long before a request is sent.
    pub quiet: Duration,
    /// Extra attempts for an idempotent query after a lost or damaged reply.
    pub retries: u32,
    /// Attempts to reopen the port after a disconnect, `reopen_backoff` apart.
    pub reopen_attempts: u32,
    pub reopen_backoff: Duration,
}

impl ExchangeTiming {
    pub const fn new(reply_timeout: Duration) -> Self {
        ExchangeTiming {
            reply_timeout,
            quiet: Duration::from_millis(5),
            retries: 2,
            reopen_attempts: 5,
            reopen_backoff: Duration::from_millis(50),
        }
    }
}

/// What a decoder makes of one complete frame.
#[derive(Debug)]
pub enum Verdict<R> {
    Done(R),
    /// Not the answer to this request (an alert, a reply for another message id): keep reading.
    Skip,
}

/// Why a complete frame is not a usable answer.
#[derive(Debug)]
pub enum ReplyError {
    Frame(FrameError),
    Device(DeviceCode),
    OverRange,
    UnderRange,
}

impl From<FrameError> for ReplyError {
    fn from(e: FrameError) -> Self {
        ReplyError::Frame(e)
    }
}

/// Longest reply any of our devices sends, with room for junk before it.
const MAX_REPLY: usize = 1024;

/// A transport with a device name and timing: the part of every driver that owns time.
#[derive(Debug)]
pub struct Link<T> {
    transport: T,
    device: DeviceName,
    pub timing: ExchangeTiming,
    buf: Vec<u8>,
}

/// Frames that end with `term` (a line protocol).
pub fn line_end(term: &'static [u8]) -> impl Fn(&[u8]) -> Option<usize> {
    move |buf: &[u8]| {
        buf.windows(term.len())
            .position(|w| w == term)
            .map(|p| p + term.len())
    }
}

impl<T: Transport> Link<T> {
    pub fn new(transport: T, device: DeviceName, timing: ExchangeTiming) -> Self {
        Link {
            transport,
            device,
            timing,
            buf: Vec::new(),
        }
    }

    pub fn device(&self) -> &DeviceName {
        &self.device
    }

    pub fn transport(&self) -> &T {
        &self.transport
    }

    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    pub fn into_transport(self) -> T {
        self.transport
    }

    /// Flushes and sends a request that has no reply (T-10A hold broadcast).
    pub async fn send_only(&mut self, request: &[u8]) -> Result<(), DeviceFault> {
        let command = printable(request);
        match self.flush_and_send(request).await {
            Err(e) if is_disconnect(&e) => {
                let fault = self.disconnected(e);
                self.try_reopen().await;
                Err(fault)
            }
            Err(e) => {
                tracing::warn!(device = %self.device, %command, error = %e, "write failed");
                Err(self.disconnected(e))
            }
            Ok(()) => Ok(()),
        }
    }

    async fn flush_and_send(&mut self, request: &[u8]) -> std::io::Result<()> {
        self.buf.clear();
        let stale = drain_until_quiet(&mut self.transport, self.timing.quiet).await?;
        if !stale.is_empty() {
            tracing::debug!(device = %self.device, stale = %printable(&stale), "dropped stale input");
        }
        tracing::trace!(device = %self.device, tx = %printable(request));
        self.transport.write_all(request).await
    }

    /// A lost link is `Disconnected` (the port is reopened); any other I/O failure, such as a
    /// replay refusing a write that differs from its transcript, is `Io` and is not retried.
    fn disconnected(&self, e: std::io::Error) -> DeviceFault {
        if is_disconnect(&e) {
            DeviceFault::Disconnected {
                device: self.device.clone(),
                source: e,
            }
        } else {
            DeviceFault::Io {
                device: self.device.clone(),
                source: e,
            }
        }
    }

    /// Reopens with backoff; true when the port is back.
    async fn try_reopen(&mut self) -> bool {
        for attempt in 0..self.timing.reopen_attempts {
            tokio::time::sleep(self.timing.reopen_backoff).await;
            match self.transport.reopen().await {
                Ok(()) => {
                    tracing::info!(device = %self.device, attempt, "port reopened after disconnect");
                    return true;
                }
                Err(e) if e.kind() == std::io::ErrorKind::Unsupported => return false,
                Err(e) => {
                    tracing::debug!(device = %self.device, attempt, error = %e, "reopen failed")
                }
            }
        }
        false
    }

    /// Sends `request` and decodes its reply. Idempotent queries are repeated after a timeout or a
    /// damaged reply and after a disconnect (once the port is back); other commands are not.
    pub async fn transact<R>(
        &mut self,
        request: &[u8],
        idempotent: bool,
        frame_len: impl Fn(&[u8]) -> Option<usize>,
        mut decode: impl FnMut(&[u8]) -> Result<Verdict<R>, ReplyError>,
    ) -> Result<R, DeviceFault> {
        let attempts = if idempotent {
            1 + self.timing.retries
        } else {
            1
        };
        let mut last = None;
        for attempt in 0..attempts {
            match self.attempt(request, &frame_len, &mut decode).await {
                Ok(r) => return Ok(r),
                Err(f @ DeviceFault::Disconnected { .. }) => {
                    let back = self.try_reopen().await;
                    if !(back && idempotent) {
                        return Err(f);
                    }
                    last = Some(f);
                }
                Err(f) if f.is_transient() => {
                    tracing::warn!(device = %self.device, attempt, fault = %f, "retrying");
                    last = Some(f);
                }
                Err(f) => return Err(f),
            }
        }
        Err(last.unwrap_or_else(|| DeviceFault::Timeout {
            device: self.device.clone(),
            command: printable(request),
            waited: self.timing.reply_timeout,
        }))
    }

    async fn attempt<R>(
        &mut self,
        request: &[u8],
        frame_len: &impl Fn(&[u8]) -> Option<usize>,
        decode: &mut impl FnMut(&[u8]) -> Result<Verdict<R>, ReplyError>,
    ) -> Result<R, DeviceFault> {
        let command = printable(request);
        if let Err(e) = self.flush_and_send(request).await {
            return Err(self.disconnected(e));
        }
        let deadline = Instant::now() + self.timing.reply_timeout;
        let mut chunk = [0u8; 256];
        loop {
            while let Some(n) = frame_len(&self.buf) {
                let frame: Vec<u8> = self.buf.drain(..n).collect();
                tracing::trace!(device = %self.device, rx = %printable(&frame));
                let protocol = |source| DeviceFault::Protocol {
                    device: self.device.clone(),
                    command: command.clone(),
                    raw: printable(&frame),
                    source,
                };
                match decode(&frame) {
                    Ok(Verdict::Done(r)) => return Ok(r),
                    Ok(Verdict::Skip) => {
                        tracing::debug!(device = %self.device, frame = %printable(&frame), "skipped unrelated frame")
                    }
                    Err(ReplyError::Frame(e)) => return Err(protocol(e)),
                    Err(ReplyError::Device(code)) => {
                        return Err(DeviceFault::Device {
                            device: self.device.clone(),
                            command,
                            code,
                        });
                    }
                    Err(ReplyError::OverRange) => {
                        return Err(DeviceFault::OverRange {
                            device: self.device.clone(),
                            command,
                        });
                    }
                    Err(ReplyError::UnderRange) => {
                        return Err(DeviceFault::UnderRange {
                            device: self.device.clone(),
                            command,
                        });
                    }
                }
            }
            if self.buf.len() > MAX_REPLY {
                let raw = printable(&self.buf);
                return Err(DeviceFault::Protocol {
                    device: self.device.clone(),
                    command,
                    raw,
                    source: FrameError::Overlong(MAX_REPLY),
                });
            }
            let now = Instant::now();
            let timed_out = || {
                if self.buf.is_empty() {
                    DeviceFault::Timeout {
                        device: self.device.clone(),
                        command: command.clone(),
                        waited: self.timing.reply_timeout,
                    }
                } else {
                    DeviceFault::Protocol {
                        device: self.device.clone(),
                        command: command.clone(),
                        raw: printable(&self.buf),
                        source: FrameError::Unterminated,
                    }
                }
            };
            if now >= deadline {
                return Err(timed_out());
            }
            match self.transport.read_some(&mut chunk, deadline - now).await {
                Ok(0) => return Err(self.disconnected(std::io::ErrorKind::UnexpectedEof.into())),
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => return Err(timed_out()),
                Err(e) => return Err(self.disconnected(e)),
            }
        }
    }
}
