//! Simulated LS-100 / LS-110 luminance meter: the command set and replies of the communication
//! manual (reference/instruments.md 1.1), with state (remote mode, measuring mode, held value,
//! references) and the measurement time of FAST / SLOW mode. A meter out of remote mode ignores
//! everything; unknown commands get `ER00`; values above the range get `ER10`.

use std::time::Duration;

use gonio_drivers::ls100::codec::{self, Calibration, Measurement, Mode, Sampling, Value};
use gonio_drivers::transport::PortSettings;

use crate::fault::Fault;
use crate::port::{Response, SimDevice, line_len};

/// The luminance the meter sees at a sim time, in cd/m^2.
pub type LuminanceSource = Box<dyn FnMut(Duration) -> f64 + Send>;

/// LS-100 upper measuring limit (vendor sheet, unverified).
pub const MAX_LUMINANCE_CD_M2: f64 = 299_900.0;

pub struct Ls100Sim {
    pub remote: bool,
    pub mode: Mode,
    pub slow: bool,
    pub display_footlambert: bool,
    pub held: Option<f64>,
    pub reference_cd_m2: f64,
    pub user_calibration: f64,
    pub ccf: f64,
    over_range_next: bool,
    source: LuminanceSource,
}

impl std::fmt::Debug for Ls100Sim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ls100Sim")
            .field("remote", &self.remote)
            .field("mode", &self.mode)
            .finish_non_exhaustive()
    }
}

impl Ls100Sim {
    /// A meter already in remote mode (powered on with F held).
    pub fn new(source: LuminanceSource) -> Self {
        Ls100Sim {
            remote: true,
            mode: Mode::PresetCalibration,
            slow: false,
            display_footlambert: false,
            held: None,
            reference_cd_m2: 748_000.0,
            user_calibration: 1.0,
            ccf: 1.0,
            over_range_next: false,
            source,
        }
    }

    fn measurement_time(&self) -> Duration {
        Duration::from_millis(if self.slow { 400 } else { 200 })
    }

    fn reading(&self, luminance_cd_m2: f64) -> Measurement {
        let value = if self.mode == Mode::Relative {
            Value::Relative {
                percent: 100.0 * luminance_cd_m2 / self.reference_cd_m2,
            }
        } else {
            Value::Luminance {
                luminance_cd_m2,
                displayed_in_footlambert: self.display_footlambert,
            }
        };
        let calibration = match (self.mode, value) {
            (_, Value::Relative { .. }) => Calibration::None,
            (Mode::VariLumi, _) => Calibration::VariLumi,
            (Mode::VariCcf, _) => Calibration::VariCcf,
            (Mode::VariCcfLumi, _) => Calibration::LumiCcf,
            _ => Calibration::Preset,
        };
        let sampling = if self.mode == Mode::Peak {
            Sampling::Peak
        } else {
            Sampling::Continuous
        };
        Measurement {
            status: 0,
            sampling,
            calibration,
            hold: true,
            value,
        }
    }

    /// The pure step: one request line in, one reply out.
    pub fn respond_line(&mut self, line: &str, now: Duration) -> Response {
        if !self.remote {
            return Response::silent();
        }
        let (cmd, arg) = line.split_once(',').unwrap_or((line, ""));
        let ok = || Response::now(b"OK00\r\n".to_vec());
        let err = |n: u8| Response::now(format!("ER{n:02}\r\n").into_bytes());
        let number = |s: &str| {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v > 0.0)
        };
        match (cmd, arg.is_empty()) {
            ("MES", true) => {
                let l = (self.source)(now) * self.user_calibration * self.ccf;
                if std::mem::take(&mut self.over_range_next) || l > MAX_LUMINANCE_CD_M2 {
                    return Response::after(err(10).bytes, self.measurement_time());
                }
                self.held = Some(l.max(0.0));
                Response::after(
                    codec::encode_measurement(&self.reading(l.max(0.0))),
                    self.measurement_time(),
                )
            }
            ("DSR", true) => match self.held {
                Some(l) => Response::now(codec::encode_measurement(&self.reading(l))),
                None => err(11),
            },
            ("MDS", false) => match arg
                .parse::<u8>()
                .ok()
                .filter(|_| arg.len() == 2)
                .and_then(Mode::from_code)
            {
                Some(Mode::Fast) => {
                    self.slow = false;
                    ok()
                }
                Some(Mode::Slow) => {
                    self.slow = true;
                    ok()
                }
                Some(m) => {
                    self.mode = m;
                    ok()
                }
                None => err(0),
            },
            ("CLE", true) => {
                self.held = None;
                ok()
            }
            ("CMR", true) => Response::now(
                format!("OK00,c,{}\r\n", codec::six_chars(self.reference_cd_m2)).into_bytes(),
            ),
            ("CMS", true) => match self.held {
                Some(l) if l > 0.0 => {
                    self.reference_cd_m2 = l;
                    ok()
                }
                _ => err(11),
            },
            ("CMW", false) => match number(arg) {
                Some(v) => {
                    self.reference_cd_m2 = round_significant(v, 4);
                    ok()
                }
                None => err(0),
            },
            ("LMR", true) => Response::now(
                format!("OK00,c,{}\r\n", codec::six_chars(self.user_calibration)).into_bytes(),
            ),
            ("LMW", false) => match number(arg) {
                Some(v) => {
                    self.user_calibration = round_significant(v, 4);
                    ok()
                }
                None => err(0),
            },
            ("CCR", true) => Response::now(format!("OK00,{:.3}\r\n", self.ccf).into_bytes()),
            ("CCW", false) => match number(arg) {
                Some(v) => {
                    self.ccf = round_significant(v, 4);
                    ok()
                }
                None => err(0),
            },
            _ => err(0),
        }
    }
}

