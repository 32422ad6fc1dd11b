//! Konica Minolta LS-100 / LS-110 luminance meter, RS-232C two-way mode: ASCII commands and
//! fixed-length replies, each line ended by CR LF; replies open with `OKnn` or `ERnn`.
//! Source: "LUMINANCE METER LS-100/LS-110 Communication Manual" (Minolta 2000, 9222-1842-12), as
//! summarised in reference/instruments.md 1.1. The manual's CCW example prints `LMW` (a typo).

use crate::fault::{DeviceCode, FrameError};
use crate::transport::{FlowControl, Parity, PortSettings};

/// 4800 baud, 7 data bits, even parity, 2 stop bits. The meter hands packets over only while the
/// host's RTS (its CTS) is high, so RTS and DTR are asserted.
pub const PORT: PortSettings = PortSettings {
    baud: 4800,
    data_bits: 7,
    parity: Parity::Even,
    stop_bits: 2,
    flow: FlowControl::None,
    rts: Some(true),
    dtr: Some(true),
};

pub const TERMINATOR: &[u8] = b"\r\n";

/// 1 fL = 1/pi cd/ft^2 = 3.4262591 cd/m^2 (the manual rounds to 3.426).
pub const CD_M2_PER_FOOTLAMBERT: f64 = 3.426_259_099_635_39;

/// Measuring modes of `MDS,nn`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    PresetCalibration = 0,
    VariCcf = 1,
    VariLumi = 2,
    VariCcfLumi = 3,
    Absolute = 4,
    Relative = 5,
    Fast = 6,
    Slow = 7,
    Peak = 8,
    Continuous = 9,
}

impl Mode {
    pub fn from_code(n: u8) -> Option<Mode> {
        use Mode::*;
        [
            PresetCalibration,
            VariCcf,
            VariLumi,
            VariCcfLumi,
            Absolute,
            Relative,
            Fast,
            Slow,
            Peak,
            Continuous,
        ]
        .get(usize::from(n))
        .copied()
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// `MES`: measure once in the current mode.
    Measure,
    /// `DSR`: the held (displayed) value.
    ReadDisplayed,
    SetMode(Mode),
    /// `CLE`: clear memory.
    Clear,
    /// `CMR`: read the 100 % reference.
    ReadReference,
    /// `CMS`: store the current value as the 100 % reference.
    StoreReference,
    /// `CMW,v`: the meter keeps 4 significant digits.
    WriteReference(f64),
    ReadUserCalibration,
    WriteUserCalibration(f64),
    /// `CCR`: colour-correction factor.
    ReadCcf,
    WriteCcf(f64),
}

impl Command {
    /// Safe to repeat when a reply is lost: reads, and writes of an absolute value. A repeated
    /// `MES` measures again, which is acceptable (and logged by the driver).
    pub fn is_idempotent(&self) -> bool {
        !matches!(self, Command::Clear | Command::StoreReference)
    }

    /// What the reply to this command carries.
    pub fn reply_kind(&self) -> ReplyKind {
        match self {
            Command::Measure | Command::ReadDisplayed => ReplyKind::Measurement,
            Command::ReadReference | Command::ReadUserCalibration => ReplyKind::UnitValue,
            Command::ReadCcf => ReplyKind::Value,
            _ => ReplyKind::Status,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyKind {
    Status,
    Measurement,
    UnitValue,
    Value,
}

/// The request bytes, CR LF included.
pub fn encode(cmd: &Command) -> Vec<u8> {
    let body = match cmd {
        Command::Measure => "MES".to_owned(),
        Command::ReadDisplayed => "DSR".to_owned(),
        Command::SetMode(m) => format!("MDS,{:02}", *m as u8),
        Command::Clear => "CLE".to_owned(),
        Command::ReadReference => "CMR".to_owned(),
        Command::StoreReference => "CMS".to_owned(),
        Command::WriteReference(v) => format!("CMW,{}", four_significant(*v)),
        Command::ReadUserCalibration => "LMR".to_owned(),
        Command::WriteUserCalibration(v) => format!("LMW,{}", four_significant(*v)),
        Command::ReadCcf => "CCR".to_owned(),
        Command::WriteCcf(v) => format!("CCW,{v:.3}"),
    };
    let mut out = body.into_bytes();
    out.extend_from_slice(TERMINATOR);
    out
}

/// The meter keeps 4 significant digits and rounds the fifth; send no more than it keeps.
fn four_significant(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let digits = v.abs().log10().floor() as i32 + 1;
    let decimals = (4 - digits).max(0) as usize;
    format!("{v:.decimals$}")
}

/// PEAK/CONT flag (position 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sampling {
    Continuous,
    Peak,
}

/// Calibration flag (position 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Calibration {
    Preset,
    VariLumi,
    VariCcf,
    LumiCcf,
    /// Blank in % mode.
    None,
}

/// What the value field means (flag position 2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// Normalised to cd/m^2 whatever unit the meter displayed.
    Luminance {
        luminance_cd_m2: f64,
        displayed_in_footlambert: bool,
    },
    /// Relative to the 100 % reference.
    Relative { percent: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub status: u8,
    pub sampling: Sampling,
    pub calibration: Calibration,
    /// `H`: the held value; `M`: the continuous-output value.
    pub hold: bool,
    pub value: Value,
}

/// A decoded reply.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    Ok { status: u8 },
    Measurement(Measurement),
    UnitValue { status: u8, unit: char, value: f64 },
    Value { status: u8, value: f64 },
}

/// An `ERnn` reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ErrorReply(pub u8);

impl ErrorReply {
    pub fn meaning(self) -> &'static str {
        match self.0 {
            0 => {
                "command error (unknown command, parameter out of range, or unterminated for >5 s)"
            }
            1 => "setting error",
            10 => "measuring range over",
            11 => "memory value error",
            19 => "display range over",
            20 => "EEPROM error, needs repair",
            30 => "battery exhausted",
            _ => "undocumented error",
        }
    }

