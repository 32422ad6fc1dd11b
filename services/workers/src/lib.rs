//! gonio-workers: the work behind the service that is not waiting on an instrument. A worker
//! claims a job from the store, keeps its lease alive and writes its result under the job's
//! fencing token: a fit of stored scans into a model (`.gmod`), or a BSDF file generated from a
//! model (Klems or tensor tree) with its QA report, its errors against the readings and the
//! certification gate. Certificates (Ed25519 over canonical JSON, checked offline) are made
//! here too. The service runs workers in process; `gonio worker` runs more on any host that
//! reaches the database. Nothing here speaks HTTP.

pub mod bsdf;
pub mod certify;
pub mod worker;

pub use worker::{
    Outcome, PAUSE_AFTER_CLAIM_VAR, Worker, WorkerEvent, WorkerOptions, fitted_model,
};
