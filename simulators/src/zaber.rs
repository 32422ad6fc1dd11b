//! Simulated chain of Zaber devices speaking the ASCII protocol (reference/instruments.md 3.2):
//! one axis per device; replies echo the message id and carry a checksum when the request did;
//! moves take time (trapezoid-free constant speed, sim time) and the axis is BUSY until done;
//! `WR` until homed, and moves before homing are refused; out-of-range targets are `BADDATA`,
//! unknown commands `BADCOMMAND`; requests with a bad checksum are ignored.
//! The axis positions are shared (`ChainState`) so a simulated goniophotometer can read them.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use gonio_drivers::transport::PortSettings;
use gonio_drivers::zaber::codec::{self, Kind, Reply};

use crate::port::{Response, SimDevice};

/// Zaber devices answer within a few milliseconds.
const REPLY_DELAY: Duration = Duration::from_millis(2);

#[derive(Debug, Clone)]
pub struct AxisState {
    pub device: u8,
    pub min_steps: i64,
    pub max_steps: i64,
    /// Microsteps per second of sim time.
    pub speed_steps_per_s: f64,
    pub homed: bool,
    from: f64,
    target: f64,
    started: Duration,
    homing: bool,
    stalled: bool,
    /// Stop at the next request's time (a stall injected between requests).
    pending_stop: bool,
}

impl AxisState {
    pub fn new(device: u8, min_steps: i64, max_steps: i64, speed_steps_per_s: f64) -> Self {
        AxisState {
            device,
            min_steps,
            max_steps,
            speed_steps_per_s,
            homed: false,
            from: 0.0,
            target: 0.0,
            started: Duration::ZERO,
            homing: false,
            stalled: false,
            pending_stop: false,
        }
    }

    /// Position in microsteps at sim time `now`.
    pub fn position(&self, now: Duration) -> f64 {
        let travelled = self.speed_steps_per_s * now.saturating_sub(self.started).as_secs_f64();
        let d = self.target - self.from;
        if d.abs() <= travelled {
            self.target
        } else {
            self.from + d.signum() * travelled
        }
    }

    pub fn busy(&self, now: Duration) -> bool {
        self.position(now) != self.target
    }

    fn start(&mut self, target: f64, now: Duration) {
        self.stalled = false;
        self.from = self.position(now);
        self.target = target;
        self.started = now;
    }

    fn update(&mut self, now: Duration) {
        if std::mem::take(&mut self.pending_stop) {
            let p = self.position(now).round();
            self.from = p;
            self.target = p;
            self.started = now;
        }
        if self.homing && !self.busy(now) {
            self.homing = false;
            self.homed = true;
        }
    }
}

/// Every axis of one chain, shared between the port task and whoever simulates the optics.
pub type ChainState = Arc<Mutex<Vec<AxisState>>>;

#[derive(Debug)]
pub struct ZaberSim {
    pub axes: ChainState,
}

impl ZaberSim {
    pub fn new(axes: ChainState) -> Self {
        ZaberSim { axes }
    }

    pub fn respond_line(&mut self, line: &[u8], now: Duration) -> Response {
        let Ok(cmd) = codec::decode_request(line) else {
            return Response::silent();
        };
        let Ok(mut axes) = self.axes.lock() else {
            return Response::silent();
        };
        let mut out = Vec::new();
        for a in axes
            .iter_mut()
            .filter(|a| cmd.device == 0 || a.device == cmd.device)
        {
            a.update(now);
            let mut reply = Reply {
                kind: Kind::Reply,
                device: a.device,
                axis: cmd.axis,
                id: cmd.id,
                accepted: true,
                busy: false,
                warning: "--".into(),
                data: "0".into(),
            };
            if cmd.axis > 1 {
                reply.accepted = false;
                reply.data = "BADAXIS".into();
            } else {
                let words: Vec<&str> = cmd.text.split_whitespace().collect();
                let arg = words.get(2).and_then(|w| w.parse::<i64>().ok());
                match (words.first().copied(), words.get(1).copied()) {
                    (None, _) => {}
                    (Some("get"), Some("pos")) => {
                        reply.data = format!("{}", a.position(now).round() as i64)
                    }
                    (Some("home"), None) => {
                        a.start(0.0, now);
                        a.homing = true;
                    }
                    (Some("stop"), None) => {
                        let p = a.position(now);
                        a.start(p, now);
                    }
                    (Some("move"), Some(kind @ ("abs" | "rel"))) if arg.is_some() => {
                        let target = if kind == "abs" {
                            arg.unwrap_or(0) as f64
                        } else {
                            a.target + arg.unwrap_or(0) as f64
                        };
                        if !a.homed {
                            reply.accepted = false;
                            reply.data = "BADCOMMAND".into();
                        } else if target < a.min_steps as f64 || target > a.max_steps as f64 {
                            reply.accepted = false;
                            reply.data = "BADDATA".into();
                        } else {
                            a.start(target, now);
                        }
                    }
                    (Some("move"), _) => {
                        reply.accepted = false;
                        reply.data = "BADDATA".into();
                    }
                    _ => {
                        reply.accepted = false;
                        reply.data = "BADCOMMAND".into();
                    }
                }
            }
            reply.busy = a.busy(now);
            if a.stalled {
                reply.warning = "FS".into();
            } else if !a.homed {
                reply.warning = "WR".into();
            }
            out.extend(codec::encode_reply(&reply, cmd.checksum));
        }
        Response::after(out, REPLY_DELAY)
    }
}

