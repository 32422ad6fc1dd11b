//! Typed faults of one device exchange, as the drivers list them: timeout, disconnected,
//! protocol (unparseable reply), device error (the device's own code) and over range.
//! Source of the fault catalogue: reference/instruments.md section 5 ("Fault modes seen in the field").

use std::fmt;
use std::io;
use std::time::Duration;

/// Which instrument a fault came from, e.g. `LS-100 /dev/ttyUSB0`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceName(pub String);

impl fmt::Display for DeviceName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl From<&str> for DeviceName {
    fn from(s: &str) -> Self {
        DeviceName(s.to_owned())
    }
}

/// Why a reply could not be read as a frame of its protocol. Codecs return it; drivers wrap it
/// into [`DeviceFault::Protocol`] together with the raw bytes.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    #[error("reply ended without its terminator")]
    Unterminated,
    #[error("{what}: expected {expected} bytes, found {found}")]
    Length {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("checksum: computed {computed:02X}, frame carries {found:?}")]
    Checksum { computed: u8, found: String },
    #[error("{field}: expected {expected}, found {found:?}")]
    Field {
        field: &'static str,
        expected: &'static str,
        found: String,
    },
    #[error("reply does not answer the request: {0}")]
    Unrelated(String),
    #[error("reply longer than {0} bytes without a frame")]
    Overlong(usize),
}

impl FrameError {
    pub fn field(field: &'static str, expected: &'static str, found: impl Into<String>) -> Self {
        FrameError::Field {
            field,
            expected,
            found: found.into(),
        }
    }
}

/// A device error code as the device sends it (`ER10`, `?16`, `RJ BADDATA`, `-113`), with the
/// meaning the manual gives it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceCode {
    pub code: String,
    pub meaning: &'static str,
}

impl fmt::Display for DeviceCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.code, self.meaning)
    }
}

/// What went wrong talking to one instrument.
#[derive(Debug, thiserror::Error)]
pub enum DeviceFault {
    #[error("{device}: no reply to {command:?} within {waited:?}")]
    Timeout {
        device: DeviceName,
        command: String,
        waited: Duration,
    },
    #[error("{device}: port closed or lost")]
    Disconnected {
        device: DeviceName,
        #[source]
        source: io::Error,
    },
    #[error("{device}: the link failed")]
    Io {
        device: DeviceName,
        #[source]
        source: io::Error,
    },
    #[error("{device}: unparseable reply {raw:?} to {command:?}")]
    Protocol {
        device: DeviceName,
        command: String,
        raw: String,
        #[source]
        source: FrameError,
    },
    #[error("{device}: device error {code} after {command:?}")]
    Device {
        device: DeviceName,
        command: String,
        code: DeviceCode,
    },
    #[error("{device}: over range after {command:?}")]
    OverRange { device: DeviceName, command: String },
    #[error("{device}: under range after {command:?}")]
    UnderRange { device: DeviceName, command: String },
    #[error("{device}: not in remote mode (no reply to {command:?} nor to the remote-mode probe)")]
    NotRemote { device: DeviceName, command: String },
    #[error("{device}: {what} is outside {lo}..={hi} (asked {value})")]
    Limit {
        device: DeviceName,
        what: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
    },
}

impl DeviceFault {
    /// Faults after which repeating an idempotent query can help: the reply was lost or damaged,
    /// not refused.
    pub fn is_transient(&self) -> bool {
        matches!(
            self,
            DeviceFault::Timeout { .. } | DeviceFault::Protocol { .. }
        )
    }
}

/// Printable form of raw bytes for fault messages and logs (control bytes escaped).
pub fn printable(bytes: &[u8]) -> String {
    bytes.escape_ascii().to_string()
}
