//! Transcripts of serial sessions, JSON Lines (see docs/ARCHITECTURE.md, drivers): a header line
//! naming the device and port settings and the start time, then one line per chunk,
//! `{"t_ms": 12, "dir": "tx"|"rx", "data": "<text>"}`. Text keeps JSON's own escapes (`\r`, `\n`,
//! `\u0002` for STX); a chunk holding bytes above 0x7F is written as `"hex"` instead.
//! The format follows reference/instruments.md 4.6.

use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use super::PortSettings;

/// First line of a transcript.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Always `"header"`, so a reader can tell the line apart from chunks.
    pub kind: String,
    /// Device model, e.g. `"LS-100"`.
    pub device: String,
    pub port: PortSettings,
    /// UTC start time, ISO 8601.
    pub recorded: String,
    /// Free text: who recorded against what (driver version, simulator or hardware).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
}

impl Header {
    pub fn new(device: &str, port: PortSettings, note: &str) -> Self {
        Header {
            kind: "header".into(),
            device: device.into(),
            port,
            recorded: utc_now_iso8601(),
            note: note.into(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Host to instrument.
    Tx,
    /// Instrument to host.
    Rx,
}

/// One chunk as it crossed the transport.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Event {
    /// Milliseconds since the header's start time.
    pub t_ms: u64,
    pub dir: Direction,
    pub bytes: Vec<u8>,
}

#[derive(Serialize, Deserialize)]
struct EventLine {
    t_ms: u64,
    dir: Direction,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    data: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    hex: Option<String>,
}

impl Event {
    /// The event as one JSON line (without the newline).
    pub fn to_line(&self) -> String {
        let line = if self.bytes.is_ascii() {
            EventLine {
                t_ms: self.t_ms,
                dir: self.dir,
                data: Some(self.bytes.iter().map(|&b| b as char).collect()),
                hex: None,
            }
        } else {
            EventLine {
                t_ms: self.t_ms,
                dir: self.dir,
                data: None,
                hex: Some(to_hex(&self.bytes)),
            }
        };
        serde_json::to_string(&line).unwrap_or_default()
    }
}

/// A transcript read back from its text.
#[derive(Debug, Clone, PartialEq)]
pub struct Transcript {
    pub header: Header,
    pub events: Vec<Event>,
}

/// Where and why a transcript could not be read.
#[derive(Debug, thiserror::Error)]
#[error("transcript line {line}: {kind}")]
pub struct TranscriptError {
    pub line: usize,
    pub kind: TranscriptErrorKind,
}

#[derive(Debug, thiserror::Error)]
pub enum TranscriptErrorKind {
    #[error("empty transcript: the header line is missing")]
    Empty,
    #[error("not valid JSON for a {what}: {source}")]
    Json {
        what: &'static str,
        #[source]
        source: serde_json::Error,
    },
    #[error("the header's kind is {0:?}, expected \"header\"")]
    NotAHeader(String),
    #[error("a chunk needs exactly one of \"data\" and \"hex\"")]
    NoData,
    #[error("\"data\" holds a character above U+007F: {0:?}; bytes above 0x7F go in \"hex\"")]
    NotAscii(char),
    #[error("\"hex\" is not an even number of hex digits: {0:?}")]
    BadHex(String),
    #[error("t_ms {t_ms} is earlier than the line before ({previous})")]
    TimeBackwards { t_ms: u64, previous: u64 },
}

impl Transcript {
    pub fn parse(text: &str) -> Result<Self, TranscriptError> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, first) = lines.next().ok_or(TranscriptError {
            line: 1,
            kind: TranscriptErrorKind::Empty,
        })?;
        let header: Header = serde_json::from_str(first).map_err(|source| TranscriptError {
            line: 1,
            kind: TranscriptErrorKind::Json {
                what: "header",
                source,
            },
        })?;
        if header.kind != "header" {
            return Err(TranscriptError {
                line: 1,
                kind: TranscriptErrorKind::NotAHeader(header.kind),
            });
        }
        let mut events = Vec::new();
        let mut previous = 0;
        for (i, text) in lines {
            let line = i + 1;
            let err = |kind| TranscriptError { line, kind };
            let e: EventLine = serde_json::from_str(text).map_err(|source| {
                err(TranscriptErrorKind::Json {
                    what: "chunk",
                    source,
                })
            })?;
            let bytes = match (e.data, e.hex) {
                (Some(d), None) => {
                    if let Some(c) = d.chars().find(|c| !c.is_ascii()) {
                        return Err(err(TranscriptErrorKind::NotAscii(c)));
                    }
                    d.bytes().collect()
                }
                (None, Some(h)) => {
                    from_hex(&h).ok_or_else(|| err(TranscriptErrorKind::BadHex(h.clone())))?
                }
                _ => return Err(err(TranscriptErrorKind::NoData)),
            };
            if e.t_ms < previous {
                return Err(err(TranscriptErrorKind::TimeBackwards {
                    t_ms: e.t_ms,
                    previous,
                }));
            }
            previous = e.t_ms;
            events.push(Event {
                t_ms: e.t_ms,
                dir: e.dir,
                bytes,
            });
        }
        Ok(Transcript { header, events })
    }

    pub fn to_jsonl(&self) -> String {
        let mut out = serde_json::to_string(&self.header).unwrap_or_default();
        out.push('\n');
        for e in &self.events {
            out.push_str(&e.to_line());
            out.push('\n');
        }
        out
    }

    /// All bytes one way, concatenated: what the host sent or what the device answered.
    pub fn bytes(&self, dir: Direction) -> Vec<u8> {
        self.events
            .iter()
            .filter(|e| e.dir == dir)
            .flat_map(|e| e.bytes.iter().copied())
            .collect()
    }
}

fn to_hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn from_hex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(s.get(i..i + 2)?, 16).ok())
        .collect()
}

/// Now as `YYYY-MM-DDTHH:MM:SSZ` (civil-from-days, H. Hinnant's algorithm; no date crate needed).
pub fn utc_now_iso8601() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Transcript {
        Transcript {
            header: Header::new("T-10A", PortSettings::eight_n_one(9600), "test"),
            events: vec![
                Event {
                    t_ms: 0,
                    dir: Direction::Tx,
                    bytes: b"\x0200541   \x0313\r\n".to_vec(),
                },
                Event {
                    t_ms: 3,
                    dir: Direction::Rx,
                    bytes: vec![0xff, 0x00, b'A'],
                },
            ],
        }
    }

    #[test]
    fn text_and_hex_chunks_round_trip() {
        let t = sample();
        let text = t.to_jsonl();
        assert!(
            text.contains(r#""data":"\u000200541   \u000313\r\n""#),
            "{text}"
        );
        assert!(text.contains(r#""hex":"ff0041""#), "{text}");
        assert_eq!(Transcript::parse(&text).unwrap(), t);
    }

    #[test]
    fn errors_name_the_line() {
        let text = sample().to_jsonl().replace("\"t_ms\":3", "\"t_ms\":-3");
        let e = Transcript::parse(&text).unwrap_err();
        assert_eq!(e.line, 3);
        let e = Transcript::parse("").unwrap_err();
        assert!(matches!(e.kind, TranscriptErrorKind::Empty));
    }

    #[test]
    fn iso_time_has_the_right_shape() {
        let s = utc_now_iso8601();
        assert_eq!(s.len(), 20);
        assert!(s.ends_with('Z') && s.as_bytes()[10] == b'T');
    }
}