fn round_significant(v: f64, digits: i32) -> f64 {
    let scale = 10f64.powi(digits - 1 - v.abs().log10().floor() as i32);
    (v * scale).round() / scale
}

impl SimDevice for Ls100Sim {
    fn model(&self) -> &'static str {
        "LS-100"
    }

    fn port_settings(&self) -> PortSettings {
        codec::PORT
    }

    fn request_len(&self, buf: &[u8]) -> Option<usize> {
        line_len(buf, b"\r\n")
    }

    fn respond(&mut self, request: &[u8], now: Duration) -> Response {
        let line = String::from_utf8_lossy(request);
        self.respond_line(line.trim_end_matches(['\r', '\n']), now)
    }

    fn inject(&mut self, fault: &Fault) -> bool {
        match fault {
            Fault::OverRange => self.over_range_next = true,
            Fault::DropOutOfRemote => self.remote = false,
            _ => return false,
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meter(l: f64) -> Ls100Sim {
        Ls100Sim::new(Box::new(move |_| l))
    }

    fn text(r: Response) -> String {
        String::from_utf8(r.bytes).unwrap()
    }

    #[test]
    fn answers_like_the_manual() {
        let mut m = meter(125.35 * codec::CD_M2_PER_FOOTLAMBERT);
        assert_eq!(text(m.respond_line("MDS,04", Duration::ZERO)), "OK00\r\n");
        m.display_footlambert = true;
        let r = m.respond_line("MES", Duration::ZERO);
        assert_eq!(r.delay, Duration::from_millis(200));
        assert_eq!(text(r), "OK00,CfPH125.35\r\n");
        assert_eq!(
            text(m.respond_line("CMR", Duration::ZERO)),
            "OK00,c,748000\r\n"
        );
        assert_eq!(text(m.respond_line("XYZ", Duration::ZERO)), "ER00\r\n");
        assert_eq!(text(m.respond_line("MDS,4", Duration::ZERO)), "ER00\r\n");
        m.respond_line("CMW,123.45", Duration::ZERO);
        assert_eq!(
            m.reference_cd_m2, 123.5,
            "4 significant digits, the fifth rounded"
        );
    }

    #[test]
    fn over_range_and_leaving_remote_mode() {
        let mut m = meter(400_000.0);
        assert_eq!(text(m.respond_line("MES", Duration::ZERO)), "ER10\r\n");
        let mut m = meter(10.0);
        assert_eq!(
            text(m.respond_line("DSR", Duration::ZERO)),
            "ER11\r\n",
            "nothing held yet"
        );
        assert!(m.inject(&Fault::DropOutOfRemote));
        assert!(m.respond_line("MES", Duration::ZERO).bytes.is_empty());
    }

    #[test]
    fn relative_mode_uses_the_reference() {
        let mut m = meter(37_400.0);
        m.respond_line("CMW,74800", Duration::ZERO);
        m.respond_line("MDS,05", Duration::ZERO);
        assert_eq!(
            text(m.respond_line("MES", Duration::ZERO)),
            "OK00,C% H50.000\r\n"
        );
    }
}
