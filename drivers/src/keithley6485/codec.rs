//! Keithley 6485 SCPI over RS-232: commands ended by CR, replies ended by LF (the terminator we
//! configure), ASCII data only. `READ?` with `FORM:ELEM READ` answers one reading; overflow reads
//! `+9.9E37` and invalid data `+9.91E37`. Setting commands answer nothing: errors wait in the
//! `SYST:ERR?` queue (`0,"No error"`, `-113,"Undefined header"`).
//! Source: Keithley "Model 6485 Picoammeter Instruction Manual" (6485-901-01) pages 4-2..4-6,
//! 9-16, 13-4, I-15, as summarised in reference/instruments.md 2.3.

use crate::fault::{DeviceCode, FrameError};
use crate::photocurrent::{format_scientific, parse_number};
use crate::transport::PortSettings;

/// 9600 baud 8N1, no flow control (the 6485 supports 300..57600, 7/8 bits, N/E/O; the lab's
/// meter is set to this in its menu).
pub const PORT: PortSettings = PortSettings::eight_n_one(9600);
pub const COMMAND_END: &[u8] = b"\r";
pub const REPLY_END: &[u8] = b"\n";

/// `+9.9E37`: the reading overflowed its range.
pub const OVERFLOW: f64 = 9.9e37;
/// `+9.91E37`: not a number (invalid data).
pub const INVALID: f64 = 9.91e37;

/// Full scales of the 8 current ranges, 2 nA .. 20 mA.
pub const RANGES_A: [f64; 8] = [2e-9, 2e-8, 2e-7, 2e-6, 2e-5, 2e-4, 2e-3, 2e-2];

/// Steps of a range's full scale: 5 1/2 digits (10 fA on the 2 nA range).
pub const COUNTS_PER_RANGE: f64 = 200_000.0;

/// A range reads up to 105 % of its full scale; autorange goes up beyond that.
pub const OVER_RANGE: f64 = 1.05;

/// The most sensitive range that holds `current_a` (the one autorange settles on: it
/// down-ranges as soon as a reading fits a more sensitive range); `None` above the least
/// sensitive one.
pub fn range_holding(current_a: f64) -> Option<f64> {
    RANGES_A
        .iter()
        .copied()
        .find(|r| current_a.abs() <= r * OVER_RANGE)
}

/// The range `CURR:RANG v` sets: the most sensitive one whose full scale is `v` amperes or
/// more (the least sensitive one above them all).
pub fn range_set_by(v: f64) -> f64 {
    RANGES_A
        .iter()
        .copied()
        .find(|r| v <= r * (1.0 + 1e-4))
        .unwrap_or(RANGES_A[RANGES_A.len() - 1])
}

#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    Identify,
    Reset,
    ClearStatus,
    ZeroCheck(bool),
    /// `CURR:RANG v`: the smallest range that holds `v` amperes.
    Range(f64),
    AutoRange(bool),
    /// Power-line cycles of integration, 0.01..=60.
    Nplc(f64),
    /// `FORM:ELEM READ`: replies carry the reading alone.
    ReadingOnly,
    Init,
    ZeroCorrectAcquire,
    ZeroCorrect(bool),
    /// `READ?` = INIT + FETCh?.
    Read,
    /// `SYST:ERR?`: the oldest queued error.
    NextError,
}

impl Command {
    pub fn text(&self) -> String {
        let on = |b: bool| if b { "ON" } else { "OFF" };
        match self {
            Command::Identify => "*IDN?".into(),
            Command::Reset => "*RST".into(),
            Command::ClearStatus => "*CLS".into(),
            Command::ZeroCheck(b) => format!("SYST:ZCH {}", on(*b)),
            Command::Range(v) => format!("CURR:RANG {}", format_range(*v)),
            Command::AutoRange(b) => format!("CURR:RANG:AUTO {}", on(*b)),
            Command::Nplc(n) => format!("CURR:NPLC {}", trim_float(*n)),
            Command::ReadingOnly => "FORM:ELEM READ".into(),
            Command::Init => "INIT".into(),
            Command::ZeroCorrectAcquire => "SYST:ZCOR:ACQ".into(),
            Command::ZeroCorrect(b) => format!("SYST:ZCOR {}", on(*b)),
            Command::Read => "READ?".into(),
            Command::NextError => "SYST:ERR?".into(),
        }
    }

    pub fn is_query(&self) -> bool {
        self.text().ends_with('?')
    }
}

fn format_range(v: f64) -> String {
    // `2e-9`, as the manual writes it.
    let exp = v.abs().log10().floor() as i32;
    let mant = v / 10f64.powi(exp);
    format!("{}e{exp}", trim_float((mant * 1000.0).round() / 1000.0))
}

fn trim_float(v: f64) -> String {
    let s = format!("{v}");
    s.strip_suffix(".0").map(str::to_owned).unwrap_or(s)
}

pub fn encode(cmd: &Command) -> Vec<u8> {
    let mut out = cmd.text().into_bytes();
    out.extend_from_slice(COMMAND_END);
    out
}

/// A decoded reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reading {
    Current { current_a: f64 },
    Overflow,
    Invalid,
}

