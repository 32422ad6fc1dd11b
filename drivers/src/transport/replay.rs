//! Plays a transcript back as a transport, in the modes of reference/instruments.md 4.6:
//! **strict** (every byte the host writes must equal the recording, in order; replies are released
//! when their request is complete; anything left over fails [`Replay::finish`]), **dialogue**
//! (request -> reply lookup, any order, for soak runs), **timed** (strict, and replies arrive
//! after the recorded gaps, scaled) and, in any mode, **faults** injected at chosen exchanges.
//! The shape is tokio-test's `io::Builder` and PyMeasure's `expected_protocol`.

use std::collections::VecDeque;
use std::io;
use std::time::Duration;

use tokio::time::Instant;

use super::Transport;
use super::transcript::{Direction, Transcript};
use crate::fault::printable;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplayMode {
    Strict,
    Dialogue,
    /// Strict, with replies delayed by the recorded gaps divided by `speed`.
    Timed {
        speed: f64,
    },
}

/// A fault injected at one exchange (counted from 0 over the requests the host completes). Each
/// fires once; the exchange a lost, damaged or cut-off reply hit is served again when the host
/// repeats its request, as a device would answer a retried query. A delayed reply completes its
/// exchange.
#[derive(Debug, Clone, PartialEq)]
pub enum ReplayFault {
    /// The device stays silent.
    NoReply { exchange: usize },
    /// The reply arrives with byte `at_byte` replaced by `#`.
    Garble { exchange: usize, at_byte: usize },
    /// Only the first `keep` bytes of the reply arrive.
    Truncate { exchange: usize, keep: usize },
    /// The port closes after the request; it opens again on `reopen`.
    Disconnect { exchange: usize },
    /// The reply arrives `by` later than recorded.
    Delay { exchange: usize, by: Duration },
    /// `bytes` sit in the input before the request of `exchange` is sent.
    StaleBefore { exchange: usize, bytes: Vec<u8> },
    /// Every reply arrives in chunks of at most this many bytes.
    Split { chunk: usize },
}

impl ReplayFault {
    fn exchange(&self) -> Option<usize> {
        use ReplayFault::*;
        match self {
            NoReply { exchange }
            | Garble { exchange, .. }
            | Truncate { exchange, .. }
            | Disconnect { exchange } => Some(*exchange),
            Delay { exchange, .. } | StaleBefore { exchange, .. } => Some(*exchange),
            Split { .. } => None,
        }
    }
}

/// How a replay diverged from its transcript.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    #[error("exchange {exchange}: host sent {found:?}, the transcript expects {expected:?}")]
    Mismatch {
        exchange: usize,
        expected: String,
        found: String,
    },
    #[error("host sent {found:?}, which no exchange of the transcript starts with")]
    UnknownRequest { found: String },
    #[error("host wrote {found:?} after the transcript ended")]
    PastEnd { found: String },
    #[error(
        "left over: {exchanges} exchange(s) never requested, partial request {partial:?}, {unread} reply byte(s) never read"
    )]
    Leftover {
        exchanges: usize,
        partial: String,
        unread: usize,
    },
}

#[derive(Debug, Clone)]
struct Exchange {
    tx: Vec<u8>,
    /// Reply chunks with their recorded gap after the request.
    rx: Vec<(Duration, Vec<u8>)>,
}

/// A transcript as a transport.
#[derive(Debug)]
pub struct Replay {
    mode: ReplayMode,
    exchanges: Vec<Exchange>,
    next: usize,
    served: usize,
    tx_buf: Vec<u8>,
    queue: VecDeque<(Instant, Vec<u8>)>,
    faults: Vec<ReplayFault>,
    split: Option<usize>,
    closed: bool,
    error: Option<ReplayError>,
    reopens: usize,
}

impl Replay {
    pub fn new(transcript: &Transcript, mode: ReplayMode) -> Self {
        let mut exchanges: Vec<Exchange> = Vec::new();
        let mut last_tx_ms = 0u64;
        for e in &transcript.events {
            match e.dir {
                Direction::Tx => {
                    match exchanges.last_mut() {
                        Some(x) if x.rx.is_empty() && !x.tx.is_empty() => {
                            x.tx.extend_from_slice(&e.bytes)
                        }
                        _ => exchanges.push(Exchange {
                            tx: e.bytes.clone(),
                            rx: Vec::new(),
                        }),
                    }
                    last_tx_ms = e.t_ms;
                }
                Direction::Rx => {
                    if exchanges.is_empty() {
                        exchanges.push(Exchange {
                            tx: Vec::new(),
                            rx: Vec::new(),
                        });
                    }
                    let gap = Duration::from_millis(e.t_ms.saturating_sub(last_tx_ms));
                    if let Some(x) = exchanges.last_mut() {
                        x.rx.push((gap, e.bytes.clone()));
                    }
                }
            }
        }
        let mut r = Replay {
            mode,
            exchanges,
            next: 0,
            served: 0,
            tx_buf: Vec::new(),
            queue: VecDeque::new(),
            faults: Vec::new(),
            split: None,
            closed: false,
            error: None,
            reopens: 0,
        };
        // Unsolicited bytes before the first request are waiting from the start.
        if r.exchanges.first().is_some_and(|x| x.tx.is_empty()) {
            let x = r.exchanges[0].clone();
            r.release(&x, Instant::now());
            r.next = 1;
        }
        r
    }

