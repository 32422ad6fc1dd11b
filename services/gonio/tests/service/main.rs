//! The service end to end, over real HTTP and a real database (SQLite, and PostgreSQL when
//! GONIO_TEST_POSTGRES_URL is set), on the simulated lab. One test binary, not one per module:
//! each would link the whole service again, and that link is most of their build time.

mod support;

mod api;
mod cli_client;
mod console;
mod contract;
mod crash;
mod jobs;
mod operations;
mod scan_service;
mod tls;
mod tokens;
