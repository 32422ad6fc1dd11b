//! gonio-service: the scan service. The HTTP API under `/v1` (axum, OpenAPI at `/openapi.json`,
//! RFC 9457 problems), bearer tokens with scopes, Server-Sent Events, the scheduler that hands
//! queued scans to free instruments, and one actor per instrument that owns its ports and runs
//! the drivers' scan engine, streaming points to the store in checkpointed chunks. The web
//! console at `/` renders the lab's pages and acts through the same API. Scan plans
//! are validated and dry-run here. Fits and file generation are jobs done by gonio-workers,
//! which the service also runs in process. With the `sim` feature (on by default) an
//! instrument may be `sim://`: gonio-sim's simulated lab on pseudo-terminals, reached through
//! the same drivers.

// Faults carry the drivers' `DeviceFault` (device, command, raw reply) so a paused scan explains
// itself; they occur at most once per serial exchange, so their size costs nothing.
#![allow(clippy::result_large_err)]

pub mod api;
pub mod auth;
pub mod calibration;
pub mod config;
pub mod console;
pub mod events;
pub mod instruments;
pub mod plan;
pub mod scheduler;
pub mod serve;
pub mod tls;
