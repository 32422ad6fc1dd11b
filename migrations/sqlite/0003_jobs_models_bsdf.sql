-- Fitted models, the jobs that fit and generate, the BSDF files they make, and certificates.
-- Jobs carry a lease and a fencing token that grows at every claim: a worker's writes are
-- conditional on its token, so a worker that lost its lease cannot write.

CREATE TABLE models (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    sample_id BIGINT REFERENCES samples (id),
    scan_ids_json TEXT NOT NULL,
    symmetry TEXT,
    state TEXT NOT NULL,
    reason TEXT,
    gmod BLOB,
    gmod_sha256 TEXT,
    fit_report_json TEXT,
    metadata_json TEXT,
    points BIGINT,
    fit_ms BIGINT,
    created_ms BIGINT NOT NULL,
    updated_ms BIGINT NOT NULL
);

CREATE TABLE jobs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    kind TEXT NOT NULL,
    model_id BIGINT NOT NULL REFERENCES models (id),
    request_key TEXT NOT NULL,
    request_json TEXT NOT NULL,
    state TEXT NOT NULL,
    reason TEXT,
    attempts BIGINT NOT NULL DEFAULT 0,
    max_attempts BIGINT NOT NULL,
    fence BIGINT NOT NULL DEFAULT 0,
    lease_owner TEXT,
    lease_expires_ms BIGINT,
    heartbeat_ms BIGINT,
    created_ms BIGINT NOT NULL,
    updated_ms BIGINT NOT NULL,
    finished_ms BIGINT
);
CREATE INDEX jobs_by_state ON jobs (state, id);
-- One job per (model, request): asking again finds the same job.
CREATE UNIQUE INDEX jobs_one_per_request ON jobs (kind, model_id, request_key);

-- A generated file, immutable; the unique key means a redone job never makes a second one.
CREATE TABLE bsdf_files (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    model_id BIGINT NOT NULL REFERENCES models (id),
    request_key TEXT NOT NULL,
    request_json TEXT NOT NULL,
    job_id BIGINT NOT NULL REFERENCES jobs (id),
    fence BIGINT NOT NULL,
    sha256 TEXT NOT NULL,
    bytes BLOB NOT NULL,
    qa_json TEXT NOT NULL,
    errors_json TEXT NOT NULL,
    qa_passed BIGINT NOT NULL,
    run_ms BIGINT NOT NULL,
    created_ms BIGINT NOT NULL,
    UNIQUE (model_id, request_key)
);
CREATE INDEX bsdf_files_by_sha ON bsdf_files (sha256);

-- A signed certificate of one file; one per file, never changed.
CREATE TABLE certificates (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    file_id BIGINT NOT NULL UNIQUE REFERENCES bsdf_files (id),
    file_sha256 TEXT NOT NULL,
    body_json TEXT NOT NULL,
    signature_hex TEXT NOT NULL,
    key_id TEXT NOT NULL,
    certified_by TEXT NOT NULL,
    created_ms BIGINT NOT NULL
);
