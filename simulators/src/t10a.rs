//! Simulated T-10A illuminance meter (reference/instruments.md 1.4): ignores everything before
//! command 54 and every frame with a bad BCC; measures every 500 ms; after a change of conditions
//! the replies carry data measured under the old ones for the settling time; after an auto-range
//! change the first value is stale (the previous measurement, reported with the new range); ERR 5
//! above 299 900 lx; the hold broadcast (head 99, no reply) freezes every head.

use std::time::Duration;

use gonio_drivers::t10a::codec::{self, HeadError, Range, Reading, Status};
use gonio_drivers::transport::PortSettings;

use crate::fault::Fault;
use crate::port::{Response, SimDevice, line_len};

/// Illuminance at a head (address) and sim time, in lux.
pub type IlluminanceSource = Box<dyn FnMut(u8, Duration) -> f64 + Send>;

pub const MEASUREMENT_PERIOD: Duration = Duration::from_millis(500);
pub const MAX_ILLUMINANCE_LX: f64 = 299_900.0;

#[derive(Debug, Clone, Copy)]
struct Sample {
    epoch: u64,
    true_lx: f64,
    reported_lx: f64,
    range: Range,
}

#[derive(Debug, Clone)]
pub struct HeadState {
    pub address: u8,
    ccf: bool,
    range: Range,
    settle_until: Duration,
    current: Option<Sample>,
    /// The value reported in the measurement before `current`.
    before: f64,
    /// Value frozen by hold.
    held: Option<(f64, Range)>,
}

pub struct T10aSim {
    pub pc_mode: bool,
    pub hold_all: bool,
    pub battery_low: bool,
    heads: Vec<HeadState>,
    over_range_next: bool,
    source: IlluminanceSource,
}

impl std::fmt::Debug for T10aSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("T10aSim")
            .field("pc_mode", &self.pc_mode)
            .field("heads", &self.heads.len())
            .finish_non_exhaustive()
    }
}

fn auto_range(lx: f64) -> Range {
    (1..=5)
        .map(Range)
        .find(|r| lx <= r.full_scale_lx())
        .unwrap_or(Range(5))
}

impl T10aSim {
    /// A meter in normal mode with receptor heads at `addresses`.
    pub fn new(addresses: &[u8], source: IlluminanceSource) -> Self {
        let heads = addresses
            .iter()
            .map(|&address| HeadState {
                address,
                ccf: false,
                range: Range::AUTO,
                settle_until: Duration::ZERO,
                current: None,
                before: 0.0,
                held: None,
            })
            .collect();
        T10aSim {
            pc_mode: false,
            hold_all: false,
            battery_low: false,
            heads,
            over_range_next: false,
            source,
        }
    }

    fn measure(&mut self, index: usize, now: Duration) -> (f64, Range) {
        let epoch = (now.as_nanos() / MEASUREMENT_PERIOD.as_nanos()) as u64;
        if let Some(m) = self.heads[index].current
            && m.epoch == epoch
        {
            return (m.reported_lx, m.range);
        }
        let at = Duration::from_nanos(epoch * MEASUREMENT_PERIOD.as_nanos() as u64);
        let lx = (self.source)(self.heads[index].address, at);
        let head = &mut self.heads[index];
        let range = if head.range == Range::AUTO {
            auto_range(lx)
        } else {
            head.range
        };
        let reported_lx = match head.current {
            // The first value after an auto-range change is stale: the old one, on the new range.
            Some(m) if head.range == Range::AUTO && m.range != range => m.true_lx,
            _ => lx,
        };
        head.before = head.current.map(|m| m.reported_lx).unwrap_or(reported_lx);
        head.current = Some(Sample {
            epoch,
            true_lx: lx,
            reported_lx,
            range,
        });
        (reported_lx, range)
    }

    /// The pure step on one frame.
    pub fn respond_frame(&mut self, bytes: &[u8], now: Duration) -> Response {
        // Bad BCC, bad length or no STX: no reply at all, as the spec says.
        let Ok((f, _)) = codec::decode(bytes) else {
            return Response::silent();
        };
        if !self.pc_mode {
            if f.command == 54 && f.head == 0 && &f.param == b"1   " {
                self.pc_mode = true;
                return Response::now(codec::frame(0, 54, b"    ", None));
            }
            return Response::silent();
        }
        match f.command {
            54 => Response::now(codec::frame(0, 54, b"    ", None)),
            55 if f.head == codec::BROADCAST => {
                self.hold_all = f.param[0] == b'1';
                if !self.hold_all {
                    for h in &mut self.heads {
                        h.held = None;
                    }
                }
                Response::silent()
            }
            28 => Response::now(codec::frame(f.head, 28, b"    ", None)),
            10 | 11 => {
                let Some(i) = self.heads.iter().position(|h| h.address == f.head) else {
                    return Response::silent();
                };
                let (Some(hold), Some(ccf), Some(range)) = (
                    match f.param[0] {
                        b'0' => Some(false),
                        b'1' => Some(true),
                        _ => None,
                    },
                    match f.param[1] {
                        b'2' => Some(false),
                        b'3' => Some(true),
                        _ => None,
                    },
                    (b'0'..=b'5')
                        .contains(&f.param[2])
                        .then(|| Range(f.param[2] - b'0')),
                ) else {
                    return Response::silent();
                };
                let (mut value, mut used) = self.measure(i, now);
                let head = &mut self.heads[i];
                if (ccf, range) != (head.ccf, head.range) {
                    head.ccf = ccf;
                    head.range = range;
                    head.settle_until = now
                        + if range == Range::AUTO {
                            Duration::from_secs(3)
                        } else {
                            Duration::from_secs(1)
                        };
                    // This reply still carries data measured under the previous conditions.
                    value = head.before;
                } else if now < head.settle_until {
                    value = head.before;
                }
                if range != Range::AUTO {
                    used = range;
                }
                if hold || self.hold_all {
                    let (v, r) = *head.held.get_or_insert((value, used));
                    (value, used) = (v, r);
                } else {
                    head.held = None;
                }
                let over = std::mem::take(&mut self.over_range_next)
                    || value
                        > used.full_scale_lx().max(if range == Range::AUTO {
                            MAX_ILLUMINANCE_LX
                        } else {
                            0.0
                        });
                let status = Status {
                    hold: hold || self.hold_all,
                    error: if over {
                        HeadError::OverRange
                    } else {
                        HeadError::None
                    },
                    range: used,
                    battery_low: self.battery_low,
                };
                let reading = Reading {
                    head: f.head,
                    status,
                    illuminance_lx: if f.command == 10 { Some(value) } else { None },
                    delta_lx: None,
                    percent: None,
                };
                Response::now(codec::encode_reading(f.command, &reading))
            }
            _ => Response::silent(),
        }
    }
}