    /// `ER10` and `ER19` say the value is out of range, not that the meter failed.
    pub fn is_over_range(self) -> bool {
        matches!(self.0, 10 | 19)
    }

    pub fn code(self) -> DeviceCode {
        DeviceCode {
            code: format!("ER{:02}", self.0),
            meaning: self.meaning(),
        }
    }
}

/// Decodes one reply line (CR LF included) as the answer to a command of `kind`.
/// `Err(Ok(e))` is a device error; `Err(Err(f))` an unparseable line.
pub fn decode(line: &[u8], kind: ReplyKind) -> Result<Reply, Result<ErrorReply, FrameError>> {
    let body = line
        .strip_suffix(TERMINATOR)
        .ok_or(Err(FrameError::Unterminated))?;
    let text = std::str::from_utf8(body).map_err(|_| {
        Err(FrameError::field(
            "reply",
            "ASCII",
            String::from_utf8_lossy(body),
        ))
    })?;
    if body.len() < 4 {
        return Err(Err(FrameError::Length {
            what: "status",
            expected: 4,
            found: body.len(),
        }));
    }
    let (head, rest) = text.split_at(4);
    let status = |s: &str| {
        s.parse::<u8>()
            .ok()
            .filter(|_| s.bytes().all(|b| b.is_ascii_digit()))
    };
    if let Some(code) = head.strip_prefix("ER") {
        let n = status(code).ok_or_else(|| Err(FrameError::field("status", "ERnn", head)))?;
        return if rest.is_empty() {
            Err(Ok(ErrorReply(n)))
        } else {
            Err(Err(FrameError::field("error reply", "ERnn alone", text)))
        };
    }
    let code = head
        .strip_prefix("OK")
        .and_then(status)
        .ok_or_else(|| Err(FrameError::field("status", "OKnn or ERnn", head)))?;
    let fail = |e: FrameError| Err(e);
    match kind {
        ReplyKind::Status => {
            if rest.is_empty() {
                Ok(Reply::Ok { status: code })
            } else {
                Err(fail(FrameError::field("status reply", "OKnn alone", text)))
            }
        }
        ReplyKind::Measurement => {
            let rest = rest
                .strip_prefix(',')
                .ok_or_else(|| fail(FrameError::field("separator", "','", rest)))?;
            // Whether a space follows the comma is not settled by the manual's typesetting: take the
            // four flags by position after at most one leading space, then trim the 6-char value.
            let rest = if rest.len() == 11 {
                rest.strip_prefix(' ').unwrap_or(rest)
            } else {
                rest
            };
            if rest.len() != 10 {
                return Err(fail(FrameError::Length {
                    what: "measurement (4 flags + 6-char value)",
                    expected: 10,
                    found: rest.len(),
                }));
            }
            let f: Vec<char> = rest[..4].chars().collect();
            let sampling = match f[0] {
                'C' => Sampling::Continuous,
                'P' => Sampling::Peak,
                c => {
                    return Err(fail(FrameError::field(
                        "PEAK/CONT flag",
                        "C or P",
                        c.to_string(),
                    )));
                }
            };
            let calibration = match f[2] {
                'P' => Calibration::Preset,
                'L' => Calibration::VariLumi,
                'K' => Calibration::VariCcf,
                'T' => Calibration::LumiCcf,
                ' ' => Calibration::None,
                c => {
                    return Err(fail(FrameError::field(
                        "calibration flag",
                        "P, L, K, T or blank",
                        c.to_string(),
                    )));
                }
            };
            let hold = match f[3] {
                'H' => true,
                'M' => false,
                c => {
                    return Err(fail(FrameError::field(
                        "value kind flag",
                        "H or M",
                        c.to_string(),
                    )));
                }
            };
            let raw = rest[4..].trim();
            let v: f64 = raw
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| fail(FrameError::field("value", "a decimal number", raw)))?;
            let value = match f[1] {
                'c' => Value::Luminance {
                    luminance_cd_m2: v,
                    displayed_in_footlambert: false,
                },
                'f' => Value::Luminance {
                    luminance_cd_m2: v * CD_M2_PER_FOOTLAMBERT,
                    displayed_in_footlambert: true,
                },
                '%' => Value::Relative { percent: v },
                c => {
                    return Err(fail(FrameError::field(
                        "unit flag",
                        "c, f or %",
                        c.to_string(),
                    )));
                }
            };
            Ok(Reply::Measurement(Measurement {
                status: code,
                sampling,
                calibration,
                hold,
                value,
            }))
        }
        ReplyKind::UnitValue => {
            let mut parts = rest.strip_prefix(',').unwrap_or("").splitn(2, ',');
            let unit = parts
                .next()
                .and_then(|u| u.trim().chars().next())
                .ok_or_else(|| fail(FrameError::field("unit", "c or f", rest)))?;
            let raw = parts.next().unwrap_or("").trim();
            let value = raw
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| fail(FrameError::field("value", "a decimal number", raw)))?;
            Ok(Reply::UnitValue {
                status: code,
                unit,
                value,
            })
        }
        ReplyKind::Value => {
            let raw = rest.strip_prefix(',').unwrap_or("").trim();
            let value = raw
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| fail(FrameError::field("value", "a decimal number", raw)))?;
            Ok(Reply::Value {
                status: code,
                value,
            })
        }
    }
}

