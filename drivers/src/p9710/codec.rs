//! Gigahertz-Optik P-9710 optometer, RS-232 remote mode: command lines of at most 100 characters
//! ended by LF, several commands per line (answers separated by `;` when a spacer is inserted);
//! a line of setting commands is acknowledged by an empty line, an error by `?x` with a bit mask.
//! Source: P-9710 operating manual V1.20 (firmware 4.7), reference/instruments.md 2.2.

use crate::fault::{DeviceCode, FrameError};
use crate::photocurrent::parse_number;
use crate::transport::PortSettings;

/// 9600 baud 8N1, no handshake.
pub const PORT: PortSettings = PortSettings::eight_n_one(9600);
pub const TERMINATOR: &[u8] = b"\n";
pub const MAX_LINE: usize = 100;

/// Range 0 = 2 mA full scale .. range 7 = 200 pA: 8 decades.
pub const RANGES: u8 = 8;

/// Steps of a range: the answer's five significant digits (`+x.xxxxE+xx`) over a full scale
/// that begins with 2, 4 1/2 digits.
pub const COUNTS_PER_RANGE: f64 = 20_000.0;

pub fn range_full_scale_a(range: u8) -> f64 {
    2e-3 * 10f64.powi(-i32::from(range))
}

/// The most sensitive range that holds `current_a` (what autorange settles on); `None` above
/// the least sensitive one's full scale.
pub fn range_holding(current_a: f64) -> Option<u8> {
    (0..RANGES)
        .rev()
        .find(|&r| current_a.abs() <= range_full_scale_a(r))
}

#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// `MA`: photocurrent in amperes.
    MeasureCurrent,
    /// `MV`: value with calibration factor and offset, in detector units.
    MeasureValue,
    /// `GR`: current range 0..=7.
    GetRange,
    /// `SBp`.
    SetAutorange(bool),
    /// `SRp`.
    SetRange(u8),
    /// `SNp`: integration time in 0.1 ms, 1..=59999.
    SetIntegration { tenths_ms: u32 },
    /// `SO0`: offset zero; `SO1`: offset from the last CW value (dark correction).
    SetOffsetFromLast(bool),
    /// `GI`: firmware, `P-9710 x.x`.
    Identify,
}

impl Command {
    pub fn mnemonic(&self) -> String {
        match self {
            Command::MeasureCurrent => "MA".into(),
            Command::MeasureValue => "MV".into(),
            Command::GetRange => "GR".into(),
            Command::SetAutorange(on) => format!("SB{}", u8::from(*on)),
            Command::SetRange(r) => format!("SR{r}"),
            Command::SetIntegration { tenths_ms } => format!("SN{tenths_ms}"),
            Command::SetOffsetFromLast(on) => format!("SO{}", u8::from(*on)),
            Command::Identify => "GI".into(),
        }
    }

    /// Whether the command answers with text (settings answer nothing).
    pub fn answers(&self) -> bool {
        matches!(
            self,
            Command::MeasureCurrent | Command::MeasureValue | Command::GetRange | Command::Identify
        )
    }
}

/// One line of commands; answering commands are separated by the `;` spacer.
pub fn encode(cmds: &[Command]) -> Result<Vec<u8>, FrameError> {
    let mut line = String::new();
    let mut answered = false;
    for c in cmds {
        if c.answers() && answered {
            line.push(';');
        }
        answered |= c.answers();
        line.push_str(&c.mnemonic());
    }
    if line.len() > MAX_LINE {
        return Err(FrameError::Length {
            what: "P-9710 command line",
            expected: MAX_LINE,
            found: line.len(),
        });
    }
    line.push('\n');
    Ok(line.into_bytes())
}

/// The error bits of `?x`.
pub fn error_meaning(mask: u8) -> &'static str {
    match mask {
        1 => "command not allowed",
        2 => "parameter not allowed",
        4 => "wrong code number",
        8 => "parameter out of limits",
        16 => "input signal overload",
        32 => "input signal underload",
        64 => "EEPROM write error",
        _ => "several errors",
    }
}

/// A reply line: its answers (one per answering command), or the error mask.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    Answers(Vec<String>),
    Error(u8),
}

pub fn decode(line: &[u8]) -> Result<Reply, FrameError> {
    let body = line
        .strip_suffix(TERMINATOR)
        .ok_or(FrameError::Unterminated)?;
    let text = std::str::from_utf8(body)
        .map_err(|_| FrameError::field("reply", "ASCII", String::from_utf8_lossy(body)))?;
    if let Some(mask) = text.strip_prefix('?') {
        return mask
            .parse()
            .map(Reply::Error)
            .map_err(|_| FrameError::field("error mask", "?<number>", text));
    }
    if text.is_empty() {
        return Ok(Reply::Answers(Vec::new()));
    }
    Ok(Reply::Answers(text.split(';').map(str::to_owned).collect()))
}

pub fn device_code(mask: u8) -> DeviceCode {
    DeviceCode {
        code: format!("?{mask}"),
        meaning: error_meaning(mask),
    }
}

/// A current answer `+1.2345E-07`.
pub fn parse_current(s: &str) -> Result<f64, FrameError> {
    parse_number(s).ok_or_else(|| FrameError::field("current", "+x.xxxxE+xx", s))
}

pub fn parse_range(s: &str) -> Result<u8, FrameError> {
    s.trim()
        .parse::<u8>()
        .ok()
        .filter(|&r| r < RANGES)
        .ok_or_else(|| FrameError::field("range", "0..=7", s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_lines_match_the_manual() {
        assert_eq!(encode(&[Command::SetAutorange(true)]).unwrap(), b"SB1\n");
        assert_eq!(
            encode(&[Command::SetIntegration { tenths_ms: 1000 }]).unwrap(),
            b"SN1000\n"
        );
        assert_eq!(encode(&[Command::MeasureCurrent]).unwrap(), b"MA\n");
        assert_eq!(
            encode(&[Command::MeasureValue, Command::GetRange]).unwrap(),
            b"MV;GR\n"
        );
        assert_eq!(
            encode(&[
                Command::SetRange(3),
                Command::MeasureCurrent,
                Command::GetRange
            ])
            .unwrap(),
            b"SR3MA;GR\n"
        );
        assert!(
            encode(&vec![Command::MeasureCurrent; 40]).is_err(),
            "lines over 100 characters are refused"
        );
    }

    #[test]
    fn replies_match_the_manual() {
        assert_eq!(decode(b"\n").unwrap(), Reply::Answers(vec![]));
        let Reply::Answers(a) = decode(b"+1.2345E-07\n").unwrap() else {
            panic!()
        };
        assert_eq!(parse_current(&a[0]).unwrap(), 1.2345e-7);
        let Reply::Answers(a) = decode(b"+4.5600E+02;3\n").unwrap() else {
            panic!()
        };
        assert_eq!(
            (parse_current(&a[0]).unwrap(), parse_range(&a[1]).unwrap()),
            (456.0, 3)
        );
        assert_eq!(decode(b"?16\n").unwrap(), Reply::Error(16));
        assert_eq!(error_meaning(32), "input signal underload");
        assert!(decode(b"+1.2345E-07").is_err());
        assert!(parse_current("+1.23#5E-07").is_err());
        assert!(parse_range("9").is_err());
    }

    #[test]
    fn eight_ranges_span_more_than_ten_to_the_seven() {
        assert_eq!(range_full_scale_a(0), 2e-3);
        assert!((range_full_scale_a(7) - 200e-12).abs() < 1e-24);
        assert!(range_full_scale_a(0) / range_full_scale_a(7) >= 1e7);
    }
}
