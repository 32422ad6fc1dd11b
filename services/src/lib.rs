//! gonio-service: the scan service behind the `gonio` binary: the store (SQLite or PostgreSQL),
//! the HTTP API under `/v1`, the scheduler and one actor per instrument.

pub mod store;
