//! The far end of a pseudo-terminal: a task that reads requests, hands each to a simulated device's
//! pure `respond`, waits the device's (scaled) time and writes the reply, through any fault the test
//! asked for. A stable link path (a symlink, like `/dev/serial/by-id/...`) points at the current
//! pty, so a driver can reopen after a simulated disconnect, as it would after a USB replug.

use std::collections::VecDeque;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use gonio_drivers::transport::{PortSettings, Transport, open_pty_pair};

use crate::clock::SimClock;
use crate::fault::Fault;

/// A reply and how long the device takes before it starts sending it (sim time).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Response {
    pub bytes: Vec<u8>,
    pub delay: Duration,
}

impl Response {
    pub fn now(bytes: impl Into<Vec<u8>>) -> Self {
        Response {
            bytes: bytes.into(),
            delay: Duration::ZERO,
        }
    }

    pub fn after(bytes: impl Into<Vec<u8>>, delay: Duration) -> Self {
        Response {
            bytes: bytes.into(),
            delay,
        }
    }

    pub fn silent() -> Self {
        Response::default()
    }
}

/// A simulated instrument: a pure step from request bytes to reply bytes.
pub trait SimDevice: Send + 'static {
    fn model(&self) -> &'static str;
    fn port_settings(&self) -> PortSettings;
    /// Length of the first complete request in `buf`, if there is one.
    fn request_len(&self, buf: &[u8]) -> Option<usize>;
    fn respond(&mut self, request: &[u8], now: Duration) -> Response;
    /// Takes a device-level fault; false if the fault is for the port to apply.
    fn inject(&mut self, _fault: &Fault) -> bool {
        false
    }
}

/// Requests that end with `term`.
pub fn line_len(buf: &[u8], term: &[u8]) -> Option<usize> {
    buf.windows(term.len())
        .position(|w| w == term)
        .map(|p| p + term.len())
}

/// A running simulator on a pty.
#[derive(Debug)]
pub struct SimPort {
    path: PathBuf,
    model: &'static str,
    settings: PortSettings,
    faults: Arc<Mutex<VecDeque<Fault>>>,
    requests: Arc<AtomicUsize>,
    task: tokio::task::JoinHandle<()>,
}

impl SimPort {
    /// Starts `device` behind a new pty linked at `link`.
    pub async fn spawn<D: SimDevice>(
        device: D,
        clock: SimClock,
        link: PathBuf,
    ) -> io::Result<SimPort> {
        let pty = open_pty_pair()?;
        relink(&link, pty.slave_path())?;
        let faults = Arc::new(Mutex::new(VecDeque::new()));
        let requests = Arc::new(AtomicUsize::new(0));
        let (model, settings) = (device.model(), device.port_settings());
        let task = tokio::spawn(serve(
            device,
            pty,
            clock,
            link.clone(),
            Arc::clone(&faults),
            Arc::clone(&requests),
        ));
        Ok(SimPort {
            path: link,
            model,
            settings,
            faults,
            requests,
            task,
        })
    }

    /// The stable path a driver opens.
    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn model(&self) -> &'static str {
        self.model
    }

    pub fn settings(&self) -> &PortSettings {
        &self.settings
    }

    /// Queues a fault for the next answered request.
    pub fn inject(&self, fault: Fault) {
        if let Ok(mut q) = self.faults.lock() {
            q.push_back(fault);
        }
    }

    /// Requests taken so far.
    pub fn requests(&self) -> usize {
        self.requests.load(Ordering::Relaxed)
    }
}

impl Drop for SimPort {
    fn drop(&mut self) {
        self.task.abort();
        let _ = std::fs::remove_file(&self.path);
    }
}

fn relink(link: &Path, target: &Path) -> io::Result<()> {
    match std::fs::remove_file(link) {
        Ok(()) => {}
        Err(e) if e.kind() == io::ErrorKind::NotFound => {}
        Err(e) => return Err(e),
    }
    std::os::unix::fs::symlink(target, link)
}

async fn serve<D: SimDevice>(
    mut device: D,
    mut pty: gonio_drivers::transport::PtyPair,
    clock: SimClock,
    link: PathBuf,
    faults: Arc<Mutex<VecDeque<Fault>>>,
    requests: Arc<AtomicUsize>,
) {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 512];
    loop {
        match pty.read_some(&mut chunk, Duration::from_millis(100)).await {
            Ok(0) => {}
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e) if e.kind() == io::ErrorKind::TimedOut => continue,
            Err(e) => {
                tracing::warn!(model = device.model(), error = %e, "simulator port failed");
                return;
            }
        }
        while let Some(n) = device.request_len(&buf) {
            let request: Vec<u8> = buf.drain(..n).collect();
            requests.fetch_add(1, Ordering::Relaxed);
            let mut fault = faults.lock().ok().and_then(|mut q| q.pop_front());
            if let Some(f) = &fault
                && device.inject(f)
            {
                fault = None;
            }
            let response = device.respond(&request, clock.now());
            tracing::trace!(model = device.model(), rx = %request.escape_ascii(), tx = %response.bytes.escape_ascii(), "sim");
            if response.bytes.is_empty() {
                if let Some(f) = fault
                    && let Ok(mut q) = faults.lock()
                {
                    q.push_front(f); // keep it for a request that is answered
                }
                continue;
            }
            let mut bytes = response.bytes;
            let mut delay = response.delay;
            let mut after = None;
            match fault {
                None => {}
                Some(Fault::NoReply) => continue,
                Some(Fault::Garble { at_byte }) => {
                    if let Some(b) = bytes.get_mut(at_byte) {
                        *b = b'#';
                    }
                }
                Some(Fault::Partial { keep }) => bytes.truncate(keep),
                Some(Fault::Delay(d)) => delay += d,
                Some(Fault::Stale(s)) => after = Some(s),
                Some(Fault::Disconnect) => {
                    drop(pty);
                    tokio::time::sleep(Duration::from_millis(30)).await;
                    match open_pty_pair() {
                        Ok(p) => pty = p,
                        Err(e) => {
                            tracing::warn!(error = %e, "no new pty after a simulated disconnect");
                            return;
                        }
                    }
                    if let Err(e) = relink(&link, pty.slave_path()) {
                        tracing::warn!(error = %e, "relinking failed");
                        return;
                    }
                    buf.clear();
                    break;
                }
                Some(other) => {
                    tracing::debug!(?other, "fault not applicable to this device; ignored")
                }
            }
            // Waits shorter than the timer's millisecond tick would each cost a whole tick.
            let wall = clock.to_wall(delay);
            if wall >= Duration::from_micros(500) {
                tokio::time::sleep(wall).await;
            }
            if pty.write_all(&bytes).await.is_err() {
                continue;
            }
            if let Some(s) = after {
                tokio::time::sleep(Duration::from_millis(1)).await;
                let _ = pty.write_all(&s).await;
            }
        }
    }
}