/// Encodes a measurement reply as the meter sends it (used by the simulator): `OKnn,` 4 flags,
/// the value right-justified in 6 characters, CR LF.
pub fn encode_measurement(m: &Measurement) -> Vec<u8> {
    let (unit, v) = match m.value {
        Value::Luminance {
            luminance_cd_m2,
            displayed_in_footlambert: true,
        } => ('f', luminance_cd_m2 / CD_M2_PER_FOOTLAMBERT),
        Value::Luminance {
            luminance_cd_m2, ..
        } => ('c', luminance_cd_m2),
        Value::Relative { percent } => ('%', percent),
    };
    let s = match m.sampling {
        Sampling::Continuous => 'C',
        Sampling::Peak => 'P',
    };
    let c = match m.calibration {
        Calibration::Preset => 'P',
        Calibration::VariLumi => 'L',
        Calibration::VariCcf => 'K',
        Calibration::LumiCcf => 'T',
        Calibration::None => ' ',
    };
    let h = if m.hold { 'H' } else { 'M' };
    format!("OK{:02},{s}{unit}{c}{h}{:>6}\r\n", m.status, six_chars(v)).into_bytes()
}

/// A value in at most 6 characters with as many decimals as fit (5 significant digits at most).
pub fn six_chars(v: f64) -> String {
    for decimals in (0..=4).rev() {
        let s = format!("{v:.decimals$}");
        let digits = s.bytes().filter(u8::is_ascii_digit).count();
        if s.len() <= 6 && digits <= 5 {
            return s;
        }
    }
    format!("{v:.0}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_are_byte_exact_with_the_manual() {
        assert_eq!(
            encode(&Command::SetMode(Mode::Absolute)),
            b"\x4D\x44\x53\x2C\x30\x34\x0D\x0A"
        );
        assert_eq!(encode(&Command::Measure), b"\x4D\x45\x53\x0D\x0A");
        assert_eq!(encode(&Command::ReadDisplayed), b"DSR\r\n");
        assert_eq!(encode(&Command::WriteReference(123.4)), b"CMW,123.4\r\n");
        assert_eq!(
            encode(&Command::WriteReference(748_000.0)),
            b"CMW,748000\r\n"
        );
        assert_eq!(encode(&Command::WriteCcf(1.05)), b"CCW,1.050\r\n");
        assert_eq!(encode(&Command::ReadCcf), b"CCR\r\n");
        assert_eq!(
            encode(&Command::WriteUserCalibration(2.5)),
            b"LMW,2.500\r\n"
        );
    }

    #[test]
    fn manual_measurement_in_footlambert_is_normalised_to_cd_m2() {
        let r = decode(b"OK00,CfPH125.35\r\n", ReplyKind::Measurement).unwrap();
        let Reply::Measurement(m) = r else {
            panic!("{r:?}")
        };
        assert_eq!(
            (m.sampling, m.calibration, m.hold),
            (Sampling::Continuous, Calibration::Preset, true)
        );
        let Value::Luminance {
            luminance_cd_m2,
            displayed_in_footlambert,
        } = m.value
        else {
            panic!()
        };
        assert!(displayed_in_footlambert);
        assert!((luminance_cd_m2 - 429.48).abs() < 0.01, "{luminance_cd_m2}");
    }

    #[test]
    fn manual_relative_reading_with_blank_flag() {
        let Reply::Measurement(m) = decode(b"OK00,P% H 83.02\r\n", ReplyKind::Measurement).unwrap()
        else {
            panic!()
        };
        assert_eq!(
            (m.sampling, m.calibration),
            (Sampling::Peak, Calibration::None)
        );
        assert_eq!(m.value, Value::Relative { percent: 83.02 });
        // The same with a space after the comma, which the manual's typesetting may have lost.
        assert!(decode(b"OK00, P% H 83.02\r\n", ReplyKind::Measurement).is_ok());
    }

    #[test]
    fn manual_reference_reply_and_errors() {
        assert_eq!(
            decode(b"OK00,c,748000\r\n", ReplyKind::UnitValue).unwrap(),
            Reply::UnitValue {
                status: 0,
                unit: 'c',
                value: 748_000.0
            }
        );
        assert_eq!(
            decode(b"OK00\r\n", ReplyKind::Status).unwrap(),
            Reply::Ok { status: 0 }
        );
        let e = decode(b"ER10\r\n", ReplyKind::Measurement)
            .unwrap_err()
            .unwrap();
        assert!(e.is_over_range());
        assert_eq!(e.code().code, "ER10");
        assert!(
            !decode(b"ER30\r\n", ReplyKind::Status)
                .unwrap_err()
                .unwrap()
                .is_over_range()
        );
    }

    #[test]
    fn damaged_replies_are_frame_errors_never_values() {
        for bad in [
            &b"OK00,CfPH125.35"[..],
            b"OK00,CfPH12#.35\r\n",
            b"OK00,CfP\r\n",
            b"O#00\r\n",
            b"OK00,XfPH125.35\r\n",
            b"\r\n",
        ] {
            assert!(
                matches!(decode(bad, ReplyKind::Measurement), Err(Err(_))),
                "{:?}",
                bad.escape_ascii().to_string()
            );
        }
    }

    #[test]
    fn encoded_measurements_decode_back() {
        for v in [0.001, 1.0, 125.35, 9999.9, 299_900.0] {
            let m = Measurement {
                status: 0,
                sampling: Sampling::Continuous,
                calibration: Calibration::Preset,
                hold: true,
                value: Value::Luminance {
                    luminance_cd_m2: v,
                    displayed_in_footlambert: false,
                },
            };
            let bytes = encode_measurement(&m);
            assert_eq!(bytes.len(), 17, "{:?}", bytes.escape_ascii().to_string());
            let Reply::Measurement(back) = decode(&bytes, ReplyKind::Measurement).unwrap() else {
                panic!()
            };
            let Value::Luminance {
                luminance_cd_m2, ..
            } = back.value
            else {
                panic!()
            };
            assert!(
                (luminance_cd_m2 - v).abs() <= v * 1e-4,
                "{v} -> {luminance_cd_m2}"
            );
        }
        assert_eq!(
            encode_measurement(&Measurement {
                status: 0,
                sampling: Sampling::Continuous,
                calibration: Calibration::Preset,
                hold: true,
                value: Value::Luminance {
                    luminance_cd_m2: 125.35 * CD_M2_PER_FOOTLAMBERT,
                    displayed_in_footlambert: true
                }
            }),
            b"OK00,CfPH125.35\r\n"
        );
    }
}

#[cfg(test)]
mod laws {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]
        #[test]
        fn measurements_decode_back_within_the_displayed_digits(v in 0.001f64..299_900.0, fl: bool, peak: bool) {
            let m = Measurement {
                status: 0,
                sampling: if peak { Sampling::Peak } else { Sampling::Continuous },
                calibration: Calibration::Preset,
                hold: true,
                value: Value::Luminance { luminance_cd_m2: v, displayed_in_footlambert: fl },
            };
            let bytes = encode_measurement(&m);
            prop_assert_eq!(bytes.len(), 17);
            let Ok(Reply::Measurement(back)) = decode(&bytes, ReplyKind::Measurement) else { return Err(TestCaseError::fail("undecodable")) };
            let Value::Luminance { luminance_cd_m2, displayed_in_footlambert } = back.value else { return Err(TestCaseError::fail("kind")) };
            prop_assert_eq!(displayed_in_footlambert, fl);
            // 5 significant digits at most, and at least 0.0001 absolute.
            prop_assert!((luminance_cd_m2 - v).abs() <= v * 1e-4 + 1e-3, "{} -> {}", v, luminance_cd_m2);
            prop_assert_eq!(back.sampling, m.sampling);
        }
    }
}
