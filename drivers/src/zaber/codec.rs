//! Zaber ASCII protocol: commands `/` [device] [axis] [message-id] command [args] [`:`CS] LF;
//! replies `@` dd axis [id] OK|RJ IDLE|BUSY warning data [`:`CS] CR LF; `#` info and `!` alert
//! messages are unsolicited. The device never echoes. The checksum is the LRC: two's complement of
//! the byte sum of everything between the `/` (or `@`) and the `:`, as two uppercase hex digits.
//! Sources: Zaber ASCII Protocol Manual; stphnt/zproto `src/ascii/checksum.rs` (test vectors);
//! reference/instruments.md 3.2.

use crate::fault::{DeviceCode, FrameError};
use crate::transport::PortSettings;

/// 115200 baud 8N1, no flow control (early A-series: 9600).
pub const PORT: PortSettings = PortSettings::eight_n_one(115_200);
pub const REPLY_END: &[u8] = b"\r\n";

/// Two's complement of the byte sum, modulo 256.
pub fn lrc(bytes: &[u8]) -> u8 {
    bytes
        .iter()
        .fold(0u8, |acc, b| acc.wrapping_add(*b))
        .wrapping_neg()
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Command {
    /// 0: all devices.
    pub device: u8,
    /// 0: the whole device.
    pub axis: u8,
    /// 0..=99, pairs a reply with its request.
    pub id: Option<u8>,
    /// Command and arguments, e.g. `move abs 10000`; empty for a status poll.
    pub text: String,
    pub checksum: bool,
}

impl Command {
    pub fn new(device: u8, axis: u8, text: &str) -> Self {
        Command {
            device,
            axis,
            id: None,
            text: text.to_owned(),
            checksum: false,
        }
    }

    /// Safe to repeat: queries, polls, absolute moves and homing. Never a relative move.
    pub fn is_idempotent(&self) -> bool {
        let t = self.text.trim();
        !(t.starts_with("move rel") || t.starts_with("move vel") || t.starts_with("set"))
    }
}

pub fn encode(c: &Command) -> Vec<u8> {
    let mut body = String::new();
    let mut words: Vec<String> = Vec::new();
    if c.device != 0 || c.axis != 0 || c.id.is_some() {
        words.push(c.device.to_string());
    }
    if c.axis != 0 || c.id.is_some() {
        words.push(c.axis.to_string());
    }
    if let Some(id) = c.id {
        words.push(id.to_string());
    }
    if !c.text.is_empty() {
        words.push(c.text.clone());
    }
    body.push_str(&words.join(" "));
    let mut out = format!("/{body}").into_bytes();
    if c.checksum {
        out.extend_from_slice(format!(":{:02X}", lrc(body.as_bytes())).as_bytes());
    }
    out.push(b'\n');
    out
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `@`: the reply to a command.
    Reply,
    /// `#`: info (multi-line output).
    Info,
    /// `!`: alert (unsolicited).
    Alert,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    pub kind: Kind,
    pub device: u8,
    pub axis: u8,
    pub id: Option<u8>,
    /// `OK` (true) or `RJ`.
    pub accepted: bool,
    pub busy: bool,
    /// `--` or the highest-priority two-letter warning.
    pub warning: String,
    pub data: String,
}

impl Reply {
    pub fn has_warning(&self) -> bool {
        self.warning != "--"
    }
}

/// What a warning flag means, as the protocol manual's table gives the common ones.
pub fn warning_meaning(flag: &str) -> &'static str {
    match flag {
        "WR" => "no reference position: axis not homed",
        "WH" => "not homed",
        "NI" => "a new command interrupted the motion",
        "FS" => "stalled and stopped",
        "FQ" => "encoder error",
        "WL" => "unexpected limit switch",
        "FD" => "driver disabled",
        _ => "warning",
    }
}

/// Warnings after which the axis position cannot be trusted.
pub fn is_fault_warning(flag: &str) -> bool {
    matches!(flag, "FS" | "FQ" | "WL" | "FD")
}

pub fn rejection(r: &Reply) -> DeviceCode {
    let meaning = match r.data.as_str() {
        "BADCOMMAND" => "command not recognised",
        "BADDATA" => "argument out of range or malformed",
        "AGAIN" => "device busy: send again",
        "BADAXIS" => "no such axis",
        "BADMESSAGEID" => "message id out of range",
        "PARKED" => "axis parked",
        _ => "rejected",
    };
    DeviceCode {
        code: format!("RJ {} {}", r.warning, r.data),
        meaning,
    }
}

