//! gonio-bench: the harnesses that measure gonio, kept outside the libraries the product links.
//! [`suite`] is `gonio bench`: virtual samples whose BSDF is known, scanned, fitted, written as
//! Klems tables and tensor trees and scored against their truth, with Radiance's
//! pabopto2bsdf + bsdf2klems + bsdf2ttree run beside it on the same files ([`trees`] scores the
//! trees). The binaries are `gonio-load` (HTTP load on a running service) and
//! `gonio-jobs-bench` (generate-job throughput against the number of workers).

pub mod suite;
mod timing;
pub mod trees;

pub use suite::{BenchArgs, run};
