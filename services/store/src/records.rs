//! The rows the store reads and writes, as the service names them.

use serde::{Deserialize, Serialize};

/// Where a scan is in its life. `Queued`, `Running` and `Paused` are live; the rest are final.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum ScanState {
    Queued,
    Running,
    Paused,
    /// Every planned point was measured.
    Completed,
    /// Ended early on request; the data taken is kept and complete up to its last checkpoint.
    Stopped,
    /// Ended on request as a failure; data kept.
    Aborted,
    /// Ended by an error that pausing could not absorb.
    Failed,
}

impl ScanState {
    pub const ALL: [ScanState; 7] = [
        ScanState::Queued,
        ScanState::Running,
        ScanState::Paused,
        ScanState::Completed,
        ScanState::Stopped,
        ScanState::Aborted,
        ScanState::Failed,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            ScanState::Queued => "queued",
            ScanState::Running => "running",
            ScanState::Paused => "paused",
            ScanState::Completed => "completed",
            ScanState::Stopped => "stopped",
            ScanState::Aborted => "aborted",
            ScanState::Failed => "failed",
        }
    }

    pub fn parse(s: &str) -> Option<ScanState> {
        ScanState::ALL.into_iter().find(|x| x.as_str() == s)
    }

    pub fn is_final(self) -> bool {
        matches!(
            self,
            ScanState::Completed | ScanState::Stopped | ScanState::Aborted | ScanState::Failed
        )
    }
}

impl std::fmt::Display for ScanState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A request to a running scan, honoured at its next checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum Control {
    Pause,
    Stop,
    Abort,
}

impl Control {
    pub fn as_str(self) -> &'static str {
        match self {
            Control::Pause => "pause",
            Control::Stop => "stop",
            Control::Abort => "abort",
        }
    }

    pub fn parse(s: &str) -> Option<Control> {
        [Control::Pause, Control::Stop, Control::Abort]
            .into_iter()
            .find(|c| c.as_str() == s)
    }
}

/// The metadata a BSDF XML file needs about its material.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(deny_unknown_fields)]
pub struct NewSample {
    pub name: String,
    pub manufacturer: String,
    pub product: String,
    pub thickness_mm: f64,
    /// Fraction of the area that is open (0..=1).
    pub openness: f64,
    /// WINDOW's device type, e.g. "Venetian blind", "Woven shade", "Other".
    pub device_type: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Sample {
    pub id: i64,
    #[serde(flatten)]
    pub sample: NewSample,
    pub created_ms: i64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct InstrumentRecord {
    pub id: String,
    /// goniophotometer, luminance_meter or illuminance_meter.
    pub kind: String,
    /// A serial port path, or `sim://...` for a simulated device.
    pub port: String,
    pub settings: serde_json::Value,
    /// idle, busy, fault or offline.
    pub state: String,
    pub state_reason: Option<String>,
    pub updated_ms: i64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct PlanRecord {
    pub id: i64,
    pub name: String,
    pub body: serde_json::Value,
    pub point_count: i64,
    pub created_ms: i64,
}

#[derive(Debug, Clone)]
pub struct NewScan {
    pub instrument_id: String,
    pub sample_id: Option<i64>,
    pub plan_id: Option<i64>,
    /// bsdf or meter_log.
    pub kind: String,
    pub plan: serde_json::Value,
    pub points_total: i64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ScanRecord {
    pub id: i64,
    pub instrument_id: String,
    pub sample_id: Option<i64>,
    pub plan_id: Option<i64>,
    pub kind: String,
    pub plan: serde_json::Value,
    pub state: ScanState,
    pub reason: Option<String>,
    pub queue_rank: i64,
    pub points_total: i64,
    pub points_done: i64,
    /// Committed chunks: the checkpoint a resumed run starts from.
    pub chunks_done: i64,
    pub control: Option<Control>,
    pub current_run: Option<i64>,
    pub created_ms: i64,
    pub updated_ms: i64,
    pub started_ms: Option<i64>,
    pub finished_ms: Option<i64>,
    /// Where a resumed run starts (see migrations 0002).
    pub checkpoint: Option<serde_json::Value>,
}

/// A claimed scan and the run that now owns it.
#[derive(Debug, Clone)]
pub struct Claim {
    pub scan: ScanRecord,
    pub run_id: i64,
    pub attempt: i64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RunRecord {
    pub id: i64,
    pub scan_id: i64,
    pub attempt: i64,
    pub from_chunk: i64,
    /// completed, stopped, aborted, failed, paused or interrupted; none while running.
    pub exit_status: Option<String>,
    pub reason: Option<String>,
    pub started_ms: i64,
    pub ended_ms: Option<i64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct EventRecord {
    pub scan_id: i64,
    pub seq: i64,
    pub kind: String,
    pub payload: serde_json::Value,
    pub at_ms: i64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct StoredChunk {
    pub seq: i64,
    pub run_id: i64,
    pub first_point: i64,
    pub points: super::ChunkPoints,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TokenRecord {
    pub id: i64,
    pub name: String,
    pub scopes: String,
    pub revoked: bool,
}

/// A stored answer to a create request carrying an Idempotency-Key.
#[derive(Debug, Clone, PartialEq)]
pub struct IdempotencyRecord {
    pub fingerprint: String,
    pub status: u16,
    pub response: serde_json::Value,
}

/// What to keep with a create so a retry with the same key replays it.
#[derive(Debug, Clone)]
pub struct IdempotencyWrite {
    pub token_id: i64,
    pub key: String,
    pub fingerprint: String,
    pub status: u16,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Artifact {
    pub sha256: String,
    pub media_type: String,
    pub source: String,
    pub bytes: Vec<u8>,
}
