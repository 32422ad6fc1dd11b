//! T-10A frames: STX head(2) cmd(2) param/status(4) [data 3 x 6] ETX BCC(2) CR LF; 14 bytes short,
//! 32 bytes long (replies to commands 10 and 11). BCC is the XOR of every byte after STX up to and
//! including ETX, as two hex digits (sent uppercase, compared case-insensitively). A request with a
//! wrong BCC gets no reply at all.
//! Source: "Illuminance Meter T-10A Communication Specifications", KMSE A58U-CS.01.02E rev. 1.02
//! (2013), as summarised in reference/instruments.md 1.4.

use crate::fault::FrameError;
use crate::transport::{FlowControl, Parity, PortSettings};

/// 9600 baud, 7 data bits, even parity, 1 stop bit, half duplex, no flow control.
pub const PORT: PortSettings = PortSettings {
    baud: 9600,
    data_bits: 7,
    parity: Parity::Even,
    stop_bits: 1,
    flow: FlowControl::None,
    rts: None,
    dtr: None,
};

pub const STX: u8 = 0x02;
pub const ETX: u8 = 0x03;
pub const SHORT_LEN: usize = 14;
pub const LONG_LEN: usize = 32;
/// Heads are addressed 00..=29; 99 is the broadcast address of command 55.
pub const BROADCAST: u8 = 99;

/// XOR of every byte after STX up to and including ETX.
pub fn bcc(body_and_etx: &[u8]) -> u8 {
    body_and_etx.iter().fold(0, |acc, b| acc ^ b)
}

/// Measuring range (`RNG`): 0 auto, 1..=5 fixed, full scale 29.99 lx .. 299 900 lx.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Range(pub u8);

impl Range {
    pub const AUTO: Range = Range(0);

    /// Decimal exponent of one count on range 1..=5 (0.01 lx on range 1 .. 100 lx on range 5).
    pub fn resolution_exponent(self) -> i32 {
        i32::from(self.0.clamp(1, 5)) - 3
    }