impl SimDevice for ZaberSim {
    fn model(&self) -> &'static str {
        "Zaber ASCII"
    }

    fn port_settings(&self) -> PortSettings {
        codec::PORT
    }

    /// Zaber takes CR, LF or both as the end of a command.
    fn request_len(&self, buf: &[u8]) -> Option<usize> {
        buf.iter()
            .position(|&b| b == b'\n' || b == b'\r')
            .map(|p| p + 1)
    }

    fn respond(&mut self, request: &[u8], now: Duration) -> Response {
        if request.iter().all(|b| b.is_ascii_whitespace()) {
            return Response::silent();
        }
        self.respond_line(request, now)
    }

    fn inject(&mut self, fault: &crate::fault::Fault) -> bool {
        if *fault != crate::fault::Fault::Stall {
            return false;
        }
        if let Ok(mut axes) = self.axes.lock() {
            // Stalled now: the axis stops where it is (sim time of the stall is the next request's).
            for a in axes.iter_mut() {
                a.stalled = true;
                a.pending_stop = true;
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> ZaberSim {
        ZaberSim::new(Arc::new(Mutex::new(vec![AxisState::new(
            1, 0, 100_000, 10_000.0,
        )])))
    }

    fn text(r: Response) -> String {
        String::from_utf8(r.bytes).unwrap()
    }

    #[test]
    fn home_move_poll_and_position() {
        let mut z = chain();
        let s = |ms| Duration::from_millis(ms);
        assert_eq!(
            text(z.respond_line(b"/1 1 move abs 10000\n", s(0))),
            "@01 1 RJ IDLE WR BADCOMMAND\r\n",
            "not homed yet"
        );
        assert_eq!(
            text(z.respond_line(b"/1 1 home\n", s(0))),
            "@01 1 OK IDLE WR 0\r\n"
        );
        assert_eq!(
            text(z.respond_line(b"/1 1 move abs 10000\n", s(10))),
            "@01 1 OK BUSY -- 0\r\n"
        );
        assert_eq!(
            text(z.respond_line(b"/1\n", s(500))),
            "@01 0 OK BUSY -- 0\r\n"
        );
        assert_eq!(
            text(z.respond_line(b"/1 1 get pos\n", s(510))),
            "@01 1 OK BUSY -- 5000\r\n"
        );
        assert_eq!(
            text(z.respond_line(b"/1 1 get pos\n", s(1100))),
            "@01 1 OK IDLE -- 10000\r\n"
        );
        assert_eq!(
            text(z.respond_line(b"/1 foo\n", s(1100))),
            "@01 0 RJ IDLE -- BADCOMMAND\r\n"
        );
        assert_eq!(
            text(z.respond_line(b"/1 1 move abs 999999\n", s(1100))),
            "@01 1 RJ IDLE -- BADDATA\r\n"
        );
    }

    #[test]
    fn ids_and_checksums_are_echoed_and_bad_checksums_ignored() {
        let mut z = chain();
        let request = codec::encode(&codec::Command {
            id: Some(12),
            checksum: true,
            ..codec::Command::new(1, 1, "get pos")
        });
        let r = text(z.respond_line(&request, Duration::ZERO));
        let reply = codec::decode(r.as_bytes()).unwrap();
        assert_eq!((reply.id, reply.data.as_str()), (Some(12), "0"));
        assert!(r.contains(':'), "{r}");
        let mut bad = request.clone();
        let last = bad.len() - 2;
        bad[last] ^= 1;
        assert!(z.respond_line(&bad, Duration::ZERO).bytes.is_empty());
    }
}