    /// Adds faults; returns self for chaining.
    pub fn with_faults(mut self, faults: impl IntoIterator<Item = ReplayFault>) -> Self {
        for f in faults {
            match f {
                ReplayFault::Split { chunk } => self.split = Some(chunk.max(1)),
                other => self.faults.push(other),
            }
        }
        self.inject_stale(self.served);
        self
    }

    /// How often the host reopened the port.
    pub fn reopens(&self) -> usize {
        self.reopens
    }

    /// Passes when the host sent exactly the recording and read every reply.
    pub fn finish(&self) -> Result<(), ReplayError> {
        if let Some(e) = &self.error {
            return Err(e.clone());
        }
        let left = match self.mode {
            ReplayMode::Dialogue => 0,
            _ => self.exchanges.len().saturating_sub(self.next),
        };
        let unread: usize = self.queue.iter().map(|(_, b)| b.len()).sum();
        if left > 0 || !self.tx_buf.is_empty() || unread > 0 {
            return Err(ReplayError::Leftover {
                exchanges: left,
                partial: printable(&self.tx_buf),
                unread,
            });
        }
        Ok(())
    }

    fn fail(&mut self, e: ReplayError) -> io::Error {
        if self.error.is_none() {
            self.error = Some(e.clone());
        }
        io::Error::new(io::ErrorKind::InvalidData, e)
    }

    fn take_fault(
        &mut self,
        exchange: usize,
        pick: impl Fn(&ReplayFault) -> bool,
    ) -> Option<ReplayFault> {
        let i = self
            .faults
            .iter()
            .position(|f| f.exchange() == Some(exchange) && pick(f))?;
        Some(self.faults.remove(i))
    }

    fn inject_stale(&mut self, exchange: usize) {
        while let Some(ReplayFault::StaleBefore { bytes, .. }) =
            self.take_fault(exchange, |f| matches!(f, ReplayFault::StaleBefore { .. }))
        {
            self.queue.push_back((Instant::now(), bytes));
        }
    }

    fn release(&mut self, x: &Exchange, now: Instant) {
        for (gap, bytes) in &x.rx {
            let due = match self.mode {
                ReplayMode::Timed { speed } if speed > 0.0 => now + gap.div_f64(speed),
                _ => now,
            };
            self.queue.push_back((due, bytes.clone()));
        }
    }

    /// The request of exchange `index` is complete: serve its reply, through any fault.
    fn serve(&mut self, index: usize) -> bool {
        let n = self.served;
        let x = self.exchanges[index].clone();
        let now = Instant::now();
        let fault = self.take_fault(n, |f| !matches!(f, ReplayFault::StaleBefore { .. }));
        let consumed = match fault {
            None => {
                self.release(&x, now);
                true
            }
            Some(ReplayFault::NoReply { .. }) => false,
            Some(ReplayFault::Disconnect { .. }) => {
                self.closed = true;
                self.queue.clear();
                false
            }
            Some(ReplayFault::Garble { at_byte, .. }) => {
                let mut reply: Vec<u8> = x.rx.iter().flat_map(|(_, b)| b.iter().copied()).collect();
                if let Some(b) = reply.get_mut(at_byte) {
                    *b = b'#';
                }
                self.queue.push_back((now, reply));
                false
            }
            Some(ReplayFault::Truncate { keep, .. }) => {
                let mut reply: Vec<u8> = x.rx.iter().flat_map(|(_, b)| b.iter().copied()).collect();
                reply.truncate(keep);
                self.queue.push_back((now, reply));
                false
            }
            Some(ReplayFault::Delay { by, .. }) => {
                let start = self.queue.len();
                self.release(&x, now);
                for item in self.queue.iter_mut().skip(start) {
                    item.0 += by;
                }
                // A late reply is still the reply: the exchange is done.
                true
            }
            Some(ReplayFault::StaleBefore { .. } | ReplayFault::Split { .. }) => true,
        };
        self.served += 1;
        self.inject_stale(self.served);
        consumed
    }
}