pub fn decode_reading(line: &[u8]) -> Result<Reading, FrameError> {
    let text = reply_text(line)?;
    // With more elements selected the reading comes first; the unit suffix `A` may follow it.
    let first = text.split(',').next().unwrap_or("");
    let number = first.trim().trim_end_matches('A');
    let v =
        parse_number(number).ok_or_else(|| FrameError::field("reading", "+d.ddddddE+dd", text))?;
    Ok(if (v - INVALID).abs() < 1e34 {
        Reading::Invalid
    } else if v >= OVERFLOW * 0.999 {
        Reading::Overflow
    } else {
        Reading::Current { current_a: v }
    })
}

pub fn encode_reading(r: Reading) -> Vec<u8> {
    let s = match r {
        Reading::Current { current_a } => format_scientific(current_a, 6),
        Reading::Overflow => "+9.900000E+37".into(),
        Reading::Invalid => "+9.910000E+37".into(),
    };
    format!("{s}\n").into_bytes()
}

/// `SYST:ERR?` answer: code and message.
pub fn decode_error(line: &[u8]) -> Result<(i32, String), FrameError> {
    let text = reply_text(line)?;
    let (code, msg) = text
        .split_once(',')
        .ok_or_else(|| FrameError::field("error", "<code>,\"<message>\"", text))?;
    let code: i32 = code
        .trim()
        .parse()
        .map_err(|_| FrameError::field("error code", "an integer", code))?;
    Ok((code, msg.trim().trim_matches('"').to_owned()))
}

pub fn error_code(code: i32, message: &str) -> DeviceCode {
    let meaning = match code {
        -113 => "undefined header",
        -222 => "parameter data out of range",
        -224 => "illegal parameter value",
        -350 => "error queue overflow",
        _ if code < 0 => "SCPI error",
        _ => "device-specific error",
    };
    DeviceCode {
        code: format!("{code},\"{message}\""),
        meaning,
    }
}

pub fn reply_text(line: &[u8]) -> Result<&str, FrameError> {
    let body = line
        .strip_suffix(REPLY_END)
        .ok_or(FrameError::Unterminated)?;
    let body = body.strip_suffix(b"\r").unwrap_or(body);
    std::str::from_utf8(body)
        .map_err(|_| FrameError::field("reply", "ASCII", String::from_utf8_lossy(body)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_match_the_manual_session() {
        let session = [
            (Command::Identify, "*IDN?\r"),
            (Command::Reset, "*RST\r"),
            (Command::ZeroCheck(true), "SYST:ZCH ON\r"),
            (Command::Range(2e-9), "CURR:RANG 2e-9\r"),
            (Command::Init, "INIT\r"),
            (Command::ZeroCorrectAcquire, "SYST:ZCOR:ACQ\r"),
            (Command::ZeroCorrect(true), "SYST:ZCOR ON\r"),
            (Command::AutoRange(true), "CURR:RANG:AUTO ON\r"),
            (Command::Nplc(1.0), "CURR:NPLC 1\r"),
            (Command::ReadingOnly, "FORM:ELEM READ\r"),
            (Command::ZeroCheck(false), "SYST:ZCH OFF\r"),
            (Command::Read, "READ?\r"),
            (Command::NextError, "SYST:ERR?\r"),
        ];
        for (c, text) in session {
            assert_eq!(encode(&c), text.as_bytes());
        }
        assert_eq!(encode(&Command::Nplc(0.1)), b"CURR:NPLC 0.1\r");
        assert!(Command::Read.is_query() && !Command::Init.is_query());
    }

    #[test]
    fn readings_overflow_and_invalid_data() {
        assert_eq!(
            decode_reading(b"+1.234567E-09\n").unwrap(),
            Reading::Current {
                current_a: 1.234567e-9
            }
        );
        assert_eq!(
            decode_reading(b"+1.040564E-06A,+2.236299E+02,+1.380000E+02\n").unwrap(),
            Reading::Current {
                current_a: 1.040564e-6
            }
        );
        assert_eq!(decode_reading(b"+9.9E37\n").unwrap(), Reading::Overflow);
        assert_eq!(decode_reading(b"+9.91E37\n").unwrap(), Reading::Invalid);
        assert_eq!(
            decode_reading(&encode_reading(Reading::Overflow)).unwrap(),
            Reading::Overflow
        );
        assert!(decode_reading(b"+1.23#567E-09\n").is_err());
        assert!(decode_reading(b"+1.234567E-09").is_err());
    }

    #[test]
    fn error_queue_replies() {
        assert_eq!(
            decode_error(b"0,\"No error\"\n").unwrap(),
            (0, "No error".into())
        );
        assert_eq!(
            decode_error(b"-113,\"Undefined header\"\n").unwrap(),
            (-113, "Undefined header".into())
        );
        assert_eq!(
            error_code(-113, "Undefined header").meaning,
            "undefined header"
        );
    }

    #[test]
    fn ranges_span_seven_decades() {
        const { assert!(RANGES_A[7] / RANGES_A[0] >= 1e7) };
    }

    #[test]
    fn autorange_holds_a_current_up_to_105_percent_and_curr_rang_rounds_up() {
        assert_eq!(range_holding(0.0), Some(2e-9));
        assert_eq!(range_holding(-2.1e-9), Some(2e-9));
        assert_eq!(range_holding(2.2e-9), Some(2e-8));
        assert_eq!(range_holding(2.2e-2), None);
        assert_eq!(range_set_by(2e-9), 2e-9);
        assert_eq!(range_set_by(2.1e-9), 2e-8);
        assert_eq!(range_set_by(1.0), 2e-2);
        assert_eq!(RANGES_A[0] / COUNTS_PER_RANGE, 1e-14, "10 fA on 2 nA");
    }
}
