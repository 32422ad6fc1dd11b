//! Simulated P-9710 optometer (reference/instruments.md 2.2): several commands per LF-ended line,
//! settings acknowledged by an empty line, answers separated by `;`, errors as `?x`. Autorange
//! picks the most sensitive of 8 ranges that holds the current; above 2 mA (or above a fixed
//! range's full scale) the reply is `?16` overload. A measurement takes the integration time,
//! plus the amplifier's slew after a range change.

use std::time::Duration;

use gonio_drivers::p9710::codec::{self, RANGES};
use gonio_drivers::photocurrent::format_scientific;
use gonio_drivers::transport::PortSettings;

use crate::fault::Fault;
use crate::port::{Response, SimDevice, line_len};

/// Photocurrent at a sim time, in amperes.
pub type CurrentSource = Box<dyn FnMut(Duration) -> f64 + Send>;

/// Amplifier slew after a range change (variant -1: 2-10 ms).
pub const RANGE_SLEW: Duration = Duration::from_millis(10);

pub struct P9710Sim {
    pub autorange: bool,
    pub range: u8,
    pub integration: Duration,
    over_range_next: bool,
    source: CurrentSource,
}

impl std::fmt::Debug for P9710Sim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("P9710Sim")
            .field("autorange", &self.autorange)
            .field("range", &self.range)
            .finish_non_exhaustive()
    }
}

impl P9710Sim {
    pub fn new(source: CurrentSource) -> Self {
        P9710Sim {
            autorange: false,
            range: 0,
            integration: Duration::from_millis(100),
            over_range_next: false,
            source,
        }
    }

    /// Splits a line into commands: two capitals, then an optional signed number; spacers apart.
    fn commands(line: &str) -> Option<Vec<(String, Option<i64>, bool)>> {
        let b = line.as_bytes();
        let mut i = 0;
        let mut out = Vec::new();
        let mut spacer = false;
        while i < b.len() {
            if b",; \t".contains(&b[i]) {
                spacer = true;
                i += 1;
                continue;
            }
            if i + 2 > b.len() || !b[i].is_ascii_uppercase() || !b[i + 1].is_ascii_uppercase() {
                return None;
            }
            let name = line[i..i + 2].to_owned();
            i += 2;
            let start = i;
            while i < b.len() && (b[i].is_ascii_digit() || (i == start && b[i] == b'-')) {
                i += 1;
            }
            let arg = if i > start {
                Some(line[start..i].parse().ok()?)
            } else {
                None
            };
            out.push((name, arg, std::mem::take(&mut spacer)));
        }
        Some(out)
    }

    pub fn respond_line(&mut self, line: &str, now: Duration) -> Response {
        let Some(cmds) = Self::commands(line) else {
            return Response::now(b"?1\n".to_vec());
        };
        let mut answers: Vec<(String, bool)> = Vec::new();
        let mut delay = Duration::ZERO;
        for (name, arg, spaced) in cmds {
            match (name.as_str(), arg) {
                ("MA" | "MV", None) => {
                    let i = (self.source)(now + delay);
                    delay += self.integration;
                    let needed = codec::range_holding(i);
                    let over = std::mem::take(&mut self.over_range_next);
                    match needed {
                        Some(r) if self.autorange && !over => {
                            if r != self.range {
                                delay += RANGE_SLEW;
                                self.range = r;
                            }
                        }
                        Some(r) if !over && r >= self.range => {}
                        _ => return Response::after(b"?16\n".to_vec(), delay),
                    }
                    // 4.5 digits of the range.
                    let step = codec::range_full_scale_a(self.range) / codec::COUNTS_PER_RANGE;
                    answers.push((format_scientific((i / step).round() * step, 4), spaced));
                }
                ("GR", None) => answers.push((self.range.to_string(), spaced)),
                ("GI", None) => answers.push(("P-9710 4.7".into(), spaced)),
                ("SB", Some(p @ 0..=1)) => self.autorange = p == 1,
                ("SR", Some(p)) if (0..i64::from(RANGES)).contains(&p) => {
                    self.autorange = false;
                    self.range = p as u8;
                }
                ("SN", Some(p)) if (1..=59_999).contains(&p) => {
                    self.integration = Duration::from_micros(p as u64 * 100)
                }
                ("SO", Some(0..=1)) => {}
                ("SB" | "SR" | "SN" | "SO", _) => return Response::now(b"?8\n".to_vec()),
                _ => return Response::now(b"?1\n".to_vec()),
            }
        }
        let mut text = String::new();
        for (i, (a, spaced)) in answers.iter().enumerate() {
            if i > 0 && *spaced {
                text.push(';');
            }
            text.push_str(a);
        }
        text.push('\n');
        Response::after(text.into_bytes(), delay)
    }
}

impl SimDevice for P9710Sim {
    fn model(&self) -> &'static str {
        "P-9710"
    }

    fn port_settings(&self) -> PortSettings {
        codec::PORT
    }

    fn request_len(&self, buf: &[u8]) -> Option<usize> {
        line_len(buf, b"\n")
    }

    fn respond(&mut self, request: &[u8], now: Duration) -> Response {
        let line = String::from_utf8_lossy(request);
        self.respond_line(line.trim_end_matches(['\r', '\n']), now)
    }

    fn inject(&mut self, fault: &Fault) -> bool {
        if *fault == Fault::OverRange {
            self.over_range_next = true;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(r: Response) -> String {
        String::from_utf8(r.bytes).unwrap()
    }

    #[test]
    fn manual_exchanges() {
        let mut d = P9710Sim::new(Box::new(|_| 1.2345e-7));
        assert_eq!(text(d.respond_line("SB1", Duration::ZERO)), "\n");
        assert_eq!(text(d.respond_line("SN1000", Duration::ZERO)), "\n");
        let r = d.respond_line("MA", Duration::ZERO);
        assert_eq!(
            r.delay,
            Duration::from_millis(110),
            "integration + slew of the first range change"
        );
        assert_eq!(text(r), "+1.2345E-07\n");
        assert_eq!(
            text(d.respond_line("MA;GR", Duration::ZERO)),
            "+1.2345E-07;4\n"
        );
        assert_eq!(text(d.respond_line("XX", Duration::ZERO)), "?1\n");
        assert_eq!(text(d.respond_line("SR9", Duration::ZERO)), "?8\n");
    }

    #[test]
    fn overload_on_a_fixed_range_and_above_two_milliamps() {
        let mut d = P9710Sim::new(Box::new(|_| 5e-6));
        d.respond_line("SR4", Duration::ZERO);
        assert_eq!(text(d.respond_line("MA", Duration::ZERO)), "?16\n");
        let mut d = P9710Sim::new(Box::new(|_| 3e-3));
        d.respond_line("SB1", Duration::ZERO);
        assert_eq!(text(d.respond_line("MA", Duration::ZERO)), "?16\n");
    }
}