impl Transport for Replay {
    async fn write_all(&mut self, bytes: &[u8]) -> io::Result<()> {
        if self.closed {
            return Err(io::Error::new(
                io::ErrorKind::BrokenPipe,
                "replayed port closed",
            ));
        }
        self.tx_buf.extend_from_slice(bytes);
        tracing::trace!(tx = %printable(bytes), "replay");
        match self.mode {
            ReplayMode::Strict | ReplayMode::Timed { .. } => loop {
                let Some(x) = self.exchanges.get(self.next) else {
                    let found = printable(&self.tx_buf);
                    return Err(self.fail(ReplayError::PastEnd { found }));
                };
                if self.tx_buf.len() < x.tx.len() {
                    if x.tx.starts_with(&self.tx_buf) {
                        return Ok(());
                    }
                } else if self.tx_buf.starts_with(&x.tx) {
                    let rest = self.tx_buf.split_off(x.tx.len());
                    self.tx_buf.clear();
                    if self.serve(self.next) {
                        self.next += 1;
                    }
                    self.tx_buf = rest;
                    if self.tx_buf.is_empty() {
                        return Ok(());
                    }
                    continue;
                }
                let e = ReplayError::Mismatch {
                    exchange: self.next,
                    expected: printable(&x.tx),
                    found: printable(&self.tx_buf),
                };
                return Err(self.fail(e));
            },
            ReplayMode::Dialogue => {
                let n = self.exchanges.len();
                let start = self.next;
                let hit = (0..n)
                    .map(|k| (start + k) % n)
                    .find(|&i| self.exchanges[i].tx == self.tx_buf && !self.tx_buf.is_empty());
                if let Some(i) = hit {
                    self.tx_buf.clear();
                    if self.serve(i) {
                        self.next = (i + 1) % n.max(1);
                    }
                    return Ok(());
                }
                if self
                    .exchanges
                    .iter()
                    .any(|x| x.tx.starts_with(&self.tx_buf))
                {
                    return Ok(());
                }
                let found = printable(&self.tx_buf);
                Err(self.fail(ReplayError::UnknownRequest { found }))
            }
        }
    }

    async fn read_some(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        if self.closed {
            return Ok(0);
        }
        let deadline = Instant::now() + timeout;
        let Some((due, _)) = self.queue.front() else {
            if matches!(self.mode, ReplayMode::Timed { .. }) {
                tokio::time::sleep_until(deadline).await;
            }
            return Err(io::ErrorKind::TimedOut.into());
        };
        if *due > deadline {
            tokio::time::sleep_until(deadline).await;
            return Err(io::ErrorKind::TimedOut.into());
        }
        tokio::time::sleep_until(*due).await;
        let limit = self.split.unwrap_or(usize::MAX).min(buf.len());
        let Some((_, chunk)) = self.queue.front_mut() else {
            return Err(io::ErrorKind::TimedOut.into());
        };
        let n = limit.min(chunk.len());
        buf[..n].copy_from_slice(&chunk[..n]);
        chunk.drain(..n);
        if chunk.is_empty() {
            self.queue.pop_front();
        }
        Ok(n)
    }

    async fn discard_input(&mut self) -> io::Result<Vec<u8>> {
        let now = Instant::now();
        let mut dropped = Vec::new();
        while self.queue.front().is_some_and(|(due, _)| *due <= now) {
            if let Some((_, b)) = self.queue.pop_front() {
                dropped.extend(b);
            }
        }
        Ok(dropped)
    }

    async fn reopen(&mut self) -> io::Result<()> {
        self.closed = false;
        self.queue.clear();
        self.reopens += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::{Event, Header, PortSettings};

    fn transcript(events: &[(Direction, &[u8])]) -> Transcript {
        Transcript {
            header: Header::new("test", PortSettings::eight_n_one(9600), ""),
            events: events
                .iter()
                .enumerate()
                .map(|(i, (d, b))| Event {
                    t_ms: i as u64 * 10,
                    dir: *d,
                    bytes: b.to_vec(),
                })
                .collect(),
        }
    }

    async fn read_all(r: &mut Replay) -> Vec<u8> {
        let mut out = Vec::new();
        let mut buf = [0u8; 64];
        while let Ok(n) = r.read_some(&mut buf, Duration::from_millis(5)).await {
            if n == 0 {
                break;
            }
            out.extend_from_slice(&buf[..n]);
        }
        out
    }

    #[tokio::test]
    async fn strict_replay_serves_replies_in_order_and_accepts_split_writes() {
        let t = transcript(&[
            (Direction::Tx, b"MES\r\n"),
            (Direction::Rx, b"OK00,"),
            (Direction::Rx, b"CfPH125.35\r\n"),
        ]);
        let mut r = Replay::new(&t, ReplayMode::Strict);
        r.write_all(b"ME").await.unwrap();
        assert!(
            read_all(&mut r).await.is_empty(),
            "no reply before the request is complete"
        );
        r.write_all(b"S\r\n").await.unwrap();
        assert_eq!(read_all(&mut r).await, b"OK00,CfPH125.35\r\n");
        r.finish().unwrap();
    }

    #[tokio::test]
    async fn strict_replay_fails_on_a_changed_byte_and_on_leftovers() {
        let t = transcript(&[
            (Direction::Tx, b"MES\r\n"),
            (Direction::Rx, b"OK00\r\n"),
            (Direction::Tx, b"DSR\r\n"),
        ]);
        let mut r = Replay::new(&t, ReplayMode::Strict);
        let e = r.write_all(b"MFS\r\n").await.unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::InvalidData);
        assert!(matches!(
            r.finish(),
            Err(ReplayError::Mismatch { exchange: 0, .. })
        ));

        let mut r = Replay::new(&t, ReplayMode::Strict);
        r.write_all(b"MES\r\n").await.unwrap();
        assert!(matches!(
            r.finish(),
            Err(ReplayError::Leftover {
                exchanges: 1,
                unread: 6,
                ..
            })
        ));
    }