pub fn decode(line: &[u8]) -> Result<Reply, FrameError> {
    let body = line
        .strip_suffix(REPLY_END)
        .ok_or(FrameError::Unterminated)?;
    let text = std::str::from_utf8(body)
        .map_err(|_| FrameError::field("reply", "ASCII", String::from_utf8_lossy(body)))?;
    let kind = match text.as_bytes().first() {
        Some(b'@') => Kind::Reply,
        Some(b'#') => Kind::Info,
        Some(b'!') => Kind::Alert,
        _ => return Err(FrameError::field("message type", "@, # or !", text)),
    };
    let inner = &text[1..];
    let inner = match inner.rsplit_once(':') {
        Some((content, cs)) if cs.len() == 2 && cs.bytes().all(|b| b.is_ascii_hexdigit()) => {
            let computed = lrc(content.as_bytes());
            if u8::from_str_radix(cs, 16).ok() != Some(computed) {
                return Err(FrameError::Checksum {
                    computed,
                    found: cs.to_owned(),
                });
            }
            content
        }
        _ => inner,
    };
    let words: Vec<&str> = inner.split(' ').collect();
    let num = |i: usize, field: &'static str| -> Result<u8, FrameError> {
        let w = words.get(i).copied().unwrap_or("");
        w.parse()
            .ok()
            .filter(|_| !w.is_empty() && w.bytes().all(|b| b.is_ascii_digit()))
            .ok_or_else(|| FrameError::field(field, "a number", w))
    };
    let device = num(0, "device")?;
    let axis = num(1, "axis")?;
    if kind == Kind::Info {
        return Ok(Reply {
            kind,
            device,
            axis,
            id: None,
            accepted: true,
            busy: false,
            warning: "--".into(),
            data: words[2..].join(" "),
        });
    }
    let (id, rest) = match words.get(2) {
        Some(w) if !w.is_empty() && w.bytes().all(|b| b.is_ascii_digit()) => {
            (Some(num(2, "message id")?), &words[3..])
        }
        _ => (None, &words[2.min(words.len())..]),
    };
    let (accepted, rest) = if kind == Kind::Alert {
        (true, rest)
    } else {
        let flag = rest.first().copied().unwrap_or("");
        let ok = match flag {
            "OK" => true,
            "RJ" => false,
            _ => return Err(FrameError::field("reply flag", "OK or RJ", flag)),
        };
        (ok, &rest[1.min(rest.len())..])
    };
    let status = rest.first().copied().unwrap_or("");
    let busy = match status {
        "BUSY" => true,
        "IDLE" => false,
        _ => return Err(FrameError::field("status", "IDLE or BUSY", status)),
    };
    let warning = rest.get(1).copied().unwrap_or("");
    if warning.len() != 2 || !(warning == "--" || warning.bytes().all(|b| b.is_ascii_uppercase())) {
        return Err(FrameError::field(
            "warning flag",
            "-- or two capitals",
            warning,
        ));
    }
    let data = rest.get(2..).map(|d| d.join(" ")).unwrap_or_default();
    if kind == Kind::Reply && data.is_empty() {
        return Err(FrameError::field("data", "a value", ""));
    }
    Ok(Reply {
        kind,
        device,
        axis,
        id,
        accepted,
        busy,
        warning: warning.to_owned(),
        data,
    })
}

/// The reply line as a device sends it (simulator side).
pub fn encode_reply(r: &Reply, checksum: bool) -> Vec<u8> {
    let lead = match r.kind {
        Kind::Reply => '@',
        Kind::Info => '#',
        Kind::Alert => '!',
    };
    let mut words = vec![format!("{:02}", r.device), r.axis.to_string()];
    if let Some(id) = r.id {
        words.push(id.to_string());
    }
    if r.kind == Kind::Reply {
        words.push(if r.accepted { "OK" } else { "RJ" }.into());
    }
    if r.kind != Kind::Info {
        words.push(if r.busy { "BUSY" } else { "IDLE" }.into());
        words.push(r.warning.clone());
    }
    if !r.data.is_empty() || r.kind == Kind::Info {
        words.push(r.data.clone());
    }
    let content = words.join(" ");
    let mut out = format!("{lead}{content}");
    if checksum {
        out.push_str(&format!(":{:02X}", lrc(content.as_bytes())));
    }
    out.push_str("\r\n");
    out.into_bytes()
}

