//! Simulated Keithley 6485 (reference/instruments.md 2.3): SCPI commands ended by CR, replies
//! ended by LF, setting commands silent with errors queued for `SYST:ERR?`; zero check shorts the
//! input; zero correction subtracts the offset acquired with `SYST:ZCOR:ACQ`; a reading above
//! 105 % of a fixed range (or above 21 mA) is the overflow value `+9.9E37`; `READ?` takes
//! NPLC / 50 Hz.

use std::collections::VecDeque;
use std::time::Duration;

use gonio_drivers::keithley6485::codec::{self, RANGES_A, Reading};
use gonio_drivers::photocurrent::parse_number;
use gonio_drivers::transport::PortSettings;

use crate::fault::Fault;
pub use crate::p9710::CurrentSource;
use crate::port::{Response, SimDevice, line_len};

/// Input offset of the simulated amplifier, removed by zero correction.
pub const INPUT_OFFSET_A: f64 = 2.0e-13;

pub struct Keithley6485Sim {
    pub zero_check: bool,
    pub zero_correct: bool,
    pub offset_a: f64,
    pub auto_range: bool,
    pub range_a: f64,
    pub nplc: f64,
    errors: VecDeque<(i32, &'static str)>,
    over_range_next: bool,
    source: CurrentSource,
}

impl std::fmt::Debug for Keithley6485Sim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Keithley6485Sim")
            .field("range_a", &self.range_a)
            .field("auto_range", &self.auto_range)
            .finish_non_exhaustive()
    }
}

impl Keithley6485Sim {
    pub fn new(source: CurrentSource) -> Self {
        Keithley6485Sim {
            zero_check: true,
            zero_correct: false,
            offset_a: 0.0,
            auto_range: false,
            range_a: 2e-2,
            nplc: 5.0,
            errors: VecDeque::new(),
            over_range_next: false,
            source,
        }
    }

    fn queue(&mut self, code: i32, msg: &'static str) {
        if self.errors.len() < 10 {
            self.errors.push_back((code, msg));
        }
    }

    fn raw_current(&mut self, now: Duration) -> f64 {
        if self.zero_check {
            INPUT_OFFSET_A
        } else {
            (self.source)(now) + INPUT_OFFSET_A
        }
    }

    pub fn respond_line(&mut self, line: &str, now: Duration) -> Response {
        let line = line.trim();
        let (head, arg) = line
            .split_once(' ')
            .map(|(h, a)| (h, Some(a.trim())))
            .unwrap_or((line, None));
        let on_off = |a: Option<&str>| match a {
            Some("ON" | "1") => Some(true),
            Some("OFF" | "0") => Some(false),
            _ => None,
        };
        match (head.to_ascii_uppercase().as_str(), arg) {
            ("*IDN?", None) => {
                return Response::now(
                    b"KEITHLEY INSTRUMENTS INC.,MODEL 6485,4000123,B04\n".to_vec(),
                );
            }
            ("*RST", None) => {
                let source = std::mem::replace(&mut self.source, Box::new(|_| 0.0));
                *self = Keithley6485Sim::new(source);
            }
            ("*CLS", None) => self.errors.clear(),
            ("SYST:ZCH", a) => match on_off(a) {
                Some(b) => self.zero_check = b,
                None => self.queue(-224, "Illegal parameter value"),
            },
            ("SYST:ZCOR", a) => match on_off(a) {
                Some(b) => self.zero_correct = b,
                None => self.queue(-224, "Illegal parameter value"),
            },
            ("SYST:ZCOR:ACQ", None) => {
                self.offset_a = self.raw_current(now);
            }
            ("CURR:RANG", Some(a)) => match parse_number(a).filter(|v| *v > 0.0 && *v <= 2.1e-2) {
                Some(v) => {
                    self.auto_range = false;
                    self.range_a = codec::range_set_by(v);
                }
                None => self.queue(-222, "Parameter data out of range"),
            },
            ("CURR:RANG:AUTO", a) => match on_off(a) {
                Some(b) => self.auto_range = b,
                None => self.queue(-224, "Illegal parameter value"),
            },
            ("CURR:NPLC", Some(a)) => match parse_number(a).filter(|v| (0.01..=60.0).contains(v)) {
                Some(v) => self.nplc = v,
                None => self.queue(-222, "Parameter data out of range"),
            },
            ("FORM:ELEM", Some(_)) | ("INIT", None) => {}
            ("READ?", None) => {
                let delay = Duration::from_secs_f64(self.nplc / 50.0);
                let mut i = self.raw_current(now);
                if self.zero_correct {
                    i -= self.offset_a;
                }
                if self.auto_range {
                    self.range_a = codec::range_holding(i).unwrap_or(RANGES_A[RANGES_A.len() - 1]);
                }
                let over = std::mem::take(&mut self.over_range_next)
                    || i.abs() > self.range_a * codec::OVER_RANGE;
                let reading = if over {
                    Reading::Overflow
                } else {
                    let step = self.range_a / codec::COUNTS_PER_RANGE;
                    Reading::Current {
                        current_a: (i / step).round() * step,
                    }
                };
                return Response::after(codec::encode_reading(reading), delay);
            }
            ("SYST:ERR?", None) => {
                let (c, m) = self.errors.pop_front().unwrap_or((0, "No error"));
                return Response::now(format!("{c},\"{m}\"\n").into_bytes());
            }
            _ => self.queue(-113, "Undefined header"),
        }
        Response::silent()
    }
}

impl SimDevice for Keithley6485Sim {
    fn model(&self) -> &'static str {
        "Keithley 6485"
    }

    fn port_settings(&self) -> PortSettings {
        codec::PORT
    }

    fn request_len(&self, buf: &[u8]) -> Option<usize> {
        line_len(buf, b"\r")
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
    fn zero_correction_removes_the_offset_and_errors_queue() {
        let mut k = Keithley6485Sim::new(Box::new(|_| 1.234567e-9));
        for c in [
            "SYST:ZCH ON",
            "CURR:RANG 2e-9",
            "INIT",
            "SYST:ZCOR:ACQ",
            "SYST:ZCOR ON",
            "CURR:RANG:AUTO ON",
            "CURR:NPLC 1",
            "FORM:ELEM READ",
            "SYST:ZCH OFF",
        ] {
            assert!(
                k.respond_line(c, Duration::ZERO).bytes.is_empty(),
                "{c} is silent"
            );
        }
        assert_eq!(
            text(k.respond_line("SYST:ERR?", Duration::ZERO)),
            "0,\"No error\"\n"
        );
        let r = k.respond_line("READ?", Duration::ZERO);
        assert_eq!(r.delay, Duration::from_millis(20));
        assert_eq!(text(r), "+1.234570E-09\n");
        k.respond_line("CURR:NPLC 99", Duration::ZERO);
        k.respond_line("FOO", Duration::ZERO);
        assert_eq!(
            text(k.respond_line("SYST:ERR?", Duration::ZERO)),
            "-222,\"Parameter data out of range\"\n"
        );
        assert_eq!(
            text(k.respond_line("SYST:ERR?", Duration::ZERO)),
            "-113,\"Undefined header\"\n"
        );
    }

    #[test]
    fn overflow_on_a_fixed_range() {
        let mut k = Keithley6485Sim::new(Box::new(|_| 5e-6));
        k.respond_line("SYST:ZCH OFF", Duration::ZERO);
        k.respond_line("CURR:RANG 2e-6", Duration::ZERO);
        assert_eq!(
            text(k.respond_line("READ?", Duration::ZERO)),
            "+9.900000E+37\n"
        );
    }
}