    #[tokio::test]
    async fn dialogue_replay_answers_in_any_order() {
        let t = transcript(&[
            (Direction::Tx, b"A\n"),
            (Direction::Rx, b"1\n"),
            (Direction::Tx, b"B\n"),
            (Direction::Rx, b"2\n"),
        ]);
        let mut r = Replay::new(&t, ReplayMode::Dialogue);
        for (q, a) in [
            (&b"B\n"[..], &b"2\n"[..]),
            (b"A\n", b"1\n"),
            (b"B\n", b"2\n"),
        ] {
            r.write_all(q).await.unwrap();
            assert_eq!(read_all(&mut r).await, a);
        }
        assert!(r.write_all(b"C\n").await.is_err());
    }

    #[tokio::test]
    async fn faults_fire_once_and_the_exchange_is_served_again() {
        let t = transcript(&[(Direction::Tx, b"Q\n"), (Direction::Rx, b"12345\n")]);
        let mut r = Replay::new(&t, ReplayMode::Strict).with_faults([
            ReplayFault::NoReply { exchange: 0 },
            ReplayFault::Garble {
                exchange: 1,
                at_byte: 2,
            },
            ReplayFault::Truncate {
                exchange: 2,
                keep: 3,
            },
            ReplayFault::Split { chunk: 2 },
        ]);
        let mut seen = Vec::new();
        for _ in 0..4 {
            r.write_all(b"Q\n").await.unwrap();
            seen.push(read_all(&mut r).await);
        }
        assert_eq!(
            seen,
            vec![
                b"".to_vec(),
                b"12#45\n".to_vec(),
                b"123".to_vec(),
                b"12345\n".to_vec()
            ]
        );
        r.finish().unwrap();
    }

    #[tokio::test]
    async fn disconnect_closes_until_reopen() {
        let t = transcript(&[(Direction::Tx, b"Q\n"), (Direction::Rx, b"1\n")]);
        let mut r = Replay::new(&t, ReplayMode::Strict)
            .with_faults([ReplayFault::Disconnect { exchange: 0 }]);
        r.write_all(b"Q\n").await.unwrap();
        let mut buf = [0u8; 8];
        assert_eq!(
            r.read_some(&mut buf, Duration::from_millis(5))
                .await
                .unwrap(),
            0
        );
        assert_eq!(
            r.write_all(b"Q\n").await.unwrap_err().kind(),
            io::ErrorKind::BrokenPipe
        );
        r.reopen().await.unwrap();
        r.write_all(b"Q\n").await.unwrap();
        assert_eq!(read_all(&mut r).await, b"1\n");
        r.finish().unwrap();
    }

    #[tokio::test]
    async fn timed_replay_keeps_the_recorded_gap() {
        let t = Transcript {
            header: Header::new("test", PortSettings::eight_n_one(9600), ""),
            events: vec![
                Event {
                    t_ms: 0,
                    dir: Direction::Tx,
                    bytes: b"Q\n".to_vec(),
                },
                Event {
                    t_ms: 400,
                    dir: Direction::Rx,
                    bytes: b"1\n".to_vec(),
                },
            ],
        };
        let mut r = Replay::new(&t, ReplayMode::Timed { speed: 1.0 });
        r.write_all(b"Q\n").await.unwrap();
        let mut buf = [0u8; 8];
        let e = r
            .read_some(&mut buf, Duration::from_millis(20))
            .await
            .unwrap_err();
        assert_eq!(
            e.kind(),
            io::ErrorKind::TimedOut,
            "the reply is 400 ms away"
        );
        assert_eq!(
            r.read_some(&mut buf, Duration::from_secs(5)).await.unwrap(),
            2
        );
    }
}
