-- The scan service's store: samples, instruments, scan plans, scans with their runs, checksummed
-- point chunks and event log, tokens, idempotency keys and artifacts. The same schema in both
-- dialects (migrations/sqlite and migrations/postgres); times are milliseconds since the epoch.

CREATE TABLE samples (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    manufacturer TEXT NOT NULL,
    product TEXT NOT NULL,
    thickness_mm REAL NOT NULL,
    openness REAL NOT NULL,
    device_type TEXT NOT NULL,
    created_ms BIGINT NOT NULL
);

-- One row per configured instrument, refreshed from gonio.toml at start.
CREATE TABLE instruments (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    port TEXT NOT NULL,
    settings_json TEXT NOT NULL,
    state TEXT NOT NULL,
    state_reason TEXT,
    updated_ms BIGINT NOT NULL
);

CREATE TABLE scan_plans (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    body_json TEXT NOT NULL,
    point_count BIGINT NOT NULL,
    created_ms BIGINT NOT NULL
);

-- A scan is the unit the queue orders; `control` is a request (pause, stop, abort) the running
-- actor honours at its next checkpoint; `current_run` fences writes to the run that owns it.
CREATE TABLE scans (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    instrument_id TEXT NOT NULL REFERENCES instruments (id),
    sample_id BIGINT REFERENCES samples (id),
    plan_id BIGINT REFERENCES scan_plans (id),
    kind TEXT NOT NULL,
    plan_json TEXT NOT NULL,
    state TEXT NOT NULL,
    reason TEXT,
    queue_rank BIGINT NOT NULL,
    points_total BIGINT NOT NULL,
    points_done BIGINT NOT NULL DEFAULT 0,
    chunks_done BIGINT NOT NULL DEFAULT 0,
    control TEXT,
    current_run BIGINT,
    event_seq BIGINT NOT NULL DEFAULT 0,
    created_ms BIGINT NOT NULL,
    updated_ms BIGINT NOT NULL,
    started_ms BIGINT,
    finished_ms BIGINT
);
CREATE INDEX scans_by_queue ON scans (state, instrument_id, queue_rank);

-- Each execution attempt of a scan: from which chunk it started, how it ended.
CREATE TABLE runs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    scan_id BIGINT NOT NULL REFERENCES scans (id),
    attempt BIGINT NOT NULL,
    from_chunk BIGINT NOT NULL,
    exit_status TEXT,
    reason TEXT,
    started_ms BIGINT NOT NULL,
    ended_ms BIGINT
);
CREATE INDEX runs_by_scan ON runs (scan_id, attempt);

-- Points in checksummed little-endian chunks, never one row per point. The key makes a
-- re-delivered chunk a conflict, never a duplicate.
CREATE TABLE scan_chunks (
    scan_id BIGINT NOT NULL REFERENCES scans (id),
    chunk_seq BIGINT NOT NULL,
    run_id BIGINT NOT NULL REFERENCES runs (id),
    first_point BIGINT NOT NULL,
    point_count BIGINT NOT NULL,
    codec TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    data BLOB NOT NULL,
    PRIMARY KEY (scan_id, chunk_seq)
);

-- The run's document stream, replayed to SSE clients after their Last-Event-ID.
CREATE TABLE scan_events (
    scan_id BIGINT NOT NULL REFERENCES scans (id),
    seq BIGINT NOT NULL,
    kind TEXT NOT NULL,
    payload_json TEXT NOT NULL,
    at_ms BIGINT NOT NULL,
    PRIMARY KEY (scan_id, seq)
);

-- Bearer tokens: only the SHA-256 of the secret is kept.
CREATE TABLE tokens (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    hash TEXT NOT NULL UNIQUE,
    prefix TEXT NOT NULL,
    scopes TEXT NOT NULL,
    created_ms BIGINT NOT NULL,
    revoked_ms BIGINT
);

-- Idempotency-Key per token: the request's fingerprint and the response it got.
CREATE TABLE idempotency_keys (
    token_id BIGINT NOT NULL REFERENCES tokens (id),
    idem_key TEXT NOT NULL,
    fingerprint TEXT NOT NULL,
    status BIGINT NOT NULL,
    response_json TEXT NOT NULL,
    created_ms BIGINT NOT NULL,
    PRIMARY KEY (token_id, idem_key)
);

-- Immutable, content-addressed outputs (exports, reports); the key is the strong ETag.
CREATE TABLE artifacts (
    sha256 TEXT PRIMARY KEY,
    media_type TEXT NOT NULL,
    source TEXT NOT NULL,
    bytes BLOB NOT NULL,
    created_ms BIGINT NOT NULL
);