/// Parses a request line (simulator side): device, axis, id, text, and whether its checksum held.
pub fn decode_request(line: &[u8]) -> Result<Command, FrameError> {
    let text = std::str::from_utf8(line)
        .map_err(|_| FrameError::field("request", "ASCII", String::from_utf8_lossy(line)))?;
    let text = text.trim_end_matches(['\r', '\n']);
    let body = text
        .strip_prefix('/')
        .ok_or_else(|| FrameError::field("request", "a leading /", text))?;
    let (body, checksum) = match body.rsplit_once(':') {
        Some((b, cs)) if cs.len() == 2 => {
            let computed = lrc(b.as_bytes());
            if u8::from_str_radix(cs, 16).ok() != Some(computed) {
                return Err(FrameError::Checksum {
                    computed,
                    found: cs.to_owned(),
                });
            }
            (b, true)
        }
        _ => (body, false),
    };
    let mut words = body.split_whitespace().peekable();
    let mut nums = Vec::new();
    while let Some(w) = words.peek() {
        if nums.len() < 3 && w.bytes().all(|b| b.is_ascii_digit()) {
            nums.push(w.parse::<u32>().unwrap_or(0).min(255) as u8);
            words.next();
        } else {
            break;
        }
    }
    let text: Vec<&str> = words.collect();
    Ok(Command {
        device: nums.first().copied().unwrap_or(0),
        axis: nums.get(1).copied().unwrap_or(0),
        id: nums.get(2).copied(),
        text: text.join(" "),
        checksum,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checksums_match_the_zproto_vectors() {
        assert_eq!(
            encode(&Command {
                checksum: true,
                ..Command::new(1, 0, "tools echo")
            }),
            b"/1 tools echo:BF\n"
        );
        assert_eq!(
            encode(&Command {
                checksum: true,
                ..Command::new(1, 0, "")
            }),
            b"/1:CF\n"
        );
        assert_eq!(
            encode(&Command {
                checksum: true,
                ..Command::new(0, 0, "get maxspeed")
            }),
            b"/get maxspeed:49\n"
        );
    }

    #[test]
    fn commands_match_the_manual() {
        assert_eq!(
            encode(&Command::new(1, 1, "move abs 10000")),
            b"/1 1 move abs 10000\n"
        );
        assert_eq!(encode(&Command::new(1, 0, "")), b"/1\n");
        assert_eq!(encode(&Command::new(1, 1, "get pos")), b"/1 1 get pos\n");
        assert_eq!(encode(&Command::new(1, 0, "home")), b"/1 home\n");
        let with_id = Command {
            id: Some(12),
            checksum: true,
            ..Command::new(1, 1, "move abs 10000")
        };
        assert_eq!(encode(&with_id), b"/1 1 12 move abs 10000:BD\n");
        assert_eq!(
            decode_request(b"/1 1 12 move abs 10000:BD\n").unwrap(),
            with_id
        );
        assert!(decode_request(b"/1 1 12 move abs 10000:BE\n").is_err());
        assert!(!Command::new(1, 1, "move rel 5").is_idempotent());
        assert!(Command::new(1, 1, "move abs 5").is_idempotent());
    }

    #[test]
    fn replies_match_the_manual() {
        let r = decode(b"@01 1 OK BUSY -- 0\r\n").unwrap();
        assert_eq!(
            (
                r.device,
                r.axis,
                r.id,
                r.accepted,
                r.busy,
                r.warning.as_str(),
                r.data.as_str()
            ),
            (1, 1, None, true, true, "--", "0")
        );
        let r = decode(b"@01 1 OK IDLE -- 10000\r\n").unwrap();
        assert_eq!(r.data, "10000");
        let r = decode(b"@01 0 OK BUSY WR 0\r\n").unwrap();
        assert_eq!(r.warning, "WR");
        assert!(r.has_warning());
        let r = decode(b"@01 1 12 OK BUSY -- 0\r\n").unwrap();
        assert_eq!(r.id, Some(12));
        let r = decode(b"@01 0 RJ IDLE -- BADCOMMAND\r\n").unwrap();
        assert!(!r.accepted);
        assert_eq!(rejection(&r).meaning, "command not recognised");
        let r = decode(b"!01 1 IDLE --\r\n").unwrap();
        assert_eq!(r.kind, Kind::Alert);
    }

    #[test]
    fn reply_checksums_are_checked_and_written() {
        let r = Reply {
            kind: Kind::Reply,
            device: 1,
            axis: 1,
            id: Some(12),
            accepted: true,
            busy: true,
            warning: "--".into(),
            data: "0".into(),
        };
        let bytes = encode_reply(&r, true);
        assert_eq!(decode(&bytes).unwrap(), r);
        let mut bad = bytes.clone();
        bad[4] = b'2';
        assert!(decode(&bad).is_err(), "a changed byte breaks the LRC");
        assert_eq!(
            encode_reply(
                &Reply {
                    id: None,
                    ..r.clone()
                },
                false
            ),
            b"@01 1 OK BUSY -- 0\r\n"
        );
        for bad in [
            &b"@01 1 OK BUSY -- 0"[..],
            b"@0# 1 OK BUSY -- 0\r\n",
            b"@01 1 OK BUZY -- 0\r\n",
            b"@01 1 OK IDLE --\r\n",
            b"01 1 OK IDLE -- 0\r\n",
        ] {
            assert!(decode(bad).is_err(), "{:?}", bad.escape_ascii().to_string());
        }
    }
}

#[cfg(test)]
mod laws {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]
        #[test]
        fn requests_decode_back(device in 1u8..100, axis in 0u8..5, id in proptest::option::of(0u8..100), steps in -1_000_000i64..1_000_000, checksum: bool) {
            let c = Command { device, axis: if id.is_some() { axis.max(1) } else { axis }, id, text: format!("move abs {steps}"), checksum };
            prop_assert_eq!(decode_request(&encode(&c)).unwrap(), c);
        }

        #[test]
        fn replies_decode_back(device in 1u8..100, axis in 0u8..5, id in proptest::option::of(0u8..100), busy: bool, data in -1_000_000i64..1_000_000, checksum: bool) {
            let r = Reply { kind: Kind::Reply, device, axis, id, accepted: true, busy, warning: "--".into(), data: data.to_string() };
            prop_assert_eq!(decode(&encode_reply(&r, checksum)).unwrap(), r);
        }
    }
}