    /// Full scale in lux of a fixed range.
    pub fn full_scale_lx(self) -> f64 {
        2999.0 * 10f64.powi(self.resolution_exponent())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Conditions {
    pub hold: bool,
    pub ccf: bool,
    pub range: Range,
}

impl Conditions {
    pub const RUN_AUTO: Conditions = Conditions {
        hold: false,
        ccf: false,
        range: Range::AUTO,
    };

    fn param(self) -> [u8; 4] {
        [
            if self.hold { b'1' } else { b'0' },
            if self.ccf { b'3' } else { b'2' },
            b'0' + self.range.0.min(5),
            b'0',
        ]
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// Command 54, `1   `, head 00: the only command a meter in normal mode accepts.
    PcMode,
    /// Command 10: Ev, delta Ev and % of the latest measurement (it does not trigger one).
    Read { head: u8, conditions: Conditions },
    /// Command 11: integrated Ev, time, integrated Ev / time.
    ReadIntegrated { head: u8, conditions: Conditions },
    /// Command 28.
    ClearIntegration { head: u8 },
    /// Command 55 to head 99: hold (or run) every head at once. No reply.
    HoldAll { hold: bool },
}

impl Request {
    pub fn head(self) -> u8 {
        match self {
            Request::PcMode => 0,
            Request::Read { head, .. }
            | Request::ReadIntegrated { head, .. }
            | Request::ClearIntegration { head } => head,
            Request::HoldAll { .. } => BROADCAST,
        }
    }

    pub fn command(self) -> u8 {
        match self {
            Request::PcMode => 54,
            Request::Read { .. } => 10,
            Request::ReadIntegrated { .. } => 11,
            Request::ClearIntegration { .. } => 28,
            Request::HoldAll { .. } => 55,
        }
    }

    pub fn expects_reply(self) -> bool {
        !matches!(self, Request::HoldAll { .. })
    }

    pub fn is_idempotent(self) -> bool {
        !matches!(self, Request::ClearIntegration { .. })
    }
}

/// A frame: the body between STX and ETX is `head cmd param [data]`.
pub fn frame(head: u8, command: u8, param: &[u8; 4], data: Option<&[u8; 18]>) -> Vec<u8> {
    let mut body = format!("{head:02}{command:02}").into_bytes();
    body.extend_from_slice(param);
    if let Some(d) = data {
        body.extend_from_slice(d);
    }
    body.push(ETX);
    let mut out = vec![STX];
    out.extend_from_slice(&body);
    out.extend_from_slice(format!("{:02X}", bcc(&body)).as_bytes());
    out.extend_from_slice(b"\r\n");
    out
}

pub fn encode(req: &Request) -> Vec<u8> {
    let param: [u8; 4] = match *req {
        Request::PcMode => *b"1   ",
        Request::Read { conditions, .. } | Request::ReadIntegrated { conditions, .. } => {
            conditions.param()
        }
        Request::ClearIntegration { .. } => *b"    ",
        Request::HoldAll { hold } => [if hold { b'1' } else { b'0' }, b' ', b' ', b'0'],
    };
    frame(req.head(), req.command(), &param, None)
}

/// A decoded frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub head: u8,
    pub command: u8,
    pub param: [u8; 4],
    pub data: Option<[u8; 18]>,
}

/// Length of the first complete frame in `buf` (junk before STX included), for the driver's reader.
pub fn frame_len(buf: &[u8]) -> Option<usize> {
    let start = buf.iter().position(|&b| b == STX)?;
    let end = buf[start..].windows(2).position(|w| w == b"\r\n")?;
    Some(start + end + 2)
}

/// Decodes one frame. Bytes before STX are dropped (and counted in the second value).
pub fn decode(bytes: &[u8]) -> Result<(Frame, usize), FrameError> {
    let start = bytes
        .iter()
        .position(|&b| b == STX)
        .ok_or_else(|| FrameError::field("start", "STX", String::from_utf8_lossy(bytes)))?;
    let f = &bytes[start..];
    let len = f.len();
    if len != SHORT_LEN && len != LONG_LEN {
        return Err(FrameError::Length {
            what: "T-10A frame",
            expected: if len > SHORT_LEN { LONG_LEN } else { SHORT_LEN },
            found: len,
        });
    }
    if &f[len - 2..] != b"\r\n" {
        return Err(FrameError::Unterminated);
    }
    if f[len - 5] != ETX {
        return Err(FrameError::field(
            "ETX",
            "0x03 before the BCC",
            format!("{:#04x}", f[len - 5]),
        ));
    }
    let computed = bcc(&f[1..len - 4]);
    let carried = std::str::from_utf8(&f[len - 4..len - 2]).unwrap_or("??");
    if u8::from_str_radix(carried, 16).ok() != Some(computed) {
        return Err(FrameError::Checksum {
            computed,
            found: carried.to_owned(),
        });
    }
    let digits = |b: &[u8], field| -> Result<u8, FrameError> {
        std::str::from_utf8(b)
            .ok()
            .filter(|s| s.bytes().all(|c| c.is_ascii_digit()))
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| FrameError::field(field, "two digits", String::from_utf8_lossy(b)))
    };
    let head = digits(&f[1..3], "head")?;
    let command = digits(&f[3..5], "command")?;
    let mut param = [0u8; 4];
    param.copy_from_slice(&f[5..9]);
    let data = (len == LONG_LEN).then(|| {
        let mut d = [0u8; 18];
        d.copy_from_slice(&f[9..27]);
        d
    });
    Ok((
        Frame {
            head,
            command,
            param,
            data,
        },
        start,
    ))
}

/// Error digit of a long reply's status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadError {
    None,
    HeadPowerOff,
    Eeprom1,
    Eeprom2,
    /// Measurement over range: the value is stale and must not be used.
    OverRange,
    Other(u8),
}

/// Status of a long reply: HLD ERR RNG BA.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status {
    pub hold: bool,
    pub error: HeadError,
    /// Range the head actually used, 1..=5.
    pub range: Range,
    pub battery_low: bool,
}

pub fn decode_status(p: &[u8; 4]) -> Result<Status, FrameError> {
    let hold = match p[0] {
        b'0' | b'2' | b'4' | b'6' => false,
        b'1' | b'3' | b'5' | b'7' => true,
        c => return Err(FrameError::field("HLD", "0..=7", (c as char).to_string())),
    };
    let error = match p[1] {
        b' ' | b'7' => HeadError::None,
        b'1' => HeadError::HeadPowerOff,
        b'2' => HeadError::Eeprom1,
        b'3' => HeadError::Eeprom2,
        b'5' => HeadError::OverRange,
        c if c.is_ascii_digit() => HeadError::Other(c - b'0'),
        c => {
            return Err(FrameError::field(
                "ERR",
                "blank or a digit",
                (c as char).to_string(),
            ));
        }
    };
    let range = match p[2] {
        c @ b'1'..=b'5' => Range(c - b'0'),
        c => return Err(FrameError::field("RNG", "1..=5", (c as char).to_string())),
    };
    let battery_low = match p[3] {
        b'0' | b'2' => false,
        b'1' | b'3' => true,
        c => return Err(FrameError::field("BA", "0..=3", (c as char).to_string())),
    };
    Ok(Status {
        hold,
        error,
        range,
        battery_low,
    })
}

