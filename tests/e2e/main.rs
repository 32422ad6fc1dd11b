//! End-to-end tests across gonio's crates, the fixtures and external oracles.

mod interop;
mod window;
