//! gonio-service: the scan service behind the `gonio` binary: the store (SQLite or PostgreSQL),
//! the HTTP API under `/v1`, the scheduler and one actor per instrument.

// Faults carry the drivers' `DeviceFault` (device, command, raw reply) so a paused scan explains
// itself; they occur at most once per serial exchange, so their size costs nothing.
#![allow(clippy::result_large_err)]

pub mod api;
pub mod auth;
pub mod bsdf;
pub mod certify;
pub mod client;
pub mod config;
pub mod events;
pub mod instruments;
pub mod plan;
pub mod plot;
pub mod scheduler;
pub mod serve;
pub mod store;
pub mod worker;
