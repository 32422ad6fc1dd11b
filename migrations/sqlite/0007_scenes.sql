-- Scene profiles as resources: the TOML a lab wrote (or its JSON, stored as TOML) under a name,
-- with its SHA-256. A file request names one (`scene=ID`), and its certificate quotes it.
CREATE TABLE scenes (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    profile_toml TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    created_ms BIGINT NOT NULL
);