impl SimDevice for T10aSim {
    fn model(&self) -> &'static str {
        "T-10A"
    }

    fn port_settings(&self) -> PortSettings {
        codec::PORT
    }

    fn request_len(&self, buf: &[u8]) -> Option<usize> {
        line_len(buf, b"\r\n")
    }

    fn respond(&mut self, request: &[u8], now: Duration) -> Response {
        self.respond_frame(request, now)
    }

    fn inject(&mut self, fault: &Fault) -> bool {
        match fault {
            Fault::OverRange => self.over_range_next = true,
            Fault::BatteryLow => self.battery_low = true,
            Fault::DropOutOfRemote => self.pc_mode = false,
            _ => return false,
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gonio_drivers::t10a::codec::{Conditions, Request, decode, decode_reading};

    fn read(m: &mut T10aSim, head: u8, now_ms: u64) -> Option<Reading> {
        let req = codec::encode(&Request::Read {
            head,
            conditions: Conditions::RUN_AUTO,
        });
        let r = m.respond_frame(&req, Duration::from_millis(now_ms));
        (!r.bytes.is_empty()).then(|| decode_reading(&decode(&r.bytes).unwrap().0).unwrap())
    }

    #[test]
    fn ignores_everything_before_pc_mode_and_bad_bcc() {
        let mut m = T10aSim::new(&[0], Box::new(|_, _| 621.0));
        assert!(read(&mut m, 0, 0).is_none());
        assert!(
            m.respond_frame(b"\x0200541   \x0314\r\n", Duration::ZERO)
                .bytes
                .is_empty(),
            "bad BCC"
        );
        assert_eq!(
            m.respond_frame(b"\x0200541   \x0313\r\n", Duration::ZERO)
                .bytes,
            b"\x020054    \x0302\r\n"
        );
        assert!(read(&mut m, 7, 0).is_none(), "no such head");
    }

    #[test]
    fn spec_reading_after_settling() {
        let mut m = T10aSim::new(&[0], Box::new(|_, _| 621.0));
        m.pc_mode = true;
        read(&mut m, 0, 0);
        let req = codec::encode(&Request::Read {
            head: 0,
            conditions: Conditions::RUN_AUTO,
        });
        let r = m.respond_frame(&req, Duration::from_millis(3500));
        assert_eq!(r.bytes, b"\x0200100 30+ 6214            \x031B\r\n");
    }

    #[test]
    fn first_value_after_an_auto_range_change_is_stale() {
        let mut m = T10aSim::new(
            &[0],
            Box::new(|_, t| {
                if t < Duration::from_secs(5) {
                    621.0
                } else {
                    6210.0
                }
            }),
        );
        m.pc_mode = true;
        read(&mut m, 0, 0);
        let a = read(&mut m, 0, 4000).unwrap();
        assert_eq!((a.illuminance_lx, a.status.range), (Some(621.0), Range(3)));
        let b = read(&mut m, 0, 5000).unwrap();
        assert_eq!(
            (b.illuminance_lx, b.status.range),
            (Some(620.0), Range(4)),
            "stale value (621 lx) on the new range's 10 lx resolution"
        );
        let c = read(&mut m, 0, 5500).unwrap();
        assert_eq!((c.illuminance_lx, c.status.range), (Some(6210.0), Range(4)));
    }

    #[test]
    fn hold_broadcast_freezes_and_over_range_is_flagged() {
        let mut m = T10aSim::new(
            &[0, 1],
            Box::new(|h, t| 100.0 * f64::from(h + 1) + t.as_secs_f64()),
        );
        m.pc_mode = true;
        read(&mut m, 0, 0);
        read(&mut m, 1, 0);
        assert!(
            m.respond_frame(
                &codec::encode(&Request::HoldAll { hold: true }),
                Duration::from_secs(4)
            )
            .bytes
            .is_empty()
        );
        let a = read(&mut m, 0, 4000).unwrap();
        let b = read(&mut m, 0, 9000).unwrap();
        assert!(a.status.hold && a.illuminance_lx == b.illuminance_lx);
        m.inject(&Fault::OverRange);
        m.respond_frame(
            &codec::encode(&Request::HoldAll { hold: false }),
            Duration::from_secs(10),
        );
        assert_eq!(
            read(&mut m, 1, 10_000).unwrap().status.error,
            HeadError::OverRange
        );
    }
}