pub fn encode_status(s: &Status) -> [u8; 4] {
    let err = match s.error {
        HeadError::None => b' ',
        HeadError::HeadPowerOff => b'1',
        HeadError::Eeprom1 => b'2',
        HeadError::Eeprom2 => b'3',
        HeadError::OverRange => b'5',
        HeadError::Other(n) => b'0' + n.min(9),
    };
    [
        if s.hold { b'1' } else { b'0' },
        err,
        b'0' + s.range.0.clamp(1, 5),
        if s.battery_low { b'1' } else { b'0' },
    ]
}

/// One 6-char data block: sign (`+`, `-`, `=` for +-0) + 4 value characters (leading spaces
/// allowed) + exponent digit d meaning x 10^(d-4). Six spaces: no value.
pub fn decode_block(b: &[u8]) -> Result<Option<f64>, FrameError> {
    let text = String::from_utf8_lossy(b);
    if b.len() != 6 {
        return Err(FrameError::Length {
            what: "data block",
            expected: 6,
            found: b.len(),
        });
    }
    if b.iter().all(|&c| c == b' ') {
        return Ok(None);
    }
    let sign = match b[0] {
        b'+' | b'=' => 1.0,
        b'-' => -1.0,
        _ => return Err(FrameError::field("data sign", "+, - or =", text)),
    };
    let digits = std::str::from_utf8(&b[1..5]).unwrap_or("").trim_start();
    if digits.is_empty() || !digits.bytes().all(|c| c.is_ascii_digit()) {
        return Err(FrameError::field(
            "data digits",
            "4 digits, leading spaces allowed",
            text,
        ));
    }
    let mantissa: f64 = digits
        .parse()
        .map_err(|_| FrameError::field("data digits", "a number", text.clone()))?;
    if !b[5].is_ascii_digit() {
        return Err(FrameError::field("data exponent", "a digit", text));
    }
    Ok(Some(
        sign * mantissa * 10f64.powi(i32::from(b[5] - b'0') - 4),
    ))
}

/// Encodes a value with the resolution of `range` (used by the simulator).
pub fn encode_block(value: Option<f64>, range: Range) -> [u8; 6] {
    let Some(v) = value else { return *b"      " };
    let exp = range.resolution_exponent();
    let counts = (v.abs() / 10f64.powi(exp)).round().min(9999.0) as u32;
    let sign = if counts == 0 {
        '='
    } else if v < 0.0 {
        '-'
    } else {
        '+'
    };
    let s = format!("{sign}{counts:>4}{}", exp + 4);
    let mut out = [b' '; 6];
    out.copy_from_slice(&s.as_bytes()[..6]);
    out
}

/// A reading of command 10: Ev, delta Ev and % (the last two empty without a reference).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    pub head: u8,
    pub status: Status,
    pub illuminance_lx: Option<f64>,
    pub delta_lx: Option<f64>,
    pub percent: Option<f64>,
}

pub fn decode_reading(f: &Frame) -> Result<Reading, FrameError> {
    let data = f.data.ok_or(FrameError::Length {
        what: "reading frame",
        expected: LONG_LEN,
        found: SHORT_LEN,
    })?;
    Ok(Reading {
        head: f.head,
        status: decode_status(&f.param)?,
        illuminance_lx: decode_block(&data[0..6])?,
        delta_lx: decode_block(&data[6..12])?,
        percent: decode_block(&data[12..18])?,
    })
}

/// The long reply frame for a reading (simulator side).
pub fn encode_reading(command: u8, r: &Reading) -> Vec<u8> {
    let mut data = [b' '; 18];
    data[0..6].copy_from_slice(&encode_block(r.illuminance_lx, r.status.range));
    data[6..12].copy_from_slice(&encode_block(r.delta_lx, r.status.range));
    data[12..18].copy_from_slice(&encode_block(r.percent, Range(3)));
    frame(r.head, command, &encode_status(&r.status), Some(&data))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn bcc_of_the_spec_example_is_01() {
        assert_eq!(bcc(b"01100200\x03"), 0x01);
    }

    #[test]
    fn requests_are_byte_exact_with_the_spec() {
        assert_eq!(encode(&Request::PcMode), b"\x0200541   \x0313\r\n");
        assert_eq!(
            encode(&Request::Read {
                head: 0,
                conditions: Conditions::RUN_AUTO
            }),
            b"\x0200100200\x0300\r\n"
        );
        assert_eq!(
            encode(&Request::Read {
                head: 1,
                conditions: Conditions::RUN_AUTO
            }),
            b"\x0201100200\x0301\r\n"
        );
        assert_eq!(
            encode(&Request::HoldAll { hold: true }),
            b"\x0299551  0\x0302\r\n"
        );
        assert_eq!(
            encode(&Request::HoldAll { hold: false }),
            b"\x0299550  0\x0303\r\n"
        );
        assert_eq!(
            encode(&Request::ClearIntegration { head: 0 }),
            b"\x020028    \x0309\r\n"
        );
        let int = Request::ReadIntegrated {
            head: 0,
            conditions: Conditions {
                hold: true,
                ccf: false,
                range: Range::AUTO,
            },
        };
        assert_eq!(encode(&int), b"\x0200111200\x0300\r\n");
    }

    #[test]
    fn spec_reading_of_621_lx_decodes() {
        let reply = b"\x0200100 30+ 6214            \x031B\r\n";
        assert_eq!(reply.len(), LONG_LEN);
        let (f, junk) = decode(reply).unwrap();
        assert_eq!((f.head, f.command, junk), (0, 10, 0));
        let r = decode_reading(&f).unwrap();
        assert_eq!(
            r.status,
            Status {
                hold: false,
                error: HeadError::None,
                range: Range(3),
                battery_low: false
            }
        );
        assert_eq!(r.illuminance_lx, Some(621.0));
        assert_eq!((r.delta_lx, r.percent), (None, None));
        assert_eq!(encode_reading(10, &r), reply.to_vec());
    }

    #[test]
    fn pc_mode_reply_decodes() {
        let (f, _) = decode(b"\x020054    \x0302\r\n").unwrap();
        assert_eq!((f.head, f.command, &f.param), (0, 54, b"    "));
    }

    #[test]
    fn spec_data_blocks() {
        let cases: [(&[u8; 6], f64); 5] = [
            (b"+00011", 0.001),
            (b"-00010", -0.0001),
            (b"+ 1234", 123.0),
            (b"=   04", 0.0),
            (b"+98767", 9_876_000.0),
        ];
        for (block, value) in cases {
            let v = decode_block(block).unwrap().unwrap();
            assert!((v - value).abs() <= value.abs() * 1e-12, "{block:?}: {v}");
        }
        assert_eq!(decode_block(b"      ").unwrap(), None);
        assert!(decode_block(b"+1#344").is_err());
    }

    #[test]
    fn damaged_frames_are_refused() {
        let good = b"\x0200100 30+ 6214            \x031B\r\n";
        let mut bad_bcc = good.to_vec();
        bad_bcc[29] = b'C';
        assert!(matches!(
            decode(&bad_bcc),
            Err(FrameError::Checksum { computed: 0x1B, .. })
        ));
        let mut garbled = good.to_vec();
        garbled[12] = b'7';
        assert!(decode(&garbled).is_err(), "a changed digit breaks the BCC");
        assert!(decode(&good[..20]).is_err());
        assert!(decode(b"\x0200541   \x0313\n").is_err());
        // Lowercase BCC digits are accepted, junk before STX is dropped and counted.
        let (f, junk) = decode(b"zz\x0200100200\x0300\r\n").unwrap();
        assert_eq!((f.command, junk), (10, 2));
    }

    #[test]
    fn status_flags() {
        let s = decode_status(b"1551").unwrap();
        assert_eq!(
            s,
            Status {
                hold: true,
                error: HeadError::OverRange,
                range: Range(5),
                battery_low: true
            }
        );
        assert_eq!(decode_status(b"0 10").unwrap().error, HeadError::None);
        assert!(decode_status(b"0 60").is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn readings_round_trip(counts in 0u32..10_000, range in 1u8..=5, head in 0u8..30) {
            let v = f64::from(counts) * 10f64.powi(Range(range).resolution_exponent());
            let r = Reading { head, status: Status { hold: false, error: HeadError::None, range: Range(range), battery_low: false }, illuminance_lx: Some(v), delta_lx: None, percent: None };
            let bytes = encode_reading(10, &r);
            prop_assert_eq!(bytes.len(), LONG_LEN);
            let back = decode_reading(&decode(&bytes).unwrap().0).unwrap();
            let got = back.illuminance_lx.unwrap();
            prop_assert!((got - v).abs() <= v * 1e-9 + 1e-12);
        }

        #[test]
        fn every_chunking_finds_the_same_frame(split in 0usize..32) {
            let reply = b"\x0200100 30+ 6214            \x031B\r\n";
            let (a, _) = reply.split_at(split);
            prop_assert!(frame_len(a).is_none());
            prop_assert_eq!(frame_len(reply), Some(LONG_LEN));
        }
    }
}
